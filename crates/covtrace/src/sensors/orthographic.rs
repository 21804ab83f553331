//! `orthographic`: parallel projection of the [-1,1] x [-1/aspect, 1/aspect] camera square
//! (scale it with `to_world`). Parameters: `near_clip`, `far_clip`, shutter, `to_world`.
use crate::math::{vec3, Vec2, Vec3};

#[derive(Clone, Debug)]
pub struct Orthographic;

impl Orthographic {
    #[inline]
    pub fn camera_ray(&self, uv: Vec2, aspect: f32) -> (Vec3, Vec3) {
        (vec3(1.0 - 2.0 * uv.x, (1.0 - 2.0 * uv.y) / aspect, 0.0), Vec3::Z)
    }
}
