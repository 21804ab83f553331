//! Small dense linear algebra for the frequency analysis: N×N f64 matrices as `[[f64; N]; N]`
//! (row-major, `m[row][col]`), symmetric eigen-decomposition by cyclic Jacobi, Cholesky, pseudo-inverse
//! with an explicit tolerance and a pivoted general inverse. N is at most 5 here, so everything is
//! stack-allocated and unrolled by the compiler.

pub type Mat<const N: usize> = [[f64; N]; N];
pub type Mat5 = Mat<5>;
pub type Mat2 = Mat<2>;

pub fn zero<const N: usize>() -> Mat<N> {
    [[0.0; N]; N]
}

pub fn identity<const N: usize>() -> Mat<N> {
    let mut m = zero::<N>();
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    m
}

pub fn diag<const N: usize>(d: [f64; N]) -> Mat<N> {
    let mut m = zero::<N>();
    for i in 0..N {
        m[i][i] = d[i];
    }
    m
}

pub fn mul<const N: usize>(a: &Mat<N>, b: &Mat<N>) -> Mat<N> {
    let mut c = zero::<N>();
    for i in 0..N {
        for k in 0..N {
            let aik = a[i][k];
            if aik != 0.0 {
                for j in 0..N {
                    c[i][j] += aik * b[k][j];
                }
            }
        }
    }
    c
}

pub fn transpose<const N: usize>(a: &Mat<N>) -> Mat<N> {
    let mut t = zero::<N>();
    for i in 0..N {
        for j in 0..N {
            t[j][i] = a[i][j];
        }
    }
    t
}

pub fn add<const N: usize>(a: &Mat<N>, b: &Mat<N>) -> Mat<N> {
    let mut c = *a;
    for i in 0..N {
        for j in 0..N {
            c[i][j] += b[i][j];
        }
    }
    c
}

pub fn sub<const N: usize>(a: &Mat<N>, b: &Mat<N>) -> Mat<N> {
    let mut c = *a;
    for i in 0..N {
        for j in 0..N {
            c[i][j] -= b[i][j];
        }
    }
    c
}

pub fn scale<const N: usize>(a: &Mat<N>, s: f64) -> Mat<N> {
    let mut c = *a;
    for row in c.iter_mut() {
        for v in row.iter_mut() {
            *v *= s;
        }
    }
    c
}

/// `Aᵀ S A`, the congruence used by every linear operator (see covariance.rs for the convention).
pub fn congruence<const N: usize>(s: &Mat<N>, a: &Mat<N>) -> Mat<N> {
    let sa = mul(s, a);
    let mut c = mul(&transpose(a), &sa);
    symmetrize(&mut c);
    c
}

/// [`congruence`] for a 5×5 `a` that is zero outside the diagonal blocks `{0, 1}`, `{2, 3}`, `{4}` (the
/// position, angle and time blocks): only the blocks' products are formed, in the order of the generic
/// product, so for a finite `s` the result equals `congruence(s, a)` bit for bit (a term the generic
/// product adds with a zero factor is a signed zero, which leaves a sum started at `+0` unchanged).
pub fn congruence_blocks_2_2_1(s: &Mat5, a: &Mat5) -> Mat5 {
    // Sums started at +0 as the generic product's.
    #[inline(always)]
    fn two(p0: f64, q0: f64, p1: f64, q1: f64) -> f64 {
        (0.0 + p0 * q0) + p1 * q1
    }
    let mut sa = zero::<5>();
    for (row, r) in sa.iter_mut().zip(s) {
        *row = [
            two(r[0], a[0][0], r[1], a[1][0]),
            two(r[0], a[0][1], r[1], a[1][1]),
            two(r[2], a[2][2], r[3], a[3][2]),
            two(r[2], a[2][3], r[3], a[3][3]),
            0.0 + r[4] * a[4][4],
        ];
    }
    let mut c = zero::<5>();
    for j in 0..5 {
        c[0][j] = two(a[0][0], sa[0][j], a[1][0], sa[1][j]);
        c[1][j] = two(a[0][1], sa[0][j], a[1][1], sa[1][j]);
        c[2][j] = two(a[2][2], sa[2][j], a[3][2], sa[3][j]);
        c[3][j] = two(a[2][3], sa[2][j], a[3][3], sa[3][j]);
        c[4][j] = 0.0 + a[4][4] * sa[4][j];
    }
    symmetrize(&mut c);
    c
}

/// Removes round-off asymmetry: `(M + Mᵀ)/2`.
pub fn symmetrize<const N: usize>(m: &mut Mat<N>) {
    for i in 0..N {
        for j in (i + 1)..N {
            let v = 0.5 * (m[i][j] + m[j][i]);
            m[i][j] = v;
            m[j][i] = v;
        }
    }
}

/// Whether `m` equals its transpose exactly.
pub fn is_symmetric<const N: usize>(m: &Mat<N>) -> bool {
    (0..N).all(|i| (i + 1..N).all(|j| m[i][j] == m[j][i]))
}

pub fn trace<const N: usize>(m: &Mat<N>) -> f64 {
    (0..N).map(|i| m[i][i]).sum()
}

pub fn frobenius<const N: usize>(m: &Mat<N>) -> f64 {
    m.iter().flatten().map(|v| v * v).sum::<f64>().sqrt()
}

pub fn max_abs<const N: usize>(m: &Mat<N>) -> f64 {
    m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()))
}

/// Symmetric eigen-decomposition by cyclic Jacobi rotations.
/// Returns `(eigenvalues, V)` with `M = V diag(λ) Vᵀ`; column `j` of `V` is the eigenvector of `λ[j]`.
/// Eigenvalues are sorted in decreasing order. Converges to machine precision in a few sweeps for N ≤ 5.
pub fn sym_eigen<const N: usize>(m: &Mat<N>) -> ([f64; N], Mat<N>) {
    let mut a = *m;
    symmetrize(&mut a);
    let mut v = identity::<N>();
    let norm = frobenius(&a);
    if norm == 0.0 || !norm.is_finite() {
        let mut l = [0.0; N];
        for i in 0..N {
            l[i] = a[i][i];
        }
        return (l, v);
    }
    for _sweep in 0..64 {
        let mut off = 0.0;
        for i in 0..N {
            for j in (i + 1)..N {
                off += a[i][j] * a[i][j];
            }
        }
        if off.sqrt() <= 1e-15 * norm {
            break;
        }
        for p in 0..N {
            for q in (p + 1)..N {
                let apq = a[p][q];
                if apq.abs() <= 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..N {
                    let akp = a[k][p];
                    let akq = a[k][q];
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..N {
                    let apk = a[p][k];
                    let aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for k in 0..N {
                    let vkp = v[k][p];
                    let vkq = v[k][q];
                    v[k][p] = c * vkp - s * vkq;
                    v[k][q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order: [usize; N] = [0; N];
    for (i, o) in order.iter_mut().enumerate() {
        *o = i;
    }
    order.sort_by(|&i, &j| a[j][j].partial_cmp(&a[i][i]).unwrap_or(std::cmp::Ordering::Equal));
    let mut l = [0.0; N];
    let mut vs = zero::<N>();
    for (dst, &src) in order.iter().enumerate() {
        l[dst] = a[src][src];
        for k in 0..N {
            vs[k][dst] = v[k][src];
        }
    }
    (l, vs)
}

/// Rebuilds `V diag(f(λ)) Vᵀ`.
pub fn from_eigen<const N: usize>(l: &[f64; N], v: &Mat<N>, f: impl Fn(f64) -> f64) -> Mat<N> {
    let mut m = zero::<N>();
    for k in 0..N {
        let fl = f(l[k]);
        if fl == 0.0 {
            continue;
        }
        for i in 0..N {
            for j in 0..N {
                m[i][j] += v[i][k] * fl * v[j][k];
            }
        }
    }
    symmetrize(&mut m);
    m
}

/// Moore–Penrose pseudo-inverse of a symmetric matrix: eigenvalues with `|λ| <= rel_tol · max|λ|`
/// (or exactly 0) are treated as 0 and stay 0. The caller chooses the tolerance; see covariance.rs.
pub fn sym_pinv<const N: usize>(m: &Mat<N>, rel_tol: f64) -> Mat<N> {
    let (l, v) = sym_eigen(m);
    let lmax = l.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let cut = rel_tol * lmax;
    from_eigen(&l, &v, |x| if x.abs() <= cut || x == 0.0 { 0.0 } else { 1.0 / x })
}

/// [`sym_pinv`] of a symmetric 2×2 matrix in closed form (the same cut; equal to it up to rounding away from the cut):
/// eigenvalues `mean ± r`, the smaller of a PSD matrix as `det / λ₁`; both kept: the adjugate over the determinant; one:
/// `(M − λ₂I) / ((λ₁ − λ₂) λ₁)` (the projector on `λ₁`'s eigenvector over `λ₁`). Test `closed_form_2x2_pinv_equals_jacobis`.
pub fn sym_pinv2(m: &Mat2, rel_tol: f64) -> Mat2 {
    let (a, b, d) = (m[0][0], 0.5 * (m[0][1] + m[1][0]), m[1][1]);
    let mean = 0.5 * (a + d);
    let r = (0.5 * (a - d)).hypot(b);
    let det = a * d - b * b;
    let (l1, l2) = if mean >= 0.0 { (mean + r, if mean + r > 0.0 { det / (mean + r) } else { 0.0 }) } else { (mean + r, mean - r) };
    let lmax = l1.abs().max(l2.abs());
    let cut = rel_tol * lmax;
    let keep = |x: f64| !(x.abs() <= cut || x == 0.0);
    match (keep(l1), keep(l2)) {
        (true, true) => [[d / det, -b / det], [-b / det, a / det]],
        (k1, k2) if k1 != k2 => {
            // The kept one's projector (M − λ_other I)/(λ − λ_other), over λ.
            let (l, o) = if k1 { (l1, l2) } else { (l2, l1) };
            let f = 1.0 / ((l - o) * l);
            [[(a - o) * f, b * f], [b * f, (d - o) * f]]
        }
        _ => [[0.0; 2]; 2],
    }
}

/// Projects a symmetric matrix onto the positive semi-definite cone (negative eigenvalues → 0).
pub fn psd_clamp<const N: usize>(m: &Mat<N>) -> Mat<N> {
    // Fast path: positive definite up to a round-off shift, nothing to clamp (no eigen-decomposition).
    let mut shifted = *m;
    symmetrize(&mut shifted);
    let eps = 1e-12 * trace(&shifted).abs() + 1e-300;
    for i in 0..N {
        shifted[i][i] += eps;
    }
    if cholesky(&shifted).is_some() {
        let mut c = *m;
        symmetrize(&mut c);
        return c;
    }
    let (l, v) = sym_eigen(m);
    if l.iter().all(|&x| x >= 0.0) {
        let mut c = *m;
        symmetrize(&mut c);
        return c;
    }
    from_eigen(&l, &v, |x| x.max(0.0))
}

/// Cholesky factor `L` (lower) of a symmetric positive-definite matrix, `None` if not positive definite.
pub fn cholesky<const N: usize>(m: &Mat<N>) -> Option<Mat<N>> {
    let mut l = zero::<N>();
    for j in 0..N {
        let mut d = m[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let dj = d.sqrt();
        l[j][j] = dj;
        for i in (j + 1)..N {
            let mut s = m[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / dj;
        }
    }
    Some(l)
}

/// Determinant of a symmetric positive semi-definite matrix as the product of its eigenvalues
/// (negative round-off eigenvalues clamped to 0).
pub fn sym_det<const N: usize>(m: &Mat<N>) -> f64 {
    let (l, _) = sym_eigen(m);
    l.iter().map(|x| x.max(0.0)).product()
}

/// General inverse by Gauss–Jordan elimination with partial pivoting; `None` if singular
/// (pivot below `1e-14` times the largest entry).
pub fn inverse<const N: usize>(m: &Mat<N>) -> Option<Mat<N>> {
    let mut a = *m;
    let mut inv = identity::<N>();
    let scale_ref = max_abs(m);
    if scale_ref == 0.0 || !scale_ref.is_finite() {
        return None;
    }
    for c in 0..N {
        let mut p = c;
        for r in (c + 1)..N {
            if a[r][c].abs() > a[p][c].abs() {
                p = r;
            }
        }
        if a[p][c].abs() <= 1e-14 * scale_ref {
            return None;
        }
        a.swap(c, p);
        inv.swap(c, p);
        let d = 1.0 / a[c][c];
        for j in 0..N {
            a[c][j] *= d;
            inv[c][j] *= d;
        }
        for r in 0..N {
            if r != c {
                let f = a[r][c];
                if f != 0.0 {
                    for j in 0..N {
                        a[r][j] -= f * a[c][j];
                        inv[r][j] -= f * inv[c][j];
                    }
                }
            }
        }
    }
    Some(inv)
}

/// Uniform numbers in [−0.5, 0.5) for tests, a fixed sequence per seed (the 53 high bits of a `mix64` chain).
#[cfg(test)]
pub(crate) fn test_rnd(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = crate::samplers::hash::mix64(state);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// A random symmetric PSD matrix for tests: the Gram matrix of a 5×7 factor of `rnd()` entries scaled by
/// `10^(case % 7 − 3)`, with one zero row (a Dirac dimension) when `case % 3 == 0`.
#[cfg(test)]
pub(crate) fn random_psd(rnd: &mut impl FnMut() -> f64, case: usize) -> Mat5 {
    let mut b = [[0.0; 7]; 5];
    for row in b.iter_mut() {
        for v in row.iter_mut() {
            *v = rnd() * 10f64.powi((case % 7) as i32 - 3);
        }
    }
    if case % 3 == 0 {
        b[case % 5] = [0.0; 7];
    }
    let mut m = zero::<5>();
    for i in 0..5 {
        for j in 0..5 {
            m[i][j] = (0..7).map(|k| b[i][k] * b[j][k]).sum();
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Oracle: [`sym_pinv`] (Jacobi) on random symmetric 2×2 matrices over twelve decades: PSD, rank one, zero, indefinite
    /// and negative, and eigenvalue ratios on both sides of the cut: relative Frobenius error below `1e-9 + 1e-14·λ₁/λ₂`
    /// (the inverse of a kept small eigenvalue is conditioned by the ratio in either method) wherever both agree on
    /// what is cut (all but ratios within 1 % of the cut, which are skipped and counted).
    #[test]
    fn closed_form_2x2_pinv_equals_jacobis() {
        let mut rnd = test_rnd(31u64);
        let (mut skipped, mut cut) = (0, 0);
        for case in 0..5000 {
            let scale = 10f64.powi((case % 13) as i32 - 6);
            let t = rnd() * 7.0;
            let (c, s) = (t.cos(), t.sin());
            let l1 = scale * (rnd() + 0.5);
            let ratio = match case % 6 {
                0 => 0.0,
                1 => 10f64.powf(-14.0 + 8.0 * (rnd() + 0.5)),
                2 => -(rnd() + 0.5),
                3 => rnd() + 0.5,
                4 => 1.0,
                _ => 1e-3 * (rnd() + 0.5),
            };
            let l2 = ratio * l1;
            let sign = if case % 29 == 0 { -1.0 } else { 1.0 };
            let m = [[sign * (c * c * l1 + s * s * l2), sign * c * s * (l1 - l2)], [sign * c * s * (l1 - l2), sign * (s * s * l1 + c * c * l2)]];
            let m = if case % 101 == 0 { [[0.0; 2]; 2] } else { m };
            if (ratio.abs() / 1e-10 - 1.0).abs() < 0.01 {
                skipped += 1;
                continue;
            }
            let (got, want) = (sym_pinv2(&m, 1e-10), sym_pinv(&m, 1e-10));
            let err = frobenius(&sub(&got, &want)) / frobenius(&want).max(1e-300);
            let tol = 1e-9 + if ratio.abs() > 1e-10 { 1e-14 / ratio.abs() } else { 0.0 };
            assert!(err < tol || (want == [[0.0; 2]; 2] && got == want), "case {case}: {m:?}: {got:?} vs {want:?} ({err})");
            cut += (ratio.abs() < 1e-10) as u32;
        }
        assert!(skipped < 50 && cut > 100, "{skipped} {cut}");
    }

    #[test]
    fn block_congruence_equals_the_generic_one_bit_for_bit() {
        let mut rnd = test_rnd(3u64);
        for case in 0..200 {
            let mut b = [[0.0; 5]; 5];
            for row in b.iter_mut() {
                for v in row.iter_mut() {
                    *v = rnd() * 10f64.powi((case % 7) as i32 - 3);
                }
            }
            // Exact zeros in the covariance (a Dirac dimension) and in the map.
            if case % 3 == 0 {
                b[case % 5] = [0.0; 5];
            }
            let mut s = zero::<5>();
            for i in 0..5 {
                for j in 0..5 {
                    s[i][j] = (0..5).map(|k| b[i][k] * b[j][k]).sum();
                }
            }
            let mut a = zero::<5>();
            for (lo, hi) in [(0, 2), (2, 4), (4, 5)] {
                for i in lo..hi {
                    for j in lo..hi {
                        a[i][j] = if (case + i + 2 * j) % 5 == 0 { 0.0 } else { rnd() * 4.0 };
                    }
                }
            }
            let want = congruence(&s, &a);
            let got = congruence_blocks_2_2_1(&s, &a);
            for i in 0..5 {
                for j in 0..5 {
                    assert_eq!(got[i][j].to_bits(), want[i][j].to_bits(), "case {case} [{i}][{j}]: {} vs {}", got[i][j], want[i][j]);
                }
            }
        }
    }

    fn test_matrix() -> Mat5 {
        // B Bᵀ with a fixed, hand-written B: symmetric positive definite.
        let b = [
            [1.0, 0.2, -0.3, 0.0, 0.5],
            [0.0, 2.0, 0.1, 0.4, 0.0],
            [0.7, 0.0, 1.5, -0.2, 0.1],
            [0.0, -0.6, 0.0, 0.8, 0.3],
            [0.2, 0.0, 0.9, 0.0, 1.1],
        ];
        mul(&b, &transpose(&b))
    }

    #[test]
    fn eigen_reconstructs_and_is_orthonormal() {
        let m = test_matrix();
        let (l, v) = sym_eigen(&m);
        let r = from_eigen(&l, &v, |x| x);
        assert!(frobenius(&sub(&r, &m)) < 1e-12 * frobenius(&m));
        let vtv = mul(&transpose(&v), &v);
        assert!(frobenius(&sub(&vtv, &identity())) < 1e-12);
        for k in 0..4 {
            assert!(l[k] >= l[k + 1]);
        }
    }

    #[test]
    fn inverse_cholesky_and_pinv_agree_on_spd() {
        let m = test_matrix();
        let inv = inverse(&m).expect("spd is invertible");
        assert!(frobenius(&sub(&mul(&m, &inv), &identity())) < 1e-10);
        let p = sym_pinv(&m, 1e-12);
        assert!(frobenius(&sub(&p, &inv)) < 1e-9 * frobenius(&inv));
        let l = cholesky(&m).expect("spd");
        assert!(frobenius(&sub(&mul(&l, &transpose(&l)), &m)) < 1e-12 * frobenius(&m));
        let det_chol: f64 = (0..5).map(|i| l[i][i] * l[i][i]).product();
        assert!((sym_det(&m) - det_chol).abs() < 1e-10 * det_chol);
    }

    #[test]
    fn pinv_of_rank_deficient_keeps_null_space() {
        let m = diag([4.0, 0.0, 2.0, 0.0, 0.0]);
        let p = sym_pinv(&m, 1e-12);
        assert_eq!(p[0][0], 0.25);
        assert_eq!(p[2][2], 0.5);
        assert_eq!(p[1][1], 0.0);
        assert!(inverse(&m).is_none());
        assert!(cholesky(&m).is_none());
    }
}
