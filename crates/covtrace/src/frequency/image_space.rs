//! Image-space use of the covariance (§5.1): conversion to sample units, pre-integration over lens and
//! shutter (eq. 5.3), sampling rate (5.6) and Gaussian reconstruction filters (5.7–5.8).
//!
//! Sample space: `s = (p_x, p_y, l_u, l_v, τ)` with `p` in pixels, `l` the lens position in units of the
//! aperture radius (the lens is the unit disk) and `τ` the time in units of the shutter interval (the
//! shutter is `[0, 1]`). A [`SampleSpace`] is the linear map `δr = C s` from sample units to the local
//! light-field coordinates of the covariance, so `Σ_s = Cᵀ Σ C` (the primal-map convention, TRAP 1/5/10):
//! `Σ_s` is in cycles² per pixel², per lens radius², per shutter².
use crate::frequency::covariance::{Covariance, T, U, V, X, Y};
use crate::frequency::linalg::{self, Mat2, Mat5};
use std::f64::consts::PI;

/// Spectral variance of the lens window: the unit disk has primal variance 1/4 per axis; covtrace uses
/// the Gaussian of equal variance (a hard window has no finite spectral variance): `1/(4π²/4) = 1/π²`.
pub const LENS_WINDOW_VARIANCE: f64 = 1.0 / (PI * PI);
/// Spectral variance of the shutter window: the box `[0, 1]` has primal variance 1/12, so `3/π²`.
pub const SHUTTER_WINDOW_VARIANCE: f64 = 3.0 / (PI * PI);
/// Samples per unit per standard deviation of spectrum in [`sampling_rate`]: replicas of a spectrum of
/// standard deviation σ spaced by the sampling rate `F` do not reach the DC term when `F ≥ 2σ` (§5.1.1.3).
pub const DEFAULT_SPREAD: f64 = 2.0;

/// Stored compactly (136 bytes instead of a 5×5 matrix's 200; a covariance buffer keeps one per pixel): the
/// positions and angles depend on the pixel and lens coordinates only, and the time on the shutter alone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleSpace {
    /// `(δx, δy, δθ, δφ) = block · (p_x, p_y, l_u, l_v)`.
    block: [[f64; 4]; 4],
    /// `δt = shutter · τ`.
    shutter: f64,
}

impl SampleSpace {
    /// From the map's matrix `c` (`δr = c · s`); `None` unless `c`'s time row and column are zero but for
    /// `c[T][4]` (a camera's sample space always is: time does not move the pixel's ray, pixels and lens do
    /// not change its time).
    pub fn from_matrix(c: Mat5) -> Option<SampleSpace> {
        if (0..4).any(|i| c[T][i] != 0.0 || c[i][4] != 0.0) {
            return None;
        }
        let mut block = [[0.0; 4]; 4];
        for (b, r) in block.iter_mut().zip(&c) {
            b.copy_from_slice(&r[..4]);
        }
        Some(SampleSpace { block, shutter: c[T][4] })
    }

    /// The map's 5×5 matrix `c`, `δr = c · s`.
    pub fn matrix(&self) -> Mat5 {
        let mut c = linalg::zero::<5>();
        for (r, b) in c.iter_mut().zip(&self.block) {
            r[..4].copy_from_slice(b);
        }
        c[T][4] = self.shutter;
        c
    }

    /// Thin-lens camera with the covariance expressed on the lens plane (frame `z` along the light's
    /// propagation into the camera, `x, y` on the lens). A ray at lens offset `δx` with direction `δθ`
    /// comes from the focus-plane point `δx − F δθ` (focus distance `F`), imaged at the pixel
    /// `p = f_px (δθ − δx/F)`; the lens coordinate is `l = δx/R`; `τ = δt/T`. Hence `δx = R l`,
    /// `δθ = p/f_px + (R/F) l`, `δt = T τ`. `pixels_per_tangent` is `f_px = (width/2)/tan(fov_x/2)`.
    /// `lens_radius = 0` is a pinhole (the lens axes then carry no frequency). Returns `None` for a
    /// non-positive focus distance or shutter time.
    pub fn thin_lens(pixels_per_tangent: [f64; 2], lens_radius: f64, focus_distance: f64, shutter: f64) -> Option<SampleSpace> {
        if !(focus_distance > 0.0) || !(shutter > 0.0) || !(pixels_per_tangent[0] > 0.0 && pixels_per_tangent[1] > 0.0) {
            return None;
        }
        let r = lens_radius.max(0.0);
        let mut c = linalg::zero::<5>();
        c[X][2] = r;
        c[Y][3] = r;
        c[U][0] = 1.0 / pixels_per_tangent[0];
        c[V][1] = 1.0 / pixels_per_tangent[1];
        c[U][2] = r / focus_distance;
        c[V][3] = r / focus_distance;
        c[T][4] = shutter;
        SampleSpace::from_matrix(c)
    }

    /// `Σ_s = Cᵀ Σ C`, the covariance per pixel, lens radius and shutter.
    pub fn to_samples(&self, cov: &Covariance) -> Mat5 {
        let mut m = linalg::congruence(&cov.m, &self.matrix());
        for row in m.iter_mut() {
            for v in row.iter_mut() {
                if !v.is_finite() {
                    *v = 0.0;
                }
            }
        }
        linalg::psd_clamp(&m)
    }
}

/// Eq. 5.3: covariance of the 2D image spectrum (cycles² per pixel²) after integrating over lens and
/// shutter: `[Σ_s + Σ_ws]` sliced to the pixel axes, with `Σ_ws = diag(0, 0, lens, lens, shutter)`.
pub fn image_covariance(sigma_s: &Mat5) -> Mat2 {
    image_covariance_with_windows(sigma_s, LENS_WINDOW_VARIANCE, SHUTTER_WINDOW_VARIANCE)
}

/// [`image_covariance`] with explicit window variances (e.g. a Gaussian shutter in tests).
pub fn image_covariance_with_windows(sigma_s: &Mat5, lens_var: f64, shutter_var: f64) -> Mat2 {
    let mut m = *sigma_s;
    m[2][2] += lens_var;
    m[3][3] += lens_var;
    m[4][4] += shutter_var;
    let c = Covariance { m, frame: crate::frequency::LocalFrame::from_z([0.0, 0.0, 1.0]) };
    c.slice([0, 1])
}

/// Eq. 5.6: samples per pixel (over the whole lens and shutter) `N = k^5 sqrt(det Σ_s)` when every
/// principal direction carries frequency. TRAP 5: `det Σ_s` is 0 as soon as one direction has none
/// (pinhole, static scene), yet the pixel × lens × shutter unit hypercube always needs one sample per
/// direction, so covtrace uses `N = Πᵢ max(1, k sqrt(λᵢ))` over the eigenvalues of `Σ_s` (equal to
/// `k^5 sqrt(det Σ_s)` when all `k sqrt(λᵢ) ≥ 1`). `k` is [`DEFAULT_SPREAD`] unless tuned.
pub fn sampling_rate(sigma_s: &Mat5, k: f64) -> f64 {
    let (l, _) = linalg::sym_eigen(sigma_s);
    l.iter().map(|&x| (k * x.max(0.0).sqrt()).max(1.0)).product()
}

/// Gaussian reconstruction filter of a pixel (eqs. 5.7–5.8), with its spectrum covariance equal to the
/// image covariance ("same spread as the signal").
///
/// TRAP 6: eq. 5.7 prints `h(p) = A e^{−π pᵀΣp}`. The spectrum of `e^{−π pᵀ M p}` is `∝ e^{−π Ωᵀ M⁻¹ Ω}`,
/// whose covariance is `M/(2π)`, so 5.7 gives a filter whose spectrum is `2π` times too narrow in
/// variance (the filter is `√(2π) ≈ 2.5` times too wide, matching the note in the authors' code that
/// predicted filters are too large). A spectrum of covariance Σ belongs to `e^{−2π² pᵀ Σ p}` (primal
/// covariance `(4π²Σ)⁻¹`). Measured: `filter_spectrum_matches_image_covariance`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaussianFilter {
    /// Spectrum covariance used (cycles² per pixel²), the image covariance floored by the largest radius.
    pub spectrum: Mat2,
    /// `2π² Σ`: `h(p) = exp(−pᵀ·quad·p)`.
    pub quad: Mat2,
}

impl GaussianFilter {
    /// Filter for the image covariance `sigma_img` (cycles² per pixel²). `max_std_px` bounds the filter's
    /// primal standard deviation (a flat region has Σ = 0 and would get an infinite filter): Σ is floored
    /// by `1/(4π² max_std_px²)` on the diagonal.
    pub fn new(sigma_img: &Mat2, max_std_px: f64) -> GaussianFilter {
        let floor = 1.0 / (4.0 * PI * PI * max_std_px.max(1e-3).powi(2));
        let mut s = linalg::psd_clamp(sigma_img);
        s[0][0] += floor;
        s[1][1] += floor;
        GaussianFilter { spectrum: s, quad: linalg::scale(&s, 2.0 * PI * PI) }
    }

    /// Unnormalised weight at pixel offset `p` (5.8 divides by the sum of weights).
    pub fn weight(&self, p: [f64; 2]) -> f64 {
        let q = self.quad;
        (-(p[0] * (q[0][0] * p[0] + q[0][1] * p[1]) + p[1] * (q[1][0] * p[0] + q[1][1] * p[1]))).exp()
    }

    /// Primal covariance of the filter in pixels², `(4π² Σ)⁻¹`.
    pub fn primal_covariance(&self) -> Mat2 {
        linalg::inverse(&linalg::scale(&self.spectrum, 4.0 * PI * PI)).unwrap_or([[0.0; 2]; 2])
    }

    /// Radius (pixels) beyond which the weight is below `e^{−k²/2}`: `k` standard deviations of the
    /// largest primal axis.
    pub fn radius(&self, k: f64) -> f64 {
        let (l, _) = linalg::sym_eigen(&self.primal_covariance());
        k * l[0].max(0.0).sqrt()
    }
}

/// Eq. 5.7 exactly as printed, `exp(−π pᵀ Σ p)`, kept to test the discrepancy.
pub fn filter_weight_as_printed(sigma_img: &Mat2, p: [f64; 2]) -> f64 {
    let s = sigma_img;
    (-PI * (p[0] * (s[0][0] * p[0] + s[0][1] * p[1]) + p[1] * (s[1][0] * p[0] + s[1][1] * p[1]))).exp()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frequency::LocalFrame;

    #[test]
    fn in_focus_point_has_no_lens_frequency_and_pinhole_needs_one_sample() {
        let frame = LocalFrame::from_z([0.0, 0.0, 1.0]);
        let f = 2.0;
        let ss = SampleSpace::thin_lens([500.0, 500.0], 0.05, f, 1.0).unwrap();
        // Point light at the focus distance, seen at the lens after travelling F.
        let mut c = Covariance::point_light(frame);
        c.travel(f);
        let s = ss.to_samples(&c);
        assert!(s[2][2] < 1e-9 * s[0][0], "lens frequency {} vs pixel {}", s[2][2], s[0][0]);
        // Out of focus (travel 1): the lens axis carries frequency.
        let mut c2 = Covariance::point_light(frame);
        c2.travel(1.0);
        let s2 = ss.to_samples(&c2);
        assert!(s2[2][2] > 1e-3 * s2[0][0]);
        // A constant light field needs one sample whatever the camera.
        assert_eq!(sampling_rate(&ss.to_samples(&Covariance::zero(frame)), DEFAULT_SPREAD), 1.0);
        assert!(SampleSpace::thin_lens([500.0, 500.0], 0.05, 0.0, 1.0).is_none());
    }

    #[test]
    fn the_compact_sample_space_keeps_its_matrix() {
        let ss = SampleSpace::thin_lens([500.0, 400.0], 0.05, 2.0, 0.5).unwrap();
        let mut c = ss.matrix();
        assert_eq!((c[U][0], c[V][1], c[X][2], c[V][3], c[T][4]), (1.0 / 500.0, 1.0 / 400.0, 0.05, 0.025, 0.5));
        assert_eq!(SampleSpace::from_matrix(c), Some(ss));
        assert_eq!(std::mem::size_of::<SampleSpace>(), 136);
        // A time that moves the ray (or a ray that moves the time) is not a camera's sample space.
        c[X][4] = 1.0;
        assert_eq!(SampleSpace::from_matrix(c), None);
        c[X][4] = 0.0;
        c[T][0] = 1.0;
        assert_eq!(SampleSpace::from_matrix(c), None);
    }

    #[test]
    fn sampling_rate_is_k_power_d_sqrt_det_when_all_dims_carry_frequency() {
        let m = linalg::diag([4.0, 9.0, 1.0, 16.0, 25.0]);
        let expect = 2f64.powi(5) * linalg::sym_det(&m).sqrt();
        assert!((sampling_rate(&m, 2.0) - expect).abs() < 1e-9 * expect);
        // With a Dirac dimension det = 0 but the rate stays bounded below by that dimension's 1 sample.
        let m0 = linalg::diag([4.0, 9.0, 0.0, 16.0, 25.0]);
        assert!((sampling_rate(&m0, 2.0) - expect / 2.0).abs() < 1e-9 * expect);
    }
}
