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


def test_noise_floor_removes_the_reference_term_from_a_method_error():
    # The oracle: an unbiased method a = R + eps (per-pixel variance va) against a reference r of 16 chunks. Its
    # expected relMSE against r is E[va / (r^2 + 0.01) + (r - R)^2 / (r^2 + 0.01)] (the cross term vanishes); its
    # true error is mean(va / (R^2 + 0.01)). The floor is 25 % of the true error (as the helicopter's in session 18);
    # the reference's per-pixel relative noise is ~1 % in Gaussian and in skewed (lognormal) pixels (the helicopter's
    # session-18 reference, floor_check.py: 0.3 % median, 5.6 % at most). Over 200 references the corrected error
    # must be within 1 % of the true one (its Monte Carlo standard error is 0.04 %; a floor with ddof=0, 1/16 low,
    # misses by 1.6 %), while the raw one is 25 % off.
    rng = np.random.default_rng(3)
    R = np.concatenate([rng.uniform(0.0, 0.05, 1000), rng.uniform(0.2, 3.0, 3000)])
    scale = 0.04 * (R + 0.05)
    va = (0.02 * (R + 0.05)) ** 2
    true = np.mean(va / (R * R + run.REL_EPS))
    skewed = np.arange(R.size) % 10 == 0
    for kind in ("gaussian", "skewed"):
        raw, corrected = [], []
        for _ in range(200):
            noise = rng.normal(0, 1, (16, R.size))
            if kind == "skewed":
                ln = rng.lognormal(0, 1, (16, R.size))
                noise[:, skewed] = ((ln - math.exp(0.5)) / math.sqrt((math.e - 1) * math.e))[:, skewed]
            r, floor_map = run.noise_floor(R + noise * scale)
            d = r * r + run.REL_EPS
            expected_rel_mse = np.mean(va / d + (r - R) ** 2 / d)
            raw.append(expected_rel_mse)
            corrected.append(expected_rel_mse - floor_map.mean())
        assert abs(np.mean(corrected) / true - 1) < 0.01, (kind, np.mean(corrected), true)
        assert np.mean(raw) / true > 1.2, (kind, np.mean(raw), true)


def test_curve_from_gram_is_the_rel_mse_of_the_render_averages():
    rng = np.random.default_rng(4)
    ref = rng.uniform(0.0, 2.0, (6, 5, 3))
    imgs = [ref + rng.normal(0, 0.2, ref.shape) for _ in range(8)]
    G = run.render_gram(imgs, ref)
    order = [3, 0, 7, 1, 5, 2, 6, 4]
    got = run.curve_from_gram(G, order, run.prefix_sizes(8))
    want = [run.rel_mse(np.mean([imgs[i] for i in order[:k]], axis=0), ref) for k in (1, 2, 4, 8)]
    assert np.allclose(got, want, rtol=1e-12, atol=0), (got, want)


def test_curve_draw_matches_the_curve_of_independent_renders():
    # The curve of k-render averages over fresh sets of 8 renders (independent noise, one reference), against
    # curve_draw's replicates from one set each: their mean (the expected curve Dg/k + (1 - 1/k) cross) and their
    # standard deviation must match the real ones. 150 sets x 300 draws; the real sd is known to ~6 % (150 sets), the
    # replicates' to a few %: bounds of 3 % on the means and 20 % on the sds are ~3-sigma.
    rng = np.random.default_rng(5)
    n_px = 1000
    R = rng.uniform(0.05, 2.0, n_px)
    d = R * R + run.REL_EPS
    r = R + rng.normal(0, 1, n_px) * np.sqrt(2e-4 * d)
    sd = np.sqrt(1e-2 * d * rng.uniform(0.2, 1.8, n_px))
    sizes = run.prefix_sizes(8)
    real, means, sds = [], [], []
    for _ in range(150):
        G = run.render_gram([R + rng.normal(0, 1, n_px) * sd for _ in range(8)], r)
        real.append(run.curve_from_gram(G, range(8), sizes))
        reps = np.array([run.curve_draw(G, sizes, rng) for _ in range(300)])
        means.append(reps.mean(0))
        sds.append(reps.std(0))
    real = np.array(real)
    assert np.allclose(np.mean(means, 0), real.mean(0), rtol=0.03), (np.mean(means, 0), real.mean(0))
    assert np.allclose(np.mean(sds, 0), real.std(0), rtol=0.2), (np.mean(sds, 0), real.std(0))


def test_floor_corrected_ratio_recovers_the_true_one():
    # Path's true error is S T / t (slope -1), the adaptive's S / rho: the true ratio is rho. Both measured against
    # a reference with floor F: path's curve S T / t + F, the target S / rho + F. Beyond the curve (rho = 10 > 8) the
    # floor flattens the fitted power law and the raw ratio is pulled toward 1 (8.18 for F = S / 4); inside it the
    # log-log chord over the convex raw curve moves it a little (4.29 for 4.24). Minus F both are exact.
    T, S, F = 30.0, 1.0, 0.25
    t = [T * k for k in (1, 2, 4, 8)]
    for rho, raw_ratio in ((10.0, 8.1756), (4.24, 4.2865)):
        e = [S * T / x + F for x in t]
        raw = run.time_ratio(t, e, S / rho + F, T)
        cor = run.time_ratio_minus_floor(t, e, S / rho + F, T, F)
        assert abs(cor["ratio_to_adaptive"] - rho) < 1e-9 * rho and cor["points_kept"] == 4, cor
        assert abs(raw["ratio_to_adaptive"] - raw_ratio) < 1e-3, raw
    # A point within noise of the floor (its excess below FLOOR_SE_KEEP standard errors) is left out: the curve's
    # last point sits 1e-3 above F with a standard error of 1e-3; the other three give the same exact ratio.
    e = [S * T / x + F for x in t[:3]] + [F + 1e-3]
    cor = run.time_ratio_minus_floor(t, e, S / 3 + F, T, F, errors_se=[1e-3] * 4, target_se=1e-3)
    assert cor["points_kept"] == 3 and abs(cor["ratio_to_adaptive"] - 3.0) < 1e-9, cor
    # An adaptive error within noise of the floor has no corrected ratio.
    cor = run.time_ratio_minus_floor(t, e, F + 1e-3, T, F, errors_se=[1e-3] * 4, target_se=1e-3)
    assert cor["ratio_to_adaptive"] is None and "floor" in cor["status"], cor


def test_time_ratios_of_the_committed_rows_keep_their_raw_ratios():
    # Every row of the committed results.json (written by run_scene's inline loop before session 19, by time_ratios
    # since): time_ratios recomputes its raw ratios from the row's curves exactly, and the floor-corrected ones lie
    # within 10 % of them (floor-corrected curve points stay well above the floor in these runs).
    import json

    rows = json.load(open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "results.json")))["scenes"]
    for row in rows:
        if "error" in row:
            continue
        raw, cor, interval = run.time_ratios(row)
        assert raw == row["time_to_adaptive_rel_mse"], (row["scene"], raw)
        for k, v in raw.items():
            assert abs(cor[k]["ratio_to_adaptive"] / v["ratio_to_adaptive"] - 1) < 0.1, (row["scene"], k, cor[k])
        lo, hi = interval["minus_ref_noise"]
        assert lo < cor["path"]["ratio_to_adaptive"] < hi, (row["scene"], interval)


def synthetic_run(rng, rho, n_px=1000, renders=8, seeds=3, S=1e-2, T=30.0, floor_share=0.25):
    """A run of known truth: per-pixel Gaussian noise of path renders (true relMSE S at T, S T / t at t), the
    adaptive's seeds (S / rho: the true ratio is rho) and a 16-chunk reference whose floor is floor_share of the
    adaptive's error; the relMSE of each seed and each render over n_px pixels spreads ~5 % (as the seeds' in
    session 18). Returns the interval, the raw and the corrected ratio."""
    R = rng.uniform(0.05, 2.0, n_px)
    d = R * R + run.REL_EPS

    def var(level):
        w = rng.uniform(0.2, 1.8, n_px)
        return level * w / w.mean() * d

    r, floor_map = run.noise_floor(R + rng.normal(0, 1, (16, n_px)) * np.sqrt(var(floor_share * S / rho) * 16))
    floor = float(floor_map.mean())
    vp, va = var(S), var(S / rho)
    G = run.render_gram([R + rng.normal(0, 1, n_px) * np.sqrt(vp) for _ in range(renders)], r)
    seed_err = [run.rel_mse(R + rng.normal(0, 1, n_px) * np.sqrt(va), r) for _ in range(seeds)]
    iv = run.ratio_interval(seed_err, T, floor, [T] * renders, G, n_boot=400, seed=int(rng.integers(1 << 30)))
    sizes = run.prefix_sizes(renders)
    times, curve, target = [T * k for k in sizes], run.curve_from_gram(G, range(renders), sizes), float(np.mean(seed_err))
    return (iv, run.time_ratio(times, curve, target, T)["ratio_to_adaptive"],
            run.time_ratio_minus_floor(times, curve, target, T, floor)["ratio_to_adaptive"])


def test_ratio_interval_covers_the_true_ratio_at_its_level():
    # 200 synthetic runs with a true ratio of 10 (extrapolated beyond 8 T, as the snooker's): the 90 % interval minus
    # the floor must cover 10 in 85-97 % of them (for a true 90 % rate the count's sd is 2.1 %: -2.4 / +3.3 sigma; the
    # Student t draw for 3 seeds makes it a little conservative, 92.5 % when written). The raw ratio, pulled toward 1
    # by the floor, averages below 10 by more than 5 of its standard errors; the corrected one within 2.5.
    rng = np.random.default_rng(6)
    runs = [synthetic_run(rng, 10.0) for _ in range(200)]
    covered = np.mean([iv["minus_ref_noise"][0] <= 10.0 <= (iv["minus_ref_noise"][1] or math.inf) for iv, _, _ in runs])
    assert 0.85 <= covered <= 0.97, covered
    raw, cor = np.array([x[1] for x in runs]), np.array([x[2] for x in runs])
    se = cor.std() / math.sqrt(len(cor))
    assert abs(cor.mean() - 10.0) < 2.5 * se, (cor.mean(), se)
    assert raw.mean() < 10.0 - 5 * se, (raw.mean(), se)


def test_ratio_interval_needs_the_t_draw_for_three_seeds():
    # The adaptive seeds' part alone (the path curve exact and fixed, 3 seeds with 5 % Gaussian spread, true ratio
    # 10): the Student t draw covers 10 in 85-95 % of 300 runs (sd of the count 1.7 % at a true 90 %: ~3 sigma);
    # resampling 3 seeds with replacement, whose spread is that of a 2-dof variance estimate shrunk by 2/3, covers
    # it in fewer than 75 % (62 % when written; ~69 % expected from a t(2) pivot at 1.645 sqrt(2/3)).
    T, S, rho, F = 30.0, 1e-2, 10.0, 2.5e-4
    t = [T * k for k in (1, 2, 4, 8)]
    curve = (t, [S * T / x + F for x in t])
    for draw, lo, hi in (("t", 0.85, 0.95), ("resample", 0.0, 0.75)):
        rng = np.random.default_rng(8)
        hits = 0
        for _ in range(300):
            seeds = S / rho + F + rng.normal(0, 0.05 * S / rho, 3)
            iv = run.ratio_interval(seeds, T, F, curve=curve, n_boot=300, seed=int(rng.integers(1 << 30)), seed_draw=draw)
            hits += iv["minus_ref_noise"][0] <= rho <= (iv["minus_ref_noise"][1] or math.inf)
        assert lo <= hits / 300 <= hi, (draw, hits / 300)


if __name__ == "__main__":
    for name, f in sorted(globals().items()):
        if name.startswith("test_"):
            f()
            print("ok", name)
