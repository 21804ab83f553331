#!/usr/bin/env python3
"""Mitsuba 3's principled / principledthin BSDFs and conductor presets, as evaluated by Mitsuba itself:
the oracle of covtrace's bsdfs::principled, bsdfs::principledthin and bsdfs::ior.

For each BSDF case (an XML <bsdf> element, loaded as written) and each direction pair of a fixed set
(both sides, reflection and transmission, near-mirror and random pairs), writes Mitsuba's eval and pdf
(scalar_rgb, local frame: the shading frame is the identity, uv = (0.5, 0.5)) in Radiance and Importance
mode. For each conductor `material` name Mitsuba accepts (every data/ior/<name>.eta.spd with its .k.spd),
writes the eta and k a `conductor` loads (mi.traverse). Output: principled_oracle.json, read by the tests
bsdfs::tests_principled::principled_matches_mitsuba and conductor_presets_match_mitsuba.

Run with the venv of scripts/bench-venv.sh:  .venv/bin/python bench/mitsuba/principled_oracle.py
"""
import json
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))

CASES = [
    ("p_default", '<bsdf type="principled"/>'),
    ("p_metal", '<bsdf type="principled"><rgb name="base_color" value="0.8, 0.3, 0.1"/><float name="metallic" value="0.7"/>'
                '<float name="spec_tint" value="0.4"/><float name="anisotropic" value="0.5"/><float name="roughness" value="0.3"/></bsdf>'),
    ("p_coat", '<bsdf type="principled"><rgb name="base_color" value="0.2, 0.8, 0.1"/><float name="sheen" value="0.6"/>'
               '<float name="sheen_tint" value="0.5"/><float name="flatness" value="0.4"/><float name="clearcoat" value="0.8"/>'
               '<float name="clearcoat_gloss" value="0.6"/><float name="specular" value="0.7"/><float name="roughness" value="0.4"/></bsdf>'),
    ("p_glass", '<bsdf type="principled"><rgb name="base_color" value="0.3, 0.6, 0.8"/><float name="spec_trans" value="0.6"/>'
                '<float name="roughness" value="0.25"/><float name="eta" value="1.45"/></bsdf>'),
    ("p_rates", '<bsdf type="principled"><float name="spec_trans" value="1"/><float name="metallic" value="0.2"/>'
                '<float name="anisotropic" value="0.8"/><float name="clearcoat" value="0.5"/><float name="roughness" value="0.35"/>'
                '<float name="main_specular_sampling_rate" value="0.5"/><float name="clearcoat_sampling_rate" value="2"/>'
                '<float name="diffuse_reflectance_sampling_rate" value="3"/></bsdf>'),
    ("p_doc", '<bsdf type="principled"><rgb name="base_color" value="1, 1, 1"/><float name="metallic" value="0.7"/>'
              '<float name="specular" value="0.6"/><float name="roughness" value="0.2"/><float name="spec_tint" value="0.4"/>'
              '<float name="anisotropic" value="0.5"/><float name="sheen" value="0.3"/><float name="sheen_tint" value="0.2"/>'
              '<float name="clearcoat" value="0.6"/><float name="clearcoat_gloss" value="0.3"/><float name="spec_trans" value="0.4"/></bsdf>'),
    ("t_default", '<bsdf type="principledthin"/>'),
    ("t_doc", '<bsdf type="principledthin"><rgb name="base_color" value="0.7, 0.1, 0.1"/><float name="roughness" value="0.15"/>'
              '<float name="spec_tint" value="0.1"/><float name="anisotropic" value="0.5"/><float name="spec_trans" value="0.8"/>'
              '<float name="diff_trans" value="0.3"/><float name="eta" value="1.33"/></bsdf>'),
    ("t_sheen", '<bsdf type="principledthin"><rgb name="base_color" value="0.4, 0.5, 0.9"/><float name="sheen" value="0.5"/>'
                '<float name="sheen_tint" value="0.7"/><float name="flatness" value="0.6"/><float name="diff_trans" value="1.4"/>'
                '<float name="spec_trans" value="0.3"/><float name="roughness" value="0.6"/><float name="spec_tint" value="0.5"/>'
                '<float name="specular_reflectance_sampling_rate" value="2"/><float name="diffuse_transmittance_sampling_rate" value="0.5"/></bsdf>'),
]


def directions():
    """Fixed direction pairs (local frame): wi on either side; wo near the mirror direction, near the
    straight-through direction, or anywhere on the sphere. A small LCG keeps them reproducible."""
    state = [12345]

    def rnd():
        state[0] = (1103515245 * state[0] + 12345) % (1 << 31)
        return state[0] / float(1 << 31)

    def sph(ct, phi):
        st = math.sqrt(max(0.0, 1.0 - ct * ct))
        return [st * math.cos(phi), st * math.sin(phi), ct]

    def norm(v):
        n = math.sqrt(sum(c * c for c in v))
        return [c / n for c in v]

    pairs = []
    for i in range(48):
        wi = sph(0.05 + 0.95 * rnd(), 2 * math.pi * rnd())
        if i % 4 == 3:
            wi[2] = -wi[2]
        kind = i % 3
        if kind == 0:  # near the mirror direction
            wo = norm([-wi[0] + 0.3 * (rnd() - 0.5), -wi[1] + 0.3 * (rnd() - 0.5), wi[2]])
        elif kind == 1:  # near straight through (transmission lobes)
            wo = norm([-wi[0] * 0.8 + 0.3 * (rnd() - 0.5), -wi[1] * 0.8 + 0.3 * (rnd() - 0.5), -wi[2]])
        else:
            wo = sph(2 * rnd() - 1, 2 * math.pi * rnd())
        pairs.append((wi, wo))
    return pairs


def conductor_names(mi):
    d = os.path.join(os.path.dirname(mi.__file__), "data", "ior")
    names = sorted(f[: -len(".eta.spd")] for f in os.listdir(d) if f.endswith(".eta.spd"))
    return [n for n in names if os.path.isfile(os.path.join(d, n + ".k.spd"))]


def main():
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    out = {"mitsuba": mi.__version__, "variant": "scalar_rgb",
           "note": "eval (with the cosine) and pdf of each case at each direction pair, local frame, uv (0.5, 0.5)",
           "cases": [], "conductor_presets": {}}
    pairs = directions()
    for cid, xml in CASES:
        bsdf = mi.load_string(xml.replace("<bsdf ", '<bsdf version="3.0.0" ', 1))
        evals = []
        for wi, wo in pairs:
            si = dr.zeros(mi.SurfaceInteraction3f)
            si.p = mi.Point3f(0, 0, 0)
            si.n = mi.Normal3f(0, 0, 1)
            si.sh_frame = mi.Frame3f(mi.Vector3f(1, 0, 0), mi.Vector3f(0, 1, 0), mi.Vector3f(0, 0, 1))
            si.uv = mi.Point2f(0.5, 0.5)
            si.wi = mi.Vector3f(*wi)
            row = {"wi": wi, "wo": wo}
            for mode, name in ((mi.TransportMode.Radiance, "radiance"), (mi.TransportMode.Importance, "importance")):
                ctx = mi.BSDFContext(mode)
                v = bsdf.eval(ctx, si, mi.Vector3f(*wo))
                row[name] = [float(v[0]), float(v[1]), float(v[2])]
            row["pdf"] = float(bsdf.pdf(mi.BSDFContext(), si, mi.Vector3f(*wo)))
            evals.append(row)
        out["cases"].append({"id": cid, "xml": xml, "evals": evals})
        print("%-10s %d pairs, max eval %.4g" % (cid, len(evals), max(max(r["radiance"]) for r in evals)))
    for name in conductor_names(mi):
        params = mi.traverse(mi.load_dict({"type": "conductor", "material": name}))
        eta, k = params["eta.value"], params["k.value"]
        out["conductor_presets"][name] = {"eta": [float(c) for c in eta], "k": [float(c) for c in k]}
    print("%d conductor presets" % len(out["conductor_presets"]))
    with open(os.path.join(HERE, "principled_oracle.json"), "w") as f:
        json.dump(out, f, indent=1)
    print("wrote principled_oracle.json")


if __name__ == "__main__":
    main()
