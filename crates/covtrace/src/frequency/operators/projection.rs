//! Projection of the local light field onto a plane and back (§3.3.3.2, appendix A.2).
use crate::frequency::covariance::{cross, dot, normalize, Covariance, Vec3d, Y};

/// Smallest |cos| used by the projections: a grazing ray would stretch the surface footprint infinitely.
pub const MIN_PROJECTION_COSINE: f64 = 1e-4;

impl Covariance {
    /// Projection onto the plane of normal `n` (3.34, 4.19, A.2). First the frame is rotated so that `x`
    /// lies in both tangent planes (3.3.3, step 1), then positions are re-expressed along the surface:
    /// by A.6 a surface offset `δy'` sits at `δy = δy' cos α` in the ray's tangent plane, so
    /// `l'(δx, δy', ·) = l(δx, cos α · δy', ·)` and `Σ'_yy = cos²α Σ_yy` (the footprint is stretched,
    /// spatial frequencies drop). Eq. 3.34–3.35 print the inverse scale (`δy / cos α`), which contradicts
    /// A.6; the measured test `projection_stretches_footprint` settles it. Angles stay tangent coordinates
    /// about the incoming central direction. The frame becomes `(x, z×x, z)` with `z = ±n` on the side the
    /// ray travels towards. Returns `|cos α|`.
    pub fn project_on_surface(&mut self, n: Vec3d) -> f64 {
        let n = normalize(n);
        let xn = cross(self.frame.z, n);
        if dot(xn, xn) > 1e-20 {
            self.turn_x_towards(xn);
        }
        let c = dot(self.frame.z, n);
        let ac = c.abs().max(MIN_PROJECTION_COSINE);
        self.scale_axes(&[(Y, ac)]);
        let z = if c < 0.0 { [-n[0], -n[1], -n[2]] } else { n };
        self.frame.z = z;
        self.frame.y = cross(z, self.frame.x);
        c.abs()
    }

    /// Back-projection from the surface (frame `z = ±n`) to the ray leaving in direction `d`: the inverse
    /// of [`Covariance::project_on_surface`], `l'(δx, δy, ·) = l(δx, δy / cos β, ·)`, `Σ'_yy = Σ_yy / cos²β`
    /// (cos β floored at [`MIN_PROJECTION_COSINE`]). The frame becomes `(x, d×x, d)`. Returns `|cos β|`.
    pub fn project_from_surface(&mut self, d: Vec3d) -> f64 {
        let d = normalize(d);
        let xn = cross(d, self.frame.z);
        if dot(xn, xn) > 1e-20 {
            self.turn_x_towards(xn);
        }
        let c = dot(self.frame.z, d);
        let ac = c.abs().max(MIN_PROJECTION_COSINE);
        self.scale_axes(&[(Y, 1.0 / ac)]);
        self.frame.z = d;
        self.frame.y = cross(d, self.frame.x);
        c.abs()
    }
}
