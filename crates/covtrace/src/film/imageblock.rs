//! A tile of the film that one thread accumulates filtered samples into, merged into the
//! film once at the end (no per-sample locking).
use super::rfilters::WeightTable;
use super::RFilter;
use crate::math::{Color, Vec2};

/// Storage per pixel: R, G, B, A, the extra channels, then the sum of filter weights.
#[derive(Clone, Debug)]
pub struct ImageBlock {
    /// Full-film coordinates of the first interior pixel and the interior size.
    pub offset: [u32; 2],
    pub size: [u32; 2],
    /// Extra pixels kept on every side for filter footprints crossing the tile edge.
    pub border: u32,
    /// Pixels whose centres the renderer should sample: the interior, extended into the border
    /// on sides that lie on the crop edge when the film's `sample_border` is set.
    pub sample_offset: [i64; 2],
    pub sample_size: [u32; 2],
    pub(super) filter: RFilter,
    pub(super) n_extra: usize,
    /// Storage width and height (interior plus border on each side).
    pub(super) stored: [u32; 2],
    pub(super) data: Vec<f32>,
    rejected: u64,
    /// Scratch filter weights along x and y (no allocation per sample).
    wx: Vec<f32>,
    wy: Vec<f32>,
    /// Tabulated weights of continuous filters (all but box).
    table: Option<std::sync::Arc<WeightTable>>,
}

impl ImageBlock {
    pub fn new(offset: [u32; 2], size: [u32; 2], filter: RFilter, n_extra: usize) -> ImageBlock {
        let border = (filter.radius() - 0.5).max(0.0).ceil() as u32;
        let stored = [size[0] + 2 * border, size[1] + 2 * border];
        let taps = (2.0 * filter.radius()).ceil() as usize + 2;
        ImageBlock {
            offset,
            size,
            border,
            sample_offset: [offset[0] as i64, offset[1] as i64],
            sample_size: size,
            filter,
            n_extra,
            stored,
            data: vec![0.0; stored[0] as usize * stored[1] as usize * (5 + n_extra)],
            rejected: 0,
            wx: vec![0.0; taps],
            wy: vec![0.0; taps],
            table: match filter {
                RFilter::Box { .. } => None,
                _ => Some(WeightTable::shared(&filter)),
            },
        }
    }

    /// Values per stored pixel.
    #[inline]
    pub(super) fn stride(&self) -> usize {
        5 + self.n_extra
    }

    pub fn extra_channels(&self) -> usize {
        self.n_extra
    }

    /// Samples refused because a value was NaN or infinite.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    pub fn clear(&mut self) {
        self.data.fill(0.0);
        self.rejected = 0;
    }

    /// Splat a sample of opaque radiance `rgb` (alpha 1) at continuous film position `pos`
    /// (pixel (i, j) covers [i, i+1) x [j, j+1) of the full film). See `put_alpha`.
    #[inline]
    pub fn put(&mut self, pos: Vec2, rgb: Color, extra: &[f32]) -> bool {
        self.put_alpha(pos, rgb, 1.0, extra)
    }

    /// Splat a sample with the filter's weight into every pixel whose centre lies within the
    /// filter radius (half-open, so a box of radius 1/2 hits exactly the pixel containing
    /// `pos`). Returns false, counting the sample as rejected and storing nothing, if any
    /// value or the position is NaN or infinite. `extra` must have one value per extra channel.
    pub fn put_alpha(&mut self, pos: Vec2, rgb: Color, alpha: f32, extra: &[f32]) -> bool {
        assert_eq!(extra.len(), self.n_extra, "ImageBlock::put: wrong number of extra channel values");
        let finite = pos.x.is_finite()
            && pos.y.is_finite()
            && rgb.is_finite()
            && alpha.is_finite()
            && extra.iter().all(|v| v.is_finite());
        if !finite {
            self.rejected += 1;
            return false;
        }
        // Position relative to the first stored pixel (exact in f32: the origin is an integer).
        let px = pos.x - (self.offset[0] as f32 - self.border as f32);
        let py = pos.y - (self.offset[1] as f32 - self.border as f32);
        let reach = self.filter.radius() + 1.0;
        if !(px > -reach && py > -reach && px < self.stored[0] as f32 + reach && py < self.stored[1] as f32 + reach) {
            return true; // finite but nowhere near this block
        }
        if let RFilter::Box { radius } = self.filter {
            if radius == 0.5 {
                // The one pixel containing the sample.
                let (fx, fy) = (floor_i(px), floor_i(py));
                if fx >= 0 && fy >= 0 && fx < self.stored[0] as i32 && fy < self.stored[1] as i32 {
                    let base = (fy as usize * self.stored[0] as usize + fx as usize) * self.stride();
                    accumulate(&mut self.data[base..base + 5 + extra.len()], rgb, alpha, extra, 1.0);
                }
                return true;
            }
        }
        let r = self.filter.radius();
        // Pixels whose centre c satisfies c - r <= p < c + r.
        let x0 = (floor_i(px - r - 0.5) + 1).max(0);
        let x1 = floor_i(px + r - 0.5).min(self.stored[0] as i32 - 1);
        let y0 = (floor_i(py - r - 0.5) + 1).max(0);
        let y1 = floor_i(py + r - 0.5).min(self.stored[1] as i32 - 1);
        if x0 > x1 || y0 > y1 {
            return true;
        }
        let (x0, y0) = (x0 as usize, y0 as usize);
        let nx = (x1 as usize + 1 - x0).min(self.wx.len());
        let ny = (y1 as usize + 1 - y0).min(self.wy.len());
        if let (Some(tab), 0, 4, 4) = (&self.table, self.n_extra, nx, ny) {
            // The common footprint (radius-2 filters away from the storage edge): 4 x 4 pixels in
            // straight-line code, the same products and sums as the general path below.
            let wx = tab.eval4(std::array::from_fn(|l| (x0 + l) as f32 + 0.5 - px));
            let wy = tab.eval4(std::array::from_fn(|l| (y0 + l) as f32 + 0.5 - py));
            let w_stored = self.stored[0] as usize;
            let base = (y0 * w_stored + x0) * 5;
            splat_4x4(&mut self.data[base..base + (3 * w_stored + 4) * 5], w_stored * 5, wx, wy, [rgb.r, rgb.g, rgb.b, alpha]);
            return true;
        }
        if let Some(tab) = &self.table {
            // Four taps at a time (the Gaussian's radius 2 covers four pixels per axis).
            for (ws, n, o, p) in [(&mut self.wx, nx, x0, px), (&mut self.wy, ny, y0, py)] {
                for k0 in (0..n).step_by(4) {
                    let w = tab.eval4(std::array::from_fn(|l| (o + k0 + l) as f32 + 0.5 - p));
                    let m = (n - k0).min(4);
                    ws[k0..k0 + m].copy_from_slice(&w[..m]);
                }
            }
        } else {
            for k in 0..nx {
                self.wx[k] = self.filter.eval((x0 + k) as f32 + 0.5 - px);
            }
            for k in 0..ny {
                self.wy[k] = self.filter.eval((y0 + k) as f32 + 0.5 - py);
            }
        }
        let stride = self.stride();
        let w_stored = self.stored[0] as usize;
        if self.n_extra == 0 {
            // No extra channels: fixed five-value pixels, no per-pixel slice bookkeeping.
            let v = [rgb.r, rgb.g, rgb.b, alpha];
            for j in 0..ny {
                let wy = self.wy[j];
                if wy == 0.0 {
                    continue;
                }
                let base = ((y0 + j) * w_stored + x0) * 5;
                splat_row5(&mut self.data[base..base + nx * 5], &self.wx[..nx], wy, v);
            }
            return true;
        }
        for j in 0..ny {
            let wy = self.wy[j];
            if wy == 0.0 {
                continue;
            }
            let row = &mut self.data[((y0 + j) * w_stored + x0) * stride..((y0 + j) * w_stored + x0 + nx) * stride];
            for (p, &wx) in row.chunks_exact_mut(stride).zip(&self.wx[..nx]) {
                let w = wx * wy;
                if w != 0.0 {
                    accumulate(p, rgb, alpha, extra, w);
                }
            }
        }
        true
    }
}

/// Add a weighted sample to one stored pixel `p` (R, G, B, A, extras, weight).
#[inline(always)]
fn accumulate(p: &mut [f32], rgb: Color, alpha: f32, extra: &[f32], w: f32) {
    let n = p.len();
    p[0] += rgb.r * w;
    p[1] += rgb.g * w;
    p[2] += rgb.b * w;
    p[3] += alpha * w;
    for (d, e) in p[4..n - 1].iter_mut().zip(extra) {
        *d += e * w;
    }
    p[n - 1] += w;
}

/// Add `v` (R, G, B, A) times `wx[k] * wy`, and the weight itself, to the k-th five-value pixel of
/// `row`. A zero weight adds zeros, which leaves every (never negative-zero) sum unchanged, so
/// there is no test for it. The SSE path multiplies and adds lane by lane as the scalar one does
/// (no fused multiply-add): the same sums, bit for bit.
#[inline(always)]
fn splat_row5(row: &mut [f32], wx: &[f32], wy: f32, v: [f32; 4]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE is part of the x86_64 baseline; each chunk holds 5 floats, so the 4-float
        // load and store at its start stay inside it.
        unsafe {
            let vv = _mm_loadu_ps(v.as_ptr());
            for (p, &wx) in row.chunks_exact_mut(5).zip(wx) {
                let w = wx * wy;
                let acc = _mm_loadu_ps(p.as_ptr());
                _mm_storeu_ps(p.as_mut_ptr(), _mm_add_ps(acc, _mm_mul_ps(vv, _mm_set1_ps(w))));
                p[4] += w;
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for (p, &wx) in row.chunks_exact_mut(5).zip(wx) {
        let w = wx * wy;
        for c in 0..4 {
            p[c] += v[c] * w;
        }
        p[4] += w;
    }
}

/// `splat_row5` for four rows of four pixels, `row_stride` values apart, weights `wx[k] * wy[j]`;
/// rows of zero weight are skipped as `put_alpha` does. The same products and sums, bit for bit.
#[inline(always)]
fn splat_4x4(data: &mut [f32], row_stride: usize, wx: [f32; 4], wy: [f32; 4], v: [f32; 4]) {
    assert!(row_stride >= 20 && data.len() >= 3 * row_stride + 20);
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE is part of the x86_64 baseline; the assert above keeps every access (rows
        // j * row_stride + [0, 20), j < 4) inside `data`.
        unsafe {
            let vv = _mm_loadu_ps(v.as_ptr());
            let wx4 = _mm_loadu_ps(wx.as_ptr());
            for (j, &wyj) in wy.iter().enumerate() {
                if wyj == 0.0 {
                    continue;
                }
                let p = data.as_mut_ptr().add(j * row_stride);
                let mut w = [0.0f32; 4];
                _mm_storeu_ps(w.as_mut_ptr(), _mm_mul_ps(wx4, _mm_set1_ps(wyj)));
                macro_rules! pixel {
                    ($k:expr) => {{
                        let q = p.add(5 * $k);
                        _mm_storeu_ps(q, _mm_add_ps(_mm_loadu_ps(q), _mm_mul_ps(vv, _mm_set1_ps(w[$k]))));
                        *q.add(4) += w[$k];
                    }};
                }
                pixel!(0);
                pixel!(1);
                pixel!(2);
                pixel!(3);
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for (j, &wyj) in wy.iter().enumerate() {
        if wyj != 0.0 {
            splat_row5(&mut data[j * row_stride..j * row_stride + 20], &wx, wyj, v);
        }
    }
}

/// floor() as an integer without a libm call (valid for |v| < 2^31).
#[inline(always)]
fn floor_i(v: f32) -> i32 {
    let i = v as i32;
    i - (v < i as f32) as i32
}

#[cfg(test)]
mod tests {
    /// The vectorised row splat adds exactly what the per-channel scalar products and sums give,
    /// zero weights included (they leave the sums unchanged).
    #[test]
    fn row_splat_equals_the_scalar_sums_bit_for_bit() {
        let v = [0.37f32, -1.25e-3, 7.5e4, 1.0];
        let wx = [0.0f32, 0.13, 0.999, 1.7e-7, 0.5];
        let wy = 0.61f32;
        let mut row: Vec<f32> = (0..25).map(|i| (i as f32 * 0.731).sin() * 3.0).collect();
        let mut expect = row.clone();
        for (k, &w0) in wx.iter().enumerate() {
            let w = w0 * wy;
            for c in 0..4 {
                expect[5 * k + c] += v[c] * w;
            }
            expect[5 * k + 4] += w;
        }
        super::splat_row5(&mut row, &wx, wy, v);
        assert_eq!(row.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), expect.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
    }

    /// The 4 x 4 splat adds what four row splats add (rows of zero weight untouched), bit for bit,
    /// and nothing outside its four rows of four pixels.
    #[test]
    fn four_by_four_splat_equals_four_row_splats_bit_for_bit() {
        let v = [0.37f32, -1.25e-3, 7.5e4, 1.0];
        let wx = [0.0f32, 0.13, 0.999, 1.7e-7];
        let wy = [0.61f32, 0.0, 2.5e-3, 0.999];
        let stride = 7 * 5;
        let data: Vec<f32> = (0..4 * stride).map(|i| (i as f32 * 0.731).sin() * 3.0).collect();
        let mut expect = data.clone();
        for (j, &w) in wy.iter().enumerate() {
            if w != 0.0 {
                super::splat_row5(&mut expect[j * stride..j * stride + 20], &wx, w, v);
            }
        }
        let mut got = data.clone();
        super::splat_4x4(&mut got, stride, wx, wy, v);
        assert_eq!(got.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), expect.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        // Rows 1 (zero weight) and beyond column 4 unchanged.
        assert!(got[stride..2 * stride].iter().zip(&data[stride..2 * stride]).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(got[20..stride].iter().zip(&data[20..stride]).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
