#!/usr/bin/env python3
"""BVH benchmark: covtrace vs Embree (PyPI wheel `embreex`) on the same triangles and rays.

One invocation: builds and runs crates/covtrace/examples/bench_bvh.rs (which loads bunny.ply
and all shapes of sponza.serialized, builds our BVH, writes the world-space triangles and the
ray sets -- pinhole primary rays and cosine-distributed diffuse bounces from the primary hits --
and times our build and one-thread traversal), then builds Embree's BVH over the same
triangles, traces the same rays, checks that both find the same hits, measures both on two
threads, and writes bench/bvh/results.json.

One thread: best of --reps runs, in thread CPU time on both sides (robust to other load).

Two threads (wall time, which other load on the machine disturbs): bench_bvh stays running
(`--serve`) and traces a ray set on a 2-thread pool on request, so that our runs and Embree's
are interleaved: each of --rounds rounds (after one warm-up round, discarded) measures every
(scene, ray set, query) once on each side, the side going first alternating, with the same
work on both sides (the ray set traced `passes` times, enough for ~--min-seconds per
measurement). Reported: the median rays/s of each side over the rounds, and the median of the
per-round ratios ours/Embree (each ratio pairs two runs made moments apart under the same load).
Embree through embreex traces one ray per rtcIntersect1/rtcOccluded1 call in a Cython loop that
holds the GIL, so its two workers are two forked processes (started together after a barrier,
each tracing half of the rays; the slower one's time counts).

Setup (once): python3 -m venv bench/bvh/.venv && bench/bvh/.venv/bin/pip install embreex numpy
Run:          bench/bvh/.venv/bin/python bench/bvh/run.py [--width 512] [--reps 5] [--rounds 9]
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
sys.path.insert(0, os.path.join(ROOT, "bench"))
from shared_data import shared_dir  # noqa: E402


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


def _worker(scene, o, d, query, passes, barrier, q):
    barrier.wait()
    t = time.perf_counter()
    for _ in range(passes):
        scene.run(o, d, query=query)
    q.put(time.perf_counter() - t)


def embree_2proc_rate(scene, o, d, query, passes):
    """Rays/s of two forked workers each tracing half of the rays `passes` times (wall time)."""
    ctx = mp.get_context("fork")
    barrier, q = ctx.Barrier(2), ctx.Queue()
    h = len(o) // 2
    ps = [ctx.Process(target=_worker, args=(scene, o[a:b], d[a:b], query, passes, barrier, q))
          for a, b in ((0, h), (h, len(o)))]
    for p in ps:
        p.start()
    times = [q.get() for _ in ps]
    for p in ps:
        p.join()
    return passes * len(o) / max(times)


class Ours:
    """The running bench_bvh --serve process."""

    def __init__(self, proc):
        self.proc = proc

    def rate(self, scene, set_name, query, threads, passes):
        self.proc.stdin.write(f"{scene} {set_name} {query} {threads} {passes}\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline().strip()
        if not line or line.startswith("error"):
            sys.exit(f"bench_bvh: {line or 'no answer'}")
        return float(line)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=512, help="primary rays: width x width pixels")
    ap.add_argument("--reps", type=int, default=5, help="one thread: best of this many runs")
    ap.add_argument("--rounds", type=int, default=9, help="two threads: interleaved rounds (median)")
    ap.add_argument("--min-seconds", type=float, default=0.25, help="two threads: work per measurement")
    ap.add_argument("--no-build", action="store_true", help="skip cargo build")
    ap.add_argument("--exe", help="a bench_bvh binary to use instead of building one (implies --no-build)")
    args = ap.parse_args()
    env = dict(os.environ)
    target = env.setdefault("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    if not args.no_build and not args.exe:
        subprocess.run(["cargo", "build", "--release", "-p", "covtrace", "--example", "bench_bvh"], cwd=ROOT, env=env, check=True)
    exe = args.exe or os.path.join(target, "release", "examples", "bench_bvh")
    work = tempfile.mkdtemp(prefix="bvhbench")
    proc = subprocess.Popen([exe, shared_dir(), work, str(args.width), str(args.reps), "--serve"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    ours = json.loads(proc.stdout.readline())
    server = Ours(proc)

    results = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()},
               "width": args.width, "reps": args.reps, "rounds_2t": args.rounds,
               "method": {"1t": "best of reps, thread CPU time, both sides",
                          "2t": "wall time; ours and Embree interleaved in each round (who goes first alternates), "
                                "one warm-up round discarded, same work on both sides; median rays/s over rounds "
                                "and median of the per-round ratios ours/Embree"},
               "scenes": []}
    try:
        with open("/proc/cpuinfo") as f:
            results["machine"]["cpu"] = next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    results["machine"]["load_average_start"] = list(os.getloadavg())
    rows = []
    embree_scenes, ray_sets, configs = {}, {}, []
    for sc in ours:
        name = sc["scene"]
        v, i = load_mesh(os.path.join(work, name + ".mesh"))
        builds = []
        for _ in range(args.reps):
            t = time.perf_counter()
            scene = build_embree(v, i)
            builds.append(time.perf_counter() - t)
        embree_scenes[name] = scene
        entry = {"scene": name, "triangles": int(len(i)), "ours": sc, "embree": {"build_seconds": min(builds), "sets": {}}}
        rows.append((name, "build s (lower is better)", sc["build_seconds_2t"], min(builds), None))
        for set_name in ("primary", "diffuse"):
            o, d = load_rays(os.path.join(work, f"{name}_{set_name}.rays"))
            ray_sets[(name, set_name)] = (o, d)
            e = {"rays": int(len(o))}
            for label, query in (("intersect", "DISTANCE"), ("occluded", "OCCLUDED")):
                best1, res = min((timed(scene, o, d, query) for _ in range(args.reps)), key=lambda x: x[0])
                e[f"{label}_rays_per_s_1t"] = len(o) / best1
                if label == "intersect":
                    t_emb = np.where(np.asarray(res) < 1e30, np.asarray(res, dtype=np.float64), -1.0)
                    t_ours = np.fromfile(os.path.join(work, f"{name}_{set_name}.ours_t"), dtype="<f4").astype(np.float64)
                    both = (t_emb >= 0) & (t_ours >= 0)
                    same = (both & (np.abs(t_emb - t_ours) <= 1e-4 * np.maximum(1.0, np.abs(t_emb)))) | ((t_emb < 0) & (t_ours < 0))
                    e["hits"] = int((t_emb >= 0).sum())
                    e["agreement"] = float(same.mean())
                # Two threads: enough passes that each measurement takes about --min-seconds.
                rate = min(e[f"{label}_rays_per_s_1t"], sc["sets"][set_name][f"{label}_rays_per_s_1t"])
                passes = max(1, int(np.ceil(args.min_seconds * 2 * rate / len(o))))
                configs.append((name, set_name, label, query, passes))
            entry["embree"]["sets"][set_name] = e
        results["scenes"].append(entry)

    # Two threads, interleaved.
    samples = {c[:3]: {"ours": [], "embree": [], "ratio": []} for c in configs}
    for rnd in range(args.rounds + 1):
        for k, (name, set_name, label, query, passes) in enumerate(configs):
            o, d = ray_sets[(name, set_name)]
            first_ours = (rnd + k) % 2 == 0
            if first_ours:
                a = server.rate(name, set_name, label, 2, passes)
                b = embree_2proc_rate(embree_scenes[name], o, d, query, passes)
            else:
                b = embree_2proc_rate(embree_scenes[name], o, d, query, passes)
                a = server.rate(name, set_name, label, 2, passes)
            if rnd == 0:
                continue  # warm-up
            s = samples[(name, set_name, label)]
            s["ours"].append(a)
            s["embree"].append(b)
            s["ratio"].append(a / b)
        print(f"two-thread round {rnd}/{args.rounds} done{' (warm-up)' if rnd == 0 else ''}", flush=True)
    proc.stdin.close()
    proc.wait()
    for entry in results["scenes"]:
        name = entry["scene"]
        for set_name in ("primary", "diffuse"):
            e, mine = entry["embree"]["sets"][set_name], entry["ours"]["sets"][set_name]
            for label in ("intersect", "occluded"):
                s = samples[(name, set_name, label)]
                passes = next(c[4] for c in configs if c[:3] == (name, set_name, label))
                mine[f"{label}_rays_per_s_2t"] = float(np.median(s["ours"]))
                e[f"{label}_rays_per_s_2t"] = float(np.median(s["embree"]))
                e[f"{label}_ratio_2t_median_of_rounds"] = float(np.median(s["ratio"]))
                e[f"{label}_2t_samples"] = {"passes": passes, "ours": s["ours"], "embree": s["embree"], "ratio": s["ratio"]}
                rows.append((name, f"{set_name} {label} Mrays/s 1t", mine[f"{label}_rays_per_s_1t"] / 1e6,
                             e[f"{label}_rays_per_s_1t"] / 1e6, None))
                rows.append((name, f"{set_name} {label} Mrays/s 2t", mine[f"{label}_rays_per_s_2t"] / 1e6,
                             e[f"{label}_rays_per_s_2t"] / 1e6, e[f"{label}_ratio_2t_median_of_rounds"]))

    ratio = lambda r: r[4] if r[4] is not None else r[2] / r[3]
    ratios_1t = [ratio(r) for r in rows if "Mrays/s 1t" in r[1]]
    ratios_2t = [ratio(r) for r in rows if "Mrays/s 2t" in r[1]]
    results["geomean_speed_ratio_1t_cpu_time"] = float(np.exp(np.mean(np.log(ratios_1t))))
    results["geomean_speed_ratio_2t_interleaved_median"] = float(np.exp(np.mean(np.log(ratios_2t))))
    results["min_speed_ratio_2t"] = float(min(ratios_2t))
    results["machine"]["load_average_end"] = list(os.getloadavg())
    print(f"{'scene':8} {'measure':34} {'ours':>10} {'embree':>10} {'ours/embree':>12}")
    for r in rows:
        print(f"{r[0]:8} {r[1]:34} {r[2]:10.3f} {r[3]:10.3f} {ratio(r):12.2f}")
    for sc in results["scenes"]:
        for s, e in sc["embree"]["sets"].items():
            print(f"{sc['scene']:8} {s:8} hit agreement with Embree: {100 * e['agreement']:.3f}% of rays")
    print(f"two threads (median of {args.rounds} interleaved rounds; ratio = median of per-round ratios): "
          f"geometric mean ours/embree {results['geomean_speed_ratio_2t_interleaved_median']:.2f}, "
          f"lowest {results['min_speed_ratio_2t']:.2f} (target >= 0.7)")
    print(f"one thread (CPU time, best of {args.reps}): geometric mean {results['geomean_speed_ratio_1t_cpu_time']:.2f}")
    print(f"load average at start {results['machine']['load_average_start']}, end {results['machine']['load_average_end']}")
    with open(os.path.join(HERE, "results.json"), "w") as f:
        json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
