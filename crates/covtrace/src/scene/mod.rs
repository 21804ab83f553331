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

/// Relative shortening of shadow rays so they stop before the emitter's own surface.
const SHADOW_EPSILON: f32 = 1e-4;

impl Scene {
    /// Closest surface along `ray` beyond `t_min`.
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_min: f32, stats: &mut RayStats) -> Option<SurfaceInteraction> {
        stats.rays += 1;
        if t_min > 0.0 {
            let mut r = *ray;
            r.o = ray.at(t_min);
            r.t_max = ray.t_max - t_min;
            let hit = self.geometry.intersect(&r)?;
            let mut si = self.geometry.interaction(&r, &hit);
            si.t += t_min;
            Some(si)
        } else {
            let hit = self.geometry.intersect(ray)?;
            Some(self.geometry.interaction(ray, &hit))
        }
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

    fn emitter_pmf(&self) -> f32 {
        1.0 / self.emitters.len() as f32
    }

    /// Pick an emitter (uniformly), sample a direction toward it from `r`, and test
    /// visibility. Returns the sample, radiance / (pdf · selection pmf), and the emitter.
    pub fn sample_emitter_direction(
        &self,
        r: &RefPoint,
        u: Vec2,
        si: &SurfaceInteraction,
        stats: &mut RayStats,
    ) -> Option<(DirectionSample, Color, u32)> {
        let n = self.emitters.len();
        if n == 0 {
            return None;
        }
        let x = u.x * n as f32;
        let idx = (x as usize).min(n - 1);
        let u = Vec2 { x: (x - idx as f32).min(1.0 - f32::EPSILON), y: u.y };
        let (mut ds, w) = self.emitters[idx].sample_direction(&self.geometry, r, u)?;
        if w.is_black() || self.occluded(si.p, si.ng, &ds, r.time, stats) {
            return None;
        }
        let pmf = self.emitter_pmf();
        ds.pdf *= pmf;
        Some((ds, w / pmf, idx as u32))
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
        let pdf = self.emitters[e as usize].pdf_direction(&self.geometry, r, &ds) * self.emitter_pmf();
        Some((le, pdf))
    }

    /// Environment radiance along escaping direction `d` and its emitter-sampling density.
    pub fn environment_with_pdf(&self, d: Vec3, r: &RefPoint) -> Option<(Color, f32)> {
        let mut le = Color::BLACK;
        let mut pdf = 0.0;
        for &e in &self.environment {
            let em = &self.emitters[e as usize];
            le += em.eval_environment(d);
            let ds = DirectionSample { p: r.p + d, n: Vec3::ZERO, uv: Vec2::default(), d, dist: f32::INFINITY, pdf: 0.0, delta: false };
            pdf += em.pdf_direction(&self.geometry, r, &ds) * self.emitter_pmf();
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
            wi_world: n,
        }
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
