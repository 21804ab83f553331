//! Equator alignment of local neighbourhoods (§3.3.4.3, TRAP 7).
use crate::frequency::covariance::{Covariance, Vec3d};

impl Covariance {
    /// Equator alignment (§3.3.4.3): rotates the frame so that `δθ` (the `x` axis) lies along the
    /// tangent-plane projection `o_t` of the other central direction `o` (the outgoing direction for a
    /// BRDF, the normal for the cosine term). Angular operators that act on one angle (cosine, Phong,
    /// Snell's law, Henyey–Greenstein) must be applied after it.
    pub fn align_equator(&mut self, o: Vec3d) -> f64 {
        self.rotate_frame_x_towards(o)
    }
}
