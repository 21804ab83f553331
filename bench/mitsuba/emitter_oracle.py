#!/usr/bin/env python3
"""Mitsuba 3's point, spot, directional and constant emitters as Mitsuba itself samples them: the oracle
of covtrace's emitters (test emitters::tests_oracle::delta_and_constant_emitters_match_mitsuba).

Each case is an emitter XML element inside a scene holding one rectangle (so that emitters at infinity see
the same bounding sphere in both renderers). For fixed reference points (position, normal) and samples u,
writes Mitsuba's sample_direction (direction, distance, pdf, weight = radiance / pdf, delta flag) and
pdf_direction of that sample (scalar_rgb). Output: emitter_oracle.json beside this file.

Run:  /work/wt/venv/bin/python bench/mitsuba/emitter_oracle.py
"""
import json
import math
import os

import mitsuba as mi

mi.set_variant("scalar_rgb")
HERE = os.path.dirname(os.path.abspath(__file__))

SHAPE = ('<shape type="rectangle"><transform name="to_world"><scale value="2, 3, 1"/>'
         '<translate value="0.5, -0.25, -1"/></transform></shape>')
LOOK = '<transform name="to_world"><lookat origin="0.3, 1.2, 2" target="0.1, 0, 0" up="0, 1, 0"/></transform>'
CASES = [
    ("point", '<emitter type="point"><rgb name="intensity" value="2, 1, 0.5"/><point name="position" x="0.3" y="1.2" z="2"/></emitter>'),
    ("spot_default", f'<emitter type="spot"><rgb name="intensity" value="3, 2, 1"/>{LOOK}</emitter>'),
    ("spot_wide", f'<emitter type="spot"><rgb name="intensity" value="1, 2, 3"/><float name="cutoff_angle" value="40"/>'
                  f'<float name="beam_width" value="10"/>{LOOK}</emitter>'),
    ("directional", '<emitter type="directional"><rgb name="irradiance" value="1.5, 1, 0.25"/><vector name="direction" x="0.2" y="-1" z="-0.4"/></emitter>'),
    ("constant", '<emitter type="constant"><rgb name="radiance" value="0.7, 0.4, 0.2"/></emitter>'),
]
# Reference points: on the rectangle (normal +z) inside and outside the spots' cones, and in free space.
POINTS = [
    ([0.1, 0.0, -1.0], [0.0, 0.0, 1.0]),
    ([0.15, 0.05, -1.0], [0.0, 0.0, 1.0]),
    ([0.3, 0.3, -1.0], [0.0, 0.0, 1.0]),
    ([0.6, -0.4, -1.0], [0.0, 0.0, 1.0]),
    ([1.5, 1.0, -1.0], [0.0, 0.0, 1.0]),
    ([-0.2, 0.5, 0.3], [0.0, 0.0, 0.0]),
]
# Points along the spot axis at the angles that bracket beam_width and cutoff (for the falloff ramp).
_a = [0.1 - 0.3, -1.2, -2.0]
_a = [x / math.sqrt(sum(y * y for y in _a)) for x in _a]
_b = [0.0, _a[2], -_a[1]]  # a × x̂, normalised
_b = [x / math.sqrt(sum(y * y for y in _b)) for x in _b]
for deg in [2.0, 9.0, 12.0, 14.0, 16.0, 19.0, 21.0, 30.0, 39.0, 41.0]:
    t = math.radians(deg)
    POINTS.append(([[0.3, 1.2, 2.0][i] + 1.7 * (math.cos(t) * _a[i] + math.sin(t) * _b[i]) for i in range(3)], [0.0, 0.0, 0.0]))
US = [[0.25, 0.75], [0.9, 0.1]]


def vec(v):
    return [float(v[0]), float(v[1]), float(v[2])]


def main():
    out = {"mitsuba": mi.__version__, "variant": mi.variant(), "shape": SHAPE, "cases": []}
    for name, xml in CASES:
        scene = mi.load_string(f'<scene version="3.0.0">{SHAPE}{xml}</scene>')
        em = [e for e in scene.emitters()][0]
        rows = []
        for p, n in POINTS:
            for u in US:
                it = mi.Interaction3f()
                it.p = mi.ScalarPoint3f(p)
                it.n = mi.ScalarNormal3f(n)
                it.time = 0.0
                ds, w = em.sample_direction(it, mi.ScalarPoint2f(u))
                pdf = em.pdf_direction(it, ds)
                rows.append({"p": p, "n": n, "u": u, "d": vec(ds.d), "dist": float(ds.dist), "pdf": float(ds.pdf),
                             "delta": bool(ds.delta), "weight": vec(w), "pdf_direction": float(pdf)})
        out["cases"].append({"name": name, "xml": xml, "samples": rows})
    with open(os.path.join(HERE, "emitter_oracle.json"), "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
