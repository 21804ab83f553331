#!/usr/bin/env python3
"""Compares two EXRs channel by channel (the covariance buffer's exactness check).

Usage: exrdiff.py A.exr B.exr   -> per channel: pixels that differ in value (NaN = NaN), the largest relative
difference; exit status 1 when any channel differs. Reads with mitsuba's Bitmap (the venv's).
"""
import sys

import mitsuba as mi
import numpy as np


def channels(path):
    mi.set_variant("scalar_rgb")
    b = mi.Bitmap(path)
    a = np.array(b)
    a = a.reshape(a.shape[0], a.shape[1], -1)
    return {f.name: a[..., i] for i, f in enumerate(b.struct_())}


def main():
    a, b = channels(sys.argv[1]), channels(sys.argv[2])
    if sorted(a) != sorted(b):
        print("channels differ:", sorted(a), sorted(b))
        return 1
    bad = 0
    for n in sorted(a):
        x, y = a[n].astype(np.float64), b[n].astype(np.float64)
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        k = int((~same).sum())
        if k:
            rel = np.abs(x - y)[~same] / np.maximum(np.abs(x), np.abs(y))[~same]
            print(f"{n}: {k} pixels differ, max rel {np.nanmax(rel):.3g}")
            bad += 1
    print(f"{len(a)} channels, {a[next(iter(a))].size} pixels: " + ("value-equal" if not bad else f"{bad} channels differ"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
