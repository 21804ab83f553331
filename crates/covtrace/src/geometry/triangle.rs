//! Watertight ray-triangle intersection (Woop, Benthin, Wald 2013) and the per-ray constants it
//! and the box test share.
use crate::math::{Ray, Vec3};

/// Per-ray precomputation: inverse direction, octant and the shear that maps the ray to +z.
#[derive(Clone, Copy)]
pub struct RayPrep {
    pub o: Vec3,
    pub d: Vec3,
    pub inv_d: Vec3,
    pub neg: [bool; 3],
    pub k: [usize; 3],
    pub s: Vec3,
    /// The origin permuted like the direction: (o[kx], o[ky], o[kz]).
    pub ok: [f32; 3],
}

impl RayPrep {
    #[inline(always)]
    pub fn new(o: Vec3, d: Vec3) -> RayPrep {
        // Branch-free and by array index (`Vec3`'s `Index` is a match): this runs once per ray.
        let da = [d.x, d.y, d.z];
        let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
        // The dominant axis, ties resolved as `Vec3::max_dimension`.
        let kz = if ax > ay { if ax > az { 0 } else { 2 } } else if ay > az { 1 } else { 2 };
        let dz = da[kz];
        // (kz + 1, kz + 2) mod 3; swapped when the dominant component is negative (keeps the winding).
        const NEXT: [[usize; 2]; 6] = [[1, 2], [2, 1], [2, 0], [0, 2], [0, 1], [1, 0]];
        let [kx, ky] = NEXT[2 * kz + (dz < 0.0) as usize];
        let s = Vec3 { x: da[kx] / dz, y: da[ky] / dz, z: 1.0 / dz };
        // The sign bit, not `< 0`: a -0.0 component has an inverse of -inf.
        let neg = [d.x.is_sign_negative(), d.y.is_sign_negative(), d.z.is_sign_negative()];
        let oa = [o.x, o.y, o.z];
        // A zero component gives an infinite inverse; an origin on that slab plane then yields
        // 0 * inf = NaN. The box tests' max/min trees are arranged so that a NaN can only drop
        // constraints, never make the result NaN: boxes are then kept, never wrongly culled.
        RayPrep { o, d, inv_d: d.recip(), neg, k: [kx, ky, kz], s, ok: [oa[kx], oa[ky], oa[kz]] }
    }
    #[inline]
    pub fn from_ray(r: &Ray) -> RayPrep {
        RayPrep::new(r.o, r.d)
    }
}

#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}
#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// Slab test against [min, max]; the entry distance if the box overlaps (0, t_max).
/// The exit is scaled by 1 + 2γ(3) so that rounding never culls a box the ray grazes.
#[inline(always)]
pub fn box_hit(min: &[f32; 3], max: &[f32; 3], r: &RayPrep, t_max: f32) -> Option<f32> {
    let sel = |a: usize, near: bool| if r.neg[a] == near { max[a] } else { min[a] };
    let tx0 = (sel(0, true) - r.o.x) * r.inv_d.x;
    let tx1 = (sel(0, false) - r.o.x) * r.inv_d.x;
    let ty0 = (sel(1, true) - r.o.y) * r.inv_d.y;
    let ty1 = (sel(1, false) - r.o.y) * r.inv_d.y;
    let tz0 = (sel(2, true) - r.o.z) * r.inv_d.z;
    let tz1 = (sel(2, false) - r.o.z) * r.inv_d.z;
    let t0 = fmax(fmax(tx0, ty0), fmax(tz0, 0.0));
    let t1 = fmin(fmin(tx1, ty1), fmin(tz1, t_max)) * 1.000_000_8;
    if t0 <= t1 { Some(t0) } else { None }
}

/// The hit distance and barycentrics (b1, b2) of v1 and v2 if the ray hits the triangle at
/// t in (0, t_max). Edges and vertices shared by two triangles are never missed by both.
#[inline(always)]
pub fn intersect(v0: &[f32; 3], v1: &[f32; 3], v2: &[f32; 3], r: &RayPrep, t_max: f32) -> Option<(f32, f32, f32)> {
    let [kx, ky, kz] = r.k;
    let a = [v0[0] - r.o.x, v0[1] - r.o.y, v0[2] - r.o.z];
    let b = [v1[0] - r.o.x, v1[1] - r.o.y, v1[2] - r.o.z];
    let c = [v2[0] - r.o.x, v2[1] - r.o.y, v2[2] - r.o.z];
    let (ax, ay) = (a[kx] - r.s.x * a[kz], a[ky] - r.s.y * a[kz]);
    let (bx, by) = (b[kx] - r.s.x * b[kz], b[ky] - r.s.y * b[kz]);
    let (cx, cy) = (c[kx] - r.s.x * c[kz], c[ky] - r.s.y * c[kz]);
    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    if u == 0.0 || v == 0.0 || w == 0.0 {
        // Exactly on an edge in single precision: decide in double precision.
        u = (cx as f64 * by as f64 - cy as f64 * bx as f64) as f32;
        v = (ax as f64 * cy as f64 - ay as f64 * cx as f64) as f32;
        w = (bx as f64 * ay as f64 - by as f64 * ax as f64) as f32;
    }
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    let (az, bz, cz) = (r.s.z * a[kz], r.s.z * b[kz], r.s.z * c[kz]);
    let t_scaled = u * az + v * bz + w * cz;
    if det > 0.0 {
        if t_scaled <= 0.0 || t_scaled >= t_max * det {
            return None;
        }
    } else if t_scaled >= 0.0 || t_scaled <= t_max * det {
        return None;
    }
    // Division (not t_scaled * (1/det)) so the 4-wide test gives bit-identical distances.
    let t = t_scaled / det;
    if !(t > 0.0) {
        return None;
    }
    let inv = 1.0 / det;
    Some((t, v * inv, w * inv))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::vec3;

    #[test]
    fn hits_inside_misses_outside_and_reports_barycentrics() {
        let (v0, v1, v2) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let r = RayPrep::new(vec3(0.25, 0.5, 1.0), vec3(0.0, 0.0, -1.0));
        let (t, b1, b2) = intersect(&v0, &v1, &v2, &r, f32::INFINITY).expect("hit");
        assert!((t - 1.0).abs() < 1e-6 && (b1 - 0.25).abs() < 1e-6 && (b2 - 0.5).abs() < 1e-6);
        // Both windings hit (no culling).
        assert!(intersect(&v0, &v2, &v1, &r, f32::INFINITY).is_some());
        assert!(intersect(&v0, &v1, &v2, &r, 0.999).is_none(), "beyond t_max");
        let miss = RayPrep::new(vec3(0.75, 0.5, 1.0), vec3(0.0, 0.0, -1.0));
        assert!(intersect(&v0, &v1, &v2, &miss, f32::INFINITY).is_none());
        let behind = RayPrep::new(vec3(0.25, 0.5, -1.0), vec3(0.0, 0.0, -1.0));
        assert!(intersect(&v0, &v1, &v2, &behind, f32::INFINITY).is_none());
    }

    #[test]
    fn box_test_handles_axis_parallel_rays() {
        let r = RayPrep::new(vec3(0.5, 0.5, -1.0), vec3(0.0, 0.0, 1.0));
        assert_eq!(box_hit(&[0.0; 3], &[1.0; 3], &r, f32::INFINITY), Some(1.0));
        let r = RayPrep::new(vec3(1.5, 0.5, -1.0), vec3(0.0, 0.0, 1.0));
        assert_eq!(box_hit(&[0.0; 3], &[1.0; 3], &r, f32::INFINITY), None);
        assert_eq!(box_hit(&[0.0; 3], &[1.0; 3], &RayPrep::new(vec3(0.5, 0.5, -1.0), Vec3::Z), 0.5), None);
        // Negative zero components (e.g. -Vec3::Z) and origins exactly on a slab plane.
        let r = RayPrep::new(vec3(0.5, 0.5, 2.0), -Vec3::Z);
        assert_eq!(box_hit(&[0.0; 3], &[1.0; 3], &r, f32::INFINITY), Some(1.0));
        let r = RayPrep::new(vec3(0.0, 1.0, 2.0), -Vec3::Z);
        assert_eq!(box_hit(&[0.0; 3], &[1.0; 3], &r, f32::INFINITY), Some(1.0));
    }
}
