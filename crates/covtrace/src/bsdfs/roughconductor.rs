//! `roughconductor`: microfacet metal (Cook–Torrance with Smith masking), one-sided.
//! Parameters: `distribution` ("beckmann" default, "ggx"), `alpha` (float or texture, 0.1) or
//! both `alpha_u`, `alpha_v` (anisotropic, along the shading tangent and bitangent),
//! `sample_visible` (bool, true), `material` / `eta` / `k` as in `conductor` (default ideal
//! mirror), `specular_reflectance` (color or texture, 1).
use super::conductor::load_eta_k;
use super::fresnel::{fresnel_conductor_rgb, reflect_about};
use super::microfacet::{load_alphas, load_distribution, Microfacet, MicrofacetType};
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::Result;
use crate::geometry::SurfaceInteraction;
use crate::math::{Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::{ColorParam, FloatParam};
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let (eta, k) = load_eta_k(node, loader)?;
    let ty = load_distribution(node)?;
    let (alpha_u, alpha_v) = load_alphas(node, loader)?;
    let sample_visible = node.boolean("sample_visible", true)?;
    let specular_reflectance = loader.color_param(node, "specular_reflectance", None)?;
    node.check_all_used(&[
        "material",
        "eta",
        "k",
        "specular_reflectance",
        "distribution",
        "alpha",
        "alpha_u",
        "alpha_v",
        "sample_visible",
    ])?;
    Ok(Arc::new(RoughConductor { ty, alpha_u, alpha_v, sample_visible, eta, k, specular_reflectance }))
}

#[derive(Debug)]
pub struct RoughConductor {
    pub ty: MicrofacetType,
    pub alpha_u: FloatParam,
    pub alpha_v: FloatParam,
    pub sample_visible: bool,
    pub eta: ColorParam,
    pub k: ColorParam,
    pub specular_reflectance: Option<ColorParam>,
}

impl RoughConductor {
    #[inline]
    fn distr(&self, si: &SurfaceInteraction) -> Microfacet {
        Microfacet::new(self.ty, self.alpha_u.eval(si), self.alpha_v.eval(si), self.sample_visible)
    }
    #[inline]
    fn fresnel(&self, si: &SurfaceInteraction, cos_theta: f32) -> Color {
        let f = fresnel_conductor_rgb(cos_theta, self.eta.eval(si), self.k.eval(si));
        match &self.specular_reflectance {
            Some(s) => f * s.eval(si),
            None => f,
        }
    }
}

impl Bsdf for RoughConductor {
    fn flags(&self) -> BsdfFlags {
        BsdfFlags::GLOSSY_REFLECTION
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> Color {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return Color::BLACK;
        }
        let h = (wi + wo).normalize();
        let distr = self.distr(si);
        let d = distr.eval(h);
        if d == 0.0 {
            return Color::BLACK;
        }
        let g = distr.g(wi, wo, h);
        self.fresnel(si, wi.dot(h)) * (d * g / (4.0 * wi.z))
    }
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> f32 {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return 0.0;
        }
        let m = (wi + wo).normalize();
        if wi.dot(m) <= 0.0 || wo.dot(m) <= 0.0 {
            return 0.0;
        }
        let distr = self.distr(si);
        if self.sample_visible {
            distr.eval(m) * distr.g1(wi, m) / (4.0 * wi.z)
        } else {
            distr.pdf(wi, m) / (4.0 * wo.dot(m))
        }
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, _: f32, u2: Vec2, _: TransportMode) -> Option<BsdfSample> {
        if wi.z <= 0.0 {
            return None;
        }
        let distr = self.distr(si);
        let (m, mpdf) = distr.sample(wi, u2);
        let wo = reflect_about(wi, m);
        if mpdf == 0.0 || wo.z <= 0.0 || !mpdf.is_finite() {
            return None;
        }
        let w = if self.sample_visible {
            distr.g1(wo, m)
        } else {
            distr.g(wi, wo, m) * wi.dot(m) / (wi.z * m.z)
        };
        let pdf = mpdf / (4.0 * wo.dot(m));
        if !(pdf > 0.0) || w <= 0.0 {
            return None;
        }
        Some(BsdfSample { wo, pdf, weight: self.fresnel(si, wi.dot(m)) * w, lobe: BsdfFlags::GLOSSY_REFLECTION, eta: 1.0 })
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.fresnel(si, 1.0)
    }
    /// A textured alpha of local contrast ε reports the sharpest local lobe `α/(1+ε)` (3.50–3.51).
    fn lobe_spectrum(&self, si: &SurfaceInteraction, _: BsdfFlags) -> LobeSpectrum {
        let d = self.distr(si);
        let (alpha_u, alpha_v) = (super::sharpest_alpha(&self.alpha_u, si, d.alpha_u), super::sharpest_alpha(&self.alpha_v, si, d.alpha_v));
        LobeSpectrum::Microfacet { distribution: d.ty, alpha_u: alpha_u.max(1e-4), alpha_v: alpha_v.max(1e-4) }
    }
    /// `specular_reflectance` and the alphas' spatial part (3.50–3.51, peak `∝ 1/α²`: `a = 2ε`); the
    /// textured `eta`/`k` (Fresnel, a weak modulation) are not analysed.
    fn texture_spectrum(&self, si: &SurfaceInteraction, _: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        use crate::textures::spectrum::product;
        let rough = product(
            super::varying_roughness_spectrum(&self.alpha_u, si, 2.0),
            super::varying_roughness_spectrum(&self.alpha_v, si, 2.0),
        );
        product(super::opt_spectrum(&self.specular_reflectance, si), rough)
    }
}
