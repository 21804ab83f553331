#!/usr/bin/env python3
"""Where covariance_adaptive's wall time goes (issue 6, session 10): per phase and per progressive pass.

Renders each scene (half resolution, as decompose.py) with `covariance_adaptive --time B` and
`COVTRACE_ROUNDS=1`, then prints and records:

- the `--json` phases as shares of the wall time (grid, covariance, plan, sampling and its parts
  `sampling.steer`, `.steer.factors` (the steering gather), `.merge`, `.idle`, reconstruction);
- the per-pass table the binary prints (kind, samples, steering / gather / sampling / merge seconds, the
  threads' busy share of the sampling, samples per busy thread-second);
- the placement's cost: CPU seconds per sample averaged uniformly over the pixels (what a uniform
  allocation would pay) against the mean over the adaptive's samples (the `seconds` and `spp` AOVs).

Writes <out>/rounds.json (entry <label>). Use the venv python (/work/wt/venv/bin/python). Note the load average:
on a loaded machine the busy share is the machine's, not the render's.
"""
import argparse
import json
import os
import subprocess
import tempfile
import time

import numpy as np

import decompose
import run

HERE = os.path.dirname(os.path.abspath(__file__))


def render(binary, scene, exr, seed, seconds, defines):
    stats = exr[:-4] + ".json"
    cmd = [binary, "render", scene, "-o", exr, "--json", stats, "--threads", "2", "--seed", str(seed), "--quiet",
           "--time", "%.3f" % seconds] + sum((["-D", "%s=%s" % kv] for kv in defines.items()), [])
    p = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, COVTRACE_ROUNDS="1"))
    if p.returncode != 0:
        raise RuntimeError("covtrace failed (%s): %s" % (" ".join(cmd), p.stderr.strip()[-500:]))
    with open(stats) as f:
        st = json.load(f)
    lines = [l.split() for l in p.stderr.splitlines() if l.strip()]
    head = lines[0]
    passes = [dict(zip(head, [int(v) if v.isdigit() else (v if v.isalpha() else float(v)) for v in l])) for l in lines[1:]]
    return st, passes


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", default="helicopter,snooker")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--budget-factor", type=float, default=1.0)
    ap.add_argument("--binary", default=None, help="covtrace binary (default: a copy of $CARGO_TARGET_DIR/release/covtrace)")
    ap.add_argument("--label", default="current")
    ap.add_argument("--out", default=os.path.join(HERE, "decompose"))
    args = ap.parse_args()
    log = lambda s: print(s, flush=True)
    os.makedirs(args.out, exist_ok=True)
    result_path = os.path.join(args.out, "rounds.json")
    results = json.load(open(result_path)) if os.path.isfile(result_path) else {}
    entry = {"commit": decompose.head_commit(), "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
             "load_average": os.getloadavg(), "scenes": {}}
    with tempfile.TemporaryDirectory(prefix="covtrace-rounds-") as tmp:
        binary = decompose.private_binary(args.binary, tmp)
        for name in args.scenes.split(","):
            cfg, src, width, height, ct = decompose.scaled_resolution(name, binary, 2, 0.5, log)
            scene = decompose.variant(src, "adaptive", tmp, {})
            exr = os.path.join(tmp, "ad.exr")
            st, passes = render(binary, scene, exr, args.seed, cfg["budget"] * args.budget_factor, ct.defines)
            e = run.read_exr(exr)
            spp, sec = e["spp"][..., 0].astype(np.float64), e["seconds"][..., 0].astype(np.float64)
            uniform = float((sec / np.maximum(spp, 1)).mean())
            placed = float(sec.sum() / max(spp.sum(), 1))
            T = st["wall_seconds"]
            log("  %.2f s, mean spp %.1f, load %s" % (T, st["spp_mean"], " ".join("%.1f" % l for l in os.getloadavg())))
            for k, v in st["phases"].items():
                log("    %-24s %6.3f s  %5.1f %%" % (k, v, 100 * v / T))
            for p in passes:
                log("    " + " ".join("%s=%s" % kv for kv in p.items()))
            log("    CPU per sample: uniform over pixels %.3g us, the adaptive's samples %.3g us (x%.3f)" % (
                1e6 * uniform, 1e6 * placed, placed / uniform))
            entry["scenes"][name] = {"wall_seconds": T, "spp_mean": st["spp_mean"], "phases": st["phases"],
                                     "passes": passes, "cpu_per_sample_uniform": uniform,
                                     "cpu_per_sample_placed": placed}
    results[args.label] = entry
    with open(result_path, "w") as f:
        json.dump(results, f, indent=1)
    log("wrote " + result_path)


if __name__ == "__main__":
    main()
