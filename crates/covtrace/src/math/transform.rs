//! Affine transforms (4x4, double precision, with cached inverse) and animated transforms
//! interpolated from decomposed keyframes (translation lerp, rotation slerp, scale lerp).
use super::bbox::Bbox3;
use super::vector::{vec3, Vec3};

pub type Mat4 = [[f64; 4]; 4];

pub const IDENTITY4: Mat4 = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];

pub fn mat_mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut r = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            r[i][j] = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

pub fn transpose(a: &Mat4) -> Mat4 {
    let mut r = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            r[i][j] = a[j][i];
        }
    }
    r
}

/// Inverse by Gauss-Jordan with partial pivoting; None if singular.
pub fn mat_inverse(m: &Mat4) -> Option<Mat4> {
    let mut a = *m;
    let mut inv = IDENTITY4;
    for c in 0..4 {
        let p = (c..4).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs())).unwrap();
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        inv.swap(c, p);
        let d = 1.0 / a[c][c];
        for j in 0..4 {
            a[c][j] *= d;
            inv[c][j] *= d;
        }
        for i in 0..4 {
            if i != c {
                let f = a[i][c];
                if f != 0.0 {
                    for j in 0..4 {
                        a[i][j] -= f * a[c][j];
                        inv[i][j] -= f * inv[c][j];
                    }
                }
            }
        }
    }
    Some(inv)
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    pub m: Mat4,
    pub inv: Mat4,
}

impl Default for Transform {
    fn default() -> Self {
        Transform::IDENTITY
    }
}

impl Transform {
    pub const IDENTITY: Transform = Transform { m: IDENTITY4, inv: IDENTITY4 };

    /// From a matrix; None if it is singular.
    pub fn from_matrix(m: Mat4) -> Option<Transform> {
        if !m.iter().flatten().all(|v| v.is_finite()) {
            return None;
        }
        mat_inverse(&m).map(|inv| Transform { m, inv })
    }
    pub fn translate(v: [f64; 3]) -> Transform {
        let mut m = IDENTITY4;
        let mut inv = IDENTITY4;
        for i in 0..3 {
            m[i][3] = v[i];
            inv[i][3] = -v[i];
        }
        Transform { m, inv }
    }
    /// Scale; None if a factor is zero.
    pub fn scale(s: [f64; 3]) -> Option<Transform> {
        if s.iter().any(|&v| v == 0.0 || !v.is_finite()) {
            return None;
        }
        let mut m = IDENTITY4;
        let mut inv = IDENTITY4;
        for i in 0..3 {
            m[i][i] = s[i];
            inv[i][i] = 1.0 / s[i];
        }
        Some(Transform { m, inv })
    }
    /// Rotation by `angle_deg` degrees about `axis` (right-handed, as Mitsuba).
    pub fn rotate(axis: [f64; 3], angle_deg: f64) -> Option<Transform> {
        let l = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        if !(l > 0.0) {
            return None;
        }
        let (x, y, z) = (axis[0] / l, axis[1] / l, axis[2] / l);
        let (s, c) = angle_deg.to_radians().sin_cos();
        let t = 1.0 - c;
        let m = [
            [t * x * x + c, t * x * y - s * z, t * x * z + s * y, 0.0],
            [t * x * y + s * z, t * y * y + c, t * y * z - s * x, 0.0],
            [t * x * z - s * y, t * y * z + s * x, t * z * z + c, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        Some(Transform { m, inv: transpose(&m) })
    }
    /// Camera-to-world look-at (camera looks down +z, x left as in Mitsuba: x = up × dir).
    pub fn look_at(origin: [f64; 3], target: [f64; 3], up: [f64; 3]) -> Option<Transform> {
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let cross = |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
        let norm = |a: [f64; 3]| {
            let l = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
            if l > 1e-300 && l.is_finite() { Some([a[0] / l, a[1] / l, a[2] / l]) } else { None }
        };
        let dir = norm(sub(target, origin))?;
        let left = norm(cross(norm(up)?, dir))?;
        let new_up = cross(dir, left);
        let m = [
            [left[0], new_up[0], dir[0], origin[0]],
            [left[1], new_up[1], dir[1], origin[1]],
            [left[2], new_up[2], dir[2], origin[2]],
            [0.0, 0.0, 0.0, 1.0],
        ];
        Transform::from_matrix(m)
    }
    /// `self` applied after `first` (i.e. self * first).
    pub fn compose(&self, first: &Transform) -> Transform {
        Transform { m: mat_mul(&self.m, &first.m), inv: mat_mul(&first.inv, &self.inv) }
    }
    pub fn inverse(&self) -> Transform {
        Transform { m: self.inv, inv: self.m }
    }
    pub fn is_identity(&self) -> bool {
        self.m == IDENTITY4
    }
    #[inline]
    pub fn point(&self, p: Vec3) -> Vec3 {
        apply_point(&self.m, p)
    }
    #[inline]
    pub fn vector(&self, v: Vec3) -> Vec3 {
        apply_vector(&self.m, v)
    }
    /// Normals transform by the inverse transpose.
    #[inline]
    pub fn normal(&self, n: Vec3) -> Vec3 {
        let m = &self.inv;
        let (x, y, z) = (n.x as f64, n.y as f64, n.z as f64);
        vec3(
            (m[0][0] * x + m[1][0] * y + m[2][0] * z) as f32,
            (m[0][1] * x + m[1][1] * y + m[2][1] * z) as f32,
            (m[0][2] * x + m[1][2] * y + m[2][2] * z) as f32,
        )
    }
    pub fn inverse_point(&self, p: Vec3) -> Vec3 {
        apply_point(&self.inv, p)
    }
    pub fn inverse_vector(&self, v: Vec3) -> Vec3 {
        apply_vector(&self.inv, v)
    }
    /// Determinant of the linear part (negative: handedness flips).
    pub fn det3(&self) -> f64 {
        let m = &self.m;
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    }
    pub fn bbox(&self, b: &Bbox3) -> Bbox3 {
        let mut r = Bbox3::EMPTY;
        for c in b.corners() {
            r.expand(self.point(c));
        }
        r
    }
}

#[inline]
fn apply_point(m: &Mat4, p: Vec3) -> Vec3 {
    let (x, y, z) = (p.x as f64, p.y as f64, p.z as f64);
    let w = m[3][0] * x + m[3][1] * y + m[3][2] * z + m[3][3];
    let r = [
        m[0][0] * x + m[0][1] * y + m[0][2] * z + m[0][3],
        m[1][0] * x + m[1][1] * y + m[1][2] * z + m[1][3],
        m[2][0] * x + m[2][1] * y + m[2][2] * z + m[2][3],
    ];
    if w == 1.0 {
        vec3(r[0] as f32, r[1] as f32, r[2] as f32)
    } else {
        vec3((r[0] / w) as f32, (r[1] / w) as f32, (r[2] / w) as f32)
    }
}

#[inline]
fn apply_vector(m: &Mat4, v: Vec3) -> Vec3 {
    let (x, y, z) = (v.x as f64, v.y as f64, v.z as f64);
    vec3(
        (m[0][0] * x + m[0][1] * y + m[0][2] * z) as f32,
        (m[1][0] * x + m[1][1] * y + m[1][2] * z) as f32,
        (m[2][0] * x + m[2][1] * y + m[2][2] * z) as f32,
    )
}

/// Unit quaternion (x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat(pub [f64; 4]);

impl Quat {
    fn dot(&self, o: &Quat) -> f64 {
        (0..4).map(|i| self.0[i] * o.0[i]).sum()
    }
    fn normalized(self) -> Quat {
        let l = self.dot(&self).sqrt();
        Quat(self.0.map(|v| v / l))
    }
    /// From a pure rotation matrix (Shoemake).
    pub fn from_rotation(m: &[[f64; 3]; 3]) -> Quat {
        let tr = m[0][0] + m[1][1] + m[2][2];
        let q = if tr > 0.0 {
            let s = (tr + 1.0).sqrt() * 2.0;
            [(m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s]
        } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
            let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
            [0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s]
        } else if m[1][1] > m[2][2] {
            let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
            [(m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s]
        } else {
            let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
            [(m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s, (m[1][0] - m[0][1]) / s]
        };
        Quat(q).normalized()
    }
    pub fn to_rotation(&self) -> [[f64; 3]; 3] {
        let [x, y, z, w] = self.0;
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
            [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
            [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
        ]
    }
    /// Spherical linear interpolation along the shorter arc.
    pub fn slerp(&self, o: &Quat, t: f64) -> Quat {
        let mut d = self.dot(o);
        let mut b = *o;
        if d < 0.0 {
            d = -d;
            b = Quat(b.0.map(|v| -v));
        }
        if d > 0.9995 {
            return Quat(std::array::from_fn(|i| self.0[i] + t * (b.0[i] - self.0[i]))).normalized();
        }
        let theta = d.clamp(-1.0, 1.0).acos();
        let (s0, s1) = (((1.0 - t) * theta).sin(), (t * theta).sin());
        let st = theta.sin();
        Quat(std::array::from_fn(|i| (s0 * self.0[i] + s1 * b.0[i]) / st)).normalized()
    }
}

/// A transform split as M = T · R · S (S symmetric, possibly with shear), as pbrt's decomposition.
#[derive(Clone, Copy, Debug)]
pub struct Decomposed {
    pub translation: [f64; 3],
    pub rotation: Quat,
    pub scale: [[f64; 3]; 3],
}

impl Decomposed {
    /// Polar decomposition of the linear part by iterated averaging with the inverse transpose.
    pub fn new(t: &Transform) -> Decomposed {
        let m = &t.m;
        let translation = [m[0][3], m[1][3], m[2][3]];
        let mut r: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| m[i][j]));
        let lin = r;
        for _ in 0..100 {
            let it = inv_transpose3(&r);
            let mut next = [[0.0; 3]; 3];
            let mut norm = 0.0f64;
            for i in 0..3 {
                for j in 0..3 {
                    next[i][j] = 0.5 * (r[i][j] + it[i][j]);
                }
                let row: f64 = (0..3).map(|j| (r[i][j] - next[i][j]).abs()).sum();
                norm = norm.max(row);
            }
            r = next;
            if norm < 1e-12 {
                break;
            }
        }
        // S = R^T M
        let mut scale = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                scale[i][j] = (0..3).map(|k| r[k][i] * lin[k][j]).sum();
            }
        }
        // A reflection stays in S so that R is a proper rotation.
        if det3(&r) < 0.0 {
            for row in r.iter_mut() {
                for v in row.iter_mut() {
                    *v = -*v;
                }
            }
            for row in scale.iter_mut() {
                for v in row.iter_mut() {
                    *v = -*v;
                }
            }
        }
        Decomposed { translation, rotation: Quat::from_rotation(&r), scale }
    }
    pub fn lerp(&self, o: &Decomposed, t: f64) -> Decomposed {
        Decomposed {
            translation: std::array::from_fn(|i| self.translation[i] * (1.0 - t) + o.translation[i] * t),
            rotation: self.rotation.slerp(&o.rotation, t),
            scale: std::array::from_fn(|i| std::array::from_fn(|j| self.scale[i][j] * (1.0 - t) + o.scale[i][j] * t)),
        }
    }
    pub fn to_transform(&self) -> Transform {
        let r = self.rotation.to_rotation();
        let mut m = IDENTITY4;
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = (0..3).map(|k| r[i][k] * self.scale[k][j]).sum();
            }
            m[i][3] = self.translation[i];
        }
        Transform::from_matrix(m).unwrap_or(Transform::IDENTITY)
    }
}

fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

fn inv_transpose3(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let d = det3(m);
    let c = |i: usize, j: usize| {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
        m[i1][j1] * m[i2][j2] - m[i1][j2] * m[i2][j1]
    };
    std::array::from_fn(|i| std::array::from_fn(|j| c(i, j) / d))
}

/// A transform that may vary with time: keyframes at increasing times, decomposed and
/// interpolated; constant before the first and after the last key.
#[derive(Clone, Debug)]
pub struct AnimatedTransform {
    keys: Vec<(f32, Transform, Decomposed)>,
}

impl AnimatedTransform {
    pub fn fixed(t: Transform) -> AnimatedTransform {
        AnimatedTransform { keys: vec![(0.0, t, Decomposed::new(&t))] }
    }
    /// Keyframes must be sorted by time (the loader checks and reports otherwise).
    pub fn new(keys: Vec<(f32, Transform)>) -> AnimatedTransform {
        assert!(!keys.is_empty());
        AnimatedTransform { keys: keys.into_iter().map(|(t, m)| (t, m, Decomposed::new(&m))).collect() }
    }
    pub fn is_animated(&self) -> bool {
        self.keys.len() > 1 && self.keys.windows(2).any(|w| w[0].1 != w[1].1)
    }
    pub fn keys(&self) -> impl Iterator<Item = (f32, &Transform)> {
        self.keys.iter().map(|(t, m, _)| (*t, m))
    }
    pub fn time_range(&self) -> (f32, f32) {
        (self.keys[0].0, self.keys[self.keys.len() - 1].0)
    }
    /// The transform when it cannot vary (one key), by reference: no 256-byte copy per query.
    #[inline]
    pub fn single(&self) -> Option<&Transform> {
        if self.keys.len() == 1 { Some(&self.keys[0].1) } else { None }
    }
    pub fn eval(&self, time: f32) -> Transform {
        let k = &self.keys;
        if k.len() == 1 || time <= k[0].0 {
            return k[0].1;
        }
        if time >= k[k.len() - 1].0 {
            return k[k.len() - 1].1;
        }
        let i = k.partition_point(|e| e.0 <= time) - 1;
        let (t0, t1) = (k[i].0, k[i + 1].0);
        let a = ((time - t0) / (t1 - t0)) as f64;
        k[i].2.lerp(&k[i + 1].2, a).to_transform()
    }
    /// Conservative bounds of `b` moved over [t0, t1] (sampled densely; rotations bulge).
    pub fn motion_bounds(&self, b: &Bbox3, t0: f32, t1: f32) -> Bbox3 {
        if !self.is_animated() {
            return self.keys[0].1.bbox(b);
        }
        let steps = 64;
        let mut r = Bbox3::EMPTY;
        for i in 0..=steps {
            let t = t0 + (t1 - t0) * i as f32 / steps as f32;
            r = r.union(&self.eval(t).bbox(b));
        }
        // Pad for the arc between samples: a chord misses at most r(1-cos(dθ/2)).
        let pad = r.extent().max_component() * 0.002;
        Bbox3 { min: r.min - Vec3::splat(pad), max: r.max + Vec3::splat(pad) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Mat4, b: &Mat4, eps: f64) -> bool {
        (0..4).all(|i| (0..4).all(|j| (a[i][j] - b[i][j]).abs() < eps))
    }

    #[test]
    fn inverse_roundtrip() {
        let t = Transform::translate([1.0, 2.0, 3.0])
            .compose(&Transform::rotate([0.3, 1.0, -0.2], 37.0).unwrap())
            .compose(&Transform::scale([2.0, 0.5, 3.0]).unwrap());
        assert!(close(&mat_mul(&t.m, &t.inv), &IDENTITY4, 1e-12));
        let p = vec3(0.3, -0.7, 2.0);
        assert!((t.inverse_point(t.point(p)) - p).length() < 1e-5);
    }

    #[test]
    fn rotate_is_right_handed() {
        let r = Transform::rotate([0.0, 0.0, 1.0], 90.0).unwrap();
        assert!((r.vector(Vec3::X) - Vec3::Y).length() < 1e-6);
    }

    #[test]
    fn decomposition_reproduces_matrix_and_interpolates() {
        let t = Transform::translate([1.0, -2.0, 0.5])
            .compose(&Transform::rotate([1.0, 1.0, 0.0], 70.0).unwrap())
            .compose(&Transform::scale([2.0, 3.0, -1.0]).unwrap());
        let d = Decomposed::new(&t);
        assert!(close(&d.to_transform().m, &t.m, 1e-9));
        let a = Transform::rotate([0.0, 0.0, 1.0], 0.0).unwrap();
        let b = Transform::rotate([0.0, 0.0, 1.0], 90.0).unwrap();
        let anim = AnimatedTransform::new(vec![(0.0, a), (1.0, b)]);
        let mid = anim.eval(0.5);
        let expect = Transform::rotate([0.0, 0.0, 1.0], 45.0).unwrap();
        assert!(close(&mid.m, &expect.m, 1e-9), "slerp at half time is the half rotation");
    }
}
