//! Motion (§3.3.8, §4.2.4.10).
use crate::frequency::covariance::{cross, dot, lin, Covariance, LocalFrame, Vec3d, T, U, V, X, Y};

/// Velocities of the local frame, per unit of the covariance's time axis (scene time; image_space
/// rescales to shutter units): `v` tangential velocity (x, y) and `r` angular velocity of the directions
/// (tangent units per time).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RigidMotion {
    pub v: [f64; 2],
    pub r: [f64; 2],
}

impl RigidMotion {
    /// Local motion of the point `p` of a rigid body moving with linear velocity `velocity` of its
    /// reference point `center` and angular velocity `omega` (rad per time, world axis·rate). TRAP 8:
    /// the velocity is the one *of the hit point*, `velocity + ω × (p − center)`, expressed in the local
    /// frame; the directions attached to the body turn at `ω × z`. Motion along `z` is second order (§3.3.8).
    pub fn of_rigid_body(velocity: Vec3d, omega: Vec3d, center: Vec3d, p: Vec3d, frame: &LocalFrame) -> RigidMotion {
        let arm = [p[0] - center[0], p[1] - center[1], p[2] - center[2]];
        let vp = lin(1.0, velocity, 1.0, cross(omega, arm));
        let dz = cross(omega, frame.z);
        RigidMotion { v: [dot(vp, frame.x), dot(vp, frame.y)], r: [dot(dz, frame.x), dot(dz, frame.y)] }
    }

    pub fn inverse(&self) -> RigidMotion {
        RigidMotion { v: [-self.v[0], -self.v[1]], r: [-self.r[0], -self.r[1]] }
    }
}

impl Covariance {
    /// Motion, eq. 3.78 `l'(δx, δθ, δt) = l(δx − v δt, δθ − r δt, δt)`: projection onto the frame of an
    /// object moving with `m` (apply the static operators, then `m.inverse()`, §3.3.8). The printed
    /// matrix of §4.2.4.10 (velocities in the last *row*) is the Fourier-side matrix of 3.79; used as
    /// `MᵀΣM` it leaves a static texture without any time frequency. covtrace uses the primal matrix
    /// (velocities in the last *column*, negated) like travel; measured: `motion_shears_time`.
    pub fn motion(&mut self, m: &RigidMotion) {
        // A = I with −v, −r in the last column, applied as a shear.
        self.apply_shear(&[(X, T, -m.v[0]), (Y, T, -m.v[1]), (U, T, -m.r[0]), (V, T, -m.r[1])]);
    }
}
