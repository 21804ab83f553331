//! The `covariance_adaptive` integrator end to end: its density and filter AOVs on the thesis's scenes
//! (`scenes/fig5_*.xml`, integrator swapped) respond as figs. 5.6–5.8 describe; a constant-radiance scene
//! reconstructs exactly; the estimate converges to a path-traced reference as the budget grows.
//! Crop windows and few covariance paths keep each render small (debug build).
use covtrace::film::Image;
use covtrace::integrators::{NoProgress, RenderOptions};
use covtrace::testing::xml::Camera;
use covtrace::scene::Scene;
use std::path::{Path, PathBuf};

fn scene_path(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes").join(file)
}

/// `xml` with its first `<integrator type="path">…</integrator>` nested in a `covariance_adaptive` with
/// the given parameter elements.
fn adaptive_xml(xml: &str, params: &str) -> String {
    let open = xml.find(r#"<integrator type="path""#).expect("a path integrator");
    let close = open + xml[open..].find("</integrator>").expect("closed") + "</integrator>".len();
    format!("{}<integrator type=\"covariance_adaptive\">{}{}</integrator>{}", &xml[..open], params, &xml[open..close], &xml[close..])
}

fn load(file: &str, res: [u32; 2], defines: &[(&str, &str)], params: &str) -> Scene {
    let path = scene_path(file);
    let xml = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {}", path.display(), e));
    let mut d: Vec<(String, String)> = vec![("width".into(), res[0].to_string()), ("height".into(), res[1].to_string())];
    d.extend(defines.iter().map(|(k, v)| (k.to_string(), v.to_string())));
    covtrace::scene::load_str(&adaptive_xml(&xml, params), &path, &d).unwrap_or_else(|e| panic!("{}: {}", file, e))
}

/// Renders the `size`² window centred on `centre` with one radiance sample per pixel (the AOVs are the
/// prediction, whatever the samples).
fn window(mut scene: Scene, centre: [u32; 2], size: u32, spp: Option<u32>) -> Image {
    scene.film.set_crop_window([centre[0] - size / 2, centre[1] - size / 2], [size, size]).unwrap();
    let opts = RenderOptions { spp, seed: 1, ..Default::default() };
    scene.integrator.render(&scene, &opts, &NoProgress).unwrap().image
}

/// Mean over the window of a channel.
fn mean(img: &Image, name: &str) -> f64 {
    let c = img.channel_index(name).unwrap_or_else(|| panic!("no channel {name}"));
    let mut s = 0.0;
    for y in 0..img.height {
        for x in 0..img.width {
            s += img.pixel(x, y)[c] as f64;
        }
    }
    s / (img.width * img.height) as f64
}

/// Mean filter spectrum covariance (cycles² per pixel²; larger = smaller filter).
fn filter(img: &Image) -> [[f64; 2]; 2] {
    let xy = mean(img, "filter.xy");
    [[mean(img, "filter.xx"), xy], [xy, mean(img, "filter.yy")]]
}

fn tr(m: &[[f64; 2]; 2]) -> f64 {
    m[0][0] + m[1][1]
}

const FAST: &str = r#"<integer name="covariance_paths" value="16"/><string name="grid" value="none"/>"#;

/// Fig. 5.6: with the large lens the out-of-focus rows near the camera get wider filters; the row in
/// focus keeps its filters (within 25%, the Monte Carlo spread of 64 pixels × 16 paths through different
/// lens points is a few percent) and its density. The out-of-focus density does not drop: eq. 5.6 counts
/// samples over pixel × lens, and a larger lens sweeps more of the checkerboard across the aperture, so
/// the lens axes carry more frequency (the image after lens integration carries less: wider filters).
#[test]
fn fig5_6_larger_lens_widens_out_of_focus_filters_only() {
    let file = "fig5_6_dof_checkerboard.xml";
    let run = |ap: &str, c: [u32; 2]| window(load(file, [160, 120], &[("aperture", ap)], FAST), c, 8, Some(1));
    let (ns, nl) = (run("0.02", [80, 105]), run("0.15", [80, 105]));
    let (fs, fl) = (run("0.02", [80, 60]), run("0.15", [80, 60]));
    let d = |i: &Image| mean(i, "density");
    println!("near: density {} -> {}, filter {:?} -> {:?}", d(&ns), d(&nl), filter(&ns), filter(&nl));
    println!("focus: density {} -> {}, filter {:?} -> {:?}", d(&fs), d(&fl), filter(&fs), filter(&fl));
    assert!(tr(&filter(&nl)) < 0.5 * tr(&filter(&ns)), "out of focus, the large lens widens the filters");
    assert!(d(&nl) >= d(&ns), "out of focus, the lens integral needs at least as many samples");
    assert!((tr(&filter(&fl)) / tr(&filter(&fs)) - 1.0).abs() < 0.25, "in focus the filters stay");
    assert!((d(&fl) / d(&fs) - 1.0).abs() < 0.25, "in focus the density stays");
}

/// Fig. 5.7: the checkerboard moving along the image's y has filters stretched along y (its spectrum's
/// yy much smaller than its xx) compared with the static wall behind it.
#[test]
fn fig5_7_motion_along_y_stretches_filters_along_y() {
    let file = "fig5_7_moving_checkerboard.xml";
    let board = filter(&window(load(file, [128, 128], &[], FAST), [64, 64], 8, Some(1)));
    let wall = filter(&window(load(file, [128, 128], &[], FAST), [10, 10], 8, Some(1)));
    println!("board {:?}\nwall {:?}", board, wall);
    assert!(board[1][1] / board[0][0] < 0.5 * wall[1][1] / wall[0][0], "board {:?}, wall {:?}", board, wall);
}

/// Fig. 5.8: a higher Phong exponent gives smaller filters (larger filter spectrum) on the spheres'
/// highlights, sphere after sphere (exponents 10, 50, 250, 2000).
#[test]
fn fig5_8_higher_phong_exponent_gives_smaller_filters() {
    let file = "fig5_8_phong_spheres.xml";
    let spheres = [[24, 38], [72, 38], [120, 38], [168, 38]];
    let f: Vec<f64> = spheres.iter().map(|&c| tr(&filter(&window(load(file, [192, 96], &[], FAST), c, 8, Some(1))))).collect();
    println!("filter spectrum trace for exponents 10, 50, 250, 2000: {:?}", f);
    for k in 0..3 {
        assert!(f[k + 1] > f[k], "exponent rises from sphere {} to {} but the filters do not shrink: {:?}", k, k + 1, f);
    }
}

/// A constant-radiance scene (inside a uniform `constant` emitter; a camera facing an area light that
/// fills its view) reconstructs exactly: eq. 5.8 is a normalised average of equal values, and the linear fit's plane
/// through equal values is flat.
#[test]
fn constant_radiance_reconstructs_exactly() {
    let scenes = [
        r#"<emitter type="constant"><rgb name="radiance" value="0.3, 0.6, 1.2"/></emitter>"#,
        r#"<shape type="rectangle"><transform name="to_world"><rotate y="1" angle="180"/><scale value="10"/><translate z="3"/></transform>
               <emitter type="area"><rgb name="radiance" value="0.3, 0.6, 1.2"/></emitter></shape>"#,
    ];
    for (extra, fit) in scenes.iter().flat_map(|e| ["constant", "linear"].map(|f| (e, f))) {
        let xml = format!(
            r#"<scene version="3.0.0">
                <integrator type="covariance_adaptive"><integer name="covariance_paths" value="4"/><integer name="min_spp" value="2"/><string name="gather_fit" value="{fit}"/>
                    <integrator type="path"/></integrator>
                <sensor type="thinlens"><float name="fov" value="40"/><float name="aperture_radius" value="0.1"/><float name="focus_distance" value="2"/>
                    <sampler type="independent"><integer name="sample_count" value="4"/></sampler>
                    <film type="hdrfilm"><integer name="width" value="20"/><integer name="height" value="14"/></film>
                </sensor>
                {extra}
            </scene>"#
        );
        let s = covtrace::scene::load_str(&xml, Path::new("constant.xml"), &[]).unwrap();
        let img = s.integrator.render(&s, &RenderOptions::default(), &NoProgress).unwrap().image;
        for y in 0..14 {
            for x in 0..20 {
                let p = img.pixel(x, y);
                for (c, v) in [0.3f32, 0.6, 1.2].iter().enumerate() {
                    assert!((p[c] - v).abs() <= 4.0 * f32::EPSILON * v, "{fit} fit, pixel ({x}, {y}) channel {c}: {} vs {v}", p[c]);
                }
            }
        }
    }
}

/// Two Phong spheres under a square light seen through a thin lens (the left one out of focus), direct
/// lighting only so that the reference is cheap.
fn converge_scene() -> String {
    let camera = Camera::new(40, "0, 0.5, 5", "0, 0.5, 0", 32, 24).fov_x().lens(0.05, 5).sampler("independent", "$spp");
    format!(
        r#"<scene version="3.0.0">
    <default name="spp" value="4"/>
    <integrator type="path"><integer name="max_depth" value="2"/></integrator>
    {camera}
    <shape type="sphere">
        <point name="center" x="0.7" y="0.5" z="0"/><float name="radius" value="0.5"/>
        <bsdf type="phong"><float name="exponent" value="80"/><rgb name="diffuse_reflectance" value="0.4, 0.2, 0.1"/><rgb name="specular_reflectance" value="0.4"/></bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="-0.6" y="0.5" z="2.5"/><float name="radius" value="0.35"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.5, 0.3"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.5"/><rotate x="1" angle="90"/><translate y="3" z="3.5"/></transform>
        <emitter type="area"><rgb name="radiance" value="20"/></emitter>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="0.2"/></emitter>
</scene>"#
    )
}

fn rel_mse(a: &Image, r: &Image) -> f64 {
    let mut s = 0.0;
    for y in 0..r.height {
        for x in 0..r.width {
            for c in 0..3 {
                let (v, t) = (a.pixel(x, y)[c] as f64, r.pixel(x, y)[c] as f64);
                s += (v - t) * (v - t) / (t * t + 1e-2);
            }
        }
    }
    s / (3 * r.width * r.height) as f64
}

/// The estimate converges to the path-traced reference (1024 spp) as `min_spp` rises 2 → 8 → 32 (2
/// covariance paths, not kept as radiance samples: min_spp is the budget): each step lowers the relative
/// MSE, and 32 reaches less than a third of 2's (measured when written: 0.070, 0.0098, 0.0039). Confidence: the relative MSE averages 768 × 3 pixel terms, so at a fixed budget its
/// relative spread is about √(2/768) ≈ 5% for Gaussian pixel errors (estimated, not measured; heavier
/// tails widen it); the required factors are met by 7× and 2.5× per step, beyond 3σ even at four times
/// that spread (chance failure < 0.2%).
#[test]
fn estimate_converges_to_the_reference_as_the_budget_grows() {
    let xml = &converge_scene();
    let reference = {
        let s = covtrace::scene::load_str(xml, Path::new("converge.xml"), &[("spp".into(), "1024".into())]).unwrap();
        s.integrator.render(&s, &RenderOptions { seed: 11, ..Default::default() }, &NoProgress).unwrap().image
    };
    let errs: Vec<f64> = [2, 8, 32]
        .iter()
        .map(|&n| {
            let params = format!(r#"<integer name="covariance_paths" value="2"/><integer name="min_spp" value="{n}"/><integer name="max_spp" value="{}"/>"#, 4 * n);
            let s = covtrace::scene::load_str(&adaptive_xml(xml, &params), Path::new("converge.xml"), &[]).unwrap();
            let img = s.integrator.render(&s, &RenderOptions { seed: 1, ..Default::default() }, &NoProgress).unwrap().image;
            rel_mse(&img, &reference)
        })
        .collect();
    println!("relative MSE for min_spp 2, 8, 32: {:?}", errs);
    assert!(errs[1] < errs[0] && errs[2] < errs[1], "{:?}", errs);
    assert!(errs[2] < errs[0] / 3.0, "{:?}", errs);
}

/// `reuse_covariance_paths` (off by default, biased) keeps the covariance paths as each pixel's first
/// radiance samples: with 6 paths and a fixed count of 2, every pixel then holds 6 samples, otherwise 2.
#[test]
fn covariance_paths_are_radiance_samples_only_when_asked() {
    let samples = |reuse: &str| {
        let params = format!(r#"<integer name="covariance_paths" value="6"/><integer name="min_spp" value="2"/><integer name="max_spp" value="2"/>{reuse}"#);
        let s = covtrace::scene::load_str(&adaptive_xml(&converge_scene(), &params), Path::new("converge.xml"), &[]).unwrap();
        s.integrator.render(&s, &RenderOptions { seed: 1, ..Default::default() }, &NoProgress).unwrap()
    };
    let pixels = 32 * 24;
    let default = samples("");
    assert_eq!((default.samples, default.spp), (2 * pixels, 2));
    let reused = samples(r#"<boolean name="reuse_covariance_paths" value="true"/>"#);
    assert_eq!((reused.samples + reused.rejected, reused.spp), (6 * pixels, 6));
}

#[test]
fn a_gather_every_outside_its_range_is_a_clear_error() {
    let path = scene_path("fig5_11_helicopter.xml");
    let xml = std::fs::read_to_string(&path).unwrap();
    let d = vec![("width".to_string(), "32".to_string()), ("height".to_string(), "24".to_string())];
    for bad in ["0.5", "2000"] {
        let e = covtrace::scene::load_str(&adaptive_xml(&xml, &format!(r#"<float name="gather_every" value="{bad}"/>"#)), &path, &d).unwrap_err();
        assert!(e.to_string().contains("gather_every must be in [1, 1000]"), "{e}");
    }
    covtrace::scene::load_str(&adaptive_xml(&xml, r#"<float name="gather_every" value="20"/>"#), &path, &d).expect("20 is accepted");
}

/// `spp_map` fixes every pixel's count: the render takes exactly the map's counts (the `spp` AOV, the total), from a
/// one-channel map of the film's size (whole and cut to a crop window) and from a render's own EXR (its `spp` channel);
/// a missing file, a wrong size, a count that is not a whole number ≥ 1 and `--time` are clear errors.
#[test]
fn an_spp_map_is_taken_exactly() {
    let dir = std::env::temp_dir().join(format!("covtrace_spp_map_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (w, h) = (32u32, 24u32);
    let count = |x: u32, y: u32| 1 + (7 * x + 3 * y + x * y) % 13;
    let write = |name: &str, w: u32, h: u32, f: &dyn Fn(u32, u32) -> f32| {
        let mut img = Image::new(w, h, vec!["Y".into()]);
        for y in 0..h {
            for x in 0..w {
                img.pixel_mut(x, y)[0] = f(x, y);
            }
        }
        let p = dir.join(name);
        covtrace::film::image_io::write_image(&p, &img).unwrap();
        p
    };
    let scene = |map: &Path| {
        let params = format!(r#"<integer name="covariance_paths" value="2"/><string name="spp_map" value="{}"/>"#, map.display());
        covtrace::scene::load_str(&adaptive_xml(&converge_scene(), &params), Path::new("converge.xml"), &[])
    };
    let spp_of = |img: &Image| -> Vec<u32> {
        let c = img.channel_index("spp").unwrap();
        (0..img.height).flat_map(|y| (0..img.width).map(move |x| (x, y))).map(|(x, y)| img.pixel(x, y)[c] as u32).collect()
    };
    let good = write("good.exr", w, h, &|x, y| count(x, y) as f32);
    let s = scene(&good).unwrap();
    let res = s.integrator.render(&s, &RenderOptions { seed: 3, ..Default::default() }, &NoProgress).unwrap();
    let expect: Vec<u32> = (0..h).flat_map(|y| (0..w).map(move |x| count(x, y))).collect();
    assert_eq!(spp_of(&res.image), expect);
    assert_eq!(res.samples + res.rejected, expect.iter().map(|&n| n as u64).sum::<u64>());
    // The render's own EXR as the map: its `spp` channel.
    let own = dir.join("own.exr");
    covtrace::film::image_io::write_image(&own, &res.image).unwrap();
    let s2 = scene(&own).unwrap();
    assert_eq!(spp_of(&s2.integrator.render(&s2, &RenderOptions { seed: 4, ..Default::default() }, &NoProgress).unwrap().image), expect);
    // A crop window takes its part of a full-film map.
    let mut s = scene(&good).unwrap();
    s.film.set_crop_window([5, 7], [10, 6]).unwrap();
    let crop = spp_of(&s.integrator.render(&s, &RenderOptions { seed: 3, ..Default::default() }, &NoProgress).unwrap().image);
    assert_eq!(crop, (7..13).flat_map(|y| (5..15).map(move |x| count(x, y))).collect::<Vec<_>>());
    let err = |s: covtrace::Result<Scene>| match s {
        Err(e) => e.to_string(),
        Ok(s) => s.integrator.render(&s, &RenderOptions::default(), &NoProgress).unwrap_err().to_string(),
    };
    let e = err(scene(&dir.join("missing.exr")));
    assert!(e.contains("missing.exr") && e.contains("not found"), "{e}");
    let e = err(scene(&write("small.exr", 16, 12, &|_, _| 4.0)));
    assert!(e.contains("small.exr' is 16x12; expected the film's 32x24"), "{e}");
    for (name, v) in [("zero.exr", 0.0f32), ("half.exr", 2.5), ("nan.exr", f32::NAN)] {
        let e = err(scene(&write(name, w, h, &|x, y| if (x, y) == (3, 2) { v } else { 1.0 })));
        assert!(e.contains(name) && e.contains("pixel (3, 2)") && e.contains("whole numbers"), "{e}");
    }
    let s = scene(&good).unwrap();
    let e = s.integrator.render(&s, &RenderOptions { time_budget: Some(1.0), ..Default::default() }, &NoProgress).unwrap_err().to_string();
    assert!(e.contains("spp_map fixes every pixel's count"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_factor_exponent_outside_its_range_is_a_clear_error() {
    let path = scene_path("fig5_11_helicopter.xml");
    let xml = std::fs::read_to_string(&path).unwrap();
    let d = vec![("width".to_string(), "32".to_string()), ("height".to_string(), "24".to_string())];
    for bad in ["-0.6", "0.95", "1"] {
        let e = covtrace::scene::load_str(&adaptive_xml(&xml, &format!(r#"<float name="factor_exponent" value="{bad}"/>"#)), &path, &d).unwrap_err();
        assert!(e.to_string().contains("factor_exponent must be in [-0.5, 0.9]"), "{e}");
    }
    covtrace::scene::load_str(&adaptive_xml(&xml, r#"<float name="factor_exponent" value="0.5"/>"#), &path, &d).expect("0.5 is accepted");
}
