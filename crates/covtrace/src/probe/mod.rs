//! The light-field probe (thesis §4.2.5): samples the 5D local light field around one pixel's central
//! camera ray with the scene's integrator (`lightfield`), measures the covariance of its amplitude
//! spectrum (`measure`) and draws spectrum slices with covariance ellipses (`picture`). The measured
//! covariance is the oracle against which predicted (traced) covariances are validated.
pub mod lightfield;
pub mod measure;
pub mod picture;

use crate::error::{Error, Result};
use crate::frequency::grid::{build_occlusion_grid, GridKind, NoOcclusion, OcclusionField};
use crate::frequency::linalg::Mat5;
use crate::frequency::tracing::{trace_pixel, TracerOptions};
use crate::scene::Scene;
pub use lightfield::{default_half_extent, probe_frame, trace_light_field, ProbeFrame};
pub use measure::{measure_light_field, measure_light_field_with_noise, Grid, Measurement};

/// Axis names of the probe's matrices, in order.
pub const AXES: [&str; 5] = ["x", "y", "theta", "phi", "t"];

/// What to probe and how finely.
#[derive(Clone, Debug)]
pub struct ProbeOptions {
    /// Full-film pixel coordinates (x right, y down).
    pub pixel: [u32; 2],
    /// Grid points per axis (x, y, θ, φ, t); 1 leaves an axis unsampled (reported as 0).
    pub grid: [usize; 5],
    /// Half extents of the grid; `None`: [`default_half_extent`] (grid step = one pixel footprint at the
    /// hit distance on x, y and the same footprint in angle, whole shutter in time).
    pub half_extent: Option<[f64; 5]>,
    /// Integrator estimates per grid point in each of the two independent runs.
    pub spp: u32,
    pub seed: u64,
    /// Covariance paths traced for the prediction (`frequency::tracing::trace_pixel` along the probe's
    /// exact central ray); 0: no prediction.
    pub paths: u32,
    /// Occlusion grid of the prediction (`frequency::grid::build_occlusion_grid`: kind and voxels along the
    /// scene's longest axis, seeded with `seed`); None: every traced segment unoccluded.
    pub occlusion: Option<(GridKind, u32)>,
}

impl Default for ProbeOptions {
    fn default() -> ProbeOptions {
        ProbeOptions { pixel: [0, 0], grid: [8; 5], half_extent: None, spp: 4, seed: 0, paths: 0, occlusion: None }
    }
}

#[derive(Clone, Debug)]
pub struct ProbeResult {
    pub frame: ProbeFrame,
    pub grid: Grid<5>,
    pub measurement: Measurement,
    /// Predicted covariance (covariance tracing, `ProbeOptions::paths` paths); `None` if not asked for or
    /// no traced path carried light.
    pub predicted: Option<Mat5>,
    /// Integrator estimates taken (grid points × spp).
    pub samples: u64,
    /// The sampled light field (grid order, last axis fastest).
    pub data: Vec<f64>,
}

/// Seed of the second, independent estimate of the light field.
pub fn second_seed(seed: u64) -> u64 {
    seed ^ 0x9e37_79b9_7f4a_7c15
}

/// Probes `scene` at `opts.pixel` with the scene's integrator: two estimates of `opts.spp` samples per grid
/// point (seeds `seed` and [`second_seed`]), their mean measured with their half difference as noise
/// estimate ([`measure_light_field_with_noise`]).
pub fn probe(scene: &Scene, opts: &ProbeOptions) -> Result<ProbeResult> {
    let integrator = scene.integrator.sampling().ok_or_else(|| {
        Error::new(format!("the probe needs a sampling integrator (one with per-ray radiance), not {:?}", scene.integrator))
    })?;
    if opts.grid.iter().any(|&n| n == 0 || n > 4096) || opts.grid.iter().product::<usize>() > 1 << 26 {
        return Err(Error::new(format!("grid {:?}: each axis needs 1 to 4096 points and at most 2^26 in all", opts.grid)));
    }
    if opts.spp == 0 {
        return Err(Error::new("spp must be at least 1"));
    }
    let frame = probe_frame(scene, opts.pixel)?;
    let half = opts.half_extent.unwrap_or_else(|| default_half_extent(&frame, opts.grid));
    if half.iter().any(|h| !(h.is_finite() && *h > 0.0)) {
        return Err(Error::new(format!("grid half extents must be positive and finite, got {:?}", half)));
    }
    let grid = Grid::new(opts.grid, half);
    // Two independently seeded estimates: their mean is the light field, their half difference an
    // independent realisation of its error (the noise estimate of the measurement; exactly 0 for a
    // deterministic integrand).
    let a = trace_light_field(scene, integrator, &frame, opts.pixel, &grid, opts.spp, opts.seed);
    let b = trace_light_field(scene, integrator, &frame, opts.pixel, &grid, opts.spp, second_seed(opts.seed));
    let data: Vec<f64> = a.iter().zip(&b).map(|(a, b)| 0.5 * (a + b)).collect();
    let noise: Vec<f64> = a.iter().zip(&b).map(|(a, b)| 0.5 * (a - b)).collect();
    let measurement = measure_light_field_with_noise(&grid, &data, Some(&noise));
    let predicted = if opts.paths > 0 {
        // One chain per path: the prediction is checked against the measured spectrum.
        let topts = TracerOptions { jitter: false, chains_per_path: 0.0, ..TracerOptions::default() };
        let grid = match opts.occlusion {
            Some((kind, res)) => Some(build_occlusion_grid(scene, kind, res, opts.seed)?),
            None => None,
        };
        let field: &dyn OcclusionField = match &grid {
            Some(g) => g,
            None => &NoOcclusion,
        };
        trace_pixel(scene, field, opts.pixel, opts.paths, opts.seed, &topts).cov5
    } else {
        None
    };
    Ok(ProbeResult { frame, grid, measurement, predicted, samples: 2 * grid.len() as u64 * opts.spp as u64, data })
}

impl ProbeResult {
    /// `{"axes": [...], "measured": 5x5, "predicted": 5x5 or null, "samples": N}` plus the grid, its half
    /// extents, the noise floor, the noise-induced standard deviations and the fraction of the spectrum
    /// near Nyquist.
    pub fn to_json(&self) -> serde_json::Value {
        let m = |a: &Mat5| a.iter().map(|r| r.to_vec()).collect::<Vec<_>>();
        serde_json::json!({
            "axes": AXES,
            "measured": m(&self.measurement.cov),
            "predicted": self.predicted.as_ref().map(m),
            "error": self.error(),
            "samples": self.samples,
            "grid": self.grid.n,
            "half_extent": self.grid.half,
            "noise_floor": self.measurement.noise_floor,
            "noise_sigma": m(&self.measurement.noise_sigma),
            "near_nyquist": self.measurement.near_nyquist,
        })
    }

    /// Whitened relative Frobenius error of the prediction against the measurement
    /// ([`measure::whitened_error`]), if there is a prediction.
    pub fn error(&self) -> Option<f64> {
        self.predicted.as_ref().map(|p| measure::whitened_error(&self.grid, &self.measurement.cov, p))
    }

    /// Human-readable report of the measured (and predicted) matrices.
    pub fn report(&self) -> String {
        let mut s = String::new();
        let f = &self.frame;
        s += &format!(
            "probe: hit distance {:.4}, pixel footprint {:.3e} x {:.3e}, grid {:?}, half extents {:?}, {} samples\n",
            f.hit_distance, f.pixel_footprint[0], f.pixel_footprint[1], self.grid.n, self.grid.half, self.samples
        );
        s += &format!(
            "noise floor {:.3e}, spectrum weight near Nyquist {:.2}%\n",
            self.measurement.noise_floor,
            100.0 * self.measurement.near_nyquist
        );
        let table = |name: &str, m: &Mat5| {
            let mut t = format!("{} (cycles² per unit², axes {}):\n", name, AXES.join(", "));
            for row in m {
                t += &row.iter().map(|v| format!("{:>12.4e}", v)).collect::<Vec<_>>().join(" ");
                t += "\n";
            }
            t
        };
        s += &table("measured", &self.measurement.cov);
        match &self.predicted {
            Some(p) => {
                s += &table("predicted", p);
                s += &format!(
                    "relative Frobenius error (whitened by the prediction's diagonal, docs/frequency-conventions.md): {:.4}\n",
                    self.error().unwrap_or(f64::NAN)
                );
            }
            None => s += "predicted: not available (no covariance paths traced, or none carried light)\n",
        }
        s
    }
}
