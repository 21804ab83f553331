//! Curvature reparametrisation (§3.3.4.1).
use crate::frequency::covariance::{Covariance, U, V, X, Y};
use crate::frequency::linalg::Mat2;

impl Covariance {
    /// Curvature, eqs. 3.36–3.37 `l'(δx, δθ) = l(δx, δθ + K δx)` (the constant-angle phase of 3.37 does
    /// not change the amplitude). `kappa` is the surface's shape operator (the 2×2 curvature tensor,
    /// `n(δx) ≈ n + kappa·δx` in tangent coordinates, positive for a convex surface with the normal `n`
    /// pointing out) written in the current frame's `(x, y)` axes; the thesis's `K` is `−kappa` (angles
    /// measured from the local normal instead of the tangent-plane normal).
    ///
    /// Reflection uses the same call before and after [`Covariance::symmetry`] (with `kappa` re-expressed
    /// in the flipped axes, i.e. the sign of its off-diagonal terms changed); at oblique incidence use
    /// [`Covariance::curvature_at_incidence`]. §3.3.4 says the final step is
    /// "the first curvature operation with the opposite curvature argument"; read literally that cancels
    /// the curvature and a curved mirror would not focus. The measured test
    /// `curved_mirror_chain_focuses_by_twice_the_curvature` shows the same argument is right.
    pub fn curvature(&mut self, kappa: &Mat2) {
        // A = I with A[U][X] = −κ₀₀, A[U][Y] = −κ₀₁, A[V][X] = −κ₁₀, A[V][Y] = −κ₁₁, applied as a shear.
        self.apply_shear(&[(U, X, -kappa[0][0]), (U, Y, -kappa[0][1]), (V, X, -kappa[1][0]), (V, Y, -kappa[1][1])]);
    }
}

impl Covariance {
    /// Curvature for a light field projected on the surface at incidence `cos_theta` (frame from
    /// [`Covariance::project_on_surface`]: `x` across the plane of incidence, `y` along the surface in it).
    /// A normal tilt `δn` turns the reflected direction by `2δn` in the plane of incidence but by
    /// `2 cos θ δn` across it (`r' = d − 2(d·m)m`, first order), so each of the two curvature steps of
    /// the reflection chain uses `diag(cos θ, 1)·kappa`. 3.36 (no cosine) is exact at normal incidence
    /// only; measured: `oblique_curved_mirror_needs_the_incidence_cosine`.
    pub fn curvature_at_incidence(&mut self, kappa: &Mat2, cos_theta: f64) {
        let c = cos_theta.abs();
        self.curvature(&[[c * kappa[0][0], c * kappa[0][1]], [kappa[1][0], kappa[1][1]]]);
    }
}

/// `kappa` expressed in the frame flipped by [`Covariance::symmetry`] (`x → −x`).
pub fn curvature_after_symmetry(kappa: &Mat2) -> Mat2 {
    [[kappa[0][0], -kappa[0][1]], [-kappa[1][0], kappa[1][1]]]
}
