#!/usr/bin/env python3
"""Bias / variance decomposition of covariance_adaptive's error, per pixel and per image region (issue 6).

For each scene (half resolution by default, --scale 1 as run.py): N renders of `covariance_adaptive --time B` (or `--spp`; seeds 1..N, with
the integrator's `diagnostic_aovs`: the same samples also reconstructed with the box filter of their own
pixel) and N renders of `path --spp S` with S the adaptive renders' mean spp (the same sample count,
uniformly spread). Against the cached reference r (run.py's cache; its per-pixel noise is subtracted):

    bias²    = (mean over seeds − r)² − var/N − var(r)      (unbiased per pixel)
    variance = spread across seeds (ddof 1)
    expected relMSE of one render = mean over pixels and RGB of (bias² + variance) / (r² + 0.01)

for the gather ("adaptive"), the box filter of the same samples ("box") and path at the same spp ("path").
Regions come from the primary hits (covtrace's `aov` integrator, shape_index at --mask-spp renders of 1 spp
each, so motion and lens are sampled): helicopter rotor (any sample on the rotor), body (all on body or
skids), background (all on the out-of-focus wall), shadow (all on the floor, reference below 0.9 of the
floor without the toy), floor (lit), other (mixed pixels); snooker balls, cloth, glint (the brightest
0.1 % of the reference), other. Region numbers are shares of the image's relMSE (sum over the region's
pixels / all pixels), so the regions of one method add up to its total.

--sampler NAME[:PARAM=VALUE...] (or a --compare label's sampler=NAME[:...]) renders the measured scenes (adaptive and
path) with that <sampler> type instead of the scene's (its sample_count and seed kept); the reference, its cache key and
the region masks keep the scene's own. --path-factors F1,F2,... renders path at F × the adaptive's mean spp (one render
per seed and factor: right for stratified samplers, whose one long render beats averaged short ones) and reports the
time path needs to reach the adaptive's relMSE (run.py's log-log interpolation) over the adaptive's time (issue 6's ratio),
and the same in samples (path's spp there over the adaptive's mean spp: independent of the machine's load).

Writes <out>/decompose.json and per scene PNG maps (<scene>_<method>_bias.png / _var.png, log scale, and
<scene>_regions.png). Use the venv python (/work/wt/harness/.venv/bin/python).
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import cli  # noqa: E402
import run  # noqa: E402  (the equal-time harness: scene variants, reference cache, metrics, PNG helpers)

REGIONS = {
    "helicopter": ["rotor", "body", "background", "shadow", "floor", "other"],
    "snooker": ["balls", "cloth", "glint", "other"],
}


def save_entries(path, entries, log):
    """Adds each label's entry to the JSON file at `path`, keeping the other labels there; via a temporary file and a
    rename, so an interrupted run never leaves a half-written file."""
    results = json.load(open(path)) if os.path.isfile(path) else {}
    results.update(entries)
    with open(path + ".tmp", "w") as f:
        json.dump(results, f, indent=1)
    os.replace(path + ".tmp", path)
    log("wrote " + path)


def compare_entry(spec, params):
    """`LABEL=BINARY[,NAME=VALUE...]` of --compare: (label, binary, `params` updated with the label's own)."""
    label, rest = spec.split("=", 1)
    binary, *own = rest.split(",")
    p = dict(params)
    p.update(dict(o.split("=", 1) for o in own))
    return label, binary, p


def variant(src, kind, tmp, params, tag=""):
    """The scene's adaptive (with diagnostic AOVs and `params`), path or mask variant in tmp (`tag`: a name suffix)."""
    if kind == "mask":
        d = run.write_variant(src, "aov", tmp)
        with open(d) as f:
            s = f.read().replace(run.AOVS, "sid:shape_index")
        dst = os.path.join(tmp, "mask_" + os.path.basename(src))
        with open(dst, "w") as f:
            f.write(s)
        return dst
    d = run.write_variant(src, kind, tmp)
    if kind == "adaptive":
        tree = ET.parse(d)
        integ = run.own_integrator(tree.getroot())
        ET.SubElement(integ, "boolean", {"name": "diagnostic_aovs", "value": "true"})
        for k, v in params.items():
            ET.SubElement(integ, param_tag(v), {"name": k, "value": v})
        if tag:
            d = os.path.join(tmp, "%s_%s" % (tag, os.path.basename(d)))
        tree.write(d, encoding="utf-8", xml_declaration=True)
    return d


def with_sampler(scene, spec, tag):
    """`scene` (a variant in the temporary directory) with its <sampler> of `spec` = NAME[:PARAM=VALUE...] (sample_count
    and seed kept, other parameters dropped), written next to it with `tag` in its name; `scene` itself if spec is None."""
    if not spec:
        return scene
    name, *own = spec.split(":")
    tree = ET.parse(scene)
    found = list(tree.getroot().iter("sampler"))
    if len(found) != 1:
        raise SystemExit("expected one <sampler> in %s, found %d" % (scene, len(found)))
    el = found[0]
    el.set("type", name)
    for c in list(el):
        if c.get("name") not in ("sample_count", "seed"):
            el.remove(c)
    for k, v in (o.split("=", 1) for o in own):
        ET.SubElement(el, param_tag(v), {"name": k, "value": v})
    dst = os.path.join(os.path.dirname(scene), "%s_%s_%s" % (tag, name, os.path.basename(scene)))
    tree.write(dst, encoding="utf-8", xml_declaration=True)
    return dst


def param_tag(v):
    if v in ("true", "false"):
        return "boolean"
    if v.lstrip("-").isdigit():
        return "integer"
    try:
        float(v)
        return "float"
    except ValueError:
        return "string"


def without_shapes(src, tmp, drop):
    """The path variant with the shapes at indices `drop` (file order) removed."""
    d = run.write_variant(src, "path", tmp)
    tree = ET.parse(d)
    root = tree.getroot()
    shapes = [e for e in root if e.tag == "shape"]
    for i in drop:
        root.remove(shapes[i])
    dst = os.path.join(tmp, "noshape_" + os.path.basename(src))
    tree.write(dst, encoding="utf-8", xml_declaration=True)
    return dst


def shape_list(src):
    root = ET.parse(src).getroot()
    out = []
    for e in root:
        if e.tag == "shape":
            ref = e.find("ref")
            out.append((e.get("type"), ref.get("id") if ref is not None else None))
    return out


def masks(name, src, ct, tmp, ref, k, log):
    """Region label per pixel (index into REGIONS[name])."""
    sids = ct.shape_ids(variant(src, "mask", tmp, {}), tmp, k)  # K x H x W
    names = REGIONS[name]
    lum = run.luminance(ref)
    lab = np.full(lum.shape, names.index("other"), dtype=int)
    shapes = shape_list(src)
    if name == "helicopter":
        # File order: body, skids, rotor, floor, wall, light.
        body, skids, rotor, floor, wall = 0, 1, 2, 3, 4
        on_floor = (sids == floor).all(axis=0)
        log("  floor without the toy (64 spp) for the shadow mask")
        exr = os.path.join(tmp, "nototy.exr")
        ct.render(without_shapes(src, tmp, [body, skids, rotor]), exr, seed=7, spp=64)
        free = run.luminance(run.read_exr(exr)["rgb"])
        # 5x5 box smoothing of the unoccluded floor (smooth illumination; removes its noise).
        pad = np.pad(free, 2, mode="edge")
        free = sum(pad[dy:dy + free.shape[0], dx:dx + free.shape[1]] for dy in range(5) for dx in range(5)) / 25
        lab[on_floor] = names.index("floor")
        lab[on_floor & (lum < 0.9 * free)] = names.index("shadow")
        lab[np.isin(sids, [body, skids]).all(axis=0)] = names.index("body")
        lab[(sids == wall).all(axis=0)] = names.index("background")
        lab[(sids == rotor).any(axis=0)] = names.index("rotor")
    elif name == "snooker":
        spheres = [i for i, s in enumerate(shapes) if s[0] == "sphere"]
        lab[np.isin(sids, spheres).all(axis=0)] = names.index("balls")
        lab[(sids == 0).all(axis=0)] = names.index("cloth")  # the cloth slab is the first shape
        thr = np.quantile(lum, 0.999)
        lab[lum >= thr] = names.index("glint")
    return lab


def reference_with_noise(cfg, src, ct, width, height, tmp, log):
    ref = run.reference(cfg, src, ct, width, height, int(cfg["ref_spp"]), 512, tmp, log)
    d = os.path.join(run.REPO, ref["cache"])
    chunks = np.stack([run.read_exr(os.path.join(d, "chunk_%03d.exr" % i))["rgb"] for i in range(ref["chunks"])])
    return ref["image"], chunks.var(axis=0, ddof=1) / ref["chunks"]


def decompose(imgs, r, r_var):
    """Per-pixel (bias², variance) maps over RGB, relative (÷ (r² + 0.01)), averaged over RGB."""
    a = np.stack(imgs)
    n = a.shape[0]
    m = a.mean(axis=0)
    v = a.var(axis=0, ddof=1)
    d = r * r + run.REL_EPS
    bias2 = ((m - r) ** 2 - v / n - r_var) / d
    return bias2.mean(axis=2), (v / d).mean(axis=2), float(m.mean() / r.mean())


def table(bias2, var, lab, names):
    n = lab.size
    out = {"total": {"bias2": float(bias2.sum() / n), "variance": float(var.sum() / n)}}
    out["total"]["rel_mse"] = out["total"]["bias2"] + out["total"]["variance"]
    for k, name in enumerate(names):
        sel = lab == k
        b, v = float(bias2[sel].sum() / n), float(var[sel].sum() / n)
        out[name] = {"pixels": int(sel.sum()), "bias2": b, "variance": v, "rel_mse": b + v}
    return out


def log_png(path, x, vmin=1e-5, vmax=1e-1):
    run.colormap_png(path, np.maximum(x, vmin), "magma", vmin, vmax, log=True)


def summarise(name, args, rr, lab, r, r_var, ct, src, tmp, prefix, log, sampler=None):
    """One binary's renders (`rr`) against the reference: the scene's decompose.json entry; logs the table. `sampler`:
    the --sampler spec of the path renders."""
    names = REGIONS[name]
    height, width = r.shape[:2]
    gathered, boxed, spp, density, cost, levels, secs, phases = (rr[k] for k in ("gathered", "boxed", "spp", "density", "cost",
                                                                                "levels", "secs", "phases"))
    mean_spp = float(np.mean([x.mean() for x in spp]))
    sc = {"width": width, "height": height, "mean_spp": mean_spp, "seconds": float(np.mean(secs)),
          "reconstruction_seconds": float(np.mean([p["reconstruction"] for p in phases])),
          "covariance_seconds": float(np.mean([p["covariance"] for p in phases])),
          # Levels are continuous (the soft level choice): shares of the nearest integer level, and of pixels between two.
          "level_fractions": [float(np.mean([(np.rint(l) == k).mean() for l in levels])) for k in range(4)],
          "level_blended_fraction": float(np.mean([(l != np.rint(l)).mean() for l in levels])),
          "mean_spp_per_region": {n: float(np.mean([x[lab == k].mean() for x in spp])) if (lab == k).any() else 0.0
                                  for k, n in enumerate(names)},
          # Predicted (eq. 5.6, before clamping to [min_spp, max_spp]) and taken samples per region as
          # shares of the image's total: compare with the region's share of the error.
          "density_per_region": {n: float(np.mean([x[lab == k].mean() for x in density])) if (lab == k).any() else 0.0
                                 for k, n in enumerate(names)},
          "sample_share_per_region": {n: float(np.mean([x[lab == k].sum() / x.sum() for x in spp])) for k, n in enumerate(names)},
          # Share of the sampling time (the `seconds` AOV; at the allocation minimising the error in a
          # fixed time, n ∝ s/√c, each pixel's share of the error equals its share of the time).
          "time_share_per_region": {n: float(np.mean([x[lab == k].sum() / x.sum() for x in cost])) for k, n in enumerate(names)},
          "pixel_share_per_region": {n: float((lab == k).mean()) for k, n in enumerate(names)}}
    # Each render's own relMSE (reference noise subtracted): with several binaries at the same seeds, their
    # per-seed ratios are paired (same load period).
    d = r * r + run.REL_EPS
    sc["per_seed_rel_mse"] = [float((((g - r) ** 2 - r_var) / d).mean()) for g in gathered]
    log("  per seed relMSE: " + " ".join("%.3g" % x for x in sc["per_seed_rel_mse"]) + " | spp " +
        " ".join("%.0f" % x.mean() for x in spp))
    methods = {"adaptive": gathered, "box": boxed}
    if not args.no_path:
        path_scene = with_sampler(run.write_variant(src, "path", tmp), sampler, "path")
        ladder = []
        for f in args.path_factors:
            pimgs, psecs = [], []
            for s in range(args.first_seed, args.first_seed + args.seeds):
                exr = os.path.join(tmp, "path.exr")
                st = ct.render(path_scene, exr, seed=100 + s, spp=max(1, int(round(mean_spp * f))))
                pimgs.append(run.read_exr(exr)["rgb"])
                psecs.append(st["wall_seconds"])
            errs = [float((((g - r) ** 2 - r_var) / d).mean()) for g in pimgs]
            ladder.append({"factor": f, "spp": max(1, int(round(mean_spp * f))), "seconds": float(np.mean(psecs)),
                           "per_seed_rel_mse": errs, "rel_mse": float(np.mean(errs))})
            log("  path at %g x the adaptive's spp (%d): relMSE %.3g (per seed %s), %.2f s" % (
                f, ladder[-1]["spp"], ladder[-1]["rel_mse"], " ".join("%.3g" % e for e in errs), ladder[-1]["seconds"]))
            if f == args.path_factors[0]:
                methods["path"] = pimgs
                sc["path_spp"] = ladder[-1]["spp"]
        sc["path_ladder"] = ladder
        target = float(np.mean(sc["per_seed_rel_mse"]))
        tr = run.time_to_reach([p["seconds"] for p in ladder], [p["rel_mse"] for p in ladder], target)
        tr["ratio_to_adaptive"] = tr["seconds"] / sc["seconds"] if tr["seconds"] is not None else None
        sc["path_time_to_adaptive_rel_mse"] = tr
        # The same in samples (load-independent): path's spp at the adaptive's relMSE over the adaptive's mean spp.
        ts = run.time_to_reach([p["spp"] for p in ladder], [p["rel_mse"] for p in ladder], target)
        ts["ratio_to_adaptive"] = ts["seconds"] / mean_spp if ts["seconds"] is not None else None
        sc["path_spp_to_adaptive_rel_mse"] = ts
        log("  in samples: path needs %s spp (%s x the adaptive's %.0f; log-log slope %.2f)" % (
            "%.0f" % ts["seconds"] if ts["seconds"] else "-", "%.2f" % ts["ratio_to_adaptive"] if ts["ratio_to_adaptive"] else "-",
            mean_spp, ts["fit_slope"]))
        log("  path reaches the adaptive's relMSE %.3g in %s s (%s): %s x the adaptive's %.2f s" % (
            target, "%.2f" % tr["seconds"] if tr["seconds"] else "-", tr["where"],
            "%.2f" % tr["ratio_to_adaptive"] if tr["ratio_to_adaptive"] else "-", sc["seconds"]))
    per_pixel = {}
    for mname, imgs in methods.items():
        b, v, mr = decompose(imgs, r, r_var)
        per_pixel[mname] = v
        sc[mname] = dict(table(b, v, lab, names), mean_ratio=mr)
        log_png(prefix + "_%s_bias.png" % mname, b)
        log_png(prefix + "_%s_var.png" % mname, v)
    if "path" in per_pixel:
        # The box filter's variance if each render's counts n_p had been fixed in advance (drawn
        # independently of the samples they average): Σ σ_p² / n_p with σ_p² one sample's relative
        # variance from path's uniform renders (var × spp). Measured box variance above it is the cost
        # of choosing n_p from the same samples (winner's curse); it against path at the same mean spp
        # is the cost of the allocation's shape (n_p not ∝ σ_p/√c_p).
        sigma2 = per_pixel["path"] * sc["path_spp"]
        indep = np.mean([sigma2 / np.maximum(x, 1.0) for x in spp], axis=0)
        sc["box_if_independent"] = dict(table(np.zeros_like(indep), indep, lab, names))
    pal = np.array([[230, 60, 40], [240, 200, 40], [60, 120, 230], [40, 40, 40], [140, 200, 120], [200, 200, 200]], np.uint8)
    run.save_png(prefix + "_regions.png", pal[lab % len(pal)])
    for mname in methods:
        t = sc[mname]
        log("  %-8s relMSE %.3g = bias² %.3g + variance %.3g | " % (mname, t["total"]["rel_mse"], t["total"]["bias2"], t["total"]["variance"])
            + ", ".join("%s %.2g/%.2g" % (n, t[n]["bias2"], t[n]["variance"]) for n in names))
    if "box_if_independent" in sc:
        t = sc["box_if_independent"]
        log("  box if n_p were independent of the samples: variance %.3g | " % t["total"]["variance"]
            + ", ".join("%s %.2g" % (n, t[n]["variance"]) for n in names))
    log("  per region: pixels / samples / time / error share (adaptive), mean density → spp: " + ", ".join(
        "%s %.2f/%.2f/%.2f/%.2f %.3g→%.3g" % (n, sc["pixel_share_per_region"][n], sc["sample_share_per_region"][n],
                                       sc["time_share_per_region"][n],
                                       sc["adaptive"][n]["rel_mse"] / max(sc["adaptive"]["total"]["rel_mse"], 1e-30),
                                       sc["density_per_region"][n], sc["mean_spp_per_region"][n]) for n in names))
    return sc


def private_binary(binary, tmp):
    """`binary`, or a private copy of $CARGO_TARGET_DIR/release/covtrace in tmp (so other builds cannot change it mid-run)."""
    if binary is not None:
        return binary
    built = os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(run.REPO, "target")), "release", "covtrace")
    copy = os.path.join(tmp, "covtrace")
    shutil.copy2(built, copy)
    return copy


def head_commit():
    return subprocess.run(["git", "-C", run.REPO, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()


def scaled_resolution(name, binary, threads, scale, log):
    """run.py's scene `name` at `scale` of its default resolution: (cfg, scene file, width, height, Covtrace)."""
    cfg = [c for c in run.SCENES if c["name"] == name][0]
    src = os.path.join(run.SCENE_DIR, cfg["file"])
    w0, h0 = run.default_size(src)
    width, height = int(round(w0 * scale)), int(round(h0 * scale))
    ct = run.Covtrace(binary, threads, dict(cfg["defines"], width=str(width), height=str(height)))
    log("%s %dx%d" % (name, width, height))
    return cfg, src, width, height, ct


def main():
    ap = cli.parser(__doc__)
    cli.add(ap, "scenes", "seeds", "first-seed", "scale", "budget-factor", seeds=6)
    ap.add_argument("--spp", type=int, default=None, help="adaptive renders with --spp N instead of --time (deterministic "
                    "samples: two binaries reconstruct the same samples; give min_spp with --set)")
    cli.add(ap, "threads", "mask-spp", "set", "binary", "label")
    ap.add_argument("--compare", action="append", default=[], help="LABEL=BINARY[,NAME=VALUE...] (repeat): render each binary at "
                    "every seed, interleaved, and report each under its label (instead of --binary/--label); NAME=VALUE are "
                    "integrator parameters of that label only (after --set's)")
    ap.add_argument("--no-path", action="store_true")
    ap.add_argument("--sampler", default=None, help="NAME[:PARAM=VALUE...]: the measured renders' <sampler> type (a --compare "
                    "label's own: sampler=NAME[:...]); the reference and the masks keep the scene's")
    ap.add_argument("--path-factors", default="1", help="path renders at these multiples of the adaptive's mean spp (the "
                    "first is the one decomposed); with several, the time path needs to reach the adaptive's relMSE")
    cli.add(ap, "out")
    args = ap.parse_args()
    params = cli.params(args.set)
    args.path_factors = [float(f) for f in args.path_factors.split(",")]
    os.makedirs(args.out, exist_ok=True)
    log = cli.log
    with tempfile.TemporaryDirectory(prefix="covtrace-decompose-") as tmp:
        compare = [compare_entry(c, params) for c in args.compare]
        binary = private_binary(compare[0][1] if compare else args.binary, tmp)
        commit = head_commit()
        binaries = [(label, b) for label, b, _ in compare] if compare else [(args.label, binary)]
        label_params = {label: p for label, _, p in compare} if compare else {args.label: params}
        samplers = {label: p.pop("sampler", args.sampler) for label, p in label_params.items()}
        result_path = os.path.join(args.out, "decompose.json")
        entries = {label: {"commit": commit if not args.compare else None, "binary": b, "params": label_params[label], "sampler": samplers[label], "seeds": args.seeds,
                           "budget_factor": args.budget_factor, "scale": args.scale, "spp": args.spp,
                           "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "load_average": os.getloadavg(), "scenes": {}}
                   for label, b in binaries}
        for name in args.scenes.split(","):
            cfg, src, width, height, ct = scaled_resolution(name, binary, args.threads, args.scale, log)
            r, r_var = reference_with_noise(cfg, src, ct, width, height, tmp, log)
            lab = masks(name, src, ct, tmp, r, args.mask_spp, log)
            names = REGIONS[name]
            ad_scenes = {label: with_sampler(variant(src, "adaptive", tmp, label_params[label], label), samplers[label], label)
                         for label, _ in binaries}
            # Each binary's renders; with several binaries the seeds are interleaved (seed s of every binary,
            # then seed s + 1), so that a change of the machine's load falls on all of them alike.
            runs = {label: {"gathered": [], "boxed": [], "spp": [], "density": [], "cost": [], "levels": [], "secs": [],
                            "phases": []} for label, _ in binaries}
            for s in range(args.first_seed, args.first_seed + args.seeds):
                for label, bin_path in binaries:
                    bct = run.Covtrace(bin_path, args.threads, ct.defines)
                    ad_scene = ad_scenes[label]
                    exr = os.path.join(tmp, "ad.exr")
                    if args.spp:
                        st = bct.render(ad_scene, exr, seed=s, spp=args.spp)
                    else:
                        st = bct.render(ad_scene, exr, seed=s, seconds=cfg["budget"] * (args.scale / 0.5) ** 2 * args.budget_factor)
                    e = run.read_exr(exr)
                    rr = runs[label]
                    rr["gathered"].append(e["rgb"])
                    rr["boxed"].append(np.concatenate([e["box.R"], e["box.G"], e["box.B"]], axis=2))
                    rr["spp"].append(e["spp"][..., 0])
                    rr["density"].append(e["density"][..., 0])
                    rr["cost"].append(e["seconds"][..., 0] if "seconds" in e else np.ones_like(e["spp"][..., 0]))
                    rr["levels"].append(e["level"][..., 0])
                    rr["secs"].append(st["wall_seconds"])
                    rr["phases"].append(st["phases"])
                    log("  %s seed %d: %.1f s, mean spp %.1f, covariance %.2f s, reconstruction %.2f s" % (
                        label, s, st["wall_seconds"], rr["spp"][-1].mean(), st["phases"]["covariance"], st["phases"]["reconstruction"]))
            for label, _ in binaries:
                log(" %s:" % label)
                sc = summarise(name, args, runs[label], lab, r, r_var, ct, src, tmp, os.path.join(args.out, "%s_%s" % (label, name)), log,
                               samplers[label])
                entries[label]["scenes"][name] = sc
        save_entries(result_path, entries, log)


if __name__ == "__main__":
    main()
