//! End-to-end tests of the `covtrace` binary: real renders, outputs, and how bad input fails.
use std::path::{Path, PathBuf};
use std::process::Command;

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_covtrace"))
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("covtrace-cli-{}-{}", name, std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A small scene: a diffuse floor lit by a point light, seen from above.
const FLOOR: &str = r#"<scene version="3.0.0">
    <default name="w" value="32"/>
    <integrator type="direct"/>
    <sensor type="perspective">
        <float name="fov" value="45"/>
        <transform name="to_world"><lookat origin="0,0,3" target="0,0,0" up="0,1,0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="4"/></sampler>
        <film type="hdrfilm"><integer name="width" value="$w"/><integer name="height" value="24"/></film>
    </sensor>
    <shape type="rectangle"/>
    <emitter type="point"><point name="position" x="0" y="0" z="1"/><rgb name="intensity" value="2"/></emitter>
</scene>"#;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn run(args: &[&str]) -> (bool, String) {
    let out = exe().args(args).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).to_string())
}

#[test]
fn renders_exr_png_and_json_stats() {
    let d = tmpdir("render");
    let scene = write(&d, "floor.xml", FLOOR);
    let exr = d.join("out.exr");
    let json = d.join("stats.json");
    let (ok, err) = run(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        exr.to_str().unwrap(),
        "--spp",
        "3",
        "--json",
        json.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(ok, "{}", err);
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(stats["spp"], 3);
    assert_eq!(stats["width"], 32);
    assert_eq!(stats["rejected_samples"], 0);
    assert!(stats["rays"].as_u64().unwrap() >= 32 * 24 * 3, "at least one camera ray per sample");
    let img = covtrace::film::image_io::read_image(&exr).unwrap();
    assert_eq!((img.width, img.height), (32, 24));
    // The centre looks straight down at the floor under the light: E = I / 1², L = ρ E / π.
    let c = img.pixel(16, 12);
    let expect = 0.5 * 2.0 / std::f32::consts::PI;
    assert!((c[0] - expect).abs() < 0.03 * expect, "centre radiance {} vs {}", c[0], expect);

    let png = d.join("out.png");
    let (ok, err) = run(&["render", scene.to_str().unwrap(), "-o", png.to_str().unwrap(), "--spp", "1", "-D", "w=16", "--quiet"]);
    assert!(ok, "{}", err);
    let img = covtrace::film::image_io::read_image(&png).unwrap();
    assert_eq!((img.width, img.height), (16, 24), "-D overrides the scene's default");
}

#[test]
fn same_seed_same_image_whatever_the_thread_count() {
    let d = tmpdir("determinism");
    let scene = write(&d, "floor.xml", FLOOR);
    let mut images = Vec::new();
    for threads in ["1", "2", "3"] {
        let out = d.join(format!("t{}.exr", threads));
        let (ok, err) = run(&["render", scene.to_str().unwrap(), "-o", out.to_str().unwrap(), "--threads", threads, "--seed", "7", "--quiet"]);
        assert!(ok, "{}", err);
        images.push(covtrace::film::image_io::read_image(&out).unwrap().data);
    }
    assert_eq!(images[0], images[1]);
    assert_eq!(images[0], images[2]);
    let out = d.join("other.exr");
    run(&["render", scene.to_str().unwrap(), "-o", out.to_str().unwrap(), "--seed", "8", "--quiet"]);
    assert_ne!(images[0], covtrace::film::image_io::read_image(&out).unwrap().data, "another seed gives other noise");
}

#[test]
fn time_budget_renders_progressively() {
    let d = tmpdir("time");
    let scene = write(&d, "floor.xml", FLOOR);
    let out = d.join("t.exr");
    let json = d.join("t.json");
    let (ok, err) = run(&["render", scene.to_str().unwrap(), "-o", out.to_str().unwrap(), "--time", "0.5", "--json", json.to_str().unwrap(), "--quiet"]);
    assert!(ok, "{}", err);
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(stats["spp"].as_u64().unwrap() > 4, "a tiny scene reaches more than the scene's 4 spp in 0.5 s: {}", stats);
    assert!(stats["wall_seconds"].as_f64().unwrap() < 2.0);
}

/// Each bad input fails with a non-zero exit, a message naming the place and what was
/// expected, and leaves no output file behind.
#[test]
fn bad_inputs_fail_cleanly() {
    let d = tmpdir("bad");
    let cases: Vec<(&str, String, &[&str])> = vec![
        ("truncated.xml", FLOOR[..FLOOR.len() / 2].to_string(), &["truncated.xml:"]),
        ("wrongtype.xml", FLOOR.replace(r#"<float name="fov" value="45"/>"#, r#"<float name="fov" value="wide"/>"#), &["wrongtype.xml:5", "wide"]),
        ("unknown.xml", FLOOR.replace(r#"<shape type="rectangle"/>"#, r#"<shape type="teapot_of_doom"/>"#), &["unknown.xml:10", "teapot_of_doom"]),
        ("negres.xml", FLOOR.replace(r#"value="$w""#, r#"value="-5""#), &["negres.xml:8", "width"]),
        (
            "missingmesh.xml",
            FLOOR.replace(r#"<shape type="rectangle"/>"#, r#"<shape type="ply"><string name="filename" value="nowhere.ply"/></shape>"#),
            &["missingmesh.xml:10", "nowhere.ply"],
        ),
        (
            "corruptply.xml",
            FLOOR.replace(r#"<shape type="rectangle"/>"#, r#"<shape type="ply"><string name="filename" value="corrupt.ply"/></shape>"#),
            &["corrupt.ply"],
        ),
        ("badparam.xml", FLOOR.replace(r#"<integrator type="direct"/>"#, r#"<integrator type="direct"><integer name="bogus_samples" value="3"/></integrator>"#), &["badparam.xml:3", "bogus_samples"]),
    ];
    std::fs::write(d.join("corrupt.ply"), b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\nproperty float y\nproperty float z\nelement face 50\nproperty list uchar int vertex_indices\nend_header\n\x01\x02\x03").unwrap();
    for (name, text, needles) in cases {
        let scene = write(&d, name, &text);
        let out = d.join(format!("{}.exr", name));
        let output = exe().args(["render", scene.to_str().unwrap(), "-o", out.to_str().unwrap(), "--quiet"]).output().unwrap();
        let err = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{}: should fail", name);
        assert_eq!(output.status.code(), Some(1), "{}: exit code 1, not a panic (101): {}", name, err);
        for n in needles {
            assert!(err.contains(n), "{}: message should mention '{}': {}", name, n, err);
        }
        assert!(!out.exists(), "{}: no output written", name);
        let leftovers: Vec<_> = std::fs::read_dir(&d).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().contains(".tmp")).collect();
        assert!(leftovers.is_empty(), "{}: temporary files left: {:?}", name, leftovers);
    }
    let (ok, err) = run(&["render", d.join("absent.xml").to_str().unwrap()]);
    assert!(!ok && err.contains("absent.xml"), "{}", err);
}

/// Absurd render parameters: a non-zero exit with a message saying what was expected, checked before
/// rendering where they can be, and no output file (nor a temporary one) left behind.
#[test]
fn absurd_render_parameters_fail_cleanly() {
    let d = tmpdir("absurd");
    let scene = write(&d, "floor.xml", FLOOR);
    let s = scene.to_str().unwrap();
    std::fs::create_dir(d.join("folder.exr")).unwrap();
    let out = d.join("out.exr");
    let o = out.to_str().unwrap();
    let json_in_proc = "/proc/covtrace-absurd.json";
    let (folder, nowhere, aov) = (d.join("folder.exr"), d.join("no/such/dir.exr"), d.join("aov"));
    let (folder, nowhere, aov) = (folder.to_str().unwrap(), nowhere.to_str().unwrap(), aov.to_str().unwrap());
    let cases: Vec<(Vec<&str>, i32, &[&str])> = vec![
        (vec!["--spp", "0"], 2, &["--spp must be at least 1"]),
        (vec!["--spp", "99999999999"], 2, &["--spp expects a positive integer"]),
        (vec!["--threads", "100000"], 2, &["--threads must be at most 1024"]),
        (vec!["--threads", "-2"], 2, &["--threads expects a thread count"]),
        (vec!["--time", "-1"], 2, &["--time must be a positive number of seconds"]),
        (vec!["--time", "NaN"], 2, &["--time must be a positive number of seconds, got NaN"]),
        (vec!["--time", "inf"], 2, &["--time must be a positive number of seconds, got inf"]),
        (vec!["--seed", "-1"], 2, &["--seed expects a non-negative integer"]),
        (vec!["-D", "w=0"], 1, &["floor.xml:8", "'width' must be in [1, 65536), got 0"]),
        (vec!["-D", "w=100000"], 1, &["floor.xml:8", "got 100000"]),
        (vec!["-D", "w=wide"], 1, &["floor.xml:8", "'wide'", "not an integer"]),
        // Unwritable outputs fail before the render (the temporary file cannot be created).
        (vec!["-o", "/proc/covtrace-absurd.exr"], 1, &["/proc/covtrace-absurd.exr: cannot write in /proc"]),
        (vec!["-o", folder], 1, &["folder.exr: is a folder"]),
        (vec!["-o", nowhere], 1, &["output folder", "does not exist"]),
        (vec!["--json", json_in_proc], 1, &["covtrace-absurd.json: cannot write in /proc"]),
        // Known only after rendering: the image lacks the adaptive integrator's channels; nothing is written.
        (vec!["--aov-png", aov, "--spp", "1"], 1, &["--aov-png", "'spp' channel"]),
    ];
    for (extra, code, needles) in cases {
        let mut args = vec!["render", s, "-o", o, "--quiet"];
        args.extend(&extra);
        let output = exe().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(code), "{:?}: exit {} expected: {}", extra, code, err);
        for n in needles {
            assert!(err.contains(n), "{:?}: message should say '{}': {}", extra, n, err);
        }
        assert!(!out.exists(), "{:?}: no image written", extra);
        let left: Vec<_> = std::fs::read_dir(&d).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect();
        assert_eq!(left.len(), 2, "{:?}: only the scene and the folder remain: {:?}", extra, left);
    }
    assert!(!Path::new(json_in_proc).exists());
    // Valid extremes: one thread per core, the largest seed, a huge spp bounded by a time budget.
    let (ok, err) = run(&["render", s, "-o", o, "--quiet", "--threads", "0", "--seed", "18446744073709551615", "--spp", "4294967295", "--time", "0.3"]);
    assert!(ok && out.exists(), "{}", err);
}

#[test]
fn info_reports_the_default_scene() {
    let out = exe().args(["info", repo().join("scenes/cornell-box.xml").to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("shapes       9"), "{}", text);
    assert!(text.contains("emitters     1"), "{}", text);
}

/// `covtrace covariance`: the buffer's EXR has the named channels, the pictures and the JSON stats are
/// written, and bad input fails with a message and no output file.
#[test]
fn covariance_buffer_exr_pictures_and_errors() {
    let d = tmpdir("covariance");
    let scene = write(&d, "floor.xml", FLOOR);
    let exr = d.join("cov.exr");
    let json = d.join("cov.json");
    let prefix = d.join("pic");
    let (ok, err) = run(&[
        "covariance",
        scene.to_str().unwrap(),
        "-o",
        exr.to_str().unwrap(),
        "--paths",
        "3",
        "--grid-res",
        "8",
        "--png-prefix",
        prefix.to_str().unwrap(),
        "--png-spp",
        "1",
        "--json",
        json.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(ok, "{}", err);
    let img = covtrace::film::image_io::read_image(&exr).unwrap();
    assert_eq!((img.width, img.height), (32, 24));
    for name in ["cov5.xx", "cov5.xt", "cov5.uv", "cov5.tt", "cov2.xx", "cov2.xy", "cov2.yy", "cov.luminance", "cov.paths"] {
        assert!(img.channel_index(name).is_some(), "channel {} missing from {:?}", name, img.channels);
    }
    assert_eq!(img.pixel(16, 12)[img.channel_index("cov.paths").unwrap()], 3.0);
    assert!(img.data.iter().all(|v| v.is_finite()));
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!((stats["paths_per_pixel"].as_u64(), stats["paths"].as_u64()), (Some(3), Some(32 * 24 * 3)));
    assert!(stats["trace_seconds"].as_f64().unwrap() > 0.0);
    for pic in ["pic_angular.png", "pic_filters.png"] {
        let p = covtrace::film::image_io::read_image(&d.join(pic)).unwrap();
        assert_eq!((p.width, p.height), (32, 24), "{}", pic);
    }
    let bad: Vec<(Vec<String>, &str)> = vec![
        (vec!["covariance".into(), scene.display().to_string()], "-o COV.exr"),
        (vec!["covariance".into(), d.join("missing.xml").display().to_string(), "-o".into(), d.join("m.exr").display().to_string()], "missing.xml"),
        (vec!["covariance".into(), scene.display().to_string(), "-o".into(), d.join("nofolder/x.exr").display().to_string()], "does not exist"),
        (vec!["covariance".into(), scene.display().to_string(), "-o".into(), d.join("g.exr").display().to_string(), "--grid".into(), "fine".into()], "normal, cone or none"),
        (vec!["covariance".into(), scene.display().to_string(), "-o".into(), d.join("p.exr").display().to_string(), "--paths".into(), "0".into()], "at least 1"),
    ];
    for (args, expect) in bad {
        let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        let (ok, err) = run(&a);
        assert!(!ok && err.contains(expect), "{:?}: {}", a, err);
    }
    for f in ["m.exr", "g.exr", "p.exr"] {
        assert!(!d.join(f).exists(), "{} written despite the error", f);
    }
}

/// Runs `covtrace probe` on the fig. 4.9 scene (moving checkerboard) at a small grid; returns stdout, the
/// JSON and the decoded PNG.
fn probe_fig49(d: &Path, tag: &str, defines: &[&str]) -> (String, serde_json::Value, covtrace::film::Image) {
    let scene = repo().join("scenes/fig4_9_moving_checkerboard.xml");
    let json = d.join(format!("{tag}.json"));
    let png = d.join(format!("{tag}.png"));
    let mut args: Vec<String> = ["probe", scene.to_str().unwrap(), "--pixel", "32,32", "--grid", "8,4,8,4,16", "--spp", "1"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for def in defines {
        if def.starts_with("--") || def.chars().all(|c| c.is_ascii_digit()) {
            args.push(def.to_string());
        } else {
            args.push("-D".into());
            args.push(def.to_string());
        }
    }
    args.extend(["--json".into(), json.to_str().unwrap().into(), "--png".into(), png.to_str().unwrap().into()]);
    let out = exe().args(&args).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let img = covtrace::film::image_io::read_image(&png).expect("the PNG decodes");
    (String::from_utf8_lossy(&out.stdout).to_string(), v, img)
}

fn matrix(v: &serde_json::Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()).collect()
}

/// The rows of the report's `measured` table.
fn report_measured(stdout: &str) -> Vec<Vec<f64>> {
    let lines: Vec<&str> = stdout.lines().collect();
    let start = lines.iter().position(|l| l.starts_with("measured")).expect("a measured table") + 1;
    lines[start..start + 5].iter().map(|l| l.split_whitespace().map(|x| x.parse::<f64>().unwrap()).collect()).collect()
}

/// Panel geometry of the PNG (docs/probe.md): five 160-pixel panels with 4-pixel gaps, (x,θ), (y,φ),
/// (x,y), (θ,φ), (x,t).
const PANEL: u32 = 160;
const GAP: u32 = 4;

#[test]
fn probe_json_and_png_outputs() {
    let d = tmpdir("probe");
    let (stdout, v, img) = probe_fig49(&d, "moving", &[]);
    assert_eq!(v["axes"], serde_json::json!(["x", "y", "theta", "phi", "t"]));
    // The prediction (64 covariance paths by default) and its whitened error against the measurement.
    let pred = matrix(&v["predicted"]);
    assert!(pred.len() == 5 && pred.iter().all(|r| r.len() == 5 && r.iter().all(|x| x.is_finite())), "{pred:?}");
    assert!(v["error"].as_f64().is_some_and(|e| e.is_finite() && e >= 0.0), "{}", v["error"]);
    assert!(stdout.contains("predicted (cycles"), "{stdout}");
    assert!(stdout.contains("relative Frobenius error (whitened"), "{stdout}");
    assert_eq!(v["grid"], serde_json::json!([8, 4, 8, 4, 16]));
    // Two independent runs of one sample per grid point.
    assert_eq!(v["samples"].as_u64(), Some(2 * 8 * 4 * 8 * 4 * 16));
    let half: Vec<f64> = v["half_extent"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    // Default extents: one pixel footprint (0.0125 on the receiver at distance 2) per step, whole shutter.
    assert!((half[0] - 4.0 * 0.0125).abs() < 1e-5 && (half[2] - 4.0 * 0.0125 / 2.0).abs() < 1e-5, "{half:?}");
    assert_eq!(half[4], 0.5);
    let m = matrix(&v["measured"]);
    assert_eq!(m.len(), 5);
    let table = report_measured(&stdout);
    for i in 0..5 {
        assert_eq!(m[i].len(), 5);
        for j in 0..5 {
            assert_eq!(m[i][j], m[j][i], "symmetric");
            // The report prints 4 decimals in scientific notation.
            assert!((table[i][j] - m[i][j]).abs() <= 1e-4 * m[i][j].abs() + 1e-300, "{i}{j}: {} vs {}", table[i][j], m[i][j]);
        }
    }
    // 16 time steps move the receiver one pixel each (8 would put the checks' frequency at the time
    // Nyquist, where the shear's sign is lost).
    assert!(m[0][4] < 0.0 && m[4][4] > 0.0, "the motion shears x against t: {:?}", m[4]);
    // The point light and the static camera make the estimate deterministic: no noise.
    assert_eq!(v["noise_floor"].as_f64(), Some(0.0));
    let ns = matrix(&v["noise_sigma"]);
    assert!(ns.len() == 5 && ns.iter().all(|r| r.len() == 5 && r.iter().all(|&x| x == 0.0)), "{ns:?}");

    assert_eq!((img.width, img.height), (5 * (PANEL + GAP) - GAP, PANEL));
    for p in 1..5 {
        for y in 0..PANEL {
            let g = img.pixel(p * (PANEL + GAP) - 1, y);
            assert!(g.iter().all(|&c| c == 0.0), "the gaps are black");
        }
    }
    let (stdout0, v0, img0) = probe_fig49(&d, "static", &["half_travel=0", "--paths", "0"]);
    assert!(matrix(&v0["measured"])[4].iter().all(|&x| x == 0.0));
    assert!(v0["predicted"].is_null() && v0["error"].is_null(), "--paths 0: no prediction");
    assert!(stdout0.contains("predicted: not available"), "{stdout0}");
    // The light field is constant along y and φ in both, so the (y,φ) panel (marginal, normalised to its
    // peak) is the window's in both; the (x,t) panel differs: separable in t for the static receiver,
    // sheared by the motion.
    let grey = |c: &[f32]| (c[0] - c[1]).abs() < 1e-3 && (c[1] - c[2]).abs() < 1e-3;
    let diff = |panel: u32, tol: f32| {
        let x0 = panel * (PANEL + GAP);
        let mut n = 0;
        for y in 0..PANEL {
            for x in x0..x0 + PANEL {
                let (a, b) = (img.pixel(x, y), img0.pixel(x, y));
                if grey(a) && grey(b) && (a[0] - b[0]).abs() > tol {
                    n += 1;
                }
            }
        }
        n
    };
    assert_eq!(diff(1, 0.02), 0, "the (y,φ) panels differ");
    assert!(diff(4, 0.1) > 1000, "the (x,t) panels do not differ: {}", diff(4, 0.1));
    // The measured (red) and predicted (green) ellipses: the decoded PNG holds sRGB codes (`srgb` set), so
    // the linear 0.1 of the ellipse colours reads as its 8-bit sRGB code.
    assert!(img.srgb);
    let low = covtrace::film::image_io::encode_srgb8(0.1) as f32 / 255.0;
    let is = |c: &[f32], rgb: [f32; 3]| c.iter().zip(rgb).all(|(&a, b)| (a - b).abs() < 1e-6);
    let count = |im: &covtrace::film::Image, rgb: [f32; 3]| {
        (0..im.height).flat_map(|y| (0..im.width).map(move |x| (x, y))).filter(|&(x, y)| is(im.pixel(x, y), rgb)).count()
    };
    let (red, green) = ([1.0, low, low], [low, 1.0, low]);
    assert!(count(&img, red) > 100, "measured ellipses: {} red pixels", count(&img, red));
    assert!(count(&img, green) > 100, "predicted ellipses: {} green pixels", count(&img, green));
    assert!(count(&img0, red) > 100 && count(&img0, green) == 0, "--paths 0 draws no prediction");
}

/// The floor scene with `covariance_adaptive` around a `direct` integrator.
fn adaptive_floor() -> String {
    FLOOR.replace(
        r#"<integrator type="direct"/>"#,
        r#"<integrator type="covariance_adaptive"><integer name="covariance_paths" value="2"/><string name="grid" value="none"/><integrator type="direct"/></integrator>"#,
    )
}

#[test]
fn adaptive_aov_pictures_phases_and_mean_spp() {
    let d = tmpdir("aovpng");
    let scene = write(&d, "floor.xml", &adaptive_floor());
    let exr = d.join("out.exr");
    let json = d.join("stats.json");
    let prefix = d.join("pic");
    let (ok, err) = run(&[
        "render",
        scene.to_str().unwrap(),
        "-o",
        exr.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
        "--aov-png",
        prefix.to_str().unwrap(),
    ]);
    assert!(ok, "{}", err);
    assert!(err.contains("log scale"), "the colour scale is printed: {}", err);
    for k in ["spp", "density", "filters"] {
        let p = d.join(format!("pic_{k}.png"));
        let img = covtrace::film::image_io::read_image(&p).unwrap_or_else(|e| panic!("{}: {}", p.display(), e));
        assert_eq!((img.width, img.height), (32, 24), "{k}");
    }
    assert!(std::fs::read_dir(&d).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().contains("tmp")), "no temporary files left");
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let phases = &stats["phases"];
    for k in ["grid", "covariance", "plan", "sampling", "reconstruction"] {
        assert!(phases[k].as_f64().is_some_and(|s| s >= 0.0), "phase {k} in {}", stats);
    }
    let out = covtrace::film::image_io::read_image(&exr).unwrap();
    let c = out.channel_index("spp").unwrap();
    let mean = (0..24).flat_map(|y| (0..32).map(move |x| (x, y))).map(|(x, y)| out.pixel(x, y)[c] as f64).sum::<f64>() / (32.0 * 24.0);
    assert!((stats["spp_mean"].as_f64().unwrap() - mean).abs() < 1e-9, "spp_mean {} is the mean of the spp AOV {}", stats["spp_mean"], mean);
    assert_eq!(stats["aov_pictures"]["density_log_scale"][0], 1.0);

    // A scene without the AOVs, and a prefix in a missing folder: clear errors, no pictures.
    let plain = write(&d, "plain.xml", FLOOR);
    let (ok, err) = run(&["render", plain.to_str().unwrap(), "-o", exr.to_str().unwrap(), "--aov-png", d.join("x").to_str().unwrap(), "--quiet"]);
    assert!(!ok && err.contains("--aov-png") && err.contains("covariance_adaptive"), "{}", err);
    assert!(!d.join("x_spp.png").exists());
    let missing = d.join("nope").join("pic");
    let (ok, err) = run(&["render", scene.to_str().unwrap(), "-o", exr.to_str().unwrap(), "--aov-png", missing.to_str().unwrap(), "--quiet"]);
    assert!(!ok && err.contains("does not exist") && err.contains("nope"), "{}", err);
}
