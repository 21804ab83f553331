//! `perspective`: pinhole camera. Parameters: `fov` and `fov_axis` (or `focal_length`),
//! `principal_point_offset_x/y`, `near_clip`, `far_clip`, `shutter_open`, `shutter_close`,
//! `to_world` (fixed or animated).
use crate::math::{vec3, Vec2, Vec3};

#[derive(Clone, Debug)]
pub struct Perspective {
    /// tan(fov_x / 2).
    pub tan_half_x: f32,
    /// Principal point offset in units of the film width / height.
    pub offset: Vec2,
}

impl Perspective {
    pub fn new(fov_x_deg: f32, offset: Vec2) -> Perspective {
        Perspective { tan_half_x: (fov_x_deg.to_radians() * 0.5).tan(), offset }
    }
    /// Point on the z=1 plane for film coordinates uv in [0,1]^2 (y down).
    #[inline]
    pub fn image_plane_point(&self, uv: Vec2, aspect: f32) -> Vec3 {
        let x = (1.0 - 2.0 * (uv.x - self.offset.x)) * self.tan_half_x;
        let y = (1.0 - 2.0 * (uv.y - self.offset.y)) * self.tan_half_x / aspect;
        vec3(x, y, 1.0)
    }
    #[inline]
    pub fn camera_ray(&self, uv: Vec2, aspect: f32) -> (Vec3, Vec3) {
        (Vec3::ZERO, self.image_plane_point(uv, aspect))
    }
}
