//! One surface vertex of a path in light-to-sensor order: the reflection chain of
//! docs/frequency-conventions.md, refraction, and the motion of the hit object.
use crate::bsdfs::LobeSpectrum;
use crate::frequency::covariance::{cross, dot, lin, Covariance, LocalFrame, Vec3d};
use crate::frequency::linalg::Mat2;
use crate::frequency::operators::{BrdfSpectrum, RigidMotion};
use std::f64::consts::PI;

/// How the light leaves a vertex (the lobe of the BSDF that carries it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scattering {
    /// Smooth lobe (diffuse, glossy, rough transmission) with its spectrum.
    Smooth(LobeSpectrum),
    /// Perfect mirror or specular refraction (no angular filtering, no cosine).
    Delta,
    /// Null interface: the light passes straight through, unchanged.
    Null,
}

/// A surface vertex as the covariance chain needs it.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceVertex {
    pub p: Vec3d,
    /// Shading frame (`n` outward as the shape defines it).
    pub s: Vec3d,
    pub t: Vec3d,
    pub n: Vec3d,
    /// Shape operator in the shading frame `(s, t)` (`SurfaceInteraction::curvature_tensor`).
    pub kappa: Mat2,
    /// Velocity and angular velocity of the hit object at `p` (None: static).
    pub motion: Option<(Vec3d, Vec3d)>,
    /// Relative index of refraction of the side the camera path left towards over the side it came
    /// from (`BsdfSample::eta` of the continuation; 1 when unknown or for reflection).
    pub eta: f64,
}

/// `kappa` (in `(s, t)`) re-expressed in the frame's `(x, y)` axes, which lie in the tangent plane.
fn kappa_in_frame(k: &Mat2, v: &SurfaceVertex, f: &LocalFrame) -> Mat2 {
    let r = [[dot(f.x, v.s), dot(f.y, v.s)], [dot(f.x, v.t), dot(f.y, v.t)]];
    let mut out = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            let mut acc = 0.0;
            for a in 0..2 {
                for b in 0..2 {
                    acc += r[a][i] * k[a][b] * r[b][j];
                }
            }
            out[i][j] = acc;
        }
    }
    out
}

fn neg(a: Vec3d) -> Vec3d {
    [-a[0], -a[1], -a[2]]
}

/// The half-vector spectrum covariance of a microfacet lobe (GGX matched at the peak, see
/// `BrdfSpectrum::ggx`), `diag(1/(π²α²))` in `(s, t)`, re-expressed in the frame's `(x, y)`.
fn half_vector_cov(alpha_u: f64, alpha_v: f64, v: &SurfaceVertex, f: &LocalFrame) -> Mat2 {
    let h = |a: f64| 1.0 / (PI * PI * a.max(1e-4).powi(2));
    kappa_in_frame(&[[h(alpha_u), 0.0], [0.0, h(alpha_v)]], v, f)
}

fn motion_of(v: &SurfaceVertex, f: &LocalFrame) -> Option<RigidMotion> {
    v.motion.map(|(vel, omega)| RigidMotion::of_rigid_body(vel, omega, v.p, v.p, f))
}

/// Applies the vertex to `c`: the light arrives travelling along `w_in` (unit, towards the surface) and
/// leaves along `w_out` (unit, away from it, towards the camera end of the path). On return the frame
/// is the one of the leaving ray (`z = w_out`).
///
/// Reflection (docs/frequency-conventions.md): `project_on_surface(n)` → [motion into the object's frame]
/// → `curvature_at_incidence(κ)` → `symmetry` → `curvature_at_incidence(κ re-expressed)` → for smooth
/// lobes: `align_equator` with the plane of incidence and `cosine`, `align_equator(w_out)` and the lobe
/// product → [motion back] → `project_from_surface(w_out)`. `κ` is the shape operator relative to the
/// normal facing the incoming light (a back-side hit sees `−κ`).
///
/// Transmission: `project_on_surface` → [motion] → `curvature_at_incidence(κ, cos i)` (into the frame of
/// the tilted normal) → `align_equator(w_out)` → `refract_specular` (→ cosine and the lobe product for
/// rough/diffuse transmission) → `curvature_at_incidence(−κ, cos t)` (back out of the tilted frame; a
/// model, not measured) → [motion back] → `project_from_surface(w_out)`. The light's indices are
/// `η_i = eta` (the camera path's continuation side, where the light comes from) and `η_t = 1`.
pub fn scatter(c: &mut Covariance, v: &SurfaceVertex, w_in: Vec3d, w_out: Vec3d, how: Scattering) {
    if how == Scattering::Null {
        return;
    }
    let cos_i = c.project_on_surface(v.n);
    if let Some(m) = motion_of(v, &c.frame) {
        c.motion(&m.inverse());
    }
    // Normal facing the incoming light: −z after the projection.
    let facing_front = dot(v.n, c.frame.z) < 0.0;
    let k = if facing_front { v.kappa } else { [[-v.kappa[0][0], -v.kappa[0][1]], [-v.kappa[1][0], -v.kappa[1][1]]] };
    let reflection = dot(w_out, c.frame.z) < 0.0;
    let cos_o = dot(w_out, v.n).abs();
    let k1 = kappa_in_frame(&k, v, &c.frame);
    c.curvature_at_incidence(&k1, cos_i);
    if reflection {
        c.symmetry();
        let k2 = kappa_in_frame(&k, v, &c.frame);
        c.curvature_at_incidence(&k2, cos_i);
        if let Scattering::Smooth(lobe) = how {
            let to_light = neg(w_in);
            c.align_equator(to_light);
            c.cosine(cos_i);
            c.align_equator(w_out);
            let cos_d = (0.5 * (1.0 + dot(to_light, w_out))).max(0.0).sqrt();
            let spectrum = match lobe {
                LobeSpectrum::Diffuse => BrdfSpectrum::diffuse(),
                LobeSpectrum::Phong { exponent } => BrdfSpectrum::phong(exponent as f64),
                LobeSpectrum::Microfacet { alpha_u, alpha_v, .. } | LobeSpectrum::MicrofacetTransmission { alpha_u, alpha_v, .. } => {
                    BrdfSpectrum::half_angle(&half_vector_cov(alpha_u as f64, alpha_v as f64, v, &c.frame), cos_d)
                }
                LobeSpectrum::Specular => BrdfSpectrum::specular(),
            };
            c.reflect(&spectrum);
        }
    } else {
        c.align_equator(w_out);
        let (eta_i, eta_t) = (v.eta.max(1e-6), 1.0);
        c.refract_specular(eta_i, eta_t, cos_i, cos_o);
        if let Scattering::Smooth(lobe) = how {
            c.cosine(cos_i);
            let spectrum = match lobe {
                LobeSpectrum::Diffuse => BrdfSpectrum::diffuse(),
                LobeSpectrum::Phong { exponent } => BrdfSpectrum::phong(exponent as f64),
                LobeSpectrum::Microfacet { alpha_u, alpha_v, .. } | LobeSpectrum::MicrofacetTransmission { alpha_u, alpha_v, .. } => {
                    // Generalised half vector h ∝ −(η_i ω_i + η_o ω_o), both directions leaving the surface.
                    let g = lin(eta_i, neg(w_in), eta_t, w_out);
                    let len = dot(g, g).sqrt().max(1e-6);
                    let alpha = (alpha_u as f64 * alpha_v as f64).sqrt();
                    BrdfSpectrum::microfacet_transmission(alpha, true, eta_t / len)
                }
                LobeSpectrum::Specular => BrdfSpectrum::specular(),
            };
            c.refract_rough(&spectrum);
        }
        let across = cross(w_out, c.frame.z);
        c.rotate_frame_x_towards(across);
        let neg_k = [[-k[0][0], -k[0][1]], [-k[1][0], -k[1][1]]];
        let k3 = kappa_in_frame(&neg_k, v, &c.frame);
        c.curvature_at_incidence(&k3, cos_o);
    }
    if let Some(m) = motion_of(v, &c.frame) {
        c.motion(&m);
    }
    c.project_from_surface(w_out);
}
