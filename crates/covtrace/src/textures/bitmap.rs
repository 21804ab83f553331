//! `bitmap`: an image file (PNG, JPEG, BMP, EXR) looked up by uv, v = 0 at the image's top
//! row as in Mitsuba 3. Parameters: `filename`, `filter_type` (bilinear | nearest),
//! `wrap_mode` (repeat | mirror | clamp), `raw` (false: 8-bit images are sRGB-decoded),
//! `to_uv`.
use super::spectrum::{box_response, footprint_window, parallel_map, pull_back, pyramid_lookup, tent_response, LocalSpectrum, SpectrumPyramid, TileSpectra, LEVEL_TILES};
use super::{Texture, UvTransform};
use crate::geometry::SurfaceInteraction;
use crate::math::{rgb, Color, Vec2};
use std::sync::OnceLock;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterType {
    Bilinear,
    Nearest,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WrapMode {
    Repeat,
    Mirror,
    Clamp,
}

/// How the texels were stored: integers of `bits` bits scaled to [0, 1] (PNG, JPEG, BMP), `srgb`-decoded
/// or raw. Rounding to the step `Δ = 1/(2^bits − 1)` adds white noise of variance `Δ²/12` per stored value,
/// which the texture's spectrum removes (a flat floor in the power spectrum dominates its second moment
/// wherever the signal is weak).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Quantisation {
    pub bits: u32,
    pub srgb: bool,
}

impl Quantisation {
    /// Variance of the rounding error of one stored value, in the linear value `lin` it decodes to
    /// (through the slope of the sRGB decoding at the encoded value when `srgb`).
    pub fn variance(&self, lin: f32) -> f64 {
        let step = 1.0 / ((1u64 << self.bits) - 1) as f64;
        let slope = if self.srgb {
            let e = crate::math::color::linear_to_srgb(lin) as f64;
            if e <= 0.04045 {
                1.0 / 12.92
            } else {
                2.4 / 1.055 * ((e + 0.055) / 1.055).powf(1.4)
            }
        } else {
            1.0
        };
        slope * slope * step * step / 12.0
    }

    /// Variance of the error of the channel average `(r + g + b)/3` of a texel: equal stored channels
    /// (grey images, grey content) were rounded identically, otherwise the three roundings are independent.
    pub fn average_variance(&self, c: Color) -> f64 {
        Self::average_of(c, |v| self.variance(v))
    }

    /// [`Quantisation::average_variance`] from the per-value variance `var` (e.g. tabulated).
    #[inline]
    fn average_of(c: Color, var: impl Fn(f32) -> f64) -> f64 {
        if c.r == c.g && c.g == c.b {
            var(c.r)
        } else {
            (var(c.r) + var(c.g) + var(c.b)) / 9.0
        }
    }

    /// [`Quantisation::variance`] of each distinct value of `values`, as a sorted table (integer data has
    /// at most 2^bits distinct values, so the sRGB slope is evaluated once per value, not per texel).
    fn variance_table(&self, values: impl Iterator<Item = f32>) -> (Vec<u32>, Vec<f64>) {
        let mut bits: Vec<u32> = values.map(f32::to_bits).collect();
        bits.sort_unstable();
        bits.dedup();
        let var = bits.iter().map(|&b| self.variance(f32::from_bits(b))).collect();
        (bits, var)
    }

    /// The bit depth of decoded integer data: 8 or 16 when every value is exactly `k/255` or `k/65535`
    /// (as the PNG/JPEG/BMP decoders produce, before sRGB decoding), None for float data (EXR).
    pub fn detect(values: impl Iterator<Item = f32> + Clone) -> Option<u32> {
        [8u32, 16].into_iter().find(|&bits| {
            let m = ((1u64 << bits) - 1) as f32;
            values.clone().all(|v| (v * m).round() / m == v)
        })
    }
}

/// Texel storage. Images with at most 256 distinct channel values (every 8-bit image, sRGB-decoded or
/// raw) keep one byte per channel indexing a table of those values: the same `Color`s, bit for bit, in a
/// third of the memory (texture fetches are cache misses on large scenes).
#[derive(Debug)]
enum Texels {
    Rgb(Vec<Color>),
    Palette { codes: Vec<[u8; 4]>, values: Box<[f32; 256]> },
}

impl Texels {
    fn new(texels: Vec<Color>) -> Texels {
        match Self::palette(&texels) {
            Some((codes, values)) => Texels::Palette { codes, values },
            None => Texels::Rgb(texels),
        }
    }

    /// Codes and table when the channels take at most 256 distinct values (by bits), else None.
    fn palette(texels: &[Color]) -> Option<(Vec<[u8; 4]>, Box<[f32; 256]>)> {
        // Open addressing on the value's bits: 1024 slots for at most 256 keys.
        const SLOTS: usize = 1024;
        let mut keys = vec![u32::MAX; SLOTS];
        let mut code_of = vec![0u8; SLOTS];
        let mut values = Box::new([0.0f32; 256]);
        let mut used = 0usize;
        let mut code = |v: f32| -> Option<u8> {
            let b = v.to_bits();
            // u32::MAX (a NaN pattern) marks free slots: such a texel keeps the plain storage.
            if b == u32::MAX {
                return None;
            }
            let mut h = (b.wrapping_mul(0x9E37_79B1) >> 22) as usize;
            loop {
                if keys[h] == b {
                    return Some(code_of[h]);
                }
                if keys[h] == u32::MAX {
                    if used == 256 {
                        return None;
                    }
                    keys[h] = b;
                    code_of[h] = used as u8;
                    values[used] = v;
                    used += 1;
                    return Some(code_of[h]);
                }
                h = (h + 1) % SLOTS;
            }
        };
        let mut codes = Vec::with_capacity(texels.len());
        for c in texels {
            codes.push([code(c.r)?, code(c.g)?, code(c.b)?, 0]);
        }
        Some((codes, values))
    }

    fn len(&self) -> usize {
        match self {
            Texels::Rgb(t) => t.len(),
            Texels::Palette { codes, .. } => codes.len(),
        }
    }

    #[inline(always)]
    fn get(&self, i: usize) -> Color {
        match self {
            Texels::Rgb(t) => t[i],
            Texels::Palette { codes, values } => {
                let c = codes[i];
                rgb(values[c[0] as usize], values[c[1] as usize], values[c[2] as usize])
            }
        }
    }
}

#[derive(Debug)]
pub struct Bitmap {
    pub width: u32,
    pub height: u32,
    /// Linear RGB texels, rows top to bottom.
    texels: Texels,
    pub filter: FilterType,
    pub wrap: WrapMode,
    pub to_uv: UvTransform,
    /// Source integer storage (None: float data, no quantisation noise).
    pub quantisation: Option<Quantisation>,
    mean: Color,
    /// Per-tile spectra of the channel average at each level of `spectrum::LEVEL_TILES`, each computed when a
    /// lookup first reads it (a film whose footprints all fall in one or two levels never builds the others).
    levels: [OnceLock<TileSpectra>; LEVEL_TILES.len()],
    widest: OnceLock<TileSpectra>,
    /// Per texel (rows top to bottom): the channel average and its quantisation noise variance, what every
    /// table build reads, evaluated once for all of them.
    signal: OnceLock<Vec<(f64, f64)>>,
}

impl Bitmap {
    pub fn new(width: u32, height: u32, texels: Vec<Color>, filter: FilterType, wrap: WrapMode, to_uv: UvTransform) -> Bitmap {
        let mut sum = [0.0f64; 3];
        for t in &texels {
            for c in 0..3 {
                sum[c] += t[c] as f64;
            }
        }
        let n = texels.len().max(1) as f64;
        let mean = rgb((sum[0] / n) as f32, (sum[1] / n) as f32, (sum[2] / n) as f32);
        let texels = Texels::new(texels);
        Bitmap { width, height, texels, filter, wrap, to_uv, quantisation: None, mean, levels: Default::default(), widest: OnceLock::new(), signal: OnceLock::new() }
    }

    /// Every texel, rows top to bottom.
    pub fn texels(&self) -> impl Iterator<Item = Color> + '_ {
        (0..self.texels.len()).map(|i| self.texels.get(i))
    }

    /// Marks the texels as decoded from integer storage (see [`Quantisation`]).
    pub fn with_quantisation(mut self, q: Option<Quantisation>) -> Bitmap {
        self.quantisation = q;
        self.levels = Default::default();
        self.widest = OnceLock::new();
        self.signal = OnceLock::new();
        self
    }

    #[inline(always)]
    fn wrap_index(&self, i: i64, n: u32) -> usize {
        let n = n as i64;
        // Inside the image every mode is the identity (and needs no division).
        if (i as u64) < n as u64 {
            return i as usize;
        }
        let j = match self.wrap {
            WrapMode::Repeat => i.rem_euclid(n),
            WrapMode::Clamp => i.clamp(0, n - 1),
            WrapMode::Mirror => {
                let p = i.rem_euclid(2 * n);
                if p < n {
                    p
                } else {
                    2 * n - 1 - p
                }
            }
        };
        j as usize
    }

    #[inline(always)]
    fn texel(&self, x: i64, y: i64) -> Color {
        let xi = self.wrap_index(x, self.width);
        let yi = self.wrap_index(y, self.height);
        self.texels.get(yi * self.width as usize + xi)
    }

    /// The per-tile spectra (`spectrum::TILE` texels per tile, cycles² per texel²) of the channel average. Built on
    /// its own: lookups without a footprint never pay for the pyramid's finer levels.
    pub fn tile_spectra(&self) -> &TileSpectra {
        self.widest.get_or_init(|| {
            self.compute_spectra(|w, h, wrap, texel, noise, transfer| {
                TileSpectra::compute_with_noise(w, h, wrap, wrap, texel, noise, transfer)
            })
        })
    }

    /// Level `k` of the per-tile spectra of the channel average (window of `spectrum::LEVEL_TILES[k]`), as
    /// `SpectrumPyramid::compute_with_noise` builds it, computed on first use.
    pub fn spectrum_level(&self, k: usize) -> &TileSpectra {
        self.levels[k].get_or_init(|| {
            self.compute_spectra(|w, h, wrap, texel, noise, transfer| {
                SpectrumPyramid::compute_level(k, w, h, wrap, wrap, texel, noise, transfer)
            })
        })
    }

    /// Whether level `k` has been built (tests).
    pub fn has_spectrum_level(&self, k: usize) -> bool {
        self.levels[k].get().is_some()
    }

    /// Every level at once, as one [`SpectrumPyramid`] (the same tables; e.g. to compare with a lazy lookup).
    pub fn spectrum_pyramid(&self) -> SpectrumPyramid {
        self.compute_spectra(|w, h, wrap, texel, noise, transfer| SpectrumPyramid::compute_with_noise(w, h, wrap, wrap, texel, noise, transfer))
    }

    /// Calls `build` with this texture's size, wrap, channel-average texel, quantisation noise and filter response.
    fn compute_spectra<T>(
        &self,
        build: impl FnOnce(usize, usize, bool, &(dyn Fn(i64, i64) -> f64 + Sync), &(dyn Fn(i64, i64) -> f64 + Sync), fn(f64) -> f64) -> T,
    ) -> T {
        let wrap = self.wrap == WrapMode::Repeat;
        let signal = self.signal.get_or_init(|| {
            let table = self.quantisation.map(|q| (q, q.variance_table(self.texels().flat_map(|c| [c.r, c.g, c.b]))));
            parallel_map(self.texels.len(), 4096, || (), |_, i| {
                let c = self.texels.get(i);
                let noise = match &table {
                    None => 0.0,
                    // Every texel value is in the table (the fallback only keeps the function total).
                    Some((q, (bits, var))) => Quantisation::average_of(c, |v| {
                        bits.binary_search(&v.to_bits()).map_or_else(|_| q.variance(v), |i| var[i])
                    }),
                };
                (((c.r + c.g + c.b) / 3.0) as f64, noise)
            })
        });
        let at = |x, y| signal[self.wrap_index(y, self.height) * self.width as usize + self.wrap_index(x, self.width)];
        let texel = |x, y| at(x, y).0;
        let noise = |x, y| at(x, y).1;
        let (w, h) = (self.width as usize, self.height as usize);
        let transfer: fn(f64) -> f64 = match self.filter {
            FilterType::Bilinear => tent_response,
            FilterType::Nearest => box_response,
        };
        build(w, h, wrap, &texel, &noise, transfer)
    }

    /// Lookup at texture coordinates (after `to_uv`).
    pub fn lookup(&self, uv: Vec2) -> Color {
        let x = uv.x * self.width as f32;
        let y = uv.y * self.height as f32;
        if !(x.is_finite() && y.is_finite()) {
            return Color::BLACK;
        }
        match self.filter {
            FilterType::Nearest => self.texel(x.floor() as i64, y.floor() as i64),
            FilterType::Bilinear => {
                let (x, y) = (x - 0.5, y - 0.5);
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = (x - x0, y - y0);
                // `as` saturates beyond ±2⁶³ texels (far coordinates): the neighbour saturates too.
                let (x0, y0) = (x0 as i64, y0 as i64);
                let (xa, xb) = (self.wrap_index(x0, self.width), self.wrap_index(x0.saturating_add(1), self.width));
                let w = self.width as usize;
                let (ra, rb) = (self.wrap_index(y0, self.height) * w, self.wrap_index(y0.saturating_add(1), self.height) * w);
                let t = &self.texels;
                let a = t.get(ra + xa) * (1.0 - fx) + t.get(ra + xb) * fx;
                let b = t.get(rb + xa) * (1.0 - fx) + t.get(rb + xb) * fx;
                a * (1.0 - fy) + b * fy
            }
        }
    }
}

impl Bitmap {
    /// `(∂/∂u, ∂/∂v)` of the luminance of `lookup` at texture coordinates (after `to_uv`): the
    /// slope of the bilinear interpolant in the cell around `uv`; zero for nearest lookups.
    pub fn lookup_luminance_grad(&self, uv: Vec2) -> Vec2 {
        let (w, h) = (self.width as f32, self.height as f32);
        let (x, y) = (uv.x * w - 0.5, uv.y * h - 0.5);
        if self.filter == FilterType::Nearest || !(x.is_finite() && y.is_finite()) {
            return Vec2::default();
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let l = |dx: i64, dy: i64| self.texel(x0.saturating_add(dx), y0.saturating_add(dy)).luminance();
        let (l00, l10, l01, l11) = (l(0, 0), l(1, 0), l(0, 1), l(1, 1));
        let dx = (1.0 - fy) * (l10 - l00) + fy * (l11 - l01);
        let dy = (1.0 - fx) * (l01 - l00) + fx * (l11 - l10);
        Vec2 { x: dx * w, y: dy * h }
    }
}

impl Texture for Bitmap {
    fn eval(&self, si: &SurfaceInteraction) -> Color {
        self.lookup(self.to_uv.apply(si.uv))
    }
    fn eval_1_grad(&self, si: &SurfaceInteraction) -> Vec2 {
        // Chain rule through the affine to_uv: ∂/∂u = A₀₀ g_x + A₁₀ g_y, ∂/∂v = A₀₁ g_x + A₁₁ g_y.
        let g = self.lookup_luminance_grad(self.to_uv.apply(si.uv));
        let a = &self.to_uv.0;
        Vec2 { x: a[0][0] * g.x + a[1][0] * g.y, y: a[0][1] * g.x + a[1][1] * g.y }
    }
    fn mean(&self) -> Color {
        self.mean
    }
    fn resolution(&self) -> [u32; 2] {
        [self.width, self.height]
    }
    /// The windowed-FFT spectrum of the tiles around the texel (bilinear between tile centres), from
    /// cycles² per texel² to per uv unit² through the resolution and `to_uv` (`Σ_uv = Aᵀ Σ_texel A`,
    /// `A = diag(W, H)·M`), within the texel Nyquist band and seen through the filter's response (sinc² for
    /// bilinear, sinc for nearest); the filter's replicas above the band are left out. Through the window of
    /// [`spectrum::FOOTPRINT_WINDOW`](super::spectrum::FOOTPRINT_WINDOW) pixel footprints where
    /// `si.footprint` is known, else the widest (`spectrum::TILE`). None for a single texel.
    fn local_spectrum(&self, si: &SurfaceInteraction) -> Option<LocalSpectrum> {
        if self.width * self.height <= 1 {
            return None;
        }
        let uv = self.to_uv.apply(si.uv);
        let m = self.to_uv.linear();
        let det = (m[0][0] * m[1][1] - m[0][1] * m[1][0]).abs();
        let sigma = footprint_window(si, self.width as f64 * self.height as f64 * det);
        let (x, y) = (uv.x as f64 * self.width as f64, uv.y as f64 * self.height as f64);
        let l = match sigma {
            Some(sigma) => pyramid_lookup(x, y, sigma, |k| self.spectrum_level(k)),
            None => self.tile_spectra().lookup(x, y),
        };
        let (w, h) = (self.width as f64, self.height as f64);
        let a = [[w * m[0][0], w * m[0][1]], [h * m[1][0], h * m[1][1]]];
        Some(LocalSpectrum { cov: pull_back(&l.cov, &a), contrast: l.contrast })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    fn tex(filter: FilterType, wrap: WrapMode) -> Bitmap {
        // 2x2: top row black, white; bottom row red, green.
        let t = vec![Color::BLACK, Color::WHITE, rgb(1.0, 0.0, 0.0), rgb(0.0, 1.0, 0.0)];
        Bitmap::new(2, 2, t, filter, wrap, UvTransform::IDENTITY)
    }
    #[test]
    fn nearest_lookup_has_v_zero_at_the_top_row() {
        let b = tex(FilterType::Nearest, WrapMode::Repeat);
        assert_eq!(b.lookup(Vec2 { x: 0.25, y: 0.25 }), Color::BLACK);
        assert_eq!(b.lookup(Vec2 { x: 0.75, y: 0.25 }), Color::WHITE);
        assert_eq!(b.lookup(Vec2 { x: 0.25, y: 0.75 }), rgb(1.0, 0.0, 0.0));
        assert_eq!(b.lookup(Vec2 { x: 1.25, y: -0.25 }), rgb(1.0, 0.0, 0.0), "repeat wraps both ways");
    }
    #[test]
    fn bilinear_interpolates_between_texel_centres() {
        let b = tex(FilterType::Bilinear, WrapMode::Clamp);
        // Half way between the two top texel centres.
        let c = b.lookup(Vec2 { x: 0.5, y: 0.25 });
        assert!((c.r - 0.5).abs() < 1e-6 && (c.g - 0.5).abs() < 1e-6);
        // At a texel centre the value is exact.
        assert_eq!(b.lookup(Vec2 { x: 0.75, y: 0.75 }), rgb(0.0, 1.0, 0.0));
        // Clamp: beyond the edge stays at the edge texel.
        assert_eq!(b.lookup(Vec2 { x: -3.0, y: 0.25 }), Color::BLACK);
    }
    #[test]
    fn scalar_value_and_gradient_match_mitsuba() {
        // 16×16 heights 0.02·column + 0.01·row: Mitsuba 3.9.1 gives eval_1 = 0.2298 and
        // eval_1_grad = (0.32, 0.16) at uv (0.53, 0.47) (bilinear, clamp).
        let t: Vec<Color> = (0..256).map(|i| Color::splat(0.02 * (i % 16) as f32 + 0.01 * (i / 16) as f32)).collect();
        let b = Bitmap::new(16, 16, t, FilterType::Bilinear, WrapMode::Clamp, UvTransform::IDENTITY);
        let si = SurfaceInteraction::at_point(crate::math::Vec3::ZERO, crate::math::Vec3::Z, Vec2 { x: 0.53, y: 0.47 }, 0.0, 0);
        assert!((b.eval_1(&si) - 0.2298).abs() < 1e-5);
        let g = b.eval_1_grad(&si);
        assert!((g.x - 0.32).abs() < 1e-4 && (g.y - 0.16).abs() < 1e-4, "{g:?}");
        // RGB read as a scalar: luminance (Mitsuba: 0.5365823 for (0.2, 0.6, 0.9)).
        let c = Bitmap::new(1, 1, vec![rgb(0.2, 0.6, 0.9)], FilterType::Bilinear, WrapMode::Repeat, UvTransform::IDENTITY);
        assert!((c.eval_1(&si) - 0.5365823).abs() < 1e-6);
        // Through a to_uv scale of 2 in u the u slope doubles.
        let t: Vec<Color> = (0..256).map(|i| Color::splat(0.02 * (i % 16) as f32 + 0.01 * (i / 16) as f32)).collect();
        let s2 = Bitmap::new(16, 16, t, FilterType::Bilinear, WrapMode::Clamp, UvTransform([[2.0, 0.0, 0.0], [0.0, 1.0, 0.0]]));
        let si = SurfaceInteraction::at_point(crate::math::Vec3::ZERO, crate::math::Vec3::Z, Vec2 { x: 0.26, y: 0.47 }, 0.0, 0);
        let g = s2.eval_1_grad(&si);
        assert!((g.x - 0.64).abs() < 1e-4 && (g.y - 0.16).abs() < 1e-4, "{g:?}");
    }
    #[test]
    fn level_tables_equal_the_tables_of_the_pointwise_signal() {
        // The per-texel signal (channel average, quantisation noise through the variance table), read with the
        // wrap mode, against closures evaluating `Quantisation::variance` per texel from the raw colours: the same
        // tiles bit for bit, for coloured sRGB 8-bit texels of a non-square image, clamped and repeated.
        let (w, h) = (37u32, 22u32);
        let t: Vec<Color> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let c = |k: u32| crate::math::color::srgb_to_linear(((x * 7 + y * 13 + k * 40) % 256) as f32 / 255.0);
                rgb(c(0), c(1), if (x + y) % 3 == 0 { c(0) } else { c(2) })
            })
            .collect();
        let q = Quantisation { bits: 8, srgb: true };
        for wrap in [WrapMode::Clamp, WrapMode::Repeat] {
            let b = Bitmap::new(w, h, t.clone(), FilterType::Bilinear, wrap, UvTransform::IDENTITY).with_quantisation(Some(q));
            let at = |x: i64, y: i64| match wrap {
                WrapMode::Repeat => t[(y.rem_euclid(h as i64) * w as i64 + x.rem_euclid(w as i64)) as usize],
                _ => t[(y.clamp(0, h as i64 - 1) * w as i64 + x.clamp(0, w as i64 - 1)) as usize],
            };
            let texel = |x, y| {
                let c = at(x, y);
                ((c.r + c.g + c.b) / 3.0) as f64
            };
            let noise = |x, y| Quantisation::average_of(at(x, y), |v| q.variance(v));
            let repeat = wrap == WrapMode::Repeat;
            for k in 0..LEVEL_TILES.len() {
                let direct = SpectrumPyramid::compute_level(k, w as usize, h as usize, repeat, repeat, texel, noise, tent_response);
                assert_eq!(b.spectrum_level(k).tiles, direct.tiles, "{wrap:?}, level {k}");
            }
        }
    }

    #[test]
    fn lazy_spectrum_levels_equal_the_whole_pyramid() {
        // An 8-bit texture (quantisation floor on) with structure at several scales: each lookup reads the same
        // values, bit for bit, whether the levels are built on demand or all at once, and builds only the
        // levels it reads.
        let (w, h) = (48u32, 40u32);
        let t: Vec<Color> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                let v = 0.5 + 0.3 * (x * 0.7).sin() * (y * 0.2).cos() + if (x as u32 / 5 + y as u32 / 9) % 2 == 0 { 0.1 } else { -0.1 };
                Color::splat((v.clamp(0.0, 1.0) * 255.0).round() / 255.0)
            })
            .collect();
        assert_eq!(Quantisation::detect(t.iter().flat_map(|c| [c.r, c.g, c.b])), Some(8));
        let q = Some(Quantisation { bits: 8, srgb: false });
        let whole = Bitmap::new(w, h, t.clone(), FilterType::Bilinear, WrapMode::Repeat, UvTransform::IDENTITY).with_quantisation(q).spectrum_pyramid();
        let lazy = Bitmap::new(w, h, t, FilterType::Bilinear, WrapMode::Repeat, UvTransform::IDENTITY).with_quantisation(q);
        assert!((0..LEVEL_TILES.len()).all(|k| !lazy.has_spectrum_level(k)));
        pyramid_lookup(5.0, 5.0, 1.0, |k| lazy.spectrum_level(k));
        assert!(lazy.has_spectrum_level(0));
        assert!((1..LEVEL_TILES.len()).all(|k| !lazy.has_spectrum_level(k)));
        // σ = 3 texels lies between the levels of σ = 2 and 4.
        let l = pyramid_lookup(17.3, 9.8, 3.0, |k| lazy.spectrum_level(k));
        assert!(lazy.has_spectrum_level(1) && lazy.has_spectrum_level(2) && !lazy.has_spectrum_level(3));
        assert_eq!(l, whole.lookup(17.3, 9.8, 3.0));
        for (k, &(x, y)) in [(3.5, 2.25), (47.9, 39.9), (0.0, 20.0), (25.0, 1.0)].iter().enumerate() {
            for sigma in [0.7, 1.0, 1.4, 2.0, 2.8, 4.0, 5.5, 8.0, 13.0, f64::NAN] {
                assert_eq!(pyramid_lookup(x, y, sigma, |k| lazy.spectrum_level(k)), whole.lookup(x, y, sigma), "case {k}, sigma {sigma}");
            }
        }
        for k in 0..LEVEL_TILES.len() {
            assert_eq!(lazy.spectrum_level(k).tiles, whole.levels[k].tiles, "level {k}");
        }
    }

    #[test]
    fn eight_bit_texels_are_stored_as_codes_and_read_back_bit_for_bit() {
        // 300 texels of 8-bit sRGB-decoded values (at most 256 distinct) and of 900 distinct floats.
        let srgb = |k: u32| crate::math::color::srgb_to_linear(((k * 37 + 11) % 256) as f32 / 255.0);
        let eight: Vec<Color> = (0..300).map(|i| rgb(srgb(i), srgb(i + 1), srgb(3 * i))).collect();
        let floats: Vec<Color> = (0..300).map(|i| rgb(i as f32 * 0.1, i as f32 * 0.1 + 0.05, -(i as f32))).collect();
        for (texels, palette) in [(eight, true), (floats, false)] {
            let b = Bitmap::new(20, 15, texels.clone(), FilterType::Bilinear, WrapMode::Repeat, UvTransform::IDENTITY);
            assert_eq!(matches!(b.texels, Texels::Palette { .. }), palette);
            let back: Vec<Color> = b.texels().collect();
            let bits = |v: &[Color]| v.iter().flat_map(|c| [c.r.to_bits(), c.g.to_bits(), c.b.to_bits()]).collect::<Vec<_>>();
            assert_eq!(bits(&back), bits(&texels));
            // Bilinear lookups read the same four texels as from the plain list, with wrapping on all sides.
            for k in 0..200 {
                let uv = Vec2 { x: (k as f32 * 0.137) % 1.3 - 0.15, y: (k as f32 * 0.291) % 1.2 - 0.1 };
                let (x, y) = (uv.x * 20.0 - 0.5, uv.y * 15.0 - 0.5);
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = (x - x0, y - y0);
                let at = |i: i64, j: i64| texels[(j.rem_euclid(15) * 20 + i.rem_euclid(20)) as usize];
                let (i, j) = (x0 as i64, y0 as i64);
                let a = at(i, j) * (1.0 - fx) + at(i + 1, j) * fx;
                let c = at(i, j + 1) * (1.0 - fx) + at(i + 1, j + 1) * fx;
                let want = a * (1.0 - fy) + c * fy;
                assert_eq!(bits(&[b.lookup(uv)]), bits(&[want]), "uv {uv:?}");
            }
        }
    }
    #[test]
    fn far_coordinates_read_an_edge_texel_without_overflow() {
        // x = ±1e30 texels saturates the integer cell (the neighbour used to overflow); in f32 the fraction is 0.
        let texels = [Color::BLACK, Color::WHITE, rgb(1.0, 0.0, 0.0), rgb(0.0, 1.0, 0.0)];
        let clamped = tex(FilterType::Bilinear, WrapMode::Clamp);
        assert_eq!(clamped.lookup(Vec2 { x: 1e30, y: 0.25 }), Color::WHITE, "clamped to the right column of the top row");
        assert_eq!(clamped.lookup(Vec2 { x: -1e30, y: 0.25 }), Color::BLACK, "clamped to the left column");
        assert_eq!(clamped.lookup_luminance_grad(Vec2 { x: 1e30, y: 1e30 }), Vec2::default(), "flat beyond the corner");
        for filter in [FilterType::Bilinear, FilterType::Nearest] {
            for wrap in [WrapMode::Repeat, WrapMode::Mirror, WrapMode::Clamp] {
                let b = tex(filter, wrap);
                for uv in [Vec2 { x: 1e30, y: -1e30 }, Vec2 { x: -1e30, y: 1e30 }, Vec2 { x: f32::MAX, y: f32::MIN }] {
                    assert!(texels.contains(&b.lookup(uv)), "{filter:?} {wrap:?} {uv:?}: one texel");
                    let g = b.lookup_luminance_grad(uv);
                    assert!(g.x.is_finite() && g.y.is_finite());
                }
            }
        }
    }
    #[test]
    fn mirror_reflects_at_edges() {
        let b = tex(FilterType::Nearest, WrapMode::Mirror);
        assert_eq!(b.lookup(Vec2 { x: 1.25, y: 0.25 }), Color::WHITE, "just past the right edge mirrors back");
        assert_eq!(b.mean(), rgb(0.5, 0.5, 0.25));
    }
}
