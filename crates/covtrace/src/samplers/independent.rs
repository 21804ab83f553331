//! `independent`: uniform random values from a counter-based hash of
//! (seed, pixel, sample index, dimension).
//!
//! XML parameters: `sample_count` (integer, 4), `seed` (integer, 0).
use super::hash::{key, to_unit};

#[inline]
pub fn sample_1d(pixel_key: u64, sample_index: u32, dim: u32) -> f32 {
    to_unit((key(pixel_key, sample_index, dim) >> 32) as u32)
}

#[inline]
pub fn sample_2d(pixel_key: u64, sample_index: u32, dim: u32) -> [f32; 2] {
    let h = key(pixel_key, sample_index, dim);
    [to_unit((h >> 32) as u32), to_unit(h as u32)]
}
