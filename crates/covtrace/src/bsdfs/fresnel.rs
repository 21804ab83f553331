//! Fresnel equations and mirror/refraction directions in the local frame (Mitsuba's conventions:
//! `eta` is the interior over the exterior index, the normal is +z).
use crate::math::{vec3, Color, Vec3};

/// Unpolarised Fresnel reflectance of a dielectric interface for a direction with cosine
/// `cos_theta_i` (negative: arriving from the inside). Returns (R, cos θt, η_it, η_ti): the
/// transmitted cosine carries the sign of the far side; η_it = η_t/η_i, η_ti = 1/η_it.
/// R is 1 beyond the critical angle, 0 when the indices match.
#[inline]
pub fn fresnel_dielectric(cos_theta_i: f32, eta: f32) -> (f32, f32, f32, f32) {
    let (eta_it, eta_ti) = if cos_theta_i >= 0.0 { (eta, 1.0 / eta) } else { (1.0 / eta, eta) };
    let cos_t2 = 1.0 - (1.0 - cos_theta_i * cos_theta_i) * eta_ti * eta_ti;
    let ci = cos_theta_i.abs();
    let ct = cos_t2.max(0.0).sqrt();
    let r = if eta == 1.0 {
        0.0
    } else if ci == 0.0 {
        1.0
    } else {
        let rs = (ci - eta_it * ct) / (ci + eta_it * ct);
        let rp = (eta_it * ci - ct) / (eta_it * ci + ct);
        0.5 * (rs * rs + rp * rp)
    };
    let cos_t = if cos_theta_i >= 0.0 { -ct } else { ct };
    (r, cos_t, eta_it, eta_ti)
}

/// Unpolarised Fresnel reflectance of a conductor with complex index eta + i·k (relative to
/// the outside), for 0 ≤ cos_theta_i ≤ 1. Computed with complex arithmetic from Snell's law.
#[inline]
pub fn fresnel_conductor(cos_theta_i: f32, eta: f32, k: f32) -> f32 {
    let c = cos_theta_i.clamp(0.0, 1.0) as f64;
    let (n_re, n_im) = (eta as f64, k as f64);
    let n2 = n_re * n_re + n_im * n_im;
    if n2 == 0.0 {
        return 1.0;
    }
    // cos θt = sqrt(1 - sin²θi / n²), principal branch.
    let s2 = 1.0 - c * c;
    // 1/n² = conj(n)² / |n|⁴
    let (inv_re, inv_im) = ((n_re * n_re - n_im * n_im) / (n2 * n2), (-2.0 * n_re * n_im) / (n2 * n2));
    let (ct_re, ct_im) = csqrt(1.0 - s2 * inv_re, -s2 * inv_im);
    // n cos θt
    let (nct_re, nct_im) = (n_re * ct_re - n_im * ct_im, n_re * ct_im + n_im * ct_re);
    // r_s = (c - n cos θt)/(c + n cos θt), r_p = (n c - cos θt)/(n c + cos θt)
    let rs = cabs2(c - nct_re, -nct_im) / cabs2(c + nct_re, nct_im);
    let (nc_re, nc_im) = (n_re * c, n_im * c);
    let rp = cabs2(nc_re - ct_re, nc_im - ct_im) / cabs2(nc_re + ct_re, nc_im + ct_im);
    let r = 0.5 * (rs + rp);
    if r.is_finite() {
        r as f32
    } else {
        1.0
    }
}

/// Per-channel conductor Fresnel.
#[inline]
pub fn fresnel_conductor_rgb(cos_theta_i: f32, eta: Color, k: Color) -> Color {
    Color::from_array([
        fresnel_conductor(cos_theta_i, eta.r, k.r),
        fresnel_conductor(cos_theta_i, eta.g, k.g),
        fresnel_conductor(cos_theta_i, eta.b, k.b),
    ])
}

fn cabs2(re: f64, im: f64) -> f64 {
    re * re + im * im
}

fn csqrt(re: f64, im: f64) -> (f64, f64) {
    let m = (re * re + im * im).sqrt();
    let a = (0.5 * (m + re)).max(0.0).sqrt();
    let b = (0.5 * (m - re)).max(0.0).sqrt();
    (a, if im < 0.0 { -b } else { b })
}

/// Hemispherical average 2∫F(μ)μ dμ of the dielectric Fresnel reflectance seen from a side
/// with relative index `eta` (Mitsuba's `fresnel_diffuse_reflectance`: the fit of Egan and
/// Hilgeman 1979 for eta < 1, the polynomial fit of d'Eon and Irving 2011 otherwise).
pub fn fresnel_diffuse_reflectance(eta: f32) -> f32 {
    let inv = 1.0 / eta;
    if eta < 1.0 {
        -1.4399 * eta * eta + 0.7099 * eta + 0.6681 + 0.0636 * inv
    } else {
        // Horner in 1/eta
        let c = [0.919317f32, -3.4793, 6.75335, -7.80989, 4.98554, -1.36881];
        c.iter().rev().fold(0.0, |acc, &ci| acc * inv + ci)
    }
}

/// Mirror direction about +z.
#[inline]
pub fn reflect(wi: Vec3) -> Vec3 {
    vec3(-wi.x, -wi.y, wi.z)
}

/// Mirror direction about the unit normal `m`.
#[inline]
pub fn reflect_about(wi: Vec3, m: Vec3) -> Vec3 {
    m * (2.0 * wi.dot(m)) - wi
}

/// Refraction about +z given the signed transmitted cosine and η_ti from [`fresnel_dielectric`].
#[inline]
pub fn refract(wi: Vec3, cos_theta_t: f32, eta_ti: f32) -> Vec3 {
    vec3(-eta_ti * wi.x, -eta_ti * wi.y, cos_theta_t)
}

/// Refraction about the unit normal `m`; `cos_theta_t`, `eta_ti` from
/// `fresnel_dielectric(wi.m, eta)`.
#[inline]
pub fn refract_about(wi: Vec3, m: Vec3, cos_theta_t: f32, eta_ti: f32) -> Vec3 {
    m * (wi.dot(m) * eta_ti + cos_theta_t) - wi * eta_ti
}
