//! The cone voxel grid (thesis §4.3.2.2): per voxel a bi-cone containing the voxel's normals, an axis `c`
//! and an aperture `α` (from the least aligned normal, `cos α = min |n·c|`), plus the sample closest to
//! the voxel centre.
//!
//! The axis is the principal eigenvector of the normals' second moment `E[n nᵀ]` rather than their plain
//! mean: a bi-cone does not distinguish `n` from `−n`, and the plain mean of the two faces of a thin wall
//! cancels. For a one-sided patch of normals both agree to first order.
//!
//! A ray of direction `d` is occluded by the voxel when the plane orthogonal to `d` cuts the bi-cone, i.e.
//! some normal of the voxel is orthogonal to the ray (a silhouette): `|c·d| ≤ sin α`. The occluder's
//! direction is then `c` projected on that plane (fig. 4.12); when `c` is within about 11° of the ray
//! (a wide cone, e.g. the rim of a sheet seen face-on) that projection is meaningless and the direction of
//! largest normal spread in the plane (the normal grid's eq. 4.32 slice of the same voxel) is used. Unlike the normal grid's Gaussian, the cone
//! has no tails: rays leaving a smooth surface above its local horizon (by more than the normals' spread
//! within a voxel) see no occluder (fig. 4.11(b)).
use super::voxels::VoxelModel;
use crate::frequency::covariance::Vec3d;

#[derive(Clone, Copy, Debug)]
pub(super) struct ConeVoxel {
    c: [f32; 3],
    sin_aperture: f32,
    q: [f32; 3],
    /// The normals' second moment, for the occluder's direction when the axis is (nearly) along the ray.
    m: super::normal::NormalVoxel,
}

/// Principal eigenvector of a symmetric PSD matrix `[xx, xy, xz, yy, yz, zz]` (power iteration from its
/// largest column; any unit vector when it is isotropic).
fn principal(m: [f64; 6]) -> Vec3d {
    let mul = |v: Vec3d| {
        [
            m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
            m[1] * v[0] + m[3] * v[1] + m[4] * v[2],
            m[2] * v[0] + m[4] * v[1] + m[5] * v[2],
        ]
    };
    let cols = [[m[0], m[1], m[2]], [m[1], m[3], m[4]], [m[2], m[4], m[5]]];
    let norm2 = |v: Vec3d| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    let mut v = cols.into_iter().fold([0.0; 3], |a, c| if norm2(c) > norm2(a) { c } else { a });
    if !(norm2(v) > 0.0) {
        return [0.0, 0.0, 1.0];
    }
    for _ in 0..64 {
        let w = mul(v);
        let l = norm2(w).sqrt();
        if !(l > 0.0) {
            break;
        }
        v = w.map(|x| x / l);
    }
    let l = norm2(v).sqrt();
    v.map(|x| x / l)
}

impl VoxelModel for ConeVoxel {
    const NEEDS_APERTURE: bool = true;
    fn from_moment(m: [f64; 6], closest: Vec3d) -> Self {
        let c = principal(m).map(|x| x as f32);
        ConeVoxel { c, sin_aperture: 1.0, q: closest.map(|x| x as f32), m: super::normal::NormalVoxel::from_moment(m, closest) }
    }
    fn axis(&self) -> Vec3d {
        self.c.map(|x| x as f64)
    }
    fn set_aperture(&mut self, min_abs_cos: f64) {
        let c = min_abs_cos.clamp(0.0, 1.0);
        self.sin_aperture = (1.0 - c * c).sqrt() as f32;
    }
    #[inline]
    fn occludes(&self, d: Vec3d, u: Vec3d, v: Vec3d, _: f64) -> Option<Vec3d> {
        let c = self.axis();
        let cd = c[0] * d[0] + c[1] * d[1] + c[2] * d[2];
        if cd.abs() > self.sin_aperture as f64 + 1e-6 {
            return None;
        }
        let e = [0, 1, 2].map(|k| c[k] - cd * d[k]);
        if e[0] * e[0] + e[1] * e[1] + e[2] * e[2] >= 0.04 {
            return Some(e);
        }
        // Axis along the ray (a wide cone, e.g. a sheet's rim seen face-on): the projected axis says
        // nothing; use the direction of largest normal spread in the ray's tangent plane (eq. 4.32).
        Some(self.m.occludes(d, u, v, -1.0).unwrap_or([0.0; 3]))
    }
    fn closest(&self) -> Vec3d {
        self.q.map(|x| x as f64)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn principal_axis_of_a_flattened_moment() {
        // diag(0.1, 0.7, 0.2) rotated by 90° about x: the largest axis becomes z.
        let v = super::principal([0.1, 0.0, 0.0, 0.2, 0.0, 0.7]);
        assert!((v[2].abs() - 1.0).abs() < 1e-9, "{v:?}");
        let r = std::f64::consts::FRAC_1_SQRT_2;
        // 0.9 along (1,1,0)/√2, 0.1 along z.
        let v = super::principal([0.45, 0.45, 0.0, 0.45, 0.0, 0.1]);
        assert!((v[0].abs() - r).abs() < 1e-9 && (v[1].abs() - r).abs() < 1e-9, "{v:?}");
    }
}
