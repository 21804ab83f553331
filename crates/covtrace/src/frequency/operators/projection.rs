//! Projection of the local light field onto a plane and back (§3.3.3.2, appendix A.2).
use crate::frequency::covariance::{cross, dot, lin, normalize, Covariance, LocalFrame, Vec3d, Y};
use crate::frequency::linalg::Mat2;

/// Smallest |cos| used by the projections: a grazing ray would stretch the surface footprint infinitely.
pub const MIN_PROJECTION_COSINE: f64 = 1e-4;

impl Covariance {
    /// Projection onto the plane of normal `n` (3.34, 4.19, A.2). First the frame is rotated so that `x`
    /// lies in both tangent planes (3.3.3, step 1), then positions are re-expressed along the surface:
    /// by A.6 a surface offset `δy'` sits at `δy = δy' cos α` in the ray's tangent plane, so
    /// `l'(δx, δy', ·) = l(δx, cos α · δy', ·)` and `Σ'_yy = cos²α Σ_yy` (the footprint is stretched,
    /// spatial frequencies drop). Eq. 3.34–3.35 print the inverse scale (`δy / cos α`), which contradicts
    /// A.6; the measured test `projection_stretches_footprint` settles it. Angles stay tangent coordinates
    /// about the incoming central direction. The frame becomes `(x, z×x, z)` with `z = ±n` on the side the
    /// ray travels towards. Returns `|cos α|`.
    pub fn project_on_surface(&mut self, n: Vec3d) -> f64 {
        let n = normalize(n);
        let xn = cross(self.frame.z, n);
        if dot(xn, xn) > 1e-20 {
            self.turn_x_towards(xn);
        }
        let c = dot(self.frame.z, n);
        let ac = c.abs().max(MIN_PROJECTION_COSINE);
        self.scale_axes(&[(Y, ac)]);
        let z = if c < 0.0 { [-n[0], -n[1], -n[2]] } else { n };
        self.frame.z = z;
        self.frame.y = cross(z, self.frame.x);
        c.abs()
    }

    /// Back-projection from the surface (frame `z = ±n`) to the ray leaving in direction `d`: the inverse
    /// of [`Covariance::project_on_surface`], `l'(δx, δy, ·) = l(δx, δy / cos β, ·)`, `Σ'_yy = Σ_yy / cos²β`
    /// (cos β floored at [`MIN_PROJECTION_COSINE`]). The frame becomes `(x, d×x, d)`. Returns `|cos β|`.
    pub fn project_from_surface(&mut self, d: Vec3d) -> f64 {
        let d = normalize(d);
        let xn = cross(d, self.frame.z);
        if dot(xn, xn) > 1e-20 {
            self.turn_x_towards(xn);
        }
        let c = dot(self.frame.z, d);
        let ac = c.abs().max(MIN_PROJECTION_COSINE);
        self.scale_axes(&[(Y, 1.0 / ac)]);
        self.frame.z = d;
        self.frame.y = cross(d, self.frame.x);
        c.abs()
    }
}

/// cos and sin of the turn of `f` about `z` that brings `x` along the tangent projection of `w`, as
/// [`Covariance::turn_x_towards`] computes them (None: no turn, `w` is nearly along `z`).
pub(crate) fn turn_of(f: &LocalFrame, w: Vec3d) -> Option<(f64, f64)> {
    let px = dot(w, f.x);
    let py = dot(w, f.y);
    let r2 = px * px + py * py;
    if r2 <= 1e-24 * dot(w, w).max(1e-300) {
        return None;
    }
    let r = r2.sqrt();
    Some((px / r, py / r))
}

/// `f` turned by `turn` ([`Covariance::rotate_frame_cs`]'s frame update), and that rotation's 2×2 block of
/// the primal matrix (`A[p][p] = c, A[p][q] = −s, A[q][p] = s, A[q][q] = c`, eq. 4.18).
pub(crate) fn turned(f: &LocalFrame, turn: Option<(f64, f64)>) -> (LocalFrame, Mat2) {
    match turn {
        None => (*f, [[1.0, 0.0], [0.0, 1.0]]),
        Some((c, s)) => (LocalFrame { x: lin(c, f.x, s, f.y), y: lin(-s, f.x, c, f.y), z: f.z }, [[c, -s], [s, c]]),
    }
}

pub(crate) fn mul2(a: &Mat2, b: &Mat2) -> Mat2 {
    [[a[0][0] * b[0][0] + a[0][1] * b[1][0], a[0][0] * b[0][1] + a[0][1] * b[1][1]], [a[1][0] * b[0][0] + a[1][1] * b[1][0], a[1][0] * b[0][1] + a[1][1] * b[1][1]]]
}

/// [`Covariance::project_on_surface`] (3.34, A.2: the turn of eq. 4.18, then `δy = cos α δy'`) as its primal
/// matrix: the frame it leaves, the position block `R·diag(1, cos α)` and the angle block `R`, and `|cos α|`.
pub(crate) fn projection_onto(f: &LocalFrame, n: Vec3d) -> (LocalFrame, Mat2, Mat2, f64) {
    let n = normalize(n);
    let xn = cross(f.z, n);
    let (f1, r) = turned(f, if dot(xn, xn) > 1e-20 { turn_of(f, xn) } else { None });
    let c = dot(f1.z, n);
    let ac = c.abs().max(MIN_PROJECTION_COSINE);
    let z = if c < 0.0 { [-n[0], -n[1], -n[2]] } else { n };
    (LocalFrame { x: f1.x, y: cross(z, f1.x), z }, mul2(&r, &[[1.0, 0.0], [0.0, ac]]), r, c.abs())
}

/// [`Covariance::project_from_surface`] (A.2 inverted: the turn of eq. 4.18, then `δy = δy' / cos β`) as its
/// primal matrix: the frame it leaves, the position block `R·diag(1, 1/cos β)` and the angle block `R`, `|cos β|`.
pub(crate) fn back_projection_towards(f: &LocalFrame, d: Vec3d) -> (LocalFrame, Mat2, Mat2, f64) {
    let d = normalize(d);
    let xn = cross(d, f.z);
    let (f1, r) = turned(f, if dot(xn, xn) > 1e-20 { turn_of(f, xn) } else { None });
    let c = dot(f1.z, d);
    let ac = c.abs().max(MIN_PROJECTION_COSINE);
    (LocalFrame { x: f1.x, y: cross(d, f1.x), z: d }, mul2(&r, &[[1.0, 0.0], [0.0, 1.0 / ac]]), r, c.abs())
}

/// `Bᵀ S B` for 2×2 matrices, each entry once (the result is symmetric for a symmetric `S`).
pub(crate) fn congruence2(s: &Mat2, b: &Mat2) -> Mat2 {
    let sb = mul2(s, b);
    let xx = b[0][0] * sb[0][0] + b[1][0] * sb[1][0];
    let xy = b[0][0] * sb[0][1] + b[1][0] * sb[1][1];
    let yy = b[0][1] * sb[0][1] + b[1][1] * sb[1][1];
    [[xx, xy], [xy, yy]]
}
