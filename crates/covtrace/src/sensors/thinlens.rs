//! `thinlens`: perspective camera with a thin lens (depth of field). Parameters: those of
//! `perspective`, plus `aperture_radius` (world units) and `focus_distance`.
use super::perspective::Perspective;
use crate::math::warp::square_to_uniform_disk_concentric;
use crate::math::{vec3, Vec2, Vec3};

#[derive(Clone, Debug)]
pub struct ThinLens {
    pub pinhole: Perspective,
    pub aperture_radius: f32,
    pub focus_distance: f32,
}

impl ThinLens {
    /// Ray from a point on the lens through the in-focus point of the pinhole ray.
    #[inline]
    pub fn camera_ray(&self, uv: Vec2, aspect: f32, u_lens: Vec2) -> (Vec3, Vec3) {
        let focus = self.pinhole.image_plane_point(uv, aspect) * self.focus_distance;
        let l = square_to_uniform_disk_concentric(u_lens) * self.aperture_radius;
        let o = vec3(l.x, l.y, 0.0);
        (o, focus - o)
    }
}
