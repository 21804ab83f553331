#!/usr/bin/env python3
"""Self-tests of sample5d.py's 5D weight and gathers (no rendering): python bench/regions/test_sample5d.py"""
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import sample5d  # noqa: E402


def sheared(sigma2, s, lam=0.0):
    """Σ_s of L(p, l) = f(p_x + s l_u), f of spectral variance sigma2 (plus lam on l_u, a second component)."""
    m = np.zeros((5, 5))
    m[0, 0], m[0, 2], m[2, 0], m[2, 2] = sigma2, s * sigma2, s * sigma2, s * s * sigma2 + lam
    return m


def test_weight_is_the_window_integral_of_the_kernel():
    """Oracle: the integral ∫ N(s; m, D) exp(−2π² k (s − s_i)ᵀ Σ (s − s_i)) ds by quadrature on the (p_x, l_u) plane
    (the other axes carry no offset), against the closed form, as ratios to the weight at Δ = 0: within 1e-4."""
    k = 1.7
    sig = sheared(0.02, 1.5, lam=0.01)
    q = sample5d.precision_5d(sig, k)
    a = 4 * np.pi ** 2 * k * sample5d.floor(sig)[np.ix_([0, 2], [0, 2])]
    d = sample5d.WINDOW[[0, 2]]
    g = np.linspace(-12, 12, 1201)
    X, U = np.meshgrid(g, g, indexing="ij")
    win = np.exp(-0.5 * (X * X / d[0] + U * U / d[1]))

    def integral(xi, ui):
        ex, eu = X - xi, U - ui
        return (win * np.exp(-0.5 * (a[0, 0] * ex * ex + 2 * a[0, 1] * ex * eu + a[1, 1] * eu * eu))).sum()

    i0 = integral(0.0, 0.0)
    for xi, ui in [(0.7, 0.0), (0.0, 0.6), (-1.3, 0.4), (2.0, -0.9), (3.5, 1.0)]:
        want = integral(xi, ui) / i0
        got = sample5d.weight_5d(np.array([xi, 0, ui, 0, 0.0]), q) / sample5d.weight_5d(np.zeros(5), q)
        assert abs(got / want - 1) < 1e-4, (xi, ui, got, want)


def test_no_lens_or_time_frequency_ignores_lens_and_time():
    """Σ_s without lens or time frequency: the weight does not depend on l or t, and on the pixel axes it is the
    Gaussian of covariance D_xy + (4π² k Σ_xy)⁻¹."""
    sig = np.zeros((5, 5))
    sig[:2, :2] = [[0.03, 0.01], [0.01, 0.02]]
    k = 2.0
    q = sample5d.precision_5d(sig, k)
    base = np.array([0.8, -0.5, 0, 0, 0])
    w0 = sample5d.weight_5d(base, q)
    for lt in ([0.9, 0, 0], [0, -0.7, 0.4], [0.3, 0.3, -0.5]):
        assert abs(sample5d.weight_5d(base + np.r_[0, 0, lt], q) / w0 - 1) < 1e-12
    c = np.diag(sample5d.WINDOW[:2]) + np.linalg.inv(4 * np.pi ** 2 * k * sample5d.floor(sig)[:2, :2])
    want = np.exp(-0.5 * base[:2] @ np.linalg.solve(c, base[:2]))
    assert abs(w0 / want - 1) < 1e-12


def test_the_kernel_follows_the_shear():
    """A sheared light field f(p_x + s l_u): at the same lens offset the sample on the shear line p_x = −s l_u
    weighs more than the one at the pixel centre, and far more (factor > 10 at l_u = 0.8) than its mirror image
    p_x = +s l_u off the line."""
    s = 3.0
    q = sample5d.precision_5d(sheared(0.2, s), 1.0)
    for lu in (0.3, 0.5):
        on = sample5d.weight_5d(np.array([-s * lu, 0, lu, 0, 0]), q)
        off = sample5d.weight_5d(np.array([0.0, 0, lu, 0, 0]), q)
        assert on > off
    on = sample5d.weight_5d(np.array([-s * 0.8, 0, 0.8, 0, 0]), q)
    off = sample5d.weight_5d(np.array([s * 0.8, 0, 0.8, 0, 0]), q)
    assert on > 10 * off, (on, off)


def samples_of(f, h=12, w=14, n=16, seed=3):
    """Uniform samples (pixel jitter, unit lens disc, shutter) of the light field f(x, y, lu, lv, t) -> RGB."""
    rnd = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    jx, jy = rnd.random((h, w, n)), rnd.random((h, w, n))
    r, ph = np.sqrt(rnd.random((h, w, n))), 2 * np.pi * rnd.random((h, w, n))
    s = np.stack([x[..., None] + jx, y[..., None] + jy, r * np.cos(ph), r * np.sin(ph), rnd.random((h, w, n))], -1)
    return np.concatenate([s, f(s)], -1)


def test_constant_radiance_is_reconstructed_exactly():
    smp = samples_of(lambda s: np.broadcast_to(np.array([0.3, 0.5, 0.7]), s.shape[:-1] + (3,)))
    h, w = smp.shape[:2]
    sig = np.broadcast_to(sheared(0.05, 2.0, 0.01), (h, w, 5, 5)).copy()
    yy, xx = np.mgrid[2:h - 2, 3:w - 1]
    out = sample5d.gather_5d(smp, sig, [0.5, 2.0], yy.ravel(), xx.ravel(), batch=7)
    assert np.allclose(out, [0.3, 0.5, 0.7], rtol=0, atol=1e-12)
    means = smp[..., 5:].mean(2)
    img = sample5d.gather_image(means, np.full((h, w, 3), 0.01), 1.0, np.ones((h, w), bool))
    assert np.allclose(img, [0.3, 0.5, 0.7], rtol=0, atol=1e-12)


def test_the_batched_gather_is_the_direct_sum():
    """gather_5d (all k at once through the monomials) against Σ w_i L_i / Σ w_i with weight_5d sample by sample,
    on random radiance and per-pixel Σ_s, at a corner pixel (the reach cut by the image edge) and an inner one."""
    rnd = np.random.default_rng(5)
    smp = samples_of(lambda s: rnd.random(s.shape[:-1] + (3,)), h=20, w=20, n=4)
    h, w = smp.shape[:2]
    sig = np.array([[sheared(0.01 + 0.1 * rnd.random(), 4 * rnd.random() - 2, 0.02 * rnd.random()) for _ in range(w)] for _ in range(h)])
    sig[..., 4, 4] = 0.05
    sig[..., 0, 4] = sig[..., 4, 0] = 0.01
    ks = [0.5, 3.0]
    pix = [(0, 0), (11, 9), (19, 3)]
    out = sample5d.gather_5d(smp, sig, ks, [p[0] for p in pix], [p[1] for p in pix], batch=2)
    for j, (y, x) in enumerate(pix):
        m = np.array([x + 0.5, y + 0.5, 0, 0, 0.5])
        near = [(yy, xx) for yy in range(h) for xx in range(w) if (yy - y) ** 2 + (xx - x) ** 2 <= sample5d.RADIUS ** 2]
        s = np.concatenate([smp[yy, xx] for yy, xx in near])
        for i, k in enumerate(ks):
            wt = sample5d.weight_5d(s[:, :5] - m, sample5d.precision_5d(sig[y, x], k))
            want = (wt[:, None] * s[:, 5:]).sum(0) / wt.sum()
            assert np.allclose(out[i, j], want, rtol=1e-10, atol=0), (y, x, k, out[i, j], want)


def test_the_shear_check_recovers_a_known_shear():
    """L = f(p + S l + v t), f a smooth texture whose gradient turns over the image: the fitted Sᵀ (and v) equal the
    true ones within 0.05; Σ_s built from the same shear gives them exactly through Σ_lp Σ_pp⁻¹."""
    S = np.array([[-0.8, 0.1], [0.05, 0.9]])
    v = np.array([2.0, -1.0])

    def f(s):
        p, l, t = s[..., :2], s[..., 2:4], s[..., 4]
        q = p + l @ S.T + t[..., None] * v
        lum = 1 + 0.3 * np.sin(0.3 * q[..., 0]) + 0.3 * np.cos(0.25 * q[..., 1])
        return np.repeat(lum[..., None], 3, -1)

    smp = samples_of(f, h=30, w=30, n=64)
    smp[..., 5:] += 0.05 * np.random.default_rng(8).standard_normal(smp[..., 5:].shape)  # the renders' noise
    h, w = smp.shape[:2]
    # Σ_s of the shear: spectrum on Ω_l = Sᵀ Ω_p, Ω_t = vᵀ Ω_p.
    M = np.zeros((5, 2))
    M[:2] = np.eye(2)
    M[2:4] = S.T
    M[4] = v
    sig = np.broadcast_to(M @ np.array([[0.02, 0.004], [0.004, 0.01]]) @ M.T, (h, w, 5, 5))
    pix = [(y, x) for y in range(2, h - 2) for x in range(2, w - 2)]
    lens = sample5d.shear_check(smp, sig, pix, (2, 3), lambda s: None, "test")
    assert np.allclose(lens["fitted"], S.T, atol=0.05) and abs(lens["ratio"] - 1) < 0.03, lens
    assert np.allclose(lens["sigma_s_median"], S.T, atol=1e-9), lens
    M[2:4] = -S.T  # Σ_s with the opposite lens shear: the ratio says so
    wrong = np.broadcast_to(M @ np.array([[0.02, 0.004], [0.004, 0.01]]) @ M.T, (h, w, 5, 5))
    assert abs(sample5d.shear_check(smp, wrong, pix, (2, 3), lambda s: None, "test")["ratio"] + 1) < 0.03
    tm = sample5d.shear_check(smp, sig, pix, (4,), lambda s: None, "test")
    assert abs(tm["ratio"] - 1) < 0.03 and np.allclose(tm["fitted"], [v], atol=0.05) and np.allclose(tm["sigma_s_median"], [v], atol=1e-9), tm


if __name__ == "__main__":
    for name, fn in sorted(globals().items()):
        if name.startswith("test_") and callable(fn):
            fn()
            print("ok", name)
