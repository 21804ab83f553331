#!/usr/bin/env python3
"""Error of covariance_adaptive's edge pixels (issue 6, session 8): bias² and variance of the gather and of the box
filter of the same samples (each pixel's own mean) on the pixels an occlusion edge crosses, split by how the gather
treats them.

Renders N seeds of `covariance_adaptive` (`--spp S`, deterministic samples, or `--time B`) with `diagnostic_aovs`,
as decompose.py, and classes the pixels by the primary hits (decompose.py's shape-index masks, --mask-spp renders of
1 spp each over pixel, lens and shutter) and by the render's own `region` AOV (labels ≥ w·h: isolated):

- isolated: the gather's one-pixel regions (a still edge crosses the pixel's footprint);
- mixed: more than one shape over the mask samples, not isolated, no sample on a moving shape (rotor);
- moving mixed: more than one shape, one of them moving (helicopter's rotor: its swept pixels form a region);
- next to isolated: one shape only, an 8-neighbour of an isolated pixel;
- interior: the rest.

Numbers are shares of the image's relMSE (sums over the class's pixels / all pixels), as decompose.py. Writes
<out>/edges.json (entry <label>). Use the venv python (/work/wt/harness/.venv/bin/python).
"""
import json
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import run  # noqa: E402
import decompose  # noqa: E402
import cli  # noqa: E402

CLASSES = ["isolated", "mixed", "moving_mixed", "next_to_isolated", "interior"]
# Shapes (file order) that move during the shutter.
MOVING = {"helicopter": [2], "snooker": []}


def shape_ids(name, src, ct, tmp, k):
    return ct.shape_ids(decompose.variant(src, "mask", tmp, {}), tmp, k)


def classes(name, sids, region):
    H, W = region.shape
    iso = region >= H * W
    mixed = (sids != sids[0]).any(axis=0)
    moving = np.isin(sids, MOVING[name]).any(axis=0)
    p = np.pad(iso, 1)
    near = np.zeros_like(iso)
    for dy in range(3):
        for dx in range(3):
            near |= p[dy:dy + H, dx:dx + W]
    lab = np.full((H, W), CLASSES.index("interior"))
    lab[near & ~mixed] = CLASSES.index("next_to_isolated")
    lab[mixed & moving] = CLASSES.index("moving_mixed")
    lab[mixed & ~moving] = CLASSES.index("mixed")
    lab[iso] = CLASSES.index("isolated")
    return lab


def main():
    ap = cli.parser(__doc__)
    cli.add(ap, "scenes", "seeds")
    ap.add_argument("--spp", type=int, default=None)
    ap.add_argument("--time", type=float, default=None, help="× the scene's budget (instead of --spp)")
    cli.add(ap, "threads", "mask-spp", "set", "binary", "label")
    ap.add_argument("--ab", action="append", default=[], help="NAME=VALUE: also render each seed with this parameter set "
                    "(alternating with the plain variant, so both see the same load), entry <label>_ab")
    cli.add(ap, "out")
    args = ap.parse_args()
    params = cli.params(args.set)
    variants = [(args.label, params)]
    if args.ab:
        variants.append((args.label + "_ab", dict(params, **cli.params(args.ab))))
    log = cli.log
    with tempfile.TemporaryDirectory(prefix="covtrace-edges-") as tmp:
        binary = decompose.private_binary(args.binary, tmp)
        commit = decompose.head_commit()
        path = os.path.join(args.out, "edges.json")
        results = json.load(open(path)) if os.path.isfile(path) else {}
        entries = {label: {"commit": commit, "params": p, "seeds": args.seeds, "spp": args.spp, "time_factor": args.time,
                           "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "load_average": os.getloadavg(), "scenes": {}}
                   for label, p in variants}
        for name in args.scenes.split(","):
            cfg, src, width, height, ct = decompose.scaled_resolution(name, binary, args.threads, 0.5, log)
            r, r_var = decompose.reference_with_noise(cfg, src, ct, width, height, tmp, log)
            sids = shape_ids(name, src, ct, tmp, args.mask_spp)
            scenes = []
            for k, (_, p) in enumerate(variants):
                d = os.path.join(tmp, "variant%d" % k)
                os.makedirs(d, exist_ok=True)
                scenes.append(decompose.variant(src, "adaptive", d, p))
            runs = [{"gathered": [], "boxed": [], "spp": [], "ncls": [], "secs": []} for _ in variants]
            region = None
            for s in range(1, args.seeds + 1):
                order = list(range(len(variants))) if s % 2 else list(reversed(range(len(variants))))
                for v in order:
                    exr = os.path.join(tmp, "ad.exr")
                    if args.time:
                        st = ct.render(scenes[v], exr, seed=s, seconds=cfg["budget"] * args.time)
                    else:
                        st = ct.render(scenes[v], exr, seed=s, spp=args.spp)
                    e = run.read_exr(exr)
                    rr = runs[v]
                    rr["gathered"].append(e["rgb"])
                    rr["boxed"].append(np.concatenate([e["box.R"], e["box.G"], e["box.B"]], axis=2))
                    rr["spp"].append(e["spp"][..., 0])
                    rr["secs"].append(st["wall_seconds"])
                    if "classes" in e:
                        rr["ncls"].append(e["classes"][..., 0])
                    if region is None:
                        region = np.rint(e["region"][..., 0]).astype(np.int64)
                    log("  %s seed %d: %.1f s, mean spp %.1f" % (variants[v][0], s, st["wall_seconds"], rr["spp"][-1].mean()))
            lab = classes(name, sids, region)
            exposure = 0.9 / max(float(np.quantile(run.luminance(r), 0.99)), 1e-6)
            for (label, _), rr in zip(variants, runs):
                spp = rr["spp"]
                sc = {"mean_spp": float(np.mean([x.mean() for x in spp])), "seconds": float(np.mean(rr["secs"])),
                      "pixels": {c: int((lab == k).sum()) for k, c in enumerate(CLASSES)},
                      "spp_per_class": {c: float(np.mean([x[lab == k].mean() for x in spp])) if (lab == k).any() else 0.0
                                        for k, c in enumerate(CLASSES)}}
                # Per seed: relMSE and FLIP (run.py's tone mapping and metrics) of the gathered image.
                per_seed = [run.metrics(g, r, 0.0, exposure) for g in rr["gathered"]]
                sc["per_seed_rel_mse"] = [m["rel_mse"] for m in per_seed]
                sc["per_seed_flip"] = [m["flip"] for m in per_seed]
                sc["flip"] = float(np.mean(sc["per_seed_flip"]))
                if rr["ncls"] and (lab == 0).any():
                    sc["mean_classes_of_isolated"] = float(rr["ncls"][0][lab == 0].mean())
                for mname, imgs in (("adaptive", rr["gathered"]), ("box", rr["boxed"])):
                    b, v, mr = decompose.decompose(imgs, r, r_var)
                    sc[mname] = dict(decompose.table(b, v, lab, CLASSES), mean_ratio=mr)
                entries[label]["scenes"][name] = sc
                log(" %s (mean spp %.1f) per seed relMSE %s FLIP %s (mean %.4f)" % (label, sc["mean_spp"], " ".join("%.3g" % x for x in sc["per_seed_rel_mse"]),
                                                                             " ".join("%.4f" % x for x in sc["per_seed_flip"]), sc["flip"]))
                for mname in ("adaptive", "box"):
                    t = sc[mname]
                    log("  %-8s relMSE %.3g = %.3g + %.3g | " % (mname, t["total"]["rel_mse"], t["total"]["bias2"], t["total"]["variance"])
                        + ", ".join("%s %.2g/%.2g" % (c, t[c]["bias2"], t[c]["variance"]) for c in CLASSES))
                log("  pixels: " + ", ".join("%s %d (%.0f spp)" % (c, sc["pixels"][c], sc["spp_per_class"][c]) for c in CLASSES))
        results.update(entries)
        with open(path, "w") as f:
            json.dump(results, f, indent=1)
        log("wrote " + path)


if __name__ == "__main__":
    main()
