#!/usr/bin/env python3
"""Equal-time evaluation of covariance_adaptive (thesis 5.1) against path tracing, path tracing + Intel
Open Image Denoise, and Mitsuba 3 (issue 6). See README.md next to this file for what the numbers mean.

Per scene (scenes/fig5_*.xml, rendered at --scale of their default resolution):
  1. reference: the scene's own `path` integrator, chunks of --ref-chunk spp with seeds 10000+i, cached in
     bench/equal_time/.cache/<key>/ (git-ignored) where key hashes the scene file, the files it names and
     the settings; the chunks' spread gives the reference's own noise (its "floor" in the relative MSE).
  2. covariance_adaptive (the scene's path integrator nested in it) with --time B for each budget; the main
     budget's measured wall time is T, the equal time of everything else. The main budget is rendered with
     --adaptive-seeds seeds (1 first, the others between the first path renders of step 4, so that the host's
     speed drifting during the run moves both alike); its metrics are the seeds' means.
  3. albedo + normal AOVs (covtrace `aov`), timed, for OIDN.
  4. covtrace `path` with --time T and seeds 1..N: the average of the first n renders is the path image
     at time n*T (independent sampler, box filter: the same estimator as one n*T render).
  5. covtrace `path` with --time T - (AOV time + OIDN time), then OIDN: path + OIDN at equal time.
  6. Mitsuba 3 llvm_ad_rgb `path` when the scene renders identically there (no covtrace <animation>, no
     plugin Mitsuba lacks): after a warm-up, the throughput of one timed pass sets the spp for each time
     target; passes accumulate (timed around mi.render + the copy to numpy) and snapshots are saved.
Metrics against the reference: relative MSE mean((a-r)^2/(r^2+1e-2)) over pixels and RGB (and the same
minus the reference's noise floor), FLIP (LDR, on the tone-mapped images) and SSIM (tone-mapped). The
time path tracing (and path + OIDN) needs to reach the adaptive render's relative MSE is interpolated on
the log-log error/time curve of the path series (extrapolated with the fitted power law beyond it, and
flagged so); the same on every relMSE minus the reference's floor (the methods' own errors), with path's bootstrap
interval of both ratios (the adaptive seeds' spread and the 8 path renders resampled through their Gram matrix).

Writes bench/equal_time/results.json, report.html and the PNGs in bench/equal_time/img/ (with --quick:
into /tmp/covtrace-equal-time-quick unless --out is given).

Usage: /work/wt/harness/.venv/bin/python bench/equal_time/run.py [--quick] [--scenes snooker,helicopter]
       [--binary PATH] [--threads 2] [--no-mitsuba]
"""
import argparse
import copy
import hashlib
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))
SCENE_DIR = os.path.join(REPO, "scenes")
CACHE = os.path.join(HERE, ".cache")
REL_EPS = 1e-2
MITSUBA3_LACKS = {"phong"}
AOVS = "albedo:albedo,nn:sh_normal"

# name, file, defines, main adaptive budget (s, at scale 0.5; scaled by the pixel count), reference spp (per pixel,
# at every scale), insets
# (x0, y0, w, h as fractions of the image), required by issue 6.
SCENES = [
    dict(name="snooker", file="fig5_9_snooker.xml", defines={}, budget=8.0, ref_spp=16384,
         insets=[(0.5, 0.2, 0.32, 0.4), (0.0, 0.68, 0.25, 0.32)], required=True),
    dict(name="helicopter", file="fig5_11_helicopter.xml", defines={}, budget=8.0, ref_spp=16384,
         insets=[(0.3, 0.55, 0.45, 0.3), (0.3, 0.28, 0.4, 0.2)], required=True),
    dict(name="dof_small", file="fig5_6_dof_checkerboard.xml", defines={}, budget=4.0, ref_spp=8192,
         insets=[(0.0, 0.5, 0.3, 0.4), (0.4, 0.4, 0.25, 0.3)], required=False),
    dict(name="dof_large", file="fig5_6_dof_checkerboard.xml", defines={"aperture": "0.15"}, budget=4.0,
         ref_spp=8192, insets=[(0.0, 0.5, 0.3, 0.4), (0.4, 0.4, 0.25, 0.3)], required=False),
    dict(name="moving", file="fig5_7_moving_checkerboard.xml", defines={}, budget=4.0, ref_spp=8192,
         insets=[(0.35, 0.35, 0.3, 0.3), (0.0, 0.0, 0.3, 0.3)], required=False),
    dict(name="phong", file="fig5_8_phong_spheres.xml", defines={}, budget=4.0, ref_spp=8192,
         insets=[(0.5, 0.2, 0.25, 0.5), (0.75, 0.2, 0.25, 0.5)], required=False),
]


# ---------------------------------------------------------------- scene preparation

def scene_tree(path):
    tree = ET.parse(path)
    root = tree.getroot()
    base = os.path.dirname(os.path.abspath(path))
    for el in root.iter():
        if el.get("name") == "filename" and not os.path.isabs(el.get("value", "")):
            el.set("value", os.path.join(base, el.get("value")))
    for film in root.iter("film"):
        for el in list(film):
            if el.get("name") == "component_format":
                film.remove(el)
        ET.SubElement(film, "string", {"name": "component_format", "value": "float32"})
    return tree


def own_integrator(root):
    found = [el for el in root if el.tag == "integrator"]
    if len(found) != 1:
        raise SystemExit("expected one <integrator> at the top of the scene, found %d" % len(found))
    return found[0]


def write_variant(src, variant, out_dir):
    """The scene with its integrator rewritten for `variant` (path, adaptive, aov, mitsuba) in out_dir."""
    tree = scene_tree(src)
    root = tree.getroot()
    integ = own_integrator(root)
    idx = list(root).index(integ)
    if variant == "adaptive":
        new = ET.Element("integrator", {"type": "covariance_adaptive"})
        new.append(copy.deepcopy(integ))
    elif variant == "aov":
        new = ET.Element("integrator", {"type": "aov"})
        ET.SubElement(new, "string", {"name": "aovs", "value": AOVS})
    else:
        new = integ
    if new is not integ:
        root.remove(integ)
        root.insert(idx, new)
    dst = os.path.join(out_dir, "%s_%s" % (variant, os.path.basename(src)))
    tree.write(dst, encoding="utf-8", xml_declaration=True)
    return dst


def mitsuba_obstacle(src):
    """Why Mitsuba 3 cannot render this scene as covtrace does, or None."""
    root = ET.parse(src).getroot()
    lacks = sorted({e.get("type") for e in root.iter() if e.get("type") in MITSUBA3_LACKS})
    if lacks:
        return "Mitsuba 3 lacks " + ", ".join(lacks)
    if any(e.tag == "animation" for e in root.iter()):
        return "uses covtrace's <animation> (Mitsuba 3 has no keyframed transforms: it would render a static scene)"
    return None


def scene_key(src, defines, settings):
    """Hash of the scene file, every file it names and the settings (for the reference cache)."""
    h = hashlib.sha256()
    h.update(open(src, "rb").read())
    base = os.path.dirname(os.path.abspath(src))
    for el in ET.parse(src).getroot().iter():
        if el.get("name") == "filename":
            p = el.get("value")
            p = p if os.path.isabs(p) else os.path.join(base, p)
            if os.path.isfile(p):
                h.update(open(p, "rb").read())
    h.update(json.dumps([defines, settings], sort_keys=True).encode())
    return h.hexdigest()[:16]


def default_size(src):
    d = {e.get("name"): e.get("value") for e in ET.parse(src).getroot().findall("default")}
    return int(d.get("width", 256)), int(d.get("height", 256))


# ---------------------------------------------------------------- image IO and metrics

def read_exr(path):
    """{'rgb': HxWx3, channel name: HxWx1, group prefix ('albedo' of albedo.R/G/B): HxWxC} (float64)."""
    import mitsuba as mi

    bmp = mi.Bitmap(path)
    names = [f.name for f in bmp.struct_()]
    arr = np.array(bmp, dtype=np.float64).reshape(bmp.height(), bmp.width(), len(names))
    out = {n: arr[..., i:i + 1] for i, n in enumerate(names)}
    groups = {}
    for i, n in enumerate(names):
        if "." in n:
            groups.setdefault(n.rsplit(".", 1)[0], []).append(i)
    for g, idx in groups.items():
        out[g] = arr[..., idx]
    out["rgb"] = arr[..., [names.index(c) for c in "RGB"]]
    return out


def rel_mse(a, ref):
    return float(np.mean((a - ref) ** 2 / (ref * ref + REL_EPS)))


def luminance(a):
    return 0.2126 * a[..., 0] + 0.7152 * a[..., 1] + 0.0722 * a[..., 2]


def tonemap(a, exposure):
    x = np.clip(a * exposure, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055).astype(np.float32)


def metrics(img, ref, floor, exposure, floor_map=None):
    """relMSE (and minus the reference's noise `floor`; with its per-pixel `floor_map`, the standard error of that
    difference too), FLIP, SSIM and the worst pixels' share of the relMSE of `img` against `ref`."""
    import flip_evaluator
    from skimage.metrics import structural_similarity

    terms = (img - ref) ** 2 / (ref * ref + REL_EPS)
    r = rel_mse(img, ref)
    per_px = np.sort(terms.mean(axis=2).ravel())
    top = max(1, per_px.size // 1000)
    a, b = tonemap(img, exposure), tonemap(ref, exposure)
    _, flip, _ = flip_evaluator.evaluate(b, a, "LDR", applyMagma=False)
    ssim = structural_similarity(b, a, channel_axis=2, data_range=1.0)
    return {"rel_mse": r, "rel_mse_minus_ref_noise": r - floor, "flip": float(flip), "ssim": float(ssim),
            "rel_mse_share_of_worst_0.1pct_pixels": float(per_px[-top:].sum() / max(per_px.sum(), 1e-30)),
            "rel_mse_without_worst_0.1pct_pixels": float(per_px[:-top].mean()),
            "mean_ratio": float(img.mean() / max(ref.mean(), 1e-30)),
            **({} if floor_map is None else {"rel_mse_minus_ref_noise_se": minus_floor_se(terms, floor_map)})}


def minus_floor_se(terms, floor_map):
    """Standard error of mean(terms - floor_map) as a mean of independent pixel-channels (their spread includes how the
    expected error varies over the image, so it overstates the error's noise: a cautious bound for minus_floor)."""
    d = (terms - floor_map).ravel()
    return float(d.std(ddof=1) / math.sqrt(d.size))


SEED_MEAN_KEYS = ("rel_mse", "rel_mse_minus_ref_noise", "rel_mse_minus_ref_noise_se", "flip", "ssim", "rel_mse_share_of_worst_0.1pct_pixels",
                  "rel_mse_without_worst_0.1pct_pixels", "mean_ratio", "seconds", "spp", "samples")


def mean_of_seeds(entry, seeds):
    """The adaptive main entry's metrics become the means over its seeds (the per-seed values kept beside)."""
    entry["per_seed"] = [{k: e[k] for k in SEED_MEAN_KEYS + ("seed",) if k in e} for e in seeds]
    for k in SEED_MEAN_KEYS:
        if all(k in e for e in seeds):
            entry[k] = float(np.mean([e[k] for e in seeds]))
    entry["seeds"] = len(seeds)


def denoise(rgb, albedo, normal):
    import pyoidn

    t0 = time.perf_counter()
    out = pyoidn.denoise(np.ascontiguousarray(rgb, dtype=np.float32), np.ascontiguousarray(albedo, dtype=np.float32),
                         np.ascontiguousarray(normal, dtype=np.float32), hdr=True)
    return out.astype(np.float64), time.perf_counter() - t0


# ---------------------------------------------------------------- renderers

class Covtrace:
    def __init__(self, binary, threads, defines):
        self.binary, self.threads, self.defines = binary, threads, defines

    def render(self, scene, out, seed, spp=None, seconds=None):
        stats = out[:-4] + ".json"
        cmd = [self.binary, "render", scene, "-o", out, "--json", stats, "--threads", str(self.threads),
               "--seed", str(seed), "--quiet"]
        if spp is not None:
            cmd += ["--spp", str(spp)]
        if seconds is not None:
            cmd += ["--time", "%.3f" % seconds]
        for k, v in self.defines.items():
            cmd += ["-D", "%s=%s" % (k, v)]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError("covtrace failed (%s): %s" % (" ".join(cmd), (p.stderr or p.stdout).strip()[-500:]))
        with open(stats) as f:
            return json.load(f)

    def shape_ids(self, scene, tmp, k, first_seed=50000):
        """The `sid` AOV (shape index per pixel) of `k` one-sample renders of a mask scene: K x H x W ints."""
        exr = os.path.join(tmp, "shape_ids.exr")
        sids = []
        for s in range(k):
            self.render(scene, exr, seed=first_seed + s, spp=1)
            sids.append(np.rint(read_exr(exr)["sid"][..., 0]).astype(int))
        return np.stack(sids)


MITSUBA_WORKER = r"""
import json, sys, time
import numpy as np
import drjit as dr
import mitsuba as mi
scene_path, params, threads, pass_spp, out = sys.argv[1:6]
targets = [float(t) for t in sys.argv[6:]]
mi.set_variant("llvm_ad_rgb")
dr.set_thread_count(int(threads))
scene = mi.load_file(scene_path, **json.loads(params))
pass_spp = int(pass_spp)
np.array(mi.render(scene, spp=pass_spp, seed=0))  # warm-up: compiles and caches the kernels
t0 = time.perf_counter()
np.array(mi.render(scene, spp=pass_spp, seed=1))
per_spp = (time.perf_counter() - t0) / pass_spp
acc, spp_done, seconds, seed, snaps = None, 0, 0.0, 2, []
rate = per_spp  # seconds per spp, updated from the timed passes
for i, target in enumerate(targets):
    while True:
        n = min(pass_spp, int((target - seconds) / rate))
        if n < 1:
            break
        t0 = time.perf_counter()
        img = np.array(mi.render(scene, spp=n, seed=seed), dtype=np.float64)[..., :3]
        seconds += time.perf_counter() - t0
        acc = img * n if acc is None else acc + img * n
        spp_done += n
        seed += 1
        rate = seconds / spp_done
    if acc is None:
        raise SystemExit("time target %.3f s is shorter than one spp (%.3f s)" % (target, rate))
    np.save(out + "_%d.npy" % i, acc / spp_done)
    snaps.append({"target_seconds": target, "seconds": seconds, "spp": spp_done})
print("RESULT " + json.dumps({"seconds_per_spp_calibration": per_spp, "snapshots": snaps}))
"""


def run_mitsuba(scene, defines, threads, targets, out, pass_spp):
    """Mitsuba 3 renders of `scene` with the same -D parameters (`defines`: width, height, ...) as covtrace."""
    p = subprocess.run([sys.executable, "-c", MITSUBA_WORKER, scene, json.dumps(defines), str(threads),
                        str(pass_spp), out] + ["%.4f" % t for t in targets], capture_output=True, text=True)
    if p.returncode != 0 or "RESULT " not in p.stdout:
        lines = [l for l in (p.stderr or p.stdout).strip().splitlines() if l.strip()]
        raise RuntimeError("Mitsuba worker failed: " + (lines[-1] if lines else "exit %d" % p.returncode))
    res = json.loads(p.stdout[p.stdout.rindex("RESULT ") + 7:].strip())
    for i, s in enumerate(res["snapshots"]):
        s["image"] = np.load(out + "_%d.npy" % i)
    return res


# ---------------------------------------------------------------- reference

def reference(cfg, src, ct, width, height, ref_spp, chunk, tmp, log):
    key = scene_key(src, cfg["defines"], {"width": width, "height": height, "chunk_spp": chunk, "integrator": "path"})
    d = os.path.join(CACHE, "%s-%s" % (cfg["name"], key))
    os.makedirs(d, exist_ok=True)
    n_chunks = max(2, int(math.ceil(ref_spp / chunk)))
    scene = write_variant(src, "path", tmp)
    seconds = 0.0
    for i in range(n_chunks):
        exr = os.path.join(d, "chunk_%03d.exr" % i)
        if os.path.isfile(exr):
            continue
        log("  reference chunk %d/%d (%d spp)" % (i + 1, n_chunks, chunk))
        part = os.path.join(tmp, "ref_part.exr")
        s = ct.render(scene, part, seed=10000 + i, spp=chunk)
        seconds += s["wall_seconds"]
        shutil.move(part, exr)
    chunks = np.stack([read_exr(os.path.join(d, "chunk_%03d.exr" % i))["rgb"] for i in range(n_chunks)])
    mean, floor_map = noise_floor(chunks)
    return {"image": mean, "floor": float(np.mean(floor_map)), "floor_map": floor_map, "spp": n_chunks * chunk,
            "chunks": n_chunks, "cache": os.path.relpath(d, REPO), "seconds_rendered_now": seconds}


def noise_floor(chunks):
    """The reference (the chunks' mean r) and its noise floor per pixel and channel: the variance of the mean over the
    chunks (unbiased sample variance / their number) over r^2 + 0.01, the term E[(r - R)^2 / (r^2 + 0.01)] that a noisy
    reference adds to every relMSE (its mean is `floor`)."""
    mean = chunks.mean(axis=0)
    return mean, chunks.var(axis=0, ddof=1) / len(chunks) / (mean * mean + REL_EPS)


# ---------------------------------------------------------------- time to reach an error

def time_to_reach(times, errors, target):
    """Time at which the error curve (times ascending) reaches `target`: log-log interpolation between the
    bracketing points, else extrapolation with the least-squares power law through all points. `where` says
    whether the target lies inside the measured errors or above (reached before the first point) or below
    (after the last) them."""
    lt, le = np.log(np.asarray(times, float)), np.log(np.maximum(np.asarray(errors, float), 1e-30))
    lg = math.log(max(target, 1e-30))
    slope, icpt = np.polyfit(lt, le, 1) if len(lt) > 1 else (-1.0, le[0] + lt[0])
    for i in range(len(lt) - 1):
        if (le[i] - lg) * (le[i + 1] - lg) <= 0 and le[i] != le[i + 1]:
            f = (lg - le[i]) / (le[i + 1] - le[i])
            return {"seconds": float(math.exp(lt[i] + f * (lt[i + 1] - lt[i]))), "extrapolated": False,
                    "where": "inside", "fit_slope": float(slope)}
    where = "above" if lg > le.max() else "below"
    if slope >= 0:
        return {"seconds": None, "extrapolated": True, "where": where, "fit_slope": float(slope)}
    return {"seconds": float(math.exp((lg - icpt) / slope)), "extrapolated": True, "where": where,
            "fit_slope": float(slope)}


# ---------------------------------------------------------------- the time ratio without the reference's noise

FLOOR_SE_KEEP = 2.0  # an error minus the floor is used only above this many of its standard errors (one-sided 97.7 %)
INTERVAL_LEVEL = 0.9


def time_ratio(times, errors, target, T):
    """time_to_reach of `target` on the curve (times, errors), and that time over the adaptive's wall time T."""
    tr = time_to_reach(times, errors, target)
    tr["ratio_to_adaptive"] = tr["seconds"] / T if tr["seconds"] is not None else None
    return tr


def minus_floor(values, floor, se=None):
    """The relMSEs minus the reference's noise floor, and which are usable: above FLOOR_SE_KEEP standard errors `se`
    (above 0 without se); a point within noise of the floor has no usable logarithm."""
    c = [v - floor for v in values]
    return c, [v > 0 and (se is None or s is None or v > FLOOR_SE_KEEP * s) for v, s in zip(c, se or [None] * len(c))]


def time_ratio_minus_floor(times, errors, target, T, floor, errors_se=None, target_se=None):
    """time_ratio on the floor-corrected errors (each relMSE minus the reference's noise floor: the methods' own
    errors), the curve's points within noise of the floor left out (`points_kept` of `points`)."""
    c, keep = minus_floor(errors, floor, errors_se)
    (tc,), (tkeep,) = minus_floor([target], floor, None if target_se is None else [target_se])
    base = {"floor": floor, "target": tc, "points": len(c), "points_kept": int(sum(keep))}
    if not tkeep:
        return dict(base, seconds=None, ratio_to_adaptive=None, where="floor",
                    status="the adaptive relMSE is within noise of the reference's floor")
    kept = [(t, v) for t, v, k in zip(times, c, keep) if k]
    if not kept:
        return dict(base, seconds=None, ratio_to_adaptive=None, where="floor",
                    status="every point of the curve is within noise of the reference's floor")
    return dict(base, **time_ratio([t for t, _ in kept], [v for _, v in kept], tc, T))


def render_gram(images, ref):
    """G[i, j] = mean over pixels and RGB of e_i e_j with e_i = (image_i - ref) / sqrt(ref^2 + 0.01): the relMSE of
    the average of renders K is the sum of G over K x K / |K|^2 (curve_from_gram)."""
    e = np.stack([((img - ref) / np.sqrt(ref * ref + REL_EPS)).ravel() for img in images])
    return e @ e.T / e.shape[1]


def curve_from_gram(G, order, sizes):
    """relMSE of the average of the first k renders of `order` (distinct indices into G) for each k of `sizes`."""
    order = np.asarray(order)
    M = G[np.ix_(order, order)]
    return [float(M[:k, :k].sum() / (k * k)) for k in sizes]


def curve_draw(G, sizes, rng):
    """One bootstrap draw of the curve of render averages (curve_from_gram's) from the run's renders' Gram matrix.
    The relMSE of an average of k renders is (sum of k diagonal terms + k(k-1) cross terms) / k^2: a diagonal term
    (one render's own error) is a render drawn with replacement; a cross term of two independent renders is the
    cross terms' mean (the reference's error and path's bias, common to all pairs) plus the deviation of a pair of a
    random order, times a random sign per render. (Drawing whole renders with replacement would pair a render with
    itself, and even distinct pairs would carry each drawn render's chance row mean: the cross term's kernel is
    degenerate, its bootstrap 40 % too wide at 8 renders.) Deviations are scaled by sqrt(n/(n-1)) (diagonal) and
    sqrt(P/(P-1)) (the P pairs) for the variance of a sample of n / P."""
    n = len(G)
    diag = np.diag(G)
    pairs = n * (n - 1) // 2
    cross = (G.sum() - diag.sum()) / (n * (n - 1))
    order, sign = rng.permutation(n), rng.choice([-1.0, 1.0], n)
    M = cross + (G[np.ix_(order, order)] - cross) * np.outer(sign, sign) * math.sqrt(pairs / max(pairs - 1, 1))
    np.fill_diagonal(M, diag.mean() + (diag[rng.integers(n, size=n)] - diag.mean()) * math.sqrt(n / max(n - 1, 1)))
    return [float(M[:k, :k].sum() / (k * k)) for k in sizes]


def prefix_sizes(n):
    """The path curve's render counts: 1, 2, 4, ... up to n."""
    return [k for k in range(1, n + 1) if k & (k - 1) == 0]


def ratio_interval(seed_errors, T, floor, render_seconds=None, gram=None, curve=None, level=INTERVAL_LEVEL,
                   n_boot=2000, seed=0, seed_draw="t"):
    """Bootstrap interval of the time ratio path / adaptive, raw and minus the floor, at `level` (percentile).
    Per replicate: the adaptive target is the seeds' mean plus their standard error times a Student t (n-1)
    draw (`seed_draw="t"`; "resample": the mean of n seeds drawn with replacement, which with 3 seeds covers too
    rarely, see test_run.py); the path curve is curve_draw's from the run's renders (`gram` = render_gram), at the
    sums of their wall times drawn with replacement from `render_seconds`, or `curve` = (times, errors) kept fixed,
    or with both, `curve` times curve_draw's relative deviations (renders made apart from the run: path_gram.py).
    T (the adaptive's mean wall time) and the floor are fixed. A replicate that never reaches its target counts as
    an infinite ratio (an upper end of None = unbounded)."""
    rng = np.random.default_rng(seed)
    errs = np.asarray(seed_errors, float)
    n = len(errs)
    sizes = prefix_sizes(len(gram)) if gram is not None else None
    gram_curve = curve_from_gram(gram, range(len(gram)), sizes) if gram is not None else None
    if gram is not None and curve is not None and len(curve[1]) != len(sizes):
        raise ValueError("a curve of %d points, renders for %d" % (len(curve[1]), len(sizes)))
    raw, cor = [], []
    for _ in range(n_boot):
        if n < 2:
            target = errs.mean()
        elif seed_draw == "t":
            target = errs.mean() + errs.std(ddof=1) / math.sqrt(n) * rng.standard_t(n - 1)
        else:
            target = rng.choice(errs, n).mean()
        if gram is None:
            times, errors = curve
        elif curve is None:
            times = np.cumsum(rng.choice(np.asarray(render_seconds, float), len(gram)))[np.asarray(sizes) - 1]
            errors = curve_draw(gram, sizes, rng)
        else:
            times, errors = curve[0], [e * d / g for e, d, g in zip(curve[1], curve_draw(gram, sizes, rng), gram_curve)]
        r = time_ratio(times, errors, target, T)["ratio_to_adaptive"] if target > 0 else None
        c = time_ratio_minus_floor(times, errors, target, T, floor)["ratio_to_adaptive"]
        raw.append(math.inf if r is None else r)
        cor.append(math.inf if c is None else c)
    out = {"level": level, "replicates": n_boot, "seed_draw": seed_draw, "adaptive_seeds": n,
           "path_curve": "fixed (no per-render data)" if gram is None else "resampled renders" if curve is None
           else "the run's, with the relative noise of renders made apart"}
    for key, vals in (("raw", raw), ("minus_ref_noise", cor)):
        v = np.sort(vals)
        lo, hi = v[int(math.floor(n_boot * (1 - level) / 2))], v[int(math.ceil(n_boot * (1 + level) / 2)) - 1]
        out[key] = [float(lo) if math.isfinite(lo) else None, float(hi) if math.isfinite(hi) else None]
        out[key + "_unbounded_share"] = float(np.mean(~np.isfinite(v)))
    return out


def phase_share(stats):
    """Share of the render in covariance tracing + reconstruction, from the stats' phase timings if any."""
    ph = stats.get("phases")
    if isinstance(ph, list):
        ph = {p[0]: p[1] for p in ph if isinstance(p, (list, tuple)) and len(p) == 2}
    if not isinstance(ph, dict) or not ph:
        return None, None
    total = stats.get("wall_seconds") or sum(ph.values())
    words = ("covariance", "grid", "trac", "plan", "reconstruct", "gather", "filter")
    overhead = sum(v for k, v in ph.items() if any(w in k.lower() for w in words) and "radiance" not in k.lower())
    return ph, overhead / total if total else None


# ---------------------------------------------------------------- pictures

def save_png(path, rgb8):
    import matplotlib.pyplot as plt

    plt.imsave(path, rgb8)


def colormap_png(path, values, cmap, vmin, vmax, log=False):
    import matplotlib.pyplot as plt

    v = np.log10(np.maximum(values, 1e-6)) if log else values
    lo, hi = (math.log10(max(vmin, 1e-6)), math.log10(max(vmax, 1e-6))) if log else (vmin, vmax)
    plt.imsave(path, v, cmap=cmap, vmin=lo, vmax=hi)


def filter_picture(path, ldr, xx, xy, yy, step):
    """The filters (eqs. 5.7-5.8) as 1-sigma ellipses over the image, every `step` pixels, all scaled by one
    factor so that the widest filter's major axis spans the cell; returns the factor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse

    h, w = xx.shape
    cells = []
    for y in range(step // 2, h, step):
        for x in range(step // 2, w, step):
            s = np.array([[xx[y, x], xy[y, x]], [xy[y, x], yy[y, x]]]) * 4 * math.pi ** 2
            if not np.all(np.isfinite(s)) or np.linalg.det(s) <= 0:
                continue
            ev, evec = np.linalg.eigh(np.linalg.inv(s))
            cells.append((x, y, np.sqrt(np.maximum(ev, 0)), math.degrees(math.atan2(evec[1, 1], evec[0, 1]))))
    widest = max([c[2][1] for c in cells] + [1e-9])
    scale = 0.5 * step / widest
    fig = plt.figure(figsize=(w / 50, h / 50), dpi=100)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.imshow(ldr * 0.5)
    for x, y, ev, ang in cells:
        ax.add_patch(Ellipse((x, y), 2 * ev[1] * scale, 2 * ev[0] * scale, angle=ang, fill=False, color="yellow",
                             lw=0.6))
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.axis("off")
    fig.savefig(path)
    plt.close(fig)
    return scale, widest


def inset_pngs(prefix, imgs, box, scale):
    """Crops of each LDR image, enlarged `scale` times (nearest)."""
    h, w = next(iter(imgs.values())).shape[:2]
    x0, y0 = int(box[0] * w), int(box[1] * h)
    x1, y1 = min(w, x0 + max(4, int(box[2] * w))), min(h, y0 + max(4, int(box[3] * h)))
    names = {}
    for k, v in imgs.items():
        crop = (np.clip(v[y0:y1, x0:x1], 0, 1) * 255 + 0.5).astype(np.uint8)
        crop = np.repeat(np.repeat(crop, scale, axis=0), scale, axis=1)
        p = "%s_%s.png" % (prefix, k)
        save_png(p, crop)
        names[k] = p
    return names, (x0, y0, x1, y1)


def error_plot(path, title, series):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, (metric, label) in zip(axes, [("rel_mse", "relative MSE"), ("flip", "FLIP (LDR)"), ("ssim", "1 - SSIM")]):
        for name, pts, style in series:
            if not pts:
                continue
            t = [p["seconds"] for p in pts]
            v = [(1 - p["ssim"]) if metric == "ssim" else p[metric] for p in pts]
            ax.plot(t, v, style, label=name, ms=5)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("wall seconds")
        ax.set_title(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


# ---------------------------------------------------------------- one scene

def run_scene(cfg, args, out_dir, log):
    src = os.path.join(SCENE_DIR, cfg["file"])
    w0, h0 = default_size(src)
    width, height = max(16, int(round(w0 * args.scale))), max(16, int(round(h0 * args.scale)))
    area = args.scale / 0.5
    area *= area
    budget = cfg["budget"] * area * args.budget_factor
    defines = dict(cfg["defines"], width=str(width), height=str(height))
    ct = Covtrace(args.binary, args.threads, defines)
    row = {"scene": cfg["name"], "file": cfg["file"], "defines": cfg["defines"], "width": width, "height": height,
           "required": cfg["required"]}
    img_dir = os.path.join(out_dir, "img")
    os.makedirs(img_dir, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="covtrace-equal-time-") as tmp:
        log("%s: %dx%d" % (cfg["name"], width, height))
        ref = reference(cfg, src, ct, width, height, int(cfg["ref_spp"] * args.ref_factor), args.ref_chunk, tmp, log)
        row["reference"] = {k: v for k, v in ref.items() if k not in ("image", "floor_map")}
        if args.reference_only:
            return row
        r_img, floor = ref["image"], ref["floor"]
        exposure = 0.9 / max(float(np.quantile(luminance(r_img), 0.99)), 1e-6)
        row["exposure"] = exposure
        ldr = {"reference": tonemap(r_img, exposure)}
        m = lambda img: metrics(img, r_img, floor, exposure, ref["floor_map"])

        # covariance_adaptive at each budget; the main budget's wall time is T.
        ad_scene = write_variant(src, "adaptive", tmp)
        adaptive = []
        for f in args.adaptive_budgets:
            log("  covariance_adaptive --time %.2f" % (budget * f))
            exr = os.path.join(tmp, "adaptive_%g.exr" % f)
            s = ct.render(ad_scene, exr, seed=1, seconds=budget * f)
            ch = read_exr(exr)
            phases, share = phase_share(s)
            e = dict(m(ch["rgb"]), seconds=s["wall_seconds"], budget=budget * f, spp=s["spp"], samples=s["samples"],
                     phases=phases, covariance_and_reconstruction_share=share)
            adaptive.append(e)
            if f == 1.0:
                main_ch, main_stats = ch, s
        row["adaptive_main"] = args.adaptive_budgets.index(1.0)
        ad_main = adaptive[row["adaptive_main"]]
        T = ad_main["seconds"]
        row["T"] = T
        row["adaptive"] = adaptive
        ldr["adaptive"] = tonemap(main_ch["rgb"], exposure)

        # AOVs for OIDN.
        log("  aov (%d spp)" % args.aov_spp)
        aov_exr = os.path.join(tmp, "aov.exr")
        s = ct.render(write_variant(src, "aov", tmp), aov_exr, seed=1, spp=args.aov_spp)
        aov = read_exr(aov_exr)
        aov_seconds = s["wall_seconds"]
        albedo, normal = aov["albedo"], aov["nn"]

        # Path series at T (seeds 1..N); prefix averages give n*T.
        path_scene = write_variant(src, "path", tmp)
        acc, n_done, path_series, path_img, spp_total, path_seconds = None, 0, [], None, 0, 0.0
        oidn_series = []
        oidn_seconds = []
        path_images, render_seconds = [], []
        seeds = [dict(ad_main, seed=1)]
        for i in range(args.series):
            log("  path --time %.2f (seed %d)" % (T, i + 1))
            exr = os.path.join(tmp, "path_%d.exr" % i)
            s = ct.render(path_scene, exr, seed=i + 1, seconds=T)
            img = read_exr(exr)["rgb"]
            path_images.append(img)
            render_seconds.append(s["wall_seconds"])
            if i + 2 <= args.adaptive_seeds:  # the main budget's further seeds, between the path renders
                log("  covariance_adaptive --time %.2f (seed %d)" % (budget, i + 2))
                a_exr = os.path.join(tmp, "adaptive_seed%d.exr" % (i + 2))
                a_s = ct.render(ad_scene, a_exr, seed=i + 2, seconds=budget)
                seeds.append(dict(m(read_exr(a_exr)["rgb"]), seconds=a_s["wall_seconds"], spp=a_s["spp"],
                                  samples=a_s["samples"], seed=i + 2))
            acc = img if acc is None else acc + img
            n_done += 1
            spp_total += s["spp"]
            path_seconds += s["wall_seconds"]
            if i == 0:
                path_img, path_stats = img, s
            if n_done & (n_done - 1) == 0:  # 1, 2, 4, 8, ...
                avg = acc / n_done
                path_series.append(dict(m(avg), seconds=path_seconds, spp=spp_total, renders=n_done))
                dn, dt = denoise(avg, albedo, normal)
                oidn_seconds.append(dt)
                oidn_series.append(dict(m(dn), seconds=path_seconds + aov_seconds + dt, spp=spp_total, renders=n_done))
        oidn_time = float(np.median(oidn_seconds))
        if len(seeds) > 1:
            mean_of_seeds(ad_main, seeds)
        T_adaptive = ad_main["seconds"]
        row["T_adaptive_mean"] = T_adaptive
        row["aov"] = {"spp": args.aov_spp, "seconds": aov_seconds, "oidn_seconds": oidn_time}
        row["path"] = dict(path_series[0], samples=path_stats["samples"])
        row["path_series"] = path_series
        row["path_render_seconds"] = render_seconds
        row["path_render_gram"] = render_gram(path_images, r_img).tolist()
        del path_images
        row["path_oidn_series"] = oidn_series
        ldr["path"] = tonemap(path_img, exposure)

        # Path + OIDN at equal time: the path budget is what AOVs and denoising leave of T.
        t_path = max(0.05, T - aov_seconds - oidn_time)
        log("  path --time %.2f for OIDN" % t_path)
        exr = os.path.join(tmp, "path_for_oidn.exr")
        s = ct.render(path_scene, exr, seed=100, seconds=t_path)
        dn, dt = denoise(read_exr(exr)["rgb"], albedo, normal)
        row["path_oidn"] = dict(m(dn), seconds=s["wall_seconds"] + aov_seconds + dt, path_seconds=s["wall_seconds"],
                                spp=s["spp"])
        ldr["path_oidn"] = tonemap(dn, exposure)

        # Mitsuba 3.
        obstacle = mitsuba_obstacle(src) if not args.no_mitsuba else "--no-mitsuba"
        if obstacle:
            row["mitsuba"] = {"status": "not rendered: " + obstacle}
        else:
            mi_scene = write_variant(src, "mitsuba", tmp)
            t_oidn = max(0.05, T - aov_seconds - oidn_time)
            roles = sorted([("oidn", t_oidn)] + [("series", T * f) for f in args.mitsuba_times], key=lambda r: r[1])
            targets = [t for _, t in roles]
            log("  mitsuba llvm_ad_rgb, time targets %s" % ", ".join("%.1f" % t for t in targets))
            try:
                res = run_mitsuba(mi_scene, defines, args.threads, targets, os.path.join(tmp, "mitsuba"),
                                  args.mitsuba_pass_spp)
                snaps = res["snapshots"]
                series = [dict(m(sn["image"]), seconds=sn["seconds"], spp=sn["spp"], target=t)
                          for (role, t), sn in zip(roles, snaps) if role == "series"]
                eq_i = min((i for i, (role, t) in enumerate(roles) if role == "series"), key=lambda i: abs(roles[i][1] - T))
                fo_i = next(i for i, (role, _) in enumerate(roles) if role == "oidn")
                eq, fo = snaps[eq_i], snaps[fo_i]
                dn, dt = denoise(fo["image"], albedo, normal)
                row["mitsuba"] = dict(m(eq["image"]), status="ok", seconds=eq["seconds"], spp=eq["spp"],
                                      seconds_per_spp=res["seconds_per_spp_calibration"])
                row["mitsuba_oidn"] = dict(m(dn), seconds=fo["seconds"] + aov_seconds + dt, spp=fo["spp"],
                                           note="covtrace's albedo/normal AOVs (same camera and scene)")
                row["mitsuba_series"] = series
                ldr["mitsuba"] = tonemap(eq["image"], exposure)
                ldr["mitsuba_oidn"] = tonemap(dn, exposure)
            except (RuntimeError, ValueError, StopIteration) as e:
                row["mitsuba"] = {"status": "failed: %r" % e}

        # Time to reach the adaptive relative MSE: raw, minus the reference's floor, and path's interval.
        (row["time_to_adaptive_rel_mse"], row["time_to_adaptive_rel_mse_minus_ref_noise"],
         row["path_time_ratio_interval"]) = time_ratios(row)

        # Pictures.
        prefix = os.path.join(img_dir, cfg["name"])
        files = {}
        for k, v in ldr.items():
            p = "%s_%s.png" % (prefix, k)
            save_png(p, (v * 255 + 0.5).astype(np.uint8))
            files[k] = os.path.relpath(p, out_dir)
        dens, spp = main_ch["density"][..., 0], main_ch["spp"][..., 0]
        hi = max(float(np.quantile(spp, 0.995)), float(np.quantile(dens, 0.995)), 1.0)
        colormap_png(prefix + "_density.png", dens, "viridis", 0.1, hi, log=True)
        colormap_png(prefix + "_spp.png", spp, "viridis", 0.1, hi, log=True)
        files["density"] = os.path.relpath(prefix + "_density.png", out_dir)
        files["spp"] = os.path.relpath(prefix + "_spp.png", out_dir)
        row["colour_scale_log10_spp"] = [-1.0, math.log10(hi)]
        row["filter_picture_scale"], row["widest_filter_std_px"] = filter_picture(prefix + "_filters.png", ldr["adaptive"], main_ch["filter.xx"][..., 0],
                       main_ch["filter.xy"][..., 0], main_ch["filter.yy"][..., 0], max(6, width // 32))
        files["filters"] = os.path.relpath(prefix + "_filters.png", out_dir)
        error_plot(prefix + "_error.png", "%s (%dx%d): error versus time" % (cfg["name"], width, height), [
            ("covtrace path", path_series, "o-"),
            ("covtrace path + OIDN", oidn_series, "s-"),
            ("Mitsuba 3 path", row.get("mitsuba_series"), "^-"),
            ("covariance_adaptive", adaptive, "*-"),
        ])
        files["error_plot"] = os.path.relpath(prefix + "_error.png", out_dir)
        insets = []
        for j, box in enumerate(cfg["insets"]):
            names, px = inset_pngs("%s_inset%d" % (prefix, j), ldr, box, 3)
            insets.append({"box_pixels": px, "files": {k: os.path.relpath(v, out_dir) for k, v in names.items()}})
        row["files"] = files
        row["insets"] = insets
        row["load_average_after"] = os.getloadavg()
    return row


# ---------------------------------------------------------------- report

def time_ratios(row):
    """From a results row (run_scene's, or a committed results.json's): the time each curve (path, path + OIDN,
    Mitsuba) needs to reach the adaptive's relMSE over its wall time, raw and minus the reference's noise floor, and
    ratio_interval of path's (its renders resampled when the row has their Gram matrix, else its curve fixed)."""
    ad = row["adaptive"][row["adaptive_main"]]
    T = row.get("T_adaptive_mean", ad["seconds"])
    floor = row["reference"]["floor"]
    raw, cor = {}, {}
    for name, key in (("path", "path_series"), ("path_oidn", "path_oidn_series"), ("mitsuba", "mitsuba_series")):
        pts = row.get(key)
        if not pts:
            continue
        t, e = [p["seconds"] for p in pts], [p["rel_mse"] for p in pts]
        raw[name] = time_ratio(t, e, ad["rel_mse"], T)
        cor[name] = time_ratio_minus_floor(t, e, ad["rel_mse"], T, floor, [p.get("rel_mse_minus_ref_noise_se") for p in pts],
                                           ad.get("rel_mse_minus_ref_noise_se"))
    interval = None
    if row.get("path_series"):
        seed_errors = [s["rel_mse"] for s in ad.get("per_seed") or [ad]]
        if "path_render_gram" in row:
            interval = ratio_interval(seed_errors, T, floor, row["path_render_seconds"], np.array(row["path_render_gram"]))
        elif len(seed_errors) > 1:  # one seed and no renders' data: nothing to draw from
            pts = row["path_series"]
            interval = ratio_interval(seed_errors, T, floor, curve=([p["seconds"] for p in pts], [p["rel_mse"] for p in pts]))
    return raw, cor, interval


def verdict(row):
    """Per metric: where covariance_adaptive stands against the other methods at equal time."""
    ad = row["adaptive"][row["adaptive_main"]]
    lines = []
    for other, label in (("path", "covtrace path"), ("path_oidn", "covtrace path + OIDN"), ("mitsuba", "Mitsuba 3 path"),
                         ("mitsuba_oidn", "Mitsuba 3 path + OIDN")):
        o = row.get(other)
        if not o or "rel_mse" not in o:
            continue
        parts = []
        for metric, better_low in (("rel_mse", True), ("flip", True), ("ssim", False)):
            a, b = ad[metric], o[metric]
            win = a < b if better_low else a > b
            if metric == "ssim":
                parts.append("SSIM %.4f vs %.4f (%s)" % (a, b, "adaptive better" if win else "adaptive worse"))
            else:
                ratio = b / a if a > 0 else float("inf")
                parts.append("%s %.3g vs %.3g (%s; other / adaptive = %.3g)" % ("relMSE" if metric == "rel_mse" else "FLIP", a, b,
                                                              "adaptive better" if win else "adaptive worse", ratio))
                f = row.get("reference", {}).get("floor")
                if metric == "rel_mse" and f is not None and a > f and b > f:  # the floor pulls this ratio toward 1
                    parts[-1] = parts[-1][:-1] + ", minus the reference's noise %.3g)" % ((b - f) / (a - f))
        lines.append((label, "; ".join(parts)))
    return ad, lines


def redo_insets(results, out_dir):
    """Crops the insets again from the saved PNGs with the boxes of SCENES (after a box changed)."""
    import matplotlib.pyplot as plt

    boxes = {c["name"]: c["insets"] for c in SCENES}
    for row in results["scenes"]:
        if "files" not in row or row["scene"] not in boxes:
            continue
        keys = [k for k in ("reference", "adaptive", "path", "path_oidn", "mitsuba", "mitsuba_oidn") if k in row["files"]]
        ldr = {k: plt.imread(os.path.join(out_dir, row["files"][k]))[..., :3] for k in keys}
        prefix = os.path.join(out_dir, "img", row["scene"])
        row["insets"] = []
        for j, box in enumerate(boxes[row["scene"]]):
            names, px = inset_pngs("%s_inset%d" % (prefix, j), ldr, box, 3)
            row["insets"].append({"box_pixels": px, "files": {k: os.path.relpath(v, out_dir) for k, v in names.items()}})
    with open(os.path.join(out_dir, "results.json"), "w") as f:
        json.dump(results, f, indent=1)


def write_report(results, out_dir):
    esc = lambda s: str(s).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    h = ["<!doctype html><html><head><meta charset='utf-8'><title>covtrace equal-time evaluation</title><style>",
         "body{font-family:sans-serif;max-width:1300px;margin:auto;font-size:14px}"
         "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}"
         "figure{display:inline-block;margin:4px;text-align:center}figcaption{font-size:12px}"
         "img.px{image-rendering:pixelated}.note{background:#f6f6e8;padding:6px}",
         "</style></head><body><h1>covtrace: covariance_adaptive at equal time</h1>"]
    meta = results["meta"]
    h.append("<p class='note'>%s</p>" % esc(meta["summary"]))
    h.append("<p>What the numbers mean, and the analysis of where and why covariance_adaptive loses: "
             "<a href='README.md'>README.md</a> next to this report.</p>")
    h.append("<p>Machine: %s cores, load average at the end %s; covtrace %s; Mitsuba %s; threads %d; scale %.2f of "
             "the scenes' default resolution. Relative MSE = mean((a-r)^2/(r^2+0.01)) against the cached path-traced "
             "reference (its own noise floor is given; subtract it for the error of the method alone). FLIP and SSIM on "
             "the tone-mapped (clipped sRGB) images shown. Path images at n*T average n independent renders of T "
             "each.</p>" % (meta["machine"]["cpus"], ", ".join("%.1f" % x for x in meta["load_average_at_end"]),
                            esc(meta["covtrace_commit"][:10]), esc(meta["mitsuba"]), meta["threads"], meta["scale"]))
    for row in results["scenes"]:
        if "error" in row:
            h.append("<h2>%s</h2><p>failed: %s</p>" % (esc(row["scene"]), esc(row["error"])))
            continue
        ad, lines = verdict(row)
        h.append("<h2>%s (%s%s, %dx%d)</h2>" % (esc(row["scene"]), esc(row["file"]),
                                                 "".join(" -D %s=%s" % kv for kv in row["defines"].items()),
                                                 row["width"], row["height"]))
        h.append("<p>covtrace %s, run %s.</p>" % (esc(row.get("covtrace_commit", "?")[:10]), esc(row.get("date", "?"))))
        ref = row["reference"]
        h.append("<p>Equal time T = %.2f s (covariance_adaptive's wall time, budget %.2f s). Reference: %d spp "
                 "(noise floor in relative MSE %.2e).</p>" % (row["T"], ad["budget"], ref["spp"], ref["floor"]))
        h.append("<table><tr><th>method</th><th>seconds</th><th>spp</th><th>relMSE</th><th>relMSE - ref noise</th>"
                 "<th>FLIP</th><th>SSIM</th><th>relMSE without the worst 0.1 % pixels</th><th>share of relMSE in them</th><th>image mean / reference mean</th></tr>")
        for key, label in (("adaptive", "covariance_adaptive"), ("path", "covtrace path"), ("path_oidn", "covtrace path + OIDN"),
                           ("mitsuba", "Mitsuba 3 path"), ("mitsuba_oidn", "Mitsuba 3 path + OIDN")):
            e = ad if key == "adaptive" else row.get(key)
            if not e or "rel_mse" not in e:
                if e and "status" in e:
                    h.append("<tr><td style='text-align:left'>%s</td><td colspan=6 style='text-align:left'>%s</td></tr>"
                             % (label, esc(e["status"])))
                continue
            h.append("<tr><td style='text-align:left'>%s</td><td>%.2f</td><td>%s</td><td>%.3e</td><td>%.3e</td><td>%.4f</td>"
                     "<td>%.4f</td><td>%.3e</td><td>%.0f %%</td><td>%.4f</td></tr>" % (
                         label, e["seconds"], e.get("spp", "-"), e["rel_mse"], e["rel_mse_minus_ref_noise"], e["flip"],
                         e["ssim"], e.get("rel_mse_without_worst_0.1pct_pixels", float("nan")),
                         100 * e.get("rel_mse_share_of_worst_0.1pct_pixels", float("nan")), e.get("mean_ratio", float("nan"))))
        h.append("</table>")
        h.append("<p><b>Time to reach the adaptive relative MSE</b> (%.3e): " % ad["rel_mse"])
        parts = [esc("%s: %s" % (k, match_text(v))) for k, v in row["time_to_adaptive_rel_mse"].items()]
        h.append("; ".join(parts) + ".</p>")
        if "time_to_adaptive_rel_mse_minus_ref_noise" in row:
            h.append("<p><b>The same without the reference's noise</b> (every relMSE minus the floor %.2e: the adaptive's "
                     "%.3e): " % (ref["floor"], ad["rel_mse"] - ref["floor"]))
            parts = [esc("%s: %s" % (k, match_text(v))) for k, v in row["time_to_adaptive_rel_mse_minus_ref_noise"].items()]
            h.append("; ".join(parts) + ".</p>")
        if row.get("path_time_ratio_interval"):
            h.append("<p>%s.</p>" % esc(interval_text(row["path_time_ratio_interval"])))
        if ad.get("covariance_and_reconstruction_share") is not None:
            h.append("<p>Covariance tracing + reconstruction: %.1f %% of the adaptive render (phases: %s).</p>" % (
                100 * ad["covariance_and_reconstruction_share"],
                esc(", ".join("%s %.2f s" % kv for kv in ad["phases"].items()))))
        else:
            h.append("<p>The adaptive render's stats give no phase timings.</p>")
        h.append("<ul>" + "".join("<li>vs %s: %s</li>" % (esc(a), esc(b)) for a, b in lines) + "</ul>")
        f = row["files"]
        h.append("<div>")
        for k, label in (("reference", "reference"), ("adaptive", "covariance_adaptive"), ("path", "path"),
                         ("path_oidn", "path + OIDN"), ("mitsuba", "Mitsuba 3"), ("mitsuba_oidn", "Mitsuba 3 + OIDN")):
            if k in f:
                h.append("<figure><img src='%s'><figcaption>%s</figcaption></figure>" % (f[k], label))
        h.append("</div><div>")
        for inset in row["insets"]:
            for k, p in inset["files"].items():
                h.append("<figure><img class='px' src='%s'><figcaption>%s</figcaption></figure>" % (p, esc(k)))
            h.append("<br>")
        h.append("</div><div>")
        for k, label in (("density", "predicted density (eq. 5.6), log"), ("spp", "samples taken, log (same scale)"),
                         ("filters", "reconstruction filters: 1&sigma; ellipses &times; %.2f (widest &sigma; %.1f px)" % (
                             row.get("filter_picture_scale", float("nan")), row.get("widest_filter_std_px", float("nan"))))):
            h.append("<figure><img src='%s'><figcaption>%s</figcaption></figure>" % (f[k], label))
        h.append("</div><img src='%s'>" % f["error_plot"])
    h.append("</body></html>")
    with open(os.path.join(out_dir, "report.html"), "w") as fh:
        fh.write("\n".join(h))


def interval_text(iv):
    """How path's bootstrap interval of the time ratio reads."""
    b = lambda x: "unbounded" if x is None else "%.3gx" % x
    return ("path's %.0f %% bootstrap interval of the ratio: %s-%s raw, %s-%s minus the reference's noise (%d "
            "replicates: the adaptive's %s, the path curve %s; the reference's own noise is not resampled)" % (
                100 * iv["level"], b(iv["raw"][0]), b(iv["raw"][1]), b(iv["minus_ref_noise"][0]), b(iv["minus_ref_noise"][1]),
                iv["replicates"], "one seed, fixed" if iv["adaptive_seeds"] < 2 else "%d seeds %s" % (
                    iv["adaptive_seeds"], "by a Student t draw" if iv["seed_draw"] == "t" else "resampled"),
                iv["path_curve"]))


def match_text(v):
    """How a method's time to reach the adaptive error reads."""
    if "status" in v:
        return v["status"]
    if v.get("points_kept", 0) < v.get("points", 0):
        return "%s; %d of its %d points above the floor's noise" % (
            match_text({k: x for k, x in v.items() if k not in ("points", "points_kept")}), v["points_kept"], v["points"])
    if v.get("seconds") is None:
        return "never on its fitted curve (slope %.2f)" % v["fit_slope"]
    r = v.get("ratio_to_adaptive")
    if r is None:
        r = v["seconds"] / v["T"] if v.get("T") else float("nan")
    if v["where"] == "inside":
        return "%.2fx T (interpolated)" % r
    if v["where"] == "above":
        return "below its shortest render: < 1x T (power-law estimate %.2gx)" % r
    return "%.2fx T (extrapolated beyond its longest render, slope %.2f)" % (r, v["fit_slope"])


def summary(results):
    parts = []
    for row in results:
        if "error" in row:
            continue
        ad, _ = verdict(row)
        t = row["time_to_adaptive_rel_mse"].get("path", {})
        tc = row.get("time_to_adaptive_rel_mse_minus_ref_noise", {}).get("path")
        iv = row.get("path_time_ratio_interval")
        extra = ""
        if tc:
            extra += "; minus the reference's noise: %s" % match_text(tc)
        if iv:
            b = lambda x: "unbounded" if x is None else "%.3gx" % x
            extra += " (%.0f %% interval %s-%s raw, %s-%s minus the noise)" % (
                100 * iv["level"], b(iv["raw"][0]), b(iv["raw"][1]), b(iv["minus_ref_noise"][0]), b(iv["minus_ref_noise"][1]))
        po = row.get("path_oidn", {})
        parts.append("%s: time path needs to reach the adaptive relMSE: %s%s; vs path+OIDN at equal time relMSE %.3g vs "
                     "%.3g, FLIP %.3f vs %.3f, SSIM %.3f vs %.3f" % (
                         row["scene"], match_text(t) if t else "n/a", extra,
                         ad["rel_mse"], po.get("rel_mse", float("nan")), ad["flip"], po.get("flip", float("nan")),
                         ad["ssim"], po.get("ssim", float("nan"))))
    return ". ".join(parts) + "."


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--binary", help="covtrace binary (default: a private copy of $CARGO_TARGET_DIR/release/covtrace)")
    ap.add_argument("--scenes", default="", help="comma-separated subset of: " + ", ".join(s["name"] for s in SCENES))
    ap.add_argument("--required-only", action="store_true", help="only the scenes issue 6 requires (snooker, helicopter)")
    ap.add_argument("--quick", action="store_true", help="smoke run: quarter resolution, short budgets, short series")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--scale", type=float, default=None, help="resolution scale of the scenes' own (1; --quick 0.25)")
    ap.add_argument("--budget-factor", type=float, default=1.0, help="multiplies every adaptive budget")
    ap.add_argument("--ref-factor", type=float, default=1.0, help="multiplies every reference spp")
    ap.add_argument("--ref-chunk", type=int, default=512, help="spp per cached reference chunk")
    ap.add_argument("--series", type=int, default=8, help="path renders of T each (averages of 1, 2, 4, ... of them)")
    ap.add_argument("--adaptive-seeds", type=int, default=None,
                    help="renders (seeds 1..N) of the main adaptive budget, between the first path renders: the target "
                         "relMSE and T are their means (3; --quick 1)")
    ap.add_argument("--adaptive-budgets", default="0.5,1,2", help="factors of the main budget for the adaptive curve")
    ap.add_argument("--mitsuba-times", default="0.5,1,2,4", help="factors of T for the Mitsuba series")
    ap.add_argument("--mitsuba-pass-spp", type=int, default=32)
    ap.add_argument("--aov-spp", type=int, default=16)
    ap.add_argument("--no-mitsuba", action="store_true")
    ap.add_argument("--reference-only", action="store_true", help="only fill the reference cache")
    ap.add_argument("--report-only", action="store_true", help="rewrite report.html from the existing results.json")
    ap.add_argument("--binary-commit", help="commit the --binary was built from (default: this checkout's HEAD)")
    ap.add_argument("--keep-others", action="store_true",
                    help="keep the rows of scenes not rendered now from the existing results.json (each row names its commit)")
    ap.add_argument("--out", help="output folder (default: bench/equal_time, or /tmp/covtrace-equal-time-quick with --quick)")
    args = ap.parse_args()
    if args.quick:
        args.scale = args.scale or 0.25
        args.budget_factor *= 0.5
        args.ref_factor *= 1.0 / 16
        args.series = min(args.series, 2)
        args.adaptive_budgets = "1"
        args.adaptive_seeds = args.adaptive_seeds or 1
        args.mitsuba_times = "1"
        args.ref_chunk = min(args.ref_chunk, 256)
    args.scale = args.scale or 1.0
    args.adaptive_seeds = args.adaptive_seeds or 3
    if not 1 <= args.adaptive_seeds <= args.series + 1:
        ap.error("--adaptive-seeds must be between 1 and --series + 1 (%d), got %d" % (args.series + 1, args.adaptive_seeds))
    args.adaptive_budgets = [float(x) for x in args.adaptive_budgets.split(",")]
    if 1.0 not in args.adaptive_budgets:
        args.adaptive_budgets.append(1.0)
    args.mitsuba_times = [float(x) for x in args.mitsuba_times.split(",")]
    if 1.0 not in args.mitsuba_times:
        args.mitsuba_times.append(1.0)
    out_dir = args.out or ("/tmp/covtrace-equal-time-quick" if args.quick else HERE)
    os.makedirs(out_dir, exist_ok=True)
    if args.report_only:
        results = json.load(open(os.path.join(out_dir, "results.json")))
        for row in results["scenes"]:  # the floor-corrected ratios and the interval, from the row's own numbers
            if "error" not in row and "time_to_adaptive_rel_mse_minus_ref_noise" not in row:
                _, row["time_to_adaptive_rel_mse_minus_ref_noise"], row["path_time_ratio_interval"] = time_ratios(row)
                row["ratios_minus_ref_noise_added_by"] = "run.py --report-only, from this row's numbers"
        redo_insets(results, out_dir)
        results["meta"]["summary"] = summary(results["scenes"])
        write_report(results, out_dir)
        print(results["meta"]["summary"])
        return

    private = None
    if not args.binary:
        src = os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(REPO, "target")), "release", "covtrace")
        if not os.path.isfile(src):
            sys.exit("%s not found: cargo build --release -p covtrace-cli (or pass --binary)" % src)
        fd, private = tempfile.mkstemp(prefix="covtrace-equal-time-bin-")
        os.close(fd)
        shutil.copy2(src, private)
        args.binary = private
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    wanted = set(filter(None, args.scenes.split(",")))
    t_start = time.time()
    log = lambda s: print("[%6.0fs] %s" % (time.time() - t_start, s), flush=True)
    rows = []
    try:
        for cfg in SCENES:
            if (wanted and cfg["name"] not in wanted) or (args.required_only and not cfg["required"]):
                continue
            try:
                rows.append(run_scene(cfg, args, out_dir, log))
            except (RuntimeError, OSError, KeyError, ValueError, StopIteration) as e:
                import traceback

                traceback.print_exc()
                log("  %s failed: %r" % (cfg["name"], e))
                rows.append({"scene": cfg["name"], "file": cfg["file"], "error": repr(e)})
    finally:
        if private:
            os.remove(private)
    commit = subprocess.run(["git", "-C", REPO, "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    for row in rows:
        row["covtrace_commit"] = args.binary_commit or commit
        row["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    old_path = os.path.join(out_dir, "results.json")
    if args.keep_others and os.path.isfile(old_path):
        done = {r["scene"] for r in rows}
        order = [c["name"] for c in SCENES]
        rows += [r for r in json.load(open(old_path))["scenes"] if r["scene"] not in done]
        rows.sort(key=lambda r: order.index(r["scene"]) if r["scene"] in order else len(order))
    meta = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "load_average_at_end": os.getloadavg(),
        "mitsuba": mi.__version__,
        "covtrace_commit": args.binary_commit or commit,
        "threads": args.threads,
        "scale": args.scale,
        "quick": args.quick,
        "settings": {k: v for k, v in vars(args).items() if k != "binary"},
        "rel_mse": "mean((a-r)^2/(r^2+%g)) over pixels and RGB against the reference r" % REL_EPS,
        "flip_ssim": "on the tone-mapped images (exposure: 0.9 at the reference's 99th luminance percentile, clip, sRGB)",
        "wall_seconds": "covtrace: --json wall_seconds (scene loading excluded); Mitsuba: mi.render + numpy copy after a warm-up",
        "run_seconds": time.time() - t_start,
    }
    if args.reference_only:
        print(json.dumps(rows, indent=1))
        return
    meta["summary"] = summary(rows)
    results = {"meta": meta, "scenes": rows}
    with open(os.path.join(out_dir, "results.json"), "w") as f:
        json.dump(results, f, indent=1)
    write_report(results, out_dir)
    log("wrote %s/results.json and report.html" % out_dir)
    print(meta["summary"])


if __name__ == "__main__":
    main()
