//! `independent`: uniform random values from a counter-based hash of
//! (seed, pixel, sample index, dimension): one SplitMix64 stream per (pixel, sample index), keyed
//! by a hash of the two, whose k-th output is dimension k (one mixing round per value).
//!
//! XML parameters: `sample_count` (integer, 4), `seed` (integer, 0).
use super::hash::{mix64, to_unit};

/// SplitMix64's increment (2^64 / golden ratio, odd).
const GAMMA: u64 = 0x9e3779b97f4a7c15;

/// Key of one (pixel, sample index): the start of its stream.
#[inline]
pub fn sample_key(pixel_key: u64, sample_index: u32) -> u64 {
    mix64(pixel_key.wrapping_add((sample_index as u64).wrapping_mul(0xd1b54a32d192ed03)))
}

#[inline(always)]
fn bits(sample_key: u64, dim: u32) -> u64 {
    mix64(sample_key.wrapping_add((dim as u64 + 1).wrapping_mul(GAMMA)))
}

#[inline]
pub fn sample_1d(sample_key: u64, dim: u32) -> f32 {
    to_unit((bits(sample_key, dim) >> 32) as u32)
}

#[inline]
pub fn sample_2d(sample_key: u64, dim: u32) -> [f32; 2] {
    let h = bits(sample_key, dim);
    [to_unit((h >> 32) as u32), to_unit(h as u32)]
}
