#!/usr/bin/env python3
"""Does the per-sample image kernel's gain survive as per-pixel moments? (issue 6, session 19, offline)

sample19 (sample5d.py, "cov2 at samples") found today's cov2 kernel applied to each SAMPLE at its film position
0.78× (64 spp) / 0.84× (256 spp) the relMSE of the kernel applied to the pixel means. The renderer keeps no sample
list; per pixel it could keep moments of the samples' offsets δ = x_s − x̄ from their mean position x̄:

  n, x̄, S0 = Σ L, S1 = Σ δ L (2 × RGB), S2 = Σ δδᵀ L (3 × RGB), T2 = Σ δδᵀ (3)

and expand the per-sample weight of the target pixel p about x̄ of the source pixel q, d = x̄ − m_p:

  w(d + δ) ≈ w(d) + ∇w(d)·δ + ½ δᵀ H(d) δ,  ∇w = −w Q d,  H = w ((Qd)(Qd)ᵀ − Q)   (w = exp(−½ dᵀ Q d))

so that Σ_s w L_s ≈ w S0 + ∇w·S1 + ½ ⟨H, S2⟩ and Σ_s w ≈ w n + ½ ⟨H, T2⟩ (Σ δ = 0). Orders 0, 1, 2.

Kernels (per target pixel, F = cov2 + the 8/3 px floor, A = 4π² k F):
  * "renderer": gather.rs's pixel_weight (exp(−½ dᵀ A d) at the source's centre, or its 4×4 midpoint average over
    the source pixel for a kernel narrower than 1 px), each pixel's mean at its mean sample position x̄ (the linear
    fit's offsets); "image": sample5d's (a), A at the centres; "today": A at x̄, weighted by the sample count;
  * the per-sample kernel Q = A (I + D A)⁻¹, D = I/12 (sample5d's "cov2 at samples": the kernel integrated over the
    target pixel's box): "samples" exact, sample by sample; "m0", "m1", "m2" its moment expansions.
  Q's primal covariance is A⁻¹ + D: narrowed by the box's variance D it is A⁻¹, (a)'s kernel at the same k (the
  "narrowed" control of the brief is "image" at the per-sample oracle's k).
  Each of renderer, samples and m0–m2 also with gather.rs's linear fit ("_lin": the plane through the values at their
  offsets, valued at the centre; from the moments, the fit's sums Σ w p(d) (L) expanded by the product rule).

Errors and protocol as sample5d.py (its loaders, regions, pixel subsets, reference, oracle constant k per method and
region; bias² / variance over the seeds). k on a grid of factors √2 (sample5d's 2).

Usage: .venv/bin/python bench/regions/moments.py --dumps /tmp/s19dump --spp 64 [--per-region 600] [--seeds 1,2,3]
       [--json bench/regions/moments.json] [--label spp64]
"""
import argparse
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import sample5d  # noqa: E402
from sample5d import decompose, run  # noqa: E402

BOX = 1.0 / 12.0  # the pixel box's variance per axis
ORDERS = (0, 1, 2)


def cov2_matrix(cov2):
    """cov2 (…×3: xx, xy, yy) as floored 2×2 matrices (GaussianFilter's floor)."""
    m = np.stack([np.stack([cov2[..., 0], cov2[..., 1]], -1), np.stack([cov2[..., 1], cov2[..., 2]], -1)], -2)
    return sample5d.floor(m)


def precisions(f, k, per_sample):
    """The weight's precision of the floored cov2 `f` (…×2×2) at k: A = 4π² k F (today's kernel, eq. 5.8's
    "filter = inverse spectrum") or, per_sample, Q = A (I + D A)⁻¹ (A's kernel integrated over the target's box)."""
    a = 4 * np.pi ** 2 * k * f
    if not per_sample:
        return a
    q = a @ np.linalg.inv(np.eye(2) + BOX * a)
    return 0.5 * (q + np.swapaxes(q, -1, -2))


def mono(d):
    """The quadratic monomials (xx, xy, yy) of offsets d (…×2)."""
    return np.stack([d[..., 0] * d[..., 0], d[..., 0] * d[..., 1], d[..., 1] * d[..., 1]], -1)


def quad(q3, m3):
    """⟨M, S⟩ for a symmetric M given as (xx, xy, yy) and S's monomial sums (xx, xy, yy) (the xy term twice)."""
    return q3[..., 0] * m3[..., 0] + 2 * q3[..., 1] * m3[..., 1] + q3[..., 2] * m3[..., 2]


def pixel_moments(samples, rows=16):
    """Per pixel n, x̄ (2), S0 (3), S1 (2×3), S2 (3×3, rows xx, xy, yy), T2 (3) of the finite samples (H×W×N×8);
    a pixel without samples gets x̄ at its centre and zero sums."""
    H, W = samples.shape[:2]
    out = {"n": np.zeros((H, W)), "xbar": np.zeros((H, W, 2)), "s0": np.zeros((H, W, 3)), "s1": np.zeros((H, W, 2, 3)),
           "s2": np.zeros((H, W, 3, 3)), "t2": np.zeros((H, W, 3))}
    for r0 in range(0, H, rows):
        s = np.asarray(samples[r0:r0 + rows], dtype=np.float64)
        L = s[..., 5:8]
        fin = np.isfinite(L).all(-1)
        n = fin.sum(2)
        L = np.where(fin[..., None], L, 0.0)
        p = np.where(fin[..., None], s[..., :2], 0.0)
        y, x = np.mgrid[r0:r0 + len(s), 0:W]
        xbar = np.where(n[..., None] > 0, p.sum(2) / np.maximum(n, 1)[..., None], np.stack([x + 0.5, y + 0.5], -1))
        d = np.where(fin[..., None], p - xbar[:, :, None], 0.0)
        m = mono(d)
        sl = slice(r0, r0 + len(s))
        out["n"][sl], out["xbar"][sl], out["s0"][sl] = n, xbar, L.sum(2)
        out["s1"][sl] = np.einsum("hwna,hwnc->hwac", d, L)
        out["s2"][sl] = np.einsum("hwna,hwnc->hwac", m, L)
        out["t2"][sl] = m.sum(2)
    return out


def gaussian_taylor(d, q):
    """w = exp(−½ dᵀ Q d), ∇w = −w Q d, H = w ((Qd)(Qd)ᵀ − Q) as (xx, xy, yy), for d (…×2), Q (…×2×2)."""
    g = np.einsum("...ab,...b->...a", q, d)
    w = np.exp(-0.5 * (d * g).sum(-1))
    hess = w[..., None] * (mono(g) - np.stack([q[..., 0, 0], q[..., 0, 1], q[..., 1, 1]], -1))
    return w, -w[..., None] * g, hess


def expanded_sums(w, grad, hess, mom, order):
    """Σ_s w(x_s) L_s and Σ_s w(x_s) of one source pixel's moments `mom` (dict of the pixel_moments arrays at the
    source, broadcast against w) from the kernel's value, gradient and Hessian at x̄, to `order`."""
    num = w[..., None] * mom["s0"]
    den = w * mom["n"]
    if order >= 1:
        num = num + np.einsum("...a,...ac->...c", grad, mom["s1"])
    if order >= 2:
        num = num + 0.5 * np.einsum("...a,...ac->...c", hess * np.array([1.0, 2.0, 1.0]), mom["s2"])
        den = den + 0.5 * quad(hess, mom["t2"])
    return num, den


def sources(mom, ys, xs):
    """Per pixel offset (dy, dx) within RADIUS: the offsets d = x̄_q − m_p of the sources q = p + (dx, dy) from the
    targets' centres m_p, and the sources' moments (zero where q is outside the image)."""
    H, W = mom["n"].shape
    m = np.stack([xs + 0.5, ys + 0.5], -1)
    for dy, dx in sample5d.offsets():
        qy, qx = ys + dy, xs + dx
        ok = (qx >= 0) & (qx < W) & (qy >= 0) & (qy < H)
        if not ok.any():
            continue
        cy, cx = np.clip(qy, 0, H - 1), np.clip(qx, 0, W - 1)
        src = {key: np.where(ok.reshape((-1,) + (1,) * (v.ndim - 2)), v[cy, cx], 0.0) for key, v in mom.items()}
        yield dy, dx, src["xbar"] - m, src


def gather_moments(mom, qs, ys, xs, orders=ORDERS, taylor=gaussian_taylor):
    """The moment gathers at the targets (ys, xs) for the precisions qs (K×n×2×2): (len(orders), K, n, 3). The kernel
    about the target's centre m_p evaluated at each source's x̄ (d = x̄_q − m_p) and expanded in the source's δ."""
    num = np.zeros((len(orders),) + qs.shape[:2] + (3,))
    den = np.zeros((len(orders),) + qs.shape[:2])
    for _, _, d, src in sources(mom, np.asarray(ys), np.asarray(xs)):
        w, grad, hess = taylor(d, qs)
        for i, o in enumerate(orders):
            a, b = expanded_sums(w, grad, hess, src, o)
            num[i] += a
            den[i] += b
    return num / den[..., None]


def gather_samples(samples, qs, ys, xs, batch=64):
    """The per-sample gather Σ_s w(x_s − m_p) L_s / Σ_s w(x_s − m_p), w = exp(−½ dᵀ Q_p d), over the samples of the
    pixels within RADIUS of each target: (K, n, 3). Non-finite samples get no weight."""
    H, W = samples.shape[:2]
    ys, xs = np.asarray(ys), np.asarray(xs)
    c = -0.5 * np.stack([qs[..., 0, 0], 2 * qs[..., 0, 1], qs[..., 1, 1]], -1)  # K×n×3
    out = np.zeros(qs.shape[:2] + (3,))
    for b0 in range(0, len(ys), batch):
        py, px = ys[b0:b0 + batch], xs[b0:b0 + batch]
        cb = np.moveaxis(c[:, b0:b0 + batch], 0, -1)  # b×3×K
        m = np.stack([px + 0.5, py + 0.5], -1)
        num = np.zeros((len(py), qs.shape[0], 3))
        den = np.zeros((len(py), qs.shape[0]))
        for dy, dx in sample5d.offsets():
            qy, qx = py + dy, px + dx
            ok = (qx >= 0) & (qx < W) & (qy >= 0) & (qy < H)
            if not ok.any():
                continue
            s = np.asarray(samples[np.clip(qy, 0, H - 1), np.clip(qx, 0, W - 1)], dtype=np.float64)  # b×N×8
            L = s[..., 5:8]
            fin = np.isfinite(L).all(-1) & ok[:, None]
            L = np.where(fin[..., None], L, 0.0)
            d = np.where(fin[..., None], s[..., :2] - m[:, None], 0.0)
            wt = np.exp(np.matmul(mono(d), cb)) * fin[..., None]  # b×N×K
            num += np.matmul(np.swapaxes(wt, 1, 2), L)
            den += wt.sum(1)
        out[:, b0:b0 + batch] = np.moveaxis(num / den[..., None], 1, 0)
    return out


AGGREGATE_MIN_STD = 1.0  # gather.rs: a kernel narrower than this (primal std, px) is averaged over each pixel
SUB = 4  # gather.rs's pixel_average: SUB × SUB midpoints
MIN_SPREAD = 0.25  # gather.rs: the linear fit's least spread (px²) along a direction to fit its slope


def sums_of(w, d, m):
    """The fit's weighted sums of weights w (…), offsets d (…×2) and values m (…×3), summed over axis -1 of w."""
    return {"w": w.sum(-1), "wd": np.einsum("...n,...na->...a", w, d), "wdd": np.einsum("...n,...na->...a", w, mono(d)),
            "wm": np.einsum("...n,...nc->...c", w, m), "wmd": np.einsum("...n,...nc,...na->...ca", w, m, d)}


def add_sums(acc, s):
    for key, v in s.items():
        acc[key] = acc[key] + v if key in acc else v
    return acc


def solve(s, linear):
    """gather.rs's FitSums::solve without the glint guard: the weighted mean, or the plane through the values at
    their offsets valued at d = 0, its slope over the directions whose weighted position variance is ≥ MIN_SPREAD
    (constant where none is, or where the plane is negative or not finite)."""
    const = s["wm"] / s["w"][..., None]
    if not linear:
        return const
    db = s["wd"] / s["w"][..., None]
    c3 = s["wdd"] / s["w"][..., None] - mono(db)
    c = np.stack([np.stack([c3[..., 0], c3[..., 1]], -1), np.stack([c3[..., 1], c3[..., 2]], -1)], -2)
    lam, e = np.linalg.eigh(c)
    inv = np.where(lam >= MIN_SPREAD, 1.0 / np.where(lam >= MIN_SPREAD, lam, 1.0), 0.0)
    g = np.einsum("...ak,...k,...bk,...b->...a", e, inv, e, db)  # C⁺ d̄
    u0 = (1 + (g * db).sum(-1)) / s["w"]
    u = -g / s["w"][..., None]
    val = u0[..., None] * s["wm"] + np.einsum("...a,...ca->...c", u, s["wmd"])
    bad = ~((val >= 0) & np.isfinite(val)).all(-1) | (lam < MIN_SPREAD).all(-1)
    return np.where(bad[..., None], const, val)


def renderer_weight(qa, o):
    """gather.rs's pixel_weight for the source at centre offset o (2,) from the target's centre: exp(−½ oᵀ A o), or
    where A's narrowest primal std is below AGGREGATE_MIN_STD its average over SUB × SUB midpoints of the source
    pixel; points beyond RADIUS count 0. qa: K×n×2×2, returns K×n."""
    min_var = 1.0 / np.linalg.eigvalsh(qa)[..., -1]
    at = lambda p: np.exp(-0.5 * np.einsum("a,...ab,b->...", p, qa, p)) * (p @ p <= sample5d.RADIUS ** 2)
    mid = (np.arange(SUB) + 0.5) / SUB - 0.5
    avg = sum(at(o + np.array([a, b])) for a in mid for b in mid) / SUB ** 2
    return np.where(min_var >= AGGREGATE_MIN_STD ** 2, at(np.asarray(o, float)), avg)


def fit_sums_renderer(mom, qa, ys, xs):
    """gather.rs's sums: each pixel's mean at its mean sample position x̄ weighted by renderer_weight (not by count)."""
    acc = {}
    for dy, dx, d, src in sources(mom, ys, xs):
        w = renderer_weight(qa, np.array([dx, dy], float)) * (src["n"] > 0)
        mean = src["s0"] / np.maximum(src["n"], 1)[:, None]
        acc = add_sums(acc, sums_of(w[..., None], d[:, None], mean[:, None]))
    return acc


def fit_sums_samples(samples, qs, ys, xs, batch=64):
    """The fit's sums over the samples themselves (weights exp(−½ dᵀ Q_p d), d = x_s − m_p): the per-sample gather
    (constant) and the local linear regression through the samples (linear). Arrays K×n×…"""
    H, W = samples.shape[:2]
    out = None
    for b0 in range(0, len(ys), batch):
        py, px = ys[b0:b0 + batch], xs[b0:b0 + batch]
        qb = qs[:, b0:b0 + batch]
        m = np.stack([px + 0.5, py + 0.5], -1)
        acc = {}
        for dy, dx in sample5d.offsets():
            qy, qx = py + dy, px + dx
            ok = (qx >= 0) & (qx < W) & (qy >= 0) & (qy < H)
            if not ok.any():
                continue
            s = np.asarray(samples[np.clip(qy, 0, H - 1), np.clip(qx, 0, W - 1)], dtype=np.float64)
            L = s[..., 5:8]
            fin = np.isfinite(L).all(-1) & ok[:, None]
            L = np.where(fin[..., None], L, 0.0)
            d = np.where(fin[..., None], s[..., :2] - m[:, None], 0.0)
            w = np.exp(-0.5 * np.einsum("bna,kbac,bnc->kbn", d, qb, d)) * fin
            acc = add_sums(acc, sums_of(w, d, L))
        out = acc if out is None else {key: np.concatenate([out[key], v], 1) for key, v in acc.items()}
    return out


# The fit's position monomials p(d) and their gradients and Hessians (xx, xy, yy): 1, dx, dy, dx², dx dy, dy².
def poly_taylor(d):
    z, o = np.zeros(d.shape[:-1]), np.ones(d.shape[:-1])
    x, y = d[..., 0], d[..., 1]
    val = [o, x, y, x * x, x * y, y * y]
    grad = [(z, z), (o, z), (z, o), (2 * x, z), (y, x), (z, 2 * y)]
    hess = [(0, 0, 0), (0, 0, 0), (0, 0, 0), (2, 0, 0), (0, 1, 0), (0, 0, 2)]
    return [(v, np.stack(g, -1), np.array(h, float)) for v, g, h in zip(val, grad, hess)]


def fit_sums_moments(mom, qs, ys, xs, order, taylor=gaussian_taylor):
    """The fit's sums Σ_s w(d_s) p(d_s) (and × L_s) from the moments: φ = w p expanded to `order` in δ about x̄
    (product rule: ∇φ = p ∇w + w ∇p, H_φ = p H_w + ∇w ∇pᵀ + ∇p ∇wᵀ + w H_p), as expanded_sums."""
    acc = {}
    for _, _, d, src in sources(mom, ys, xs):
        w, gw, hw = taylor(d, qs)
        terms = []
        for p, gp, hp in poly_taylor(d):
            phi = w * p
            gphi = p[..., None] * gw + w[..., None] * gp
            cross = np.stack([2 * gw[..., 0] * gp[..., 0], gw[..., 0] * gp[..., 1] + gw[..., 1] * gp[..., 0], 2 * gw[..., 1] * gp[..., 1]], -1)
            hphi = p[..., None] * hw + cross + w[..., None] * hp
            terms.append(expanded_sums(phi, gphi, hphi, src, order))
        (n0, d0), (n1, d1), (n2, d2) = terms[:3]
        s = {"w": d0, "wd": np.stack([d1, d2], -1), "wdd": np.stack([t[1] for t in terms[3:]], -1), "wm": n0,
             "wmd": np.stack([n1, n2], -1)}
        acc = add_sums(acc, s)
    return acc


def scan(errs, sel, ks):
    rows = [{"k": ks[i] if len(errs) > 1 else None, "bias2": float(b[sel].mean()), "variance": float(v[sel].mean()),
             "rel_mse": float(b[sel].mean() + v[sel].mean())} for i, (b, v) in enumerate(errs)]
    return {"oracle": min(rows, key=lambda r: r["rel_mse"]), "scan": rows}


TABLE = ["image", "renderer", "samples", "m0", "m1", "m2", "renderer_lin", "samples_lin", "m1_lin"]


def table(res, kernel_std):
    """The README's tables from one JSON entry: per region each method's oracle relMSE ×1e-4 (k; bias² / variance)
    and its ratio to the renderer's constant fit; then the image's scan over k (one k for the image)."""
    f = lambda x: "%.3g" % (x * 1e4)
    rows = ["| region | own | " + " | ".join(TABLE) + " |", "|---" * (len(TABLE) + 2) + "|"]
    named = [(n, {m: e[m]["oracle"] for m in e}) for n, e in res["regions"].items()]
    named += [("image, regions' k", {m: dict(res["image"][m]["region_oracle_k"], k=None) for m in res["image"]}),
              ("image, one k", {m: res["image"][m]["one_k"] for m in res["image"]})]
    for n, e in named:
        base = e["renderer"]["rel_mse"]
        cell = lambda o: "%s (%s%s / %s) %.2f" % (f(o["rel_mse"]), "" if o["k"] is None else "k %.3g; " % o["k"], f(o["bias2"]), f(o["variance"]), o["rel_mse"] / base)
        label = n if n.startswith("image") else "%s (%d)" % (n, round(res["fractions"][n] * 76800))
        rows.append("| %s | %s | " % (label, f(e["own"]["rel_mse"])) + " | ".join(cell(e[m]) for m in TABLE) + " |")
    rows += ["", "| k | narrow / wide primal std of A (px, median) | renderer | samples / renderer | samples_lin / renderer_lin | m1 / renderer | image (a) / renderer | samples: bias² / variance vs renderer |", "|---" * 7 + "|"]
    sc = {m: res["image"][m]["scan"] for m in res["image"]}
    for i, k in enumerate(res["ks"]):
        r, sm = sc["renderer"][i], sc["samples"][i]
        rows.append("| %.3g | %.2f / %.2f | %s | %.3f | %.3f | %.3f | %.3f | %s / %s vs %s / %s |" % (
            k, kernel_std[i][0], kernel_std[i][1], f(r["rel_mse"]), sm["rel_mse"] / r["rel_mse"], sc["samples_lin"][i]["rel_mse"] / sc["renderer_lin"][i]["rel_mse"],
            sc["m1"][i]["rel_mse"] / r["rel_mse"], sc["image"][i]["rel_mse"] / r["rel_mse"], f(sm["bias2"]), f(sm["variance"]), f(r["bias2"]), f(r["variance"])))
    return "\n".join(rows)


def bootstrap(errs, groups, fractions, base, others, n_boot=1000, seed=7):
    """95 % intervals (2.5 / 97.5 percentiles over `n_boot` resamples of each region's pixels, with replacement) of
    the image's relMSE ratio method / `base` at the regions' oracle k (re-chosen in every resample), per method of
    `others`. errs: method -> list over k of (bias², variance) per pixel; groups: region -> its pixels' indices."""
    rnd = np.random.default_rng(seed)
    tot = {m: np.stack([b + v for b, v in errs[m]]) for m in [base] + list(others)}  # K × pixels
    ratios = {m: [] for m in others}
    for _ in range(n_boot):
        pick = {n: rnd.choice(g, len(g)) for n, g in groups.items()}
        img = {m: sum(fractions[n] * t[:, pick[n]].mean(1).min() for n in groups) for m, t in tot.items()}
        for m in others:
            ratios[m].append(img[m] / img[base])
    return {m: np.percentile(r, [2.5, 97.5]).tolist() for m, r in ratios.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dumps", required=True)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--per-region", type=int, default=600)
    ap.add_argument("--ks", default=",".join("%.6g" % 2 ** (i / 2) for i in range(15)))  # 1 … 128, factors √2
    ap.add_argument("--json", default=os.path.join(HERE, "moments.json"))
    ap.add_argument("--label", default=None)
    ap.add_argument("--table", action="store_true", help="print the README's tables from --json's entry --label (no gathers)")
    args = ap.parse_args()
    log = lambda s: print(s, flush=True)
    t0 = time.time()
    seeds = [int(s) for s in args.seeds.split(",")]
    ks = [float(k) for k in args.ks.split(",")]
    cov = sample5d.read_channels(os.path.join(args.dumps, "cov.exr"))
    cov2 = np.stack([cov["cov2.xx"], cov["cov2.xy"], cov["cov2.yy"]], -1)
    H, W = cov2.shape[:2]
    ref, ref_var, ref_spp = sample5d.reference(W, H, sample5d.MAX_REF_CHUNKS)
    lab = sample5d.region_masks(args.dumps, ref, None, log)
    names, pix, fractions, ys, xs = sample5d.pick_pixels(lab, args.per_region)
    log("reference %d spp; regions %s: %s px" % (ref_spp, names, [len(pix[n][0]) for n in names]))
    f = cov2_matrix(cov2[ys, xs])
    qa = np.stack([precisions(f, k, False) for k in ks])
    if args.table:
        std = [np.median(1 / np.sqrt(np.linalg.eigvalsh(q)[:, ::-1]), 0) for q in qa]  # A's primal std: narrow, wide
        print(table(json.load(open(args.json))[args.label or "spp%d" % args.spp], std))
        return
    qq = np.stack([precisions(f, k, True) for k in ks])
    methods = ["own", "image", "today", "renderer", "samples"] + ["m%d" % o for o in ORDERS]
    methods += [m + "_lin" for m in methods[3:]]
    est = {m: [] for m in methods}
    for seed in seeds:
        smp = np.load(os.path.join(args.dumps, "samples_%d_%d.npy" % (args.spp, seed)), mmap_mode="r")
        assert smp.shape[:3] == (H, W, args.spp), smp.shape
        mom = pixel_moments(smp)
        means = mom["s0"] / np.maximum(mom["n"], 1)[..., None]
        est["own"].append(means[ys, xs][None])
        est["image"].append(np.stack([sample5d.gather_image(means, cov2, k, mom["n"] > 0)[ys, xs] for k in ks]))
        est["today"].append(gather_moments(mom, qa, ys, xs, orders=(0,))[0])
        sums = {"renderer": fit_sums_renderer(mom, qa, ys, xs), "samples": fit_sums_samples(smp, qq, ys, xs)}
        for o in ORDERS:
            sums["m%d" % o] = fit_sums_moments(mom, qq, ys, xs, o)
        for m, sm in sums.items():
            est[m].append(solve(sm, False))
            est[m + "_lin"].append(solve(sm, True))
        log("  seed %d done (%.0f s)" % (seed, time.time() - t0))
        del smp, mom
    r, rv = ref[ys, xs], ref_var[ys, xs]
    errs = {m: [sample5d.errors(e[:, i], r, rv) for i in range(e.shape[1])] for m, e in ((m, np.stack(est[m])) for m in methods)}
    res = {"ref_spp": ref_spp, "seeds": seeds, "spp": args.spp, "ks": ks, "per_region": args.per_region,
           "fractions": fractions, "regions": {}, "image": {}}
    off = 0
    for n in names:
        sel = np.zeros(len(ys), bool)
        sel[off:off + len(pix[n][0])] = True
        off += len(pix[n][0])
        res["regions"][n] = {m: scan(errs[m], sel, ks) for m in methods}
    for m in methods:  # the image from the regions' subsets, each weighted by its area: one k, and the regions' k
        reg = [res["regions"][n][m] for n in names]
        per_k = [{key: sum(fractions[n] * rr["scan"][i][key] for n, rr in zip(names, reg)) for key in ("bias2", "variance", "rel_mse")}
                 for i in range(len(reg[0]["scan"]))]
        for i, row in enumerate(per_k):
            row["k"] = reg[0]["scan"][i]["k"]
        res["image"][m] = {"one_k": min(per_k, key=lambda q: q["rel_mse"]), "scan": per_k,
                           "region_oracle_k": {key: sum(fractions[n] * rr["oracle"][key] for n, rr in zip(names, reg)) for key in ("bias2", "variance", "rel_mse")}}
    for n, e in list(res["regions"].items()) + [("image one k", {m: {"oracle": res["image"][m]["one_k"]} for m in methods}),
                                               ("image regions' k", {m: {"oracle": dict(res["image"][m]["region_oracle_k"], k=None)} for m in methods})]:
        base = e["renderer"]["oracle"]["rel_mse"]
        log("%-16s " % n + " | ".join("%s %.3g k %s (%.2f)" % (m, e[m]["oracle"]["rel_mse"], e[m]["oracle"]["k"], e[m]["oracle"]["rel_mse"] / base) for m in methods))
    groups, off = {}, 0
    for n in names:
        groups[n] = np.arange(off, off + len(pix[n][0]))
        off += len(pix[n][0])
    res["bootstrap_vs_renderer"] = bootstrap(errs, groups, fractions, "renderer", [m for m in methods if m not in ("own", "renderer")])
    log("95 %% intervals of the image's ratio to the renderer (regions' k, pixels resampled): %s" % (
        ", ".join("%s %.3f-%.3f" % (m, *iv) for m, iv in res["bootstrap_vs_renderer"].items())))
    res["seconds"] = time.time() - t0
    res["load_average"] = os.getloadavg()
    allr = json.load(open(args.json)) if os.path.isfile(args.json) else {}
    allr[args.label or "spp%d" % args.spp] = res
    json.dump(allr, open(args.json, "w"), indent=1)
    log("wrote %s (%.0f s)" % (args.json, res["seconds"]))


if __name__ == "__main__":
    main()
