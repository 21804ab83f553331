//! `dielectric`: smooth glass interface (Fresnel-weighted mirror reflection and refraction),
//! two-sided. Parameters: `int_ior` (float or preset name, "bk7"), `ext_ior` (float or preset
//! name, "air"), `specular_reflectance` and `specular_transmittance` (color or texture, 1; for
//! realism leave them at 1). Radiance transported through the interface is scaled by η_ti² in
//! [`TransportMode::Radiance`].
use super::fresnel::{fresnel_dielectric, reflect, refract};
use super::ior::ior_param;
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::Result;
use crate::geometry::SurfaceInteraction;
use crate::math::{Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::ColorParam;
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let (eta, specular_reflectance, specular_transmittance) = load_smooth_interface(node, loader)?;
    Ok(Arc::new(Dielectric { eta, specular_reflectance, specular_transmittance }))
}

/// The parameters shared by `dielectric` and `thindielectric`: η = `int_ior`/`ext_ior` and the two
/// optional specular scales.
pub(crate) fn load_smooth_interface<L: PluginLoader + ?Sized>(
    node: &Node,
    loader: &mut L,
) -> Result<(f32, Option<ColorParam>, Option<ColorParam>)> {
    let int_ior = ior_param(node, "int_ior", "bk7")?;
    let ext_ior = ior_param(node, "ext_ior", "air")?;
    let specular_reflectance = loader.color_param(node, "specular_reflectance", None)?;
    let specular_transmittance = loader.color_param(node, "specular_transmittance", None)?;
    node.check_all_used(&["int_ior", "ext_ior", "specular_reflectance", "specular_transmittance"])?;
    Ok((int_ior / ext_ior, specular_reflectance, specular_transmittance))
}

#[derive(Debug)]
pub struct Dielectric {
    /// Interior over exterior index.
    pub eta: f32,
    pub specular_reflectance: Option<ColorParam>,
    pub specular_transmittance: Option<ColorParam>,
}

pub(crate) fn opt_eval(p: &Option<ColorParam>, si: &SurfaceInteraction) -> Color {
    match p {
        Some(p) => p.eval(si),
        None => Color::WHITE,
    }
}

impl Bsdf for Dielectric {
    fn flags(&self) -> BsdfFlags {
        BsdfFlags::DELTA_REFLECTION.union(BsdfFlags::DELTA_TRANSMISSION).union(BsdfFlags::TWO_SIDED)
    }
    fn eval(&self, _: &SurfaceInteraction, _: Vec3, _: Vec3, _: TransportMode) -> Color {
        Color::BLACK
    }
    fn pdf(&self, _: &SurfaceInteraction, _: Vec3, _: Vec3, _: TransportMode) -> f32 {
        0.0
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, _: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        let (r, cos_t, eta_it, eta_ti) = fresnel_dielectric(wi.z, self.eta);
        if u1 <= r {
            Some(BsdfSample {
                wo: reflect(wi),
                pdf: 1.0,
                weight: opt_eval(&self.specular_reflectance, si),
                lobe: BsdfFlags::DELTA_REFLECTION,
                eta: 1.0,
            })
        } else {
            let scale = if mode == TransportMode::Radiance { eta_ti * eta_ti } else { 1.0 };
            Some(BsdfSample {
                wo: refract(wi, cos_t, eta_ti),
                pdf: 1.0,
                weight: opt_eval(&self.specular_transmittance, si) * scale,
                lobe: BsdfFlags::DELTA_TRANSMISSION,
                eta: eta_it,
            })
        }
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        let (r, ..) = fresnel_dielectric(1.0, self.eta);
        opt_eval(&self.specular_reflectance, si) * r + opt_eval(&self.specular_transmittance, si) * (1.0 - r)
    }
    fn lobe_spectrum(&self, _: &SurfaceInteraction, _: BsdfFlags) -> LobeSpectrum {
        LobeSpectrum::Specular
    }
    /// Reflection: `specular_reflectance`, transmission: `specular_transmittance`.
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        if sampled.has(BsdfFlags::DELTA_TRANSMISSION) && !sampled.has(BsdfFlags::DELTA_REFLECTION) {
            super::opt_spectrum(&self.specular_transmittance, si)
        } else {
            super::opt_spectrum(&self.specular_reflectance, si)
        }
    }
}
