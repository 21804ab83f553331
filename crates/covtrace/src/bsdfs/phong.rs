//! `phong`: the normalised modified Phong BRDF (Lafortune and Willems 1994) as in Mitsuba 0.5,
//! the glossy lobe of the thesis (appendix B.1): a Lambertian term plus
//! `ks (n + 2) / (2π) cos^n α`, α the angle between `wo` and the mirror direction of `wi`.
//! One-sided (black below the surface). Sampling picks the specular lobe with probability
//! lum(mean ks) / (lum(mean kd) + lum(mean ks)), then draws cos^n α around the mirror direction
//! (density (n + 1) / (2π) cos^n α) or the cosine hemisphere.
//!
//! Parameters: `exponent` (float or texture, 30), `specular_reflectance` (color or texture,
//! 0.2), `diffuse_reflectance` (color or texture, 0.5), `ensure_energy_conservation` (true:
//! constant reflectances whose sum exceeds 1 in some channel are scaled by 0.99 / max, as
//! Mitsuba 0.5 does; textured ones are left as given since their maximum is not known).
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::Result;
use crate::geometry::SurfaceInteraction;
use crate::math::warp::{square_to_cosine_hemisphere, square_to_cosine_hemisphere_pdf};
use crate::math::{vec3, Color, Frame, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::{ColorParam, FloatParam};
use std::f32::consts::{FRAC_1_PI, PI};
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let exponent = loader.float_param(node, "exponent", Some(30.0))?.unwrap();
    let mut ks = loader.color_param(node, "specular_reflectance", Some(Color::splat(0.2)))?.unwrap();
    let mut kd = loader.color_param(node, "diffuse_reflectance", Some(Color::splat(0.5)))?.unwrap();
    let conserve = node.boolean("ensure_energy_conservation", true)?;
    node.check_all_used(&["exponent", "specular_reflectance", "diffuse_reflectance", "ensure_energy_conservation"])?;
    if let FloatParam::Constant(e) = exponent {
        if !(e >= 0.0) || !e.is_finite() {
            return Err(crate::Error::at(&node.loc, format!("phong: exponent must be finite and ≥ 0, got {e}")));
        }
    }
    if conserve {
        if let (ColorParam::Constant(s), ColorParam::Constant(d)) = (&ks, &kd) {
            let m = (*s + *d).max_component();
            if m > 1.0 {
                let scale = 0.99 / m;
                ks = ColorParam::Constant(*s * scale);
                kd = ColorParam::Constant(*d * scale);
            }
        }
    }
    Ok(Arc::new(Phong::new(exponent, ks, kd)))
}

#[derive(Debug)]
pub struct Phong {
    pub exponent: FloatParam,
    pub specular_reflectance: ColorParam,
    pub diffuse_reflectance: ColorParam,
    specular_sampling_weight: f32,
}

impl Phong {
    pub fn new(exponent: FloatParam, specular_reflectance: ColorParam, diffuse_reflectance: ColorParam) -> Phong {
        let s = specular_reflectance.mean().luminance().max(0.0);
        let d = diffuse_reflectance.mean().luminance().max(0.0);
        let specular_sampling_weight = if s + d > 0.0 { s / (s + d) } else { 0.0 };
        Phong { exponent, specular_reflectance, diffuse_reflectance, specular_sampling_weight }
    }

    #[inline]
    fn cos_alpha(wi: Vec3, wo: Vec3) -> f32 {
        vec3(-wi.x, -wi.y, wi.z).dot(wo)
    }

    fn pdf_with(&self, wi: Vec3, wo: Vec3, n: f32) -> f32 {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return 0.0;
        }
        let ca = Self::cos_alpha(wi, wo);
        let spec = if ca > 0.0 { ca.powf(n) * (n + 1.0) * (0.5 * FRAC_1_PI) } else { 0.0 };
        let w = self.specular_sampling_weight;
        w * spec + (1.0 - w) * square_to_cosine_hemisphere_pdf(wo)
    }

    fn eval_with(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, n: f32) -> Color {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return Color::BLACK;
        }
        let ca = Self::cos_alpha(wi, wo);
        let mut f = self.diffuse_reflectance.eval(si) * FRAC_1_PI;
        if ca > 0.0 {
            f += self.specular_reflectance.eval(si) * ((n + 2.0) * (0.5 * FRAC_1_PI) * ca.powf(n));
        }
        f * wo.z
    }
}

impl Bsdf for Phong {
    fn flags(&self) -> BsdfFlags {
        BsdfFlags::DIFFUSE_REFLECTION.union(BsdfFlags::GLOSSY_REFLECTION)
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> Color {
        self.eval_with(si, wi, wo, self.exponent.eval(si))
    }
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> f32 {
        self.pdf_with(wi, wo, self.exponent.eval(si))
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, _: TransportMode) -> Option<BsdfSample> {
        if wi.z <= 0.0 {
            return None;
        }
        let n = self.exponent.eval(si);
        let (wo, lobe) = if u1 < self.specular_sampling_weight {
            let cos_a = u2.y.powf(1.0 / (n + 1.0));
            let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
            let (s, c) = (2.0 * PI * u2.x).sin_cos();
            let r = vec3(-wi.x, -wi.y, wi.z);
            (Frame::from_z(r).to_world(vec3(sin_a * c, sin_a * s, cos_a)), BsdfFlags::GLOSSY_REFLECTION)
        } else {
            (square_to_cosine_hemisphere(u2), BsdfFlags::DIFFUSE_REFLECTION)
        };
        if wo.z <= 0.0 {
            return None;
        }
        let pdf = self.pdf_with(wi, wo, n);
        if !(pdf > 0.0) {
            return None;
        }
        let weight = self.eval_with(si, wi, wo, n) / pdf;
        Some(BsdfSample { wo, pdf, weight, lobe, eta: 1.0 })
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.diffuse_reflectance.eval(si) + self.specular_reflectance.eval(si)
    }
    /// Diffuse lobe → `Diffuse`, glossy lobe (or a connection) → `Phong`; a textured exponent of local
    /// contrast ε reports the sharpest local lobe `s(1+ε)` (3.50–3.51, conservative).
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        if super::lobes_in(sampled, self.flags()).has(BsdfFlags::GLOSSY_REFLECTION) {
            let s = self.exponent.eval(si);
            let eps = self.exponent.local_spectrum(si).map(|l| l.contrast as f32).unwrap_or(0.0);
            LobeSpectrum::Phong { exponent: s * (1.0 + eps) }
        } else {
            LobeSpectrum::Diffuse
        }
    }
    /// Diffuse lobe: `diffuse_reflectance`; glossy: `specular_reflectance` and the exponent's spatial part
    /// (3.50–3.51, `a = ε s/(s+1)`), combined by property 6.
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        if super::lobes_in(sampled, self.flags()).has(BsdfFlags::GLOSSY_REFLECTION) {
            let s = self.exponent.eval(si) as f64;
            let rough = super::varying_roughness_spectrum(&self.exponent, si, s / (s + 1.0));
            crate::textures::spectrum::product(self.specular_reflectance.spectrum(si), rough)
        } else {
            self.diffuse_reflectance.spectrum(si)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsdfs::chi2::{assert_bsdf_sampling_consistent, chi2_test, sidak, test_directions, test_si, Chi2Config, ALPHA};
    use crate::math::rgb;

    // Chi-square tests in this module: 3 directions × 3 parameter sets.
    const TESTS: usize = 9;

    fn phong(n: f32, ks: f32, kd: f32) -> Phong {
        Phong::new(FloatParam::Constant(n), ColorParam::Constant(Color::splat(ks)), ColorParam::Constant(Color::splat(kd)))
    }

    #[test]
    fn sampling_matches_pdf() {
        for b in [phong(30.0, 0.2, 0.5), phong(5.0, 0.6, 0.1), phong(200.0, 1.0, 0.0)] {
            for wi in test_directions() {
                assert_bsdf_sampling_consistent(&b, &test_si(), wi, TransportMode::Radiance, TESTS);
            }
        }
    }

    /// Draws from a Phong lobe of exponent 25 but reports exponent 30's pdf and weight:
    /// consistent per sample, so only the chi-square statistic can catch it.
    #[derive(Debug)]
    struct NearMiss(Phong, Phong);
    impl Bsdf for NearMiss {
        fn flags(&self) -> BsdfFlags {
            self.0.flags()
        }
        fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, m: TransportMode) -> Color {
            self.0.eval(si, wi, wo, m)
        }
        fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, m: TransportMode) -> f32 {
            self.0.pdf(si, wi, wo, m)
        }
        fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, m: TransportMode) -> Option<BsdfSample> {
            let mut s = self.1.sample(si, wi, u1, u2, m)?;
            s.pdf = self.0.pdf(si, wi, s.wo, m);
            s.weight = self.0.eval(si, wi, s.wo, m) / s.pdf;
            Some(s)
        }
        fn albedo(&self, si: &SurfaceInteraction) -> Color {
            self.0.albedo(si)
        }
        fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
            self.0.lobe_spectrum(si, sampled)
        }
    }

    #[test]
    fn chi2_catches_a_slightly_wrong_exponent() {
        let b = NearMiss(phong(30.0, 1.0, 0.0), phong(25.0, 1.0, 0.0));
        let r = chi2_test(&b, &test_si(), test_directions()[1], TransportMode::Radiance, &Chi2Config::default());
        assert_eq!(r.inconsistent, 0);
        assert!(r.p_value < sidak(ALPHA, TESTS), "p = {}", r.p_value);
    }

    #[test]
    fn normalised_lobe_at_normal_incidence() {
        // At wi = z the specular lobe is centred on the normal: ∫ (n+2)/(2π) cos^n θ cos θ dω = 1.
        // Check by midpoint quadrature in θ (independent of the sampler).
        let b = phong(30.0, 1.0, 0.0);
        let si = test_si();
        let steps = 20000;
        let mut sum = 0.0f64;
        for i in 0..steps {
            let theta = (i as f64 + 0.5) / steps as f64 * std::f64::consts::FRAC_PI_2;
            let wo = vec3(theta.sin() as f32, 0.0, theta.cos() as f32);
            let f = b.eval(&si, Vec3::Z, wo, TransportMode::Radiance).r as f64;
            sum += f * 2.0 * std::f64::consts::PI * theta.sin() * (std::f64::consts::FRAC_PI_2 / steps as f64);
        }
        assert!((sum - 1.0).abs() < 1e-3, "albedo {sum}");
    }

    #[test]
    fn values_and_spectrum() {
        let b = Phong::new(FloatParam::Constant(10.0), ColorParam::Constant(rgb(0.1, 0.2, 0.3)), ColorParam::Constant(Color::splat(0.4)));
        let si = test_si();
        let wi = vec3(0.6, 0.0, 0.8);
        let wo = vec3(-0.6, 0.0, 0.8);
        let f = b.eval(&si, wi, wo, TransportMode::Radiance);
        let spec = 12.0 / (2.0 * PI);
        assert!((f.g - (0.4 / PI + 0.2 * spec) * 0.8).abs() < 1e-5);
        assert!(b.eval(&si, vec3(0.6, 0.0, -0.8), wo, TransportMode::Radiance).is_black());
        assert_eq!(b.lobe_spectrum(&si, BsdfFlags::GLOSSY_REFLECTION), LobeSpectrum::Phong { exponent: 10.0 });
        assert_eq!(b.lobe_spectrum(&si, BsdfFlags::DIFFUSE_REFLECTION), LobeSpectrum::Diffuse);
        assert_eq!(b.lobe_spectrum(&si, b.flags()), LobeSpectrum::Phong { exponent: 10.0 });
    }
}
