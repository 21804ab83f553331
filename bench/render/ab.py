#!/usr/bin/env python3
"""Two covtrace binaries side by side (`path` per ray), in one invocation.

Scenes and sizes are wavefront.py's (compare.py's benchmark copies; veach_mi as `path` depth 2),
plus `veach_mi_direct`: veach_mi with its own `direct` integrator (4 emitter + 4 BSDF samples), the
configuration compare.py times against Mitsuba.
Per scene and binary, on one worker thread:
- callgrind counts of the block renderers (wavefront.py's `callgrind`, scene loading and BVH
  builds excluded) at the small size; with --cache-sim also its D1 / last-level misses with a 1 MB
  last level (Zen 4's L2);
- CPU seconds of the whole process (loading included, the same for both) and the render's wall
  seconds (`--json`) at the timing size, the binaries interleaved --reps times, the one going first
  alternating; min and median reported;
- whether the two binaries' images (same seed) are identical, else their relative MSE.

Writes --out (JSON) and prints a markdown table.
Run: python3 bench/render/ab.py --compare base=BIN --compare new=BIN [--reps 3] [--scenes sponza,cbox]
     [--cache-sim] [--no-callgrind] --out bench/render/ab_<what>.json
"""
import argparse
import json
import os
import statistics
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import wavefront  # noqa: E402  (SCENES, prepared, callgrind, timed)
from wavefront import compare  # noqa: E402  (read_exr, rel_mse)


VEACH_DIRECT = ("veach_mi_direct", "scenes/lajolla/veach_mi/mi.xml", 2, (96, 64, 8), (384, 256, 16))
SCENES = wavefront.SCENES + [VEACH_DIRECT]


def prepared(name, rel, depth, width, height, out_dir):
    """wavefront.py's copies; veach_mi_direct keeps the scene's `direct` integrator (as compare.py)."""
    if name == VEACH_DIRECT[0]:
        return compare.prepare(wavefront.source(rel), width, height, depth, out_dir)[0]
    return wavefront.prepared(name, rel, depth, width, height, out_dir)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--compare", action="append", required=True, help="name=binary (twice)")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--scenes", default="")
    ap.add_argument("--no-callgrind", action="store_true")
    ap.add_argument("--cache-sim", action="store_true")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    bins = [c.split("=", 1) for c in args.compare]
    if len(bins) != 2 or any(len(b) != 2 or not os.path.isfile(b[1]) for b in bins):
        sys.exit("--compare name=binary, twice, binaries must exist")
    names = [b[0] for b in bins]
    chosen = [s for s in SCENES if not args.scenes or s[0] in args.scenes.split(",")]
    rows = []
    for name, rel, depth, cg, tm in chosen:
        row = {"scene": name, "max_depth": depth, "callgrind_size": cg, "timing_size": tm,
               "load_average_start": os.getloadavg()}
        with tempfile.TemporaryDirectory(prefix="covtrace-ab-") as tmp:
            if not args.no_callgrind:
                scene = prepared(name, rel, depth, cg[0], cg[1], tmp)
                n = cg[0] * cg[1] * cg[2]
                row["callgrind"] = {}
                for b, path in bins:
                    ev = wavefront.callgrind(path, scene, cg[2], False, tmp, cache_sim=args.cache_sim)
                    ev = ev if isinstance(ev, dict) else {"Ir": ev}
                    row["callgrind"][b] = {k: v / n for k, v in ev.items()}
            scene = prepared(name, rel, depth, tm[0], tm[1], tmp)
            runs = {b: [] for b in names}
            for rep in range(args.reps):
                order = bins if rep % 2 == 0 else bins[::-1]
                for b, path in order:
                    d = os.path.join(tmp, b)
                    os.makedirs(d, exist_ok=True)
                    runs[b].append(wavefront.timed(path, scene, tm[2], False, d))
            imgs = [compare.read_exr(os.path.join(tmp, b, "t.exr")) for b in names]
            row["images_identical"] = bool((imgs[0] == imgs[1]).all())
            row["rel_mse_between"] = compare.rel_mse(imgs[1], imgs[0])
            row["runs"] = runs
            row["cpu_seconds"] = {b: {"min": min(r["cpu_seconds"] for r in v),
                                      "median": statistics.median(r["cpu_seconds"] for r in v)}
                                  for b, v in runs.items()}
            row["render_wall_seconds"] = {b: {"min": min(r["wall_seconds"] for r in v),
                                              "median": statistics.median(r["wall_seconds"] for r in v)}
                                          for b, v in runs.items()}
        row["load_average_end"] = os.getloadavg()
        rows.append(row)
        print(json.dumps({k: row[k] for k in row if k != "runs"}), flush=True)
    with open(args.out, "w") as f:
        json.dump({"binaries": dict(bins), "rows": rows}, f, indent=1)
    a, b = names
    print(f"\n| scene | instr./sample {a} | {b} | change | CPU s {a} min / median | {b} | identical |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        c = r.get("callgrind")
        ins = "%.2f k | %.2f k | %+.2f %%" % (c[a]["Ir"] / 1e3, c[b]["Ir"] / 1e3, 100 * (c[b]["Ir"] / c[a]["Ir"] - 1)) \
            if c else "- | - | -"
        t = r["cpu_seconds"]
        print("| %s | %s | %.2f / %.2f | %.2f / %.2f | %s |" % (
            r["scene"], ins, t[a]["min"], t[a]["median"], t[b]["min"], t[b]["median"],
            "yes" if r["images_identical"] else "relMSE %.2e" % r["rel_mse_between"]))


if __name__ == "__main__":
    main()
