"""The evaluation scripts' shared command-line arguments: each defined once (flag, type, default, help)."""
import argparse
import copy
import os

HERE = os.path.dirname(os.path.abspath(__file__))

ARGS = {
    "scenes": dict(default="helicopter,snooker", help="comma-separated scene names"),
    "seeds": dict(type=int, default=3, help="renders per scene and variant"),
    "first-seed": dict(type=int, default=1, help="seeds first-seed .. first-seed + seeds - 1"),
    "scale": dict(type=float, default=0.5, help="of the scene's resolution (run.py's own runs use 1; the reference is "
                  "run.py's cache at that scale)"),
    "budget-factor": dict(type=float, default=1.0, help="× the scene's run.py budget (8 s at half res, scaled by the "
                          "pixel count)"),
    "threads": dict(type=int, default=2),
    "mask-spp": dict(type=int, default=16, help="one-sample shape-id renders behind the region masks"),
    "set": dict(action="append", default=[], help="NAME=VALUE integrator parameter of the adaptive variant (repeat)"),
    "binary": dict(default=None, help="covtrace binary (default: a copy of $CARGO_TARGET_DIR/release/covtrace)"),
    "label": dict(default="current", help="the entry's name in the JSON file"),
    "out": dict(default=os.path.join(HERE, "decompose"), help="output directory (the JSON file)"),
}


def add(ap, *names, **defaults):
    """Adds the shared arguments `names` to the parser `ap`, in that order; `defaults` (keyed by the argument's
    attribute name, `mask_spp` for --mask-spp) replace their defaults."""
    for name in names:
        kw = copy.deepcopy(ARGS[name])
        key = name.replace("-", "_")
        if key in defaults:
            kw["default"] = defaults.pop(key)
        ap.add_argument("--" + name, **kw)
    if defaults:
        raise TypeError("defaults for arguments not added: %s" % ", ".join(sorted(defaults)))


def parser(doc):
    """The script's parser, described by the first line of its docstring `doc`."""
    return argparse.ArgumentParser(description=doc.split("\n")[0])


def params(pairs):
    """NAME=VALUE strings (--set) as a dict."""
    return dict(s.split("=", 1) for s in pairs)


def log(s):
    """A progress line, flushed at once."""
    print(s, flush=True)
