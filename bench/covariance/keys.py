#!/usr/bin/env python3
"""Inclusive callgrind counts of the tracing's pieces (issue 5's breakdown), from a `prof.sh` output.

Usage: keys.py [--whole] FILE.cg [PATTERN ...]   (default patterns below; a pattern is a substring of the symbol)
Prints each matching symbol's largest inclusive instruction count (M) and call count, and the tracing =
`trace_pixel_in` minus the bitmap tables' `OnceLock` initialisation (the one-off texture tables the helicopter
builds on first use inside the tracing); `--whole`: `trace_pixel_in` as it is (the snooker's holds no table).
"""
import re
import subprocess
import sys

DEFAULT = ["Tracer::trace_pixel_in", "OnceLock", "Tracer::carry", "occlusion_between", "Dda::skip_box", "Dda::new",
           "surface::scatter", "area_emission", "to_camera", "occlude_then_travel", "angular_spectrum",
           "Covariance::bound", "sample_emitter_direction", "Scene::occluded", "Scene::intersect"]


def inclusive(cg):
    out = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", cg], capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        m = re.match(r"\s*([\d,]+)\s+\([^)]*\)\s+(.*)$", line)
        if m:
            rows.append((int(m.group(1).replace(",", "")), m.group(2)))
    return rows


def main():
    args = [a for a in sys.argv[1:] if a != "--whole"]
    whole = len(args) < len(sys.argv) - 1
    cg, pats = args[0], args[1:] or DEFAULT
    rows = inclusive(cg)
    total = next((n for n, s in rows if "PROGRAM TOTALS" in s), rows[0][0] if rows else 0)
    print(f"{'whole command':60s} {total / 1e6:10.1f} M")
    found = {}
    for p in pats:
        hits = [(n, s) for n, s in rows if p in s]
        if not hits:
            continue
        n = max(h[0] for h in hits)
        calls = next((m.group(1) for h in hits if h[0] == n for m in [re.search(r"\(([\d,]+)x\)", h[1])] if m), "")
        found[p] = n
        print(f"{p:60s} {n / 1e6:10.1f} M  {calls + ' calls' if calls else ''}")
    t, once = found.get("Tracer::trace_pixel_in"), None if whole else found.get("OnceLock")
    if t is not None:
        label = "tracing (trace_pixel_in" + ("" if whole else " - OnceLock") + ")"
        print(f"{label:60s} {(t - (once or 0)) / 1e6:10.1f} M")


if __name__ == "__main__":
    main()
