#!/usr/bin/env python3
"""A fixed-allocation oracle for covariance_adaptive's sample allocation (issue 6): how far is it from the optimum?

Per scene (decompose.py's scenes, reference, regions and bias² / variance tables):

1. `--uniform-seeds` renders of covariance_adaptive at `--uniform-spp` samples in every pixel (min_spp = max_spp; no
   selection: the counts do not depend on the samples). Per pixel, the gathered estimate's relative variance V_p across
   them (after the final reconstruction at its chosen levels; relMSE units, mean over RGB) gives a_p = n V_p (the model
   V = a_p / n_p), and the `seconds` AOV the CPU cost of one sample c_p.
2. The adaptive (`--time`, the scene's run.py budget × `--budget-factor`) on the evaluation seeds, and once on
   `--counts-seed`, whose final counts are the `own` map. Costs are Σ n_p c_p with the uniform renders' c_p for every
   method (the adaptive's counts follow the machine's load; the fixed ones do not).
3. Fixed-count renders (`spp_map`, every pixel takes exactly its count) on the evaluation seeds:
   - `own`: the adaptive's final counts of one other seed, scaled to the cost (where the samples go, without the
     counts chasing their noise);
   - `neyman_B`: n_p ∝ √(a_p / c_p) with a_p pooled over B×B blocks within the integrator's regions, at least
     `--min-count`, at the adaptive's cost Σ n_p c_p (its mean counts costed with the same c_p);
   - `flat`: one count everywhere at that cost.
   The model's predicted variance Σ a_p / n_p is logged beside each render's measured one (filters share samples between
   pixels, and the levels change with the counts: a_p at uniform counts is only a model).

Writes <out>/oracle.json (one entry per --label). Use the venv python; COVTRACE_SHARED for the scenes.
"""
import json
import os
import sys
import tempfile
import time
from types import SimpleNamespace

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
import cli  # noqa: E402
import decompose  # noqa: E402
import run  # noqa: E402


def write_map(path, counts):
    """`counts` (H×W whole numbers) as a one-channel float32 EXR (the `spp_map` format)."""
    import mitsuba as mi
    mi.Bitmap(np.ascontiguousarray(counts[..., None], dtype=np.float32)).write(path)


def rel_var(imgs, r):
    """Per-pixel variance across renders over (r² + ε), mean over RGB (decompose.py's units)."""
    return (np.stack(imgs).var(axis=0, ddof=1) / (r * r + run.REL_EPS)).mean(axis=2)


def pooled(a, region, block):
    """`a` averaged over the pixels of each block × block tile that share a region label (block 1: `a` itself)."""
    if block <= 1:
        return a
    h, w = a.shape
    tile = (np.arange(h)[:, None] // block) * ((w + block - 1) // block) + np.arange(w)[None, :] // block
    key = tile.astype(np.int64) * (int(region.max()) + 1) + region.astype(np.int64)
    _, inv = np.unique(key.ravel(), return_inverse=True)
    sums = np.bincount(inv, weights=a.ravel())
    cnt = np.bincount(inv)
    return (sums / cnt)[inv].reshape(h, w)


def whole(n, rng):
    """`n` rounded up or down at random, keeping the expected count; at least 1."""
    return np.maximum(np.floor(n) + (rng.random(n.shape) < n - np.floor(n)), 1.0)


def neyman_counts(a, c, cost, floor, rng):
    """Whole counts n ∝ √(a / c), at least `floor`, with Σ n c = `cost` (bisection on the scale)."""
    s = np.sqrt(np.maximum(a, 1e-30) / c)
    lo, hi = 0.0, 1.0
    while (np.maximum(hi * s, floor) * c).sum() < cost:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if (np.maximum(mid * s, floor) * c).sum() < cost else (lo, mid)
    return whole(np.maximum(hi * s, floor), rng)


def render_set(ct, scene, exr, **kw):
    """One render's maps: gathered and box RGB, spp, density, seconds, levels, region (decompose.summarise's fields)."""
    st = ct.render(scene, exr, **kw)
    e = run.read_exr(exr)
    return st, {"gathered": e["rgb"], "boxed": np.concatenate([e["box.R"], e["box.G"], e["box.B"]], axis=2),
                "spp": e["spp"][..., 0], "density": e["density"][..., 0], "cost": e["seconds"][..., 0],
                "levels": e["level"][..., 0], "region": e["region"][..., 0]}


def main():
    ap = cli.parser(__doc__)
    cli.add(ap, "scenes", "scale", "threads", scenes="helicopter", scale=1.0)
    ap.add_argument("--binary", required=True, help="covtrace with spp_map (a private copy)")
    ap.add_argument("--uniform-spp", type=int, default=256)
    ap.add_argument("--uniform-seeds", type=int, default=8, help="seeds 201 ..")
    ap.add_argument("--seeds", type=int, default=3, help="evaluation seeds 1 ..")
    ap.add_argument("--counts-seed", type=int, default=99, help="the adaptive render whose counts are the `own` map")
    ap.add_argument("--blocks", default="1,4", help="pooling blocks of the neyman maps")
    ap.add_argument("--min-count", type=float, default=16.0, help="the neyman maps' floor (the adaptive's min_spp)")
    ap.add_argument("--no-flat", action="store_true")
    ap.add_argument("--budget-factor", type=float, default=1.0, help="× the scene's run.py budget (under load: the idle counts)")
    cli.add(ap, "mask-spp", "label", label="alloc17")
    ap.add_argument("--keep", default=None, help="directory for the maps and the uniform statistics (default: temporary)")
    cli.add(ap, "out")
    args = ap.parse_args()
    log = lambda s: print(time.strftime("%H:%M:%S ") + s, flush=True)
    blocks = [int(b) for b in args.blocks.split(",") if b]
    entry = {"binary": args.binary, "args": vars(args), "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
             "load_average": os.getloadavg(), "scenes": {}}
    with tempfile.TemporaryDirectory(prefix="covtrace-oracle-") as tmp:
        keep = args.keep or tmp
        os.makedirs(keep, exist_ok=True)
        for name in args.scenes.split(","):
            cfg, src, width, height, ct = decompose.scaled_resolution(name, args.binary, args.threads, args.scale, log)
            r, r_var = decompose.reference_with_noise(cfg, src, ct, width, height, tmp, log)
            lab = decompose.masks(name, src, ct, tmp, r, args.mask_spp, log)
            budget = cfg["budget"] * (args.scale / 0.5) ** 2 * args.budget_factor
            exr = os.path.join(tmp, "r.exr")
            # 1. Uniform counts.
            stats = os.path.join(keep, "%s_uniform.npz" % name)
            if os.path.isfile(stats):
                u = dict(np.load(stats))
                log("  uniform statistics from " + stats)
            else:
                uni = decompose.variant(src, "adaptive", tmp, {"min_spp": str(args.uniform_spp), "max_spp": str(args.uniform_spp)}, "uniform")
                imgs, secs = [], []
                for s in range(201, 201 + args.uniform_seeds):
                    st, m = render_set(ct, uni, exr, seed=s, spp=args.uniform_spp)
                    imgs.append(m["gathered"])
                    secs.append(m["cost"] / m["spp"])
                    log("  uniform seed %d: %.1f s" % (s, st["wall_seconds"]))
                u = {"a": rel_var(imgs, r) * args.uniform_spp, "c": np.mean(secs, axis=0), "region": m["region"]}
                np.savez(stats, **u)
            a, c, region = u["a"], u["c"], u["region"]
            # 2. The adaptive on the counts seed (its final counts: the `own` map) and on the evaluation seeds. Their mean
            # cost Σ n_p c_p (one c_p for every method: the load cannot tilt it) is the maps' budget.
            runs = {}

            def add(k, s, st, m):
                rr = runs.setdefault(k, {f: [] for f in ("gathered", "boxed", "spp", "density", "cost", "levels", "secs", "phases", "model_cost")})
                for f in ("gathered", "boxed", "spp", "density", "cost", "levels"):
                    rr[f].append(m[f])
                rr["secs"].append(st["wall_seconds"])
                rr["phases"].append(st["phases"])
                rr["model_cost"].append(float((m["spp"] * c).sum()))
                pred = float((a / np.maximum(m["spp"], 1.0)).mean())
                err = float((((m["gathered"] - r) ** 2 - r_var) / (r * r + run.REL_EPS)).mean())
                log("  %-10s seed %d: %.1f s, mean spp %.1f, sampling CPU %.2f s (c-model %.2f s), relMSE %.3g, model variance %.3g" % (
                    k, s, st["wall_seconds"], m["spp"].mean(), m["cost"].sum(), rr["model_cost"][-1], err, pred))

            ad_scene = decompose.variant(src, "adaptive", tmp, {}, "ad")
            seeds = list(range(1, 1 + args.seeds))
            for s in [args.counts_seed] + seeds:
                st, m = render_set(ct, ad_scene, exr, seed=s, seconds=budget)
                add("adaptive" if s != args.counts_seed else "counts_seed", s, st, m)
            cost = float(np.mean(runs["adaptive"]["model_cost"]))
            own = runs.pop("counts_seed")["spp"][0]
            rng = np.random.default_rng(17)
            counts = {"own": whole(own * cost / (own * c).sum(), rng)}
            for b in blocks:
                counts["neyman_%d" % b] = neyman_counts(pooled(a, region, b), c, cost, args.min_count, rng)
            if not args.no_flat:
                counts["flat"] = np.full(a.shape, max(1.0, round(cost / c.sum())))
            maps = {}
            for k, n in counts.items():
                maps[k] = os.path.join(keep, "%s_%s.exr" % (name, k))
                write_map(maps[k], n)
                log("  map %s: mean %.1f spp, cost %.3g s (adaptive %.3g s), model variance %.3g" % (k, n.mean(), (n * c).sum(), cost, (a / n).mean()))
            # 3. The fixed counts on the evaluation seeds (the same seeds' samples: pixel p's first samples are the adaptive's).
            for s in seeds:
                for k, path in maps.items():
                    scene = decompose.variant(src, "adaptive", tmp, {"spp_map": path}, k)
                    st, m = render_set(ct, scene, exr, seed=s)
                    add(k, s, st, m)
            ns = SimpleNamespace(no_path=True)
            sc = {}
            for k, rr in runs.items():
                log(" %s:" % k)
                t = decompose.summarise(name, ns, rr, lab, r, r_var, ct, src, tmp, os.path.join(tmp, "%s_%s" % (k, name)), log)
                spp = np.mean(rr["spp"], axis=0)
                model = a / np.maximum(spp, 1.0)
                t["model_variance"] = decompose.table(np.zeros_like(model), model, lab, decompose.REGIONS[name])
                t["model_cost_seconds"] = float(np.mean(rr["model_cost"]))
                # Each render's relMSE scaled to the common cost (as if its error fell as 1 / cost): the adaptive's counts
                # follow the machine's load.
                t["rel_mse_at_cost"] = float(np.mean([e * x / cost for e, x in zip(t["per_seed_rel_mse"], rr["model_cost"])]))
                t["sampling_cpu_seconds"] = float(np.mean([x.sum() for x in rr["cost"]]))
                log("  relMSE at the common cost %.3g s: %.3g" % (cost, t["rel_mse_at_cost"]))
                log("  model variance %.3g (measured %.3g) | " % (t["model_variance"]["total"]["variance"], t["adaptive"]["total"]["variance"])
                    + ", ".join("%s %.2g/%.2g" % (n, t["model_variance"][n]["variance"], t["adaptive"][n]["variance"]) for n in decompose.REGIONS[name]))
                sc[k] = t
            entry["scenes"][name] = sc
    decompose.save_entries(os.path.join(args.out, "oracle.json"), {args.label: entry}, log)


if __name__ == "__main__":
    main()
