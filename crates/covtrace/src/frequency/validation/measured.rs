//! Every operator checked against a numerically measured spectrum: the light field is built in the
//! primal domain, the operator is applied *numerically in the primal* (resampling `l(A r)` at the grid
//! points, exact ray geometry where the operator comes from geometry, direct numerical convolution for
//! BRDF blur, numerical integration for slicing), and the measured output covariance is compared with the
//! operator applied to the *measured input* covariance.
//!
//! Error metric: [`whitened_error`] (relative Frobenius error after whitening by the prediction's
//! standard deviations). Tolerances:
//! * `EXACT` = 1%: operators that are exact for the test signal (linear maps, Gaussian products and
//!   windows). The grids resolve the signal to 2e-3 of its energy at the border of the band and of the
//!   domain (checked by `measure`), which bounds the measurement error well below 1%.
//! * Model operators (first-order approximations of the thesis) state their own tolerance, derived from
//!   the neglected term, next to the assertion.
//!
//! Each test also checks that the competing reading (opposite sign, thesis formula as printed, no
//! operator) is rejected by a margin, so the test can fail.
use super::spectrum::{embed, extract, gaussian, measure, whitened_error, Grid};
use crate::frequency::covariance::{normalize, Covariance, LocalFrame, T, U, V, X, Y};
use crate::frequency::image_space::{self, GaussianFilter};
use crate::frequency::linalg::{self, Mat, Mat2};
use crate::frequency::operators::brdf_spectra::BrdfSpectrum;
use crate::frequency::operators::curvature::curvature_after_symmetry;
use crate::frequency::operators::lens::{lens_matrix_as_printed, thin_lens_matrix};
use crate::frequency::operators::motion::RigidMotion;
use crate::frequency::operators::occlusion::HalfPlane;
use std::f64::consts::PI;

const EXACT: f64 = 0.01;

fn frame() -> LocalFrame {
    LocalFrame::from_z([0.0, 0.0, 1.0])
}

fn cov<const D: usize>(m: &Mat<D>, dims: [usize; D]) -> Covariance {
    Covariance::from_matrix(embed(m, dims), frame())
}

fn inv<const D: usize>(m: &Mat<D>) -> Mat<D> {
    linalg::inverse(m).expect("test covariance is invertible")
}

/// Asserts the prediction within `tol` and each rival prediction at least `margin × tol` away.
fn check<const D: usize>(name: &str, g: &Grid<D>, meas: &Mat<D>, pred: &Mat<D>, tol: f64, rivals: &[(&str, Mat<D>)]) {
    let e = whitened_error(g, meas, pred);
    println!("{name}: whitened error {e:.2e} (tolerance {tol:.0e})\n  measured  {meas:?}\n  predicted {pred:?}");
    assert!(e < tol, "{name}: error {e} ≥ {tol}\n measured {meas:?}\n predicted {pred:?}");
    for (rn, r) in rivals {
        let er = whitened_error(g, meas, r);
        println!("  rival {rn}: error {er:.2e}");
        assert!(er > 5.0 * tol, "{name}: rival '{rn}' is not rejected (error {er})");
    }
}

#[test]
fn travel_matches_measured_shear() {
    // Measures the spectrum of l(x − dθ, θ) (eq. 3.23) for a correlated Gaussian light field in (x, θ).
    let g = Grid::new([64, 64], [1.0, 0.5]);
    let ci = inv(&[[0.01, 0.002], [0.002, 0.005]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let d = 1.5;
    let m_in = measure(&g, &g.sample(l));
    let m_out = measure(&g, &g.sample(|p| l(&[p[0] - d * p[1], p[1]])));
    let mut c = cov(&m_in, [X, U]);
    c.travel(d);
    let mut wrong = cov(&m_in, [X, U]);
    wrong.travel(-d);
    let mut spectral_side = cov(&m_in, [X, U]);
    // Applying the primal matrix on the other side (A Σ Aᵀ) is the TRAP 1 mistake.
    let mut a = linalg::identity::<5>();
    a[X][U] = -d;
    spectral_side.m = linalg::mul(&linalg::mul(&a, &spectral_side.m), &linalg::transpose(&a));
    check(
        "travel",
        &g,
        &m_out,
        &extract(&c.m, [X, U]),
        EXACT,
        &[("travel(−d)", extract(&wrong.m, [X, U])), ("A Σ Aᵀ", extract(&spectral_side.m, [X, U]))],
    );
}

#[test]
fn rotation_symmetry_and_travel_match_measured_4d() {
    // 4D (x, y, θ, φ), 16 samples per axis. Rotation: the same world-fixed light field sampled in the
    // frame rotated by α (old coordinates = R_α new ones). Symmetry: l(−x, y, −θ, φ) (3.38).
    // 24 samples per axis resolve Gaussians with axis ratio up to ≈ 2 (domain ±4.5σ_max, band ±3.5σ_f).
    let g = Grid::new([24, 24, 24, 24], [0.65, 0.65, 0.65, 0.65]);
    let c4 = [
        [0.016, 0.003, 0.002, 0.000],
        [0.003, 0.013, 0.000, -0.002],
        [0.002, 0.000, 0.015, 0.002],
        [0.000, -0.002, 0.002, 0.012],
    ];
    let ci = inv(&c4);
    let l = |p: &[f64; 4]| gaussian(&ci, p);
    let dims = [X, Y, U, V];
    let m_in = measure(&g, &g.sample(l));
    let alpha = 0.7f64;
    let (s, co) = alpha.sin_cos();
    let m_rot = measure(&g, &g.sample(|p| l(&[co * p[0] - s * p[1], s * p[0] + co * p[1], co * p[2] - s * p[3], s * p[2] + co * p[3]])));
    let mut c = cov(&m_in, dims);
    c.rotate_frame(alpha);
    let mut wrong = cov(&m_in, dims);
    wrong.rotate_frame(-alpha);
    check("rotation", &g, &m_rot, &extract(&c.m, dims), EXACT, &[("rotate(−α)", extract(&wrong.m, dims))]);

    let m_sym = measure(&g, &g.sample(|p| l(&[-p[0], p[1], -p[2], p[3]])));
    let mut c = cov(&m_in, dims);
    c.symmetry();
    check("symmetry", &g, &m_sym, &extract(&c.m, dims), EXACT, &[("identity", m_in)]);

    let d = 0.4;
    let m_tr = measure(&g, &g.sample(|p| l(&[p[0] - d * p[2], p[1] - d * p[3], p[2], p[3]])));
    let mut c = cov(&m_in, dims);
    c.travel(d);
    check("travel 4D", &g, &m_tr, &extract(&c.m, dims), EXACT, &[("identity", m_in)]);
}

#[test]
fn curvature_matches_measured_shear() {
    // Measures the spectrum of l(x, θ − κx) (3.36 with K = −κ) for a convex surface κ > 0.
    let g = Grid::new([64, 64], [0.6, 1.0]);
    let ci = inv(&[[0.01, -0.001], [-0.001, 0.01]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let kappa = 2.0;
    let m_in = measure(&g, &g.sample(l));
    let m_out = measure(&g, &g.sample(|p| l(&[p[0], p[1] - kappa * p[0]])));
    let mut c = cov(&m_in, [X, U]);
    c.curvature(&[[kappa, 0.0], [0.0, 0.0]]);
    let mut wrong = cov(&m_in, [X, U]);
    wrong.curvature(&[[-kappa, 0.0], [0.0, 0.0]]);
    check("curvature", &g, &m_out, &extract(&c.m, [X, U]), EXACT, &[("−κ", extract(&wrong.m, [X, U]))]);
}

#[test]
fn curved_mirror_chain_focuses_by_twice_the_curvature() {
    // Flatland convex mirror z = −κx²/2 (outward normal +z). Incoming light field l(x, θ) on the frame
    // (x̂, z = −n) (propagating down). The outgoing field is traced exactly: for an outgoing ray at
    // (x_o, θ_o) in the outgoing frame (x̂_o = −x̂, z = +n), the surface point is δx = −x_o, the world
    // direction is (−θ_o, 1)/‖·‖; reflecting it about the local normal gives the incoming direction.
    // Predicted: curvature(κ) → symmetry → curvature(κ in flipped axes), §3.3.4 with the same argument.
    let g = Grid::new([64, 64], [0.4, 0.8]);
    let ci = inv(&[[0.004, 0.001], [0.001, 0.002]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let kappa = 1.0;
    let outgoing = |p: &[f64; 2]| {
        let x = -p[0];
        let d_o = normalize([-p[1], 0.0, 1.0]);
        let m = normalize([kappa * x, 0.0, 1.0]);
        let k = 2.0 * (d_o[0] * m[0] + d_o[2] * m[2]);
        let d_i = [d_o[0] - k * m[0], 0.0, d_o[2] - k * m[2]];
        // Incoming propagation direction d_i (downwards); tangent coordinate w.r.t. z = −n, x = x̂.
        let theta = d_i[0] / (-d_i[2]);
        l(&[x, theta])
    };
    let m_in = measure(&g, &g.sample(l));
    let m_out = measure(&g, &g.sample(outgoing));
    let k2 = [[kappa, 0.0], [0.0, 0.0]];
    let mut c = cov(&m_in, [X, U]);
    c.curvature(&k2);
    c.symmetry();
    c.curvature(&curvature_after_symmetry(&k2));
    let mut literal = cov(&m_in, [X, U]);
    literal.curvature(&k2);
    literal.symmetry();
    literal.curvature(&[[-kappa, 0.0], [0.0, 0.0]]);
    // Tolerance 2%: the exact reflection has second-order terms (x·θ, x²) over the ±4σ support.
    check("curved mirror", &g, &m_out, &extract(&c.m, [X, U]), 0.02, &[("opposite argument (§3.3.4)", extract(&literal.m, [X, U]))]);
}

#[test]
fn projection_stretches_footprint() {
    // Light field l(y, φ) on the ray's tangent plane, re-expressed on a plane tilted by α about x:
    // a surface point at offset y' is (0, y' cos α, y' sin α); the ray through it with direction
    // z + φŷ crosses z = 0 at y = y' cos α − φ y' sin α (exact, includes the second-order term).
    let g = Grid::new([64, 64], [1.2, 0.2]);
    let ci = inv(&[[0.02, 0.0008], [0.0008, 0.001]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let alpha = 1.0f64;
    let (sa, ca) = alpha.sin_cos();
    let m_in = measure(&g, &g.sample(l));
    let m_out = measure(&g, &g.sample(|p| l(&[p[0] * ca - p[1] * p[0] * sa, p[1]])));
    let mut c = cov(&m_in, [Y, V]);
    let n = [0.0, -sa, ca];
    let cosine = c.project_on_surface(n);
    assert!((cosine - ca).abs() < 1e-12);
    // The frame's y is now along the surface: (0, cos α, sin α).
    assert!((c.frame.y[1] - ca).abs() < 1e-12 && (c.frame.y[2] - sa).abs() < 1e-12);
    let mut literal = cov(&m_in, [Y, V]);
    let mut a = linalg::identity::<5>();
    a[Y][Y] = 1.0 / ca; // eq. 3.34 as printed, l(δx, δy / cos α)
    literal.apply_primal(&a);
    // Tolerance 2%: the φ·y' sin α term is second order (|φ| tan α ≤ 0.05 per σ of φ).
    check("projection", &g, &m_out, &extract(&c.m, [Y, V]), 0.02, &[("eq. 3.34 as printed", extract(&literal.m, [Y, V]))]);
    // Back-projection to the original direction is the inverse scale.
    let mut back = c;
    back.project_from_surface([0.0, 0.0, 1.0]);
    let b = extract(&back.m, [Y, V]);
    assert!(whitened_error(&g, &b, &m_in) < 1e-9);
}

#[test]
fn planar_and_wedge_occluders_add_windows() {
    // Planar occluder as a visibility window (§3.3.2): v(x) = exp(−x²/(2d²)) (edge at distance d).
    // Non-planar: product of two windows in x + tθ at t_min, t_max (3.14b, 3.30).
    let g = Grid::new([64, 64], [1.2, 1.2]);
    let ci = inv(&[[0.04, 0.0], [0.0, 0.03]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let m_in = measure(&g, &g.sample(l));
    let d = 0.15;
    let w = |s: f64| (-s * s / (2.0 * d * d)).exp();
    let m_planar = measure(&g, &g.sample(|p| l(p) * w(p[0])));
    let mut c = cov(&m_in, [X, U]);
    c.occlude_planar(&[[crate::frequency::operators::window_variance(d), 0.0], [0.0, 0.0]]);
    check("planar occluder", &g, &m_planar, &extract(&c.m, [X, U]), EXACT, &[("no occlusion", m_in)]);

    let (t0, t1) = (0.5, 1.5);
    let m_wedge = measure(&g, &g.sample(|p| l(p) * w(p[0] + t0 * p[1]) * w(p[0] + t1 * p[1])));
    let mut c = cov(&m_in, [X, U]);
    c.occlude_wedge([1.0, 0.0], d, t0, t1);
    let mut planar_only = cov(&m_in, [X, U]);
    planar_only.occlude_planar(&[[2.0 * crate::frequency::operators::window_variance(d), 0.0], [0.0, 0.0]]);
    check("wedge occluder", &g, &m_wedge, &extract(&c.m, [X, U]), EXACT, &[("planar approximation", extract(&planar_only.m, [X, U]))]);
    // A planar occluder at distance t ahead is travel(t), window, travel(−t): same as the t-window.
    let mut viat = cov(&m_in, [X, U]);
    viat.travel(t0);
    viat.occlude_planar(&[[crate::frequency::operators::window_variance(d), 0.0], [0.0, 0.0]]);
    viat.travel(-t0);
    let m_one = measure(&g, &g.sample(|p| l(p) * w(p[0] + t0 * p[1])));
    check("occluder ahead via travel", &g, &m_one, &extract(&viat.m, [X, U]), EXACT, &[]);
}

#[test]
fn moving_half_plane_window_shears_time() {
    // A half-plane occluder at distance t0 ahead whose edge moves at speed s along its normal e (toward the
    // ray) during the shutter, with the window model of `occlude_wedge` (a Gaussian of width d in the
    // signed distance to the edge): visibility w(x + t0θ − s t) on (x, θ, t), the light field correlated
    // in x–t (a moving source) so that both signs of s are told apart.
    let g = Grid::new([32, 32, 32], [1.3, 1.3, 1.3]);
    let ci = inv(&[[0.04, 0.004, 0.012], [0.004, 0.035, 0.0], [0.012, 0.0, 0.05]]);
    let l = |p: &[f64; 3]| gaussian(&ci, p);
    let (d, t0, speed) = (0.2, 0.6, 0.9);
    let w = |x: f64| (-x * x / (2.0 * d * d)).exp();
    let dims = [X, U, T];
    let m_in = measure(&g, &g.sample(l));
    let m_out = measure(&g, &g.sample(|p| l(p) * w(p[0] + t0 * p[1] - speed * p[2])));
    let mut c = cov(&m_in, dims);
    c.occlude_moving_half_planes([1.0, 0.0], &[HalfPlane { t: t0, d, speed }]);
    // The thesis's composition (§3.3.8): motion into the occluder's frame, the still window, motion back.
    let mut composed = cov(&m_in, dims);
    composed.motion(&RigidMotion { v: [-speed, 0.0], r: [0.0, 0.0] });
    composed.occlude_half_planes([1.0, 0.0], &[(t0, d)]);
    composed.motion(&RigidMotion { v: [speed, 0.0], r: [0.0, 0.0] });
    let mut still = cov(&m_in, dims);
    still.occlude_half_planes([1.0, 0.0], &[(t0, d)]);
    let mut reversed = cov(&m_in, dims);
    reversed.occlude_moving_half_planes([1.0, 0.0], &[HalfPlane { t: t0, d, speed: -speed }]);
    check(
        "moving half-plane",
        &g,
        &m_out,
        &extract(&c.m, dims),
        EXACT,
        &[("still occluder", extract(&still.m, dims)), ("opposite motion", extract(&reversed.m, dims))],
    );
    check("moving half-plane via motion", &g, &m_out, &extract(&composed.m, dims), EXACT, &[]);
    // Speed 0 is the still operator, bit for bit.
    let mut zero = cov(&m_in, dims);
    zero.occlude_moving_half_planes([0.6, 0.8], &[HalfPlane { t: t0, d, speed: 0.0 }, HalfPlane { t: 1.4, d: 0.3, speed: 0.0 }]);
    let mut old = cov(&m_in, dims);
    old.occlude_half_planes([0.6, 0.8], &[(t0, d), (1.4, 0.3)]);
    assert_eq!(zero.m, old.m);
}

#[test]
fn cosine_product_adds_one_over_four_pi_squared() {
    // Measures l(x, θ)·cos⁺(θ_in + θ) (3.41) at normal incidence, θ_in = 0: the spectrum of cos is two
    // real positive lobes at ±1/(2π), so the amplitude covariance gains exactly 1/(4π²) on θ. (For
    // θ_in ≠ 0 the two lobes carry opposite phases and interfere where they overlap; the horizon clamp is
    // the window model of `cosine`, not measured here.)
    let g = Grid::new([64, 128], [0.8, 2.6]);
    let ci = inv(&[[0.02, 0.01], [0.01, 0.14]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let m_in = measure(&g, &g.sample(l));
    let m_out = measure(&g, &g.sample(|p| l(p) * p[1].cos().max(0.0)));
    let mut c = cov(&m_in, [X, U]);
    c.cosine(1.0);
    // Exact (the clamp at ±π/2 is at 4.2σ of the light field, value 1.5e-4 of the peak).
    check("cosine", &g, &m_out, &extract(&c.m, [X, U]), EXACT, &[("no cosine", m_in)]);
}

#[test]
fn phong_lobe_covariance_is_amplitude_based() {
    // B.5: the normalised |ρ̂| of cos⁺ˢ has variance s/(4π²) (|ρ̂|² would give s/(8π²)): this fixes
    // the definition of the covariance (amplitude, not power).
    for s in [20.0f64, 80.0] {
        let g = Grid::new([4096], [PI]);
        let data = g.sample(|p| p[0].cos().max(0.0).powf(s));
        let m = measure(&g, &data)[0][0];
        let mp = super::spectrum::measure_with(&g, &data, true)[0][0];
        let expect = BrdfSpectrum::phong(s).cov[0][0];
        println!("phong s={s}: measured {m}, B.5 {expect}, power {mp}");
        assert!((m - expect).abs() < 0.01 * expect);
        assert!((mp - expect).abs() > 0.3 * expect);
    }
}

#[test]
fn phong_blur_filters_both_angles() {
    // Reflection with a Phong lobe about the reflected direction, as the primal convolution
    // l_o(ω_o) = ∫ l(ω_r) cosˢ∠(ω_r, ω_o) dω_r over both angles, with exact 3D directions z + θx + φy.
    let n = 32;
    let g = Grid::new([n, n], [1.0, 1.0]);
    let ci = inv(&[[0.03, 0.008], [0.008, 0.02]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let s = 60.0;
    let input = g.sample(l);
    let dir = |p: &[f64; 2]| normalize([p[0], p[1], 1.0]);
    let pts: Vec<[f64; 2]> = (0..g.len()).map(|k| g.point(k)).collect();
    let dirs: Vec<[f64; 3]> = pts.iter().map(dir).collect();
    let out: Vec<f64> = (0..g.len())
        .map(|k| {
            let o = dirs[k];
            let mut acc = 0.0;
            for j in 0..g.len() {
                let c = (o[0] * dirs[j][0] + o[1] * dirs[j][1] + o[2] * dirs[j][2]).max(0.0);
                acc += input[j] * c.powf(s);
            }
            acc
        })
        .collect();
    let m_in = measure(&g, &input);
    let m_out = measure(&g, &out);
    let mut c = cov(&m_in, [U, V]);
    c.reflect(&BrdfSpectrum::phong(s));
    let mut theta_only = cov(&m_in, [U, V]);
    theta_only.product_with_spectrum([U], &[[s / (4.0 * PI * PI)]]);
    // Tolerance 3%: cosˢ vs its Gaussian e^{−sθ²/2}, and tangent vs angle over the ±4σ support.
    check("phong blur", &g, &m_out, &extract(&c.m, [U, V]), 0.03, &[("θ only (eq. 4.24)", extract(&theta_only.m, [U, V]))]);
}

#[test]
fn diffuse_brdf_removes_angular_frequency() {
    // Diffuse reflection: l_o(x, θ_o) = ∫ l(x, θ) dθ, constant in θ_o (TRAP 3). The output spectrum is
    // a Dirac in Ω_θ and the spatial part is the slice of the input.
    let g = Grid::new([64, 64], [1.0, 1.0]);
    let ci = inv(&[[0.02, 0.012], [0.012, 0.03]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let input = g.sample(l);
    let m_in = measure(&g, &input);
    let mut marg = vec![0.0; 64];
    for k in 0..g.len() {
        marg[g.index(k)[0]] += input[k];
    }
    let out: Vec<f64> = (0..g.len()).map(|k| marg[g.index(k)[0]]).collect();
    let m_out = super::spectrum::measure_opts(&g, &out, false, [true, false]);
    let mut c = cov(&m_in, [X, U]);
    c.reflect(&BrdfSpectrum::diffuse());
    assert_eq!(c.m[U][U], 0.0);
    // Eq. 4.23 with pseudo-inverses taken literally: [Σ⁺ + 0⁺]⁺ = Σ, the input unchanged.
    let literal = linalg::sym_pinv(&linalg::add(&linalg::sym_pinv(&embed(&m_in, [X, U]), 1e-12), &linalg::zero()), 1e-12);
    check("diffuse", &g, &m_out, &extract(&c.m, [X, U]), EXACT, &[("4.23 literal pseudo-inverse", extract(&literal, [X, U]))]);
}

#[test]
fn lens_in_focus_point_has_no_angular_influence_on_sensor() {
    // A small blob at distance d2 in front of a thin lens (focal f), sensor at d1. The sensor light
    // field is traced back with Gaussian optics: lens point x_l = x_s − d1 θ_s, direction before the
    // lens θ_b = θ_s + x_l/f, object point x_l − d2 θ_b.
    let f = 0.05;
    let d2 = 0.5;
    let d1_focus = 1.0 / (1.0 / f - 1.0 / d2);
    let ci = inv(&[[2.5e-5, 0.0], [0.0, 4e-4]]);
    let obj = |p: &[f64; 2]| gaussian(&ci, p);
    let g_obj = Grid::new([64, 64], [0.03, 0.12]);
    let m_obj = measure(&g_obj, &g_obj.sample(obj));
    for (d1, name) in [(d1_focus, "in focus"), (d1_focus * 1.1, "out of focus")] {
        let trace = |p: &[f64; 2]| {
            let xl = p[0] - d1 * p[1];
            let tb = p[1] + xl / f;
            obj(&[xl - d2 * tb, tb])
        };
        let half_x = if d1 == d1_focus { 0.006 } else { 0.012 };
        let g = Grid::new([64, 64], [half_x, 1.2]);
        let m_s = measure(&g, &g.sample(trace));
        let mut c = cov(&m_obj, [X, U]);
        c.travel(d2);
        c.thin_lens(f, d1);
        let mut printed = cov(&m_obj, [X, U]);
        printed.travel(d2);
        printed.apply_primal(&lens_matrix_as_printed(d1, d2));
        check(name, &g, &m_s, &extract(&c.m, [X, U]), EXACT, &[("eq. 4.29 as printed", extract(&printed.m, [X, U]))]);
        // In focus, sensor position does not depend on the angle: the total primal map has no x–θ term.
        let mut t = linalg::identity::<5>();
        t[X][U] = -d2;
        let total = linalg::mul(&t, &thin_lens_matrix(f, d1));
        if d1 == d1_focus {
            assert!(total[X][U].abs() < 1e-12, "x depends on θ: {}", total[X][U]);
        } else {
            assert!(total[X][U].abs() > 1e-3);
        }
    }
}

#[test]
fn motion_shears_time() {
    // A textured light field static in the object's frame, l(x, t) = (1 + ½cos 2πfx)·g(x)·w(t), seen
    // from the path's frame while the object moves at v: l(x − vt, t) (3.78).
    let g = Grid::new([64, 64], [1.0, 1.0]);
    let tex = |x: f64| 1.0 + 0.5 * (2.0 * PI * 4.0 * x).cos();
    let l = |p: &[f64; 2]| tex(p[0]) * (-p[0] * p[0] / (2.0 * 0.03) - p[1] * p[1] / (2.0 * 0.04)).exp();
    let v = 0.7;
    let m_in = measure(&g, &g.sample(l));
    let m_out = measure(&g, &g.sample(|p| l(&[p[0] - v * p[1], p[1]])));
    let mut c = cov(&m_in, [X, T]);
    c.motion(&RigidMotion { v: [v, 0.0], r: [0.0, 0.0] });
    // §4.2.4.10 as printed: M with v in the last row, MᵀΣM.
    let mut mp = linalg::identity::<5>();
    mp[T][X] = v;
    let mut printed = cov(&m_in, [X, T]);
    printed.apply_primal(&mp);
    check("motion", &g, &m_out, &extract(&c.m, [X, T]), EXACT, &[("§4.2.4.10 as printed", extract(&printed.m, [X, T]))]);
}

#[test]
fn rigid_body_velocity_is_the_hit_points() {
    // TRAP 8. Oracle: finite difference of the hit point carried by the rigid motion over a small dt.
    let omega = [0.0, 0.0, 2.0];
    let center = [1.0, 0.0, 0.0];
    let vel = [0.1, 0.0, 0.0];
    let p = [1.0, 0.5, 0.0];
    let fr = LocalFrame::from_z_x([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]);
    let m = RigidMotion::of_rigid_body(vel, omega, center, p, &fr);
    let dt = 1e-6;
    let (s, c) = (omega[2] * dt).sin_cos();
    let arm = [p[0] - center[0], p[1] - center[1]];
    let moved = [center[0] + c * arm[0] - s * arm[1] + vel[0] * dt, center[1] + s * arm[0] + c * arm[1]];
    let fd = [(moved[0] - p[0]) / dt, (moved[1] - p[1]) / dt];
    assert!((m.v[0] - fd[0]).abs() < 1e-5 && (m.v[1] - fd[1]).abs() < 1e-5, "{:?} vs {fd:?}", m.v);
    // The centre's velocity alone (0.1, 0) would be wrong here: ω × arm = (−1, 0).
    assert!((m.v[0] + 0.9).abs() < 1e-9);
    // Directions attached to the body: rotating about y by ω dt turns z = (0, 0, 1) into
    // (sin ω dt, 0, cos ω dt), tangent coordinates (ω dt, 0): r = (ω, 0).
    let m2 = RigidMotion::of_rigid_body([0.0; 3], [0.0, 0.7, 0.0], center, p, &fr);
    let (s2, c2) = (0.7f64 * dt).sin_cos();
    let tc = fr.tangent_coords([s2, 0.0, c2]);
    assert!((m2.r[0] - tc[0] / dt).abs() < 1e-6 && (m2.r[1] - tc[1] / dt).abs() < 1e-6, "{:?}", m2.r);
}

#[test]
fn attenuation_homogeneous_and_heterogeneous() {
    // Homogeneous: l·e^{−σd} has the same normalised spectrum. Heterogeneous: the mask
    // exp(−d(σ̄ + A cos 2πfx)) (3.67) against the first-order texture model (3.70–3.71).
    let g = Grid::new([64, 64], [1.0, 1.0]);
    let ci = inv(&[[0.04, 0.01], [0.01, 0.03]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let m_in = measure(&g, &g.sample(l));
    let m_h = measure(&g, &g.sample(|p| l(p) * (-0.8f64 * 2.0).exp()));
    let c = cov(&m_in, [X, U]);
    assert!((c.attenuate_homogeneous(0.8, 2.0) - (-1.6f64).exp()).abs() < 1e-15);
    check("homogeneous attenuation", &g, &m_h, &extract(&c.m, [X, U]), EXACT, &[]);
    let (d, amp, f) = (1.0, 0.02, 6.0);
    let m_het = measure(&g, &g.sample(|p| l(p) * (-d * (0.8 + amp * (2.0 * PI * f * p[0]).cos())).exp()));
    let mut c = cov(&m_in, [X, U]);
    c.attenuate_heterogeneous(0.8, amp, &[[f * f, 0.0], [0.0, 0.0]], d);
    // Tolerance 3%: e^{−a cos} has a second harmonic (weight I₂(a) ≈ a²/8 at ±2f) that the first-order
    // model drops: relative size ≈ a = 2% of the added term, ≈ 1% of Σ_xx here. f = 6 keeps the
    // lobes at ±f 7σ apart from the DC lobe so that amplitudes do not interfere.
    check("heterogeneous attenuation", &g, &m_het, &extract(&c.m, [X, U]), 0.03, &[("homogeneous", m_in)]);
}

#[test]
fn texture_multiplication_adds_spatial_covariance() {
    // l(x, θ)·(1 + a cos 2πf·x) (3.48): Σ + a/(1+a) f fᵀ (texture_cosine_covariance), 2D space (x, y).
    let g = Grid::new([64, 64], [1.0, 1.0]);
    let ci = inv(&[[0.03, 0.01], [0.01, 0.05]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let (a, fv) = (0.5, [5.0, 3.0]);
    let m_in = measure(&g, &g.sample(l));
    let m_out = measure(&g, &g.sample(|p| l(p) * (1.0 + a * (2.0 * PI * (fv[0] * p[0] + fv[1] * p[1])).cos())));
    let mut c = cov(&m_in, [X, Y]);
    c.texture(&crate::frequency::operators::reflection::texture_cosine_covariance(a, fv));
    check("texture", &g, &m_out, &extract(&c.m, [X, Y]), EXACT, &[("no texture", m_in)]);
}

#[test]
fn snell_scales_both_angles() {
    // Angular light field around an incident direction at 40° (air → glass 1.5). The transmitted field is
    // computed with exact vector refraction: for a transmitted direction z_t + θx_t + φy, refract back to
    // the incident side and take its tangent coordinates. Frames: x in the plane of incidence, pointing
    // towards increasing angle from the normal; y the common bitangent.
    let (eta_i, eta_t) = (1.0, 1.5);
    let i1 = 40f64.to_radians();
    let i2 = (eta_i / eta_t * i1.sin()).asin();
    // Normal +z_world; propagation downwards. Incident central direction and frame:
    let zi = [i1.sin(), 0.0, -i1.cos()];
    let xi = [i1.cos(), 0.0, i1.sin()];
    let zt = [i2.sin(), 0.0, -i2.cos()];
    let xt = [i2.cos(), 0.0, i2.sin()];
    let yb = [0.0, 1.0, 0.0];
    let g = Grid::new([64, 64], [0.5, 0.5]);
    let ci = inv(&[[0.006, 0.001], [0.001, 0.004]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let refract_back = |p: &[f64; 2]| {
        let w = normalize([zt[0] + p[0] * xt[0] + p[1] * yb[0], p[1], zt[2] + p[0] * xt[2]]);
        // Tangential part scaled by η_t/η_i, normal part fixed by unit length (exact Snell).
        let tang = [w[0] * eta_t / eta_i, w[1] * eta_t / eta_i];
        let nz2 = 1.0 - tang[0] * tang[0] - tang[1] * tang[1];
        if nz2 <= 0.0 {
            return 0.0; // total internal reflection backwards: no incident light maps there
        }
        let nz = nz2.sqrt();
        let wi = [tang[0], tang[1], -nz];
        let dz = wi[0] * zi[0] + wi[2] * zi[2];
        l(&[(wi[0] * xi[0] + wi[2] * xi[2]) / dz, wi[1] / dz])
    };
    let m_in = measure(&g, &g.sample(l));
    let m_out = measure(&g, &g.sample(refract_back));
    let mut c = cov(&m_in, [U, V]);
    c.refract_specular(eta_i, eta_t, i1.cos(), i2.cos());
    let mut thesis = cov(&m_in, [U, V]);
    let mut a = linalg::identity::<5>();
    a[U][U] = eta_t * i2.cos() / (eta_i * i1.cos());
    thesis.apply_primal(&a);
    // Tolerance 2%: second-order terms of Snell's law over the ±4σ (±0.3) support.
    check("snell", &g, &m_out, &extract(&c.m, [U, V]), 0.02, &[("δφ unchanged (3.56)", extract(&thesis.m, [U, V]))]);
}

#[test]
fn henyey_greenstein_covariance_matches_measured_not_printed() {
    // The in-plane HG lobe sampled over the scattering angle α ∈ [−π, π); its Fourier series
    // coefficients are positive, so |ρ̂| = ρ̂ and property 3 is exact: the measurement is the oracle.
    for gg in [0.3f64, 0.6, 0.8] {
        let grid = Grid::new([8192], [PI]);
        let hg = |a: f64| (1.0 - gg * gg) / (4.0 * PI * (1.0 + gg * gg - 2.0 * gg * a.cos()).powf(1.5));
        let data = grid.sample(|p| hg(p[0]));
        // The lobe does not vanish at ±π (it is periodic); measure without the border guard.
        let amp = super::spectrum::amplitude(&grid, &data);
        let (mut num, mut den) = (0.0, 0.0);
        for (k, a) in amp.iter().enumerate() {
            let f = grid.freq(0, k);
            num += f * f * a;
            den += a;
        }
        let m = num / den;
        let ours = BrdfSpectrum::henyey_greenstein(gg);
        let printed = BrdfSpectrum::henyey_greenstein_as_printed(gg);
        println!("HG g={gg}: measured {m}, corrected {ours}, printed 4.31 {printed}");
        assert!((m - ours).abs() < 0.01 * ours);
        assert!((m - printed).abs() > 0.5 * m);
    }
}

#[test]
fn image_space_integration_matches_slice() {
    // Eq. 5.3. A moving pattern in sample units l(p, τ) = g(p − vτ)·(1 + b cos 2πf(p − vτ))·e^{−τ²/2σ²},
    // integrated over the shutter with a Gaussian window W(τ): I(p) = Σ_τ l(p, τ) W(τ). Its measured 1D
    // spectrum against image_covariance of the measured 2D spectrum.
    for (b, tol, why) in [
        (0.0, EXACT, "Gaussian spectrum: slicing is exact"),
        // Property 8 is exact for Gaussian spectra only: the three-lobe texture spectrum is replaced by
        // its equivalent Gaussian, and slicing it weights the side lobes (at Ω_τ = ∓fv) by the Gaussian
        // instead of their own profile. Measured error 3.4%; tolerance 5% for that model error.
        (0.5, 0.05, "textured: equivalent-Gaussian model"),
    ] {
        let g = Grid::new([128, 64], [16.0, 1.0]);
        let (v, f) = (4.0, 0.25);
        let l = |p: &[f64; 2]| {
            let u = p[0] - v * p[1];
            (-u * u / (2.0 * 4.0)).exp() * (1.0 + b * (2.0 * PI * f * u).cos()) * (-p[1] * p[1] / (2.0 * 0.05)).exp()
        };
        let w_std = 0.2;
        let w = |t: f64| (-t * t / (2.0 * w_std * w_std)).exp();
        let data = g.sample(l);
        let m_in = measure(&g, &data);
        let mut img = vec![0.0; 128];
        for k in 0..g.len() {
            let idx = g.index(k);
            img[idx[0]] += data[k] * w(g.point(k)[1]);
        }
        let g1 = Grid::new([128], [16.0]);
        let m_img = measure(&g1, &img);
        let sigma_s = embed(&m_in, [0, 4]);
        let pred = image_space::image_covariance_with_windows(&sigma_s, 0.0, crate::frequency::operators::window_variance(w_std));
        let pred1 = [[pred[0][0]]];
        let marginal = [[m_in[0][0]]];
        println!("{why}");
        check("5.3 pre-integration", &g1, &m_img, &pred1, tol, &[("spatial block without slicing", marginal)]);
    }
}

#[test]
fn filter_spectrum_matches_image_covariance() {
    // TRAP 6: sample the reconstruction filter on a pixel grid and measure its spectrum.
    let sigma: Mat2 = [[0.02, 0.008], [0.008, 0.01]];
    let filt = GaussianFilter::new(&sigma, 1e6);
    let g = Grid::new([64, 64], [24.0, 24.0]);
    let m = measure(&g, &g.sample(|p| filt.weight(*p)));
    let printed = measure(&g, &g.sample(|p| image_space::filter_weight_as_printed(&sigma, *p)));
    check("filter 5.7", &g, &m, &filt.spectrum, EXACT, &[]);
    // The printed form has spectrum covariance Σ/(2π): √(2π) times too wide a filter.
    assert!(whitened_error(&g, &printed, &linalg::scale(&sigma, 1.0 / (2.0 * PI))) < EXACT);
    assert!(whitened_error(&g, &printed, &sigma) > 0.5);
}

#[test]
fn half_angle_brdf_matches_measured_integral() {
    // Eq. 3.47's primal: l_o(x, θ_o) = ∫ l(x, θ_i) ρ_h((θ_i + θ_o)/2) dθ_i with a Gaussian half-vector
    // lobe, computed by direct numerical integration on the grid.
    let g = Grid::new([64, 128], [1.0, 1.6]);
    let ci = inv(&[[0.03, 0.012], [0.012, 0.02]]);
    let l = |p: &[f64; 2]| gaussian(&ci, p);
    let sh = 0.12f64;
    let rho = |u: f64| (-u * u / (2.0 * sh * sh)).exp();
    let input = g.sample(l);
    let out: Vec<f64> = (0..g.len())
        .map(|k| {
            let p = g.point(k);
            let row = g.index(k)[0];
            (0..128).map(|j| input[row * 128 + j] * rho(0.5 * (g.point(row * 128 + j)[1] + p[1]))).sum()
        })
        .collect();
    let m_in = measure(&g, &input);
    let m_out = measure(&g, &out);
    let half = 1.0 / (4.0 * PI * PI * sh * sh);
    let mut c = cov(&m_in, [X, U]);
    c.reflect_half_angle(&BrdfSpectrum::half_angle(&[[half, 0.0], [0.0, half]], 1.0));
    let mut no_flip = cov(&m_in, [X, U]);
    no_flip.reflect(&BrdfSpectrum::half_angle(&[[half, 0.0], [0.0, half]], 1.0));
    let mut no_scale = cov(&m_in, [X, U]);
    no_scale.reflect_half_angle(&BrdfSpectrum { cov: [[half, 0.0], [0.0, half]] });
    check(
        "half-angle BRDF",
        &g,
        &m_out,
        &extract(&c.m, [X, U]),
        EXACT,
        &[("without the angle flip", extract(&no_flip.m, [X, U])), ("without ρ̂(2Ω)", extract(&no_scale.m, [X, U]))],
    );
}

#[test]
fn microfacet_equivalent_lobes_match_measured_in_plane() {
    // Normal incidence, in-plane: the lobe seen on the outgoing tangent coordinate u is D(tan(atan(u)/2)).
    // Beckmann and GGX spectra are positive, so property 3 holds and the measurement checks the derived
    // equivalent-lobe variances. Tolerance 2%: the tangent/half-angle map is exact here, the Hessian match
    // is exact for the amplitude covariance of a positive spectrum; 2% covers the lobe truncation.
    // GGX's tail must vanish inside the outgoing hemisphere for the measurement: small roughness only.
    for alpha in [0.05f64, 0.1] {
        let grid = Grid::new([4096], [40.0 * alpha]);
        let th = |u: f64| (u.atan() * 0.5).tan();
        let beck = grid.sample(|p| (-(th(p[0]) / alpha).powi(2)).exp());
        let ggx = grid.sample(|p| (1.0 + (th(p[0]) / alpha).powi(2)).powi(-2));
        let mb = measure(&grid, &beck)[0][0];
        let mg = measure(&grid, &ggx)[0][0];
        let pb = BrdfSpectrum::beckmann(alpha, alpha, 1.0).cov[0][0];
        let pg = BrdfSpectrum::ggx(alpha, alpha, 1.0).cov[0][0];
        println!("alpha {alpha}: Beckmann measured {mb} predicted {pb}; GGX measured {mg} predicted {pg}");
        assert!((mb - pb).abs() < 0.02 * pb);
        assert!((mg - pg).abs() < 0.02 * pg);
        // Treating GGX like Beckmann would be off by 2×.
        assert!((mg - pb).abs() > 0.3 * mg);
    }
}

#[test]
fn five_dimensional_chain_matches_measured() {
    // 5D (x, y, θ, φ, t), 16 samples per axis: travel, motion (translation and rotation of directions),
    // frame rotation and curvature composed, applied to a correlated Gaussian light field.
    let g = Grid::new([16, 16, 16, 16, 16], [0.6, 0.6, 0.6, 0.6, 0.6]);
    let c5 = [
        [0.014, 0.002, 0.001, 0.0, 0.001],
        [0.002, 0.013, 0.0, -0.001, 0.0],
        [0.001, 0.0, 0.014, 0.001, 0.0],
        [0.0, -0.001, 0.001, 0.013, 0.002],
        [0.001, 0.0, 0.0, 0.002, 0.014],
    ];
    let ci = inv(&c5);
    let l = |p: &[f64; 5]| gaussian(&ci, p);
    let (d, v, r, alpha, kappa) = (0.25, [0.2, -0.1], [0.1, 0.15], 0.4f64, [[0.3, 0.1], [0.1, -0.2]]);
    let (s, co) = alpha.sin_cos();
    // Composition of primal maps (applied in this order): l1 = l(T r), l2 = l1(M r), l3 = l2(R r), l4 = l3(C r).
    let chain = |p: &[f64; 5]| {
        // curvature (last applied operator acts on the output coordinates first)
        let p4 = [p[0], p[1], p[2] - (kappa[0][0] * p[0] + kappa[0][1] * p[1]), p[3] - (kappa[1][0] * p[0] + kappa[1][1] * p[1]), p[4]];
        let p3 = [co * p4[0] - s * p4[1], s * p4[0] + co * p4[1], co * p4[2] - s * p4[3], s * p4[2] + co * p4[3], p4[4]];
        let p2 = [p3[0] - v[0] * p3[4], p3[1] - v[1] * p3[4], p3[2] - r[0] * p3[4], p3[3] - r[1] * p3[4], p3[4]];
        let p1 = [p2[0] - d * p2[2], p2[1] - d * p2[3], p2[2], p2[3], p2[4]];
        l(&p1)
    };
    let m_in = measure(&g, &g.sample(l));
    let m_out = measure(&g, &g.sample(chain));
    let mut c = Covariance::from_matrix(m_in, frame());
    c.travel(d);
    c.motion(&RigidMotion { v, r });
    c.rotate_frame(alpha);
    c.curvature(&kappa);
    check("5D chain", &g, &m_out, &c.m, EXACT, &[("input", m_in)]);
}

#[test]
fn oblique_scattering_integrates_the_beam() {
    // Flatland beam l_i(x, θ) propagating along +y, scattered towards the direction at α = 60° by a
    // phase function ρ of the signed scattering angle (a Gaussian lobe, so that the spectrum product is
    // exact and the test isolates the geometry of 3.73–3.77). The outgoing light field is computed by
    // brute force: for an outgoing local ray (x_o, θ_o), integrate along it (s) the radiance scattered
    // at each point P towards it, ∫ l_i(P_x − P_y θ_i, θ_i) ρ(∠out − ∠in) dθ_i, using the exact crossing
    // of each incident ray with the beam's reference plane.
    let ci = inv(&[[0.01, 0.002], [0.002, 0.008]]);
    let li = |x: f64, t: f64| gaussian(&ci, &[x, t]);
    let sp = 0.08f64;
    let rho = |a: f64| (-a * a / (2.0 * sp * sp)).exp();
    let alpha = 60f64.to_radians();
    let (sa, ca) = alpha.sin_cos();
    let gin = Grid::new([64, 64], [0.5, 0.5]);
    let m_in = measure(&gin, &gin.sample(|p| li(p[0], p[1])));
    let g = Grid::new([32, 64], [0.5, 0.6]);
    let n_s = 96;
    let n_t = 96;
    let out = g.sample(|p| {
        let (xo, to) = (p[0], p[1]);
        let w = normalize([sa + to * ca, ca - to * sa, 0.0]);
        let ang_out = w[0].atan2(w[1]);
        let p0 = [xo * ca, -xo * sa];
        let mut acc = 0.0;
        for i in 0..n_s {
            let s = -0.8 + 1.6 * (i as f64 + 0.5) / n_s as f64;
            let px = p0[0] + s * w[0];
            let py = p0[1] + s * w[1];
            for j in 0..n_t {
                let ti = -0.5 + (j as f64 + 0.5) / n_t as f64;
                acc += li(px - py * ti, ti) * rho(ang_out - alpha - ti.atan());
            }
        }
        acc
    });
    // The output is (nearly) constant along x_o: no border check on that axis.
    let m_out = super::spectrum::measure_opts(&g, &out, false, [false, true]);
    let mut c = cov(&m_in, [X, U]);
    c.scatter(1.0 / (4.0 * PI * PI * sp * sp), sa);
    let mut planar = cov(&m_in, [X, U]);
    planar.scatter(1.0 / (4.0 * PI * PI * sp * sp), 0.0);
    // Tolerance 2%: the exact crossing P_x − P_y θ_i and atan are second order over the beam.
    check("oblique scattering", &g, &m_out, &extract(&c.m, [X, U]), 0.02, &[("planar formula", extract(&planar.m, [X, U]))]);
}

#[test]
fn henyey_greenstein_product_uses_equivalent_gaussian() {
    // Forward scattering of an angular Gaussian light field by HG (g = 0.9): primal convolution in angle
    // (numerical), against the planar product with the corrected HG covariance. The HG spectrum is
    // exponential-like, not Gaussian, so the Gaussian product rule of 4.23 is a model here.
    let g = Grid::new([512], [3.0]);
    let gg = 0.9f64;
    let hg = |a: f64| (1.0 - gg * gg) / (4.0 * PI * (1.0 + gg * gg - 2.0 * gg * a.cos()).powf(1.5));
    let sl = 0.1f64;
    let input = g.sample(|p| (-p[0] * p[0] / (2.0 * sl * sl)).exp());
    let out: Vec<f64> = (0..g.len())
        .map(|k| {
            let to = g.point(k)[0];
            (0..g.len()).map(|j| input[j] * hg(to - g.point(j)[0])).sum()
        })
        .collect();
    let m_in = measure(&g, &input);
    let m_out = measure(&g, &out);
    let mut c = cov(&m_in, [U]);
    c.scatter_henyey_greenstein(gg, 0.0);
    let pred = extract(&c.m, [U]);
    let e = whitened_error(&g, &m_out, &pred);
    println!("HG product: measured {m_out:?}, predicted {pred:?}, error {e:.3}");
    let mut printed = cov(&m_in, [U]);
    printed.product_with_spectrum([U], &[[BrdfSpectrum::henyey_greenstein_as_printed(gg)]]);
    let ep = whitened_error(&g, &m_out, &extract(&printed.m, [U]));
    println!("  with the printed 4.31: {ep:.3}");
    // Characterises the model rather than an exact identity: measured error 20%, and the prediction is
    // conservative (HG's spectrum is more peaked than its equivalent Gaussian, so the true product is
    // narrower). Asserted so a regression in either direction is caught.
    assert!(pred[0][0] > m_out[0][0] && e < 0.25, "error {e}");
    assert!(ep > e);
}

#[test]
fn varying_roughness_model_against_measured() {
    // 3.50: l_o(x, θ_o) = ∫ l(x, θ) ρ_{s(x)}(θ_o − θ) dθ with a normalised Phong lobe
    // (s+1)/(2π) cosˢ and s(x) = s₀(1 + ε cos 2πfx), by numerical integration on the grid.
    for (s0, eps, f) in [(40.0, 0.3, 5.0), (100.0, 0.15, 3.0), (60.0, 0.5, 4.0)] {
        let g = Grid::new([64, 64], [1.0, 1.0]);
        let ci = inv(&[[0.03, 0.005], [0.005, 0.02]]);
        let l = |p: &[f64; 2]| gaussian(&ci, p);
        let input = g.sample(l);
        let out: Vec<f64> = (0..g.len())
            .map(|k| {
                let p = g.point(k);
                let row = g.index(k)[0];
                let s = s0 * (1.0 + eps * (2.0 * PI * f * p[0]).cos());
                (0..64).map(|j| input[row * 64 + j] * (s + 1.0) / (2.0 * PI) * (p[1] - g.point(row * 64 + j)[1]).cos().max(0.0).powf(s)).sum()
            })
            .collect();
        let m_in = measure(&g, &input);
        let m_out = measure(&g, &out);
        let mut c = cov(&m_in, [X, U]);
        c.reflect_varying_roughness(s0, eps, &[[f * f, 0.0], [0.0, 0.0]]);
        let mut uniform = cov(&m_in, [X, U]);
        uniform.reflect(&BrdfSpectrum::phong(s0));
        // A first-order model (derived, not in the thesis). Angles: the product with the sharpest lobe
        // present must match within 3% (the lobe-width modulation is a small correction on top).
        // Space: the weight a/(1+a) uses the narrow-light-field limit of the modulation, d ln A/d ln s =
        // s/(s+1); for wider light fields the output modulation is smaller (→ 1/2 when the light field
        // is much wider than the lobe), so for a first-order modulation (ε ≤ 0.3) the prediction must be
        // conservative, by at most 40% in the added spatial variance.
        let p = extract(&c.m, [X, U]);
        let base = extract(&uniform.m, [X, U]);
        println!("varying roughness s0={s0} ε={eps}: measured {m_out:?}\n  predicted {p:?}");
        assert!((p[1][1] - m_out[1][1]).abs() < 0.03 * m_out[1][1], "angular part");
        let (added_p, added_m) = (p[0][0] - base[0][0], m_out[0][0] - base[0][0]);
        if eps <= 0.3 {
            assert!(added_p >= added_m && added_p < 1.4 * added_m, "spatial part: predicted +{added_p}, measured +{added_m}");
        } else {
            // Beyond first order (ε = 0.5) the harmonics of the modulation add spatial frequency the
            // model does not have: measured 6% under; asserted within 10%.
            assert!((added_p - added_m).abs() < 0.1 * added_m, "spatial part: predicted +{added_p}, measured +{added_m}");
        }
        assert!(whitened_error(&g, &m_out, &base) > 5.0 * whitened_error(&g, &m_out, &p));
    }
}

#[test]
fn depth_of_field_through_sample_space_matches_lens_integration() {
    // Flatland thin-lens camera, covariance on the lens plane. A plane at distance D (focus distance F)
    // carries T(X) = e^{−X²/2σ²}(1 + b cos 2πfX); the light arriving at lens offset x with direction θ
    // left the plane at X = x − Dθ. The aperture is a Gaussian window of std R_w in x (part of the signal,
    // so no extra lens window is added). Image: I(p) = ∫ l(x = R l, θ = p/f_px + R l/F) dl, numerically.
    // Predicted: the measured (x, θ) spectrum → SampleSpace::thin_lens → 5.3 slice over the lens.
    let (fpx, r, focus, dist) = (100.0, 0.05, 1.0, 2.0);
    let rw = 0.03;
    for b in [0.0, 0.4] {
        // Plane features of 0.03 (1.5 px in the image) against a defocus blur of f_px·R_w·|1/D − 1/F| = 1.5 px.
        let tex = |xp: f64| (-xp * xp / (2.0 * 0.0009)).exp() * (1.0 + b * (2.0 * PI * 20.0 * xp).cos());
        let l = |x: f64, t: f64| tex(x - dist * t) * (-x * x / (2.0 * rw * rw)).exp();
        let g = Grid::new([64, 256], [0.14, 0.3]);
        let m_lf = measure(&g, &g.sample(|p| l(p[0], p[1])));
        let gi = Grid::new([128], [16.0]);
        let n_l = 400;
        let img = gi.sample(|p| {
            (0..n_l)
                .map(|i| {
                    let lu = -3.0 + 6.0 * (i as f64 + 0.5) / n_l as f64;
                    l(r * lu, p[0] / fpx + r * lu / focus)
                })
                .sum()
        });
        let m_img = measure(&gi, &img);
        let ss = image_space::SampleSpace::thin_lens([fpx, fpx], r, focus, 1.0).expect("valid camera");
        let sigma_s = ss.to_samples(&cov(&m_lf, [X, U]));
        let pred = image_space::image_covariance_with_windows(&sigma_s, 0.0, 0.0);
        // Pinhole rival: the same light field seen through a pinhole at the lens centre (no defocus blur).
        let pin = image_space::SampleSpace::thin_lens([fpx, fpx], 0.0, focus, 1.0).expect("valid camera");
        let pred_pin = image_space::image_covariance_with_windows(&pin.to_samples(&cov(&m_lf, [X, U])), 0.0, 0.0);
        if b == 0.0 {
            // Gaussian spectrum: the whole chain (travel shear, sample-space map, slice) is exact.
            check("depth of field", &gi, &m_img, &[[pred[0][0]]], EXACT, &[("pinhole", [[pred_pin[0][0]]])]);
        } else {
            // Textured plane: the defocus blur (1.5 px) wipes out the texture lobes (0.4 cycles/px), but
            // the single equivalent Gaussian of the three-lobe spectrum, once sliced, keeps part of their
            // variance (the mono-modal limit of §4.4). Measured: prediction 55% above the measured image
            // variance, i.e. conservative (filters smaller than needed, never blurring the texture).
            println!("textured depth of field: measured {:?}, predicted {:?}", m_img[0][0], pred[0][0]);
            assert!(pred[0][0] > m_img[0][0] && pred[0][0] < 2.0 * m_img[0][0]);
        }
    }
}

#[test]
fn frames_follow_the_operators() {
    // Frame bookkeeping (no spectrum): rotation, alignment, symmetry and projections keep orthonormal
    // right-handed frames with the documented axes.
    let mut c = Covariance::zero(LocalFrame::from_z_x([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]));
    c.rotate_frame(0.3);
    assert!((c.frame.x[0] - 0.3f64.cos()).abs() < 1e-12 && (c.frame.x[1] - 0.3f64.sin()).abs() < 1e-12);
    // A world-fixed point at old coordinates (1, 0) has new coordinates Rᵀ(1, 0) = (cos, −sin).
    assert!((crate::frequency::covariance::dot([1.0, 0.0, 0.0], c.frame.y) + 0.3f64.sin()).abs() < 1e-12);
    let o = normalize([0.2, 0.7, 0.5]);
    c.align_equator(o);
    let ot = normalize([o[0], o[1], 0.0]);
    assert!((crate::frequency::covariance::dot(c.frame.x, ot) - 1.0).abs() < 1e-12);
    let n = normalize([0.1, -0.3, 1.0]);
    let mut d = Covariance::zero(LocalFrame::from_z(normalize([0.3, 0.2, -1.0])));
    d.project_on_surface(n);
    assert!(crate::frequency::covariance::dot(d.frame.x, n).abs() < 1e-12);
    assert!((crate::frequency::covariance::dot(d.frame.z, n) + 1.0).abs() < 1e-12);
    d.symmetry();
    assert!((crate::frequency::covariance::dot(d.frame.z, n) - 1.0).abs() < 1e-12);
    let out = normalize([-0.4, 0.1, 1.0]);
    d.project_from_surface(out);
    assert!((crate::frequency::covariance::dot(d.frame.z, out) - 1.0).abs() < 1e-12);
    for f in [c.frame, d.frame] {
        let cr = crate::frequency::covariance::cross(f.x, f.y);
        for k in 0..3 {
            assert!((cr[k] - f.z[k]).abs() < 1e-12);
        }
    }
}

#[test]
fn windows_are_finite_and_only_where_they_apply() {
    let fr = frame();
    // Critical angle: only from the denser side, growing as the incidence approaches θ_c.
    let mut a = Covariance::zero(fr);
    a.refract_specular(1.0, 1.5, 0.8, 0.9);
    assert_eq!(a.m[U][U], 0.0);
    let theta_c = (1.0f64 / 1.5).asin();
    let mut far = Covariance::zero(fr);
    far.refract_specular(1.5, 1.0, (theta_c - 0.3).cos(), 0.5);
    let mut near = Covariance::zero(fr);
    near.refract_specular(1.5, 1.0, (theta_c - 0.01).cos(), 0.5);
    assert!(near.m[U][U] > 10.0 * far.m[U][U] && far.m[U][U] > 0.0);
    let mut at = Covariance::zero(fr);
    at.refract_specular(1.5, 1.0, theta_c.cos(), 0.0);
    assert!(at.m.iter().flatten().all(|v| v.is_finite()));
    // Cosine at grazing incidence: the horizon window dominates, finite.
    let mut g = Covariance::zero(fr);
    g.cosine(1e-9);
    let mut n0 = Covariance::zero(fr);
    n0.cosine(1.0);
    assert!(g.m[U][U].is_finite() && g.m[U][U] > 100.0 * n0.m[U][U]);
    assert!((n0.m[V][V] - 1.0 / (4.0 * PI * PI)).abs() < 1e-15);
}

#[test]
fn oblique_curved_mirror_needs_the_incidence_cosine() {
    // 4D (x, y, θ, φ), 32 samples per axis. Convex spherical mirror (radius 1/κ, top at the origin,
    // normal +z), incoming central ray at θ_i = 50° in the (y, z) plane. The outgoing field, in the frame
    // the chain ends with, is traced exactly: each outgoing ray is intersected with the sphere, reflected
    // about the true normal, and its incoming coordinates are read on the plane ⊥ d through the origin.
    // Predicted: project → curvature_at_incidence → symmetry → curvature_at_incidence → back-project.
    let kappa = 1.0;
    let rs = 1.0 / kappa;
    let th = 50f64.to_radians();
    let (st, ct) = th.sin_cos();
    let d = [0.0, st, -ct];
    let xr = [1.0, 0.0, 0.0];
    let yr = crate::frequency::covariance::cross(d, xr);
    let refl = [0.0, st, ct];
    let dot = crate::frequency::covariance::dot;
    // The field must be small against the mirror radius (first order): with twice these standard
    // deviations the in-plane second-order terms (travel between the tangent planes and the surface,
    // sag of the sphere) already reach 7% of Σ_yy, and 39% at four times.
    let g_in = Grid::new([32, 32, 32, 32], [0.09, 0.09, 0.15, 0.15]);
    let ci = inv(&[[0.0003, 0.0, 0.0001, 0.0], [0.0, 0.0003, 0.0, -0.0001], [0.0001, 0.0, 0.0009, 0.0], [0.0, -0.0001, 0.0, 0.0009]]);
    let l = |p: &[f64; 4]| gaussian(&ci, p);
    let m_in = measure(&g_in, &g_in.sample(l));
    let run = |with_cos: bool| {
        let mut c = Covariance::from_matrix(embed(&m_in, [X, Y, U, V]), LocalFrame { x: xr, y: yr, z: d });
        let n = [0.0, 0.0, 1.0];
        let cos_i = c.project_on_surface(n);
        let k = [[kappa, 0.0], [0.0, kappa]];
        let cf = if with_cos { cos_i } else { 1.0 };
        c.curvature_at_incidence(&k, cf);
        c.symmetry();
        c.curvature_at_incidence(&curvature_after_symmetry(&k), cf);
        c.project_from_surface(refl);
        c
    };
    let c = run(true);
    let fr = c.frame;
    // Grid extents: 5 standard deviations of the predicted primal field (the guards in `measure` check
    // that this is enough; the choice does not bias the measurement).
    let pc: Mat<4> = inv(&linalg::scale(&extract(&c.m, [X, Y, U, V]), 4.0 * PI * PI));
    let half = [0, 1, 2, 3].map(|i| 5.0 * pc[i][i].sqrt());
    println!("output grid half-widths {half:?}");
    let g = Grid::new([32, 32, 32, 32], half);
    let traced = |p: &[f64; 4]| {
        let o = [p[0] * fr.x[0] + p[1] * fr.y[0], p[0] * fr.x[1] + p[1] * fr.y[1], p[0] * fr.x[2] + p[1] * fr.y[2]];
        let w = normalize([fr.z[0] + p[2] * fr.x[0] + p[3] * fr.y[0], fr.z[1] + p[2] * fr.x[1] + p[3] * fr.y[1], fr.z[2] + p[2] * fr.x[2] + p[3] * fr.y[2]]);
        // Sphere centre (0, 0, −rs): |o + s w − c|² = rs², root nearest to s = 0.
        let oc = [o[0], o[1], o[2] + rs];
        let b = dot(oc, w);
        let cc = dot(oc, oc) - rs * rs;
        let disc = b * b - cc;
        if disc < 0.0 {
            return 0.0;
        }
        let s1 = -b + disc.sqrt();
        let s2 = -b - disc.sqrt();
        let s = if s1.abs() < s2.abs() { s1 } else { s2 };
        let pt = [o[0] + s * w[0], o[1] + s * w[1], o[2] + s * w[2]];
        let m = normalize([pt[0], pt[1], pt[2] + rs]);
        let k2 = 2.0 * dot(w, m);
        let wi = [w[0] - k2 * m[0], w[1] - k2 * m[1], w[2] - k2 * m[2]];
        let si = -dot(pt, d) / dot(wi, d);
        let q = [pt[0] + si * wi[0], pt[1] + si * wi[1], pt[2] + si * wi[2]];
        let wd = dot(wi, d);
        l(&[dot(q, xr), dot(q, yr), dot(wi, xr) / wd, dot(wi, yr) / wd])
    };
    let m_out = measure(&g, &g.sample(traced));
    let dims = [X, Y, U, V];
    let literal = run(false);
    // Tolerance 3%: exact sphere geometry vs first order over the ±4σ support (|δx|·κ ≤ 0.1, |δθ| ≤ 0.12).
    check("oblique curved mirror", &g, &m_out, &extract(&c.m, dims), 0.03, &[("3.36 without the cosine", extract(&literal.m, dims))]);
}

#[test]
fn rough_transmission_lobe_matches_measured_at_normal_incidence() {
    // In-plane, normal incidence from air (η_i = 1) into glass (η_o = 1.5): the BTDF lobe seen on the
    // transmitted tangent coordinate u is D(tan θ_h) with the exact generalised half vector
    // h ∝ −(η_i ω_i + η_o ω_o) (Walter et al. 2007); the Jacobian and Fresnel factors vary slowly and
    // are not part of the equivalent lobe. Predicted: microfacet_transmission with
    // scale = η_o/|η_i ω_i + η_o ω_o| = η_o/(η_o − η_i) = 3. Tolerance 2% (lobe truncation, as for
    // reflection).
    let (eta_i, eta_o) = (1.0f64, 1.5f64);
    for alpha in [0.03f64, 0.06] {
        let grid = Grid::new([4096], [30.0 * alpha]);
        let tan_h = |u: f64| {
            let wo = normalize([u, 0.0, -1.0]);
            let h = [-(eta_o * wo[0]), 0.0, -(eta_i + eta_o * wo[2])];
            (h[0] / h[2]).abs()
        };
        let beck = grid.sample(|p| (-(tan_h(p[0]) / alpha).powi(2)).exp());
        let m = measure(&grid, &beck)[0][0];
        let pred = BrdfSpectrum::microfacet_transmission(alpha, false, eta_o / (eta_o - eta_i)).cov[0][0];
        let reflection_like = BrdfSpectrum::beckmann(alpha, alpha, 1.0).cov[0][0];
        println!("rough transmission alpha {alpha}: measured {m}, predicted {pred}, reflection's 1/2 scale {reflection_like}");
        assert!((m - pred).abs() < 0.02 * pred);
        assert!((m - reflection_like).abs() > 0.5 * m);
    }
}
