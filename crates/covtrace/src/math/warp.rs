//! Warps from the unit square to sampling domains, with their densities.
use super::vector::{vec2, vec3, Vec2, Vec3};
use std::f32::consts::{FRAC_1_PI, FRAC_PI_2, FRAC_PI_4, PI};

/// Concentric (Shirley-Chiu) map to the unit disk.
#[inline]
pub fn square_to_uniform_disk_concentric(u: Vec2) -> Vec2 {
    let (x, y) = (2.0 * u.x - 1.0, 2.0 * u.y - 1.0);
    if x == 0.0 && y == 0.0 {
        return vec2(0.0, 0.0);
    }
    let (r, phi) = if x.abs() > y.abs() { (x, FRAC_PI_4 * (y / x)) } else { (y, FRAC_PI_2 - FRAC_PI_4 * (x / y)) };
    let (s, c) = phi.sin_cos();
    vec2(r * c, r * s)
}

#[inline]
pub fn square_to_cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = square_to_uniform_disk_concentric(u);
    let z = (1.0 - d.x * d.x - d.y * d.y).max(0.0).sqrt();
    vec3(d.x, d.y, z)
}

#[inline]
pub fn square_to_cosine_hemisphere_pdf(v: Vec3) -> f32 {
    if v.z > 0.0 { v.z * FRAC_1_PI } else { 0.0 }
}

#[inline]
pub fn square_to_uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.y;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (2.0 * PI * u.x).sin_cos();
    vec3(r * c, r * s, z)
}

pub const UNIFORM_SPHERE_PDF: f32 = 1.0 / (4.0 * PI);

/// Uniform cone around +z with cos of half-angle `cos_max`.
#[inline]
pub fn square_to_uniform_cone(u: Vec2, cos_max: f32) -> Vec3 {
    let cos_t = (1.0 - u.y) + u.y * cos_max;
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let (s, c) = (2.0 * PI * u.x).sin_cos();
    vec3(c * sin_t, s * sin_t, cos_t)
}

#[inline]
pub fn square_to_uniform_cone_pdf(cos_max: f32) -> f32 {
    1.0 / (2.0 * PI * (1.0 - cos_max))
}

/// Uniform barycentrics on a triangle (Heitz 2019's low-distortion map is not needed here).
#[inline]
pub fn square_to_uniform_triangle(u: Vec2) -> Vec2 {
    let t = (1.0 - u.x).sqrt();
    vec2(1.0 - t, u.y * t)
}

/// Standard normal pair by Box-Muller.
#[inline]
pub fn square_to_std_normal(u: Vec2) -> Vec2 {
    let r = (-2.0 * (1.0 - u.x).max(f32::MIN_POSITIVE).ln()).sqrt();
    let (s, c) = (2.0 * PI * u.y).sin_cos();
    vec2(r * c, r * s)
}

/// Power heuristic (beta = 2) for multiple importance sampling.
#[inline]
pub fn mis_power(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 == f32::INFINITY {
        return 1.0;
    }
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn disk_and_hemisphere_stay_in_domain() {
        for i in 0..33 {
            for j in 0..33 {
                let u = vec2(i as f32 / 32.0, j as f32 / 32.0);
                let d = square_to_uniform_disk_concentric(u);
                assert!(d.length() <= 1.0 + 1e-6);
                let h = square_to_cosine_hemisphere(u);
                assert!(h.z >= 0.0 && (h.length() - 1.0).abs() < 1e-5);
                let s = square_to_uniform_sphere(u);
                assert!((s.length() - 1.0).abs() < 1e-5);
            }
        }
    }
}
