//! Scene loading (Mitsuba XML to a located property tree, then to render objects) and the
//! loaded scene that integrators query.
pub mod builder;
pub mod loader;
pub mod props;
pub mod spectrum;
pub mod upgrade;
pub mod xml;

#[cfg(test)]
mod tests;

use crate::bsdfs::Bsdf;
use crate::emitters::{DirectionSample, Emitter, RefPoint};
use crate::error::Error;
use crate::film::Film;
use crate::geometry::{Geometry, SurfaceInteraction};
use crate::integrators::{Integrator, RayStats};
use crate::math::distribution::Distribution1D;
use crate::math::{offset_ray_origin, Color, Ray, Vec2, Vec3};
use crate::samplers::Sampler;
use crate::sensors::Sensor;
use props::Node;
use std::path::PathBuf;
use std::sync::Arc;

pub use builder::{load_file, load_str};
pub use xml::{dump_tree, parse_file, parse_str};

/// What a shape carries besides its geometry.
#[derive(Clone, Copy, Debug, Default)]
pub struct ShapeInfo {
    pub bsdf: Option<u32>,
    pub emitter: Option<u32>,
}

pub struct Scene {
    pub geometry: Geometry,
    /// Indexed by the geometry's global shape index.
    pub shape_info: Vec<ShapeInfo>,
    pub bsdfs: Vec<Arc<dyn Bsdf>>,
    pub emitters: Vec<Arc<dyn Emitter>>,
    /// Emitter selection probabilities, proportional to `Emitter::power`.
    pub emitter_distr: Distribution1D,
    /// Emitters reached by escaping rays.
    pub environment: Vec<u32>,
    pub sensor: Sensor,
    pub film: Film,
    pub sampler: Sampler,
    pub integrator: Arc<dyn Integrator>,
    pub source: PathBuf,
    pub load_seconds: f64,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("source", &self.source)
            .field("shapes", &self.shape_info.len())
            .field("bsdfs", &self.bsdfs.len())
            .field("emitters", &self.emitters.len())
            .field("integrator", &self.integrator)
            .finish()
    }
}

/// A closest hit before its surface interaction is computed (`Scene::intersect_hit`).
#[derive(Clone, Copy, Debug)]
pub struct RayHit {
    /// The ray the hit was found on (moved to start at `t_min` when that was positive).
    ray: Ray,
    hit: crate::geometry::Hit,
    t_min: f32,
}

/// Relative shortening of shadow rays so they stop before the emitter's own surface.
const SHADOW_EPSILON: f32 = 1e-4;

impl Scene {
    /// Closest surface along `ray` beyond `t_min`.
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_min: f32, stats: &mut RayStats) -> Option<SurfaceInteraction> {
        let h = self.intersect_hit(ray, t_min, stats)?;
        Some(self.interaction(&h))
    }

    /// Closest hit along `ray` beyond `t_min` without its surface interaction, for callers that
    /// need the interaction only at some hits (e.g. only at emitters): `interaction` completes it,
    /// and `intersect` is the two in one.
    #[inline]
    pub fn intersect_hit(&self, ray: &Ray, t_min: f32, stats: &mut RayStats) -> Option<RayHit> {
        stats.rays += 1;
        if t_min > 0.0 {
            let mut r = *ray;
            r.o = ray.at(t_min);
            r.t_max = ray.t_max - t_min;
            let hit = self.geometry.intersect(&r)?;
            Some(RayHit { ray: r, hit, t_min })
        } else {
            let hit = self.geometry.intersect(ray)?;
            Some(RayHit { ray: *ray, hit, t_min: 0.0 })
        }
    }

    /// The surface interaction of a hit found by `intersect_hit`.
    #[inline]
    pub fn interaction(&self, h: &RayHit) -> SurfaceInteraction {
        let mut si = self.geometry.interaction(&h.ray, &h.hit);
        if h.t_min > 0.0 {
            si.t += h.t_min;
        }
        si
    }

    /// The emitter of the surface a hit lies on, if it emits.
    #[inline]
    pub fn emitter_of_hit(&self, h: &RayHit) -> Option<u32> {
        self.shape_info[h.hit.shape as usize].emitter
    }

    /// True if something blocks the segment from `si` toward `ds.p`.
    #[inline]
    pub fn occluded(&self, si_p: Vec3, si_n: Vec3, ds: &DirectionSample, time: f32, stats: &mut RayStats) -> bool {
        stats.rays += 1;
        let o = if si_n == Vec3::ZERO { si_p } else { offset_ray_origin(si_p, si_n, ds.d) };
        let target = if ds.n == Vec3::ZERO { ds.p } else { offset_ray_origin(ds.p, ds.n, -ds.d) };
        let to = target - o;
        let dist = to.length();
        if !(dist > 0.0) {
            return false;
        }
        let ray = Ray::segment(o, to / dist, dist * (1.0 - SHADOW_EPSILON), time);
        self.geometry.occluded(&ray)
    }

    /// The surface's curvature tensor at `si` (shape operator in the shading frame's `(s, t)`,
    /// 1/scene units, `n(p + δp) ≈ n + K·δp`): per-vertex estimates for triangle meshes, exact
    /// for analytic shapes, zero for flat-shaded meshes. See `Geometry::curvature_tensor`.
    pub fn curvature_tensor(&self, si: &SurfaceInteraction) -> [[f64; 2]; 2] {
        self.geometry.curvature_tensor(si)
    }

    #[inline]
    pub fn bsdf(&self, si: &SurfaceInteraction) -> Option<&dyn Bsdf> {
        self.shape_info[si.shape as usize].bsdf.map(|i| &*self.bsdfs[i as usize])
    }

    pub fn emitter_of(&self, si: &SurfaceInteraction) -> Option<u32> {
        self.shape_info[si.shape as usize].emitter
    }

    /// Radiance emitted by the surface at `si` toward `si.wi_world`.
    #[inline]
    pub fn emitted(&self, si: &SurfaceInteraction) -> Color {
        match self.emitter_of(si) {
            Some(e) => self.emitters[e as usize].eval(si),
            None => Color::BLACK,
        }
    }

    /// Radiance arriving along a ray that escaped the scene in direction `d`.
    pub fn eval_environment(&self, d: Vec3) -> Color {
        let mut c = Color::BLACK;
        for &e in &self.environment {
            c += self.emitters[e as usize].eval_environment(d);
        }
        c
    }

    /// Selection probabilities proportional to each emitter's power estimate; emitters
    /// with a zero, negative or non-finite estimate are never picked, unless none is
    /// positive (then uniform).
    ///
    /// Half of the probability follows power and half is spread evenly over the emitters
    /// that emit: a power estimate says little about what reaches a given point (an
    /// environment's power is that of the whole bounding sphere, dwarfing a spot light that
    /// lights everything visible), and the even half bounds the variance that a poor
    /// estimate can cause to twice that of uniform selection.
    pub fn emitter_selection(emitters: &[Arc<dyn Emitter>], geom: &Geometry) -> Distribution1D {
        let p: Vec<f32> = emitters.iter().map(|e| e.power(geom)).map(|w| if w.is_finite() && w > 0.0 { w } else { 0.0 }).collect();
        let total: f32 = p.iter().sum();
        let n = p.iter().filter(|&&w| w > 0.0).count();
        if total > 0.0 {
            let mixed: Vec<f32> = p.iter().map(|&w| if w > 0.0 { 0.5 * w / total + 0.5 / n as f32 } else { 0.0 }).collect();
            Distribution1D::new(&mixed)
        } else {
            Distribution1D::new(&p)
        }
    }

    /// Probability that emitter `e` is selected.
    #[inline]
    pub fn emitter_pmf(&self, e: u32) -> f32 {
        self.emitter_distr.pmf(e as usize)
    }

    /// Pick an emitter by power: (index, probability, u rescaled to [0,1)).
    #[inline]
    pub fn sample_emitter(&self, u: f32) -> Option<(u32, f32, f32)> {
        if self.emitters.is_empty() {
            return None;
        }
        if self.emitter_distr.len() == 1 {
            // What `sample_discrete` gives for one cell (u / 1, clamped below 1), without the search.
            let pmf = self.emitter_distr.pmf(0);
            return if pmf > 0.0 { Some((0, pmf, u.clamp(0.0, 1.0 - f32::EPSILON / 2.0))) } else { None };
        }
        let (i, pmf, r) = self.emitter_distr.sample_discrete(u);
        if pmf > 0.0 { Some((i as u32, pmf, r)) } else { None }
    }

    /// Pick an emitter (by power), sample a direction toward it from `r`, and test
    /// visibility. Returns the sample, radiance / (pdf · selection pmf), and the emitter.
    pub fn sample_emitter_direction(
        &self,
        r: &RefPoint,
        u: Vec2,
        si: &SurfaceInteraction,
        stats: &mut RayStats,
    ) -> Option<(DirectionSample, Color, u32)> {
        let (idx, pmf, ux) = self.sample_emitter(u.x)?;
        let u = Vec2 { x: ux, y: u.y };
        let (mut ds, w) = self.emitters[idx as usize].sample_direction(&self.geometry, r, u)?;
        if w.is_black() || self.occluded(si.p, si.ng, &ds, r.time, stats) {
            return None;
        }
        ds.pdf *= pmf;
        Some((ds, w / pmf, idx))
    }

    /// Emitted radiance at a surface hit by a BSDF-sampled ray from `r`, and the solid-angle
    /// density with which emitter sampling from `r` would have produced it.
    pub fn emitted_with_pdf(&self, hit: &SurfaceInteraction, r: &RefPoint) -> Option<(Color, f32)> {
        let e = self.emitter_of(hit)?;
        let le = self.emitters[e as usize].eval(hit);
        if le.is_black() {
            return None;
        }
        let to = hit.p - r.p;
        let dist = to.length();
        let ds = DirectionSample { p: hit.p, n: hit.ng, uv: hit.uv, d: to / dist, dist, pdf: 0.0, delta: false };
        let pdf = self.emitters[e as usize].pdf_direction(&self.geometry, r, &ds) * self.emitter_pmf(e);
        Some((le, pdf))
    }

    /// Environment radiance along escaping direction `d` and its emitter-sampling density.
    pub fn environment_with_pdf(&self, d: Vec3, r: &RefPoint) -> Option<(Color, f32)> {
        let mut le = Color::BLACK;
        let mut pdf = 0.0;
        for &e in &self.environment {
            let em = &self.emitters[e as usize];
            let ds = DirectionSample { p: r.p + d, n: Vec3::ZERO, uv: Vec2::default(), d, dist: f32::INFINITY, pdf: 0.0, delta: false };
            let (l, p) = em.eval_environment_with_pdf(&self.geometry, r, &ds);
            le += l;
            pdf += p * self.emitter_pmf(e);
        }
        if le.is_black() { None } else { Some((le, pdf)) }
    }
}

impl SurfaceInteraction {
    /// The point as seen by emitter sampling.
    #[inline]
    pub fn ref_point(&self) -> RefPoint {
        RefPoint { p: self.p, n: self.ng, time: self.time }
    }
    /// A minimal interaction at a sampled point (for texture lookups on emitters).
    pub fn at_point(p: Vec3, n: Vec3, uv: Vec2, time: f32, shape: u32) -> SurfaceInteraction {
        let sh_frame = crate::math::Frame::from_z(n);
        SurfaceInteraction {
            p,
            t: 0.0,
            time,
            ng: n,
            sh_frame,
            uv,
            dp_du: sh_frame.s,
            dp_dv: sh_frame.t,
            dn_du: Vec3::ZERO,
            dn_dv: Vec3::ZERO,
            shape,
            prim: 0,
            bary: Vec2::default(),
            instance: crate::geometry::NO_INSTANCE,
            wi_world: n,
            footprint: 0.0,
        }
    }
    /// The surface's curvature tensor (shape operator) in the shading frame's `(s, t)` axes, in 1/scene
    /// units: `n(p + δp) ≈ n + K·δp` for tangent offsets `δp`, so a sphere of radius r with outward
    /// normals gives `I/r` (the `kappa` of `Covariance::curvature`). From the normal's derivatives,
    /// `K = N P⁻¹` with `P`, `N` the tangent components of `∂p/∂(u,v)` and `∂n/∂(u,v)`, symmetrised.
    /// Zero where the parametrisation is degenerate.
    ///
    /// Exact for analytic shapes. For triangle meshes the derivatives here are per-triangle
    /// differences of the interpolated vertex normals (piecewise, discontinuous across edges):
    /// use [`Scene::curvature_tensor`] (or `Geometry::curvature_tensor`), which gives the same
    /// quantity from per-vertex curvature tensors estimated from the mesh.
    pub fn curvature_tensor(&self) -> [[f64; 2]; 2] {
        let (s, t) = (self.sh_frame.s, self.sh_frame.t);
        let c = |a: Vec3, b: Vec3| a.dot(b) as f64;
        let p = [[c(self.dp_du, s), c(self.dp_dv, s)], [c(self.dp_du, t), c(self.dp_dv, t)]];
        let n = [[c(self.dn_du, s), c(self.dn_dv, s)], [c(self.dn_du, t), c(self.dn_dv, t)]];
        let det = p[0][0] * p[1][1] - p[0][1] * p[1][0];
        let scale = (p[0][0] * p[0][0] + p[0][1] * p[0][1] + p[1][0] * p[1][0] + p[1][1] * p[1][1]).max(1e-300);
        if !(det.abs() > 1e-12 * scale) {
            return [[0.0; 2]; 2];
        }
        let inv = [[p[1][1] / det, -p[0][1] / det], [-p[1][0] / det, p[0][0] / det]];
        let mut k = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                k[i][j] = n[i][0] * inv[0][j] + n[i][1] * inv[1][j];
            }
        }
        let off = 0.5 * (k[0][1] + k[1][0]);
        let k = [[k[0][0], off], [off, k[1][1]]];
        if k.iter().flatten().all(|v| v.is_finite()) { k } else { [[0.0; 2]; 2] }
    }
    /// Origin for a ray leaving the surface in direction `d`, off the surface on d's side.
    #[inline]
    pub fn spawn_origin(&self, d: Vec3) -> Vec3 {
        offset_ray_origin(self.p, self.ng, d)
    }
}

/// The error for a plugin type covtrace does not implement (yet).
pub fn unsupported(node: &Node, supported: &[&str]) -> Error {
    Error::at(
        &node.loc,
        format!("unsupported: {} (supported {} types: {})", node.describe(), node.tag, supported.join(", ")),
    )
}

#[cfg(test)]
mod emitter_selection_tests {
    use std::f32::consts::PI;

    /// Two emitters of hand-computed power: a 0.5 x 0.5 area light of radiance (3, 3, 3)
    /// (power π · 0.25 · 3) and a point light of intensity 1 (power 4π). Selection is half by
    /// power and half uniform, the pmf sums to one, sampling frequencies agree (200k picks, binomial
    /// standard error ~0.001; tolerance 0.005), and the MIS density includes the pmf.
    #[test]
    fn selection_is_proportional_to_power() {
        let xml = r#"<scene version="3.0.0">
            <shape type="rectangle">
                <transform name="to_world"><scale value="0.25"/><rotate x="1" angle="90"/><translate y="2"/></transform>
                <emitter type="area"><rgb name="radiance" value="3"/></emitter>
            </shape>
            <shape type="rectangle"><transform name="to_world"><rotate x="1" angle="-90"/></transform></shape>
            <emitter type="point"><point name="position" x="0" y="1" z="0"/><rgb name="intensity" value="1"/></emitter>
        </scene>"#;
        let scene = super::load_str(xml, std::path::Path::new("t.xml"), &[]).unwrap();
        assert_eq!(scene.emitters.len(), 2);
        let pa = PI * 0.25 * 3.0;
        let pp = 4.0 * PI;
        let (ea, ep) = if scene.emitters[0].shape().is_some() { (0u32, 1u32) } else { (1, 0) };
        let want = 0.5 * pa / (pa + pp) + 0.25;
        assert!((scene.emitter_pmf(ea) - want).abs() < 1e-5, "{}", scene.emitter_pmf(ea));
        assert!((scene.emitter_pmf(ea) + scene.emitter_pmf(ep) - 1.0).abs() < 1e-6);
        let n = 200_000u64;
        let mut count = 0u64;
        for k in 0..n {
            let u = crate::samplers::hash::to_unit(crate::samplers::hash::mix64(k) as u32);
            let (i, pmf, r) = scene.sample_emitter(u).unwrap();
            assert!((0.0..1.0).contains(&r));
            assert_eq!(pmf, scene.emitter_pmf(i));
            if i == ea {
                count += 1;
            }
        }
        let f = count as f64 / n as f64;
        assert!((f - want as f64).abs() < 0.005, "frequency {}", f);

        // From a point below the light, the emitter-sampling density of a direction hitting
        // the area light is pdf_area · dist² / cos · pmf.
        let r = crate::emitters::RefPoint { p: crate::math::vec3(0.0, 1.0, 0.0), n: crate::math::Vec3::Y, time: 0.0 };
        let ray = crate::math::Ray::new(r.p, crate::math::Vec3::Y, 0.0);
        let hit = scene.intersect(&ray, 0.0, &mut crate::integrators::RayStats::default()).unwrap();
        let (le, pdf) = scene.emitted_with_pdf(&hit, &r).unwrap();
        assert!((le.r - 3.0).abs() < 1e-6);
        let expect = (1.0 / 0.25) * 1.0 / 1.0 * scene.emitter_pmf(ea);
        assert!((pdf - expect).abs() < 1e-3 * expect, "{} vs {}", pdf, expect);
    }

    /// `intersect_hit` + `interaction` is `intersect` (also with t_min > 0, where the ray is moved), and
    /// `emitter_of_hit` names the emitter `emitter_of` gives for the completed interaction.
    #[test]
    fn hit_then_interaction_is_intersect() {
        let xml = r#"<scene version="3.0.0">
            <shape type="sphere"><point name="center" x="0" y="2" z="0"/><float name="radius" value="0.5"/>
                <emitter type="area"><rgb name="radiance" value="3"/></emitter></shape>
            <shape type="rectangle"><transform name="to_world"><rotate x="1" angle="-90"/><scale value="4"/></transform></shape>
        </scene>"#;
        let scene = super::load_str(xml, std::path::Path::new("t.xml"), &[]).unwrap();
        let mut stats = crate::integrators::RayStats::default();
        let (mut emitting, mut plain) = (0, 0);
        for k in 0..200u64 {
            let u = |j: u64| crate::samplers::hash::to_unit(crate::samplers::hash::mix64(4 * k + j) as u32);
            let o = crate::math::vec3(u(0) * 2.0 - 1.0, 1.0, u(1) * 2.0 - 1.0);
            let d = crate::math::vec3(u(2) - 0.5, if k % 2 == 0 { 1.0 } else { -1.0 }, u(3) - 0.5).normalize();
            let ray = crate::math::Ray::new(o, d, 0.0);
            for t_min in [0.0, 0.05] {
                let si = scene.intersect(&ray, t_min, &mut stats);
                let h = scene.intersect_hit(&ray, t_min, &mut stats);
                assert_eq!(si.is_some(), h.is_some());
                let (Some(si), Some(h)) = (si, h) else { continue };
                let si2 = scene.interaction(&h);
                assert!(si.p == si2.p && si.t == si2.t && si.ng == si2.ng && si.shape == si2.shape && si.uv == si2.uv);
                assert!(t_min == 0.0 || (si.t - ((si.p - o).length())).abs() < 1e-4, "t counts from the ray origin");
                assert_eq!(scene.emitter_of_hit(&h), scene.emitter_of(&si));
                if scene.emitter_of(&si).is_some() { emitting += 1 } else { plain += 1 }
            }
        }
        assert!(emitting > 20 && plain > 20, "both kinds of hit tested: {emitting} {plain}");
    }

    /// Emitters with no power are never picked; with none positive, selection is uniform.
    #[test]
    fn zero_power_emitters() {
        let xml = r#"<scene version="3.0.0">
            <emitter type="point"><point name="position" x="0" y="1" z="0"/><rgb name="intensity" value="0"/></emitter>
            <emitter type="point"><point name="position" x="0" y="1" z="0"/><rgb name="intensity" value="2"/></emitter>
        </scene>"#;
        let scene = super::load_str(xml, std::path::Path::new("t.xml"), &[]).unwrap();
        assert_eq!(scene.emitter_pmf(0), 0.0);
        assert_eq!(scene.emitter_pmf(1), 1.0);
        for k in 0..100 {
            assert_eq!(scene.sample_emitter(k as f32 / 100.0).unwrap().0, 1);
        }
        let xml = xml.replace("value=\"2\"", "value=\"0\"");
        let scene = super::load_str(&xml, std::path::Path::new("t.xml"), &[]).unwrap();
        assert_eq!(scene.emitter_pmf(0), 0.5);
    }
}
