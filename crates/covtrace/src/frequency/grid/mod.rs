//! Occlusion estimation for covariance tracing (thesis §4.3): what a path segment's occluders look like,
//! as the non-planar wedge occluder of 3.30 (`Covariance::occlude_wedge`) needs it.
//!
//! [`build_occlusion_grid`] builds either voxel grid of §4.3.2 ([`GridKind::Normal`]: a Gaussian of
//! normals per voxel, eq. 4.32; [`GridKind::Cone`]: a bi-cone of normals per voxel) by area-sampling
//! every surface of the scene ([`sampling`]), and answers [`OcclusionField`] queries by marching the
//! segment through the grid ([`dda`], Amanatides & Woo). Per occluding voxel, the nearer to the segment of
//! its sample closest to the voxel centre and (if it holds a rim) its rim sample closest to the centre stands
//! for the occluder: projected on the segment it gives the window's `t`, and its offset from the segment
//! along the occluder's normal gives `d`; the window is the union over voxels (nearest and farthest `t` with
//! their own offsets, smallest `d` with that voxel's edge normal and `t`; the tracer applies
//! [`OcclusionWindow::half_planes`]). The voxels containing the segment's end
//! points are skipped: they hold the surfaces the path bounces on (so a grid sees nothing of a segment
//! shorter than about two voxels). So are the planar voxels (every sample, rim samples included, on one
//! plane) whose plane holds one end point and not the other: the segment meets that plane only at its end,
//! so nothing on it occludes the segment, e.g. an area light's own face and rim in the voxels beside a
//! segment leaving the light. Curved surfaces fill no planar voxel: the normal grid's leak on them
//! (fig. 4.11) is kept. Rims of open surfaces (mesh boundaries, rectangle and disk borders,
//! cylinder ends) are sampled too, with the whole circle of normals around the edge, so that flat blockers
//! seen face-on are found by their edges. Reach: only voxels the segment crosses are looked at, so an
//! occluder is found when it lies within about a voxel of the segment (bench/grid/ measures how often).
//!
//! Moving shapes are binned by time: the shutter is split into [`GridParams::time_bins`] bins and each
//! moving shape is sampled, at times spread over each bin, into that bin's own layer; a query at time `t`
//! sees the static layer and the layer of the bin containing `t`. Each moving record keeps its stand-ins'
//! world velocities (from the animated transforms at the samples' times) and those times: a query moves
//! each stand-in to its own time (first order), so a moving occluder is found where it is at `t` (the voxels
//! looked at are still the bin's swept region), and the window carries the velocities: a moving occluder's
//! edge is `e·(δx + tδθ − (e·v)δt) > −d` (`Covariance::occlude_moving_half_planes`), so the shutter blurs
//! it along its motion.
pub mod cone;
pub mod dda;
pub mod normal;
mod sampling;
#[cfg(test)]
mod tests;
mod voxels;

pub use voxels::GridStats;

use crate::frequency::covariance::Vec3d;
use crate::frequency::operators::occlusion::HalfPlane;
use crate::geometry::Geometry;
use crate::scene::Scene;
use voxels::VoxelGrid;

/// The occluders near one segment (the "occlusion window" of §4.3.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OcclusionWindow {
    /// Distances along the segment, from its origin, of the nearest and farthest occluders.
    pub t_min: f64,
    pub t_max: f64,
    /// Distance from the ray to the nearest occluder (scene units): the window half-width `d` of 3.30.
    pub distance: f64,
    /// Unit vector orthogonal to the segment, in world space, pointing from the occluders toward the
    /// ray (the edge normal `e` of 3.30 before it is expressed in the local frame).
    pub edge_normal: Vec3d,
    /// Distance along the segment of the occluder nearest to the ray (the one at `distance`), in
    /// `[t_min, t_max]`.
    pub t_nearest: f64,
    /// Distances from the ray of the occluders at `t_min` and at `t_max` (each at least `distance`): their
    /// whole offset from the ray in the plane orthogonal to it, not only across the edge, so that the same
    /// straight edge found again a voxel further along (displaced along the edge) is a weaker second
    /// window, while an occluder running along the ray keeps its distance at both ends.
    pub end_distances: [f64; 2],
    /// World velocities (scene units per scene time) of the occluders at `distance`, at `t_min` and at
    /// `t_max`: zero for still ones (the grid's static layer).
    pub velocity: Vec3d,
    pub end_velocities: [Vec3d; 2],
}

impl OcclusionWindow {
    /// One occluder at `t`, distance `d` from the ray, edge normal `e`.
    pub fn single(t: f64, d: f64, e: Vec3d) -> OcclusionWindow {
        OcclusionWindow {
            t_min: t,
            t_max: t,
            distance: d,
            edge_normal: e,
            t_nearest: t,
            end_distances: [d, d],
            velocity: [0.0; 3],
            end_velocities: [[0.0; 3]; 2],
        }
    }

    /// [`half_planes`](Self::half_planes) with each occluder's edge speed along the edge normal (`e·v`,
    /// toward the ray positive), for `Covariance::occlude_moving_half_planes`: the first plane is the
    /// nearest occluder's, the second the end's at its `t`.
    pub fn moving_half_planes(&self) -> ([HalfPlane; 2], usize) {
        let (p, n) = self.half_planes();
        let e = self.edge_normal;
        let speed = |v: Vec3d| e[0] * v[0] + e[1] * v[1] + e[2] * v[2];
        let end = |t: f64| if t == self.t_max { self.end_velocities[1] } else { self.end_velocities[0] };
        let plane = |(t, d): (f64, f64), v: Vec3d| HalfPlane { t, d, speed: speed(v) };
        ([plane(p[0], self.velocity), plane(p[1], if n == 1 { self.velocity } else { end(p[1].0) })], n)
    }

    /// The half-planes `(t, d)` of the wedge 3.30 for this window, and how many there are (1 or 2): the
    /// occluder nearest to the ray, and the end of the span farther from it along the segment, each at its
    /// own distance from the ray (`end_distances`). One occluder (both at the same `t`) is one half-plane
    /// (`r_t · r_t = r_t`). Giving the far end the nearest occluder's distance, as 3.30 with one `d` does,
    /// made a segment grazing a flat blocker's edge (d = 0.0004) carry two near-Dirac windows when the grid
    /// found the same edge again in the next voxel (fig. 4.10: seed 3 predicted 1.5× the penumbra's size).
    pub fn half_planes(&self) -> ([(f64, f64); 2], usize) {
        let near = (self.t_nearest, self.distance);
        let far = if self.t_max - self.t_nearest >= self.t_nearest - self.t_min {
            (self.t_max, self.end_distances[1])
        } else {
            (self.t_min, self.end_distances[0])
        };
        if far.0 == near.0 {
            ([near, near], 1)
        } else {
            ([near, far], 2)
        }
    }
}

/// Answers occlusion queries for segments `origin + s·dir`, `0 < s < length` (`dir` unit) at scene time
/// `time`. Surfaces at the segment's two ends (the surfaces the path bounces on) are not occluders: the end
/// points are expected on them (as the tracer's path vertices and emitter samples are).
pub trait OcclusionField: Send + Sync + std::fmt::Debug {
    fn occlusion(&self, origin: Vec3d, dir: Vec3d, length: f64, time: f64) -> Option<OcclusionWindow>;

    /// [`occlusion`](Self::occlusion) knowing the unit normals of the surfaces at the segment's start and
    /// end (`None`: no surface there, e.g. the camera or a point light; the sign does not matter). An
    /// occluder must lie in front of both end surfaces' tangent planes, in the half-spaces the segment
    /// travels through: what lies behind the start's (or the end's) tangent plane is the surface the
    /// segment leaves (reaches) seen on its own convex side, e.g. a hub's curved faces in the voxel next
    /// to a segment leaving it, and no ray of the light field around the segment can pass through it.
    /// The default ignores the normals.
    fn occlusion_between(&self, origin: Vec3d, dir: Vec3d, length: f64, time: f64, _normals: [Option<Vec3d>; 2]) -> Option<OcclusionWindow> {
        self.occlusion(origin, dir, length, time)
    }

    /// [`occlusion_between`](Self::occlusion_between) sharing one march among nearby segments: a segment whose
    /// end points lie within [`SharedMarch::REACH`] voxels of those of the segment `shared` last marched (and in
    /// its time layer where the march depends on it) is not marched again; its window is built from that march's
    /// occupied voxels (but its own end voxels) with its own ray: an approximation, the voxels between the ends
    /// may differ. The default shares nothing.
    fn occlusion_shared(&self, origin: Vec3d, dir: Vec3d, length: f64, time: f64, normals: [Option<Vec3d>; 2], _shared: &mut SharedMarch) -> Option<OcclusionWindow> {
        self.occlusion_between(origin, dir, length, time, normals)
    }
}

/// The occupied voxels of one march, for [`OcclusionField::occlusion_shared`], with the marched segment's end points
/// and (without the distance field) its time layer.
#[derive(Clone, Debug, Default)]
pub struct SharedMarch {
    from: Option<(Vec3d, Vec3d, Option<usize>)>,
    /// The occupied voxels, in march order.
    voxels: Vec<[u32; 3]>,
    /// Queries answered from the kept march, and marches.
    pub shared: u64,
    pub marched: u64,
}

impl SharedMarch {
    /// Forgets the kept march (e.g. at the next pixel).
    pub fn clear(&mut self) {
        self.from = None;
        self.voxels.clear();
    }

    /// How far (in voxels, along each axis) a segment's ends may lie from the kept march's to share it.
    pub const REACH: f64 = 1.0;
}

/// No occlusion information: every segment is unoccluded (covariance tracing without a grid).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoOcclusion;

impl OcclusionField for NoOcclusion {
    fn occlusion(&self, _: Vec3d, _: Vec3d, _: f64, _: f64) -> Option<OcclusionWindow> {
        None
    }
}

/// Which grid of §4.3.2.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridKind {
    Normal,
    Cone,
}

impl GridKind {
    /// `normal` or `cone` (the CLI's `--grid` values).
    pub fn parse(s: &str) -> crate::Result<GridKind> {
        match s {
            "normal" => Ok(GridKind::Normal),
            "cone" => Ok(GridKind::Cone),
            _ => crate::bail!("occlusion grid '{s}': expected 'normal' or 'cone'"),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            GridKind::Normal => "normal",
            GridKind::Cone => "cone",
        }
    }
}

/// Largest accepted resolution (voxels along the longest axis of the scene's bounds).
pub const MAX_RESOLUTION: u32 = 1024;

/// Construction parameters beyond kind, resolution and seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridParams {
    /// Surface samples per voxel face area `h²` of surface (rims: per voxel length `h`).
    pub samples_per_voxel: f64,
    /// Time bins over the shutter for moving shapes (ignored when nothing moves).
    pub time_bins: u32,
    /// Normal grid: a voxel occludes a ray when the largest eigenvalue of its sliced normal covariance
    /// (eq. 4.32, in units of the trace of `Σ_N`) exceeds this.
    pub normal_threshold: f64,
    /// Cap on the number of surface samples; `samples_per_voxel` is lowered to fit (reported in the stats).
    pub max_samples: u64,
}

impl Default for GridParams {
    fn default() -> Self {
        GridParams { samples_per_voxel: 16.0, time_bins: 8, normal_threshold: 1e-3, max_samples: 1 << 26 }
    }
}

#[derive(Debug)]
enum Inner {
    Normal(VoxelGrid<normal::NormalVoxel>),
    Cone(VoxelGrid<cone::ConeVoxel>),
}

/// A built occlusion grid; use it as `&dyn OcclusionField`.
#[derive(Debug)]
pub struct OcclusionGrid {
    kind: GridKind,
    inner: Inner,
    stats: GridStats,
}

impl OcclusionGrid {
    #[cfg(test)]
    fn has_distance_field(&self) -> bool {
        match &self.inner {
            Inner::Normal(g) => g.has_distance_field(),
            Inner::Cone(g) => g.has_distance_field(),
        }
    }

    /// The grid without its empty-space distance field (its marches then skip empty bricks only).
    #[cfg(test)]
    fn without_distance_field(mut self) -> OcclusionGrid {
        match &mut self.inner {
            Inner::Normal(g) => g.drop_distance_field(),
            Inner::Cone(g) => g.drop_distance_field(),
        }
        self
    }

    pub fn kind(&self) -> GridKind {
        self.kind
    }
    pub fn stats(&self) -> GridStats {
        self.stats
    }
    /// The grid's voxels (origin, voxel size, dimensions).
    pub fn geom(&self) -> dda::GridGeom {
        match &self.inner {
            Inner::Normal(g) => g.geom,
            Inner::Cone(g) => g.geom,
        }
    }
}

impl OcclusionField for OcclusionGrid {
    #[inline]
    fn occlusion(&self, origin: Vec3d, dir: Vec3d, length: f64, time: f64) -> Option<OcclusionWindow> {
        self.occlusion_between(origin, dir, length, time, [None, None])
    }
    #[inline]
    fn occlusion_between(&self, origin: Vec3d, dir: Vec3d, length: f64, time: f64, normals: [Option<Vec3d>; 2]) -> Option<OcclusionWindow> {
        match &self.inner {
            Inner::Normal(g) => g.occlusion(origin, dir, length, time, normals),
            Inner::Cone(g) => g.occlusion(origin, dir, length, time, normals),
        }
    }
    #[inline]
    fn occlusion_shared(&self, origin: Vec3d, dir: Vec3d, length: f64, time: f64, normals: [Option<Vec3d>; 2], shared: &mut SharedMarch) -> Option<OcclusionWindow> {
        match &self.inner {
            Inner::Normal(g) => g.occlusion_in(origin, dir, length, time, normals, Some(shared)),
            Inner::Cone(g) => g.occlusion_in(origin, dir, length, time, normals, Some(shared)),
        }
    }
}

/// Builds the occlusion grid of `kind` over the scene's bounds with `resolution` voxels along the longest
/// axis, with default [`GridParams`]; deterministic for a seed.
pub fn build_occlusion_grid(scene: &Scene, kind: GridKind, resolution: u32, seed: u64) -> crate::Result<OcclusionGrid> {
    build_occlusion_grid_with(&scene.geometry, kind, resolution, seed, &GridParams::default())
}

/// [`build_occlusion_grid`] from the geometry alone, with explicit parameters.
pub fn build_occlusion_grid_with(
    geometry: &Geometry,
    kind: GridKind,
    resolution: u32,
    seed: u64,
    params: &GridParams,
) -> crate::Result<OcclusionGrid> {
    let start = std::time::Instant::now();
    if !(1..=MAX_RESOLUTION).contains(&resolution) {
        crate::bail!("occlusion grid resolution {resolution}: expected 1 to {MAX_RESOLUTION} voxels along the longest axis of the scene");
    }
    let spv = params.samples_per_voxel;
    if !(spv.is_finite() && spv > 0.0 && spv <= 1e4) {
        crate::bail!("occlusion grid: samples per voxel {spv}: expected a number in (0, 10000]");
    }
    if !(1..=1024).contains(&params.time_bins) {
        crate::bail!("occlusion grid: {} time bins: expected 1 to 1024", params.time_bins);
    }
    if !(params.normal_threshold >= 0.0 && params.normal_threshold < 1.0) {
        crate::bail!("occlusion grid: normal threshold {}: expected a number in [0, 1)", params.normal_threshold);
    }
    if !(1..=1u64 << 31).contains(&params.max_samples) {
        crate::bail!("occlusion grid: sample budget {}: expected 1 to 2^31", params.max_samples);
    }
    let b = geometry.bbox();
    let (lo, hi) = if b.is_valid() {
        ([b.min.x, b.min.y, b.min.z].map(|x| x as f64), [b.max.x, b.max.y, b.max.z].map(|x| x as f64))
    } else {
        ([-1.0; 3], [1.0; 3])
    };
    if !lo.iter().chain(&hi).all(|x| x.is_finite()) {
        crate::bail!("occlusion grid: the scene's bounds are not finite");
    }
    let longest = (0..3).map(|a| hi[a] - lo[a]).fold(0.0f64, f64::max);
    let pad = longest * 1e-3 + 1e-6 * (1.0 + lo.iter().chain(&hi).fold(0.0f64, |m, x| m.max(x.abs())));
    let h = (longest + 2.0 * pad) / resolution as f64;
    let dims = [0, 1, 2].map(|a| (((hi[a] - lo[a] + 2.0 * pad) / h).ceil() as u32).clamp(1, resolution));
    let geom = dda::GridGeom { origin: lo.map(|x| x - pad), h, dims };
    let mut per_area = spv / (h * h);
    let mut sampler = sampling::SurfaceSampler::new(geometry, per_area, h, params.time_bins, seed);
    if sampler.total() > params.max_samples {
        per_area *= params.max_samples as f64 / sampler.total() as f64;
        sampler = sampling::SurfaceSampler::new(geometry, per_area, h, params.time_bins, seed);
    }
    let (o, c) = geometry.shutter();
    let shutter = (o as f64, c as f64);
    let (inner, mut stats) = match kind {
        GridKind::Normal => {
            let (g, s) = VoxelGrid::build(&sampler, geom, shutter, params.normal_threshold);
            (Inner::Normal(g), s)
        }
        GridKind::Cone => {
            let (g, s) = VoxelGrid::build(&sampler, geom, shutter, params.normal_threshold);
            (Inner::Cone(g), s)
        }
    };
    stats.samples_per_voxel = per_area * h * h;
    stats.build_seconds = start.elapsed().as_secs_f64();
    Ok(OcclusionGrid { kind, inner, stats })
}
