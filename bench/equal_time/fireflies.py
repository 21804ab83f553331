#!/usr/bin/env python3
"""Where covariance_adaptive's worst pixels (the snooker's glint fireflies, issue 6) come from: N renders with
`diagnostic_aovs` at run.py's budget; per render its worst 0.1 % pixels by (v − r)² / (r² + 0.01) (mean over RGB)
against the cached reference r, and for them: their share of the render's relMSE, the region, the pixel's own mean
(box) against the gathered value (does the gather spread or damp them?), the error the gather leaves in the 5×5
neighbours outside the worst set (spread), the samples the pixel took against its 5×5 neighbours' median (does the
allocation chase them?), and the accepted level.
"""
import json
import os
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import cli  # noqa: E402
import decompose  # noqa: E402
import run  # noqa: E402


def local_median(x, r=2):
    h, w = x.shape
    p = np.pad(x, r, mode="edge")
    st = np.stack([p[dy:dy + h, dx:dx + w] for dy in range(2 * r + 1) for dx in range(2 * r + 1)])
    return np.median(st, axis=0)


def dilate(m, r=2):
    h, w = m.shape
    p = np.pad(m, r)
    out = np.zeros_like(m)
    for dy in range(2 * r + 1):
        for dx in range(2 * r + 1):
            out |= p[dy:dy + h, dx:dx + w]
    return out


def main():
    ap = cli.parser(__doc__)
    ap.add_argument("--scene", default="snooker")
    cli.add(ap, "seeds", "first-seed", "scale", "threads", seeds=2, scale=1.0)
    ap.add_argument("--fraction", type=float, default=1e-3)
    ap.add_argument("--compare", action="append", required=True, help="LABEL=BINARY[,NAME=VALUE...] (repeat)")
    ap.add_argument("--out", default=None, help="JSON file for the numbers")
    args = ap.parse_args()
    log = cli.log
    entries = [decompose.compare_entry(c, {}) for c in args.compare]
    out = {}
    with tempfile.TemporaryDirectory(prefix="covtrace-fireflies-") as tmp:
        cfg, src, width, height, ct = decompose.scaled_resolution(args.scene, entries[0][1], args.threads, args.scale, log)
        r, _ = decompose.reference_with_noise(cfg, src, ct, width, height, tmp, log)
        lab = decompose.masks(args.scene, src, ct, tmp, r, 16, log)
        names = decompose.REGIONS[args.scene]
        d = r * r + run.REL_EPS
        scenes = {}
        for label, b, params in entries:
            dd = os.path.join(tmp, label)
            os.makedirs(dd, exist_ok=True)
            scenes[label] = decompose.variant(src, "adaptive", dd, params)
        for s in range(args.first_seed, args.first_seed + args.seeds):
            for label, b, _ in entries:
                exr = os.path.join(tmp, "ad.exr")
                st = run.Covtrace(b, args.threads, ct.defines).render(scenes[label], exr, seed=s, seconds=cfg["budget"] * (args.scale / 0.5) ** 2)
                e = run.read_exr(exr)
                g = e["rgb"]
                box = np.concatenate([e["box.R"], e["box.G"], e["box.B"]], axis=2)
                err = ((g - r) ** 2 / d).mean(axis=2)
                berr = ((box - r) ** 2 / d).mean(axis=2)
                spp = e["spp"][..., 0]
                lvl = e["level"][..., 0]
                k = max(1, int(round(args.fraction * err.size)))
                worst = np.zeros(err.shape, bool)
                worst.flat[np.argsort(err, axis=None)[-k:]] = True
                ring = dilate(worst) & ~worst
                # Neighbours' error against the same ring in a render without the worst pixels' excess: the ring's
                # mean error over the image's (outside the worst set and its rings).
                rest = ~dilate(worst)
                over = (g - r)[worst].mean(axis=1)  # signed: above (firefly) or below the reference
                sppm = local_median(spp)
                row = {
                    "seed": s, "spp": float(spp.mean()), "relmse": float(err.mean()), "box_relmse": float(berr.mean()),
                    "worst_share": float(err[worst].sum() / err.sum()),
                    "worst_above_reference": float((over > 0).mean()),
                    "worst_regions": {n: int((lab[worst] == i).sum()) for i, n in enumerate(names)},
                    "worst_box_over_gathered_error": float(berr[worst].sum() / err[worst].sum()),
                    "worst_spp_over_neighbour_median": float(np.median(spp[worst] / np.maximum(sppm[worst], 1))),
                    "worst_level_mean": float(lvl[worst].mean()),
                    "ring_share": float(err[ring].sum() / err.sum()),
                    "ring_error_over_rest": float(err[ring].mean() / err[rest].mean()),
                    "ring_box_error_over_gathered": float(berr[ring].sum() / err[ring].sum()),
                    "worst_ref_luminance_median": float(np.median(run.luminance(r)[worst])),
                    "worst_value_over_ref_median": float(np.median(run.luminance(g)[worst] / np.maximum(run.luminance(r)[worst], 1e-4))),
                }
                out.setdefault(label, []).append(row)
                log("%s seed %d: %s (load %.1f)" % (label, s, json.dumps(row), os.getloadavg()[0]))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
