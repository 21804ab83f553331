//! `covariance_adaptive` (thesis §5.1): image-space adaptive sampling and anisotropic reconstruction
//! driven by the covariance buffer. Steps (5.1.1): trace the covariance buffer (`frequency::buffer`);
//! per pixel, the sample density of eq. 5.6 from the 5D covariance in the camera's sample space (pixel,
//! lens radius, shutter: TRAP 5) and the filter of eqs. 5.7–5.8 from the 2D image-space covariance;
//! radiance samples over pixel, lens and time with the nested integrator (`sampling`); the gather
//! (`gather`). Progressive under `--time` (see `sampling`).
//!
//! Beyond the thesis (each documented where it lives): eq. 5.6 is counted over the lens's area
//! ([`per_unit_domain`]); the gather stays inside regions of continuous visible surface found from the
//! primary hits (`regions`: the camera segment's occlusion, known exactly); and each pixel's filter is
//! checked against the pixel's own samples and narrowed where they disagree (`gather`), so that where
//! the analysis under-estimates the frequency more samples make the estimate converge.
//!
//! Parameters: `covariance_paths` (10), `k` (the spread of eq. 5.6 per dimension, 2), `min_spp` (16, at most
//! `max_spp`: the variance-driven passes trust a pixel's variance only from that many samples), `max_spp` (cap of the predicted count, 100 as the thesis's snooker scene;
//! `--spp` overrides it; variance-driven passes under `--time` go beyond), `grid` (`cone`, `normal` or `none`; default
//! `cone`), `grid_resolution` (voxels on the longest axis, 64), `max_filter_radius` (pixels, 8),
//! `reuse_covariance_paths` (false; see [`CovarianceAdaptive::same_paths`]: cheaper but biased),
//! `diagnostic_aovs` (false; see [`DIAGNOSTIC_AOV_NAMES`]), `split_edges` (false; see [`CovarianceAdaptive::split_edges`]), `gather_isolated` (false; see [`CovarianceAdaptive::gather_isolated`]), `texture_footprint` (false; see
//! [`CovarianceAdaptive::texture_footprint`]), `gather_fit` (`constant` or `linear`; see [`CovarianceAdaptive::gather_fit`]), `level_cost` (`rare`, `pixel`, `pooled`, `pooled_floor` or `pooled_rare`; see [`CovarianceAdaptive::level_cost`]), `across` (`off`, `lattice` or `turned`; see [`CovarianceAdaptive::across`]), `demodulate` (see [`CovarianceAdaptive::demodulate`]), `albedo_variance` and `predict_factors` (true), `narrowing_marginal` (false), `narrowed_error` (1; see [`CovarianceAdaptive::narrowed_error`]; see [`CovarianceAdaptive::albedo_variance`], [`CovarianceAdaptive::predict_factors`]), `connect_at_cap` (false), `share_camera_march` (false), `fuse_operators` (true) and `diffuse_vertices` (2; see [`CovarianceAdaptive::connect_at_cap`]), `gather_every` (10; see [`CovarianceAdaptive::gather_every`]), `spp_map` (none; see [`CovarianceAdaptive::spp_map`]), `factor_exponent` (unset; see [`CovarianceAdaptive::factor_exponent`]), and a nested `<integrator>` for the radiance
//! samples (default `path`). AOV channels: `spp` (samples taken), `density` (predicted by eq. 5.6),
//! `filter.xx`, `filter.xy`, `filter.yy` (the filter's spectrum covariance, cycles² per pixel², x right,
//! y down), with `demodulate` (see [`CovarianceAdaptive::demodulate`]) `filter_demod.*` the texture-free filter's.
pub mod allocation;

/// Default `min_spp`. It was raised from 1 to 16 in session 6 because a pixel lit only by rare paths
/// often had all its first samples zero and its variance taken as 0 (helicopter: 17–24 pixels left black,
/// 60 % of the relMSE); the allocation's pooled estimates (`sampling::allocation_estimates`) now sample such
/// pixels on from 2 first samples. 16 stays: helicopter at `--time 8` (6 seeds, load 6) had 0.30× path's
/// relMSE at equal spp with 16 and 0.42× with 4 (the first variance estimate is pooled over 25 × 16 samples).
pub const DEFAULT_MIN_SPP: u32 = 16;
pub mod gather;
pub mod pictures;
pub mod regions;
pub mod sampling;

use crate::error::{Error, Result};
use crate::frequency::buffer::{trace_scene, CovarianceBuffer, SceneBufferOptions};
use crate::frequency::grid::{build_occlusion_grid, GridKind, NoOcclusion, OcclusionField};
use crate::frequency::image_space::{sampling_rate, GaussianFilter};
use crate::frequency::tracing::{sample_space_of, TracerOptions};
use crate::frequency::linalg::Mat5;
use crate::frequency::{Covariance, LocalFrame};
use crate::integrators::{Integrator, NoProgress, Progress, RenderOptions, RenderResult, SamplingIntegrator};
use crate::scene::props::Node;
use crate::scene::Scene;
use gather::FILTER_REACH;
use crate::frequency::buffer::trace_scene_with_samples;
use crate::math::Color;
use sampling::{reconstruct_image_demodulated, sample_radiance, AdaptiveSettings, InitialSamples, PixelPlan, SampleOptions};
use rayon::prelude::*;
use std::time::Instant;

#[derive(Debug)]
pub struct CovarianceAdaptive {
    pub inner: Box<dyn SamplingIntegrator>,
    pub covariance_paths: u32,
    pub k: f64,
    pub min_spp: u32,
    pub max_spp: u32,
    pub grid: Option<GridKind>,
    pub grid_resolution: u32,
    pub max_filter_radius: f64,
    /// Path depth of the covariance paths (the nested integrator's when it is a `path`).
    pub max_depth: u32,
    /// `(rr_depth, hide_emitters)` of the nested `path` when its `max_depth` is the covariance paths'
    /// (1–64): each covariance path is then one of its radiance samples (the first `covariance_paths`
    /// sample indices of its pixel) and is kept, so the covariance pass costs only what it adds. Only with
    /// `reuse_covariance_paths`: the pixel's sample count is planned from those same paths, so the kept
    /// samples bias its mean (a pixel whose paths all missed the light keeps its zeros at `min_spp`) and the
    /// render does not converge as `max_spp` grows. Off by default.
    pub same_paths: Option<(u32, bool)>,
    /// Also write [`DIAGNOSTIC_AOV_NAMES`] (a diagnostic for error analysis, `bench/equal_time/decompose.py`).
    pub diagnostic_aovs: bool,
    /// Estimate the pixels a still edge crosses by class (`regions::EdgeClasses`, `gather::reconstruct_with_edges`)
    /// instead of by their own mean. Off by default: at equal samples (32 spp) it lowers the error (helicopter
    /// 2.98e-3 → 2.46e-3, snooker 6.87e-3 → 6.72e-3), at equal time it does not (helicopter neutral, snooker worse:
    /// with hundreds of samples an edge pixel's own mean beats the split's bias, and the allocation moves samples
    /// away from split pixels); `bench/equal_time/decompose/README.md`, "Session 8".
    pub split_edges: bool,
    /// Gather the isolated pixels (a still edge crosses them) over every region's pixels instead of taking their own
    /// mean, the consistency check choosing the level (pooled over the isolated pixels around: `regions::gathers_across`,
    /// `gather::consistency_levels`). Off by default; `bench/regions/README.md`, "Session 15 (edge15)".
    pub gather_isolated: bool,
    /// `TracerOptions::texture_footprint` for the covariance buffer. Off by default although the footprint's
    /// spectrum is the more accurate one (wall 13× → 2.75× the image): the gather's filters and level choice
    /// were calibrated against the tile spectrum, and with it on the helicopter's background takes bias
    /// (`--time 8`, 4 seeds: relMSE 3.15e-4 vs 2.40e-4 off, background bias² 1.0e-4 vs 3.4e-5).
    pub texture_footprint: bool,
    /// The gather's local model (`gather::GatherFit`): `constant` (eq. 5.8) or `linear` (a plane over the same
    /// weights). Default `gather::DEFAULT_FIT`.
    pub gather_fit: gather::GatherFit,
    /// Where the gather's level check takes its variances from (`gather::LevelCost`): `pixel`, `pooled` (a
    /// step's cost averaged over the gain's 5×5 window), `pooled_floor` (also the own variance floored by the window's mean),
    /// `rare` (the default) / `pooled_rare` (`pixel` / `pooled` with the variance of a pixel that saw no lit sample bounded:
    /// `gather::RARE_LIT`; bit-equal to them wherever a pixel has a non-zero sample).
    /// bench/regions/README.md, "Session 16 (level16)", "Session 17 (level17)".
    pub level_cost: gather::LevelCost,
    /// The level check's candidate filters (`gather::Across`): `off` (the default: isotropic halving), `lattice` (also
    /// the step across the pixel's edge, weighed against the isotropic one) or `turned` (a control: n turned 90°).
    /// bench/regions/README.md, "Session 18 (narrow18)".
    pub across: gather::Across,
    /// Reconstruct the radiance divided by the albedo at the camera vertex with a filter from the covariance
    /// without that vertex's texture (`TracerOptions::texture_free`), times the pixel's albedo
    /// (`sampling::reconstruct_image_demodulated`): the texture is not blurred, the lighting's noise is
    /// averaged over its own, wider footprint. Sampling density (eq. 5.6) stays on the full covariance.
    /// Default [`DEFAULT_DEMODULATE`].
    pub demodulate: bool,
    /// With `demodulate`, the variance-driven passes count the variance of each pixel's own mean albedo, which the gather
    /// does not reduce (`sampling::predicted_variances`): measured / predicted variance on the helicopter's out-of-focus
    /// wall 4.7 → 1.0. On by default since session 14, with `predict_factors` (alone it was neutral: the stale steering
    /// factor under-stated the rotor's, body's and shadow's variance as much; `bench/equal_time/README.md`, "Session 13 (alloc13)").
    pub albedo_variance: bool,
    /// The variance-driven passes predict each pixel's gather factor ρ at the counts the render ends with, from the last
    /// two steering gathers (ρ ∝ k^b, `sampling::factor_exponents`), instead of using the last one's (stale: taken at
    /// fewer samples, and the levels narrow as samples grow). `narrowing_marginal`: also weigh a narrowing pixel by
    /// its marginal value (1 − b). `predict_factors` on by default (idle, 3 seeds, with `albedo_variance`: helicopter
    /// relMSE −7.7 %, better on 3 of 3; snooker +1 %, within its spread), `narrowing_marginal` off (idle: +2.9 %, worse on 3 of 3;
    /// `bench/equal_time/README.md`, "Session 14 (alloc14)" and "(lead)").
    pub predict_factors: bool,
    pub narrowing_marginal: bool,
    /// `TracerOptions::connect_at_cap` and `diffuse_vertices` (0: full paths) for the covariance buffer, defaults false
    /// and 2 (the tracer's). With true and 1 the covariance paths end at their first diffuse vertex, lit by its emitter
    /// connection (tracing −21 % helicopter, −16 % snooker; equal samples unchanged), but at equal time, idle, the
    /// helicopter was +1.9 % over 6 seeds and run.py's helicopter 3.90× / 3.73× against 4.36× (snooker −8 %, 3 of 3), so
    /// not the default (`bench/equal_time/README.md`, "Session 15 (lead)").
    pub connect_at_cap: bool,
    pub diffuse_vertices: u32,
    /// `TracerOptions::share_camera_march` for the covariance buffer (default false; bench/covariance/README.md, session 16).
    pub share_camera_march: bool,
    /// `TracerOptions::fuse_operators` for the covariance buffer (default true; bench/covariance/README.md, session 18).
    pub fuse_operators: bool,
    /// The variance-driven passes re-take their steering gather once the sampling since the last one took this many
    /// times its cost (`sampling::GATHER_EVERY`, 10, the default: the gathers take ~2 s of the helicopter's 32 s); larger
    /// values give the samples more of the budget and steer with older factors. Idle A/B pending
    /// (`bench/equal_time/README.md`, "Session 16 (rate16)").
    pub gather_every: f64,
    /// With `predict_factors`, the exponent b of ρ ∝ k^b for every pixel, from the last steering gather alone
    /// (`sampling::exponents_of`); unset (the default): the slope between the last two gathers.
    pub factor_exponent: Option<f64>,
    /// The variance-driven passes weigh each pixel the steering gather narrowed by this factor (`sampling::narrowed_weight`;
    /// 1, the default: not at all): where the consistency check narrows, the measured variance + bias² across renders is
    /// 1.5–2.2× the model's variance relative to the pixels that keep the analysis's filter (the level choice's
    /// randomness and a bias that falls with the samples). Off: loaded A/B (3 seeds) helicopter −1 % at 2 and 3 (neutral,
    /// as the maps predict: a few per cent at most), snooker −16 % / +1 % (noise); idle A/B pending
    /// (`bench/equal_time/README.md`, "Session 15 (alloc15)").
    pub narrowed_error: f64,
    /// `spp_map` (a file name; none by default): every pixel takes exactly the count of the map's `spp` or only channel
    /// (`allocation::FixedCounts`; the film's or the crop window's size), in one pass of the same sample indices as the
    /// adaptive's passes, then the usual final reconstruction; no variance-driven pass. An oracle for the allocation rule
    /// (`bench/equal_time/decompose/oracle.py`). Not with `--time`, `--spp` or `reuse_covariance_paths`.
    pub spp_map: Option<allocation::FixedCounts>,
}

/// `demodulate` unless set.
pub const DEFAULT_DEMODULATE: bool = true;

/// Names of the AOV channels, in order.
pub const AOV_NAMES: [&str; 5] = ["spp", "density", "filter.xx", "filter.xy", "filter.yy"];
/// With `demodulate`, after [`AOV_NAMES`]: the texture-free filter's spectrum covariance (as `filter.*`).
pub const DEMOD_AOV_NAMES: [&str; 3] = ["filter_demod.xx", "filter_demod.xy", "filter_demod.yy"];
/// With `diagnostic_aovs`, after [`AOV_NAMES`]: `box.R/G/B`, the same samples reconstructed with the box
/// filter of their own pixel (the mean of the pixel's samples: what the gather adds or removes is the
/// difference), and `level`, the level the consistency check accepted (0: the analysis's filter, 1–2:
/// narrowed, 3: the pixel's own mean, fractions between; see `gather::reconstruct_with_variance`), and `seconds`, the thread
/// (CPU) seconds spent taking the pixel's radiance samples (its share of the sampling time), and `region`, the
/// pixel's region label (see `regions::primary_regions`: the gather never mixes two labels), and `classes`, the
/// number of classes a split pixel's coverage rays saw (`regions::EdgeClasses`; 1 in pixels not split), and
/// `predicted.gathered` and `predicted.albedo`, the two parts of the relative variance of the pixel's value the
/// variance-driven passes minimise at the end (`sampling::predicted_variances`), and `predicted.factor`, the gather's
/// factor ρ they use (the last steering gather's, or with `predict_factors` the one predicted at the final counts; without a variance-driven pass, e.g. under `--spp`, a gather of the
/// final samples, without the edge split), and `predicted.final_factor`, the factor of a gather of the final samples (the
/// steering one is older: the levels narrow as the samples grow).
pub const DIAGNOSTIC_AOV_NAMES: [&str; 11] = ["box.R", "box.G", "box.B", "level", "seconds", "region", "classes", "predicted.gathered", "predicted.albedo", "predicted.factor", "predicted.final_factor"];

/// Reads the parameters (the nested integrator comes from the scene builder).
pub fn load(node: &Node, inner: Box<dyn SamplingIntegrator>, max_depth: u32, same_paths: Option<(u32, bool)>) -> Result<CovarianceAdaptive> {
    let int = |name: &str, default: i64, lo: i64, hi: i64| -> Result<u32> {
        let v = node.integer(name, default)?;
        if v < lo || v > hi {
            return Err(Error::at(&node.loc, format!("covariance_adaptive: {} must be in [{}, {}], got {}", name, lo, hi, v)));
        }
        Ok(v as u32)
    };
    let covariance_paths = int("covariance_paths", 10, 1, 1 << 16)?;
    let max_spp = int("max_spp", 100, 1, 1 << 20)?;
    let min_spp = int("min_spp", DEFAULT_MIN_SPP.min(max_spp) as i64, 0, 1 << 20)?;
    if min_spp > max_spp {
        return Err(Error::at(&node.loc, format!("covariance_adaptive: min_spp {} exceeds max_spp {}", min_spp, max_spp)));
    }
    let grid_resolution = int("grid_resolution", 64, 1, crate::frequency::grid::MAX_RESOLUTION as i64)?;
    let k = node.float("k", crate::frequency::image_space::DEFAULT_SPREAD)?;
    if !(k > 0.0 && k.is_finite()) {
        return Err(Error::at(&node.loc, format!("covariance_adaptive: k must be positive, got {}", k)));
    }
    let max_filter_radius = node.float("max_filter_radius", 8.0)?;
    if !(max_filter_radius >= 0.5 && max_filter_radius <= 256.0) {
        return Err(Error::at(&node.loc, format!("covariance_adaptive: max_filter_radius must be in [0.5, 256] pixels, got {}", max_filter_radius)));
    }
    let grid = match node.string("grid", "cone")?.as_str() {
        "none" => None,
        s => Some(GridKind::parse(s).map_err(|e| Error::at(&node.loc, format!("covariance_adaptive: grid: {} (or 'none')", e.msg)))?),
    };
    let same_paths = if node.boolean("reuse_covariance_paths", false)? { same_paths } else { None };
    let diagnostic_aovs = node.boolean("diagnostic_aovs", false)?;
    let split_edges = node.boolean("split_edges", false)?;
    let gather_isolated = node.boolean("gather_isolated", false)?;
    let texture_footprint = node.boolean("texture_footprint", false)?;
    let demodulate = node.boolean("demodulate", DEFAULT_DEMODULATE)?;
    let albedo_variance = node.boolean("albedo_variance", true)?;
    let predict_factors = node.boolean("predict_factors", true)?;
    let narrowing_marginal = node.boolean("narrowing_marginal", false)?;
    let connect_at_cap = node.boolean("connect_at_cap", false)?;
    let share_camera_march = node.boolean("share_camera_march", false)?;
    let fuse_operators = node.boolean("fuse_operators", true)?;
    let diffuse_vertices = int("diffuse_vertices", crate::frequency::tracing::DEFAULT_DIFFUSE_VERTICES as i64, 0, 64)?;
    let narrowed_error = node.float("narrowed_error", 1.0)?;
    let gather_every = node.float("gather_every", sampling::GATHER_EVERY)?;
    if !(1.0..=1000.0).contains(&gather_every) {
        return Err(Error::at(&node.loc, format!("covariance_adaptive: gather_every must be in [1, 1000], got {}", gather_every)));
    }
    let factor_exponent = node.float("factor_exponent", f64::NAN)?;
    if !(factor_exponent.is_nan() || (sampling::MIN_FACTOR_EXPONENT..=sampling::MAX_FACTOR_EXPONENT).contains(&factor_exponent)) {
        return Err(Error::at(&node.loc, format!("covariance_adaptive: factor_exponent must be in [{}, {}], got {}", sampling::MIN_FACTOR_EXPONENT, sampling::MAX_FACTOR_EXPONENT, factor_exponent)));
    }
    let factor_exponent = Some(factor_exponent).filter(|b| !b.is_nan());
    if !(1.0..=100.0).contains(&narrowed_error) {
        return Err(Error::at(&node.loc, format!("covariance_adaptive: narrowed_error must be in [1, 100], got {}", narrowed_error)));
    }
    if narrowing_marginal && !predict_factors {
        return Err(Error::at(&node.loc, "covariance_adaptive: narrowing_marginal needs predict_factors".to_string()));
    }
    let gather_fit = match node.string("gather_fit", "")?.as_str() {
        "" => gather::DEFAULT_FIT,
        s => gather::GatherFit::parse(s).ok_or_else(|| Error::at(&node.loc, format!("covariance_adaptive: gather_fit must be 'constant' or 'linear', got '{}'", s)))?,
    };
    let level_cost = match node.string("level_cost", "")?.as_str() {
        "" => gather::LevelCost::Rare,
        s => gather::LevelCost::parse(s).ok_or_else(|| Error::at(&node.loc, format!("covariance_adaptive: level_cost must be 'pixel', 'pooled', 'pooled_floor', 'rare' or 'pooled_rare', got '{}'", s)))?,
    };
    let across = match node.string("across", "")?.as_str() {
        "" => gather::Across::Off,
        s => gather::Across::parse(s).ok_or_else(|| Error::at(&node.loc, format!("covariance_adaptive: across must be 'off', 'lattice' or 'turned', got '{}'", s)))?,
    };
    let spp_map = match node.string("spp_map", "")?.as_str() {
        "" => None,
        name => Some(allocation::FixedCounts::read(&node.resolve_path(name, "spp_map")?).map_err(|e| Error::at(&node.loc, format!("covariance_adaptive: {}", e)))?),
    };
    if spp_map.is_some() && same_paths.is_some() {
        return Err(Error::at(&node.loc, "covariance_adaptive: spp_map cannot be combined with reuse_covariance_paths".to_string()));
    }
    node.check_all_used(&[
        "covariance_paths",
        "k",
        "min_spp",
        "max_spp",
        "grid",
        "grid_resolution",
        "max_filter_radius",
        "reuse_covariance_paths",
        "diagnostic_aovs",
        "split_edges",
        "gather_isolated",
        "texture_footprint",
        "gather_fit",
        "level_cost",
        "across",
        "demodulate",
        "albedo_variance",
        "predict_factors",
        "narrowing_marginal",
        "connect_at_cap",
        "share_camera_march",
        "fuse_operators",
        "diffuse_vertices",
        "narrowed_error",
        "gather_every",
        "spp_map",
        "factor_exponent",
    ])?;
    Ok(CovarianceAdaptive { inner, covariance_paths, k, min_spp, max_spp, grid, grid_resolution, max_filter_radius, max_depth, same_paths, diagnostic_aovs, split_edges, gather_isolated, texture_footprint, gather_fit, level_cost, across, demodulate, albedo_variance, predict_factors, narrowing_marginal, narrowed_error, connect_at_cap, diffuse_vertices, share_camera_march, fuse_operators, gather_every, spp_map, factor_exponent })
}

impl CovarianceAdaptive {
    /// The covariance buffer of `scene` with this integrator's settings.
    pub fn covariance_buffer(&self, scene: &Scene, opts: &RenderOptions, progress: &dyn Progress) -> Result<CovarianceBuffer> {
        Ok(self.timed_covariance_buffer(scene, opts, progress)?.0)
    }

    /// [`Self::covariance_buffer`] and the seconds spent building the occlusion grid and tracing.
    pub fn timed_covariance_buffer(&self, scene: &Scene, opts: &RenderOptions, progress: &dyn Progress) -> Result<(CovarianceBuffer, f64, f64)> {
        let (buffer, _, g, t) = self.timed_covariance_buffer_and_samples(scene, opts, progress, false)?;
        Ok((buffer, g, t))
    }

    /// [`Self::timed_covariance_buffer`] and, with `keep` and [`Self::same_paths`], the covariance paths as
    /// radiance samples per crop pixel (crop-window positions; non-finite estimates dropped) with the
    /// number of sample indices they used per pixel.
    pub fn timed_covariance_buffer_and_samples(
        &self,
        scene: &Scene,
        opts: &RenderOptions,
        progress: &dyn Progress,
        keep: bool,
    ) -> Result<(CovarianceBuffer, Option<InitialSamples>, f64, f64)> {
        let seed = opts.seed;
        let t0 = Instant::now();
        let grid = match self.grid {
            Some(kind) => Some(build_occlusion_grid(scene, kind, self.grid_resolution, seed)?),
            None => None,
        };
        let grid_seconds = t0.elapsed().as_secs_f64();
        let occlusion: &dyn OcclusionField = match &grid {
            Some(g) => g,
            None => &NoOcclusion,
        };
        let mut tracer =
            TracerOptions { max_depth: self.max_depth, texture_footprint: self.texture_footprint, texture_free: self.demodulate, connect_at_cap: self.connect_at_cap, diffuse_vertices: self.diffuse_vertices, share_camera_march: self.share_camera_march, fuse_operators: self.fuse_operators, ..TracerOptions::default() };
        let same = self.same_paths.filter(|_| keep);
        if let Some((rr_depth, hide_emitters)) = same {
            tracer.rr_depth = rr_depth;
            tracer.hide_emitters = hide_emitters;
        }
        let bopts = SceneBufferOptions { paths: self.covariance_paths, seed, threads: opts.threads, tracer };
        let t1 = Instant::now();
        if same.is_none() {
            let buffer = trace_scene(scene, occlusion, &bopts, progress)?;
            return Ok((buffer, None, grid_seconds, t1.elapsed().as_secs_f64()));
        }
        let (buffer, kept) = trace_scene_with_samples(scene, occlusion, &bopts, progress)?;
        let off = [scene.film.crop_offset[0] as f32, scene.film.crop_offset[1] as f32];
        let mut rejected = 0u64;
        let mut used = Vec::with_capacity(kept.len());
        let mut albedo = Vec::with_capacity(kept.len());
        let mut albedo2 = Vec::with_capacity(kept.len());
        let pixels = kept
            .into_iter()
            .map(|v| {
                let n = v.len();
                // A pixel the tracer could not start from used no sample index.
                used.push(if n == 0 { 0 } else { self.covariance_paths });
                let finite: Vec<_> = v.into_iter().filter(|s| s.radiance.is_finite()).collect();
                let sums = |f: fn(f64) -> f64| finite.iter().fold([0.0f64; 3], |a, s| std::array::from_fn(|c| a[c] + f(s.albedo.to_array()[c] as f64)));
                albedo.push(sums(|x| x));
                albedo2.push(sums(|x| x * x));
                let out: Vec<([f32; 2], Color)> = finite.into_iter().map(|s| ([s.film[0] - off[0], s.film[1] - off[1]], s.radiance)).collect();
                rejected += (n - out.len()) as u64;
                out
            })
            .collect();
        let initial = InitialSamples { used, pixels, rejected, albedo, albedo2 };
        Ok((buffer, Some(initial), grid_seconds, t1.elapsed().as_secs_f64()))
    }

    /// For `demodulate`: per pixel the texture-free filter (eqs. 5.7–5.8 of `CovarianceBuffer::cov2_texture_free`;
    /// the plan's filter outside the demodulated regions) and whether it is demodulated
    /// (`sampling::demodulated_regions` of the pixels whose texture-free covariance differs from the full one).
    pub fn demodulation(&self, buffer: &CovarianceBuffer, plans: &[PixelPlan]) -> sampling::Demodulation {
        let max_std = self.max_filter_radius / FILTER_REACH;
        let textured: Vec<bool> = buffer.pixels.iter().map(|p| p.sum5_texture_free != p.sum5).collect();
        let regions: Vec<u32> = plans.iter().map(|p| p.region).collect();
        let mask = sampling::demodulated_regions(&textured, &regions);
        let w = buffer.width as usize;
        let filters = (0..plans.len())
            .map(|i| if mask[i] { GaussianFilter::new(&buffer.cov2_texture_free((i % w) as u32, (i / w) as u32), max_std) } else { plans[i].filter })
            .collect();
        sampling::Demodulation { filters, mask }
    }

    /// Per-pixel density (eq. 5.6) and filter (eqs. 5.7–5.8) from the covariance buffer.
    pub fn plans(&self, scene: &Scene, buffer: &CovarianceBuffer) -> Vec<PixelPlan> {
        self.plans_and_edges(scene, buffer).0
    }

    /// [`Self::plans`] and, with [`Self::split_edges`], the classes of the pixels a still edge crosses
    /// (`regions::primary_regions_and_edges`; else none).
    pub fn plans_and_edges(&self, scene: &Scene, buffer: &CovarianceBuffer) -> (Vec<PixelPlan>, regions::EdgeClasses) {
        let max_std = self.max_filter_radius / FILTER_REACH;
        let frame = LocalFrame::from_z([0.0, 0.0, 1.0]);
        let (regions, edges) = regions::regions_and_edges(scene, self.split_edges, self.gather_isolated);
        let regions = &regions;
        let plans = (0..buffer.height)
            .into_par_iter()
            .flat_map_iter(|y| {
                (0..buffer.width).map(move |x| {
                    let px = [buffer.offset[0] + x, buffer.offset[1] + y];
                    // The tracer's sample space where the buffer has it (no other probe frame for the pixel).
                    let at = buffer.at(x, y);
                    let density = match at.cov5().map(|m| (m, at.sample_space.or_else(|| sample_space_of(scene, px)))) {
                        Some((m, Some(ss))) => sampling_rate(&per_unit_domain(ss.to_samples(&Covariance::from_matrix(m, frame))), self.k),
                        _ => self.min_spp as f64,
                    };
                    let region = regions[(y * buffer.width + x) as usize];
                    PixelPlan { density, filter: GaussianFilter::new(&buffer.cov2(x, y), max_std), region }
                })
            })
            .collect();
        (plans, edges)
    }
}

/// Eq. 5.6 gives a density per unit hypercube of the sample space, and "the total density of samples in
/// a pixel times the shutter speed times the lens size" is the count per pixel (TRAP 5). In
/// `SampleSpace` units the pixel and the shutter have size 1 but the lens is the unit disk, of area π:
/// lens coordinates scaled by √π (a lens of unit area) make the rate of `sampling_rate` the count over
/// the whole pixel × lens × shutter domain.
pub fn per_unit_domain(mut sigma_s: Mat5) -> Mat5 {
    let s = std::f64::consts::PI.sqrt();
    for i in 0..5 {
        for l in [2usize, 3] {
            sigma_s[i][l] *= s;
            sigma_s[l][i] *= s;
        }
    }
    sigma_s
}

impl Integrator for CovarianceAdaptive {
    fn render(&self, scene: &Scene, opts: &RenderOptions, progress: &dyn Progress) -> Result<RenderResult> {
        let start = Instant::now();
        if opts.spp == Some(0) {
            return Err(Error::new("spp must be at least 1"));
        }
        let fixed = match &self.spp_map {
            Some(_) if opts.time_budget.is_some() || opts.spp.is_some() => {
                return Err(Error::new("covariance_adaptive: spp_map fixes every pixel's count; render without --time and --spp"));
            }
            Some(m) => Some(m.for_crop([scene.film.width, scene.film.height], scene.film.crop_offset, scene.film.crop_size)?),
            None => None,
        };
        let (buffer, initial, grid_seconds, trace_seconds) = self.timed_covariance_buffer_and_samples(scene, opts, &NoProgress, true)?;
        // Fixed counts: whole densities, which `allocation::allocate` takes exactly when nothing clamps them.
        let settings = AdaptiveSettings {
            min_spp: if fixed.is_some() { 0 } else { self.min_spp.min(opts.spp.unwrap_or(u32::MAX)) },
            max_spp: if fixed.is_some() { u32::MAX } else { opts.spp.unwrap_or(self.max_spp) },
            max_filter_radius: self.max_filter_radius,
            fit: self.gather_fit,
            level_cost: self.level_cost,
            across: self.across,
        };
        let mut sampler = scene.sampler.clone();
        sampler.set_seed(scene.sampler.seed().wrapping_add(opts.seed));
        let (plans, free, plan_seconds, samples, (image, levels), sampling_seconds, reconstruction_seconds, classes, threads) = crate::render::with_threads(opts.threads, || {
            let t = Instant::now();
            let (plans, edges) = self.plans_and_edges(scene, &buffer);
            // No region to demodulate (no texture at the camera vertices): the plain reconstruction.
            let free = self.demodulate.then(|| self.demodulation(&buffer, &plans)).filter(|d| d.mask.contains(&true));
            let edges = Some(&edges).filter(|e| !e.is_empty());
            let plan_seconds = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let run = SampleOptions { progress, start, edges, demodulate: free.as_ref(), albedo_variance: self.albedo_variance, predict_factors: self.predict_factors, narrowing_marginal: self.narrowing_marginal, narrowed_error: self.narrowed_error, gather_every: self.gather_every, factor_exponent: self.factor_exponent, ..SampleOptions::new(settings, opts, &sampler) };
            let fixed_plans: Option<Vec<PixelPlan>> = fixed.as_ref().map(|c| plans.iter().zip(c).map(|(p, &n)| PixelPlan { density: n as f64, ..*p }).collect());
            let samples = sample_radiance(scene, &*self.inner, fixed_plans.as_deref().unwrap_or(&plans), &run, initial);
            let sampling_seconds = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let image = match &free {
                Some(dm) => reconstruct_image_demodulated(&samples, &plans, dm, &settings, edges),
                None => sampling::reconstruct_image_with_edges(&samples, &plans, &settings, edges),
            };
            let classes: Vec<f32> = (0..plans.len()).map(|i| edges.and_then(|e| e.edge(i)).map_or(1.0, |p| p.coverage.iter().filter(|&&k| k > 0).count() as f32)).collect();
            (plans, free, plan_seconds, samples, image, sampling_seconds, t.elapsed().as_secs_f64(), classes, rayon::current_num_threads())
        })?;
        let rounds = sampling::RoundTotals::of(&samples.rounds, threads);
        if std::env::var_os("COVTRACE_ROUNDS").is_some() {
            eprint!("{}", sampling::round_table(&samples.rounds, threads));
        }
        let diagnostic: &[&str] = if self.diagnostic_aovs { &DIAGNOSTIC_AOV_NAMES } else { &[] };
        let demod_names: &[&str] = if self.demodulate { &DEMOD_AOV_NAMES } else { &[] };
        let film = scene.film.fresh(AOV_NAMES.iter().chain(demod_names).chain(diagnostic).map(|s| s.to_string()).collect());
        let rgba: Vec<[f32; 4]> = image.iter().map(|c| [c.r, c.g, c.b, 1.0]).collect();
        let mut extra = vec![
            samples.spp.iter().map(|&n| n as f32).collect(),
            plans.iter().map(|p| p.density as f32).collect(),
            plans.iter().map(|p| p.filter.spectrum[0][0] as f32).collect(),
            plans.iter().map(|p| p.filter.spectrum[0][1] as f32).collect(),
            plans.iter().map(|p| p.filter.spectrum[1][1] as f32).collect(),
        ];
        if self.demodulate {
            for (a, b) in [(0, 0), (0, 1), (1, 1)] {
                extra.push(match &free {
                    Some(dm) => dm.filters.iter().map(|f| f.spectrum[a][b] as f32).collect(),
                    None => plans.iter().map(|p| p.filter.spectrum[a][b] as f32).collect(),
                });
            }
        }
        if self.diagnostic_aovs {
            let st = &samples.store;
            let own = |i: usize, c: usize| (st.sum[i][c] / (st.offsets[i + 1] - st.offsets[i]).max(1) as f64) as f32;
            for c in 0..3 {
                extra.push((0..levels.len()).map(|i| own(i, c)).collect());
            }
            extra.push(levels.iter().map(|&l| l as f32).collect());
            extra.push(samples.moments.iter().map(|m| m.seconds as f32).collect());
            extra.push(plans.iter().map(|p| p.region as f32).collect());
            extra.push(classes);
            let last = sampling::gather_factors(&samples.store, &samples.moments, &plans, &settings, None, free.as_ref().filter(|_| samples.demodulated));
            let rho = if samples.factors.is_empty() { last.clone() } else { samples.factors.clone() };
            let regions: Vec<u32> = plans.iter().map(|p| p.region).collect();
            let mask = free.as_ref().filter(|_| samples.demodulated).map(|d| &d.mask[..]);
            let p = sampling::predicted_variances(&samples.moments, samples.store.width, &regions, &rho, mask);
            extra.push(p.iter().map(|x| x.gathered as f32).collect());
            extra.push(p.iter().map(|x| x.albedo as f32).collect());
            extra.push(rho.iter().map(|&x| x as f32).collect());
            extra.push(last.iter().map(|&x| x as f32).collect());
        }
        let total: u64 = samples.spp.iter().map(|&n| n as u64).sum();
        let pixels = samples.spp.len().max(1) as u64;
        Ok(RenderResult {
            image: film.image_from(&rgba, &extra),
            spp: ((total + pixels / 2) / pixels) as u32,
            seconds: start.elapsed().as_secs_f64(),
            rays: samples.rays + buffer.stats.contributions,
            samples: total,
            rejected: samples.rejected,
            phases: vec![
                ("grid", grid_seconds),
                ("covariance", trace_seconds),
                ("plan", plan_seconds),
                ("sampling", sampling_seconds),
                ("reconstruction", reconstruction_seconds),
                // Parts of "sampling" (see `sampling::RoundTotals`).
                ("sampling.steer", rounds.steer),
                ("sampling.steer.factors", rounds.gather),
                ("sampling.merge", rounds.merge),
                ("sampling.idle", rounds.idle),
            ],
        })
    }
}
