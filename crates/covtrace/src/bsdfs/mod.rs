//! BSDFs, in Mitsuba's convention: directions in the local shading frame, `wi` toward the
//! viewer (the side the path came from), `wo` sampled; `eval` includes the cosine |wo.z|.
#[cfg(test)]
pub(crate) mod chi2;
pub mod diffuse;

use crate::error::Result;
use crate::geometry::SurfaceInteraction;
use crate::math::{Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use std::sync::Arc;

/// Which way importance flows, for non-symmetric BSDFs (refraction scales radiance by η²).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransportMode {
    Radiance,
    Importance,
}

/// Lobe kinds as bit flags.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct BsdfFlags(pub u32);

impl BsdfFlags {
    pub const DIFFUSE_REFLECTION: BsdfFlags = BsdfFlags(1);
    pub const GLOSSY_REFLECTION: BsdfFlags = BsdfFlags(2);
    pub const DELTA_REFLECTION: BsdfFlags = BsdfFlags(4);
    pub const DIFFUSE_TRANSMISSION: BsdfFlags = BsdfFlags(8);
    pub const GLOSSY_TRANSMISSION: BsdfFlags = BsdfFlags(16);
    pub const DELTA_TRANSMISSION: BsdfFlags = BsdfFlags(32);
    /// Evaluated on both sides of the surface.
    pub const TWO_SIDED: BsdfFlags = BsdfFlags(64);
    pub const DELTA: BsdfFlags = BsdfFlags(4 | 32);
    pub const SMOOTH: BsdfFlags = BsdfFlags(1 | 2 | 8 | 16);

    #[inline]
    pub fn has(self, o: BsdfFlags) -> bool {
        self.0 & o.0 != 0
    }
    #[inline]
    pub fn union(self, o: BsdfFlags) -> BsdfFlags {
        BsdfFlags(self.0 | o.0)
    }
}

#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    /// Sampled direction, local frame.
    pub wo: Vec3,
    /// Solid-angle density (meaningless for delta lobes: set to 1 there).
    pub pdf: f32,
    /// eval(wi, wo) / pdf, including the cosine.
    pub weight: Color,
    /// The lobe that was sampled.
    pub lobe: BsdfFlags,
    /// Relative index of refraction along the sampled direction (1 for reflection).
    pub eta: f32,
}

/// What the frequency analysis needs to know about a BSDF lobe at a point (thesis 3.3.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LobeSpectrum {
    /// Lambertian: a Dirac spectrum in angle (removes all angular frequency).
    Diffuse,
    /// Normalised Phong lobe of this exponent (thesis B.1).
    Phong { exponent: f32 },
    /// Microfacet lobe with these alphas along the tangent frame's s and t.
    Microfacet { alpha_u: f32, alpha_v: f32 },
    /// Perfect mirror or refraction: the spectrum passes unchanged.
    Specular,
}

pub trait Bsdf: Send + Sync + std::fmt::Debug {
    fn flags(&self) -> BsdfFlags;
    /// f(wi, wo) |cos wo|.
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> Color;
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> f32;
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample>;
    /// Directional albedo estimate for AOVs and denoisers (the reflectance for diffuse).
    fn albedo(&self, si: &SurfaceInteraction) -> Color;
    /// The lobes' spectra for the frequency analysis.
    fn lobe_spectrum(&self, si: &SurfaceInteraction) -> LobeSpectrum;
}

/// Supported BSDF plugin types, for messages.
pub const SUPPORTED: &[&str] = &["diffuse"];

/// Build a BSDF plugin node (tag "bsdf"); nested BSDFs and textures come through `loader`.
pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let bsdf: Arc<dyn Bsdf> = match node.plugin.as_str() {
        "diffuse" => diffuse::load(node, loader)?,
        _ => return Err(crate::scene::unsupported(node, SUPPORTED)),
    };
    Ok(bsdf)
}
