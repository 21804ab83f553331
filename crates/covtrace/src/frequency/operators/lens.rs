//! Thin lens (§3.3.6.2).
use crate::frequency::covariance::{Covariance, U, V, X, Y};
use crate::frequency::linalg::{self, Mat5};

/// Primal matrix of the thin lens of focal length `f` followed by the travel `d` to the sensor, derived
/// as curvature then travel (TRAP 2): the lens bends a ray at height `δx` by `−δx/f`, so just after it
/// `l₁(δx, δθ) = l(δx, δθ + δx/f)` (`C = [[I, 0], [I/f, I]]`); the travel gives
/// `l'(r) = l₁(T_d r)` with `T_d = [[I, −dI], [0, I]]`, hence `A = C·T_d = [[I, −dI], [I/f, (1 − d/f) I]]`.
/// Eq. 4.29 prints `1 + d₁d₂` on the diagonal (dimensionally inconsistent; the authors' erratum gives
/// `1 − d/f`) and eq. 3.63 uses `f` as a power and the opposite travel sign; measured:
/// `lens_in_focus_point_has_no_angular_influence_on_sensor`.
pub fn thin_lens_matrix(focal_length: f64, lens_to_sensor: f64) -> Mat5 {
    let p = 1.0 / focal_length;
    let d = lens_to_sensor;
    let mut a = linalg::identity::<5>();
    for (s, w) in [(X, U), (Y, V)] {
        a[s][w] = -d;
        a[w][s] = p;
        a[w][w] = 1.0 - d * p;
    }
    a
}

/// Eq. 4.29 exactly as printed (`d1`: lens to sensor, `d2`: lens to the plane in focus), kept to test
/// the discrepancy; never used by the renderer.
pub fn lens_matrix_as_printed(d1: f64, d2: f64) -> Mat5 {
    let mut a = linalg::identity::<5>();
    for (s, w) in [(X, U), (Y, V)] {
        a[s][s] = 1.0 + d1 * d2;
        a[s][w] = d1;
        a[w][s] = d2;
    }
    a
}

impl Covariance {
    /// Thin lens then travel to the sensor, eq. 4.28 with the matrix derived in [`thin_lens_matrix`]
    /// (3.63–3.64 corrected). The frame is unchanged (optical axis along `z`).
    pub fn thin_lens(&mut self, focal_length: f64, lens_to_sensor: f64) {
        self.apply_primal(&thin_lens_matrix(focal_length, lens_to_sensor));
    }
}
