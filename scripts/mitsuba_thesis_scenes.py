#!/usr/bin/env python3
"""Loads and renders the thesis's scenes (scenes/fig5_*.xml) in Mitsuba 3 and, with --covtrace, compares
the image means with covtrace's on the same file.

Scenes that use a plugin Mitsuba 3 lacks (`phong`) are reported as covtrace-only. covtrace's
<animation name="..."> extension is replaced by the transform of its first keyframe (Mitsuba has no
keyframed transforms), in a temporary copy beside the scene so relative paths still resolve; covtrace
renders that same copy, so both sides see the same static scene.

Check per scene: Mitsuba loads it and renders without NaN/Inf, with a positive mean. With --covtrace:
K independent renders per renderer (seeds 0..K-1) give per-channel image means; Welch's z of the
difference of the two means must stay below 4 in every channel (two-sided per-channel false-alarm rate
about 6e-5 under "same expected image"). Writes a JSON summary (--json).

Usage: /work/wt/harness/.venv/bin/python scripts/mitsuba_thesis_scenes.py [--covtrace BIN] [--spp 32]
       [--scale 0.5] [--k 4] [--json scenes/mitsuba_check.json]
"""
import argparse
import glob
import json
import math
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

import numpy as np
import mitsuba as mi

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MITSUBA3_LACKS = {"phong"}


def static_copy(path):
    """The scene with each <animation> replaced by its first keyframe, written beside it; returns (path, had_animation, lacking plugins)."""
    tree = ET.parse(path)
    root = tree.getroot()
    lacks = sorted({e.get("type") for e in root.iter() if e.get("type") in MITSUBA3_LACKS})
    animated = False
    for parent in root.iter():
        for i, child in enumerate(list(parent)):
            if child.tag == "animation":
                animated = True
                first = min(child.findall("transform"), key=lambda t: float(t.get("time", "0")))
                t = ET.Element("transform", {"name": child.get("name")})
                t.extend(list(first))
                parent.remove(child)
                parent.insert(i, t)
    fd, tmp = tempfile.mkstemp(prefix=".mitsuba-", suffix=".xml", dir=os.path.dirname(path))
    os.close(fd)
    tree.write(tmp, encoding="utf-8", xml_declaration=True)
    return tmp, animated, lacks


def defaults(path):
    return {d.get("name"): d.get("value") for d in ET.parse(path).getroot().findall("default")}


def channel_means(img):
    a = np.asarray(img, dtype=np.float64)[..., :3]
    return a.reshape(-1, 3).mean(axis=0), bool(np.isfinite(a).all())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--covtrace", help="covtrace binary: also compare image means")
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--scale", type=float, default=0.5, help="resolution scale")
    ap.add_argument("--k", type=int, default=4, help="independent renders per renderer")
    ap.add_argument("--json", default=os.path.join(ROOT, "scenes", "mitsuba_check.json"))
    ap.add_argument("--variant", default="llvm_ad_rgb")
    ap.add_argument("--only", default="", help="only scenes whose file name contains this")
    args = ap.parse_args()
    try:
        mi.set_variant(args.variant)
    except Exception:
        mi.set_variant("scalar_rgb")
    results, ok = [], True
    for path in sorted(glob.glob(os.path.join(ROOT, "scenes", "fig5_*.xml"))):
        name = os.path.basename(path)
        if args.only not in name:
            continue
        tmp, animated, lacks = static_copy(path)
        try:
            if lacks:
                print(f"{name:34} covtrace only (Mitsuba 3 lacks {', '.join(lacks)})")
                results.append({"scene": name, "status": "covtrace only", "lacks": lacks})
                continue
            d = defaults(path)
            w = max(8, int(int(d.get("width", 256)) * args.scale))
            h = max(8, int(int(d.get("height", 256)) * args.scale))
            params = {"spp": str(args.spp), "width": str(w), "height": str(h)}
            scene = mi.load_file(tmp, **params)
            mi_means, finite = [], True
            for seed in range(args.k):
                m, f = channel_means(mi.render(scene, seed=seed, spp=args.spp))
                mi_means.append(m)
                finite &= f
            mi_means = np.array(mi_means)
            entry = {"scene": name, "animation_removed": animated, "resolution": [w, h], "spp": args.spp,
                     "mitsuba_mean": mi_means.mean(axis=0).tolist(), "mitsuba_finite": finite}
            good = finite and mi_means.mean() > 0
            line = f"{name:34} Mitsuba renders {w}x{h}, mean {np.round(mi_means.mean(axis=0), 4)}"
            if args.covtrace:
                ct = []
                for seed in range(args.k):
                    out = os.path.join(tempfile.gettempdir(), f"covtrace-thesis-{os.getpid()}-{seed}.exr")
                    cmd = [args.covtrace, "render", tmp, "-o", out, "--spp", str(args.spp), "--seed", str(seed + 1), "--quiet"]
                    cmd += sum((["-D", f"{k}={v}"] for k, v in params.items() if k != "spp"), [])
                    subprocess.run(cmd, check=True)
                    m, f = channel_means(mi.Bitmap(out))
                    os.remove(out)
                    ct.append(m)
                    good &= f
                ct = np.array(ct)
                se = np.sqrt(mi_means.var(axis=0, ddof=1) / args.k + ct.var(axis=0, ddof=1) / args.k)
                z = np.abs(mi_means.mean(axis=0) - ct.mean(axis=0)) / np.maximum(se, 1e-12)
                rel = np.abs(mi_means.mean(axis=0) - ct.mean(axis=0)) / np.maximum(mi_means.mean(axis=0), 1e-12)
                entry.update({"covtrace_mean": ct.mean(axis=0).tolist(), "z": z.tolist(), "relative_difference": rel.tolist()})
                good &= bool((z < 4).all())
                line += f"; covtrace {np.round(ct.mean(axis=0), 4)}, z {np.round(z, 2)}, rel {np.round(rel, 4)}"
            entry["status"] = "ok" if good else "FAIL"
            ok &= good
            print(line + ("" if good else "  FAIL"))
            results.append(entry)
        finally:
            os.remove(tmp)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"mitsuba": mi.__version__, "variant": mi.variant(), "k": args.k, "results": results}, f, indent=2)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
