//! `thindielectric`: an infinitely thin glass sheet (two parallel interfaces, internal
//! reflections summed in closed form, no refraction offset: transmitted light continues along
//! -wi), two-sided. Parameters: `int_ior` ("bk7"), `ext_ior` ("air"), `specular_reflectance`,
//! `specular_transmittance` (color or texture, 1).
use super::dielectric::{load_smooth_interface, opt_eval};
use super::fresnel::{fresnel_dielectric, reflect};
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
    Ok(Arc::new(ThinDielectric { eta, specular_reflectance, specular_transmittance }))
}

#[derive(Debug)]
pub struct ThinDielectric {
    pub eta: f32,
    pub specular_reflectance: Option<ColorParam>,
    pub specular_transmittance: Option<ColorParam>,
}

impl ThinDielectric {
    /// Total reflectance of the sheet: R + T²R/(1 - R²) = 2R/(1 + R).
    pub fn reflectance(&self, cos_theta: f32) -> f32 {
        let r = fresnel_dielectric(cos_theta.abs(), self.eta).0;
        2.0 * r / (1.0 + r)
    }
}

impl Bsdf for ThinDielectric {
    fn flags(&self) -> BsdfFlags {
        BsdfFlags::DELTA_REFLECTION.union(BsdfFlags::DELTA_TRANSMISSION).union(BsdfFlags::TWO_SIDED)
    }
    fn eval(&self, _: &SurfaceInteraction, _: Vec3, _: Vec3, _: TransportMode) -> Color {
        Color::BLACK
    }
    fn pdf(&self, _: &SurfaceInteraction, _: Vec3, _: Vec3, _: TransportMode) -> f32 {
        0.0
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, _: Vec2, _: TransportMode) -> Option<BsdfSample> {
        let r = self.reflectance(wi.z);
        if u1 <= r {
            Some(BsdfSample {
                wo: reflect(wi),
                pdf: 1.0,
                weight: opt_eval(&self.specular_reflectance, si),
                lobe: BsdfFlags::DELTA_REFLECTION,
                eta: 1.0,
            })
        } else {
            Some(BsdfSample {
                wo: -wi,
                pdf: 1.0,
                weight: opt_eval(&self.specular_transmittance, si),
                lobe: BsdfFlags::DELTA_TRANSMISSION,
                eta: 1.0,
            })
        }
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        let r = self.reflectance(1.0);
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
