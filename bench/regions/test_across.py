#!/usr/bin/env python3
"""Self-tests of across.py's candidates and lattice rule on a synthetic edge (no rendering):
python bench/regions/test_across.py"""
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import across  # noqa: E402
import boundary  # noqa: E402
import rotor  # noqa: E402

H = W = 40
SIGMA = 3.0  # the level-0 filter's primal deviation (px)
NOISE = 0.01  # each pixel mean's variance


def edge():
    """A vertical edge (0.2 → 1.0, blurred 0.5 px) at x = 19.5, one region, isotropic level-0 filters."""
    x = np.arange(W)[None, :] + np.zeros((H, 1))
    r = 0.2 + 0.8 / (1 + np.exp(-(x - 19.5) / 0.5))
    r = np.repeat(r[..., None], 3, -1)
    region = np.zeros((H, W), int)
    s = 1.0 / (4 * np.pi ** 2 * SIGMA ** 2)  # spectrum covariance of a primal σ Gaussian
    return r, region, np.full((H, W), s), np.zeros((H, W)), np.full((H, W), s)


def candidate(img, region, f, a, b, n):
    """Gather of `img` with the level-0 filter f halved b times in every direction and a − b more times across n."""
    fxx, fxy, fyy = f
    q = tuple(4.0 ** b * boundary.Q * c for c in (fxx, fxy, fyy))
    st = None if a == b else (n[0], n[1], np.full(region.shape, 0.5 ** (a - b)))
    return boundary.fit(q, region, img, np.full(region.shape, NOISE), stretch=st)


def bias2_and_variance(r, region, f, a, b, n, where):
    out, var, _, _, _ = candidate(r, region, f, a, b, n)
    return ((out - r) ** 2).mean(-1)[where].sum(), var[where].sum()


def test_across_narrowing_keeps_the_bias_and_lowers_the_variance_at_an_edge():
    r, region, *f = edge()
    n = rotor.structure(r)[:2]
    near = np.abs(np.arange(W) - 19.5)[None, :] + np.zeros((H, 1)) < 3
    bi, vi = bias2_and_variance(r, region, f, 2, 2, n, near)
    ba, va = bias2_and_variance(r, region, f, 2, 0, n, near)
    # Across-only: σ 0.75 px across as the isotropic level 2, 3 px along. A straight edge has no bias along it, so the
    # bias is the same (2 %: the pixel grid) and the variance about a quarter (1/4 of the kernel's extent along; 0.4
    # leaves room for the linear fit's share).
    assert abs(ba - bi) < 0.02 * bi, (ba, bi)
    assert va < 0.4 * vi, (va, vi)
    # Narrowed along the edge instead (n turned 90°) it keeps the wide kernel's bias across the edge: worse than both.
    bw, vw = bias2_and_variance(r, region, f, 2, 0, (-n[1], n[0]), near)
    assert bw + vw > 2 * (bi + vi), (bw + vw, bi + vi)


def test_the_lattice_rule_beats_the_isotropic_chain_at_an_edge():
    r, region, *f = edge()
    rng = np.random.default_rng(7)
    err = {"iso": 0.0, "lattice": 0.0}
    seeds = 4
    for _ in range(seeds):
        y = r + rng.normal(0.0, np.sqrt(NOISE), r.shape[:2])[..., None]  # the same noise in every channel
        n = rotor.structure(candidate(y, region, f, 0, 0, None)[0])[:2]  # the data's direction, as across.py's "data"
        vy = np.full(region.shape, NOISE)
        lat = [candidate(y, region, f, a, b, n)[:3] for a, b in across.LATTICE]
        iso = [lat[across.LATTICE.index((l, l))] for l in range(3)]
        real = lambda c, lv: np.take_along_axis(np.stack([((x[0] - r) ** 2).mean(-1) for x in c] + [((y - r) ** 2).mean(-1)]), lv[None], 0)[0].sum()
        err["iso"] += real(iso, across.rule_levels(iso, y, vy, region)) / seeds
        err["lattice"] += real(lat, across.lattice_levels(lat, y, vy, region)) / seeds
    # Ratio 0.72 / 0.74 / 0.77 with generator seeds 7 / 8 / 9; with n turned 90° (narrowing along the edge) 1.00–1.02,
    # which fails the bound.
    assert err["lattice"] < 0.85 * err["iso"], err


if __name__ == "__main__":
    for name, fn in list(globals().items()):
        if name.startswith("test_"):
            fn()
            print("ok", name)
