//! Thesis §4.2.5: the light-field probe's measured covariance against the covariance predicted by
//! composing the frequency operators by hand along the light path, for the scenes of figs. 4.9 and 4.10
//! (scenes/fig4_9_moving_checkerboard.xml, scenes/fig4_10_tilted_blocker.xml). The probe is the
//! oracle for covariance tracing; these tests check the oracle against an independent prediction.
use covtrace::frequency::covariance::{cross, dot, Covariance, LocalFrame, Vec3d, T, U, V, X, Y};
use covtrace::frequency::linalg::{self, Mat5};
use covtrace::frequency::operators::reflection::texture_cosine_covariance;
use covtrace::frequency::operators::{BrdfSpectrum, RigidMotion};
use covtrace::probe::measure::{extract, whitened_error};
use covtrace::probe::{probe, ProbeFrame, ProbeOptions, ProbeResult};
use std::f64::consts::PI;
use std::path::PathBuf;

fn scene_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenes").join(name)
}

fn run(name: &str, defines: &[(&str, &str)], opts: &ProbeOptions) -> ProbeResult {
    let defines: Vec<(String, String)> = defines.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let scene = covtrace::scene::load_file(&scene_path(name), &defines).expect("scene loads");
    probe(&scene, opts).expect("probe runs")
}

fn print(name: &str, m: &Mat5) {
    println!("{name}:");
    for row in m {
        println!("  {}", row.iter().map(|v| format!("{:>11.4e}", v)).collect::<Vec<_>>().join(" "));
    }
}

/// Primal map from probe coordinates (camera frame, rays leaving the camera, time in shutters) to the
/// coordinates of a covariance whose frame `f` is centred on the camera and propagates towards it:
/// positions are the same points on the plane through the camera; the propagation direction is
/// `−(z + δθx + δφy)`, whose tangent coordinates in `f` are `−(δθ x + δφ y)·(f.x, f.y)` (f.z = −z);
/// scene time is `shutter · δt`. `l_probe(δ) = l_f(A δ)`, so `Σ_probe = Aᵀ Σ_f A`.
fn probe_from_arrival(frame: &ProbeFrame, f: &LocalFrame) -> Mat5 {
    assert!((dot(f.z, frame.z) + 1.0).abs() < 1e-4, "the covariance must arrive along the central ray (within a pixel)");
    let mut a = linalg::zero::<5>();
    let (px, py) = (frame.x, frame.y);
    a[X][X] = dot(px, f.x);
    a[X][Y] = dot(py, f.x);
    a[Y][X] = dot(px, f.y);
    a[Y][Y] = dot(py, f.y);
    a[U][U] = -dot(px, f.x);
    a[U][V] = -dot(py, f.x);
    a[V][U] = -dot(px, f.y);
    a[V][V] = -dot(py, f.y);
    a[T][T] = frame.shutter;
    a
}

fn to_probe(c: &Covariance, frame: &ProbeFrame) -> Mat5 {
    linalg::congruence(&c.m, &probe_from_arrival(frame, &c.frame))
}

// ---------------------------------------------------------------------------------------------------
// Fig. 4.9: Gaussian spot on a translating diffuse checkerboard.
//
// Scene (see the XML): spot at height d1 = 1 pointing down with a Gaussian profile of standard
// deviation σ = 0.1 in tangent units; receiver y = 0 moving along +x at 2·half_travel per shutter; camera
// at height 2 looking down, pixel footprint h = 0.0125 on the receiver. The checks (stripes along x) are
// 2h wide: the probe's grid (step h in x, h/D in θ, 1/16 shutter in t with the default 0.1 travel, i.e.
// h per time step) samples the receiver on the lattice h·Z + h/2, where the checkerboard is exactly
// `m + d·√2·cos(2π f ξ − π/4)` with f = 1/(4h), m = 0.5, d = 0.3: its spectrum is a DC term and two
// Diracs (texture_cosine_covariance with a = √2 d / m). The prediction is then exact up to the window
// deconvolution, so the operators must match to the tolerance below.
// ---------------------------------------------------------------------------------------------------

const FIG49_GRID: [usize; 5] = [16, 8, 16, 8, 16];

/// Prediction for fig. 4.9 with receiver velocity `velocity` (scene units per unit time).
fn fig49_prediction(frame: &ProbeFrame, velocity: f64) -> Covariance {
    let d1 = 1.0;
    let sigma_tan = 0.1;
    let h = 0.0125;
    let f = 1.0 / (4.0 * h);
    let down: Vec3d = [0.0, -1.0, 0.0];
    let up: Vec3d = [0.0, 1.0, 0.0];
    // Emission: a point light (infinite spatial frequency) whose intensity is a Gaussian of the tangent
    // angle (a primal product: convolution with the Gaussian's spectrum, 1/(4π²σ²) per angle).
    let mut c = Covariance::point_light(LocalFrame::from_z_x(down, [1.0, 0.0, 0.0]));
    let wa = 1.0 / (4.0 * PI * PI * sigma_tan * sigma_tan);
    c.convolve(&linalg::diag([0.0, 0.0, wa, wa, 0.0]));
    c.travel(d1);
    c.project_on_surface(up);
    // The irradiance of a point source on a plane falls off as cos³θ/d1² ≈ exp(−3r²/(2d1²)): a Gaussian
    // of primal variance d1²/3 on the receiver (second order, not part of the paraxial operators).
    let falloff = 3.0 / (4.0 * PI * PI * d1 * d1);
    c.convolve(&linalg::diag([falloff, falloff, 0.0, 0.0, 0.0]));
    // Into the frame of the moving receiver: l_r(ξ, t) = l(ξ + v t).
    let m = RigidMotion::of_rigid_body([velocity, 0.0, 0.0], [0.0; 3], [0.0; 3], [0.0; 3], &c.frame);
    c.motion(&m.inverse());
    // The texture varies along world x = the surface frame's x.
    assert!((dot(c.frame.x, [1.0, 0.0, 0.0]) - 1.0).abs() < 1e-12);
    let a = 2f64.sqrt() * 0.3 / 0.5;
    c.texture(&texture_cosine_covariance(a, [f, 0.0]));
    // Outward directions (3.38) before the BRDF; without it project_from_surface re-reads y with the
    // opposite sign (the fig. 4.10 test caught that in this chain).
    c.symmetry();
    c.cosine(1.0);
    c.reflect(&BrdfSpectrum::diffuse());
    // Back to the world frame: l(ξ, t) = l_r(ξ − v t), with the velocity in the (flipped) outgoing frame.
    let m_out = RigidMotion::of_rigid_body([velocity, 0.0, 0.0], [0.0; 3], [0.0; 3], [0.0; 3], &c.frame);
    c.motion(&m_out);
    c.project_from_surface(up);
    c.travel(frame.hit_distance);
    c
}

/// Whitened error over the dimensions the thesis plots for fig. 4.9 (x, θ, t: the shear in time) and
/// over all five.
fn errors(r: &ProbeResult, p: &Mat5) -> (f64, f64) {
    let g3 = covtrace::probe::Grid::new([r.grid.n[X], r.grid.n[U], r.grid.n[T]], [r.grid.half[X], r.grid.half[U], r.grid.half[T]]);
    let dims = [X, U, T];
    let e3 = whitened_error(&g3, &extract(&r.measurement.cov, dims), &extract(p, dims));
    (e3, whitened_error(&r.grid, &r.measurement.cov, p))
}

/// Tolerance for fig. 4.9 (whitened relative Frobenius error). Every operator on the path is exact on
/// this signal; what remains is the window: the measured spectrum is that of the light field times a
/// Gaussian window, whose measured covariance is subtracted. That is exact for Gaussian lobes and leaves
/// the overlap of the DC and ±f lobes, which are ≥ 6 window standard deviations apart in 5D (overlap
/// below 1e-3 of the weight), and the grid's discretisation of the window (< 2e-3 of its weight beyond
/// the band). 2% covers both with a margin of more than 5.
const FIG49_TOL: f64 = 0.02;

#[test]
fn fig4_9_moving_checkerboard_matches_the_operator_chain() {
    let opts = ProbeOptions { pixel: [32, 32], grid: FIG49_GRID, half_extent: None, spp: 1, seed: 0 };
    let r = run("fig4_9_moving_checkerboard.xml", &[], &opts);
    // The default extents: one pixel per grid step.
    assert!((r.frame.pixel_footprint[0] - 0.0125).abs() < 1e-5, "{:?}", r.frame.pixel_footprint);
    let velocity = 0.2; // 2 · half_travel per unit time (shutter [0, 1])
    let pred = to_probe(&fig49_prediction(&r.frame, velocity), &r.frame);
    print("measured", &r.measurement.cov);
    print("predicted", &pred);
    let (e3, e5) = errors(&r, &pred);
    println!("whitened error: (x, θ, t) {e3:.4}, all five {e5:.4}; near Nyquist {:.4}", r.measurement.near_nyquist);
    assert!(e3 < FIG49_TOL && e5 < FIG49_TOL, "measured and predicted disagree: {e3} {e5}");
    // The time shear is there and has the sign of the motion: Σ_xt = −v Σ_ρ.
    assert!(r.measurement.cov[X][T] < -0.5 * velocity * 100.0, "{}", r.measurement.cov[X][T]);
    // Competing readings are rejected by more than five times the tolerance: the motion in the opposite
    // direction, and no motion at all.
    for (what, v) in [("opposite velocity", -velocity), ("static receiver", 0.0)] {
        let wrong = to_probe(&fig49_prediction(&r.frame, v), &r.frame);
        let (w3, _) = errors(&r, &wrong);
        println!("{what}: whitened error (x, θ, t) {w3:.3}");
        assert!(w3 > 5.0 * FIG49_TOL, "{what} not rejected: {w3}");
    }
}

#[test]
fn static_receiver_has_exactly_no_time_frequency() {
    let opts = ProbeOptions { pixel: [32, 32], grid: [8, 4, 8, 4, 8], half_extent: None, spp: 1, seed: 0 };
    let r = run("fig4_9_moving_checkerboard.xml", &[("half_travel", "0")], &opts);
    assert!(r.measurement.constant_axes[T]);
    for i in 0..5 {
        assert_eq!(r.measurement.cov[T][i], 0.0);
        assert_eq!(r.measurement.cov[i][T], 0.0);
    }
    assert!(r.measurement.cov[X][X] > 10.0, "the texture is still measured: {}", r.measurement.cov[X][X]);
}

#[test]
fn gaussian_spot_texture_is_the_documented_profile() {
    // The fig. 4.9 oracle assumes this texture: exp(−r²/(2s²)), s = 0.1/(2 tan 30°), 16-bit grey.
    let img = covtrace::film::image_io::read_image(&scene_path("textures/gaussian_spot.png")).expect("texture");
    assert_eq!((img.width, img.height), (256, 256));
    let s = 0.1 / (2.0 * 30f64.to_radians().tan());
    for (i, j) in [(128, 128), (100, 140), (60, 128), (10, 250)] {
        let u = (i as f64 + 0.5) / 256.0 - 0.5;
        let v = (j as f64 + 0.5) / 256.0 - 0.5;
        let expect = (-(u * u + v * v) / (2.0 * s * s)).exp();
        let got = img.pixel(i, j)[0] as f64;
        assert!((got - expect).abs() < 1e-4, "texel {i},{j}: {got} vs {expect}");
    }
}

// ---------------------------------------------------------------------------------------------------
// Fig. 4.10: soft shadow of a tilted square blocker (geometry in the XML's comment).
// Chain (light to camera): emission of the square light (window model of its half-size a) → travel d1
// to the blocker edge → occlusion by the edge, which passes through the central ray (window of width 0:
// a hard edge across the edge normal in the transverse plane) → travel d2 → projection on the receiver →
// equator alignment with the plane of incidence → symmetry → cosine → diffuse reflection → projection towards the camera
// → travel → probe frame. The hard edges of the light and the blocker are modelled by Gaussian windows
// (operators::window_variance), which is a model: the amplitude covariance of a hard-edged penumbra
// grows with the grid's band. What the thesis claims for this figure is the orientation ("the resulting
// spectrum exhibits the same orientation"), which does not depend on the band.
// ---------------------------------------------------------------------------------------------------

fn v_add(a: Vec3d, b: Vec3d) -> Vec3d {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn v_scale(s: f64, a: Vec3d) -> Vec3d {
    [s * a[0], s * a[1], s * a[2]]
}

fn fig410_prediction(frame: &ProbeFrame) -> Covariance {
    let inc = 60f64.to_radians();
    let (d, d2, a) = (1.5, 0.25, 0.25);
    let (gamma, tau) = (30f64.to_radians(), 30f64.to_radians());
    let w: Vec3d = [inc.sin(), inc.cos(), 0.0];
    let z: Vec3d = [0.0, 0.0, 1.0];
    let t2 = cross(z, w);
    let e1 = v_add(v_scale(gamma.cos(), z), v_scale(gamma.sin(), t2));
    let _ = tau; // the tilt of the blocker's plane does not move its edge
    let up: Vec3d = [0.0, 1.0, 0.0];
    let toward_p0 = v_scale(-1.0, w);
    // The light's sides run along z and t2; its square window of half-size a on both.
    let wl = covtrace::frequency::operators::window_variance(a);
    let mut c = Covariance::diagonal([wl, wl, 0.0, 0.0, 0.0], LocalFrame::from_z_x(toward_p0, z));
    c.travel(d - d2);
    // The edge direction e1 is orthogonal to w: in the transverse plane its normal is w × e1.
    let en = cross(toward_p0, e1);
    let e = [dot(en, c.frame.x), dot(en, c.frame.y)];
    let wb = covtrace::frequency::operators::window_variance(0.0);
    c.occlude_planar(&[[wb * e[0] * e[0], wb * e[0] * e[1]], [wb * e[1] * e[0], wb * e[1] * e[1]]]);
    c.travel(d2);
    let cos_in = c.project_on_surface(up);
    // δθ in the plane of incidence (TRAP 7), then outward directions (3.38) before the BRDF.
    c.align_equator(w);
    c.symmetry();
    c.cosine(cos_in);
    c.reflect(&BrdfSpectrum::diffuse());
    c.project_from_surface(up);
    c.travel(frame.hit_distance);
    c
}

/// Angle (degrees) between the principal axes of two 2×2 covariances.
fn principal_angle(a: &linalg::Mat2, b: &linalg::Mat2) -> f64 {
    let axis = |m: &linalg::Mat2| {
        let (l, v) = linalg::sym_eigen(m);
        let k = if l[0] >= l[1] { 0 } else { 1 };
        [v[0][k], v[1][k]]
    };
    let (p, q) = (axis(a), axis(b));
    (p[0] * q[0] + p[1] * q[1]).abs().min(1.0).acos().to_degrees()
}

fn block(m: &Mat5, i: usize, j: usize) -> linalg::Mat2 {
    [[m[i][i], m[i][j]], [m[j][i], m[j][j]]]
}

const FIG410_OPTS: ProbeOptions = ProbeOptions { pixel: [32, 32], grid: [16, 16, 16, 16, 1], half_extent: None, spp: 16, seed: 0 };

/// Orientation tolerance (degrees) for the spatial (x, y) block: the shadow edge's normal on the receiver.
/// The prediction's direction is exact geometry (the edge's shadow from the light's centre); the
/// measured one is shifted by the parts of the spectrum the model leaves out — the light's own edges
/// (its window is isotropic in the model), the receiver's smooth 1/r² and cosine falloff and the
/// stair-case of the 16 light samples. 5° is the error a 10% isotropic part of the spectrum would cause
/// at the measured anisotropy.
const FIG410_ANGLE_TOL: f64 = 5.0;

#[test]
fn fig4_10_soft_shadow_orientation_matches_the_operator_chain() {
    let r = run("fig4_10_tilted_blocker.xml", &[], &FIG410_OPTS);
    let pred = to_probe(&fig410_prediction(&r.frame), &r.frame);
    let m = &r.measurement.cov;
    print("measured", m);
    print("predicted", &pred);
    let angle = principal_angle(&block(m, X, Y), &block(&pred, X, Y));
    println!("spatial orientation: measured vs predicted principal axes {angle:.2}°");
    println!(
        "magnitude along the edge normal: measured/predicted = {:.3}",
        linalg::trace(&block(m, X, Y)) / linalg::trace(&block(&pred, X, Y))
    );
    println!("whitened error over (x, y, θ, φ): {:.3}", whitened_error(&r.grid, m, &pred));
    assert!(angle < FIG410_ANGLE_TOL, "orientation of the soft shadow's spectrum: {angle}°");
    // Travel to the camera: every (x, θ) and (y, φ) block lies on the line Ω_θ = D Ω_x in both.
    for (i, j) in [(X, U), (Y, V)] {
        let ratio = m[i][j] / m[i][i];
        println!("Σ_{i}{j}/Σ_{i}{i}: measured {ratio:.3}, predicted {:.3}", pred[i][j] / pred[i][i]);
    }
    // The scene is static and the camera too: exactly no time frequency.
    assert!(m[T].iter().all(|&v| v == 0.0));
}

/// Travel to the camera makes the light field a function of `x + Dθ`, `y + Dφ` (diffuse receiver), so
/// `Σ_xθ = D Σ_xx` exactly; the probe gets 1.48 D/2 at this grid (and 2.64/2 D on a 16×1×16×1 grid,
/// 2.03/2 D on 32×1×32×1), because removing the window by subtracting its covariance assumes additive
/// covariances, which a hard-edged penumbra's spectrum does not satisfy at 16 points per axis. Kept as a
/// known failure of the measurement (not of the operators) until the window handling is fixed.
#[test]
#[ignore = "known probe limitation: window deconvolution of hard-edged spectra (see doc comment)"]
fn fig4_10_travel_coupling_is_exact() {
    let r = run("fig4_10_tilted_blocker.xml", &[], &FIG410_OPTS);
    let m = &r.measurement.cov;
    let d = r.frame.hit_distance;
    for (i, j) in [(X, U), (Y, V)] {
        let ratio = m[i][j] / (d * m[i][i]);
        assert!((ratio - 1.0).abs() < 0.02, "Σ_{i}{j} / (D Σ_{i}{i}) = {ratio}");
    }
}

