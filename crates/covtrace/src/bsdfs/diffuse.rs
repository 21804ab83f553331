//! `diffuse`: Lambertian reflection. Parameters: `reflectance` (color or texture, 0.5).
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::geometry::SurfaceInteraction;
use crate::math::warp::{square_to_cosine_hemisphere, square_to_cosine_hemisphere_pdf};
use crate::math::{Color, Vec2, Vec3};
use crate::error::Result;
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::ColorParam;
use std::sync::Arc;
use std::f32::consts::FRAC_1_PI;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let reflectance = loader.color_param(node, "reflectance", Some(Color::splat(0.5)))?.unwrap();
    node.check_all_used(&["reflectance"])?;
    Ok(Arc::new(Diffuse { reflectance }))
}

#[derive(Debug)]
pub struct Diffuse {
    pub reflectance: ColorParam,
}

impl Bsdf for Diffuse {
    fn flags(&self) -> BsdfFlags {
        BsdfFlags::DIFFUSE_REFLECTION
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> Color {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return Color::BLACK;
        }
        self.reflectance.eval(si) * (FRAC_1_PI * wo.z)
    }
    fn pdf(&self, _: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> f32 {
        if wi.z <= 0.0 {
            return 0.0;
        }
        square_to_cosine_hemisphere_pdf(wo)
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, _: f32, u2: Vec2, _: TransportMode) -> Option<BsdfSample> {
        if wi.z <= 0.0 {
            return None;
        }
        let wo = square_to_cosine_hemisphere(u2);
        let pdf = square_to_cosine_hemisphere_pdf(wo);
        if pdf <= 0.0 {
            return None;
        }
        Some(BsdfSample { wo, pdf, weight: self.reflectance.eval(si), lobe: BsdfFlags::DIFFUSE_REFLECTION, eta: 1.0 })
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.reflectance.eval(si)
    }
    fn lobe_spectrum(&self, _: &SurfaceInteraction, _: BsdfFlags) -> LobeSpectrum {
        LobeSpectrum::Diffuse
    }
    fn texture_spectrum(&self, si: &SurfaceInteraction, _: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        self.reflectance.spectrum(si)
    }
}
