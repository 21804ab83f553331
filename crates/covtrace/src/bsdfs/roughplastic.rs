//! `roughplastic`: a diffuse base under a rough dielectric coating, Mitsuba 3's model: the
//! glossy term is a microfacet dielectric reflection, the diffuse term is
//! ρ/(1 - Fdr_int) (or ρ/(1 - ρ·Fdr_int) with `nonlinear`) · T(cos θi) T(cos θo) / (π η²), where
//! T is the rough interface's directional transmittance tabulated at 64 cosines and Fdr_int
//! the hemispherical average of its internal reflectance (both integrated numerically when
//! the plugin loads, as Mitsuba does, and cached per (distribution, alpha, eta)). One-sided,
//! isotropic only. Parameters: `distribution` ("beckmann" default, "ggx"), `alpha` (float,
//! 0.1; `alpha_u`/`alpha_v` only if equal), `sample_visible` (true), `int_ior`
//! ("polypropylene"), `ext_ior` ("air"), `diffuse_reflectance` (color or texture, 0.5),
//! `specular_reflectance` (color or texture, 1), `nonlinear` (false).
use super::dielectric::opt_eval;
use super::fresnel::{fresnel_dielectric, reflect_about};
use super::microfacet::{eval_reflectance, eval_transmittance, load_distribution, Microfacet, MicrofacetType};
use super::plastic::{coating_eta, specular_sampling_weight};
use super::{Bsdf, BsdfFlags, BsdfSample, ConnectionLobes, LobeSpectrum, TransportMode};
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::warp::{square_to_cosine_hemisphere, square_to_cosine_hemisphere_pdf};
use crate::math::{vec3, Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::ColorParam;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// Resolution of the transmittance table over cos θ ∈ [0, 1] (Mitsuba's value).
pub const TRANSMITTANCE_RES: usize = 64;

/// The rough interface's precomputed terms.
#[derive(Debug)]
pub struct CoatingTables {
    /// T(μ) at μ = i/63 (μ = 1e-6 for i = 0).
    pub external_transmittance: [f32; TRANSMITTANCE_RES],
    /// 2 · mean over the same μ of R_int(μ)·μ (Mitsuba's estimate of Fdr from inside).
    pub internal_reflectance: f32,
}

impl CoatingTables {
    pub fn compute(ty: MicrofacetType, alpha: f32, eta: f32) -> CoatingTables {
        let distr = Microfacet::new(ty, alpha, alpha, true);
        // The cosines in parallel (the load's main cost), summed in order afterwards.
        let terms: Vec<(f32, f32)> = (0..TRANSMITTANCE_RES)
            .into_par_iter()
            .map(|i| {
                let mu = (i as f32 / (TRANSMITTANCE_RES - 1) as f32).max(1e-6);
                let wi = vec3((1.0 - mu * mu).sqrt(), 0.0, mu);
                (eval_transmittance(&distr, wi, eta), eval_reflectance(&distr, wi, 1.0 / eta) * mu)
            })
            .collect();
        let mut external_transmittance = [0.0; TRANSMITTANCE_RES];
        let mut internal = 0.0f64;
        for (t, &(ti, ri)) in external_transmittance.iter_mut().zip(&terms) {
            *t = ti;
            internal += ri as f64;
        }
        CoatingTables { external_transmittance, internal_reflectance: (2.0 * internal / TRANSMITTANCE_RES as f64) as f32 }
    }

    /// Shared tables, computed once per (distribution, alpha, eta).
    pub fn cached(ty: MicrofacetType, alpha: f32, eta: f32) -> Arc<CoatingTables> {
        static CACHE: OnceLock<Mutex<HashMap<(MicrofacetType, u32, u32), Arc<CoatingTables>>>> = OnceLock::new();
        let key = (ty, alpha.to_bits(), eta.to_bits());
        let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
        if let Some(t) = cache.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
            return t.clone();
        }
        let t = Arc::new(CoatingTables::compute(ty, alpha, eta));
        cache.lock().unwrap_or_else(|e| e.into_inner()).insert(key, t.clone());
        t
    }

    /// Linear interpolation in the table (Mitsuba's `lerp_gather`).
    #[inline]
    pub fn transmittance(&self, cos_theta: f32) -> f32 {
        let x = cos_theta.clamp(0.0, 1.0) * (TRANSMITTANCE_RES - 1) as f32;
        let i = (x as usize).min(TRANSMITTANCE_RES - 2);
        let w1 = x - i as f32;
        (1.0 - w1) * self.external_transmittance[i] + w1 * self.external_transmittance[i + 1]
    }
}

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let eta = coating_eta(node)?;
    let ty = load_distribution(node)?;
    let alpha = match (node.float_opt("alpha")?, node.float_opt("alpha_u")?, node.float_opt("alpha_v")?) {
        (Some(a), None, None) => a as f32,
        (None, None, None) => 0.1,
        (None, Some(u), Some(v)) if u == v => u as f32,
        (None, Some(_), Some(_)) => {
            return Err(Error::at(&node.loc, format!("{}: anisotropic roughness is not supported by roughplastic", node.describe())))
        }
        (Some(_), _, _) => {
            return Err(Error::at(&node.loc, format!("{}: specify either 'alpha' or 'alpha_u'/'alpha_v'", node.describe())))
        }
        _ => return Err(Error::at(&node.loc, format!("{}: both 'alpha_u' and 'alpha_v' must be specified", node.describe()))),
    };
    let sample_visible = node.boolean("sample_visible", true)?;
    let diffuse_reflectance =
        loader.color_or(node, "diffuse_reflectance", Color::splat(0.5))?;
    let specular_reflectance = loader.color_param(node, "specular_reflectance", None)?;
    let nonlinear = node.boolean("nonlinear", false)?;
    node.check_all_used(&[
        "diffuse_reflectance",
        "specular_reflectance",
        "int_ior",
        "ext_ior",
        "nonlinear",
        "distribution",
        "alpha",
        "sample_visible",
    ])?;
    Ok(Arc::new(RoughPlastic::new(ty, alpha, sample_visible, eta, diffuse_reflectance, specular_reflectance, nonlinear)))
}

#[derive(Debug)]
pub struct RoughPlastic {
    pub distr: Microfacet,
    pub eta: f32,
    pub diffuse_reflectance: ColorParam,
    pub specular_reflectance: Option<ColorParam>,
    pub nonlinear: bool,
    pub tables: Arc<CoatingTables>,
    inv_eta2: f32,
    specular_sampling_weight: f32,
}

impl RoughPlastic {
    pub fn new(
        ty: MicrofacetType,
        alpha: f32,
        sample_visible: bool,
        eta: f32,
        diffuse_reflectance: ColorParam,
        specular_reflectance: Option<ColorParam>,
        nonlinear: bool,
    ) -> RoughPlastic {
        let distr = Microfacet::new(ty, alpha, alpha, sample_visible);
        // The tables use the clamped roughness and visible sampling, like Mitsuba's.
        let tables = CoatingTables::cached(ty, distr.alpha_u, eta);
        let specular_sampling_weight = specular_sampling_weight(&diffuse_reflectance, &specular_reflectance);
        RoughPlastic {
            distr,
            eta,
            diffuse_reflectance,
            specular_reflectance,
            nonlinear,
            tables,
            inv_eta2: 1.0 / (eta * eta),
            specular_sampling_weight,
        }
    }

    #[inline]
    fn prob_specular(&self, cos_theta_i: f32) -> f32 {
        let t_i = self.tables.transmittance(cos_theta_i);
        let ps = (1.0 - t_i) * self.specular_sampling_weight;
        let pd = t_i * (1.0 - self.specular_sampling_weight);
        ps / (ps + pd)
    }
}

impl RoughPlastic {
    /// The coating's and the base's terms of `eval` (both times cos θo), for `wi.z, wo.z > 0`.
    #[inline]
    fn eval_lobes(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3) -> (Color, Color) {
        let h = (wo + wi).normalize();
        let d = self.distr.eval(h);
        self.eval_lobes_at(si, wi, wo, h, d, self.distr.g1(wi, h))
    }

    /// [`RoughPlastic::eval_lobes`] given the half vector `h`, `D(h)` and `G1(wi, h)` (shared with `pdf`).
    #[inline(always)]
    fn eval_lobes_at(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, h: Vec3, d: f32, g1_wi: f32) -> (Color, Color) {
        let f = fresnel_dielectric(wi.dot(h), self.eta).0;
        let g = g1_wi * self.distr.g1(wo, h);
        let spec = opt_eval(&self.specular_reflectance, si) * (f * d * g / (4.0 * wi.z));
        let t_i = self.tables.transmittance(wi.z);
        let t_o = self.tables.transmittance(wo.z);
        let rho = self.diffuse_reflectance.eval(si);
        let fdr = self.tables.internal_reflectance;
        let diff = if self.nonlinear {
            Color::from_array([rho.r / (1.0 - rho.r * fdr), rho.g / (1.0 - rho.g * fdr), rho.b / (1.0 - rho.b * fdr)])
        } else {
            rho / (1.0 - fdr)
        };
        (spec, diff * (std::f32::consts::FRAC_1_PI * self.inv_eta2 * wo.z * t_i * t_o))
    }
}

impl RoughPlastic {
    /// The density of `sample` given `h`, `D(h)` and `G1(wi, h)` (wi.z, wo.z > 0).
    #[inline(always)]
    fn pdf_at(&self, wi: Vec3, wo: Vec3, h: Vec3, d: f32, g1_wi: f32) -> f32 {
        let ps = self.prob_specular(wi.z);
        let p_spec = if self.distr.sample_visible {
            d * g1_wi / (4.0 * wi.z)
        } else {
            d * h.z / (4.0 * wo.dot(h))
        };
        ps * p_spec + (1.0 - ps) * square_to_cosine_hemisphere_pdf(wo)
    }
}

impl Bsdf for RoughPlastic {
    fn flags(&self) -> BsdfFlags {
        BsdfFlags::GLOSSY_REFLECTION.union(BsdfFlags::DIFFUSE_REFLECTION)
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> Color {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return Color::BLACK;
        }
        let (spec, diff) = self.eval_lobes(si, wi, wo);
        spec + diff
    }
    fn pdf(&self, _: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> f32 {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return 0.0;
        }
        let h = (wo + wi).normalize();
        let d = self.distr.eval(h);
        self.pdf_at(wi, wo, h, d, self.distr.g1(wi, h))
    }
    fn eval_pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> (Color, f32) {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return (Color::BLACK, 0.0);
        }
        let h = (wo + wi).normalize();
        let d = self.distr.eval(h);
        let g1_wi = self.distr.g1(wi, h);
        let (spec, diff) = self.eval_lobes_at(si, wi, wo, h, d, g1_wi);
        (spec + diff, self.pdf_at(wi, wo, h, d, g1_wi))
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        if wi.z <= 0.0 {
            return None;
        }
        let ps = self.prob_specular(wi.z);
        let (wo, lobe) = if u1 < ps {
            (reflect_about(wi, self.distr.sample_normal(wi, u2)), BsdfFlags::GLOSSY_REFLECTION)
        } else {
            (square_to_cosine_hemisphere(u2), BsdfFlags::DIFFUSE_REFLECTION)
        };
        super::mixture_sample(self, si, wi, wo, mode, lobe, 1.0)
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.diffuse_reflectance.eval(si)
    }
    /// Diffuse base → `Diffuse`; the rough coating (or a connection, conservative) → `Microfacet`.
    fn lobe_spectrum(&self, _: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        if super::lobes_in(sampled, self.flags()).has(BsdfFlags::GLOSSY_REFLECTION) {
            LobeSpectrum::Microfacet { distribution: self.distr.ty, alpha_u: self.distr.alpha_u, alpha_v: self.distr.alpha_v }
        } else {
            LobeSpectrum::Diffuse
        }
    }
    /// A connection splits into the coating's and the base's terms of `eval` (where the red base dominates,
    /// the light keeps the diffuse lobe's spectrum, not the coating's).
    fn connection_lobes(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> ConnectionLobes {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return ConnectionLobes::all(self.flags());
        }
        let (spec, diff) = self.eval_lobes(si, wi, wo);
        ConnectionLobes::split(BsdfFlags::GLOSSY_REFLECTION, spec, BsdfFlags::DIFFUSE_REFLECTION, diff)
    }
    /// Diffuse base: `diffuse_reflectance`; coating: `specular_reflectance`.
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        if super::lobes_in(sampled, self.flags()).has(BsdfFlags::GLOSSY_REFLECTION) {
            super::opt_spectrum(&self.specular_reflectance, si)
        } else {
            self.diffuse_reflectance.spectrum(si)
        }
    }
}
