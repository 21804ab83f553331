#!/usr/bin/env python3
"""Where covariance_adaptive's gather leaves variance (issue 6, session 7): per image region, the filter sizes the
gather picks (levels of the consistency check), how often the level switches between seeds, and an oracle of
what the reference supports.

Renders N seeds of `covariance_adaptive --spp S` (deterministic samples, `diagnostic_aovs`), like
decompose.py at equal samples, then per region (decompose.py's masks):

- relMSE = bias² + variance of the gather and of the box filter of the same samples (as decompose.py);
- level shares (0: the analysis's filter, 1-2: narrowed, 3: own mean) and the switching rate: the share of
  pixels whose level differs between two seeds (mean over seed pairs);
- filter sizes: median primal standard deviations (major / minor axis, pixels) of the analysis's filter
  (level 0) and of the accepted one;
- a model of the gather's expected error for any filter, from the reference r (bias) and the box variance
  of each pixel over the seeds v_q (variance): for pixel p with weights w_q over the pixels of its region,
  err = (Σ w r_q / Σ w − r_p)² + Σ w² v_q / (Σ w)², relative (÷ r_p² + 0.01). Evaluated for the pixel's own
  filter shape scaled by 4^{-2 .. 2} (spectrum × 4^l, l in half steps; l = 3: own mean), and for isotropic
  Gaussians of σ 0.25 … 4 px. "chosen" is the model at each seed's accepted level (validates the model
  against the measured relMSE), "oracle" the per-pixel best level (a lower bound on what any level choice
  within that filter family can reach at these samples; it knows the reference), "level 0" the analysis's
  filter with no check.

Writes <out>/gather_levels.json (entry <label>). Use the venv python (/work/wt/harness/.venv/bin/python).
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

REACH = 3.0
MAX_R = 8


def primal_axes(xx, xy, yy):
    """Primal standard deviations (major, minor) of filters with spectrum covariance [[xx, xy], [xy, yy]]."""
    tr, det = xx + yy, xx * yy - xy * xy
    disc = np.sqrt(np.maximum(tr * tr / 4 - det, 0))
    lmax, lmin = tr / 2 + disc, np.maximum(tr / 2 - disc, 1e-30)
    # primal covariance = (4π² S)^-1: its eigenvalues are 1 / (4π² λ_S).
    return 1 / (2 * np.pi * np.sqrt(lmin)), 1 / (2 * np.pi * np.sqrt(lmax))


def model_errors(S, scales, region, r, vbox, max_r, signed=False):
    """Per scale (spectrum × scale) and pixel: the model's relative (bias², variance) of the gather with filter S
    (H×W×3: xx, xy, yy) over same-region pixel means (weights averaged over 2×2 points of each pixel)."""
    H, W = region.shape
    lum_r = run.luminance(r)
    d = lum_r * lum_r + run.REL_EPS
    out = []
    q = 2 * np.pi ** 2 * S  # quad form coefficients
    big = max(max_r, 1)
    pad = lambda a, v: np.pad(a, ((big, big), (big, big)) + ((0, 0),) * (a.ndim - 2), constant_values=v)
    reg_p = pad(region.astype(np.int64), -1)
    r_p = pad(lum_r, 0.0)
    v_p = pad(vbox, 0.0)
    sub = [(-0.25, -0.25), (-0.25, 0.25), (0.25, -0.25), (0.25, 0.25)]
    for s in scales:
        num = np.zeros((H, W))
        den = np.zeros((H, W))
        var = np.zeros((H, W))
        major, _ = primal_axes(S[..., 0] * s, S[..., 1] * s, S[..., 2] * s)
        rad = np.minimum(REACH * major, max_r)
        for dy in range(-big, big + 1):
            for dx in range(-big, big + 1):
                sl = (slice(big + dy, big + dy + H), slice(big + dx, big + dx + W))
                same = reg_p[sl] == region
                if not same.any():
                    continue
                wt = np.zeros((H, W))
                for (u, v) in sub:
                    ex, ey = dx + u, dy + v
                    e = s * (q[..., 0] * ex * ex + 2 * q[..., 1] * ex * ey + q[..., 2] * ey * ey)
                    wt += np.where(ex * ex + ey * ey <= rad * rad, np.exp(-e), 0.0)
                wt = np.where(same, wt / 4, 0.0)
                if dx == 0 and dy == 0:
                    wt = np.maximum(wt, 1e-100)  # the own pixel always counts (as in the gather)
                num += wt * r_p[sl]
                den += wt
                var += wt * wt * v_p[sl]
        g = num / den
        out.append((((g - lum_r) ** 2) / d, var / (den * den) / d) + (((g - lum_r) / np.sqrt(d),) if signed else ()))
    return out, vbox / d


def model_linear(S, scales, region, r, vbox, max_r, ridge=0.1):
    """As `model_errors`, for a first-order (local linear) fit inside the same weights: the plane
    a + b·dx + c·dy fitted to the same-region pixel means by weighted least squares, valued at the centre
    (`ridge` × Σw added to the slope terms' diagonal, px²). With symmetric weights it equals the weighted mean;
    it differs where the footprint is truncated (image border, region boundary). Also, per scale, the
    truncation: the share of the untruncated kernel's weight that the image border or a region boundary
    removes."""
    H, W = region.shape
    lum_r = run.luminance(r)
    d = lum_r * lum_r + run.REL_EPS
    q = 2 * np.pi ** 2 * S
    big = max(max_r, 1)
    pad = lambda a, v: np.pad(a, ((big, big), (big, big)), constant_values=v)
    reg_p = pad(region.astype(np.int64), -1)
    r_p = pad(lum_r, 0.0)
    v_p = pad(vbox, 0.0)
    sub = [(-0.25, -0.25), (-0.25, 0.25), (0.25, -0.25), (0.25, 0.25)]
    out = []
    for s in scales:
        major, _ = primal_axes(S[..., 0] * s, S[..., 1] * s, S[..., 2] * s)
        rad = np.minimum(REACH * major, max_r)
        weights = []
        M = np.zeros((H, W, 3, 3))
        rhs = np.zeros((H, W, 3))
        full = np.zeros((H, W))
        for dy in range(-big, big + 1):
            for dx in range(-big, big + 1):
                sl = (slice(big + dy, big + dy + H), slice(big + dx, big + dx + W))
                wt = np.zeros((H, W))
                for (u, v) in sub:
                    ex, ey = dx + u, dy + v
                    e = s * (q[..., 0] * ex * ex + 2 * q[..., 1] * ex * ey + q[..., 2] * ey * ey)
                    wt += np.where(ex * ex + ey * ey <= rad * rad, np.exp(-e), 0.0)
                wt = wt / 4
                full += wt
                same = reg_p[sl] == region
                wt = np.where(same, wt, 0.0)
                if dx == 0 and dy == 0:
                    wt = np.maximum(wt, 1e-100)
                if not wt.any():
                    continue
                phi = np.array([1.0, dx, dy])
                M += wt[..., None, None] * np.outer(phi, phi)
                rhs += (wt * r_p[sl])[..., None] * phi
                weights.append((sl, phi, wt))
        den = M[..., 0, 0]
        M[..., 1, 1] += ridge * den
        M[..., 2, 2] += ridge * den
        a = np.linalg.solve(M, np.broadcast_to(np.array([1.0, 0, 0]), (H, W, 3))[..., None])[..., 0]
        g = (a * rhs).sum(-1)
        var = np.zeros((H, W))
        for sl, phi, wt in weights:
            ell = wt * (a @ phi)
            var += ell * ell * v_p[sl]
        out.append((((g - lum_r) ** 2) / d, var / d, 1.0 - den / np.maximum(full, 1e-300)))
    return out


def main():
    ap = cli.parser(__doc__)
    cli.add(ap, "scenes", "seeds", seeds=4)
    ap.add_argument("--spp", type=int, default=128)
    ap.add_argument("--time", type=float, default=None, help="render each seed for this many seconds instead of --spp")
    cli.add(ap, "first-seed", "threads", "mask-spp", "set", "binary", "label", "scale", set=["min_spp=32"])
    ap.add_argument("--no-extra", action="store_true", help="skip the isotropic, anisotropic and across-region oracles (slow at --scale 1)")
    cli.add(ap, "out")
    args = ap.parse_args()
    params = cli.params(args.set)
    os.makedirs(args.out, exist_ok=True)
    log = cli.log
    with tempfile.TemporaryDirectory(prefix="covtrace-levels-") as tmp:
        binary = decompose.private_binary(args.binary, tmp)
        commit = decompose.head_commit()
        path = os.path.join(args.out, "gather_levels.json")
        results = json.load(open(path)) if os.path.isfile(path) else {}
        entry = {"commit": commit, "params": params, "seeds": args.seeds, "spp": args.spp, "time_s": args.time,
                 "scale": args.scale,
                 "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "load_average": os.getloadavg(), "scenes": {}}
        for name in args.scenes.split(","):
            cfg, src, width, height, ct = decompose.scaled_resolution(name, binary, args.threads, args.scale, log)
            r, r_var = decompose.reference_with_noise(cfg, src, ct, width, height, tmp, log)
            lab = decompose.masks(name, src, ct, tmp, r, args.mask_spp, log)
            names = decompose.REGIONS[name]
            scene = decompose.variant(src, "adaptive", tmp, params)
            gathered, boxed, levels, spec, regions, spp_seen = [], [], [], [], [], []
            for s in range(args.first_seed, args.first_seed + args.seeds):
                exr = os.path.join(tmp, "ad.exr")
                if args.time:
                    st = ct.render(scene, exr, seed=s, seconds=args.time)
                    log("  seed %d: %.1f s, mean spp %s" % (s, st.get("seconds", 0), st.get("spp")))
                    if st.get("spp") is not None:
                        spp_seen.append(float(st["spp"]))
                else:
                    ct.render(scene, exr, seed=s, spp=args.spp)
                e = run.read_exr(exr)
                gathered.append(e["rgb"])
                boxed.append(np.concatenate([e["box.R"], e["box.G"], e["box.B"]], axis=2))
                levels.append(np.rint(e["level"][..., 0]).astype(int))
                spec.append(np.stack([e["filter.xx"][..., 0], e["filter.xy"][..., 0], e["filter.yy"][..., 0]], axis=2).astype(np.float64))
                regions.append(np.rint(e["region"][..., 0]).astype(np.int64) if "region" in e else np.zeros(levels[-1].shape, np.int64))
            sc = {}
            res = {}
            for mname, imgs in (("adaptive", gathered), ("box", boxed)):
                b, v, _ = decompose.decompose(imgs, r, r_var)
                res[mname] = decompose.table(b, v, lab, names)
            L = np.stack(levels)
            pairs = [(a, b) for a in range(len(levels)) for b in range(a + 1, len(levels))]
            switch = np.mean([(L[a] != L[b]) for a, b in pairs], axis=0) if pairs else np.zeros(L.shape[1:])
            # Model: box variance per pixel over the seeds (luminance), the filter of seed 1 (the seeds' filters
            # differ by the covariance paths' noise), its region labels.
            bl = np.stack([run.luminance(x) for x in boxed])
            vbox = bl.var(axis=0, ddof=1)
            S, region = spec[0], regions[0]
            lv = np.arange(-4, 5) / 2.0  # log4 of the spectrum scale
            errs, own = model_errors(S, 4.0 ** lv, region, r, vbox, MAX_R)
            tot = np.stack([b + v for b, v in errs] + [own])  # K+1 × H × W (last: own mean)
            sig = np.array([0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0])
            iso = np.zeros_like(S)
            iso_errs = []
            for sg in ([] if args.no_extra else sig):
                k = 1 / (4 * np.pi ** 2 * sg * sg)
                iso[..., 0], iso[..., 1], iso[..., 2] = k, 0.0, k
                e1, _ = model_errors(iso, [1.0], region, r, vbox, MAX_R)
                iso_errs.append(e1[0][0] + e1[0][1])
            iso_tot = np.stack(iso_errs + [own])
            idx = {l: i for i, l in enumerate(lv)}
            # Per seed, the model at its accepted level (0, 1, 2 → scale 1, 4, 16; 3 → own mean).
            chosen = np.mean([np.choose(np.where(Ls == 3, 0, Ls + 1), [own, tot[idx[0.0]], tot[idx[1.0]], tot[idx[2.0]]]) for Ls in L], axis=0)
            best = tot.min(axis=0)
            # Oracles over the levels the gather has ({0, 1, 2, own}) and with half steps (0 … 2 by 1/2, own).
            sub_best = lambda ls: np.stack([tot[idx[l]] for l in ls] + [own]).min(axis=0)
            best_int = sub_best([0.0, 1.0, 2.0])
            best_half = sub_best([0.0, 0.5, 1.0, 1.5, 2.0])
            # Wider than the analysis's filter: one level (spectrum / 4), and with half steps from there.
            best_wide1 = sub_best([-1.0, 0.0, 1.0, 2.0])
            best_wide1_half = sub_best([-1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0])
            best_wide2 = sub_best([-2.0, -1.0, 0.0, 1.0, 2.0])
            # Anisotropic Gaussians at 4 orientations (σ along, σ across, pixels), the best per pixel.
            an_errs = []
            for (sa, sb) in ([] if args.no_extra else [(1.0, 0.35), (2.0, 0.5), (2.8, 0.7), (4.0, 1.0), (2.8, 1.4), (4.0, 2.0)]):
                for ang in np.arange(4) * np.pi / 4:
                    c, s_ = np.cos(ang), np.sin(ang)
                    # primal covariance R diag(sa², sb²) Rᵀ; spectrum = (4π² primal)^-1
                    P = np.array([[c * c * sa * sa + s_ * s_ * sb * sb, c * s_ * (sa * sa - sb * sb)],
                                  [c * s_ * (sa * sa - sb * sb), s_ * s_ * sa * sa + c * c * sb * sb]])
                    Sp = np.linalg.inv(4 * np.pi ** 2 * P)
                    an = np.zeros_like(S)
                    an[..., 0], an[..., 1], an[..., 2] = Sp[0, 0], Sp[0, 1], Sp[1, 1]
                    e1, _ = model_errors(an, [1.0], region, r, vbox, MAX_R)
                    an_errs.append(e1[0][0] + e1[0][1])
            # Excess of the chosen level over the oracle among {0, 1, 2, own}, split by whether the chosen level
            # was wider (bias) or narrower (variance) than the oracle's, per seed.
            opts = np.stack([tot[idx[0.0]], tot[idx[1.0]], tot[idx[2.0]], own])
            o_l = opts.argmin(axis=0)
            wider = np.mean([np.where(Ls < o_l, opts[Ls, np.arange(Ls.shape[0])[:, None], np.arange(Ls.shape[1])] - best_int, 0) for Ls in L], axis=0)
            narrower = np.mean([np.where(Ls > o_l, opts[Ls, np.arange(Ls.shape[0])[:, None], np.arange(Ls.shape[1])] - best_int, 0) for Ls in L], axis=0)
            # Attribution of the chosen levels' bias²: pixels whose footprint is truncated (border or region: > 10 %
            # of the kernel's weight removed) vs not, and what a local linear fit at the same levels would give.
            lin = model_linear(S, [1.0, 4.0, 16.0], region, r, vbox, MAX_R)
            at = lambda Ls, k, own_v: np.choose(np.where(Ls == 3, 0, Ls + 1), [own_v] + [errs[idx[l]][k] for l in (0.0, 1.0, 2.0)])
            ch_b = np.mean([at(Ls, 0, np.zeros_like(own)) for Ls in L], axis=0)
            ch_v = np.mean([at(Ls, 1, own) for Ls in L], axis=0)
            lat = lambda Ls, k, own_v: np.choose(np.where(Ls == 3, 0, Ls + 1), [own_v] + [x[k] for x in lin])
            li_b = np.mean([lat(Ls, 0, np.zeros_like(own)) for Ls in L], axis=0)
            li_v = np.mean([lat(Ls, 1, own) for Ls in L], axis=0)
            trunc = np.mean([lat(Ls, 2, np.zeros_like(own)) for Ls in L], axis=0) > 0.1
            lin_tot = np.stack([b + v for b, v, _ in lin] + [own])
            lin_best = np.minimum(lin_tot.min(axis=0), best_int)
            # Variance the level choice's randomness adds: per seed the model's signed bias at its accepted level, with
            # seed 1's filter (level switches only) and with each seed's own filter and regions (switches and the
            # covariance analysis's noise); its spread over the seeds is variance the model's Σ w² v misses.
            def signed_at(Sf, reg, Ls):
                sb = model_errors(Sf, [1.0, 4.0, 16.0], reg, r, vbox, MAX_R, signed=True)[0]
                return np.choose(np.where(Ls == 3, 0, Ls + 1), [np.zeros_like(own)] + [x[2] for x in sb])
            sw1 = np.stack([signed_at(S, region, Ls) for Ls in L]).var(axis=0, ddof=1) if len(L) > 1 else np.zeros_like(own)
            swf = np.stack([signed_at(spec[k], regions[k], L[k]) for k in range(len(L))]).var(axis=0, ddof=1) if len(L) > 1 else np.zeros_like(own)
            # Mixed pixels are regions of their own; what would a gather across regions give them (the best
            # isotropic or own-shape filter over all neighbours)?
            one = np.zeros_like(region)
            open_errs = [] if args.no_extra else [sum(model_errors(S, [4.0 ** l], one, r, vbox, MAX_R)[0][0]) for l in lv]
            open_best = np.stack(open_errs + [own]).min(axis=0)
            an_best = np.stack(an_errs + iso_errs + [own]).min(axis=0)
            best_l = np.concatenate([lv, [9.0]])[tot.argmin(axis=0)]
            iso_best = iso_tot.min(axis=0)
            iso_best_s = np.concatenate([sig, [0.0]])[iso_tot.argmin(axis=0)]
            maj0, min0 = primal_axes(S[..., 0], S[..., 1], S[..., 2])
            n = lab.size
            for k, rn in enumerate(names):
                sel = lab == k
                if not sel.any():
                    continue
                lvl = L[:, sel]
                acc_scale = np.where(lvl == 3, np.nan, 2.0 ** -np.minimum(lvl, 2))
                sc[rn] = {
                    "pixels": int(sel.sum()),
                    "adaptive": [res["adaptive"][rn]["bias2"], res["adaptive"][rn]["variance"]],
                    "box": [res["box"][rn]["bias2"], res["box"][rn]["variance"]],
                    "level_shares": [float((lvl == l).mean()) for l in range(4)],
                    "switch_rate": float(switch[sel].mean()),
                    "filter0_std_major_minor": [float(np.median(maj0[sel])), float(np.median(min0[sel]))],
                    "accepted_std_major_minor": [float(np.nanmedian(maj0[sel] * acc_scale)) if np.isfinite(acc_scale).any() else None,
                                                 float(np.nanmedian(min0[sel] * acc_scale)) if np.isfinite(acc_scale).any() else None],
                    "model_chosen": float(chosen[sel].sum() / n),
                    "model_level0": float(tot[idx[0.0]][sel].sum() / n),
                    "model_own": float(own[sel].sum() / n),
                    "model_oracle": float(best[sel].sum() / n),
                    "model_oracle_levels_012": float(best_int[sel].sum() / n),
                    "model_oracle_half_levels": float(best_half[sel].sum() / n),
                    "model_oracle_wide1": float(best_wide1[sel].sum() / n),
                    "model_oracle_wide1_half": float(best_wide1_half[sel].sum() / n),
                    "model_oracle_wide2": float(best_wide2[sel].sum() / n),
                    "model_aniso_oracle": float(an_best[sel].sum() / n),
                    "excess_wider": float(wider[sel].sum() / n),
                    "excess_narrower": float(narrower[sel].sum() / n),
                    "model_oracle_across_regions": float(open_best[sel].sum() / n),
                    "oracle_level_shares": {str(l): float((best_l[sel] == l).mean()) for l in list(lv) + [9.0]},
                    "model_iso_oracle": float(iso_best[sel].sum() / n),
                    "iso_oracle_sigma_median": float(np.median(iso_best_s[sel])),
                    "truncated_share": float(trunc[sel].mean()),
                    "chosen_bias2_variance": [float(ch_b[sel].sum() / n), float(ch_v[sel].sum() / n)],
                    "chosen_bias2_truncated": float(ch_b[sel & trunc].sum() / n),
                    "linear_bias2_variance": [float(li_b[sel].sum() / n), float(li_v[sel].sum() / n)],
                    "linear_bias2_truncated": float(li_b[sel & trunc].sum() / n),
                    "linear_variance_truncated": float(li_v[sel & trunc].sum() / n),
                    "chosen_variance_truncated": float(ch_v[sel & trunc].sum() / n),
                    "model_oracle_with_linear": float(lin_best[sel].sum() / n),
                    "level_switch_variance": float(sw1[sel].sum() / n),
                    "level_and_filter_variance": float(swf[sel].sum() / n),
                }
            tot_row = {"adaptive": res["adaptive"]["total"], "box": res["box"]["total"], "model_chosen": float(chosen.mean()),
                       "model_level0": float(tot[idx[0.0]].mean()), "model_own": float(own.mean()), "model_oracle": float(best.mean()),
                       "model_oracle_levels_012": float(best_int.mean()), "model_oracle_half_levels": float(best_half.mean()),
                       "model_oracle_wide1": float(best_wide1.mean()), "model_oracle_wide1_half": float(best_wide1_half.mean()),
                       "model_oracle_wide2": float(best_wide2.mean()), "level_switch_variance": float(sw1.mean()),
                       "level_and_filter_variance": float(swf.mean()), "mean_spp": float(np.mean(spp_seen)) if spp_seen else None,
                       "model_aniso_oracle": float(an_best.mean()),
                       "model_iso_oracle": float(iso_best.mean()), "switch_rate": float(switch.mean())}
            entry["scenes"][name] = {"total": tot_row, "regions": sc}
            log("  total: adaptive %.3g (b² %.2g v %.2g), box %.3g | model: chosen %.3g, level0 %.3g, own %.3g, oracle %.3g, iso oracle %.3g; switch %.2f" % (
                tot_row["adaptive"]["rel_mse"], tot_row["adaptive"]["bias2"], tot_row["adaptive"]["variance"], tot_row["box"]["rel_mse"],
                tot_row["model_chosen"], tot_row["model_level0"], tot_row["model_own"], tot_row["model_oracle"], tot_row["model_iso_oracle"],
                tot_row["switch_rate"]))
            log("  oracles: levels 0/1/2/own %.3g, half levels %.3g, -1/0/1/2/own %.3g, -1..2 by 1/2 %.3g, -2/-1/0/1/2 %.3g, all %.3g, aniso 4 orientations %.3g" % (
                tot_row["model_oracle_levels_012"], tot_row["model_oracle_half_levels"], tot_row["model_oracle_wide1"],
                tot_row["model_oracle_wide1_half"], tot_row["model_oracle_wide2"], tot_row["model_oracle"], tot_row["model_aniso_oracle"]))
            log("  variance the model misses: level switches %.3g, switches and the seeds' filters %.3g" % (
                tot_row["level_switch_variance"], tot_row["level_and_filter_variance"]))
            for rn, t in sc.items():
                log("  %-10s level switches %.2g, with filters %.2g" % (rn, t["level_switch_variance"], t["level_and_filter_variance"]))
            for rn, t in sc.items():
                log("  %-10s chosen %.2g | oracle 012 %.2g half %.2g wide1 %.2g wide1 half %.2g wide2 %.2g all %.2g | excess: chosen wider %.2g, narrower %.2g" % (
                    rn, t["model_chosen"], t["model_oracle_levels_012"], t["model_oracle_half_levels"], t["model_oracle_wide1"],
                    t["model_oracle_wide1_half"], t["model_oracle_wide2"], t["model_oracle"], t["excess_wider"], t["excess_narrower"]))
            for rn, t in sc.items():
                log("  %-10s oracle 012 %.2g half %.2g aniso %.2g across regions %.2g | excess over oracle 012: chosen wider %.2g, narrower %.2g" % (
                    rn, t["model_oracle_levels_012"], t["model_oracle_half_levels"], t["model_aniso_oracle"], t["model_oracle_across_regions"],
                    t["excess_wider"], t["excess_narrower"]))
            for rn, t in sc.items():
                log("  %-10s truncated %.2f | chosen b² %.2g (truncated %.2g) v %.2g (truncated %.2g) | linear b² %.2g (truncated %.2g) v %.2g (truncated %.2g) | oracle 012 %.2g, with linear %.2g" % (
                    rn, t["truncated_share"], t["chosen_bias2_variance"][0], t["chosen_bias2_truncated"], t["chosen_bias2_variance"][1],
                    t["chosen_variance_truncated"], t["linear_bias2_variance"][0], t["linear_bias2_truncated"], t["linear_bias2_variance"][1],
                    t["linear_variance_truncated"], t["model_oracle_levels_012"], t["model_oracle_with_linear"]))
            for rn, t in sc.items():
                ol = t["oracle_level_shares"]
                log("  %-10s px %5d ad %.2g/%.2g box %.2g | levels %s switch %.2f | σ0 %.2f/%.2f acc %s | model chosen %.2g lvl0 %.2g own %.2g oracle %.2g iso %.2g (σ %.2f) | oracle l: %s" % (
                    rn, t["pixels"], t["adaptive"][0], t["adaptive"][1], t["box"][1], "/".join("%.2f" % x for x in t["level_shares"]),
                    t["switch_rate"], t["filter0_std_major_minor"][0], t["filter0_std_major_minor"][1],
                    "/".join("%.2f" % x for x in t["accepted_std_major_minor"] if x is not None), t["model_chosen"], t["model_level0"],
                    t["model_own"], t["model_oracle"], t["model_iso_oracle"], t["iso_oracle_sigma_median"],
                    " ".join("%s:%.2f" % (k, v) for k, v in ol.items() if v > 0.02)))
        results[args.label] = entry
        with open(path, "w") as f:
            json.dump(results, f, indent=1)
        log("wrote " + path)


if __name__ == "__main__":
    main()
