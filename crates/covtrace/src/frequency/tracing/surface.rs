//! One surface vertex of a path in light-to-sensor order: the reflection chain of
//! docs/frequency-conventions.md, refraction, and the motion of the hit object.
use crate::bsdfs::LobeSpectrum;
use crate::frequency::covariance::{cross, dot, normalize, Covariance, LocalFrame, Vec3d, PINV_REL_TOL, T, U, V, X, Y};
use crate::frequency::operators::projection::{back_projection_towards, congruence2, mul2, turn_of, turned, MIN_PROJECTION_COSINE};
use crate::frequency::linalg::{self, Mat2};
use crate::frequency::operators::cosine::cosine_variances;
use crate::frequency::operators::RigidMotion;

/// How the light leaves a vertex (the lobe of the BSDF that carries it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scattering {
    /// Smooth lobe (diffuse, glossy, rough transmission) with its spectrum, and the spatial spectrum of
    /// the lobe's texture in the shading frame `(s, t)` (`Bsdf::texture_spectrum`, thesis 3.48–3.49).
    Smooth(LobeSpectrum, Option<Mat2>),
    /// Perfect mirror or specular refraction (no angular filtering, no cosine).
    Delta,
    /// Null interface: the light passes straight through, unchanged.
    Null,
}

/// A surface vertex as the covariance chain needs it.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceVertex {
    pub p: Vec3d,
    /// Shading frame (`n` outward as the shape defines it).
    pub s: Vec3d,
    pub t: Vec3d,
    pub n: Vec3d,
    /// Geometric normal (the occlusion query's end surface, `OcclusionField::occlusion_between`).
    pub ng: Vec3d,
    /// Shape operator in the shading frame `(s, t)` (`Scene::curvature_tensor`: per-vertex estimates on meshes).
    pub kappa: Mat2,
    /// Velocity and angular velocity of the hit object at `p` (None: static).
    pub motion: Option<(Vec3d, Vec3d)>,
    /// Relative index of refraction of the side the camera path left towards over the side it came
    /// from (`BsdfSample::eta` of the continuation; 1 when unknown or for reflection).
    pub eta: f64,
}

/// `kappa` (in `(s, t)`) re-expressed in the frame's `(x, y)` axes, which lie in the tangent plane.
fn kappa_in_frame(k: &Mat2, v: &SurfaceVertex, f: &LocalFrame) -> Mat2 {
    let r = [[dot(f.x, v.s), dot(f.y, v.s)], [dot(f.x, v.t), dot(f.y, v.t)]];
    let mut out = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            let mut acc = 0.0;
            for a in 0..2 {
                for b in 0..2 {
                    acc += r[a][i] * k[a][b] * r[b][j];
                }
            }
            out[i][j] = acc;
        }
    }
    out
}

/// `w` in the vertex's shading frame (what `LobeSpectrum::outgoing_spectrum` takes).
fn local(v: &SurfaceVertex, w: Vec3d) -> crate::math::Vec3 {
    crate::math::vec3(dot(w, v.s) as f32, dot(w, v.t) as f32, dot(w, v.n) as f32)
}

fn neg(a: Vec3d) -> Vec3d {
    [-a[0], -a[1], -a[2]]
}

/// The diffuse lobe's product (`reflect(&BrdfSpectrum::diffuse())`: a Dirac on both angles, i.e. the
/// Schur complement `Σ − Σ_{:,a}Σ_aa⁺Σ_{a,:}` with the angle rows set to 0) without the general
/// operator's projection on the PSD cone: the Schur complement of a PSD matrix is PSD, so only round-off
/// is left, and skipping the 5×5 eigen-decomposition makes the most frequent vertex several times cheaper.
/// Equal to the operator to round-off (test `diffuse_fast_path_equals_the_operator`). Only the kept block
/// `(x, y, t)` is computed (the angle rows are 0).
pub fn diffuse_product(c: &mut Covariance) {
    let mut out = linalg::zero::<5>();
    angle_schur_complement(&c.m, &mut out, linalg::sym_pinv::<2>);
    for i in [X, Y, T] {
        if out[i][i] < 0.0 {
            out[i][i] = 0.0;
        }
    }
    for (i, j) in [(X, Y), (X, T), (Y, T)] {
        let v = 0.5 * (out[i][j] + out[j][i]);
        out[i][j] = v;
        out[j][i] = v;
    }
    c.m = out;
    c.bound();
}

/// The Schur complement `Σ − Σ_{:,a}Σ_aa⁺Σ_{a,:}` on the kept block `(x, y, t)` of `m` (the diffuse product, eq. 4.23
/// with a Dirac on both angles), written into `out`'s `(x, y, t)` entries as computed (not yet symmetrised).
#[inline]
/// `pinv`: the 2×2 pseudo-inverse (`linalg::sym_pinv`, or `linalg::sym_pinv2` in closed form for the fused vertex).
fn angle_schur_complement(m: &linalg::Mat5, out: &mut linalg::Mat5, pinv: fn(&Mat2, f64) -> Mat2) {
    let g = [[m[U][U], m[U][V]], [m[V][U], m[V][V]]];
    let gi = pinv(&g, PINV_REL_TOL);
    for i in [X, Y, T] {
        let ci = [m[i][U], m[i][V]];
        for j in [X, Y, T] {
            let cj = [m[j][U], m[j][V]];
            out[i][j] = m[i][j] - (ci[0] * (gi[0][0] * cj[0] + gi[0][1] * cj[1]) + ci[1] * (gi[1][0] * cj[0] + gi[1][1] * cj[1]));
        }
    }
}

fn motion_of(v: &SurfaceVertex, f: &LocalFrame) -> Option<RigidMotion> {
    v.motion.map(|(vel, omega)| RigidMotion::of_rigid_body(vel, omega, v.p, v.p, f))
}

/// Applies the vertex to `c`: the light arrives travelling along `w_in` (unit, towards the surface) and
/// leaves along `w_out` (unit, away from it, towards the camera end of the path). On return the frame
/// is the one of the leaving ray (`z = w_out`).
///
/// Lobe spectra come from `LobeSpectrum::outgoing_spectrum` (given in the tangent frame of `w_out` with
/// `e₁` in the plane of `w_in` and `w_out`); the chain applies them after `align_equator(w_out)` on the
/// surface, whose `δθ` axis is in the plane of `n` and `w_out`: the two agree when the three directions
/// are coplanar (at a lobe's peak for mirror-centred lobes) and differ by the azimuth between the two
/// planes otherwise (a rotation of anisotropic lobes only).
///
/// Reflection (docs/frequency-conventions.md): `project_on_surface(n)` → [motion into the object's frame]
/// → `curvature_at_incidence(κ)` → `symmetry` → `curvature_at_incidence(κ re-expressed)` → for smooth
/// lobes: `align_equator` with the plane of incidence and `cosine`, `align_equator(w_out)` and the lobe
/// product → [motion back] → `project_from_surface(w_out)`. `κ` is the shape operator relative to the
/// normal facing the incoming light (a back-side hit sees `−κ`).
///
/// Transmission: `project_on_surface` → [motion] → `curvature_at_incidence(κ, cos i)` (into the frame of
/// the tilted normal) → `align_equator(w_out)` → `refract_specular` (→ cosine and the lobe product for
/// rough/diffuse transmission) → `curvature_at_incidence(−κ, cos t)` (back out of the tilted frame; a
/// model, not measured) → [motion back] → `project_from_surface(w_out)`. The light's indices are
/// `η_i = eta` (the camera path's continuation side, where the light comes from) and `η_t = 1`.
///
/// `fuse` ([`super::TracerOptions::fuse_operators`]): the flat, static diffuse reflection as
/// [`diffuse_reflection_fused`] (one bound for the vertex; equal to the chain up to rounding and where a bound clamps).
pub fn scatter(c: &mut Covariance, v: &SurfaceVertex, w_in: Vec3d, w_out: Vec3d, how: Scattering, fuse: bool) {
    if how == Scattering::Null {
        return;
    }
    // The most frequent vertex (a flat, static diffuse reflector) in fewer passes.
    if let Scattering::Smooth(LobeSpectrum::Diffuse, tex) = how {
        if v.motion.is_none() && v.kappa == [[0.0; 2]; 2] {
            let n = normalize(v.n);
            let cz = dot(c.frame.z, n);
            if (if cz < 0.0 { -dot(w_out, n) } else { dot(w_out, n) }) < 0.0 {
                if fuse {
                    diffuse_reflection_fused(c, v, n, tex, w_in, w_out);
                } else {
                    diffuse_reflection(c, v, n, tex, w_in, w_out);
                }
                return;
            }
        }
    }
    scatter_chain(c, v, w_in, w_out, how);
}

/// [`scatter_chain`] for a flat, static diffuse reflection at the unit normal `n` (of `v`) with the
/// texture spectrum `tex`, equal to it up to rounding (test `fused_diffuse_reflection_equals_the_chain`):
/// the projection's turn and scale, the symmetry and the equator alignment towards the light are one
/// block-diagonal congruence, the texture is added in the turned frame (a sum commutes with the turn), one
/// bound for them (instead of three bounds and two tidies), and the equator alignment towards `w_out`
/// before the diffuse product is skipped (the product, a Schur complement on `(θ, φ)`, commutes with
/// turns of the frame; the back-projection turns the frame to its final `x` from wherever it is).
fn diffuse_reflection(c: &mut Covariance, v: &SurfaceVertex, n: Vec3d, tex: Option<Mat2>, w_in: Vec3d, w_out: Vec3d) {
    let cos_i = project_mirror_and_texture(c, v, n, tex, w_in);
    c.bound();
    c.cosine(cos_i);
    diffuse_product(c);
    c.project_from_surface(w_out);
}

/// [`diffuse_reflection`] with one bound: the projection, symmetry and alignment towards the light as one
/// congruence with the texture added (3.34, 3.38, 4.18, 3.48), the cosine's `Σ_B` (4.22) added, the diffuse product
/// (4.23, a Dirac on both angles: the Schur complement on `(θ, φ)`, its 2×2 pseudo-inverse in closed form) and the back-projection (A.2 inverted) as a
/// congruence of its `(x, y, t)` block, then [`Covariance::bound`] once. Equal to the chain up to rounding where no
/// intermediate bound clamps (test `one_bound_diffuse_reflection_equals_the_chain`).
fn diffuse_reflection_fused(c: &mut Covariance, v: &SurfaceVertex, n: Vec3d, tex: Option<Mat2>, w_in: Vec3d, w_out: Vec3d) {
    let cos_i = project_mirror_and_texture(c, v, n, tex, w_in);
    let (uu, vv) = cosine_variances(cos_i);
    c.m[U][U] += uu;
    c.m[V][V] += vv;
    let mut s = linalg::zero::<5>();
    angle_schur_complement(&c.m, &mut s, linalg::sym_pinv2);
    let (frame, b, _, _) = back_projection_towards(&c.frame, w_out);
    let sym = |i: usize, j: usize| 0.5 * (s[i][j] + s[j][i]);
    let xy = congruence2(&[[s[X][X], sym(X, Y)], [sym(X, Y), s[Y][Y]]], &b);
    let (xt, yt) = (sym(X, T), sym(Y, T));
    let (bxt, byt) = (b[0][0] * xt + b[1][0] * yt, b[0][1] * xt + b[1][1] * yt);
    let mut m = linalg::zero::<5>();
    m[X][X] = xy[0][0];
    m[X][Y] = xy[0][1];
    m[Y][X] = xy[1][0];
    m[Y][Y] = xy[1][1];
    m[X][T] = bxt;
    m[T][X] = bxt;
    m[Y][T] = byt;
    m[T][Y] = byt;
    m[T][T] = s[T][T];
    c.m = m;
    c.frame = frame;
    c.bound();
}

/// The common front of [`diffuse_reflection`] and [`diffuse_reflection_fused`]: the projection's turn and scale,
/// the symmetry and the equator alignment towards the light as one block congruence, the texture added in the turned
/// frame (no bound yet). Returns `|cos|` of the incidence.
fn project_mirror_and_texture(c: &mut Covariance, v: &SurfaceVertex, n: Vec3d, tex: Option<Mat2>, w_in: Vec3d) -> f64 {
    let f0 = c.frame;
    let xn = cross(f0.z, n);
    let (f1, r1) = turned(&f0, if dot(xn, xn) > 1e-20 { turn_of(&f0, xn) } else { None });
    let cz = dot(f0.z, n);
    let cos_i = cz.abs();
    let ac = cos_i.max(MIN_PROJECTION_COSINE);
    let z = if cz < 0.0 { neg(n) } else { n };
    // Projected (x, z × x, ±n), then the symmetry (−x, y, −z).
    let f3 = LocalFrame { x: neg(f1.x), y: cross(z, f1.x), z: neg(z) };
    let (f4, r2) = turned(&f3, turn_of(&f3, neg(w_in)));
    // R₁ · diag(1, cos) · diag(−1, 1) · R₂ on (x, y); R₁ · diag(−1, 1) · R₂ on (θ, φ).
    let pos = mul2(&mul2(&r1, &[[-1.0, 0.0], [0.0, ac]]), &r2);
    let ang = mul2(&mul2(&r1, &[[-1.0, 0.0], [0.0, 1.0]]), &r2);
    let mut a = linalg::zero::<5>();
    for (i, j) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        a[X + i][X + j] = pos[i][j];
        a[U + i][U + j] = ang[i][j];
    }
    a[T][T] = 1.0;
    c.m = linalg::congruence_blocks_2_2_1(&c.m, &a);
    c.frame = f4;
    if let Some(t) = tex {
        let k = kappa_in_frame(&t, v, &c.frame);
        for (i, j) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            c.m[X + i][X + j] += k[i][j];
        }
    }
    cos_i
}

/// [`scatter`] as the general operator chain (every vertex kind).
pub fn scatter_chain(c: &mut Covariance, v: &SurfaceVertex, w_in: Vec3d, w_out: Vec3d, how: Scattering) {
    if how == Scattering::Null {
        return;
    }
    let cos_i = c.project_on_surface(v.n);
    if let Some(m) = motion_of(v, &c.frame) {
        c.motion(&m.inverse());
    }
    // Normal facing the incoming light: −z after the projection.
    let facing_front = dot(v.n, c.frame.z) < 0.0;
    let k = if facing_front { v.kappa } else { [[-v.kappa[0][0], -v.kappa[0][1]], [-v.kappa[1][0], -v.kappa[1][1]]] };
    let reflection = dot(w_out, c.frame.z) < 0.0;
    let cos_o = dot(w_out, v.n).abs();
    // A flat vertex skips the (identity) curvature steps.
    let curved = k.iter().flatten().any(|x| *x != 0.0);
    if curved {
        let k1 = kappa_in_frame(&k, v, &c.frame);
        c.curvature_at_incidence(&k1, cos_i);
    }
    if reflection {
        c.symmetry();
        if curved {
            let k2 = kappa_in_frame(&k, v, &c.frame);
            c.curvature_at_incidence(&k2, cos_i);
        }
        if let Scattering::Smooth(lobe, tex) = how {
            if let Some(t) = tex {
                c.texture(&kappa_in_frame(&t, v, &c.frame));
            }
            let to_light = neg(w_in);
            // Equator alignments (`align_equator` without computing the angle).
            c.turn_x_towards(to_light);
            c.cosine(cos_i);
            c.turn_x_towards(w_out);
            match lobe {
                LobeSpectrum::Diffuse => diffuse_product(c),
                LobeSpectrum::Specular => {}
                _ => c.reflect(&lobe.outgoing_spectrum(local(v, to_light), local(v, w_out))),
            }
        }
    } else {
        c.turn_x_towards(w_out);
        let to_light = neg(w_in);
        // The light's indices: a rough dielectric's lobe knows its interface (interior `eta` on the
        // side z < 0); otherwise the camera path's sampled ratio.
        let (eta_i, eta_t) = match how {
            Scattering::Smooth(LobeSpectrum::MicrofacetTransmission { eta, .. }, _) => {
                let side = |w: Vec3d| if dot(w, v.n) >= 0.0 { 1.0 } else { eta as f64 };
                (side(to_light), side(w_out))
            }
            _ => (v.eta.max(1e-6), 1.0),
        };
        c.refract_specular(eta_i, eta_t, cos_i, cos_o);
        if let Scattering::Smooth(lobe, tex) = how {
            if let Some(t) = tex {
                c.texture(&kappa_in_frame(&t, v, &c.frame));
            }
            c.cosine(cos_i);
            match lobe {
                LobeSpectrum::Diffuse => diffuse_product(c),
                LobeSpectrum::Specular => {}
                _ => c.refract_rough(&lobe.outgoing_spectrum(local(v, to_light), local(v, w_out))),
            }
        }
        if curved {
            let across = cross(w_out, c.frame.z);
            c.turn_x_towards(across);
            let neg_k = [[-k[0][0], -k[0][1]], [-k[1][0], -k[1][1]]];
            let k3 = kappa_in_frame(&neg_k, v, &c.frame);
            c.curvature_at_incidence(&k3, cos_o);
        }
    }
    if let Some(m) = motion_of(v, &c.frame) {
        c.motion(&m);
    }
    c.project_from_surface(w_out);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frequency::covariance::lin;
    use crate::frequency::operators::BrdfSpectrum;

    /// Oracle: the general chain ([`scatter_chain`]) on random PSD matrices, frames, normals (either side),
    /// reflected directions (including normal incidence and exit) and texture spectra.
    #[test]
    fn fused_diffuse_reflection_equals_the_chain() {
        let mut rnd = linalg::test_rnd(11u64);
        let mut fused = 0;
        for case in 0..400 {
            let mut b = [[0.0; 7]; 5];
            for row in b.iter_mut() {
                for x in row.iter_mut() {
                    *x = rnd() * 10.0;
                }
            }
            if case % 3 == 0 {
                b[U] = [0.0; 7];
                b[V] = [0.0; 7];
            }
            let mut m = linalg::zero::<5>();
            for i in 0..5 {
                for j in 0..5 {
                    m[i][j] = (0..7).map(|k| b[i][k] * b[j][k]).sum();
                }
            }
            let z = normalize([rnd(), rnd(), rnd()]);
            let n = if case % 7 == 0 { neg(z) } else { normalize([rnd(), rnd(), rnd()]) };
            let frame = LocalFrame::from_z(z);
            let c0 = Covariance::from_matrix(m, frame);
            // Light travels along z; w_in is that direction; w_out leaves on the side it came from.
            let side = if dot(z, n) < 0.0 { n } else { neg(n) };
            let mut w_out = normalize([rnd(), rnd(), rnd()]);
            if case % 11 == 0 {
                w_out = side;
            }
            if dot(w_out, side) < 0.0 {
                w_out = neg(w_out);
            }
            let t = normalize(cross(n, [0.3, 0.5, 0.7]));
            let v = SurfaceVertex { p: [0.0; 3], s: t, t: cross(n, t), n, ng: n, kappa: [[0.0; 2]; 2], motion: None, eta: 1.0 };
            let tex = (case % 4 == 1).then(|| {
                let (a, b, d) = (rnd() * 40.0, rnd() * 40.0, rnd() * 40.0);
                [[a * a + b * b, b * d], [b * d, d * d + 1.0]]
            });
            let how = Scattering::Smooth(LobeSpectrum::Diffuse, tex);
            let (mut a, mut g) = (c0, c0);
            scatter(&mut a, &v, z, w_out, how, false);
            scatter_chain(&mut g, &v, z, w_out, how);
            let err = linalg::frobenius(&linalg::sub(&a.m, &g.m)) / linalg::frobenius(&g.m).max(1e-300);
            assert!(err < 1e-9, "case {case}: {err}\n{:?}\n{:?}", a.m, g.m);
            for (p, q) in [(a.frame.x, g.frame.x), (a.frame.y, g.frame.y), (a.frame.z, g.frame.z)] {
                assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-9), "case {case}: frames {:?} vs {:?}", a.frame, g.frame);
            }
            fused += (a.m != g.m) as u32;
        }
        // The fused path ran (its rounding differs from the chain's somewhere).
        assert!(fused > 100, "{fused}");
    }

    /// Oracle: the general chain ([`scatter_chain`]): random PSD matrices over six decades (`linalg::random_psd`, some
    /// with a Dirac row), frames, normals on either side, reflected directions (normal exit and grazing ones) and
    /// texture spectra. Where no bound of the chain clamps (its result below 1e9 against the bound's 1e10: all but the
    /// grazing exits of the largest matrices, at most 3 %) the one-bound vertex equals it to a relative Frobenius error of
    /// 1e-8 (measured worst 1.1e-9: the closed-form 2×2 pseudo-inverse of a badly conditioned angle block rounds
    /// otherwise than Jacobi's); where one clamps, see `one_bound_diffuse_reflection_keeps_the_bound`.
    #[test]
    fn one_bound_diffuse_reflection_equals_the_chain() {
        let mut rnd = linalg::test_rnd(17u64);
        let (mut moved, mut worst, mut clamped) = (0, 0.0f64, 0);
        for case in 0..2000 {
            let m = linalg::random_psd(&mut rnd, case);
            let z = normalize([rnd(), rnd(), rnd()]);
            let n = if case % 7 == 0 { neg(z) } else { normalize([rnd(), rnd(), rnd()]) };
            let c0 = Covariance::from_matrix(m, LocalFrame::from_z(z));
            let side = if dot(z, n) < 0.0 { n } else { neg(n) };
            let mut w_out = normalize([rnd(), rnd(), rnd()]);
            if case % 11 == 0 {
                w_out = side;
            }
            if dot(w_out, side) < 0.0 {
                w_out = neg(w_out);
            }
            if case % 13 == 0 {
                // Nearly grazing exit: the back-projection's 1/cos is large.
                w_out = normalize(lin(1.0, cross(n, [0.3, 0.5, 0.7]), 1e-3, side));
            }
            let t = normalize(cross(n, [0.3, 0.5, 0.7]));
            let v = SurfaceVertex { p: [0.0; 3], s: t, t: cross(n, t), n, ng: n, kappa: [[0.0; 2]; 2], motion: None, eta: 1.0 };
            let tex = (case % 4 == 1).then(|| {
                let (a, b, d) = (rnd() * 40.0, rnd() * 40.0, rnd() * 40.0);
                [[a * a + b * b, b * d], [b * d, d * d + 1.0]]
            });
            let how = Scattering::Smooth(LobeSpectrum::Diffuse, tex);
            let (mut a, mut g) = (c0, c0);
            scatter(&mut a, &v, z, w_out, how, true);
            scatter_chain(&mut g, &v, z, w_out, how);
            if linalg::max_abs(&g.m) >= 1e9 {
                clamped += 1;
                continue;
            }
            let err = linalg::frobenius(&linalg::sub(&a.m, &g.m)) / linalg::frobenius(&g.m).max(1e-300);
            assert!(err < 1e-8, "case {case}: {err}\n{:?}\n{:?}", a.m, g.m);
            assert!(linalg::is_symmetric(&a.m) && (0..5).all(|i| a.m[i][i] >= 0.0), "case {case}");
            for (p, q) in [(a.frame.x, g.frame.x), (a.frame.y, g.frame.y), (a.frame.z, g.frame.z)] {
                assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-9), "case {case}: frames {:?} vs {:?}", a.frame, g.frame);
            }
            moved += (a.m != g.m) as u32;
            worst = worst.max(err);
        }
        println!("one-bound diffuse vertex: {moved} of 2000 differ from the chain, worst relative error {worst:.2e}, {clamped} near the bound");
        assert!(moved > 1000 && clamped <= 60, "{moved} {clamped}");
    }

    /// A point light's spectrum (at the bound) through the one-bound vertex and a grazing exit (the bound clamps in
    /// both): finite, bounded, and within a relative Frobenius error of 1e-4 of the chain (measured 1.7e-5: the chain
    /// clamps before the diffuse product as well).
    #[test]
    fn one_bound_diffuse_reflection_keeps_the_bound() {
        let z = normalize([0.2, -0.3, 1.0]);
        let mut c = Covariance::point_light(LocalFrame::from_z(z));
        c.travel(0.5);
        let n = [0.0, 0.0, -1.0];
        let v = SurfaceVertex { p: [0.0; 3], s: [1.0, 0.0, 0.0], t: [0.0, -1.0, 0.0], n, ng: n, kappa: [[0.0; 2]; 2], motion: None, eta: 1.0 };
        let w_out = normalize([0.9, 0.1, -0.01]);
        let mut g = c;
        scatter(&mut c, &v, z, w_out, Scattering::Smooth(LobeSpectrum::Diffuse, None), true);
        scatter_chain(&mut g, &v, z, w_out, Scattering::Smooth(LobeSpectrum::Diffuse, None));
        let (l, _) = linalg::sym_eigen(&c.m);
        assert!(c.m.iter().flatten().all(|x| x.is_finite()) && l[0] <= crate::frequency::covariance::MAX_VARIANCE * (1.0 + 1e-12), "{l:?}");
        let err = linalg::frobenius(&linalg::sub(&c.m, &g.m)) / linalg::frobenius(&g.m);
        assert!(err < 1e-4, "{err}");
    }

    #[test]
    fn diffuse_product_on_the_kept_block_equals_the_full_product_bit_for_bit() {
        // Oracle: the product as it was written before (all 25 entries, then the angle rows set to 0).
        fn full(c: &mut Covariance) {
            let g = [[c.m[U][U], c.m[U][V]], [c.m[V][U], c.m[V][V]]];
            let gi = linalg::sym_pinv(&g, PINV_REL_TOL);
            let mut out = c.m;
            for i in 0..5 {
                let ci = [c.m[i][U], c.m[i][V]];
                for j in 0..5 {
                    let cj = [c.m[j][U], c.m[j][V]];
                    out[i][j] -= ci[0] * (gi[0][0] * cj[0] + gi[0][1] * cj[1]) + ci[1] * (gi[1][0] * cj[0] + gi[1][1] * cj[1]);
                }
            }
            for k in 0..5 {
                out[U][k] = 0.0;
                out[k][U] = 0.0;
                out[V][k] = 0.0;
                out[k][V] = 0.0;
            }
            for i in 0..5 {
                if out[i][i] < 0.0 {
                    out[i][i] = 0.0;
                }
            }
            linalg::symmetrize(&mut out);
            c.m = out;
            c.bound();
        }
        let mut rnd = linalg::test_rnd(13u64);
        for case in 0..2000 {
            let m = linalg::random_psd(&mut rnd, case);
            let c0 = Covariance::from_matrix(m, LocalFrame::from_z([0.0, 0.0, 1.0]));
            let (mut a, mut want) = (c0, c0);
            diffuse_product(&mut a);
            full(&mut want);
            for i in 0..5 {
                for j in 0..5 {
                    assert_eq!(a.m[i][j].to_bits(), want.m[i][j].to_bits(), "case {case} [{i}][{j}]");
                }
            }
        }
    }

    #[test]
    fn diffuse_fast_path_equals_the_operator() {
        // Random PSD matrices (Gram matrices of a fixed pseudo-random 5×7 factor), some with a Dirac angle.
        let mut rnd = linalg::test_rnd(7u64);
        for case in 0..50 {
            let mut b = [[0.0; 7]; 5];
            for row in b.iter_mut() {
                for v in row.iter_mut() {
                    *v = rnd() * 10.0;
                }
            }
            if case % 5 == 0 {
                b[U] = [0.0; 7];
            }
            let mut m = linalg::zero::<5>();
            for i in 0..5 {
                for j in 0..5 {
                    m[i][j] = (0..7).map(|k| b[i][k] * b[j][k]).sum();
                }
            }
            let c0 = Covariance::from_matrix(m, LocalFrame::from_z([0.0, 0.0, 1.0]));
            let mut a = c0;
            a.reflect(&BrdfSpectrum::diffuse());
            let mut f = c0;
            diffuse_product(&mut f);
            let err = linalg::frobenius(&linalg::sub(&a.m, &f.m)) / linalg::frobenius(&a.m).max(1e-300);
            assert!(err < 1e-9, "case {case}: {err}");
        }
    }
}
