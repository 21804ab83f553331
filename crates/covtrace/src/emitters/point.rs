//! `point`: isotropic point light. Parameters: `intensity` (color, W/sr, 1), `position`
//! (point) or `to_world` (its translation is the position).
use super::{DirectionSample, Emitter, EmitterRay, RefPoint};
use crate::math::warp::square_to_uniform_sphere;
use crate::math::Ray;
use crate::geometry::{Geometry, SurfaceInteraction};
use crate::math::{Color, Vec2, Vec3};
use std::f32::consts::PI;
use crate::error::Result;
use crate::scene::loader::color;
use crate::scene::props::Node;
use std::sync::Arc;

pub fn load(node: &Node) -> Result<Arc<dyn Emitter>> {
    let intensity = color(node.color_opt("intensity")?.unwrap_or([1.0; 3]));
    let position = match node.vector3_opt("position")? {
        Some(p) => Vec3 { x: p[0] as f32, y: p[1] as f32, z: p[2] as f32 },
        None => node.transform_opt("to_world")?.map(|t| t.point(Vec3::ZERO)).unwrap_or_default(),
    };
    node.check_all_used(&["intensity", "position", "to_world"])?;
    Ok(Arc::new(PointLight { intensity, position }))
}

#[derive(Debug)]
pub struct PointLight {
    pub intensity: Color,
    pub position: Vec3,
}

impl Emitter for PointLight {
    fn sample_direction(&self, _: &Geometry, r: &RefPoint, _: Vec2) -> Option<(DirectionSample, Color)> {
        let to = self.position - r.p;
        let dist2 = to.length_squared();
        if !(dist2 > 0.0) {
            return None;
        }
        let dist = dist2.sqrt();
        let ds = DirectionSample { p: self.position, n: Vec3::ZERO, uv: Vec2::default(), d: to / dist, dist, pdf: 1.0, delta: true };
        Some((ds, self.intensity / dist2))
    }
    fn pdf_direction(&self, _: &Geometry, _: &RefPoint, _: &DirectionSample) -> f32 {
        0.0
    }
    fn eval(&self, _: &SurfaceInteraction) -> Color {
        Color::BLACK
    }
    fn is_delta(&self) -> bool {
        true
    }
    fn power(&self, _: &Geometry) -> f32 {
        4.0 * PI * self.intensity.mean()
    }
    fn sample_ray(&self, _: &Geometry, time: f32, _: Vec2, u_dir: Vec2) -> Option<EmitterRay> {
        let d = square_to_uniform_sphere(u_dir);
        Some(EmitterRay { ray: Ray::new(self.position, d, time), weight: self.intensity * (4.0 * PI) })
    }
}
