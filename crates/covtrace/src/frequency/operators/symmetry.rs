//! Symmetry of the signal before BRDF integration (§3.3.4.2).
use crate::frequency::covariance::{Covariance, U, X};

impl Covariance {
    /// Symmetry, eq. 3.38 `l'(δx, δy, δθ, δφ) = l(−δx, δy, −δθ, δφ)`: expresses the incoming light field
    /// with outward directions. The frame becomes `(−x, y, −z)` (a rotation by π about `y`, so it stays
    /// right-handed).
    pub fn symmetry(&mut self) {
        // A = diag(−1, 1, −1, 1, 1): flips the signs of the entries with exactly one index in {X, U}.
        // Exact and orthogonal (eigenvalues kept), so no bound is needed.
        for i in 0..5 {
            for j in 0..5 {
                if (i == X || i == U) != (j == X || j == U) {
                    self.m[i][j] = -self.m[i][j];
                }
            }
        }
        let f = self.frame;
        self.frame.x = [-f.x[0], -f.x[1], -f.x[2]];
        self.frame.z = [-f.z[0], -f.z[1], -f.z[2]];
    }
}
