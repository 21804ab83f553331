#!/usr/bin/env python3
"""Which spectrum rule do the shared reference images pin?

mitsuba-data's render-test references (tests/scenes/*/refs) may come from an older Mitsuba 3
whose wavelength lists were converted without D65. Their only lists are in
bsdf_spheres/test_arealight_path.xml: the emitter's radiance (converted the same way by old and
new Mitsuba: no D65 inside emitters) and the luminaire's reflectance (old rule: no D65, new
rule: under D65). This renders the scene in the installed Mitsuba 3 as is and with the
luminaire's reflectance replaced by the old rule's RGB, and compares both with the reference:
if the two renders agree, the references cannot tell the reflectance rules apart.

Run with the venv of scripts/bench-venv.sh:  .venv/bin/python bench/mitsuba/refs_spectrum_check.py [spp]
"""
import os
import sys
import tempfile

import numpy as np
import mitsuba as mi

SHARED = os.environ.get("COVTRACE_SHARED", "/work/shared")
D = os.path.join(SHARED, "scenes/mitsuba-data/tests/scenes/bsdf_spheres")
LIST = '<spectrum name="reflectance" value="400:0.78, 500:0.78, 600:0.78, 700:0.78"/>'


def main():
    mi.set_variant("llvm_ad_rgb")
    spp = int(sys.argv[1]) if len(sys.argv) > 1 else 2048
    src = open(os.path.join(D, "test_arealight_path.xml")).read()
    src = src.replace("../../../common", os.path.abspath(os.path.join(D, "../../../common")))
    src = src.replace("fragments/sphere_grid.xml", os.path.join(D, "fragments/sphere_grid.xml"))
    assert LIST in src
    ref = np.array(mi.Bitmap(os.path.join(D, "refs/test_arealight_ref_rgb.exr")), dtype=np.float64)[..., :3]
    var = np.maximum(np.array(mi.Bitmap(os.path.join(D, "refs/test_arealight_ref_rgb_var.exr")), dtype=np.float64)[..., :3], 1e-4)
    old = mi.spectrum_list_to_srgb([400, 500, 600, 700], [0.78] * 4, True, False)
    new = mi.spectrum_list_to_srgb([400, 500, 600, 700], [0.78] * 4, True, True)
    print("Mitsuba %s; luminaire reflectance: old rule %s, new rule %s" % (mi.__version__, old, new))
    images = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, xml in (("as is (new rule)", src),
                          ("old rule", src.replace(LIST, '<rgb name="reflectance" value="%r, %r, %r"/>' % tuple(old)))):
            path = os.path.join(tmp, "scene.xml")
            open(path, "w").write(xml)
            img = np.array(mi.render(mi.load_file(path), spp=spp, seed=7), dtype=np.float64)[..., :3]
            images[name] = img
            z = (img - ref) / np.sqrt(var / spp + var / 32000)
            print("%-17s mean RGB / reference %s, pixels with |z| > 3: %.2f %%" % (
                name, np.round(img.mean((0, 1)) / ref.mean((0, 1)), 4), 100 * (np.abs(z) > 3).mean()))
    a, b = images.values()
    print("largest difference between the two renders: %.3g" % np.abs(a - b).max())


if __name__ == "__main__":
    main()
