//! `directional`: a distant light arriving from one direction. Parameters: `irradiance`
//! (color, 1; W/m² on a surface facing the light), `direction` (the direction light
//! travels) or `to_world` (light travels along its +z).
use super::constant::point_at_infinity;
use super::{ray_from_bounding_disk, DirectionSample, Emitter, EmitterRay, RefPoint};
use crate::geometry::{Geometry, SurfaceInteraction};
use crate::math::{Color, Vec2, Vec3};
use std::f32::consts::PI;
use crate::error::{Error, Result};
use crate::scene::loader::color;
use crate::scene::props::Node;
use std::sync::Arc;

pub fn load(node: &Node) -> Result<Arc<dyn Emitter>> {
    let irradiance = color(node.color_opt("irradiance")?.unwrap_or([1.0; 3]));
    let d = match node.vector3_opt("direction")? {
        Some(d) => Vec3 { x: d[0] as f32, y: d[1] as f32, z: d[2] as f32 },
        None => node.transform_opt("to_world")?.unwrap_or_default().vector(Vec3::Z),
    };
    if !(d.length() > 0.0 && d.is_finite()) {
        return Err(Error::at(&node.loc, "directional: direction must be a non-zero vector"));
    }
    node.check_all_used(&["irradiance", "direction", "to_world"])?;
    Ok(Arc::new(DirectionalLight { irradiance, direction: d.normalize() }))
}

#[derive(Debug)]
pub struct DirectionalLight {
    pub irradiance: Color,
    /// Unit direction of propagation.
    pub direction: Vec3,
}

impl Emitter for DirectionalLight {
    fn sample_direction(&self, geom: &Geometry, r: &RefPoint, _: Vec2) -> Option<(DirectionSample, Color)> {
        let d = -self.direction;
        let (p, dist) = point_at_infinity(geom, r.p, d);
        let ds = DirectionSample { p, n: Vec3::ZERO, uv: Vec2::default(), d, dist, pdf: 1.0, delta: true };
        Some((ds, self.irradiance))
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
    fn power(&self, geom: &Geometry) -> f32 {
        let b = geom.bbox();
        let r = if b.is_valid() { b.extent().length() * 0.5 } else { 1.0 };
        PI * r * r * self.irradiance.mean()
    }
    fn sample_ray(&self, geom: &Geometry, time: f32, u_pos: Vec2, _: Vec2) -> Option<EmitterRay> {
        let (ray, area) = ray_from_bounding_disk(geom, self.direction, u_pos, time);
        Some(EmitterRay { ray, weight: self.irradiance * area })
    }
}
