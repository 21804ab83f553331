//! The normal voxel grid (thesis §4.3.2.1): per voxel a Gaussian of the normal distribution, the second
//! moment `Σ_N = E[n nᵀ]` of the area-sampled normals (each normal a Dirac, the Diracs' covariances
//! summed), plus the sample closest to the voxel centre.
//!
//! For a ray of direction `d`, eq. 4.32 slices `Σ_N` by the plane orthogonal to `d`:
//! `Σ_O⁻¹ = [R_dᵀ Σ_N⁻¹ R_d]_{1,2}`, computed without inverting `Σ_N` as the Schur complement
//! `Σ_O = A − b bᵀ / c` of the `d` component (`A` the tangent block of `Σ_N` in a basis `(u, v)` of the
//! plane, `b` its coupling to `d`, `c = dᵀ Σ_N d`; `Σ_O = A` when no normal has a component along `d`).
//! `Σ_O` is the normal density left in the ray's tangent plane: normals orthogonal to the ray are the
//! silhouettes that occlude its neighbourhood. The voxel occludes the ray when the largest eigenvalue of
//! `Σ_O` (in units of the trace of `Σ_N`, so in [0, 1]) exceeds the grid's threshold
//! ([`super::GridParams::normal_threshold`]); its eigenvector is the occluder's normal in that plane.
//! A flat surface gives exactly `Σ_O = 0` unless the ray grazes it; a curved one gives a Gaussian whose
//! tails leak into the tangent plane of rays leaving the surface above its horizon: the self-occlusion
//! of fig. 4.11(a) that the cone grid removes.
use super::voxels::VoxelModel;
use crate::frequency::covariance::Vec3d;

#[derive(Clone, Copy, Debug)]
pub(super) struct NormalVoxel {
    /// `Σ_N` as `[xx, xy, xz, yy, yz, zz]`, trace 1.
    m: [f32; 6],
    q: [f32; 3],
}

impl NormalVoxel {
    #[inline]
    fn quad(&self, a: Vec3d, b: Vec3d) -> f64 {
        let m = self.m.map(|x| x as f64);
        a[0] * (m[0] * b[0] + m[1] * b[1] + m[2] * b[2])
            + a[1] * (m[1] * b[0] + m[3] * b[1] + m[4] * b[2])
            + a[2] * (m[2] * b[0] + m[4] * b[1] + m[5] * b[2])
    }

    /// Eq. 4.32: the occluder covariance `Σ_O` for direction `d` in the tangent basis `(u, v)` of `d`, as
    /// `[uu, uv, vv]`.
    pub fn slice(&self, d: Vec3d, u: Vec3d, v: Vec3d) -> [f64; 3] {
        let (a00, a01, a11) = (self.quad(u, u), self.quad(u, v), self.quad(v, v));
        let (b0, b1, c) = (self.quad(u, d), self.quad(v, d), self.quad(d, d));
        if c > 1e-12 {
            [(a00 - b0 * b0 / c).max(0.0), a01 - b0 * b1 / c, (a11 - b1 * b1 / c).max(0.0)]
        } else {
            [a00, a01, a11]
        }
    }
}

impl VoxelModel for NormalVoxel {
    const NEEDS_APERTURE: bool = false;
    fn from_moment(m: [f64; 6], closest: Vec3d) -> Self {
        NormalVoxel { m: m.map(|x| x as f32), q: closest.map(|x| x as f32) }
    }
    fn axis(&self) -> Vec3d {
        [0.0; 3]
    }
    fn set_aperture(&mut self, _: f64) {}
    #[inline]
    fn occludes(&self, d: Vec3d, u: Vec3d, v: Vec3d, threshold: f64) -> Option<Vec3d> {
        let [s00, s01, s11] = self.slice(d, u, v);
        let half = 0.5 * (s00 - s11);
        let lambda = 0.5 * (s00 + s11) + (half * half + s01 * s01).sqrt();
        if !(lambda > threshold) {
            return None;
        }
        let (e0, e1) = if s01.abs() > 1e-12 {
            (lambda - s11, s01)
        } else if s00 >= s11 {
            (1.0, 0.0)
        } else {
            (0.0, 1.0)
        };
        Some([0, 1, 2].map(|k| e0 * u[k] + e1 * v[k]))
    }
    fn closest(&self) -> Vec3d {
        self.q.map(|x| x as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inv3(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
        let c = |i: usize, j: usize| {
            let (a, b) = ((i + 1) % 3, (i + 2) % 3);
            let (p, q) = ((j + 1) % 3, (j + 2) % 3);
            m[a][p] * m[b][q] - m[a][q] * m[b][p]
        };
        let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
        let mut r = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                r[j][i] = c(i, j) / det;
            }
        }
        r
    }

    /// The Schur-complement slice equals eq. 4.32 taken literally (invert Σ_N, rotate so d is the third
    /// axis, keep the 2×2 tangent block, invert) on a full-rank moment, for several directions.
    #[test]
    fn slice_is_eq_4_32() {
        let m = [[0.5, 0.1, -0.05], [0.1, 0.3, 0.02], [-0.05, 0.02, 0.2]];
        let vox = NormalVoxel::from_moment([m[0][0], m[0][1], m[0][2], m[1][1], m[1][2], m[2][2]], [0.0; 3]);
        let inv = inv3(m);
        for d in [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.48, -0.6, 0.64]] {
            let (u, v) = super::super::sampling::basis(d);
            let q = |a: Vec3d, b: Vec3d| (0..3).map(|i| (0..3).map(|j| a[i] * inv[i][j] * b[j]).sum::<f64>()).sum::<f64>();
            let (p00, p01, p11) = (q(u, u), q(u, v), q(v, v));
            let det = p00 * p11 - p01 * p01;
            let want = [p11 / det, -p01 / det, p00 / det];
            let got = vox.slice(d, u, v);
            for k in 0..3 {
                assert!((got[k] - want[k]).abs() < 1e-6, "d {d:?}: {got:?} vs {want:?}");
            }
        }
        // A plane's normals (rank 1): nothing in the tangent plane of a ray crossing it, everything for a
        // ray along it.
        let flat = NormalVoxel::from_moment([0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.0; 3]);
        let d = [0.6, 0.0, 0.8];
        let (u, v) = super::super::sampling::basis(d);
        assert!(flat.occludes(d, u, v, 1e-6).is_none());
        let d = [1.0, 0.0, 0.0];
        let (u, v) = super::super::sampling::basis(d);
        let e = flat.occludes(d, u, v, 0.5).expect("grazing ray");
        assert!((e[2].abs() - 1.0).abs() < 1e-9, "{e:?}");
    }
}
