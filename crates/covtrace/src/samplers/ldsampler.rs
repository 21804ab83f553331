//! `ldsampler`: Owen-scrambled (0,2)-sequences padded per dimension, as Mitsuba's
//! `ldsampler` and pbrt-v4's `PaddedSobolSampler` do. Every request draws from the first two
//! Sobol dimensions (van der Corput and its (0,2) companion) at an index shuffled per
//! (pixel, dimension), with a per-(pixel, dimension) nested uniform (Owen) scramble. Each
//! round of `sample_count` consecutive indices is an aligned block of the sequence, hence a
//! (0, m, 2)-net: stratified in every elementary interval of area 1/sample_count.
//! The per-(pixel, dimension) seeds are cached per pixel by `Sampler` (`dim_seeds`).
//!
//! XML parameters: `sample_count` (integer, 4; rounded up to a power of four, at least 4, as Mitsuba 3
//! does: `scene_sample_count`), `seed` (integer, 0).
use super::hash::{key_salted, mix64, salt, Pow2Permutation};

/// Columns of the generator matrix of the second Sobol dimension (Pascal's triangle mod 2).
const SOBOL1: [u32; 32] = {
    let mut v = [0u32; 32];
    v[0] = 1 << 31;
    let mut i = 1;
    while i < 32 {
        v[i] = v[i - 1] ^ (v[i - 1] >> 1);
        i += 1;
    }
    v
};

/// The same columns bit-reversed (most significant digit in bit 0).
const SOBOL1_REVERSED: [u32; 32] = {
    let mut v = [0u32; 32];
    let mut i = 0;
    while i < 32 {
        v[i] = SOBOL1[i].reverse_bits();
        i += 1;
    }
    v
};

/// Second Sobol dimension of index `i`, as a 0.32 fixed-point number.
#[inline]
pub fn sobol1(i: u32) -> u32 {
    sobol1_from(i, &SOBOL1)
}

const fn sobol1_from(mut i: u32, columns: &[u32; 32]) -> u32 {
    let mut r = 0;
    let mut c = 0;
    while i != 0 {
        if i & 1 != 0 {
            r ^= columns[c];
        }
        i >>= 1;
        c += 1;
    }
    r
}

/// `sobol1_from(b << 8k, &SOBOL1_REVERSED)` for every byte b and byte position k: the matrix product
/// is linear over GF(2), so a value is the xor of one entry per index byte (no data-dependent branches).
const SOBOL1_REVERSED_BYTES: [[u32; 256]; 4] = {
    let mut t = [[0u32; 256]; 4];
    let mut k = 0;
    while k < 4 {
        let mut b = 0;
        while b < 256 {
            t[k][b] = sobol1_from((b as u32) << (8 * k), &SOBOL1_REVERSED);
            b += 1;
        }
        k += 1;
    }
    t
};

/// `sobol1_from(i, &SOBOL1_REVERSED)`: the second Sobol dimension, bit-reversed.
#[inline(always)]
pub(super) fn sobol1_reversed(i: u32) -> u32 {
    let t = &SOBOL1_REVERSED_BYTES;
    t[0][(i & 0xff) as usize] ^ t[1][(i >> 8 & 0xff) as usize] ^ t[2][(i >> 16 & 0xff) as usize] ^ t[3][(i >> 24) as usize]
}

/// Nested uniform scramble of a 0.32 fixed-point value: each bit is flipped by a pseudo-random
/// function of `seed` and the more significant bits only. After reversal, the most significant
/// digit is bit 0, and every step below changes bit k only as a function of bits below k.
#[inline]
pub fn owen_scramble(v: u32, seed: u32) -> u32 {
    owen_scramble_reversed(v.reverse_bits(), seed).reverse_bits()
}

/// [`owen_scramble`] on and to bit-reversed values (`rev(owen_scramble(rev(x)))`): callers whose
/// input is naturally reversed (a radical inverse is the reversed index) skip two reversals.
#[inline]
pub(super) fn owen_scramble_reversed(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50b47c);
    x = x.wrapping_mul((seed >> 15) | 1);
    x ^= x.wrapping_mul(0xb82f1e52);
    x = x.wrapping_add(seed.rotate_left(13));
    x ^= x.wrapping_mul(0xc7afe638);
    x ^= x.wrapping_mul(0x8d22f6e6);
    x
}

/// Bit reversal of a byte.
const REVERSED_BYTE: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        t[i] = (i as u8).reverse_bits();
        i += 1;
    }
    t
};

/// `to_unit(x.reverse_bits())`: only the 24 bits it keeps are reversed, from a byte table (x86 has
/// no bit-reversal instruction).
#[inline(always)]
pub(super) fn unit_of_reversed(x: u32) -> f32 {
    let r = (REVERSED_BYTE[(x & 0xff) as usize] as u32) << 16
        | (REVERSED_BYTE[(x >> 8 & 0xff) as usize] as u32) << 8
        | REVERSED_BYTE[(x >> 16 & 0xff) as usize] as u32;
    r as f32 * (1.0 / 16777216.0)
}

/// Per-dimension salts of the shuffle keys (`hash::salt(dim, INDEX_SALT)`) for the first dimensions.
const DIM_SALTS: [u64; 64] = {
    let mut v = [0u64; 64];
    let mut d = 0;
    while d < 64 {
        v[d] = salt(d as u32, INDEX_SALT);
        d += 1;
    }
    v
};
const INDEX_SALT: u32 = 0x1d5c4b3a;

/// Seeds of one (pixel, dimension): the index shuffle's key and the two coordinates' scrambles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DimSeeds {
    pub(super) shuffle: u64,
    pub(super) scramble: u64,
}

/// The seeds of dimension `dim` of the pixel with key `pixel_key` (a pure function of the two).
#[inline]
pub fn dim_seeds(pixel_key: u64, dim: u32) -> DimSeeds {
    let k = key_salted(pixel_key, if dim < 64 { DIM_SALTS[dim as usize] } else { salt(dim, INDEX_SALT) });
    // Scrambling seeds independent of the shuffle's key bits.
    DimSeeds { shuffle: k, scramble: mix64(k) }
}

/// Sequence index of this sample: the round's aligned block, with the position inside the
/// block shuffled by a per-(pixel, dimension) pseudo-random permutation (`shuffle` of the sample
/// count, a power of two).
#[inline(always)]
fn index(sample_index: u32, shuffle: Pow2Permutation, key: u64) -> u32 {
    (sample_index & !shuffle.mask()) | shuffle.apply(sample_index, key)
}

/// The sample count Mitsuba 3.9.1's `ldsampler` makes of a requested `n`: the smallest square power
/// of two (4, 16, 64, …) ≥ n ("Sample count should be square and power of two, rounding to …").
pub fn scene_sample_count(n: u32) -> u32 {
    let mut res = 2u32;
    while res * res < n {
        res *= 2;
    }
    res * res
}

/// The index shuffle of `spp` (a power of two) samples per pixel.
#[inline]
pub fn shuffle(spp: u32) -> Pow2Permutation {
    debug_assert!(spp.is_power_of_two() && spp <= 1 << 24);
    Pow2Permutation::new(spp.trailing_zeros())
}

#[inline(always)]
pub fn sample_1d_seeded(seeds: DimSeeds, sample_index: u32, shuffle: Pow2Permutation) -> f32 {
    let i = index(sample_index, shuffle, seeds.shuffle);
    unit_of_reversed(owen_scramble_reversed(i, seeds.scramble as u32))
}

#[inline(always)]
pub fn sample_2d_seeded(seeds: DimSeeds, sample_index: u32, shuffle: Pow2Permutation) -> [f32; 2] {
    let i = index(sample_index, shuffle, seeds.shuffle);
    [
        unit_of_reversed(owen_scramble_reversed(i, seeds.scramble as u32)),
        unit_of_reversed(owen_scramble_reversed(sobol1_reversed(i), (seeds.scramble >> 32) as u32)),
    ]
}

#[inline]
pub fn sample_1d(pixel_key: u64, sample_index: u32, dim: u32, spp: u32) -> f32 {
    sample_1d_seeded(dim_seeds(pixel_key, dim), sample_index, shuffle(spp))
}

#[inline]
pub fn sample_2d(pixel_key: u64, sample_index: u32, dim: u32, spp: u32) -> [f32; 2] {
    sample_2d_seeded(dim_seeds(pixel_key, dim), sample_index, shuffle(spp))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samplers::hash::{key, permute, to_unit};

    /// The reversed-domain evaluation (tabulated salts, reversed Sobol columns by byte tables, one
    /// reversal per value, the power-of-two permutation) gives the values of the direct formulation:
    /// scramble the radical inverse and the Sobol value as 0.32 fixed-point numbers, with the key
    /// computed by `hash::key` and the index shuffled by the general `hash::permute`.
    #[test]
    fn reversed_evaluation_matches_the_direct_formulation() {
        for pixel_key in [0u64, 1, 0x9e3779b97f4a7c15, u64::MAX] {
            for spp in [1u32, 4, 64, 1 << 12, 1 << 24] {
                for dim in [0u32, 1, 5, 63, 64, 200] {
                    for sample_index in [0u32, 1, 3, spp - 1, spp, 3 * spp + 1, 255 * spp + 7] {
                        let k = key(pixel_key, dim, INDEX_SALT);
                        let mask = spp - 1;
                        let i = (sample_index & !mask) | permute(sample_index & mask, spp, k);
                        let s = mix64(k);
                        let direct = [
                            to_unit(owen_scramble(i.reverse_bits(), s as u32)),
                            to_unit(owen_scramble(sobol1(i), (s >> 32) as u32)),
                        ];
                        assert_eq!(sample_2d(pixel_key, sample_index, dim, spp), direct);
                        assert_eq!(sample_1d(pixel_key, sample_index, dim, spp), direct[0]);
                        let x = s as u32 ^ (i << 7);
                        assert_eq!(unit_of_reversed(x), to_unit(x.reverse_bits()));
                    }
                }
            }
        }
    }
}
