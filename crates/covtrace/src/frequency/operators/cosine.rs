//! Cosine (foreshortening) term (§3.3.4.4).
use super::window_variance;
use crate::frequency::covariance::{Covariance, U, V};
use std::f64::consts::PI;

impl Covariance {
    /// Cosine term, eq. 4.22 `Σ' = Σ + Σ_B` (primal 3.41: product with `cos⁺(δθ + θ_in)`), to be applied
    /// after [`Covariance::align_equator`] towards the normal so that `δθ` is the in-plane angle (TRAP 7).
    ///
    /// `Σ_B` (not given in the thesis) is derived as follows. Away from the horizon
    /// `cos(θ_in + δθ) cos δφ = Re e^{i(θ_in+δθ)} · cos δφ`: its spectrum is a pair of Diracs at
    /// `±1/(2π)` cycles per radian on each angle, so each angle gets `1/(4π²)` whatever `θ_in` (measured:
    /// `cosine_product_adds_one_over_four_pi_squared`). The clamp at the horizon, at angular distance
    /// `π/2 − θ_in` in the plane of incidence, is a window (see [`window_variance`]), added on `δθ` only.
    pub fn cosine(&mut self, cos_theta_in: f64) {
        // Σ_B has only the two angular diagonal entries: added in place.
        let (uu, vv) = cosine_variances(cos_theta_in);
        self.m[U][U] += uu;
        self.m[V][V] += vv;
        self.bound();
    }
}

/// The diagonal of eq. 4.22's `Σ_B` on `(δθ, δφ)` (see [`Covariance::cosine`]).
#[inline]
pub(crate) fn cosine_variances(cos_theta_in: f64) -> (f64, f64) {
    let theta = cos_theta_in.abs().min(1.0).acos();
    let to_horizon = (0.5 * PI - theta).max(0.0);
    let base = 1.0 / (4.0 * PI * PI);
    (base + window_variance(to_horizon.tan().max(to_horizon)), base)
}
