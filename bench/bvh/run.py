#!/usr/bin/env python3
"""BVH benchmark: covtrace vs Embree (PyPI wheel `embreex`) on the same triangles and rays.

One invocation: builds and runs crates/covtrace/examples/bench_bvh.rs (which loads bunny.ply
and all shapes of sponza.serialized, builds our BVH, writes the world-space triangles and the
ray sets -- pinhole primary rays and cosine-distributed diffuse bounces from the primary hits --
and times our build and traversal with 1 and 2 threads), then builds Embree's BVH over the same
triangles, traces the same rays with 1 and 2 workers, checks that both find the same hits, and
writes bench/bvh/results.json.

Embree through embreex traces one ray per rtcIntersect1/rtcOccluded1 call in a Cython loop that
holds the GIL, so its 2-worker numbers use two forked processes (started together after a
barrier; the slower one's time counts). One-thread rates are measured in thread CPU time on both
sides (the machine may be shared), two-thread rates in wall time (noisy under load).

Setup (once): python3 -m venv bench/bvh/.venv && bench/bvh/.venv/bin/pip install embreex numpy
Run:          bench/bvh/.venv/bin/python bench/bvh/run.py [--width 512] [--reps 3]
"""
import argparse
import json
import multiprocessing as mp
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def shared_dir():
    if "COVTRACE_SHARED" in os.environ:
        return os.environ["COVTRACE_SHARED"]
    for c in (os.path.join(ROOT, "..", "shared"), os.path.join(ROOT, "..", "..", "shared"), "/work/shared"):
        if os.path.isdir(os.path.join(c, "scenes")):
            return os.path.abspath(c)
    sys.exit("shared scenes not found; set COVTRACE_SHARED")


def load_mesh(path):
    d = open(path, "rb").read()
    assert d[:4] == b"MESH"
    nv, nt = np.frombuffer(d[4:12], dtype="<u4")
    v = np.frombuffer(d[12:12 + nv * 12], dtype="<f4").reshape(-1, 3)
    i = np.frombuffer(d[12 + nv * 12:12 + nv * 12 + nt * 12], dtype="<u4").reshape(-1, 3)
    return np.ascontiguousarray(v, dtype=np.float32), np.ascontiguousarray(i, dtype=np.int32)


def load_rays(path):
    d = open(path, "rb").read()
    assert d[:4] == b"RAYS"
    n = int(np.frombuffer(d[4:8], dtype="<u4")[0])
    r = np.frombuffer(d[8:8 + n * 32], dtype="<f4").reshape(-1, 8)
    return np.ascontiguousarray(r[:, 0:3]), np.ascontiguousarray(r[:, 3:6])


def build_embree(v, i):
    scene = rtcs.EmbreeScene()
    TriangleMesh(scene, v, i)
    # The scene commits (builds its BVH) on the first query.
    scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32), query="OCCLUDED")
    return scene


def timed(scene, o, d, query):
    # Thread CPU time: robust when other processes share the machine (as on the Rust side).
    t = time.thread_time()
    r = scene.run(o, d, query=query)
    return time.thread_time() - t, r


def _worker(scene, o, d, query, barrier, q):
    barrier.wait()
    t = time.perf_counter()
    scene.run(o, d, query=query)
    q.put(time.perf_counter() - t)


def timed_2proc(scene, o, d, query):
    ctx = mp.get_context("fork")
    barrier, q = ctx.Barrier(2), ctx.Queue()
    h = len(o) // 2
    ps = [ctx.Process(target=_worker, args=(scene, o[a:b], d[a:b], query, barrier, q)) for a, b in ((0, h), (h, len(o)))]
    for p in ps:
        p.start()
    times = [q.get() for _ in ps]
    for p in ps:
        p.join()
    return max(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=512, help="primary rays: width x width pixels")
    ap.add_argument("--reps", type=int, default=5, help="best of this many runs")
    ap.add_argument("--no-build", action="store_true", help="skip cargo build")
    args = ap.parse_args()
    env = dict(os.environ)
    target = env.setdefault("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "-p", "covtrace", "--example", "bench_bvh"], cwd=ROOT, env=env, check=True)
    exe = os.path.join(target, "release", "examples", "bench_bvh")
    work = tempfile.mkdtemp(prefix="bvhbench")
    ours = json.loads(subprocess.run([exe, shared_dir(), work, str(args.width), str(args.reps)], check=True, capture_output=True, text=True).stdout)

    results = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()},
               "width": args.width, "reps": args.reps, "scenes": []}
    try:
        with open("/proc/cpuinfo") as f:
            results["machine"]["cpu"] = next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    rows = []
    for sc in ours:
        name = sc["scene"]
        v, i = load_mesh(os.path.join(work, name + ".mesh"))
        builds = []
        for _ in range(args.reps):
            t = time.perf_counter()
            scene = build_embree(v, i)
            builds.append(time.perf_counter() - t)
        entry = {"scene": name, "triangles": int(len(i)), "ours": sc, "embree": {"build_seconds": min(builds), "sets": {}}}
        rows.append((name, "build s (lower is better)", sc["build_seconds_2t"], min(builds)))
        for set_name in ("primary", "diffuse"):
            o, d = load_rays(os.path.join(work, f"{name}_{set_name}.rays"))
            e = {"rays": int(len(o))}
            for label, query in (("intersect", "DISTANCE"), ("occluded", "OCCLUDED")):
                best1, res = min((timed(scene, o, d, query) for _ in range(args.reps)), key=lambda x: x[0])
                best2 = min(timed_2proc(scene, o, d, query) for _ in range(args.reps))
                e[f"{label}_rays_per_s_1t"] = len(o) / best1
                e[f"{label}_rays_per_s_2t"] = len(o) / best2
                if label == "intersect":
                    t_emb = np.where(np.asarray(res) < 1e30, np.asarray(res, dtype=np.float64), -1.0)
                    t_ours = np.fromfile(os.path.join(work, f"{name}_{set_name}.ours_t"), dtype="<f4").astype(np.float64)
                    both = (t_emb >= 0) & (t_ours >= 0)
                    same = (both & (np.abs(t_emb - t_ours) <= 1e-4 * np.maximum(1.0, np.abs(t_emb)))) | ((t_emb < 0) & (t_ours < 0))
                    e["hits"] = int((t_emb >= 0).sum())
                    e["agreement"] = float(same.mean())
            entry["embree"]["sets"][set_name] = e
            for label in ("intersect", "occluded"):
                for n in (1, 2):
                    k = f"{label}_rays_per_s_{n}t"
                    rows.append((name, f"{set_name} {label} Mrays/s {n}t", sc["sets"][set_name][k] / 1e6, e[k] / 1e6))
        results["scenes"].append(entry)

    ratios = [r[2] / r[3] for r in rows if "Mrays" in r[1]]
    results["geomean_speed_ratio_ours_over_embree"] = float(np.exp(np.mean(np.log(ratios))))
    print(f"{'scene':8} {'measure':34} {'ours':>10} {'embree':>10} {'ours/embree':>12}")
    for name, what, a, b in rows:
        print(f"{name:8} {what:34} {a:10.3f} {b:10.3f} {a / b:12.2f}")
    for sc in results["scenes"]:
        for s, e in sc["embree"]["sets"].items():
            print(f"{sc['scene']:8} {s:8} hit agreement with Embree: {100 * e['agreement']:.3f}% of rays")
    print(f"geometric mean speed ratio ours/embree: {results['geomean_speed_ratio_ours_over_embree']:.2f} (target >= 0.7)")
    with open(os.path.join(HERE, "results.json"), "w") as f:
        json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
