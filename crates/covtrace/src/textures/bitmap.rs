//! `bitmap`: an image file (PNG, JPEG, BMP, EXR) looked up by uv, v = 0 at the image's top
//! row as in Mitsuba 3. Parameters: `filename`, `filter_type` (bilinear | nearest),
//! `wrap_mode` (repeat | mirror | clamp), `raw` (false: 8-bit images are sRGB-decoded),
//! `to_uv`.
use super::spectrum::{box_response, pull_back, tent_response, LocalSpectrum, TileSpectra};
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

#[derive(Debug)]
pub struct Bitmap {
    pub width: u32,
    pub height: u32,
    /// Linear RGB texels, rows top to bottom.
    pub texels: Vec<Color>,
    pub filter: FilterType,
    pub wrap: WrapMode,
    pub to_uv: UvTransform,
    mean: Color,
    /// Per-tile spectra of the channel average, computed on first use.
    spectra: OnceLock<TileSpectra>,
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
        Bitmap { width, height, texels, filter, wrap, to_uv, mean, spectra: OnceLock::new() }
    }

    #[inline]
    fn wrap_index(&self, i: i64, n: u32) -> usize {
        let n = n as i64;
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

    #[inline]
    fn texel(&self, x: i64, y: i64) -> Color {
        let xi = self.wrap_index(x, self.width);
        let yi = self.wrap_index(y, self.height);
        self.texels[yi * self.width as usize + xi]
    }

    /// The per-tile spectra (`spectrum::TILE` texels per tile, cycles² per texel²) of the channel average.
    pub fn tile_spectra(&self) -> &TileSpectra {
        self.spectra.get_or_init(|| {
            let wrap = self.wrap == WrapMode::Repeat;
            let texel = |x, y| {
                let c = self.texel(x, y);
                ((c.r + c.g + c.b) / 3.0) as f64
            };
            let (w, h) = (self.width as usize, self.height as usize);
            match self.filter {
                FilterType::Bilinear => TileSpectra::compute(w, h, wrap, wrap, texel, tent_response),
                FilterType::Nearest => TileSpectra::compute(w, h, wrap, wrap, texel, box_response),
            }
        })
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
                let (x0, y0) = (x0 as i64, y0 as i64);
                let a = self.texel(x0, y0) * (1.0 - fx) + self.texel(x0 + 1, y0) * fx;
                let b = self.texel(x0, y0 + 1) * (1.0 - fx) + self.texel(x0 + 1, y0 + 1) * fx;
                a * (1.0 - fy) + b * fy
            }
        }
    }
}

impl Texture for Bitmap {
    fn eval(&self, si: &SurfaceInteraction) -> Color {
        self.lookup(self.to_uv.apply(si.uv))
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
    /// bilinear, sinc for nearest); the filter's replicas above the band are left out. None for a single
    /// texel.
    fn local_spectrum(&self, si: &SurfaceInteraction) -> Option<LocalSpectrum> {
        if self.width * self.height <= 1 {
            return None;
        }
        let uv = self.to_uv.apply(si.uv);
        let l = self.tile_spectra().lookup(uv.x as f64 * self.width as f64, uv.y as f64 * self.height as f64);
        let m = self.to_uv.linear();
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
    fn mirror_reflects_at_edges() {
        let b = tex(FilterType::Nearest, WrapMode::Mirror);
        assert_eq!(b.lookup(Vec2 { x: 1.25, y: 0.25 }), Color::WHITE, "just past the right edge mirrors back");
        assert_eq!(b.mean(), rgb(0.5, 0.5, 0.25));
    }
}
