//! Participating media (§3.3.7): attenuation and scattering.
use super::brdf_spectra::BrdfSpectrum;
use crate::frequency::covariance::{Covariance, U, V, X};
use crate::frequency::linalg::{self, Mat2};

/// Below this |sin α| (scattering angle α), scattering is treated as planar (forward/backward, 3.74).
pub const PLANAR_SCATTERING_SIN: f64 = 0.05;

impl Covariance {
    /// Attenuation in a homogeneous medium, eqs. 3.68–3.69: a constant factor `e^{−σd}` on the
    /// spectrum, which the normalised covariance does not see (§4.2.4.8). Returns the transmittance so
    /// the caller can weight the path (property 5).
    pub fn attenuate_homogeneous(&self, sigma_t: f64, distance: f64) -> f64 {
        (-sigma_t * distance).exp()
    }

    /// Attenuation in a heterogeneous medium, eqs. 3.70–3.71 (§4.2.4.8: "use the occlusion formula"):
    /// over a segment of length `distance` the mask is `e^{−∫σ} ≈ e^{−σ̄ d}(1 − d σ̃(δx))`, with
    /// `σ̃ = amplitude · τ(δx)` the fluctuation of the extinction across the ray, `τ` a unit texture of
    /// spectrum covariance `sigma_tau` (e.g. from the density grid's local Hessian or a cosine model).
    /// Like a texture of relative amplitude `a = d·amplitude`, the spectrum is a mixture with weight
    /// `a/(1+a)` (property 4): `Σ'_xy = Σ_xy + a/(1+a) Σ_τ`. Returns the mean transmittance.
    pub fn attenuate_heterogeneous(&mut self, mean_sigma_t: f64, amplitude: f64, sigma_tau: &Mat2, distance: f64) -> f64 {
        let a = (distance * amplitude).abs();
        let w = a / (1.0 + a);
        self.texture(&[[w * sigma_tau[0][0], w * sigma_tau[0][1]], [w * sigma_tau[1][0], w * sigma_tau[1][1]]]);
        (-mean_sigma_t * distance).exp()
    }

    /// Scattering with a Henyey–Greenstein phase function, eqs. 4.30–4.31 (B.2 corrected, see
    /// [`BrdfSpectrum::henyey_greenstein`]); see [`Covariance::scatter`].
    pub fn scatter_henyey_greenstein(&mut self, g: f64, sin_alpha: f64) {
        self.scatter(BrdfSpectrum::henyey_greenstein(g), sin_alpha);
    }

    /// Scattering by a phase function whose spectrum (as a function of the scattering angle) has
    /// variance `phase_var`, eqs. 3.72–3.77, after equator alignment with the outgoing direction.
    /// `sin_alpha` is the sine of the scattering angle.
    /// * planar (|sin α| < [`PLANAR_SCATTERING_SIN`], 3.74–3.75): product with the phase spectrum on both
    ///   angles (the lobe is isotropic about the incident direction there);
    /// * non-planar (3.76–3.77): the outgoing ray crosses the beam obliquely and integrates it along its
    ///   depth, so the outgoing light field no longer varies along the in-plane position: `l̂(0, Ω_y, …)`,
    ///   i.e. the product with a Dirac on `Ω_x` (the slice of the input at `Ω_x = 0`), then the phase
    ///   product on the in-plane angle only (its across-plane curvature vanishes to first order).
    ///   Measured: `oblique_scattering_integrates_the_beam`.
    pub fn scatter(&mut self, phase_var: f64, sin_alpha: f64) {
        let c = phase_var;
        if sin_alpha.abs() < PLANAR_SCATTERING_SIN {
            self.product_with_spectrum([U, V], &[[c, 0.0], [0.0, c]]);
        } else {
            self.product_with_spectrum([X], &linalg::zero::<1>());
            self.product_with_spectrum([U], &[[c]]);
        }
    }
}
