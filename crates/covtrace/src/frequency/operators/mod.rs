//! The operators of §3.3 as covariance operations (§4.2.4), one file per operator family. Each is a
//! method on [`Covariance`](super::Covariance) applied in light-to-sensor order (TRAP 9). Primal forms
//! are quoted in each doc comment; the matrix convention is `Σ' = Aᵀ Σ A` for `l'(δr) = l(A δr)`.
pub mod alignment;
pub mod brdf_spectra;
pub mod cosine;
pub mod curvature;
pub mod lens;
pub mod media;
pub mod motion;
pub mod occlusion;
pub mod projection;
pub mod reflection;
pub mod refraction;
pub mod rotation;
pub mod symmetry;
pub mod travel;

pub use brdf_spectra::BrdfSpectrum;
pub use motion::RigidMotion;

use std::f64::consts::PI;

/// Variance (cycles² per unit²) added by a hard window whose edge is at distance `half_width` from the
/// central ray. A hard edge has no finite spectral variance (its spectrum decays as 1/Ω), so covtrace
/// models it as the Gaussian window whose standard deviation is `half_width` (the 1σ region stays inside
/// the valid domain): `1/(4π² w²)`. `half_width` is floored at 1e-5 so the result stays finite; it is then
/// bounded by `MAX_VARIANCE` like every variance.
pub fn window_variance(half_width: f64) -> f64 {
    let w = half_width.abs().max(1e-5);
    1.0 / (4.0 * PI * PI * w * w)
}
