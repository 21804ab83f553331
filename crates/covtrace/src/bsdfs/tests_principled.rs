//! Tests of `principled` and `principledthin`: values against Mitsuba 3.9.1 itself (the oracle JSON of
//! `bench/mitsuba/principled_oracle.py`), χ² goodness of fit of sampling against pdf (weight = eval/pdf
//! checked on every sample), reciprocity where it holds, the energy bound, loading and errors, lobe spectra.
use super::chi2::{self, load_bsdf_xml, test_si};
use super::principled::Gtr1;
use super::{Bsdf, BsdfFlags, TransportMode};
use crate::math::{vec3, Vec2, Vec3};
use crate::testing::xml::{square_light, Camera};
use std::path::Path;
use std::sync::Arc;

fn load(xml: &str) -> Arc<dyn Bsdf> {
    load_bsdf_xml("3.0.0", xml).unwrap_or_else(|e| panic!("{xml}: {e}"))
}

fn oracle() -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/mitsuba/principled_oracle.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let v: serde_json::Value = serde_json::from_str(&text).expect("oracle json");
    assert_eq!(v["mitsuba"], "3.9.1");
    v
}

fn v3(v: &serde_json::Value) -> Vec3 {
    let a: Vec<f32> = v.as_array().expect("array").iter().map(|x| x.as_f64().unwrap() as f32).collect();
    vec3(a[0], a[1], a[2])
}

fn close(a: f32, b: f32, rel: f32, abs: f32) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + abs
}

/// Mitsuba 3.9.1 evaluates each case at 48 direction pairs (both sides, reflection and transmission,
/// near-mirror, near-straight-through and random), in both transport modes, and reports its pdf; ours
/// must agree to 2e-4 relative (single precision on both sides, operations ordered differently; the
/// largest values are near-specular GGX peaks where D varies fast) plus 1e-6 absolute. One documented
/// difference: without a transmission lobe Mitsuba reports a density on the back side where its sampler
/// draws nothing (and eval is zero); covtrace reports 0 there, the sampler's true density.
#[test]
fn principled_matches_mitsuba() {
    let o = oracle();
    let si = test_si();
    let cases = o["cases"].as_array().expect("cases");
    assert!(cases.len() >= 9);
    let (mut checked, mut nonzero, mut transmitted) = (0, 0, 0);
    for case in cases {
        let id = case["id"].as_str().unwrap();
        let b = load(case["xml"].as_str().unwrap());
        for row in case["evals"].as_array().unwrap() {
            let (wi, wo) = (v3(&row["wi"]), v3(&row["wo"]));
            for (mode, key) in [(TransportMode::Radiance, "radiance"), (TransportMode::Importance, "importance")] {
                let expect = v3(&row[key]);
                let got = b.eval(&si, wi, wo, mode);
                for c in 0..3 {
                    assert!(
                        close(got[c], expect[c], 2e-4, 1e-6),
                        "{id} {key} wi {wi:?} wo {wo:?}: channel {c}: covtrace {got:?}, Mitsuba {expect:?}"
                    );
                }
                checked += 1;
                if expect.x > 0.0 {
                    nonzero += 1;
                    if wi.z * wo.z < 0.0 {
                        transmitted += 1;
                    }
                }
            }
            let expect = row["pdf"].as_f64().unwrap() as f32;
            let got = b.pdf(&si, wi, wo, TransportMode::Radiance);
            let no_back_side = wi.z < 0.0 && !b.flags().has(BsdfFlags::GLOSSY_TRANSMISSION) && id.starts_with("p_");
            if no_back_side {
                assert_eq!(got, 0.0, "{id}: back side without transmission");
            } else {
                assert!(close(got, expect, 2e-4, 1e-6), "{id} pdf wi {wi:?} wo {wo:?}: covtrace {got}, Mitsuba {expect}");
            }
        }
    }
    // The pairs reach every kind of lobe (not a vacuous comparison of zeros).
    assert!(checked >= 800 && nonzero >= 400 && transmitted >= 60, "{checked} {nonzero} {transmitted}");
}

// ---------------------------------------------------------------------------------------------
// χ² goodness of fit of sampling against pdf (`super::chi2`, after Mitsuba's chi2 tests), at the
// resolution of tests_micro (10⁶ samples, 60 × 120 cells). Significance: α = 0.01 for the family of
// CHI2_TESTS tests, Šidák-corrected per test. The number of samples returned must match N·∫pdf
// (5σ + 5e-4·N for the quadrature): discarded samples are mass missing from the density.
// ---------------------------------------------------------------------------------------------
const CHI2_TESTS: usize = 10;

fn dir(theta_deg: f32, phi_deg: f32) -> Vec3 {
    let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
    vec3(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
}

fn chi2_case(name: &str, bsdf: &dyn Bsdf, wi: Vec3, mode: TransportMode) {
    let seed = name.bytes().fold(1469598103934665603u64, |h, b| (h ^ b as u64).wrapping_mul(1099511628211));
    let cfg = chi2::Chi2Config { samples: 1_000_000, res_cos: 60, res_phi: 120, simpson: 8, seed, ..Default::default() };
    let r = chi2::chi2_test(bsdf, &test_si(), wi, mode, &cfg);
    let n = cfg.samples as f64;
    eprintln!(
        "{}: chi2 {:.1}, dof {}, p {:.4}, ∫pdf {:.5}, accepted {} ({} inconsistent)",
        name, r.chi2, r.dof, r.p_value, r.pdf_integral, r.accepted, r.inconsistent
    );
    assert!(r.inconsistent == 0, "{}: {} samples disagree with eval/pdf: {:?}", name, r.inconsistent, r.messages);
    assert!(!r.impossible_samples, "{}: samples where pdf is zero: {:?}", name, r.messages);
    assert!(r.pdf_integral <= 1.0 + 2e-3, "{}: pdf integrates to {}", name, r.pdf_integral);
    let i = r.pdf_integral.min(1.0);
    let sigma = (n * i * (1.0 - i)).sqrt();
    assert!((r.accepted as f64 - n * i).abs() <= 5.0 * sigma + 5e-4 * n, "{}: {} samples returned, pdf predicts {:.0}", name, r.accepted, n * i);
    let level = chi2::sidak(chi2::ALPHA, CHI2_TESTS);
    assert!(r.p_value > level, "{}: sampling does not follow pdf: chi2 = {:.1} for {} dof, p = {:.2e} < {:.2e}", name, r.chi2, r.dof, r.p_value, level);
}

fn principled(params: &str) -> Arc<dyn Bsdf> {
    load(&format!("<bsdf type=\"principled\">{params}</bsdf>"))
}

fn thin(params: &str) -> Arc<dyn Bsdf> {
    load(&format!("<bsdf type=\"principledthin\">{params}</bsdf>"))
}

fn f(name: &str, v: f32) -> String {
    format!("<float name=\"{name}\" value=\"{v}\"/>")
}

#[test]
fn chi2_principled() {
    let (r, i) = (TransportMode::Radiance, TransportMode::Importance);
    chi2_case("principled rough", &*principled(&f("roughness", 0.5)), dir(40.0, 10.0), r);
    let metal = principled(&[f("metallic", 0.6), f("anisotropic", 0.6), f("roughness", 0.45), f("spec_tint", 0.3)].concat());
    chi2_case("principled metal aniso", &*metal, dir(60.0, 30.0), r);
    let coat = principled(&[f("clearcoat", 0.8), f("clearcoat_gloss", 0.3), f("sheen", 0.5), f("roughness", 0.5)].concat());
    chi2_case("principled clearcoat", &*coat, dir(30.0, 200.0), r);
    let glass = principled(&[f("spec_trans", 0.7), f("roughness", 0.4), f("eta", 1.5)].concat());
    chi2_case("principled glass front", &*glass, dir(50.0, 0.0), r);
    chi2_case("principled glass back", &*glass, -dir(35.0, 120.0), i);
    chi2_case("principled glass back tir", &*glass, -dir(70.0, 300.0), r);
    let rates = principled(
        &[
            f("spec_trans", 1.0),
            f("metallic", 0.2),
            f("clearcoat", 0.5),
            f("roughness", 0.5),
            f("main_specular_sampling_rate", 0.5),
            f("clearcoat_sampling_rate", 2.0),
            f("diffuse_reflectance_sampling_rate", 3.0),
        ]
        .concat(),
    );
    chi2_case("principled rates", &*rates, dir(20.0, 45.0), r);
}

#[test]
fn chi2_principledthin() {
    let r = TransportMode::Radiance;
    let doc = thin(&[f("roughness", 0.4), f("spec_tint", 0.1), f("anisotropic", 0.5), f("spec_trans", 0.8), f("diff_trans", 0.3), f("eta", 1.33)].concat());
    chi2_case("thin doc", &*doc, dir(45.0, 0.0), r);
    let sheen = thin(&[f("sheen", 0.5), f("flatness", 0.6), f("diff_trans", 1.4), f("spec_trans", 0.3), f("roughness", 0.6), f("specular_reflectance_sampling_rate", 2.0)].concat());
    chi2_case("thin back", &*sheen, -dir(60.0, 80.0), r);
    let aniso = thin(&[f("diff_trans", 1.0), f("spec_trans", 0.5), f("roughness", 0.5), f("anisotropic", 0.5)].concat());
    chi2_case("thin grazing", &*aniso, dir(75.0, 250.0), r);
}

// ---------------------------------------------------------------------------------------------
// Reciprocity, energy, normalisation.
// ---------------------------------------------------------------------------------------------

/// ∫ g(ω) dω over the sphere (the microfacet tests' quadrature).
fn sphere_integral(np: usize, g: impl Fn(Vec3) -> f64) -> f64 {
    super::tests_micro::sphere_integral_n(np, g)
}

use super::tests_micro::Rng;

/// Front-side reflection of `principled` is symmetric in (wi, wo) (Burley's diffuse, retro-reflection,
/// sheen, the specular and clearcoat lobes all are); its transmission obeys the adjoint rule
/// f_radiance(a → b) = f_importance(b → a), as Walter's BTDF. `principledthin` is symmetric on both sides
/// for reflection and diffuse transmission; its specular transmission is not (its facet test asks
/// `wo·h < 0` of the far-side direction only, which swapping the directions changes: Mitsuba 3.9.1 gives
/// 0.02546 and 0.02652 for one such swapped pair, as covtrace does).
#[test]
fn reciprocity() {
    let si = test_si();
    let mut rng = Rng(3);
    let all = [f("roughness", 0.4), f("metallic", 0.3), f("spec_tint", 0.5), f("sheen", 0.6), f("sheen_tint", 0.4), f("flatness", 0.3)].concat();
    let p = principled(&[all.as_str(), &f("clearcoat", 0.7), &f("spec_trans", 0.5), &f("anisotropic", 0.4)].concat());
    let t = thin(&[f("roughness", 0.4), f("spec_trans", 0.6), f("diff_trans", 0.8), f("sheen", 0.5), f("spec_tint", 0.3), f("eta", 1.4)].concat());
    let t_diffuse = thin(&[f("roughness", 0.4), f("diff_trans", 0.8), f("sheen", 0.5)].concat());
    let imp = TransportMode::Importance;
    let (mut refl, mut trans) = (0, 0);
    for _ in 0..3000 {
        let a = dir(rng.next() * 89.0, rng.next() * 360.0);
        let b = dir(rng.next() * 89.0, rng.next() * 360.0);
        let rel = |x: f32, y: f32| (x - y).abs() <= 2e-4 * x.abs().max(y.abs()) + 1e-7;
        for c in 0..3 {
            let (x, y) = (p.eval(&si, a, b, imp)[c] / b.z, p.eval(&si, b, a, imp)[c] / a.z);
            assert!(rel(x, y), "principled reflection {a:?} {b:?}: {x} vs {y}");
            for (t, wa, wb) in [(&t, a, b), (&t, -a, -b), (&t_diffuse, a, -b), (&t_diffuse, -a, b)] {
                let (x, y) = (t.eval(&si, wa, wb, imp)[c] / wb.z.abs(), t.eval(&si, wb, wa, imp)[c] / wa.z.abs());
                assert!(rel(x, y), "principledthin {wa:?} {wb:?}: {x} vs {y}");
            }
        }
        refl += (p.eval(&si, a, b, imp).g > 0.0) as usize;
        let bt = -b;
        for (wa, wb) in [(a, bt), (bt, a)] {
            let f_rad = p.eval(&si, wa, wb, TransportMode::Radiance).g / wb.z.abs();
            let f_imp = p.eval(&si, wb, wa, imp).g / wa.z.abs();
            assert!(rel(f_rad, f_imp), "principled transmission {wa:?} → {wb:?}: {f_rad} vs {f_imp}");
            trans += (f_rad > 0.0) as usize;
        }
    }
    assert!(refl > 2900 && trans > 1000, "too few nonzero pairs: {refl} reflection, {trans} transmission");
}

/// Where the model conserves energy the directional albedo ∫ f |cos θo| dωo is at most 1 (quadrature
/// error 2e-3): a white metal (Schlick F = 1: only GGX masking loss), a pure rough dielectric in
/// Importance mode (reflected F plus transmitted 1 − F), Burley's diffuse at roughness 0, and the thin
/// sheet whose reflection and transmission share one roughness (η = 1.35/0.65) and one Fresnel split.
/// Each albedo is also estimated from the sampler (mean sample weight; 5σ, false failure ~6e-7). The
/// floors at normal incidence only rule out a vanished lobe (Mitsuba 3.9.1 integrates the anisotropic
/// metal to 0.741 as covtrace does).
/// Not bounded by design (Burley 2012): the diffuse base is not reduced by the specular Fresnel, and
/// retro-reflection and sheen add energy at grazing angles, so the full model is not tested here.
#[test]
fn energy_bound() {
    let si = test_si();
    let white = "<rgb name=\"base_color\" value=\"1\"/>";
    let cases: Vec<(&str, Arc<dyn Bsdf>, TransportMode, f64)> = vec![
        ("metal", principled(&[white, &f("metallic", 1.0), &f("roughness", 0.3)].concat()), TransportMode::Radiance, 0.95),
        ("metal aniso", principled(&[white, &f("metallic", 1.0), &f("roughness", 0.6), &f("anisotropic", 0.7)].concat()), TransportMode::Radiance, 0.7),
        ("dielectric", principled(&[white, &f("spec_trans", 1.0), &f("roughness", 0.35)].concat()), TransportMode::Importance, 0.9),
        ("diffuse", principled(&[white, &f("roughness", 0.0), &f("specular", 1e-6)].concat()), TransportMode::Radiance, 0.6),
        ("thin", thin(&[white, &f("spec_trans", 1.0), &f("roughness", 0.4), &f("eta", 1.35 / 0.65)].concat()), TransportMode::Radiance, 0.9),
        ("thin diffuse", thin(&[white, &f("roughness", 0.0), &f("diff_trans", 0.8)].concat()), TransportMode::Radiance, 0.6),
    ];
    for (name, b, mode, at_normal) in &cases {
        for th in [0.0f32, 30.0, 60.0, 80.0] {
            let wi = dir(th, 15.0);
            let albedo: [f64; 3] = std::array::from_fn(|c| sphere_integral(800, |w| b.eval(&si, wi, w, *mode)[c] as f64));
            for a in albedo {
                assert!(a <= 1.0 + 2e-3, "{name} θ {th}: albedo {albedo:?}");
            }
            if th == 0.0 {
                assert!(albedo[1] >= *at_normal, "{name}: albedo {albedo:?} at normal incidence");
            }
            let mut rng = Rng(11);
            let n = 200_000;
            let (mut sum, mut sum2) = (0.0f64, 0.0f64);
            for _ in 0..n {
                if let Some(s) = b.sample(&si, wi, rng.next(), Vec2 { x: rng.next(), y: rng.next() }, *mode) {
                    sum += s.weight.g as f64;
                    sum2 += (s.weight.g as f64).powi(2);
                }
            }
            let mean = sum / n as f64;
            let sigma = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
            assert!((mean - albedo[1]).abs() < 5.0 * sigma + 2e-3, "{name} θ {th}: sampled {mean} vs quadrature {}", albedo[1]);
        }
    }
}

#[test]
fn gtr1_is_normalised() {
    for alpha in [0.1f32, 0.03, 0.5] {
        let d = Gtr1 { alpha };
        let proj = sphere_integral(200, |m| (d.eval(m) * m.z.max(0.0)) as f64);
        assert!((proj - 1.0).abs() < 3e-3, "alpha {alpha}: ∫ D cos = {proj}");
        // The sampler's elevation CDF: P(cos²θ ≥ c) from the closed form vs sampled normals.
        let mut rng = Rng(5);
        let n = 100_000;
        let above = (0..n).filter(|_| d.sample(Vec2 { x: rng.next(), y: rng.next() }).z > 0.95).count() as f64 / n as f64;
        let exact = sphere_integral(200, |m| if m.z > 0.95 { (d.eval(m) * m.z) as f64 } else { 0.0 });
        // 5σ of a binomial proportion.
        assert!((above - exact).abs() < 5.0 * (exact * (1.0 - exact) / n as f64).sqrt() + 2e-3, "alpha {alpha}: {above} vs {exact}");
    }
}

// ---------------------------------------------------------------------------------------------
// Loading, flags, lobe spectra.
// ---------------------------------------------------------------------------------------------

fn err(xml: &str) -> String {
    match load_bsdf_xml("3.0.0", xml) {
        Ok(b) => panic!("{xml}: expected an error, loaded {b:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn loading_defaults_flags_and_errors() {
    let si = test_si();
    // `specular` 0.5 is eta 1.5 (Mitsuba's default), so the defaults equal an explicit eta 1.5.
    assert!((super::principled::eta_from_specular(0.5) - 1.5).abs() < 1e-6);
    let (a, b) = (principled(""), principled(&[f("eta", 1.5), f("roughness", 0.5), "<rgb name=\"base_color\" value=\"0.5\"/>".into()].concat()));
    for wi in [dir(20.0, 0.0), dir(70.0, 40.0)] {
        for wo in [dir(25.0, 180.0), dir(60.0, 100.0)] {
            let (x, y) = (a.eval(&si, wi, wo, TransportMode::Radiance), b.eval(&si, wi, wo, TransportMode::Radiance));
            assert!((x.g - y.g).abs() <= 1e-5 * x.g, "{x:?} vs {y:?}");
        }
    }
    assert_eq!(a.flags(), BsdfFlags::DIFFUSE_REFLECTION.union(BsdfFlags::GLOSSY_REFLECTION));
    // The float 0 leaves a lobe off as in Mitsuba; any texture switches it on.
    assert_eq!(principled(&f("spec_trans", 0.0)).flags(), a.flags());
    let textured = principled("<texture type=\"checkerboard\" name=\"spec_trans\"/>");
    assert!(textured.flags().has(BsdfFlags::GLOSSY_TRANSMISSION) && textured.flags().has(BsdfFlags::TWO_SIDED));
    let t = thin("");
    assert!(t.flags().has(BsdfFlags::DIFFUSE_TRANSMISSION) && t.flags().has(BsdfFlags::TWO_SIDED));
    assert!(!t.flags().has(BsdfFlags::GLOSSY_TRANSMISSION));
    assert!(thin(&f("spec_trans", 0.5)).flags().has(BsdfFlags::GLOSSY_TRANSMISSION));
    // Without transmission nothing happens on the back side.
    assert!(a.eval(&si, -dir(30.0, 0.0), -dir(30.0, 180.0), TransportMode::Radiance).is_black());
    assert!(a.sample(&si, -dir(30.0, 0.0), 0.5, Vec2 { x: 0.3, y: 0.6 }, TransportMode::Radiance).is_none());
    assert_eq!(a.albedo(&si).g, 0.5);

    let e = err("<bsdf type=\"principled\">\n<float name=\"eta\" value=\"1.4\"/><float name=\"specular\" value=\"0.3\"/></bsdf>");
    assert!(e.contains("test.xml:2") && e.contains("either 'eta' or 'specular'"), "{e}");
    let e = err("<bsdf type=\"principled\">\n\n<float name=\"metalic\" value=\"1\"/></bsdf>");
    assert!(e.contains("test.xml:4") && e.contains("metalic"), "{e}");
    let e = err("<bsdf type=\"principled\"><float name=\"eta\" value=\"-1\"/></bsdf>");
    assert!(e.contains("'eta' must be a positive"), "{e}");
    let e = err("<bsdf type=\"principled\"><float name=\"specular\" value=\"20\"/></bsdf>");
    assert!(e.contains("'specular' must be in"), "{e}");
    let e = err("<bsdf type=\"principledthin\"><float name=\"clearcoat\" value=\"0.5\"/></bsdf>");
    assert!(e.contains("clearcoat"), "{e}");
    let e = err("<bsdf type=\"principledthin\"><float name=\"diffuse_transmittance_sampling_rate\" value=\"-2\"/></bsdf>");
    assert!(e.contains("non-negative sampling rate"), "{e}");
}

#[test]
fn lobe_spectra() {
    use super::microfacet::MicrofacetType::Ggx;
    use super::LobeSpectrum::*;
    let si = test_si();
    let p = principled(&[f("roughness", 0.4), f("anisotropic", 0.5), f("spec_trans", 0.5), f("eta", 1.4)].concat());
    // α = r²/aspect, r²·aspect with aspect √(1 − 0.9·0.5).
    let aspect = (1.0f32 - 0.45).sqrt();
    let (au, av) = (0.16 / aspect, 0.16 * aspect);
    assert_eq!(p.lobe_spectrum(&si, BsdfFlags::DIFFUSE_REFLECTION), Diffuse);
    let Microfacet { distribution, alpha_u, alpha_v } = p.lobe_spectrum(&si, BsdfFlags::GLOSSY_REFLECTION) else { panic!() };
    assert!(distribution == Ggx && (alpha_u - au).abs() < 1e-6 && (alpha_v - av).abs() < 1e-6);
    let MicrofacetTransmission { eta, .. } = p.lobe_spectrum(&si, BsdfFlags::GLOSSY_TRANSMISSION) else { panic!() };
    assert_eq!(eta, 1.4);
    // A connection (all lobes): the sharpest, never the diffuse one.
    assert_ne!(p.lobe_spectrum(&si, p.flags()), Diffuse);
    // A clearcoat sharper than the main lobe takes over the glossy reflection.
    let c = principled(&[f("roughness", 0.6), f("clearcoat", 1.0), f("clearcoat_gloss", 1.0)].concat());
    let Microfacet { alpha_u, .. } = c.lobe_spectrum(&si, BsdfFlags::GLOSSY_REFLECTION) else { panic!() };
    assert!((alpha_u - 0.001).abs() < 1e-6, "{alpha_u}");

    // principledthin: the transmission is a reflection of the scaled roughness seen through the sheet.
    let t = thin(&[f("roughness", 0.5), f("spec_trans", 0.8), f("eta", 1.5)].concat());
    let rs = (0.65f32 * 1.5 - 0.35) * 0.5;
    let Microfacet { alpha_u, .. } = t.lobe_spectrum(&si, BsdfFlags::GLOSSY_TRANSMISSION) else { panic!() };
    assert!((alpha_u - rs * rs).abs() < 1e-6);
    assert_eq!(t.lobe_spectrum(&si, BsdfFlags::DIFFUSE_TRANSMISSION), Diffuse);
    // Its outgoing spectrum on the far side equals the mirrored reflection's (finite at straight through).
    let l = t.lobe_spectrum(&si, BsdfFlags::GLOSSY_TRANSMISSION);
    let w_in = dir(35.0, 20.0);
    for w_out in [-w_in, dir(150.0, 210.0)] {
        let far = l.outgoing_spectrum(w_in, w_out).cov;
        let mirrored = l.outgoing_spectrum(w_in, vec3(w_out.x, w_out.y, -w_out.z)).cov;
        assert!(far.iter().flatten().all(|v| v.is_finite()), "{far:?}");
        assert_eq!(far, mirrored);
    }
}

// ---------------------------------------------------------------------------------------------
// Covariance tracing through principled surfaces.
// ---------------------------------------------------------------------------------------------

/// A unit sphere with `bsdf` under a small area light at (0, 3, 3), a 64×64 pinhole camera at (0, 0, 4).
fn sphere_scene(bsdf: &str) -> crate::scene::Scene {
    let camera = Camera::new(20, "0, 0, 4", "0, 0, 0", 64, 64).sampler("independent", 1);
    let lamp = square_light(0.3, "0, 3, 3", "0, 0, 0", 50);
    let xml = format!(
        r#"<scene version="3.0.0">
        <integrator type="path"/>
        {camera}
        <shape type="sphere">{bsdf}</shape>
        {lamp}
    </scene>"#
    );
    crate::scene::load_str(&xml, Path::new("principled_tracing.xml"), &[]).expect("scene loads")
}

/// A white metallic `principled` is exactly a GGX conductor of α = roughness² with F = 1 (same eval, pdf
/// and sampled directions), and reports the same lobe: covariance tracing must give the same covariance
/// at every pixel. The thin variant (all lobes on, several bounces) gives finite covariances.
#[test]
fn covariance_tracing_through_principled() {
    use crate::frequency::grid::NoOcclusion;
    use crate::frequency::tracing::{trace_pixel, TracerOptions};
    let metal = sphere_scene(r#"<bsdf type="principled"><rgb name="base_color" value="1"/><float name="metallic" value="1"/><float name="roughness" value="0.3"/></bsdf>"#);
    let conductor = sphere_scene(
        r#"<bsdf type="roughconductor"><string name="distribution" value="ggx"/><float name="alpha" value="0.09"/><rgb name="eta" value="0"/><rgb name="k" value="1"/></bsdf>"#,
    );
    let opts = TracerOptions { max_depth: 3, jitter: false, ..TracerOptions::default() };
    let mut compared = 0;
    for row in (8..56).step_by(4) {
        let px = [32, row];
        let (a, b) = (trace_pixel(&metal, &NoOcclusion, px, 32, 7, &opts), trace_pixel(&conductor, &NoOcclusion, px, 32, 7, &opts));
        match (a.cov5, b.cov5) {
            (Some(x), Some(y)) => {
                let scale = y.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
                for (u, v) in x.iter().flatten().zip(y.iter().flatten()) {
                    assert!(u.is_finite() && (u - v).abs() <= 1e-3 * scale, "pixel {px:?}: {x:?} vs {y:?}");
                }
                compared += 1;
            }
            (None, None) => {}
            other => panic!("pixel {px:?}: one carried light, the other not: {other:?}"),
        }
    }
    assert!(compared >= 5, "{compared} pixels carried light");

    let sheet = sphere_scene(
        r#"<bsdf type="principledthin"><float name="spec_trans" value="0.6"/><float name="diff_trans" value="0.8"/>
           <float name="roughness" value="0.3"/><float name="sheen" value="0.4"/><float name="anisotropic" value="0.3"/></bsdf>"#,
    );
    let opts = TracerOptions { max_depth: 5, ..TracerOptions::default() };
    let mut lit = 0;
    for row in (8..56).step_by(8) {
        let c = trace_pixel(&sheet, &NoOcclusion, [32, row], 64, 3, &opts);
        if let Some(m) = c.cov5 {
            assert!(m.iter().flatten().all(|v| v.is_finite()), "row {row}: {m:?}");
            lit += 1;
        }
    }
    assert!(lit >= 3, "{lit} rows carried light");
}

fn checker(name: &str, c0: &str, c1: &str) -> String {
    format!(
        "<texture type=\"checkerboard\" name=\"{name}\"><rgb name=\"color0\" value=\"{c0}\"/><rgb name=\"color1\" value=\"{c1}\"/>\
         <transform name=\"to_uv\"><scale x=\"3.2\" y=\"3.2\"/></transform></texture>"
    )
}

/// Which textures modulate which lobe (property 6): a textured `base_color` is the diffuse base's texture
/// exactly as a `diffuse` reflectance, and not the glossy lobe's; a textured roughness is the glossy
/// lobe's (varying roughness, 3.50–3.51) and sharpens its reported alpha, and not the diffuse base's.
#[test]
fn texture_spectra_follow_the_sampled_lobe() {
    use super::LobeSpectrum::Microfacet;
    let si = test_si();
    let p = principled(&checker("base_color", "0.8, 0.2, 0.1", "0.1, 0.3, 0.9"));
    let d = load(&format!("<bsdf type=\"diffuse\">{}</bsdf>", checker("reflectance", "0.8, 0.2, 0.1", "0.1, 0.3, 0.9")));
    let sd = p.texture_spectrum(&si, BsdfFlags::DIFFUSE_REFLECTION);
    assert!(sd.is_some() && sd == d.texture_spectrum(&si, BsdfFlags::DIFFUSE_REFLECTION), "{sd:?}");
    assert_eq!(p.texture_spectrum(&si, BsdfFlags::GLOSSY_REFLECTION), None);
    let t = thin(&checker("base_color", "0.8, 0.2, 0.1", "0.1, 0.3, 0.9"));
    assert_eq!(t.texture_spectrum(&si, BsdfFlags::DIFFUSE_TRANSMISSION), sd);

    let r = principled(&checker("roughness", "0.3", "0.5"));
    assert!(r.texture_spectrum(&si, BsdfFlags::GLOSSY_REFLECTION).is_some());
    assert_eq!(r.texture_spectrum(&si, BsdfFlags::DIFFUSE_REFLECTION), None);
    // The sharpest local roughness r/(1+ε) (ε the texture's local contrast), squared into α.
    use crate::textures::{checkerboard::Checkerboard, FloatParam, Texture, UvTransform};
    let tex = Checkerboard { color0: crate::math::Color::splat(0.3), color1: crate::math::Color::splat(0.5), to_uv: UvTransform([[3.2, 0.0, 0.0], [0.0, 3.2, 0.0]]) };
    let local = tex.eval_1(&si);
    let eps = FloatParam::Texture(Arc::new(tex)).local_spectrum(&si).expect("a textured roughness has a spectrum").contrast as f32;
    assert!(eps > 0.1, "{eps}");
    let Microfacet { alpha_u, alpha_v, .. } = r.lobe_spectrum(&si, BsdfFlags::GLOSSY_REFLECTION) else { panic!() };
    let expect = (local / (1.0 + eps)).powi(2);
    assert!((alpha_u - expect).abs() < 1e-5 && alpha_u == alpha_v, "α {alpha_u} for roughness {local}, contrast {eps}");
}
