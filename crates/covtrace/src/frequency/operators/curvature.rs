//! Curvature reparametrisation (§3.3.4.1).
use crate::frequency::covariance::{Covariance, U, V, X, Y};
use crate::frequency::linalg::{self, Mat2};

impl Covariance {
    /// Curvature, eqs. 3.36–3.37 `l'(δx, δθ) = l(δx, δθ + K δx)` (the constant-angle phase of 3.37 does
    /// not change the amplitude). `kappa` is the surface's shape operator (the 2×2 curvature tensor,
    /// `n(δx) ≈ n + kappa·δx` in tangent coordinates, positive for a convex surface with the normal `n`
    /// pointing out) written in the current frame's `(x, y)` axes; the thesis's `K` is `−kappa` (angles
    /// measured from the local normal instead of the tangent-plane normal).
    ///
    /// Reflection uses the same call before and after [`Covariance::symmetry`] (with `kappa` re-expressed
    /// in the flipped axes, i.e. the sign of its off-diagonal terms changed). §3.3.4 says the final step is
    /// "the first curvature operation with the opposite curvature argument"; read literally that cancels
    /// the curvature and a curved mirror would not focus. The measured test
    /// `curved_mirror_chain_focuses_by_twice_the_curvature` shows the same argument is right.
    pub fn curvature(&mut self, kappa: &Mat2) {
        let mut a = linalg::identity::<5>();
        a[U][X] = -kappa[0][0];
        a[U][Y] = -kappa[0][1];
        a[V][X] = -kappa[1][0];
        a[V][Y] = -kappa[1][1];
        self.apply_primal(&a);
    }
}

/// `kappa` expressed in the frame flipped by [`Covariance::symmetry`] (`x → −x`).
pub fn curvature_after_symmetry(kappa: &Mat2) -> Mat2 {
    [[kappa[0][0], -kappa[0][1]], [-kappa[1][0], kappa[1][1]]]
}
