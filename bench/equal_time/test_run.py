#!/usr/bin/env python3
"""Self-tests of the harness's arithmetic (no rendering): python bench/equal_time/test_run.py"""
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import run  # noqa: E402


def test_time_to_reach_interpolates_a_power_law():
    # err = 2 t^-1 exactly: the time for err = 0.25 is 8, inside [1, 16].
    t = [1.0, 2.0, 4.0, 16.0]
    e = [2.0 / x for x in t]
    r = run.time_to_reach(t, e, 0.25)
    assert r["where"] == "inside" and not r["extrapolated"]
    assert abs(r["seconds"] - 8.0) < 1e-9, r
    assert abs(r["fit_slope"] + 1.0) < 1e-9


def test_time_to_reach_extrapolates_and_says_where():
    t = [1.0, 2.0, 4.0]
    e = [1.0 / math.sqrt(x) for x in t]  # slope -1/2
    below = run.time_to_reach(t, e, 0.25)  # needs t = 16, beyond the longest
    assert below["where"] == "below" and below["extrapolated"]
    assert abs(below["seconds"] - 16.0) < 1e-9
    above = run.time_to_reach(t, e, 2.0)  # reached before the first point, at t = 1/4
    assert above["where"] == "above" and abs(above["seconds"] - 0.25) < 1e-9
    flat = run.time_to_reach(t, [1.0, 1.0, 1.0], 0.5)
    assert flat["seconds"] is None


def test_rel_mse_and_tonemap():
    ref = np.full((4, 4, 3), 1.0)
    a = ref * 1.1
    assert abs(run.rel_mse(a, ref) - 0.01 / (1.0 + run.REL_EPS)) < 1e-12
    # sRGB OETF: 0 -> 0, 1 -> 1, 0.5 -> 0.7354 (the standard's value), clipped above 1.
    v = run.tonemap(np.array([0.0, 0.5, 1.0, 4.0]), 1.0)
    assert abs(v[0]) < 1e-7 and abs(v[1] - 0.735357) < 1e-5 and abs(v[2] - 1.0) < 1e-6 and abs(v[3] - 1.0) < 1e-6


def test_reference_noise_floor_matches_the_error_of_a_noisy_copy():
    # The floor (mean variance of the chunk mean over r^2 + eps) predicts the relative MSE of the chunk mean
    # against the truth; 64 chunks of 32x32x3 Gaussian pixels, tolerance 10 %: the relative MSE of 3072 squared Gaussian errors has a 2.5 % standard error, so this is
    # about a 4-sigma bound (false-alarm rate ~6e-5).
    rng = np.random.default_rng(1)
    truth = rng.uniform(0.2, 2.0, (32, 32, 3))
    chunks = truth + rng.normal(0, 0.3, (64, 32, 32, 3))
    mean = chunks.mean(0)
    floor = np.mean(chunks.var(0, ddof=1) / 64 / (mean * mean + run.REL_EPS))
    actual = run.rel_mse(mean, truth)
    assert abs(floor / actual - 1) < 0.1, (floor, actual)


def test_mean_of_seeds_averages_the_metrics_and_keeps_each_seed():
    seeds = [{"rel_mse": 1.0, "flip": 0.1, "seconds": 30.0, "spp": 500.0, "seed": 1, "phases": {"x": 1}},
             {"rel_mse": 2.0, "flip": 0.3, "seconds": 32.0, "spp": 520.0, "seed": 2},
             {"rel_mse": 6.0, "flip": 0.2, "seconds": 34.0, "spp": 540.0, "seed": 3}]
    entry = dict(seeds[0])
    run.mean_of_seeds(entry, seeds)
    assert entry["rel_mse"] == 3.0 and abs(entry["flip"] - 0.2) < 1e-12 and entry["seconds"] == 32.0
    assert entry["spp"] == 520.0 and entry["seeds"] == 3 and entry["phases"] == {"x": 1}
    assert [e["rel_mse"] for e in entry["per_seed"]] == [1.0, 2.0, 6.0] and "phases" not in entry["per_seed"][0]


if __name__ == "__main__":
    for name, f in sorted(globals().items()):
        if name.startswith("test_"):
            f()
            print("ok", name)
