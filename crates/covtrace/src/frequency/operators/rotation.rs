//! Rotation of the local frame around the central ray (§3.3.3.1).
use crate::frequency::covariance::{dot, lin, Covariance, U, V, X, Y};
use crate::frequency::linalg;

impl Covariance {
    /// Rotation of the frame by `alpha` around `z`, eq. 4.18 `Σ' = R_αᵀ Σ R_α` (4.20): the new axes are
    /// `x' = cos α x + sin α y`, `y' = −sin α x + cos α y`, so old coordinates are `R_α` times new ones.
    /// (Eq. 3.31 `l(R_αᵀ δx)` is the same rotation seen as moving the signal, i.e. the angle −α.)
    pub fn rotate_frame(&mut self, alpha: f64) {
        let (s, c) = alpha.sin_cos();
        let mut a = linalg::identity::<5>();
        for (p, q) in [(X, Y), (U, V)] {
            a[p][p] = c;
            a[p][q] = -s;
            a[q][p] = s;
            a[q][q] = c;
        }
        self.apply_primal(&a);
        let f = self.frame;
        self.frame.x = lin(c, f.x, s, f.y);
        self.frame.y = lin(-s, f.x, c, f.y);
    }

    /// Rotates the frame around `z` so that its `x` axis is along the tangent-plane projection of `w`;
    /// no-op when `w` is (nearly) along `z`. Returns the angle used.
    pub fn rotate_frame_x_towards(&mut self, w: [f64; 3]) -> f64 {
        let px = dot(w, self.frame.x);
        let py = dot(w, self.frame.y);
        if px * px + py * py <= 1e-24 * dot(w, w).max(1e-300) {
            return 0.0;
        }
        let alpha = py.atan2(px);
        self.rotate_frame(alpha);
        alpha
    }
}
