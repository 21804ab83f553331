//! Emitters. Direction sampling is "from a reference point": pick a point on (or direction
//! toward) the emitter and return the radiance arriving at the reference divided by the pdf.
pub mod area;
pub mod constant;
pub mod directional;
pub mod point;
pub mod spot;

use crate::error::{Error, Result};
use crate::geometry::{Geometry, SurfaceInteraction};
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
    pub uv: Vec2,
    /// Unit direction from the reference point toward the emitter.
    pub d: Vec3,
    pub dist: f32,
    /// Solid-angle density at the reference point (1 for delta emitters).
    pub pdf: f32,
    /// True for point / directional emitters (no MIS with BSDF sampling).
    pub delta: bool,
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
}

/// Build an emitter plugin node; `shape` is the shape it is nested in (area lights).
pub fn load<L: PluginLoader + ?Sized>(node: &Node, shape: Option<u32>, loader: &mut L) -> Result<Arc<dyn Emitter>> {
    let e = match node.plugin.as_str() {
        "area" => area::load(node, shape, loader)?,
        "point" => point::load(node)?,
        "spot" => spot::load(node, loader)?,
        "directional" => directional::load(node)?,
        "constant" => constant::load(node)?,
        _ => return Err(crate::scene::unsupported(node, SUPPORTED)),
    };
    if shape.is_none() && e.shape().is_some() {
        return Err(Error::at(&node.loc, format!("{} must be nested inside a shape", node.describe())));
    }
    Ok(e)
}

/// Supported emitter plugin types, for messages.
pub const SUPPORTED: &[&str] = &["area", "point", "spot", "directional", "constant"];
