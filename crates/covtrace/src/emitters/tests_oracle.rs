//! Point, spot, directional and constant emitters against Mitsuba 3's own `sample_direction` /
//! `pdf_direction` (bench/mitsuba/emitter_oracle.py writes bench/mitsuba/emitter_oracle.json).
use super::RefPoint;
use crate::math::{Vec2, Vec3};

fn v3(v: &serde_json::Value) -> Vec3 {
    let f = |i: usize| v[i].as_f64().unwrap() as f32;
    Vec3 { x: f(0), y: f(1), z: f(2) }
}

/// Same scene (one rectangle, one emitter) in both renderers; every sample's direction, distance (at a
/// finite emitter), pdf, delta flag, weight (radiance / pdf; Mitsuba's zero where covtrace returns
/// None) and pdf_direction agree to f32 rounding (relative 2e-5).
#[test]
fn delta_and_constant_emitters_match_mitsuba() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/mitsuba/emitter_oracle.json");
    let o: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).expect("emitter_oracle.json")).unwrap();
    let shape = o["shape"].as_str().unwrap();
    let close = |a: f32, b: f32| (a - b).abs() <= 2e-5 * a.abs().max(b.abs()).max(1.0);
    let mut checked = 0;
    for case in o["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let xml = format!(r#"<scene version="3.0.0">{}{}</scene>"#, shape, case["xml"].as_str().unwrap());
        let scene = crate::scene::load_str(&xml, std::path::Path::new("t.xml"), &[]).unwrap();
        let em = &scene.emitters[0];
        let finite = name == "point" || name.starts_with("spot");
        for s in case["samples"].as_array().unwrap() {
            let r = RefPoint { p: v3(&s["p"]), n: v3(&s["n"]), time: 0.0 };
            let u = Vec2 { x: s["u"][0].as_f64().unwrap() as f32, y: s["u"][1].as_f64().unwrap() as f32 };
            let want_w = v3(&s["weight"]);
            let got = em.sample_direction(&scene.geometry, &r, u);
            let Some((ds, w)) = got else {
                assert!(want_w.x == 0.0 && want_w.y == 0.0 && want_w.z == 0.0, "{name} {s}: None, Mitsuba {want_w:?}");
                checked += 1;
                continue;
            };
            let ctx = format!("{name} at {s}");
            assert!([w.r, w.g, w.b].iter().zip([want_w.x, want_w.y, want_w.z]).all(|(&a, b)| close(a, b)), "{ctx}: weight {w:?}");
            if want_w.x == 0.0 && want_w.y == 0.0 && want_w.z == 0.0 {
                checked += 1;
                continue;
            }
            let d = v3(&s["d"]);
            assert!(close(ds.d.x, d.x) && close(ds.d.y, d.y) && close(ds.d.z, d.z), "{ctx}: d {:?}", ds.d);
            if finite {
                assert!(close(ds.dist, s["dist"].as_f64().unwrap() as f32), "{ctx}: dist {}", ds.dist);
            }
            assert!(close(ds.pdf, s["pdf"].as_f64().unwrap() as f32), "{ctx}: pdf {}", ds.pdf);
            assert_eq!(ds.delta, s["delta"].as_bool().unwrap(), "{ctx}");
            assert!(close(em.pdf_direction(&scene.geometry, &r, &ds), s["pdf_direction"].as_f64().unwrap() as f32), "{ctx}: pdf_direction");
            checked += 1;
        }
    }
    assert_eq!(checked, 5 * 16 * 2);
}
