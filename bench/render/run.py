#!/usr/bin/env python3
"""Render-speed benchmark: covtrace vs Mitsuba 3 (llvm_ad_rgb) on the same scenes, same settings.

Scenes: scenes/cornell-box.xml (ours) and Mitsuba's cbox (mitsuba-data/scenes/cbox/cbox.xml),
both at res 256, max_depth 6, with `--threads` workers (default 2). For each: covtrace is run
from the release binary (`--json` stats; wall time, and the child's CPU time from rusage), and
Mitsuba in this process after a warm-up render at the same spp (JIT compilation excluded), the
timed render's image copied to numpy so that the timing includes the whole evaluation.

Rates are samples (pixels x spp) per second: by wall time, and by CPU time scaled to the worker
count ("cpu-normalised", what the rate would be on idle cores; use this on a shared machine).
Writes bench/render/results.json.

Setup (once): scripts/bench-venv.sh  (creates .venv with mitsuba and numpy)
Run:          .venv/bin/python bench/render/run.py [--spp 32] [--threads 2] [--reps 3]
"""
import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "bench"))
from shared_data import shared_dir  # noqa: E402


def covtrace_binary(explicit):
    if explicit:
        return explicit
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    b = os.path.join(target, "release", "covtrace")
    if not os.path.exists(b):
        sys.exit(f"{b} not found: run `cargo build --release` first")
    return b


def children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_covtrace(binary, scene, defines, spp, threads, out_dir, extra=()):
    stats = os.path.join(out_dir, "stats.json")
    cmd = [binary, "render", scene, "--spp", str(spp), "--threads", str(threads), "--quiet",
           "-o", os.path.join(out_dir, "covtrace.exr"), "--json", stats, *extra]
    for k, v in defines.items():
        cmd += ["-D", f"{k}={v}"]
    c0 = children_cpu()
    subprocess.run(cmd, check=True, env=dict(os.environ, COVTRACE_SHARED=shared_dir()))
    cpu = children_cpu() - c0
    s = json.load(open(stats))
    render_wall = s["wall_seconds"]
    return {"samples": s["samples"], "wall_seconds": render_wall, "cpu_seconds": cpu}


def run_mitsuba(mi, dr, scene, defines, spp, threads):
    import numpy as np
    dr.set_thread_count(threads)
    sc = mi.load_file(scene, **{k: v for k, v in defines.items()})
    np.array(mi.render(sc, spp=spp, seed=0))  # warm-up: JIT compilation
    c0, w0 = time.process_time(), time.perf_counter()
    img = np.array(mi.render(sc, spp=spp, seed=1))
    w1, c1 = time.perf_counter(), time.process_time()
    h, w = img.shape[:2]
    return {"samples": w * h * spp, "wall_seconds": w1 - w0, "cpu_seconds": c1 - c0}


def rates(r, threads):
    return {"wall": r["samples"] / r["wall_seconds"], "cpu_normalised": r["samples"] / r["cpu_seconds"] * threads}


def best(runs):
    # Fastest repetition by CPU time (least disturbed by other load).
    return min(runs, key=lambda r: r["cpu_seconds"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--no-mitsuba", action="store_true")
    ap.add_argument("--wavefront", action="store_true",
                    help="also time `covtrace render --wavefront` (entry covtrace_wavefront, same reps)")
    # The shared target dir's release binary may be overwritten by another worktree's build:
    # copy yours somewhere and pass it here.
    ap.add_argument("--binary", help="covtrace binary (default: $CARGO_TARGET_DIR/release/covtrace)")
    args = ap.parse_args()

    shared = shared_dir()
    scenes = {
        "cornell-box": (os.path.join(ROOT, "scenes", "cornell-box.xml"), {"res": 256, "max_depth": 6}),
        "mitsuba-cbox": (os.path.join(shared, "scenes", "mitsuba-data", "scenes", "cbox", "cbox.xml"),
                         {"res": 256, "max_depth": 6}),
    }
    binary = covtrace_binary(args.binary)
    mi = dr = None
    if not args.no_mitsuba:
        import drjit as dr
        import mitsuba as mi
        mi.set_variant("llvm_ad_rgb")

    results = {"binary": binary, "spp": args.spp, "threads": args.threads, "reps": args.reps,
               "machine": {"cpus": os.cpu_count(), "load_avg": os.getloadavg(), "platform": platform.platform()},
               "scenes": {}}
    for name, (path, defines) in scenes.items():
        entry = {}
        with tempfile.TemporaryDirectory() as tmp:
            ct = best([run_covtrace(binary, path, defines, args.spp, args.threads, tmp) for _ in range(args.reps)])
        entry["covtrace"] = dict(ct, msamples_per_s={k: v / 1e6 for k, v in rates(ct, args.threads).items()})
        line = f"{name:14s} covtrace {entry['covtrace']['msamples_per_s']['cpu_normalised']:.3f} Ms/s (cpu-norm)" \
               f" {entry['covtrace']['msamples_per_s']['wall']:.3f} Ms/s (wall)"
        if args.wavefront:
            with tempfile.TemporaryDirectory() as tmp:
                wf = best([run_covtrace(binary, path, defines, args.spp, args.threads, tmp, ["--wavefront"])
                           for _ in range(args.reps)])
            entry["covtrace_wavefront"] = dict(wf, msamples_per_s={k: v / 1e6 for k, v in rates(wf, args.threads).items()})
            line += f" | --wavefront {entry['covtrace_wavefront']['msamples_per_s']['cpu_normalised']:.3f} Ms/s (cpu-norm)"
        if mi is not None:
            ms = best([run_mitsuba(mi, dr, path, defines, args.spp, args.threads) for _ in range(args.reps)])
            entry["mitsuba_llvm_ad_rgb"] = dict(ms, msamples_per_s={k: v / 1e6 for k, v in rates(ms, args.threads).items()})
            entry["ratio_covtrace_over_mitsuba"] = {
                k: entry["covtrace"]["msamples_per_s"][k] / entry["mitsuba_llvm_ad_rgb"]["msamples_per_s"][k]
                for k in ("wall", "cpu_normalised")}
            line += f" | mitsuba {entry['mitsuba_llvm_ad_rgb']['msamples_per_s']['cpu_normalised']:.3f} Ms/s (cpu-norm)" \
                    f" {entry['mitsuba_llvm_ad_rgb']['msamples_per_s']['wall']:.3f} (wall)" \
                    f" | ratio {entry['ratio_covtrace_over_mitsuba']['cpu_normalised']:.2f} (cpu-norm)" \
                    f" {entry['ratio_covtrace_over_mitsuba']['wall']:.2f} (wall)"
        print(line, flush=True)
        results["scenes"][name] = entry
    with open(os.path.join(HERE, "results.json"), "w") as f:
        json.dump(results, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
