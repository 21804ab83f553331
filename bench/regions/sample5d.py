#!/usr/bin/env python3
"""Offline head-room of a sample-space (pixel × lens × time) reconstruction on the helicopter (issue 6, session 19).

From per-sample dumps of the `path` integrator (crates/covtrace/examples/sample_dump.rs: per sample the film position
x, y in pixels, the lens position l_u, l_v in aperture radii, the time t and RGB) and the traced covariance in sample
units Σ_s (the same tool's --sigma, from `covtrace covariance`), each pixel is reconstructed at equal samples with

  (a) "image": today's image-plane Gaussian (the gather's level-0 kernel, eqs. 5.7–5.8): the pixel means within 8 px
      weighted by exp(−2π² k dᵀ F d), F = cov2 + the 8/3 px floor (GaussianFilter::new), normalised (constant fit);
  (b) "5d": each SAMPLE weighted by the 5D kernel: the light field reconstructed with the Gaussian of spectrum
      covariance k Σ_s (primal covariance P = A⁻¹, A = 4π² k Σ_s, the same "filter = inverse spectrum" rule), then
      integrated against the pixel's window (pixel box, unit lens disc, shutter box) approximated by the Gaussian
      N(m, D) of equal variance, m = (pixel centre, 0, 0, ½), D = diag(1/12, 1/12, 1/4, 1/4, 1/12):
          w_i = ∫ N(s; m, D) K(s − s_i) ds ∝ exp(−½ Δᵀ (D + A⁻¹)⁻¹ Δ),  Δ = s_i − m,  (D + A⁻¹)⁻¹ = A (I + D A)⁻¹,
      finite where Σ_s is singular (no frequency along an axis: the weight ignores it); samples within 8 px;
      normalised Σ w_i L_i / Σ w_i;
  (c) "own": the pixel's own sample mean.

Both (a) and (b) get a scan of their constant k; the oracle k per region is reported for each. Errors against run.py's
cached reference (its existing chunks only; their noise subtracted), relative (÷ r² + 0.01), mean over RGB, bias² and
variance over the seeds separately (decompose.py's estimator). Regions: decompose.py's masks.

Also the units check of the lens and time axes (measured case): per pixel a least-squares plane of the luminance of
the samples of its 3×3 neighbourhood in (x, y, l_u, l_v, t) gives the pixel gradient g and the lens gradient h;
a light field sheared as L(p, l) = f(p + S l) has h = Sᵀ g, and its spectrum Σ_lp = Sᵀ Σ_pp. The fitted S on the
out-of-focus wall (and the motion v on the rotor, h_t = vᵀ g, Σ_tp = vᵀ Σ_pp) is compared with Σ_s's.

The 5D gather costs ~13 ms a pixel on one idle core at 64 spp (6 k at once): each region is evaluated on a seeded
random subset of its pixels (--per-region), the image's numbers are the regions' means weighted by their areas.

Usage: .venv/bin/python bench/regions/sample5d.py --dumps DIR [--seeds 1,2,3] [--spp 64] [--per-region 600]
       [--ks ...] [--ref-chunks 16] [--json bench/regions/sample5d.json] [--label L] [--binary B]
DIR holds samples_<spp>_<seed>.npy, sigma.npy and cov.exr (see the README section for the commands).
"""
import argparse
import glob
import json
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "equal_time"))
import decompose  # noqa: E402
import run  # noqa: E402

sys.path.insert(0, HERE)
from spectrum import read_channels  # noqa: E402

RADIUS = 8.0  # max_filter_radius (px), both kernels' reach
MAX_STD = RADIUS / 3.0  # GaussianFilter's floor: max_filter_radius / FILTER_REACH
WINDOW = np.array([1 / 12, 1 / 12, 1 / 4, 1 / 4, 1 / 12])  # variances of the pixel box, unit lens disc, shutter box
MAX_REF_CHUNKS = 16  # 16 × 512 = 8192 spp at most


def floor(m):
    """Σ with the image filter's floor 1/(4π² MAX_STD²) added on the pixel axes (the first two)."""
    f = 1.0 / (4 * np.pi ** 2 * MAX_STD ** 2)
    m = m.copy()
    m[..., 0, 0] += f
    m[..., 1, 1] += f
    return m


def precision_5d(sigma_s, k):
    """(D + A⁻¹)⁻¹ = A (I + D A)⁻¹ with A = 4π² k Σ_s (floored), per pixel (…×5×5): the 5D weight's precision."""
    a = 4 * np.pi ** 2 * k * floor(sigma_s)
    eye = np.eye(5)
    q = a @ np.linalg.inv(eye + WINDOW[:, None] * a)
    return 0.5 * (q + np.swapaxes(q, -1, -2))


def weight_5d(delta, q):
    """exp(−½ Δᵀ Q Δ) for offsets Δ (…×5) and precisions Q broadcast against them."""
    return np.exp(-0.5 * np.einsum("...j,...jk,...k->...", delta, q, delta))


def gather_image(means, cov2, k, valid):
    """(a): per pixel Σ_q w_q m_q / Σ_q w_q, w_q = exp(−2π² k dᵀ F_p d) over pixel offsets d within RADIUS (only
    pixels with `valid` means); F_p = cov2 + floor."""
    h, w = valid.shape
    f = floor(np.stack([np.stack([cov2[..., 0], cov2[..., 1]], -1), np.stack([cov2[..., 1], cov2[..., 2]], -1)], -2))
    qf = 2 * np.pi ** 2 * k * f
    R = int(RADIUS)
    pm = np.pad(np.where(valid[..., None], means, 0.0), ((R, R), (R, R), (0, 0)))
    pv = np.pad(valid.astype(float), R)
    num = np.zeros((h, w, 3))
    den = np.zeros((h, w))
    for dy in range(-R, R + 1):
        for dx in range(-R, R + 1):
            if dx * dx + dy * dy > RADIUS * RADIUS:
                continue
            wt = np.exp(-(qf[..., 0, 0] * dx * dx + 2 * qf[..., 0, 1] * dx * dy + qf[..., 1, 1] * dy * dy))
            wt = wt * pv[R + dy:R + dy + h, R + dx:R + dx + w]
            num += wt[..., None] * pm[R + dy:R + dy + h, R + dx:R + dx + w]
            den += wt
    return num / den[..., None]


def offsets():
    """The pixel offsets (dy, dx) within RADIUS."""
    R = int(RADIUS)
    return [(dy, dx) for dy in range(-R, R + 1) for dx in range(-R, R + 1) if dx * dx + dy * dy <= RADIUS * RADIUS]


def gather_5d(samples, sigma_s, ks, ys, xs, batch=256):
    """(b) at the pixels (ys, xs), for each k of ks: (len(ks), len(ys), 3). samples: H×W×N×8 (x, y, l_u, l_v, t,
    R, G, B); non-finite samples get no weight. The quadratic forms of all k at once: Δᵀ Q Δ = Σ_{j≤l} c_jl Δ_j Δ_l,
    one matrix product of the 15 monomials with the k's coefficients."""
    H, W, N, _ = samples.shape
    ys, xs = np.asarray(ys), np.asarray(xs)
    J, Lx = np.triu_indices(5)
    twice = np.where(J == Lx, 1.0, 2.0)
    out = np.zeros((len(ks), len(ys), 3))
    for b0 in range(0, len(ys), batch):
        py, px = ys[b0:b0 + batch], xs[b0:b0 + batch]
        c = np.stack([precision_5d(sigma_s[py, px], k)[..., J, Lx] * twice for k in ks], -1)  # (b, 15, K)
        z = np.zeros(len(py))
        m = np.stack([px + 0.5, py + 0.5, z, z, z + 0.5], -1)
        num = np.zeros((len(py), len(ks), 3))
        den = np.zeros((len(py), len(ks)))
        for dy, dx in offsets():
            qy, qx = py + dy, px + dx
            ok = (qx >= 0) & (qx < W) & (qy >= 0) & (qy < H)
            if not ok.any():
                continue
            s = samples[np.clip(qy, 0, H - 1), np.clip(qx, 0, W - 1)]  # (b, N, 8)
            d = s[..., :5] - m[:, None, :]
            L = s[..., 5:]
            fin = np.isfinite(L).all(-1) & ok[:, None]
            L = np.where(fin[..., None], L, 0.0)
            d = np.where(fin[..., None], d, 0.0)
            wt = np.exp(-0.5 * np.matmul(d[..., J] * d[..., Lx], c)) * fin[..., None]  # (b, N, K)
            num += np.matmul(np.swapaxes(wt, 1, 2), L)
            den += wt.sum(1)
        out[:, b0:b0 + batch] = np.moveaxis(num / den[..., None], 1, 0)
    return out


def reference(width, height, n_chunks):
    """The cached path reference's first `n_chunks` existing chunks: mean and variance of the mean."""
    cfg = [c for c in run.SCENES if c["name"] == "helicopter"][0]
    src = os.path.join(run.SCENE_DIR, cfg["file"])
    key = run.scene_key(src, cfg["defines"], {"width": width, "height": height, "chunk_spp": 512, "integrator": "path"})
    d = os.path.join(run.CACHE, "%s-%s" % (cfg["name"], key))
    files = sorted(glob.glob(os.path.join(d, "chunk_*.exr")))[:n_chunks]
    if len(files) < 2:
        raise SystemExit("no reference chunks in %s" % d)
    chunks = np.stack([run.read_exr(f)["rgb"] for f in files])
    return chunks.mean(0), chunks.var(0, ddof=1) / len(files), len(files) * 512


def region_masks(dumps, ref, binary, log):
    path = os.path.join(dumps, "masks.npy")
    if os.path.isfile(path):
        return np.load(path)
    with tempfile.TemporaryDirectory(prefix="covtrace-sample5d-") as tmp:
        binary = decompose.private_binary(binary, tmp)
        cfg, src, width, height, ct = decompose.scaled_resolution("helicopter", binary, 1, 1.0, log)
        lab = decompose.masks("helicopter", src, ct, tmp, ref, 16, log)
    np.save(path, lab)
    return lab


def pick_pixels(lab, per_region):
    """Per region of the masks `lab` a seeded random subset of `per_region` pixels (the same for every method and
    script, so ratios are paired): region names, {name: (ys, xs)}, {name: share of the image}, all ys, all xs."""
    names = [n for i, n in enumerate(decompose.REGIONS["helicopter"]) if (lab == i).any()]
    rnd = np.random.default_rng(19)
    pix, fractions = {}, {}
    for n in names:
        ys, xs = np.nonzero(lab == decompose.REGIONS["helicopter"].index(n))
        fractions[n] = len(ys) / lab.size
        pick = np.sort(rnd.permutation(len(ys))[:per_region])
        pix[n] = (ys[pick], xs[pick])
    return (names, pix, fractions, np.concatenate([pix[n][0] for n in names]), np.concatenate([pix[n][1] for n in names]))


def errors(est, ref, ref_var):
    """Per pixel relative bias² and variance over the seeds' estimates (S×h×w×3), as decompose.decompose."""
    n = est.shape[0]
    m, v = est.mean(0), est.var(0, ddof=1)
    d = ref * ref + run.REL_EPS
    return (((m - ref) ** 2 - v / n - ref_var) / d).mean(-1), (v / d).mean(-1)


def shear_check(samples, sigma_s, sel, axes, log, name):
    """The measured shear against Σ_s's on the pixels `sel` (list of (y, x)): axes (2, 3) lens, (4,) time.

    Per pixel a plane fitted by least squares to the luminance of the samples of its 3×3 neighbourhood gives the
    pixel gradient g and the gradient h along `axes`, with their noise covariance σ² (XᵀX)⁻¹. A sheared light field
    has h = Sᵀ g; Σ_s predicts Sᵀ = Σ_ap Σ_pp⁻¹ per pixel, so h_pred = Sᵀ_pred g. The ratio
    Σ h·h_pred / Σ (h_pred·h_pred − tr(Sᵀ_pred N_gg S_pred)) (the noise of g removed from the denominator) is 1 when
    Σ_s's shear has the data's units, sign and size (−1: the opposite sign). With one shear for all pixels (the
    wall's defocus) also the fitted Sᵀ, moments corrected for the noise of g (errors in variables)."""
    ax = list(axes)
    num = den = 0.0
    gtg = np.zeros((2, 2))
    gth = np.zeros((2, len(ax)))
    preds = []
    for y, x in sel:
        blk = samples[y - 1:y + 2, x - 1:x + 2].reshape(-1, 8)
        blk = blk[np.isfinite(blk).all(-1)]
        lum = run.luminance(blk[:, 5:])
        X = np.concatenate([np.ones((len(blk), 1)), blk[:, :5] - blk[:, :5].mean(0)], 1)
        c, *_ = np.linalg.lstsq(X, lum, rcond=None)
        res = lum - X @ c
        ncov = res @ res / max(len(lum) - 6, 1) * np.linalg.pinv(X.T @ X)  # pinv: a pinhole has no lens columns
        g, h = c[1:3], c[1 + np.array(ax)]
        n_gg, n_gh = ncov[1:3, 1:3], ncov[1:3][:, 1 + np.array(ax)]
        sg = sigma_s[y, x]
        st = sg[np.ix_(ax, [0, 1])] @ np.linalg.pinv(sg[:2, :2])  # Sᵀ = Σ_ap Σ_pp⁻¹ (rows: axes)
        preds.append(st)
        hp = st @ g
        num += h @ hp - np.trace(st @ n_gh)  # the noise shared by h and g (their fit's covariance)
        den += hp @ hp - np.trace(st @ n_gg @ st.T)
        gtg += np.outer(g, g) - n_gg
        gth += np.outer(g, h) - n_gh
    fitted = np.linalg.solve(gtg, gth).T
    pred = np.median(np.array(preds), 0)
    ratio = num / den
    log("  %s (axes %s): data/Σ_s shear ratio %.3f on %d px; one shear fitted: %s, Σ_s's median: %s" % (
        name, axes, ratio, len(sel), np.array2string(fitted, precision=3), np.array2string(pred, precision=3)))
    return {"pixels": len(sel), "ratio": float(ratio), "fitted": fitted.tolist(), "sigma_s_median": pred.tolist(),
            "sigma_s_quartiles": np.percentile(np.array(preds), [25, 75], axis=0).tolist()}


def moving_board_check(dumps, log):
    """The time axis's units check on the moving checkerboard (scenes/fig5_7, travel 0.01: 1.5 px a shutter, pinhole),
    whose light field is one sheared layer: moving_samples.npy / moving_sigma.npy in `dumps` (None without them).
    Pixels: the central 116² (the moving board) with the 20 % strongest gradient of the samples' smoothed means."""
    paths = [os.path.join(dumps, "moving_%s.npy" % n) for n in ("samples", "sigma")]
    if not all(os.path.isfile(p) for p in paths):
        return None
    from scipy.ndimage import gaussian_filter

    smp = np.asarray(np.load(paths[0]), dtype=np.float64)
    sig = np.load(paths[1])
    gy, gx = np.gradient(gaussian_filter(np.log(run.luminance(smp[..., 5:].mean(2)) + 1e-3), 1.0))
    st = np.hypot(gx, gy)
    h, w = st.shape
    c = np.zeros(st.shape, bool)
    c[h // 2 - 58:h // 2 + 58, w // 2 - 58:w // 2 + 58] = True
    sel = list(zip(*np.nonzero(c & (st >= np.quantile(st[c], 0.8)))))
    return shear_check(smp, sig, sel, (4,), log, "moving board")


def summary(errs, ks, sel):
    """Per method the scan over k (bias², variance, relMSE: means over the pixels `sel`) and its oracle."""
    e = {}
    for meth, lst in errs.items():
        rows = [{"k": (ks[i] if meth != "own" else None), "bias2": float(bb[sel].mean()), "variance": float(vv[sel].mean()),
                 "rel_mse": float(bb[sel].mean() + vv[sel].mean())} for i, (bb, vv) in enumerate(lst)]
        e[meth] = {"oracle": min(rows, key=lambda q: q["rel_mse"]), "scan": rows}
    e["5d_over_image"] = e["5d"]["oracle"]["rel_mse"] / e["image"]["oracle"]["rel_mse"]
    return e


def image_rows(res, names, fractions, ks):
    """The image's relMSE from the regions' pixel subsets (each region's mean × its share of the image): with the
    regions' own oracle k, and with one k for the whole image (per method)."""
    out = {}
    for meth in ("own", "image", "5d", "image_pp"):
        per_k = []
        for i in range(1 if meth == "own" else len(ks)):
            b = sum(fractions[n] * res[n][meth]["scan"][i]["bias2"] for n in names)
            v = sum(fractions[n] * res[n][meth]["scan"][i]["variance"] for n in names)
            per_k.append({"k": None if meth == "own" else ks[i], "bias2": b, "variance": v, "rel_mse": b + v})
        ob = sum(fractions[n] * res[n][meth]["oracle"]["bias2"] for n in names)
        ov = sum(fractions[n] * res[n][meth]["oracle"]["variance"] for n in names)
        out[meth] = {"one_k": min(per_k, key=lambda q: q["rel_mse"]), "region_oracle_k": {"bias2": ob, "variance": ov, "rel_mse": ob + ov}}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dumps", required=True)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--per-region", type=int, default=600, help="pixels per region (a seeded random subset; all if fewer)")
    ap.add_argument("--ks", default="1,2,4,8,16,32,64,128")
    ap.add_argument("--ref-chunks", type=int, default=MAX_REF_CHUNKS, help="the reference's first chunks used (512 spp each)")
    ap.add_argument("--json", default=os.path.join(HERE, "sample5d.json"))
    ap.add_argument("--label", default="spp64")
    ap.add_argument("--binary", default=None)
    ap.add_argument("--drop", default="", help="axes of Σ_s zeroed for (b) (row and column): 'lens' (u, v) and/or 't', "
                    "comma-separated: the 5D kernel without that coupling (the weight then ignores the axis)")
    ap.add_argument("--kernel-from", default="sigma_s", choices=["sigma_s", "cov2"],
                    help="cov2: (b)'s Σ is cov2 on the pixel axes (zero elsewhere), a control: today's image kernel "
                    "applied to the samples at their positions, with the pixel window")
    args = ap.parse_args()
    log = lambda s: print(s, flush=True)
    t0 = time.time()
    seeds = [int(s) for s in args.seeds.split(",")]
    ks = [float(k) for k in args.ks.split(",")]
    sigma_s = np.load(os.path.join(args.dumps, "sigma.npy"))
    H, W = sigma_s.shape[:2]
    sigma_full = sigma_s
    for ax in [a for a in args.drop.split(",") if a]:
        idx = {"lens": [2, 3], "t": [4]}[ax]
        sigma_s = sigma_s.copy()
        sigma_s[..., idx, :] = 0.0
        sigma_s[..., :, idx] = 0.0
    cov = read_channels(os.path.join(args.dumps, "cov.exr"))
    cov2 = np.stack([cov["cov2.xx"], cov["cov2.xy"], cov["cov2.yy"]], -1)
    if args.kernel_from == "cov2":
        sigma_s = np.zeros_like(sigma_s)
        sigma_s[..., 0, 0], sigma_s[..., 0, 1], sigma_s[..., 1, 0], sigma_s[..., 1, 1] = (cov2[..., 0], cov2[..., 1], cov2[..., 1], cov2[..., 2])
    ref, ref_var, ref_spp = reference(W, H, min(args.ref_chunks, MAX_REF_CHUNKS))
    log("reference: %d spp from the cache's chunks" % ref_spp)
    lab = region_masks(args.dumps, ref, args.binary, log)
    names, pix, fractions, ys, xs = pick_pixels(lab, args.per_region)
    log("regions %s: %s px of %s" % (names, [len(pix[n][0]) for n in names], [int(round(fractions[n] * lab.size)) for n in names]))
    own, img, five, img_pp = [], [], [], []
    units = {}
    # Control of (a): the image gather with Σ_s's pixel block (no windows, no slice) in place of cov2.
    pp = np.stack([sigma_full[..., 0, 0], sigma_full[..., 0, 1], sigma_full[..., 1, 1]], -1)
    for si, seed in enumerate(seeds):
        smp = np.asarray(np.load(os.path.join(args.dumps, "samples_%d_%d.npy" % (args.spp, seed)), mmap_mode="r"), dtype=np.float64)
        assert smp.shape[:3] == (H, W, args.spp), smp.shape
        L = smp[..., 5:]
        fin = np.isfinite(L).all(-1)
        means = np.where(fin[..., None], L, 0).sum(2) / np.maximum(fin.sum(2), 1)[..., None]
        own.append(means[ys, xs])
        img.append(np.stack([gather_image(means, cov2, k, fin.any(2))[ys, xs] for k in ks]))
        img_pp.append(np.stack([gather_image(means, pp, k, fin.any(2))[ys, xs] for k in ks]))
        five.append(gather_5d(smp, sigma_s, ks, ys, xs))
        log("  seed %d done (%.0f s)" % (seed, time.time() - t0))
        if si == 0:
            gy, gx = np.gradient(np.log(run.luminance(ref) + 1e-3))
            strong = np.hypot(gx, gy)
            for reg, axes in (("background", (2, 3)), ("rotor", (4,))):
                cand = lab == decompose.REGIONS["helicopter"].index(reg)
                cand[:2] = cand[-2:] = False
                cand[:, :2] = cand[:, -2:] = False
                sel = list(zip(*np.nonzero(cand & (strong >= np.quantile(strong[cand], 0.8)))))
                units[reg] = shear_check(smp, sigma_full, sel, axes, log, reg)
            units["moving_board"] = moving_board_check(args.dumps, log)
        del smp
    own, img, five, img_pp = np.stack(own), np.stack(img), np.stack(five), np.stack(img_pp)  # S×n×3, S×K×n×3 …
    r, rv = ref[ys, xs], ref_var[ys, xs]
    errs = {"own": [errors(own, r, rv)], "image": [errors(img[:, i], r, rv) for i in range(len(ks))],
            "5d": [errors(five[:, i], r, rv) for i in range(len(ks))],
            "image_pp": [errors(img_pp[:, i], r, rv) for i in range(len(ks))]}
    res = {"ref_spp": ref_spp, "seeds": seeds, "spp": args.spp, "ks": ks, "per_region": args.per_region, "drop": args.drop, "kernel_from": args.kernel_from,
           "fractions": fractions, "units_check": units, "regions": {}}
    off = 0
    for n in names:
        sel = np.zeros(len(ys), bool)
        sel[off:off + len(pix[n][0])] = True
        off += len(pix[n][0])
        e = dict(summary(errs, ks, sel), pixels=int(sel.sum()))
        res["regions"][n] = e
    res["image"] = image_rows(res["regions"], names, fractions, ks)
    for n, e in list(res["regions"].items()) + [("image (one k)", {m: {"oracle": res["image"][m]["one_k"]} for m in ("own", "image", "5d", "image_pp")}),
                                               ("image (regions' k)", {m: {"oracle": dict(res["image"][m]["region_oracle_k"], k=None)} for m in ("own", "image", "5d", "image_pp")})]:
        log("%-18s | own %.3g | image k %-5s %.3g (b² %.2g v %.2g) | 5d k %-5s %.3g (b² %.2g v %.2g) | 5d/image %.3f | image_pp %.3g" % (
            n, e["own"]["oracle"]["rel_mse"], e["image"]["oracle"]["k"], e["image"]["oracle"]["rel_mse"],
            e["image"]["oracle"]["bias2"], e["image"]["oracle"]["variance"], e["5d"]["oracle"]["k"], e["5d"]["oracle"]["rel_mse"],
            e["5d"]["oracle"]["bias2"], e["5d"]["oracle"]["variance"], e["5d"]["oracle"]["rel_mse"] / e["image"]["oracle"]["rel_mse"],
            e["image_pp"]["oracle"]["rel_mse"]))
    res["seconds"] = time.time() - t0
    res["load_average"] = os.getloadavg()
    allr = json.load(open(args.json)) if os.path.isfile(args.json) else {}
    allr[args.label] = res
    json.dump(allr, open(args.json, "w"), indent=1)
    log("wrote %s (%.0f s)" % (args.json, res["seconds"]))


if __name__ == "__main__":
    main()
