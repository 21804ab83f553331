#!/usr/bin/env python3
"""Self-tests of moments.py's moment-expanded gathers (no rendering): .venv/bin/python bench/regions/test_moments.py"""
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import moments  # noqa: E402
import sample5d  # noqa: E402
from test_sample5d import samples_of  # noqa: E402


def noisy(h=24, w=24, n=8, seed=1):
    rnd = np.random.default_rng(seed)
    return samples_of(lambda s: rnd.random(s.shape[:-1] + (3,)), h=h, w=w, n=n, seed=seed + 10)


YS, XS = np.array([12, 5, 0, 23]), np.array([11, 17, 0, 20])  # inner pixels, a corner, an edge: the reach cut


def direct(smp, weight, y, x):
    """Σ w(x_s − m) L_s / Σ w(x_s − m) over the samples of the pixels within RADIUS, sample by sample."""
    h, w = smp.shape[:2]
    near = [(yy, xx) for yy in range(h) for xx in range(w) if (yy - y) ** 2 + (xx - x) ** 2 <= sample5d.RADIUS ** 2]
    s = np.concatenate([smp[yy, xx] for yy, xx in near])
    wt = weight(s[:, :2] - [x + 0.5, y + 0.5])
    return (wt[:, None] * s[:, 5:]).sum(0) / wt.sum()


def test_the_moments_are_the_sums():
    smp = noisy(h=6, w=5, n=7)
    mom = moments.pixel_moments(smp, rows=4)
    for y, x in [(0, 0), (3, 2), (5, 4)]:
        s = smp[y, x]
        xbar = s[:, :2].mean(0)
        d = s[:, :2] - xbar
        L = s[:, 5:]
        m3 = np.stack([d[:, 0] ** 2, d[:, 0] * d[:, 1], d[:, 1] ** 2], -1)
        assert mom["n"][y, x] == 7 and np.allclose(mom["xbar"][y, x], xbar, rtol=1e-14)
        for key, want in (("s0", L.sum(0)), ("s1", d.T @ L), ("s2", m3.T @ L), ("t2", m3.sum(0))):
            assert np.allclose(mom[key][y, x], want, rtol=1e-12, atol=1e-14), key


def test_order_two_is_exact_for_a_quadratic_kernel():
    """w(d) = 2 + b·d − ½ dᵀ Q d (positive within the reach) is its own second-order expansion: the order-2 moment
    gather equals the per-sample sum (1e-10); order 1 does not (its Hessian term is missing)."""
    smp = noisy()
    mom = moments.pixel_moments(smp)
    q = np.array([[0.02, 0.005], [0.005, 0.015]])
    b = np.array([0.03, -0.02])

    def taylor(d, qs):
        w = 2 + d @ b - 0.5 * np.einsum("...a,ab,...b->...", d, q, d)
        grad = b - d @ q
        return w, grad, np.broadcast_to(-np.array([q[0, 0], q[0, 1], q[1, 1]]), w.shape + (3,))

    qs = np.zeros((1, len(YS), 2, 2))  # unused by the quadratic kernel
    got = moments.gather_moments(mom, qs, YS, XS, orders=(1, 2), taylor=taylor)
    for j, (y, x) in enumerate(zip(YS, XS)):
        want = direct(smp, lambda d: 2 + d @ b - 0.5 * np.einsum("na,ab,nb->n", d, q, d), y, x)
        assert np.allclose(got[1, 0, j], want, rtol=1e-10, atol=0), (y, x, got[1, 0, j], want)
        assert not np.allclose(got[0, 0, j], want, rtol=1e-6, atol=0)


def test_the_per_sample_gather_is_sample5d_s_cov2_at_samples():
    """gather_samples with Q = A (I + D A)⁻¹ equals sample5d.gather_5d with Σ_s = cov2 on the pixel block (its
    "cov2 at samples" control) to 1e-10, and the precisions are precision_5d's pixel block."""
    smp = noisy(n=5)
    h, w = smp.shape[:2]
    rnd = np.random.default_rng(4)
    cov2 = np.stack([0.01 + 0.05 * rnd.random((h, w)), 0.01 * rnd.random((h, w)), 0.01 + 0.05 * rnd.random((h, w))], -1)
    sig = np.zeros((h, w, 5, 5))
    sig[..., 0, 0], sig[..., 0, 1], sig[..., 1, 0], sig[..., 1, 1] = cov2[..., 0], cov2[..., 1], cov2[..., 1], cov2[..., 2]
    ks = [0.7, 5.0]
    f = moments.cov2_matrix(cov2[YS, XS])
    qs = np.stack([moments.precisions(f, k, True) for k in ks])
    for i, k in enumerate(ks):
        assert np.allclose(qs[i], sample5d.precision_5d(sig[YS, XS], k)[..., :2, :2], rtol=1e-12, atol=0)
    got = moments.gather_samples(smp, qs, YS, XS, batch=3)
    want = sample5d.gather_5d(smp, sig, ks, YS, XS)
    assert np.allclose(got, want, rtol=1e-10, atol=0)


def test_today_at_the_pixel_centres_is_sample5d_s_image_gather():
    """With every sample at its pixel's centre (x̄ = centre, equal counts), 'today' (order 0 of A) is gather_image."""
    smp = noisy(n=4)
    h, w = smp.shape[:2]
    y, x = np.mgrid[0:h, 0:w]
    smp[..., 0], smp[..., 1] = x[..., None] + 0.5, y[..., None] + 0.5
    cov2 = np.broadcast_to([0.02, 0.004, 0.03], (h, w, 3))
    mom = moments.pixel_moments(smp)
    qa = moments.precisions(moments.cov2_matrix(cov2[YS, XS]), 3.0, False)[None]
    got = moments.gather_moments(mom, qa, YS, XS, orders=(0,))[0, 0]
    want = sample5d.gather_image(smp[..., 5:].mean(2), cov2, 3.0, np.ones((h, w), bool))[YS, XS]
    assert np.allclose(got, want, rtol=1e-12, atol=0)


def test_the_expansion_converges_to_the_per_sample_gather_as_the_kernel_widens():
    """Gaussian kernels of deviation σ = 1, 2, 4, 8 px: the order-o gather's distance to the per-sample one falls
    with σ, order 2 faster than 6× a doubling of σ from 2 px on (its first neglected term is third order in δ/σ,
    8×), and at σ ≥ 1 px order 2 is closer than order 1, order 1 than order 0. A constant is exact at every order."""
    smp = noisy()
    mom = moments.pixel_moments(smp)
    errs = []
    for sig in (1.0, 2.0, 4.0, 8.0):
        q = np.broadcast_to(np.eye(2) / sig ** 2, (1, len(YS), 2, 2)).copy()
        ex = moments.gather_samples(smp, q, YS, XS)
        errs.append([np.abs(g - ex).max() for g in moments.gather_moments(mom, q, YS, XS)])
    errs = np.array(errs)
    assert (np.diff(errs, axis=0) < 0).all(), errs
    assert (errs[1:-1, 2] / errs[2:, 2] > 6).all(), errs
    assert (errs[:, 2] < errs[:, 1]).all() and (errs[:, 1] < errs[:, 0]).all(), errs
    smp[..., 5:] = [0.3, 0.5, 0.7]
    q = np.broadcast_to(np.eye(2) / 0.6 ** 2, (1, len(YS), 2, 2)).copy()
    assert np.allclose(moments.gather_moments(moments.pixel_moments(smp), q, YS, XS), [0.3, 0.5, 0.7], rtol=0, atol=1e-12)


def test_the_fit_sums_give_the_constant_gathers():
    """The constant fit of fit_sums_samples / fit_sums_moments is gather_samples / gather_moments (1e-10)."""
    smp = noisy()
    mom = moments.pixel_moments(smp)
    qs = np.stack([moments.precisions(np.broadcast_to(np.eye(2) * 0.03, (len(YS), 2, 2)), k, True) for k in (0.5, 4.0)])
    assert np.allclose(moments.solve(moments.fit_sums_samples(smp, qs, YS, XS, batch=3), False), moments.gather_samples(smp, qs, YS, XS), rtol=1e-10, atol=0)
    ref = moments.gather_moments(mom, qs, YS, XS)
    for o in moments.ORDERS:
        assert np.allclose(moments.solve(moments.fit_sums_moments(mom, qs, YS, XS, o), False), ref[o], rtol=1e-10, atol=0), o


def test_the_moment_linear_fit_is_exact_for_a_flat_kernel_and_the_plane_is_recovered():
    """With a constant kernel (Q = 0) every sum is a polynomial of degree ≤ 2 in δ: the order-2 moment sums equal the
    sample sums (1e-10), order 1 does not. On a noise-free plane L = a + b·x the per-sample linear fit returns the
    plane at the centre (1e-10) where the constant fit does not, and gather.rs's rule (means at x̄) does too."""
    smp = noisy()
    mom = moments.pixel_moments(smp)
    flat = np.zeros((1, len(YS), 2, 2))
    want = moments.fit_sums_samples(smp, flat, YS, XS)
    got2, got1 = (moments.fit_sums_moments(mom, flat, YS, XS, o) for o in (2, 1))
    for key in want:
        assert np.allclose(got2[key], want[key], rtol=1e-10, atol=1e-12), key
    assert not np.allclose(got1["wdd"], want["wdd"], rtol=1e-6, atol=0)
    b = np.array([[0.02, -0.01], [0.01, 0.03], [-0.015, 0.005]])  # per channel, per px
    smp[..., 5:] = 1.0 + smp[..., :2] @ b.T
    mom = moments.pixel_moments(smp)
    plane = 1.0 + np.stack([XS + 0.5, YS + 0.5], -1) @ b.T
    q = np.broadcast_to(np.eye(2) / 4.0, (1, len(YS), 2, 2)).copy()
    assert np.allclose(moments.solve(moments.fit_sums_samples(smp, q, YS, XS), True), plane, rtol=1e-10, atol=0)
    assert not np.allclose(moments.solve(moments.fit_sums_samples(smp, q, YS, XS), False), plane, rtol=1e-4, atol=0)
    assert np.allclose(moments.solve(moments.fit_sums_renderer(mom, q, YS, XS), True), plane, rtol=1e-10, atol=0)


def test_the_renderer_weight_averages_a_narrow_kernel_over_the_pixel():
    """renderer_weight: a kernel of primal std ≥ 1 px is taken at the source's centre; a narrower one is the mean of
    the kernel over the 4×4 midpoints (gather.rs's pixel_average), checked against an explicit double loop."""
    o = np.array([1.0, -2.0])
    wide = np.broadcast_to(np.linalg.inv(np.diag([1.5, 1.1])), (1, 1, 2, 2))
    assert np.allclose(moments.renderer_weight(wide, o), np.exp(-0.5 * o @ wide[0, 0] @ o), rtol=1e-14)
    narrow = np.broadcast_to(np.linalg.inv(np.array([[0.6, 0.1], [0.1, 2.0]])), (1, 1, 2, 2))
    pts = [o + [(a + 0.5) / 4 - 0.5, (c + 0.5) / 4 - 0.5] for a in range(4) for c in range(4)]
    want = np.mean([np.exp(-0.5 * p @ narrow[0, 0] @ p) for p in pts])
    assert np.allclose(moments.renderer_weight(narrow, o), want, rtol=1e-14)


if __name__ == "__main__":
    for name, fn in sorted(globals().items()):
        if name.startswith("test_") and callable(fn):
            fn()
            print("ok", name)
