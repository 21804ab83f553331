//! `stratified`: jittered stratification. 1D requests split [0,1) into `sample_count` strata,
//! 2D requests into a square grid; each dimension visits its strata in its own pseudo-random
//! order (per pixel, dimension and round), so dimensions are decorrelated ("padding" as in
//! pbrt-v4). Sample indices past `sample_count` start a fresh, independently shuffled round.
//!
//! XML parameters: `sample_count` (integer, 4; rounded up to a perfect square), `seed`
//! (integer, 0), `jitter` (boolean, true: random offset inside the stratum, else its centre).
use super::hash::{key, permute, to_unit};

/// Square grid for `n` samples: ceil(sqrt(n)) per side.
pub fn grid(n: u32) -> [u32; 2] {
    let mut r = (n as f64).sqrt() as u32;
    while r * r < n {
        r += 1;
    }
    [r, r]
}

/// Stratum permutation key and jitter bits for one (pixel, sample, dimension).
#[inline]
pub(super) fn round_keys(pixel_key: u64, sample_index: u32, dim: u32, spp: u32) -> (u32, u64, u64) {
    let round = sample_index / spp;
    let j = sample_index - round * spp;
    let perm = key(pixel_key, dim, round);
    let jit = key(pixel_key ^ 0x5851f42d4c957f2d, sample_index, dim);
    (j, perm, jit)
}

#[inline]
pub fn sample_1d(pixel_key: u64, sample_index: u32, dim: u32, spp: u32, jitter: bool) -> f32 {
    let (j, perm, jit) = round_keys(pixel_key, sample_index, dim, spp);
    let s = permute(j, spp, perm);
    let d = if jitter { to_unit((jit >> 32) as u32) } else { 0.5 };
    ((s as f64 + d as f64) / spp as f64) as f32
}

#[inline]
pub fn sample_2d(pixel_key: u64, sample_index: u32, dim: u32, res: u32, jitter: bool) -> [f32; 2] {
    let spp = res * res;
    let (j, perm, jit) = round_keys(pixel_key, sample_index, dim, spp);
    let s = permute(j, spp, perm);
    let (dx, dy) = if jitter { (to_unit((jit >> 32) as u32), to_unit(jit as u32)) } else { (0.5, 0.5) };
    let inv = 1.0 / res as f64;
    [(((s % res) as f64 + dx as f64) * inv) as f32, (((s / res) as f64 + dy as f64) * inv) as f32]
}
