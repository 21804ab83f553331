//! Lobe spectra: the lobe reported for the lobe a sample used, and the outgoing-angle spectra measured on
//! the BSDFs' own `eval` (windowed FFT, amplitude covariance: crate::probe::measure).
use super::blendbsdf::BlendBsdf;
use super::chi2::test_si;
use super::diffuse::Diffuse;
use super::microfacet::MicrofacetType;
use super::phong::Phong;
use super::plastic::Plastic;
use super::roughconductor::RoughConductor;
use super::roughplastic::RoughPlastic;
use super::{Bsdf, BsdfFlags, LobeSpectrum, TransportMode};
use crate::math::{vec2, vec3, Color, Vec3};
use crate::probe::measure::{amplitude, border_fraction, spectrum_moments, whitened_error, Grid};
use crate::textures::{ColorParam, FloatParam};
use std::sync::Arc;

fn grey(v: f32) -> ColorParam {
    ColorParam::Constant(Color::splat(v))
}

fn rough_conductor(ty: MicrofacetType, alpha: f32) -> RoughConductor {
    // eta 0, k 1: the ideal mirror (Fresnel 1), so the lobe is D·G/(4 cos θ) only.
    RoughConductor {
        ty,
        alpha_u: FloatParam::Constant(alpha),
        alpha_v: FloatParam::Constant(alpha),
        sample_visible: true,
        eta: grey(0.0),
        k: grey(1.0),
        specular_reflectance: None,
    }
}

/// Samples `bsdf` on a 32×32 grid of random numbers (u1 sweeping [0, 1)) and checks, per sample, that
/// the lobe spectrum reported for the sampled lobe is `expect(lobe)`; returns the lobes seen.
fn check_sampled(bsdf: &dyn Bsdf, wi: Vec3, expect: impl Fn(BsdfFlags) -> LobeSpectrum) -> Vec<BsdfFlags> {
    let si = test_si();
    let mut seen = Vec::new();
    for i in 0..32 {
        for j in 0..32 {
            let u1 = (i as f32 + 0.5) / 32.0;
            let u2 = vec2((j as f32 + 0.5) / 32.0, ((i * 7 + j * 13) % 32) as f32 / 32.0 + 0.01);
            let Some(s) = bsdf.sample(&si, wi, u1, u2, TransportMode::Radiance) else { continue };
            assert_eq!(bsdf.lobe_spectrum(&si, s.lobe), expect(s.lobe), "lobe {:?}", s.lobe);
            if !seen.contains(&s.lobe) {
                seen.push(s.lobe);
            }
        }
    }
    seen
}

#[test]
fn plastic_reports_the_sampled_lobe() {
    let wi = vec3(0.3, 0.1, 0.9).normalize();
    let p = Plastic::new(1.5, grey(0.5), None, false);
    let seen = check_sampled(&p, wi, |l| {
        if l == BsdfFlags::DELTA_REFLECTION {
            LobeSpectrum::Specular
        } else {
            LobeSpectrum::Diffuse
        }
    });
    assert_eq!(seen.len(), 2, "both lobes sampled: {seen:?}");
    // A connection gets the coating (conservative).
    assert_eq!(p.lobe_spectrum(&test_si(), p.flags()), LobeSpectrum::Specular);

    let rp = RoughPlastic::new(MicrofacetType::Ggx, 0.2, true, 1.5, grey(0.5), None, false);
    let coat = LobeSpectrum::Microfacet { distribution: MicrofacetType::Ggx, alpha_u: 0.2, alpha_v: 0.2 };
    let seen = check_sampled(&rp, wi, |l| if l == BsdfFlags::GLOSSY_REFLECTION { coat } else { LobeSpectrum::Diffuse });
    assert_eq!(seen.len(), 2, "both lobes sampled: {seen:?}");
    assert_eq!(rp.lobe_spectrum(&test_si(), rp.flags()), coat);
}

#[test]
fn phong_reports_the_sampled_lobe() {
    let p = Phong::new(FloatParam::Constant(40.0), grey(0.4), grey(0.4));
    let seen = check_sampled(&p, vec3(0.2, 0.0, 1.0).normalize(), |l| {
        if l == BsdfFlags::GLOSSY_REFLECTION {
            LobeSpectrum::Phong { exponent: 40.0 }
        } else {
            LobeSpectrum::Diffuse
        }
    });
    assert_eq!(seen.len(), 2);
}

#[test]
fn blend_reports_the_component_that_was_sampled() {
    let wi = vec3(0.3, 0.1, 0.9).normalize();
    let glossy = LobeSpectrum::Microfacet { distribution: MicrofacetType::Beckmann, alpha_u: 0.3, alpha_v: 0.3 };
    for w in [0.2, 0.8] {
        // Only the conductor has a glossy lobe, only the diffuse BSDF a diffuse one.
        let b = BlendBsdf {
            weight: FloatParam::Constant(w),
            bsdfs: [Arc::new(Diffuse { reflectance: grey(0.5) }), Arc::new(rough_conductor(MicrofacetType::Beckmann, 0.3))],
        };
        let seen = check_sampled(&b, wi, |l| if l == BsdfFlags::GLOSSY_REFLECTION { glossy } else { LobeSpectrum::Diffuse });
        assert_eq!(seen.len(), 2, "w = {w}: {seen:?}");
        // A connection: the weight-dominant component.
        let expect = if w > 0.5 { glossy } else { LobeSpectrum::Diffuse };
        assert_eq!(b.lobe_spectrum(&test_si(), b.flags()), expect);
    }
    // Both components glossy: the one more likely sampled (weight w picks BSDF 1).
    let phong = LobeSpectrum::Phong { exponent: 40.0 };
    for (w, expect) in [(0.2, phong), (0.8, glossy)] {
        let b = BlendBsdf {
            weight: FloatParam::Constant(w),
            bsdfs: [
                Arc::new(Phong::new(FloatParam::Constant(40.0), grey(0.5), grey(0.0))),
                Arc::new(rough_conductor(MicrofacetType::Beckmann, 0.3)),
            ],
        };
        assert_eq!(b.lobe_spectrum(&test_si(), BsdfFlags::GLOSSY_REFLECTION), expect);
    }
}

/// Tangent frame of the mirror direction of `w_in`: `r`, `e1` in the plane of incidence, `e2` across it.
fn mirror_frame(w_in: Vec3) -> (Vec3, Vec3, Vec3) {
    let r = vec3(-w_in.x, -w_in.y, w_in.z);
    let e2 = if w_in.x.abs() + w_in.y.abs() < 1e-6 { Vec3::Y } else { Vec3::Z.cross(r).normalize() };
    let e1 = e2.cross(r).normalize();
    (r, e1, e2)
}

/// Amplitude covariance of the lobe `eval(w_out, w_in)` on the tangent offsets `(δθ, δφ)` of `w_out` about
/// the mirror direction of `w_in` (the outgoing angle in light-to-sensor order).
fn measured_lobe(bsdf: &dyn Bsdf, w_in: Vec3, half: f64, n: usize) -> ([[f64; 2]; 2], Grid<2>) {
    measured_lobe_about(bsdf, w_in, mirror_frame(w_in), half, n)
}

/// The same about the centre `r` of tangent frame `(e1, e2)`.
fn measured_lobe_about(bsdf: &dyn Bsdf, w_in: Vec3, (r, e1, e2): (Vec3, Vec3, Vec3), half: f64, n: usize) -> ([[f64; 2]; 2], Grid<2>) {
    let si = test_si();
    let grid = Grid::new([n, n], [half, half]);
    let data = grid.sample(|p| {
        let w_out = (r + e1 * p[0] as f32 + e2 * p[1] as f32).normalize();
        bsdf.eval(&si, w_out, w_in, TransportMode::Radiance).r as f64
    });
    assert!(border_fraction(&grid, &data, [true, true]) < 2e-3, "lobe truncated by the grid");
    let m = spectrum_moments(&grid, &amplitude(&grid, &data), false, 0.0);
    assert!(m.near_nyquist < 2e-3, "spectrum not resolved");
    (m.cov, grid)
}

#[test]
fn microfacet_outgoing_spectrum_matches_the_measured_lobe() {
    // The lobe measured on RoughConductor::eval (ideal mirror Fresnel), at normal and oblique incidence,
    // against LobeSpectrum::outgoing_spectrum. Besides D the eval carries G and 1/(4 cos θ_out), smooth
    // factors over the lobe's width, and the half-angle map is first order: tolerance 5% (whitened
    // Frobenius). The across-plane factor 1/(2 cos θ_d) is what the oblique case checks: without it the
    // φφ variance would be off by cos²θ_d (−41% at 40°), rejected below.
    for (ty, alpha, n) in [(MicrofacetType::Beckmann, 0.05f32, 128), (MicrofacetType::Ggx, 0.02, 256)] {
        let b = rough_conductor(ty, alpha);
        for theta in [0.0f32, 40f32.to_radians()] {
            let w_in = vec3(theta.sin(), 0.0, theta.cos());
            let (m, grid) = measured_lobe(&b, w_in, 0.8, n);
            let lobe = b.lobe_spectrum(&test_si(), BsdfFlags::GLOSSY_REFLECTION);
            let (_, e1, _) = mirror_frame(w_in);
            let w_out = vec3(-w_in.x, -w_in.y, w_in.z);
            let p = lobe.outgoing_spectrum(w_in, w_out).cov;
            let err = whitened_error(&grid, &m, &p);
            println!("{ty:?} α={alpha} θ={theta:.2}: measured {m:?} predicted {p:?} error {err:.4} (e1 {e1:?})");
            assert!(err < 0.05, "{ty:?} θ={theta}: error {err}");
            if theta > 0.0 {
                // The competing reading (no across-plane foreshortening, cos θ_d = 1).
                let flat = crate::frequency::operators::BrdfSpectrum::half_angle(
                    &[[p[0][0] * 4.0, 0.0], [0.0, p[0][0] * 4.0]],
                    1.0,
                )
                .cov;
                assert!(whitened_error(&grid, &m, &flat) > 0.25, "cos θ_d = 1 not rejected");
            }
        }
    }
}

#[test]
fn anisotropic_microfacet_spectrum_is_rotated_into_the_plane_of_incidence() {
    // Beckmann α_u = 0.04, α_v = 0.08 seen from azimuth 30° at 40°: the half-vector covariance rotated by
    // the plane's azimuth gives the off-diagonal term; first order in the rotation: tolerance 5%. The
    // unrotated diagonal (as if the plane were along s) is rejected.
    let b = RoughConductor { alpha_u: FloatParam::Constant(0.04), alpha_v: FloatParam::Constant(0.08), ..rough_conductor(MicrofacetType::Beckmann, 0.0) };
    let (theta, phi) = (40f32.to_radians(), 30f32.to_radians());
    let w_in = vec3(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
    let (m, grid) = measured_lobe(&b, w_in, 0.8, 160);
    let lobe = b.lobe_spectrum(&test_si(), BsdfFlags::GLOSSY_REFLECTION);
    let p = lobe.outgoing_spectrum(w_in, vec3(-w_in.x, -w_in.y, w_in.z)).cov;
    let err = whitened_error(&grid, &m, &p);
    println!("anisotropic: measured {m:?} predicted {p:?} error {err:.4}");
    assert!(err < 0.05, "error {err}");
    assert!(p[0][1].abs() > 0.1 * p[0][0], "the case has a real off-diagonal term");
    let unrotated = crate::frequency::operators::BrdfSpectrum::beckmann(0.04, 0.08, theta as f64).cov;
    assert!(whitened_error(&grid, &m, &unrotated) > 0.25);
}

#[test]
fn phong_outgoing_spectrum_matches_the_measured_lobe() {
    // Phong::eval (specular only) about the mirror direction; the lobe is exactly cosˢ of the angle to
    // the mirror direction times cos θ_in (constant here): tolerance 3% (the B.5 value is its second-order
    // expansion, tested at s = 200 where cosˢ α ≈ e^{−sα²/2} holds to 1% in variance).
    let s = 200.0;
    let b = Phong::new(FloatParam::Constant(s), grey(1.0), grey(0.0));
    for theta in [0.0f32, 30f32.to_radians()] {
        let w_in = vec3(theta.sin(), 0.0, theta.cos());
        let (m, grid) = measured_lobe(&b, w_in, 0.6, 96);
        let p = b.lobe_spectrum(&test_si(), BsdfFlags::GLOSSY_REFLECTION).outgoing_spectrum(w_in, vec3(-w_in.x, 0.0, w_in.z)).cov;
        let err = whitened_error(&grid, &m, &p);
        println!("Phong s={s} θ={theta:.2}: measured {m:?} predicted {p:?} error {err:.4}");
        assert!(err < 0.03, "θ={theta}: error {err}");
    }
}

#[test]
fn rough_transmission_outgoing_spectrum_matches_the_measured_lobe() {
    // RoughDielectric::eval through the interface at normal incidence, light entering the denser side
    // (w_in = +z, sensor inside: w_out about −z) and leaving it (w_in = −z), both tangent axes. The
    // generalised half-vector map is exact to first order here; G and the Jacobian are smooth over the
    // lobe: tolerance 3%. Treating it as a reflection lobe (scale 1/2) is rejected.
    let (alpha, eta) = (0.05f32, 1.5f32);
    let b = super::roughdielectric::RoughDielectric {
        eta,
        ty: MicrofacetType::Beckmann,
        alpha_u: FloatParam::Constant(alpha),
        alpha_v: FloatParam::Constant(alpha),
        sample_visible: true,
        specular_reflectance: None,
        specular_transmittance: None,
    };
    for (w_in, half) in [(Vec3::Z, 0.12), (-Vec3::Z, 0.5)] {
        let w_out = -w_in;
        let (m, grid) = measured_lobe_about(&b, w_in, (w_out, Vec3::X, Vec3::Y), half, 128);
        let lobe = b.lobe_spectrum(&test_si(), BsdfFlags::GLOSSY_TRANSMISSION);
        let p = lobe.outgoing_spectrum(w_in, w_out).cov;
        let err = whitened_error(&grid, &m, &p);
        println!("transmission w_in={w_in:?}: measured {m:?} predicted {p:?} error {err:.4}");
        assert!(err < 0.03, "error {err}");
        let refl = LobeSpectrum::Microfacet { distribution: MicrofacetType::Beckmann, alpha_u: alpha, alpha_v: alpha };
        assert!(whitened_error(&grid, &m, &refl.outgoing_spectrum(w_in, w_in).cov) > 0.15);
    }
}

fn checker(c0: f32, c1: f32, scale: f32) -> Arc<dyn crate::textures::Texture> {
    use crate::textures::{checkerboard::Checkerboard, UvTransform};
    Arc::new(Checkerboard { color0: Color::splat(c0), color1: Color::splat(c1), to_uv: UvTransform([[scale, 0.0, 0.0], [0.0, scale, 0.0]]) })
}

#[test]
fn texture_spectra_follow_the_sampled_lobe() {
    // The composition rules (which texture modulates which lobe, property 6 for products); each texture's
    // own spectrum is measured in textures::spectrum.
    use crate::frequency::linalg::add;
    let si = test_si();
    let (kd, ks) = (checker(0.8, 0.2, 2.0), checker(0.9, 0.5, 5.0));
    let sd = ColorParam::Texture(kd.clone()).spectrum(&si).unwrap();
    let ss = ColorParam::Texture(ks.clone()).spectrum(&si).unwrap();
    assert!(ss[0][0] > 2.0 * sd[0][0], "distinct textures");
    let p = Plastic::new(1.5, ColorParam::Texture(kd.clone()), Some(ColorParam::Texture(ks.clone())), false);
    assert_eq!(p.texture_spectrum(&si, BsdfFlags::DIFFUSE_REFLECTION), Some(sd));
    assert_eq!(p.texture_spectrum(&si, BsdfFlags::DELTA_REFLECTION), Some(ss));
    let d = Diffuse { reflectance: grey(0.5) };
    assert_eq!(d.texture_spectrum(&si, BsdfFlags::DIFFUSE_REFLECTION), None, "constant: no spectrum");
    // Blend: the weight texture convolved with the sampled component's texture.
    let wt = checker(0.9, 0.1, 3.0);
    let sw = FloatParam::Texture(wt.clone()).spectrum(&si).unwrap();
    let b = BlendBsdf {
        weight: FloatParam::Texture(wt),
        bsdfs: [Arc::new(Diffuse { reflectance: ColorParam::Texture(kd) }), Arc::new(rough_conductor(MicrofacetType::Ggx, 0.2))],
    };
    assert_eq!(b.texture_spectrum(&si, BsdfFlags::DIFFUSE_REFLECTION), Some(add(&sw, &sd)));
    assert_eq!(b.texture_spectrum(&si, BsdfFlags::GLOSSY_REFLECTION), Some(sw));
}

#[test]
fn textured_exponent_sharpens_the_lobe_and_adds_its_spatial_part() {
    // Varying roughness (3.50–3.51, model of Covariance::reflect_varying_roughness, measured there): a
    // checkerboard exponent 30 ± 10 (contrast ε = √2·10/30 by the texture's definition) reports the lobe
    // s(1+ε) and the spatial part a/(1+a)·Σ_τ with a = ε s/(s+1).
    let si = test_si();
    let tex = checker(40.0, 20.0, 4.0);
    let param = FloatParam::Texture(tex);
    let l = param.local_spectrum(&si).unwrap();
    assert!((l.contrast - 2f64.sqrt() * 10.0 / 30.0).abs() < 1e-9);
    // The exponent read as a scalar at si: cell (2, 2) of the 4× checker, color1 (20), since scalar reads
    // swap the squares as Mitsuba 3 does (checkerboard::tests::scalar_reads_swap_the_squares_as_mitsuba).
    let s = param.eval(&si) as f64;
    assert_eq!(s, 20.0);
    let p = Phong::new(param, grey(0.5), grey(0.0));
    let LobeSpectrum::Phong { exponent } = p.lobe_spectrum(&si, BsdfFlags::GLOSSY_REFLECTION) else { panic!() };
    assert!((exponent as f64 - s * (1.0 + l.contrast)).abs() < 1e-3, "{exponent}");
    let a = l.contrast * s / (s + 1.0);
    let expect = crate::frequency::linalg::scale(&l.cov, a / (1.0 + a));
    let got = p.texture_spectrum(&si, BsdfFlags::GLOSSY_REFLECTION).unwrap();
    assert!((got[0][0] - expect[0][0]).abs() < 1e-9 * expect[0][0] && got[0][1] == expect[0][1]);
    assert_eq!(p.texture_spectrum(&si, BsdfFlags::DIFFUSE_REFLECTION), None);
}
