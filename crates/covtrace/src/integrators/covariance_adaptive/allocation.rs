//! From a predicted sample density per pixel (eq. 5.6, possibly below one) to an integer sample count
//! per pixel: clamped to [min, max], then rounded up or down at random with the probability that keeps
//! the expected count equal to the density (unbiased stochastic rounding, a pure function of the seed
//! and the pixel so the allocation does not depend on the thread count).
use crate::samplers::hash::{key, pixel_key, to_unit};

/// Sample counts for `density` (row-major, `width` pixels per row).
pub fn allocate(density: &[f64], width: u32, min_spp: u32, max_spp: u32, seed: u64) -> Vec<u32> {
    let (lo, hi) = (min_spp.min(max_spp) as f64, max_spp.max(min_spp) as f64);
    density
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            let d = if d.is_finite() { d.clamp(lo, hi) } else { hi };
            let base = d.floor();
            let frac = d - base;
            let px = [(i as u32) % width.max(1), (i as u32) / width.max(1)];
            let u = to_unit(key(pixel_key(seed ^ 0xa11c_a7e5, px), 0, 0) as u32) as f64;
            (base as u32 + (u < frac) as u32).min(hi as u32)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_stay_within_one_of_the_clamped_density_and_keep_the_total() {
        let w = 200u32;
        let density: Vec<f64> = (0..w * 100).map(|i| 0.05 * (i % 97) as f64 + if i % 13 == 0 { 1e9 } else { 0.0 }).collect();
        let n = allocate(&density, w, 0, 64, 3);
        let mut expect = 0.0;
        for (d, &c) in density.iter().zip(&n) {
            let dc = d.clamp(0.0, 64.0);
            expect += dc;
            assert!((c as f64) >= dc.floor() && (c as f64) <= dc.ceil(), "{d} -> {c}");
        }
        // Sum of independent Bernoulli roundings: variance ≤ N/4; 6σ bound (≈ 1e-9 false failure).
        let total: f64 = n.iter().map(|&c| c as f64).sum();
        let sd = (density.len() as f64 / 4.0).sqrt();
        assert!((total - expect).abs() < 6.0 * sd, "{total} vs {expect}");
        assert_eq!(allocate(&[f64::NAN, -1.0], 2, 1, 8, 0), vec![8, 1], "non-finite → max, negative → min");
        assert_eq!(n, allocate(&density, w, 0, 64, 3), "deterministic");
    }
}
