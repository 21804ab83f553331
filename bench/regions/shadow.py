#!/usr/bin/env python3
"""Where the helicopter's soft-shadow and floor error comes from, per pixel (issue 6, session 15).

The renders and the oracle gather are rotor.py's (`covariance_adaptive --spp S` with min_spp = max_spp = S, diagnostic
AOVs, seeds 1..N, against run.py's cached reference; each pixel's gather at every level applied to the noiseless
reference). On top, for the floor: the floor rendered without the toy (`free`, as decompose.py's shadow mask) gives the
visibility V = reference / free, which splits the shadow into umbra, inner and outer penumbra and the lit floor beside
it; and per band: bias², variance (and the box's), the chosen level against the oracle's best, the filter's σ across
the penumbra (along the reference's gradient) against the penumbra's own scale |∇ log L|⁻¹, and the distance to the
skids' and body's image silhouettes (the contact shadow) and to the gather's region boundaries.

Writes <out>/shadow.json (one entry per --label) and <out>/shadow_<label>_maps.npz (--report re-analyses it).
Usage: .venv/bin/python bench/regions/shadow.py [--spp 256] [--seeds 3] [--binary B] [--label L] [--set NAME=VALUE ...]
       [--report NPZ]
"""
import json
import os
import subprocess
import tempfile

import numpy as np

import rotor  # noqa: E402  (its sys.path holds bench/equal_time)
import decompose  # noqa: E402
import run  # noqa: E402
import spectrum  # noqa: E402

HERE = rotor.HERE
# Visibility bands on the floor (reference / floor without the toy).
BANDS = [("umbra", 0.0, 0.3), ("inner penumbra", 0.3, 0.6), ("outer penumbra", 0.6, 0.9), ("lit edge", 0.9, 0.97),
         ("lit", 0.97, 9.0)]


def free_floor(src, ct, tmp, spp=256):
    """Luminance of the scene without body, skids and rotor (file order 0, 1, 2), 5×5 box-smoothed as decompose.masks."""
    exr = os.path.join(tmp, "free.exr")
    ct.render(decompose.without_shapes(src, tmp, [0, 1, 2]), exr, seed=7, spp=spp)
    free = run.luminance(run.read_exr(exr)["rgb"])
    pad = np.pad(free, 2, mode="edge")
    return sum(pad[dy:dy + free.shape[0], dx:dx + free.shape[1]] for dy in range(5) for dx in range(5)) / 25


def render_all(args, log):
    with tempfile.TemporaryDirectory(prefix="covtrace-shadow-") as tmp:
        args.binary = decompose.private_binary(args.binary, tmp)
        maps = rotor.render_all(args, tmp, log, extra=("predicted.gathered", "predicted.factor"))
        cfg, src, width, height, ct = decompose.scaled_resolution("helicopter", args.binary, args.threads, args.scale, log)
        maps["free"] = free_floor(src, ct, tmp)
        sids = ct.shape_ids(decompose.variant(src, "mask", tmp, {}), tmp, args.mask_spp)
        maps["toy"] = np.isin(sids, [0, 1]).any(0)  # body or skids in any render
        ref = run.reference(cfg, src, ct, width, height, int(cfg["ref_spp"]), 512, tmp, log)
        a, b, _ = spectrum.reference_pair(os.path.join(run.REPO, ref["cache"]))
        maps["measured"] = spectrum.local_spectra(a, b)  # the image's local spectrum (xx, xy, yy, noise σ of the trace)
        for n in args.traced_paths:
            exr = os.path.join(tmp, "cov%d.exr" % n)
            cmd = [args.binary, "covariance", src, "-o", exr, "--paths", str(n), "--grid", "cone", "--grid-res", "64",
                   "--threads", str(args.threads), "--seed", "1", "--quiet"]
            for k, v in ct.defines.items():
                cmd += ["-D", "%s=%s" % (k, v)]
            subprocess.run(cmd, check=True, capture_output=True)
            maps["traced%d" % n], maps["traced%d_avg" % n] = spectrum.traced_maps(exr)
            log("  traced %d paths" % n)
    return maps


def summary(sel, N, a, level_i, obest, at_b, at_v, best, signed, across, along, scale):
    if not sel.any():
        return {"pixels": 0}
    return {"pixels": int(sel.sum()),
            "bias2": float(a["bias2"][sel].sum() / N), "variance": float(a["var"][sel].sum() / N),
            "box_variance": float(a["vbox_rel"][sel].sum() / N), "mean_signed_bias": float(signed[sel].mean()),
            "level_mean": float(a["level"][sel].mean()),
            "level_fractions": [float((level_i[sel] == j).mean()) for j in range(4)],
            "oracle_level_fractions": [float((obest[sel] == j).mean()) for j in range(4)],
            "oracle_at_chosen": [float(at_b[sel].sum() / N), float(at_v[sel].sum() / N)],
            "oracle_best": float(best[sel].sum() / N),
            "oracle_bias2_per_level": [float(a["ob"][j][sel].sum() / N) for j in range(4)],
            "oracle_var_per_level": [float(a["ov"][j][sel].sum() / N) for j in range(4)],
            "filter_sigma_across_median": float(np.nanmedian(across[sel])),
            "filter_sigma_along_median": float(np.nanmedian(along[sel])),
            "gradient_scale_median": float(np.nanmedian(scale[sel]))}


def analyse(maps, log):
    res, a = rotor.analyse(maps, log)
    names = decompose.REGIONS["helicopter"]
    lab, r = maps["lab"], maps["ref"]
    N = lab.size
    floorish = np.isin(lab, [names.index("shadow"), names.index("floor")])
    vis = run.luminance(r) / np.maximum(maps["free"], 1e-6)
    level_i = np.clip(np.rint(a["level"]).astype(int), 0, 3)
    oerr = a["ob"] + a["ov"]
    obest = oerr.argmin(0)
    at_b = np.take_along_axis(a["ob"], level_i[None], 0)[0]
    at_v = np.take_along_axis(a["ov"], level_i[None], 0)[0]
    best = oerr.min(0)
    n = maps["gathered"].shape[0]
    d = r * r + run.REL_EPS
    signed = ((maps["gathered"].mean(0) - r) / np.sqrt(d)).mean(-1)
    # The penumbra's own scale across itself: 1/|∇ log L| (px) of the reference's luminance, σ 1 px smoothing.
    from scipy.ndimage import gaussian_filter

    L = gaussian_filter(np.log(run.luminance(r) + 1e-3), 1.0)
    gy, gx = np.gradient(L)
    scale = 1.0 / np.maximum(np.hypot(gx, gy), 1e-6)
    # rotor.analyse's `along` is the filter's σ along the reference's gradient: across the penumbra.
    across, along = a["along"], a["across"]
    toy_dist = rotor.boundary_distance(maps["toy"].astype(int))
    region_dist = rotor.boundary_distance(a["region"])
    out = {"bands": {}, "contact": {}, "region_boundary": {}}
    args = (N, a, level_i, obest, at_b, at_v, best, signed, across, along, scale)
    for name, lo, hi in BANDS:
        sel = floorish & (vis >= lo) & (vis < hi)
        out["bands"][name] = e = summary(sel, *args)
        if e["pixels"]:
            log("%-15s V %.2f-%.2f: %5d px b² %.3g v %.3g (box %.3g) signed %+.4f | level %.2f fr %s oracle fr %s | oracle "
                "chosen b² %.3g v %.3g best %.3g | b²/v per level %s | filter σ across %.2f along %.2f px, "
                "1/|∇logL| %.1f px" % (name, lo, hi, e["pixels"], e["bias2"], e["variance"], e["box_variance"],
                                       e["mean_signed_bias"], e["level_mean"], rotor.fmt(e["level_fractions"]),
                                       rotor.fmt(e["oracle_level_fractions"]), e["oracle_at_chosen"][0],
                                       e["oracle_at_chosen"][1], e["oracle_best"],
                                       " ".join("%.2g/%.2g" % (x, y) for x, y in zip(e["oracle_bias2_per_level"],
                                                                                    e["oracle_var_per_level"])),
                                       e["filter_sigma_across_median"], e["filter_sigma_along_median"],
                                       e["gradient_scale_median"]))
    shadow = floorish & (vis < 0.9)
    for what, dmap, key in (("toy silhouette", toy_dist, "contact"), ("region boundary", region_dist, "region_boundary")):
        for lo, hi in ((0, 0), (1, 1), (2, 3), (4, 7), (8, 999)):
            sel = shadow & (dmap >= lo) & (dmap <= hi)
            out[key]["%d-%d" % (lo, hi)] = e = summary(sel, *args)
            if e["pixels"]:
                log("  shadow %d-%d px from the %s: %5d px b² %.3g v %.3g (box %.3g) level %.2f oracle chosen %.3g best %.3g" % (
                    lo, hi, what, e["pixels"], e["bias2"], e["variance"], e["box_variance"], e["level_mean"],
                    sum(e["oracle_at_chosen"]), e["oracle_best"]))
    # The filter's width across the penumbra against what the oracle's best level would use there (σ × 2^-level).
    pen = floorish & (vis >= 0.3) & (vis < 0.9)
    for lvl in range(3):
        sel = pen & (obest == lvl)
        if sel.any():
            log("  penumbra pixels whose oracle level is %d: %d, chosen level %.2f, level-0 filter σ across %.2f px" % (
                lvl, sel.sum(), a["level"][sel].mean(), np.nanmedian(across[sel])))
    # Traced against measured spectrum per band: median over the band's resolved pixels of the trace ratio.
    if "measured" in maps:
        meas = maps["measured"]
        mtr = meas[..., 0] + meas[..., 2]
        resolved = np.isfinite(mtr) & (mtr > 3 * meas[..., 3]) & (mtr > 1e-3)
        cands = [("filter (seed 1)", maps["fxx"][0] + maps["fyy"][0])] + [
            ("traced %s paths%s" % (k[6:].split("_")[0], ", window average" if k.endswith("_avg") else ""),
             np.nan_to_num(maps[k][..., 0] + maps[k][..., 2])) for k in sorted(maps) if k.startswith("traced")]
        out["spectrum"] = {}
        for name, lo, hi in BANDS[:4]:
            sel = floorish & (vis >= lo) & (vis < hi)
            rs = sel & resolved
            e = {"pixels": int(sel.sum()), "resolved": int(rs.sum()), "measured_trace_median": float(np.median(mtr[rs])) if rs.any() else None}
            for cn, ctr in cands:
                if rs.any():
                    ratio = ctr[rs] / mtr[rs]
                    e[cn] = {"ratio_median": float(np.median(ratio)), "ratio_quartiles": [float(np.quantile(ratio, 0.25)), float(np.quantile(ratio, 0.75))],
                             "mean_over_mean": float(ctr[rs].mean() / mtr[rs].mean()), "zero_fraction": float((ctr[sel] < 1e-4).mean())}
            out["spectrum"][name] = e
            log("  spectrum %-15s %d px (%d resolved), measured trace median %s: " % (name, e["pixels"], e["resolved"], "%.3g" % e["measured_trace_median"] if rs.any() else "-")
                + "; ".join("%s ratio median %.2f [%.2f, %.2f] mean/mean %.2f" % (cn, e[cn]["ratio_median"], *e[cn]["ratio_quartiles"], e[cn]["mean_over_mean"]) for cn, _ in cands if cn in e))
    # The model's variance against the measured, per band (calibrate.py's ratios): the own mean's σ̂²_rel / k_p =
    # predicted.gathered / ρ against the box's variance across seeds, and predicted.gathered against the gathered's.
    if "predicted.gathered" in maps:
        pg = maps["predicted.gathered"].mean(0)
        pbox = (maps["predicted.gathered"] / np.maximum(maps["predicted.factor"], 1e-12)).mean(0)
        out["calibration"] = {}
        for name, lo, hi in BANDS:
            sel = floorish & (vis >= lo) & (vis < hi)
            e = {"box_measured_over_predicted": float(a["vbox_rel"][sel].sum() / pbox[sel].sum()),
                 "measured_over_predicted": float(a["var"][sel].sum() / pg[sel].sum())}
            out["calibration"][name] = e
            log("  %-15s box variance measured/predicted %.2f, gathered measured/predicted %.2f" % (
                name, e["box_measured_over_predicted"], e["measured_over_predicted"]))
    # Which levels the check chose against the oracle's best: pixels and excess error (oracle) per (chosen, best).
    sh = floorish & (vis < 0.9)
    out["level_confusion"] = {"chosen_rows_best_columns_pixels": [[int((sh & (level_i == c) & (obest == b)).sum()) for b in range(4)] for c in range(4)],
                              "excess_over_best": [[float((at_b + at_v - best)[sh & (level_i == c) & (obest == b)].sum() / N) for b in range(4)] for c in range(4)]}
    ex = np.array(out["level_confusion"]["excess_over_best"])
    log("  shadow level choice: excess over the oracle's best %.3g, of it narrower than the best %.3g, wider %.3g" % (
        ex.sum(), np.tril(ex, -1).sum(), np.triu(ex, 1).sum()))
    out["step_rule"] = step_rule(maps, a, floorish, vis, N, log)
    if "traced10_avg" in maps:
        out["oracle_filters"] = oracle_filters(maps, a, floorish, vis, N, log)
    extra = dict(vis=vis, scale=scale, toy_dist=toy_dist, region_dist=region_dist, obest=obest, signed=signed)
    return res, out, dict(a, **extra)


def filter_of(c, max_std=rotor.RADIUS / 3.0):
    """GaussianFilter::new's spectrum (cycles²/px²) of image covariances c[..., (xx, xy, yy)]: PSD-clamped, floored."""
    C = np.stack([np.stack([c[..., 0], c[..., 1]], -1), np.stack([c[..., 1], c[..., 2]], -1)], -2)
    lam, v = np.linalg.eigh(C)
    C = (v * np.maximum(lam, 0)[..., None, :]) @ np.swapaxes(v, -1, -2)
    floor = 1.0 / (4 * np.pi ** 2 * max_std ** 2)
    return C[..., 0, 0] + floor, C[..., 0, 1], C[..., 1, 1] + floor


def narrowed(f, u, level):
    """Spectrum f = (xx, xy, yy) narrowed 2^level in the primal along unit vectors u only: D f D, D = 1 + (2^l − 1) u uᵀ."""
    k = 2.0 ** level - 1
    ux, uy = u[..., 0], u[..., 1]
    D = np.stack([np.stack([1 + k * ux * ux, k * ux * uy], -1), np.stack([k * ux * uy, 1 + k * uy * uy], -1)], -2)
    S = np.stack([np.stack([f[0], f[1]], -1), np.stack([f[1], f[2]], -1)], -2)
    T = D @ S @ D
    return T[..., 0, 0], T[..., 0, 1], T[..., 1, 1]


def oracle_filters(maps, a, floorish, vis, N, log):
    """The oracle's best-level error over {0, 1, 2, own} with other level-0 filters or narrowing rules: the adaptive's own
    filters narrowed 4^l (as the gather), the 10-path traced covariance, its luminance-weighted window average (property 5
    over spectrum.py's σ 2 px window: an umbra pixel takes its penumbra neighbours' frequency), and the adaptive's filters
    narrowed along one axis only (the reference's gradient: an upper bound for a one-axis rule)."""
    r = maps["ref"]
    d = r * r + run.REL_EPS
    vbox = maps["boxed"].var(0, ddof=1).mean(-1)
    own = (a["fxx"], a["fxy"], a["fyy"])
    grad = np.stack([a["gx"], a["gy"]], -1)
    iso = lambda f: (lambda l: tuple(x * 4.0 ** l for x in f))
    variants = {"adaptive filters, 4^l": iso(own),
                "traced 10 paths, 4^l": iso(filter_of(maps["traced10"])),
                "window average (property 5), 4^l": iso(filter_of(np.nan_to_num(maps["traced10_avg"]))),
                "adaptive filters, 2^l along the gradient only": lambda l: narrowed(own, grad, l)}
    res = {}
    for name, gen in variants.items():
        e = []
        for l in range(rotor.LEVELS):
            if l == rotor.LEVELS - 1:
                o, v = r, vbox
            else:
                o, v = rotor.oracle_gather(r, vbox, *gen(l), a["region"], 0)
            e.append((((o - r) ** 2) / d).mean(-1) + v / d.mean(-1))
        best = np.stack(e).min(0)
        res[name] = {b: float(best[floorish & (vis >= lo) & (vis < hi)].sum() / N) for b, lo, hi in BANDS}
        res[name]["shadow"] = float(best[floorish & (vis < 0.9)].sum() / N)
        res[name]["image"] = float(best.sum() / N)
        log("  oracle best level, %-46s " % name + " ".join("%s %.3g" % (k, v) for k, v in res[name].items()))
    return res


def step_rule(maps, a, floorish, vis, N, log):
    """gather.rs's narrowing step with exact inputs: from level l to l + 1 the squared bias removed, b_l² − b_{l+1}²
    (oracle on the reference, linear fit), against the rule's estimate STEP_GAIN · δ² (δ = g_l − g_{l+1}, 5/3), and the
    decisions (narrow iff the gain exceeds the variance added, Var(g_{l+1}) − Var(g_l)) of both, with δ² the pixel's own
    or pooled over its 5×5 (gather.rs's POOL) or 3×3 same-region window; the oracle's error at the levels each rule
    reaches (0 → 1 → 2, exact inputs); and Var(δ) / Var(g_{l+1}) of the constant-fit weights against the rule's
    STEP_VARIANCE (0.45). Luminance, relative to r² + 0.01."""
    r = maps["ref"]
    lum = run.luminance(r)
    dn = lum * lum + run.REL_EPS
    vbox = maps["boxed"].var(0, ddof=1).mean(-1)
    region, fxx, fxy, fyy = a["region"], a["fxx"], a["fxy"], a["fyy"]
    g, v = [], []
    for l in range(rotor.LEVELS - 1):
        o, ov = rotor.oracle_gather(r, vbox, fxx, fxy, fyy, region, l)
        g.append(run.luminance(o))
        v.append(ov)
    b = [(x - lum) / np.sqrt(dn) for x in g]
    # Normalised constant-fit weights per offset and level (rotor.oracle_gather's kernel), for Var(δ).
    R, h, w = int(rotor.RADIUS), region.shape[0], region.shape[1]
    pad_v, pad_r = np.pad(vbox, R), np.pad(region, R, constant_values=-1)
    offs = [(dx, dy) for dy in range(-R, R + 1) for dx in range(-R, R + 1) if dx * dx + dy * dy <= rotor.RADIUS ** 2]
    wts = []
    for l in range(rotor.LEVELS - 1):
        k = {o: np.exp(-(4.0 ** l) * 2 * np.pi ** 2 * (fxx * o[0] ** 2 + 2 * fxy * o[0] * o[1] + fyy * o[1] ** 2))
             * ((pad_r[R + o[1]:R + o[1] + h, R + o[0]:R + o[0] + w] == region) | (o == (0, 0))) for o in offs}
        tot = sum(k.values())
        wts.append({o: x / tot for o, x in k.items()})
    def pooled(x, p):
        s_, k_ = np.zeros((h, w)), np.zeros((h, w))
        xp, rp = np.pad(x, p), np.pad(region, p, constant_values=-1)
        for dy in range(-p, p + 1):
            for dx in range(-p, p + 1):
                same = rp[p + dy:p + dy + h, p + dx:p + dx + w] == region
                s_ += np.where(same, xp[p + dy:p + dy + h, p + dx:p + dx + w], 0)
                k_ += same
        return s_ / k_

    res = {}
    err = [b[l] ** 2 + v[l] / dn for l in range(rotor.LEVELS - 1)]
    rules = {"own": 0, "pooled 3x3": 1, "pooled 5x5": 2}
    reached = {k: np.zeros(region.shape, int) for k in list(rules) + ["truth"]}
    for l in range(rotor.LEVELS - 2):
        true, est, cost = b[l] ** 2 - b[l + 1] ** 2, STEP_GAIN * (g[l] - g[l + 1]) ** 2 / dn, (v[l + 1] - v[l]) / dn
        narrows = {k: (pooled(est, p) if p else est) > cost for k, p in rules.items()}
        for k in rules:
            reached[k] += (reached[k] == l) & narrows[k]
        reached["truth"] += (reached["truth"] == l) & (true > cost)
        for name, lo, hi in (("umbra", 0, 0.3), ("inner penumbra", 0.3, 0.6)):
            sel = floorish & (vis >= lo) & (vis < hi)
            q = {k: float(n[sel].mean()) for k, n in narrows.items()}
            q["truth"] = float((true > cost)[sel].mean())
            res["%d->%d narrows, %s" % (l, l + 1, name)] = q
            log("  step %d->%d %-14s pixels narrowing with exact inputs: " % (l, l + 1, name) + ", ".join("%s %.2f" % kv for kv in q.items()))
        vd = sum((wts[l][o] - wts[l + 1][o]) ** 2 * pad_v[R + o[1]:R + o[1] + h, R + o[0]:R + o[0] + w] for o in offs)
        vn = sum(wts[l + 1][o] ** 2 * pad_v[R + o[1]:R + o[1] + h, R + o[0]:R + o[0] + w] for o in offs)
        for name, lo, hi in (("umbra", 0, 0.3), ("penumbra", 0.3, 0.9), ("lit", 0.9, 9)):
            sel = floorish & (vis >= lo) & (vis < hi)
            rn, tn = (est > cost)[sel], (true > cost)[sel]
            ratio = (vd / vn)[sel]
            e = {"estimated_over_true_gain": float(est[sel].sum() / true[sel].sum()), "rule_narrows": float(rn.mean()),
                 "truth_narrows": float(tn.mean()), "decisions_agree": float((rn == tn).mean()),
                 "var_delta_over_var_next_median": float(np.nanmedian(ratio))}
            res["%d->%d %s" % (l, l + 1, name)] = e
            log("  step %d->%d %-8s with exact inputs: estimated/true gain %.2f, narrows %.2f (truth %.2f), decisions agree %.2f; "
                "Var(δ)/Var(g_next) median %.2f (rule 0.45)" % (l, l + 1, name, e["estimated_over_true_gain"], e["rule_narrows"],
                                                                e["truth_narrows"], e["decisions_agree"], e["var_delta_over_var_next_median"]))
    sh = floorish & (vis < 0.9)
    e = np.stack(err)
    res["error_at_reached_levels"] = {k: float(np.take_along_axis(e, lv[None], 0)[0][sh].sum() / N) for k, lv in reached.items()}
    res["error_at_reached_levels"]["best of 0-2"] = float(e.min(0)[sh].sum() / N)
    log("  shadow: oracle error at the levels the step rule reaches with exact inputs (0-2): " + ", ".join(
        "%s %.3g" % kv for kv in res["error_at_reached_levels"].items()))
    return res


STEP_GAIN = 5.0 / 3.0  # gather.rs's STEP_GAIN


def main():
    ap = rotor.arguments(__doc__.split("\n")[0])
    ap.add_argument("--traced-paths", type=int, action="append", default=[],
                    help="also trace `covtrace covariance --paths N` (cone grid 64) and compare its cov2 with the image's spectrum")
    args = ap.parse_args()
    log = lambda s: print(s, flush=True)
    if args.report:
        maps = dict(np.load(args.report))
    else:
        maps = render_all(args, log)
        np.savez_compressed(os.path.join(args.out, "shadow_%s_maps.npz" % args.label), **maps)
    res, out, extra = analyse(maps, log)
    np.savez_compressed(os.path.join(args.out, "shadow_%s_analysis.npz" % args.label), **extra)
    path = os.path.join(args.out, "shadow.json")
    allr = json.load(open(path)) if os.path.isfile(path) else {}
    allr[args.label] = dict(out, regions={k: res[k] for k in ("image", "shadow", "floor") if k in res}, spp=args.spp,
                            seeds=args.seeds, scale=args.scale, params=args.set, load_average=os.getloadavg())
    json.dump(allr, open(path, "w"), indent=1)
    log("wrote " + path)


if __name__ == "__main__":
    main()
