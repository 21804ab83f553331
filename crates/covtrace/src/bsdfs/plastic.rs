//! `plastic`: a diffuse base under a smooth dielectric coating (Mitsuba's model: specular
//! Fresnel reflection plus a diffuse term scaled by the entering and leaving transmittances,
//! 1/η², and the internal re-reflection series), one-sided. Parameters: `diffuse_reflectance`
//! (color or texture, 0.5), `specular_reflectance` (color or texture, 1), `int_ior` (float or
//! preset, "polypropylene"), `ext_ior` ("air"), `nonlinear` (bool, false: divide by
//! 1 - Fdr so the texture color is preserved; true: by 1 - ρ·Fdr, which saturates colors as
//! real internal scattering does).
use super::dielectric::opt_eval;
use super::fresnel::{fresnel_dielectric, fresnel_diffuse_reflectance, reflect};
use super::ior::ior_param;
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::warp::{square_to_cosine_hemisphere, square_to_cosine_hemisphere_pdf};
use crate::math::{Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::ColorParam;
use std::sync::Arc;

/// The coating's indices: both positive and different, as Mitsuba requires.
pub(crate) fn coating_eta(node: &Node) -> Result<f32> {
    let int_ior = ior_param(node, "int_ior", "polypropylene")?;
    let ext_ior = ior_param(node, "ext_ior", "air")?;
    if int_ior == ext_ior {
        return Err(Error::at(&node.loc, format!("{}: int_ior and ext_ior must differ", node.describe())));
    }
    Ok(int_ior / ext_ior)
}

/// Mitsuba's sampling weight of the specular lobe: mean specular / (mean diffuse + mean specular).
pub(crate) fn specular_sampling_weight(diffuse: &ColorParam, specular: &Option<ColorParam>) -> f32 {
    let d = diffuse.mean().mean();
    let s = specular.as_ref().map(|s| s.mean().mean()).unwrap_or(1.0);
    let w = s / (d + s);
    if w.is_finite() {
        w
    } else {
        0.5
    }
}

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let eta = coating_eta(node)?;
    let diffuse_reflectance =
        loader.color_or(node, "diffuse_reflectance", Color::splat(0.5))?;
    let specular_reflectance = loader.color_param(node, "specular_reflectance", None)?;
    let nonlinear = node.boolean("nonlinear", false)?;
    node.check_all_used(&["diffuse_reflectance", "specular_reflectance", "int_ior", "ext_ior", "nonlinear"])?;
    Ok(Arc::new(Plastic::new(eta, diffuse_reflectance, specular_reflectance, nonlinear)))
}

#[derive(Debug)]
pub struct Plastic {
    pub eta: f32,
    pub diffuse_reflectance: ColorParam,
    pub specular_reflectance: Option<ColorParam>,
    pub nonlinear: bool,
    inv_eta2: f32,
    fdr_int: f32,
    specular_sampling_weight: f32,
}

impl Plastic {
    pub fn new(eta: f32, diffuse_reflectance: ColorParam, specular_reflectance: Option<ColorParam>, nonlinear: bool) -> Plastic {
        let specular_sampling_weight = specular_sampling_weight(&diffuse_reflectance, &specular_reflectance);
        Plastic {
            eta,
            diffuse_reflectance,
            specular_reflectance,
            nonlinear,
            inv_eta2: 1.0 / (eta * eta),
            fdr_int: fresnel_diffuse_reflectance(1.0 / eta),
            specular_sampling_weight,
        }
    }

    /// Probability of picking the specular lobe given the transmittance t_i at wi.
    #[inline]
    fn prob_specular(&self, t_i: f32) -> f32 {
        let ps = (1.0 - t_i) * self.specular_sampling_weight;
        let pd = t_i * (1.0 - self.specular_sampling_weight);
        ps / (ps + pd)
    }

    /// Diffuse term without the cosine and 1/π: ρ/(1 - Fdr) (or 1 - ρ Fdr) · t_i t_o / η².
    #[inline]
    fn diffuse(&self, si: &SurfaceInteraction, t_i: f32, t_o: f32) -> Color {
        let rho = self.diffuse_reflectance.eval(si);
        let d = if self.nonlinear {
            Color::from_array([
                rho.r / (1.0 - rho.r * self.fdr_int),
                rho.g / (1.0 - rho.g * self.fdr_int),
                rho.b / (1.0 - rho.b * self.fdr_int),
            ])
        } else {
            rho / (1.0 - self.fdr_int)
        };
        d * (self.inv_eta2 * t_i * t_o)
    }
}

impl Bsdf for Plastic {
    fn flags(&self) -> BsdfFlags {
        BsdfFlags::DELTA_REFLECTION.union(BsdfFlags::DIFFUSE_REFLECTION)
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> Color {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return Color::BLACK;
        }
        let t_i = 1.0 - fresnel_dielectric(wi.z, self.eta).0;
        let t_o = 1.0 - fresnel_dielectric(wo.z, self.eta).0;
        self.diffuse(si, t_i, t_o) * square_to_cosine_hemisphere_pdf(wo)
    }
    fn pdf(&self, _: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> f32 {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return 0.0;
        }
        let t_i = 1.0 - fresnel_dielectric(wi.z, self.eta).0;
        (1.0 - self.prob_specular(t_i)) * square_to_cosine_hemisphere_pdf(wo)
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, _: TransportMode) -> Option<BsdfSample> {
        if wi.z <= 0.0 {
            return None;
        }
        let f_i = fresnel_dielectric(wi.z, self.eta).0;
        let t_i = 1.0 - f_i;
        let ps = self.prob_specular(t_i);
        if u1 < ps {
            let weight = opt_eval(&self.specular_reflectance, si) * (f_i / ps);
            Some(BsdfSample { wo: reflect(wi), pdf: 1.0, weight, lobe: BsdfFlags::DELTA_REFLECTION, eta: 1.0 })
        } else {
            let wo = square_to_cosine_hemisphere(u2);
            let pdf_c = square_to_cosine_hemisphere_pdf(wo);
            if !(pdf_c > 0.0) || wo.z <= 0.0 {
                return None;
            }
            let pd = 1.0 - ps;
            let t_o = 1.0 - fresnel_dielectric(wo.z, self.eta).0;
            let weight = self.diffuse(si, t_i, t_o) / pd;
            Some(BsdfSample { wo, pdf: pd * pdf_c, weight, lobe: BsdfFlags::DIFFUSE_REFLECTION, eta: 1.0 })
        }
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.diffuse_reflectance.eval(si)
    }
    /// Diffuse base → `Diffuse`; the smooth coating (or a connection, conservative) → `Specular`.
    fn lobe_spectrum(&self, _: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        if super::lobes_in(sampled, self.flags()).has(BsdfFlags::DELTA_REFLECTION) {
            LobeSpectrum::Specular
        } else {
            LobeSpectrum::Diffuse
        }
    }
    /// Diffuse base: `diffuse_reflectance`; coating: `specular_reflectance`.
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        if super::lobes_in(sampled, self.flags()).has(BsdfFlags::DELTA_REFLECTION) {
            super::opt_spectrum(&self.specular_reflectance, si)
        } else {
            self.diffuse_reflectance.spectrum(si)
        }
    }
}
