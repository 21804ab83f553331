#!/usr/bin/env python3
"""Mitsuba 3's spectrum -> RGB conversion, as loaded values: the oracle of covtrace's rule.

Writes spectra.xml (one sphere per case: a <spectrum> given as a uniform value or as a
wavelength:value list, on a BSDF, on an emitter, on a texture nested in either, on unbounded
parameters, and the Cornell box's measured lists) and loads it in Mitsuba 3 (scalar_rgb).
Every converted parameter is read back with mi.traverse and written, with the Mitsuba version,
to spectrum_oracle.json. covtrace's test scene::tests::spectra_match_mitsuba_loaded_values parses
the same spectra.xml and compares each parameter with these values.

Run with the venv of scripts/bench-venv.sh:  .venv/bin/python bench/mitsuba/spectrum_oracle.py
"""
import json
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.environ.get("COVTRACE_SHARED", "/work/shared")
CBOX = os.path.join(SHARED, "scenes/mitsuba-data/scenes/cbox/cbox.xml")

L3 = "400:0.3, 500:0.9, 700:0.2"
# id, element holding the spectrum (path of plugin tags under the sphere), parameter, XML of the sphere's children.
CASES = [
    ("refl_uniform", "bsdf", "reflectance", '<bsdf type="diffuse"><spectrum name="reflectance" value="0.5"/></bsdf>'),
    ("refl_flat_full", "bsdf", "reflectance", '<bsdf type="diffuse"><spectrum name="reflectance" value="360:0.5, 830:0.5"/></bsdf>'),
    ("refl_flat_400_700", "bsdf", "reflectance", '<bsdf type="diffuse"><spectrum name="reflectance" value="400:0.5, 700:0.5"/></bsdf>'),
    ("refl_ramp", "bsdf", "reflectance", '<bsdf type="diffuse"><spectrum name="reflectance" value="500:0.2, 600:0.8"/></bsdf>'),
    ("refl_three", "bsdf", "reflectance", '<bsdf type="diffuse"><spectrum name="reflectance" value="%s"/></bsdf>' % L3),
    ("refl_above_one", "bsdf", "reflectance", '<bsdf type="diffuse"><spectrum name="reflectance" value="400:1.5, 700:1.5"/></bsdf>'),
    ("plastic_list", "bsdf", "diffuse_reflectance",
     '<bsdf type="plastic"><spectrum name="diffuse_reflectance" value="%s"/></bsdf>' % L3),
    ("plastic_uniform", "bsdf", "specular_reflectance",
     '<bsdf type="plastic"><spectrum name="specular_reflectance" value="0.7"/></bsdf>'),
    ("eta_list", "bsdf", "eta", '<bsdf type="conductor"><spectrum name="eta" value="400:1.5, 700:2.5"/>'
                                '<spectrum name="k" value="400:3.5, 700:4.5"/></bsdf>'),
    ("k_list", "bsdf", "k", '<bsdf type="conductor"><spectrum name="eta" value="2"/>'
                            '<spectrum name="k" value="400:3.5, 700:4.5"/></bsdf>'),
    ("eta_uniform", "bsdf", "eta", '<bsdf type="conductor"><spectrum name="eta" value="2.5"/><spectrum name="k" value="3"/></bsdf>'),
    ("bsdf_texture_list", "bsdf/reflectance", "color1",
     '<bsdf type="diffuse"><texture type="checkerboard" name="reflectance"><spectrum name="color0" value="0.3"/>'
     '<spectrum name="color1" value="%s"/></texture></bsdf>' % L3),
    ("emit_uniform", "emitter", "radiance", '<emitter type="area"><spectrum name="radiance" value="0.5"/></emitter>'),
    ("emit_uniform_big", "emitter", "radiance", '<emitter type="area"><spectrum name="radiance" value="15"/></emitter>'),
    ("emit_float", "emitter", "radiance", '<emitter type="area"><float name="radiance" value="0.5"/></emitter>'),
    ("emit_rgb", "emitter", "radiance", '<emitter type="area"><rgb name="radiance" value="0.5, 0.25, 1"/></emitter>'),
    ("emit_flat_full", "emitter", "radiance", '<emitter type="area"><spectrum name="radiance" value="360:0.5, 830:0.5"/></emitter>'),
    ("emit_flat_400_700", "emitter", "radiance", '<emitter type="area"><spectrum name="radiance" value="400:15, 700:15"/></emitter>'),
    ("emit_ramp", "emitter", "radiance", '<emitter type="area"><spectrum name="radiance" value="500:0.2, 600:0.8"/></emitter>'),
    ("emit_three", "emitter", "radiance", '<emitter type="area"><spectrum name="radiance" value="%s"/></emitter>' % L3),
    ("emit_texture_list", "emitter/radiance", "color0",
     '<emitter type="area"><texture type="checkerboard" name="radiance"><spectrum name="color0" value="%s"/>'
     '<spectrum name="color1" value="0.5"/></texture></emitter>' % L3),
    ("emit_texture_uniform", "emitter/radiance", "color1",
     '<emitter type="area"><texture type="checkerboard" name="radiance"><spectrum name="color0" value="0.1"/>'
     '<spectrum name="color1" value="0.25"/></texture></emitter>'),
]


def cbox_cases():
    """The Cornell box's own lists (mitsuba-data/scenes/cbox/cbox.xml), reflectances and light."""
    if not os.path.isfile(CBOX):
        sys.exit("%s not found (set COVTRACE_SHARED)" % CBOX)
    text = open(CBOX).read()
    out = []
    for bid in ("white", "red", "green", "light"):
        m = re.search(r'<bsdf type="diffuse" id="%s">\s*<spectrum name="reflectance" value="([^"]*)"' % bid, text)
        out.append(("cbox_" + bid, "bsdf", "reflectance",
                    '<bsdf type="diffuse"><spectrum name="reflectance" value="%s"/></bsdf>' % m.group(1)))
    m = re.search(r'<emitter type="area">\s*<spectrum name="radiance" value="([^"]*)"', text)
    out.append(("cbox_radiance", "emitter", "radiance",
                '<emitter type="area"><spectrum name="radiance" value="%s"/></emitter>' % m.group(1)))
    return out


def main():
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    cases = CASES + cbox_cases()
    xml = ['<scene version="3.0.0">',
           "    <!-- Written by spectrum_oracle.py: one sphere per case; see spectrum_oracle.json. -->"]
    for cid, _, _, body in cases:
        xml.append('    <shape type="sphere" id="%s">%s</shape>' % (cid, body))
    xml.append("</scene>")
    xml = "\n".join(xml) + "\n"
    with open(os.path.join(HERE, "spectra.xml"), "w") as f:
        f.write(xml)
    params = mi.traverse(mi.load_string(xml))
    out = {"mitsuba": mi.__version__, "variant": "scalar_rgb",
           "note": "values of mi.traverse(mi.load_string(spectra.xml)); a number is a uniform (grey) value",
           "cases": {}}
    for cid, element, name, _ in cases:
        # mi.traverse names nested plugins by their parameter names (bsdf, emitter, reflectance ...).
        key = "%s.%s.%s.value" % (cid, element.replace("/", "."), name)
        v = params[key]
        v = [float(c) for c in v] if hasattr(v, "__len__") else float(v)
        out["cases"][cid] = {"element": element, "param": name, "value": v}
        print("%-22s %-18s %-20s %s" % (cid, element, name, v))
    with open(os.path.join(HERE, "spectrum_oracle.json"), "w") as f:
        json.dump(out, f, indent=1)
    print("wrote spectra.xml and spectrum_oracle.json")


if __name__ == "__main__":
    main()
