//! `principledthin`: Mitsuba 3's thin-sheet variant of the Disney BSDF (Burley 2015): no interior, both
//! sides alike. A GGX specular reflection, a "transmission" that reflects about a microfacet of a
//! roughness scaled by the index (`(0.65η − 0.35)·roughness`, Burley 2015 fig. 15) and leaves on the
//! other side unbent, the diffuse base with retro-reflection, flatness and sheen, and a Lambertian
//! diffuse transmission.
//!
//! Parameters (defaults): `base_color` (color or texture, 0.5), `roughness` (0.5), `anisotropic` (0),
//! `spec_trans` (0), `spec_tint` (0), `sheen` (0), `sheen_tint` (0), `flatness` (0), `diff_trans`
//! (0, range 0–2), `eta` (1.5) — floats or textures; sampling rates
//! `specular_reflectance_sampling_rate`, `specular_transmittance_sampling_rate`,
//! `diffuse_reflectance_sampling_rate`, `diffuse_transmittance_sampling_rate` (floats, 1).
//!
//! Lobe selection: specular reflection and transmission `spec_trans/2` each, diffuse reflection
//! `(1 − spec_trans)(1 − diff_trans/2)`, diffuse transmission `(1 − spec_trans)·diff_trans/2`, each times
//! its rate.
use super::fresnel::{fresnel_dielectric, reflect_about};
use super::microfacet::Microfacet;
use super::principled::{diffuse_shape, distribution, facet_compatible, lobe_flag, param_error, schlick, schlick_r0, sampling_rate, schlick_weight, sheen_color, tint, with_sign, Has};
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::Result;
use crate::geometry::SurfaceInteraction;
use crate::math::warp::{square_to_cosine_hemisphere, square_to_cosine_hemisphere_pdf};
use crate::math::{vec3, Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::{ColorParam, FloatParam};
use std::f32::consts::FRAC_1_PI;
use std::sync::Arc;

const PARAMS: &[&str] = &[
    "base_color",
    "roughness",
    "anisotropic",
    "spec_trans",
    "spec_tint",
    "sheen",
    "sheen_tint",
    "flatness",
    "diff_trans",
    "eta",
    "specular_reflectance_sampling_rate",
    "specular_transmittance_sampling_rate",
    "diffuse_reflectance_sampling_rate",
    "diffuse_transmittance_sampling_rate",
];

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let base_color = loader.color_or(node, "base_color", Color::splat(0.5))?;
    let mut f = |name: &str, default: f32| loader.float_or(node, name, default);
    let roughness = f("roughness", 0.5)?;
    let anisotropic = f("anisotropic", 0.0)?;
    let spec_trans = f("spec_trans", 0.0)?;
    let spec_tint = f("spec_tint", 0.0)?;
    let sheen = f("sheen", 0.0)?;
    let sheen_tint = f("sheen_tint", 0.0)?;
    let flatness = f("flatness", 0.0)?;
    let diff_trans = f("diff_trans", 0.0)?;
    let eta = f("eta", 1.5)?;
    if let FloatParam::Constant(e) = eta {
        if !(e > 0.0) || !e.is_finite() {
            return Err(param_error(node, "eta", format!("must be a positive index of refraction, got {e}")));
        }
    }
    let has = Has {
        anisotropic: lobe_flag(node, "anisotropic"),
        spec_trans: lobe_flag(node, "spec_trans"),
        spec_tint: lobe_flag(node, "spec_tint"),
        sheen: lobe_flag(node, "sheen"),
        sheen_tint: lobe_flag(node, "sheen_tint"),
        flatness: lobe_flag(node, "flatness"),
        ..Has::default()
    };
    let has_diff_trans = lobe_flag(node, "diff_trans");
    let rate = |name: &str| sampling_rate(node, name);
    let rates = [
        rate("specular_reflectance_sampling_rate")?,
        rate("specular_transmittance_sampling_rate")?,
        rate("diffuse_reflectance_sampling_rate")?,
        rate("diffuse_transmittance_sampling_rate")?,
    ];
    node.check_all_used(PARAMS)?;
    Ok(Arc::new(PrincipledThin {
        base_color,
        roughness,
        anisotropic,
        spec_trans,
        spec_tint,
        sheen,
        sheen_tint,
        flatness,
        diff_trans,
        eta,
        rates,
        has,
        has_diff_trans,
    }))
}

#[derive(Debug)]
pub struct PrincipledThin {
    pub base_color: ColorParam,
    pub roughness: FloatParam,
    pub anisotropic: FloatParam,
    pub spec_trans: FloatParam,
    pub spec_tint: FloatParam,
    pub sheen: FloatParam,
    pub sheen_tint: FloatParam,
    pub flatness: FloatParam,
    /// In [0, 2] as given (halved where used).
    pub diff_trans: FloatParam,
    pub eta: FloatParam,
    /// Sampling rates: specular reflection, specular transmission, diffuse reflection, diffuse transmission.
    pub rates: [f32; 4],
    /// `metallic` and `clearcoat` are unused.
    pub has: Has,
    pub has_diff_trans: bool,
}

struct At {
    roughness: f32,
    anisotropic: f32,
    spec_trans: f32,
    /// Halved: in [0, 1].
    diff_trans: f32,
}

impl PrincipledThin {
    #[inline]
    fn at(&self, si: &SurfaceInteraction) -> At {
        At {
            roughness: self.roughness.eval(si),
            anisotropic: if self.has.anisotropic { self.anisotropic.eval(si) } else { 0.0 },
            spec_trans: if self.has.spec_trans { self.spec_trans.eval(si) } else { 0.0 },
            diff_trans: if self.has_diff_trans { 0.5 * self.diff_trans.eval(si) } else { 0.0 },
        }
    }

    /// The reflection lobe's distribution and the transmission's (roughness scaled by the index).
    #[inline]
    fn distrs(&self, a: &At, eta: f32) -> (Microfacet, Microfacet) {
        let r = distribution(a.anisotropic, a.roughness, self.has.anisotropic);
        let t = distribution(a.anisotropic, (0.65 * eta - 0.35) * a.roughness, self.has.anisotropic);
        (r, t)
    }

    /// Normalised selection probabilities: specular reflection, specular transmission, diffuse
    /// reflection, diffuse transmission.
    #[inline]
    fn probs(&self, a: &At) -> [f32; 4] {
        let st = a.spec_trans;
        let mut p = [
            if self.has.spec_trans { st * self.rates[0] * 0.5 } else { 0.0 },
            if self.has.spec_trans { st * self.rates[1] * 0.5 } else { 0.0 },
            self.rates[2] * (1.0 - st) * (1.0 - a.diff_trans),
            if self.has_diff_trans { self.rates[3] * (1.0 - st) * a.diff_trans } else { 0.0 },
        ];
        let inv = 1.0 / (p[0] + p[1] + p[2] + p[3]);
        for v in &mut p {
            *v *= inv;
        }
        p
    }
}

/// `wo` on the far side mirrored onto the side of `wi` (both with z ≥ 0 after `with_sign`).
#[inline]
fn mirrored(w: Vec3) -> Vec3 {
    vec3(w.x, w.y, w.z.abs())
}

impl Bsdf for PrincipledThin {
    fn flags(&self) -> BsdfFlags {
        let f = BsdfFlags::DIFFUSE_REFLECTION
            .union(BsdfFlags::DIFFUSE_TRANSMISSION)
            .union(BsdfFlags::GLOSSY_REFLECTION)
            .union(BsdfFlags::TWO_SIDED);
        if self.has.spec_trans {
            f.union(BsdfFlags::GLOSSY_TRANSMISSION)
        } else {
            f
        }
    }

    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> Color {
        if wi.z == 0.0 {
            return Color::BLACK;
        }
        // Both sides alike: work on the side z > 0 of wi.
        let (wi, wo) = (with_sign(wi, wi.z), with_sign(wo, wi.z));
        let (cos_i, cos_o) = (wi.z, wo.z);
        let (reflect, refract) = (cos_o > 0.0, cos_o < 0.0);
        if !(reflect || refract) {
            return Color::BLACK;
        }
        let a = self.at(si);
        let base = self.base_color.eval(si);
        let wh = (wi + mirrored(wo)).normalize();
        let mut value = Color::BLACK;
        if self.has.spec_trans && a.spec_trans > 0.0 {
            let eta = self.eta.eval(si);
            let cos_h = wi.dot(wh);
            let (f, ..) = fresnel_dielectric(cos_h, eta);
            let (dr, dt) = self.distrs(&a, eta);
            if reflect && facet_compatible(wh, wi, wo, cos_i, true) {
                let spec_tint = if self.has.spec_tint { self.spec_tint.eval(si) } else { 0.0 };
                let f_schlick = if self.has.spec_tint {
                    schlick(tint(base, base.luminance()) * schlick_r0(eta), cos_h, eta)
                } else {
                    Color::BLACK
                };
                let f_thin = Color::splat(f * (1.0 - spec_tint)) + f_schlick * spec_tint;
                value += f_thin * (a.spec_trans * dr.eval(wh) * dr.g(wi, wo, wh) / (4.0 * cos_i));
            }
            if refract && facet_compatible(wh, wi, wo, cos_i, false) {
                value += base * (a.spec_trans * (1.0 - f) * dt.eval(wh) * dt.g(wi, wo, wh) / (4.0 * cos_i));
            }
        }
        if reflect && a.spec_trans < 1.0 && a.diff_trans < 1.0 {
            let cos_d = wh.dot(wo);
            let flatness = if self.has.flatness { Some(self.flatness.eval(si)) } else { None };
            let shape = diffuse_shape(cos_i, cos_o, cos_d, a.roughness, flatness);
            let w = (1.0 - a.spec_trans) * (1.0 - a.diff_trans);
            value += base * (w * cos_o * FRAC_1_PI * shape);
            if self.has.sheen {
                let sheen = self.sheen.eval(si);
                if sheen > 0.0 {
                    let st = if self.has.sheen_tint { Some(self.sheen_tint.eval(si)) } else { None };
                    value += sheen_color(base, st) * (sheen * w * schlick_weight(cos_d.abs()) * cos_o.abs());
                }
            }
        }
        if refract && self.has_diff_trans && a.spec_trans < 1.0 && a.diff_trans > 0.0 {
            value += base * ((1.0 - a.spec_trans) * a.diff_trans * FRAC_1_PI * cos_o.abs());
        }
        value
    }

    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> f32 {
        if wi.z == 0.0 {
            return 0.0;
        }
        let (wi, wo) = (with_sign(wi, wi.z), with_sign(wo, wi.z));
        let (reflect, refract) = (wo.z > 0.0, wo.z < 0.0);
        let a = self.at(si);
        let p = self.probs(&a);
        let mut pdf = 0.0;
        if self.has.spec_trans && (p[0] > 0.0 || p[1] > 0.0) {
            let wo_r = mirrored(wo);
            let wh = (wi + wo_r).normalize();
            let dwh_dwo = (1.0 / (4.0 * wo_r.dot(wh))).abs();
            if reflect && facet_compatible(wh, wi, wo, wi.z, true) {
                let (dr, _) = self.distrs(&a, 1.0);
                pdf += p[0] * dr.pdf(wi, wh) * dwh_dwo;
            }
            if refract && facet_compatible(wh, wi, wo, wi.z, false) {
                let (_, dt) = self.distrs(&a, self.eta.eval(si));
                pdf += p[1] * dt.pdf(wi, wh) * dwh_dwo;
            }
        }
        if reflect {
            pdf += p[2] * square_to_cosine_hemisphere_pdf(wo);
        }
        if refract && self.has_diff_trans {
            pdf += p[3] * square_to_cosine_hemisphere_pdf(-wo);
        }
        pdf
    }

    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        let cos_i = wi.z;
        if cos_i == 0.0 {
            return None;
        }
        let w = with_sign(wi, cos_i);
        let a = self.at(si);
        let p = self.probs(&a);
        let (wo, lobe) = if u1 < p[0] {
            let (dr, _) = self.distrs(&a, 1.0);
            let (m, _) = dr.sample(w, u2);
            let wo = reflect_about(w, m);
            if !(wo.z > 0.0 && facet_compatible(m, w, wo, w.z, true)) {
                return None;
            }
            (wo, BsdfFlags::GLOSSY_REFLECTION)
        } else if u1 < p[0] + p[1] {
            let (_, dt) = self.distrs(&a, self.eta.eval(si));
            let (m, _) = dt.sample(w, u2);
            let r = reflect_about(w, m);
            let wo = vec3(r.x, r.y, -r.z);
            if !(wo.z < 0.0 && facet_compatible(m, w, wo, w.z, false)) {
                return None;
            }
            (wo, BsdfFlags::GLOSSY_TRANSMISSION)
        } else if u1 < p[0] + p[1] + p[2] {
            (square_to_cosine_hemisphere(u2), BsdfFlags::DIFFUSE_REFLECTION)
        } else if self.has_diff_trans {
            (-square_to_cosine_hemisphere(u2), BsdfFlags::DIFFUSE_TRANSMISSION)
        } else {
            return None;
        };
        let wo = with_sign(wo, cos_i);
        super::mixture_sample(self, si, wi, wo, mode, lobe, 1.0)
    }

    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.base_color.eval(si)
    }

    /// Diffuse lobes → `Diffuse`; specular reflection → `Microfacet` (GGX); the specular "transmission"
    /// is a reflection about a microfacet seen through the sheet → `Microfacet` of the scaled roughness
    /// (`LobeSpectrum::outgoing_spectrum` mirrors a far-side `w_out`). Several lobes: the sharpest. A
    /// textured roughness reports its sharpest local value (3.50–3.51).
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        let lobes = super::lobes_in(sampled, self.flags());
        let a = self.at(si);
        let sharpest = super::sharpest_alpha(&self.roughness, si, 1.0);
        let s = sharpest * sharpest;
        let ggx = |d: Microfacet| LobeSpectrum::Microfacet {
            distribution: d.ty,
            alpha_u: (d.alpha_u * s).max(1e-4),
            alpha_v: (d.alpha_v * s).max(1e-4),
        };
        let (dr, dt) = self.distrs(&a, self.eta.eval(si));
        let mut out: Option<LobeSpectrum> = None;
        let mut keep = |l: LobeSpectrum| out = Some(match out { Some(o) => o.sharper(l), None => l });
        if lobes.has(BsdfFlags::GLOSSY_REFLECTION) {
            keep(ggx(dr));
        }
        if lobes.has(BsdfFlags::GLOSSY_TRANSMISSION) {
            keep(ggx(dt));
        }
        if lobes.has(BsdfFlags::DIFFUSE_REFLECTION) || lobes.has(BsdfFlags::DIFFUSE_TRANSMISSION) {
            keep(LobeSpectrum::Diffuse);
        }
        out.unwrap_or(LobeSpectrum::Diffuse)
    }

    /// Diffuse lobes: `base_color`, `spec_trans`, `diff_trans`; specular lobes: `spec_trans`, `spec_tint`
    /// (reflection) or `base_color` (transmission), and the roughness's spatial part (`a = 4ε`).
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        use crate::textures::spectrum::product;
        let lobes = super::lobes_in(sampled, self.flags());
        let s = |on: bool, p: &FloatParam| if on { p.spectrum(si) } else { None };
        let trans = s(self.has.spec_trans, &self.spec_trans);
        let rough = super::varying_roughness_spectrum(&self.roughness, si, 4.0);
        let mut out = None;
        if lobes.has(BsdfFlags::DIFFUSE_REFLECTION) || lobes.has(BsdfFlags::DIFFUSE_TRANSMISSION) {
            out = product(out, product(self.base_color.spectrum(si), product(trans, s(self.has_diff_trans, &self.diff_trans))));
        }
        if lobes.has(BsdfFlags::GLOSSY_REFLECTION) {
            out = product(out, product(trans, product(rough, s(self.has.spec_tint, &self.spec_tint))));
        }
        if lobes.has(BsdfFlags::GLOSSY_TRANSMISSION) {
            out = product(out, product(trans, product(rough, self.base_color.spectrum(si))));
        }
        out
    }
}
