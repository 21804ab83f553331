//! `roughdielectric`: rough glass interface after Walter et al. 2007, "Microfacet Models for
//! Refraction through Rough Surfaces", two-sided, in Mitsuba 3's form (including the η²
//! radiance scaling of transmission). Parameters: `distribution` ("beckmann" default, "ggx"),
//! `alpha` (float or texture, 0.1) or both `alpha_u`, `alpha_v`, `sample_visible` (true; when
//! false the sampled roughness is widened by 1.2 - 0.2 sqrt|cos θi| as Walter suggests),
//! `int_ior` ("bk7"), `ext_ior` ("air"), `specular_reflectance`, `specular_transmittance`
//! (color or texture, 1).
use super::dielectric::opt_eval;
use super::fresnel::{fresnel_dielectric, reflect_about, refract_about};
use super::ior::ior_param;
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
    let int_ior = ior_param(node, "int_ior", "bk7")?;
    let ext_ior = ior_param(node, "ext_ior", "air")?;
    let ty = load_distribution(node)?;
    let (alpha_u, alpha_v) = load_alphas(node, loader)?;
    let sample_visible = node.boolean("sample_visible", true)?;
    let specular_reflectance = loader.color_param(node, "specular_reflectance", None)?;
    let specular_transmittance = loader.color_param(node, "specular_transmittance", None)?;
    node.check_all_used(&[
        "int_ior",
        "ext_ior",
        "specular_reflectance",
        "specular_transmittance",
        "distribution",
        "alpha",
        "alpha_u",
        "alpha_v",
        "sample_visible",
    ])?;
    Ok(Arc::new(RoughDielectric {
        eta: int_ior / ext_ior,
        ty,
        alpha_u,
        alpha_v,
        sample_visible,
        specular_reflectance,
        specular_transmittance,
    }))
}

#[derive(Debug)]
pub struct RoughDielectric {
    /// Interior over exterior index.
    pub eta: f32,
    pub ty: MicrofacetType,
    pub alpha_u: FloatParam,
    pub alpha_v: FloatParam,
    pub sample_visible: bool,
    pub specular_reflectance: Option<ColorParam>,
    pub specular_transmittance: Option<ColorParam>,
}

impl RoughDielectric {
    #[inline]
    fn distr(&self, si: &SurfaceInteraction) -> Microfacet {
        Microfacet::new(self.ty, self.alpha_u.eval(si), self.alpha_v.eval(si), self.sample_visible)
    }
    /// The distribution normals are drawn from (widened without visible sampling).
    #[inline]
    fn sample_distr(&self, distr: &Microfacet, cos_theta_i: f32) -> Microfacet {
        let mut d = *distr;
        if !self.sample_visible {
            d.scale_alpha(1.2 - 0.2 * cos_theta_i.abs().sqrt());
        }
        d
    }
    /// Generalised half vector (pointing up), relative index on wi's side and whether this
    /// is reflection; None when degenerate or when a side test fails.
    #[inline]
    fn half_vector(&self, wi: Vec3, wo: Vec3) -> Option<(Vec3, f32, bool)> {
        let (ci, co) = (wi.z, wo.z);
        if ci == 0.0 {
            return None;
        }
        let is_reflect = ci * co > 0.0;
        let eta = if ci > 0.0 { self.eta } else { 1.0 / self.eta };
        let h = wi + wo * if is_reflect { 1.0 } else { eta };
        let len2 = h.length_squared();
        if !(len2 > 0.0) || !len2.is_finite() {
            return None;
        }
        let mut m = h / len2.sqrt();
        if m.z < 0.0 {
            m = -m;
        }
        if wi.dot(m) * ci <= 0.0 || wo.dot(m) * co <= 0.0 {
            return None;
        }
        Some((m, eta, is_reflect))
    }
}

impl Bsdf for RoughDielectric {
    fn flags(&self) -> BsdfFlags {
        BsdfFlags::GLOSSY_REFLECTION.union(BsdfFlags::GLOSSY_TRANSMISSION).union(BsdfFlags::TWO_SIDED)
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> Color {
        let (m, eta, is_reflect) = match self.half_vector(wi, wo) {
            Some(h) => h,
            None => return Color::BLACK,
        };
        let distr = self.distr(si);
        let d = distr.eval(m);
        if d == 0.0 {
            return Color::BLACK;
        }
        let f = fresnel_dielectric(wi.dot(m), self.eta).0;
        let g = distr.g(wi, wo, m);
        let ci = wi.z;
        if is_reflect {
            opt_eval(&self.specular_reflectance, si) * (f * d * g / (4.0 * ci.abs()))
        } else {
            let scale = if mode == TransportMode::Radiance { 1.0 / (eta * eta) } else { 1.0 };
            let (dim, dom) = (wi.dot(m), wo.dot(m));
            let denom = dim + eta * dom;
            let v = (scale * (1.0 - f) * d * g * eta * eta * dim * dom / (ci * denom * denom)).abs();
            opt_eval(&self.specular_transmittance, si) * v
        }
    }
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> f32 {
        let (m, eta, is_reflect) = match self.half_vector(wi, wo) {
            Some(h) => h,
            None => return 0.0,
        };
        let dom = wo.dot(m);
        let dh_dwo = if is_reflect {
            1.0 / (4.0 * dom)
        } else {
            let denom = wi.dot(m) + eta * dom;
            eta * eta * dom / (denom * denom)
        };
        let distr = self.distr(si);
        let sd = self.sample_distr(&distr, wi.z);
        let wi_up = if wi.z < 0.0 { -wi } else { wi };
        let f = fresnel_dielectric(wi.dot(m), self.eta).0;
        let prob = sd.pdf(wi_up, m) * if is_reflect { f } else { 1.0 - f };
        (prob * dh_dwo).abs()
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        let ci = wi.z;
        if ci == 0.0 {
            return None;
        }
        let distr = self.distr(si);
        let sd = self.sample_distr(&distr, ci);
        let wi_up = if ci < 0.0 { -wi } else { wi };
        let (m, mpdf) = sd.sample(wi_up, u2);
        if !(mpdf > 0.0) || !mpdf.is_finite() {
            return None;
        }
        let dim = wi.dot(m);
        let (f, cos_t, eta_it, eta_ti) = fresnel_dielectric(dim, self.eta);
        let (wo, mut weight, lobe, eta, prob, dwh_dwo) = if u1 <= f {
            let wo = reflect_about(wi, m);
            if ci * wo.z <= 0.0 {
                return None;
            }
            let w = opt_eval(&self.specular_reflectance, si);
            (wo, w, BsdfFlags::GLOSSY_REFLECTION, 1.0, f, 1.0 / (4.0 * wo.dot(m)))
        } else {
            let wo = refract_about(wi, m, cos_t, eta_ti);
            if ci * wo.z >= 0.0 {
                return None;
            }
            let scale = if mode == TransportMode::Radiance { eta_ti * eta_ti } else { 1.0 };
            let w = opt_eval(&self.specular_transmittance, si) * scale;
            let dom = wo.dot(m);
            let denom = dim + eta_it * dom;
            (wo, w, BsdfFlags::GLOSSY_TRANSMISSION, eta_it, 1.0 - f, eta_it * eta_it * dom / (denom * denom))
        };
        let masking = if self.sample_visible {
            sd.g1(wo, m)
        } else {
            // D G |wi.m| / (|cos θi| × density of m), the sampled distribution being widened.
            distr.eval(m) * distr.g(wi, wo, m) * dim.abs() / (ci.abs() * mpdf)
        };
        weight *= masking;
        let pdf = (prob * mpdf * dwh_dwo).abs();
        if !(pdf > 0.0) || !pdf.is_finite() || masking <= 0.0 {
            return None;
        }
        Some(BsdfSample { wo, pdf, weight, lobe, eta })
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        let (r, ..) = fresnel_dielectric(1.0, self.eta);
        opt_eval(&self.specular_reflectance, si) * r + opt_eval(&self.specular_transmittance, si) * (1.0 - r)
    }
    /// Glossy reflection → `Microfacet`; glossy transmission → `MicrofacetTransmission`. A connection
    /// (both lobes) gets the sharper of the two at normal incidence.
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        let mut d = self.distr(si);
        d.alpha_u = super::sharpest_alpha(&self.alpha_u, si, d.alpha_u).max(1e-4);
        d.alpha_v = super::sharpest_alpha(&self.alpha_v, si, d.alpha_v).max(1e-4);
        let r = LobeSpectrum::Microfacet { distribution: d.ty, alpha_u: d.alpha_u, alpha_v: d.alpha_v };
        let t = LobeSpectrum::MicrofacetTransmission { distribution: d.ty, alpha_u: d.alpha_u, alpha_v: d.alpha_v, eta: self.eta };
        let lobes = super::lobes_in(sampled, self.flags());
        match (lobes.has(BsdfFlags::GLOSSY_REFLECTION), lobes.has(BsdfFlags::GLOSSY_TRANSMISSION)) {
            (true, false) => r,
            (false, true) => t,
            _ => r.sharper(t),
        }
    }
    /// Reflection: `specular_reflectance`, transmission: `specular_transmittance`, with the alphas'
    /// spatial part (3.50–3.51, `a = 2ε`).
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        use crate::textures::spectrum::product;
        let rough = product(
            super::varying_roughness_spectrum(&self.alpha_u, si, 2.0),
            super::varying_roughness_spectrum(&self.alpha_v, si, 2.0),
        );
        let tex = if super::lobes_in(sampled, self.flags()).has(BsdfFlags::GLOSSY_TRANSMISSION) && !sampled.has(BsdfFlags::GLOSSY_REFLECTION) {
            super::opt_spectrum(&self.specular_transmittance, si)
        } else {
            super::opt_spectrum(&self.specular_reflectance, si)
        };
        product(tex, rough)
    }
}
