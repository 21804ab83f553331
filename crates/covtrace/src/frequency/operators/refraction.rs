//! Refraction (§3.3.5): specular transmission with the critical-angle window, and rough transmission.
use super::brdf_spectra::BrdfSpectrum;
use super::window_variance;
use crate::frequency::covariance::{Covariance, U, V};
use crate::frequency::linalg;

impl Covariance {
    /// Specular transmission, eqs. 3.55–3.59 and 4.25–4.27, `Σ' = Sᵀ(Σ + Σ_W)S`, on the light field
    /// expressed on the interface after equator alignment with the refracted direction (`δθ` in the plane
    /// of incidence). `eta_i`, `eta_t`: indices of the incident and transmitted sides; `cos_i`, `cos_t`:
    /// cosines of the central incident and refracted directions with the normal (Snell holds for them).
    ///
    /// * In-plane (3.55/3.56): `δθ_t = δθ_i · η_i cos i / (η_t cos t)`, i.e. `l'(δθ) = l(δθ · η_t cos t /
    ///   (η_i cos i))`. Eqs. 4.26–4.27 put the window and the scale on the 4th coordinate (δφ), which is
    ///   the across-plane angle in the thesis's own alignment (3.3.4.3); covtrace applies them to δθ.
    /// * Across-plane (not in the thesis, which leaves δφ unchanged): the tangential component of
    ///   `η ω` is conserved, so `δφ_t = δφ_i · η_i/η_t`. Measured: `snell_scales_both_angles`.
    /// * Critical angle (3.58): when `η_i > η_t`, the window `δθ < θ_c − θ_i` (see [`window_variance`])
    ///   is added on δθ before the scale.
    pub fn refract_specular(&mut self, eta_i: f64, eta_t: f64, cos_i: f64, cos_t: f64) {
        let ci = cos_i.abs().max(1e-6);
        let ct = cos_t.abs().max(1e-6);
        if eta_i > eta_t {
            let theta_c = (eta_t / eta_i).min(1.0).asin();
            let theta_i = ci.min(1.0).acos();
            let mut w = linalg::zero::<5>();
            // Beyond θ_c (total internal reflection) the window is closed: the floor of window_variance.
            w[U][U] = window_variance((theta_c - theta_i).max(0.0));
            self.convolve(&w);
        }
        self.scale_axes(&[(U, eta_t * ct / (eta_i * ci)), (V, eta_t / eta_i)]);
    }

    /// Rough transmission, eqs. 3.60–3.61: after [`Covariance::refract_specular`], the product with the
    /// BTDF spectrum, exactly like [`Covariance::reflect`] ("rough refraction is done like the BRDF
    /// operator", §4.2.4.6). See [`BrdfSpectrum::microfacet_transmission`].
    pub fn refract_rough(&mut self, btdf: &BrdfSpectrum) {
        self.reflect(btdf);
    }
}
