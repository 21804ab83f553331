//! The thesis's test scenes in `scenes/` (figs. 5.6–5.11) load and render a few samples per pixel at a
//! small resolution with every pixel finite, no rejected sample and some light; the procedural data they
//! read is where they expect it.
use covtrace::integrators::{NoProgress, RenderOptions};
use std::path::{Path, PathBuf};

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes")
}

/// (file, extra defines): the small and large lens of fig. 5.6 are one file with two apertures.
const SCENES: &[(&str, &[(&str, &str)])] = &[
    ("fig5_6_dof_checkerboard.xml", &[]),
    ("fig5_6_dof_checkerboard.xml", &[("aperture", "0.15")]),
    ("fig5_7_moving_checkerboard.xml", &[]),
    ("fig5_8_phong_spheres.xml", &[]),
    ("fig5_9_snooker.xml", &[]),
    ("fig5_11_helicopter.xml", &[]),
];

#[test]
fn thesis_scenes_load_and_render_without_nan() {
    for (file, extra) in SCENES {
        let mut defines: Vec<(String, String)> =
            [("width", "40"), ("height", "30"), ("spp", "2")].iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        defines.extend(extra.iter().map(|(k, v)| (k.to_string(), v.to_string())));
        let path = scenes_dir().join(file);
        let scene = covtrace::scene::load_file(&path, &defines).unwrap_or_else(|e| panic!("{}: {}", file, e));
        assert_eq!((scene.film.width, scene.film.height), (40, 30), "{}: the width/height defaults drive the film", file);
        let opts = RenderOptions { spp: None, time_budget: None, threads: 0, seed: 1 };
        let res = scene.integrator.render(&scene, &opts, &NoProgress).unwrap_or_else(|e| panic!("{}: {}", file, e));
        assert_eq!(res.spp, 2, "{}", file);
        assert_eq!(res.rejected, 0, "{}: NaN/Inf samples", file);
        assert!(res.image.data.iter().all(|v| v.is_finite() && *v >= 0.0), "{}: non-finite or negative pixel", file);
        let mean = res.image.data.iter().map(|&v| v as f64).sum::<f64>() / res.image.data.len() as f64;
        assert!(mean > 0.02, "{}: image mean {} is (nearly) black", file, mean);
        println!("{:34} {:?}: mean {:.4}, {:.3} s", file, extra, mean, res.seconds);
    }
}

/// The thin-lens scenes focus where their comments say: the focus distance is the lens-to-target distance.
#[test]
fn focus_distances_match_the_lookat() {
    // (origin, target, focus_distance) as written in the files.
    for (o, t, f) in [([0.0, 1.2, 4.0], [0.0, 0.0, 0.0], 4.1761), ([1.3, 1.5, 3.0], [-0.2, 0.5, 0.0], 3.5)] {
        let d: f64 = (0..3).map(|i: usize| (o[i] - t[i]) * (o[i] - t[i])).sum::<f64>().sqrt();
        assert!((d - f).abs() < 0.01, "focus {} vs lens-target distance {}", f, d);
    }
    for (file, needle) in [("fig5_6_dof_checkerboard.xml", "4.1761"), ("fig5_11_helicopter.xml", "value=\"3.5\"")] {
        let text = std::fs::read_to_string(scenes_dir().join(file)).unwrap();
        assert!(text.contains(needle), "{} no longer has focus distance {}", file, needle);
    }
}
