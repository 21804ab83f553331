#!/usr/bin/env python3
"""Self-tests of along.py's candidates and rules on a synthetic edge (no rendering, as test_across.py):
python bench/regions/test_along.py"""
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import across  # noqa: E402
import along  # noqa: E402
import boundary  # noqa: E402
import rotor  # noqa: E402
import test_across as ta  # noqa: E402

H, W, NOISE = ta.H, ta.W, ta.NOISE


def setup():
    """test_across's vertical edge (x = 19.5): reference, region, the level-0 quad per level, the band within 3 px."""
    r, region, fxx, fxy, fyy = ta.edge()
    quad = lambda l: tuple(4.0 ** l * boundary.Q * c for c in (fxx, fxy, fyy))
    near = np.abs(np.arange(W) - 19.5)[None, :] + np.zeros((H, 1)) < 3
    return r, region, quad, near


def split(r, region, quad, k, n, where):
    out, var, _, _, _ = along.candidate(quad, region, r, np.full(region.shape, NOISE), k, {"n": n})
    return ((out - r) ** 2).mean(-1)[where].sum(), var[where].sum()


def noisy(r, rng):
    return r + rng.normal(0.0, np.sqrt(NOISE), r.shape[:2])[..., None]  # the same noise in every channel


def test_widening_along_a_straight_edge_keeps_the_bias_and_lowers_the_variance():
    r, region, quad, near = setup()
    n = rotor.structure(r)[:2]
    b0, v0 = split(r, region, quad, ("n", 2, 0), n, near)
    bw, vw = split(r, region, quad, ("n", 2, -1), n, near)
    # σ 6 px along instead of 3 (the 8 px radius cuts it): no bias along a straight edge (measured 0.97×: the pixel
    # grid; within 5 %), variance lower (measured 0.80×, not ½: the 8 px radius cuts a 6 px deviation, and the linear
    # fit's slope terms keep their share).
    print("widened along: bias² %.4f / %.4f, variance %.4f / %.4f" % (bw, b0, vw, v0))
    assert abs(bw - b0) < 0.05 * b0, (bw, b0)
    assert vw < 0.85 * v0, (vw, v0)
    # Widened across the edge instead (the direction turned 90°): the bias of a 6 px kernel across the edge.
    bx, vx = split(r, region, quad, ("n", 2, -1), (-n[1], n[0]), near)
    assert bx + vx > 5 * (b0 + v0), (bx + vx, b0 + v0)


def test_the_graph_rule_is_across_lattice_rule_and_the_iso_chain():
    r, region, quad, _ = setup()
    y = noisy(r, np.random.default_rng(3))
    vy = np.full(region.shape, NOISE)
    n = {"n": rotor.structure(along.candidate(quad, region, y, vy, ("iso", 0, 0), None)[0])[:2]}
    cands = {k: along.candidate(quad, region, y, vy, k, n)[:3] for k in along.lattice_keys(["n"])}
    keys, lv = along.graph_levels(cands, ["n"], y, vy, region)
    ref = across.lattice_levels([cands[along.key("n", a, b)] for a, b in across.LATTICE], y, vy, region)
    names = [along.key("n", a, b) for a, b in across.LATTICE] + [along.OWN]
    assert [keys[i] for i in lv.ravel()] == [names[i] for i in ref.ravel()]
    assert len(np.unique(lv)) > 2, np.unique(lv)  # the edge takes several candidates: the test compares choices
    # With no direction it is the isotropic chain's rule.
    keys, lv = along.graph_levels(cands, [], y, vy, region)
    iso = [("iso", l, l) for l in range(along.TOP + 1)] + [along.OWN]
    ref = across.rule_levels([cands[k] for k in iso[:-1]], y, vy, region)
    assert [keys[i] for i in lv.ravel()] == [iso[i] for i in ref.ravel()]
    assert len(np.unique(lv)) > 2, np.unique(lv)


def test_widening_after_the_lattice_rule_lowers_the_error_at_an_edge():
    r, region, quad, near = setup()
    rng = np.random.default_rng(7)
    rules = {"lattice": False, "widen": None, "widen z2": across.BIAS_Z}  # False: no widening; else widen's z
    err = {(rule, band): 0.0 for rule in rules for band in ("all", "near")}
    seeds = 4
    for _ in range(seeds):
        y = noisy(r, rng)
        vy = np.full(region.shape, NOISE)
        n = {"n": rotor.structure(along.candidate(quad, region, y, vy, ("iso", 0, 0), None)[0])[:2]}
        cands = {k: along.candidate(quad, region, y, vy, k, n)[:3] for k in along.lattice_keys(["n"]) + along.WIDE_KEYS}
        real = {k: ((c[0] - r) ** 2).mean(-1) for k, c in cands.items()}
        real[along.OWN] = ((y - r) ** 2).mean(-1)
        keys, lv = along.graph_levels(cands, ["n"], y, vy, region)
        for rule, z in rules.items():
            ks, l2 = (keys, lv) if z is False else along.widen(cands, keys, lv, vy, region, z=z)
            e = np.take_along_axis(np.stack([real[k] for k in ks]), l2[None], 0)[0]
            err[(rule, "all")] += e.sum() / seeds
            err[(rule, "near")] += e[near].sum() / seeds
    # Measured against the lattice with generator seeds 7 / 8 / 9, all pixels (the flat sides widen too) / within 3 px of
    # the edge (its bias² dominates there and stays): lenient 0.83 / 0.79 / 0.84, 0.91 / 0.84 / 0.93; conservative
    # (BIAS_Z 2 on the upper bound) 0.90 / 0.88 / 0.91, 0.94 / 0.92 / 0.98.
    assert err[("widen", "all")] < 0.9 * err[("lattice", "all")], err
    assert err[("widen", "near")] < 0.97 * err[("lattice", "near")], err
    assert err[("widen z2", "all")] < 0.95 * err[("lattice", "all")], err
    assert err[("widen z2", "near")] < 1.0 * err[("lattice", "near")], err


def test_the_filter_axis_is_the_spectrum_major_axis():
    for deg in (0.0, 30.0, 90.0, 135.0):
        t = np.deg2rad(deg)
        c, s = np.cos(t), np.sin(t)
        big, small = 0.04, 0.01  # spectrum variances: across (big: the primal's narrow side) and along
        fxx, fxy, fyy = (np.full((2, 2), v) for v in (big * c * c + small * s * s, (big - small) * c * s, big * s * s + small * c * c))
        ax, ay = along.filter_axis(fxx, fxy, fyy)
        assert np.allclose(np.abs(ax * c + ay * s), 1.0), (deg, ax, ay)


def test_the_fixed_orientations_narrow_across_a_diagonal_edge():
    """A 45° edge: where the rule on the four fixed orientations narrows across one, it is the 45° one (measured: 335 of
    the 340 pixels within 3 px narrow across a fixed orientation, 330 of them across 45°)."""
    r, region, quad, _ = setup()
    yy, xx = np.mgrid[0:H, 0:W]
    u = (xx + yy - 39) / np.sqrt(2)  # the distance across the edge, along (1, 1)/√2
    r = np.repeat((0.2 + 0.8 / (1 + np.exp(-u / 0.5)))[..., None], 3, -1)
    near = np.abs(u) < 3
    y = noisy(r, np.random.default_rng(5))
    vy = np.full(region.shape, NOISE)
    dirs = along.directions((np.ones(region.shape), np.zeros(region.shape)))
    fixed = list(along.FIXED)
    cands = {k: along.candidate(quad, region, y, vy, k, dirs)[:3] for k in along.lattice_keys(fixed)}
    keys, lv = along.graph_levels(cands, fixed, y, vy, region)
    chosen = [keys[i][0] for i in lv[near]]
    narrowed = [d for d in chosen if d in fixed]
    print("diagonal edge: %d of %d near pixels narrowed across a fixed orientation, %s" % (len(narrowed), len(chosen), {d: narrowed.count(d) for d in fixed}))
    assert len(narrowed) > 0.3 * len(chosen), (len(narrowed), len(chosen))
    assert narrowed.count("45") > 0.9 * len(narrowed), {d: narrowed.count(d) for d in fixed}


if __name__ == "__main__":
    for name, fn in list(globals().items()):
        if name.startswith("test_"):
            fn()
            print("ok", name)
