//! Integrators. Sampling integrators estimate radiance along one camera ray at a time and
//! share the block-parallel render loop of `render.rs`; others (light tracing, photon
//! methods) implement `Integrator::render` themselves.
pub mod aov;
pub mod covariance_adaptive;
pub mod direct;
pub mod path;
pub mod ptracer;
pub mod wavefront;

use crate::error::Result;
use crate::film::Image;
use crate::math::Color;
use crate::samplers::Sampler;
use crate::scene::Scene;
use crate::sensors::SensorRay;

/// Counters a worker thread keeps while rendering (merged per block).
#[derive(Clone, Copy, Debug, Default)]
pub struct RayStats {
    pub rays: u64,
}

/// Options that the caller (CLI, Python) chooses, as opposed to the scene file.
#[derive(Clone, Debug, Default)]
pub struct RenderOptions {
    /// Samples per pixel; overrides the scene's sampler. With `time_budget`, an upper bound.
    pub spp: Option<u32>,
    /// Wall-clock budget in seconds: render progressively in passes until spent.
    pub time_budget: Option<f64>,
    /// Worker threads (0: all cores).
    pub threads: usize,
    pub seed: u64,
}

/// Observes progress; the library never prints.
pub trait Progress: Sync {
    /// Work units are samples (pixel samples for sampling integrators).
    fn start(&self, total_samples: Option<u64>);
    fn advance(&self, samples: u64);
    fn finish(&self);
}

/// A progress observer that ignores everything.
pub struct NoProgress;
impl Progress for NoProgress {
    fn start(&self, _: Option<u64>) {}
    fn advance(&self, _: u64) {}
    fn finish(&self) {}
}

#[derive(Clone, Debug)]
pub struct RenderResult {
    pub image: Image,
    /// Samples per pixel reached; for integrators with per-pixel counts (`covariance_adaptive`) the
    /// mean rounded to an integer (the exact mean is [`RenderResult::spp_mean`]).
    pub spp: u32,
    pub seconds: f64,
    pub rays: u64,
    pub samples: u64,
    /// Samples rejected for NaN / Inf values (never written to the film).
    pub rejected: u64,
    /// Named phases and their wall seconds, for integrators with several (e.g. `covariance_adaptive`:
    /// grid, covariance buffer, sampling, reconstruction); empty otherwise.
    pub phases: Vec<(&'static str, f64)>,
}

impl RenderResult {
    /// Mean samples per pixel (`spp` is that mean rounded for integrators with per-pixel counts).
    pub fn spp_mean(&self) -> f64 {
        self.samples as f64 / (self.image.width as f64 * self.image.height as f64).max(1.0)
    }
}

pub trait Integrator: Send + Sync + std::fmt::Debug {
    fn render(&self, scene: &Scene, opts: &RenderOptions, progress: &dyn Progress) -> Result<RenderResult>;
    /// The per-ray radiance estimator, for integrators that have one (used by the light-field probe).
    fn sampling(&self) -> Option<&dyn SamplingIntegrator> {
        None
    }
}

/// Radiance along one camera ray; `aovs` has one slot per name of `aov_names`.
pub trait SamplingIntegrator: Send + Sync + std::fmt::Debug {
    fn aov_names(&self) -> Vec<String> {
        Vec::new()
    }
    fn li(&self, scene: &Scene, ray: &SensorRay, sampler: &mut Sampler, stats: &mut RayStats, aovs: &mut [f32]) -> Color;
    /// [`Self::li`] and the albedo its sample is demodulated by ([`demodulation_albedo`] at the camera ray's
    /// first hit; `covariance_adaptive`'s `demodulate`). This default traces the camera ray once more.
    fn li_albedo(&self, scene: &Scene, ray: &SensorRay, sampler: &mut Sampler, stats: &mut RayStats, aovs: &mut [f32]) -> (Color, Color) {
        let l = self.li(scene, ray, sampler, stats, aovs);
        let a = scene.intersect(&ray.ray, ray.t_min, stats).map_or(Color::WHITE, |si| demodulation_albedo(scene, &si));
        (l, a)
    }
    /// The `path` integrator's parameters, if this is one (for its batched form, `wavefront`).
    fn as_path(&self) -> Option<&path::Path> {
        None
    }
}

/// The albedo a radiance sample whose camera ray first hits `si` is divided by to separate the texture from the
/// lighting (as denoisers' albedo AOV, the `aov` integrator's `albedo`): the BSDF's albedo per channel, 1 where it
/// is not positive and finite, at an emitter and without a BSDF (those samples are not demodulated).
pub fn demodulation_albedo(scene: &Scene, si: &crate::geometry::SurfaceInteraction) -> Color {
    if scene.emitter_of(si).is_some() {
        return Color::WHITE;
    }
    match scene.bsdf(si) {
        Some(b) => {
            let a = b.albedo(si).to_array().map(|x| if x > 1e-4 && x.is_finite() { x } else { 1.0 });
            crate::math::color::rgb(a[0], a[1], a[2])
        }
        None => Color::WHITE,
    }
}

/// A sampling integrator rendered with the shared loop.
#[derive(Debug)]
pub struct Sampling(pub Box<dyn SamplingIntegrator>);

impl Integrator for Sampling {
    fn render(&self, scene: &Scene, opts: &RenderOptions, progress: &dyn Progress) -> Result<RenderResult> {
        crate::render::render_sampling(scene, &*self.0, opts, progress)
    }
    fn sampling(&self) -> Option<&dyn SamplingIntegrator> {
        Some(&*self.0)
    }
}

/// Integrator plugin types, for messages.
pub const SUPPORTED: &[&str] = &["path", "direct", "aov", "moment", "ptracer", "covariance_adaptive"];
