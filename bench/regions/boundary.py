#!/usr/bin/env python3
"""The gathers next to region boundaries (issue 6, session 15): what a cut kernel costs and what would mend it.

Reads rotor.py's maps (`rotor_<label>_maps.npz`: 256 uniform spp renders, the box renders, levels, filters, regions,
the reference) and runs an oracle of the gather (eq. 5.8 weights, linear fit, own region, pixel centres, as rotor.py's
`oracle_gather`) that also keeps each pixel's effective weights ℓ_q per level, so that per pixel and level step:

  * the exact variance of the step δ = g_l − g_{l+1} between two levels' gathers, Σ (ℓ_l − ℓ_{l+1})² v_q, against the
    level check's model of it (`STEP_VARIANCE` 0.45 · Var(g_{l+1}), exact for nested full Gaussians): where a cut
    kernel makes it larger the check reads noise as bias and narrows;
  * the fraction of the full kernel's weight inside the region (κ) and the variance reduction against the box;
  * variants of the boundary pixels' kernel, ranked by the oracle's bias² + variance at the chosen levels and at the
    per-pixel best level: stretched along the boundary's tangent to keep the full kernel's weight, and the chosen
    levels moved one step wider;
  * the isolated pixels (regions of one pixel, their own mean) gathered across regions at each level, and by a rule of
    least pooled error against the own mean (`gather_isolated`'s, with expected values).

Usage: .venv/bin/python bench/regions/boundary.py MAPS.npz [--json OUT]
"""
import argparse
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "equal_time"))
import decompose  # noqa: E402
import rotor  # noqa: E402
import run  # noqa: E402

R = int(rotor.RADIUS)
SHIFTS = [(dx, dy) for dy in range(-R, R + 1) for dx in range(-R, R + 1) if dx * dx + dy * dy <= rotor.RADIUS ** 2]
Q = 2 * np.pi ** 2  # kernel exp(−2π² dᵀ Σ d) for spectrum covariance Σ


def shifted(a, dx, dy, fill):
    h, w = a.shape[:2]
    pad = [(R, R), (R, R)] + [(0, 0)] * (a.ndim - 2)
    p = np.pad(a, pad, mode="constant", constant_values=fill)
    return p[R + dy:R + dy + h, R + dx:R + dx + w]


def fit(quad, region, img, var, stretch=None):
    """Per pixel the linear-fit gather of `img` with kernel exp(−dᵀ quad d) (quad: (qxx, qxy, qyy) maps) over its own
    region, its variance from `var`, the effective weights ℓ (one map per shift, float32), κ (the region's share of the
    full kernel's weight) and the full kernel's weight sum. `stretch`: (tx, ty, s) maps, the kernel's deviation along
    the unit tangent (tx, ty) multiplied by s."""
    qxx, qxy, qyy = quad
    if stretch is not None:
        tx, ty, s = stretch
        # q' = P q P with P = I + (1/s − 1) t tᵀ: the offset's component along t divided by s.
        a = 1.0 / s - 1.0
        p = [[1 + a * tx * tx, a * tx * ty], [a * tx * ty, 1 + a * ty * ty]]
        q = [[qxx, qxy], [qxy, qyy]]
        pq = [[p[i][0] * q[0][j] + p[i][1] * q[1][j] for j in range(2)] for i in range(2)]
        qq = [[pq[i][0] * p[0][j] + pq[i][1] * p[1][j] for j in range(2)] for i in range(2)]
        qxx, qxy, qyy = qq[0][0], qq[0][1], qq[1][1]
    h, w = region.shape
    acc = {k: np.zeros((h, w)) for k in rotor.WEIGHT_MOMENTS}
    full = np.zeros((h, w))
    wm = np.zeros((h, w, 3))
    wmx = np.zeros((h, w, 3))
    wmy = np.zeros((h, w, 3))
    wts = []
    for dx, dy in SHIFTS:
        wt = np.exp(-(qxx * dx * dx + 2 * qxy * dx * dy + qyy * dy * dy))
        inside = shifted(region, dx, dy, -1) >= 0
        full += wt * inside
        if not (dx == 0 and dy == 0):
            wt = wt * (shifted(region, dx, dy, -1) == region)
        m = shifted(img, dx, dy, 0.0)
        rotor.add_moments(acc, wm, wmx, wmy, wt, dx, dy, m)
        wts.append(wt)
    W = acc["w"]
    inv = 1.0 / W
    u0, u1, u2 = rotor.linear_fit_weights(acc, inv)
    lin = u0[..., None] * wm + u1[..., None] * wmx + u2[..., None] * wmy
    const = wm * inv[..., None]
    ells_lin = [wt * (u0 + u1 * dx + u2 * dy) for wt, (dx, dy) in zip(wts, SHIFTS)]
    lin_var = sum(e * e * shifted(var, dx, dy, 0.0) for e, (dx, dy) in zip(ells_lin, SHIFTS))
    const_var = sum((wt * inv) ** 2 * shifted(var, dx, dy, 0.0) for wt, (dx, dy) in zip(wts, SHIFTS))
    bad = ~np.isfinite(lin).all(-1) | (lin < 0).any(-1) | (lin_var > 5 * const_var)
    out = np.where(bad[..., None], const, lin)
    ov = np.where(bad, const_var, lin_var)
    ells = [np.where(bad, wt * inv, e).astype(np.float32) for wt, e in zip(wts, ells_lin)]
    return out, ov, ells, W / np.maximum(full, 1e-300), full


def tangent(region, quad):
    """Unit tangent of the region boundary per pixel: perpendicular to the mean offset of the kernel weight the region
    cuts away (its normal); (1, 0) where nothing is cut."""
    qxx, qxy, qyy = quad
    nx = np.zeros(region.shape)
    ny = np.zeros(region.shape)
    for dx, dy in SHIFTS:
        wt = np.exp(-(qxx * dx * dx + 2 * qxy * dx * dy + qyy * dy * dy))
        out = shifted(region, dx, dy, -1) != region
        nx += wt * out * dx
        ny += wt * out * dy
    n = np.hypot(nx, ny)
    ok = n > 0
    return np.where(ok, -ny / np.where(ok, n, 1), 1.0), np.where(ok, nx / np.where(ok, n, 1), 0.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("maps")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    m = dict(np.load(args.maps))
    r, r_var, lab = m["ref"], m["ref_var"], m["lab"]
    names = decompose.REGIONS["helicopter"]
    d = r * r + run.REL_EPS
    dl = d.mean(-1)
    N = lab.size
    g = m["gathered"]
    n = g.shape[0]
    bias2 = (((g.mean(0) - r) ** 2 - g.var(0, ddof=1) / n - r_var) / d).mean(-1)
    var_meas = (g.var(0, ddof=1) / d).mean(-1)
    vbox = m["boxed"].var(0, ddof=1).mean(-1)
    region = m["region"][0]
    level = m["level"].mean(0)
    lvl = np.clip(np.rint(level).astype(int), 0, 3)
    fxx, fxy, fyy = (m[k].mean(0) for k in ("fxx", "fxy", "fyy"))
    dist = rotor.boundary_distance(region)
    quad = lambda l: (4.0 ** l * Q * fxx, 4.0 ** l * Q * fxy, 4.0 ** l * Q * fyy)
    res = {}
    log = lambda s: print(s, flush=True)

    def bands(name, k):
        sel = lab == k
        return [("%s 0 px" % name, sel & (dist == 0)), ("%s 1 px" % name, sel & (dist == 1)), ("%s >=2 px" % name, sel & (dist >= 2))]

    groups = bands("rotor", 0) + bands("body", 1) + [("image", np.ones_like(lab, bool))]
    # Baseline oracle per level, with effective weights.
    base = [rotor_level(quad(l), region, r, vbox, l) for l in range(3)]
    kappa = base[0][3]
    ob = np.stack([(((b[0] - r) ** 2) / d).mean(-1) for b in base] + [np.zeros_like(dl)])
    ov = np.stack([b[1] / dl for b in base] + [vbox / dl])
    log("step variance: exact Var(δ_l) / Var(g_{l+1}) (the check assumes 0.45), median per group; κ; box/gather variance")
    for gname, q in groups:
        e = {"pixels": int(q.sum()), "kappa_median": float(np.median(kappa[q])),
             "measured_bias2": float(bias2[q].sum() / N), "measured_var": float(var_meas[q].sum() / N),
             "level_mean": float(level[q].mean())}
        for l in range(2):
            vd = sum((a.astype(np.float64) - b.astype(np.float64)) ** 2 * shifted(vbox, dx, dy, 0.0)
                     for a, b, (dx, dy) in zip(base[l][2], base[l + 1][2], SHIFTS))
            ratio = vd / np.maximum(base[l + 1][1], 1e-300)
            e["step_var_ratio_%d%d" % (l, l + 1)] = float(np.median(ratio[q]))
            e["step_var_ratio_%d%d_q90" % (l, l + 1)] = float(np.quantile(ratio[q], 0.9))
            e["var_ratio_%d%d" % (l, l + 1)] = float(np.median(base[l][1][q] / np.maximum(base[l + 1][1][q], 1e-300)))
        for l in range(3):
            e["box_over_gather_%d" % l] = float(vbox[q].sum() / base[l][1][q].sum())
        res[gname] = e
        log("  %-14s %5d px  κ %.2f  level %.2f  Var(δ01)/Var(g1) %.2f (q90 %.2f) Var(δ12)/Var(g2) %.2f (q90 %.2f)  Var(g0)/Var(g1) %.2f  box/g0 %.1f g1 %.1f g2 %.1f" % (
            gname, e["pixels"], e["kappa_median"], e["level_mean"], e["step_var_ratio_01"], e["step_var_ratio_01_q90"],
            e["step_var_ratio_12"], e["step_var_ratio_12_q90"], e["var_ratio_01"], e["box_over_gather_0"], e["box_over_gather_1"], e["box_over_gather_2"]))
    # Variants of the kernel: oracle error at the chosen levels and at the best level, per group.
    variants = {"as built": (ob, ov)}
    tx, ty = tangent(region, quad(0))
    for sname, smap in (("tangent stretch 1/κ", lambda k: 1.0 / np.clip(k, 0.25, 1.0)), ("tangent stretch 2", lambda k: np.where(k < 0.95, 2.0, 1.0))):
        vb, vv = [], []
        for l in range(3):
            kap = rotor_level(quad(l), region, r, vbox, l)[3]
            o, v, _, _, _ = fit(quad(l), region, r, vbox, stretch=(tx, ty, smap(kap)))
            vb.append((((o - r) ** 2) / d).mean(-1))
            vv.append(v / dl)
        variants[sname] = (np.stack(vb + [ob[3]]), np.stack(vv + [ov[3]]))
    # The chosen levels one step wider at boundary pixels (κ < 0.95).
    cut = kappa < 0.95
    variants["one level wider where cut"] = None
    log("kernel variants (oracle on the reference): bias² / variance at the chosen levels; best-level error")
    for vname, vals in variants.items():
        row = {}
        for gname, q in groups:
            if vals is None:
                l2 = np.where(cut, np.maximum(lvl - 1, 0), lvl)
                b = np.take_along_axis(ob, l2[None], 0)[0]
                v = np.take_along_axis(ov, l2[None], 0)[0]
                best = (ob + ov).min(0)
            else:
                vb, vv = vals
                b = np.take_along_axis(vb, lvl[None], 0)[0]
                v = np.take_along_axis(vv, lvl[None], 0)[0]
                best = (vb + vv).min(0)
            row[gname] = {"bias2": float(b[q].sum() / N), "variance": float(v[q].sum() / N), "best": float(best[q].sum() / N)}
        res.setdefault("variants", {})[vname] = row
        log("  %-26s " % vname + "; ".join("%s %.3g/%.3g (%.3g) best %.3g" % (gn, x["bias2"], x["variance"], x["bias2"] + x["variance"], x["best"]) for gn, x in row.items()))
    # Isolated pixels (regions of one pixel: their own mean) gathered across regions instead, per level, and by the rule
    # of least pooled error (bias² pooled over the isolated pixels of a 5×5 window, expected values) against the own mean.
    from scipy.ndimage import uniform_filter

    ids, inv = np.unique(region, return_inverse=True)
    iso = np.bincount(inv.ravel())[inv].reshape(region.shape) == 1
    own = vbox / dl
    nb, nv = [], []
    for l in range(3):
        o, v, _, _, _ = fit(quad(l), np.zeros_like(region), r, vbox)
        nb.append((((o - r) ** 2) / d).mean(-1))
        nv.append(v / dl)
    isof = iso.astype(float)
    pool = lambda a: uniform_filter(a * isof, 5, mode="constant") / np.maximum(uniform_filter(isof, 5, mode="constant"), 1e-9)
    err = [pool(nb[l]) + nv[l] for l in range(3)]
    pick = np.argmin(np.stack(err + [own]), 0)
    rule = np.choose(pick, [nb[0] + nv[0], nb[1] + nv[1], nb[2] + nv[2], own])
    best = np.minimum(own, np.minimum.reduce([nb[l] + nv[l] for l in range(3)]))
    log("isolated pixels: own mean; gathered across regions at level 0/1/2 (bias² / variance); pooled rule; per-pixel best")
    for k, name in enumerate(names):
        q = iso & (lab == k)
        if not q.any():
            continue
        e = {"pixels": int(q.sum()), "measured_variance": float(var_meas[q].sum() / N), "own": float(own[q].sum() / N),
             "across_per_level": [[float(nb[l][q].sum() / N), float(nv[l][q].sum() / N)] for l in range(3)],
             "pooled_rule": float(rule[q].sum() / N), "best": float(best[q].sum() / N)}
        res.setdefault("isolated", {})[name] = e
        log("  %-10s %4d px  measured var %.3g  own %.3g | %s | rule %.3g | best %.3g" % (
            name, e["pixels"], e["measured_variance"], e["own"], " ".join("%.2g/%.2g" % tuple(x) for x in e["across_per_level"]), e["pooled_rule"], e["best"]))
    log("  all %d isolated px: measured var %.3g bias² %.3g (image bias² + var %.3g); own %.3g, rule %.3g, best %.3g" % (
        iso.sum(), var_meas[iso].sum() / N, bias2[iso].sum() / N, (bias2 + var_meas).mean(), own[iso].sum() / N, rule[iso].sum() / N, best[iso].sum() / N))
    if args.json:
        json.dump(res, open(args.json, "w"), indent=1)


_cache = {}


def rotor_level(quad, region, img, var, l):
    if l not in _cache:
        _cache[l] = fit(quad, region, img, var)
    return _cache[l]


if __name__ == "__main__":
    main()
