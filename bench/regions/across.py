#!/usr/bin/env python3
"""Levels that narrow only across the local edge against the isotropic levels (issue 6, session 17, narrow17).

Reads rotor.py's maps (as sure.py). The renderer's level l scales the filter's spectrum by 4^l: its deviation halves l
times in every direction. The candidate halves it l times only across the local gradient n (the deviation along the
edge or penumbra is kept): kernel quad q' = P q P, P = I + (2^l − 1) n nᵀ (boundary.fit's `stretch` with s = 2^−l).
n is the dominant gradient of a structure tensor (rotor.structure, σ 1.5 px) of
  * "ref": the reference (an upper bound: knows the image);
  * "data": the seed's own level-0 gather (boundary.fit of its own means): what the renderer could use.
Per candidate set (iso: levels 0, 1, 2, own; across-ref / across-data: 0, across 1, across 2, own; both: the union)
and group, errors realised per seed against the reference (as sure.py) for:
  * "rule": the renderer's level index (rounded) taken in that set (the chooser kept, its candidates swapped);
  * "python rule": `rule_levels` (gather.rs's discrete rule, simplified) run on the set's own chain;
  * lattice-data: LATTICE's six filters and own, `lattice_levels` (both steps from each level weighed) as python rule;
  * zigzag-data: the chain 0, across 1, 1, 1 + across 1, 2, own (each step halves one more direction), python rule only;
  * "oracle 5×5" / "oracle along": the level of least exact expected error pooled as the rule pools (sure.pooled /
    sure.pooled_along, 5 px along the filter's long axis);
  * "oracle": per pixel (expected).
Usage: .venv/bin/python bench/regions/across.py MAPS.npz [--json OUT] [--seeds N] [--model]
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
import sure  # noqa: E402

SETS = ("iso", "across_ref", "across_data", "both_data", "zigzag_data", "lattice_data")
STEP_GAIN, BIAS_Z, STEP_VARIANCE = 5.0 / 3.0, 2.0, 0.45  # gather.rs's
MODEL_STEP_VARIANCE = False  # --model: Var δ of a filter step = STEP_VARIANCE · Var(g_j), as the renderer models it


def own_candidate(y, vy, region):
    """The own mean as a chain member (its value, variance, effective weights)."""
    centre = boundary.SHIFTS.index((0, 0))
    return (y, vy, [np.full(region.shape, 1.0 if k == centre else 0.0) for k in range(len(boundary.SHIFTS))])


def step_net(ci, cj, vy, region, g):
    """gather.rs's net gain of the step from gather ci to the narrower cj ((value, variance, ells) each):
    g · pooled(δ² − Var δ) − (v_j − v_i) − BIAS_Z · g · √(2/k) pooled(Var δ), δ the luminance step, Var δ exact
    (Σ (ℓ_i − ℓ_j)² v, where the renderer models it as 0.45 Var(g_j))."""
    if MODEL_STEP_VARIANCE and g != 1.0:
        dvar = STEP_VARIANCE * cj[1]
    else:
        dvar = sum((a.astype(np.float64) - b) ** 2 * boundary.shifted(vy, dx, dy, 0.0) for a, b, (dx, dy) in zip(ci[2], cj[2], boundary.SHIFTS))
    delta = run.luminance(ci[0]) - run.luminance(cj[0])
    gain, k = sure.pooled(delta * delta - dvar, region)
    noise = np.sqrt(2.0 / k) * sure.pooled(dvar, region)[0]
    return g * gain - (cj[1] - ci[1]) - BIAS_Z * g * noise


def rule_levels(chain, y, vy, region):
    """gather.rs's discrete level rule (width 0, no own test, no pair rule) on a chain of gathers [(out, var, ells)] and
    the own mean y (variance vy): step l → l + 1 while `step_net` > 0 (STEP_GAIN, the last step 1)."""
    chain = list(chain) + [own_candidate(y, vy, region)]
    level = np.zeros(region.shape, int)
    open_ = np.ones(region.shape, bool)
    for l in range(len(chain) - 1):
        step = open_ & (step_net(chain[l], chain[l + 1], vy, region, STEP_GAIN if l < len(chain) - 2 else 1.0) > 0)
        level = np.where(step, l + 1, level)
        open_ = step
    return level


LATTICE = [(0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2)]  # (halvings across n, along it)


def lattice_levels(cands, y, vy, region):
    """The rule on the lattice `LATTICE` (cands in its order): from (a, b) the step across n (a + 1, b) and the
    isotropic one (a + 1, b + 1) are both weighed against (a, b), the larger positive net gain is taken; then the step to
    the own mean as in `rule_levels`. Index into LATTICE + [own]."""
    own = own_candidate(y, vy, region)
    at = LATTICE.index
    cur = np.zeros(region.shape, int)
    open_ = np.ones(region.shape, bool)
    for a in range(2):
        new = cur.copy()
        for b in range(a + 1):
            here = open_ & (cur == at((a, b)))
            na = step_net(cands[at((a, b))], cands[at((a + 1, b))], vy, region, STEP_GAIN)
            ni = step_net(cands[at((a, b))], cands[at((a + 1, b + 1))], vy, region, STEP_GAIN)
            best = np.where(ni >= na, at((a + 1, b + 1)), at((a + 1, b)))
            new = np.where(here & (np.maximum(na, ni) > 0), best, new)
        open_ = open_ & (new != cur)
        cur = new
    last = cur.copy()
    for i in range(len(LATTICE)):
        here = open_ & (cur == i) if i >= 3 else np.zeros(region.shape, bool)
        if here.any():
            last = np.where(here & (step_net(cands[i], own, vy, region, 1.0) > 0), len(LATTICE), last)
    return last


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("maps")
    ap.add_argument("--json", default=None)
    ap.add_argument("--seeds", type=int, default=0, help="use the first N seeds (0: all)")
    ap.add_argument("--model", action="store_true", help="the python rules' filter steps take Var δ = 0.45 Var(g_j)")
    args = ap.parse_args()
    global MODEL_STEP_VARIANCE
    MODEL_STEP_VARIANCE = args.model
    m = dict(np.load(args.maps))
    r, lab = m["ref"], m["lab"]
    names = decompose.REGIONS["helicopter"]
    d = r * r + run.REL_EPS
    dl = d.mean(-1)
    N = lab.size
    region = m["region"][0]
    dist = rotor.boundary_distance(region)
    boxed = m["boxed"]
    ns = args.seeds or boxed.shape[0]
    vlum = boxed.var(0, ddof=1).mean(-1)
    groups = [(name, lab == k) for k, name in enumerate(names)]
    for k, name in ((1, "body"), (0, "rotor"), (3, "shadow")):
        for band, q in (("0 px", dist == 0), ("1 px", dist == 1), (">=2 px", dist >= 2)):
            groups.append(("%s %s" % (name, band), (lab == k) & q))
    groups.append(("image", np.ones(lab.shape, bool)))
    cols = ("rule", "pyrule", "oracle5", "along", "oracle")
    acc = {(st, c): {g: 0.0 for g, _ in groups} for st in SETS for c in cols}
    frac = {(st, c): {g: np.zeros(7) for g, _ in groups} for st in SETS for c in ("pyrule", "oracle5")}
    log = lambda s: print(s, flush=True)
    rgx, rgy, _, _ = rotor.structure(r)
    for s in range(ns):
        y = boxed[s]
        fxx, fxy, fyy = (m[k][s] for k in ("fxx", "fxy", "fyy"))
        quad = lambda l: (4.0 ** l * boundary.Q * fxx, 4.0 ** l * boundary.Q * fxy, 4.0 ** l * boundary.Q * fyy)

        def cand(l, n=None, base=0):
            """Realised and expected error of level l (isotropic, or from isotropic level `base` across the unit
            gradient n only)."""
            if n is None:
                q, st = quad(l), None
            else:
                q, st = quad(base), (n[0], n[1], np.full(lab.shape, 0.5 ** l))
            out, ov, ells, _, _ = boundary.fit(q, region, y, vlum, stretch=st)
            o_ref, v_ref, _, _, _ = boundary.fit(q, region, r, vlum, stretch=st)
            return (((out - r) ** 2) / d).mean(-1), (((o_ref - r) ** 2) / d).mean(-1) + v_ref / dl, (out, ov, ells)

        own = ((((y - r) ** 2) / d).mean(-1), vlum / dl, None)
        iso = [cand(l) for l in range(3)]
        dgx, dgy, _, _ = rotor.structure(iso[0][2][0])
        aref = [cand(l, (rgx, rgy)) for l in (1, 2)]
        adat = [cand(l, (dgx, dgy)) for l in (1, 2)]
        z21 = cand(1, (dgx, dgy), 1)
        sets = {"iso": iso + [own], "across_ref": [iso[0]] + aref + [own], "across_data": [iso[0]] + adat + [own],
                "both_data": iso + adat + [own], "zigzag_data": [iso[0], adat[0], iso[1], z21, iso[2], own],
                "lattice_data": [iso[0], adat[0], iso[1], adat[1], z21, iso[2], own]}
        rule = np.clip(np.rint(m["level"][s]).astype(int), 0, 3)
        along = lambda a: sure.pooled_along(a, region, fxx, fxy, fyy)
        for st, cs in sets.items():
            real = np.stack([c[0] for c in cs])
            expect = np.stack([c[1] for c in cs])
            # For the union the index is the iso rule's own choice (its across candidates unused): read its oracles.
            rl = np.where(rule == 3, len(cs) - 1, {"zigzag_data": 2 * rule, "lattice_data": np.array([0, 2, 5])[np.minimum(rule, 2)]}.get(st, rule))
            if st == "lattice_data":
                pr = lattice_levels([c[2] for c in cs[:-1]], y, vlum, region)
            elif st != "both_data":
                pr = rule_levels([c[2] for c in cs[:-1]], y, vlum, region)
            b5 = np.stack([sure.pooled(a, region)[0] for a in expect]).argmin(0)
            ba = np.stack([along(a) for a in expect]).argmin(0)
            pick = lambda idx: np.take_along_axis(real, idx[None], 0)[0]
            for g, q in groups:
                acc[(st, "rule")][g] += pick(rl)[q].sum() / N / ns
                if st != "both_data":
                    acc[(st, "pyrule")][g] += pick(pr)[q].sum() / N / ns
                    frac[(st, "pyrule")][g] += np.bincount(pr[q], minlength=7)[:7] / max(q.sum(), 1) / ns
                frac[(st, "oracle5")][g] += np.bincount(b5[q], minlength=7)[:7] / max(q.sum(), 1) / ns
                acc[(st, "oracle5")][g] += pick(b5)[q].sum() / N / ns
                acc[(st, "along")][g] += pick(ba)[q].sum() / N / ns
                acc[(st, "oracle")][g] += expect.min(0)[q].sum() / N / ns
        log("seed %d done" % (s + 1))
    log("group | pixels | " + " | ".join("%s: rule / python rule / oracle 5x5 / oracle along / oracle" % st for st in SETS))
    res = {}
    for g, q in groups:
        res[g] = {"pixels": int(q.sum()), **{"%s_%s" % k: float(acc[k][g]) for k in acc},
                  **{"levels_%s_%s" % k: [float(x) for x in frac[k][g]] for k in frac}}
        log("| %s | %d | " % (g, q.sum()) + " | ".join(" / ".join("%.3g" % acc[(st, c)][g] for c in cols) for st in SETS) + " |")
    log("level fractions (chain index 0.., last = own): python rule; oracle 5x5")
    for g in ("shadow", "body", "rotor"):
        log("  %s: " % g + " | ".join("%s %s; %s" % (st, rotor.fmt(frac[(st, "pyrule")][g]), rotor.fmt(frac[(st, "oracle5")][g])) for st in SETS))
    if args.json:
        json.dump({"maps": args.maps, "seeds": ns, "model_step_variance": args.model, "groups": res}, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    main()
