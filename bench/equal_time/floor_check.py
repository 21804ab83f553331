#!/usr/bin/env python3
"""Checks run.noise_floor on a cached reference against an oracle that does not use it: split the chunks into two
random halves A and B, each an independent reference; E[relMSE(A, B)] = floor(A) + floor(B) if the floor (the chunks'
variance of the mean over r^2 + 0.01, r the noisy mean) is unbiased for the term a noisy reference adds. Also how the
floor spreads over the pixels (its share in the worst pixel-channels) and the reference's per-pixel relative noise.
Reads the cache, never writes it.

Usage: .venv/bin/python bench/equal_time/floor_check.py [--scenes helicopter] [--chunks 14] [--splits 200]
"""
import glob
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import cli  # noqa: E402
import run  # noqa: E402


def main():
    ap = cli.parser(__doc__)
    cli.add(ap, "scenes", "out", scenes="helicopter", out=os.path.join(HERE, "session19_floor_check.json"))
    ap.add_argument("--chunks", type=int, default=0, help="the first N chunks of the cache (0: all, an even number)")
    ap.add_argument("--splits", type=int, default=200)
    args = ap.parse_args()
    out = json.load(open(args.out)) if os.path.isfile(args.out) else {}
    rows = {r["scene"]: r for r in json.load(open(os.path.join(HERE, "results.json")))["scenes"]}
    for name in filter(None, args.scenes.split(",")):
        d = os.path.join(run.REPO, rows[name]["reference"]["cache"])
        files = sorted(glob.glob(os.path.join(d, "chunk_*.exr")))
        n = args.chunks or len(files) - len(files) % 2
        chunks = np.stack([run.read_exr(f)["rgb"] for f in files[:n]])
        r, floor_map = run.noise_floor(chunks)
        flat = np.sort(floor_map.ravel())[::-1]
        rel = np.sqrt(floor_map)  # the reference's relative standard deviation per pixel-channel (r^2 + 0.01 scale)
        rng = np.random.default_rng(0)
        ratios = []
        for _ in range(args.splits):
            p = rng.permutation(n)
            a, fa = run.noise_floor(chunks[p[:n // 2]])
            b, fb = run.noise_floor(chunks[p[n // 2:]])
            ratios.append(run.rel_mse(a, b) / (fa.mean() + fb.mean()))
        ratios = np.array(ratios)
        out[name] = {
            "chunks": n, "floor": float(floor_map.mean()),
            "floor_share_in_top": {q: float(flat[:int(float(q) * flat.size)].sum() / flat.sum())
                                   for q in ("0.001", "0.01", "0.1")},
            "relative_sd_of_reference": {"median": float(np.median(rel)), "p99.9": float(np.quantile(rel, 0.999)),
                                         "max": float(rel.max())},
            "split_half_rel_mse_over_floors": {"splits": args.splits, "mean": float(ratios.mean()),
                                               "sd": float(ratios.std()),
                                               "p5_p95": [float(x) for x in np.quantile(ratios, [0.05, 0.95])]},
        }
        cli.log("%s: %s" % (name, json.dumps(out[name])))
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
