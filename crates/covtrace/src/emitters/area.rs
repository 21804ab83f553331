//! `area`: diffuse emission from the front side of its shape. Parameters: `radiance`
//! (color or texture, required).
use super::{DirectionSample, Emitter, EmitterRay, RefPoint};
use crate::geometry::PositionSample;
use crate::math::warp::square_to_cosine_hemisphere;
use crate::math::{offset_ray_origin, Frame, Ray};
use crate::geometry::{Geometry, SurfaceInteraction};
use crate::math::{Color, Vec2};
use crate::textures::ColorParam;
use std::f32::consts::PI;
use crate::error::{Error, Result};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use std::sync::Arc;

/// Build from a node nested in shape `shape`.
pub fn load<L: PluginLoader + ?Sized>(node: &Node, shape: Option<u32>, loader: &mut L) -> Result<Arc<dyn Emitter>> {
    let Some(shape) = shape else {
        return Err(Error::at(&node.loc, "emitter 'area' must be nested inside a shape"));
    };
    let radiance =
        loader.color_param(node, "radiance", None)?.ok_or_else(|| Error::at(&node.loc, "emitter 'area': missing 'radiance'"))?;
    node.check_all_used(&["radiance"])?;
    Ok(Arc::new(AreaLight { radiance, shape }))
}

#[derive(Debug)]
pub struct AreaLight {
    pub radiance: ColorParam,
    pub shape: u32,
}

impl AreaLight {
    /// Whether the radiance depends on the surface point (then samples need their uv).
    fn textured(&self) -> bool {
        matches!(self.radiance, ColorParam::Texture(_))
    }
    fn radiance_at(&self, p: crate::math::Vec3, n: crate::math::Vec3, uv: Vec2, time: f32) -> Color {
        match &self.radiance {
            ColorParam::Constant(c) => *c,
            ColorParam::Texture(t) => t.eval(&SurfaceInteraction::at_point(p, n, uv, time, self.shape)),
        }
    }
}

impl Emitter for AreaLight {
    fn sample_direction(&self, geom: &Geometry, r: &RefPoint, u: Vec2) -> Option<(DirectionSample, Color)> {
        if let Some((ps, pdf)) = geom.sample_sphere_cone(self.shape, r.p, r.time, u, self.textured()) {
            let to = ps.p - r.p;
            let dist = to.length();
            let d = to / dist;
            if !(dist > 0.0) || -d.dot(ps.n) <= 0.0 || !(pdf > 0.0) {
                return None;
            }
            let ds = DirectionSample { p: ps.p, n: ps.n, uv: ps.uv, d, dist, pdf, delta: false };
            let l = self.radiance_at(ps.p, ps.n, ps.uv, r.time);
            return Some((ds, l / pdf));
        }
        let ps = geom.sample_position(self.shape, r.time, u);
        let to = ps.p - r.p;
        let dist2 = to.length_squared();
        if !(dist2 > 0.0) {
            return None;
        }
        let dist = dist2.sqrt();
        let d = to / dist;
        let cos_e = -d.dot(ps.n);
        if cos_e <= 0.0 || ps.pdf <= 0.0 {
            return None;
        }
        let pdf = ps.pdf * dist2 / cos_e;
        let ds = DirectionSample { p: ps.p, n: ps.n, uv: ps.uv, d, dist, pdf, delta: false };
        let l = self.radiance_at(ps.p, ps.n, ps.uv, r.time);
        Some((ds, l / pdf))
    }
    fn pdf_direction(&self, geom: &Geometry, r: &RefPoint, ds: &DirectionSample) -> f32 {
        let cos_e = -ds.d.dot(ds.n);
        if cos_e <= 0.0 {
            return 0.0;
        }
        if let Some(pdf) = geom.sphere_cone_pdf(self.shape, r.p, r.time) {
            return pdf;
        }
        let area = geom.surface_area(self.shape, r.time);
        if area <= 0.0 {
            return 0.0;
        }
        ds.dist * ds.dist / (area * cos_e)
    }
    fn eval(&self, si: &SurfaceInteraction) -> Color {
        if si.ng.dot(si.wi_world) <= 0.0 {
            return Color::BLACK;
        }
        self.radiance.eval(si)
    }
    fn is_delta(&self) -> bool {
        false
    }
    fn shape(&self) -> Option<u32> {
        Some(self.shape)
    }
    fn power(&self, geom: &Geometry) -> f32 {
        PI * geom.surface_area(self.shape, 0.0) * self.radiance.mean().mean()
    }
    fn sample_ray(&self, geom: &Geometry, time: f32, u_pos: Vec2, u_dir: Vec2) -> Option<EmitterRay> {
        let ps = geom.sample_position(self.shape, time, u_pos);
        if !(ps.pdf > 0.0) {
            return None;
        }
        // Cosine-weighted direction: Le cos / (pdf_A cos / pi).
        let d = Frame::from_z(ps.n).to_world(square_to_cosine_hemisphere(u_dir));
        let le = self.radiance_at(ps.p, ps.n, ps.uv, time);
        let weight = le * (PI / ps.pdf);
        if weight.is_black() {
            return None;
        }
        Some(EmitterRay { ray: Ray::new(offset_ray_origin(ps.p, ps.n, d), d, time), weight })
    }
    fn sample_position(&self, geom: &Geometry, time: f32, u: Vec2) -> Option<PositionSample> {
        let ps = geom.sample_position(self.shape, time, u);
        if ps.pdf > 0.0 { Some(ps) } else { None }
    }
    /// The radiance texture's spectrum mapped to the surface (3.48–3.49, `ColorParam::spectrum`).
    fn spatial_spectrum(&self, si: &SurfaceInteraction) -> Option<crate::frequency::linalg::Mat2> {
        self.radiance.spectrum(si)
    }
}

