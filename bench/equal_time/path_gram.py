#!/usr/bin/env python3
"""The path curve's own noise for a committed results.json row that has no per-render data (run.py before session 19):
renders --renders path images of the scene at --spp each (the row's mean spp per render of T by default) against the
row's cached reference, and writes their Gram matrix (run.render_gram) and path's bootstrap interval of the time ratio:
run.ratio_interval with the row's adaptive seeds, floor and path curve, the curve given the relative noise of these
renders' (and each part alone).

The renders are at a fixed spp, not --time T: the run's renders varied with the host's speed (session 18's helicopter:
607 spp in the first, 690 on average), which this leaves out. Reads the reference cache, never writes it.

Usage: .venv/bin/python bench/equal_time/path_gram.py --scenes helicopter [--binary PATH] [--out FILE]
"""
import json
import os
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import cli  # noqa: E402
import run  # noqa: E402


def main():
    ap = cli.parser(__doc__)
    cli.add(ap, "scenes", "threads", "binary", "out", scenes="helicopter", out=os.path.join(HERE, "session19_path_gram.json"))
    ap.add_argument("--renders", type=int, default=8)
    ap.add_argument("--spp", type=int, default=None, help="spp per render (default: the row's path spp / renders)")
    ap.add_argument("--first-seed", type=int, default=1)
    args = ap.parse_args()
    binary = args.binary or os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(run.REPO, "target")),
                                         "release", "covtrace")
    rows = {r["scene"]: r for r in json.load(open(os.path.join(HERE, "results.json")))["scenes"]}
    cfgs = {c["name"]: c for c in run.SCENES}
    out = json.load(open(args.out)) if os.path.isfile(args.out) else {}  # --out: the JSON file here
    for name in filter(None, args.scenes.split(",")):
        row, cfg = rows[name], cfgs[name]
        d = os.path.join(run.REPO, row["reference"]["cache"])
        n = row["reference"]["chunks"]
        chunks = np.stack([run.read_exr(os.path.join(d, "chunk_%03d.exr" % i))["rgb"] for i in range(n)])
        ref, floor_map = run.noise_floor(chunks)
        floor = float(floor_map.mean())
        if abs(floor / row["reference"]["floor"] - 1) > 1e-6:
            sys.exit("%s: the cache's first %d chunks give floor %.6e, the row %.6e: not the row's reference"
                     % (name, n, floor, row["reference"]["floor"]))
        last = row["path_series"][-1]
        spp = args.spp or int(round(last["spp"] / last["renders"]))
        defines = dict(cfg["defines"], width=str(row["width"]), height=str(row["height"]))
        ct = run.Covtrace(binary, args.threads, defines)
        imgs, spps = [], []
        with tempfile.TemporaryDirectory(prefix="covtrace-path-gram-") as tmp:
            scene = run.write_variant(os.path.join(run.SCENE_DIR, cfg["file"]), "path", tmp)
            for i in range(args.renders):
                cli.log("%s: path %d/%d, %d spp" % (name, i + 1, args.renders, spp))
                exr = os.path.join(tmp, "path.exr")
                s = ct.render(scene, exr, seed=args.first_seed + i, spp=spp)
                imgs.append(run.read_exr(exr)["rgb"])
                spps.append(s["spp"])
        G = run.render_gram(imgs, ref)
        ad = row["adaptive"][row["adaptive_main"]]
        seeds = [s["rel_mse"] for s in ad["per_seed"]]
        T = row["T_adaptive_mean"]
        sizes = run.prefix_sizes(args.renders)
        curve = ([p["seconds"] for p in row["path_series"]], [p["rel_mse"] for p in row["path_series"]])
        out[name] = {
            "spp_per_render": spps, "first_seed": args.first_seed, "render_gram": G.tolist(),
            "curve_rel_mse_at_renders": dict(zip(map(str, sizes), run.curve_from_gram(G, range(args.renders), sizes))),
            "run_curve_rel_mse": {str(p["renders"]): p["rel_mse"] for p in row["path_series"]},
            "interval": run.ratio_interval(seeds, T, floor, gram=G, curve=curve),
            "interval_adaptive_seeds_only": run.ratio_interval(seeds, T, floor, curve=curve),
            "interval_path_renders_only": run.ratio_interval([ad["rel_mse"]], T, floor, gram=G, curve=curve),
        }
        cli.log(json.dumps({k: v for k, v in out[name].items() if k.startswith(("interval", "curve", "run_"))}))
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
