//! Tests of covariance tracing. Oracles: the light-field probe (`crate::probe`, the measured
//! covariance of the rendered light field), exact camera geometry, and operator chains composed by
//! hand along analytically computed paths.
use super::*;
use crate::frequency::covariance::{dot, T, U, V, X, Y};
use crate::frequency::grid::NoOcclusion;
use crate::frequency::linalg;
use crate::probe::measure::whitened_error;
use crate::probe::{probe, ProbeOptions, ProbeResult};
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
    format!(
        r#"<scene version="3.0.0">
        <integrator type="direct"/>
        <sensor type="perspective">
            <float name="fov" value="20"/>
            <string name="fov_axis" value="x"/>
            <float name="shutter_open" value="0"/>
            <float name="shutter_close" value="1"/>
            <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
            <sampler type="independent"><integer name="sample_count" value="1"/></sampler>
            <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="64"/></film>
        </sensor>
        <shape type="sphere">
            <float name="radius" value="1"/>
            {placement}
            <bsdf type="phong">
                <float name="exponent" value="{exponent}"/>
                <rgb name="specular_reflectance" value="0.9"/>
                <rgb name="diffuse_reflectance" value="0"/>
            </bsdf>
        </shape>
        <shape type="rectangle">
            <transform name="to_world"><scale value="{light}"/><lookat origin="0, 3, 3" target="0, 0, 0" up="0, 1, 0"/></transform>
            <emitter type="area"><rgb name="radiance" value="200"/></emitter>
        </shape>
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
    let opts = ProbeOptions { pixel, grid, half_extent: None, spp, seed: 0, paths: 0 };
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

/// A flat mirror (conductor) in the plane y = 0 reflecting a small area light at (0, 2, −1) towards a
/// pinhole camera at (0, 2, 1) looking at the origin: one deterministic path (central ray, mirror is a
/// delta lobe so the only contribution is the emitter hit). Oracle: the same chain composed by hand
/// with the analytic geometry.
#[test]
fn mirror_chain_through_the_tracer_equals_the_operator_chain() {
    let xml = r#"<scene version="3.0.0">
        <integrator type="path"/>
        <sensor type="perspective">
            <float name="fov" value="30"/>
            <transform name="to_world"><lookat origin="0, 2, 1" target="0, 0, 0" up="0, 1, 0"/></transform>
            <film type="hdrfilm"><integer name="width" value="33"/><integer name="height" value="33"/></film>
        </sensor>
        <shape type="rectangle">
            <transform name="to_world"><scale value="4"/><rotate x="1" angle="-90"/></transform>
            <bsdf type="conductor"/>
        </shape>
        <shape type="rectangle">
            <transform name="to_world"><scale value="0.3"/><lookat origin="0, 2, -1" target="0, 0, 0" up="0, 1, 0"/></transform>
            <emitter type="area"><rgb name="radiance" value="10"/></emitter>
        </shape>
    </scene>"#;
    let scene = load(xml);
    let pixel = [16, 16];
    let opts = TracerOptions { max_depth: 4, rr_depth: 10, jitter: false };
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
    let mut c = emission::area_emission(&cov3, light, n_light, dir(light, o));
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
    let xml = r#"<scene version="3.0.0">
        <integrator type="path"/>
        <sensor type="thinlens">
            <float name="fov" value="40"/><string name="fov_axis" value="x"/>
            <float name="aperture_radius" value="0.1"/><float name="focus_distance" value="3"/>
            <transform name="to_world"><lookat origin="0, 0, 5" target="0, 0, 0" up="0, 1, 0"/></transform>
            <film type="hdrfilm"><integer name="width" value="64"/><integer name="height" value="64"/></film>
        </sensor>
        <shape type="rectangle"><bsdf type="diffuse"/></shape>
    </scene>"#;
    let scene = load(xml);
    // Pixel (31, 31)'s centre is half a pixel off the axis: the derivatives there differ from the axis's
    // by second order (< 1e-3 relative).
    let ss = sample_space_of(&scene, [31, 31]).expect("inside the film");
    let c = ss.c;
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
    assert!(sp.c.iter().all(|row| row[2] == 0.0 && row[3] == 0.0));
    assert!(image_covariance_of(&pin, [64, 0], &m) == [[0.0; 2]; 2], "outside the film");
}
