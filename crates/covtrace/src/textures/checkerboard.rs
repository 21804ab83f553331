//! `checkerboard`: two colors alternating on the unit squares of uv space. Parameters:
//! `color0` (0.4), `color1` (0.2), `to_uv` (transform of uv before the lookup).
use super::spectrum::{pull_back, LocalSpectrum};
use super::{Texture, UvTransform};
use crate::geometry::SurfaceInteraction;
use crate::math::Color;
use std::f64::consts::PI;

/// Highest harmonic (per axis, in cycles per unit of the checker's uv, whose period is 1) kept in the
/// checkerboard's spectrum. Hard edges have no finite spectral variance (`Σ k²|c_k|` diverges), so the
/// series is truncated, a modelling choice like `operators::window_variance`: harmonics 1, 3, 5, 7
/// resolve an edge to 1/14 of a period.
pub const CHECKERBOARD_MAX_HARMONIC: u32 = 7;

/// Covariance (cycles² per unit², per axis; the two axes are uncorrelated by symmetry) and contrast of
/// `mean + (Δ/2) s(u) s(v)`, `s` the ±1 square wave of period 1 with edges at 0 and ½, truncated at
/// [`CHECKERBOARD_MAX_HARMONIC`]. `s(u) = (4/π) Σ_{k odd} sin(2πku)/k`, so the amplitude at `(±k, ±l)` is
/// `(|Δ|/2)·4/(π²kl)` (k, l odd) and the DC amplitude `|mean|`.
pub fn checkerboard_spectrum(mean: f64, delta: f64) -> LocalSpectrum {
    let a = delta.abs() / 2.0;
    let (mut total, mut moment) = (mean.abs(), 0.0);
    for k in (1..=CHECKERBOARD_MAX_HARMONIC).step_by(2) {
        for l in (1..=CHECKERBOARD_MAX_HARMONIC).step_by(2) {
            // Four sign combinations (±k, ±l).
            let w = 4.0 * a * 4.0 / (PI * PI * (k * l) as f64);
            total += w;
            moment += w * (k * k) as f64;
        }
    }
    let v = if total > 0.0 { moment / total } else { 0.0 };
    // Contrast √2·rms/mean with rms = |Δ|/2 (the product of square waves is ±1).
    let contrast = if mean.abs() > 0.0 { 2f64.sqrt() * a / mean.abs() } else { 0.0 };
    LocalSpectrum { cov: [[v, 0.0], [0.0, v]], contrast }
}

#[derive(Debug)]
pub struct Checkerboard {
    pub color0: Color,
    pub color1: Color,
    pub to_uv: UvTransform,
}

impl Texture for Checkerboard {
    fn eval(&self, si: &SurfaceInteraction) -> Color {
        let uv = self.to_uv.apply(si.uv);
        let mx = uv.x - uv.x.floor() > 0.5;
        let my = uv.y - uv.y.floor() > 0.5;
        if mx == my {
            self.color0
        } else {
            self.color1
        }
    }
    fn mean(&self) -> Color {
        (self.color0 + self.color1) * 0.5
    }
    /// [`checkerboard_spectrum`] of the channel average, pulled back through `to_uv` (stationary: the
    /// same everywhere). None when both colors are equal.
    fn local_spectrum(&self, _si: &SurfaceInteraction) -> Option<LocalSpectrum> {
        let avg = |c: Color| ((c.r + c.g + c.b) / 3.0) as f64;
        let (c0, c1) = (avg(self.color0), avg(self.color1));
        if c0 == c1 {
            return None;
        }
        let l = checkerboard_spectrum((c0 + c1) / 2.0, c0 - c1);
        Some(LocalSpectrum { cov: pull_back(&l.cov, &self.to_uv.linear()), contrast: l.contrast })
    }
}
