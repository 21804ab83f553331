//! Angular spectra of BRDFs, BTDFs and phase functions as 2×2 covariances in the equator-aligned frame
//! (`δθ` in the plane of the two central directions), appendix B and eq. 3.47.
use crate::frequency::covariance::MAX_VARIANCE;
use crate::frequency::linalg::Mat2;
use std::f64::consts::PI;

/// The covariance (cycles² per unit tangent²) of the amplitude spectrum of a BSDF lobe, as a function of
/// the outgoing angle for a fixed incoming one, in the equator-aligned frame. 0 is a Dirac spectrum
/// (a constant lobe: diffuse, all angular frequency removed), [`MAX_VARIANCE`] a Dirac lobe (mirror,
/// nothing removed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrdfSpectrum {
    pub cov: Mat2,
}

impl BrdfSpectrum {
    /// Lambertian: constant in angle, Dirac spectrum (TRAP 3).
    pub fn diffuse() -> BrdfSpectrum {
        BrdfSpectrum { cov: [[0.0; 2]; 2] }
    }

    /// Perfect mirror / dielectric interface: Dirac lobe, infinite spectrum (no filtering).
    pub fn specular() -> BrdfSpectrum {
        BrdfSpectrum { cov: [[MAX_VARIANCE, 0.0], [0.0, MAX_VARIANCE]] }
    }

    /// Phong lobe `(s+1)/(2π) cosˢ` about the reflected direction, B.5: `s/(4π²)` on each angle.
    /// Eq. 4.24 puts it on `δθ` only, after 3.40 drops `cos(δφ₁ − δφ₂)` as second order; raised to the
    /// power `s` that factor is `e^{−s δφ²/2}`, the same order as the `δθ` term, so covtrace applies it to
    /// both angles (measured: `phong_blur_filters_both_angles`).
    pub fn phong(s: f64) -> BrdfSpectrum {
        let v = (s.max(0.0) / (4.0 * PI * PI)).min(MAX_VARIANCE);
        BrdfSpectrum { cov: [[v, 0.0], [0.0, v]] }
    }

    /// Spectrum of a half-angle lobe (3.47) seen on the outgoing angle, given the covariance `half` of the
    /// lobe's spectrum in half-vector tangent coordinates. In the plane of incidence `δθ_h = δθ_o / 2`;
    /// across it `δφ_h = δφ_o / (2 cos θ_d)` (first order, `|ω_i + ω_o| = 2 cos θ_d`). The lobe on the
    /// outgoing angle is `ρ_h(A δω_o)` with `A = diag(1/2, 1/(2 cos θ_d))`, so `Σ = A Σ_h A` (the `1/4`
    /// is 3.47's `ρ̂(2Ω)`).
    pub fn half_angle(half: &Mat2, cos_theta_d: f64) -> BrdfSpectrum {
        let a = [0.5, 0.5 / cos_theta_d.abs().max(1e-4)];
        // Lobe g(A δω_o) with A = diag(a): Σ' = A Σ_h A.
        let mut cov = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                cov[i][j] = (a[i] * half[i][j] * a[j]).min(MAX_VARIANCE);
            }
        }
        BrdfSpectrum { cov }
    }

    /// Equivalent lobe of a Beckmann microfacet distribution with roughness `alpha` (derived, not in the
    /// thesis): `D ∝ exp(−tan²θ_h/α²)` is a Gaussian of variance `α²/2` per half-vector tangent
    /// coordinate, spectrum variance `1/(4π²·α²/2) = 1/(2π²α²)`, then mapped by [`Self::half_angle`].
    pub fn beckmann(alpha_u: f64, alpha_v: f64, cos_theta_d: f64) -> BrdfSpectrum {
        let h = |a: f64| 1.0 / (2.0 * PI * PI * a.max(1e-4).powi(2));
        BrdfSpectrum::half_angle(&[[h(alpha_u), 0.0], [0.0, h(alpha_v)]], cos_theta_d)
    }

    /// Equivalent lobe of a GGX (Trowbridge–Reitz) distribution (derived): matched by its Hessian at the
    /// peak (property 3), `D ∝ (1 + tan²θ_h/α²)⁻² ≈ exp(−2 tan²θ_h/α²)`, variance `α²/4`, spectrum
    /// variance `1/(π²α²)`. The heavy GGX tail is wider than this Gaussian, so the estimate is
    /// conservative (over-estimates frequency).
    pub fn ggx(alpha_u: f64, alpha_v: f64, cos_theta_d: f64) -> BrdfSpectrum {
        let h = |a: f64| 1.0 / (PI * PI * a.max(1e-4).powi(2));
        BrdfSpectrum::half_angle(&[[h(alpha_u), 0.0], [0.0, h(alpha_v)]], cos_theta_d)
    }

    /// Rough transmission (3.60–3.61) with a microfacet BTDF of half-vector spectrum covariance `half`
    /// (from [`Self::beckmann`]/[`Self::ggx`]'s inner formula with `cos_theta_d = 1`): for refraction the
    /// generalised half vector is `h ∝ −(η_i ω_i + η_o ω_o)` and an outgoing perturbation moves it by
    /// `η_o δω_o / |η_i ω_i + η_o ω_o|`; `scale = η_o / |η_i ω_i + η_o ω_o|` replaces the reflection's
    /// `1/2` on both angles (first order; across-plane foreshortening neglected).
    pub fn microfacet_transmission(alpha: f64, ggx: bool, scale: f64) -> BrdfSpectrum {
        let h = if ggx { 1.0 / (PI * PI * alpha.max(1e-4).powi(2)) } else { 1.0 / (2.0 * PI * PI * alpha.max(1e-4).powi(2)) };
        let v = (scale * scale * h).min(MAX_VARIANCE);
        BrdfSpectrum { cov: [[v, 0.0], [0.0, v]] }
    }

    /// Henyey–Greenstein phase function with asymmetry `g` (eq. 4.31 corrected, see below), on the
    /// in-plane angle; the across-plane angle gets the same value for (near) forward/backward scattering.
    ///
    /// B.2 differentiates correctly (`ρ''(0) = −3g(1+g)/(4π(1−g)⁴)`) but then forgets both the `1/(4π²)`
    /// of the Fourier moment and the normalisation by `∫ρ̂ = ρ(0) = (1+g)/(4π(1−g)²)` that B.1 uses for
    /// Phong. Normalised like B.1: `cov = −ρ''(0)/(4π² ρ(0)) = 3|g| / (4π² (1−|g|)²)`. Measured:
    /// `henyey_greenstein_covariance_matches_measured_not_printed`.
    pub fn henyey_greenstein(g: f64) -> f64 {
        let g = g.abs().min(0.999_999);
        (3.0 * g / (4.0 * PI * PI * (1.0 - g).powi(2))).min(MAX_VARIANCE)
    }

    /// Eq. 4.31 exactly as printed, kept to document (and test) the discrepancy.
    pub fn henyey_greenstein_as_printed(g: f64) -> f64 {
        let g = g.abs();
        3.0 / (4.0 * PI) * g * (1.0 + g) / (1.0 - g).powi(4)
    }
}
