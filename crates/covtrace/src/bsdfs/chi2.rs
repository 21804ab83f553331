//! Chi-square goodness-of-fit test of a BSDF's sampling routine against its own `pdf`, in the
//! manner of Mitsuba's chi2 tests: sampled directions are histogrammed over the sphere in
//! equal-solid-angle cells (cos θ ∈ [-1, 1] × φ ∈ [0, 2π)), expected counts come from the `pdf`
//! integrated over each cell by adaptive Simpson quadrature, cells expecting fewer than 5
//! samples are pooled, and Pearson's statistic gives a p-value. The null hypothesis ("the
//! sampler draws from `pdf`") is rejected at significance α = 0.01, Šidák-corrected for the
//! number of tests run. Along the way each sample is checked for weight == eval / pdf and
//! pdf == `pdf(wo)`, and ∫pdf over the sphere must not exceed 1.
use super::{Bsdf, BsdfFlags, TransportMode};
use crate::geometry::SurfaceInteraction;
use crate::math::{vec2, vec3, Vec3};
use std::f64::consts::PI;

/// Significance level of every BSDF chi-square test before the Šidák correction.
pub(crate) const ALPHA: f64 = 0.01;

/// PCG32 (O'Neill), independent of the renderer's samplers.
pub(crate) struct Pcg32 {
    state: u64,
    inc: u64,
}

impl Pcg32 {
    pub(crate) fn new(seed: u64, stream: u64) -> Pcg32 {
        let mut r = Pcg32 { state: 0, inc: (stream << 1) | 1 };
        r.next_u32();
        r.state = r.state.wrapping_add(seed);
        r.next_u32();
        r
    }
    pub(crate) fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6364136223846793005).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }
    /// Uniform in [0, 1).
    pub(crate) fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16777216.0)
    }
}

pub(crate) use crate::testing::ln_gamma;

/// Regularised upper incomplete gamma Q(a, x), clamped to [0, 1] (shared implementation).
pub(crate) fn gamma_q(a: f64, x: f64) -> f64 {
    crate::testing::upper_incomplete_gamma(a, x).clamp(0.0, 1.0)
}

/// Probability that a chi-square variable with `dof` degrees of freedom exceeds `chi2`.
pub(crate) fn chi2_survival(chi2: f64, dof: usize) -> f64 {
    gamma_q(dof as f64 * 0.5, chi2 * 0.5)
}

/// Per-test significance so that `tests` independent tests together keep level `alpha`.
pub(crate) fn sidak(alpha: f64, tests: usize) -> f64 {
    1.0 - (1.0 - alpha).powf(1.0 / tests as f64)
}

#[derive(Clone, Copy, Debug)]
pub(crate) struct Chi2Config {
    pub samples: usize,
    /// Cells along cos θ (even, so z = 0 is a cell edge) and along φ.
    pub res_cos: usize,
    pub res_phi: usize,
    /// Initial Simpson pieces per cell and dimension before adaptive refinement.
    pub simpson: usize,
    /// Target quadrature error of each cell's expected count.
    pub eps: f64,
    pub seed: u64,
}

impl Default for Chi2Config {
    fn default() -> Chi2Config {
        Chi2Config { samples: 200_000, res_cos: 20, res_phi: 40, simpson: 4, eps: 0.05, seed: 7 }
    }
}

#[derive(Clone, Debug)]
pub(crate) struct Chi2Result {
    pub p_value: f64,
    pub chi2: f64,
    pub dof: usize,
    /// ∫ pdf over the sphere.
    pub pdf_integral: f64,
    /// Samples that returned a direction in a smooth lobe.
    pub accepted: usize,
    /// Samples of delta lobes (not histogrammed: the pdf covers the smooth lobes only).
    pub delta_samples: usize,
    /// Samples whose weight differs from eval / pdf (relative 1e-3), whose pdf differs from
    /// `pdf(wo)`, or whose direction is not unit length; first few described.
    pub inconsistent: usize,
    pub messages: Vec<String>,
    /// A cell received samples although its expected count is zero.
    pub impossible_samples: bool,
}

fn cell_of(w: Vec3, cfg: &Chi2Config) -> usize {
    let z = w.z.clamp(-1.0, 1.0) as f64;
    let iz = (((z + 1.0) * 0.5 * cfg.res_cos as f64) as usize).min(cfg.res_cos - 1);
    let mut phi = (w.y as f64).atan2(w.x as f64);
    if phi < 0.0 {
        phi += 2.0 * PI;
    }
    let ip = ((phi / (2.0 * PI) * cfg.res_phi as f64) as usize).min(cfg.res_phi - 1);
    iz * cfg.res_phi + ip
}

/// ∫_a^b f by adaptive Simpson on `pieces` initial sub-intervals (so narrow peaks are not
/// missed), to absolute error about `eps`.
fn integrate(f: &mut dyn FnMut(f64) -> f64, a: f64, b: f64, eps: f64, pieces: usize) -> f64 {
    let h = (b - a) / pieces as f64;
    let mut sum = 0.0;
    for i in 0..pieces {
        let (x0, x1) = (a + h * i as f64, a + h * (i + 1) as f64);
        let (f0, fm, f1) = (f(x0), f(0.5 * (x0 + x1)), f(x1));
        let whole = (x1 - x0) / 6.0 * (f0 + 4.0 * fm + f1);
        sum += simpson_rec(f, x0, x1, f0, fm, f1, whole, eps / pieces as f64, 6);
    }
    sum
}

#[allow(clippy::too_many_arguments)]
fn simpson_rec(f: &mut dyn FnMut(f64) -> f64, a: f64, b: f64, fa: f64, fm: f64, fb: f64, whole: f64, eps: f64, depth: u32) -> f64 {
    let m = 0.5 * (a + b);
    let (lm, rm) = (0.5 * (a + m), 0.5 * (m + b));
    let (flm, frm) = (f(lm), f(rm));
    let left = (m - a) / 6.0 * (fa + 4.0 * flm + fm);
    let right = (b - m) / 6.0 * (fm + 4.0 * frm + fb);
    let delta = left + right - whole;
    if depth == 0 || delta.abs() <= 15.0 * eps {
        return left + right + delta / 15.0;
    }
    simpson_rec(f, a, m, fa, flm, fm, left, 0.5 * eps, depth - 1) + simpson_rec(f, m, b, fm, frm, fb, right, 0.5 * eps, depth - 1)
}

fn rel_close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()) + 1e-6
}

/// Runs the chi-square test of `bsdf`'s sampler for incident direction `wi` (local frame).
pub(crate) fn chi2_test(
    bsdf: &dyn Bsdf,
    si: &SurfaceInteraction,
    wi: Vec3,
    mode: TransportMode,
    cfg: &Chi2Config,
) -> Chi2Result {
    assert!(cfg.res_cos % 2 == 0 && cfg.simpson > 0 && cfg.res_phi > 0);
    let cells = cfg.res_cos * cfg.res_phi;
    let mut observed = vec![0u64; cells];
    let mut rng = Pcg32::new(cfg.seed, 0x9e37_79b9);
    let (mut accepted, mut inconsistent, mut delta_samples) = (0usize, 0usize, 0usize);
    let mut messages = Vec::new();
    for _ in 0..cfg.samples {
        let u1 = rng.next_f32();
        let u2 = vec2(rng.next_f32(), rng.next_f32());
        let Some(s) = bsdf.sample(si, wi, u1, u2, mode) else { continue };
        if s.lobe.has(BsdfFlags::DELTA) {
            delta_samples += 1;
            continue;
        }
        if s.weight.is_black() && s.pdf == 0.0 {
            continue;
        }
        accepted += 1;
        observed[cell_of(s.wo, cfg)] += 1;
        let pdf = bsdf.pdf(si, wi, s.wo, mode);
        let f = bsdf.eval(si, wi, s.wo, mode);
        let mut bad = Vec::new();
        if (s.wo.length() - 1.0).abs() > 1e-3 {
            bad.push(format!("|wo| = {}", s.wo.length()));
        }
        if !rel_close(s.pdf, pdf, 1e-3) {
            bad.push(format!("sample pdf {} but pdf(wo) = {}", s.pdf, pdf));
        }
        for c in 0..3 {
            let expect = if pdf > 0.0 { f[c] / pdf } else { 0.0 };
            if !rel_close(s.weight[c], expect, 1e-3) {
                bad.push(format!("weight[{c}] = {} but eval/pdf = {}", s.weight[c], expect));
                break;
            }
        }
        if !bad.is_empty() {
            inconsistent += 1;
            if messages.len() < 5 {
                messages.push(format!("wo = {:?}: {}", s.wo, bad.join("; ")));
            }
        }
    }

    // Expected counts: N ∫_cell pdf dω, with dω = dz dφ (nested adaptive Simpson).
    let (dz, dphi) = (2.0 / cfg.res_cos as f64, 2.0 * PI / cfg.res_phi as f64);
    let mut expected = vec![0f64; cells];
    let mut integral = 0.0;
    let pdf_at = |z: f64, phi: f64| {
        let r = (1.0 - z * z).max(0.0).sqrt();
        let w = vec3((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32);
        bsdf.pdf(si, wi, w, mode) as f64
    };
    let eps = cfg.eps / cfg.samples as f64;
    for iz in 0..cfg.res_cos {
        let (z0, z1) = (-1.0 + dz * iz as f64, -1.0 + dz * (iz + 1) as f64);
        for ip in 0..cfg.res_phi {
            let (p0, p1) = (dphi * ip as f64, dphi * (ip + 1) as f64);
            let mut row = |z: f64| integrate(&mut |phi| pdf_at(z, phi), p0, p1, eps / (z1 - z0), cfg.simpson);
            let cell_integral = integrate(&mut row, z0, z1, eps, cfg.simpson);
            integral += cell_integral;
            expected[iz * cfg.res_phi + ip] = cell_integral * cfg.samples as f64;
        }
    }

    // Pool the cells expecting fewer than 5 samples (smallest first).
    let mut order: Vec<usize> = (0..cells).collect();
    order.sort_by(|&a, &b| expected[a].total_cmp(&expected[b]));
    let (mut chi2, mut used) = (0.0, 0usize);
    let (mut pool_exp, mut pool_obs) = (0.0, 0.0);
    let mut impossible = false;
    for &c in &order {
        let (e, o) = (expected[c], observed[c] as f64);
        if e <= 0.0 && o > 0.0 {
            impossible = true;
            if messages.len() < 8 {
                messages.push(format!("cell {c}: {o} samples where pdf integrates to 0"));
            }
        }
        if e < 5.0 {
            pool_exp += e;
            pool_obs += o;
            if pool_exp >= 5.0 {
                chi2 += (pool_obs - pool_exp) * (pool_obs - pool_exp) / pool_exp;
                used += 1;
                pool_exp = 0.0;
                pool_obs = 0.0;
            }
        } else {
            chi2 += (o - e) * (o - e) / e;
            used += 1;
        }
    }
    if pool_exp > 0.0 {
        chi2 += (pool_obs - pool_exp) * (pool_obs - pool_exp) / pool_exp;
        used += 1;
    } else if pool_obs > 0.0 {
        impossible = true;
    }
    let dof = used.saturating_sub(1).max(1);
    let p_value = if impossible { 0.0 } else { chi2_survival(chi2, dof) };
    Chi2Result {
        p_value,
        chi2,
        dof,
        pdf_integral: integral,
        accepted,
        delta_samples,
        inconsistent,
        messages,
        impossible_samples: impossible,
    }
}

/// Panics unless `bsdf`'s sampler passes the chi-square test at level α = 0.01 Šidák-corrected
/// for `tests` tests, its samples are consistent (weight = eval / pdf, pdf = pdf(wo)), and
/// ∫pdf ≤ 1 (up to the quadrature's error).
pub(crate) fn assert_bsdf_sampling_consistent(
    bsdf: &dyn Bsdf,
    si: &SurfaceInteraction,
    wi: Vec3,
    mode: TransportMode,
    tests: usize,
) -> Chi2Result {
    let r = chi2_test(bsdf, si, wi, mode, &Chi2Config::default());
    let level = sidak(ALPHA, tests);
    assert!(r.accepted > 0, "{bsdf:?} wi={wi:?}: no sample succeeded");
    assert!(!r.impossible_samples, "{bsdf:?} wi={wi:?}: samples where the pdf is zero: {:?}", r.messages);
    assert!(r.inconsistent == 0, "{bsdf:?} wi={wi:?}: {} inconsistent samples: {:?}", r.inconsistent, r.messages);
    assert!(r.pdf_integral <= 1.0 + 1e-3, "{bsdf:?} wi={wi:?}: ∫pdf = {} > 1", r.pdf_integral);
    assert!(
        r.p_value >= level,
        "{bsdf:?} wi={wi:?}: chi2 rejects the sampler: p = {:e} < {:e} (chi2 {} dof {}) {:?}",
        r.p_value,
        level,
        r.chi2,
        r.dof,
        r.messages
    );
    r
}

/// A fixed local-frame interaction at the origin facing +z, for tests.
pub(crate) fn test_si() -> SurfaceInteraction {
    SurfaceInteraction::at_point(Vec3::ZERO, Vec3::Z, vec2(0.5, 0.5), 0.0, 0)
}

/// Incident directions used by the BSDF tests: near normal, oblique and grazing.
pub(crate) fn test_directions() -> [Vec3; 3] {
    [vec3(0.1, 0.05, 1.0).normalize(), vec3(0.6, -0.3, 0.5).normalize(), vec3(-0.95, 0.2, 0.08).normalize()]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsdfs::diffuse::Diffuse;
    use crate::bsdfs::{BsdfSample, LobeSpectrum};
    use crate::math::warp::{square_to_cosine_hemisphere_pdf, square_to_uniform_sphere};
    use crate::math::{Color, Vec2};
    use crate::textures::ColorParam;

    #[test]
    fn incomplete_gamma_matches_closed_forms() {
        // Integer a: Q(n, x) = e^-x Σ_{k<n} x^k / k!.
        for n in 1..12 {
            for &x in &[0.01, 0.5, 1.0, 3.0, 7.5, 12.0, 30.0, 80.0] {
                let (mut term, mut sum) = (1.0f64, 0.0);
                for k in 0..n {
                    if k > 0 {
                        term *= x / k as f64;
                    }
                    sum += term;
                }
                let exact = (-x as f64).exp() * sum;
                let q = gamma_q(n as f64, x);
                assert!((q - exact).abs() <= 1e-12 + 1e-9 * exact, "Q({n}, {x}) = {q}, expected {exact}");
            }
        }
        // ln Γ at half integers: Γ(1/2) = √π, Γ(7/2) = 15√π/8.
        assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-12);
        assert!((ln_gamma(3.5) - (15.0 * PI.sqrt() / 8.0).ln()).abs() < 1e-12);
        // Published chi-square critical values at 1%: dof 10 → 23.209, dof 100 → 135.807.
        assert!((chi2_survival(23.209, 10) - 0.01).abs() < 1e-4);
        assert!((chi2_survival(135.807, 100) - 0.01).abs() < 1e-4);
    }

    #[test]
    fn sidak_keeps_the_family_level() {
        let a = sidak(0.01, 7);
        assert!(((1.0 - a).powi(7) - 0.99).abs() < 1e-12);
        assert!((sidak(0.01, 1) - 0.01).abs() < 1e-15);
    }

    // Tests run with the chi-square statistic in this module (for the Šidák correction).
    const TESTS: usize = 3;

    #[test]
    fn diffuse_passes() {
        let d = Diffuse { reflectance: ColorParam::Constant(Color::splat(0.7)) };
        for wi in test_directions() {
            let r = assert_bsdf_sampling_consistent(&d, &test_si(), wi, TransportMode::Radiance, TESTS);
            // The cosine lobe integrates to 1 (quadrature error only).
            assert!((r.pdf_integral - 1.0).abs() < 1e-4, "{}", r.pdf_integral);
        }
    }

    /// Samples the uniform hemisphere but reports the cosine density (consistently, so only
    /// the chi-square statistic can see it).
    #[derive(Debug)]
    struct WrongSampler {
        weight_scale: f32,
    }
    impl Bsdf for WrongSampler {
        fn flags(&self) -> BsdfFlags {
            BsdfFlags::DIFFUSE_REFLECTION
        }
        fn eval(&self, _: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> Color {
            if wi.z <= 0.0 || wo.z <= 0.0 {
                return Color::BLACK;
            }
            Color::splat(0.5 * wo.z / std::f32::consts::PI)
        }
        fn pdf(&self, _: &SurfaceInteraction, wi: Vec3, wo: Vec3, _: TransportMode) -> f32 {
            if wi.z <= 0.0 { 0.0 } else { square_to_cosine_hemisphere_pdf(wo) }
        }
        fn sample(&self, _: &SurfaceInteraction, wi: Vec3, _: f32, u: Vec2, _: TransportMode) -> Option<BsdfSample> {
            if wi.z <= 0.0 {
                return None;
            }
            let mut wo = square_to_uniform_sphere(u);
            wo.z = wo.z.abs();
            let pdf = square_to_cosine_hemisphere_pdf(wo);
            if pdf <= 0.0 {
                return None;
            }
            let weight = Color::splat(0.5 * self.weight_scale);
            Some(BsdfSample { wo, pdf, weight, lobe: BsdfFlags::DIFFUSE_REFLECTION, eta: 1.0 })
        }
        fn albedo(&self, _: &SurfaceInteraction) -> Color {
            Color::splat(0.5)
        }
        fn lobe_spectrum(&self, _: &SurfaceInteraction, _: BsdfFlags) -> LobeSpectrum {
            LobeSpectrum::Diffuse
        }
    }

    #[test]
    fn wrong_sampler_is_rejected() {
        let b = WrongSampler { weight_scale: 1.0 };
        let r = chi2_test(&b, &test_si(), test_directions()[0], TransportMode::Radiance, &Chi2Config::default());
        assert_eq!(r.inconsistent, 0, "{:?}", r.messages);
        assert!(r.p_value < sidak(ALPHA, TESTS), "p = {}", r.p_value);
        let caught = std::panic::catch_unwind(|| {
            assert_bsdf_sampling_consistent(&b, &test_si(), test_directions()[0], TransportMode::Radiance, TESTS)
        });
        assert!(caught.is_err());
    }

    #[test]
    fn wrong_weight_is_reported() {
        let b = WrongSampler { weight_scale: 1.1 };
        let cfg = Chi2Config { samples: 1000, ..Chi2Config::default() };
        let r = chi2_test(&b, &test_si(), test_directions()[1], TransportMode::Radiance, &cfg);
        assert!(r.inconsistent > 900, "{}", r.inconsistent);
    }
}

/// Loads plugins outside a scene, for tests of `load` functions.
#[derive(Default)]
pub(crate) struct TestLoader {
    cache: crate::scene::loader::LoaderCache,
}

impl crate::scene::loader::PluginLoader for TestLoader {
    fn cache(&mut self) -> &mut crate::scene::loader::LoaderCache {
        &mut self.cache
    }
}

/// The BSDF that is the last top-level element of `body`, written inside a scene of `version`.
pub(crate) fn load_bsdf_xml(version: &str, body: &str) -> crate::error::Result<std::sync::Arc<dyn Bsdf>> {
    use crate::scene::loader::PluginLoader;
    let xml = format!("<scene version=\"{version}\">\n{body}\n</scene>");
    let root = crate::scene::parse_str(&xml, std::path::Path::new("/virtual/test.xml"), &[])?;
    let node = root.children.iter().rev().find(|c| c.node.tag == "bsdf").expect("a bsdf").node.clone();
    TestLoader::default().bsdf(&node)
}
