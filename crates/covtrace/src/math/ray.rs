//! Rays with a time (for motion blur) and robust origin offsetting.
use super::vector::Vec3;

#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub o: Vec3,
    pub d: Vec3,
    /// Time within the shutter, in seconds of scene time.
    pub time: f32,
    pub t_max: f32,
}

impl Ray {
    #[inline]
    pub fn new(o: Vec3, d: Vec3, time: f32) -> Ray {
        Ray { o, d, time, t_max: f32::INFINITY }
    }
    #[inline]
    pub fn segment(o: Vec3, d: Vec3, t_max: f32, time: f32) -> Ray {
        Ray { o, d, time, t_max }
    }
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.o + self.d * t
    }
}

/// Relative magnitude used to push ray origins off surfaces (scaled by position magnitude).
pub const RAY_EPSILON: f32 = 1.0e-4;

/// Offsets `p` along the geometric normal `ng` to the side of `w`, scaled with |p| so that
/// spawned rays never re-hit the surface they start on (float error grows with coordinates).
#[inline]
pub fn offset_ray_origin(p: Vec3, ng: Vec3, w: Vec3) -> Vec3 {
    let mag = (p.abs().max_component()).max(1.0);
    let off = ng * (mag * RAY_EPSILON);
    if w.dot(ng) < 0.0 { p - off } else { p + off }
}
