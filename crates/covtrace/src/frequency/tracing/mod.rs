//! Covariance tracing along scene light paths (thesis §5.1.1.1): per pixel, the intensity-weighted mean
//! (property 5) of the 5D covariances carried by the light paths reaching it.
//!
//! Paths are sampled from the camera exactly like `integrators::path` (BSDF sampling, next-event
//! estimation at every vertex with a smooth lobe, emitter hits by BSDF sampling with power-heuristic
//! MIS, Russian roulette), but the operators are applied in light-to-sensor order (TRAP 9): for each
//! light contribution (an NEE connection at vertex k, or an emitter reached by the ray leaving vertex
//! k) the covariance is built at the emitter ([`emission`]) and carried through every segment
//! (occlusion from the [`OcclusionField`] as `occlude_wedge`, then `travel`) and every vertex k, k−1, …,
//! 1 ([`surface::scatter`]: projection, curvature, symmetry, cosine, lobe, refraction, motion of the
//! hit object) to the camera, where the camera's motion is removed and the result is expressed in the
//! probe's frame and units ([`camera::to_probe`]). Specular chains are followed (delta vertices are
//! mirrors / specular refractions in the chain). Each contribution is weighted by the luminance of its
//! Monte Carlo contribution to the pixel (what the path tracer would add), so the mean is the thesis's
//! property 5.
//!
//! Each path is also the `path` integrator's radiance sample for its film sample and random numbers:
//! [`Tracer::trace_pixel_with_samples`] (and `frequency::buffer::trace_scene_with_samples`) hand them out
//! as [`FilmSample`]s so that a radiance pass can reuse them instead of tracing them again.
//!
//! Modelling choices (see docs/frequency-conventions.md, "Covariance tracing"):
//! * emission models as documented in [`emission`] (area lights: extent window plus the radiance
//!   texture's spatial spectrum); textured lobes add `Bsdf::texture_spectrum` at the vertex;
//! * lobes: `Bsdf::lobe_spectrum(si, sampled)` of the lobe the camera path sampled at the vertex (for
//!   an NEE connection, each of `Bsdf::connection_lobes` with its share of the connection's luminance;
//!   the default is one entry of all smooth lobes, whose spectrum is the sharpest), mapped by
//!   `LobeSpectrum::outgoing_spectrum`;
//! * the index ratio of a transmission is the lobe's own (`MicrofacetTransmission::eta`) or the camera
//!   path's `BsdfSample::eta` at that vertex (1 for any other NEE connection through a transmitting lobe);
//! * the path's time is sampled over the shutter like the renderer; the covariance's time axis is scene
//!   time around it, rescaled to shutter intervals at the camera;
//! * motion of objects: rigid velocity and angular velocity of the hit point from the shape's animated
//!   `to_world` (central differences); motion along the normal is second order and dropped (§3.3.8).
use crate::bsdfs::{BsdfFlags, LobeSpectrum, TransportMode};
use crate::emitters::{DirectionSample, RefPoint, TangentSpectrum};
use crate::geometry::SurfaceInteraction;
use crate::frequency::covariance::{normalize, Covariance, CovarianceAccumulator, LocalFrame, Vec3d};
use crate::frequency::grid::{OcclusionField, SharedMarch};
use crate::frequency::image_space::{self, SampleSpace};
use crate::frequency::linalg::{Mat2, Mat5};
use crate::integrators::RayStats;
use crate::math::warp::mis_power;
use crate::math::{vec2, Color, Ray, Vec3};
use crate::probe::ProbeFrame;
use crate::samplers::Sampler;
use crate::scene::Scene;
use crate::sensors::SensorRay;

pub mod camera;
pub mod emission;
pub mod surface;

#[cfg(test)]
mod tests;

use emission::{v3, EmitterModel};
use surface::{Scattering, SurfaceVertex};

/// Longest supported path (vertices are kept in a fixed-size array: no allocation per path).
pub const MAX_VERTICES: usize = 64;

/// Default [`TracerOptions::diffuse_vertices`]: light after two diffuse bounces barely changes the
/// buffer (bench/covariance/README.md, session 7, same seed against full paths: the mean log image-space
/// frequency moves by −0.05 % on snooker and −1.7 % on the helicopter, against a seed-to-seed per-pixel
/// difference of 65 % / 10 % median at 10 paths) and the tracing costs 1.7 % / 5.1 % fewer instructions.
/// One diffuse vertex saves about 9 % / 17 % but moves the helicopter's mean log frequency by −6.3 %.
pub const DEFAULT_DIFFUSE_VERTICES: u32 = 2;

/// Default [`TracerOptions::chains_per_path`]: 4 chains for 10 paths (bench/covariance/README.md, session 11: the
/// tracing costs 26–29 % fewer instructions; covariance_adaptive's error at equal samples +1–3 %).
pub const DEFAULT_CHAINS_PER_PATH: f64 = 0.4;

#[derive(Clone, Copy, Debug)]
pub struct TracerOptions {
    /// Longest path in segments, as the path tracer's `max_depth` (1: emitters seen directly; 2: direct
    /// light). Capped at [`MAX_VERTICES`].
    pub max_depth: u32,
    /// Depth from which Russian roulette starts.
    pub rr_depth: u32,
    /// Sample the pixel area, lens and shutter like the renderer (true), or trace every path along the
    /// pixel's central ray through the lens centre at mid-shutter (false: the probe's exact ray).
    pub jitter: bool,
    /// Carry every light contribution of a path to the camera (true: O(depth²) operators per path), or
    /// one per path chosen with probability proportional to its weight and accumulated with the path's
    /// total weight (false, default: O(depth) per path; the same expected weighted mean, property 5).
    pub all_contributions: bool,
    /// Skip emitters seen directly by the camera, as the path tracer's `hide_emitters`: they add neither
    /// radiance nor a covariance chain.
    pub hide_emitters: bool,
    /// Stop a path after this many diffuse vertices (vertices whose sampled lobe is
    /// `LobeSpectrum::Diffuse`), once the emitter its last BSDF-sampled ray reaches is counted (the MIS
    /// companion of the vertex's emitter connection), if it has carried light by then (else at the
    /// first later diffuse vertex after which it has); 0: full paths (`max_depth`, roulette), as the
    /// path tracer. Paths kept as radiance samples ([`Tracer::trace_pixel_with_samples`] with samples)
    /// go on as full paths without covariance work from there (the same buffer). Default [`DEFAULT_DIFFUSE_VERTICES`].
    pub diffuse_vertices: u32,
    /// Texture spectra at the pixel footprint's scale (`SurfaceInteraction::footprint`, set at every vertex
    /// from the pixel's angle and the distance along the path); false: every texture at its widest window
    /// (`textures::spectrum::TILE`, the behaviour before). Default true.
    pub texture_footprint: bool,
    /// Occlude light arriving from infinity (environment maps, directional lights) with the occlusion field
    /// (`Tracer::segment_from_infinity`: the field is queried from outside the scene's bounds to the vertex);
    /// false: such light is never occluded (the behaviour before). Default false: on the snooker scene it costs
    /// about 20 % more tracing time, does not reach the cloth's ball shadows at 64 voxels (a ball is 0.026 against
    /// 0.07 voxels, in the voxel of the shadowed point), and its effect on the adaptive render is not measured.
    pub occlude_infinite: bool,
    /// Covariance chains carried to the camera per traced path: of a pixel's light contributions (all its
    /// paths') `⌈chains_per_path · paths⌉` are carried, each with probability `min(1, w/τ)` (systematic sampling without replacement;
    /// all of them if there are no more) and accumulated with its Horvitz–Thompson weight `max(w, τ)`: the
    /// weighted sums of property 5 keep their expectations, for fewer carries. 0: one chain per path that
    /// carried light, chosen among that path's contributions (the behaviour before). Ignored with
    /// `all_contributions`.
    pub chains_per_path: f64,
    /// Also carry each chain without the texture of the vertex nearest the camera (eqs. 3.48–3.49 skipped
    /// there; every other operator the same) into `PixelCovariance::cov5_texture_free`, for a reconstruction
    /// of the radiance divided by that vertex's albedo (`covariance_adaptive`'s `demodulate`). Default false.
    pub texture_free: bool,
    /// At a vertex whose every lobe is diffuse and which reaches the [`TracerOptions::diffuse_vertices`] cap, gather
    /// its light by the emitter connection alone (MIS weight 1; the BSDF-sampled ray's emitter hit, its companion,
    /// counts 0) and end the path there if it has carried light, instead of tracing that ray for the emitter it may
    /// reach (one ray fewer per capped path; direct light at the cap stays unbiased). Kept radiance samples are not
    /// affected. Default false (bench/covariance/README.md, session 15).
    pub connect_at_cap: bool,
    /// One occlusion march for a pixel's camera segments ([`OcclusionField::occlusion_shared`]): a carried chain whose
    /// camera segment has its ends in the voxels of an earlier chain's (same pixel, same time layer) builds its window
    /// from that march's occupied voxels with its own ray. Default false (bench/covariance/README.md, session 16).
    pub share_camera_march: bool,
    /// The operators fused where that changes only the rounding and where an intermediate bound would clamp: the flat
    /// diffuse vertex, the area emission and each segment's occlusion and travel with one [`Covariance::bound`] each,
    /// the camera's projection in the probe's change of frame (`surface::scatter`, `emission::area_emission`,
    /// [`Covariance::occlude_then_travel`], `camera::to_probe_fused`). Default true since session 18 (tracing −3.3 %,
    /// the buffer within 1e-7 of the unfused chain's; bench/covariance/README.md "Session 18 (fuse18)").
    pub fuse_operators: bool,
}

impl Default for TracerOptions {
    fn default() -> TracerOptions {
        TracerOptions {
            max_depth: 8,
            rr_depth: 5,
            jitter: true,
            all_contributions: false,
            hide_emitters: false,
            diffuse_vertices: DEFAULT_DIFFUSE_VERTICES,
            texture_footprint: true,
            occlude_infinite: false,
            chains_per_path: DEFAULT_CHAINS_PER_PATH,
            texture_free: false,
            connect_at_cap: false,
            share_camera_march: false,
            fuse_operators: true,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelCovariance {
    /// Intensity-weighted mean (thesis property 5) of the traced 5D covariances, in the probe's frame
    /// and units (light field where the pixel's central ray leaves the camera at the lens centre; x right,
    /// y up, θ φ tangent offsets, t in shutter intervals; cycles² per unit²). None if no path carried light.
    pub cov5: Option<Mat5>,
    /// As `cov5` without the camera vertex's texture ([`TracerOptions::texture_free`]; else equal to `cov5`).
    pub cov5_texture_free: Option<Mat5>,
    /// Mean luminance contributed per path (the pixel's luminance estimate).
    pub weight: f64,
    pub paths: u32,
    /// Covariance chains accumulated (one per path that carried light, or one per light contribution
    /// with `TracerOptions::all_contributions`).
    pub contributions: u32,
    /// The pixel's sample space ([`sample_space_of`]) from the probe frame the paths were traced in; None
    /// without `cov5` (not needed) or outside the film.
    pub sample_space: Option<SampleSpace>,
}

/// One covariance path as a radiance sample of the film, for reuse by a radiance pass (e.g. as the first
/// samples of `covariance_adaptive`). The path is the `path` integrator's light path for the same film
/// sample and random numbers (same `max_depth`, `rr_depth`, `hide_emitters`): `radiance` is what `path`'s
/// `li(sray) · sray.weight` returns for it, so these samples are unbiased radiance estimates of their
/// pixel (not filtered: the consumer splats them at `film` with its own filter). May be non-finite, as
/// `path`'s estimates can be; consumers drop those as they drop their own.
///
/// With [`TracerOptions::jitter`] the sample is drawn exactly like a renderer's sample index `i` of the
/// pixel: the scene sampler (seeded with the tracer's seed) at `start_pixel_sample(pixel, i)`, then
/// `next_2d` for the pixel offset, `next_1d` for the time, `next_2d` for the lens (thin lens only), then
/// the path. A radiance pass reusing these samples with the same sampler seed must start its own
/// sample indices after the covariance paths' (`paths`) so that its samples stay independent of them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilmSample {
    /// Film position in pixels of the full film (x right, y down), as given to `Sensor::sample_ray`.
    pub film: [f32; 2],
    /// Aperture sample in [0, 1)² ((0.5, 0.5) without a thin lens or without jitter).
    pub lens: [f32; 2],
    /// Scene time of the path.
    pub time: f32,
    /// The path tracer's radiance estimate (linear RGB), importance weight included.
    pub radiance: Color,
    /// `integrators::demodulation_albedo` at the path's first hit, as `Path::li_albedo` returns it (white without one).
    pub albedo: Color,
}

/// A light source reached by a path, as the start of a covariance chain.
#[derive(Clone, Copy, Debug)]
enum Source {
    /// Emission leaving point `p` (on a surface of normal `n`, if any) towards the first vertex, with its
    /// covariance already built.
    Point(Vec3d, Option<Vec3d>),
    /// At infinity (directional, environment): no travel before the first vertex.
    Infinite,
}

/// What is needed to build a contribution's emission covariance: kept instead of the covariance so that
/// only the contribution finally carried to the camera builds it (see [`Tracer::emission`]).
#[derive(Clone, Copy, Debug)]
enum Emission {
    /// Area emitter (primal covariance of its points) at `p` (geometric normal `n`) towards the unit
    /// direction `to`.
    Area { position_cov: [[f64; 3]; 3], p: Vec3d, n: Vec3d, to: Vec3d, texture: AreaTexture },
    /// Delta emitter `e` sampled from `r` by `ds`.
    Delta { e: u32, r: RefPoint, ds: DirectionSample },
    /// Environment light propagating along `arrive`.
    Environment { arrive: Vec3d },
}

/// The radiance texture's spectrum of an area emission: known at a hit, or found by tracing to the
/// emitter sample (only for the contribution carried to the camera).
#[derive(Clone, Copy, Debug)]
enum AreaTexture {
    None,
    Known(TangentSpectrum),
    At { index: u32, origin: Vec3, ds: DirectionSample, time: f32 },
}

/// A light contribution waiting to be carried to the camera.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    emission: Emission,
    k: usize,
    first: How,
}

/// How a path's vertex scatters ([`Scattering`] without the texture spectrum: `Bsdf::texture_spectrum` of the
/// lobes is looked up only for the chains carried, [`Tracer::scattering`]).
#[derive(Clone, Copy, Debug, PartialEq)]
enum How {
    Smooth(LobeSpectrum, BsdfFlags),
    Delta,
    Null,
}

/// A path's surface vertex as sampled: the hit (footprint set) and the continuation's index ratio
/// ([`SurfaceVertex::eta`]). Its curvature and motion are built only for the chains carried ([`Tracer::vertex`]).
#[derive(Clone, Copy, Debug)]
struct VertexRecord {
    si: SurfaceInteraction,
    eta: f64,
}

/// Per-scene state of the tracer (emitter models); cheap to build, shareable across threads.
pub struct Tracer<'a> {
    pub scene: &'a Scene,
    pub occlusion: &'a dyn OcclusionField,
    pub opts: TracerOptions,
    models: Vec<EmitterModel>,
    /// Length of the occlusion query for light arriving from infinity: beyond the scene's bounds from any
    /// point inside them (the bounds' diagonal, with a margin).
    reach: f64,
}

/// A path's vertex as a chain reads it: the point, its surface record (none at the camera), how it scatters, the time.
#[derive(Clone, Copy, Debug)]
struct PathEntry {
    point: Vec3d,
    vert: Option<VertexRecord>,
    how: How,
    time: f64,
}

/// Scratch of one path: its vertices (index 0 is the camera point), contiguous so that a chain reads a prefix of
/// them in place (the pixel's kept copies included: no copy back).
pub struct PathScratch {
    entries: [PathEntry; MAX_VERTICES + 1],
    /// State of the generator that picks the contribution carried to the camera.
    pub rng: u64,
}

impl Default for PathScratch {
    fn default() -> PathScratch {
        PathScratch { entries: [PathEntry { point: [0.0; 3], vert: None, how: How::Null, time: 0.0 }; MAX_VERTICES + 1], rng: 0 }
    }
}

/// The light contributions of a pixel's paths, kept for [`TracerOptions::chains`]: each with its weight and
/// the start of its path's vertices in `prefix`.
#[derive(Default)]
struct PixelCandidates {
    cands: Vec<(Candidate, f64, usize)>,
    prefix: Vec<PathEntry>,
    /// Candidates of the current path (not yet given their path's prefix).
    open: usize,
    /// Scratch of [`PixelCandidates::threshold`].
    sorted: Vec<f64>,
    /// The pixel's camera-segment march ([`TracerOptions::share_camera_march`]).
    march: SharedMarch,
}

thread_local! {
    /// Per-thread scratch of [`Tracer::trace_pixel_with_samples`]: no 20 kB clear and no allocation per pixel.
    static SCRATCH: std::cell::RefCell<(PathScratch, PixelCandidates)> = std::cell::RefCell::new(Default::default());
}

impl PixelCandidates {
    fn clear(&mut self) {
        self.cands.clear();
        self.prefix.clear();
        self.open = 0;
    }

    /// Keeps the current path's vertices for its candidates (called at the end of each path).
    fn close_path(&mut self, path: &PathScratch) {
        let new = &mut self.cands[self.open..];
        if let Some(k) = new.iter().map(|c| c.0.k).max() {
            let start = self.prefix.len();
            self.prefix.extend_from_slice(&path.entries[..=k]);
            for c in new.iter_mut() {
                c.2 = start;
            }
        }
        self.open = self.cands.len();
    }

    /// The threshold `τ` of `n` chains sampled without replacement: candidate i is carried with probability
    /// `q_i = min(1, w_i / τ)`, `Σ q_i = n` (0: at most `n` candidates, all carried).
    fn threshold(&mut self, n: u32) -> f64 {
        let n = n as usize;
        if self.cands.len() <= n {
            return 0.0;
        }
        self.sorted.clear();
        self.sorted.extend(self.cands.iter().map(|c| c.1));
        self.sorted.sort_by(|a, b| b.total_cmp(a));
        // The k heaviest are certain (w ≥ τ); the rest share the other n − k chains. Ends by k = n − 1, where
        // τ is the sum of the remaining weights, of which sorted[n − 1] is one.
        let mut rest: f64 = self.sorted.iter().sum();
        for k in 0..n {
            let tau = rest / (n - k) as f64;
            if self.sorted[k] <= tau {
                return tau;
            }
            rest -= self.sorted[k];
        }
        rest
    }

    /// Systematic sampling with the probabilities of `tau` ([`PixelCandidates::threshold`]) from one uniform `u`:
    /// positions `u, u + 1, …` along the summed `q_i` (each `q_i ≤ 1`, so no candidate twice). Yields each carried
    /// candidate with its Horvitz–Thompson weight `w_i / q_i = max(w_i, τ)`, in the order offered.
    fn sample(&self, tau: f64, u: f64) -> impl Iterator<Item = (usize, f64)> + '_ {
        let (mut cum, mut next) = (0.0, u);
        self.cands.iter().enumerate().filter_map(move |(i, c)| {
            if tau == 0.0 {
                return Some((i, c.1));
            }
            cum += (c.1 / tau).min(1.0);
            (next < cum).then(|| {
                next += 1.0;
                (i, c.1.max(tau))
            })
        })
    }
}

fn lum(c: Color) -> f64 {
    c.luminance() as f64
}

fn dir(a: Vec3d, b: Vec3d) -> Vec3d {
    normalize([b[0] - a[0], b[1] - a[1], b[2] - a[2]])
}

fn dist(a: Vec3d, b: Vec3d) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

impl<'a> Tracer<'a> {
    pub fn new(scene: &'a Scene, occlusion: &'a dyn OcclusionField, opts: &TracerOptions) -> Tracer<'a> {
        let mut opts = *opts;
        opts.max_depth = opts.max_depth.min(MAX_VERTICES as u32);
        let b = scene.geometry.bbox();
        let reach = if b.is_valid() { 1.01 * b.extent().length() as f64 + 1e-3 } else { 0.0 };
        let reach = if reach.is_finite() { reach } else { 0.0 };
        Tracer { scene, occlusion, opts, models: emission::emitter_models(scene), reach }
    }

    /// The emission covariance of a candidate and where its chain starts.
    fn emission(&self, e: &Emission) -> (Covariance, Source) {
        match *e {
            Emission::Area { position_cov, p, n, to, texture } => {
                let tex = match texture {
                    AreaTexture::None => None,
                    AreaTexture::Known(t) => Some(t),
                    AreaTexture::At { index, origin, ds, time } => {
                        emission::emitter_texture_at(self.scene, &self.models[index as usize], index, origin, &ds, time)
                    }
                };
                (emission::area_emission(&position_cov, p, n, to, tex.as_ref(), self.opts.fuse_operators), Source::Point(p, Some(n)))
            }
            Emission::Delta { e, r, ds } => {
                let (c, infinite) = emission::delta_emission(self.scene, &*self.scene.emitters[e as usize], &r, &ds);
                (c, if infinite { Source::Infinite } else { Source::Point(v3(ds.p), None) })
            }
            Emission::Environment { arrive } => (emission::environment_emission(self.scene, arrive), Source::Infinite),
        }
    }

    /// The chain's vertex of a path's recorded hit: shading frame, curvature (`Scene::curvature_tensor`) and
    /// the hit object's motion ([`camera::rigid_velocity`]).
    fn vertex(&self, r: &VertexRecord) -> SurfaceVertex {
        let (scene, si) = (self.scene, &r.si);
        SurfaceVertex {
            p: v3(si.p),
            s: v3(si.sh_frame.s),
            t: v3(si.sh_frame.t),
            n: v3(si.sh_frame.n),
            ng: v3(si.ng),
            kappa: scene.curvature_tensor(si),
            motion: camera::rigid_velocity(&scene.geometry.shape(si.shape).to_world, v3(si.p), si.time as f64),
            eta: r.eta,
        }
    }

    /// `how` at the hit `si` with its lobes' texture spectrum (`Bsdf::texture_spectrum`, thesis 3.48–3.49).
    fn scattering(&self, how: How, si: &SurfaceInteraction) -> Scattering {
        match how {
            How::Smooth(lobe, lobes) => Scattering::Smooth(lobe, self.scene.bsdf(si).and_then(|b| b.texture_spectrum(si, lobes))),
            How::Delta => Scattering::Delta,
            How::Null => Scattering::Null,
        }
    }

    /// Carries a candidate to the camera (see [`Tracer::chain`]) and adds it to `acc` with weight `w`.
    /// With `shared`, its camera segment's march is shared ([`TracerOptions::share_camera_march`]).
    fn carry(&self, cand: &Candidate, path: &[PathEntry], probe: &ProbeFrame, acc: &mut CovarianceAccumulator, w: f64, shared: Option<&mut SharedMarch>) {
        let (c, source) = self.emission(&cand.emission);
        let (m, free) = self.chain(c, source, cand.k, cand.first, path, probe, shared);
        let frame = LocalFrame::from_z(probe.z);
        match free {
            Some(f) => acc.add_pair(&Covariance { m, frame }, &Covariance { m: f, frame }, w),
            None => acc.add(&Covariance { m, frame }, w),
        }
    }

    /// Occlusion then travel along the segment `a → b` (light propagation), at scene time `time`; `normals`:
    /// of the surfaces at `a` and `b` (`OcclusionField::occlusion_between`).
    fn segment(&self, c: &mut Covariance, a: Vec3d, b: Vec3d, time: f64, normals: [Option<Vec3d>; 2]) {
        self.segment_pair(c, None, a, b, time, normals, None);
    }

    /// [`Tracer::segment`] for `c` and, when given, `also` (a covariance in the same frame) with one
    /// occlusion query (with `shared`, [`OcclusionField::occlusion_shared`]).
    #[allow(clippy::too_many_arguments)]
    fn segment_pair(
        &self,
        c: &mut Covariance,
        mut also: Option<&mut Covariance>,
        a: Vec3d,
        b: Vec3d,
        time: f64,
        normals: [Option<Vec3d>; 2],
        shared: Option<&mut SharedMarch>,
    ) {
        let len = dist(a, b);
        if !(len > 0.0) {
            return;
        }
        let window = match shared {
            Some(sh) => self.occlusion.occlusion_shared(a, dir(a, b), len, time, normals, sh),
            None => self.occlusion.occlusion_between(a, dir(a, b), len, time, normals),
        };
        if self.opts.fuse_operators {
            let (planes, n) = match &window {
                Some(w) => w.moving_half_planes(),
                None => Default::default(),
            };
            let edge = |f: &LocalFrame| window.as_ref().map_or([0.0; 2], |w| [crate::frequency::covariance::dot(w.edge_normal, f.x), crate::frequency::covariance::dot(w.edge_normal, f.y)]);
            c.occlude_then_travel(edge(&c.frame), &planes[..n], len);
            if let Some(o) = also {
                o.occlude_then_travel(edge(&o.frame), &planes[..n], len);
            }
            return;
        }
        if let Some(w) = window {
            let e = [crate::frequency::covariance::dot(w.edge_normal, c.frame.x), crate::frequency::covariance::dot(w.edge_normal, c.frame.y)];
            let (planes, n) = w.moving_half_planes();
            c.occlude_moving_half_planes(e, &planes[..n]);
            if let Some(o) = also.as_deref_mut() {
                let e = [crate::frequency::covariance::dot(w.edge_normal, o.frame.x), crate::frequency::covariance::dot(w.edge_normal, o.frame.y)];
                o.occlude_moving_half_planes(e, &planes[..n]);
            }
        }
        c.travel(len);
        if let Some(o) = also {
            o.travel(len);
        }
    }

    /// Occlusion of light arriving from infinity (environment, directional light) along `c.frame.z` at `p`
    /// (surface normal `n`), at scene time `time`: the field is queried on the segment from `reach` back along
    /// the arrival direction (outside the scene's bounds) to `p`. An occluder at `t` from that start lies
    /// `reach − t` before `p`: its half-plane is taken at `t − reach` from `p`, and the emission needs no travel.
    /// Only with [`TracerOptions::occlude_infinite`].
    fn segment_from_infinity(&self, c: &mut Covariance, p: Vec3d, time: f64, n: Option<Vec3d>) {
        let (z, reach) = (c.frame.z, self.reach);
        if !(self.opts.occlude_infinite && reach > 0.0) {
            return;
        }
        let a = [p[0] - reach * z[0], p[1] - reach * z[1], p[2] - reach * z[2]];
        if let Some(w) = self.occlusion.occlusion_between(a, z, reach, time, [None, n]) {
            let e = [crate::frequency::covariance::dot(w.edge_normal, c.frame.x), crate::frequency::covariance::dot(w.edge_normal, c.frame.y)];
            let (planes, k) = w.moving_half_planes();
            c.occlude_moving_half_planes(e, &planes.map(|p| crate::frequency::operators::occlusion::HalfPlane { t: p.t - reach, ..p })[..k]);
        }
    }

    /// Carries the emission `c` from `source` through vertices `k, k−1, …, 1` to the camera point and
    /// returns it in the probe's frame and units. `first` is how vertex k scatters this light. With
    /// [`TracerOptions::texture_free`] and a texture at vertex 1, also the chain without that texture. `shared`: the
    /// camera segment's shared march, if any.
    #[allow(clippy::too_many_arguments)]
    fn chain(
        &self,
        mut c: Covariance,
        source: Source,
        k: usize,
        first: How,
        path: &[PathEntry],
        probe: &ProbeFrame,
        mut shared: Option<&mut SharedMarch>,
    ) -> (Mat5, Option<Mat5>) {
        let ng = |j: usize| path[j].vert.as_ref().map(|r| v3(r.si.ng));
        let mut from = match source {
            Source::Point(p, n) => {
                self.segment(&mut c, p, path[k].point, path[k].time, [n, ng(k)]);
                Some(p)
            }
            Source::Infinite => {
                self.segment_from_infinity(&mut c, path[k].point, path[k].time, ng(k));
                None
            }
        };
        let mut j = k;
        while j >= 1 {
            let here = path[j].point;
            let w_in = match from {
                Some(p) => dir(p, here),
                None => c.frame.z,
            };
            let w_out = dir(here, path[j - 1].point);
            let (vertex, how) = match &path[j].vert {
                Some(r) => (Some(self.vertex(r)), self.scattering(if j == k { first } else { path[j].how }, &r.si)),
                None => (None, Scattering::Null),
            };
            // The camera vertex's texture fork: the same vertex without its texture (eqs. 3.48–3.49 skipped).
            let mut free = match how {
                Scattering::Smooth(lobe, Some(_)) if j == 1 && self.opts.texture_free => vertex.map(|v| {
                    let mut f = c;
                    surface::scatter(&mut f, &v, w_in, w_out, Scattering::Smooth(lobe, None), self.opts.fuse_operators);
                    f
                }),
                _ => None,
            };
            if let Some(v) = &vertex {
                surface::scatter(&mut c, v, w_in, w_out, how, self.opts.fuse_operators);
            }
            let sh = if j == 1 { shared.take() } else { None };
            self.segment_pair(&mut c, free.as_mut(), here, path[j - 1].point, path[j].time, [vertex.map(|v| v.ng), ng(j - 1)], sh);
            if let Some(mut f) = free {
                // j == 1: the camera point is next.
                return (self.to_camera(&mut c, probe, path), Some(self.to_camera(&mut f, probe, path)));
            }
            from = Some(here);
            j -= 1;
        }
        (self.to_camera(&mut c, probe, path), None)
    }

    /// The camera's own motion (into the camera's frame, l_cam(x, t) = l(x + v t)), then the probe's frame.
    fn to_camera(&self, c: &mut Covariance, probe: &ProbeFrame, path: &[PathEntry]) -> Mat5 {
        let (p, time) = (path[0].point, path[0].time);
        if let Some((vel, omega)) = camera::rigid_velocity(&self.scene.sensor.to_world, p, time) {
            let m = crate::frequency::operators::RigidMotion::of_rigid_body(vel, omega, p, p, &c.frame);
            c.motion(&m.inverse());
        }
        if self.opts.fuse_operators {
            return camera::to_probe_fused(c, probe);
        }
        camera::to_probe(c, probe)
    }

    /// Traces one camera path from `sray` and adds every light contribution it finds to `acc` (weighted
    /// by its luminance times `sray.weight`). Returns the path's luminance and its radiance (the path
    /// tracer's estimate `li(sray) · sray.weight`; see [`FilmSample`]).
    pub fn trace_path(
        &self,
        sray: &SensorRay,
        sampler: &mut Sampler,
        probe: &ProbeFrame,
        acc: &mut CovarianceAccumulator,
        path: &mut PathScratch,
        stats: &mut RayStats,
    ) -> (f64, Color) {
        self.trace_path_capped(sray, sampler, probe, acc, path, stats, self.opts.diffuse_vertices, false, None, None)
    }

    /// [`Tracer::trace_path`] stopping after `diffuse_cap` diffuse vertices (0: full path; see
    /// [`TracerOptions::diffuse_vertices`]); with `full` (a kept radiance sample) only its covariance work stops there
    /// and the path goes on. With `albedo`, also the demodulation albedo at the first hit (as `Path::li_albedo`).
    #[allow(clippy::too_many_arguments)]
    fn trace_path_capped(
        &self,
        sray: &SensorRay,
        sampler: &mut Sampler,
        probe: &ProbeFrame,
        acc: &mut CovarianceAccumulator,
        path: &mut PathScratch,
        stats: &mut RayStats,
        diffuse_cap: u32,
        full: bool,
        mut pixel: Option<&mut PixelCandidates>,
        mut albedo: Option<&mut Color>,
    ) -> (f64, Color) {
        let scene = self.scene;
        let mut max_depth = self.opts.max_depth;
        let mut diffuse_seen = 0u32;
        // With `full`, the depth of the last ray whose emitter hit is still offered (where a capped path ends).
        let mut last_offer = u32::MAX;
        if max_depth == 0 {
            return (0.0, Color::BLACK);
        }
        let mut ray: Ray = sray.ray;
        let mut t_min = sray.t_min;
        // As `path`: the importance weight multiplies the result, not the roulette's throughput.
        let mut throughput = Color::WHITE;
        let weight = sray.weight;
        let mut radiance = Color::BLACK;
        let mut eta = 1.0f32;
        let mut depth = 0u32;
        let mut total = 0.0f64;
        let mut prev: Option<RefPoint> = None;
        let mut prev_pdf = 1.0f32;
        let mut prev_delta = true;
        // The last vertex gathered its emitters by connection alone (`connect_at_cap`): this ray's emitter hit counts 0.
        let mut prev_connected = false;
        path.entries[0].point = v3(ray.o);
        path.entries[0].time = ray.time as f64;
        let pixel_angle = (probe.pixel_footprint[0] * probe.pixel_footprint[1]).sqrt() / probe.hit_distance;
        let pixel_angle = if pixel_angle.is_finite() && self.opts.texture_footprint { pixel_angle } else { 0.0 };
        let mut travelled = 0.0f64;
        path.entries[0].vert = None;
        let all = self.opts.all_contributions;
        // The contribution carried to the camera (weighted reservoir of size one) and the path's weight.
        let mut chosen: Option<Candidate> = None;
        let mut path_weight = 0.0f64;
        let mut offer = |cand: Candidate, w: f64, path: &mut PathScratch, acc: &mut CovarianceAccumulator| {
            if !(w > 0.0 && w.is_finite()) {
                return;
            }
            if all {
                self.carry(&cand, &path.entries, probe, acc, w, None);
                return;
            }
            if let Some(px) = pixel.as_deref_mut() {
                px.cands.push((cand, w, 0));
                return;
            }
            path_weight += w;
            path.rng = crate::samplers::hash::mix64(path.rng.wrapping_add(0x9e37_79b9_7f4a_7c15));
            let u = (path.rng >> 11) as f64 / (1u64 << 53) as f64;
            if u * path_weight < w {
                chosen = Some(cand);
            }
        };
        loop {
            let k = depth as usize;
            let hit = scene.intersect(&ray, t_min, stats);
            t_min = 0.0;
            // How the last vertex (k) scatters light arriving along this ray.
            let how_k = path.entries[k].how;
            let show = depth > 0 || !self.opts.hide_emitters;
            let offers = depth <= last_offer;
            if let (Some(a), Some(si)) = (albedo.take(), &hit) {
                // As `path`: a last vertex that adds no emission is not an interaction (white).
                if depth + 1 < max_depth || (show && scene.emitter_of(si).is_some()) {
                    *a = crate::integrators::demodulation_albedo(scene, si);
                }
            }
            match &hit {
                None if !show || prev_connected => break,
                None => {
                    let le = match (prev, prev_delta) {
                        (Some(r), false) => match scene.environment_with_pdf(ray.d, &r) {
                            Some((le, pdf_e)) => le * mis_power(prev_pdf, pdf_e),
                            None => Color::BLACK,
                        },
                        _ => scene.eval_environment(ray.d),
                    };
                    let c = throughput * le * weight;
                    radiance += c;
                    let w = lum(c);
                    if w > 0.0 && offers {
                        let arrive = normalize([-ray.d.x as f64, -ray.d.y as f64, -ray.d.z as f64]);
                        offer(Candidate { emission: Emission::Environment { arrive }, k, first: how_k }, w, path, acc);
                        total += w;
                    }
                    break;
                }
                Some(si) => {
                    if let Some(e) = scene.emitter_of(si).filter(|_| show && !prev_connected) {
                        let le = match (prev, prev_delta) {
                            (Some(r), false) => match scene.emitted_with_pdf(si, &r) {
                                Some((le, pdf_e)) => le * mis_power(prev_pdf, pdf_e),
                                None => Color::BLACK,
                            },
                            _ => scene.emitted(si),
                        };
                        let c = throughput * le * weight;
                        radiance += c;
                        let w = lum(c);
                        if w > 0.0 && offers {
                            if let EmitterModel::Area { position_cov, textured } = self.models[e as usize] {
                                let p = v3(si.p);
                                let to = dir(p, path.entries[k].point);
                                let texture = match textured.then(|| emission::emitter_texture(&*scene.emitters[e as usize], si)) {
                                    Some(Some(t)) => AreaTexture::Known(t),
                                    _ => AreaTexture::None,
                                };
                                let emission = Emission::Area { position_cov, p, n: v3(si.ng), to, texture };
                                offer(Candidate { emission, k, first: how_k }, w, path, acc);
                            }
                            total += w;
                        }
                    }
                }
            }
            let mut si = hit.unwrap();
            if depth + 1 >= max_depth || k + 1 > MAX_VERTICES {
                break;
            }
            // The pixel's footprint here, for the texture spectra (`SurfaceInteraction::footprint`): the pixel's
            // angle times the distance along the path (a pinhole's footprint; the lens's blur is its own
            // operator), over √cos for the stretch across the surface.
            travelled += dist(path.entries[k].point, v3(si.p));
            let cos = (si.wi_world.dot(si.ng) as f64).abs().max(crate::frequency::operators::projection::MIN_PROJECTION_COSINE);
            si.footprint = (pixel_angle * travelled / cos.sqrt()) as f32;
            let Some(bsdf) = scene.bsdf(&si) else { break };
            let wi = si.sh_frame.to_local(si.wi_world);
            let r = si.ref_point();
            let kv = k + 1;
            // No light offered from this vertex on (a kept path past its cap): no chain reads it.
            let record = depth < last_offer;
            let entry = &mut path.entries[kv];
            entry.point = v3(si.p);
            entry.time = si.time as f64;
            entry.vert = Some(VertexRecord { si, eta: 1.0 });
            let flags = bsdf.flags();
            // The cap's vertex gathered by connection alone (`connect_at_cap`): every lobe diffuse, so its sampled lobe
            // will be diffuse and reach the cap.
            let at_cap = self.opts.connect_at_cap
                && !full
                && diffuse_cap > 0
                && diffuse_seen + 1 >= diffuse_cap
                && !flags.has(BsdfFlags::DELTA)
                && !flags.has(BsdfFlags::NULL)
                && bsdf.lobe_spectrum(&si, flags) == LobeSpectrum::Diffuse;

            if flags.has(BsdfFlags::SMOOTH) {
                let u = sampler.next_2d();
                if let Some((ds, em_weight, idx)) = scene.sample_emitter_direction(&r, u, &si, stats) {
                    let wo = si.sh_frame.to_local(ds.d);
                    let f = bsdf.eval(&si, wi, wo, TransportMode::Radiance);
                    if !f.is_black() {
                        let mis = if ds.delta || at_cap { 1.0 } else { mis_power(ds.pdf, bsdf.pdf(&si, wi, wo, TransportMode::Radiance)) };
                        let c = throughput * f * em_weight * mis * weight;
                        radiance += c;
                        let w = lum(c);
                        if w > 0.0 && record {
                            let here = v3(si.p);
                            let emission = match &self.models[idx as usize] {
                                EmitterModel::Area { position_cov, textured } => {
                                    let p = v3(ds.p);
                                    let texture = if *textured {
                                        AreaTexture::At { index: idx, origin: si.spawn_origin(ds.d), ds, time: si.time }
                                    } else {
                                        AreaTexture::None
                                    };
                                    Emission::Area { position_cov: *position_cov, p, n: v3(ds.n), to: dir(p, here), texture }
                                }
                                EmitterModel::Delta => Emission::Delta { e: idx, r, ds },
                                EmitterModel::Environment => {
                                    Emission::Environment { arrive: normalize([-ds.d.x as f64, -ds.d.y as f64, -ds.d.z as f64]) }
                                }
                            };
                            // Connections go through every smooth lobe (delta lobes cannot connect): each lobe's
                            // spectrum carries its share of the light (`Bsdf::connection_lobes`).
                            for (lobes, share) in bsdf.connection_lobes(&si, wi, wo, TransportMode::Radiance).iter() {
                                let first = How::Smooth(bsdf.lobe_spectrum(&si, lobes), lobes);
                                offer(Candidate { emission, k: kv, first }, w * share as f64, path, acc);
                            }
                            total += w;
                        }
                    }
                }
            }

            if at_cap && total > 0.0 {
                path.entries[kv].how = How::Smooth(LobeSpectrum::Diffuse, flags);
                break;
            }
            prev_connected = at_cap;
            let u1 = sampler.next_1d();
            let u2 = sampler.next_2d();
            let Some(bs) = bsdf.sample(&si, wi, u1, u2, TransportMode::Radiance) else { break };
            throughput *= bs.weight;
            eta *= bs.eta;
            if throughput.is_black() || !throughput.is_finite() {
                break;
            }
            // The record written above, `si` unchanged since: only the continuation's index ratio is new.
            if let Some(v) = &mut path.entries[kv].vert {
                v.eta = bs.eta as f64;
            }
            path.entries[kv].how = if !record || bs.lobe.has(BsdfFlags::NULL) {
                How::Null
            } else if bs.lobe.has(BsdfFlags::DELTA) {
                How::Delta
            } else {
                let lobe = bsdf.lobe_spectrum(&si, bs.lobe);
                if lobe == LobeSpectrum::Diffuse {
                    diffuse_seen += 1;
                }
                How::Smooth(lobe, bs.lobe)
            };
            let d = si.sh_frame.to_world(bs.wo);
            ray = Ray::new(si.spawn_origin(d), d, ray.time);
            prev = Some(r);
            prev_pdf = bs.pdf;
            prev_delta = bs.lobe.has(BsdfFlags::DELTA);
            depth += 1;
            if diffuse_cap > 0 && diffuse_seen >= diffuse_cap && total > 0.0 {
                // The next ray is traced for the emitter it may reach, then the path ends (a kept path goes on
                // without offering light). A path that found no light yet goes on (a pixel lit only by deep paths
                // keeps its chains).
                if full {
                    last_offer = last_offer.min(depth);
                } else {
                    max_depth = max_depth.min(depth + 1);
                }
            }

            if depth >= self.opts.rr_depth {
                let q = ((throughput * (eta * eta)).max_component()).min(0.95);
                if sampler.next_1d() >= q {
                    break;
                }
                throughput = throughput / q;
            }
        }
        drop(offer);
        if let Some(px) = pixel {
            px.close_path(path);
        }
        if let Some(cand) = chosen {
            self.carry(&cand, &path.entries, probe, acc, path_weight, None);
        }
        (total, radiance)
    }

    /// Carries `chains` of the pixel's contributions, sampled by weight ([`TracerOptions::chains_per_path`]), each from its
    /// path's kept vertices.
    fn carry_sampled(&self, px: &mut PixelCandidates, chains: u32, seed: u64, pixel: [u32; 2], probe: &ProbeFrame, acc: &mut CovarianceAccumulator) {
        let tau = px.threshold(chains);
        if !tau.is_finite() {
            return;
        }
        let h = crate::samplers::hash::mix64(crate::samplers::hash::pixel_key(seed, pixel) ^ 0x5851_f42d_4c95_7f2d);
        let u = (h >> 11) as f64 / (1u64 << 53) as f64;
        let mut march = std::mem::take(&mut px.march);
        march.clear();
        let share = self.opts.share_camera_march;
        for (i, w) in px.sample(tau, u) {
            let (cand, _, start) = &px.cands[i];
            self.carry(cand, &px.prefix[*start..=*start + cand.k], probe, acc, w, share.then_some(&mut march));
        }
        px.march = march;
    }

    /// `paths` covariance paths through `pixel` (full-film coordinates), deterministic for `seed`.
    pub fn trace_pixel(&self, pixel: [u32; 2], paths: u32, seed: u64) -> PixelCovariance {
        self.trace_pixel_with_samples(pixel, paths, seed, None)
    }

    /// [`Tracer::trace_pixel`], also appending each path's film sample and radiance to `samples` when
    /// given (one [`FilmSample`] per path, in sample-index order; none if the pixel is outside the film).
    pub fn trace_pixel_with_samples(&self, pixel: [u32; 2], paths: u32, seed: u64, samples: Option<&mut Vec<FilmSample>>) -> PixelCovariance {
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut s) => {
                let (scratch, px) = &mut *s;
                self.trace_pixel_in(pixel, paths, seed, samples, scratch, px)
            }
            Err(_) => self.trace_pixel_in(pixel, paths, seed, samples, &mut PathScratch::default(), &mut PixelCandidates::default()),
        })
    }

    /// [`Tracer::trace_pixel_with_samples`] with the scratch of a path and of the pixel's candidates (every entry
    /// a path reads is written by it first, so the scratch is reused as left by the previous pixel).
    fn trace_pixel_in(
        &self,
        pixel: [u32; 2],
        paths: u32,
        seed: u64,
        mut samples: Option<&mut Vec<FilmSample>>,
        scratch: &mut PathScratch,
        px: &mut PixelCandidates,
    ) -> PixelCovariance {
        let scene = self.scene;
        let mut out = PixelCovariance { cov5: None, cov5_texture_free: None, weight: 0.0, paths, contributions: 0, sample_space: None };
        let Ok(probe) = crate::probe::probe_frame(scene, pixel) else { return out };
        let mut sampler = scene.sampler.clone();
        sampler.set_seed(seed);
        // Kept samples are the radiance pass's first indices: both passes must see the scene's sample count
        // (a stratified or low-discrepancy sequence depends on it), else later samples repeat these values.
        if samples.is_none() {
            sampler.set_sample_count(paths.max(1));
        }
        // Radiance samples must be the path tracer's: kept paths go on past the cap, without covariance work.
        let cap = self.opts.diffuse_vertices;
        let rate = self.opts.chains_per_path;
        let chains = if self.opts.all_contributions || !(rate > 0.0) { 0 } else { (rate * paths as f64).ceil().min(u32::MAX as f64) as u32 };
        px.clear();
        let mut acc = CovarianceAccumulator::new();
        let mut stats = RayStats::default();
        let mut total = 0.0;
        let s = &scene.sensor;
        for i in 0..paths {
            sampler.start_pixel_sample(pixel, i);
            scratch.rng = crate::samplers::hash::mix64(seed ^ crate::samplers::hash::pixel_key(seed, pixel) ^ ((i as u64) << 32));
            let (pos, u_lens, time) = if self.opts.jitter {
                let u = sampler.next_2d();
                let pos = vec2(pixel[0] as f32 + u.x, pixel[1] as f32 + u.y);
                let time = s.sample_time(sampler.next_1d());
                let u_lens = if s.needs_aperture_sample() { sampler.next_2d() } else { vec2(0.5, 0.5) };
                (pos, u_lens, time)
            } else {
                (vec2(pixel[0] as f32 + 0.5, pixel[1] as f32 + 0.5), vec2(0.5, 0.5), probe.t0 as f32)
            };
            let sray = s.sample_ray(pos, u_lens, time);
            let mut albedo = Color::WHITE;
            let keep = samples.is_some();
            let (l, radiance) =
                self.trace_path_capped(&sray, &mut sampler, &probe, &mut acc, scratch, &mut stats, cap, keep, (chains > 0).then_some(&mut *px), keep.then_some(&mut albedo));
            total += l;
            if let Some(out) = samples.as_deref_mut() {
                out.push(FilmSample { film: [pos.x, pos.y], lens: [u_lens.x, u_lens.y], time, radiance, albedo });
            }
        }
        if chains > 0 {
            self.carry_sampled(px, chains, seed, pixel, &probe, &mut acc);
        }
        out.cov5 = acc.mean(LocalFrame::from_z(probe.z)).map(|c| c.m);
        // Without the fork both sums are the same: the same mean.
        out.cov5_texture_free = if self.opts.texture_free { acc.mean_texture_free(LocalFrame::from_z(probe.z)).map(|c| c.m) } else { out.cov5 };
        out.sample_space = out.cov5.and_then(|_| camera::sample_space_in(scene, &probe, pixel));
        out.weight = if paths > 0 { total / paths as f64 } else { 0.0 };
        out.contributions = acc.count() as u32;
        out
    }
}

/// `paths` covariance paths through `pixel`; see [`Tracer`]. Deterministic for a given seed and safe to
/// call from several threads (build one [`Tracer`] and call [`Tracer::trace_pixel`] to amortise the
/// emitter models over many pixels).
pub fn trace_pixel(scene: &Scene, occlusion: &dyn OcclusionField, pixel: [u32; 2], paths: u32, seed: u64, opts: &TracerOptions) -> PixelCovariance {
    Tracer::new(scene, occlusion, opts).trace_pixel(pixel, paths, seed)
}

/// The pixel's sample-space map (pixels x right / y down, lens in aperture radii, shutter intervals) to
/// the probe's coordinates; see [`camera::sample_space`].
pub fn sample_space_of(scene: &Scene, pixel: [u32; 2]) -> Option<SampleSpace> {
    camera::sample_space(scene, pixel)
}

/// Image-space 2×2 covariance (cycles² per pixel², x right, y down the image) of a pixel's cov5 after
/// integrating lens and shutter (eq. 5.3), through SampleSpace for the scene's sensor (thin lens or pinhole).
/// Zero if the pixel is outside the film.
pub fn image_covariance_of(scene: &Scene, pixel: [u32; 2], cov5: &Mat5) -> Mat2 {
    match sample_space_of(scene, pixel) {
        Some(ss) => image_covariance_in(&ss, cov5),
        None => [[0.0; 2]; 2],
    }
}

/// [`image_covariance_of`] for the pixel's sample space `ss` (e.g. [`PixelCovariance::sample_space`]).
pub fn image_covariance_in(ss: &SampleSpace, cov5: &Mat5) -> Mat2 {
    let c = Covariance { m: *cov5, frame: LocalFrame::from_z([0.0, 0.0, 1.0]) };
    image_space::image_covariance(&ss.to_samples(&c))
}
