#!/usr/bin/env python3
"""Where the helicopter's rotor and body error comes from, per pixel (issue 6, session 14).

Renders `covariance_adaptive --spp S` (uniform counts: min_spp = max_spp = S, diagnostic AOVs) for N seeds at the
scene's own resolution (or --scale), and against run.py's cached reference (its noise subtracted, as decompose.py):

  * measured per pixel: bias² and variance of the gathered value (relative, ÷ r² + 0.01, mean over RGB) and the
    variance of the box filter (the pixel's own mean) of the same samples; the chosen level; the analysis's
    filter (`filter.*`: its spectrum covariance, cycles²/px²);
  * an oracle of the gather on the reference: each pixel's gather (eq. 5.8, linear fit, its region only, its
    level-0 kernel narrowed 4^l, pixel centres) applied to the noiseless reference gives the bias b_l a level
    would have, and to the box renders' variance the variance it would have (Σ ℓ² v); so per pixel the level
    the oracle would choose, the error at the chosen level, and where that bias sits along the reference's local
    gradient (structure tensor) against across it;
  * the filter's primal deviation along and across the reference's gradient direction.

Writes <out>/rotor.json and <out>/rotor_maps.npz (per pixel maps, to be read by --report without rendering).
Usage: .venv/bin/python bench/regions/rotor.py [--spp 256] [--seeds 3] [--binary B] [--out DIR] [--label L]
       [--set NAME=VALUE ...] [--report NPZ]
"""
import argparse
import json
import os
import sys
import tempfile
import xml.etree.ElementTree as ET

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
EQ = os.path.join(HERE, "..", "equal_time")
sys.path.insert(0, EQ)
import decompose  # noqa: E402
import run  # noqa: E402

LEVELS = 4  # 0, 1, 2 (filters), 3 (the pixel's own mean)
RADIUS = 8.0  # max_filter_radius (px)


def render_all(args, tmp, log, extra=()):
    """Per seed the gathered and box images, level, filter, region and spp maps (and the single-channel AOVs `extra`)."""
    cfg, src, width, height, ct = decompose.scaled_resolution("helicopter", args.binary, args.threads, args.scale, log)
    r, r_var = decompose.reference_with_noise(cfg, src, ct, width, height, tmp, log)
    lab = decompose.masks("helicopter", src, ct, tmp, r, args.mask_spp, log)
    params = dict(s.split("=", 1) for s in args.set)
    params.setdefault("min_spp", str(args.spp))
    params.setdefault("max_spp", str(args.spp))
    scene = decompose.variant(src, "adaptive", tmp, params)
    out = {k: [] for k in ("gathered", "boxed", "level", "fxx", "fxy", "fyy", "region", "spp") + tuple(extra)}
    for s in range(1, args.seeds + 1):
        exr = os.path.join(tmp, "ad.exr")
        st = ct.render(scene, exr, seed=s, spp=args.spp)
        e = run.read_exr(exr)
        out["gathered"].append(e["rgb"])
        out["boxed"].append(np.concatenate([e["box.R"], e["box.G"], e["box.B"]], axis=2))
        out["level"].append(e["level"][..., 0])
        out["fxx"].append(e["filter.xx"][..., 0])
        out["fxy"].append(e["filter.xy"][..., 0])
        out["fyy"].append(e["filter.yy"][..., 0])
        out["region"].append(e["region"][..., 0])
        out["spp"].append(e["spp"][..., 0])
        for k in extra:
            out[k].append(e[k][..., 0])
        log("  seed %d: %.1f s, mean spp %.1f" % (s, st["wall_seconds"], out["spp"][-1].mean()))
    maps = {k: np.stack(v) for k, v in out.items()}
    maps.update(ref=r, ref_var=r_var, lab=lab, behind=behind_ids(src, ct, tmp, args.mask_spp))
    return maps


def behind_ids(src, ct, tmp, k):
    """Shape index per pixel and render (k renders of 1 spp) of the scene without its rotor: what the rotor hides.
    Without the rotor the file order is body 0, skids 1, floor 2, wall 3, light 4."""
    tree = ET.parse(decompose.variant(src, "mask", tmp, {}))
    root = tree.getroot()
    root.remove([e for e in root if e.tag == "shape"][2])
    d = os.path.join(tmp, "norotor_mask.xml")
    tree.write(d)
    return ct.shape_ids(d, tmp, k, first_seed=60000)


def boundary_distance(labels):
    """Chessboard distance (px) to the nearest pixel with an 8-neighbour of another label."""
    from scipy.ndimage import distance_transform_cdt

    b = np.zeros(labels.shape, bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            b |= np.roll(np.roll(labels, dy, 0), dx, 1) != labels
    return distance_transform_cdt(~b, metric="chessboard")


def primal(fxx, fxy, fyy):
    """Primal covariance (px²) of the Gaussian filter whose spectrum covariance is (fxx, fxy, fyy): (4π²Σ)⁻¹."""
    s = 4 * np.pi ** 2
    det = (fxx * fyy - fxy * fxy) * s * s
    det = np.where(det > 0, det, np.nan)
    return fyy * s / det, -fxy * s / det, fxx * s / det


WEIGHT_MOMENTS = ("w", "dx", "dy", "xx", "xy", "yy")
VARIANCE_MOMENTS = ("v0", "v1x", "v1y", "v2xx", "v2xy", "v2yy")


def add_offset_moments(acc, keys, wt, dx, dy):
    """Adds wt·(1, dx, dy, dx², dx·dy, dy²) of one neighbour at offset (dx, dy) to acc's entries `keys`."""
    k1, kx, ky, kxx, kxy, kyy = keys
    acc[k1] += wt
    acc[kx] += wt * dx
    acc[ky] += wt * dy
    acc[kxx] += wt * dx * dx
    acc[kxy] += wt * dx * dy
    acc[kyy] += wt * dy * dy


def add_moments(acc, wm, wmx, wmy, wt, dx, dy, m):
    """Adds one neighbour (offset dx, dy, means m, weights wt) to the gather's weight moments and weighted sums."""
    add_offset_moments(acc, WEIGHT_MOMENTS, wt, dx, dy)
    wm += wt[..., None] * m
    wmx += (wt * dx)[..., None] * m
    wmy += (wt * dy)[..., None] * m


def linear_fit_weights(acc, inv):
    """The linear fit's value at the pixel centre as u0·Σw m + u1·Σw dx m + u2·Σw dy m (the gather's plane, a
    pseudo-inverse over directions spread ≥ 0.25 px², MIN_SPREAD), from the weight moments `acc` and 1 / Σw."""
    mx, my = acc["dx"] * inv, acc["dy"] * inv
    cxx, cxy, cyy = acc["xx"] * inv - mx * mx, acc["xy"] * inv - mx * my, acc["yy"] * inv - my * my
    C = np.stack([np.stack([cxx, cxy], -1), np.stack([cxy, cyy], -1)], -2)
    l, ev = np.linalg.eigh(C)
    db = np.stack([mx, my], -1)
    g = np.zeros(db.shape)
    for k in range(2):
        ek = ev[..., :, k]
        ok = l[..., k] >= 0.25
        p = np.where(ok, (ek * db).sum(-1) / np.where(ok, l[..., k], 1.0), 0.0)
        g += p[..., None] * ek
    return (1 + (g * db).sum(-1)) * inv, -g[..., 0] * inv, -g[..., 1] * inv


def oracle_gather(img, var, fxx, fxy, fyy, region, level, fit="linear"):
    """Per pixel, the linear-fit (or `fit="constant"`) gather (eq. 5.8 weights, own region) of `img` (H×W×3) at `level`
    (kernel spectrum × 4^level) and its variance from per-pixel variances `var` (H×W); level 3: the pixel itself."""
    h, w = region.shape
    if level >= 3:
        return img.copy(), var.copy()
    sc = 4.0 ** level
    q = 2 * np.pi ** 2  # kernel exp(−2π² dᵀ Σ d) for spectrum covariance Σ
    R = int(RADIUS)
    acc = {k: np.zeros((h, w)) for k in WEIGHT_MOMENTS + VARIANCE_MOMENTS}
    wm = np.zeros((h, w, 3))
    wmx = np.zeros((h, w, 3))
    wmy = np.zeros((h, w, 3))
    pad_img = np.pad(img, ((R, R), (R, R), (0, 0)), mode="constant")
    pad_var = np.pad(var, R, mode="constant")
    pad_reg = np.pad(region, R, mode="constant", constant_values=-1)
    for dy in range(-R, R + 1):
        for dx in range(-R, R + 1):
            if dx * dx + dy * dy > RADIUS * RADIUS:
                continue
            e = sc * q * (fxx * dx * dx + 2 * fxy * dx * dy + fyy * dy * dy)
            wt = np.exp(-e)
            same = pad_reg[R + dy:R + dy + h, R + dx:R + dx + w] == region
            if not (dx == 0 and dy == 0):
                wt = wt * same
            m = pad_img[R + dy:R + dy + h, R + dx:R + dx + w]
            v = pad_var[R + dy:R + dy + h, R + dx:R + dx + w]
            add_moments(acc, wm, wmx, wmy, wt, dx, dy, m)
            add_offset_moments(acc, VARIANCE_MOMENTS, wt * wt * v, dx, dy)
    W = acc["w"]
    inv = 1.0 / W
    if fit == "constant":
        return wm * inv[..., None], acc["v0"] * inv * inv
    u0, u1, u2 = linear_fit_weights(acc, inv)
    lin = u0[..., None] * wm + u1[..., None] * wmx + u2[..., None] * wmy
    lin_var = (u0 * u0 * acc["v0"] + 2 * u0 * (u1 * acc["v1x"] + u2 * acc["v1y"]) + u1 * u1 * acc["v2xx"]
               + 2 * u1 * u2 * acc["v2xy"] + u2 * u2 * acc["v2yy"])
    const = wm * inv[..., None]
    const_var = acc["v0"] * inv * inv
    bad = ~np.isfinite(lin).all(-1) | (lin < 0).any(-1) | (lin_var > 5 * const_var)  # (the glint guard, simplified)
    out = np.where(bad[..., None], const, lin)
    ov = np.where(bad, const_var, lin_var)
    return out, ov


def structure(ref):
    """Gradient direction of the reference's luminance (structure tensor, Gaussian σ 1.5 px): unit vectors (gx, gy)
    of the dominant gradient and the coherence."""
    L = np.log(run.luminance(ref) + 1e-3)
    gy, gx = np.gradient(L)
    from scipy.ndimage import gaussian_filter

    jxx, jxy, jyy = (gaussian_filter(a, 1.5) for a in (gx * gx, gx * gy, gy * gy))
    ang = 0.5 * np.arctan2(2 * jxy, jxx - jyy)
    tr = jxx + jyy
    coh = np.sqrt((jxx - jyy) ** 2 + 4 * jxy ** 2) / np.maximum(tr, 1e-12)
    return np.cos(ang), np.sin(ang), coh, tr


def analyse(maps, log):
    r, r_var, lab = maps["ref"], maps["ref_var"], maps["lab"]
    names = decompose.REGIONS["helicopter"]
    d = r * r + run.REL_EPS
    n = maps["gathered"].shape[0]
    g, bx = maps["gathered"], maps["boxed"]
    mg = g.mean(0)
    vg = g.var(0, ddof=1)
    bias2 = (((mg - r) ** 2 - vg / n - r_var) / d).mean(-1)
    var = (vg / d).mean(-1)
    signed = ((mg - r) / np.sqrt(d)).mean(-1)
    vbox = bx.var(0, ddof=1)  # per-pixel variance of the own mean (RGB)
    vbox_rel = (vbox / d).mean(-1)
    level = maps["level"].mean(0)
    region = maps["region"][0]
    # The analysis's filter differs by seed (its covariance paths are seeded): the oracle uses the seeds' mean.
    fxx, fxy, fyy = (maps[k].mean(0) for k in ("fxx", "fxy", "fyy"))
    res = {"image": {"bias2": float(bias2.mean()), "variance": float(var.mean())}}
    # Oracle levels on the reference.
    ob, ov = [], []
    for l in range(LEVELS):
        o, v = oracle_gather(r, vbox.mean(-1), fxx, fxy, fyy, region, l)
        ob.append((((o - r) ** 2) / d).mean(-1))
        ov.append(v / d.mean(-1))
    ob, ov = np.stack(ob), np.stack(ov)
    oerr = ob + ov
    obest = oerr.argmin(0)
    lvl_int = np.clip(np.rint(level).astype(int), 0, 3)
    at_chosen_b = np.take_along_axis(ob, lvl_int[None], 0)[0]
    at_chosen_v = np.take_along_axis(ov, lvl_int[None], 0)[0]
    gx, gy, coh, gtr = structure(r)
    pxx, pxy, pyy = primal(fxx, fxy, fyy)
    along = np.sqrt(np.maximum(pxx * gx * gx + 2 * pxy * gx * gy + pyy * gy * gy, 0))  # filter σ along the gradient
    across = np.sqrt(np.maximum(pxx * gy * gy - 2 * pxy * gx * gy + pyy * gx * gx, 0))  # along the edge
    N = lab.size
    for k, name in enumerate(names):
        sel = lab == k
        if not sel.any():
            continue
        e = {"pixels": int(sel.sum()),
             "bias2": float(bias2[sel].sum() / N), "variance": float(var[sel].sum() / N),
             "box_variance": float(vbox_rel[sel].sum() / N),
             "mean_signed_bias": float(signed[sel].mean()),
             "level_mean": float(level[sel].mean()),
             "level_fractions": [float((lvl_int[sel] == j).mean()) for j in range(4)],
             "oracle_level_fractions": [float((obest[sel] == j).mean()) for j in range(4)],
             "oracle_bias2_per_level": [float(ob[j][sel].sum() / N) for j in range(4)],
             "oracle_var_per_level": [float(ov[j][sel].sum() / N) for j in range(4)],
             "oracle_at_chosen": [float(at_chosen_b[sel].sum() / N), float(at_chosen_v[sel].sum() / N)],
             "oracle_best": float(oerr.min(0)[sel].sum() / N),
             "corr_bias2_oracle_chosen": float(np.corrcoef(bias2[sel], at_chosen_b[sel])[0, 1]),
             "filter_sigma_along_gradient_median": float(np.nanmedian(along[sel])),
             "filter_sigma_along_edge_median": float(np.nanmedian(across[sel])),
             }
        res[name] = e
        log("%-10s px %5d bias² %.3g var %.3g (box var %.3g) signed %.3g | level %.2f fr %s | oracle fr %s | oracle b²/v per "
            "level %s | at chosen b² %.3g v %.3g | best %.3g | corr(b², oracle b²) %.2f | σ along grad %.2f, along edge %.2f" % (
                name, e["pixels"], e["bias2"], e["variance"], e["box_variance"], e["mean_signed_bias"], e["level_mean"],
                fmt(e["level_fractions"]), fmt(e["oracle_level_fractions"]),
                " ".join("%.2g/%.2g" % (a, b) for a, b in zip(e["oracle_bias2_per_level"], e["oracle_var_per_level"])),
                e["oracle_at_chosen"][0], e["oracle_at_chosen"][1], e["oracle_best"], e["corr_bias2_oracle_chosen"],
                e["filter_sigma_along_gradient_median"], e["filter_sigma_along_edge_median"]))
    # Where the error sits: by distance to the gather's region boundaries, and (rotor) to the body's silhouette behind
    # the rotor (the scene without it: body or skids in most of a pixel's renders against not).
    dist = boundary_distance(region)
    body = np.isin(maps["behind"], [0, 1]).mean(0) > 0.5
    sil = boundary_distance(body.astype(int))
    for k, name in enumerate(names):
        sel = lab == k
        if not sel.any():
            continue
        rows = []
        for what, dmap, bands in (("region boundary", dist, [(0, 0), (1, 1), (2, 2), (3, 4), (5, 999)]), ("body silhouette behind", sil, [(0, 0), (1, 1), (2, 2), (3, 999)])):
            for lo, hi in bands:
                q = sel & (dmap >= lo) & (dmap <= hi)
                rows.append({"to": what, "from": lo, "to_px": hi, "pixels": int(q.sum()), "bias2": float(bias2[q].sum() / N),
                             "variance": float(var[q].sum() / N), "box_variance": float(vbox_rel[q].sum() / N),
                             "level": float(level[q].mean()) if q.any() else 0.0})
        res[name]["by_distance"] = rows
        log("  %s by distance: " % name + "; ".join("%s %d-%d px: %d px b² %.3g v %.3g" % (r_["to"], r_["from"], r_["to_px"], r_["pixels"], r_["bias2"], r_["variance"]) for r_ in rows))
    # The boundary rows: the linear fit against the constant one (oracle, chosen levels) and the oracle's best level.
    for fit in ("linear", "constant"):
        fb, fv = [], []
        for l in range(LEVELS):
            o, v = oracle_gather(r, vbox.mean(-1), fxx, fxy, fyy, region, l, fit)
            fb.append((((o - r) ** 2) / d).mean(-1))
            fv.append(v / d.mean(-1))
        fb, fv = np.stack(fb), np.stack(fv)
        cb, cv = np.take_along_axis(fb, lvl_int[None], 0)[0], np.take_along_axis(fv, lvl_int[None], 0)[0]
        best = (fb + fv).min(0)
        for k, name in enumerate(names[:2]):
            for band, q in (("0", (lab == k) & (dist == 0)), ("1", (lab == k) & (dist == 1)), (">=2", (lab == k) & (dist >= 2))):
                e = {"pixels": int(q.sum()), "bias2": float(cb[q].sum() / N), "variance": float(cv[q].sum() / N), "best_level_error": float(best[q].sum() / N)}
                res[name].setdefault("oracle_fit_by_boundary_distance", {}).setdefault(fit, {})[band] = e
                log("  %s %s fit, %s px from a boundary: %d px, oracle b² %.3g v %.3g at the chosen levels, %.3g at the best" % (
                    name, fit, band, e["pixels"], e["bias2"], e["variance"], e["best_level_error"]))
    extra = dict(bias2=bias2, var=var, signed=signed, vbox_rel=vbox_rel, level=level, ob=ob, ov=ov, gx=gx, gy=gy, coh=coh,
                 gtr=gtr, along=along, across=across, fxx=fxx, fxy=fxy, fyy=fyy, region=region)
    return res, extra


def fmt(x):
    return "[" + " ".join("%.2f" % v for v in x) + "]"


def arguments(description):
    """The options of render_all and --report (rotor.py's and shadow.py's)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--spp", type=int, default=256)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--mask-spp", type=int, default=16)
    ap.add_argument("--binary", required=False)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--label", default="current")
    ap.add_argument("--out", default=HERE)
    ap.add_argument("--report", default=None, help="an npz of an earlier run: analyse it without rendering")
    return ap


def main():
    args = arguments(__doc__.split("\n")[0]).parse_args()
    log = lambda s: print(s, flush=True)
    if args.report:
        maps = dict(np.load(args.report))
    else:
        with tempfile.TemporaryDirectory(prefix="covtrace-rotor-") as tmp:
            args.binary = decompose.private_binary(args.binary, tmp)
            maps = render_all(args, tmp, log)
        np.savez_compressed(os.path.join(args.out, "rotor_%s_maps.npz" % args.label), **maps)
    res, extra = analyse(maps, log)
    np.savez_compressed(os.path.join(args.out, "rotor_%s_analysis.npz" % args.label), **extra)
    path = os.path.join(args.out, "rotor.json")
    allr = json.load(open(path)) if os.path.isfile(path) else {}
    allr[args.label] = dict(res, spp=args.spp, seeds=args.seeds, scale=args.scale, params=args.set, load_average=os.getloadavg())
    json.dump(allr, open(path, "w"), indent=1)
    log("wrote " + path)


if __name__ == "__main__":
    main()
