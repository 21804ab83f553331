//! Counter-based hashing and index permutations shared by the samplers.

/// SplitMix64's output function: a bijective 64-bit mixer with full avalanche.
#[inline]
pub const fn mix64(mut x: u64) -> u64 {
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d049bb133111eb);
    x ^ (x >> 31)
}

/// Key of one pixel under one seed.
#[inline]
pub fn pixel_key(seed: u64, pixel: [u32; 2]) -> u64 {
    mix64(mix64(seed ^ 0x9e3779b97f4a7c15) ^ ((pixel[0] as u64) << 32 | pixel[1] as u64))
}

/// Key of one (pixel, a, b) tuple, e.g. (dimension, round).
#[inline]
pub fn key(pixel_key: u64, a: u32, b: u32) -> u64 {
    key_salted(pixel_key, salt(a, b))
}

/// The part of [`key`] that does not depend on the pixel (tabulated where (a, b) take few values).
#[inline]
pub const fn salt(a: u32, b: u32) -> u64 {
    mix64(((a as u64) << 32 | b as u64).wrapping_add(0x632be59bd9b4e019))
}

/// [`key`] from the pixel key and the (a, b) tuple's [`salt`].
#[inline]
pub fn key_salted(pixel_key: u64, salt: u64) -> u64 {
    mix64(pixel_key ^ salt)
}

/// The top 24 bits as a float in [0, 1).
#[inline]
pub fn to_unit(bits: u32) -> f32 {
    (bits >> 8) as f32 * (1.0 / 16777216.0)
}

/// A bijection of the `bits`-bit integers chosen by `key` (mask = 2^bits - 1). Every step is
/// invertible modulo 2^bits: xor/add of a constant, multiplication by an odd number, and
/// xor with a right-shifted copy of the masked value (shifts of several sizes so that high
/// bits reach low ones even for small domains).
#[inline]
fn scramble_masked(mut i: u32, mask: u32, half: u32, key: u64) -> u32 {
    let k0 = key as u32;
    let k1 = (key >> 32) as u32;
    i ^= k0;
    i = i.wrapping_mul(0xe170893d);
    i ^= (i & mask) >> half;
    i ^= k1;
    i ^= (i & mask) >> 1;
    i = i.wrapping_mul(0x0929eb3f);
    i ^= (i & mask) >> half;
    i = i.wrapping_add(k0.rotate_right(11));
    i ^= (i & mask) >> 2;
    i = i.wrapping_mul(1 | k1 << 1);
    i ^= (i & mask) >> 1;
    i = i.wrapping_mul(0x6935fa69);
    i ^= (i & mask) >> half;
    i ^= k1.rotate_right(17);
    i ^= (i & mask) >> 3;
    i = i.wrapping_mul(0x74dcb303);
    i ^= (i & mask) >> 1;
    i = i.wrapping_mul(0x9e501cc3);
    i ^= (i & mask) >> half;
    i & mask
}

/// Element `i` of a pseudo-random permutation of 0..n selected by `key` (cycle walking over
/// the next power of two, so fewer than two rounds on average). Requires i < n.
#[inline]
pub fn permute(i: u32, n: u32, key: u64) -> u32 {
    debug_assert!(i < n);
    if n <= 1 {
        return 0;
    }
    let bits = 32 - (n - 1).leading_zeros();
    let mask = if bits >= 32 { u32::MAX } else { (1u32 << bits) - 1 };
    let half = (bits / 2).max(1);
    let mut x = i;
    loop {
        x = scramble_masked(x, mask, half, key);
        if x < n {
            // A key-chosen rotation on top; still a bijection of 0..n.
            let r = (((key >> 40) * n as u64) >> 24) as u32;
            return if x >= n - r { x - (n - r) } else { x + r };
        }
    }
}

/// [`permute`] for n = 2^bits (bits ≤ 24, the largest sample count): the same values, without the
/// cycle walk (every scrambled value is below n) and with the rotation as a masked add.
#[inline(always)]
pub fn permute_pow2(i: u32, bits: u32, key: u64) -> u32 {
    debug_assert!(bits <= 24 && i >> bits == 0);
    Pow2Permutation::new(bits).apply(i, key)
}

/// The constants of [`permute_pow2`] for one `bits` (a sampler's sample count), computed once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pow2Permutation {
    mask: u32,
    half: u32,
    /// `permute`'s rotation ((key >> 40) * n) >> 24 is the top `bits` of those 24 key bits.
    rotation_shift: u32,
}

impl Pow2Permutation {
    #[inline(always)]
    pub fn new(bits: u32) -> Pow2Permutation {
        debug_assert!(bits <= 24);
        Pow2Permutation { mask: (1u32 << bits) - 1, half: (bits / 2).max(1), rotation_shift: 24 - bits }
    }

    /// `permute_pow2(i & mask, bits, key)` (bits = 0 gives 0: the mask is 0).
    #[inline(always)]
    pub fn apply(self, i: u32, key: u64) -> u32 {
        let x = scramble_masked(i & self.mask, self.mask, self.half, key);
        x.wrapping_add(((key >> 40) >> self.rotation_shift) as u32) & self.mask
    }

    pub fn mask(self) -> u32 {
        self.mask
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every value of the power-of-two shortcut equals the general permutation's.
    #[test]
    fn permute_pow2_matches_permute() {
        for bits in 0..=24u32 {
            let n = 1u32 << bits;
            for key in [0u64, 1, 0x9e3779b97f4a7c15, u64::MAX, mix64(bits as u64)] {
                let step = (n / 4096).max(1);
                for i in (0..n).step_by(step as usize).chain([n - 1]) {
                    assert_eq!(permute_pow2(i, bits, key), permute(i, n, key), "n {} key {:x} i {}", n, key, i);
                }
            }
        }
    }
}
