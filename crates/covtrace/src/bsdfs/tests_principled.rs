//! Tests of `principled` and `principledthin`: values against Mitsuba 3.9.1 itself (the oracle JSON of
//! `bench/mitsuba/principled_oracle.py`), χ² goodness of fit of sampling against pdf (weight = eval/pdf
//! checked on every sample), reciprocity where it holds, the energy bound, loading and errors, lobe spectra.
use super::chi2::{load_bsdf_xml, test_si};
use super::{Bsdf, BsdfFlags, TransportMode};
use crate::math::{vec3, Vec3};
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
