//! Analytic shapes in Mitsuba 3's canonical object spaces: unit sphere, disk (radius 1, z = 0),
//! rectangle ([-1,1]^2, z = 0), cylinder (radius 1, z in [0,1], no caps). Each is placed by an
//! affine map from its canonical space to the space of the BVH holding it.
use crate::math::transform::Mat4;
use crate::math::{vec2, vec3, Bbox3, Transform, Vec2, Vec3};
use std::f32::consts::PI;

/// Affine 3x4 matrix in single precision for per-ray transforms.
#[derive(Clone, Copy, Debug)]
pub struct Affine {
    pub m: [[f32; 4]; 3],
}

impl Affine {
    pub fn from_mat(m: &Mat4) -> Affine {
        Affine { m: std::array::from_fn(|i| std::array::from_fn(|j| m[i][j] as f32)) }
    }
    #[inline]
    pub fn point(&self, p: Vec3) -> Vec3 {
        let m = &self.m;
        vec3(
            m[0][0] * p.x + m[0][1] * p.y + m[0][2] * p.z + m[0][3],
            m[1][0] * p.x + m[1][1] * p.y + m[1][2] * p.z + m[1][3],
            m[2][0] * p.x + m[2][1] * p.y + m[2][2] * p.z + m[2][3],
        )
    }
    #[inline]
    pub fn vector(&self, v: Vec3) -> Vec3 {
        let m = &self.m;
        vec3(
            m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z,
            m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
            m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z,
        )
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Sphere,
    Disk,
    Rectangle,
    Cylinder,
}

/// One analytic primitive: `local` maps the canonical shape into BVH space.
#[derive(Clone, Debug)]
pub struct Analytic {
    pub shape: u32,
    pub kind: Kind,
    pub local: Transform,
    to_object: Affine,
    /// Sphere center and radius in BVH space (spheres stay spheres: the scale is taken uniform
    /// as Mitsuba 3 does, from the length of the transformed x axis).
    center: Vec3,
    radius: f32,
    /// Cached per-shape constants of `local` (the same f64 expressions, evaluated once):
    /// unit normal of the z = 0 plane, the rectangle's dp/du and dp/dv, and the area.
    plane_n: Vec3,
    rect_dp: [Vec3; 2],
    area: f32,
    /// Rows (m00, m01, m03) of an affine `local` (None if projective): the z = 0 plane's points
    /// with the same f64 arithmetic as `local.point`, minus the zero z and w terms.
    plane_rows: Option<[[f64; 3]; 3]>,
}

/// What the closest-hit query keeps of an analytic hit: enough to rebuild the point exactly.
pub struct LocalHit {
    pub t: f32,
}

/// Surface quantities in BVH space.
pub struct LocalSurface {
    pub p: Vec3,
    pub n: Vec3,
    pub uv: Vec2,
    pub dp_du: Vec3,
    pub dp_dv: Vec3,
    pub dn_du: Vec3,
    pub dn_dv: Vec3,
}

impl Analytic {
    pub fn new(shape: u32, kind: Kind, local: Transform) -> Analytic {
        let center = local.point(Vec3::ZERO);
        let radius = local.vector(Vec3::X).length();
        let plane_n = local.normal(Vec3::Z).normalize();
        let rect_dp = [local.vector(vec3(2.0, 0.0, 0.0)), local.vector(vec3(0.0, 2.0, 0.0))];
        let mut a = Analytic {
            shape,
            kind,
            local,
            to_object: Affine::from_mat(&local.inv),
            center,
            radius,
            plane_n,
            rect_dp,
            area: 0.0,
            plane_rows: (local.m[3] == [0.0, 0.0, 0.0, 1.0])
                .then(|| std::array::from_fn(|i| [local.m[i][0], local.m[i][1], local.m[i][3]])),
        };
        a.area = a.compute_area();
        a
    }

    pub fn bbox(&self) -> Bbox3 {
        match self.kind {
            Kind::Sphere => Bbox3 { min: self.center - Vec3::splat(self.radius), max: self.center + Vec3::splat(self.radius) },
            Kind::Disk | Kind::Rectangle => {
                self.local.bbox(&Bbox3 { min: vec3(-1.0, -1.0, 0.0), max: vec3(1.0, 1.0, 0.0) })
            }
            Kind::Cylinder => self.local.bbox(&Bbox3 { min: vec3(-1.0, -1.0, 0.0), max: vec3(1.0, 1.0, 1.0) }),
        }
    }

    /// Closest intersection with t in (0, t_max).
    #[inline(always)]
    pub fn intersect(&self, o: Vec3, d: Vec3, t_max: f32) -> Option<LocalHit> {
        match self.kind {
            Kind::Sphere => {
                let (t0, t1) = solve_sphere(o - self.center, d, self.radius)?;
                first_in_range(t0, t1, t_max, |_| true)
            }
            Kind::Disk | Kind::Rectangle => {
                let (lo, ld) = (self.to_object.point(o), self.to_object.vector(d));
                if ld.z == 0.0 {
                    return None;
                }
                let t = -lo.z / ld.z;
                if !(t > 0.0 && t < t_max) {
                    return None;
                }
                let (x, y) = (lo.x + t * ld.x, lo.y + t * ld.y);
                let inside = if self.kind == Kind::Disk { x * x + y * y <= 1.0 } else { x.abs() <= 1.0 && y.abs() <= 1.0 };
                if inside { Some(LocalHit { t }) } else { None }
            }
            Kind::Cylinder => {
                let (lo, ld) = (self.to_object.point(o), self.to_object.vector(d));
                // Circle x^2 + y^2 = 1 in the xy projection, stable form as for spheres.
                let (t0, t1) = solve_sphere(vec3(lo.x, lo.y, 0.0), vec3(ld.x, ld.y, 0.0), 1.0)?;
                first_in_range(t0, t1, t_max, |t| {
                    let z = lo.z + t * ld.z;
                    (0.0..=1.0).contains(&z)
                })
            }
        }
    }

    /// Surface data at the hit of the ray (o, d) at distance t, in BVH space, normals outward.
    pub fn surface(&self, o: Vec3, d: Vec3, t: f32) -> LocalSurface {
        match self.kind {
            Kind::Sphere => {
                let dir = (o + d * t - self.center).normalize();
                self.sphere_surface(dir)
            }
            Kind::Disk | Kind::Rectangle | Kind::Cylinder => {
                let lo = self.to_object.point(o) + self.to_object.vector(d) * t;
                self.planar_or_cylinder_surface(lo)
            }
        }
    }

    /// `local` is the unit direction from the center.
    fn sphere_surface(&self, local: Vec3) -> LocalSurface {
        let r = self.radius;
        let p = self.center + local * r;
        let theta = local.z.clamp(-1.0, 1.0).acos();
        let mut phi = local.y.atan2(local.x);
        if phi < 0.0 {
            phi += 2.0 * PI;
        }
        let rd = (local.x * local.x + local.y * local.y).sqrt();
        let (cos_phi, sin_phi) = if rd > 0.0 { (local.x / rd, local.y / rd) } else { (1.0, 0.0) };
        let dp_du = vec3(-local.y, local.x, 0.0) * (2.0 * PI * r);
        let dp_dv = vec3(local.z * cos_phi, local.z * sin_phi, -rd) * (PI * r);
        LocalSurface {
            p,
            n: local,
            uv: vec2(phi / (2.0 * PI), theta / PI),
            dp_du,
            dp_dv,
            dn_du: dp_du / r,
            dn_dv: dp_dv / r,
        }
    }

    /// The point (x, y, 0) of canonical space in BVH space, as `local.point` computes it.
    #[inline]
    fn plane_point(&self, x: f32, y: f32) -> Vec3 {
        match &self.plane_rows {
            Some(m) => {
                let (x, y) = (x as f64, y as f64);
                let r = |i: usize| (m[i][0] * x + m[i][1] * y + m[i][2]) as f32;
                vec3(r(0), r(1), r(2))
            }
            None => self.local.point(vec3(x, y, 0.0)),
        }
    }

    /// `lo`: hit point in canonical space.
    fn planar_or_cylinder_surface(&self, lo: Vec3) -> LocalSurface {
        let l = &self.local;
        match self.kind {
            Kind::Rectangle => LocalSurface {
                p: self.plane_point(lo.x, lo.y),
                n: self.plane_n,
                uv: vec2(0.5 * lo.x + 0.5, 0.5 * lo.y + 0.5),
                dp_du: self.rect_dp[0],
                dp_dv: self.rect_dp[1],
                dn_du: Vec3::ZERO,
                dn_dv: Vec3::ZERO,
            },
            Kind::Disk => {
                let r = (lo.x * lo.x + lo.y * lo.y).sqrt();
                let mut phi = lo.y.atan2(lo.x);
                if phi < 0.0 {
                    phi += 2.0 * PI;
                }
                let (s, c) = phi.sin_cos();
                LocalSurface {
                    p: self.plane_point(lo.x, lo.y),
                    n: self.plane_n,
                    uv: vec2(r, phi / (2.0 * PI)),
                    dp_du: l.vector(vec3(c, s, 0.0)),
                    dp_dv: l.vector(vec3(-s * r, c * r, 0.0) * (2.0 * PI)),
                    dn_du: Vec3::ZERO,
                    dn_dv: Vec3::ZERO,
                }
            }
            _ => {
                let rd = (lo.x * lo.x + lo.y * lo.y).sqrt().max(f32::MIN_POSITIVE);
                let (c, s) = (lo.x / rd, lo.y / rd);
                let mut phi = s.atan2(c);
                if phi < 0.0 {
                    phi += 2.0 * PI;
                }
                let z = lo.z.clamp(0.0, 1.0);
                let dp_du = l.vector(vec3(-s, c, 0.0) * (2.0 * PI));
                let dp_dv = l.vector(vec3(0.0, 0.0, 1.0));
                let radius = l.vector(vec3(c, s, 0.0)).length();
                LocalSurface {
                    p: l.point(vec3(c, s, z)),
                    n: l.normal(vec3(c, s, 0.0)).normalize(),
                    uv: vec2(phi / (2.0 * PI), z),
                    dp_du,
                    dp_dv,
                    dn_du: dp_du / radius,
                    dn_dv: Vec3::ZERO,
                }
            }
        }
    }

    /// Centre and radius in BVH space, for spheres.
    pub fn sphere(&self) -> Option<(Vec3, f32)> {
        if self.kind == Kind::Sphere { Some((self.center, self.radius)) } else { None }
    }

    /// Surface data of a sphere at the unit direction `dir` from its centre (BVH space).
    pub fn sphere_surface_at(&self, dir: Vec3) -> LocalSurface {
        self.sphere_surface(dir)
    }

    /// Surface area in BVH space (cylinders: radius from the transformed x axis, as Mitsuba 3).
    #[inline]
    pub fn area(&self) -> f32 {
        self.area
    }

    fn compute_area(&self) -> f32 {
        let l = &self.local;
        match self.kind {
            Kind::Sphere => 4.0 * PI * self.radius * self.radius,
            Kind::Rectangle => l.vector(vec3(2.0, 0.0, 0.0)).cross(l.vector(vec3(0.0, 2.0, 0.0))).length(),
            Kind::Disk => PI * l.vector(Vec3::X).cross(l.vector(Vec3::Y)).length(),
            Kind::Cylinder => 2.0 * PI * l.vector(Vec3::X).length() * l.vector(Vec3::Z).length(),
        }
    }

    /// What area sampling needs of `sample(u)`: (p, n, uv), the same expressions without the
    /// derivatives (rectangles: no per-sample matrix work beyond the point itself).
    #[inline]
    pub fn sample_point(&self, u: Vec2) -> (Vec3, Vec3, Vec2) {
        if self.kind == Kind::Rectangle {
            let (x, y) = (2.0 * u.x - 1.0, 2.0 * u.y - 1.0);
            return (self.plane_point(x, y), self.plane_n, vec2(0.5 * x + 0.5, 0.5 * y + 0.5));
        }
        let l = self.sample(u);
        (l.p, l.n, l.uv)
    }

    /// A point uniformly distributed by area (exact for the affine images of disk and
    /// rectangle; for cylinders when the cross-section stays circular).
    pub fn sample(&self, u: Vec2) -> LocalSurface {
        match self.kind {
            Kind::Sphere => self.sphere_surface(crate::math::warp::square_to_uniform_sphere(u)),
            Kind::Rectangle => self.planar_or_cylinder_surface(vec3(2.0 * u.x - 1.0, 2.0 * u.y - 1.0, 0.0)),
            Kind::Disk => {
                let d = crate::math::warp::square_to_uniform_disk_concentric(u);
                self.planar_or_cylinder_surface(vec3(d.x, d.y, 0.0))
            }
            Kind::Cylinder => {
                let (s, c) = (2.0 * PI * u.x).sin_cos();
                self.planar_or_cylinder_surface(vec3(c, s, u.y))
            }
        }
    }
}

/// Roots of |o + t d|^2 = r^2 in increasing order, numerically stable (Haines et al., Ray
/// Tracing Gems ch. 7): the discriminant is formed from the squared distance of the line to
/// the center, and the second root from Vieta's formula.
#[inline]
pub fn solve_sphere(o: Vec3, d: Vec3, r: f32) -> Option<(f32, f32)> {
    let a = d.length_squared();
    if !(a > 0.0) {
        return None;
    }
    let b = o.dot(d);
    let perp = o - d * (b / a);
    let disc = a * (r * r - perp.length_squared());
    if disc < 0.0 {
        return None;
    }
    let c = o.length_squared() - r * r;
    let q = -b - disc.sqrt().copysign(b);
    let (t0, t1) = if q == 0.0 { (0.0, 0.0) } else { (c / q, q / a) };
    Some(if t0 <= t1 { (t0, t1) } else { (t1, t0) })
}

#[inline]
fn first_in_range(t0: f32, t1: f32, t_max: f32, ok: impl Fn(f32) -> bool) -> Option<LocalHit> {
    if t0 > 0.0 && t0 < t_max && ok(t0) {
        return Some(LocalHit { t: t0 });
    }
    if t1 > 0.0 && t1 < t_max && ok(t1) {
        return Some(LocalHit { t: t1 });
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_roots_stay_accurate_far_from_the_sphere() {
        // A unit sphere seen from 1e4 away: the naive quadratic loses the near root.
        let (t0, t1) = solve_sphere(vec3(0.0, 0.0, -1.0e4), Vec3::Z, 1.0).expect("hit");
        assert!((t0 - (1.0e4 - 1.0)).abs() < 1e-3 && (t1 - (1.0e4 + 1.0)).abs() < 1e-3, "{t0} {t1}");
        assert!(solve_sphere(vec3(0.0, 1.01, -5.0), Vec3::Z, 1.0).is_none());
    }

    #[test]
    fn canonical_shapes_hit_where_expected() {
        let id = Transform::IDENTITY;
        let disk = Analytic::new(0, Kind::Disk, id);
        assert!(disk.intersect(vec3(0.75, 0.7, 1.0), -Vec3::Z, 10.0).is_none(), "outside the unit circle");
        assert_eq!(disk.intersect(vec3(0.5, 0.5, 1.0), -Vec3::Z, 10.0).map(|h| h.t), Some(1.0));
        let rect = Analytic::new(0, Kind::Rectangle, id);
        assert!(rect.intersect(vec3(0.9, -0.9, 1.0), -Vec3::Z, 10.0).is_some());
        assert!(rect.intersect(vec3(1.1, 0.0, 1.0), -Vec3::Z, 10.0).is_none());
        let cyl = Analytic::new(0, Kind::Cylinder, id);
        let h = cyl.intersect(vec3(-5.0, 0.0, 0.5), Vec3::X, 100.0).expect("side hit");
        assert!((h.t - 4.0).abs() < 1e-5);
        assert!(cyl.intersect(vec3(-5.0, 0.0, 1.5), Vec3::X, 100.0).is_none(), "above z = 1");
        // From inside, the far wall.
        let h = cyl.intersect(vec3(0.0, 0.0, 0.5), Vec3::X, 100.0).expect("inside hit");
        assert!((h.t - 1.0).abs() < 1e-5);
        let s = cyl.surface(vec3(0.0, 0.0, 0.5), Vec3::X, h.t);
        assert!((s.n - Vec3::X).length() < 1e-5 && (s.uv.y - 0.5).abs() < 1e-6);
    }
}
