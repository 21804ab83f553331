//! Curvature tensors of triangle meshes with smooth vertex normals, estimated per vertex after
//! Rusinkiewicz, "Estimating curvatures and their derivatives on triangle meshes" (3DPVT 2004):
//! - per face, the 2×2 shape operator `K` (with `n(p + δp) ≈ n + K δp`) that best maps the three
//!   edges to the differences of their end normals, in the least-squares sense, in a frame of the
//!   face's plane;
//! - per vertex, the faces' tensors rotated into the vertex's tangent plane (the smallest rotation
//!   taking the face normal to the vertex normal) and averaged with the vertex's mixed Voronoi area
//!   in each face as weight (Meyer et al. 2003).
//! Each vertex tensor is kept as a symmetric 3×3 matrix tangent to its vertex normal. At a point
//! inside a face, the three vertex tensors are rotated into the tangent plane of the interpolated
//! shading normal and blended with the barycentrics.
//!
//! Flat-shaded meshes (`face_normals`, or no vertex normals) have no curvature tensor here: their
//! shading normal is constant over each face, so a reflection off one is a plane mirror's, and the
//! curvature that a renderer sees is zero (the bend sits in the edges, where no ray lands).
use super::Mesh;
use crate::math::Vec3;

/// A symmetric 3×3 matrix, stored as `[xx, xy, xz, yy, yz, zz]`.
pub type Sym3 = [f32; 6];

type M3 = [[f64; 3]; 3];
type V3 = [f64; 3];

fn v(a: Vec3) -> V3 {
    [a.x as f64, a.y as f64, a.z as f64]
}
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn mul(a: &M3, b: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}
fn transpose(a: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a[j][i];
        }
    }
    r
}
fn unpack(s: &Sym3) -> M3 {
    let s = s.map(|x| x as f64);
    [[s[0], s[1], s[2]], [s[1], s[3], s[4]], [s[2], s[4], s[5]]]
}
fn pack(m: &M3) -> Sym3 {
    let o = |i: usize, j: usize| (0.5 * (m[i][j] + m[j][i])) as f32;
    [m[0][0] as f32, o(0, 1), o(0, 2), m[1][1] as f32, o(1, 2), m[2][2] as f32]
}

/// The smallest rotation taking unit `a` to unit `b`, or None when they are (nearly) opposite.
fn rotation(a: V3, b: V3) -> Option<M3> {
    let c = dot(a, b);
    if !(c > -1.0 + 1e-6) {
        return None;
    }
    let w = cross(a, b);
    let k = 1.0 / (1.0 + c);
    // R = I + [w]x + [w]x² / (1 + c)
    let x = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]];
    let x2 = mul(&x, &x);
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = if i == j { 1.0 } else { 0.0 } + x[i][j] + x2[i][j] * k;
        }
    }
    Some(r)
}

/// `R K Rᵀ`: a tensor tangent to `from` carried to the tangent plane of `to`.
fn rotate_tensor(k: &M3, from: V3, to: V3) -> Option<M3> {
    let r = rotation(from, to)?;
    Some(mul(&mul(&r, k), &transpose(&r)))
}

fn unit(a: V3) -> Option<V3> {
    let l = norm(a);
    if l > 0.0 && l.is_finite() { Some(scale(a, 1.0 / l)) } else { None }
}

/// The face's least-squares shape operator as a 3×3 tensor in its plane, with the face normal.
fn face_tensor(p: [V3; 3], n: [V3; 3]) -> Option<(M3, V3)> {
    let nf = unit(cross(sub(p[1], p[0]), sub(p[2], p[0])))?;
    let u = unit(sub(p[1], p[0]))?;
    let w = cross(nf, u);
    // Unknowns (a, b, c) of K = [[a, b], [b, c]] in (u, w); each edge gives
    // a eu + b ew = Δn·u and b eu + c ew = Δn·w.
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for k in 0..3 {
        let (i, j) = ((k + 1) % 3, (k + 2) % 3);
        let e = sub(p[j], p[i]);
        let dn = sub(n[j], n[i]);
        let (eu, ew) = (dot(e, u), dot(e, w));
        let (du, dw) = (dot(dn, u), dot(dn, w));
        for (row, rhs) in [([eu, ew, 0.0], du), ([0.0, eu, ew], dw)] {
            for r in 0..3 {
                for c in 0..3 {
                    ata[r][c] += row[r] * row[c];
                }
                atb[r] += row[r] * rhs;
            }
        }
    }
    let x = solve3(&ata, atb)?;
    let (a, b, c) = (x[0], x[1], x[2]);
    let mut k = [[0.0; 3]; 3];
    for r in 0..3 {
        for s in 0..3 {
            k[r][s] = a * u[r] * u[s] + b * (u[r] * w[s] + w[r] * u[s]) + c * w[r] * w[s];
        }
    }
    Some((k, nf))
}

/// Solves `m x = b` by Cramer's rule; None when `m` is singular relative to its size.
fn solve3(m: &M3, b: V3) -> Option<V3> {
    let det = |m: &M3| dot(m[0], cross(m[1], m[2]));
    let d = det(m);
    let size: f64 = m.iter().flatten().map(|x| x.abs()).fold(0.0, f64::max);
    if !(d.abs() > 1e-12 * size * size * size) {
        return None;
    }
    let mut x = [0.0; 3];
    for c in 0..3 {
        let mut mc = *m;
        for r in 0..3 {
            mc[r][c] = b[r];
        }
        x[c] = det(&mc) / d;
    }
    Some(x)
}

/// Each corner's share of the triangle's area: its Voronoi region when the triangle is not
/// obtuse, else half the area for the obtuse corner and a quarter for the others (Meyer et al.).
fn corner_areas(p: [V3; 3]) -> [f64; 3] {
    let area = 0.5 * norm(cross(sub(p[1], p[0]), sub(p[2], p[0])));
    let corner_dot = |k: usize| dot(sub(p[(k + 1) % 3], p[k]), sub(p[(k + 2) % 3], p[k]));
    if let Some(k) = (0..3).find(|&k| corner_dot(k) < 0.0) {
        let mut w = [0.25 * area; 3];
        w[k] = 0.5 * area;
        return w;
    }
    // cot of the angle at corner k; the Voronoi area of corner k is
    // (|p_k p_j|² cot(angle at l) + |p_k p_l|² cot(angle at j)) / 8.
    let cot = |k: usize| {
        let s = norm(cross(sub(p[(k + 1) % 3], p[k]), sub(p[(k + 2) % 3], p[k])));
        if s > 0.0 { corner_dot(k) / s } else { 0.0 }
    };
    let l2 = |a: usize, b: usize| dot(sub(p[a], p[b]), sub(p[a], p[b]));
    let mut w = [0.0; 3];
    for k in 0..3 {
        let (j, l) = ((k + 1) % 3, (k + 2) % 3);
        w[k] = (l2(k, j) * cot(l) + l2(k, l) * cot(j)) / 8.0;
    }
    w
}

/// Per-vertex curvature tensors of a mesh with vertex normals (tangent to each vertex normal);
/// vertices that no usable face touches get zero. Empty for a mesh without normals.
pub fn vertex_tensors(m: &Mesh) -> Vec<Sym3> {
    if m.normals.len() != m.positions.len() {
        return Vec::new();
    }
    let nv = m.positions.len();
    let mut sum = vec![[[0.0f64; 3]; 3]; nv];
    let mut weight = vec![0.0f64; nv];
    for t in &m.indices {
        let idx = t.map(|i| i as usize);
        let p = idx.map(|i| v(m.positions[i]));
        let n = idx.map(|i| v(m.normals[i]));
        let Some((kf, nf)) = face_tensor(p, n) else { continue };
        let w = corner_areas(p);
        for c in 0..3 {
            let Some(nv) = unit(n[c]) else { continue };
            let Some(k) = rotate_tensor(&kf, nf, nv) else { continue };
            if !(w[c] > 0.0) || k.iter().flatten().any(|x| !x.is_finite()) {
                continue;
            }
            for r in 0..3 {
                for s in 0..3 {
                    sum[idx[c]][r][s] += w[c] * k[r][s];
                }
            }
            weight[idx[c]] += w[c];
        }
    }
    sum.iter()
        .zip(&weight)
        .map(|(k, &w)| {
            if w > 0.0 {
                pack(&k.map(|row| row.map(|x| x / w)))
            } else {
                [0.0; 6]
            }
        })
        .collect()
}

/// The curvature tensor inside face `f` at barycentrics (b1, b2) of its second and third vertex,
/// tangent to the unit shading normal `ns`: each vertex tensor rotated from its vertex normal to
/// `ns`, then blended. Symmetric, with `K ns = 0`.
pub fn interpolate(m: &Mesh, tensors: &[Sym3], f: usize, b1: f32, b2: f32, ns: Vec3) -> [[f64; 3]; 3] {
    let idx = m.indices[f].map(|i| i as usize);
    let b = [1.0 - b1 as f64 - b2 as f64, b1 as f64, b2 as f64];
    let Some(to) = unit(v(ns)) else { return [[0.0; 3]; 3] };
    let mut k = [[0.0; 3]; 3];
    for c in 0..3 {
        let (Some(from), Some(t)) = (unit(v(m.normals[idx[c]])), tensors.get(idx[c])) else { continue };
        let Some(kr) = rotate_tensor(&unpack(t), from, to) else { continue };
        for r in 0..3 {
            for s in 0..3 {
                k[r][s] += b[c] * kr[r][s];
            }
        }
    }
    k
}

/// `K x` for a 3×3 tensor from [`interpolate`].
pub fn apply(k: &[[f64; 3]; 3], x: Vec3) -> Vec3 {
    let x = v(x);
    let r = |i: usize| (k[i][0] * x[0] + k[i][1] * x[1] + k[i][2] * x[2]) as f32;
    crate::math::vec3(r(0), r(1), r(2))
}
