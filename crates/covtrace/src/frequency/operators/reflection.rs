//! Reflection: product of the spectrum with a BRDF spectrum (§3.3.4.5–3.3.4.6, eq. 4.23), textures
//! and varying roughness.
use super::brdf_spectra::BrdfSpectrum;
use crate::frequency::covariance::{Covariance, U, V, X, Y};
use crate::frequency::linalg::{self, Mat2};

impl Covariance {
    /// BRDF integration for Phong-parametrised lobes, eq. 4.23 / 3.46: `l̂' = l̂ · ρ̂` on the angles, so
    /// `Σ' = (Σ⁻¹ + Σ_ρ⁻¹)⁻¹` on `(δθ, δφ)`. Evaluated in the Woodbury form of
    /// [`Covariance::product_with_spectrum`], so a diffuse lobe (Σ_ρ = 0) removes all angular frequency
    /// (TRAP 3: eq. 4.23's pseudo-inverses taken literally, 0⁺ = 0, would keep it). Apply after
    /// curvature, symmetry, equator alignment with the outgoing direction and cosine (§3.3.4).
    pub fn reflect(&mut self, brdf: &BrdfSpectrum) {
        self.product_with_spectrum([U, V], &brdf.cov);
    }

    /// Half-angle BRDF integration, eq. 3.47 `l̂'(Ω_x, Ω_θ) = 2 l̂(Ω_x, −Ω_θ) ρ̂_h(2Ω_θ)`: the angles flip
    /// sign and the product uses the half-vector spectrum mapped to the outgoing angle
    /// ([`BrdfSpectrum::half_angle`], whose `1/4` is 3.47's `ρ̂(2Ω)`).
    pub fn reflect_half_angle(&mut self, half_vector_lobe: &BrdfSpectrum) {
        let mut a = linalg::identity::<5>();
        a[U][U] = -1.0;
        a[V][V] = -1.0;
        self.apply_primal(&a);
        self.product_with_spectrum([U, V], &half_vector_lobe.cov);
    }

    /// Texture, eqs. 3.48–3.49: product with a spatially varying albedo `t(δx)`, a convolution of the
    /// spectrum on the spatial axes: `Σ'_xy = Σ_xy + Σ_t`. `sigma_t` is the covariance (cycles² per unit²,
    /// surface frame) of the texture's normalised amplitude spectrum around the hit point, e.g.
    /// [`texture_cosine_covariance`].
    pub fn texture(&mut self, sigma_t: &Mat2) {
        let mut s = linalg::zero::<5>();
        s[X][X] = sigma_t[0][0];
        s[X][Y] = sigma_t[0][1];
        s[Y][X] = sigma_t[1][0];
        s[Y][Y] = sigma_t[1][1];
        self.convolve(&s);
    }

    /// Spatially varying roughness, eqs. 3.50–3.51, first-order model (derived): a Phong exponent
    /// `s(δx) = s₀ (1 + ε τ(δx))`, with `τ` a zero-mean unit texture of spectrum covariance `sigma_tau`,
    /// changes the lobe's peak value `(s+1)/(2π)` by the relative amount `a = ε s₀/(s₀+1)`; covtrace
    /// applies the mean lobe then the texture `τ` with the mixture weight `a/(1+a)` (property 4).
    /// The angular change of the lobe width is second order and neglected. Not validated by measurement.
    pub fn reflect_varying_roughness(&mut self, s0: f64, epsilon: f64, sigma_tau: &Mat2) {
        self.reflect(&BrdfSpectrum::phong(s0));
        let a = (epsilon * s0 / (s0 + 1.0)).abs();
        let w = a / (1.0 + a);
        self.texture(&[[w * sigma_tau[0][0], w * sigma_tau[0][1]], [w * sigma_tau[1][0], w * sigma_tau[1][1]]]);
    }
}

/// Covariance of the normalised amplitude spectrum of `1 + a·cos(2π f·δx)`: Diracs of weight 1 at 0 and
/// `|a|/2` at `±f`, so `Σ_t = |a|/(1+|a|) f fᵀ` (f in cycles per unit).
pub fn texture_cosine_covariance(a: f64, f: [f64; 2]) -> Mat2 {
    let w = a.abs() / (1.0 + a.abs());
    [[w * f[0] * f[0], w * f[0] * f[1]], [w * f[1] * f[0], w * f[1] * f[1]]]
}
