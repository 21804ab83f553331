#!/usr/bin/env python3
"""Calibration of covariance_adaptive's allocation model (issue 6, session 13): per region, the variance of the
reconstructed pixel value the variance-driven passes predict (and minimise) against the one measured across seeds.

For each binary (`--compare LABEL=BINARY`, seeds interleaved) and scene: N renders with `diagnostic_aovs`
(`--time B` as decompose.py, or `--spp`). The AOVs `predicted.gathered` (ρ_p σ̂²_rel / k_p: the gather's share of the pixel's
own mean's variance) and `predicted.albedo` (with demodulation, the pixel's own mean albedo's variance, which the gather
does not reduce) are the model's relative variance of the pixel's value at the end of the render. Measured: the
variance of the gathered value across seeds over (r² + 0.01), averaged over RGB (decompose.py's `variance`). Per region
(decompose.py's masks) the sums over its pixels / all pixels, and measured / predicted: where the ratio differs between
regions, the allocation moves samples the wrong way. Also runs decompose.py's summary (bias², variance, shares) on the
same renders, and writes both to <out>/calibrate.json (entry LABEL).

The measured variance includes the allocation's own randomness (counts chosen from the samples), the model's does not:
a ratio above 1 in every region is expected; what matters is how the regions' ratios differ.
"""
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import cli  # noqa: E402
import decompose  # noqa: E402
import run  # noqa: E402


def main():
    ap = cli.parser(__doc__)
    cli.add(ap, "scenes", "seeds", "first-seed", "scale", "budget-factor", scale=1.0)
    ap.add_argument("--spp", type=int, default=None, help="adaptive renders with --spp N instead of --time")
    cli.add(ap, "threads", "mask-spp", "set")
    ap.add_argument("--compare", action="append", required=True, help="LABEL=BINARY (repeat)")
    ap.add_argument("--label-set", action="append", default=[], help="LABEL:NAME=VALUE: an integrator parameter of that "
                    "label's renders only (e.g. an A/B of reuse_covariance_paths with one binary)")
    cli.add(ap, "out")
    ap.add_argument("--maps", action="store_true", help="also write the per-pixel maps to <out>/calibrate_<label>_<scene>.npz")
    args = ap.parse_args()
    args.no_path = True
    params = cli.params(args.set)
    binaries = [tuple(c.split("=", 1)) for c in args.compare]
    log = cli.log
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "calibrate.json")
    entries = {label: {"binary": b, "params": params, "label_set": [x for x in args.label_set if x.startswith(label + ":")], "seeds": args.seeds, "scale": args.scale, "spp": args.spp,
                       "budget_factor": args.budget_factor, "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                       "load_average": os.getloadavg(), "scenes": {}} for label, b in binaries}
    with tempfile.TemporaryDirectory(prefix="covtrace-calibrate-") as tmp:
        for name in args.scenes.split(","):
            cfg, src, width, height, ct = decompose.scaled_resolution(name, binaries[0][1], args.threads, args.scale, log)
            r, r_var = decompose.reference_with_noise(cfg, src, ct, width, height, tmp, log)
            lab = decompose.masks(name, src, ct, tmp, r, args.mask_spp, log)
            names = decompose.REGIONS[name]
            scenes = {}
            for label, _ in binaries:
                own = dict(params, **dict(x.split(":", 1)[1].split("=", 1) for x in args.label_set if x.split(":", 1)[0] == label))
                d = os.path.join(tmp, "scene_" + label)
                os.makedirs(d, exist_ok=True)
                scenes[label] = decompose.variant(src, "adaptive", d, own)
            runs = {label: {k: [] for k in ("gathered", "boxed", "spp", "density", "cost", "levels", "secs", "phases",
                                            "predicted", "predicted_albedo", "factor", "final_factor")} for label, _ in binaries}
            for s in range(args.first_seed, args.first_seed + args.seeds):
                for label, b in binaries:
                    exr = os.path.join(tmp, "ad.exr")
                    bct = run.Covtrace(b, args.threads, ct.defines)
                    if args.spp:
                        st = bct.render(scenes[label], exr, seed=s, spp=args.spp)
                    else:
                        st = bct.render(scenes[label], exr, seed=s, seconds=cfg["budget"] * (args.scale / 0.5) ** 2 * args.budget_factor)
                    e = run.read_exr(exr)
                    rr = runs[label]
                    rr["gathered"].append(e["rgb"])
                    rr["boxed"].append(np.concatenate([e["box.R"], e["box.G"], e["box.B"]], axis=2))
                    for k, c in (("spp", "spp"), ("density", "density"), ("cost", "seconds"), ("levels", "level"),
                                 ("predicted", "predicted.gathered"), ("predicted_albedo", "predicted.albedo"), ("factor", "predicted.factor"), ("final_factor", "predicted.final_factor")):
                        rr[k].append(e[c][..., 0].astype(np.float64))
                    rr["secs"].append(st["wall_seconds"])
                    rr["phases"].append(st["phases"])
                    log("  %s seed %d: %.1f s, mean spp %.1f, load %.1f" % (label, s, st["wall_seconds"], rr["spp"][-1].mean(),
                                                                             os.getloadavg()[0]))
            d = r * r + run.REL_EPS
            n = lab.size
            for label, _ in binaries:
                rr = runs[label]
                log(" %s:" % label)
                sc = decompose.summarise(name, args, rr, lab, r, r_var, ct, src, tmp, os.path.join(tmp, label), log)
                measured = (np.stack(rr["gathered"]).var(axis=0, ddof=1) / d).mean(axis=2)
                pg, pa = np.mean(rr["predicted"], axis=0), np.mean(rr["predicted_albedo"], axis=0)
                # The box filter (each pixel's own mean): measured across seeds against the model's own-mean variance
                # σ̂²_rel / k_p = predicted.gathered / ρ (separates the gather's factor from the per-sample estimates).
                box_measured = (np.stack(rr["boxed"]).var(axis=0, ddof=1) / d).mean(axis=2)
                box_pred = np.mean([g / np.maximum(f, 1e-12) for g, f in zip(rr["predicted"], rr["factor"])], axis=0)
                # The factor ρ the passes used (`predicted.factor`) against a gather's of the final samples.
                fac, fin = np.mean(rr["factor"], axis=0), np.mean(rr["final_factor"], axis=0)
                cal = {}
                for k, reg in enumerate(names + ["total"]):
                    sel = lab == k if reg != "total" else np.ones_like(lab, bool)
                    m, g, a, bm, bp = (float(x[sel].sum() / n) for x in (measured, pg, pa, box_measured, box_pred))
                    cal[reg] = {"factor": float(fac[sel].mean()), "final_factor": float(fin[sel].mean()),"measured": m, "predicted": g, "predicted_albedo": a, "box_measured": bm, "box_predicted": bp,
                                "box_measured_over_predicted": bm / max(bp, 1e-30),
                                "measured_over_predicted": m / max(g, 1e-30), "measured_over_both": m / max(g + a, 1e-30)}
                sc["calibration"] = cal
                # By the accepted level (mean over the seeds): measured variance and bias² over the model's variance. The
                # allocation minimises the predicted variance alone; where bias² falls with the samples too (the levels
                # narrow as they grow) a pixel's error per sample is larger than the model says.
                bias2, _, _ = decompose.decompose(rr["gathered"], r, r_var)
                lvl = np.mean(rr["levels"], axis=0)
                bands = [(0, 0.25), (0.25, 0.75), (0.75, 1.25), (1.25, 2.25), (2.25, 3.01)]
                by_level = {}
                for lo, hi in bands:
                    sel = (lvl >= lo) & (lvl < hi)
                    p = float((pg + pa)[sel].sum() / n)
                    by_level["%g-%g" % (lo, min(hi, 3))] = {"pixels": float(sel.mean()), "predicted": p, "measured": float(measured[sel].sum() / n),
                                                            "bias2": float(bias2[sel].sum() / n),
                                                            "measured_over_predicted": float(measured[sel].sum() / n) / max(p, 1e-30),
                                                            "error_over_predicted": float((measured + bias2)[sel].sum() / n) / max(p, 1e-30)}
                sc["calibration_by_level"] = by_level
                log("  by level: pixels, measured / predicted variance, (variance + bias²) / predicted: " + ", ".join(
                    "%s %.3f %.2f %.2f" % (k, c["pixels"], c["measured_over_predicted"], c["error_over_predicted"]) for k, c in by_level.items()))
                if args.maps:
                    np.savez_compressed(os.path.join(args.out, "calibrate_%s_%s.npz" % (label, name)), measured=measured, predicted=pg, bias2=bias2,
                                        predicted_albedo=pa, box_measured=box_measured, box_predicted=box_pred, regions=lab,
                                        level=np.mean(rr["levels"], axis=0), spp=np.mean(rr["spp"], axis=0),
                                        factor=np.mean(rr["factor"], axis=0), final_factor=np.mean(rr["final_factor"], axis=0))
                log("  measured / predicted variance (gathered part | with the albedo's): " + ", ".join(
                    "%s %.2g/%.2g=%.2f|%.2f" % (reg, c["measured"], c["predicted"], c["measured_over_predicted"], c["measured_over_both"])
                    for reg, c in cal.items()))
                log("  mean factor used / of the final samples: " + ", ".join(
                    "%s %.3f/%.3f" % (reg, c["factor"], c["final_factor"]) for reg, c in cal.items()))
                log("  box (own mean): measured / predicted variance: " + ", ".join(
                    "%s %.2g/%.2g=%.2f" % (reg, c["box_measured"], c["box_predicted"], c["box_measured_over_predicted"]) for reg, c in cal.items()))
                entries[label]["scenes"][name] = sc
    decompose.save_entries(path, entries, log)


if __name__ == "__main__":
    main()
