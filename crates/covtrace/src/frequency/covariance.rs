//! The covariance of the local light-field spectrum (thesis §4.2) and its algebra.
//!
//! Coordinates (§3.1): `δr = (δx, δy, δθ, δφ, δt)`, indices [`X`], [`Y`], [`U`] (= δθ), [`V`] (= δφ), [`T`].
//! A local ray with coordinates `δr` passes through `o + δx·x + δy·y` with direction `∝ z + δθ·x + δφ·y`
//! (angles are tangent coordinates, TRAP 10) at time `t0 + δt`, where `(x, y, z)` is the [`LocalFrame`].
//! `Σ` is the covariance (second moment, the mean is 0 by symmetry) of the *amplitude* `|l̂|` of the
//! spectrum normalised to a density (definition 4.4 with the normalisation used in B.1: the Phong lobe
//! `cosˢθ` has variance `s/(4π²)` for `|l̂|`, `s/(8π²)` for `|l̂|²`). Units are cycles² per unit² of the
//! primal coordinate: cycles per scene unit (metre) for x, y; per unit tangent for θ, φ; per scene time
//! unit for t. See docs/frequency-conventions.md.
//!
//! **Linear-map convention (TRAP 1), used everywhere:** an operator whose primal form is
//! `l'(δr) = l(A·δr)` maps the covariance to `Σ' = Aᵀ Σ A` ([`Covariance::apply_primal`]). Proof: then
//! `l̂'(Ω) ∝ l̂(A⁻ᵀΩ)` (eq. 3.11), so `Ω' = AᵀΩ` in distribution. Operators are always written with the
//! thesis's *primal* matrix (e.g. travel, eq. 3.23/3.24 `A = [[I, −dI], [0, I]]`), which is also the
//! matrix printed in eq. 4.14/4.15. Property 7 as printed (`f_A(x) = f(A⁻¹x) ⇒ Σ' = |A| AᵀΣA`) is wrong
//! by a transpose/inverse: for `f(A⁻¹x)` it is `A Σ Aᵀ`; the normalisation also removes `|A|`.
//!
//! **The two ends (TRAP 3):** `Σ` is stored as a finite symmetric PSD matrix.
//! * A Dirac spectrum (no variation, e.g. a diffuse BRDF in angle, a pinhole, a static scene in time) is an
//!   exact 0 variance; products with Dirac spectra use the Woodbury form
//!   ([`Covariance::product_with_spectrum`]) which never inverts `Σ` and removes the dimension exactly.
//! * Infinite frequency (point light in space, directional light in angle) is represented by the bound
//!   [`MAX_VARIANCE`] (`(10⁵ cycles/unit)²`). Every operator ends with [`Covariance::bound`], which
//!   clamps the eigenvalues of `Σ` to the bound (keeping the eigenvectors, i.e. the orientation of a
//!   degenerate "line" spectrum) and replaces non-finite entries so no NaN can propagate.
//!
//! **Regularisation of slicing and inversion (TRAP 4):** slicing (property 8) is computed as a Schur
//! complement, which only inverts the block of the *removed* dimensions; that block is pseudo-inverted
//! with relative tolerance [`PINV_REL_TOL`]. For an exactly degenerate (Dirac) removed direction `v`,
//! PSD-ness forces `Σ·v = 0`, so the pseudo-inverse is exact there; the result is clamped to the PSD cone.
//! No other inverse of `Σ` is ever taken.

use super::linalg::{self, Mat, Mat2, Mat5};

pub const X: usize = 0;
pub const Y: usize = 1;
/// δθ, the angle (tangent coordinate) along the frame's x axis.
pub const U: usize = 2;
/// δφ, the angle (tangent coordinate) along the frame's y axis.
pub const V: usize = 3;
pub const T: usize = 4;

/// "Infinite" frequency: variance bound in cycles² per unit², i.e. 10⁵ cycles per unit.
pub const MAX_VARIANCE: f64 = 1e10;
/// Relative eigenvalue tolerance of every pseudo-inverse in this module.
pub const PINV_REL_TOL: f64 = 1e-10;

pub type Vec3d = [f64; 3];

pub fn dot(a: Vec3d, b: Vec3d) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: Vec3d, b: Vec3d) -> Vec3d {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub fn normalize(a: Vec3d) -> Vec3d {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        [a[0] / l, a[1] / l, a[2] / l]
    } else {
        a
    }
}

pub fn lin(a: f64, u: Vec3d, b: f64, v: Vec3d) -> Vec3d {
    [a * u[0] + b * v[0], a * u[1] + b * v[1], a * u[2] + b * v[2]]
}

/// Orthonormal right-handed frame of a local light field: `z` is the central ray's propagation direction
/// (or the surface normal once projected on a surface), `x, y` span the tangent plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalFrame {
    pub x: Vec3d,
    pub y: Vec3d,
    pub z: Vec3d,
}

impl LocalFrame {
    /// Frame around `z` with an arbitrary but deterministic tangent (Duff et al. 2017 construction).
    pub fn from_z(z: Vec3d) -> LocalFrame {
        let z = normalize(z);
        let sign = if z[2] >= 0.0 { 1.0 } else { -1.0 };
        let a = -1.0 / (sign + z[2]);
        let b = z[0] * z[1] * a;
        let x = [1.0 + sign * z[0] * z[0] * a, sign * b, -sign * z[0]];
        let y = [b, sign + z[1] * z[1] * a, -z[1]];
        LocalFrame { x, y, z }
    }

    /// Frame with `z` and the tangent `x` (orthogonalised against `z`); `y = z × x`.
    pub fn from_z_x(z: Vec3d, x: Vec3d) -> LocalFrame {
        let z = normalize(z);
        let x = normalize(lin(1.0, x, -dot(x, z), z));
        LocalFrame { x, y: cross(z, x), z }
    }

    /// Local tangent coordinates `(δθ, δφ)` of a direction `w` (first order: `w ≈ z + δθ x + δφ y`).
    pub fn tangent_coords(&self, w: Vec3d) -> [f64; 2] {
        let wz = dot(w, self.z);
        [dot(w, self.x) / wz, dot(w, self.y) / wz]
    }
}

/// Covariance of the local light-field spectrum with its frame. See the module documentation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Covariance {
    pub m: Mat5,
    pub frame: LocalFrame,
}

impl Covariance {
    /// All-zero covariance: a light field constant over the neighbourhood (Dirac spectrum everywhere).
    pub fn zero(frame: LocalFrame) -> Covariance {
        Covariance { m: linalg::zero(), frame }
    }

    /// From a matrix: symmetrised, projected on the PSD cone and bounded.
    pub fn from_matrix(m: Mat5, frame: LocalFrame) -> Covariance {
        let mut c = Covariance { m: linalg::psd_clamp(&m), frame };
        c.bound();
        c
    }

    pub fn diagonal(d: [f64; 5], frame: LocalFrame) -> Covariance {
        Covariance::from_matrix(linalg::diag(d), frame)
    }

    /// Emission of a point light (or any emitter much smaller than the analysed neighbourhood):
    /// infinite spatial frequency, constant in angle and time.
    pub fn point_light(frame: LocalFrame) -> Covariance {
        Covariance::diagonal([MAX_VARIANCE, MAX_VARIANCE, 0.0, 0.0, 0.0], frame)
    }

    /// Emission of a directional light: constant in space, infinite angular frequency.
    pub fn directional_light(frame: LocalFrame) -> Covariance {
        Covariance::diagonal([0.0, 0.0, MAX_VARIANCE, MAX_VARIANCE, 0.0], frame)
    }

    /// Spectrum covariance of a primal Gaussian `exp(−½ δrᵀ C⁻¹ δr)` with full-rank primal covariance `C`:
    /// `Σ = (4π² C)⁻¹`. Returns `None` if `C` is singular.
    pub fn of_primal_gaussian(c: &Mat5, frame: LocalFrame) -> Option<Covariance> {
        let inv = linalg::inverse(c)?;
        Some(Covariance::from_matrix(linalg::scale(&inv, 1.0 / (4.0 * std::f64::consts::PI.powi(2))), frame))
    }

    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.m[i][j]
    }

    /// Keeps the representation finite: non-finite entries become the bound (diagonal) or 0, and when
    /// the trace exceeds [`MAX_VARIANCE`] the eigenvalues are clamped to it. Clamping eigenvalues (not
    /// rescaling rows) keeps the principal directions: the spectrum of a point light seen at distance `d`
    /// is the line `Ω_θ = −d Ω_x`, and that direction (the depth) must survive the bound.
    pub fn bound(&mut self) {
        // The sum of the entries is finite when they all are (one add each instead of a test each); a sum
        // that overflows only sends finite entries through the exact per-entry check below.
        let sum: f64 = self.m.iter().flatten().sum();
        if !sum.is_finite() && !self.m.iter().flatten().all(|v| v.is_finite()) {
            for i in 0..5 {
                for j in 0..5 {
                    if !self.m[i][j].is_finite() {
                        self.m[i][j] = if i == j { MAX_VARIANCE } else { 0.0 };
                    }
                }
            }
        }
        self.tidy();
        // λ_max ≤ trace and λ_max ≤ the largest Gershgorin row bound: the eigen-decomposition is only
        // needed when both exceed the bound (it then decides whether anything is clamped).
        if linalg::trace(&self.m) > MAX_VARIANCE && gershgorin_max(&self.m) > MAX_VARIANCE {
            let (l, v) = linalg::sym_eigen(&self.m);
            if l[0] > MAX_VARIANCE {
                self.m = linalg::from_eigen(&l, &v, |x| x.clamp(0.0, MAX_VARIANCE));
            }
        }
    }

    /// The part of [`Covariance::bound`] that removes round-off: negative diagonal entries → 0, symmetrised.
    /// Enough after an orthogonal change of frame, which keeps the eigenvalues (so a bounded input stays
    /// bounded) and cannot create non-finite entries.
    #[inline]
    fn tidy(&mut self) {
        for i in 0..5 {
            if self.m[i][i] < 0.0 {
                self.m[i][i] = 0.0;
            }
        }
        linalg::symmetrize(&mut self.m);
    }

    /// `Σ' = AᵀΣA` for the shear `A = I + Σₖ sₖ e_{pₖ} e_{qₖ}ᵀ` (`A[p][q] = s`), when no `q` is also a
    /// `p` (then the terms commute and `A` is their product): the congruence as in-place column updates
    /// (`ΣA`: column q += s·column p) then row updates (row q += s·row p), then [`Covariance::bound`].
    /// Equal to [`Covariance::apply_primal`] with that `A` up to rounding; travel, curvature and motion
    /// are such shears.
    #[inline]
    pub fn apply_shear(&mut self, terms: &[(usize, usize, f64)]) {
        debug_assert!(terms.iter().all(|&(_, q, _)| terms.iter().all(|&(p, _, _)| p != q)));
        let m = &mut self.m;
        for &(p, q, s) in terms {
            for row in m.iter_mut() {
                row[q] += s * row[p];
            }
        }
        for &(p, q, s) in terms {
            let rp = m[p];
            for j in 0..5 {
                m[q][j] += s * rp[j];
            }
        }
        self.bound();
    }

    /// `Σ' = AᵀΣA` for the diagonal `A = I` except `A[k][k] = a` for each `(k, a)` (axes scaled): rows
    /// and columns `k` times `a`, then [`Covariance::bound`].
    #[inline]
    pub fn scale_axes(&mut self, axes: &[(usize, f64)]) {
        for &(k, a) in axes {
            for j in 0..5 {
                self.m[k][j] *= a;
            }
            for i in 0..5 {
                self.m[i][k] *= a;
            }
        }
        self.bound();
    }

    /// `Σ' = AᵀΣA` for the rotation by the angle of cosine `c` and sine `s` in the planes `(X, Y)` and
    /// `(U, V)` (the matrix of [`Covariance::rotate_frame`]), in place, for a symmetric `Σ` (every operator
    /// leaves one). Orthogonal: eigenvalues are kept, so only round-off is removed afterwards. Each entry is
    /// computed once, by the formula of the column-then-row updates (`ΣA`, then `Aᵀ(ΣA)`); the two formulas of
    /// a pair's off-diagonal entry are averaged as [`Covariance::tidy`] does: the same values bit for bit
    /// (test `symmetric_rotation_equals_the_full_updates_bit_for_bit`).
    #[inline]
    pub(crate) fn rotate_pairs(&mut self, c: f64, s: f64) {
        debug_assert!(linalg::is_symmetric(&self.m), "{:?}", self.m);
        let m = &mut self.m;
        for (p, q) in [(X, Y), (U, V)] {
            let (a, b, d) = (m[p][p], m[p][q], m[q][q]);
            // The block after the column updates: (ΣA)[p][p], [q][p], [p][q], [q][q].
            let (pp1, qp1, pq1, qq1) = (c * a + s * b, c * b + s * d, c * b - s * a, c * d - s * b);
            for j in 0..5 {
                if j != p && j != q {
                    let (x, y) = (m[p][j], m[q][j]);
                    let (np, nq) = (c * x + s * y, c * y - s * x);
                    m[p][j] = np;
                    m[j][p] = np;
                    m[q][j] = nq;
                    m[j][q] = nq;
                }
            }
            m[p][p] = c * pp1 + s * qp1;
            m[q][q] = c * qq1 - s * pq1;
            let v = 0.5 * ((c * pq1 + s * qq1) + (c * qp1 - s * pp1));
            m[p][q] = v;
            m[q][p] = v;
        }
        for i in 0..5 {
            if m[i][i] < 0.0 {
                m[i][i] = 0.0;
            }
        }
    }

    /// Linear operator with primal form `l'(δr) = l(A δr)`: `Σ' = Aᵀ Σ A` (TRAP 1, see module doc).
    /// The frame is not changed; operators that change the frame update it themselves.
    pub fn apply_primal(&mut self, a: &Mat5) {
        self.m = linalg::congruence(&self.m, a);
        self.bound();
    }

    /// Convolution of the spectrum with an independent spectrum of covariance `other` (property 6,
    /// eq. 4.8): `Σ' = Σ + Σ_other`. This is the covariance of a primal *product* (occlusion, textures,
    /// cosine, windows).
    pub fn convolve(&mut self, other: &Mat5) {
        self.m = linalg::add(&self.m, other);
        self.bound();
    }

    /// Product of the spectrum with a zero-centred spectrum (a primal *convolution*, e.g. BRDF or
    /// phase-function blur) that only depends on the `K` coordinates `dims` and has covariance `s`
    /// there (`s = 0`: Dirac, the dimension is removed; large `s`: no effect). Gaussian product rule
    /// `Σ' = (Σ⁻¹ + P)⁻¹` with `P = s⁻¹` on `dims` and 0 elsewhere (eq. 4.23 with the correct meaning of
    /// 0), evaluated by Woodbury's identity without inverting `Σ`:
    /// `Σ' = Σ − Σ_{:,d} (Σ_dd + s)⁺ Σ_{d,:}`.
    /// A kernel with a NaN entry carries no information and is ignored.
    pub fn product_with_spectrum<const K: usize>(&mut self, dims: [usize; K], s: &Mat<K>) {
        if s.iter().flatten().any(|v| v.is_nan()) {
            return;
        }
        let mut s = *s;
        for row in s.iter_mut() {
            for v in row.iter_mut() {
                *v = v.clamp(-MAX_VARIANCE, MAX_VARIANCE);
            }
        }
        let mut g: Mat<K> = s;
        for a in 0..K {
            for b in 0..K {
                g[a][b] += self.m[dims[a]][dims[b]];
            }
        }
        let gi = linalg::sym_pinv(&g, PINV_REL_TOL);
        let mut c = [[0.0; K]; 5];
        for (i, ci) in c.iter_mut().enumerate() {
            for a in 0..K {
                ci[a] = self.m[i][dims[a]];
            }
        }
        let mut out = self.m;
        for i in 0..5 {
            for j in 0..5 {
                let mut acc = 0.0;
                for a in 0..K {
                    for b in 0..K {
                        acc += c[i][a] * gi[a][b] * c[j][b];
                    }
                }
                out[i][j] -= acc;
            }
        }
        self.m = linalg::psd_clamp(&out);
        // Dimensions multiplied by a Dirac are exactly zero (round-off would leave ~1e-16·Σ).
        for a in 0..K {
            let d = dims[a];
            if s[a][a] == 0.0 {
                for k in 0..5 {
                    self.m[d][k] = 0.0;
                    self.m[k][d] = 0.0;
                }
            }
        }
        self.bound();
    }

    /// Covariance of the partially integrated signal (property 8, eqs. 4.10–4.11): integrating the
    /// primal over every dimension *not* in `keep` slices the spectrum at 0 there. Computed as the Schur
    /// complement `Σ_kk − Σ_kr Σ_rr⁺ Σ_rk` (equal to `[S_kᵀ Σ⁻¹ S_k]⁻¹` for invertible Σ); regularised as
    /// described in the module documentation.
    pub fn slice<const K: usize>(&self, keep: [usize; K]) -> Mat<K> {
        let mut removed = [0usize; 5];
        let mut nr = 0;
        for d in 0..5 {
            if !keep.contains(&d) {
                removed[nr] = d;
                nr += 1;
            }
        }
        let mut rr: Mat5 = linalg::zero();
        for a in 0..nr {
            for b in 0..nr {
                rr[a][b] = self.m[removed[a]][removed[b]];
            }
        }
        let rri = linalg::sym_pinv(&rr, PINV_REL_TOL);
        let mut out: Mat<K> = [[0.0; K]; K];
        for a in 0..K {
            for b in 0..K {
                let mut v = self.m[keep[a]][keep[b]];
                for p in 0..nr {
                    for q in 0..nr {
                        v -= self.m[keep[a]][removed[p]] * rri[p][q] * self.m[removed[q]][keep[b]];
                    }
                }
                out[a][b] = v;
            }
        }
        linalg::psd_clamp(&out)
    }

    /// The marginal block on `dims` (the covariance of the spectrum projected on those axes; this is
    /// *not* the covariance of the integrated signal, see [`Covariance::slice`]).
    pub fn block<const K: usize>(&self, dims: [usize; K]) -> Mat<K> {
        let mut out: Mat<K> = [[0.0; K]; K];
        for a in 0..K {
            for b in 0..K {
                out[a][b] = self.m[dims[a]][dims[b]];
            }
        }
        out
    }
}

/// Largest Gershgorin row bound `max_i (m_ii + Σ_{j≠i} |m_ij|)`, an upper bound of the largest eigenvalue.
#[inline]
fn gershgorin_max(m: &Mat5) -> f64 {
    let mut g = f64::NEG_INFINITY;
    for (i, row) in m.iter().enumerate() {
        let mut r = row[i];
        for (j, v) in row.iter().enumerate() {
            if j != i {
                r += v.abs();
            }
        }
        g = g.max(r);
    }
    g
}

/// Monte Carlo estimate of a covariance from several light paths reaching the same place in the same
/// frame (properties 4–5): the intensity-weighted mean `Σ = Σₖ wₖ Σₖ / Σₖ wₖ`, with `wₖ` the path's
/// contribution (e.g. luminance of its throughput times emitted radiance).
#[derive(Clone, Copy, Debug, Default)]
pub struct CovarianceAccumulator {
    sum: Mat5,
    /// The same sum with each sample's texture-free companion where [`Self::add_pair`] gave one.
    free: Mat5,
    weight: f64,
    count: u64,
}

impl CovarianceAccumulator {
    pub fn new() -> CovarianceAccumulator {
        CovarianceAccumulator::default()
    }

    /// Adds one sample; non-positive or non-finite weights are ignored (they carry no energy).
    pub fn add(&mut self, c: &Covariance, weight: f64) {
        self.add_pair(c, c, weight);
    }

    /// Adds one sample `c` and, to the texture-free mean ([`Self::mean_texture_free`]), `free` in its place
    /// (the same chain without the camera vertex's texture, in the same frame).
    pub fn add_pair(&mut self, c: &Covariance, free: &Covariance, weight: f64) {
        if !(weight > 0.0) || !weight.is_finite() {
            return;
        }
        for i in 0..5 {
            for j in 0..5 {
                self.sum[i][j] += weight * c.m[i][j];
                self.free[i][j] += weight * free.m[i][j];
            }
        }
        self.weight += weight;
        self.count += 1;
    }

    pub fn merge(&mut self, o: &CovarianceAccumulator) {
        self.sum = linalg::add(&self.sum, &o.sum);
        self.free = linalg::add(&self.free, &o.free);
        self.weight += o.weight;
        self.count += o.count;
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn total_weight(&self) -> f64 {
        self.weight
    }

    /// The weighted mean, `None` if no energy was accumulated.
    pub fn mean(&self, frame: LocalFrame) -> Option<Covariance> {
        if self.weight > 0.0 {
            Some(Covariance::from_matrix(linalg::scale(&self.sum, 1.0 / self.weight), frame))
        } else {
            None
        }
    }

    /// [`Self::mean`] of the texture-free companions ([`Self::add_pair`]; `add`'s samples count as their own).
    pub fn mean_texture_free(&self, frame: LocalFrame) -> Option<Covariance> {
        if self.weight > 0.0 {
            Some(Covariance::from_matrix(linalg::scale(&self.free, 1.0 / self.weight), frame))
        } else {
            None
        }
    }
}

/// The equivalent Gaussian of a 2D spectrum covariance, for plotting: the ellipse `Ωᵀ Σ⁻¹ Ω = n²` has
/// semi-axes `n·sqrt(λᵢ)` along the eigenvectors `axes[i]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ellipse {
    pub std: [f64; 2],
    pub axes: [[f64; 2]; 2],
}

impl Ellipse {
    pub fn of(c: &Mat2) -> Ellipse {
        let (l, v) = linalg::sym_eigen(c);
        Ellipse { std: [l[0].max(0.0).sqrt(), l[1].max(0.0).sqrt()], axes: [[v[0][0], v[1][0]], [v[0][1], v[1][1]]] }
    }

    /// `n` points of the `k`-sigma ellipse.
    pub fn outline(&self, k: f64, n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
                let (s, c) = a.sin_cos();
                let p = k * self.std[0] * c;
                let q = k * self.std[1] * s;
                [p * self.axes[0][0] + q * self.axes[1][0], p * self.axes[0][1] + q * self.axes[1][1]]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frequency::linalg::{diag, frobenius, sub};

    fn frame() -> LocalFrame {
        LocalFrame::from_z([0.0, 0.0, 1.0])
    }

    #[test]
    fn frames_are_orthonormal_right_handed() {
        for z in [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.3, -0.5, 0.2], [1.0, 0.0, 0.0]] {
            let f = LocalFrame::from_z(z);
            assert!((dot(f.x, f.y)).abs() < 1e-14 && (dot(f.x, f.z)).abs() < 1e-14);
            let c = cross(f.x, f.y);
            for k in 0..3 {
                assert!((c[k] - f.z[k]).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn symmetric_rotation_equals_the_full_updates_bit_for_bit() {
        // Oracle: the rotation as it was written before (full column then row updates of both pairs, then tidy).
        fn full(m: &mut Mat5, c: f64, s: f64) {
            for (p, q) in [(X, Y), (U, V)] {
                for row in m.iter_mut() {
                    let (a, b) = (row[p], row[q]);
                    row[p] = c * a + s * b;
                    row[q] = c * b - s * a;
                }
                let (rp, rq) = (m[p], m[q]);
                for j in 0..5 {
                    m[p][j] = c * rp[j] + s * rq[j];
                    m[q][j] = c * rq[j] - s * rp[j];
                }
            }
            for i in 0..5 {
                if m[i][i] < 0.0 {
                    m[i][i] = 0.0;
                }
            }
            linalg::symmetrize(m);
        }
        let mut rnd = linalg::test_rnd(5u64);
        let mut moved = 0;
        for case in 0..2000 {
            let m = linalg::random_psd(&mut rnd, case);
            let a = rnd() * 7.0;
            let (s, c) = if case % 50 == 0 { (0.0, -1.0) } else { a.sin_cos() };
            let mut want = m;
            full(&mut want, c, s);
            let mut got = Covariance { m, frame: frame() };
            got.rotate_pairs(c, s);
            for i in 0..5 {
                for j in 0..5 {
                    assert_eq!(got.m[i][j].to_bits(), want[i][j].to_bits(), "case {case} [{i}][{j}]: {} vs {}", got.m[i][j], want[i][j]);
                }
            }
            moved += (want != m) as u32;
        }
        assert!(moved > 1900, "{moved}");
    }

    #[test]
    fn gaussian_product_with_dirac_removes_dimension_and_conditions_the_rest() {
        // Correlated x–u spectrum: multiplying by δ(Ω_u) must give the slice at Ω_u = 0, i.e. the
        // conditional covariance Σxx − Σxu²/Σuu, and exactly 0 in u (TRAP 3: not "keep the input").
        let mut m = diag([4.0, 1.0, 2.0, 1.0, 0.0]);
        m[X][U] = 1.5;
        m[U][X] = 1.5;
        let mut c = Covariance::from_matrix(m, frame());
        c.product_with_spectrum([U, V], &diag([0.0, 0.0]));
        assert_eq!(c.m[U][U], 0.0);
        assert_eq!(c.m[V][V], 0.0);
        assert!((c.m[X][X] - (4.0 - 1.5 * 1.5 / 2.0)).abs() < 1e-12);
        assert!((c.m[Y][Y] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn gaussian_product_matches_inverse_sum_when_invertible() {
        let mut m = diag([4.0, 1.0, 2.0, 1.0, 3.0]);
        m[X][U] = 1.0;
        m[U][X] = 1.0;
        m[Y][V] = -0.5;
        m[V][Y] = -0.5;
        let mut c = Covariance::from_matrix(m, frame());
        let s = [[0.5, 0.1], [0.1, 0.8]];
        c.product_with_spectrum([U, V], &s);
        // Oracle: (Σ⁻¹ + P)⁻¹ with P the inverse of s embedded in (u, v).
        let mut p = linalg::inverse(&m).unwrap();
        let si = linalg::inverse(&s).unwrap();
        for a in 0..2 {
            for b in 0..2 {
                p[U + a][U + b] += si[a][b];
            }
        }
        let expect = linalg::inverse(&p).unwrap();
        assert!(frobenius(&sub(&c.m, &expect)) < 1e-12 * frobenius(&expect));
    }

    #[test]
    fn slicing_matches_inverse_formula_and_survives_degenerate_removed_dims() {
        let mut m = diag([4.0, 1.0, 2.0, 1.0, 3.0]);
        m[X][T] = 2.0;
        m[T][X] = 2.0;
        let c = Covariance::from_matrix(m, frame());
        let s = c.slice([X, Y]);
        // Oracle: eq. 4.10 literally, [S Σ⁻¹ Sᵀ]⁻¹.
        let inv = linalg::inverse(&m).unwrap();
        let sub2 = [[inv[0][0], inv[0][1]], [inv[1][0], inv[1][1]]];
        let expect = linalg::inverse(&sub2).unwrap();
        assert!(frobenius(&sub(&s, &expect)) < 1e-12);
        // Pinhole, static: zero lens and time variance. 4.10 is undefined (Σ singular), the Schur form
        // gives the spatial block, without NaN.
        let c0 = Covariance::diagonal([4.0, 1.0, 0.0, 0.0, 0.0], frame());
        let s0 = c0.slice([X, Y]);
        assert_eq!(s0, [[4.0, 0.0], [0.0, 1.0]]);
    }

    #[test]
    fn infinite_ends_stay_finite_through_operators() {
        let mut c = Covariance::point_light(frame());
        let mut a = linalg::identity::<5>();
        a[X][U] = -2.0;
        a[Y][V] = -2.0;
        c.apply_primal(&a);
        assert!(c.m.iter().flatten().all(|v| v.is_finite()));
        assert!(c.m[U][U] <= MAX_VARIANCE * (1.0 + 1e-12));
        // The point light seen at distance 2 is a line Ω_u = −2 Ω_x in the spectrum: the correlation
        // coefficient between x and u is −1.
        let rho = c.m[X][U] / (c.m[X][X] * c.m[U][U]).sqrt();
        assert!((rho + 1.0).abs() < 1e-9);
        c.product_with_spectrum([U, V], &diag([0.0, 0.0]));
        assert!(c.m.iter().flatten().all(|v| v.is_finite()));
    }

    #[test]
    fn accumulator_is_intensity_weighted() {
        let a = Covariance::diagonal([1.0, 0.0, 0.0, 0.0, 0.0], frame());
        let b = Covariance::diagonal([4.0, 0.0, 0.0, 0.0, 0.0], frame());
        let mut acc = CovarianceAccumulator::new();
        acc.add(&a, 3.0);
        acc.add(&b, 1.0);
        acc.add(&b, f64::NAN);
        acc.add(&b, 0.0);
        assert_eq!(acc.count(), 2);
        assert!((acc.mean(frame()).unwrap().m[X][X] - 7.0 / 4.0).abs() < 1e-15);
        assert!(CovarianceAccumulator::new().mean(frame()).is_none());
    }

    #[test]
    fn ellipse_axes_follow_eigenvectors() {
        let e = Ellipse::of(&[[2.0, 1.0], [1.0, 2.0]]);
        assert!((e.std[0] - 3f64.sqrt()).abs() < 1e-12 && (e.std[1] - 1.0).abs() < 1e-12);
        assert!((e.axes[0][0].abs() - 0.5f64.sqrt()).abs() < 1e-12);
        assert!((e.axes[0][0] * e.axes[0][1]) > 0.0);
        assert_eq!(e.outline(2.0, 8).len(), 8);
    }
}
