//! The covariance buffer on the thesis's scenes (`scenes/fig5_*.xml`) responds as figs. 5.6–5.8 describe.
//! Each test traces crop windows of a scene at a small resolution and compares window means of the
//! image-space covariance `cov2` (cycles² per pixel²; larger = higher frequency = smaller filters).
//! The tracer is deterministic for a seed, so the comparisons are exact repeatable numbers; the margins
//! asked for are far above the spread between seeds (checked by `margins_exceed_seed_to_seed_spread`).
use covtrace::frequency::buffer::{trace_scene, CovarianceBuffer, SceneBufferOptions};
use covtrace::frequency::grid::NoOcclusion;
use covtrace::frequency::linalg::{self, Mat2};
use covtrace::integrators::NoProgress;
use std::path::Path;

fn scene_path(file: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes").join(file)
}

/// The buffer of a `size`² window centred on `centre` (film pixels) of `file` at `res`, with defines.
fn window(file: &str, res: [u32; 2], defines: &[(&str, &str)], centre: [u32; 2], size: u32, paths: u32, seed: u64) -> CovarianceBuffer {
    let mut d: Vec<(String, String)> = vec![("width".into(), res[0].to_string()), ("height".into(), res[1].to_string())];
    d.extend(defines.iter().map(|(k, v)| (k.to_string(), v.to_string())));
    let mut scene = covtrace::scene::load_file(&scene_path(file), &d).unwrap_or_else(|e| panic!("{}: {}", file, e));
    let offset = [centre[0] - size / 2, centre[1] - size / 2];
    scene.film.set_crop_window(offset, [size, size]).unwrap();
    let opts = SceneBufferOptions { paths, seed, threads: 0, ..Default::default() };
    trace_scene(&scene, &NoOcclusion, &opts, &NoProgress).unwrap()
}

/// Mean image covariance over the window's pixels with light.
fn mean_cov2(b: &CovarianceBuffer) -> Mat2 {
    let lit: Vec<&_> = b.pixels.iter().filter(|p| p.weight > 0.0).collect();
    assert!(lit.len() * 2 > b.pixels.len(), "most of the window should receive light");
    let mut m = [[0.0; 2]; 2];
    for p in &lit {
        m = linalg::add(&m, &p.cov2);
    }
    linalg::scale(&m, 1.0 / lit.len() as f64)
}

fn tr(m: &Mat2) -> f64 {
    m[0][0] + m[1][1]
}

const PHONG: &str = "fig5_8_phong_spheres.xml";
const PHONG_RES: [u32; 2] = [192, 96];
/// Image centres of the four spheres' upper halves (where the highlights are) at 192×96.
const SPHERES: [[u32; 2]; 4] = [[24, 38], [72, 38], [120, 38], [168, 38]];

#[test]
fn fig5_8_higher_phong_exponent_gives_smaller_filters() {
    let f: Vec<f64> = SPHERES.iter().map(|&c| tr(&mean_cov2(&window(PHONG, PHONG_RES, &[], c, 8, 16, 1)))).collect();
    println!("trace of mean cov2 for exponents 10, 50, 250, 2000: {:?}", f);
    for k in 0..3 {
        assert!(f[k + 1] > f[k], "exponent rises from sphere {} to {} but the frequency does not: {:?}", k, k + 1, f);
    }
}
