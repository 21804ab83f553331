//! `constant`: uniform radiance from every direction at infinity. Parameters: `radiance`
//! (color, 1).
use super::{ray_from_bounding_disk, DirectionSample, Emitter, EmitterRay, RefPoint};
use crate::geometry::{Geometry, SurfaceInteraction};
use crate::math::warp::{square_to_uniform_sphere, UNIFORM_SPHERE_PDF};
use crate::math::{Color, Vec2, Vec3};
use std::f32::consts::PI;
use crate::error::Result;
use crate::scene::loader::color;
use crate::scene::props::Node;
use std::sync::Arc;

pub fn load(node: &Node) -> Result<Arc<dyn Emitter>> {
    let radiance = color(node.color_opt("radiance")?.unwrap_or([1.0; 3]));
    node.check_all_used(&["radiance"])?;
    Ok(Arc::new(ConstantLight { radiance }))
}

#[derive(Debug)]
pub struct ConstantLight {
    pub radiance: Color,
}

/// A point beyond everything in the scene along `d` from `p`, for shadow rays to infinity.
pub fn point_at_infinity(geom: &Geometry, p: Vec3, d: Vec3) -> (Vec3, f32) {
    let b = geom.bbox();
    let radius = if b.is_valid() { (b.extent().length() * 0.5).max(1e-3) } else { 1.0 };
    let dist = 2.0 * (radius + (p - if b.is_valid() { b.center() } else { p }).length());
    (p + d * dist, dist)
}

impl Emitter for ConstantLight {
    fn sample_direction(&self, geom: &Geometry, r: &RefPoint, u: Vec2) -> Option<(DirectionSample, Color)> {
        let d = square_to_uniform_sphere(u);
        let (p, dist) = point_at_infinity(geom, r.p, d);
        let ds = DirectionSample { p, n: Vec3::ZERO, uv: Vec2::default(), d, dist, pdf: UNIFORM_SPHERE_PDF, delta: false };
        Some((ds, self.radiance / UNIFORM_SPHERE_PDF))
    }
    fn pdf_direction(&self, _: &Geometry, _: &RefPoint, _: &DirectionSample) -> f32 {
        UNIFORM_SPHERE_PDF
    }
    fn eval(&self, _: &SurfaceInteraction) -> Color {
        Color::BLACK
    }
    fn eval_environment(&self, _: Vec3) -> Color {
        self.radiance
    }
    fn is_environment(&self) -> bool {
        true
    }
    fn is_delta(&self) -> bool {
        false
    }
    fn power(&self, geom: &Geometry) -> f32 {
        let b = geom.bbox();
        let r = if b.is_valid() { b.extent().length() * 0.5 } else { 1.0 };
        PI * r * r * 4.0 * PI * self.radiance.mean()
    }
    fn sample_ray(&self, geom: &Geometry, time: f32, u_pos: Vec2, u_dir: Vec2) -> Option<EmitterRay> {
        // Light arrives from direction v, so it travels along -v.
        let v = square_to_uniform_sphere(u_dir);
        let (ray, area) = ray_from_bounding_disk(geom, -v, u_pos, time);
        Some(EmitterRay { ray, weight: self.radiance * (area / UNIFORM_SPHERE_PDF) })
    }
}
