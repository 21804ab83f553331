//! `conductor`: smooth metal (perfect mirror with the conductor Fresnel term), one-sided.
//! Parameters: `material` (string preset, see [`super::ior::CONDUCTOR_PRESETS`]; default
//! "none" = ideal mirror, eta 0 and k 1), or `eta` and `k` (color or texture, default 0 and 1;
//! not together with `material`), `specular_reflectance` (color or texture, 1).
use super::fresnel::{fresnel_conductor_rgb, reflect};
use super::ior::{conductor_preset, conductor_preset_names};
use super::microfacet::has_param;
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::{Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::ColorParam;
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let (eta, k) = load_eta_k(node, loader)?;
    let specular_reflectance = loader.color_param(node, "specular_reflectance", None)?;
    node.check_all_used(&["material", "eta", "k", "specular_reflectance"])?;
    Ok(Arc::new(Conductor { eta, k, specular_reflectance }))
}

/// `material` or `eta`/`k`, with Mitsuba's rules.
pub fn load_eta_k<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<(ColorParam, ColorParam)> {
    let material = node.string("material", "none")?;
    if has_param(node, "eta") || material == "none" {
        if material != "none" {
            return Err(Error::at(&node.loc, format!("{}: specify either (eta, k) or material, not both", node.describe())));
        }
        let eta = loader.color_or(node, "eta", Color::splat(0.0))?;
        let k = loader.color_or(node, "k", Color::splat(1.0))?;
        Ok((eta, k))
    } else {
        match conductor_preset(&material) {
            Some((e, k)) => Ok((ColorParam::Constant(e), ColorParam::Constant(k))),
            None => {
                let loc = node.get("material").map(|p| p.loc.clone()).unwrap_or_else(|| node.loc.clone());
                Err(Error::at(
                    &loc,
                    format!(
                        "{}: unknown conductor material '{}'; supported presets: {}",
                        node.describe(),
                        material,
                        conductor_preset_names()
                    ),
                ))
            }
        }
    }
}

#[derive(Debug)]
pub struct Conductor {
    pub eta: ColorParam,
    pub k: ColorParam,
    pub specular_reflectance: Option<ColorParam>,
}

impl Conductor {
    fn reflectance(&self, si: &SurfaceInteraction, cos_theta: f32) -> Color {
        let f = fresnel_conductor_rgb(cos_theta, self.eta.eval(si), self.k.eval(si));
        match &self.specular_reflectance {
            Some(s) => f * s.eval(si),
            None => f,
        }
    }
}

impl Bsdf for Conductor {
    fn flags(&self) -> BsdfFlags {
        BsdfFlags::DELTA_REFLECTION
    }
    fn eval(&self, _: &SurfaceInteraction, _: Vec3, _: Vec3, _: TransportMode) -> Color {
        Color::BLACK
    }
    fn pdf(&self, _: &SurfaceInteraction, _: Vec3, _: Vec3, _: TransportMode) -> f32 {
        0.0
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, _: f32, _: Vec2, _: TransportMode) -> Option<BsdfSample> {
        if wi.z <= 0.0 {
            return None;
        }
        Some(BsdfSample {
            wo: reflect(wi),
            pdf: 1.0,
            weight: self.reflectance(si, wi.z),
            lobe: BsdfFlags::DELTA_REFLECTION,
            eta: 1.0,
        })
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.reflectance(si, 1.0)
    }
    fn lobe_spectrum(&self, _: &SurfaceInteraction, _: BsdfFlags) -> LobeSpectrum {
        LobeSpectrum::Specular
    }
    /// `specular_reflectance` (textured `eta`/`k` are not analysed).
    fn texture_spectrum(&self, si: &SurfaceInteraction, _: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        super::opt_spectrum(&self.specular_reflectance, si)
    }
}
