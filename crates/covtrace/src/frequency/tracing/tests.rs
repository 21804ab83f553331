//! Tests of covariance tracing. Oracles: the light-field probe (`crate::probe`, the measured
//! covariance of the rendered light field), exact camera geometry, and operator chains composed by
//! hand along analytically computed paths.
use super::*;
use crate::frequency::covariance::{dot, T, U, V, X, Y};
use crate::frequency::grid::NoOcclusion;
use crate::frequency::linalg;
use crate::probe::measure::whitened_error;
use crate::probe::{probe, ProbeOptions, ProbeResult};
use crate::testing::xml::{square_light, Camera};
use std::path::Path;

fn load(xml: &str) -> Scene {
    crate::scene::load_str(xml, Path::new("tracing_test.xml"), &[]).expect("test scene loads")
}

fn print(name: &str, m: &Mat5) {
    println!("{name}:");
    for row in m {
        println!("  {}", row.iter().map(|v| format!("{:>11.4e}", v)).collect::<Vec<_>>().join(" "));
    }
}

/// A glossy Phong sphere (radius 1 at the origin, exponent `exponent`) under a small square area light
/// of half-size `light` at (0, 3, 3) facing it, seen by a 64×64 pinhole camera at (0, 0, 4) (fov 20°).
/// `motion`: the sphere translates along x by ±`motion` over the shutter [0, 1].
fn phong_sphere_xml(exponent: f64, light: f64, motion: f64) -> String {
    let bsdf = format!(
        r#"<bsdf type="phong">
                <float name="exponent" value="{exponent}"/>
                <rgb name="specular_reflectance" value="0.9"/>
                <rgb name="diffuse_reflectance" value="0"/>
            </bsdf>"#
    );
    sphere_xml(&bsdf, light, motion)
}

/// [`phong_sphere_xml`]'s scene with any BSDF on the sphere.
fn sphere_xml(bsdf: &str, light: f64, motion: f64) -> String {
    let placement = if motion != 0.0 {
        format!(
            r#"<animation name="to_world">
                 <transform time="0"><translate x="{}"/></transform>
                 <transform time="1"><translate x="{}"/></transform>
               </animation>"#,
            -motion, motion
        )
    } else {
        String::new()
    };
    let camera = Camera::new(20, "0, 0, 4", "0, 0, 0", 64, 64).fov_x().shutter(0, 1).sampler("independent", 1);
    let lamp = square_light(light, "0, 3, 3", "0, 0, 0", 200);
    format!(
        r#"<scene version="3.0.0">
        <integrator type="direct"/>
        {camera}
        <shape type="sphere">
            <float name="radius" value="1"/>
            {placement}
            {bsdf}
        </shape>
        {lamp}
    </scene>"#
    )
}

/// The pixel of column 32 whose central ray, mirrored on the unit sphere, points closest to `light`.
fn highlight_pixel(scene: &Scene, light: Vec3d) -> [u32; 2] {
    let mut best = (f64::MAX, 0u32);
    for row in 0..64u32 {
        let r = scene.sensor.sample_ray(vec2(32.5, row as f32 + 0.5), vec2(0.5, 0.5), 0.5).ray;
        let (o, d) = (v3(r.o), v3(r.d));
        let b = dot(o, d);
        let disc = b * b - (dot(o, o) - 1.0);
        if disc <= 0.0 {
            continue;
        }
        let t = -b - disc.sqrt();
        let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
        let k = 2.0 * dot(d, p);
        let refl = [d[0] - k * p[0], d[1] - k * p[1], d[2] - k * p[2]];
        let to = dir(p, light);
        let miss = 1.0 - dot(refl, to);
        if miss < best.0 {
            best = (miss, row);
        }
    }
    [32, best.1]
}

fn probe_and_trace(scene: &Scene, pixel: [u32; 2], grid: [usize; 5], spp: u32) -> (ProbeResult, PixelCovariance) {
    let opts = ProbeOptions { pixel, grid, half_extent: None, spp, seed: 0, paths: 0, occlusion: None };
    let r = probe(scene, &opts).expect("probe runs");
    let t = trace_pixel(scene, &NoOcclusion, pixel, 256, 1, &TracerOptions { max_depth: 2, ..Default::default() });
    (r, t)
}

/// Tolerance (whitened relative Frobenius error) of the traced Phong highlight against the probe. The
/// operators on this path are measured to ≤ 2% each (projection 1.4%, curvature at incidence 1.7%,
/// Phong lobe 0.8%: about 4% together); the models that are not exact here are the square light's
/// window (a box replaced by the Gaussian of equal variance; the light subtends a fifth of the lobe's
/// spread, so its model error enters the angular variance at about (1/5)² = 4%) and the first-order
/// curvature over the probe's neighbourhood (16 pixels ≈ 0.26 sphere radii of surface). 10% covers these.
const PHONG_TOL: f64 = 0.10;

#[test]
fn phong_sphere_highlight_matches_the_probe() {
    let scene = load(&phong_sphere_xml(50.0, 0.05, 0.0));
    let pixel = highlight_pixel(&scene, [0.0, 3.0, 3.0]);
    let (r, t) = probe_and_trace(&scene, pixel, [16, 16, 16, 16, 1], 8);
    let pred = t.cov5.expect("the highlight carries light");
    print("measured", &r.measurement.cov);
    print("traced", &pred);
    let g4 = crate::probe::Grid::new([16, 16, 16, 16], [r.grid.half[0], r.grid.half[1], r.grid.half[2], r.grid.half[3]]);
    let dims = [X, Y, U, V];
    let e = whitened_error(&g4, &crate::probe::measure::extract(&r.measurement.cov, dims), &crate::probe::measure::extract(&pred, dims));
    println!("pixel {pixel:?}: whitened error {e:.4} ({} contributions)", t.contributions);
    assert!(e < PHONG_TOL, "traced and measured Phong highlight disagree: {e}");
    // Competing reading: the exponent's effect is real — a sphere of exponent 200 predicts a different
    // covariance, rejected by the measurement of the exponent-50 sphere.
    let sharp = load(&phong_sphere_xml(200.0, 0.05, 0.0));
    let t2 = trace_pixel(&sharp, &NoOcclusion, pixel, 256, 1, &TracerOptions { max_depth: 2, ..Default::default() });
    let wrong = t2.cov5.expect("light");
    let e2 = whitened_error(&g4, &crate::probe::measure::extract(&r.measurement.cov, dims), &crate::probe::measure::extract(&wrong, dims));
    println!("exponent 200 against the exponent-50 measurement: {e2:.4}");
    assert!(e2 > 5.0 * PHONG_TOL, "the exponent does not matter to the comparison: {e2}");
}

#[test]
fn translating_phong_sphere_matches_the_probe_in_time() {
    let scene = load(&phong_sphere_xml(50.0, 0.05, 0.02));
    let pixel = highlight_pixel(&scene, [0.0, 3.0, 3.0]);
    let (r, t) = probe_and_trace(&scene, pixel, [12, 12, 12, 12, 8], 4);
    let pred = t.cov5.expect("the highlight carries light");
    print("measured", &r.measurement.cov);
    print("traced", &pred);
    let e = whitened_error(&r.grid, &r.measurement.cov, &pred);
    println!("pixel {pixel:?}: whitened error {e:.4}");
    assert!(e < PHONG_TOL, "traced and measured moving highlight disagree: {e}");
    assert!(pred[T][T] > 0.0 && r.measurement.cov[T][T] > 0.0);
    // The x–t correlation has the measured sign.
    assert!(pred[X][T] * r.measurement.cov[X][T] > 0.0, "{} vs {}", pred[X][T], r.measurement.cov[X][T]);
}

#[test]
fn static_scene_has_exactly_no_time_frequency() {
    let scene = load(&phong_sphere_xml(50.0, 0.05, 0.0));
    let pixel = highlight_pixel(&scene, [0.0, 3.0, 3.0]);
    let t = trace_pixel(&scene, &NoOcclusion, pixel, 64, 3, &TracerOptions::default());
    let m = t.cov5.expect("light");
    for i in 0..5 {
        assert_eq!(m[T][i], 0.0);
        assert_eq!(m[i][T], 0.0);
    }
    assert!(m[X][X] > 0.0 && m[U][U] > 0.0);
    // Deterministic for a seed.
    let again = trace_pixel(&scene, &NoOcclusion, pixel, 64, 3, &TracerOptions::default());
    assert_eq!(t, again);
    // Nothing reaches a pixel that sees the black background.
    let empty = trace_pixel(&scene, &NoOcclusion, [0, 0], 16, 3, &TracerOptions::default());
    assert!(empty.cov5.is_none() && empty.contributions == 0 && empty.paths == 16);
}

/// A flat mirror (conductor, the 8×8 square at y = 0) reflecting an area light of half-size 0.3 at (0, 2, −1) towards
/// a 33×33 pinhole camera at (0, 2, 1) looking at the origin (fov 30°).
fn mirror_scene() -> Scene {
    let camera = Camera::new(30, "0, 2, 1", "0, 0, 0", 33, 33);
    let lamp = square_light(0.3, "0, 2, -1", "0, 0, 0", 10);
    load(&format!(
        r#"<scene version="3.0.0">
        <integrator type="path"/>
        {camera}
        <shape type="rectangle">
            <transform name="to_world"><scale value="4"/><rotate x="1" angle="-90"/></transform>
            <bsdf type="conductor"/>
        </shape>
        {lamp}
    </scene>"#
    ))
}

/// A flat mirror (conductor) in the plane y = 0 reflecting a small area light at (0, 2, −1) towards a
/// pinhole camera at (0, 2, 1) looking at the origin: one deterministic path (central ray, mirror is a
/// delta lobe so the only contribution is the emitter hit). Oracle: the same chain composed by hand
/// with the analytic geometry.
#[test]
fn mirror_chain_through_the_tracer_equals_the_operator_chain() {
    let scene = mirror_scene();
    let pixel = [16, 16];
    let opts = TracerOptions { max_depth: 4, rr_depth: 10, jitter: false, all_contributions: true, hide_emitters: false, diffuse_vertices: 0, texture_footprint: true, occlude_infinite: false, chains_per_path: 0.0, texture_free: false, connect_at_cap: false, share_camera_march: false, fuse_operators: false };
    let t = trace_pixel(&scene, &NoOcclusion, pixel, 1, 0, &opts);
    assert_eq!(t.contributions, 1);
    let got = t.cov5.expect("the light is seen in the mirror");
    // By hand: the central ray leaves (0, 2, 1) towards the origin, is mirrored to (0, 2, −1), the
    // light's centre. Light propagates light → origin → camera.
    let probe = crate::probe::probe_frame(&scene, pixel).unwrap();
    let light = [0.0, 2.0, -1.0];
    let cam = [0.0, 2.0, 1.0];
    let o = [0.0, 0.0, 0.0];
    let s5 = 5f64.sqrt();
    let n_light = [0.0, -2.0 / s5, 1.0 / s5];
    // Square of half-size 0.3: primal variance 0.3²/3 per side.
    let v = 0.09 / 3.0;
    let frame = LocalFrame::from_z(n_light);
    let mut cov3 = [[0.0; 3]; 3];
    for a in [frame.x, frame.y] {
        for i in 0..3 {
            for j in 0..3 {
                cov3[i][j] += v * a[i] * a[j];
            }
        }
    }
    let mut c = emission::area_emission(&cov3, light, n_light, dir(light, o), None, false);
    c.travel(s5);
    let cos_i = c.project_on_surface([0.0, 1.0, 0.0]);
    assert!((cos_i - 2.0 / s5).abs() < 1e-6);
    c.symmetry();
    c.project_from_surface(dir(o, cam));
    c.travel(s5);
    let want = camera::to_probe(&mut c, &probe);
    print("tracer", &got);
    print("by hand", &want);
    let err = linalg::frobenius(&linalg::sub(&got, &want)) / linalg::frobenius(&want);
    // The light's extent is estimated from 16×16 stratified area samples (the midpoint rule
    // under-estimates a side's variance by 1/16² = 0.39%, so Σ is 0.39% larger); f32 geometry adds ~1e-6.
    assert!(err < 5e-3, "relative error {err}");
}

#[test]
fn sample_space_is_the_cameras_geometry() {
    // Thin lens, 64×64, fov_x 40°, aperture 0.1, focus 3: at the central pixel a pixel step is 1/f_px in
    // tangent (f_px = 32 / tan 20°); a lens radius is R in position and R/F in angle (sign: opposite).
    let camera = Camera::new(40, "0, 0, 5", "0, 0, 0", 64, 64).fov_x().lens(0.1, 3);
    let xml = &format!(
        r#"<scene version="3.0.0">
        <integrator type="path"/>
        {camera}
        <shape type="rectangle"><bsdf type="diffuse"/></shape>
    </scene>"#
    );
    let scene = load(xml);
    // Pixel (31, 31)'s centre is half a pixel off the axis: the derivatives there differ from the axis's
    // by second order (< 1e-3 relative).
    let ss = sample_space_of(&scene, [31, 31]).expect("inside the film");
    let c = ss.matrix();
    let fpx = 32.0 / 20f64.to_radians().tan();
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    assert!(rel(c[U][0], 1.0 / fpx) < 1e-3, "{} vs {}", c[U][0], 1.0 / fpx);
    assert!(rel(-c[V][1], 1.0 / fpx) < 1e-3, "image y is down, probe y up: {}", c[V][1]);
    assert!(c[X][0].abs() < 1e-6 && c[U][1].abs() < 1e-6);
    assert!(rel(c[X][2].abs(), 0.1) < 1e-3 && rel(c[Y][3].abs(), 0.1) < 1e-3, "{:?}", c);
    assert!(rel(-c[U][2] / c[X][2], 1.0 / 3.0) < 1e-3, "a lens ray is aimed at the focus plane");
    // In focus: a point at the focus distance on the central ray has a light field l(δx + Fδθ) (a ray of
    // the probe at offset δx, tangent δθ passes the point's plane at δx + Fδθ); its lens frequency is 0.
    let f = 3.0;
    let big = 1e6;
    let mut m = linalg::zero::<5>();
    for (p, q) in [(X, U), (Y, V)] {
        m[p][p] = big;
        m[p][q] = big * f;
        m[q][p] = big * f;
        m[q][q] = big * f * f;
    }
    let s = ss.to_samples(&Covariance { m, frame: LocalFrame::from_z([0.0, 0.0, 1.0]) });
    assert!(s[2][2] < 1e-4 * s[0][0] && s[3][3] < 1e-4 * s[1][1], "lens {} vs pixel {}", s[2][2], s[0][0]);
    // Out of focus (at distance 1.5) the lens carries frequency, so integrating it lowers the image's.
    let mut m2 = linalg::zero::<5>();
    for (p, q) in [(X, U), (Y, V)] {
        m2[p][p] = big;
        m2[p][q] = big * 1.5;
        m2[q][p] = big * 1.5;
        m2[q][q] = big * 2.25;
    }
    let s2 = ss.to_samples(&Covariance { m: m2, frame: LocalFrame::from_z([0.0, 0.0, 1.0]) });
    assert!(s2[2][2] > 0.1 * s2[0][0]);
    let img_focus = image_covariance_of(&scene, [31, 31], &m);
    let img_blur = image_covariance_of(&scene, [31, 31], &m2);
    println!("image covariance in focus {img_focus:?}, out of focus {img_blur:?}");
    assert!(img_blur[0][0] < 1e-3 * img_focus[0][0]);
    // A pinhole: no lens columns, the image covariance is the sliced pixel block.
    let pin = load(&xml.replace("thinlens", "perspective").replace(
        r#"<float name="aperture_radius" value="0.1"/><float name="focus_distance" value="3"/>"#,
        "",
    ));
    let sp = sample_space_of(&pin, [31, 31]).unwrap();
    assert!(sp.matrix().iter().all(|row| row[2] == 0.0 && row[3] == 0.0));
    assert!(image_covariance_of(&pin, [64, 0], &m) == [[0.0; 2]; 2], "outside the film");
}

/// Oracle: `sample_space_of` and `image_covariance_of` (each builds the pixel's probe frame again). The sample
/// space the tracer keeps from its own probe frame is theirs bit for bit, and so are the buffer's image-space
/// covariances from it (thin lens, moving rotor, texture fork on); pixels without light keep none.
#[test]
fn the_tracers_sample_space_is_the_pixels() {
    use crate::frequency::buffer::{trace_scene, SceneBufferOptions};
    use crate::integrators::NoProgress;
    let scene = cropped_scene("fig5_11_helicopter.xml", [64, 48], [20, 14], [16, 12]);
    let tracer = TracerOptions { texture_free: true, ..TracerOptions::default() };
    let opts = SceneBufferOptions { paths: 4, seed: 3, threads: 1, tracer };
    let buf = trace_scene(&scene, &NoOcclusion, &opts, &NoProgress).unwrap();
    let same = |a: &Mat2, b: &Mat2, p: [u32; 2]| {
        let bits = |m: &Mat2| m.map(|r| r.map(f64::to_bits));
        assert_eq!(bits(a), bits(b), "pixel {p:?}: {a:?} vs {b:?}");
    };
    let (mut lit, mut forked) = (0, 0);
    for y in 0..buf.height {
        for x in 0..buf.width {
            let p = [buf.offset[0] + x, buf.offset[1] + y];
            let px = buf.at(x, y);
            let Some(m) = px.cov5() else {
                assert!(px.sample_space.is_none(), "pixel {p:?}: no light, no sample space");
                continue;
            };
            lit += 1;
            assert_eq!(px.sample_space, sample_space_of(&scene, p), "pixel {p:?}");
            same(&px.cov2, &image_covariance_of(&scene, p, &m), p);
            let f = px.cov5_texture_free().unwrap();
            forked += (f != m) as u32;
            same(&px.cov2_texture_free, &image_covariance_of(&scene, p, &f), p);
        }
    }
    assert!(lit > 150 && forked > 20, "{lit} lit pixels, {forked} with a texture fork");
}

#[test]
fn one_chain_per_path_estimates_the_same_mean_as_all_contributions() {
    let scene = load(&phong_sphere_xml(50.0, 0.05, 0.0));
    let pixel = highlight_pixel(&scene, [0.0, 3.0, 3.0]);
    let one = trace_pixel(&scene, &NoOcclusion, pixel, 256, 5, &TracerOptions::default());
    let all = trace_pixel(&scene, &NoOcclusion, pixel, 256, 5, &TracerOptions { all_contributions: true, ..Default::default() });
    assert!(all.contributions >= one.contributions, "{} vs {}", all.contributions, one.contributions);
    assert_eq!(one.weight, all.weight, "the same paths are traced");
    let (a, b) = (one.cov5.unwrap(), all.cov5.unwrap());
    let err = linalg::frobenius(&linalg::sub(&a, &b)) / linalg::frobenius(&b);
    // NEE and BSDF-sampled hits of the same small light carry nearly the same covariance here, so the
    // reservoir's extra variance is small: 2%.
    assert!(err < 0.02, "relative difference {err}");
}

/// Issue 5's speed target: 10 covariance paths per pixel against a 100 spp path-traced render of the same
/// pixels (single thread, Cornell box). Timing only; run with `--ignored --nocapture`.
#[test]
#[ignore = "timing"]
fn speed_against_the_path_tracer() {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cornell-box.xml");
    let scene = crate::scene::load_file(&path, &[("res".into(), "64".into())]).expect("cornell box");
    let integrator = scene.integrator.sampling().expect("path");
    let pixels: Vec<[u32; 2]> = (16..48).flat_map(|y| (16..48).map(move |x| [x, y])).collect();
    // The machine is shared: the fastest of 3 runs of each.
    let mut render = f64::MAX;
    let mut sum = 0.0f64;
    let mut cov = f64::MAX;
    let mut n = 0;
    let tracer = Tracer::new(&scene, &NoOcclusion, &TracerOptions { max_depth: 6, ..Default::default() });
    for _ in 0..3 {
        let start = std::time::Instant::now();
        let mut sampler = scene.sampler.clone();
        sampler.set_sample_count(100);
        let mut stats = RayStats::default();
        sum = 0.0;
        for &p in &pixels {
            for s in 0..100 {
                sampler.start_pixel_sample(p, s);
                let u = sampler.next_2d();
                let sray = scene.sensor.sample_ray(vec2(p[0] as f32 + u.x, p[1] as f32 + u.y), vec2(0.5, 0.5), 0.0);
                sum += integrator.li(&scene, &sray, &mut sampler, &mut stats, &mut []).luminance() as f64;
            }
        }
        render = render.min(start.elapsed().as_secs_f64());
        let start = std::time::Instant::now();
        n = 0;
        for &p in &pixels {
            n += tracer.trace_pixel(p, 10, 0).contributions;
        }
        cov = cov.min(start.elapsed().as_secs_f64());
    }
    println!("{} pixels: render 100 spp {render:.3} s (mean {:.3}), covariance 10 paths {cov:.3} s ({n} chains): {:.1}%", pixels.len(), sum / (100.0 * pixels.len() as f64), 100.0 * cov / render);
}

/// A Phong plane (y = 0, exponent 400) under a point light at (0, 1, −2), seen from (0, 1, 2): the
/// highlight at the centre pixel. Exercises the delta-emitter emission (point light: infinite spatial
/// frequency), a flat vertex at oblique incidence (63°) and the Phong lobe. Tolerance as PHONG_TOL, minus
/// the curvature and the light-window models, which are not on this path.
#[test]
fn phong_plane_under_a_point_light_matches_the_probe() {
    let camera = Camera::new(20, "0, 1, 2", "0, 0, 0", 64, 64).fov_x().sampler("independent", 1);
    let xml = &format!(
        r#"<scene version="3.0.0">
        <integrator type="direct"/>
        {camera}
        <shape type="rectangle">
            <transform name="to_world"><scale value="3"/><rotate x="1" angle="-90"/></transform>
            <bsdf type="phong">
                <float name="exponent" value="400"/>
                <rgb name="specular_reflectance" value="0.9"/>
                <rgb name="diffuse_reflectance" value="0"/>
            </bsdf>
        </shape>
        <emitter type="point"><point name="position" x="0" y="1" z="-2"/><rgb name="intensity" value="5"/></emitter>
    </scene>"#
    );
    let scene = load(xml);
    let (r, t) = probe_and_trace(&scene, [32, 32], [16, 16, 16, 16, 1], 4);
    let pred = t.cov5.expect("the highlight carries light");
    print("measured", &r.measurement.cov);
    print("traced", &pred);
    let g4 = crate::probe::Grid::new([16, 16, 16, 16], [r.grid.half[0], r.grid.half[1], r.grid.half[2], r.grid.half[3]]);
    let dims = [X, Y, U, V];
    let ex = crate::probe::measure::extract;
    let e = whitened_error(&g4, &ex(&r.measurement.cov, dims), &ex(&pred, dims));
    println!("whitened error {e:.4}, near Nyquist {:.4}", r.measurement.near_nyquist);
    assert!(e < PHONG_TOL, "traced and measured point-light highlight disagree: {e}");
}

/// A rough conductor (GGX, α = 0.1) sphere in the Phong sphere's scene. The GGX equivalent Gaussian is
/// matched at the lobe's peak (`BrdfSpectrum::ggx`): GGX's heavy tail concentrates the highlight's
/// spectrum at low frequency, so the traced angular variance must be at least the measured one
/// (conservative) and within a factor 2 of it.
#[test]
fn ggx_sphere_highlight_is_conservative_against_the_probe() {
    let bsdf = r#"<bsdf type="roughconductor"><float name="alpha" value="0.1"/><string name="distribution" value="ggx"/></bsdf>"#;
    let scene = load(&sphere_xml(bsdf, 0.05, 0.0));
    let pixel = highlight_pixel(&scene, [0.0, 3.0, 3.0]);
    let (r, t) = probe_and_trace(&scene, pixel, [16, 16, 16, 16, 1], 8);
    let pred = t.cov5.expect("the highlight carries light");
    print("measured", &r.measurement.cov);
    print("traced", &pred);
    let g4 = crate::probe::Grid::new([16, 16, 16, 16], [r.grid.half[0], r.grid.half[1], r.grid.half[2], r.grid.half[3]]);
    let dims = [X, Y, U, V];
    let ex = crate::probe::measure::extract;
    let e = whitened_error(&g4, &ex(&r.measurement.cov, dims), &ex(&pred, dims));
    println!("pixel {pixel:?}: whitened error {e:.4}");
    for i in [U, V] {
        let ratio = pred[i][i] / r.measurement.cov[i][i];
        println!("traced / measured Σ_{i}{i} = {ratio:.3}");
        assert!(ratio > 0.95 && ratio < 2.0, "axis {i}: {ratio}");
    }
}

/// An area light seen straight through a glass plate (dielectric, η = 1.5, thickness 0.2) tilted by 30°:
/// every transmitted path is the same specular chain (reflected paths see the black background). Oracle:
/// the chain composed by hand along the analytic path with Snell's law, light to camera: into the glass
/// at the back face (η 1 → 1.5), out at the front face (1.5 → 1).
#[test]
fn glass_plate_chain_through_the_tracer_equals_the_operator_chain() {
    let camera = Camera::new(30, "0, 0, 3", "0, 0, 0", 33, 33);
    let xml = &format!(
        r#"<scene version="3.0.0">
        <integrator type="path"/>
        {camera}
        <shape type="cube">
            <transform name="to_world"><scale x="1" y="1" z="0.1"/><rotate y="1" angle="30"/></transform>
            <bsdf type="dielectric"><float name="int_ior" value="1.5"/><float name="ext_ior" value="1"/></bsdf>
        </shape>
        <shape type="rectangle">
            <transform name="to_world"><scale value="0.3"/><translate z="-3"/></transform>
            <emitter type="area"><rgb name="radiance" value="10"/></emitter>
        </shape>
    </scene>"#
    );
    let scene = load(xml);
    let pixel = [16, 16];
    let opts = TracerOptions { max_depth: 6, rr_depth: 10, jitter: false, all_contributions: true, hide_emitters: false, diffuse_vertices: 0, texture_footprint: true, occlude_infinite: false, chains_per_path: 0.0, texture_free: false, connect_at_cap: false, share_camera_march: false, fuse_operators: false };
    let t = trace_pixel(&scene, &NoOcclusion, pixel, 64, 0, &opts);
    let got = t.cov5.expect("the light is seen through the plate");
    // Geometry: face normal n = R_y(30°) z, faces at n·p = ±0.1; the central ray runs along −z from (0,0,3).
    let (s30, c30) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
    let n = [s30, 0.0, c30];
    let cam = [0.0, 0.0, 3.0];
    let p1 = [0.0, 0.0, 0.1 / c30];
    let d0 = [0.0, 0.0, -1.0];
    // Refraction into the glass (camera side): d_t = d/η + (cos_i/η − cos_t) n, with n facing the ray.
    let eta = 1.5;
    let cos_i = c30;
    let cos_t = (1.0 - (1.0 - cos_i * cos_i) / (eta * eta)).sqrt();
    let dt = normalize([d0[0] / eta + (cos_i / eta - cos_t) * n[0], 0.0, d0[2] / eta + (cos_i / eta - cos_t) * n[2]]);
    let s = -0.2 / dot(dt, n);
    let p2 = [p1[0] + s * dt[0], p1[1] + s * dt[1], p1[2] + s * dt[2]];
    let p3 = [p2[0], p2[1], -3.0];
    // Light order: emission at p3 towards +z, travel, into the glass at p2, travel, out at p1, travel.
    let v = 0.09 / 3.0;
    let cov3 = [[v, 0.0, 0.0], [0.0, v, 0.0], [0.0, 0.0, 0.0]];
    let mut c = emission::area_emission(&cov3, p3, [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], None, false);
    c.travel(dist(p3, p2));
    let up = [-dt[0], -dt[1], -dt[2]];
    let ci = c.project_on_surface(n);
    assert!((ci - cos_i).abs() < 1e-6);
    c.align_equator(up);
    c.refract_specular(1.0, eta, cos_i, cos_t);
    c.project_from_surface(up);
    c.travel(dist(p2, p1));
    let ci2 = c.project_on_surface(n);
    assert!((ci2 - cos_t).abs() < 1e-6);
    c.align_equator([0.0, 0.0, 1.0]);
    c.refract_specular(eta, 1.0, cos_t, cos_i);
    c.project_from_surface([0.0, 0.0, 1.0]);
    c.travel(dist(p1, cam));
    let probe = crate::probe::probe_frame(&scene, pixel).unwrap();
    let want = camera::to_probe(&mut c, &probe);
    print("tracer", &got);
    print("by hand", &want);
    let err = linalg::frobenius(&linalg::sub(&got, &want)) / linalg::frobenius(&want);
    // As the mirror chain: 0.39% from the area-sampled extent of the light, plus f32 geometry.
    assert!(err < 5e-3, "relative error {err}");
    // Competing reading: the indices swapped at both faces is rejected.
    let mut w = emission::area_emission(&cov3, p3, [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], None, false);
    w.travel(dist(p3, p2));
    w.project_on_surface(n);
    w.align_equator(up);
    w.refract_specular(eta, 1.0, cos_i, cos_t);
    w.project_from_surface(up);
    w.travel(dist(p2, p1));
    w.project_on_surface(n);
    w.align_equator([0.0, 0.0, 1.0]);
    w.refract_specular(1.0, eta, cos_t, cos_i);
    w.project_from_surface([0.0, 0.0, 1.0]);
    w.travel(dist(p1, cam));
    let wrong = camera::to_probe(&mut w, &probe);
    let err_w = linalg::frobenius(&linalg::sub(&got, &wrong)) / linalg::frobenius(&wrong);
    println!("swapped indices: {err_w:.3}");
    assert!(err_w > 25e-3, "swapped indices not rejected: {err_w}");
}

#[test]
fn rigid_velocity_of_an_animated_transform() {
    // Rotation about z at 0.5 rad per unit time plus a translation of (1, 0, 0) per unit time; the point
    // (2, 0, 0) at t = 0.5: ω = (0, 0, 0.5), v = (1, 0, 0) + ω × (p − c) with c the moving origin (0.5, 0, 0).
    use crate::math::{AnimatedTransform, Transform};
    let keys = (0..=20)
        .map(|i| {
            let t = i as f64 / 20.0;
            let r = Transform::rotate([0.0, 0.0, 1.0], (0.5 * t).to_degrees()).unwrap();
            (t as f32, Transform::translate([t, 0.0, 0.0]).compose(&r))
        })
        .collect();
    let xf = AnimatedTransform::new(keys);
    let p = [2.0, 0.0, 0.0];
    let (v, w) = camera::rigid_velocity(&xf, p, 0.5).expect("moving");
    assert!((w[2] - 0.5).abs() < 1e-3 && w[0].abs() < 1e-6 && w[1].abs() < 1e-6, "{w:?}");
    let expect = [1.0, 0.5 * (2.0 - 0.5), 0.0];
    for k in 0..3 {
        assert!((v[k] - expect[k]).abs() < 2e-3, "{v:?} vs {expect:?}");
    }
    assert!(camera::rigid_velocity(&AnimatedTransform::fixed(Transform::IDENTITY), p, 0.5).is_none());
}

/// An occlusion field that reports one fixed occluder for the segments leaving `origin`.
#[derive(Debug)]
struct OneOccluder {
    origin: Vec3d,
    window: crate::frequency::grid::OcclusionWindow,
}

impl OcclusionField for OneOccluder {
    fn occlusion(&self, origin: Vec3d, _: Vec3d, _: f64, _: f64) -> Option<crate::frequency::grid::OcclusionWindow> {
        (dist(origin, self.origin) < 1e-3).then_some(self.window)
    }
}

#[test]
fn occlusion_windows_enter_at_the_segment_start_in_the_local_frame() {
    // The mirror scene of `mirror_chain_…`, with an occluder edge reported on the light's segment
    // (queried from the light's end, in the light's propagation direction).
    let scene = mirror_scene();
    let light = [0.0, 2.0, -1.0];
    let o = [0.0, 0.0, 0.0];
    let d = dir(light, o);
    // Edge normal orthogonal to the segment: world x.
    let window = crate::frequency::grid::OcclusionWindow {
        t_min: 0.5,
        t_max: 0.8,
        distance: 0.05,
        edge_normal: [1.0, 0.0, 0.0],
        t_nearest: 0.5,
        end_distances: [0.05, 0.05],
        velocity: [0.0; 3],
        end_velocities: [[0.0; 3]; 2],
    };
    let field = OneOccluder { origin: light, window };
    let opts = TracerOptions { max_depth: 4, rr_depth: 10, jitter: false, all_contributions: true, hide_emitters: false, diffuse_vertices: 0, texture_footprint: true, occlude_infinite: false, chains_per_path: 0.0, texture_free: false, connect_at_cap: false, share_camera_march: false, fuse_operators: false };
    let with = trace_pixel(&scene, &field, [16, 16], 1, 0, &opts).cov5.unwrap();
    let without = trace_pixel(&scene, &NoOcclusion, [16, 16], 1, 0, &opts).cov5.unwrap();
    // By hand, as the mirror chain plus the wedge at the light.
    let s5 = 5f64.sqrt();
    let n_light = [0.0, -2.0 / s5, 1.0 / s5];
    let v = 0.09 / 3.0;
    let frame = LocalFrame::from_z(n_light);
    let mut cov3 = [[0.0; 3]; 3];
    for a in [frame.x, frame.y] {
        for i in 0..3 {
            for j in 0..3 {
                cov3[i][j] += v * a[i] * a[j];
            }
        }
    }
    let mut c = emission::area_emission(&cov3, light, n_light, d, None, false);
    let e = [dot(window.edge_normal, c.frame.x), dot(window.edge_normal, c.frame.y)];
    assert!((e[0] * e[0] + e[1] * e[1] - 1.0).abs() < 1e-9, "the edge normal lies in the transverse plane");
    c.occlude_wedge(e, window.distance, window.t_min, window.t_max);
    c.travel(s5);
    c.project_on_surface([0.0, 1.0, 0.0]);
    c.symmetry();
    c.project_from_surface(dir(o, [0.0, 2.0, 1.0]));
    c.travel(s5);
    let probe = crate::probe::probe_frame(&scene, [16, 16]).unwrap();
    let want = camera::to_probe(&mut c, &probe);
    let err = linalg::frobenius(&linalg::sub(&with, &want)) / linalg::frobenius(&want);
    print("traced with the occluder", &with);
    print("by hand", &want);
    assert!(err < 5e-3, "relative error {err}");
    // The edge along world x adds frequency across it (probe x is world x here, up to sign).
    assert!(with[X][X] > 10.0 * without[X][X], "{} vs {}", with[X][X], without[X][X]);
}

/// A thesis scene of `scenes/` at `res` with a crop window, for the film-sample tests.
fn cropped_scene(file: &str, res: [u32; 2], offset: [u32; 2], size: [u32; 2]) -> Scene {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    let d = vec![("width".to_string(), res[0].to_string()), ("height".to_string(), res[1].to_string())];
    let mut scene = crate::scene::load_file(&dir.join(file), &d).expect("scene loads");
    scene.film.set_crop_window(offset, size).expect("crop window fits");
    scene
}

/// Oracle: the `path` integrator itself. Each exposed film sample is the sample index `i` of its pixel
/// as the renderer draws it, and its radiance is `Path::li` of that sample bit for bit (same random
/// numbers, same arithmetic), on a thin-lens scene (lens sampled) and a moving one (time sampled). With the
/// diffuse-vertex cap the kept paths go on past it and the buffer is the plain (capped) one bit for bit.
#[test]
fn film_samples_are_the_path_tracers_samples() {
    use crate::frequency::buffer::{trace_scene_with_samples, SceneBufferOptions};
    use crate::integrators::{path::Path as PathTracer, NoProgress, SamplingIntegrator};
    // With `ldsampler` the sequence depends on the sample count: kept samples must use the scene's.
    let cases = [
        ("fig5_6_dof_checkerboard.xml", 3u32, false, 0u32),
        ("fig5_7_moving_checkerboard.xml", 3, false, 0),
        ("fig5_6_dof_checkerboard.xml", 3, true, 0),
        ("cornell-box.xml", 6, false, 0),
        ("cornell-box.xml", 6, false, DEFAULT_DIFFUSE_VERTICES),
    ];
    for (file, depth, ld, cap) in cases {
        let mut scene = cropped_scene(file, [64, 48], [20, 14], [6, 5]);
        if ld {
            let seed = scene.sampler.seed();
            scene.sampler = crate::samplers::Sampler::new(crate::samplers::SamplerKind::LowDiscrepancy, 64);
            scene.sampler.set_seed(seed);
        }
        // Full paths in the plain buffer too (cap 0), or the cap in both.
        let tracer = TracerOptions { max_depth: depth, diffuse_vertices: cap, ..Default::default() };
        let opts = SceneBufferOptions { paths: 6, seed: 3, threads: 1, tracer };
        let (buf, samples) = trace_scene_with_samples(&scene, &NoOcclusion, &opts, &NoProgress).unwrap();
        assert_eq!(samples.len(), 30);
        // The plain buffer is the same computation (its sampler stratifies over the paths instead).
        if !ld {
            assert_eq!(crate::frequency::buffer::trace_scene(&scene, &NoOcclusion, &opts, &NoProgress).unwrap().pixels, buf.pixels);
        }
        let pt = PathTracer { max_depth: depth, rr_depth: 5, hide_emitters: false };
        let mut sampler = scene.sampler.clone();
        sampler.set_seed(scene.sampler.seed().wrapping_add(3));
        let (mut lit, mut lens_moved, mut past_cap) = (0, 0, 0);
        let mut albedos = std::collections::HashSet::new();
        for (i, px_samples) in samples.iter().enumerate() {
            let px = [20 + (i % 6) as u32, 14 + (i / 6) as u32];
            assert_eq!(px_samples.len(), 6);
            let mut luminance = 0.0f64;
            for (s, fs) in px_samples.iter().enumerate() {
                sampler.start_pixel_sample(px, s as u32);
                let u = sampler.next_2d();
                let pos = vec2(px[0] as f32 + u.x, px[1] as f32 + u.y);
                let time = scene.sensor.sample_time(sampler.next_1d());
                let u_lens = if scene.sensor.needs_aperture_sample() { sampler.next_2d() } else { vec2(0.5, 0.5) };
                assert_eq!((fs.film, fs.lens, fs.time), ([pos.x, pos.y], [u_lens.x, u_lens.y], time));
                let sray = scene.sensor.sample_ray(pos, u_lens, time);
                let (l, albedo) = pt.li_albedo(&scene, &sray, &mut sampler, &mut RayStats::default(), &mut []);
                let l = l * sray.weight;
                assert_eq!((fs.radiance.r, fs.radiance.g, fs.radiance.b), (l.r, l.g, l.b), "{file} pixel {px:?} sample {s}");
                assert_eq!(fs.albedo.to_array(), albedo.to_array(), "{file} pixel {px:?} sample {s}: demodulation albedo");
                albedos.insert(albedo.to_array().map(f32::to_bits));
                luminance += l.luminance() as f64;
                lit += (l.luminance() > 0.0) as u32;
                lens_moved += (u_lens.x != 0.5) as u32;
            }
            // The buffer's weight is the luminance the samples carried (up to f32 vs f64 summation); with the cap, that
            // of the light before it.
            let w = buf.pixels[i].weight;
            if cap == 0 {
                assert!((w - luminance).abs() <= 1e-5 * luminance.max(1e-3), "{file} pixel {px:?}: weight {w} vs {luminance}");
            } else {
                assert!(w <= luminance * (1.0 + 1e-5) + 1e-9, "{file} pixel {px:?}: weight {w} vs {luminance}");
                past_cap += (w < luminance * (1.0 - 1e-3)) as u32;
            }
        }
        // The box's crop window has a dark corner (133 of 180 lit).
        let most = if file.contains("cornell") { 120 } else { 150 };
        assert!(lit > most, "{file}: most samples carry light ({lit} of 180)");
        if file.contains("checkerboard") {
            assert!(albedos.len() >= 2, "{file}: the checkerboard's two albedos are seen ({albedos:?})");
        }
        if cap > 0 {
            assert!(past_cap >= 10, "{file}: light past the cap in {past_cap} of 30 pixels");
        }
        if file.contains("dof") {
            assert_eq!(lens_moved, 180, "the thin lens is sampled");
        }
    }
}

/// Oracle: an independent `path` render (the scene's own integrator, other seed, through the film). Per
/// pixel of a crop window, the mean of the exposed film samples minus the render's pixel differs from
/// 0 only by noise: z = d / sqrt(s² (1/n + 1/spp)) with s² the samples' variance. The mean of z² over
/// the window's pixels is ≈ 1 under the null (≈ 1.03 for s² estimated from 64 samples; its spread for
/// 192 pixels is ≈ 0.1, more for heavy tails): asserted below 1.5 (a half-pixel shift of the samples
/// gives z of 10–100 at every check edge). The window-wide mean of d is asserted within 4.0 standard
/// errors (99.99 % two-sided).
#[test]
fn film_samples_average_to_a_path_render() {
    use crate::frequency::buffer::{trace_scene_with_samples, SceneBufferOptions};
    use crate::integrators::{NoProgress, RenderOptions};
    let (n, spp) = (64u32, 64u32);
    for file in ["fig5_6_dof_checkerboard.xml", "fig5_7_moving_checkerboard.xml"] {
        let scene = cropped_scene(file, [64, 48], [16, 12], [16, 12]);
        let tracer = TracerOptions { max_depth: 3, ..Default::default() };
        let opts = SceneBufferOptions { paths: n, seed: 11, threads: 0, tracer };
        let (_, samples) = trace_scene_with_samples(&scene, &NoOcclusion, &opts, &NoProgress).unwrap();
        let render = scene.integrator.render(&scene, &RenderOptions { spp: Some(spp), seed: 12345, ..Default::default() }, &NoProgress).unwrap();
        let img = &render.image;
        assert_eq!((img.width, img.height), (16, 12));
        let (mut z2, mut count, mut dsum, mut dvar) = (0.0f64, 0u32, 0.0f64, 0.0f64);
        for y in 0..12u32 {
            for x in 0..16u32 {
                let s = &samples[(y * 16 + x) as usize];
                assert_eq!(s.len(), n as usize);
                for fs in s {
                    // Samples stay inside their pixel.
                    assert!(fs.film[0] >= (16 + x) as f32 && fs.film[0] < (17 + x) as f32);
                    assert!(fs.film[1] >= (12 + y) as f32 && fs.film[1] < (13 + y) as f32);
                }
                let v: Vec<f64> = s.iter().map(|fs| fs.radiance.g as f64).collect();
                let mean = v.iter().sum::<f64>() / n as f64;
                let var = v.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / (n - 1) as f64;
                let d = mean - img.pixel(x, y)[1] as f64;
                let vd = var * (1.0 / n as f64 + 1.0 / spp as f64);
                dsum += d;
                dvar += vd;
                if vd > 0.0 {
                    z2 += d * d / vd;
                    count += 1;
                } else {
                    assert!(d.abs() < 1e-6, "{file} ({x}, {y}): noiseless pixel differs by {d}");
                }
            }
        }
        let chi = z2 / count.max(1) as f64;
        let z = dsum / dvar.sqrt();
        println!("{file}: mean z² {chi:.3} over {count} pixels, window z {z:.2}");
        assert!(count > 150, "{file}: most pixels are noisy ({count})");
        assert!(chi < 1.5, "{file}: mean z² {chi}");
        assert!(z.abs() < 4.0, "{file}: window mean z {z}");
    }
}

/// A diffuse sphere on a diffuse floor under a small area light, seen from above at an angle: light
/// reaches most pixels both directly and after bounces between the sphere and the floor.
fn diffuse_room_xml() -> String {
    let camera = Camera::new(40, "0, 3, 4", "0, 0, 0", 32, 24).sampler("independent", 1);
    let lamp = square_light(0.3, "1, 2.5, 0", "0, 0, 0", 40);
    format!(
        r#"<scene version="3.0.0">
        <integrator type="path"/>
        {camera}
        <shape type="sphere">
            <float name="radius" value="0.8"/>
            <bsdf type="diffuse"><rgb name="reflectance" value="0.8"/></bsdf>
        </shape>
        <shape type="rectangle">
            <transform name="to_world"><scale value="4"/><rotate x="1" angle="-90"/><translate y="-0.8"/></transform>
            <bsdf type="diffuse"><rgb name="reflectance" value="0.7"/></bsdf>
        </shape>
        {lamp}
    </scene>"#
    )
}

/// A diffuse floor and back wall (a concave corner, so light bounces between them) under a small area
/// light in front of both and outside the view: every visible point sees the whole light.
fn diffuse_corner_xml() -> String {
    let camera = Camera::new(40, "0, 0.5, 4", "0, -0.5, -2", 32, 24).sampler("independent", 1);
    let lamp = square_light(0.3, "0, 1.5, 0.5", "0, -1, -2", 40);
    format!(
        r#"<scene version="3.0.0">
        <integrator type="path"/>
        {camera}
        <shape type="rectangle">
            <transform name="to_world"><scale value="4"/><rotate x="1" angle="-90"/><translate y="-1"/></transform>
            <bsdf type="diffuse"><rgb name="reflectance" value="0.7"/></bsdf>
        </shape>
        <shape type="rectangle">
            <transform name="to_world"><scale value="4"/><translate z="-2"/></transform>
            <bsdf type="diffuse"><rgb name="reflectance" value="0.8"/></bsdf>
        </shape>
        {lamp}
    </scene>"#
    )
}

/// Oracle: the direct-light path. With `diffuse_vertices: 1` on diffuse surfaces, a path that found
/// light at its first vertex ends after that vertex's emitter connection and its BSDF-sampled ray (the
/// MIS pair), which is what a `max_depth: 2` path traces with the same random numbers: where every first
/// vertex sees the light (the corner scene), the results are equal bit for bit. The full path differs
/// (the indirect light adds weight), so the cap does cut the paths.
#[test]
fn one_diffuse_vertex_is_the_direct_light_path() {
    let scene = load(&diffuse_corner_xml());
    let capped = TracerOptions { max_depth: 8, diffuse_vertices: 1, ..Default::default() };
    let direct = TracerOptions { max_depth: 2, diffuse_vertices: 0, ..Default::default() };
    let full = TracerOptions { max_depth: 8, diffuse_vertices: 0, ..Default::default() };
    let (mut lit, mut more) = (0, 0);
    for pixel in [[16, 12], [10, 14], [22, 9], [5, 20], [27, 18], [16, 4]] {
        let a = trace_pixel(&scene, &NoOcclusion, pixel, 64, 3, &capped);
        let b = trace_pixel(&scene, &NoOcclusion, pixel, 64, 3, &direct);
        assert_eq!(a, b, "pixel {pixel:?}");
        let f = trace_pixel(&scene, &NoOcclusion, pixel, 64, 3, &full);
        lit += (a.weight > 0.0) as u32;
        more += (f.weight > a.weight * 1.01) as u32;
    }
    assert_eq!(lit, 6, "every pixel sees direct light");
    assert!(more >= 5, "full paths add indirect light ({more} of 6)");
}

/// In the sphere's shadow on the floor (light only after bounces), a capped path goes on until it has
/// carried light: the pixel keeps chains (with the same paths as full ones up to that point).
#[test]
fn the_diffuse_vertex_cap_keeps_paths_that_found_no_light() {
    let scene = load(&diffuse_room_xml());
    let capped = TracerOptions { max_depth: 8, diffuse_vertices: 1, ..Default::default() };
    let direct = TracerOptions { max_depth: 2, diffuse_vertices: 0, ..Default::default() };
    // (7, 15): in the umbra (no direct light), lit after two or more bounces.
    let d = trace_pixel(&scene, &NoOcclusion, [7, 15], 64, 3, &direct);
    let c = trace_pixel(&scene, &NoOcclusion, [7, 15], 64, 3, &capped);
    assert_eq!(d.weight, 0.0, "the pixel gets no direct light");
    assert!(c.weight > 0.0 && c.cov5.is_some(), "capped paths still find the indirect light: {c:?}");
}

/// Paths kept as radiance samples are the path tracer's (full depth) whatever `diffuse_vertices` says, and their
/// covariance is the capped one: with the cap, `trace_pixel_with_samples` returns the full paths' samples and the
/// pixel of `trace_pixel` with the cap.
#[test]
fn kept_samples_go_on_past_the_diffuse_vertex_cap() {
    let scene = load(&diffuse_corner_xml());
    let capped = Tracer::new(&scene, &NoOcclusion, &TracerOptions { diffuse_vertices: 1, ..Default::default() });
    let full = Tracer::new(&scene, &NoOcclusion, &TracerOptions { diffuse_vertices: 0, ..Default::default() });
    for pixel in [[16, 12], [10, 14]] {
        let (mut sa, mut sb) = (Vec::new(), Vec::new());
        let a = capped.trace_pixel_with_samples(pixel, 16, 9, Some(&mut sa));
        let b = full.trace_pixel_with_samples(pixel, 16, 9, Some(&mut sb));
        assert_eq!(sa, sb, "pixel {pixel:?}: the samples are the full paths'");
        assert_eq!(a, capped.trace_pixel(pixel, 16, 9), "pixel {pixel:?}: the covariance is the capped one");
        // The cap drops light (the indirect light after the first diffuse vertex).
        assert!(a.weight < b.weight, "pixel {pixel:?}: {a:?} vs {b:?}");
    }
}

/// The default path cap against full paths, same seed, on a scene lit in good part by interreflection
/// (a sphere on a floor, its shadow lit only after two or more bounces): the image-space covariance
/// (what the adaptive renderer's density and filters follow) keeps its level, i.e. the mean over the
/// pixels of log(trace cov2 capped / trace cov2 full) is within ±5 % (measured −3.2 %: the dropped deep
/// light is of low frequency; a filter's width moves by half of it), and every pixel lit by full paths
/// stays lit. Oracle: the full paths (the path tracer's light transport). For scale,
/// the same statistic between two seeds of full paths is printed (and asserted larger: the cap's
/// change is below the buffer's own noise).
#[test]
fn default_path_cap_keeps_the_image_space_covariance() {
    use crate::frequency::buffer::{trace_scene, SceneBufferOptions};
    use crate::integrators::NoProgress;
    let scene = load(&diffuse_room_xml());
    let buffer = |diffuse_vertices: u32, seed: u64| {
        let tracer = TracerOptions { diffuse_vertices, ..Default::default() };
        trace_scene(&scene, &NoOcclusion, &SceneBufferOptions { paths: 16, seed, threads: 0, tracer }, &NoProgress).unwrap()
    };
    let full = buffer(0, 1);
    let stats = |b: &crate::frequency::buffer::CovarianceBuffer| log_trace_ratios(&full, b);
    let (mean, mean_abs, n, lost) = stats(&buffer(DEFAULT_DIFFUSE_VERTICES, 1));
    let (seed_mean, seed_abs, _, _) = stats(&buffer(0, 2));
    println!("default cap: mean log ratio {mean:+.4}, mean |log ratio| {mean_abs:.4} over {n} pixels, {lost} lost");
    println!("other seed:  mean log ratio {seed_mean:+.4}, mean |log ratio| {seed_abs:.4}");
    assert!(n > 500, "most pixels lit ({n})");
    assert_eq!(lost, 0);
    assert!(mean.abs() < 0.05, "mean log ratio {mean}");
    assert!(mean_abs < seed_abs, "per pixel the cap changes less than the seed: {mean_abs} vs {seed_abs}");
}

/// Over the pixels lit in both buffers: the mean and the mean absolute value of log(trace cov2 of `b` / trace cov2 of
/// `a`), their count, and the pixels lit in `a` only.
fn log_trace_ratios(a: &crate::frequency::buffer::CovarianceBuffer, b: &crate::frequency::buffer::CovarianceBuffer) -> (f64, f64, u32, u32) {
    let (mut sum, mut abs, mut n, mut lost) = (0.0f64, 0.0f64, 0u32, 0u32);
    for y in 0..a.height {
        for x in 0..a.width {
            let (p, q) = (a.cov2(x, y), b.cov2(x, y));
            let (tp, tq) = (p[0][0] + p[1][1], q[0][0] + q[1][1]);
            if tp > 0.0 && tq > 0.0 {
                let l = (tq / tp).ln();
                sum += l;
                abs += l.abs();
                n += 1;
            } else if tp > 0.0 {
                lost += 1;
            }
        }
    }
    (sum / n as f64, abs / n as f64, n, lost)
}

/// `connect_at_cap` against the unchanged tracer (same seed) on the sphere-and-floor scene at the default cap: the
/// image-space covariance keeps its level (mean over the pixels of log(trace cov2 ratio) within ±5 %) and per pixel
/// it changes less than between two seeds of the unchanged tracer (the buffer's own noise); no lit pixel is lost.
#[test]
fn connecting_at_the_cap_keeps_the_image_space_covariance() {
    use crate::frequency::buffer::{trace_scene, SceneBufferOptions};
    use crate::integrators::NoProgress;
    let scene = load(&diffuse_room_xml());
    let buffer = |connect_at_cap: bool, seed: u64| {
        let tracer = TracerOptions { connect_at_cap, ..Default::default() };
        trace_scene(&scene, &NoOcclusion, &SceneBufferOptions { paths: 16, seed, threads: 0, tracer }, &NoProgress).unwrap()
    };
    let base = buffer(false, 1);
    let (mean, mean_abs, n, lost) = log_trace_ratios(&base, &buffer(true, 1));
    let (seed_mean, seed_abs, _, _) = log_trace_ratios(&base, &buffer(false, 2));
    println!("connect at cap: mean log ratio {mean:+.4}, mean |log ratio| {mean_abs:.4} over {n} pixels, {lost} lost");
    println!("other seed:     mean log ratio {seed_mean:+.4}, mean |log ratio| {seed_abs:.4}");
    assert!(n > 500, "most pixels lit ({n})");
    assert_eq!(lost, 0);
    assert!(mean_abs > 0.0, "the option changes the paths");
    assert!(mean.abs() < 0.05, "mean log ratio {mean}");
    assert!(mean_abs < seed_abs, "per pixel the change is below the seed's: {mean_abs} vs {seed_abs}");
}

/// Oracle: the path tracer's direct light (`max_depth: 2`, emitter connection and BSDF ray with MIS). With one diffuse
/// vertex and `connect_at_cap`, a path that sees the light is its emitter connection alone (MIS weight 1), an unbiased
/// estimate of the same direct light: on the corner scene (every first vertex sees the light) the pixels' mean
/// luminance agrees with the oracle's within 4 standard errors (two-sided, 99.99 %; the error from 24 seeds of each).
#[test]
fn connecting_at_the_cap_keeps_the_direct_light_unbiased() {
    let scene = load(&diffuse_corner_xml());
    let cap = TracerOptions { max_depth: 8, diffuse_vertices: 1, connect_at_cap: true, ..Default::default() };
    let direct = TracerOptions { max_depth: 2, diffuse_vertices: 0, ..Default::default() };
    let seeds = 24u64;
    // Independent seeds for the two, so that the standard errors add.
    let mean_var = |opts: &TracerOptions, first: u64| {
        let w: Vec<f64> = (0..seeds)
            .map(|s| [[16, 12], [10, 14], [22, 9], [5, 20]].iter().map(|&p| trace_pixel(&scene, &NoOcclusion, p, 32, first + s, opts).weight).sum())
            .collect();
        let m = w.iter().sum::<f64>() / seeds as f64;
        (m, w.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / ((seeds - 1) * seeds) as f64)
    };
    let ((a, va), (b, vb)) = (mean_var(&cap, 100), mean_var(&direct, 500));
    let z = (a - b) / (va + vb).sqrt();
    println!("connect at cap {a:.5} ± {:.5}, direct light {b:.5} ± {:.5}, z {z:+.2}", va.sqrt(), vb.sqrt());
    assert!(a > 0.0 && z.abs() < 4.0, "z {z}");
    // Not the MIS pair: the paths differ.
    assert_ne!(trace_pixel(&scene, &NoOcclusion, [16, 12], 32, 100, &cap), trace_pixel(&scene, &NoOcclusion, [16, 12], 32, 100, &direct));
}

/// Kept radiance samples are the path tracer's: `connect_at_cap` changes neither them nor their pixel's covariance.
#[test]
fn connecting_at_the_cap_leaves_kept_samples_alone() {
    let scene = load(&diffuse_corner_xml());
    let on = Tracer::new(&scene, &NoOcclusion, &TracerOptions { connect_at_cap: true, ..Default::default() });
    let off = Tracer::new(&scene, &NoOcclusion, &TracerOptions::default());
    let (mut sa, mut sb) = (Vec::new(), Vec::new());
    let a = on.trace_pixel_with_samples([16, 12], 16, 9, Some(&mut sa));
    let b = off.trace_pixel_with_samples([16, 12], 16, 9, Some(&mut sb));
    assert_eq!((a, sa), (b, sb));
}

/// Sampling `n` chains without replacement (`TracerOptions::chains`): exactly `n` candidates (all if there are no
/// more), none twice, each with probability `min(1, w/τ)` over the uniform `u`, and the mean of its weight over `u`
/// (Horvitz–Thompson, `max(w, τ)` when carried) is its own weight `w`, so the weighted sums keep their expectations.
#[test]
fn sampled_chains_keep_the_expected_weights() {
    let cand = Candidate { emission: Emission::Environment { arrive: [0.0, 0.0, 1.0] }, k: 0, first: How::Null };
    let w = [0.5, 3.0, 0.01, 1.2, 0.0001, 2.29];
    let mut px = PixelCandidates::default();
    px.cands.extend(w.iter().map(|&w| (cand, w, 0)));
    for n in [1u32, 2, 4, 6, 9] {
        let tau = px.threshold(n);
        let q: Vec<f64> = w.iter().map(|&w| if tau == 0.0 { 1.0 } else { (w / tau).min(1.0) }).collect();
        assert!((q.iter().sum::<f64>() - (n as f64).min(6.0)).abs() < 1e-12, "n {n}: inclusion probabilities {q:?}");
        let steps = 10_000;
        let (mut freq, mut mean) = ([0.0f64; 6], [0.0f64; 6]);
        for s in 0..steps {
            let u = (s as f64 + 0.5) / steps as f64;
            let mut seen = [false; 6];
            for (i, wi) in px.sample(tau, u) {
                assert!(!seen[i], "n {n} u {u}: candidate {i} twice");
                seen[i] = true;
                freq[i] += 1.0 / steps as f64;
                mean[i] += wi / steps as f64;
            }
            assert_eq!(seen.iter().filter(|&&s| s).count(), n.min(6) as usize, "n {n} u {u}");
        }
        for i in 0..6 {
            assert!((freq[i] - q[i]).abs() < 2e-4, "n {n} candidate {i}: carried {} for {}", freq[i], q[i]);
            assert!((mean[i] - w[i]).abs() < 2e-4 * w[i].max(tau), "n {n} candidate {i}: mean weight {} for {}", mean[i], w[i]);
        }
    }
}

/// With at least as many chains as contributions every contribution is carried with its own weight: the mean is
/// `all_contributions`' of the same paths.
#[test]
fn as_many_chains_as_contributions_equal_all_contributions() {
    let scene = load(&phong_sphere_xml(50.0, 0.05, 0.0));
    let pixel = highlight_pixel(&scene, [0.0, 3.0, 3.0]);
    let many = trace_pixel(&scene, &NoOcclusion, pixel, 64, 5, &TracerOptions { chains_per_path: 100.0, ..Default::default() });
    let all = trace_pixel(&scene, &NoOcclusion, pixel, 64, 5, &TracerOptions { all_contributions: true, ..Default::default() });
    assert_eq!(many.weight, all.weight, "the same paths are traced");
    assert_eq!(many.contributions, all.contributions, "every contribution is carried once");
    let (a, b) = (many.cov5.unwrap(), all.cov5.unwrap());
    let err = linalg::frobenius(&linalg::sub(&a, &b)) / linalg::frobenius(&b);
    assert!(err < 1e-12, "relative difference {err}");
}

/// `DEFAULT_CHAINS_PER_PATH` sampled chains (4 for 10 paths) against one chain per path (`chains_per_path: 0`), on two thesis scenes:
/// per pixel lit in a converged buffer (64 paths, one chain each, its own seed), the relative Frobenius error of
/// cov2 over 3 seeds at 10 paths. Fewer chains add noise (bench/covariance/README.md, session 11: helicopter
/// 160×120 median 0.22 → 0.28, p95 1.61 → 1.44; mean log trace −0.34 → −0.56 against a 160-path buffer):
/// bounds, median ≤ 1.5× and p95 ≤ 1.5× the per-path buffer's, mean log trace ratio within 0.35 of it (a filter's
/// width moves by a quarter of that, density by half: covariance_adaptive's equal-time check is in the README).
#[test]
fn sampled_chains_keep_the_buffer_of_thesis_scenes() {
    use crate::frequency::buffer::{trace_scene, SceneBufferOptions};
    use crate::frequency::grid::{build_occlusion_grid, GridKind};
    use crate::integrators::NoProgress;
    for (file, res) in [("fig5_11_helicopter.xml", [64u32, 48]), ("fig5_9_snooker.xml", [96, 54])] {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
        let d = vec![("width".to_string(), res[0].to_string()), ("height".to_string(), res[1].to_string())];
        let scene = crate::scene::load_file(&dir.join(file), &d).expect("scene loads");
        let grid = build_occlusion_grid(&scene, GridKind::Normal, 64, 0).unwrap();
        let buffer = |chains_per_path: f64, paths: u32, seed: u64| {
            let tracer = TracerOptions { chains_per_path, ..Default::default() };
            trace_scene(&scene, &grid, &SceneBufferOptions { paths, seed, threads: 0, tracer }, &NoProgress).unwrap()
        };
        let reference = buffer(0.0, 64, 1000);
        let stats = |chains: f64| {
            let (mut errs, mut logs) = (vec![], vec![]);
            for seed in 1..=3 {
                let b = buffer(chains, 10, seed);
                for y in 0..b.height {
                    for x in 0..b.width {
                        let (r, c) = (reference.cov2(x, y), b.cov2(x, y));
                        let rn = linalg::frobenius(&r);
                        if rn > 0.0 && reference.at(x, y).weight > 0.0 {
                            errs.push(linalg::frobenius(&linalg::sub(&c, &r)) / rn);
                            let (tr, tc) = (r[0][0] + r[1][1], c[0][0] + c[1][1]);
                            if tc > 0.0 {
                                logs.push((tc / tr).ln());
                            }
                        }
                    }
                }
            }
            errs.sort_by(f64::total_cmp);
            let q = |p: f64| errs[((errs.len() - 1) as f64 * p) as usize];
            (q(0.5), q(0.95), logs.iter().sum::<f64>() / logs.len() as f64, errs.len())
        };
        let (m0, p0, l0, n) = stats(0.0);
        let (m, p, l, _) = stats(DEFAULT_CHAINS_PER_PATH);
        println!("{file}: {n} pixel samples; per path: median {m0:.3} p95 {p0:.3} mean log tr {l0:+.3}; {DEFAULT_CHAINS_PER_PATH} chains per path: median {m:.3} p95 {p:.3} mean log tr {l:+.3}");
        assert!(n > 1000, "{file}: lit pixels {n}");
        assert!(m <= 1.5 * m0, "{file}: median {m} vs {m0}");
        assert!(p <= 1.5 * p0, "{file}: p95 {p} vs {p0}");
        assert!((l - l0).abs() <= 0.35, "{file}: mean log trace ratio {l} vs {l0}");
    }
}

/// Oracle: the untextured scene. Along the pixel's central ray (no jitter) every path of a pixel meets the
/// checkerboard floor at the same point, so the texture only scales the paths' weights alike (one vertex: direct
/// light): the chains without the camera vertex's texture (eqs. 3.48–3.49 skipped, `TracerOptions::texture_free`)
/// are the chains of the same floor with a constant reflectance, to rounding. On the untextured floor the two
/// covariances are equal, and on the checkerboard the full one has the texture's spatial frequency on top.
#[test]
fn the_texture_free_covariance_is_the_untextured_floors_and_lower_in_frequency() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/fig5_6_dof_checkerboard.xml");
    let xml = std::fs::read_to_string(&file).expect("scene file");
    let (a, b) = (xml.find("<texture type=\"checkerboard\"").unwrap(), xml.find("</texture>").unwrap() + "</texture>".len());
    let plain_xml = format!("{}<rgb name=\"reflectance\" value=\"0.45\"/>{}", &xml[..a], &xml[b..]);
    let d = vec![("width".to_string(), "64".to_string()), ("height".to_string(), "48".to_string())];
    let checker = crate::scene::load_str(&xml, &file, &d).expect("scene loads");
    let plain = crate::scene::load_str(&plain_xml, &file, &d).expect("scene loads");
    let opts = TracerOptions { max_depth: 2, jitter: false, texture_free: true, ..Default::default() };
    let off = TracerOptions { texture_free: false, ..opts };
    let close = |x: &Mat5, y: &Mat5| {
        let scale = x.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        x.iter().flatten().zip(y.iter().flatten()).all(|(p, q)| (p - q).abs() <= 1e-9 * scale)
    };
    for px in [[32u32, 30u32], [10, 40], [50, 26], [20, 45]] {
        let t = trace_pixel(&checker, &NoOcclusion, px, 32, 1, &opts);
        let u = trace_pixel(&plain, &NoOcclusion, px, 32, 1, &opts);
        let (full, free, flat) = (t.cov5.expect("lit"), t.cov5_texture_free.expect("lit"), u.cov5.expect("lit"));
        print(&format!("{px:?} full"), &full);
        print(&format!("{px:?} texture-free"), &free);
        assert_eq!(u.cov5_texture_free, u.cov5, "{px:?}: no texture, no difference");
        assert!(close(&free, &flat), "{px:?}: the texture-free chain is the untextured floor's");
        let t_off = trace_pixel(&checker, &NoOcclusion, px, 32, 1, &off);
        assert_eq!((t_off.cov5, t_off.cov5_texture_free), (t.cov5, t.cov5), "{px:?}: off, the full covariance twice");
        let (ci, cf) = (image_covariance_of(&checker, px, &full), image_covariance_of(&checker, px, &free));
        println!("{px:?}: image-space trace full {:.4e}, texture-free {:.4e}", ci[0][0] + ci[1][1], cf[0][0] + cf[1][1]);
        assert!(full[X][X] + full[Y][Y] > 2.0 * (free[X][X] + free[Y][Y]), "{px:?}: the checks add spatial frequency");
        assert!(ci[0][0] + ci[1][1] > cf[0][0] + cf[1][1], "{px:?}: and image-space frequency");
    }
}

/// `share_camera_march` against the unchanged tracer (same seed) on the thesis scenes with their occlusion grid (64
/// voxels): each pixel's luminance is unchanged (only occlusion windows move), the image-space covariance keeps its level
/// (mean over the lit pixels of log(trace cov2 shared / unchanged) within ±5 %), per pixel it changes less than between
/// two seeds of the unchanged tracer (the buffer's own noise), and fewer pixels lose their cov2 (to 0: most of the
/// snooker's are 0, its defocused sky) than between the two seeds. Measured in the test's output.
#[test]
fn sharing_the_camera_march_keeps_the_buffer_of_thesis_scenes() {
    use crate::frequency::buffer::{trace_scene, SceneBufferOptions};
    use crate::frequency::grid::{build_occlusion_grid, GridKind};
    use crate::integrators::NoProgress;
    for (file, res) in [("fig5_11_helicopter.xml", [64u32, 48]), ("fig5_9_snooker.xml", [96, 54])] {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
        let d = vec![("width".to_string(), res[0].to_string()), ("height".to_string(), res[1].to_string())];
        let scene = crate::scene::load_file(&dir.join(file), &d).expect("scene loads");
        let grid = build_occlusion_grid(&scene, GridKind::Normal, 64, 0).unwrap();
        let buffer = |share_camera_march: bool, seed: u64| {
            let tracer = TracerOptions { share_camera_march, ..Default::default() };
            trace_scene(&scene, &grid, &SceneBufferOptions { paths: 10, seed, threads: 0, tracer }, &NoProgress).unwrap()
        };
        let base = buffer(false, 1);
        let shared = buffer(true, 1);
        for y in 0..base.height {
            for x in 0..base.width {
                assert_eq!(base.at(x, y).weight, shared.at(x, y).weight, "{file}: pixel ({x}, {y})'s luminance");
            }
        }
        let (mean, mean_abs, n, lost) = log_trace_ratios(&base, &shared);
        let (seed_mean, seed_abs, _, seed_lost) = log_trace_ratios(&base, &buffer(false, 2));
        println!("{file}: shared march: mean log ratio {mean:+.4}, mean |log ratio| {mean_abs:.4} over {n} pixels, {lost} lost");
        println!("{file}: other seed:   mean log ratio {seed_mean:+.4}, mean |log ratio| {seed_abs:.4}, {seed_lost} lost");
        assert!(n > 500, "{file}: most pixels lit ({n})");
        assert!(lost == 0 || lost < seed_lost, "{file}: {lost} pixels lost against the seed's {seed_lost}");
        assert!(mean_abs > 0.0, "{file}: the option changes windows");
        assert!(mean.abs() < 0.05, "{file}: mean log ratio {mean}");
        assert!(mean_abs < seed_abs, "{file}: per pixel the change is below the seed's: {mean_abs} vs {seed_abs}");
    }
}

/// `fuse_operators` against the unchanged tracer (same seed) on the thesis scenes with their occlusion grid (64 voxels):
/// each pixel's luminance is unchanged (only covariances' rounding moves), the image-space covariance keeps its level
/// (mean over the lit pixels of log(trace cov2 fused / unchanged) within ±0.5 %), per pixel it changes less than a
/// thousandth of the change between two seeds of the unchanged tracer (the buffer's own noise), and no pixel loses its
/// cov2 that the unchanged tracer lights. Measured (the test's output): mean |log ratio| 1.3e-7 (helicopter) and 5.4e-8
/// (snooker) against 0.63 and 0.56 between seeds (bench/covariance/README.md, session 18).
#[test]
fn fused_operators_keep_the_buffer_of_thesis_scenes() {
    use crate::frequency::buffer::{trace_scene, SceneBufferOptions};
    use crate::frequency::grid::{build_occlusion_grid, GridKind};
    use crate::integrators::NoProgress;
    for (file, res) in [("fig5_11_helicopter.xml", [64u32, 48]), ("fig5_9_snooker.xml", [96, 54])] {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
        let d = vec![("width".to_string(), res[0].to_string()), ("height".to_string(), res[1].to_string())];
        let scene = crate::scene::load_file(&dir.join(file), &d).expect("scene loads");
        let grid = build_occlusion_grid(&scene, GridKind::Normal, 64, 0).unwrap();
        let buffer = |fuse_operators: bool, seed: u64| {
            let tracer = TracerOptions { fuse_operators, ..Default::default() };
            trace_scene(&scene, &grid, &SceneBufferOptions { paths: 10, seed, threads: 0, tracer }, &NoProgress).unwrap()
        };
        let base = buffer(false, 1);
        let fused = buffer(true, 1);
        for y in 0..base.height {
            for x in 0..base.width {
                assert_eq!(base.at(x, y).weight, fused.at(x, y).weight, "{file}: pixel ({x}, {y})'s luminance");
            }
        }
        let (mean, mean_abs, n, lost) = log_trace_ratios(&base, &fused);
        let (seed_mean, seed_abs, _, seed_lost) = log_trace_ratios(&base, &buffer(false, 2));
        println!("{file}: fused operators: mean log ratio {mean:+.2e}, mean |log ratio| {mean_abs:.2e} over {n} pixels, {lost} lost");
        println!("{file}: other seed:      mean log ratio {seed_mean:+.4}, mean |log ratio| {seed_abs:.4}, {seed_lost} lost");
        assert!(n > 500, "{file}: most pixels lit ({n})");
        assert_eq!(lost, 0, "{file}: pixels lost");
        assert!(mean_abs > 0.0, "{file}: the option changes the rounding");
        assert!(mean.abs() < 0.005, "{file}: mean log ratio {mean}");
        assert!(mean_abs < 1e-3 * seed_abs, "{file}: per pixel the change is below a thousandth of the seed's: {mean_abs} vs {seed_abs}");
    }
}
