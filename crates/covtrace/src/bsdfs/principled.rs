//! `principled`: Burley's Disney BSDF (2012, with the 2015 transmission extension) as Mitsuba 3 defines
//! it: a diffuse base with retro-reflection, fake subsurface (`flatness`) and sheen, a GGX main specular
//! lobe shared by reflection and rough transmission (Walter et al. 2007), a metallic/tinted Fresnel blend,
//! and a GTR1 clearcoat. Textured parameters accept a float or a texture (read by `eval_1`).
//!
//! Parameters (defaults): `base_color` (color or texture, 0.5), `roughness` (0.5), `anisotropic` (0),
//! `metallic` (0), `spec_trans` (0), `spec_tint` (0), `sheen` (0), `sheen_tint` (0), `flatness` (0),
//! `clearcoat` (0), `clearcoat_gloss` (0) — floats or textures; `eta` (float) or `specular` (float, 0.5;
//! `eta = 2/(1 − √(0.08·specular)) − 1`), not both; sampling rates `main_specular_sampling_rate` (1),
//! `clearcoat_sampling_rate` (1: Mitsuba 3's behaviour, its documentation says 0) and
//! `diffuse_reflectance_sampling_rate` (1).
//!
//! Lobe selection (front side): diffuse ∝ `(1−metallic)(1−spec_trans)·rate_d`, clearcoat ∝
//! `clearcoat/4·rate_c`, main specular ∝ `rate_s`, the latter split into reflection and transmission by
//! the dielectric Fresnel term at the sampled microfacet (back side: Fresnel only). Since the group
//! weights do not depend on the microfacet, the density reported by `pdf` is exactly the sampler's.
use super::fresnel::{fresnel_dielectric, reflect_about, refract_about};
use super::microfacet::{has_param, Microfacet, MicrofacetType};
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::warp::{square_to_cosine_hemisphere, square_to_cosine_hemisphere_pdf};
use crate::math::{vec3, Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::{Node, Value};
use crate::textures::{ColorParam, FloatParam};
use std::f32::consts::{FRAC_1_PI, PI};
use std::sync::Arc;

const PARAMS: &[&str] = &[
    "base_color",
    "roughness",
    "anisotropic",
    "metallic",
    "spec_trans",
    "spec_tint",
    "sheen",
    "sheen_tint",
    "flatness",
    "clearcoat",
    "clearcoat_gloss",
    "eta",
    "specular",
    "main_specular_sampling_rate",
    "clearcoat_sampling_rate",
    "diffuse_reflectance_sampling_rate",
];

/// A lobe's `*_sampling_rate` parameter (default 1).
pub(crate) fn sampling_rate(node: &Node, name: &str) -> Result<f32> {
    let v = node.float(name, 1.0)? as f32;
    if !(v >= 0.0) || !v.is_finite() {
        return Err(param_error(node, name, format!("must be a non-negative sampling rate, got {v}")));
    }
    Ok(v)
}

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let base_color = loader.color_or(node, "base_color", Color::splat(0.5))?;
    let mut f = |name: &str, default: f32| loader.float_or(node, name, default);
    let roughness = f("roughness", 0.5)?;
    let anisotropic = f("anisotropic", 0.0)?;
    let metallic = f("metallic", 0.0)?;
    let spec_trans = f("spec_trans", 0.0)?;
    let spec_tint = f("spec_tint", 0.0)?;
    let sheen = f("sheen", 0.0)?;
    let sheen_tint = f("sheen_tint", 0.0)?;
    let flatness = f("flatness", 0.0)?;
    let clearcoat = f("clearcoat", 0.0)?;
    let clearcoat_gloss = f("clearcoat_gloss", 0.0)?;
    let has = Has {
        anisotropic: lobe_flag(node, "anisotropic"),
        metallic: lobe_flag(node, "metallic"),
        spec_trans: lobe_flag(node, "spec_trans"),
        spec_tint: lobe_flag(node, "spec_tint"),
        sheen: lobe_flag(node, "sheen"),
        sheen_tint: lobe_flag(node, "sheen_tint"),
        flatness: lobe_flag(node, "flatness"),
        clearcoat: lobe_flag(node, "clearcoat"),
    };
    let eta = if node.has("eta") {
        if node.has("specular") {
            return Err(Error::at(&node.loc, format!("{}: specify either 'eta' or 'specular', not both", node.describe())));
        }
        let eta = node.float("eta", 1.5)? as f32;
        if !(eta > 0.0) || !eta.is_finite() {
            return Err(param_error(node, "eta", format!("must be a positive index of refraction, got {eta}")));
        }
        // eta = 1 cannot transmit: Mitsuba nudges it.
        if has.spec_trans && eta == 1.0 {
            1.001
        } else {
            eta
        }
    } else {
        let mut specular = node.float("specular", 0.5)? as f32;
        if !(0.0..12.5).contains(&specular) {
            return Err(param_error(node, "specular", format!("must be in [0, 12.5) (eta = 2/(1 - sqrt(0.08 specular)) - 1), got {specular}")));
        }
        if has.spec_trans && specular == 0.0 {
            specular = 1e-3;
        }
        eta_from_specular(specular)
    };
    let rate = |name: &str| sampling_rate(node, name);
    let rates = [rate("diffuse_reflectance_sampling_rate")?, rate("clearcoat_sampling_rate")?, rate("main_specular_sampling_rate")?];
    node.check_all_used(PARAMS)?;
    Ok(Arc::new(Principled {
        base_color,
        roughness,
        anisotropic,
        metallic,
        spec_trans,
        spec_tint,
        sheen,
        sheen_tint,
        flatness,
        clearcoat,
        clearcoat_gloss,
        eta,
        diffuse_rate: rates[0],
        clearcoat_rate: rates[1],
        specular_rate: rates[2],
        has,
    }))
}

/// Mitsuba's `eta` for a `specular` value: the inverse of `specular = 12.5·((η−1)/(η+1))²`.
pub fn eta_from_specular(specular: f32) -> f32 {
    2.0 / (1.0 - (0.08 * specular).sqrt()) - 1.0
}

pub(crate) fn param_error(node: &Node, name: &str, what: String) -> Error {
    let loc = node.get(name).map(|p| p.loc.clone()).unwrap_or_else(|| node.loc.clone());
    Error::at(&loc, format!("{}: '{}' {}", node.describe(), name, what))
}

/// Whether an optional lobe parameter is switched on, as Mitsuba decides it: given, and not the float 0
/// (a texture, even a black one, switches it on).
pub(crate) fn lobe_flag(node: &Node, name: &str) -> bool {
    match node.get(name).map(|p| &p.value) {
        Some(Value::Float(v)) => *v != 0.0,
        Some(Value::Integer(v)) => *v != 0,
        Some(_) => true,
        None => has_param(node, name),
    }
}

/// Which optional lobes and terms are switched on (they decide the flags, the lobes analysed, and which
/// textures are looked up at all).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Has {
    pub anisotropic: bool,
    pub metallic: bool,
    pub spec_trans: bool,
    pub spec_tint: bool,
    pub sheen: bool,
    pub sheen_tint: bool,
    pub flatness: bool,
    pub clearcoat: bool,
}

#[derive(Debug)]
pub struct Principled {
    pub base_color: ColorParam,
    pub roughness: FloatParam,
    pub anisotropic: FloatParam,
    pub metallic: FloatParam,
    pub spec_trans: FloatParam,
    pub spec_tint: FloatParam,
    pub sheen: FloatParam,
    pub sheen_tint: FloatParam,
    pub flatness: FloatParam,
    pub clearcoat: FloatParam,
    pub clearcoat_gloss: FloatParam,
    /// Interior over exterior index (from `eta` or `specular`).
    pub eta: f32,
    pub diffuse_rate: f32,
    pub clearcoat_rate: f32,
    pub specular_rate: f32,
    pub has: Has,
}

// ---------------------------------------------------------------------------------------------
// Pieces shared with `principledthin`.
// ---------------------------------------------------------------------------------------------

/// `(1 − cos)⁵`, the argument clamped to [0, 1].
#[inline]
pub(crate) fn schlick_weight(cos: f32) -> f32 {
    let m = (1.0 - cos).clamp(0.0, 1.0);
    let m2 = m * m;
    m2 * m2 * m
}

/// Schlick's Fresnel `R0 + (1 − R0)·w` for the microfacet cosine `cos_i` of an interface of relative
/// index `eta`; from the denser side the transmitted cosine is used (Mitsuba's `calc_schlick`).
#[inline]
pub(crate) fn schlick_weight_at(cos_i: f32, eta: f32) -> f32 {
    let eta_it = if cos_i >= 0.0 { eta } else { 1.0 / eta };
    if eta_it > 1.0 {
        schlick_weight(cos_i.abs())
    } else {
        let cos_t2 = 1.0 - (1.0 - cos_i * cos_i) / (eta_it * eta_it);
        schlick_weight(cos_t2.max(0.0).sqrt())
    }
}

#[inline]
pub(crate) fn schlick(r0: Color, cos_i: f32, eta: f32) -> Color {
    let w = schlick_weight_at(cos_i, eta);
    r0 * (1.0 - w) + Color::splat(w)
}

/// Normal-incidence reflectance `((η−1)/(η+1))²`.
#[inline]
pub(crate) fn schlick_r0(eta: f32) -> f32 {
    let r = (eta - 1.0) / (eta + 1.0);
    r * r
}

/// `base_color` normalised by its luminance (white when black).
#[inline]
pub(crate) fn tint(base: Color, lum: f32) -> Color {
    if lum > 0.0 {
        base / lum
    } else {
        Color::WHITE
    }
}

#[inline]
pub(crate) fn lerp_color(a: Color, b: Color, t: f32) -> Color {
    a * (1.0 - t) + b * t
}

/// Whether the microfacet `m` and the macro surface agree: `wi` and `wo` on the sides of `m` that
/// reflection (or refraction) needs, `m` taken on the side of `wi` (`cos_i = wi.z`).
#[inline]
pub(crate) fn facet_compatible(m: Vec3, wi: Vec3, wo: Vec3, cos_i: f32, reflection: bool) -> bool {
    let m = if cos_i >= 0.0 { m } else { -m };
    wi.dot(m) > 0.0 && if reflection { wo.dot(m) > 0.0 } else { wo.dot(m) < 0.0 }
}

/// GGX alphas from `roughness` and `anisotropic` (Burley 2012): `α = r²`, aspect `√(1 − 0.9·aniso)`,
/// at least 0.001.
#[inline]
pub(crate) fn distribution(anisotropic: f32, roughness: f32, has_anisotropic: bool) -> Microfacet {
    let r2 = roughness * roughness;
    let (ax, ay) = if has_anisotropic {
        let aspect = (1.0 - 0.9 * anisotropic).sqrt();
        ((r2 / aspect).max(0.001), (r2 * aspect).max(0.001))
    } else {
        (r2.max(0.001), r2.max(0.001))
    };
    Microfacet::new(MicrofacetType::Ggx, ax, ay, true)
}

/// `mulsign(v, s)`: `v` with the sign of `s` (`s = 0` counts as positive).
#[inline]
pub(crate) fn with_sign(v: Vec3, s: f32) -> Vec3 {
    if s >= 0.0 {
        v
    } else {
        -v
    }
}

/// Burley's GTR1 ("generalised Trowbridge–Reitz", γ = 1) normal distribution of the clearcoat, isotropic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gtr1 {
    pub alpha: f32,
}

impl Gtr1 {
    /// `D(m) = (α² − 1) / (π ln α² (1 + (α² − 1) cos²θ))`, normalised so that `∫ D cos θ dω = 1`.
    #[inline]
    pub fn eval(&self, m: Vec3) -> f32 {
        let a2 = self.alpha * self.alpha;
        let d = (a2 - 1.0) / (PI * a2.ln() * (1.0 + (a2 - 1.0) * m.z * m.z));
        if d * m.z > 1e-20 {
            d
        } else {
            0.0
        }
    }
    /// Density of [`Gtr1::sample`]: `D(m) cos θ`.
    #[inline]
    pub fn pdf(&self, m: Vec3) -> f32 {
        if m.z < 0.0 {
            0.0
        } else {
            m.z * self.eval(m)
        }
    }
    /// Normals with density `D(m) cos θ` (`u.x` azimuth, `u.y` elevation).
    pub fn sample(&self, u: Vec2) -> Vec3 {
        let (sin_phi, cos_phi) = (2.0 * PI * u.x).sin_cos();
        let a2 = self.alpha * self.alpha;
        let cos2 = (1.0 - a2.powf(1.0 - u.y)) / (1.0 - a2);
        let sin_theta = (1.0 - cos2).max(0.0).sqrt();
        vec3(cos_phi * sin_theta, sin_phi * sin_theta, cos2.max(0.0).sqrt())
    }
}

/// The clearcoat's separable masking: Smith's GGX G1 of a fixed roughness `alpha` (Mitsuba uses 0.25).
#[inline]
pub(crate) fn smith_ggx1(v: Vec3, m: Vec3, alpha: f32) -> f32 {
    if v.dot(m) * v.z <= 0.0 {
        return 0.0;
    }
    if v.z == 1.0 {
        return 1.0;
    }
    let c2 = v.z * v.z;
    let tan2 = (1.0 - c2) / c2;
    2.0 / (1.0 + (1.0 + alpha * alpha * tan2).sqrt())
}

/// Burley's diffuse base with retro-reflection and the Hanrahan–Krueger-like "flatness" blend, without
/// the `base_color·cos θo/π` factor. `cos_d = h·wo`.
#[inline]
pub(crate) fn diffuse_shape(cos_i: f32, cos_o: f32, cos_d: f32, roughness: f32, flatness: Option<f32>) -> f32 {
    let (fo, fi) = (schlick_weight(cos_o.abs()), schlick_weight(cos_i.abs()));
    let f_diff = (1.0 - 0.5 * fi) * (1.0 - 0.5 * fo);
    let rr = 2.0 * roughness * cos_d * cos_d;
    let f_retro = rr * (fo + fi + fo * fi * (rr - 1.0));
    match flatness {
        Some(flat) => {
            let fss90 = rr * 0.5;
            let fss = (1.0 + (fss90 - 1.0) * fo) * (1.0 + (fss90 - 1.0) * fi);
            let f_ss = 1.25 * (fss * (1.0 / (cos_o.abs() + cos_i.abs()) - 0.5) + 0.5);
            (f_diff + f_retro) * (1.0 - flat) + f_ss * flat
        }
        None => f_diff + f_retro,
    }
}

/// Sheen colour `lerp(1, tint, sheen_tint)` (white without `sheen_tint`).
#[inline]
pub(crate) fn sheen_color(base: Color, sheen_tint: Option<f32>) -> Color {
    match sheen_tint {
        Some(t) => lerp_color(Color::WHITE, tint(base, base.luminance()), t),
        None => Color::WHITE,
    }
}

// ---------------------------------------------------------------------------------------------

/// Parameter values at a point.
struct At {
    roughness: f32,
    anisotropic: f32,
    metallic: f32,
    spec_trans: f32,
    clearcoat: f32,
}

/// Lobe selection probabilities (normalised): diffuse, clearcoat, main specular reflection, transmission.
#[derive(Clone, Copy, Debug)]
struct Probs {
    diffuse: f32,
    clearcoat: f32,
    reflect: f32,
    transmit: f32,
}

impl Principled {
    #[inline]
    fn opt(&self, on: bool, p: &FloatParam, si: &SurfaceInteraction) -> f32 {
        if on {
            p.eval(si)
        } else {
            0.0
        }
    }

    #[inline]
    fn at(&self, si: &SurfaceInteraction) -> At {
        At {
            roughness: self.roughness.eval(si),
            anisotropic: self.opt(self.has.anisotropic, &self.anisotropic, si),
            metallic: self.opt(self.has.metallic, &self.metallic, si),
            spec_trans: self.opt(self.has.spec_trans, &self.spec_trans, si),
            clearcoat: self.opt(self.has.clearcoat, &self.clearcoat, si),
        }
    }

    #[inline]
    fn distr(&self, a: &At) -> Microfacet {
        distribution(a.anisotropic, a.roughness, self.has.anisotropic)
    }

    #[inline]
    fn clearcoat_distr(&self, si: &SurfaceInteraction) -> Gtr1 {
        let g = self.clearcoat_gloss.eval(si);
        Gtr1 { alpha: 0.1 * (1.0 - g) + 0.001 * g }
    }

    /// Weights of the diffuse base ("BRDF") and of the transmission ("BSDF") major lobes.
    #[inline]
    fn weights(&self, a: &At) -> (f32, f32) {
        let brdf = (1.0 - a.metallic) * (1.0 - a.spec_trans);
        let bsdf = if self.has.spec_trans { (1.0 - a.metallic) * a.spec_trans } else { 0.0 };
        (brdf, bsdf)
    }

    /// Selection probabilities for the side of `wi` and the dielectric Fresnel `f` at the microfacet.
    #[inline]
    fn probs(&self, a: &At, front: bool, f: f32) -> Probs {
        let (brdf, bsdf) = self.weights(a);
        let mut p = if front {
            Probs {
                diffuse: brdf * self.diffuse_rate,
                clearcoat: if self.has.clearcoat { 0.25 * a.clearcoat * self.clearcoat_rate } else { 0.0 },
                reflect: self.specular_rate * (1.0 - bsdf * (1.0 - f)),
                transmit: if self.has.spec_trans { self.specular_rate * bsdf * (1.0 - f) } else { 0.0 },
            }
        } else {
            Probs { diffuse: 0.0, clearcoat: 0.0, reflect: f, transmit: if self.has.spec_trans { 1.0 - f } else { 0.0 } }
        };
        let inv = 1.0 / (p.diffuse + p.clearcoat + p.reflect + p.transmit);
        p.diffuse *= inv;
        p.clearcoat *= inv;
        p.reflect *= inv;
        p.transmit *= inv;
        p
    }

    /// The half vector of (wi, wo) for reflection or refraction, on the side z > 0.
    #[inline]
    fn half_vector(&self, wi: Vec3, wo: Vec3, reflect: bool) -> Vec3 {
        let eta_path = if wi.z > 0.0 { self.eta } else { 1.0 / self.eta };
        let wh = (wi + wo * if reflect { 1.0 } else { eta_path }).normalize();
        with_sign(wh, wh.z)
    }

    /// The metallic / tinted Fresnel blend of the main specular reflection (`cos_h = wi·h`).
    #[inline]
    fn principled_fresnel(&self, si: &SurfaceInteraction, a: &At, f_dielectric: f32, base: Color, cos_h: f32, front: bool) -> Color {
        if !front {
            return Color::splat(self.weights(a).1 * f_dielectric);
        }
        let mut f_schlick = Color::BLACK;
        if self.has.metallic {
            f_schlick += schlick(base, cos_h, self.eta) * a.metallic;
        }
        let spec_tint = self.opt(self.has.spec_tint, &self.spec_tint, si);
        if self.has.spec_tint {
            let eta_it = if cos_h >= 0.0 { self.eta } else { 1.0 / self.eta };
            let f0 = tint(base, base.luminance()) * schlick_r0(eta_it);
            f_schlick += schlick(f0, cos_h, self.eta) * ((1.0 - a.metallic) * spec_tint);
        }
        Color::splat((1.0 - a.metallic) * (1.0 - spec_tint) * f_dielectric) + f_schlick
    }
}

impl Bsdf for Principled {
    fn flags(&self) -> BsdfFlags {
        let f = BsdfFlags::DIFFUSE_REFLECTION.union(BsdfFlags::GLOSSY_REFLECTION);
        if self.has.spec_trans {
            f.union(BsdfFlags::GLOSSY_TRANSMISSION).union(BsdfFlags::TWO_SIDED)
        } else {
            f
        }
    }

    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> Color {
        let (cos_i, cos_o) = (wi.z, wo.z);
        let reflect = cos_i * cos_o > 0.0;
        let refract = cos_i * cos_o < 0.0;
        if !(reflect || refract) {
            return Color::BLACK;
        }
        let a = self.at(si);
        let (brdf, bsdf) = self.weights(&a);
        let front = cos_i > 0.0;
        if !front && !(bsdf > 0.0) {
            // No transmission lobe: nothing on the back side (every term carries the weight `bsdf`).
            return Color::BLACK;
        }
        let base = self.base_color.eval(si);
        let wh = self.half_vector(wi, wo, reflect);
        let cos_h = wi.dot(wh);
        let (f, ..) = fresnel_dielectric(cos_h, self.eta);
        let distr = self.distr(&a);
        let mut value = Color::BLACK;
        if reflect && facet_compatible(wh, wi, wo, cos_i, true) {
            if f > 0.0 {
                let fp = self.principled_fresnel(si, &a, f, base, cos_h, front);
                value += fp * (distr.eval(wh) * distr.g(wi, wo, wh) / (4.0 * cos_i.abs()));
            }
            if self.has.clearcoat && front && a.clearcoat > 0.0 {
                let fcc = 0.04 + 0.96 * schlick_weight_at(cos_h, self.eta);
                let dcc = self.clearcoat_distr(si).eval(wh);
                let gcc = smith_ggx1(wi, wh, 0.25) * smith_ggx1(wo, wh, 0.25);
                value += Color::splat(a.clearcoat * 0.25 * fcc * dcc * gcc * cos_o.abs());
            }
        }
        if refract && self.has.spec_trans && bsdf > 0.0 && f < 1.0 && facet_compatible(wh, wi, wo, cos_i, false) {
            let eta_path = if front { self.eta } else { 1.0 / self.eta };
            let scale = if mode == TransportMode::Radiance { 1.0 / (eta_path * eta_path) } else { 1.0 };
            let (di, dout) = (cos_h, wo.dot(wh));
            let denom = di + eta_path * dout;
            let t = scale * (1.0 - f) * distr.eval(wh) * distr.g(wi, wo, wh) * eta_path * eta_path * di * dout / (cos_i * denom * denom);
            let sqrt_base = Color::from_array([base.r.max(0.0).sqrt(), base.g.max(0.0).sqrt(), base.b.max(0.0).sqrt()]);
            value += sqrt_base * (bsdf * t.abs());
        }
        if reflect && front && brdf > 0.0 {
            let cos_d = wh.dot(wo);
            let flatness = if self.has.flatness { Some(self.flatness.eval(si)) } else { None };
            let shape = diffuse_shape(cos_i, cos_o, cos_d, a.roughness, flatness);
            value += base * (brdf * cos_o.abs() * FRAC_1_PI * shape);
            if self.has.sheen && 1.0 - a.metallic > 0.0 {
                let sheen = self.sheen.eval(si);
                if sheen > 0.0 {
                    let st = if self.has.sheen_tint { Some(self.sheen_tint.eval(si)) } else { None };
                    value += sheen_color(base, st) * (sheen * (1.0 - a.metallic) * schlick_weight(cos_d.abs()) * cos_o.abs());
                }
            }
        }
        value
    }

    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> f32 {
        let (cos_i, cos_o) = (wi.z, wo.z);
        let reflect = cos_i * cos_o > 0.0;
        let refract = cos_i * cos_o < 0.0;
        if !(reflect || refract) || (refract && !self.has.spec_trans) {
            return 0.0;
        }
        let a = self.at(si);
        let front = cos_i > 0.0;
        if !front && !(self.weights(&a).1 > 0.0) {
            // `sample` draws nothing there (Mitsuba reports a density where its sampler never goes).
            return 0.0;
        }
        let wh = self.half_vector(wi, wo, reflect);
        let (f, ..) = fresnel_dielectric(wi.dot(wh), self.eta);
        let p = self.probs(&a, front, f);
        let dwh_dwo = if reflect {
            (1.0 / (4.0 * wo.dot(wh))).abs()
        } else {
            let eta_path = if front { self.eta } else { 1.0 / self.eta };
            let (di, dout) = (wi.dot(wh), wo.dot(wh));
            (eta_path * eta_path * dout / ((di + eta_path * dout) * (di + eta_path * dout))).abs()
        };
        let distr = self.distr(&a);
        let wi_up = with_sign(wi, cos_i);
        let mut pdf = 0.0;
        if reflect {
            if facet_compatible(wh, wi, wo, cos_i, true) {
                pdf += p.reflect * distr.pdf(wi_up, wh) * dwh_dwo;
                if p.clearcoat > 0.0 {
                    pdf += p.clearcoat * self.clearcoat_distr(si).pdf(wh) * dwh_dwo;
                }
            }
            if p.diffuse > 0.0 {
                pdf += p.diffuse * square_to_cosine_hemisphere_pdf(wo);
            }
        } else if facet_compatible(wh, wi, wo, cos_i, false) {
            pdf += p.transmit * distr.pdf(wi_up, wh) * dwh_dwo;
        }
        pdf
    }

    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        let cos_i = wi.z;
        if cos_i == 0.0 {
            return None;
        }
        let a = self.at(si);
        let front = cos_i > 0.0;
        if !front && !(self.weights(&a).1 > 0.0) {
            return None;
        }
        let distr = self.distr(&a);
        let (m, _) = distr.sample(with_sign(wi, cos_i), u2);
        let (f, cos_t, eta_it, eta_ti) = fresnel_dielectric(wi.dot(m), self.eta);
        let p = self.probs(&a, front, f);
        let (wo, lobe, eta) = if u1 < p.diffuse {
            (square_to_cosine_hemisphere(u2), BsdfFlags::DIFFUSE_REFLECTION, 1.0)
        } else if u1 < p.diffuse + p.clearcoat {
            let m_cc = self.clearcoat_distr(si).sample(u2);
            let wo = reflect_about(wi, m_cc);
            if !(facet_compatible(m_cc, wi, wo, cos_i, true) && cos_i * wo.z > 0.0) {
                return None;
            }
            (wo, BsdfFlags::GLOSSY_REFLECTION, 1.0)
        } else if u1 < p.diffuse + p.clearcoat + p.transmit {
            let wo = refract_about(wi, m, cos_t, eta_ti);
            if !(facet_compatible(m, wi, wo, cos_i, false) && cos_i * wo.z < 0.0) {
                return None;
            }
            (wo, BsdfFlags::GLOSSY_TRANSMISSION, eta_it)
        } else {
            let wo = reflect_about(wi, m);
            if !(facet_compatible(m, wi, wo, cos_i, true) && cos_i * wo.z > 0.0) {
                return None;
            }
            (wo, BsdfFlags::GLOSSY_REFLECTION, 1.0)
        };
        super::mixture_sample(self, si, wi, wo, mode, lobe, eta)
    }

    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.base_color.eval(si)
    }

    /// Diffuse base → `Diffuse`; glossy reflection → the GGX main lobe, or the clearcoat's GTR1 lobe
    /// (as GGX of the same alpha: GTR1's peak is as narrow, its tail wider) when that is sharper and
    /// the clearcoat is on (the sample does not say which of the two reflected; sharper is conservative);
    /// transmission → `MicrofacetTransmission` through `eta`. A textured roughness reports its sharpest
    /// local value (3.50–3.51).
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        let lobes = super::lobes_in(sampled, self.flags());
        let a = self.at(si);
        let d = self.distr(&a);
        let sharpest = super::sharpest_alpha(&self.roughness, si, 1.0);
        // α ∝ roughness²: the sharpest roughness r/(1+ε) scales α by its square.
        let s = sharpest * sharpest;
        let (alpha_u, alpha_v) = ((d.alpha_u * s).max(1e-4), (d.alpha_v * s).max(1e-4));
        let main = LobeSpectrum::Microfacet { distribution: MicrofacetType::Ggx, alpha_u, alpha_v };
        let mut out: Option<LobeSpectrum> = None;
        let mut keep = |l: LobeSpectrum| out = Some(match out { Some(o) => o.sharper(l), None => l });
        if lobes.has(BsdfFlags::GLOSSY_REFLECTION) {
            keep(main);
            if self.has.clearcoat && a.clearcoat > 0.0 {
                let alpha = self.clearcoat_distr(si).alpha.max(1e-4);
                keep(LobeSpectrum::Microfacet { distribution: MicrofacetType::Ggx, alpha_u: alpha, alpha_v: alpha });
            }
        }
        if lobes.has(BsdfFlags::GLOSSY_TRANSMISSION) {
            keep(LobeSpectrum::MicrofacetTransmission { distribution: MicrofacetType::Ggx, alpha_u, alpha_v, eta: self.eta });
        }
        if lobes.has(BsdfFlags::DIFFUSE_REFLECTION) {
            keep(LobeSpectrum::Diffuse);
        }
        out.unwrap_or(LobeSpectrum::Diffuse)
    }

    /// Diffuse base: `base_color` and the textured weights (`metallic`, `spec_trans`); glossy lobes: the
    /// textured Fresnel blend (`metallic`, `spec_tint`, `clearcoat`) and the roughness's spatial part
    /// (3.50–3.51: `α ∝ r²`, peak `∝ 1/α²`, so `a = 4ε`); transmission: `base_color`, `spec_trans`, roughness.
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        use crate::textures::spectrum::product;
        let lobes = super::lobes_in(sampled, self.flags());
        let s = |on: bool, p: &FloatParam| if on { p.spectrum(si) } else { None };
        let rough = super::varying_roughness_spectrum(&self.roughness, si, 4.0);
        let metal = s(self.has.metallic, &self.metallic);
        let trans = s(self.has.spec_trans, &self.spec_trans);
        let mut out = None;
        if lobes.has(BsdfFlags::DIFFUSE_REFLECTION) {
            out = product(out, product(self.base_color.spectrum(si), product(metal, trans)));
        }
        if lobes.has(BsdfFlags::GLOSSY_REFLECTION) {
            let tinted = product(s(self.has.spec_tint, &self.spec_tint), s(self.has.clearcoat, &self.clearcoat));
            out = product(out, product(rough, product(metal, tinted)));
        }
        if lobes.has(BsdfFlags::GLOSSY_TRANSMISSION) {
            out = product(out, product(self.base_color.spectrum(si), product(trans, rough)));
        }
        out
    }
}
