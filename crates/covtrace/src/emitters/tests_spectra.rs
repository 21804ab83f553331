//! Emitter spectra measured on the emitters' own lookups (windowed FFT, amplitude covariance).
use super::envmap::EnvMap;
use super::spot::SpotLight;
use super::Emitter;
use crate::frequency::linalg::{self, Mat2};
use crate::frequency::operators::window_variance;
use crate::math::{Color, Frame, Transform, Vec3};
use crate::probe::measure::{amplitude, whitened_error, Grid};
use crate::textures::spectrum::{gaussian_window_variance, TILE};
use std::f64::consts::PI;

/// Windowed-FFT measurement of `f(a, b)` on a tangent plane: anisotropic Gaussian window `sigma`, moments
/// of |FFT| within `band` per axis, minus the window's own variance (grid of ±4σ).
fn measure(f: impl Fn(f64, f64) -> f64, sigma: [f64; 2], band: [f64; 2], n: usize) -> (Mat2, Grid<2>) {
    measure_over(f, sigma, band, n, 4.0)
}

/// [`measure`] on a grid of ±`sigmas`·σ.
fn measure_over(f: impl Fn(f64, f64) -> f64, sigma: [f64; 2], band: [f64; 2], n: usize, sigmas: f64) -> (Mat2, Grid<2>) {
    let grid = Grid::new([n, n], [sigmas * sigma[0], sigmas * sigma[1]]);
    let data = grid.sample(|p| {
        let w = (-(p[0] * p[0] / (sigma[0] * sigma[0]) + p[1] * p[1] / (sigma[1] * sigma[1])) / 2.0).exp();
        w * f(p[0], p[1])
    });
    let amp = amplitude(&grid, &data);
    let (mut tot, mut m) = (0.0, [[0.0; 2]; 2]);
    for (k, a) in amp.iter().enumerate() {
        let idx = grid.index(k);
        let fr = [grid.freq(0, idx[0]), grid.freq(1, idx[1])];
        if fr[0].abs() <= band[0] && fr[1].abs() <= band[1] {
            tot += a;
            for i in 0..2 {
                for j in 0..2 {
                    m[i][j] += a * fr[i] * fr[j];
                }
            }
        }
    }
    let m = linalg::scale(&m, 1.0 / tot);
    let w = [gaussian_window_variance(sigma[0]), gaussian_window_variance(sigma[1])];
    (linalg::psd_clamp(&[[m[0][0] - w[0], m[0][1]], [m[1][0], m[1][1] - w[1]]]), grid)
}

fn hash(x: i64, y: i64) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E3779B97F4A7C15) ^ (y as u64).wrapping_mul(0xC2B2AE3D27D4EB4F);
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58476D1CE4E5B9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn envmap_angular_spectrum_matches_the_map_measured_around_the_direction() {
    // A 512×257 lat-long map of smooth noise (σ = 1.5 grid samples in the upper half, 3 in the lower),
    // rotated by to_world. Around directions at θ = 50° and 115° the radiance (EnvMap::radiance, the
    // renderer's lookup) is sampled on the tangent plane with the tile's window (TILE/2 grid samples:
    // anisotropic in tangent units, σ_φ ∝ sin θ) and FFT'd within the grid's Nyquist band. Noise speckle,
    // tile interpolation and the tangent-plane curvature of the window (±4σ ≈ 0.4 rad): tolerance 12%
    // (whitened Frobenius). Leaving out the 1/sin θ of the azimuth is rejected (at 50°, sin θ = 0.77).
    let (w, h) = (512usize, 257usize);
    let blur = |x: f64, y: f64, s: f64| {
        let r = (3.0 * s).ceil() as i64;
        let (mut sum, mut ws) = (0.0, 0.0);
        for j in -r..=r {
            for i in -r..=r {
                let g = (-((i * i + j * j) as f64) / (2.0 * s * s)).exp();
                sum += g * hash((x as i64 + i).rem_euclid(w as i64), (y as i64 + j).clamp(0, h as i64 - 1));
                ws += g;
            }
        }
        sum / ws
    };
    let texels: Vec<Color> = (0..w * h)
        .map(|k| {
            let (x, y) = ((k % w) as f64, (k / w) as f64);
            Color::splat((0.5 + 2.0 * (blur(x, y, if y < 128.0 { 1.5 } else { 3.0 }) - 0.5)) as f32)
        })
        .collect();
    let to_world = Transform::rotate([0.3, 1.0, 0.2], 35.0).unwrap();
    let env = EnvMap::new(w as u32, h as u32, &texels, 1.0, to_world, false);
    for (theta, phi) in [(50f64, 70f64), (115.0, 200.0)] {
        let (theta, phi) = (theta.to_radians(), phi.to_radians());
        let local = Vec3 { x: (phi.sin() * theta.sin()) as f32, y: theta.cos() as f32, z: (-phi.cos() * theta.sin()) as f32 };
        let d = to_world.vector(local).normalize();
        let spec = env.angular_spectrum(d).unwrap();
        let f = Frame::from_z(d);
        let predicted = spec.in_basis(f.s, f.t);
        // The window and band are axis-aligned with (e_φ, e_θ): measure there, then rotate to (s, t).
        let sigma = [TILE as f64 / 2.0 * 2.0 * PI * theta.sin() / w as f64, TILE as f64 / 2.0 * PI / (h - 1) as f64];
        let band = [0.5 * w as f64 / (2.0 * PI * theta.sin()), 0.5 * (h - 1) as f64 / PI];
        let (m, grid) = measure(
            |a, b| env.radiance((d + spec.s * a as f32 + spec.t * b as f32).normalize()).r as f64,
            sigma,
            band,
            128,
        );
        let in_phi_theta = spec.cov;
        let err = whitened_error(&grid, &m, &in_phi_theta);
        println!("envmap θ={theta:.2}: measured {m:?} predicted {in_phi_theta:?} (in s,t {predicted:?}) error {err:.3}");
        assert!(err < 0.12, "error {err}");
        if theta.sin() > 0.8 {
            continue;
        }
        let no_sin = [[in_phi_theta[0][0] * theta.sin().powi(2), in_phi_theta[0][1] * theta.sin()], [in_phi_theta[1][0] * theta.sin(), in_phi_theta[1][1]]];
        assert!(whitened_error(&grid, &m, &no_sin) > 0.2, "1/sin θ not rejected");
    }
}

#[test]
fn spot_texture_spectrum_matches_its_falloff_measured_around_the_direction() {
    // A spot (cutoff 60°, beam 55°) with a cosine texture 1 + ½cos(2π·(40u + 12v)); SpotLight::falloff
    // measured around directions inside the beam (where the falloff is the texture only) against the
    // texture part of angular_spectrum (its cone window, a model, subtracted: radial window_variance
    // at the distance to the cutoff). A single line: 5%.
    use crate::textures::bitmap::{Bitmap, FilterType, WrapMode};
    use crate::textures::UvTransform;
    let n = 256u32;
    let texels = (0..n * n)
        .map(|k| {
            let (x, y) = (((k % n) as f64 + 0.5) / n as f64, ((k / n) as f64 + 0.5) / n as f64);
            Color::splat((1.0 + 0.5 * (2.0 * PI * (40.0 * x + 12.0 * y)).cos()) as f32)
        })
        .collect();
    let tex = std::sync::Arc::new(Bitmap::new(n, n, texels, FilterType::Bilinear, WrapMode::Repeat, UvTransform::IDENTITY));
    let frame = Frame::from_z(Vec3 { x: 0.2, y: -0.3, z: 1.0 }.normalize());
    let spot = SpotLight {
        intensity: Color::WHITE,
        position: Vec3::ZERO,
        frame,
        cutoff: 60f32.to_radians(),
        beam_width: 55f32.to_radians(),
        texture: Some(tex),
    };
    for off in [(0.0f32, 0.0f32), (0.4, -0.2)] {
        let d = (frame.n + frame.s * off.0 + frame.t * off.1).normalize();
        let spec = spot.angular_spectrum(d).unwrap();
        let theta = frame.n.dot(d).clamp(-1.0, 1.0).acos();
        let wv = window_variance((spot.cutoff - theta) as f64);
        let radial = frame.n - d * d.dot(frame.n);
        let mut tex_part = spec.cov;
        if radial.length() < 1e-4 {
            tex_part[0][0] -= wv;
            tex_part[1][1] -= wv;
        } else {
            let e = radial.normalize();
            let (a, b) = (e.dot(spec.s) as f64, e.dot(spec.t) as f64);
            tex_part = [[tex_part[0][0] - wv * a * a, tex_part[0][1] - wv * a * b], [tex_part[1][0] - wv * a * b, tex_part[1][1] - wv * b * b]];
        }
        // Window: a few periods of the pattern (the line is then resolved); band: below the texel rate
        // (256 texels per uv, ≈ 0.29 uv per radian near the axis: 37 cycles per radian at Nyquist), so the
        // bilinear replicas are left out as by the texture's definition.
        let sigma = 0.06;
        let (m, grid) = measure(|a, b| spot.falloff((d + spec.s * a as f32 + spec.t * b as f32).normalize()).r as f64, [sigma; 2], [30.0; 2], 128);
        let err = whitened_error(&grid, &m, &tex_part);
        println!("spot {off:?}: measured {m:?} predicted texture part {tex_part:?} error {err:.4}");
        assert!(err < 0.05, "error {err}");
    }
}

/// `w × h` lat-long texels from `f(x, y)` at grid coordinates (column x at u = (x + ½)/w, row y at
/// θ = π·y/(h − 1), see `envmap`).
fn latlong(w: usize, h: usize, f: impl Fn(f64, f64) -> f64) -> Vec<Color> {
    (0..w * h).map(|k| Color::splat(f((k % w) as f64, (k / w) as f64) as f32)).collect()
}

/// Local direction of grid coordinates (x, y) of a `w × h` map.
fn grid_direction(w: usize, h: usize, x: f64, y: f64) -> Vec3 {
    EnvMap::uv_to_direction(crate::math::vec2(((x + 0.5) / w as f64) as f32, (y / (h - 1) as f64) as f32))
}

#[test]
fn envmap_gaussian_blob_has_its_analytic_angular_spectrum() {
    // A Gaussian blob of σ = 3 grid samples on a black 256×129 map, rotated by to_world. In grid samples its
    // spectrum seen through the bilinear lookup is `blob_variance(σ)` per axis (moments of
    // exp(−2π²σ²Ω²)·sinc²Ω on the texel band, by the midpoint rule); a grid sample spans 2π sin θ / w
    // radians along e_φ and π/(h − 1) along e_θ, so in tangent units Σ = diag(b (w/(2π sin θ))²,
    // b ((h−1)/π)²) in the basis (e_φ, e_θ), whose directions are checked against finite differences of the
    // mapping. At the centre, 1σ off it along each axis and between tiles: 3% (a Gaussian under a Gaussian
    // window keeps its spectrum at any offset; the texture test measures ≤ 1%). Deterministic.
    let (w, h) = (256usize, 129usize);
    let (cx, cy, sigma) = (90.0f64, 44.0f64, 3.0f64);
    let texels = latlong(w, h, |x, y| (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * sigma * sigma)).exp());
    let to_world = Transform::rotate([0.3, 1.0, 0.2], 35.0).unwrap();
    let env = EnvMap::new(w as u32, h as u32, &texels, 3.0, to_world, false);
    let b = crate::textures::spectrum::tests::blob_variance(sigma);
    for (x, y) in [(cx, cy), (cx + sigma, cy), (cx, cy - sigma), (cx + 1.5, cy + 2.0)] {
        let d = to_world.vector(grid_direction(w, h, x, y)).normalize();
        let spec = env.angular_spectrum(d).unwrap();
        let theta = PI * y / (h - 1) as f64;
        let expect = [[b * (w as f64 / (2.0 * PI * theta.sin())).powi(2), 0.0], [0.0, b * ((h - 1) as f64 / PI).powi(2)]];
        let err = crate::probe::measure::relative_frobenius(&spec.cov, &expect);
        let e = 1e-3;
        let dphi = (to_world.vector(grid_direction(w, h, x + e, y)) - to_world.vector(grid_direction(w, h, x - e, y))).normalize();
        let dtheta = (to_world.vector(grid_direction(w, h, x, y + e)) - to_world.vector(grid_direction(w, h, x, y - e))).normalize();
        println!("blob at ({x}, {y}): {:?} expected {expect:?}: {err:.4}; s·e_φ {} t·e_θ {}", spec.cov, spec.s.dot(dphi), spec.t.dot(dtheta));
        assert!(err < 0.03, "({x}, {y}): {err}");
        assert!(spec.s.dot(dphi) > 0.999 && spec.t.dot(dtheta) > 0.999);
    }
}

#[test]
fn constant_envmap_has_no_angular_spectrum() {
    let env = EnvMap::new(16, 9, &vec![crate::math::rgb(0.2, 0.3, 0.4); 16 * 9], 1.0, Transform::default(), false);
    for d in [Vec3::Y, Vec3::X, Vec3 { x: 0.3, y: -0.5, z: 0.8 }.normalize()] {
        assert!(env.angular_spectrum(d).is_none());
    }
    // Not constant: a gradient has content (and the blob test bounds its size).
    let ramp = latlong(16, 9, |x, _| 1.0 + 0.01 * x);
    let env = EnvMap::new(16, 9, &ramp, 1.0, Transform::default(), false);
    assert!(env.angular_spectrum(Vec3::X).is_some());
}

/// The snooker sky's situation: a bright disc with a soft edge (radius 4 grid samples, a linear edge 1.5
/// samples wide, 1000× the sky) on a smooth sky, 256×129, centred on a tile centre (grid sample 8 + 16k).
fn sun_map() -> (EnvMap, usize, usize, f64, f64) {
    let (w, h) = (256usize, 129usize);
    let (cx, cy) = (56.0f64, 40.0f64);
    let texels = latlong(w, h, |x, y| {
        let r = ((x - cx).powi(2) + (y - cy).powi(2)).sqrt();
        let sky = 0.5 + 0.3 * (PI * y / (h - 1) as f64).cos();
        sky + 1000.0 * ((4.0 - r) / 1.5 + 0.5).clamp(0.0, 1.0)
    });
    (EnvMap::new(w as u32, h as u32, &texels, 1.0, Transform::default(), false), w, h, cx, cy)
}

#[test]
fn sun_disc_has_its_measured_content_inside_the_disc() {
    // At the sun's centre the log-radiance is flat (the estimate the tracer used before, the Hessian of the
    // log-radiance by central differences of 6e-3 rad, is ≈ 0 there), but the light field around that
    // direction carries the whole disc. Oracle: EnvMap::radiance (the renderer's lookup) sampled on the
    // tangent plane around the direction (256² points, step 1/32 of the window σ: replicas beyond 3.5 cycles
    // per sample are < 1% through sinc²) through the tile's window (TILE/2 grid samples per axis, in angle),
    // FFT, amplitude moments within the texel band. Differences: the tangent plane against the lat-long grid
    // (0.3% over the disc) and the sky under the window (10⁻³ of the disc): 5%. The log-Hessian is rejected.
    let (env, w, h, cx, cy) = sun_map();
    let d = grid_direction(w, h, cx, cy);
    let spec = env.angular_spectrum(d).unwrap();
    let theta = PI * cy / (h - 1) as f64;
    let sigma = [TILE as f64 / 2.0 * 2.0 * PI * theta.sin() / w as f64, TILE as f64 / 2.0 * PI / (h - 1) as f64];
    let band = [0.5 * w as f64 / (2.0 * PI * theta.sin()), 0.5 * (h - 1) as f64 / PI];
    let (m, grid) = measure(|a, b| env.radiance((d + spec.s * a as f32 + spec.t * b as f32).normalize()).r as f64, sigma, band, 256);
    let err = whitened_error(&grid, &m, &spec.cov);
    // The old estimate, on the same axes.
    let step = 6e-3f64;
    let ln = |a: f64, b: f64| (env.radiance((d + spec.s * a as f32 + spec.t * b as f32).normalize()).r as f64).ln();
    let l0 = ln(0.0, 0.0);
    let haa = (ln(step, 0.0) - 2.0 * l0 + ln(-step, 0.0)) / (step * step);
    let hbb = (ln(0.0, step) - 2.0 * l0 + ln(0.0, -step)) / (step * step);
    let old = [[(-haa).max(0.0) / (4.0 * PI * PI), 0.0], [0.0, (-hbb).max(0.0) / (4.0 * PI * PI)]];
    let err_old = whitened_error(&grid, &m, &old);
    println!("sun centre: measured {m:?} table {:?} error {err:.4}; log-Hessian {old:?} error {err_old:.3}", spec.cov);
    assert!(err < 0.05, "{err}");
    assert!(err_old > 0.5, "{err_old}");
}

#[test]
fn spot_ramp_spectrum_matches_its_falloff_measured_around_the_direction() {
    // Spot with cutoff 30°, beam 10°: at θ = 20° the intensity is the linear ramp (cutoff − θ)/(cutoff −
    // beam). Its measured spectrum covariance (SpotLight::falloff on the tangent plane, window σ = 0.01 rad
    // removed as measured on a constant,
    // the log-slope k = 1/(cutoff − θ) gives kσ = 0.057, so the σ → 0 limit, the log-intensity's Hessian
    // over 4π², holds to O((kσ)²) ≈ 0.3%) against angular_spectrum: k²/(4π²) radially (the ramp) and
    // k·cot θ/(4π²) across (the cone's roundness: 0.40, half the radial). 3% (whitened). Deterministic.
    let frame = Frame::from_z(Vec3 { x: 0.1, y: 0.2, z: 1.0 }.normalize());
    let spot = SpotLight { intensity: Color::WHITE, position: Vec3::ZERO, frame, cutoff: 30f32.to_radians(), beam_width: 10f32.to_radians(), texture: None };
    for az in [0.0f32, 2.0] {
        let th = 20f32.to_radians();
        let d = frame.to_world(Vec3 { x: th.sin() * az.cos(), y: th.sin() * az.sin(), z: th.cos() });
        let spec = spot.angular_spectrum(d).unwrap();
        let sigma = 0.01;
        // The content is second order in kσ: on a grid of ±8σ (truncation 1e-14; at ±4σ the border's leak
        // into the moments is 6% of the window's own covariance, i.e. 20 times the content), the window
        // removed as measured on a constant on the same grid; moments within 6 window bandwidths (the
        // falloff is f32: its rounding is a white floor that amplitude moments over the whole band of the
        // grid, 800 cycles/rad, weigh at about 5 cycles²).
        let f = |a: f64, b: f64| spot.falloff((d + spec.s * a as f32 + spec.t * b as f32).normalize()).r as f64;
        let band = [6.0 / (2.0 * PI * sigma); 2];
        let (m, grid) = measure_over(f, [sigma; 2], band, 256, 8.0);
        let (window, _) = measure_over(|_, _| 1.0, [sigma; 2], band, 256, 8.0);
        let m = linalg::sub(&m, &window);
        let err = whitened_error(&grid, &m, &spec.cov);
        let radial = window_variance((spot.cutoff - th) as f64);
        println!("spot ramp az {az}: measured {m:?} predicted {:?} (radial {radial:.4}) error {err:.4}", spec.cov);
        assert!(err < 0.03, "{err}");
    }
}
