//! Travel in free space (§3.3.1).
use crate::frequency::covariance::{Covariance, U, V, X, Y};

impl Covariance {
    /// Travel of `d` along the central ray, eq. 4.14–4.15 (primal 3.23: `l'(x, θ) = l(x − dθ, θ)`).
    pub fn travel(&mut self, d: f64) {
        // A = I with A[X][U] = A[Y][V] = −d, applied as a shear.
        self.apply_shear(&[(X, U, -d), (Y, V, -d)]);
    }
}
