#!/usr/bin/env python3
"""Instructions per radiance sample (callgrind, 1 thread) of covariance_adaptive's pass loop against path's render loop
(issue 6, session 18, rate18): wall times on a shared machine are noise, instruction counts are not.

Per scene at --width x --height: `path --spp N` (uniform) and the adaptive with `spp_map` set to MAP (a whole-number
per-pixel count image, e.g. an adaptive render's `spp` channel scaled down) or, without --map, `min_spp = --spp N`
(uniform: the same pixels and counts as path). Prints per sample the inclusive instructions of the loop (path:
`render_sampling`'s closure; adaptive: the pass closure in sampling.rs), of `li` / `li_albedo` inside it, and the rest.

Usage: /work/wt/venv/bin/python bench/equal_time/sample_ir.py BIN [--scenes helicopter,snooker] [--width 160]
       [--spp 32] [--map helicopter=MAP.exr,snooker=MAP.exr] [--out DIR]   (~3-6 min per render under valgrind)
"""
import argparse
import os
import re
import subprocess
import tempfile
import xml.etree.ElementTree as ET

import numpy as np

import run

FILES = {"helicopter": ("fig5_11_helicopter.xml", 4 / 3), "snooker": ("fig5_9_snooker.xml", 16 / 9)}
PATTERNS = {
    "loop": [r"render_sampling::\{\{closure\}\} \[", r"sampling\.rs:core::ops::function::impls::<impl core::ops::function::FnMut<A> for &F>::call_mut"],
    "li": [r"SamplingIntegrator>::li \[", r"SamplingIntegrator>::li_albedo \["],
}
# Calls into the demodulation albedo (an inlined callee has no line of its own in the inclusive list: sum its call lines).
ALBEDO_CALL = r"=> \S*integrators/mod\.rs:covtrace::integrators::demodulation_albedo \("


def inclusive(out):
    """Inclusive Ir per pattern group (summed over the group's matching functions) from a callgrind file."""
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", out], capture_output=True, text=True).stdout
    got = {}
    for key, pats in PATTERNS.items():
        got[key] = 0
        for p in pats:
            for line in text.splitlines():
                if re.search(p, line):
                    got[key] += int(line.split()[0].replace(",", ""))
                    break
    got["albedo"] = sum(int(l.split()[0].replace(",", "")) for l in text.splitlines() if re.search(ALBEDO_CALL, l))
    return got


def callgrind(binary, scene, out_dir, tag, args):
    out = os.path.join(out_dir, "cg_%s.out" % tag)
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=" + out, binary, "render", scene, "-o",
           os.path.join(out_dir, tag + ".exr"), "--threads", "1", "--quiet"] + args
    subprocess.run(cmd, check=True, capture_output=True)
    return inclusive(out)


def map_total(path):
    """Sum of a count image's `spp` channel (or only channel)."""
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    b = mi.Bitmap(path)
    names = [b.struct_()[i].name for i in range(b.channel_count())]
    a = np.array(b).reshape(b.height(), b.width(), -1)
    return int(a[..., names.index("spp") if "spp" in names else 0].sum())


def adaptive_variant(src, out_dir, param):
    """run.py's adaptive variant with one more parameter element (name, type, value) on covariance_adaptive."""
    path = run.write_variant(src, "adaptive", out_dir)
    tree = ET.parse(path)
    integ = tree.getroot().find("integrator")
    kind, name, value = param
    integ.insert(0, ET.Element(kind, {"name": name, "value": value}))
    tree.write(path, encoding="utf-8", xml_declaration=True)
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("binary")
    ap.add_argument("--scenes", default="helicopter,snooker")
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--map", default="")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    maps = dict(kv.split("=", 1) for kv in a.map.split(",") if kv)
    out_dir = a.out or tempfile.mkdtemp(prefix="sample_ir_")
    os.makedirs(out_dir, exist_ok=True)
    for name in a.scenes.split(","):
        f, aspect = FILES[name]
        src = os.path.join(run.SCENE_DIR, f)
        size = ["-D", "width=%d" % a.width, "-D", "height=%d" % round(a.width / aspect)]
        if name in maps:
            n_ad = map_total(maps[name])
            scene = adaptive_variant(src, out_dir, ("string", "spp_map", os.path.abspath(maps[name])))
            ad = callgrind(a.binary, scene, out_dir, name + "_adaptive", size)
        else:
            n_ad = a.width * round(a.width / aspect) * a.spp
            scene = adaptive_variant(src, out_dir, ("integer", "min_spp", str(a.spp)))
            ad = callgrind(a.binary, scene, out_dir, name + "_adaptive", size + ["--spp", str(a.spp)])
        n_path = a.width * round(a.width / aspect) * a.spp
        pa = callgrind(a.binary, run.write_variant(src, "path", out_dir), out_dir, name + "_path", size + ["--spp", str(a.spp)])
        for label, r, n in (("path", pa, n_path), ("adaptive", ad, n_ad)):
            print("%s %s: %d samples, per sample: loop %.0f, li %.0f (albedo %.0f), rest of the loop %.0f"
                  % (name, label, n, r["loop"] / n, r["li"] / n, r["albedo"] / n, (r["loop"] - r["li"]) / n))


if __name__ == "__main__":
    main()
