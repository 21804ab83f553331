#!/usr/bin/env python3
"""Cost of the covariance buffer against path tracing (issue 5's target; thesis table 5.1: 2m36 of
covariance tracing against 25m of rendering on the snooker scene).

For each of the thesis's scenes: `covtrace covariance` with 10 covariance paths per pixel (occlusion grid
built and timed inside the command) against `covtrace render --spp 100` of the same scene and settings.
Both run from the release binary with `--threads` workers; times are wall seconds and, since the machine
is shared, the child's CPU seconds (rusage) too. The ratio uses CPU seconds (what it would be on idle
cores); target < 0.10. `ratio_extra_cpu_if_shared` subtracts paths/spp: the share of the render that the
covariance paths replace when the adaptive integrator splats them as radiance samples. Writes
bench/covariance/results.json.

Usage: python3 bench/covariance/run.py [--binary target/release/covtrace] [--compare OTHER_BINARY] [--threads 2]
       [--paths 10] [--spp 100] [--grid normal] [--grid-res 64] [--scenes fig5_9_snooker,fig5_11_helicopter]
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
DEFAULT_SCENES = "fig5_6_dof_checkerboard,fig5_7_moving_checkerboard,fig5_8_phong_spheres,fig5_9_snooker,fig5_11_helicopter"


def children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def timed(cmd):
    c0, t0 = children_cpu(), time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0, children_cpu() - c0


def measure(binary, a, scene, tmp):
    """Times `covariance` then `render --spp` of `scene` with `binary`; returns the scene's result record."""
    stats = os.path.join(tmp, "cov.json")
    cov_wall, cov_cpu = timed([binary, "covariance", scene, "-o", os.path.join(tmp, "cov.exr"), "--paths", str(a.paths),
                               "--grid", a.grid, "--grid-res", str(a.grid_res), "--threads", str(a.threads),
                               "--json", stats, "--quiet"])
    with open(stats) as f:
        cov_stats = json.load(f)
    ren_wall, ren_cpu = timed([binary, "render", scene, "-o", os.path.join(tmp, "img.exr"), "--spp", str(a.spp),
                               "--threads", str(a.threads), "--json", stats, "--quiet"])
    with open(stats) as f:
        ren_stats = json.load(f)
    ratio = cov_cpu / max(ren_cpu, 1e-9)
    # The commands' own step times exclude the scene load, which both pay (and which the adaptive
    # integrator pays once): grid + tracing against the 100 spp render.
    ratio_steps = cov_stats["wall_seconds"] / max(ren_stats["wall_seconds"], 1e-9)
    # With the covariance paths splatted as the adaptive render's first radiance samples
    # (frequency::buffer::trace_scene_with_samples), the covariance pass replaces `paths` of the `spp`
    # radiance samples: its extra cost is the rest.
    ratio_extra = ratio - a.paths / a.spp
    return {
        "covariance": {"wall_seconds": cov_wall, "cpu_seconds": cov_cpu, "stats": cov_stats},
        "render": {"wall_seconds": ren_wall, "cpu_seconds": ren_cpu, "spp": a.spp, "stats": ren_stats},
        "ratio_cpu": ratio,
        "ratio_wall": cov_wall / max(ren_wall, 1e-9),
        "ratio_steps_wall": ratio_steps,
        "ratio_extra_cpu_if_shared": ratio_extra,
        "under_10_percent": ratio < 0.10,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "covtrace"))
    ap.add_argument("--compare", help="another covtrace binary (e.g. the session start's), measured in the same "
                    "invocation just before --binary on each scene and printed side by side")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--paths", type=int, default=10)
    ap.add_argument("--spp", type=int, default=100)
    ap.add_argument("--grid", default="normal")
    ap.add_argument("--grid-res", type=int, default=64)
    ap.add_argument("--scenes", default=DEFAULT_SCENES)
    ap.add_argument("--out", default=os.path.join(HERE, "results.json"))
    a = ap.parse_args()
    for b in [a.binary] + ([a.compare] if a.compare else []):
        if not os.path.exists(b):
            sys.exit(f"{b} not found: build with cargo build --release -p covtrace-cli")
    results, compared = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in a.scenes.split(","):
            scene = os.path.join(ROOT, "scenes", name + ".xml")
            if a.compare:
                compared[name] = measure(a.compare, a, scene, tmp)
            r = results[name] = measure(a.binary, a, scene, tmp)
            cov, ren = r["covariance"], r["render"]
            line = (f"{name:28} covariance {cov['wall_seconds']:6.2f} s wall / {cov['cpu_seconds']:6.2f} s cpu; render {a.spp} spp "
                    f"{ren['wall_seconds']:6.2f} s wall / {ren['cpu_seconds']:6.2f} s cpu; ratio {r['ratio_cpu']:.3f} "
                    f"(without the load {r['ratio_steps_wall']:.3f})")
            if a.compare:
                c = compared[name]
                line += f" | --compare: ratio {c['ratio_cpu']:.3f} (without the load {c['ratio_steps_wall']:.3f})"
            print(line + ("" if r["ratio_cpu"] < 0.10 else "  [above the 10% target]"), flush=True)
    out = {
        "binary": a.binary,
        "threads": a.threads,
        "paths": a.paths,
        "spp": a.spp,
        "grid": a.grid,
        "grid_res": a.grid_res,
        "machine": {"cpus": os.cpu_count(), "load_avg": os.getloadavg(), "platform": platform.platform()},
        "scenes": results,
    }
    if a.compare:
        out["compare"] = {"binary": a.compare, "scenes": compared}
    with open(a.out, "w") as f:
        json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
