//! `paddedsobol`: progressive Owen-scrambled (0,2)-sequences padded per dimension (Burley 2020,
//! "Practical Hash-based Owen Scrambling"). As `ldsampler`, every request draws the first two Sobol
//! dimensions with a per-(pixel, dimension) nested uniform scramble of the values (the same seeds);
//! unlike it (and pbrt-v4's `PaddedSobolSampler`, which permute a block of `sample_count`), the index is
//! shuffled by a nested uniform scramble of its own bits: bit j is flipped by a hash of the bits above j.
//! The first 2^k indices then map to one aligned block of 2^k sequence points, a (0, k, 2)-net, for
//! every k; any prefix of a pixel's samples is a union of such nets (one per binary digit of its
//! count). Samples drawn in passes of any size (covariance_adaptive) stay stratified, and the pattern
//! does not depend on the sample count.
//!
//! XML parameters: `sample_count` (integer, 4; used as given), `seed` (integer, 0).
use super::ldsampler::{owen_scramble_reversed, sobol1_reversed, unit_of_reversed, DimSeeds};

/// Sequence index of sample `sample_index`: bit j flipped by a function of `seed` and the bits above j
/// (the Laine–Karras hash flips bit k by the bits below k; applied to the reversed index).
#[inline(always)]
pub fn index(sample_index: u32, seed: u32) -> u32 {
    owen_scramble_reversed(sample_index.reverse_bits(), seed).reverse_bits()
}

#[inline(always)]
pub fn sample_1d_seeded(seeds: DimSeeds, sample_index: u32) -> f32 {
    let i = index(sample_index, seeds.shuffle as u32);
    unit_of_reversed(owen_scramble_reversed(i, seeds.scramble as u32))
}

#[inline(always)]
pub fn sample_2d_seeded(seeds: DimSeeds, sample_index: u32) -> [f32; 2] {
    let i = index(sample_index, seeds.shuffle as u32);
    [
        unit_of_reversed(owen_scramble_reversed(i, seeds.scramble as u32)),
        unit_of_reversed(owen_scramble_reversed(sobol1_reversed(i), (seeds.scramble >> 32) as u32)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The index scramble is a bijection that maps every aligned block of 2^k indices onto an aligned
    /// block of 2^k (the property the prefix stratification rests on).
    #[test]
    fn index_maps_aligned_blocks_to_aligned_blocks() {
        for seed in [0u32, 1, 0x9e3779b9, u32::MAX] {
            let mut seen = vec![false; 1 << 12];
            for i in 0..1u32 << 12 {
                let j = index(i, seed);
                // Inside 12 bits the high bits are a constant of the seed.
                assert_eq!(j >> 12, index(0, seed) >> 12, "seed {:x} i {}", seed, i);
                assert!(!std::mem::replace(&mut seen[(j & 0xfff) as usize], true), "seed {:x}: {} repeats", seed, j);
            }
            for k in 0..12 {
                for start in (0..1u32 << 12).step_by(1 << k) {
                    let block = index(start, seed) >> k;
                    for i in start..start + (1 << k) {
                        assert_eq!(index(i, seed) >> k, block, "seed {:x} k {} start {}", seed, k, start);
                    }
                }
            }
        }
    }
}
