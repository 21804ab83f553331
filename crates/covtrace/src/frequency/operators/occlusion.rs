//! Partial occlusion (§3.3.2, §4.2.4.2).
use super::window_variance;
use crate::frequency::covariance::{Covariance, T, U, V, X, Y};
use crate::frequency::linalg::{self, Mat2};

impl Covariance {
    /// Occlusion, eq. 4.16 `Σ' = Σ + Σ_O`, with a planar occluder's spatial covariance `sigma_o`
    /// (eq. 4.17, cycles² per unit² in the frame's tangent plane; e.g. from the occlusion grid, 4.32).
    pub fn occlude_planar(&mut self, sigma_o: &Mat2) {
        let mut s = linalg::zero::<5>();
        s[X][X] = sigma_o[0][0];
        s[X][Y] = sigma_o[0][1];
        s[Y][X] = sigma_o[1][0];
        s[Y][Y] = sigma_o[1][1];
        self.convolve(&s);
    }

    /// Non-planar occluder (3.30, A.1): the visibility is the product of two half-planes
    /// `r_t(δx, δθ) = 1 if e·(δx + t δθ) > −d`, at the distances `t_min`, `t_max` along the ray (from the
    /// current position) of the nearest and farthest occluder, with `e` the unit edge normal in the
    /// frame's tangent plane (pointing away from the occluder) and `d` the distance from the ray to the
    /// occluder. Each half-plane is modelled as a window in `s = e·(δx + tδθ)` of half-width `d`
    /// ([`window_variance`]); its spectrum lies on the line `Ω = λ (e, t e)`, covariance
    /// `w(d) (e, te)(e, te)ᵀ`; the product of the two windows adds them (property 6), giving the wedge of
    /// 3.16. A.5 as printed has the wedge factors in the numerator; the convolution of the two
    /// `δ(tΩ_x + Ω_θ)/(2iπΩ_x)` terms gives `(t_max−t_min)/(4π² (t_maxΩ_x+Ω_θ)(t_minΩ_x+Ω_θ))` (up to
    /// phase), which decays as it must. Measured: `planar_and_wedge_occluders_add_windows`.
    ///
    /// One occluder (`t_min == t_max`, e.g. a single voxel of the occlusion grid) is one half-plane: the
    /// wedge's product is then `r_t · r_t = r_t` (A.5's cross term carries the factor `t_max − t_min` and
    /// vanishes), so its window is added once. Adding it twice, as two Gaussian windows would, halves the
    /// edge's width: on fig. 4.10's soft shadow with the exact blocker windows that made the traced spatial
    /// spectrum 1.18× the exact field's (tests/probe.rs, `soft_shadow_*`).
    pub fn occlude_wedge(&mut self, e: [f64; 2], d: f64, t_min: f64, t_max: f64) {
        if t_min == t_max {
            self.occlude_half_planes(e, &[(t_min, d)]);
        } else {
            self.occlude_half_planes(e, &[(t_min, d), (t_max, d)]);
        }
    }

    /// The product of half-planes `e·(δx + t δθ) > −d`, one per `(t, d)`, each modelled as in
    /// [`Covariance::occlude_wedge`] with its own distance (`OcclusionWindow::half_planes` gives them).
    pub fn occlude_half_planes(&mut self, e: [f64; 2], planes: &[(f64, f64)]) {
        self.convolve(&half_planes_window(e, planes.iter().map(|&(t, d)| HalfPlane { t, d, speed: 0.0 })));
    }

    /// Moving occluders (§3.3.8: motion into the occluder's frame, the still window, motion back): the
    /// product of half-planes `e·(δx + t δθ − s δt) > −d`, `s = e·v` the speed of each occluder's edge
    /// along `e` (scene units per unit of the time axis). Its spectrum lies on `Ω = λ (e, te, −s)`, so
    /// the shutter's integration blurs the edge along its motion; `s = 0` is
    /// [`Covariance::occlude_half_planes`]. Measured: `moving_half_plane_window_shears_time`.
    pub fn occlude_moving_half_planes(&mut self, e: [f64; 2], planes: &[HalfPlane]) {
        self.convolve(&half_planes_window(e, planes.iter().copied()));
    }

    /// [`Covariance::occlude_moving_half_planes`] (eq. 4.16) then [`Covariance::travel`] (eq. 4.14–4.15) with one
    /// bound, after the travel (equal to the two up to where the occlusion's own bound would clamp; test
    /// `occlusion_then_travel_with_one_bound_equals_the_two`). No planes: the travel alone.
    pub fn occlude_then_travel(&mut self, e: [f64; 2], planes: &[HalfPlane], d: f64) {
        if !planes.is_empty() {
            self.m = linalg::add(&self.m, &half_planes_window(e, planes.iter().copied()));
        }
        self.travel(d);
    }
}

/// One occluder's half-plane window of [`Covariance::occlude_moving_half_planes`]: at distance `t` along
/// the ray, `d` from it, its edge moving at `speed` along the edge normal (toward the ray: positive).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct HalfPlane {
    pub t: f64,
    pub d: f64,
    pub speed: f64,
}

/// The windows of the half-planes `planes` with edge normal `e` (eq. 4.16's `Σ_O`, summed as property 6's product of
/// windows): [`add_half_plane`] of each, in order, from zero.
fn half_planes_window(e: [f64; 2], planes: impl Iterator<Item = HalfPlane>) -> linalg::Mat<5> {
    let mut s = linalg::zero::<5>();
    for p in planes {
        add_half_plane(&mut s, e, p);
    }
    s
}

/// Adds the window covariance `w(d) a aᵀ`, `a = (e, t e, −speed)` on `(x, y, θ, φ, t)`.
fn add_half_plane(s: &mut linalg::Mat<5>, e: [f64; 2], p: HalfPlane) {
    let w = window_variance(p.d);
    let vec = [e[0], e[1], p.t * e[0], p.t * e[1], -p.speed];
    let idx = [X, Y, U, V, T];
    let n = if p.speed == 0.0 { 4 } else { 5 };
    for a in 0..n {
        for b in 0..n {
            s[idx[a]][idx[b]] += w * vec[a] * vec[b];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frequency::covariance::LocalFrame;

    /// Oracle: [`Covariance::occlude_moving_half_planes`] then [`Covariance::travel`], each with its bound, on random PSD
    /// matrices over six decades, edges, one or two (moving) half-planes at windows down to 1e-3 and travels up to 10:
    /// relative Frobenius error below 1e-12 where the occlusion's bound does not clamp (asserted), and no plane is the
    /// travel alone, bit for bit.
    #[test]
    fn occlusion_then_travel_with_one_bound_equals_the_two() {
        let mut rnd = linalg::test_rnd(23u64);
        let mut moved = 0;
        for case in 0..2000 {
            let m = linalg::random_psd(&mut rnd, case);
            let c0 = Covariance::from_matrix(m, LocalFrame::from_z([0.0, 0.0, 1.0]));
            let a = rnd() * 7.0;
            let e = [a.cos(), a.sin()];
            let plane = |r: &mut dyn FnMut() -> f64| HalfPlane { t: (r() + 0.5) * 3.0, d: 10f64.powf(-3.0 + 3.0 * (r() + 0.5)), speed: if case % 2 == 0 { 0.0 } else { r() } };
            let planes = [plane(&mut rnd), plane(&mut rnd)];
            let k = case % 3;
            let d = (rnd() + 0.5) * 10.0;
            let (mut f, mut g) = (c0, c0);
            f.occlude_then_travel(e, &planes[..k], d);
            if k > 0 {
                g.occlude_moving_half_planes(e, &planes[..k]);
                assert!(linalg::max_abs(&g.m) < 1e9, "case {case}: no clamp");
            }
            g.travel(d);
            if k == 0 {
                assert_eq!(f.m, g.m, "case {case}");
                continue;
            }
            let err = linalg::frobenius(&linalg::sub(&f.m, &g.m)) / linalg::frobenius(&g.m).max(1e-300);
            assert!(err < 1e-12, "case {case}: {err}");
            moved += (f.m != g.m) as u32;
        }
        assert!(moved > 0, "{moved}");
    }
}
