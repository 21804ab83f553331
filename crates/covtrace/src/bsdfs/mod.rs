//! BSDFs, in Mitsuba's convention: directions in the local shading frame, `wi` toward the
//! viewer (the side the path came from), `wo` sampled; `eval` includes the cosine |wo.z|.
#[cfg(test)]
pub(crate) mod chi2;
pub mod blendbsdf;
pub mod bumpmap;
pub mod conductor;
pub mod dielectric;
pub mod diffuse;
pub mod fresnel;
pub mod ior;
pub mod mask;
pub mod microfacet;
pub mod normalmap;
pub mod null;
pub mod phong;
pub mod plastic;
pub mod principled;
pub mod principledthin;
pub mod roughconductor;
pub mod roughdielectric;
pub mod roughplastic;
pub mod thindielectric;
pub mod twosided;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_micro;
#[cfg(test)]
mod tests_principled;
#[cfg(test)]
mod tests_spectra;

use crate::error::Result;
use crate::geometry::SurfaceInteraction;
use crate::frequency::linalg::Mat2;
use crate::frequency::operators::BrdfSpectrum;
use crate::math::{Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::{ColorParam, FloatParam};
use microfacet::MicrofacetType;
use std::f64::consts::PI;
use std::sync::Arc;

/// Which way importance flows, for non-symmetric BSDFs (refraction scales radiance by η²).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransportMode {
    Radiance,
    Importance,
}

/// Lobe kinds as bit flags.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct BsdfFlags(pub u32);

impl BsdfFlags {
    pub const DIFFUSE_REFLECTION: BsdfFlags = BsdfFlags(1);
    pub const GLOSSY_REFLECTION: BsdfFlags = BsdfFlags(2);
    pub const DELTA_REFLECTION: BsdfFlags = BsdfFlags(4);
    pub const DIFFUSE_TRANSMISSION: BsdfFlags = BsdfFlags(8);
    pub const GLOSSY_TRANSMISSION: BsdfFlags = BsdfFlags(16);
    pub const DELTA_TRANSMISSION: BsdfFlags = BsdfFlags(32);
    /// Evaluated on both sides of the surface.
    pub const TWO_SIDED: BsdfFlags = BsdfFlags(64);
    /// Straight pass-through (null, mask): wo = -wi, eta 1, weight 1. Always sampled together
    /// with DELTA_TRANSMISSION, so integrators treat it as a delta lobe; they may also skip
    /// such surfaces for shadow rays and emitter hits as Mitsuba 3's null interfaces.
    pub const NULL: BsdfFlags = BsdfFlags(128);
    pub const DELTA: BsdfFlags = BsdfFlags(4 | 32);
    pub const SMOOTH: BsdfFlags = BsdfFlags(1 | 2 | 8 | 16);

    #[inline]
    pub fn has(self, o: BsdfFlags) -> bool {
        self.0 & o.0 != 0
    }
    #[inline]
    pub fn union(self, o: BsdfFlags) -> BsdfFlags {
        BsdfFlags(self.0 | o.0)
    }
}

#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    /// Sampled direction, local frame.
    pub wo: Vec3,
    /// Solid-angle density (meaningless for delta lobes: set to 1 there).
    pub pdf: f32,
    /// eval(wi, wo) / pdf, including the cosine.
    pub weight: Color,
    /// The lobe that was sampled.
    pub lobe: BsdfFlags,
    /// Relative index of refraction along the sampled direction (1 for reflection).
    pub eta: f32,
}

/// What the frequency analysis needs to know about the BSDF lobe a path used (thesis 3.3.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LobeSpectrum {
    /// Lambertian: a Dirac spectrum in angle (removes all angular frequency).
    Diffuse,
    /// Normalised Phong lobe of this exponent (thesis B.1).
    Phong { exponent: f32 },
    /// Microfacet reflection with these alphas along the shading frame's s and t (clamped as the BSDF
    /// evaluates them).
    Microfacet { distribution: MicrofacetType, alpha_u: f32, alpha_v: f32 },
    /// Microfacet transmission (3.60–3.61) through an interface of relative index `eta` (interior over
    /// exterior, the side `z < 0` over the side `z > 0`).
    MicrofacetTransmission { distribution: MicrofacetType, alpha_u: f32, alpha_v: f32, eta: f32 },
    /// Perfect mirror, refraction or pass-through: the angular spectrum is not filtered (refraction's
    /// change of variables is `Covariance::refract_specular`, from the sample's `eta`).
    Specular,
}

impl LobeSpectrum {
    /// Covariance (cycles² per unit tangent²) of the lobe's amplitude spectrum on the outgoing angle in
    /// light-to-sensor order, in the equator-aligned tangent frame `(e₁, e₂)` of `w_out` (`e₁` in the plane
    /// of `w_in` and `w_out`, `(e₁, e₂, w_out)` right-handed; the sign of the off-diagonal term of
    /// anisotropic lobes depends on that handedness),
    /// for `Covariance::reflect` (reflection, half-angle map 3.47 included) or `Covariance::refract_rough`
    /// (transmission). `w_in`: towards the light (a path's sampled `wo`), `w_out`: towards the sensor (the
    /// path's `wi`); both in the local shading frame, pointing away from the surface.
    pub fn outgoing_spectrum(&self, w_in: Vec3, w_out: Vec3) -> BrdfSpectrum {
        match *self {
            LobeSpectrum::Diffuse => BrdfSpectrum::diffuse(),
            LobeSpectrum::Specular => BrdfSpectrum::specular(),
            LobeSpectrum::Phong { exponent } => BrdfSpectrum::phong(exponent as f64),
            LobeSpectrum::Microfacet { distribution, alpha_u, alpha_v } => {
                // A reflection lobe seen on the far side (a thin sheet's transmission, `principledthin`):
                // the outgoing direction is the mirror image of a reflected one.
                let w_out = if w_in.z * w_out.z < 0.0 { Vec3 { z: -w_out.z, ..w_out } } else { w_out };
                let h = (w_in + w_out).normalize();
                let cos_theta_d = (w_in.dot(h) as f64).abs();
                let half = half_vector_covariance(distribution, alpha_u, alpha_v, plane_azimuth(w_in, w_out, h));
                BrdfSpectrum::half_angle(&half, if cos_theta_d.is_finite() { cos_theta_d } else { 1.0 })
            }
            LobeSpectrum::MicrofacetTransmission { distribution, alpha_u, alpha_v, eta } => {
                // Indices relative to the exterior: the side z > 0 has 1, the side z < 0 has eta.
                let side = |w: Vec3| if w.z >= 0.0 { 1.0f32 } else { eta };
                let (eta_i, eta_o) = (side(w_in), side(w_out));
                let scale = (eta_o / (w_in * eta_i + w_out * eta_o).length().max(1e-6)) as f64;
                // Isotropic only (3.61 has one roughness): the smaller alpha, the conservative choice.
                let alpha = alpha_u.min(alpha_v) as f64;
                BrdfSpectrum::microfacet_transmission(alpha, distribution == MicrofacetType::Ggx, scale)
            }
        }
    }

    /// Largest angular variance of the lobe at normal incidence (cycles² per unit tangent²): how sharp it is.
    pub fn sharpness(&self) -> f64 {
        // Transmission: normal incidence through the interface.
        let w_out = if matches!(self, LobeSpectrum::MicrofacetTransmission { .. }) { -Vec3::Z } else { Vec3::Z };
        let c = self.outgoing_spectrum(Vec3::Z, w_out).cov;
        c[0][0].max(c[1][1])
    }

    /// The sharper of two lobes (keeps more angular frequency: the conservative choice when a path's
    /// lobe is not known).
    pub fn sharper(self, other: LobeSpectrum) -> LobeSpectrum {
        if other.sharpness() > self.sharpness() {
            other
        } else {
            self
        }
    }
}

/// Half-vector spectrum covariance of a microfacet distribution in tangent coordinates whose first axis
/// is at azimuth `psi` from the shading tangent s: `R diag(h(α_u), h(α_v)) Rᵀ`, `h` from
/// `BrdfSpectrum::beckmann` / `ggx` (derived; the rotation is first order for anisotropic lobes).
fn half_vector_covariance(distribution: MicrofacetType, alpha_u: f32, alpha_v: f32, psi: f64) -> Mat2 {
    let h = |a: f32| {
        let a = (a as f64).max(1e-4);
        match distribution {
            MicrofacetType::Beckmann => 1.0 / (2.0 * PI * PI * a * a),
            MicrofacetType::Ggx => 1.0 / (PI * PI * a * a),
        }
    };
    let (hu, hv) = (h(alpha_u), h(alpha_v));
    let (s, c) = psi.sin_cos();
    // First axis e1 = (c, s), second e2 = (−s, c) in (s, t): Σ_ij = Σ_k e_i,k h_k e_j,k.
    [[c * c * hu + s * s * hv, c * s * (hv - hu)], [c * s * (hv - hu), s * s * hu + c * c * hv]]
}

/// Azimuth (from s) of the in-plane axis of the half-vector frame: the direction in the plane of
/// `w_in`, `w_out` perpendicular to `h`, projected on the tangent plane (s at normal incidence).
fn plane_azimuth(w_in: Vec3, w_out: Vec3, h: Vec3) -> f64 {
    let d = w_out - w_in;
    let e = d - h * d.dot(h);
    if e.x * e.x + e.y * e.y < 1e-12 {
        0.0
    } else {
        (e.y as f64).atan2(e.x as f64)
    }
}

/// `sampled` restricted to the lobes of `flags`; all of `flags` when nothing of `sampled` is there
/// (a connection rather than a sample, or flags of another BSDF).
#[inline]
/// The sample of direction `wo` from a BSDF whose sampling is its own lobe mixture: weight eval/pdf
/// (None where the mixture's pdf vanishes).
pub(crate) fn mixture_sample<B: Bsdf + ?Sized>(
    b: &B,
    si: &SurfaceInteraction,
    wi: Vec3,
    wo: Vec3,
    mode: TransportMode,
    lobe: BsdfFlags,
    eta: f32,
) -> Option<BsdfSample> {
    let (f, pdf) = b.eval_pdf(si, wi, wo, mode);
    if !(pdf > 0.0) || !pdf.is_finite() {
        return None;
    }
    Some(BsdfSample { wo, pdf, weight: f / pdf, lobe, eta })
}

pub fn lobes_in(sampled: BsdfFlags, flags: BsdfFlags) -> BsdfFlags {
    let lobes = BsdfFlags(sampled.0 & flags.0 & !(BsdfFlags::TWO_SIDED.0 | BsdfFlags::NULL.0));
    if lobes.0 == 0 {
        BsdfFlags(flags.0 & !(BsdfFlags::TWO_SIDED.0 | BsdfFlags::NULL.0))
    } else {
        lobes
    }
}

pub trait Bsdf: Send + Sync + std::fmt::Debug {
    fn flags(&self) -> BsdfFlags;
    /// f(wi, wo) |cos wo|.
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> Color;
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> f32;
    /// `(eval, pdf)` in one call, the same values as the two calls (a BSDF overrides it to share their work).
    #[inline]
    fn eval_pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> (Color, f32) {
        (self.eval(si, wi, wo, mode), self.pdf(si, wi, wo, mode))
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample>;
    /// Directional albedo estimate for AOVs and denoisers (the reflectance for diffuse).
    fn albedo(&self, si: &SurfaceInteraction) -> Color;
    /// The spectrum of the lobe `sampled` (a `BsdfSample::lobe`) for the frequency analysis. With
    /// several lobes in `sampled` (e.g. `flags()` for a connection to an emitter, where every lobe
    /// contributes) or none of this BSDF's, the sharpest lobe present is returned (conservative;
    /// blendbsdf: of its weight-dominant component).
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum;
    /// Spatial covariance (cycles² per scene unit², shading frame `(s, t)`) of the textures modulating the
    /// lobe `sampled` at `si`: the `Σ_t` of `Covariance::texture` (3.48–3.49), including the spatial part
    /// of a textured roughness (3.50–3.51, [`varying_roughness_weight`]). None: nothing textured.
    fn texture_spectrum(&self, _si: &SurfaceInteraction, _sampled: BsdfFlags) -> Option<Mat2> {
        None
    }
    /// The smooth lobes through which a connection `wi → wo` (to an emitter) goes, each with its share of
    /// the luminance of `eval(si, wi, wo)` (shares sum to 1). The frequency analysis carries each lobe's
    /// spectrum with its share (property 5: the spectrum of a sum is the amplitude-weighted mixture), not the
    /// sharpest lobe's for all of the light (thesis 5.1.4: a non-local BRDF spectrum over-estimates).
    /// Default: one entry, every smooth lobe (`lobe_spectrum` then gives the sharpest).
    fn connection_lobes(&self, _si: &SurfaceInteraction, _wi: Vec3, _wo: Vec3, _mode: TransportMode) -> ConnectionLobes {
        ConnectionLobes::all(BsdfFlags(self.flags().0 & BsdfFlags::SMOOTH.0))
    }
}

/// Up to two smooth lobes of a connection with their shares of its luminance ([`Bsdf::connection_lobes`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConnectionLobes {
    pub lobes: [(BsdfFlags, f32); 2],
    pub n: usize,
}

impl ConnectionLobes {
    /// One entry: all of the connection through `lobes`.
    pub fn all(lobes: BsdfFlags) -> ConnectionLobes {
        ConnectionLobes { lobes: [(lobes, 1.0), (lobes, 0.0)], n: 1 }
    }

    /// Two lobes with their contributions `a`, `b` (colours: shares of their luminance; a black pair gives `a` all).
    pub fn split(lobe_a: BsdfFlags, a: Color, lobe_b: BsdfFlags, b: Color) -> ConnectionLobes {
        let (la, lb) = (a.luminance().max(0.0), b.luminance().max(0.0));
        let sum = la + lb;
        if !(sum > 0.0) || !sum.is_finite() {
            return ConnectionLobes::all(lobe_a.union(lobe_b));
        }
        ConnectionLobes { lobes: [(lobe_a, la / sum), (lobe_b, lb / sum)], n: 2 }
    }

    pub fn iter(&self) -> impl Iterator<Item = (BsdfFlags, f32)> + '_ {
        self.lobes[..self.n].iter().copied()
    }
}

/// Spatial mixture weight `a/(1+a)` of a textured lobe parameter (the model of
/// `Covariance::reflect_varying_roughness`, 3.50–3.51): the lobe's peak varies by the relative amount `a`.
/// Phong exponent `s` with contrast `ε`: `a = ε s/(s+1)`; microfacet alpha (peak `∝ 1/α²`): `a = 2ε`.
pub fn varying_roughness_weight(a: f64) -> f64 {
    let a = a.abs();
    a / (1.0 + a)
}

/// The spatial part of a textured lobe parameter: `w·Σ_τ` with `w` from [`varying_roughness_weight`]
/// and `a = gain·ε` (`ε` the texture's local contrast).
pub fn varying_roughness_spectrum(param: &FloatParam, si: &SurfaceInteraction, gain: f64) -> Option<Mat2> {
    let l = param.local_spectrum(si)?;
    let w = varying_roughness_weight(gain * l.contrast);
    Some(crate::frequency::linalg::scale(&l.cov, w))
}

/// The sharpest local value `α/(1+ε)` of a textured roughness (conservative, 3.50–3.51); `α` itself for a
/// constant.
pub fn sharpest_alpha(param: &FloatParam, si: &SurfaceInteraction, alpha: f32) -> f32 {
    match param.local_spectrum(si) {
        Some(l) => alpha / (1.0 + l.contrast as f32),
        None => alpha,
    }
}

/// A color parameter's spectrum, or None when absent / constant.
pub fn opt_spectrum(p: &Option<ColorParam>, si: &SurfaceInteraction) -> Option<Mat2> {
    p.as_ref().and_then(|p| p.spectrum(si))
}

/// Supported BSDF plugin types, for messages.
pub const SUPPORTED: &[&str] = &[
    "diffuse",
    "conductor",
    "roughconductor",
    "dielectric",
    "thindielectric",
    "roughdielectric",
    "plastic",
    "roughplastic",
    "phong",
    "twosided",
    "mask",
    "blendbsdf",
    "null",
    "bumpmap",
    "normalmap",
    "principled",
    "principledthin",
];

/// Build a BSDF plugin node (tag "bsdf"); nested BSDFs and textures come through `loader`.
pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let bsdf: Arc<dyn Bsdf> = match node.plugin.as_str() {
        "diffuse" => diffuse::load(node, loader)?,
        "conductor" => conductor::load(node, loader)?,
        "roughconductor" => roughconductor::load(node, loader)?,
        "dielectric" => dielectric::load(node, loader)?,
        "thindielectric" => thindielectric::load(node, loader)?,
        "roughdielectric" => roughdielectric::load(node, loader)?,
        "plastic" => plastic::load(node, loader)?,
        "roughplastic" => roughplastic::load(node, loader)?,
        "phong" => phong::load(node, loader)?,
        "twosided" => twosided::load(node, loader)?,
        "mask" => mask::load(node, loader)?,
        "blendbsdf" => blendbsdf::load(node, loader)?,
        "null" => null::load(node, loader)?,
        "bumpmap" => bumpmap::load(node, loader)?,
        "normalmap" => normalmap::load(node, loader)?,
        "principled" => principled::load(node, loader)?,
        "principledthin" => principledthin::load(node, loader)?,
        _ => return Err(crate::scene::unsupported(node, SUPPORTED)),
    };
    Ok(bsdf)
}
