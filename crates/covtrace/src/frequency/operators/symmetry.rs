//! Symmetry of the signal before BRDF integration (§3.3.4.2).
use crate::frequency::covariance::{Covariance, U, X};
use crate::frequency::linalg;

impl Covariance {
    /// Symmetry, eq. 3.38 `l'(δx, δy, δθ, δφ) = l(−δx, δy, −δθ, δφ)`: expresses the incoming light field
    /// with outward directions. The frame becomes `(−x, y, −z)` (a rotation by π about `y`, so it stays
    /// right-handed).
    pub fn symmetry(&mut self) {
        let mut a = linalg::identity::<5>();
        a[X][X] = -1.0;
        a[U][U] = -1.0;
        self.apply_primal(&a);
        let f = self.frame;
        self.frame.x = [-f.x[0], -f.x[1], -f.x[2]];
        self.frame.z = [-f.z[0], -f.z[1], -f.z[2]];
    }
}
