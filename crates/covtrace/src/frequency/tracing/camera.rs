//! The camera end of a traced covariance: camera motion, the change to the probe's frame and units
//! (crate::probe::lightfield: rays leaving the camera at the lens centre, `x` right, `y` up, tangent
//! angles, time in shutter intervals), and the sample space of a pixel (pixel, lens, shutter).
use super::emission::v3;
use crate::frequency::covariance::{dot, lin, normalize, Covariance, LocalFrame, Vec3d, T, U, V, X, Y};
use crate::frequency::image_space::SampleSpace;
use crate::frequency::linalg::{self, Mat5};
use crate::frequency::operators::projection::projection_onto;
use crate::math::{vec2, vec3, Transform, Vec2};
use crate::probe::ProbeFrame;
use crate::scene::Scene;
use crate::sensors::Projection;

/// Primal map `δ_f = A δ_probe` from probe coordinates to those of a covariance whose frame `f` arrives
/// at the camera (`f.z = −z_probe`): positions are the same points on the plane through the camera;
/// the propagation direction `−(z + δθx + δφy)` has tangent coordinates `−(δθ x + δφ y)·(f.x, f.y)`;
/// scene time is `shutter · δt`. `l_probe(δ) = l_f(A δ)`, so `Σ_probe = Aᵀ Σ_f A`.
pub fn probe_from_arrival(probe: &ProbeFrame, f: &LocalFrame) -> Mat5 {
    let mut a = linalg::zero::<5>();
    let (px, py) = (probe.x, probe.y);
    a[X][X] = dot(px, f.x);
    a[X][Y] = dot(py, f.x);
    a[Y][X] = dot(px, f.y);
    a[Y][Y] = dot(py, f.y);
    a[U][U] = -dot(px, f.x);
    a[U][V] = -dot(py, f.x);
    a[V][U] = -dot(px, f.y);
    a[V][V] = -dot(py, f.y);
    a[T][T] = probe.shutter;
    a
}

/// The covariance of a path arriving at the camera, in the probe's frame and units. The path's last
/// segment may deviate from the central ray by the pixel and lens sampling: it is first projected on
/// the plane orthogonal to the central ray (a change of frame of first order, `cos ≈ 1`); the lateral
/// offset of the lens point changes nothing (the amplitude spectrum is translation invariant).
pub fn to_probe(c: &mut Covariance, probe: &ProbeFrame) -> Mat5 {
    c.project_on_surface(probe.z);
    // The map is block diagonal (positions, angles, time).
    linalg::congruence_blocks_2_2_1(&c.m, &probe_from_arrival(probe, &c.frame))
}

/// [`to_probe`] as one block congruence: the projection's turn and scale (3.34, A.2, eq. 4.18) and
/// [`probe_from_arrival`] multiplied into one primal matrix (no bound in between: the projection's
/// `cos ≤ 1` cannot raise an eigenvalue, so its bound only removed round-off). Equal to [`to_probe`] up to rounding
/// (test `fused_to_probe_equals_the_projection_then_the_change_of_frame`).
pub fn to_probe_fused(c: &Covariance, probe: &ProbeFrame) -> Mat5 {
    let (frame, pos, ang, _) = projection_onto(&c.frame, probe.z);
    let p = probe_from_arrival(probe, &frame);
    let mut a = linalg::zero::<5>();
    for i in 0..2 {
        for j in 0..2 {
            a[X + i][X + j] = pos[i][0] * p[X][X + j] + pos[i][1] * p[Y][X + j];
            a[U + i][U + j] = ang[i][0] * p[U][U + j] + ang[i][1] * p[V][U + j];
        }
    }
    a[T][T] = p[T][T];
    let mut m = linalg::congruence_blocks_2_2_1(&c.m, &a);
    for i in 0..5 {
        if m[i][i] < 0.0 {
            m[i][i] = 0.0;
        }
    }
    m
}

/// Velocity (scene units per scene time) and angular velocity (rad per scene time, world axis) of the
/// point `p` carried by an animated transform at `time`, by central differences (TRAP 8: the point's
/// own velocity `v + ω × (p − c)`). `None` for a transform that does not move.
pub fn rigid_velocity(xf: &crate::math::AnimatedTransform, p: Vec3d, time: f64) -> Option<(Vec3d, Vec3d)> {
    if !xf.is_animated() {
        return None;
    }
    let (k0, k1) = xf.time_range();
    let h = 1e-3 * ((k1 - k0) as f64).abs().max(1e-3);
    let (ta, tb) = ((time - h).max(k0 as f64), (time + h).min(k1 as f64));
    if !(tb > ta) {
        return None;
    }
    let m = xf.eval(time as f32);
    let a = xf.eval(ta as f32);
    let b = xf.eval(tb as f32);
    let local = apply(&m.inv, p);
    let (pa, pb) = (apply(&a.m, local), apply(&b.m, local));
    let dt = tb - ta;
    let v = [(pb[0] - pa[0]) / dt, (pb[1] - pa[1]) / dt, (pb[2] - pa[2]) / dt];
    // dL/dt · L⁻¹ on the linear part; its antisymmetric part is [ω]×.
    let mut w = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let mut s = 0.0;
            for k in 0..3 {
                s += (b.m[i][k] - a.m[i][k]) / dt * m.inv[k][j];
            }
            w[i][j] = s;
        }
    }
    let omega = [0.5 * (w[2][1] - w[1][2]), 0.5 * (w[0][2] - w[2][0]), 0.5 * (w[1][0] - w[0][1])];
    if v.iter().chain(omega.iter()).all(|x| x.abs() < 1e-12) {
        return None;
    }
    Some((v, omega))
}

fn apply(m: &[[f64; 4]; 4], p: Vec3d) -> Vec3d {
    let mut o = [0.0; 3];
    for (i, oi) in o.iter_mut().enumerate() {
        *oi = m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2] + m[i][3];
    }
    o
}

/// Probe coordinates `(δx, δy, δθ, δφ)` of the ray `(o, d)`: its crossing with the plane through the
/// probe origin orthogonal to the central ray, and its direction's tangent coordinates.
fn probe_coords(probe: &ProbeFrame, o: Vec3d, d: Vec3d) -> [f64; 4] {
    let dz = dot(d, probe.z);
    let rel = lin(1.0, o, -1.0, probe.origin);
    let s = -dot(rel, probe.z) / dz;
    let q = lin(1.0, rel, s, d);
    [dot(q, probe.x), dot(q, probe.y), dot(d, probe.x) / dz, dot(d, probe.y) / dz]
}

/// The map `δr_probe = C s` from sample units `s = (p_x right, p_y down, l_u, l_v, τ)` (pixels, lens
/// position in aperture radii, shutter intervals) to probe coordinates, by central differences of the
/// scene's own camera rays around the pixel centre (so perspective, thin lens and orthographic sensors,
/// off-axis pixels and principal-point offsets are all handled). `None` outside the film.
pub fn sample_space(scene: &Scene, pixel: [u32; 2]) -> Option<SampleSpace> {
    sample_space_in(scene, &crate::probe::probe_frame(scene, pixel).ok()?, pixel)
}

/// [`sample_space`] for the pixel's probe frame `probe` (`crate::probe::probe_frame`), already built.
pub fn sample_space_in(scene: &Scene, probe: &ProbeFrame, pixel: [u32; 2]) -> Option<SampleSpace> {
    let s = &scene.sensor;
    let t0 = probe.t0 as f32;
    let (px, py) = (pixel[0] as f32 + 0.5, pixel[1] as f32 + 0.5);
    let ray = |fx: f32, fy: f32| {
        let r = s.sample_ray(vec2(fx, fy), vec2(0.5, 0.5), t0).ray;
        probe_coords(probe, v3(r.o), v3(r.d))
    };
    let mut c = linalg::zero::<5>();
    let h = 0.5f32;
    let (a, b) = (ray(px + h, py), ray(px - h, py));
    let (e, f) = (ray(px, py + h), ray(px, py - h));
    for i in 0..4 {
        c[i][0] = (a[i] - b[i]) / (2.0 * h as f64);
        c[i][1] = (e[i] - f[i]) / (2.0 * h as f64);
    }
    if let Projection::ThinLens(tl) = &s.projection {
        let uv = Vec2 { x: px / s.film_size[0] as f32, y: py / s.film_size[1] as f32 };
        let focus = tl.pinhole.image_plane_point(uv, s.aspect()) * tl.focus_distance;
        let to_world: Transform = s.to_world.eval(t0);
        let r = tl.aperture_radius as f64;
        let lens_ray = |lu: f64, lv: f64| {
            let o = vec3((r * lu) as f32, (r * lv) as f32, 0.0);
            let d = to_world.vector(focus - o);
            probe_coords(probe, v3(to_world.point(o)), normalize(v3(d)))
        };
        let hl = 0.25;
        for (col, (du, dv)) in [(2usize, (hl, 0.0)), (3usize, (0.0, hl))] {
            let (p, q) = (lens_ray(du, dv), lens_ray(-du, -dv));
            for i in 0..4 {
                c[i][col] = (p[i] - q[i]) / (2.0 * hl);
            }
        }
    }
    c[T][4] = 1.0;
    if !c.iter().flatten().all(|v| v.is_finite()) {
        return None;
    }
    SampleSpace::from_matrix(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frequency::covariance::cross;

    /// Oracle: [`to_probe`] (the projection with its bound, then the change of frame) on random PSD matrices over six
    /// decades arriving along directions up to 60° off the probe's axis, with and without a shutter: relative Frobenius
    /// error below 1e-12.
    #[test]
    fn fused_to_probe_equals_the_projection_then_the_change_of_frame() {
        let mut rnd = linalg::test_rnd(29u64);
        let mut moved = 0;
        for case in 0..2000 {
            let z = normalize([rnd(), rnd(), rnd()]);
            let x = normalize(cross(z, [0.3, 0.5, 0.7]));
            let probe = ProbeFrame { origin: [0.0; 3], x, y: cross(z, x), z, t0: 0.0, shutter: if case % 2 == 0 { 0.0 } else { 0.5 }, hit_distance: 1.0, pixel_footprint: [1e-3; 2], t_min: 0.0 };
            // Arrival: against the probe's axis, tilted.
            let tilt = if case % 10 == 0 { [0.0; 3] } else { [rnd(), rnd(), rnd()] };
            let arrive = normalize(lin(-1.0, z, 0.6, tilt));
            let c0 = Covariance::from_matrix(linalg::random_psd(&mut rnd, case), LocalFrame::from_z(arrive));
            let got = to_probe_fused(&c0, &probe);
            let mut c = c0;
            let want = to_probe(&mut c, &probe);
            let err = linalg::frobenius(&linalg::sub(&got, &want)) / linalg::frobenius(&want).max(1e-300);
            assert!(err < 1e-12, "case {case}: {err}\n{got:?}\n{want:?}");
            assert!(linalg::is_symmetric(&got) && (0..5).all(|i| got[i][i] >= 0.0), "case {case}");
            moved += (got != want) as u32;
        }
        assert!(moved > 1000, "{moved}");
    }
}
