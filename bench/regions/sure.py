#!/usr/bin/env python3
"""Stein's unbiased risk estimate as a second opinion on the gather's level choice (issue 6, session 17).

Reads rotor.py's maps (`rotor_<label>_maps.npz`: N seeds of 256 uniform spp, the box renders (each pixel's own mean y),
the levels the renderer chose, the filters, regions, the reference r). Per seed and level l ∈ {0, 1, 2} the gather
F_l(y) of the own means (boundary.py's `fit`: eq. 5.8 weights, linear fit, own region, pixel centres) and its centre
weight w_l (the own pixel's effective weight); per pixel and RGB channel

    SURE_l = (F_l(y) − y)² + 2 w_l σ² − σ²,     SURE_own = σ²          (σ²: the own mean's variance)

is an unbiased estimate of E[(F_l(y) − x)²] for a linear filter (x the pixel integral). Relative (/ (r² + 0.01)), pooled
over the pixel's 5×5 in its region (as the rule pools its gain), the level of least pooled SURE is chosen. σ² is the own
mean's variance across the N seeds (ddof 1, unbiased; pooling averages its noise). Scored per region and by distance to
the region boundaries, against the reference:

  * "rule": the renderer's levels (rounded) applied to the same Python gather of the same seed's y;
  * "sure": SURE's levels;
  * "oracle": per pixel the level of least expected error (F_l(r) − r)² + Var(F_l) (knows the reference);
  * "renderer": the renderer's own image (soft levels, pair rule): what decompose.py measures;
  * "mean level": the rule's levels averaged over the N seeds (rounded), each seed's y gathered at them: a bound on what
    a less noisy level choice (a prior from earlier gathers) could give with the same rule;
  * "oracle pooled": per pixel the level of least expected error pooled over its 5×5 (3×3) in its region, realised on
    each seed's y: the best a decision pooled as the rule's can do; and over 2·along + 1 pixels along the filter's long axis
    (along an edge or a penumbra, where the bias is alike), the oracle's and SURE's.

Errors are realised per seed ((F(y_s) − r)² / (r² + 0.01), mean over RGB, summed over the group's pixels / all pixels),
averaged over seeds (the reference's own noise, ≈ 1e-7 a pixel, is in every column alike); the oracle's is expected.
Usage: .venv/bin/python bench/regions/sure.py MAPS.npz [--json OUT] [--margin Z]
"""
import argparse
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "equal_time"))
import boundary  # noqa: E402
import decompose  # noqa: E402
import rotor  # noqa: E402
import run  # noqa: E402

CENTRE = boundary.SHIFTS.index((0, 0))
POOL = 2  # the rule's pool: 5×5


def pooled(a, region):
    """Mean of `a` over each pixel's 5×5 neighbours in its region, and the count."""
    s = np.zeros(a.shape)
    k = np.zeros(a.shape)
    for dy in range(-POOL, POOL + 1):
        for dx in range(-POOL, POOL + 1):
            same = boundary.shifted(region, dx, dy, -1) == region
            s += np.where(same, boundary.shifted(a, dx, dy, 0.0), 0.0)
            k += same
    return s / k, k


def pooled_along(a, region, fxx, fxy, fyy, half=POOL):
    """Mean of `a` over each pixel's 2·half + 1 pixels along its filter's long primal axis (the spectrum's minor axis:
    along an edge or a penumbra) in its region."""
    h, w = region.shape
    lam, ev = np.linalg.eigh(np.stack([np.stack([fxx, fxy], -1), np.stack([fxy, fyy], -1)], -2))
    ax = ev[..., :, 0]  # the spectrum's smallest eigenvalue: the filter's widest direction
    ax = np.where(np.isfinite(ax), ax, 0.0)
    yy, xx = np.mgrid[0:h, 0:w]
    s = np.zeros(a.shape)
    k = np.zeros(a.shape)
    for t in range(-half, half + 1):
        x2 = np.clip(np.rint(xx + t * ax[..., 0]).astype(int), 0, w - 1)
        y2 = np.clip(np.rint(yy + t * ax[..., 1]).astype(int), 0, h - 1)
        same = region[y2, x2] == region
        s += np.where(same, a[y2, x2], 0.0)
        k += same
    return s / k


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("maps")
    ap.add_argument("--json", default=None)
    ap.add_argument("--along", type=int, default=2, help="half-length of the pool along the filter's long axis")
    ap.add_argument("--margin", type=float, default=0.0, help="a narrower level must beat the wider by this many sd of "
                    "the pooled SURE difference (sd from the pool's spread); 0: plain argmin")
    args = ap.parse_args()
    m = dict(np.load(args.maps))
    r, lab = m["ref"], m["lab"]
    names = decompose.REGIONS["helicopter"]
    d = r * r + run.REL_EPS
    N = lab.size
    region = m["region"][0]
    dist = rotor.boundary_distance(region)
    boxed = m["boxed"]
    ns = boxed.shape[0]
    sig2 = boxed.var(0, ddof=1)  # own mean's variance per RGB channel
    vlum = sig2.mean(-1)
    groups = [(name, lab == k) for k, name in enumerate(names)]
    for k, name in ((1, "body"), (0, "rotor"), (3, "shadow")):
        for band, q in (("0 px", dist == 0), ("1 px", dist == 1), (">=2 px", dist >= 2)):
            groups.append(("%s %s" % (name, band), (lab == k) & q))
    groups.append(("image", np.ones(lab.shape, bool)))
    acc = {key: {g: 0.0 for g, _ in groups} for key in ("rule", "sure", "oracle", "renderer", "own", "mean_level", "oracle_pooled", "oracle_pooled3", "oracle_along", "sure_along")}
    mean_level = np.clip(np.rint(m["level"].mean(0)).astype(int), 0, 3)
    frac = {key: {g: np.zeros(4) for g, _ in groups} for key in ("rule", "sure", "oracle")}
    agree = {key: {g: 0.0 for g, _ in groups} for key in ("rule", "sure")}
    log = lambda s: print(s, flush=True)
    for s in range(ns):
        y = boxed[s]
        fxx, fxy, fyy = (m[k][s] for k in ("fxx", "fxy", "fyy"))
        quad = lambda l: (4.0 ** l * boundary.Q * fxx, 4.0 ** l * boundary.Q * fxy, 4.0 ** l * boundary.Q * fyy)
        real, expect, sure = [], [], []
        for l in range(3):
            out, ov, ells, _, _ = boundary.fit(quad(l), region, y, vlum)
            w = ells[CENTRE].astype(np.float64)
            sure.append((((out - y) ** 2 + (2 * w[..., None] - 1) * sig2) / d).mean(-1))
            real.append((((out - r) ** 2) / d).mean(-1))
            o_ref, v_ref, _, _, _ = boundary.fit(quad(l), region, r, vlum)
            expect.append((((o_ref - r) ** 2) / d).mean(-1) + v_ref / d.mean(-1))
        sure.append((sig2 / d).mean(-1))
        real.append((((y - r) ** 2) / d).mean(-1))
        expect.append(vlum / d.mean(-1))
        real, expect = np.stack(real), np.stack(expect)
        ps = np.stack([pooled(a, region)[0] for a in sure])
        if args.margin > 0:
            # From the widest level, step narrower only while the step's pooled SURE gain exceeds margin · sd.
            pick = np.zeros(lab.shape, int)
            open_ = np.ones(lab.shape, bool)
            for l in range(3):
                diff = sure[l] - sure[l + 1]
                mu, k = pooled(diff, region)
                m2, _ = pooled(diff * diff, region)
                sd = np.sqrt(np.maximum(m2 - mu * mu, 0) / np.maximum(k - 1, 1))
                step = open_ & (mu > args.margin * sd)
                pick = np.where(step, l + 1, pick)
                open_ = step
        else:
            pick = ps.argmin(0)
        rule = np.clip(np.rint(m["level"][s]).astype(int), 0, 3)
        best = expect.argmin(0)
        # The oracle's errors pooled as the rule pools its estimates (5×5, and 3×3): the best a pooled decision can do.
        best5 = np.stack([pooled(a, region)[0] for a in expect]).argmin(0)
        global POOL
        POOL = 1
        best3 = np.stack([pooled(a, region)[0] for a in expect]).argmin(0)
        POOL = 2
        along = lambda a: pooled_along(a, region, fxx, fxy, fyy, args.along)
        best_along = np.stack([along(a) for a in expect]).argmin(0)
        pick_along = np.stack([along(a) for a in sure]).argmin(0)
        gath = (((m["gathered"][s] - r) ** 2) / d).mean(-1)
        for g, q in groups:
            acc["rule"][g] += np.take_along_axis(real, rule[None], 0)[0][q].sum() / N / ns
            acc["sure"][g] += np.take_along_axis(real, pick[None], 0)[0][q].sum() / N / ns
            acc["oracle"][g] += expect.min(0)[q].sum() / N / ns
            acc["renderer"][g] += gath[q].sum() / N / ns
            acc["own"][g] += real[3][q].sum() / N / ns
            acc["oracle_pooled"][g] += np.take_along_axis(real, best5[None], 0)[0][q].sum() / N / ns
            acc["oracle_pooled3"][g] += np.take_along_axis(real, best3[None], 0)[0][q].sum() / N / ns
            acc["oracle_along"][g] += np.take_along_axis(real, best_along[None], 0)[0][q].sum() / N / ns
            acc["sure_along"][g] += np.take_along_axis(real, pick_along[None], 0)[0][q].sum() / N / ns
            acc["mean_level"][g] += np.take_along_axis(real, mean_level[None], 0)[0][q].sum() / N / ns
            for key, lv in (("rule", rule), ("sure", pick), ("oracle", best)):
                frac[key][g] += np.bincount(lv[q], minlength=4)[:4] / max(q.sum(), 1) / ns
            agree["rule"][g] += (rule[q] == best[q]).mean() / ns if q.any() else 0
            agree["sure"][g] += (pick[q] == best[q]).mean() / ns if q.any() else 0
        log("seed %d done" % (s + 1))
    log("group | pixels | renderer | rule (python gather) | rule at the seeds' mean level | sure | oracle | oracle pooled 5×5 / 3×3 / 5 px along the filter | sure along | own mean | levels 0/1/2/own: rule; sure; oracle | agreement with the oracle's level: rule, sure")
    res = {}
    for g, q in groups:
        e = {"pixels": int(q.sum()), **{k: float(acc[k][g]) for k in acc}, **{"levels_" + k: [float(x) for x in frac[k][g]] for k in frac},
             "agree_rule": float(agree["rule"][g]), "agree_sure": float(agree["sure"][g])}
        res[g] = e
        log("| %s | %d | %.3g | %.3g | %.3g | %.3g | %.3g | %.3g / %.3g / %.3g | %.3g | %.3g | %s; %s; %s | %.2f, %.2f |" % (
            g, e["pixels"], e["renderer"], e["rule"], e["mean_level"], e["sure"], e["oracle"], e["oracle_pooled"], e["oracle_pooled3"], e["oracle_along"], e["sure_along"], e["own"],
            rotor.fmt(e["levels_rule"]), rotor.fmt(e["levels_sure"]), rotor.fmt(e["levels_oracle"]), e["agree_rule"], e["agree_sure"]))
    if args.json:
        json.dump({"maps": args.maps, "margin": args.margin, "along": args.along, "groups": res}, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    main()
