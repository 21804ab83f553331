//! Mitsuba 3's own render tests, run on covtrace: every scene of
//! `mitsuba-data/tests/scenes/*/*.xml` whose plugins covtrace supports is rendered and compared,
//! pixel by pixel, with the reference image Mitsuba rendered (`refs/<name>_ref_rgb.exr`) and its
//! per-sample variance (`<name>_ref_rgb_var.exr`, from Mitsuba's `moment` integrator).
//!
//! Statistics (the protocol of Mitsuba's `test_renders.py`, with covtrace's own variance added):
//! - like Mitsuba, colours are compared in CIE XYZ (the reference's RGB variance image is the
//!   XYZ variance mapped by Mitsuba's XYZ→RGB matrix, so mapping it back recovers the XYZ
//!   variances), with the same sample budget of 2·10⁶ samples per scene (`spp = 2e6 / pixels`);
//! - covtrace renders K = 16 independent images (seeds 1..=16) of spp / K samples each; their
//!   spread gives the variance of covtrace's mean per pixel and channel with K - 1 degrees of
//!   freedom, whatever the filter or sampler. Mitsuba's test instead assumes the candidate has
//!   the reference's per-sample variance (var_ref / spp); we use the larger of the two, so a
//!   pixel where covtrace happens to see no spike in its few batches (skewed, firefly-prone
//!   pixels) cannot fake a tiny error bar, and a noisier covtrace is not penalised for noise;
//! - the reference mean itself has variance var_ref / N_ref with N_ref = 32000 (the default
//!   sample count of Mitsuba's reference generator); as there, var_ref is floored at 1e-4;
//! - per pixel and channel, Welch's t-test (Welch–Satterthwaite degrees of freedom) of H0
//!   "covtrace and Mitsuba converge to the same value" gives a p-value;
//! - significance: family-wise level 1 % over all pixels with Šidák's correction, per-test
//!   level α = 1 - 0.99^(1/pixels) exactly as Mitsuba; and as Mitsuba, a scene passes when at
//!   least 99.75 % of the pixel-channel tests have p > α.
//!
//! The "detects" column reports the test's power: the smallest uniform brightening of covtrace's
//! image that the same test would reject.
//!
//! Scenes whose plugins covtrace lacks are skipped with the "unsupported:" reason, so the
//! test picks new plugins up by itself. Environment: `COVTRACE_REFS_FILTER=substring` runs
//! only matching scenes, `COVTRACE_REFS_SAMPLES=n` changes the per-scene sample budget.
//! Failing scenes leave their mean, reference and p-value images in
//! `$CARGO_TARGET_TMPDIR/mitsuba_refs/`.
use covtrace::film::{read_image, write_image, Image};
use covtrace::integrators::{NoProgress, RenderOptions};
use covtrace::testing::{sidak_level, welch_p_value, MeanEstimate};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Mitsuba's per-scene sample budget.
const SAMPLE_BUDGET: u64 = 2_000_000;
/// Independent covtrace renders per scene.
const BATCHES: u32 = 16;
/// Samples per pixel of Mitsuba's reference images (its reference generator's default).
const REF_SPP: f64 = 32000.0;
/// Mitsuba's floor on the reference per-sample variance.
const MIN_VARIANCE: f64 = 1e-4;
/// Family-wise significance level, and the fraction of pixel tests that must pass (Mitsuba's).
const SIGNIFICANCE: f64 = 0.01;
const PASS_FRACTION: f64 = 0.9975;

/// Linear sRGB (Rec. 709 primaries, D65) to CIE XYZ, the matrix Mitsuba's bitmaps use.
const RGB_TO_XYZ: [[f64; 3]; 3] =
    [[0.412453, 0.357580, 0.180423], [0.212671, 0.715160, 0.072169], [0.019334, 0.119193, 0.950227]];

fn to_xyz(rgb: [f64; 3]) -> [f64; 3] {
    let m = &RGB_TO_XYZ;
    [0, 1, 2].map(|i| m[i][0] * rgb[0] + m[i][1] * rgb[1] + m[i][2] * rgb[2])
}

/// RGB of pixel `i` of an image with R, G, B channels.
fn rgb_at(img: &Image, idx: [usize; 3], i: usize) -> [f64; 3] {
    let n = img.num_channels();
    idx.map(|c| img.data[i * n + c] as f64)
}

fn rgb_index(img: &Image, what: &Path) -> Result<[usize; 3], String> {
    let mut out = [0; 3];
    for (o, c) in out.iter_mut().zip(["R", "G", "B"]) {
        *o = img.channel_index(c).ok_or_else(|| format!("{} has no {} channel", what.display(), c))?;
    }
    Ok(out)
}

fn scene_files(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(dirs) = std::fs::read_dir(root) else { return out };
    for d in dirs.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.is_dir()) {
        let Ok(files) = std::fs::read_dir(&d) else { continue };
        out.extend(files.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "xml")));
    }
    out.sort();
    out
}

/// `dir/refs/<name>_ref_rgb.exr` (or beside the XML) and its variance image, where `name` is
/// the scene file's stem without its `_<integrator>` suffix, as in Mitsuba's test.
fn reference_files(xml: &Path) -> Option<(PathBuf, PathBuf)> {
    let stem = xml.file_stem()?.to_str()?;
    let name = stem.rsplit_once('_').map_or(stem, |(n, _)| n);
    let dir = xml.parent()?;
    [dir.join("refs"), dir.to_path_buf()].into_iter().find_map(|d| {
        let img = d.join(format!("{}_ref_rgb.exr", name));
        let var = d.join(format!("{}_ref_rgb_var.exr", name));
        (img.is_file() && var.is_file()).then_some((img, var))
    })
}

/// For a "file '...' not found" error about a file that does not exist (Mitsuba's data repository
/// was copied without some meshes), the missing file's name.
fn missing_data(msg: &str, xml: &Path) -> Option<String> {
    let start = msg.find("file '")? + 6;
    let end = start + msg[start..].find("' not found")?;
    let rel = &msg[start..end];
    (!xml.parent()?.join(rel).exists()).then(|| rel.to_string())
}

enum Outcome {
    Pass,
    Fail(String),
    Skip(String),
}

/// Scenes that load but do not yet match Mitsuba, each with what is known of the cause. They
/// are reported in the table as KNOWN and listed in the note; every other supported
/// scene must pass. Remove an entry as soon as its scene is fixed.
const KNOWN_FAILURES: &[(&str, &str)] = &[];

struct Row {
    scene: String,
    outcome: Outcome,
    min_p: f64,
    rejected: usize,
    tests: usize,
    /// Smallest uniform relative brightness error of covtrace that this test would catch.
    detects: f64,
    spp: u32,
    seconds: f64,
}

fn run_scene(xml: &Path, budget: u64, out_dir: &Path) -> Row {
    let scene_name = xml
        .strip_prefix(xml.parent().and_then(Path::parent).unwrap_or(Path::new("")))
        .unwrap_or(xml)
        .display()
        .to_string();
    let t0 = Instant::now();
    let mut row =
        Row { scene: scene_name.clone(), outcome: Outcome::Pass, min_p: f64::NAN, rejected: 0, tests: 0, detects: f64::NAN, spp: 0, seconds: 0.0 };
    match compare(xml, budget, out_dir, &scene_name, &mut row) {
        Ok(o) => row.outcome = o,
        Err(e) => row.outcome = Outcome::Fail(e),
    }
    row.seconds = t0.elapsed().as_secs_f64();
    row
}

fn compare(xml: &Path, budget: u64, out_dir: &Path, scene_name: &str, row: &mut Row) -> Result<Outcome, String> {
    let Some((ref_path, var_path)) = reference_files(xml) else {
        return Ok(Outcome::Skip("no reference image".into()));
    };
    let reference = read_image(&ref_path).map_err(|e| e.to_string())?;
    let ref_var = read_image(&var_path).map_err(|e| e.to_string())?;
    let (w, h) = (reference.width, reference.height);
    if (ref_var.width, ref_var.height) != (w, h) {
        return Err(format!("{} and its variance image differ in size", ref_path.display()));
    }
    let pixels = w as usize * h as usize;
    let spp_batch = ((budget / pixels as u64) as u32 / BATCHES).max(2);
    row.spp = spp_batch * BATCHES;
    let integrator = xml.file_stem().and_then(|s| s.to_str()).and_then(|s| s.rsplit_once('_')).map_or("", |p| p.1);
    let defines = vec![("spp".to_string(), spp_batch.to_string()), ("integrator".to_string(), integrator.to_string())];
    let scene = match covtrace::scene::load_file(xml, &defines) {
        Ok(s) => s,
        Err(e) => {
            let msg = e.to_string();
            return match msg.find("unsupported:") {
                Some(i) => Ok(Outcome::Skip(msg[i..].lines().next().unwrap_or("").to_string())),
                None => match missing_data(&msg, xml) {
                    Some(name) => Ok(Outcome::Skip(format!("scene data missing from the shared copy: {}", name))),
                    None => Err(format!("load failed: {}", msg)),
                },
            };
        }
    };
    // Per pixel and XYZ channel: running sums of the batch means and their squares.
    let mut sum = vec![0.0f64; pixels * 3];
    let mut sum2 = vec![0.0f64; pixels * 3];
    for k in 0..BATCHES {
        let opts = RenderOptions { spp: Some(spp_batch), time_budget: None, threads: 0, seed: 1 + k as u64 };
        let result = scene.integrator.render(&scene, &opts, &NoProgress).map_err(|e| format!("render failed: {}", e))?;
        let img = &result.image;
        if (img.width, img.height) != (w, h) {
            return Err(format!("covtrace renders {}x{}, the reference is {}x{}", img.width, img.height, w, h));
        }
        let idx = rgb_index(img, xml)?;
        for i in 0..pixels {
            let xyz = to_xyz(rgb_at(img, idx, i));
            for c in 0..3 {
                sum[i * 3 + c] += xyz[c];
                sum2[i * 3 + c] += xyz[c] * xyz[c];
            }
        }
    }
    let (ri, vi) = (rgb_index(&reference, &ref_path)?, rgb_index(&ref_var, &var_path)?);
    let alpha = sidak_level(SIGNIFICANCE, pixels);
    let kf = BATCHES as f64;
    let n_cand = row.spp as f64;
    let mut p_img = Image::new(w, h, vec!["R".into(), "G".into(), "B".into()]);
    let mut mean_img = Image::new(w, h, vec!["R".into(), "G".into(), "B".into()]);
    // The tests for covtrace's mean scaled by `scale` (1: as rendered): (min p, rejected).
    let run_tests = |scale: f64, mut out: Option<(&mut Image, &mut Image)>| {
        let (mut min_p, mut rejected) = (1.0f64, 0usize);
        for i in 0..pixels {
            let r = to_xyz(rgb_at(&reference, ri, i));
            let rv = to_xyz(rgb_at(&ref_var, vi, i));
            for c in 0..3 {
                let m = sum[i * 3 + c] / kf;
                let batch_var = ((sum2[i * 3 + c] - kf * m * m) / (kf - 1.0)).max(0.0) * scale * scale;
                let per_sample_ref = rv[c].max(MIN_VARIANCE);
                let (var_mean, dof) = if batch_var / kf >= per_sample_ref / n_cand {
                    (batch_var / kf, kf - 1.0)
                } else {
                    (per_sample_ref / n_cand, REF_SPP - 1.0)
                };
                let cand = MeanEstimate { mean: m * scale, var_of_mean: var_mean, dof };
                let refe = MeanEstimate { mean: r[c], var_of_mean: per_sample_ref / REF_SPP, dof: REF_SPP - 1.0 };
                let p = if m.is_finite() { welch_p_value(cand, refe, 0.0) } else { 0.0 };
                min_p = min_p.min(p);
                if !(p > alpha) {
                    rejected += 1;
                }
                if let Some((p_img, mean_img)) = out.as_mut() {
                    p_img.data[i * 3 + c] = p as f32;
                    mean_img.data[i * 3 + c] = m as f32;
                }
            }
        }
        (min_p, rejected)
    };
    let passes = |rejected: usize| (pixels * 3 - rejected) as f64 >= PASS_FRACTION * (pixels * 3) as f64;
    let (min_p, rejected) = run_tests(1.0, Some((&mut p_img, &mut mean_img)));
    // Power: bisect for the smallest brightening that fails (reported, not asserted).
    if passes(rejected) {
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        if passes(run_tests(1.0 + hi, None).1) {
            lo = hi;
        } else {
            for _ in 0..12 {
                let mid = 0.5 * (lo + hi);
                if passes(run_tests(1.0 + mid, None).1) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
        }
        row.detects = if lo >= 1.0 { f64::INFINITY } else { hi };
    }
    row.min_p = min_p;
    row.rejected = rejected;
    row.tests = pixels * 3;
    if passes(rejected) {
        return Ok(Outcome::Pass);
    }
    // Keep the evidence: covtrace's mean (XYZ), Mitsuba's reference (XYZ) and the p-values.
    let mut ref_xyz = Image::new(w, h, vec!["R".into(), "G".into(), "B".into()]);
    for i in 0..pixels {
        let r = to_xyz(rgb_at(&reference, ri, i));
        for c in 0..3 {
            ref_xyz.data[i * 3 + c] = r[c] as f32;
        }
    }
    let base = scene_name.replace(['/', '\\'], "__").trim_end_matches(".xml").to_string();
    let _ = std::fs::create_dir_all(out_dir);
    for (suffix, img) in [("mean_xyz", &mean_img), ("ref_xyz", &ref_xyz), ("pvalue", &p_img)] {
        let _ = write_image(&out_dir.join(format!("{}_{}.exr", base, suffix)), img);
    }
    Ok(Outcome::Fail(format!(
        "{} of {} pixel tests below α = {:.3e} (at most {:.2} % allowed); images in {}",
        rejected,
        pixels * 3,
        alpha,
        100.0 * (1.0 - PASS_FRACTION),
        out_dir.display()
    )))
}

#[test]
fn mitsuba_render_tests() {
    let Some(shared) = covtrace::testing::shared_dir("Mitsuba render tests") else { return };
    let root = shared.join("scenes/mitsuba-data/tests/scenes");
    let filter = std::env::var("COVTRACE_REFS_FILTER").unwrap_or_default();
    let budget = std::env::var("COVTRACE_REFS_SAMPLES").ok().and_then(|s| s.parse().ok()).unwrap_or(SAMPLE_BUDGET);
    let out_dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mitsuba_refs");
    let files: Vec<_> = scene_files(&root).into_iter().filter(|p| p.to_string_lossy().contains(&filter)).collect();
    assert!(filter.len() > 0 || files.len() >= 30, "expected Mitsuba's test scenes in {}, found {}", root.display(), files.len());
    let rows: Vec<Row> = files.iter().map(|f| run_scene(f, budget, &out_dir)).collect();

    println!("\nMitsuba 3 render tests (Welch t-test per pixel and XYZ channel, Šidák-corrected 1 % level)");
    println!(
        "{:<62} {:<8} {:>6} {:>10} {:>13} {:>8} {:>7}  reason",
        "scene", "status", "spp", "min p", "rejected", "detects", "time s"
    );
    let (mut pass, mut fail, mut skip, mut known) = (0, 0, 0, 0);
    for r in &rows {
        let (status, reason) = match &r.outcome {
            Outcome::Pass => {
                pass += 1;
                ("pass", String::new())
            }
            Outcome::Fail(m) => match KNOWN_FAILURES.iter().find(|(s, _)| r.scene.ends_with(s)) {
                Some((_, why)) => {
                    known += 1;
                    ("KNOWN", format!("known failure, tracked in the issue: {} ({})", why, m))
                }
                None => {
                    fail += 1;
                    ("FAIL", m.clone())
                }
            },
            Outcome::Skip(m) => {
                skip += 1;
                ("skipped", m.clone())
            }
        };
        let rej = if r.tests > 0 { format!("{}/{}", r.rejected, r.tests) } else { String::new() };
        let p = if r.min_p.is_nan() { String::new() } else { format!("{:.3e}", r.min_p) };
        let spp = if r.tests > 0 { r.spp.to_string() } else { String::new() };
        let det = if r.detects.is_nan() { String::new() } else { format!("{:.1} %", 100.0 * r.detects) };
        println!("{:<62} {:<8} {:>6} {:>10} {:>13} {:>8} {:>7.1}  {}", r.scene, status, spp, p, rej, det, r.seconds, reason);
    }
    println!("{} passed, {} failed, {} known failures, {} skipped (of {} scenes)", pass, fail, known, skip, rows.len());
    assert_eq!(fail, 0, "{} of Mitsuba's render tests fail (table above)", fail);
}
