//! Rotation of the local frame around the central ray (§3.3.3.1).
use crate::frequency::covariance::{dot, lin, Covariance};

impl Covariance {
    /// Rotation of the frame by `alpha` around `z`, eq. 4.18 `Σ' = R_αᵀ Σ R_α` (4.20): the new axes are
    /// `x' = cos α x + sin α y`, `y' = −sin α x + cos α y`, so old coordinates are `R_α` times new ones.
    /// (Eq. 3.31 `l(R_αᵀ δx)` is the same rotation seen as moving the signal, i.e. the angle −α.)
    pub fn rotate_frame(&mut self, alpha: f64) {
        let (s, c) = alpha.sin_cos();
        self.rotate_frame_cs(c, s);
    }

    /// [`Covariance::rotate_frame`] by the angle of cosine `c` and sine `s` (`c² + s² = 1`): the matrix
    /// `A[p][p] = c, A[p][q] = −s, A[q][p] = s, A[q][q] = c` on `(X, Y)` and `(U, V)`, in place.
    #[inline]
    pub fn rotate_frame_cs(&mut self, c: f64, s: f64) {
        self.rotate_pairs(c, s);
        let f = self.frame;
        self.frame.x = lin(c, f.x, s, f.y);
        self.frame.y = lin(-s, f.x, c, f.y);
    }

    /// [`Covariance::rotate_frame_x_towards`] without computing the angle (no trigonometry). Returns
    /// whether the frame turned.
    #[inline]
    pub fn turn_x_towards(&mut self, w: [f64; 3]) -> bool {
        let px = dot(w, self.frame.x);
        let py = dot(w, self.frame.y);
        let r2 = px * px + py * py;
        if r2 <= 1e-24 * dot(w, w).max(1e-300) {
            return false;
        }
        let r = r2.sqrt();
        self.rotate_frame_cs(px / r, py / r);
        true
    }

    /// Rotates the frame around `z` so that its `x` axis is along the tangent-plane projection of `w`;
    /// no-op when `w` is (nearly) along `z`. Returns the angle used.
    pub fn rotate_frame_x_towards(&mut self, w: [f64; 3]) -> f64 {
        let px = dot(w, self.frame.x);
        let py = dot(w, self.frame.y);
        if !self.turn_x_towards(w) {
            return 0.0;
        }
        py.atan2(px)
    }
}
