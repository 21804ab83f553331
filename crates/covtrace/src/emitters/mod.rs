//! Emitters. Direction sampling is "from a reference point": pick a point on (or direction
//! toward) the emitter and return the radiance arriving at the reference divided by the pdf.
pub mod area;
pub mod constant;
pub mod directional;
pub mod envmap;
pub mod point;
pub mod projector;
pub mod spot;
#[cfg(test)]
mod tests_spectra;
#[cfg(test)]
mod tests_oracle;

use crate::error::{Error, Result};
use crate::frequency::linalg::Mat2;
use crate::geometry::{Geometry, PositionSample, SurfaceInteraction};
use crate::math::{Frame, Ray};
use crate::math::warp::square_to_uniform_disk_concentric;
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use std::sync::Arc;
use crate::math::{Color, Vec2, Vec3};

/// The point that emitter sampling is done from.
#[derive(Clone, Copy, Debug)]
pub struct RefPoint {
    pub p: Vec3,
    /// Geometric normal at the point (zero for points in media / on the sensor).
    pub n: Vec3,
    pub time: f32,
}

#[derive(Clone, Copy, Debug)]
pub struct DirectionSample {
    /// Point on the emitter (for a directional emitter: far along the direction).
    pub p: Vec3,
    /// Emitter surface normal at p (zero when it has none).
    pub n: Vec3,
    /// Surface coordinates of p where the emitter's radiance needs them (untextured sphere lights
    /// sampled in their cone leave it zero).
    pub uv: Vec2,
    /// Unit direction from the reference point toward the emitter.
    pub d: Vec3,
    pub dist: f32,
    /// Solid-angle density at the reference point (1 for delta emitters).
    pub pdf: f32,
    /// True for point / directional emitters (no MIS with BSDF sampling).
    pub delta: bool,
}

/// A ray leaving an emitter (light tracing).
#[derive(Clone, Copy, Debug)]
pub struct EmitterRay {
    /// Origin already offset off the emitter's surface.
    pub ray: Ray,
    /// Emitted radiance times the cosine at the origin over the joint position-direction
    /// density (the power carried by the ray).
    pub weight: Color,
}

/// The scene's bounding sphere (center, radius), slightly enlarged as Mitsuba's, for
/// emitters at infinity.
pub fn scene_sphere(geom: &Geometry) -> (Vec3, f32) {
    let b = geom.bbox();
    if b.is_valid() {
        (b.center(), (b.extent().length() * 0.5 * (1.0 + 1e-4)).max(1e-4))
    } else {
        (Vec3::ZERO, 1e-4)
    }
}

/// A ray travelling along `d` that enters the scene's bounding sphere from a uniformly
/// sampled point of the disk facing `d`; returns it and the disk area.
pub fn ray_from_bounding_disk(geom: &Geometry, d: Vec3, u: Vec2, time: f32) -> (Ray, f32) {
    let (c, r) = scene_sphere(geom);
    let o = square_to_uniform_disk_concentric(u);
    let f = Frame::from_z(d);
    let origin = c + (f.to_world(Vec3 { x: o.x, y: o.y, z: 0.0 }) - d) * r;
    (Ray::new(origin, d, time), std::f32::consts::PI * r * r)
}

pub trait Emitter: Send + Sync + std::fmt::Debug {
    /// Sample a direction from `r`; returns the sample and radiance / pdf (zero if it does not
    /// reach `r`), without any visibility test.
    fn sample_direction(&self, geom: &Geometry, r: &RefPoint, u: Vec2) -> Option<(DirectionSample, Color)>;
    /// Solid-angle density of sampling the emitter point `ds.p` from `r` (non-delta emitters).
    fn pdf_direction(&self, geom: &Geometry, r: &RefPoint, ds: &DirectionSample) -> f32;
    /// Radiance leaving a surface emitter at `si` toward `si.wi_world`.
    fn eval(&self, si: &SurfaceInteraction) -> Color;
    /// Radiance from an environment emitter along a ray that escaped in direction `d`.
    fn eval_environment(&self, _d: Vec3) -> Color {
        Color::BLACK
    }
    /// `eval_environment(d)` and `pdf_direction` of the escaping ray's direction sample `ds`
    /// (direction `d`) in one call (an environment map finds its texel once for both).
    fn eval_environment_with_pdf(&self, geom: &Geometry, r: &RefPoint, ds: &DirectionSample) -> (Color, f32) {
        (self.eval_environment(ds.d), self.pdf_direction(geom, r, ds))
    }
    fn is_environment(&self) -> bool {
        false
    }
    fn is_delta(&self) -> bool;
    /// The shape this emitter is attached to (area lights).
    fn shape(&self) -> Option<u32> {
        None
    }
    /// Total emitted power estimate (W), for power-proportional selection.
    fn power(&self, geom: &Geometry) -> f32;
    /// Sample a ray leaving the emitter: position from `u_pos`, direction from `u_dir`.
    fn sample_ray(&self, geom: &Geometry, time: f32, u_pos: Vec2, u_dir: Vec2) -> Option<EmitterRay>;
    /// A point on a surface emitter, uniform by area (None for emitters without a surface).
    fn sample_position(&self, _geom: &Geometry, _time: f32, _u: Vec2) -> Option<PositionSample> {
        None
    }
    /// Spatial covariance (cycles² per scene unit², shading frame `(s, t)` of `si`, the emitter surface
    /// point with its parametrisation) of the emitted radiance's variation over the surface: a textured
    /// area light's radiance (3.48–3.49). None: uniform (the extent is a window the tracer takes from the
    /// shape; point lights are the infinite-frequency case).
    fn spatial_spectrum(&self, _si: &SurfaceInteraction) -> Option<Mat2> {
        None
    }
    /// Angular covariance (cycles² per unit tangent²) of the emission around the world direction `d` as
    /// the emitter's own lookup takes it (leaving the light for spot/projector, toward the environment for
    /// envmap; the sign does not change a covariance). None: constant in angle.
    fn angular_spectrum(&self, _d: Vec3) -> Option<TangentSpectrum> {
        None
    }
}

/// A 2×2 covariance on a tangent plane, with the orthonormal basis `(s, t)` it is expressed in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TangentSpectrum {
    pub cov: Mat2,
    pub s: Vec3,
    pub t: Vec3,
}

impl TangentSpectrum {
    /// The covariance in another orthonormal basis `(a, b)` of the same plane: coordinates transform by
    /// `R = [[a·s, b·s], [a·t, b·t]]` and `Σ' = Rᵀ Σ R`.
    pub fn in_basis(&self, a: Vec3, b: Vec3) -> Mat2 {
        let r = [[a.dot(self.s) as f64, b.dot(self.s) as f64], [a.dot(self.t) as f64, b.dot(self.t) as f64]];
        crate::frequency::linalg::congruence(&self.cov, &r)
    }
}

/// Jacobian `∂uv/∂(δ₁, δ₂)` of a direction-to-uv map at `d` along the tangent basis `(s, t)` (central
/// differences of step `h` radians).
pub(crate) fn direction_jacobian(d: Vec3, s: Vec3, t: Vec3, h: f32, uv: impl Fn(Vec3) -> Option<Vec2>) -> Option<Mat2> {
    let mut j = [[0.0; 2]; 2];
    for (k, e) in [s, t].into_iter().enumerate() {
        let p = uv((d + e * h).normalize())?;
        let m = uv((d - e * h).normalize())?;
        j[0][k] = ((p.x - m.x) / (2.0 * h)) as f64;
        j[1][k] = ((p.y - m.y) / (2.0 * h)) as f64;
    }
    Some(j)
}

/// Build an emitter plugin node; `shape` is the shape it is nested in (area lights).
pub fn load<L: PluginLoader + ?Sized>(node: &Node, shape: Option<u32>, loader: &mut L) -> Result<Arc<dyn Emitter>> {
    let e = match node.plugin.as_str() {
        "area" => area::load(node, shape, loader)?,
        "point" => point::load(node)?,
        "spot" => spot::load(node, loader)?,
        "directional" => directional::load(node)?,
        "constant" => constant::load(node)?,
        "envmap" => envmap::load(node)?,
        "projector" => projector::load(node, loader)?,
        _ => return Err(crate::scene::unsupported(node, SUPPORTED)),
    };
    if shape.is_none() && e.shape().is_some() {
        return Err(Error::at(&node.loc, format!("{} must be nested inside a shape", node.describe())));
    }
    Ok(e)
}

/// Supported emitter plugin types, for messages.
pub const SUPPORTED: &[&str] = &["area", "point", "spot", "directional", "constant", "envmap", "projector"];
