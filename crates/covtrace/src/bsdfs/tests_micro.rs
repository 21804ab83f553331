//! Tests of the microfacet, conductor, dielectric and plastic families: χ² goodness of fit of
//! sampling against pdf (with sample weight = eval/pdf checked on every sample), energy
//! conservation, reciprocity, pdf normalisation, and Fresnel against hand values.
use super::conductor::Conductor;
use super::dielectric::Dielectric;
use super::fresnel::*;
use super::ior::{conductor_preset, lookup_ior};
use super::microfacet::*;
use super::plastic::Plastic;
use super::roughconductor::RoughConductor;
use super::roughdielectric::RoughDielectric;
use super::roughplastic::{CoatingTables, RoughPlastic};
use super::thindielectric::ThinDielectric;
use super::{chi2, Bsdf, BsdfFlags, TransportMode};
use crate::geometry::SurfaceInteraction;
use crate::math::{vec3, Color, Vec2, Vec3};
use crate::scene::loader::{LoaderCache, PluginLoader};
use crate::textures::{ColorParam, FloatParam};
use std::f64::consts::PI;

fn si() -> SurfaceInteraction {
    chi2::test_si()
}

/// splitmix64 uniforms in [0, 1) for the BSDF tests.
pub(super) struct Rng(pub(super) u64);
impl Rng {
    pub(super) fn next(&mut self) -> f32 {
        // splitmix64
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^= z >> 31;
        ((z >> 40) as f32) / (1u64 << 24) as f32
    }
}

fn dir(theta_deg: f32, phi_deg: f32) -> Vec3 {
    let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
    vec3(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
}

fn c(v: f32) -> ColorParam {
    ColorParam::Constant(Color::splat(v))
}

fn rough_conductor(ty: MicrofacetType, au: f32, av: f32, visible: bool) -> RoughConductor {
    RoughConductor {
        ty,
        alpha_u: FloatParam::Constant(au),
        alpha_v: FloatParam::Constant(av),
        sample_visible: visible,
        eta: ColorParam::Constant(Color::from_array([0.2, 0.92, 1.1])),
        k: ColorParam::Constant(Color::from_array([3.9, 2.45, 2.14])),
        specular_reflectance: None,
    }
}

fn rough_dielectric(ty: MicrofacetType, au: f32, av: f32, visible: bool, eta: f32) -> RoughDielectric {
    RoughDielectric {
        eta,
        ty,
        alpha_u: FloatParam::Constant(au),
        alpha_v: FloatParam::Constant(av),
        sample_visible: visible,
        specular_reflectance: None,
        specular_transmittance: None,
    }
}

// ---------------------------------------------------------------------------------------------
// χ² test of sampling, with the shared framework (`super::chi2`, after Mitsuba's chi2 tests):
// directions binned in (cos θ, φ) cells over the sphere, pdf integrated per cell by Simpson's
// rule, low-expectation cells pooled, Pearson's statistic. Finer than its defaults here (10⁶
// samples, 60 × 120 cells) to resolve lobes down to alpha 0.15. Significance: α = 0.01 for the
// whole family of CHI2_TESTS tests, Šidák-corrected to 1 - (1 - 0.01)^(1/CHI2_TESTS) per test.
//
// Two checks are added to the framework's: the number of samples returned must match
// N·∫pdf (the mass of invalid or below-horizon directions is part of the distribution; 5σ
// plus 5e-4·N for the quadrature), and up to 1e-4·N samples may miss weight = eval/pdf at
// the framework's 1e-3: for refraction the half vector rebuilt from (wi, wo) in single
// precision loses digits near grazing angles.
// ---------------------------------------------------------------------------------------------
const CHI2_TESTS: usize = 15;

/// Delta lobes are no part of a density: they are dropped from the sampler under test.
#[derive(Debug)]
struct SmoothPart<'a>(&'a dyn Bsdf);
impl Bsdf for SmoothPart<'_> {
    fn flags(&self) -> BsdfFlags {
        self.0.flags()
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> Color {
        self.0.eval(si, wi, wo, mode)
    }
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> f32 {
        self.0.pdf(si, wi, wo, mode)
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<super::BsdfSample> {
        self.0.sample(si, wi, u1, u2, mode).filter(|s| !s.lobe.has(BsdfFlags::DELTA))
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.0.albedo(si)
    }
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> super::LobeSpectrum {
        self.0.lobe_spectrum(si, sampled)
    }
}

fn chi2_test(name: &str, bsdf: &dyn Bsdf, wi: Vec3, mode: TransportMode) {
    let seed = name.bytes().fold(1469598103934665603u64, |h, b| (h ^ b as u64).wrapping_mul(1099511628211));
    let cfg = chi2::Chi2Config { samples: 1_000_000, res_cos: 60, res_phi: 120, simpson: 8, seed, ..Default::default() };
    let adapter = SmoothPart(bsdf);
    let r = chi2::chi2_test(&adapter, &si(), wi, mode, &cfg);
    let n = cfg.samples as f64;
    eprintln!(
        "{}: chi2 {:.1}, dof {}, p {:.4}, ∫pdf {:.5}, accepted {} ({} inconsistent)",
        name, r.chi2, r.dof, r.p_value, r.pdf_integral, r.accepted, r.inconsistent
    );
    assert!(r.inconsistent as f64 <= 1e-4 * n, "{}: {} samples disagree with eval/pdf: {:?}", name, r.inconsistent, r.messages);
    assert!(!r.impossible_samples, "{}: samples where pdf is zero: {:?}", name, r.messages);
    assert!(r.pdf_integral <= 1.0 + 2e-3, "{}: pdf integrates to {}", name, r.pdf_integral);
    let i = r.pdf_integral.min(1.0);
    let sigma = (n * i * (1.0 - i)).sqrt();
    assert!(
        (r.accepted as f64 - n * i).abs() <= 5.0 * sigma + 5e-4 * n,
        "{}: {} samples returned, pdf predicts {:.0}",
        name,
        r.accepted,
        n * i
    );
    let level = chi2::sidak(chi2::ALPHA, CHI2_TESTS);
    assert!(r.p_value > level, "{}: sampling does not follow pdf: chi2 = {:.1} for {} dof, p = {:.2e} < {:.2e}", name, r.chi2, r.dof, r.p_value, level);
}

#[test]
fn chi2_roughconductor() {
    use MicrofacetType::*;
    let r = TransportMode::Radiance;
    chi2_test("rc beckmann iso vis", &rough_conductor(Beckmann, 0.3, 0.3, true), dir(40.0, 10.0), r);
    chi2_test("rc ggx aniso vis", &rough_conductor(Ggx, 0.2, 0.5, true), dir(60.0, 30.0), r);
    chi2_test("rc beckmann aniso vis", &rough_conductor(Beckmann, 0.15, 0.4, true), dir(70.0, 200.0), r);
    chi2_test("rc ggx iso all", &rough_conductor(Ggx, 0.3, 0.3, false), dir(30.0, 0.0), r);
    chi2_test("rc beckmann aniso all", &rough_conductor(Beckmann, 0.2, 0.4, false), dir(50.0, 120.0), r);
    // The Beckmann slope inversion at its extremes: normal and grazing incidence.
    chi2_test("rc beckmann normal", &rough_conductor(Beckmann, 0.25, 0.25, true), dir(0.0, 0.0), r);
    chi2_test("rc beckmann grazing", &rough_conductor(Beckmann, 0.5, 0.3, true), dir(86.0, 45.0), r);
}

#[test]
fn chi2_roughdielectric() {
    use MicrofacetType::*;
    let (r, i) = (TransportMode::Radiance, TransportMode::Importance);
    chi2_test("rd beckmann out", &rough_dielectric(Beckmann, 0.3, 0.3, true, 1.5), dir(30.0, 0.0), r);
    chi2_test("rd ggx in", &rough_dielectric(Ggx, 0.4, 0.4, true, 1.5), -dir(50.0, 45.0), i);
    chi2_test("rd ggx all out", &rough_dielectric(Ggx, 0.3, 0.3, false, 1.33), dir(60.0, 90.0), r);
    chi2_test("rd beckmann aniso in tir", &rough_dielectric(Beckmann, 0.2, 0.35, true, 1.5), -dir(70.0, 300.0), r);
}

#[test]
fn chi2_plastics() {
    use MicrofacetType::*;
    let r = TransportMode::Radiance;
    let rp = RoughPlastic::new(Beckmann, 0.2, true, 1.49, c(0.5), None, false);
    chi2_test("roughplastic beckmann", &rp, dir(30.0, 0.0), r);
    let rp = RoughPlastic::new(Ggx, 0.4, false, 1.6, ColorParam::Constant(Color::from_array([0.8, 0.2, 0.1])), None, true);
    chi2_test("roughplastic ggx all", &rp, dir(70.0, 60.0), r);
    let p = Plastic::new(1.49, c(0.3), None, false);
    chi2_test("plastic", &p, dir(45.0, 0.0), r);
    let p = Plastic::new(1.8, c(0.9), Some(c(0.5)), true);
    chi2_test("plastic nonlinear", &p, dir(80.0, 0.0), r);
}

// ---------------------------------------------------------------------------------------------
// Energy, reciprocity, normalisation.
// ---------------------------------------------------------------------------------------------

/// ∫ g(ω) dω over the sphere with an (θ, φ) Gauss grid, fine enough for alpha ≥ 0.1 lobes.
fn sphere_integral(g: impl Fn(Vec3) -> f64) -> f64 {
    sphere_integral_n(200, g)
}

/// ∫ g(ω) dω over the sphere: Gauss–Legendre (4 nodes) in 400 θ bands × `np` φ steps.
pub(super) fn sphere_integral_n(np: usize, g: impl Fn(Vec3) -> f64) -> f64 {
    let nt = 400;
    let (gx, gw) = gauss_legendre(4);
    let mut sum = 0.0;
    for i in 0..nt {
        let (t0, t1) = (PI * i as f64 / nt as f64, PI * (i + 1) as f64 / nt as f64);
        for (a, wa) in gx.iter().zip(&gw) {
            let th = 0.5 * (t0 + t1) + 0.5 * (t1 - t0) * a;
            let wt = wa * 0.5 * (t1 - t0) * th.sin();
            for j in 0..np {
                let ph = 2.0 * PI * (j as f64 + 0.5) / np as f64;
                let w = vec3((th.sin() * ph.cos()) as f32, (th.sin() * ph.sin()) as f32, th.cos() as f32);
                sum += wt * (2.0 * PI / np as f64) * g(w);
            }
        }
    }
    sum
}

#[test]
fn white_furnace_conductors() {
    let si = si();
    // eta = 0, k = 1 is a perfect reflector (|F| = 1): what remains is masking loss only.
    let smooth = Conductor { eta: c(0.0), k: c(1.0), specular_reflectance: None };
    for th in [0.0f32, 30.0, 60.0, 85.0] {
        let s = smooth.sample(&si, dir(th, 10.0), 0.5, Vec2 { x: 0.5, y: 0.5 }, TransportMode::Radiance).unwrap();
        assert!((s.weight.r - 1.0).abs() < 1e-6 && (s.weight.b - 1.0).abs() < 1e-6, "{:?}", s.weight);
        assert!((s.wo - vec3(-dir(th, 10.0).x, -dir(th, 10.0).y, dir(th, 10.0).z)).length() < 1e-6);
    }
    for ty in [MicrofacetType::Beckmann, MicrofacetType::Ggx] {
        for (alpha, th) in [(0.1f32, 0.0f32), (0.3, 45.0), (0.6, 70.0), (0.05, 80.0)] {
            let mut b = rough_conductor(ty, alpha, alpha, true);
            b.eta = c(0.0);
            b.k = c(1.0);
            let wi = dir(th, 0.0);
            // Grazing narrow lobes are thin in φ: a fine azimuthal grid.
            let albedo = sphere_integral_n(3000, |w| b.eval(&si, wi, w, TransportMode::Radiance).r as f64);
            assert!(albedo <= 1.0 + 2e-3, "{:?} α {} θ {}: albedo {}", ty, alpha, th, albedo);
            if alpha <= 0.1 && th == 0.0 {
                assert!(albedo > 0.98, "{:?} α {}: albedo {}", ty, alpha, albedo);
            }
            // The sampling estimate agrees with the quadrature.
            let mut rng = Rng(42);
            let n = 200_000;
            let mut sum = 0.0f64;
            let mut sum2 = 0.0f64;
            for _ in 0..n {
                if let Some(s) = b.sample(&si, wi, rng.next(), Vec2 { x: rng.next(), y: rng.next() }, TransportMode::Radiance) {
                    sum += s.weight.r as f64;
                    sum2 += (s.weight.r as f64).powi(2);
                }
            }
            let mean = sum / n as f64;
            let sigma = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
            // 5σ: a false failure has probability ~6e-7.
            assert!((mean - albedo).abs() < 5.0 * sigma + 2e-3, "{:?} α {} θ {}: MC {} vs quadrature {}", ty, alpha, th, mean, albedo);
        }
    }
}

#[test]
fn reciprocity() {
    let si = si();
    let mut rng = Rng(7);
    let rc = rough_conductor(MicrofacetType::Ggx, 0.2, 0.45, true);
    let rp = RoughPlastic::new(MicrofacetType::Beckmann, 0.25, true, 1.5, c(0.6), None, true);
    let rd = rough_dielectric(MicrofacetType::Beckmann, 0.3, 0.2, true, 1.5);
    let mut checked = 0;
    for _ in 0..2000 {
        let a = dir(rng.next() * 89.0, rng.next() * 360.0);
        let b = dir(rng.next() * 89.0, rng.next() * 360.0);
        let imp = TransportMode::Importance;
        for bsdf in [&rc as &dyn Bsdf, &rp, &rd] {
            let f_ab = bsdf.eval(&si, a, b, imp).g / b.z;
            let f_ba = bsdf.eval(&si, b, a, imp).g / a.z;
            assert!((f_ab - f_ba).abs() <= 1e-4 * f_ab.abs().max(1e-2), "{:?}: {} vs {}", bsdf, f_ab, f_ba);
        }
        // Transmission: radiance-mode f(a → b) equals importance-mode f(b → a).
        let bt = -b;
        let f_rad = rd.eval(&si, a, bt, TransportMode::Radiance).g / bt.z.abs();
        let f_imp = rd.eval(&si, bt, a, imp).g / a.z.abs();
        assert!((f_rad - f_imp).abs() <= 1e-4 * f_rad.abs().max(1e-2), "{} vs {} at {:?} {:?}", f_rad, f_imp, a, bt);
        if f_rad > 0.0 {
            checked += 1;
        }
    }
    // About a fifth of random (upper, lower) pairs admit a refraction half vector.
    assert!(checked > 200, "too few transmission pairs with a nonzero value: {}", checked);
}

#[test]
fn pdfs_integrate_to_at_most_one() {
    let si = si();
    let r = TransportMode::Radiance;
    let rc = rough_conductor(MicrofacetType::Beckmann, 0.2, 0.2, true);
    let rd = rough_dielectric(MicrofacetType::Ggx, 0.3, 0.3, true, 1.5);
    let rp = RoughPlastic::new(MicrofacetType::Ggx, 0.2, true, 1.5, c(0.5), None, false);
    let p = Plastic::new(1.5, c(0.5), None, false);
    for th in [0.0f32, 40.0, 75.0] {
        let wi = dir(th, 20.0);
        let i_rc = sphere_integral(|w| rc.pdf(&si, wi, w, r) as f64);
        let i_rd = sphere_integral(|w| rd.pdf(&si, wi, w, r) as f64);
        let i_rd_in = sphere_integral(|w| rd.pdf(&si, -wi, w, r) as f64);
        let i_rp = sphere_integral(|w| rp.pdf(&si, wi, w, r) as f64);
        let i_p = sphere_integral(|w| p.pdf(&si, wi, w, r) as f64);
        for (name, v) in [("rc", i_rc), ("rd", i_rd), ("rd in", i_rd_in), ("rp", i_rp), ("plastic", i_p)] {
            assert!(v <= 1.0 + 2e-3, "{} θ {}: ∫pdf = {}", name, th, v);
        }
        if th == 0.0 {
            assert!(i_rc > 0.99 && i_rd > 0.99 && i_rp > 0.99, "{} {} {}", i_rc, i_rd, i_rp);
        }
        // Plastic's smooth part has the diffuse-selection probability as its mass.
        let t_i = 1.0 - fresnel_dielectric(wi.z, 1.5).0 as f64;
        let w = 1.0 / 1.5; // specular sampling weight: 1 / (0.5 + 1)
        let pd = t_i * (1.0 - w) / (t_i * (1.0 - w) + (1.0 - t_i) * w);
        assert!((i_p - pd).abs() < 1e-3, "plastic ∫pdf {} vs {}", i_p, pd);
    }
}

// ---------------------------------------------------------------------------------------------
// Smooth dielectrics.
// ---------------------------------------------------------------------------------------------

#[test]
fn dielectric_weights_and_directions() {
    let si = si();
    let d = Dielectric { eta: 1.5, specular_reflectance: None, specular_transmittance: None };
    for &(th, sign) in &[(0.0f32, 1.0f32), (30.0, 1.0), (60.0, 1.0), (20.0, -1.0), (40.0, -1.0), (50.0, -1.0)] {
        let wi = dir(th, 30.0) * sign;
        let (f, ..) = fresnel_dielectric(wi.z, 1.5);
        let eps = 1e-4;
        let refl = d.sample(&si, wi, (f - eps).max(0.0), Vec2 { x: 0.5, y: 0.5 }, TransportMode::Importance).unwrap();
        assert_eq!(refl.lobe, BsdfFlags::DELTA_REFLECTION);
        assert!((refl.wo - vec3(-wi.x, -wi.y, wi.z)).length() < 1e-6);
        assert_eq!(refl.weight.r, 1.0);
        if f < 1.0 - eps {
            let tr = d.sample(&si, wi, f + eps, Vec2 { x: 0.5, y: 0.5 }, TransportMode::Importance).unwrap();
            assert_eq!(tr.lobe, BsdfFlags::DELTA_TRANSMISSION);
            // Importance: weights are 1 for both lobes, so F·1 + (1-F)·1 = 1.
            assert_eq!(tr.weight.r, 1.0);
            // Snell: n_i sin θi = n_t sin θt, the transmitted ray on the other side.
            let (ni, nt) = if wi.z > 0.0 { (1.0, 1.5) } else { (1.5, 1.0) };
            let sin_i = (1.0 - wi.z * wi.z).sqrt();
            let sin_t = (1.0 - tr.wo.z * tr.wo.z).sqrt();
            assert!((ni * sin_i - nt * sin_t).abs() < 1e-5, "{} {}", ni * sin_i, nt * sin_t);
            assert!(tr.wo.z * wi.z < 0.0 && (tr.wo.length() - 1.0).abs() < 1e-5);
            assert!((tr.eta - nt / ni).abs() < 1e-6);
            // Radiance: scaled by (n_i / n_t)².
            let trr = d.sample(&si, wi, f + eps, Vec2 { x: 0.5, y: 0.5 }, TransportMode::Radiance).unwrap();
            assert!((trr.weight.r - (ni / nt) * (ni / nt)).abs() < 1e-6);
        } else {
            assert!(wi.z < 0.0, "total internal reflection only from inside");
        }
    }
    // Reflection is chosen with probability F.
    let wi = dir(50.0, 0.0);
    let f = fresnel_dielectric(wi.z, 1.5).0;
    let n = 100_000;
    let refl = (0..n)
        .filter(|&i| {
            let s = d.sample(&si, wi, (i as f32 + 0.5) / n as f32, Vec2 { x: 0.5, y: 0.5 }, TransportMode::Radiance).unwrap();
            s.lobe == BsdfFlags::DELTA_REFLECTION
        })
        .count();
    assert!((refl as f32 / n as f32 - f).abs() < 2e-5);
}

#[test]
fn thin_dielectric_sums_internal_reflections() {
    let si = si();
    let t = ThinDielectric { eta: 1.5, specular_reflectance: None, specular_transmittance: None };
    let r = 0.04f32; // ((1.5-1)/(1.5+1))²
    // R + T R T + T R R R T + ... = R + T² R / (1 - R²)
    let expected = r + (1.0 - r) * (1.0 - r) * r / (1.0 - r * r);
    assert!((t.reflectance(1.0) - expected).abs() < 1e-6);
    let s = t.sample(&si, Vec3::Z, 0.5, Vec2 { x: 0.5, y: 0.5 }, TransportMode::Radiance).unwrap();
    assert_eq!(s.lobe, BsdfFlags::DELTA_TRANSMISSION);
    assert!((s.wo + Vec3::Z).length() < 1e-6 && s.weight.r == 1.0);
    let wi = -dir(35.0, 10.0);
    let s = t.sample(&si, wi, 0.0, Vec2 { x: 0.5, y: 0.5 }, TransportMode::Radiance).unwrap();
    assert_eq!(s.lobe, BsdfFlags::DELTA_REFLECTION);
    assert!((s.wo - vec3(-wi.x, -wi.y, wi.z)).length() < 1e-6);
}

#[test]
fn fresnel_hand_values() {
    // Normal incidence: ((n-1)/(n+1))² from both sides.
    assert!((fresnel_dielectric(1.0, 1.5).0 - 0.04).abs() < 1e-6);
    assert!((fresnel_dielectric(-1.0, 1.5).0 - 0.04).abs() < 1e-6);
    assert!((fresnel_dielectric(1.0, 1.333).0 - (0.333f32 / 2.333).powi(2)).abs() < 1e-6);
    // 45° into n = 1.5, by hand: rs = -0.30335, rp = 0.09204 → 0.050247.
    let c45 = std::f32::consts::FRAC_1_SQRT_2;
    let (r, ct, eta_it, eta_ti) = fresnel_dielectric(c45, 1.5);
    assert!((r - 0.050247).abs() < 2e-5, "{}", r);
    assert!((ct + 0.881917).abs() < 1e-5 && eta_it == 1.5 && (eta_ti - 1.0 / 1.5).abs() < 1e-7);
    // Critical angle asin(1/1.5) = 41.81°: total internal reflection beyond it.
    assert_eq!(fresnel_dielectric(-(50f32.to_radians().cos()), 1.5).0, 1.0);
    assert_eq!(fresnel_dielectric(-(42f32.to_radians().cos()), 1.5).0, 1.0);
    let below = fresnel_dielectric(-(41.5f32.to_radians().cos()), 1.5);
    assert!(below.0 < 1.0 && below.1 > 0.0);
    assert_eq!(fresnel_dielectric(0.3, 1.0).0, 0.0);
    assert_eq!(fresnel_dielectric(0.0, 1.5).0, 1.0);
}

/// Moeller's closed form of the unpolarised conductor reflectance (an independent oracle).
fn conductor_oracle(ci: f64, n: f64, k: f64) -> f64 {
    let (c2, s2) = (ci * ci, 1.0 - ci * ci);
    let t1 = n * n - k * k - s2;
    let a2b2 = (t1 * t1 + 4.0 * n * n * k * k).sqrt();
    let a = (0.5 * (a2b2 + t1)).max(0.0).sqrt();
    let rs = (a2b2 + c2 - 2.0 * ci * a) / (a2b2 + c2 + 2.0 * ci * a);
    let t3 = a2b2 * c2 + s2 * s2;
    let t4 = 2.0 * ci * a * s2;
    let rp = rs * (t3 - t4) / (t3 + t4);
    0.5 * (rs + rp)
}

#[test]
fn conductor_fresnel() {
    for &(n, k) in &[(0.2f32, 3.9f32), (1.66, 9.2), (0.14, 1.6), (4.37, 5.2), (1.5, 0.0), (0.0, 1.0)] {
        // Normal incidence: ((n-1)² + k²)/((n+1)² + k²).
        let r0 = ((n - 1.0).powi(2) + k * k) / ((n + 1.0).powi(2) + k * k);
        assert!((fresnel_conductor(1.0, n, k) - r0).abs() < 1e-5, "{} {}", n, k);
        for i in 0..=20 {
            let ci = i as f32 / 20.0;
            let v = fresnel_conductor(ci, n, k);
            let o = conductor_oracle(ci as f64, n as f64, k as f64) as f32;
            assert!((v - o).abs() < 1e-5, "n {} k {} cos {}: {} vs {}", n, k, ci, v, o);
            if k == 0.0 {
                assert!((v - fresnel_dielectric(ci.max(1e-6), n).0).abs() < 1e-5);
            }
            if n == 0.0 && k == 1.0 {
                assert!((v - 1.0).abs() < 1e-6);
            }
        }
    }
}

#[test]
fn diffuse_fresnel_fits_match_integral() {
    for eta in [1.2f32, 1.33, 1.5, 2.0, 2.4] {
        for e in [eta, 1.0 / eta] {
            // 2 ∫ F(μ) μ dμ by the midpoint rule.
            let n = 200_000;
            let integral: f64 = (0..n)
                .map(|i| {
                    let mu = (i as f64 + 0.5) / n as f64;
                    fresnel_dielectric(mu as f32, e).0 as f64 * mu
                })
                .sum::<f64>()
                * 2.0
                / n as f64;
            let fit = fresnel_diffuse_reflectance(e) as f64;
            assert!((fit - integral).abs() < 6e-3, "eta {}: fit {} vs integral {}", e, fit, integral);
        }
    }
}

#[test]
fn erf_and_quadrature() {
    for &(x, v) in &[(0.5, 0.5204998778130465), (1.0, 0.8427007929497149), (2.0, 0.9953222650189527), (3.0, 0.9999779095030014)] {
        assert!((erf(x) - v).abs() < 1e-13, "erf({}) = {}", x, erf(x));
        assert!((erf(-x) + v).abs() < 1e-13);
        assert!((erfinv(v) - x).abs() < 1e-9 * x.max(1.0), "erfinv({}) = {}", v, erfinv(v));
    }
    for n in [3usize, 8, 32, 128] {
        let (x, w) = gauss_legendre(n);
        let s: f64 = w.iter().sum();
        let m4: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(4)).sum();
        let e: f64 = x.iter().zip(&w).map(|(x, w)| w * x.exp()).sum();
        assert!((s - 2.0).abs() < 1e-12 && (m4 - 0.4).abs() < 1e-12, "n {}: {} {}", n, s, m4);
        // exp is no polynomial: from 8 nodes on the rule is exact to rounding.
        if n >= 8 {
            assert!((e - (1f64.exp() - (-1f64).exp())).abs() < 1e-12, "n {}: {}", n, e);
        }
    }
}

#[test]
fn microfacet_normalisation() {
    // ∫ D(m) cos θm dm = 1, and the visible-normal pdf integrates to 1 over the hemisphere.
    for ty in [MicrofacetType::Beckmann, MicrofacetType::Ggx] {
        for (au, av) in [(0.1f32, 0.1f32), (0.3, 0.7), (1.0, 1.0)] {
            let d = Microfacet::new(ty, au, av, true);
            let proj = sphere_integral(|m| (d.eval(m) * m.z.max(0.0)) as f64);
            assert!((proj - 1.0).abs() < 3e-3, "{:?} {} {}: {}", ty, au, av, proj);
            let wi = dir(55.0, 20.0);
            let vis = sphere_integral(|m| if m.z > 0.0 { d.pdf(wi, m) as f64 } else { 0.0 });
            // Smith's G1 normalises the visible distribution exactly (both distributions).
            assert!((vis - 1.0).abs() < 2e-3, "{:?} {} {}: {}", ty, au, av, vis);
        }
    }
}

#[test]
fn roughplastic_tables_reduce_to_smooth_fresnel() {
    // With a nearly smooth coating the transmittance is 1 - F and the internal reflectance
    // Mitsuba's 64-point estimate 2·mean(R(μ) μ) of the smooth internal Fresnel.
    let eta = 1.5f32;
    let t = CoatingTables::compute(MicrofacetType::Ggx, 1e-4, eta);
    for i in [16usize, 32, 48, 63] {
        let mu = i as f32 / 63.0;
        let smooth = 1.0 - fresnel_dielectric(mu, eta).0;
        assert!((t.external_transmittance[i] - smooth).abs() < 2e-3, "μ {}: {} vs {}", mu, t.external_transmittance[i], smooth);
    }
    let est: f64 = (0..64)
        .map(|i| {
            let mu = (i as f32 / 63.0).max(1e-6);
            fresnel_dielectric(mu, 1.0 / eta).0 as f64 * mu as f64
        })
        .sum::<f64>()
        * 2.0
        / 64.0;
    assert!((t.internal_reflectance as f64 - est).abs() < 5e-3, "{} vs {}", t.internal_reflectance, est);
    // Roughness lowers the transmittance at grazing angles, not above 1 anywhere.
    let r = CoatingTables::compute(MicrofacetType::Beckmann, 0.3, eta);
    assert!(r.external_transmittance.iter().all(|&v| (0.0..=1.0 + 1e-4).contains(&v)));
    assert!(r.internal_reflectance > 0.3 && r.internal_reflectance < 1.0);
}

#[test]
fn ior_presets() {
    assert_eq!(lookup_ior("bk7"), Some(1.5046));
    assert_eq!(lookup_ior("BK7"), Some(1.5046));
    assert_eq!(lookup_ior("water"), Some(1.333));
    assert_eq!(lookup_ior("air"), Some(1.000277));
    assert_eq!(lookup_ior("unobtainium"), None);
    let (e, k) = conductor_preset("none").unwrap();
    assert_eq!((e.r, k.r), (0.0, 1.0));
    assert!(conductor_preset("Au").is_some() && conductor_preset("au").is_none() && conductor_preset("a-C").is_some());
    // Gold reflects red more than blue; silver is nearly neutral and bright.
    let (e, k) = conductor_preset("Au").unwrap();
    let f = fresnel_conductor_rgb(1.0, e, k);
    assert!(f.r > 0.9 && f.b < 0.5, "{:?}", f);
    let (e, k) = conductor_preset("Ag").unwrap();
    let f = fresnel_conductor_rgb(1.0, e, k);
    assert!(f.min_c() > 0.9, "{:?}", f);
}

trait MinC {
    fn min_c(&self) -> f32;
}
impl MinC for Color {
    fn min_c(&self) -> f32 {
        self.r.min(self.g).min(self.b)
    }
}

// ---------------------------------------------------------------------------------------------
// Loading from XML.
// ---------------------------------------------------------------------------------------------

#[derive(Default)]
struct TestLoader {
    cache: LoaderCache,
}
impl PluginLoader for TestLoader {
    fn cache(&mut self) -> &mut LoaderCache {
        &mut self.cache
    }
}

fn load_bsdf(body: &str) -> crate::error::Result<std::sync::Arc<dyn Bsdf>> {
    let xml = format!("<scene version=\"3.0.0\">{}</scene>", body);
    let root = crate::scene::xml::parse_str(&xml, std::path::Path::new("test.xml"), &[])?;
    let node = root.children.iter().find(|c| c.node.tag == "bsdf").expect("a bsdf").node.clone();
    super::load(&node, &mut TestLoader::default())
}

#[test]
fn load_plugins() {
    let ok = [
        r#"<bsdf type="conductor"/>"#,
        r#"<bsdf type="conductor"><string name="material" value="Au"/></bsdf>"#,
        r#"<bsdf type="roughconductor"><float name="alpha_u" value="0.1"/><float name="alpha_v" value="0.3"/><string name="distribution" value="GGX"/></bsdf>"#,
        r#"<bsdf type="roughconductor"><rgb name="eta" value="0.2, 0.9, 1.1"/><rgb name="k" value="3.9, 2.4, 2.1"/></bsdf>"#,
        r#"<bsdf type="dielectric"><string name="int_ior" value="water"/><float name="ext_ior" value="1.0"/></bsdf>"#,
        r#"<bsdf type="thindielectric"/>"#,
        r#"<bsdf type="roughdielectric"><float name="alpha" value="0.2"/><boolean name="sample_visible" value="false"/></bsdf>"#,
        r#"<bsdf type="plastic"><rgb name="diffuse_reflectance" value="0.1, 0.2, 0.3"/><boolean name="nonlinear" value="true"/></bsdf>"#,
        r#"<bsdf type="roughplastic"><string name="distribution" value="ggx"/><float name="alpha" value="0.3"/></bsdf>"#,
    ];
    for x in ok {
        if let Err(e) = load_bsdf(x) {
            panic!("{}: {}", x, e);
        }
    }
    let b = load_bsdf(r#"<bsdf type="dielectric"><string name="int_ior" value="water"/><float name="ext_ior" value="1.0"/></bsdf>"#).unwrap();
    let s = b.sample(&si(), Vec3::Z, 0.0, Vec2 { x: 0.5, y: 0.5 }, TransportMode::Radiance).unwrap();
    assert!((b.albedo(&si()).r - ((1.0 - (0.333f32 / 2.333).powi(2)) + (0.333f32 / 2.333).powi(2))).abs() < 1e-5);
    assert_eq!(s.lobe, BsdfFlags::DELTA_REFLECTION);

    let bad = [
        (r#"<bsdf type="conductor"><string name="material" value="Unobtainium"/></bsdf>"#, "Unobtainium"),
        (r#"<bsdf type="conductor"><string name="material" value="Au"/><rgb name="eta" value="1,1,1"/></bsdf>"#, "not both"),
        (r#"<bsdf type="roughconductor"><float name="alpha" value="0.1"/><float name="alpha_u" value="0.1"/><float name="alpha_v" value="0.1"/></bsdf>"#, "either"),
        (r#"<bsdf type="roughconductor"><float name="alpha_u" value="0.1"/></bsdf>"#, "both"),
        (r#"<bsdf type="roughconductor"><string name="distribution" value="phong"/></bsdf>"#, "phong"),
        (r#"<bsdf type="dielectric"><string name="int_ior" value="glass"/></bsdf>"#, "glass"),
        (r#"<bsdf type="dielectric"><float name="int_ior" value="-1"/></bsdf>"#, "positive"),
        (r#"<bsdf type="plastic"><float name="int_ior" value="1.000277"/></bsdf>"#, "differ"),
        (r#"<bsdf type="roughplastic"><float name="alpha_u" value="0.1"/><float name="alpha_v" value="0.2"/></bsdf>"#, "anisotropic"),
        (r#"<bsdf type="roughdielectric"><float name="roughness" value="0.1"/></bsdf>"#, "roughness"),
    ];
    for (x, needle) in bad {
        match load_bsdf(x) {
            Ok(_) => panic!("{} loaded", x),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains(needle) && msg.contains("test.xml"), "{}: {}", x, msg);
            }
        }
    }
}

#[test]
fn lobe_spectra() {
    use super::LobeSpectrum::*;
    let s = si();
    let rc = rough_conductor(MicrofacetType::Ggx, 0.2, 0.4, true);
    let ggx = MicrofacetType::Ggx;
    assert_eq!(rc.lobe_spectrum(&s, BsdfFlags::GLOSSY_REFLECTION), Microfacet { distribution: ggx, alpha_u: 0.2, alpha_v: 0.4 });
    // Alphas are clamped to 1e-4 as the BSDF evaluates them.
    let rd = rough_dielectric(MicrofacetType::Ggx, 0.0, 0.0, true, 1.5);
    let (a, eta) = (1e-4, 1.5);
    assert_eq!(rd.lobe_spectrum(&s, BsdfFlags::GLOSSY_REFLECTION), Microfacet { distribution: ggx, alpha_u: a, alpha_v: a });
    let t = MicrofacetTransmission { distribution: ggx, alpha_u: a, alpha_v: a, eta };
    assert_eq!(rd.lobe_spectrum(&s, BsdfFlags::GLOSSY_TRANSMISSION), t);
    let d = Dielectric { eta: 1.5, specular_reflectance: None, specular_transmittance: None };
    assert_eq!(d.lobe_spectrum(&s, BsdfFlags::DELTA_TRANSMISSION), Specular);
    assert_eq!(d.lobe_spectrum(&s, BsdfFlags::DELTA_REFLECTION), Specular);
}


/// Where Mitsuba 3's measured conductor spectra are (`data/ior/<name>.eta.spd`, `.k.spd`): the
/// `COVTRACE_MITSUBA_IOR` folder, else the Mitsuba 3 of the benchmark venv.
fn mitsuba_ior_dir() -> Option<std::path::PathBuf> {
    let dir = std::env::var("COVTRACE_MITSUBA_IOR")
        .unwrap_or_else(|_| "/work/wt/harness/.venv/lib/python3.11/site-packages/mitsuba/data/ior".into());
    let dir = std::path::PathBuf::from(dir);
    dir.is_dir().then_some(dir)
}

/// `CONDUCTOR_PRESETS` is Mitsuba's measured spectra reduced by covtrace's own spectrum integration as
/// Mitsuba 3.9 reduces `data/ior` files in its rgb variants (`ior_from_file`: luminance-normalised CIE
/// integration, unbounded, no D65 weighting, unlike spectra written in a scene); this recomputes every
/// entry from the `.spd` files (and prints the table's lines for any entry that differs or is missing).
/// Skipped without the files.
#[test]
fn conductor_presets_follow_from_mitsuba_spectra() {
    use super::ior::CONDUCTOR_PRESETS;
    use crate::scene::spectrum::{read_spd, spectrum_list_to_srgb, CIE_Y_NORMALIZATION};
    let Some(dir) = mitsuba_ior_dir() else {
        eprintln!("skipped: Mitsuba's data/ior not found (set COVTRACE_MITSUBA_IOR)");
        return;
    };
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().to_str()?.strip_suffix(".eta.spd").map(str::to_string))
        .filter(|n| dir.join(format!("{n}.k.spd")).is_file())
        .collect();
    names.sort();
    let mut bad = Vec::new();
    for name in &names {
        let rgb = |what: &str| {
            let (w, v) = read_spd(&dir.join(format!("{name}.{what}.spd"))).unwrap();
            let v: Vec<f64> = v.iter().map(|x| x * CIE_Y_NORMALIZATION).collect();
            spectrum_list_to_srgb(&w, &v, false, false).map(|c| c as f32)
        };
        let (eta, k) = (rgb("eta"), rgb("k"));
        let same = |a: [f32; 3], b: [f32; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-6 * x.abs().max(y.abs()) + 1e-9);
        match CONDUCTOR_PRESETS.iter().find(|(n, _, _)| n == name) {
            Some(&(_, e, kk)) if same(e, eta) && same(kk, k) => {}
            _ => bad.push(format!("    (\"{name}\", {eta:?}, {k:?}),")),
        }
    }
    assert!(bad.is_empty(), "presets to update:\n{}", bad.join("\n"));
    assert_eq!(CONDUCTOR_PRESETS.len(), names.len(), "presets without a Mitsuba spectrum");
}

/// Every conductor `material` Mitsuba 3.9.1 accepts (one per `data/ior` spectrum pair) is a preset,
/// with the eta and k Mitsuba itself loads in scalar_rgb (bench/mitsuba/principled_oracle.json, by
/// `mi.traverse` of a `conductor`): agreement to 1e-5 relative (Mitsuba integrates in single precision).
#[test]
fn conductor_presets_match_mitsuba() {
    use super::ior::CONDUCTOR_PRESETS;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/mitsuba/principled_oracle.json");
    let o: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).expect("principled_oracle.json")).unwrap();
    assert_eq!(o["mitsuba"], "3.9.1");
    let presets = o["conductor_presets"].as_object().expect("conductor_presets");
    // Mitsuba's documented list is a subset of what it accepts.
    for doc in ["a-C", "Ag", "Al", "AlAs", "AlSb", "Au", "Be", "Cr", "CsI", "Cu", "Cu2O", "CuO", "d-C", "Hg", "HgTe", "Ir", "K", "Li", "MgO", "Mo", "Na_palik", "Nb", "Ni_palik", "Rh", "Se", "SiC", "SnTe", "Ta", "Te", "ThF4", "TiC", "TiN", "TiO2", "VC", "V_palik", "VN", "W"] {
        assert!(presets.contains_key(doc), "{doc}");
    }
    assert_eq!(presets.len(), CONDUCTOR_PRESETS.len());
    for (name, v) in presets {
        let (eta, k) = conductor_preset(name).unwrap_or_else(|| panic!("Mitsuba accepts '{name}', covtrace does not"));
        for (what, ours) in [("eta", eta), ("k", k)] {
            let m: Vec<f32> = v[what].as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect();
            for c in 0..3 {
                assert!((ours[c] - m[c]).abs() <= 1e-5 * m[c].abs() + 1e-7, "{name} {what}: covtrace {ours:?}, Mitsuba {m:?}");
            }
        }
    }
}

/// `eval_pdf` (shared half vector, D and G1(wi)) gives `eval` and `pdf` bit for bit: roughplastic's
/// override for both distributions, visible and all-normal sampling, directions on both sides.
#[test]
fn roughplastic_eval_pdf_equals_eval_and_pdf() {
    use MicrofacetType::*;
    let s = si();
    let mut rng = Rng(7);
    let mut nonzero = 0;
    for (ty, alpha, visible) in [(Beckmann, 0.005, true), (Beckmann, 0.1, true), (Beckmann, 0.6, false), (Ggx, 0.3, true), (Ggx, 0.05, false)] {
        let rp = RoughPlastic::new(ty, alpha, visible, 1.6, c(0.4), None, false);
        for _ in 0..2000 {
            let mut d = || {
                let (a, b) = (rng.next(), rng.next());
                let z = 2.0 * a - 1.0;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = 2.0 * std::f32::consts::PI * b;
                vec3(r * phi.cos(), r * phi.sin(), z)
            };
            let (wi, wo) = (d(), d());
            for mode in [TransportMode::Radiance, TransportMode::Importance] {
                let (f, p) = rp.eval_pdf(&s, wi, wo, mode);
                let (fe, pe) = (rp.eval(&s, wi, wo, mode), rp.pdf(&s, wi, wo, mode));
                assert_eq!((f.to_array().map(f32::to_bits), p.to_bits()), (fe.to_array().map(f32::to_bits), pe.to_bits()), "{ty:?} {alpha} wi {wi:?} wo {wo:?}");
                nonzero += (p > 0.0) as u32;
            }
        }
    }
    // About a quarter of the random pairs are both above the surface.
    assert!(nonzero > 2000, "{nonzero}");
}

/// The shortcuts that skip an exponential give the values of the full formulas: erf rounds to exactly 1
/// from a = 6 on (also where exp(-a²) underflows), and Beckmann's D is dropped (D m.z ≤ 1e-20) wherever
/// its exponent is below -87, for roughness from 1e-4 to 1e3.
#[test]
fn skipped_exponentials_do_not_change_values() {
    for i in 0..=2400 {
        let a = 6.0 + i as f32 * 0.01;
        assert_eq!(erf_f32_gauss(a).0, 1.0, "a {a}");
        assert_eq!((erf_f32(a), erf_f32(-a)), (1.0, -1.0));
    }
    for alpha in [1e-4f32, 1e-3, 0.005, 0.1, 1.0, 10.0, 1e3] {
        let d = Microfacet::new(MicrofacetType::Beckmann, alpha, alpha, true);
        for k in 0..=200 {
            // tan²θ = -e α² for exponents e from -87 down to -104 (where exp leaves the normal range).
            let e = -87.0 - 17.0 * k as f32 / 200.0;
            let m = vec3((-e).sqrt() * alpha, 0.0, 1.0).normalize();
            let ct2 = m.z * m.z;
            let (x, y) = (m.x / alpha, m.y / alpha);
            let full = (-(x * x + y * y) / ct2).exp() / (std::f32::consts::PI * alpha * alpha * ct2 * ct2);
            assert!(!(full * m.z > 1e-20), "alpha {alpha} e {e}: D {full}");
            assert_eq!(d.eval(m), 0.0);
        }
    }
}
