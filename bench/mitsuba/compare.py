#!/usr/bin/env python3
"""covtrace side by side with Mitsuba 3.

For each benchmark scene, a prepared copy is written to a temporary folder (never into the
repository): Mitsuba 0.4 syntax upgraded to 3.0 (Mitsuba 3 refuses 0.x files), file names made
absolute, and the benchmark's resolution and max_depth written in. covtrace (the release CLI,
`covtrace render ... --spp N --json`) and Mitsuba 3 (variants scalar_rgb and llvm_ad_rgb) render
that same copy at the same resolution, spp and max_depth.

Timing: covtrace's render time comes from its --json stats (scene loading excluded). Mitsuba is
timed around `mi.render` plus copying the result into numpy, after a warm-up render (of the
same spp for llvm_ad_rgb, so its kernels are compiled and cached before timing). Each renderer
is timed --repeats times and the fastest run counts (the machine may be shared); the load
average is recorded.

Agreement: relative MSE mean((a - b)^2 / (b^2 + 1e-2)) over pixels and RGB channels between
covtrace and Mitsuba (llvm_ad_rgb) at the same spp. The same measure between two renders with
different seeds, of Mitsuba and of covtrace, gives each renderer's noise floor: unbiased
renderers give relMSE(covtrace, Mitsuba) near the mean of the two floors. The ratio of mean
RGB (covtrace / Mitsuba) shows colour or brightness offsets.

Writes bench/mitsuba/results.json and prints a table. Run with the venv from
scripts/bench-venv.sh:  .venv/bin/python bench/mitsuba/compare.py [--quick] [--scenes a,b]
"""
import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))
SHARED = os.environ.get("COVTRACE_SHARED", os.path.join(REPO, "..", "shared"))
if not os.path.isdir(os.path.join(SHARED, "scenes")) and os.path.isdir("/work/shared/scenes"):
    SHARED = "/work/shared"

# name, scene file (relative to shared/), width, height, max_depth, spp for timing.
SCENES = [
    ("cbox", "scenes/mitsuba-data/scenes/cbox/cbox.xml", 256, 256, 6, 256),
    ("matpreview", "scenes/mitsuba-data/scenes/matpreview/matpreview.xml", 400, 300, 6, 64),
    ("sponza", "scenes/lajolla/sponza/sponza.xml", 384, 288, 6, 64),
    ("veach_mi", "scenes/lajolla/veach_mi/mi.xml", 384, 256, 2, 64),
]
VARIANTS = ["scalar_rgb", "llvm_ad_rgb"]
REL_EPS = 1e-2


def snake(name):
    """Mitsuba 0.x camelCase parameter names in Mitsuba 3 spelling (toWorld -> to_world)."""
    special = {"intIOR": "int_ior", "extIOR": "ext_ior"}
    if name in special:
        return special[name]
    return re.sub(r"(?<=[a-z0-9])([A-Z])", lambda m: "_" + m.group(1).lower(), name)


def prepare(src, width, height, max_depth, out_dir):
    """Write the benchmark copy of `src` into out_dir; returns (path, notes on what changed)."""
    tree = ET.parse(src)
    root = tree.getroot()
    notes = []
    base = os.path.dirname(os.path.abspath(src))
    version = root.get("version", "3.0.0")
    old = int(version.split(".")[0]) < 2
    if old:
        root.set("version", "3.0.0")
        notes.append("upgraded from %s" % version)
    for parent in root.iter():
        for el in list(parent):
            if old:
                if el.tag == "lookAt":
                    el.tag = "lookat"
                if el.get("name"):
                    el.set("name", snake(el.get("name")))
                if el.get("type") and el.tag in ("integrator",) and el.get("type") != el.get("type").lower():
                    el.set("type", snake(el.get("type")))
            name = el.get("name")
            # Mitsuba 3 knows no banner, no crease angle for meshes, no ldsampler dimension.
            if name == "banner" or (name == "dimension" and parent.tag == "sampler"):
                parent.remove(el)
                continue
            if name == "max_smooth_angle":
                parent.remove(el)
                notes.append("dropped max_smooth_angle (unknown to Mitsuba 3)")
                continue
            if name == "filename" and not os.path.isabs(el.get("value", "")):
                el.set("value", os.path.join(base, el.get("value")))
    for film in root.iter("film"):
        for el in film:
            if el.get("name") == "width":
                el.set("value", str(width))
            if el.get("name") == "height":
                el.set("value", str(height))
    for integ in root.findall("integrator"):
        if integ.get("type") == "path":
            found = False
            for el in integ:
                if el.get("name") == "max_depth":
                    el.set("value", str(max_depth))
                    found = True
            if not found:
                ET.SubElement(integ, "integer", {"name": "max_depth", "value": str(max_depth)})
    notes = sorted(set(notes))
    dst = os.path.join(out_dir, os.path.basename(src))
    tree.write(dst, encoding="utf-8", xml_declaration=True)
    return dst, notes


def read_exr(path):
    import mitsuba as mi

    return np.array(mi.Bitmap(path), dtype=np.float64)[..., :3]


def rel_mse(a, b):
    return float(np.mean((a - b) ** 2 / (b * b + REL_EPS)))


def run_covtrace(binary, scene, spp, out_dir, seed=0):
    exr = os.path.join(out_dir, "covtrace_%d.exr" % seed)
    stats = os.path.join(out_dir, "covtrace_%d.json" % seed)
    cmd = [binary, "render", scene, "--spp", str(spp), "--seed", str(seed), "-o", exr, "--json", stats, "--quiet"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        msg = (p.stderr or p.stdout).strip().splitlines()
        msg = msg[-1] if msg else "exit status %d" % p.returncode
        return None, msg.replace(os.path.dirname(scene) + os.sep, "")
    with open(stats) as f:
        s = json.load(f)
    return {"image": exr, "seconds": s["wall_seconds"], "samples": s["samples"], "spp": s["spp"]}, None


MITSUBA_WORKER = r"""
import json, sys, time
import numpy as np
import mitsuba as mi
variant, scene_path, spp, out, repeats = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], int(sys.argv[5])
seeds = sys.argv[6:]
mi.set_variant(variant)
scene = mi.load_file(scene_path)
res = {}
# Warm-up: the same spp for JIT variants (compiles and caches their kernels), one for scalar.
img = mi.render(scene, spp=spp if "llvm" in variant or "cuda" in variant else 1, seed=0)
np.array(img)
for seed in map(int, seeds):
    times = []
    for _ in range(repeats if seed == int(seeds[0]) else 1):
        t0 = time.perf_counter()
        img = mi.render(scene, spp=spp, seed=seed)
        arr = np.array(img)
        times.append(time.perf_counter() - t0)
    res["seconds_%d" % seed] = min(times)
    res["all_seconds_%d" % seed] = times
    np.save(out + "_%d.npy" % seed, arr[..., :3].astype(np.float64))
res["pixels"] = int(arr.shape[0] * arr.shape[1])
print("RESULT " + json.dumps(res))
"""


def run_mitsuba(variant, scene, spp, out_dir, seeds, repeats):
    out = os.path.join(out_dir, "mitsuba_" + variant)
    p = subprocess.run([sys.executable, "-c", MITSUBA_WORKER, variant, scene, str(spp), out, str(repeats)]
                       + [str(s) for s in seeds],
                       capture_output=True, text=True)
    if p.returncode != 0:
        lines = [l for l in (p.stderr or p.stdout).strip().splitlines() if l.strip()]
        return None, lines[-1] if lines else "exit status %d" % p.returncode
    try:
        res = json.loads(p.stdout[p.stdout.rindex("RESULT ") + 7:].strip())
    except (ValueError, IndexError):
        return None, "no result from the Mitsuba worker: " + (p.stdout + p.stderr)[-300:]
    res["images"] = {s: np.load(out + "_%d.npy" % s) for s in seeds}
    return res, None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--binary", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(REPO, "target")),
                                                     "release", "covtrace"))
    ap.add_argument("--scenes", default="", help="comma-separated subset of: " + ", ".join(s[0] for s in SCENES))
    ap.add_argument("--quick", action="store_true", help="a quarter of the spp (a smoke run, not for results.json)")
    ap.add_argument("--repeats", type=int, default=2, help="timed runs per renderer; the fastest counts")
    ap.add_argument("--out", default=os.path.join(HERE, "results.json"))
    args = ap.parse_args()
    if not os.path.isfile(args.binary):
        sys.exit("covtrace binary %s not found: cargo build --release -p covtrace-cli" % args.binary)
    import mitsuba as mi

    wanted = set(filter(None, args.scenes.split(",")))
    results = []
    for name, rel, width, height, max_depth, spp in SCENES:
        if wanted and name not in wanted:
            continue
        if args.quick:
            spp = max(4, spp // 4)
        src = os.path.join(SHARED, rel)
        row = {"scene": name, "file": rel, "width": width, "height": height, "max_depth": max_depth, "spp": spp}
        results.append(row)
        if not os.path.isfile(src):
            row["status"] = "scene file missing"
            continue
        with tempfile.TemporaryDirectory(prefix="covtrace-bench-") as tmp:
            scene, notes = prepare(src, width, height, max_depth, tmp)
            row["prepared"] = notes
            cov, err = run_covtrace(args.binary, scene, spp, tmp)
            if cov is None:
                row["covtrace"] = {"status": "cannot render: " + err}
            else:
                # Repeats use other seeds: their spread is covtrace's own noise floor.
                times = [cov["seconds"]]
                cov_img = read_exr(cov["image"])
                cov_noise = None
                for k in range(1, args.repeats):
                    again, err = run_covtrace(args.binary, scene, spp, tmp, seed=k)
                    times.append(again["seconds"] if again else float("inf"))
                    if again and k == 1:
                        cov_noise = rel_mse(read_exr(again["image"]), cov_img)
                row["covtrace"] = {"status": "ok", "seconds": min(times), "all_seconds": times,
                                   "samples_per_second": cov["samples"] / min(times),
                                   "rel_mse_noise_floor": cov_noise}
            for variant in VARIANTS:
                seeds = [1, 2] if variant == "llvm_ad_rgb" else [1]
                m, err = run_mitsuba(variant, scene, spp, tmp, seeds, args.repeats)
                if m is None:
                    row[variant] = {"status": "failed: " + err}
                    continue
                sps = m["pixels"] * spp / m["seconds_1"]
                entry = {"status": "ok", "seconds": m["seconds_1"], "all_seconds": m["all_seconds_1"],
                         "samples_per_second": sps}
                if cov is not None:
                    entry["throughput_ratio"] = row["covtrace"]["samples_per_second"] / sps
                    if m["images"][1].shape != cov_img.shape:
                        entry["rel_mse_covtrace"] = None
                        entry["note"] = "image sizes differ: %s vs %s" % (m["images"][1].shape, cov_img.shape)
                    else:
                        entry["rel_mse_covtrace"] = rel_mse(cov_img, m["images"][1])
                        entry["mean_rgb_ratio_covtrace"] = (cov_img.mean((0, 1)) / m["images"][1].mean((0, 1))).tolist()
                if 2 in m["images"]:
                    entry["rel_mse_noise_floor"] = rel_mse(m["images"][2], m["images"][1])
                row[variant] = entry
        row["status"] = "ok"
        print_row(row)

    meta = {
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "mitsuba": mi.__version__,
        "rel_mse": "mean((a-b)^2/(b^2+%g)) over pixels and RGB; b = Mitsuba llvm_ad_rgb seed 1" % REL_EPS,
        "throughput": "samples per second = pixels*spp / render seconds (covtrace: --json wall_seconds; "
                      "Mitsuba: mi.render + numpy copy after a warm-up render)",
        "quick": args.quick,
        "load_average_at_end": os.getloadavg(),
        "covtrace_binary": args.binary,
        "covtrace_commit": subprocess.run(["git", "-C", REPO, "rev-parse", "HEAD"], capture_output=True,
                                          text=True).stdout.strip(),
    }
    if not args.quick or args.out != os.path.join(HERE, "results.json"):
        with open(args.out, "w") as f:
            json.dump({"meta": meta, "scenes": results}, f, indent=2)
        print("wrote", args.out)
    print_table(results)


def fmt(v, spec):
    return format(v, spec) if isinstance(v, (int, float)) else "-"


def print_row(row):
    print("%s: %s" % (row["scene"], json.dumps({k: v for k, v in row.items() if k != "scene"})), flush=True)


def print_table(results):
    print()
    print("%-11s %9s %5s | %-12s | %11s %11s | %10s %10s | %9s %9s %9s | %s" % (
        "scene", "size", "spp", "covtrace", "scalar", "llvm", "ratio/scal", "ratio/llvm",
        "relMSE", "noise mi", "noise cov", "mean RGB covtrace/Mitsuba"))
    for r in results:
        c = r.get("covtrace", {})
        s = r.get("scalar_rgb", {})
        l = r.get("llvm_ad_rgb", {})
        ok = c.get("status") == "ok"
        cstat = "%.3f Ms/s" % (c["samples_per_second"] / 1e6) if ok else "unsupported"
        ms = lambda d: "%.3f Ms/s" % (d["samples_per_second"] / 1e6) if "samples_per_second" in d else "-"
        ratio = l.get("mean_rgb_ratio_covtrace")
        print("%-11s %9s %5d | %-12s | %11s %11s | %10s %10s | %9s %9s %9s | %s" % (
            r["scene"], "%dx%d" % (r["width"], r["height"]), r["spp"], cstat, ms(s), ms(l),
            fmt(s.get("throughput_ratio"), ".2f"), fmt(l.get("throughput_ratio"), ".2f"),
            fmt(l.get("rel_mse_covtrace"), ".2e"), fmt(l.get("rel_mse_noise_floor"), ".2e"),
            fmt(c.get("rel_mse_noise_floor"), ".2e"),
            " ".join("%.3f" % v for v in ratio) if ratio else "-"))
    for r in results:
        for k in ("covtrace", "scalar_rgb", "llvm_ad_rgb"):
            st = r.get(k, {}).get("status", "")
            if st and st != "ok":
                print("  %s / %s: %s" % (r["scene"], k, st))


if __name__ == "__main__":
    main()
