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
/// of |FFT| within `band` per axis, minus the window's own variance.
fn measure(f: impl Fn(f64, f64) -> f64, sigma: [f64; 2], band: [f64; 2], n: usize) -> (Mat2, Grid<2>) {
    let grid = Grid::new([n, n], [4.0 * sigma[0], 4.0 * sigma[1]]);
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
