//! `spot`: a point light emitting in a cone along its +z, full intensity inside
//! `beam_width` and falling off linearly in angle to zero at `cutoff_angle`, as Mitsuba's
//! `spot`. Parameters: `intensity` (color, 1), `cutoff_angle` (degrees, 20), `beam_width`
//! (degrees, 3/4 of the cutoff), `texture` (projected over the cutoff cone, u along local
//! x and v along local y, as Mitsuba), `to_world`.
use super::{DirectionSample, Emitter, EmitterRay, RefPoint};
use crate::math::warp::{square_to_uniform_cone, square_to_uniform_cone_pdf};
use crate::math::Ray;
use crate::geometry::{Geometry, SurfaceInteraction};
use crate::math::{Color, Frame, Vec2, Vec3};
use std::f32::consts::PI;
use crate::error::{Error, Result};
use crate::scene::loader::{color, PluginLoader};
use crate::scene::props::Node;
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Emitter>> {
    let intensity = color(node.color_opt("intensity")?.unwrap_or([1.0; 3]));
    let to_world = node.transform_opt("to_world")?.unwrap_or_default();
    let cutoff = node.float("cutoff_angle", 20.0)? as f32;
    let beam = node.float("beam_width", cutoff as f64 * 0.75)? as f32;
    if !(cutoff > 0.0 && cutoff <= 180.0 && beam >= 0.0 && beam <= cutoff) {
        return Err(Error::at(
            &node.loc,
            format!("spot: need 0 < beam_width ≤ cutoff_angle ≤ 180 degrees, got {} and {}", beam, cutoff),
        ));
    }
    let texture = match loader.color_param(node, "texture", None)? {
        Some(crate::textures::ColorParam::Texture(t)) => Some(t),
        Some(crate::textures::ColorParam::Constant(c)) => {
            return Err(Error::at(&node.loc, format!("spot: 'texture' must be a texture, got the constant {:?}", c)))
        }
        None => None,
    };
    node.check_all_used(&["intensity", "to_world", "cutoff_angle", "beam_width", "texture"])?;
    let frame = Frame::from_z(to_world.vector(Vec3::Z).normalize());
    Ok(Arc::new(SpotLight {
        intensity,
        position: to_world.point(Vec3::ZERO),
        frame,
        cutoff: cutoff.to_radians(),
        beam_width: beam.to_radians(),
        texture,
    }))
}

#[derive(Debug)]
pub struct SpotLight {
    pub intensity: Color,
    pub position: Vec3,
    pub frame: Frame,
    pub cutoff: f32,
    pub beam_width: f32,
    pub texture: Option<std::sync::Arc<dyn crate::textures::Texture>>,
}

impl SpotLight {
    /// Intensity toward a unit direction leaving the light (world space): texture times the
    /// angular falloff.
    pub fn falloff(&self, d: Vec3) -> Color {
        let l = self.frame.to_local(d);
        let cos_t = l.z;
        let (cos_cut, cos_beam) = (self.cutoff.cos(), self.beam_width.cos());
        if cos_t <= cos_cut {
            return Color::BLACK;
        }
        let mut c = self.intensity;
        if let Some(t) = &self.texture {
            let k = 0.5 / (cos_t * self.cutoff.tan());
            let uv = Vec2 { x: 0.5 + l.x * k, y: 0.5 + l.y * k };
            c *= t.eval(&SurfaceInteraction::at_point(self.position, d, uv, 0.0, 0));
        }
        if cos_t >= cos_beam {
            c
        } else {
            c * ((self.cutoff - cos_t.clamp(-1.0, 1.0).acos()) / (self.cutoff - self.beam_width)).clamp(0.0, 1.0)
        }
    }
}

impl Emitter for SpotLight {
    fn sample_direction(&self, _: &Geometry, r: &RefPoint, _: Vec2) -> Option<(DirectionSample, Color)> {
        let to = self.position - r.p;
        let dist2 = to.length_squared();
        if !(dist2 > 0.0) {
            return None;
        }
        let dist = dist2.sqrt();
        let d = to / dist;
        let f = self.falloff(-d);
        if f.is_black() {
            return None;
        }
        let ds = DirectionSample { p: self.position, n: Vec3::ZERO, uv: Vec2::default(), d, dist, pdf: 1.0, delta: true };
        Some((ds, f / dist2))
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
        // Full intensity over the inner cone, the linear ramp approximated at half intensity.
        let inner = 2.0 * PI * (1.0 - self.beam_width.cos());
        let ramp = 2.0 * PI * (self.beam_width.cos() - self.cutoff.cos());
        let tex = self.texture.as_ref().map(|t| t.mean().mean()).unwrap_or(1.0);
        self.intensity.mean() * tex * (inner + 0.5 * ramp)
    }
    fn sample_ray(&self, _: &Geometry, time: f32, _: Vec2, u_dir: Vec2) -> Option<EmitterRay> {
        let cos_cut = self.cutoff.cos();
        let d = self.frame.to_world(square_to_uniform_cone(u_dir, cos_cut));
        let weight = self.falloff(d) / square_to_uniform_cone_pdf(cos_cut);
        if weight.is_black() {
            return None;
        }
        Some(EmitterRay { ray: Ray::new(self.position, d, time), weight })
    }
    /// The texture's uv spectrum through the direction-to-uv map (Jacobian by central differences), plus the
    /// cone's falloff. On the linear ramp between `beam_width` and `cutoff_angle` (`r = cutoff − θ`): the
    /// Hessian of its log-intensity, `1/r²` radially and `cot θ / r` across (the cone's roundness), over 4π²
    /// — the exact limit of a small window's spectrum (a window on `e^{−q b²}` narrows by `2q`, on `1 + k a`
    /// it adds `k²`), `spot_ramp_spectrum_matches_its_falloff_measured_around_the_direction`. Inside the flat
    /// beam (and in a hard cone, `beam_width = cutoff_angle`): the cutoff edge as a window at that distance,
    /// `window_variance(r)` radially (on both axes on the axis; conservative: the beam is flat up to its kink
    /// at `beam_width`, and radially continuous with the ramp there).
    fn angular_spectrum(&self, d: Vec3) -> Option<super::TangentSpectrum> {
        use crate::frequency::operators::window_variance;
        let d = d.normalize();
        let l = self.frame.to_local(d);
        let theta = l.z.clamp(-1.0, 1.0).acos();
        if theta >= self.cutoff {
            return None;
        }
        let f = Frame::from_z(d);
        let r = (self.cutoff - theta) as f64;
        let axis = self.frame.n;
        let radial = axis - d * d.dot(axis);
        let k = 1.0 / (4.0 * std::f64::consts::PI * std::f64::consts::PI);
        let mut cov = if theta > self.beam_width && radial.length() > 1e-4 {
            // Radial unit vector e (towards larger θ) and its normal in the tangent plane.
            let e = -radial.normalize();
            let (a, b) = (e.dot(f.s) as f64, e.dot(f.t) as f64);
            let (along, across) = (k / (r * r), k / (r * (theta as f64).tan()));
            [[along * a * a + across * b * b, (along - across) * a * b], [(along - across) * a * b, along * b * b + across * a * a]]
        } else if radial.length() < 1e-4 {
            let w = window_variance(r);
            [[w, 0.0], [0.0, w]]
        } else {
            let e = radial.normalize();
            let (a, b) = (e.dot(f.s) as f64, e.dot(f.t) as f64);
            let w = window_variance(r);
            [[w * a * a, w * a * b], [w * a * b, w * b * b]]
        };
        if let Some(t) = &self.texture {
            let uv_of = |dir: Vec3| {
                let l = self.frame.to_local(dir);
                let k = 0.5 / (l.z * self.cutoff.tan());
                Some(Vec2 { x: 0.5 + l.x * k, y: 0.5 + l.y * k })
            };
            let uv = uv_of(d)?;
            if let Some(s_uv) = t.spectrum(&SurfaceInteraction::at_point(self.position, d, uv, 0.0, 0)) {
                let j = super::direction_jacobian(d, f.s, f.t, 1e-3, uv_of)?;
                cov = crate::frequency::linalg::add(&cov, &crate::frequency::linalg::congruence(&s_uv, &j));
            }
        }
        Some(super::TangentSpectrum { cov, s: f.s, t: f.t })
    }
}
