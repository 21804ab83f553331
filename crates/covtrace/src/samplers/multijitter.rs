//! `multijitter`: correlated multi-jittered sampling (Kensler 2013). 2D requests are
//! stratified on an m x n grid and, at the same time, in N = m n strata along each axis;
//! 1D requests are stratified in N strata. Each (pixel, dimension, round) has its own
//! shuffles, so dimensions are decorrelated; indices past N start a fresh round.
//!
//! XML parameters: `sample_count` (integer, 4; rounded up to m x n with m, n close to
//! sqrt(count)), `seed` (integer, 0), `jitter` (boolean, true).
use super::hash::{key, permute, to_unit};
use super::stratified::round_keys;

/// Grid with aspect ratio close to one holding at least `n` cells: [columns, rows].
pub fn grid(n: u32) -> [u32; 2] {
    let mut rows = (n as f64).sqrt() as u32;
    while (rows + 1) * (rows + 1) <= n {
        rows += 1;
    }
    let rows = rows.max(1);
    [n.div_ceil(rows), rows]
}

#[inline]
pub fn sample_2d(pixel_key: u64, sample_index: u32, dim: u32, res: [u32; 2], jitter: bool) -> [f32; 2] {
    let [m, n] = res;
    let spp = m * n;
    let (j, perm, jit) = round_keys(pixel_key, sample_index, dim, spp);
    let s = permute(j, spp, perm);
    let (cx, cy) = (s % m, s / m);
    // One shuffle for all columns and one for all rows: keeps both 1D projections stratified.
    let k2 = key(perm, 0x68bc21eb, 0x02e5be93);
    let sx = permute(cx, m, k2);
    let sy = permute(cy, n, k2.rotate_left(32) ^ 0x2545f4914f6cdd1d);
    let (jx, jy) = if jitter { (to_unit((jit >> 32) as u32), to_unit(jit as u32)) } else { (0.5, 0.5) };
    let x = (cx as f64 + (sy as f64 + jx as f64) / n as f64) / m as f64;
    let y = (cy as f64 + (sx as f64 + jy as f64) / m as f64) / n as f64;
    [x as f32, y as f32]
}
