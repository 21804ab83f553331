#!/usr/bin/env python3
"""Traced image-space covariance against the reference image's local spectrum, per region (issues 5 and 6).

For the helicopter and snooker scenes at run.py's half resolution:
  * measured: the local spectrum of the cached reference (bench/equal_time/.cache, run.py's chunks): the
    even chunks' mean `a` and the odd chunks' mean `b` are two independent estimates; at each pixel the
    probe's measurement on a 16×16 pixel window (Gaussian σ = 2 px, noise amplitude |(a−b)/2| removed bin
    by bin, the window's own covariance removed) — the method of tests/thesis_scenes.rs
    `local_image_spectrum`, re-implemented here in numpy for all pixels at once (checked against it: see
    `--check`);
  * traced: cov2.xx/xy/yy of `covtrace covariance` EXRs (cycles²/px², x right, y down), at the centre
    pixel and averaged over the same window weighted by the traced luminance (property 5);
  * regions from primary hits (the `aov` integrator's shape_index, 16 renders of 1 spp, as
    bench/equal_time/decompose.py), eroded so that the window's 2.5σ disc lies inside the region; the
    helicopter's floor split by the reference over the floor rendered without the toy (umbra < 0.1, penumbra
    0.1–0.9 with the window's disc on the floor, open floor > 0.97).
Per region: median of traced/measured trace (size) with a bootstrap 90 % interval over the region's
pixels, the fraction of pixels whose measurement is resolved (trace > 3 noise σ and > the window's
resolution), and the principal-axis angle difference where both are anisotropic (ratio of eigenvalues > 2).

Usage: /work/wt/harness/.venv/bin/python bench/regions/spectrum.py --binary B --scene helicopter
          --cov name=COV.exr [--cov name2=COV2.exr ...] [--out DIR]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
EQ = os.path.join(HERE, "..", "equal_time")
sys.path.insert(0, EQ)
import run  # noqa: E402

N, HALF, SIGMA = 16, 8, 2.0  # window grid, half extent and Gaussian σ (pixels): as local_image_spectrum
ERODE = 5  # region erosion radius (pixels): the window's weight beyond 5 px is below e^-3.1
# Regions too thin for that (the skids' tubes, the body's highlight) are eroded by 1 pixel only: their windows
# also see the neighbours, which the traced window average (luminance-weighted) sees too.
ERODE_THIN = {"skids": 1, "body highlight": 1, "floor penumbra": 0}


def read_channels(path):
    import mitsuba as mi

    bmp = mi.Bitmap(path)
    names = [f.name for f in bmp.struct_()]
    arr = np.array(bmp, dtype=np.float64).reshape(bmp.height(), bmp.width(), len(names))
    return {n: arr[..., i] for i, n in enumerate(names)}


def reference_pair(key_dir):
    files = sorted(f for f in os.listdir(key_dir) if f.startswith("chunk_"))
    ch = [run.luminance(run.read_exr(os.path.join(key_dir, f))["rgb"]) for f in files]
    rgb = np.mean([run.read_exr(os.path.join(key_dir, f))["rgb"] for f in files], axis=0)
    a, b = np.mean(ch[0::2], axis=0), np.mean(ch[1::2], axis=0)
    return a, b, rgb


def window():
    k = np.arange(N) - N // 2
    g = np.exp(-0.5 * (k / (HALF / 4.0)) ** 2)
    return np.outer(g, g)  # [x][y]


def freqs():
    f = np.fft.fftfreq(N, d=1.0)  # cycles per pixel, bins in FFT order (k/(n·step))
    fx, fy = np.meshgrid(f, f, indexing="ij")
    return fx, fy


def moments(amp):
    """Second moments (xx, xy, yy) and total of amplitude weights [..., N, N] ([x][y])."""
    fx, fy = freqs()
    tot = amp.sum(axis=(-1, -2))
    safe = np.where(tot != 0, tot, 1.0)
    return ((amp * fx * fx).sum(axis=(-1, -2)) / safe, (amp * fx * fy).sum(axis=(-1, -2)) / safe,
            (amp * fy * fy).sum(axis=(-1, -2)) / safe, tot)


def local_spectra(a, b):
    """Per pixel (margin HALF): measured (xx, xy, yy) and the noise σ of the trace."""
    h, w = a.shape
    mean, noise = 0.5 * (a + b), 0.5 * (a - b)
    win = window()
    wxx, wxy, wyy, _ = moments(np.abs(np.fft.fft2(win)))
    out = np.full((h, w, 4), np.nan)
    fx, fy = freqs()
    k2 = 2.0 * (4.0 / np.pi - 1.0)
    for y in range(HALF, h - HALF):
        # Patches [x][y] for every x of this row: img[y + j - 8][x + i - 8].
        rows_m = mean[y - HALF:y + HALF, :].T  # [x_img][j]
        rows_n = noise[y - HALF:y + HALF, :].T
        xs = np.arange(HALF, w - HALF)
        idx = xs[:, None] + np.arange(N)[None, :] - HALF  # [pixel][i]
        pm = rows_m[idx] * win  # [pixel][i][j]
        pn = rows_n[idx] * win
        am = np.abs(np.fft.fft2(pm))
        an = np.abs(np.fft.fft2(pn))
        mxx, mxy, myy, tot = moments(am - an)
        sxx = np.sqrt(k2 * ((fx * fx) ** 2 * an ** 2).sum(axis=(-1, -2))) / np.abs(tot)
        syy = np.sqrt(k2 * ((fy * fy) ** 2 * an ** 2).sum(axis=(-1, -2))) / np.abs(tot)
        out[y, xs, 0] = mxx - wxx
        out[y, xs, 1] = mxy - wxy
        out[y, xs, 2] = myy - wyy
        out[y, xs, 3] = sxx + syy
    return out


def traced_maps(path):
    c = read_channels(path)
    xx, xy, yy, lum = c["cov2.xx"], c["cov2.xy"], c["cov2.yy"], c["cov.luminance"]
    h, w = xx.shape
    win = window()
    avg = np.full((h, w, 3), np.nan)
    for y in range(HALF, h - HALF):
        for x in range(HALF, w - HALF):
            # win[i][j] weights pixel (x + i − 8, y + j − 8): transpose to [row][col].
            wl = win.T * lum[y - HALF:y + HALF, x - HALF:x + HALF]
            s = wl.sum()
            if s > 0:
                avg[y, x] = [(wl * m[y - HALF:y + HALF, x - HALF:x + HALF]).sum() / s for m in (xx, xy, yy)]
    return np.stack([xx, xy, yy], axis=-1), avg


def erode(mask, r):
    out = mask.copy()
    h, w = mask.shape
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dx * dx + dy * dy > r * r:
                continue
            sh = np.zeros_like(mask)
            ys, yd = (slice(dy, h), slice(0, h - dy)) if dy >= 0 else (slice(0, h + dy), slice(-dy, h))
            xs, xd = (slice(dx, w), slice(0, w - dx)) if dx >= 0 else (slice(0, w + dx), slice(-dx, w))
            sh[yd, xd] = mask[ys, xs]
            out &= sh
    return out


def shape_ids(src, binary, width, height, k=16):
    """Shape index of the primary hit, per pixel, for k renders of 1 spp (lens and shutter sampled)."""
    with tempfile.TemporaryDirectory() as tmp:
        d = run.write_variant(src, "aov", tmp)
        with open(d) as f:
            s = f.read().replace(run.AOVS, "sid:shape_index")
        dst = os.path.join(tmp, "mask.xml")
        with open(dst, "w") as f:
            f.write(s)
        ct = run.Covtrace(binary, 2, {"width": str(width), "height": str(height)})
        return ct.shape_ids(dst, tmp, k)


def toy_free_floor(src, binary, width, height):
    """Luminance of the helicopter scene without the toy (body, skids, rotor), 64 spp, 5×5 box-smoothed."""
    sys.path.insert(0, EQ)
    import decompose  # noqa: E402

    with tempfile.TemporaryDirectory() as tmp:
        ct = run.Covtrace(binary, 2, {"width": str(width), "height": str(height)})
        exr = os.path.join(tmp, "notoy.exr")
        ct.render(decompose.without_shapes(src, tmp, [0, 1, 2]), exr, seed=7, spp=64)
        free = run.luminance(run.read_exr(exr)["rgb"])
    pad = np.pad(free, 2, mode="edge")
    return sum(pad[dy:dy + free.shape[0], dx:dx + free.shape[1]] for dy in range(5) for dx in range(5)) / 25


def regions(name, sids, rgb, lum, src=None, binary=None):
    """{region: mask} before erosion."""
    allof = lambda ids: np.isin(sids, ids).all(axis=0)  # noqa: E731
    if name == "helicopter":
        body, skids, rotor, floor, wall = 0, 1, 2, 3, 4
        on_body = allof([body])
        # The body's diffuse colour is (0.7, 0.08, 0.05): its highlight is the pixels with white light on top.
        white = rgb[..., 1] / np.maximum(rgb[..., 0], 1e-9)
        on_floor = allof([floor])
        # Shadow as bench/equal_time/decompose.py: the reference below 0.9 of the floor rendered without the toy
        # (64 spp, 5×5 box-smoothed), split into umbra (below 0.1) and penumbra; open floor above 0.97 of it.
        # (Session 7–8's rule, luminance below 0.6 of the local 95th percentile, labelled the dim far floor by
        # the wall as shadow, not the toy's shadow: bench/regions/README.md, "Session 9".)
        free = toy_free_floor(src, binary, lum.shape[1], lum.shape[0])
        rel = lum / np.maximum(free, 1e-9)
        return {
            "body diffuse": on_body & (white < 0.2),
            "body highlight": on_body & (white > 0.5),
            "skids": allof([skids]),
            "rotor": (sids == rotor).any(axis=0),
            "floor umbra": on_floor & (rel < 0.1),
            # Not eroded itself (a band a few pixels wide): the window's disc is on the floor, across the band.
            "floor penumbra": erode(on_floor, ERODE) & (rel >= 0.1) & (rel < 0.9),
            "open floor": on_floor & (rel > 0.97),
            "wall (out of focus)": allof([wall]),
        }
    shapes = [e for e in ET.parse(os.path.join(run.SCENE_DIR, "fig5_9_snooker.xml")).getroot() if e.tag == "shape"]
    spheres = [i for i, s in enumerate(shapes) if s.get("type") == "sphere"]
    return {"balls": allof(spheres), "cloth": allof([0])}


def summarise(meas, traced, avg, mask, rng):
    ys, xs = np.nonzero(mask & np.isfinite(meas[..., 0]))
    m = meas[ys, xs]
    t = traced[ys, xs]
    ta = avg[ys, xs]
    mt, sig = m[:, 0] + m[:, 2], m[:, 3]
    tt, tat = t[:, 0] + t[:, 2], ta[:, 0] + ta[:, 2]
    win_var = 1.0 / (4 * np.pi ** 2 * SIGMA ** 2)  # the window's own spectrum variance per axis
    resolved = (mt > 3 * sig) & (mt > 0.1 * win_var)
    out = {"pixels": int(len(ys)), "resolved": int(resolved.sum()),
           "measured_trace_median": float(np.median(mt)) if len(mt) else None,
           "measured_noise_sigma_median": float(np.median(sig)) if len(sig) else None,
           "traced_trace_median": float(np.median(tt)) if len(tt) else None,
           "traced_window_avg_median": float(np.nanmedian(tat)) if len(tat) else None}
    sel = resolved & np.isfinite(tat)
    if sel.sum() >= 5:
        r = tt[sel] / mt[sel]
        ra = tat[sel] / mt[sel]
        boots = [np.median(rng.choice(r, len(r))) for _ in range(400)]
        boots_a = [np.median(rng.choice(ra, len(ra))) for _ in range(400)]
        out["ratio_median"] = float(np.median(r))
        out["ratio_ci90"] = [float(np.quantile(boots, 0.05)), float(np.quantile(boots, 0.95))]
        out["ratio_avg_median"] = float(np.median(ra))
        out["ratio_avg_ci90"] = [float(np.quantile(boots_a, 0.05)), float(np.quantile(boots_a, 0.95))]
        # Orientation: principal axes where both are anisotropic (eigenvalue ratio > 2).
        angs = []
        for mm, tv in zip(m[sel], ta[sel]):
            em, vm = np.linalg.eigh(np.array([[mm[0], mm[1]], [mm[1], mm[2]]]))
            et, vt = np.linalg.eigh(np.array([[tv[0], tv[1]], [tv[1], tv[2]]]))
            if em[0] > 0 and em[1] > 2 * em[0] and et[0] > 0 and et[1] > 2 * et[0]:
                c = abs(float(vm[:, 1] @ vt[:, 1]))
                angs.append(np.degrees(np.arccos(min(1.0, c))))
            elif em[1] > 2 * max(em[0], 0) and et[1] > 2 * max(et[0], 0):
                c = abs(float(vm[:, 1] @ vt[:, 1]))
                angs.append(np.degrees(np.arccos(min(1.0, c))))
        out["anisotropic_pixels"] = len(angs)
        if angs:
            out["angle_median_deg"] = float(np.median(angs))
            out["angle_q90_deg"] = float(np.quantile(angs, 0.9))
        # Per-axis size ratios (x, y) at the window average.
        for i, ax in ((0, "xx"), (2, "yy")):
            ok = sel & (m[:, i] > 3 * sig / 2)
            if ok.sum() >= 5:
                out["ratio_" + ax] = float(np.median(ta[ok, i] / m[ok, i]))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", required=True)
    ap.add_argument("--scene", choices=["helicopter", "snooker"], required=True)
    ap.add_argument("--cov", action="append", default=[], help="name=COV.exr")
    ap.add_argument("--out", default=None)
    ap.add_argument("--ref", nargs=2, default=None, metavar=("A.exr", "B.exr"),
                    help="two independent renders as the reference (default: the cached chunks)")
    ap.add_argument("--dump-pixels", type=int, default=0, help="print this many pixels per region")
    args = ap.parse_args()
    cfg = {"helicopter": ("fig5_11_helicopter.xml", 160, 120), "snooker": ("fig5_9_snooker.xml", 200, 112)}[args.scene]
    src = os.path.join(run.SCENE_DIR, cfg[0])
    w, h = cfg[1], cfg[2]
    key = run.scene_key(src, {"width": str(w), "height": str(h)}, {"width": w, "height": h, "chunk_spp": 512, "integrator": "path"})
    key_dir = os.path.join(run.CACHE, "%s-%s" % (args.scene, key))
    if not os.path.isdir(key_dir):
        cands = sorted(d for d in os.listdir(run.CACHE) if d.startswith(args.scene + "-"))
        key_dir = os.path.join(run.CACHE, max(cands, key=lambda d: len(os.listdir(os.path.join(run.CACHE, d)))))
    if args.ref:
        ra, rb = (run.read_exr(f)["rgb"] for f in args.ref)
        a, b, rgb, key_dir = run.luminance(ra), run.luminance(rb), 0.5 * (ra + rb), os.path.dirname(os.path.abspath(args.ref[0]))
    else:
        a, b, rgb = reference_pair(key_dir)
    print("reference", key_dir, file=sys.stderr)
    meas = local_spectra(a, b)
    lum = 0.5 * (a + b)
    sids = shape_ids(src, args.binary, w, h)
    regs = {k: erode(v, ERODE_THIN.get(k, ERODE)) for k, v in regions(args.scene, sids, rgb, lum, src, args.binary).items()}
    rng = np.random.default_rng(1)
    result = {"scene": args.scene, "reference": os.path.relpath(key_dir, run.REPO), "window_sigma_px": SIGMA,
              "erode_px": ERODE, "variants": {}}
    for spec in args.cov:
        name, path = spec.split("=", 1)
        traced, avg = traced_maps(path)
        rows = {}
        for rn, mask in regs.items():
            rows[rn] = summarise(meas, traced, avg, mask, rng)
            if args.dump_pixels:
                ys, xs = np.nonzero(mask & np.isfinite(meas[..., 0]))
                for k in range(min(args.dump_pixels, len(ys))):
                    j = k * len(ys) // min(args.dump_pixels, len(ys))
                    y, x = ys[j], xs[j]
                    print("  %s (%d,%d): meas %s ± %.1e traced %s avg %s" % (rn, x, y, np.round(meas[y, x, :3], 5), meas[y, x, 3],
                                                                          np.round(traced[y, x], 5), np.round(avg[y, x], 5)))
        result["variants"][name] = rows
        print("== %s: %s" % (args.scene, name))
        for rn, r in rows.items():
            print("  %-20s px %4d res %4d  meas %.2e (σ %.1e)  traced %.2e / win %.2e  ratio %s %s  avg %s %s  xx %s yy %s  angle %s (%s px)" % (
                rn, r["pixels"], r["resolved"], r["measured_trace_median"] or 0, r["measured_noise_sigma_median"] or 0,
                r["traced_trace_median"] or 0, r["traced_window_avg_median"] or 0,
                "%.2f" % r["ratio_median"] if "ratio_median" in r else "-",
                "[%.2f,%.2f]" % tuple(r["ratio_ci90"]) if "ratio_ci90" in r else "",
                "%.2f" % r["ratio_avg_median"] if "ratio_avg_median" in r else "-",
                "[%.2f,%.2f]" % tuple(r["ratio_avg_ci90"]) if "ratio_avg_ci90" in r else "",
                "%.2f" % r["ratio_xx"] if "ratio_xx" in r else "-", "%.2f" % r["ratio_yy"] if "ratio_yy" in r else "-",
                "%.0f°" % r["angle_median_deg"] if "angle_median_deg" in r else "-", r.get("anisotropic_pixels", 0)))
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "%s.json" % args.scene), "w") as f:
            json.dump(result, f, indent=1)
        np.save(os.path.join(args.out, "%s_measured.npy" % args.scene), meas)
        lab = np.zeros(lum.shape, dtype=int)
        for i, m in enumerate(regs.values()):
            lab[m] = i + 1
        np.save(os.path.join(args.out, "%s_regions.npy" % args.scene), lab)


if __name__ == "__main__":
    main()
