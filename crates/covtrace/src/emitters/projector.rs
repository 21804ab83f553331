//! `projector`: a pinhole that projects an irradiance texture into the scene, the
//! reciprocal of the `perspective` camera (same uv mapping), as Mitsuba 3's `projector`.
//! Parameters: `irradiance` (texture or color, required; irradiance on the virtual image
//! plane at z = 1), `scale` (float, 1), `fov` / `fov_axis` / `focal_length` (as the
//! perspective camera, aspect ratio from the texture's resolution), `to_world`.
//!
//! Normalisation as Mitsuba's: the intensity toward a direction at angle θ from the axis is
//! π · scale · T(uv) / cos³θ, so a plane at unit distance facing it receives π · scale · T.
use super::{DirectionSample, Emitter, EmitterRay, RefPoint};
use crate::error::{Error, Result};
use crate::geometry::{Geometry, SurfaceInteraction};
use crate::math::{vec2, vec3, Color, Ray, Transform, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::ColorParam;
use std::f32::consts::PI;
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Emitter>> {
    let irradiance = loader
        .color_param(node, "irradiance", None)?
        .ok_or_else(|| Error::at(&node.loc, "emitter 'projector': missing 'irradiance'"))?;
    let res = match &irradiance {
        ColorParam::Texture(t) => t.resolution(),
        ColorParam::Constant(_) => [1, 1],
    };
    let aspect = res[0].max(1) as f32 / res[1].max(1) as f32;
    let fov_x = crate::sensors::fov_x(node, aspect)?;
    let scale = node.float("scale", 1.0)? as f32;
    let to_world = node.transform_opt("to_world")?.unwrap_or_default();
    node.check_all_used(&["irradiance", "scale", "fov", "fov_axis", "focal_length", "to_world"])?;
    if !scale.is_finite() {
        return Err(Error::at(&node.loc, format!("projector: scale must be finite, got {}", scale)));
    }
    Ok(Arc::new(Projector::new(irradiance, scale, fov_x, aspect, to_world)))
}

#[derive(Debug)]
pub struct Projector {
    pub irradiance: ColorParam,
    pub scale: f32,
    pub tan_half_x: f32,
    pub aspect: f32,
    pub to_world: Transform,
    position: Vec3,
    axis: Vec3,
}

impl Projector {
    pub fn new(irradiance: ColorParam, scale: f32, fov_x_deg: f32, aspect: f32, to_world: Transform) -> Projector {
        let position = to_world.point(Vec3::ZERO);
        let axis = to_world.vector(Vec3::Z).normalize();
        Projector { irradiance, scale, tan_half_x: (fov_x_deg.to_radians() * 0.5).tan(), aspect, to_world, position, axis }
    }

    /// Area of the image rectangle on the local z = 1 plane.
    fn plane_area(&self) -> f32 {
        4.0 * self.tan_half_x * self.tan_half_x / self.aspect
    }

    fn texture(&self, uv: Vec2) -> Color {
        match &self.irradiance {
            ColorParam::Constant(c) => *c,
            ColorParam::Texture(t) => t.eval(&SurfaceInteraction::at_point(self.position, self.axis, uv, 0.0, 0)),
        }
    }

    /// Image coordinates (u right-to-left as the perspective camera, v down) of a local point.
    pub fn local_to_uv(&self, l: Vec3) -> Option<Vec2> {
        if !(l.z > 0.0) {
            return None;
        }
        let (x, y) = (l.x / l.z, l.y / l.z);
        let uv = vec2(0.5 * (1.0 - x / self.tan_half_x), 0.5 * (1.0 - y * self.aspect / self.tan_half_x));
        if (0.0..=1.0).contains(&uv.x) && (0.0..=1.0).contains(&uv.y) { Some(uv) } else { None }
    }
}

impl Emitter for Projector {
    fn sample_direction(&self, _: &Geometry, r: &RefPoint, _: Vec2) -> Option<(DirectionSample, Color)> {
        let l = self.to_world.inverse_point(r.p);
        let uv = self.local_to_uv(l)?;
        let to = self.position - r.p;
        let dist = to.length();
        if !(dist > 0.0) {
            return None;
        }
        let d = to / dist;
        let cos = -self.axis.dot(d);
        if !(cos > 0.0) {
            return None;
        }
        let e = self.texture(uv) * (PI * self.scale / (l.z * l.z * cos));
        if e.is_black() {
            return None;
        }
        let ds = DirectionSample { p: self.position, n: Vec3::ZERO, uv, d, dist, pdf: 1.0, delta: true };
        Some((ds, e))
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
        // ∫ I dω = π · scale · ∫ T over the z = 1 image rectangle.
        PI * self.scale.abs() * self.irradiance.mean().mean() * self.plane_area()
    }
    fn sample_ray(&self, _: &Geometry, time: f32, _: Vec2, u_dir: Vec2) -> Option<EmitterRay> {
        // Uniform over the image rectangle: pdf_ω = 1 / (area · cos³θ), so the weight is
        // I / pdf_ω = π · scale · T · area.
        let uv = u_dir;
        let t = self.texture(uv);
        if t.is_black() {
            return None;
        }
        let local = vec3((1.0 - 2.0 * uv.x) * self.tan_half_x, (1.0 - 2.0 * uv.y) * self.tan_half_x / self.aspect, 1.0);
        let d = self.to_world.vector(local).normalize();
        Some(EmitterRay { ray: Ray::new(self.position, d, time), weight: t * (PI * self.scale * self.plane_area()) })
    }
    /// The irradiance texture's uv spectrum plus the image borders as windows
    /// (`operators::window_variance` at the uv distance to the nearest edge on each axis), through the
    /// direction-to-uv map (Jacobian by central differences). None outside the frustum.
    fn angular_spectrum(&self, d: Vec3) -> Option<super::TangentSpectrum> {
        use crate::frequency::operators::window_variance;
        let d = d.normalize();
        let uv_of = |dir: Vec3| self.local_to_uv(self.to_world.inverse_vector(dir));
        let uv = uv_of(d)?;
        let mut s_uv = [
            [window_variance(uv.x.min(1.0 - uv.x) as f64), 0.0],
            [0.0, window_variance(uv.y.min(1.0 - uv.y) as f64)],
        ];
        if let ColorParam::Texture(t) = &self.irradiance {
            if let Some(c) = t.spectrum(&SurfaceInteraction::at_point(self.position, self.axis, uv, 0.0, 0)) {
                s_uv = crate::frequency::linalg::add(&s_uv, &c);
            }
        }
        let f = crate::math::Frame::from_z(d);
        let j = super::direction_jacobian(d, f.s, f.t, 1e-4, uv_of)?;
        Some(super::TangentSpectrum { cov: crate::frequency::linalg::congruence(&s_uv, &j), s: f.s, t: f.t })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::rgb;

    fn geom() -> Geometry {
        Geometry::build(Vec::new(), Vec::new(), Vec::new(), (0.0, 0.0))
    }

    /// A constant projector pointing down -z from (0,0,1): the value arriving at a point at
    /// local depth z and angle θ off the axis is π · scale · T / (z² cos θ), by hand.
    #[test]
    fn irradiance_normalisation() {
        let to_world = Transform::look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]).unwrap();
        let p = Projector::new(ColorParam::Constant(rgb(2.0, 1.0, 0.5)), 3.0, 90.0, 1.0, to_world);
        let g = geom();
        let r = RefPoint { p: Vec3::ZERO, n: Vec3::Z, time: 0.0 };
        let (ds, e) = p.sample_direction(&g, &r, vec2(0.5, 0.5)).unwrap();
        assert!(ds.delta && (ds.dist - 1.0).abs() < 1e-6);
        assert!((e.r - PI * 3.0 * 2.0).abs() < 1e-4, "{:?}", e);
        // Off axis at (0.5, 0, 0): local depth 1, cos = 1/sqrt(1.25), distance sqrt(1.25):
        // intensity π s T / cos³ over dist² gives π s T / cos.
        let r = RefPoint { p: vec3(0.5, 0.0, 0.0), n: Vec3::Z, time: 0.0 };
        let (_, e) = p.sample_direction(&g, &r, vec2(0.5, 0.5)).unwrap();
        let cos = 1.0 / 1.25f32.sqrt();
        assert!((e.r - PI * 3.0 * 2.0 / cos).abs() < 1e-3, "{:?}", e);
        // Outside the 90° frustum: nothing.
        let r = RefPoint { p: vec3(1.5, 0.0, 0.0), n: Vec3::Z, time: 0.0 };
        assert!(p.sample_direction(&g, &r, vec2(0.5, 0.5)).is_none());
        // Behind: nothing.
        let r = RefPoint { p: vec3(0.0, 0.0, 2.0), n: Vec3::Z, time: 0.0 };
        assert!(p.sample_direction(&g, &r, vec2(0.5, 0.5)).is_none());
    }

    /// Rays from `sample_ray` deposit the same irradiance on the z = 0 plane as
    /// `sample_direction` predicts: count the flux landing in a small square (a histogram
    /// of 100k rays, Poisson error about 1.5% at this count; tolerance 6%, > 4 σ).
    #[test]
    fn sample_ray_matches_sample_direction() {
        let to_world = Transform::look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]).unwrap();
        let p = Projector::new(ColorParam::Constant(rgb(1.0, 1.0, 1.0)), 1.0, 60.0, 1.0, to_world);
        let g = geom();
        let (cx, half) = (0.2f32, 0.05f32);
        let n = 100_000u64;
        let mut flux = 0.0f64;
        for k in 0..n {
            let u = vec2(
                crate::samplers::hash::to_unit(crate::samplers::hash::mix64(2 * k) as u32),
                crate::samplers::hash::to_unit(crate::samplers::hash::mix64(2 * k + 1) as u32),
            );
            let er = p.sample_ray(&g, 0.0, vec2(0.5, 0.5), u).unwrap();
            let t = -er.ray.o.z / er.ray.d.z;
            let hit = er.ray.o + er.ray.d * t;
            if (hit.x - cx).abs() < half && hit.y.abs() < half {
                flux += er.weight.r as f64 / n as f64;
            }
        }
        let e_mc = flux / (4.0 * half as f64 * half as f64);
        let r = RefPoint { p: vec3(cx, 0.0, 0.0), n: Vec3::Z, time: 0.0 };
        let (ds, e) = p.sample_direction(&g, &r, vec2(0.5, 0.5)).unwrap();
        // Irradiance on the plane z = 0 (normal +z): the arriving value times cos at the plane.
        let e_plane = e.r as f64 * ds.d.z as f64;
        assert!((e_mc - e_plane).abs() < 0.06 * e_plane, "{} vs {}", e_mc, e_plane);
    }

    #[test]
    fn load_errors_and_aspect() {
        let load = |inner: &str| {
            let xml = format!(r#"<scene version="3.0.0"><emitter type="projector">{}</emitter></scene>"#, inner);
            crate::scene::load_str(&xml, std::path::Path::new("p.xml"), &[])
        };
        let e = load(r#"<float name="fov" value="40"/>"#).unwrap_err().to_string();
        assert!(e.contains("irradiance"), "{}", e);
        let e = load(r#"<rgb name="irradiance" value="1"/><float name="fov" value="200"/>"#).unwrap_err().to_string();
        assert!(e.contains("fov"), "{}", e);
        let s = load(r#"<rgb name="irradiance" value="1"/><float name="fov" value="90"/><float name="scale" value="2"/>"#).unwrap();
        // Constant irradiance: a square frustum (aspect 1), power π · 2 · 1 · (2 tan 45°)².
        let p = s.emitters[0].power(&s.geometry);
        assert!((p - PI * 2.0 * 4.0).abs() < 1e-3, "{}", p);
    }
}
