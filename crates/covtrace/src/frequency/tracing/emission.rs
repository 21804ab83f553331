//! Emission: the covariance of the light field leaving an emitter along one path's first segment.
//!
//! The emission covariance is built from what the `Emitter` trait answers:
//! * **area lights** (`Emitter::shape`): radiance constant in angle (diffuse emission, an angular Dirac,
//!   TRAP 3) times the window of the emitter's extent on its surface. The window is replaced by the
//!   Gaussian of equal primal covariance (as the lens and shutter windows of `image_space`): the 3×3
//!   covariance of area-uniform points of the shape, projected on the emitter's tangent plane at the
//!   sampled point, `Σ_xy = (4π² C₂)⁻¹`, plus (property 6: radiance = texture × extent) the radiance
//!   texture's spatial spectrum at the emitting point (`Emitter::spatial_spectrum`, thesis 3.48–3.49);
//!   then [`Covariance::project_from_surface`] towards the segment.
//! * **point-like delta emitters** (point, spot, projector): [`Covariance::point_light`] convolved with
//!   the angular content of the intensity around the emitted direction, `Emitter::angular_spectrum`
//!   (spot: cone falloff and texture; projector: its image; point: none).
//! * **directional emitters**: [`Covariance::directional_light`].
//! * **environment emitters**: `Emitter::angular_spectrum` around the arrival direction (envmap: the
//!   windowed spectrum of the map, precomputed per tile, one lookup per path; a constant environment
//!   gives an angular Dirac). Spatially constant.
//!
//! Delta emitters are told apart by the trait alone: a directional emitter's sampled direction does not
//! depend on the reference point.
use crate::emitters::{DirectionSample, RefPoint, TangentSpectrum};
use crate::geometry::SurfaceInteraction;
use crate::integrators::RayStats;
use crate::frequency::covariance::{cross, dot, lin, normalize, Covariance, LocalFrame, Vec3d, U, V, X, Y};
use crate::frequency::linalg::{self, Mat2};
use crate::frequency::operators::projection::{back_projection_towards, congruence2};
use crate::math::{vec2, Ray, Vec3};
use crate::scene::Scene;
use std::f64::consts::PI;

/// What the tracer knows about one emitter, computed once per [`super::Tracer`].
#[derive(Clone, Copy, Debug)]
pub enum EmitterModel {
    /// Surface emitter with the primal covariance (scene units²) of its area-uniform points, and whether
    /// its radiance is textured (`Emitter::spatial_spectrum` is `Some` at its centre sample).
    Area { position_cov: [[f64; 3]; 3], textured: bool },
    /// Delta emitter (point, spot, projector, directional: told apart per query).
    Delta,
    Environment,
}

pub(crate) fn v3(v: Vec3) -> Vec3d {
    [v.x as f64, v.y as f64, v.z as f64]
}

pub(crate) fn f3(v: Vec3d) -> Vec3 {
    Vec3 { x: v[0] as f32, y: v[1] as f32, z: v[2] as f32 }
}

/// Emitter models of a scene (area lights: 16×16 stratified area samples at shutter open; environments:
/// their angular spectrum tables are built).
pub fn emitter_models(scene: &Scene) -> Vec<EmitterModel> {
    let t0 = scene.sensor.shutter_open;
    scene
        .emitters
        .iter()
        .map(|e| {
            if let Some(shape) = e.shape() {
                let n = 16;
                let mut mean = [0.0f64; 3];
                let mut pts = [[0.0f64; 3]; 256];
                let mut k = 0;
                for i in 0..n {
                    for j in 0..n {
                        let u = vec2((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                        let ps = scene.geometry.sample_position(shape, t0, u);
                        pts[k] = v3(ps.p);
                        for a in 0..3 {
                            mean[a] += pts[k][a];
                        }
                        k += 1;
                    }
                }
                for m in mean.iter_mut() {
                    *m /= k as f64;
                }
                let mut c = [[0.0f64; 3]; 3];
                for p in pts.iter().take(k) {
                    for a in 0..3 {
                        for b in 0..3 {
                            c[a][b] += (p[a] - mean[a]) * (p[b] - mean[b]) / k as f64;
                        }
                    }
                }
                // Textured? Probe the surface at its middle sample by a ray along the normal.
                let ps = scene.geometry.sample_position(shape, t0, vec2(0.5, 0.5));
                let b = scene.geometry.bbox();
                let off = 1e-3 * (b.max - b.min).length().max(1e-3);
                let ray = Ray::segment(ps.p + ps.n * off, -ps.n, 2.0 * off, t0);
                let mut stats = RayStats::default();
                let textured = match scene.intersect(&ray, 0.0, &mut stats) {
                    Some(si) if si.shape == shape => e.spatial_spectrum(&si).is_some(),
                    _ => false,
                };
                EmitterModel::Area { position_cov: c, textured }
            } else if e.is_environment() {
                // Builds the envmap's per-tile spectrum table here, not in the first path that needs it.
                let _ = e.angular_spectrum(Vec3::Y);
                EmitterModel::Environment
            } else {
                EmitterModel::Delta
            }
        })
        .collect()
}

fn luminance(c: crate::math::Color) -> f64 {
    c.luminance() as f64
}

/// `spec` (a tangent-plane covariance around the emission direction) in the axes `(x, y)` of `frame`.
fn in_frame(spec: &TangentSpectrum, frame: &LocalFrame) -> Mat2 {
    spec.in_basis(f3(frame.x), f3(frame.y))
}

fn add_angles(c: &mut Covariance, a: &Mat2) {
    let mut s = linalg::zero::<5>();
    s[U][U] = a[0][0];
    s[U][V] = a[0][1];
    s[V][U] = a[1][0];
    s[V][V] = a[1][1];
    c.convolve(&s);
}

/// The radiance texture's spatial spectrum of `emitter` at its surface point `si`, in the basis of
/// `si`'s shading frame (cycles² per scene unit²). None: uniform radiance.
pub fn emitter_texture(emitter: &dyn crate::emitters::Emitter, si: &SurfaceInteraction) -> Option<TangentSpectrum> {
    emitter.spatial_spectrum(si).map(|cov| TangentSpectrum { cov, s: si.sh_frame.s, t: si.sh_frame.t })
}

/// [`emitter_texture`] at the point of an emitter sample `ds` taken from `origin` (a ray is traced to
/// find the surface interaction there); None if the model is untextured or the ray misses the emitter.
pub fn emitter_texture_at(scene: &Scene, model: &EmitterModel, index: u32, origin: Vec3, ds: &DirectionSample, time: f32) -> Option<TangentSpectrum> {
    if !matches!(model, EmitterModel::Area { textured: true, .. }) {
        return None;
    }
    let ray = Ray::segment(origin, ds.d, ds.dist * 1.001 + 1e-4, time);
    let mut stats = RayStats::default();
    let si = scene.intersect(&ray, 0.0, &mut stats)?;
    if scene.emitter_of(&si) != Some(index) {
        return None;
    }
    emitter_texture(&*scene.emitters[index as usize], &si)
}

/// Emission of an area emitter at `p` (normal `n`) towards the unit direction `w` (light propagation),
/// with the radiance texture's spatial spectrum `texture` at `p` (None: uniform radiance).
///
/// `fuse` ([`super::TracerOptions::fuse_operators`]): the back-projection (A.2 inverted) as a 2×2 congruence of the
/// spatial block (the only non-zero one) and one bound after it instead of one before and one after.
pub fn area_emission(position_cov: &[[f64; 3]; 3], p: Vec3d, n: Vec3d, w: Vec3d, texture: Option<&TangentSpectrum>, fuse: bool) -> Covariance {
    let _ = p;
    let n = if dot(n, w) < 0.0 { [-n[0], -n[1], -n[2]] } else { n };
    let frame = LocalFrame::from_z(n);
    let axes = [frame.x, frame.y];
    let mut c2 = [[0.0; 2]; 2];
    for a in 0..2 {
        for b in 0..2 {
            let mut v = 0.0;
            for i in 0..3 {
                for j in 0..3 {
                    v += axes[a][i] * position_cov[i][j] * axes[b][j];
                }
            }
            c2[a][b] = v;
        }
    }
    // A flat (degenerate) emitter direction is a window of zero width: regularised to the bound.
    let tr = (c2[0][0] + c2[1][1]).max(1e-300);
    c2[0][0] += 1e-12 * tr + 1e-300;
    c2[1][1] += 1e-12 * tr + 1e-300;
    let inv = linalg::inverse(&c2).unwrap_or([[0.0; 2]; 2]);
    let k = 1.0 / (4.0 * PI * PI);
    let mut m = linalg::zero::<5>();
    m[X][X] = k * inv[0][0];
    m[X][Y] = k * inv[0][1];
    m[Y][X] = k * inv[1][0];
    m[Y][Y] = k * inv[1][1];
    // Radiance = texture × extent window: their spectra convolve (property 6), in the same tangent axes.
    if let Some(t) = texture {
        let tx = t.in_basis(f3(frame.x), f3(frame.y));
        m[X][X] += tx[0][0];
        m[X][Y] += tx[0][1];
        m[Y][X] += tx[1][0];
        m[Y][Y] += tx[1][1];
    }
    // PSD by construction (the inverse of a PSD 2×2 plus a PSD texture): no projection on the PSD cone.
    if fuse {
        let (frame, b, _, _) = back_projection_towards(&frame, w);
        let sym = 0.5 * (m[X][Y] + m[Y][X]);
        let xy = congruence2(&[[m[X][X], sym], [sym, m[Y][Y]]], &b);
        let mut c = Covariance { m: linalg::zero(), frame };
        c.m[X][X] = xy[0][0];
        c.m[X][Y] = xy[0][1];
        c.m[Y][X] = xy[1][0];
        c.m[Y][Y] = xy[1][1];
        c.bound();
        return c;
    }
    let mut c = Covariance { m, frame };
    c.bound();
    c.project_from_surface(w);
    c
}

/// Emission of a delta emitter seen from `r` through the sample `ds` (light propagates along `−ds.d`).
/// Returns the covariance and whether the emitter is directional (at infinity: no travel).
pub fn delta_emission(scene: &Scene, e: &dyn crate::emitters::Emitter, r: &RefPoint, ds: &DirectionSample) -> (Covariance, bool) {
    let w = normalize([-ds.d.x as f64, -ds.d.y as f64, -ds.d.z as f64]);
    let frame = LocalFrame::from_z(w);
    let geom = &scene.geometry;
    // Directional: the sampled direction is the same from a laterally shifted reference point.
    let shift = 1e-2 * (ds.dist as f64).min(1e3).max(1e-3);
    let r2 = RefPoint { p: f3(lin(1.0, v3(r.p), shift, frame.x)), n: Vec3::ZERO, time: r.time };
    let directional = match e.sample_direction(geom, &r2, vec2(0.5, 0.5)) {
        Some((d2, _)) => {
            let dd = [d2.d.x as f64 - ds.d.x as f64, d2.d.y as f64 - ds.d.y as f64, d2.d.z as f64 - ds.d.z as f64];
            dot(dd, dd).sqrt() < 1e-6
        }
        None => false,
    };
    if directional {
        return (Covariance::directional_light(frame), true);
    }
    let mut c = Covariance::point_light(frame);
    if let Some(spec) = e.angular_spectrum(f3(w)) {
        add_angles(&mut c, &in_frame(&spec, &frame));
    }
    (c, false)
}

/// Emission of the environment arriving along `w` (propagation direction; the light comes from `−w`):
/// the environments' angular spectra around `−w`, weighted by their luminance there when there are several
/// (property 5). None of them varying: an angular Dirac (zero covariance).
pub fn environment_emission(scene: &Scene, w: Vec3d) -> Covariance {
    let frame = LocalFrame::from_z(w);
    let d = f3([-w[0], -w[1], -w[2]]);
    let mut c = Covariance::zero(frame);
    match scene.environment.as_slice() {
        [] => {}
        [e] => {
            if let Some(spec) = scene.emitters[*e as usize].angular_spectrum(d) {
                add_angles(&mut c, &in_frame(&spec, &frame));
            }
        }
        envs => {
            let (mut sum, mut total) = ([[0.0; 2]; 2], 0.0);
            for &e in envs {
                let em = &scene.emitters[e as usize];
                let l = luminance(em.eval_environment(d)).max(0.0);
                if let (true, Some(spec)) = (l > 0.0, em.angular_spectrum(d)) {
                    sum = linalg::add(&sum, &linalg::scale(&in_frame(&spec, &frame), l));
                }
                total += l;
            }
            if total > 0.0 {
                add_angles(&mut c, &linalg::scale(&sum, 1.0 / total));
            }
        }
    }
    c
}

/// An orthonormal pair spanning the plane orthogonal to `z` (for tests and callers building frames).
pub fn tangent_pair(z: Vec3d) -> (Vec3d, Vec3d) {
    let f = LocalFrame::from_z(z);
    (f.x, cross(z, f.x))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radiance_texture_adds_to_the_extent_window_in_any_basis() {
        // Texture spectrum diag(a, b) along world x, y; the emission frame's axes are whatever from_z picks:
        // the spatial block must be the extent's isotropic e plus the texture, i.e. trace 2e + a + b and
        // determinant (e + a)(e + b).
        let v = 0.25f64 * 0.25 / 3.0;
        let cov = [[v, 0.0, 0.0], [0.0, v, 0.0], [0.0, 0.0, 0.0]];
        let (a, b) = (30.0, 7.0);
        let tex = TangentSpectrum { cov: [[a, 0.0], [0.0, b]], s: Vec3 { x: 1.0, y: 0.0, z: 0.0 }, t: Vec3 { x: 0.0, y: 1.0, z: 0.0 } };
        let c = area_emission(&cov, [0.0; 3], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], Some(&tex), false);
        let e = 1.0 / (4.0 * PI * PI * v);
        let tr = c.m[X][X] + c.m[Y][Y];
        let det = c.m[X][X] * c.m[Y][Y] - c.m[X][Y] * c.m[Y][X];
        assert!((tr - (2.0 * e + a + b)).abs() < 1e-6 * tr, "{tr}");
        assert!((det - (e + a) * (e + b)).abs() < 1e-6 * det, "{det}");
        assert_eq!(c.m[U][U], 0.0);
    }

    /// Oracle: the emission's chain (bound, back-projection with its turn, scale and bound) on random emitter shapes
    /// (position covariances over four decades, some flat), normals, directions (down to grazing) and textures: the
    /// fused back-projection equals it to a relative Frobenius error of 1e-9, with the same frame, where the first
    /// bound does not clamp (asserted: its matrix is below the bound).
    #[test]
    fn fused_area_emission_equals_the_chain() {
        let mut rnd = crate::frequency::linalg::test_rnd(19u64);
        let mut moved = 0;
        for case in 0..1000 {
            let scale = 10f64.powi((case % 5) as i32 - 3);
            let mut b = [[0.0; 3]; 3];
            for row in b.iter_mut() {
                for x in row.iter_mut() {
                    *x = rnd() * scale;
                }
            }
            let mut cov = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    cov[i][j] = (0..3).map(|k| b[i][k] * b[j][k]).sum();
                }
            }
            let n = normalize([rnd(), rnd(), rnd()]);
            let mut w = normalize([rnd(), rnd(), rnd()]);
            if case % 9 == 0 {
                w = normalize(lin(1.0, cross(n, [0.3, 0.5, 0.7]), 1e-3, n));
            }
            if case % 17 == 0 {
                w = n;
            }
            let (s, t) = tangent_pair(n);
            let tex = (case % 3 == 1).then(|| TangentSpectrum { cov: [[50.0 + rnd() * 80.0, rnd() * 10.0], [0.0, 30.0 + rnd() * 40.0]], s: f3(s), t: f3(t) });
            let tex = tex.map(|mut x| {
                x.cov[1][0] = x.cov[0][1];
                x
            });
            let a = area_emission(&cov, [0.0; 3], n, w, tex.as_ref(), true);
            let g = area_emission(&cov, [0.0; 3], n, w, tex.as_ref(), false);
            if linalg::max_abs(&g.m) >= 1e9 {
                continue;
            }
            let err = linalg::frobenius(&linalg::sub(&a.m, &g.m)) / linalg::frobenius(&g.m).max(1e-300);
            assert!(err < 1e-9, "case {case}: {err}\n{:?}\n{:?}", a.m, g.m);
            assert!(linalg::is_symmetric(&a.m), "case {case}");
            for (p, q) in [(a.frame.x, g.frame.x), (a.frame.y, g.frame.y), (a.frame.z, g.frame.z)] {
                assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-12), "case {case}: frames {:?} vs {:?}", a.frame, g.frame);
            }
            moved += (a.m != g.m) as u32;
        }
        assert!(moved > 300, "{moved}");
    }

    #[test]
    fn square_area_emitter_window_has_equal_primal_variance() {
        // A square of side 2a in the plane z = 0: primal variance a²/3 per axis, seen along the normal.
        let a = 0.25f64;
        let v = a * a / 3.0;
        let cov = [[v, 0.0, 0.0], [0.0, v, 0.0], [0.0, 0.0, 0.0]];
        let c = area_emission(&cov, [0.0; 3], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], None, false);
        let expect = 1.0 / (4.0 * PI * PI * v);
        assert!((c.m[X][X] - expect).abs() < 1e-9 * expect && (c.m[Y][Y] - expect).abs() < 1e-9 * expect);
        assert_eq!(c.m[U][U], 0.0);
        // Seen at 60° from the normal the footprint across the view shrinks by cos 60°: Σ grows by 1/cos².
        let w = [0.0, (60f64).to_radians().sin(), (60f64).to_radians().cos()];
        let c = area_emission(&cov, [0.0; 3], [0.0, 0.0, 1.0], w, None, false);
        let big = c.m[X][X].max(c.m[Y][Y]);
        assert!((big - 4.0 * expect).abs() < 1e-6 * expect, "{big} vs {}", 4.0 * expect);
    }
}
