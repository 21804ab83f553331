#!/usr/bin/env python3
"""`path` per ray vs its batched form (`covtrace render --wavefront`), side by side in one invocation.

Scenes: the benchmark copies of bench/mitsuba/compare.py (written to a temporary folder by its
`prepare`) plus scenes/cornell-box.xml. veach_mi's `direct` integrator is replaced by
`path` with max_depth 2 (direct light, one emitter and one BSDF sample a vertex) since
the batched form exists for `path` only.

Two measures per scene and mode, both on one worker thread:
- instructions of the block renderers (valgrind callgrind, `--toggle-collect` on the closures that
  render a block: camera rays, paths, film splats; scene loading, BVH builds and the film's block
  merge are excluded), at small sizes;
- CPU seconds of the whole process (rusage; loading included, the same for both modes, so
  the difference is the render's) and the render's wall seconds from `--json`, at the
  timing sizes, modes interleaved `--reps` times (the fastest counts).

Writes bench/render/wavefront.json and prints a markdown table.
Run: python3 bench/render/wavefront.py [--binary PATH] [--reps 2] [--no-callgrind] [--scenes a,b]
"""
import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "bench", "mitsuba"))
import compare  # noqa: E402  (prepare, SHARED)

# name, scene (relative to shared/ or to the repository for cornell-box), max_depth,
# callgrind (width, height, spp), timing (width, height, spp).
SCENES = [
    ("cbox", "scenes/mitsuba-data/scenes/cbox/cbox.xml", 6, (128, 128, 2), (256, 256, 32)),
    ("cornell-box", "@scenes/cornell-box.xml", 6, (128, 128, 2), (256, 256, 32)),
    ("matpreview", "scenes/mitsuba-data/scenes/matpreview/matpreview.xml", 6, (100, 75, 4), (400, 300, 8)),
    ("veach_mi", "scenes/lajolla/veach_mi/mi.xml", 2, (96, 64, 8), (384, 256, 16)),
    ("sponza", "scenes/lajolla/sponza/sponza.xml", 6, (128, 96, 2), (384, 288, 8)),
]


def source(rel):
    return os.path.join(ROOT, rel[1:]) if rel.startswith("@") else os.path.join(compare.SHARED, rel)


def prepared(name, rel, max_depth, width, height, out_dir):
    path, _ = compare.prepare(source(rel), width, height, max_depth, out_dir)
    if name == "veach_mi":
        tree = ET.parse(path)
        root = tree.getroot()
        for integ in root.findall("integrator"):
            integ.attrib["type"] = "path"
            for el in list(integ):
                integ.remove(el)
            ET.SubElement(integ, "integer", {"name": "max_depth", "value": str(max_depth)})
        tree.write(path, encoding="utf-8", xml_declaration=True)
    return path


def callgrind(binary, scene, spp, wavefront, out_dir, cache_sim=False):
    """Instructions of the block renderers; with `cache_sim`, a dict of callgrind's events (Ir, D1mr,
    DLmr, ...) with a 1 MB last level (Zen 4's L2)."""
    out = os.path.join(out_dir, "cg.out")
    cache = ["--cache-sim=yes", "--LL=1048576,16,64"] if cache_sim else []
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=" + out] + cache + [
           # The block renderers only (scene loading and BVH builds also run on rayon's workers).
           "--toggle-collect=covtrace::render::render_sampling::{{closure}}",
           "--toggle-collect=<covtrace::integrators::wavefront::Wavefront as covtrace::integrators::Integrator>"
           "::render::{{closure}}", binary, "render", scene,
           "-o", os.path.join(out_dir, "cg.exr"), "--spp", str(spp), "--threads", "1", "--quiet"]
    if wavefront:
        cmd.append("--wavefront")
    subprocess.run(cmd, check=True, capture_output=True)
    events = None
    with open(out) as f:
        for line in f:
            if line.startswith("events:"):
                events = line.split()[1:]
            m = re.match(r"(summary|totals):\s+(\d+)", line)
            if m:
                if not cache_sim:
                    return int(m.group(2))
                return dict(zip(events, map(int, line.split()[1:])))
    raise RuntimeError("no totals in " + out)


def timed(binary, scene, spp, wavefront, out_dir):
    stats = os.path.join(out_dir, "t.json")
    cmd = [binary, "render", scene, "-o", os.path.join(out_dir, "t.exr"), "--spp", str(spp), "--threads", "1",
           "--quiet", "--json", stats]
    if wavefront:
        cmd.append("--wavefront")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, check=True, capture_output=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    with open(stats) as f:
        s = json.load(f)
    return {"cpu_seconds": cpu, "wall_seconds": s["wall_seconds"], "samples": s["samples"], "rays": s.get("rays")}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--binary", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")),
                                                     "release", "covtrace"))
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--no-callgrind", action="store_true")
    ap.add_argument("--scenes", default="")
    ap.add_argument("--out", default=os.path.join(HERE, "wavefront.json"))
    args = ap.parse_args()
    chosen = [s for s in SCENES if not args.scenes or s[0] in args.scenes.split(",")]
    rows = []
    for name, rel, depth, cg, tm in chosen:
        row = {"scene": name, "max_depth": depth, "callgrind_size": cg, "timing_size": tm,
               "load_average_start": os.getloadavg()[0]}
        with tempfile.TemporaryDirectory(prefix="covtrace-wavefront-") as tmp:
            if not args.no_callgrind:
                scene = prepared(name, rel, depth, cg[0], cg[1], tmp)
                row["instructions"] = {m: callgrind(args.binary, scene, cg[2], m == "wavefront", tmp)
                                       for m in ("path", "wavefront")}
                n = cg[0] * cg[1] * cg[2]
                row["instructions_per_sample"] = {m: v / n for m, v in row["instructions"].items()}
            scene = prepared(name, rel, depth, tm[0], tm[1], tmp)
            runs = {"path": [], "wavefront": []}
            for _ in range(args.reps):
                for m in ("path", "wavefront"):
                    runs[m].append(timed(args.binary, scene, tm[2], m == "wavefront", tmp))
            row["runs"] = runs
            row["best"] = {m: {"cpu_seconds": min(r["cpu_seconds"] for r in v),
                               "wall_seconds": min(r["wall_seconds"] for r in v)} for m, v in runs.items()}
        row["load_average_end"] = os.getloadavg()[0]
        rows.append(row)
        print(json.dumps({k: row[k] for k in row if k != "runs"}), flush=True)
    with open(args.out, "w") as f:
        json.dump({"binary": args.binary, "rows": rows}, f, indent=1)
    print("\n| scene | instr./sample path | wavefront | change | CPU s path | wavefront | render wall s path | wavefront |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        ips = r.get("instructions_per_sample")
        a = "%.2f k | %.2f k | %+.1f %%" % (ips["path"] / 1e3, ips["wavefront"] / 1e3,
                                            100 * (ips["wavefront"] / ips["path"] - 1)) if ips else "- | - | -"
        b = r["best"]
        print("| %s | %s | %.2f | %.2f | %.2f | %.2f |" % (r["scene"], a, b["path"]["cpu_seconds"],
                                                         b["wavefront"]["cpu_seconds"], b["path"]["wall_seconds"],
                                                         b["wavefront"]["wall_seconds"]))


if __name__ == "__main__":
    main()
