//! Partial occlusion (§3.3.2, §4.2.4.2).
use super::window_variance;
use crate::frequency::covariance::{Covariance, U, V, X, Y};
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
        let mut s = linalg::zero::<5>();
        for &(t, d) in planes {
            let w = window_variance(d);
            let vec = [e[0], e[1], t * e[0], t * e[1]];
            let idx = [X, Y, U, V];
            for a in 0..4 {
                for b in 0..4 {
                    s[idx[a]][idx[b]] += w * vec[a] * vec[b];
                }
            }
        }
        self.convolve(&s);
    }
}
