#!/usr/bin/env python3
"""Candidate filters beyond narrow17's lattice (issue 6, session 18, along18): widening along the edge, more than one
direction, the filter's own axis, a wider isotropic start; each weighed with gather.rs's net gain (across.py's
`step_net`, exact step variances), on rotor.py's maps (as across.py: 256 uniform spp, seeds 1–3).

A candidate (d, a, b): the level-0 filter's deviation halved a times across the unit direction d and b times along it
(b < 0: widened 2^−b times along it), i.e. the isotropic level b's quad (4^b q) then `P q P`, P = I + (2^(a−b) − 1) d dᵀ
(boundary.fit's `stretch`, s = 2^(b−a)); a = b is the isotropic level b. d is "n" (the dominant gradient of the
structure tensor of the seed's own level-0 gather, across.py's "data"), "f" (the filter spectrum's major axis) or one of
four fixed orientations 0/45/90/135°.

Rules (Python, width 0, no own test, no pair rule, as across.py's):
  * `graph_levels`: from the current candidate every narrowing successor (isotropic (a+1, b+1); across every direction
    of the set (a+1, b)) is weighed against it with `step_net`, the largest positive net gain taken, to a = 2; then the
    own mean from a = 2 (last step gain 1). With the set {n} it is across.py's `lattice_levels` (test: equal choices);
  * `widen`: after the rule stops at (d, a, b) (not own; d iso or the widening's direction), the candidate one step
    wider along the direction's tangent is taken where the rule would not narrow from it back to the current one
    (lenient: `step_net` ≤ 0; z2: its upper bound < 0), repeated down to b = −2 (σ along ×4; the radius stays 8 px).
Sets (`SETS`): iso (today's chain 0, 1, 2, own), lattice ({n}), lattice + widening (lenient, z2, z2 one step), fixed4,
dirs5 ({n} + fixed4, and + widening), f, f + widening, n + f, iso-wide (the chain −1, 0, 1, 2, own).
Columns: python rule (realised, and its expected bias² / variance split), the oracle's choice pooled 5×5 (as the rule
pools), 3×3, or 5 px along the filter's long axis (sure.pooled_along), and the per-pixel oracle (the bound: least exact
expected error among the set's candidates and own); "all": the oracles over every candidate gathered. Realised errors
per seed against the reference, shares of the image relMSE, averaged over seeds (as across.py / sure.py).
`--rule-pool along`: the rules' step gains pooled over 5 px along the filter's long axis instead of 5×5; `--mean-nets`:
each seed also decides with every step's net gain averaged over the seeds (column "meannet", sets without widening).
Usage: .venv/bin/python bench/regions/along.py MAPS.npz [--json OUT] [--seeds N] [--sets A,B,..] [--rule-pool along]
       [--bias-z Z] [--step-gain G] [--mean-nets]
"""
import argparse
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "equal_time"))
import across  # noqa: E402
import boundary  # noqa: E402
import decompose  # noqa: E402
import rotor  # noqa: E402
import run  # noqa: E402
import sure  # noqa: E402

FIXED = {"0": 0.0, "45": 45.0, "90": 90.0, "135": 135.0}  # fixed orientations (degrees) of the across direction
TOP = 2  # the narrowest level (a) of the lattice, as across.LATTICE
WIDEST = -2  # the widest along-level (b) the widening reaches
OWN = "own"


def lattice_keys(dirs):
    """The narrowing lattice of a direction set: iso (l, l), l ≤ TOP, and (d, a, b), b < a ≤ TOP, b ≥ 0."""
    keys = [("iso", l, l) for l in range(TOP + 1)]
    keys += [(d, a, b) for d in dirs for a in range(1, TOP + 1) for b in range(a)]
    return keys


def key(d, a, b):
    return ("iso", a, a) if a == b else (d, a, b)


def successors(k, dirs):
    """The narrowing steps from candidate k: isotropic first (ties go to it, as across.lattice_levels), then across."""
    d, a, b = k
    if a >= TOP:
        return []
    if d == "iso":
        return [key(d, a + 1, b + 1)] + [(e, a + 1, b) for e in dirs]
    return [key(d, a + 1, b + 1), (d, a + 1, b)]


def graph_levels(cands, dirs, y, vy, region, start=("iso", 0, 0), net=None):
    """The lattice rule on a direction set: per pixel from `start`, each round the largest positive `step_net` among
    the successors is taken, to a = TOP, then the own mean (gain 1) as across.lattice_levels. cands: key → (out, var,
    ells); net(k, s): the net gain of the step k → s if given (else `step_nets`'). Returns the chosen keys as an index
    map into the returned key list. With dirs [] it is the isotropic chain (across.rule_levels)."""
    keys = lattice_keys(dirs) + [OWN]
    at = {k: i for i, k in enumerate(keys)}
    net = net or step_nets(cands, y, vy, region)
    cur = np.full(region.shape, at[start])
    open_ = np.ones(region.shape, bool)
    for _ in range(TOP - start[1]):
        new = cur.copy()
        for k in [k for k in keys[:-1] if (open_ & (cur == at[k])).any()]:
            nxt = successors(k, dirs)
            if not nxt:
                continue
            nets = np.stack([net(k, s) for s in nxt])
            best = np.array([at[s] for s in nxt])[nets.argmax(0)]
            new = np.where(open_ & (cur == at[k]) & (nets.max(0) > 0), best, new)
        open_ = open_ & (new != cur)
        cur = new
    last = cur.copy()
    for k in [k for k in keys[:-1] if k[1] == TOP and (open_ & (cur == at[k])).any()]:
        here = open_ & (cur == at[k])
        last = np.where(here & (net(k, OWN) > 0), at[OWN], last)
    return keys, last


def step_nets(cands, y, vy, region):
    """net(k, s): across.step_net of the step k → s (STEP_GAIN; to the own mean 1)."""
    own = across.own_candidate(y, vy, region)
    return lambda k, s: across.step_net(cands[k], own if s == OWN else cands[s], vy, region, 1.0 if s == OWN else across.STEP_GAIN)


def edges(dirs):
    """Every step the graph rule on `dirs` can weigh: (k, s)."""
    ks = lattice_keys(dirs)
    return [(k, s) for k in ks for s in successors(k, dirs)] + [(k, OWN) for k in ks if k[1] == TOP]


class setting:
    """Context: a module's global set to a value and restored after (across.BIAS_Z: negative for the net gain's upper
    bound instead of its lower bound; sure.POOL: the oracle's pooling half-width)."""

    def __init__(self, module, name, value):
        self.module, self.name, self.value = module, name, value

    def __enter__(self):
        self.old = getattr(self.module, self.name)
        setattr(self.module, self.name, self.value)

    def __exit__(self, *exc):
        setattr(self.module, self.name, self.old)


def widen(cands, keys, level, vy, region, base="n", widest=WIDEST, z=None):
    """Widening along the edge after a rule: from the chosen (d, a, b) (d `base` or iso) the candidate (base, a, b − 1),
    along base's tangent, is taken where the rule would not narrow from it back to the current one: `step_net`(it →
    the current) ≤ 0 (z None: lenient), or its upper bound with BIAS_Z = z (the narrowing's gain + z·noise) < 0
    (conservative: the data must show the wider one's bias is small); down to b = `widest`. Returns the extended key
    list and index map."""
    keys = list(keys)
    at = {k: i for i, k in enumerate(keys)}
    out = level.copy()
    open_ = np.ones(region.shape, bool)
    for _ in range(TOP - widest):
        new = out.copy()
        for k in [k for k in keys if k != OWN and (open_ & (out == at[k])).any()]:
            d, a, b = k
            if b <= widest or d not in ("iso", base):
                continue
            w = key(base, a, b - 1)
            if w not in at:
                at[w] = len(keys)
                keys.append(w)
            here = open_ & (out == at[k])
            if z is None:
                ok = across.step_net(cands[w], cands[k], vy, region, across.STEP_GAIN) <= 0
            else:
                with setting(across, "BIAS_Z", -z):
                    ok = across.step_net(cands[w], cands[k], vy, region, across.STEP_GAIN) < 0
            new = np.where(here & ok, at[w], new)
        open_ = open_ & (new != out)
        out = new
        if not open_.any():
            break
    return keys, out


def directions(n, f=None):
    """Unit direction maps (x, y) per name: "n" (given), the fixed orientations, "f" (the filter's, `filter_axis`)."""
    dirs = {"n": n}
    for name, deg in FIXED.items():
        t = np.deg2rad(deg)
        dirs[name] = (np.full(n[0].shape, np.cos(t)), np.full(n[0].shape, np.sin(t)))
    if f is not None:
        dirs["f"] = filter_axis(*f)
    return dirs


def filter_axis(fxx, fxy, fyy):
    """The filter spectrum's major axis (unit (x, y) maps): its primal deviation's narrowest direction, across an edge
    or the motion (the covariance's own anisotropy, no structure tensor)."""
    ang = 0.5 * np.arctan2(2 * fxy, fxx - fyy)
    return np.cos(ang), np.sin(ang)


def candidate(quad, region, img, var, k, dirs):
    """Gather of `img` (boundary.fit) at candidate k = (d, a, b); quad(l) the isotropic level l's kernel quad, dirs the
    direction maps by name (`directions`)."""
    d, a, b = k
    st = None if a == b else tuple(dirs[d]) + (np.full(region.shape, 0.5 ** (a - b)),)
    return boundary.fit(quad(b), region, img, var, stretch=st)


def wide_keys(base, widest=WIDEST):
    return [(base, a, b) for a in range(TOP + 1) for b in range(widest, 0)]


WIDE_KEYS = wide_keys("n")
# name: (direction set (None: the isotropic chain), widening (base, widest, z) or None)
SETS = {
    "iso": (None, None),
    "lattice": (["n"], None),
    "lattice+widen": (["n"], ("n", WIDEST, None)),
    "lattice+widen z2": (["n"], ("n", WIDEST, across.BIAS_Z)),
    "lattice+widen1 z2": (["n"], ("n", -1, across.BIAS_Z)),
    "fixed4": (list(FIXED), None),
    "dirs5": (["n"] + list(FIXED), None),
    "dirs5+widen z2": (["n"] + list(FIXED), ("n", WIDEST, across.BIAS_Z)),
    "f": (["f"], None),
    "f+widen z2": (["f"], ("f", WIDEST, across.BIAS_Z)),
    "n+f": (["n", "f"], None),
    "iso-wide": (None, None),
}


def set_keys(name):
    dirs, wide = SETS[name]
    if dirs is None:
        return [("iso", l, l) for l in range(-1 if name == "iso-wide" else 0, TOP + 1)]
    return lattice_keys(dirs) + (wide_keys(wide[0], wide[1]) if wide else [])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("maps")
    ap.add_argument("--json", default=None)
    ap.add_argument("--seeds", type=int, default=0, help="use the first N seeds (0: all)")
    ap.add_argument("--sets", default=",".join(SETS), help="comma-separated names of SETS (default all)")
    ap.add_argument("--rule-pool", choices=("5x5", "along"), default="5x5",
                    help="the rules' step gains pooled 5×5 (gather.rs's) or over 5 px along the filter's long axis")
    ap.add_argument("--bias-z", type=float, default=across.BIAS_Z, help="the rules' margin BIAS_Z (gather.rs's: 2)")
    ap.add_argument("--step-gain", type=float, default=across.STEP_GAIN, help="the rules' STEP_GAIN (gather.rs's: 5/3)")
    ap.add_argument("--mean-nets", action="store_true",
                    help="also decide with each step's net gain averaged over the seeds (sets without widening)")
    args = ap.parse_args()
    across.BIAS_Z, across.STEP_GAIN = args.bias_z, args.step_gain
    sets = args.sets.split(",")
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
    cols = ("pyrule", "pyrule_bias2", "pyrule_var", "oracle5", "oracle3", "along", "oracle", "oracle_bias2")
    acc = {(st, c): {g: 0.0 for g, _ in groups} for st in sets + ["all"] for c in cols}
    frac = {st: {g: {} for g, _ in groups} for st in sets}
    log = lambda s: print(s, flush=True)
    all_keys = []
    for st in sets:
        all_keys += [k for k in set_keys(st) if k not in all_keys]
    seed_nets, real_by_seed = [], {}  # --mean-nets: per seed {(set, k, s): net}; per set per seed {k: realised error}
    for s in range(ns):
        y = boxed[s]
        fxx, fxy, fyy = (m[k][s] for k in ("fxx", "fxy", "fyy"))
        quad = lambda l: (4.0 ** l * boundary.Q * fxx, 4.0 ** l * boundary.Q * fxy, 4.0 ** l * boundary.Q * fyy)
        g0 = boundary.fit(quad(0), region, y, vlum)[0]
        dirs = directions(rotor.structure(g0)[:2], (fxx, fxy, fyy))
        real, bias2, var, cands = {}, {}, {}, {}
        for k in all_keys:
            out, ov, ells, _, _ = candidate(quad, region, y, vlum, k, dirs)
            o_ref, v_ref, _, _, _ = candidate(quad, region, r, vlum, k, dirs)
            real[k] = (((out - r) ** 2) / d).mean(-1)
            bias2[k] = (((o_ref - r) ** 2) / d).mean(-1)
            var[k] = v_ref / dl
            cands[k] = (out, ov, ells)
        real[OWN], bias2[OWN], var[OWN] = (((y - r) ** 2) / d).mean(-1), np.zeros(dl.shape), vlum / dl
        seed_nets.append({})
        log("seed %d: %d candidates gathered" % (s + 1, len(all_keys)))
        # --rule-pool along: step_net's pooling (sure.pooled) replaced by sure.pooled_along, its count taken as 5.
        along_pool = lambda a, region: (sure.pooled_along(a, region, fxx, fxy, fyy), 2.0 * sure.POOL + 1)
        rule_pool = setting(sure, "pooled", along_pool) if args.rule_pool == "along" else setting(sure, "POOL", sure.POOL)
        for st in sets + ["all"]:
            dset, wide = SETS.get(st, (None, None))
            with rule_pool:
                if st == "all":  # the oracles over every candidate gathered (its "python rule" is the iso chain's)
                    keys = set_keys("iso") + [OWN]
                    lv = across.rule_levels([cands[k] for k in keys[:-1]], y, vlum, region)
                elif dset is None:
                    keys = set_keys(st) + [OWN]
                    lv = across.rule_levels([cands[k] for k in keys[:-1]], y, vlum, region)
                else:
                    keys, lv = graph_levels(cands, dset, y, vlum, region)
                    if wide:
                        keys, lv = widen(cands, keys, lv, vlum, region, *wide)
            if args.mean_nets and st in sets and not wide and st != "iso-wide":
                graph_dirs = dset if dset is not None else []
                nets = step_nets(cands, y, vlum, region)
                seed_nets[s].update({(st,) + e: nets(*e) for e in edges(graph_dirs)})
                real_by_seed.setdefault(st, []).append({k: real[k] for k in set_keys(st) + [OWN]})
            pool_keys = (all_keys if st == "all" else set_keys(st)) + [OWN]
            expect = np.stack([bias2[k] + var[k] for k in pool_keys])
            b5 = np.stack([sure.pooled(a, region)[0] for a in expect]).argmin(0)
            with setting(sure, "POOL", 1):
                b3 = np.stack([sure.pooled(a, region)[0] for a in expect]).argmin(0)
            ba = np.stack([sure.pooled_along(a, region, fxx, fxy, fyy) for a in expect]).argmin(0)
            pick = lambda tab, ks, idx: np.take_along_axis(np.stack([tab[k] for k in ks]), idx[None], 0)[0]
            best = expect.argmin(0)
            chosen = {c: pick(t, keys, lv) for c, t in (("pyrule", real), ("pyrule_bias2", bias2), ("pyrule_var", var))}
            chosen["oracle5"] = pick(real, pool_keys, b5)
            chosen["oracle3"] = pick(real, pool_keys, b3)
            chosen["along"] = pick(real, pool_keys, ba)
            chosen["oracle"] = expect.min(0)
            chosen["oracle_bias2"] = pick(bias2, pool_keys, best)
            for g, q in groups:
                for c in cols:
                    acc[(st, c)][g] += chosen[c][q].sum() / N / ns
                if st == "all":
                    continue
                counts = np.bincount(lv[q], minlength=len(keys))
                for k, c in zip(keys, counts):
                    if c:
                        name = "%s %d/%d" % k if k != OWN else OWN
                        frac[st][g][name] = frac[st][g].get(name, 0.0) + float(c) / max(q.sum(), 1) / ns
            log("  %s done" % st)
    if args.mean_nets:  # each seed decides with the seeds' mean net gains: a bound on a less noisy estimate
        for st in real_by_seed:
            mean = {e: np.mean([n[e] for n in seed_nets], 0) for e in seed_nets[0] if e[0] == st}
            graph_dirs = SETS[st][0] if SETS[st][0] is not None else []
            acc[(st, "meannet")] = {g: 0.0 for g, _ in groups}
            for s in range(ns):
                keys, lv = graph_levels(None, graph_dirs, None, None, region, net=lambda k, t: mean[(st, k, t)])
                e = np.take_along_axis(np.stack([real_by_seed[st][s][k] for k in keys]), lv[None], 0)[0]
                for g, q in groups:
                    acc[(st, "meannet")][g] += e[q].sum() / N / ns
    res = {}
    for g, _ in groups + [("image without background", None)]:
        get = lambda k: (acc[k]["image"] - acc[k]["background"]) if g == "image without background" else acc[k][g]
        res[g] = {"%s_%s" % k: float(get(k)) for k in acc}
        if g in frac[sets[0]]:
            res[g]["levels"] = {st: frac[st][g] for st in sets}
    log("group | " + " | ".join("%s: python rule (bias2/var) / oracle 5x5 / oracle" % st for st in sets + ["all"]))
    for g in res:
        e = res[g]
        log("| %s | " % g + " | ".join("%.3g (%.2g/%.2g) / %.3g / %.3g" % tuple(e["%s_%s" % (st, c)] for c in ("pyrule", "pyrule_bias2", "pyrule_var", "oracle5", "oracle")) for st in sets + ["all"]) + " |")
    for g in ("shadow", "body", "rotor", "floor"):
        for st in [st for st in sets if SETS[st][0] is not None and st != "lattice"]:
            log("  levels %s %s: %s" % (g, st, ", ".join("%s %.2f" % kv for kv in sorted(res[g]["levels"][st].items(), key=lambda kv: -kv[1]) if kv[1] >= 0.02)))
    if args.json:
        json.dump({"maps": args.maps, "seeds": ns, "sets": sets, "rule_pool": args.rule_pool, "bias_z": args.bias_z, "step_gain": args.step_gain,
                   "groups": res}, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    main()
