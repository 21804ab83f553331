//! The radiance pass of `covariance_adaptive` (thesis 5.1.1.3–5.1.1.4): samples distributed over pixel,
//! lens and shutter with per-pixel counts, stored with their film positions, then gathered with each
//! pixel's filter. Progressive under a time budget (the thesis's hard cap left noise where frequency is
//! high, §5.1.3): passes first fill the predicted counts, then add samples where the estimated variance
//! of the pixel mean is highest, until the budget ends.
use super::allocation::allocate;
use super::gather::{reconstruct_with_edges, Across, GatherFit, LevelCost, SampleStore};
use super::regions::EdgeClasses;
use crate::frequency::image_space::GaussianFilter;
use crate::integrators::{NoProgress, Progress, RayStats, RenderOptions, SamplingIntegrator};
use crate::math::{vec2, Color};
use crate::samplers::Sampler;
use crate::scene::Scene;
use rayon::prelude::*;
use std::time::Instant;

/// What `demodulate` reconstructs with (see [`reconstruct_image_demodulated`]).
#[derive(Clone, Debug)]
pub struct Demodulation {
    /// Per pixel, the texture-free filter (from `CovarianceBuffer::cov2_texture_free`).
    pub filters: Vec<GaussianFilter>,
    /// Per pixel, whether its samples are divided by their albedo: a whole region or none of it
    /// ([`demodulated_regions`]), so that a gather never mixes demodulated and plain pixel means.
    pub mask: Vec<bool>,
}

/// Per pixel, whether its region is demodulated: the regions in which at least half the pixels had a texture at
/// the camera vertex of some covariance path (`textured`, the texture-free covariance differs from the full one).
/// Elsewhere the texture-free filter is the full one, and dividing by the albedo would only change the scale the
/// consistency check compares at (per channel, by a BSDF's directional albedo: at equal samples the snooker, which
/// has no surface texture, was 2.4 % worse with every pixel demodulated).
pub fn demodulated_regions(textured: &[bool], regions: &[u32]) -> Vec<bool> {
    let mut count: std::collections::HashMap<u32, (u32, u32)> = std::collections::HashMap::new();
    for (&t, &r) in textured.iter().zip(regions) {
        let e = count.entry(r).or_default();
        e.0 += t as u32;
        e.1 += 1;
    }
    regions.iter().map(|r| count.get(r).is_some_and(|&(t, n)| 2 * t >= n && t > 0)).collect()
}

/// What the covariance buffer prescribes for one pixel.
#[derive(Clone, Copy, Debug)]
pub struct PixelPlan {
    /// Samples per pixel over pixel × lens × shutter (eq. 5.6; may be below one).
    pub density: f64,
    /// Reconstruction filter (eqs. 5.7–5.8).
    pub filter: GaussianFilter,
    /// Region of continuous visible surface (`regions`): the gather stays inside it.
    pub region: u32,
}

#[derive(Clone, Copy, Debug)]
pub struct AdaptiveSettings {
    pub min_spp: u32,
    /// Cap of the predicted count per pixel; progressive variance-driven passes may exceed it.
    pub max_spp: u32,
    /// Largest filter radius in pixels used by the gather.
    pub max_filter_radius: f64,
    /// The gather's local model.
    pub fit: GatherFit,
    /// Where the gather's level check takes its variances from (`gather::LevelCost`).
    pub level_cost: LevelCost,
    /// The level check's candidate filters (`gather::Across`).
    pub across: Across,
}

#[derive(Clone, Debug)]
pub struct RadianceSamples {
    pub store: SampleStore,
    /// Samples taken per crop pixel (row-major).
    pub spp: Vec<u32>,
    pub rays: u64,
    /// Non-finite estimates dropped (never stored).
    pub rejected: u64,
    pub passes: u32,
    /// Per-pixel moments of the finite samples (luminance and per RGB channel).
    pub moments: Vec<Moments>,
    /// Where each pass's wall time went.
    pub rounds: Vec<Round>,
    /// The samples' albedos were taken (`Moments::albedo`; [`SampleOptions::demodulate`]).
    pub demodulated: bool,
    /// The last steering gather's factors (`reconstruction_factors`; empty without a variance-driven pass).
    pub factors: Vec<f64>,
}

/// One pass of [`sample_radiance`]: where its wall time went.
#[derive(Clone, Copy, Debug, Default)]
pub struct Round {
    /// A variance-driven pass (else one filling the predicted counts).
    pub variance: bool,
    /// Samples taken.
    pub samples: u64,
    /// Wall seconds choosing the pass's counts (costs, estimates, the gather if re-taken, the allocation).
    pub steer: f64,
    /// Of `steer`, the gather's (0 when the last gather's factors were kept).
    pub gather: f64,
    /// The gather's CPU seconds (all threads: [`process_seconds`]).
    pub gather_cpu: f64,
    /// `steer`'s CPU seconds (all threads): with `gather_cpu`, the steering's cost whatever the machine's load.
    pub steer_cpu: f64,
    /// Wall seconds of the parallel sampling.
    pub sample: f64,
    /// Thread seconds spent inside the pixels' samples, summed over the threads ([`thread_seconds`]).
    pub busy: f64,
    /// Wall seconds merging the rows' samples into the per-pixel lists (one thread).
    pub merge: f64,
}

/// Radiance samples taken before the radiance pass (the covariance paths, see
/// `CovarianceAdaptive::same_paths`): per crop pixel (row-major) its finite samples in crop-window
/// positions, which used sample indices `0..used[pixel]`.
#[derive(Clone, Debug, Default)]
pub struct InitialSamples {
    pub used: Vec<u32>,
    pub pixels: Vec<Vec<([f32; 2], Color)>>,
    /// Non-finite estimates dropped.
    pub rejected: u64,
    /// Per crop pixel, the sum of its finite samples' demodulation albedos (`FilmSample::albedo`; as `Moments::albedo`).
    pub albedo: Vec<[f64; 3]>,
    /// Per crop pixel, the sum of their squares (as `Moments::albedo2`).
    pub albedo2: Vec<[f64; 3]>,
}

/// Per-pixel running sums for the variance-driven passes.
#[derive(Clone, Copy, Debug, Default)]
pub struct Moments {
    /// Sample indices used (samples taken).
    pub n: u32,
    /// Finite samples among them.
    pub k: u32,
    pub sum: f64,
    pub sum2: f64,
    /// Per RGB channel: sums and sums of squares of the finite samples (the relative MSE is per channel).
    pub rgb: [f64; 3],
    pub rgb2: [f64; 3],
    /// Sums of the channels' products (RG, RB, GB): with `rgb2`, the second moments of any linear function of
    /// the channels, e.g. the luminance of the demodulated samples ([`demodulated`]).
    pub cross: [f64; 3],
    /// Sum of the finite samples' film positions (crop window): the gather's mean position (`SampleStore::mean_pos`).
    pub pos: [f64; 2],
    /// Seconds spent taking the `timed` samples of the passes: the sampling thread's CPU time where the
    /// platform has a thread clock ([`thread_seconds`]), else wall time (initial samples are not timed).
    pub seconds: f64,
    pub timed: u32,
    /// Per RGB channel: the sum of the finite samples' albedos (`integrators::demodulation_albedo`), when taken: in
    /// [`sample_radiance`]'s passes only in the demodulated pixels (`Demodulation::mask`), 1 per sample elsewhere.
    pub albedo: [f64; 3],
    /// Per RGB channel: the sum of their squares (the variance of the pixel's mean albedo: [`albedo_variances`]).
    pub albedo2: [f64; 3],
}

impl Moments {
    /// Adds one finite sample taken at film position `p` to the sums (not to the counts).
    pub fn add_at(&mut self, p: [f32; 2], l: Color) {
        self.pos[0] += p[0] as f64;
        self.pos[1] += p[1] as f64;
        self.add(l);
    }

    /// Adds one finite sample to the sums (not to the counts).
    pub fn add(&mut self, l: Color) {
        let v = l.luminance() as f64;
        self.sum += v;
        self.sum2 += v * v;
        let x = l.to_array().map(|x| x as f64);
        for c in 0..3 {
            self.rgb[c] += x[c];
            self.rgb2[c] += x[c] * x[c];
        }
        self.cross[0] += x[0] * x[1];
        self.cross[1] += x[0] * x[2];
        self.cross[2] += x[1] * x[2];
    }

    /// The moments of the samples with each channel scaled by `s` (counts, timing and albedo kept): its luminance
    /// sums from the channels' first and second moments.
    pub fn scaled(&self, s: [f64; 3]) -> Moments {
        let w = crate::math::color::LUMINANCE.map(|x| x as f64);
        let ws = [w[0] * s[0], w[1] * s[1], w[2] * s[2]];
        let c = &self.cross;
        let sum2 = ws[0] * ws[0] * self.rgb2[0]
            + ws[1] * ws[1] * self.rgb2[1]
            + ws[2] * ws[2] * self.rgb2[2]
            + 2.0 * (ws[0] * ws[1] * c[0] + ws[0] * ws[2] * c[1] + ws[1] * ws[2] * c[2]);
        Moments {
            sum: ws[0] * self.rgb[0] + ws[1] * self.rgb[1] + ws[2] * self.rgb[2],
            sum2: sum2.max(0.0),
            rgb: std::array::from_fn(|k| s[k] * self.rgb[k]),
            rgb2: std::array::from_fn(|k| s[k] * s[k] * self.rgb2[k]),
            cross: [s[0] * s[1] * c[0], s[0] * s[2] * c[1], s[1] * s[2] * c[2]],
            ..*self
        }
    }
}

/// How [`sample_radiance`] samples: the settings, the caller's options and what the passes also take per sample.
#[derive(Clone, Copy)]
pub struct SampleOptions<'a> {
    pub settings: AdaptiveSettings,
    /// `time_budget` (seconds counted from `start`) and `spp`.
    pub opts: &'a RenderOptions,
    /// Carries the render seed.
    pub sampler: &'a Sampler,
    pub progress: &'a dyn Progress,
    pub start: Instant,
    /// The budget's clock in place of the wall time since `start` and the threads' CPU time (tests: a model, so
    /// that what the budget control does cannot depend on the machine's load).
    pub clock: Option<&'a dyn Clock>,
    /// Label each sample of a pixel `edges` splits with its class (one more primary intersection per such sample;
    /// `RadianceSamples::store.label`), and plan the variance-driven passes from the class-wise reconstruction
    /// (`gather::reconstruct_with_edges`).
    pub edges: Option<&'a EdgeClasses>,
    /// Per pixel the texture-free filter (from `CovarianceBuffer::cov2_texture_free`): take each sample's albedo in the
    /// demodulated pixels (`Moments::albedo`; `SamplingIntegrator::li` elsewhere, ~2 % cheaper per sample) and plan the variance-driven passes from the demodulated reconstruction
    /// ([`reconstruct_image_demodulated`]).
    pub demodulate: Option<&'a Demodulation>,
    /// Keep every sample's position and value in the store (tests). Otherwise only the pixels `edges` splits keep
    /// theirs (the class-wise estimate reads single samples); the gather reads pixel sums (`SampleStore`).
    pub keep_samples: bool,
    /// With `demodulate`: the variance-driven passes also count the variance of each pixel's own mean albedo
    /// ([`Predicted::albedo`]). Off by default (`CovarianceAdaptive::albedo_variance`).
    pub albedo_variance: bool,
    /// The variance-driven passes use each pixel's gather factor ρ predicted at the counts the render ends with
    /// ([`factors_at`], from the last two steering gathers) instead of the last gather's (`CovarianceAdaptive::predict_factors`).
    pub predict_factors: bool,
    /// With `predict_factors`: weigh each pixel by its marginal value, (1 − b) times its variance where ρ ∝ k^b
    /// ([`factor_exponents`]: a narrowing pixel's variance falls as k^(b−1), not 1/k).
    pub narrowing_marginal: bool,
    /// The variance-driven passes weigh a pixel the last steering gather narrowed by this factor ([`narrowed_weight`];
    /// 1: not at all). `CovarianceAdaptive::narrowed_error`.
    pub narrowed_error: f64,
    /// The steering gather is re-taken once the sampling since the last one took this many times its cost
    /// ([`GATHER_EVERY`] unless set; `CovarianceAdaptive::gather_every`).
    pub gather_every: f64,
    /// With `predict_factors`: the exponent b of ρ ∝ k^b taken for every pixel from the last steering gather alone
    /// ([`exponents_of`]) instead of the slope between the last two (`None`, the default; `CovarianceAdaptive::factor_exponent`).
    pub factor_exponent: Option<f64>,
}

impl<'a> SampleOptions<'a> {
    /// No progress, starting now, without edges or demodulation.
    pub fn new(settings: AdaptiveSettings, opts: &'a RenderOptions, sampler: &'a Sampler) -> SampleOptions<'a> {
        SampleOptions { settings, opts, sampler, progress: &NoProgress, start: Instant::now(), clock: None, edges: None, demodulate: None, keep_samples: false, albedo_variance: false, predict_factors: false, narrowing_marginal: false, narrowed_error: 1.0, gather_every: GATHER_EVERY, factor_exponent: None }
    }
}

/// Samples every crop pixel of `scene`'s film according to `plans` with `inner` (see [`SampleOptions`]), within
/// `opts.time_budget` seconds counted from `start` when set. Samples in `initial` count as taken (the pass continues
/// at their pixels' next sample index) and bring their albedo sums (`InitialSamples::albedo`); with them (they carry no
/// class) the pixels are not split.
pub fn sample_radiance(scene: &Scene, inner: &dyn SamplingIntegrator, plans: &[PixelPlan], o: &SampleOptions, initial: Option<InitialSamples>) -> RadianceSamples {
    let SampleOptions { settings, opts, sampler, progress, start, clock, edges, demodulate, keep_samples, albedo_variance, predict_factors, narrowing_marginal, narrowed_error, gather_every, factor_exponent } = *o;
    // Seconds since `start` and the calling thread's seconds, as the budget counts them.
    let now = || clock.map_or_else(|| start.elapsed().as_secs_f64(), |c| c.elapsed());
    let thread_now = || clock.map_or_else(thread_seconds, |c| c.thread());
    let settings = &settings;
    let edges = if initial.is_some() { None } else { edges };
    let film = &scene.film;
    let [w, h] = film.crop_size;
    let n = (w * h) as usize;
    assert_eq!(plans.len(), n);
    let density: Vec<f64> = plans.iter().map(|p| p.density).collect();
    let target = allocate(&density, w, settings.min_spp, settings.max_spp, sampler.seed());
    // Per pixel, whether its samples are kept one by one (else only their sums, in `moments`), those samples and
    // their classes (only in the pixels `edges` splits).
    let keep: Vec<bool> = (0..n).map(|i| keep_samples || edges.is_some_and(|e| e.edge(i).is_some())).collect();
    let mut kept: Vec<Vec<([f32; 2], Color)>> = vec![Vec::new(); n];
    let mut labels: Vec<Vec<u16>> = vec![Vec::new(); n];
    let mut moments = vec![Moments::default(); n];
    let (mut rays, mut rejected, mut passes) = (0u64, 0u64, 0u32);
    if let Some(init) = initial {
        assert_eq!(init.pixels.len(), n);
        rejected += init.rejected;
        for (i, samples) in init.pixels.into_iter().enumerate() {
            let m = &mut moments[i];
            m.n = init.used[i];
            m.k = samples.len() as u32;
            m.albedo = init.albedo[i];
            m.albedo2 = init.albedo2[i];
            for &(p, l) in &samples {
                m.add_at(p, l);
            }
            if keep[i] {
                kept[i] = samples;
            }
        }
    }
    let total_target: u64 = target.iter().map(|&c| c as u64).sum();
    progress.start(if opts.time_budget.is_none() { Some(total_target) } else { None });
    let mut done: u64 = 0;
    // Seconds spent taking samples (the rate of this phase, not counting the covariance buffer) and the
    // last variance estimate's cost (a full gather: the final reconstruction costs about as much).
    let mut sampling_seconds = 0.0f64;
    let mut gather_seconds = 0.0f64;
    let regions: Vec<u32> = plans.iter().map(|p| p.region).collect();
    // Measured over predicted seconds of the last pass whose cost was predicted: corrects the cost model's
    // remaining error (pixels chosen for a low measured cost tend to cost more than measured).
    let mut calibration = 1.0f64;
    // (stored samples, seconds) of the last two variance gathers: the final reconstruction's time is
    // predicted from them (`reconstruction_seconds`).
    let mut gathers: Vec<(f64, f64)> = Vec::new();
    // The last gather's factors (`reconstruction_factors`) and the sampling seconds when it was taken; the last two
    // gathers' factors with their pixels' counts (`predict_factors`).
    let mut rho: Vec<f64> = Vec::new();
    // The last steering gather's accepted levels (`narrowed_error`).
    let mut steer_levels: Vec<f32> = Vec::new();
    let mut steered: Vec<Factors> = Vec::new();
    let mut sampled_at_gather = 0.0f64;
    let mut rounds: Vec<Round> = Vec::new();
    // Steering seconds of passes that took no sample (charged to the next pass's `steer`).
    let (mut unsampled_steer, mut unsampled_steer_cpu) = (0.0f64, 0.0f64);
    // `COVTRACE_FACTORS=DIR`: each variance-driven pass's steering inputs ([`dump_rows`]).
    let factors_dump = std::env::var_os("COVTRACE_FACTORS").map(std::path::PathBuf::from);

    loop {
        let t_steer = Instant::now();
        let cpu_steer = process_seconds();
        let mut round = Round::default();
        // This pass's extra samples per pixel.
        let remaining = opts.time_budget.map(|b| b - now() - gather_seconds);
        let per_sample = if done > 0 { Some(sampling_seconds / done as f64) } else { None };
        if let (Some(r), Some(ps)) = (remaining, per_sample) {
            if r < ps {
                break;
            }
        }
        // Wall seconds a sample costs at each pixel: passes are sized by what their samples cost where they go.
        let cost: Vec<f64> = if done > 0 && remaining.is_some() {
            pixel_costs(&moments, w, &regions, sampling_seconds).into_iter().map(|c| c * calibration).collect()
        } else {
            Vec::new()
        };
        let deficit: u64 = (0..n).map(|i| target[i].saturating_sub(moments[i].n) as u64).sum();
        let add: Vec<u32> = if deficit > 0 {
            // Fill the predicted counts, a fraction per pass under a budget.
            let frac = match (remaining, per_sample) {
                (Some(r), Some(_)) => {
                    let deficit_seconds: f64 = (0..n).map(|i| target[i].saturating_sub(moments[i].n) as f64 * cost[i]).sum();
                    (0.25 * r / deficit_seconds).min(1.0)
                }
                (Some(_), None) => (n as f64 / deficit as f64).min(1.0), // first pass: about one per pixel
                (None, _) => 1.0,
            };
            let want: Vec<f64> = (0..n).map(|i| frac * target[i].saturating_sub(moments[i].n) as f64).collect();
            allocate(&want, w, 0, u32::MAX, sampler.seed() ^ passes as u64)
        } else {
            match (remaining, per_sample) {
                (Some(r), Some(ps)) if r > 2.0 * ps => {
                    // Variance of the reconstructed estimate relative to its value (the relative MSE the
                    // render is judged by): the gather's factors (re-measured once the sampling since the last
                    // gather took `gather_every` times its cost) applied to the current samples' variance.
                    // With `predict_factors`, the second gather comes once the samples grew SLOPE_GROWTH times (the slope of
                    // ρ against k needs two; under load one gather can take a tenth of the budget).
                    let slope_due = predict_factors
                        && steered.len() == 1
                        && moments.iter().map(|m| m.k as f64).sum::<f64>() >= SLOPE_GROWTH * steered[0].k.iter().map(|&k| k as f64).sum::<f64>();
                    if rho.is_empty() || slope_due || sampling_seconds - sampled_at_gather >= gather_every * gather_seconds {
                        let t_gather = now();
                        let cpu_gather = process_seconds();
                        let store = store_of(w, h, &moments, &kept, edges.map(|_| &labels[..]));
                        (rho, steer_levels) = gather_factors_and_levels(&store, &moments, plans, settings, edges, demodulate);
                        if predict_factors {
                            steered.push(Factors { rho: rho.clone(), k: moments.iter().map(|m| m.k).collect() });
                            if steered.len() > 2 {
                                steered.remove(0);
                            }
                        }
                        gather_seconds = now() - t_gather;
                        round.gather = gather_seconds;
                        round.gather_cpu = process_seconds() - cpu_gather;
                        gathers.push((store.len() as f64, gather_seconds));
                        if gathers.len() > 2 {
                            gathers.remove(0);
                        }
                        sampled_at_gather = sampling_seconds;
                    }
                    // What is left keeps the final reconstruction's time at the samples added (B seconds add
                    // B / ps samples to the stored ones): the largest B with B + reconstruction(B) ≤ avail
                    // (both sides increase with B: bisection).
                    let stored: f64 = moments.iter().map(|m| m.k as f64).sum();
                    let avail = opts.time_budget.unwrap_or(0.0) - now();
                    let (mut lo, mut hi) = (0.0f64, avail.max(0.0));
                    for _ in 0..40 {
                        let mid = 0.5 * (lo + hi);
                        if mid + reconstruction_seconds(&gathers, stored + mid / ps) <= avail {
                            lo = mid;
                        } else {
                            hi = mid;
                        }
                    }
                    let most = lo;
                    // With `predict_factors`, ρ at the counts the render ends with: the current ones grown as the
                    // stored samples will grow (the top-up keeps the counts' proportions where they are at its optimum).
                    let (rho_now, exps) = match (predict_factors, &steered[..]) {
                        (true, [.., last]) => {
                            let grow = (stored + most / ps) / stored.max(1.0);
                            let exps = exponents_of(&steered, factor_exponent, w, &regions);
                            (factors_at(last, &exps, |i| moments[i].k as f64 * grow), exps)
                        }
                        _ => (rho.clone(), Vec::new()),
                    };
                    let v = predicted_variances(&moments, w, &regions, &rho_now, demodulate.map(|d| &d.mask[..]));
                    let v: Vec<f64> = (0..n)
                        .map(|i| {
                            let p = &v[i];
                            let total = (p.gathered + if albedo_variance { p.albedo } else { 0.0 }) * narrowed_weight(steer_levels[i], narrowed_error);
                            // Marginal value where ρ still grows at the end (below its cap).
                            match exps.get(i) {
                                Some(&b) if narrowing_marginal && rho_now[i] < 1.0 => (1.0 - b) * total,
                                _ => total,
                            }
                        })
                        .collect();
                    let vsum: f64 = v.iter().sum();
                    if !(vsum > 0.0) {
                        break;
                    }
                    // Rounds: a pass takes at most ROUND_GROWTH of the sampling time so far, so that one
                    // pass's noisy variance estimates cannot place most of the budget (with 16 samples per
                    // pixel a pixel whose samples missed a highlight looks quiet; the next round, with more
                    // samples around it, corrects it). A last remnant below half a pass joins the pass.
                    let mut budget = (ROUND_GROWTH * sampling_seconds).max(MIN_PASS_SECONDS).min(most);
                    if most - budget < 0.5 * budget {
                        budget = most;
                    }
                    if budget < ps {
                        break;
                    }
                    let want = neyman_top_up(&v, &moments, &cost, budget);
                    if let Some(dir) = factors_dump.as_deref() {
                        let mask = demodulate.map(|d| &d.mask[..]);
                        let rel = predicted_variances(&moments, w, &regions, &vec![1.0; n], mask);
                        let tex = predicted_variances(&moments, w, &regions, &vec![0.0; n], mask);
                        let rows: [Vec<f64>; 8] = [
                            moments.iter().map(|m| m.k as f64).collect(),
                            moments.iter().map(|m| m.n as f64).collect(),
                            rho_now.clone(),
                            rho.clone(),
                            rel.iter().zip(&moments).map(|(p, m)| p.gathered * m.k.max(1) as f64).collect(),
                            tex.iter().zip(&moments).map(|(p, m)| p.albedo * m.k.max(1) as f64).collect(),
                            cost.clone(),
                            vec![round.gather; n],
                        ];
                        dump_rows(dir, passes, &rows);
                    }
                    round.variance = true;
                    allocate(&want, w, 0, u32::MAX, sampler.seed() ^ passes as u64)
                }
                _ => break,
            }
        };
        let pass_total: u64 = add.iter().map(|&a| a as u64).sum();
        if pass_total == 0 {
            // Nothing rounded up this pass: under a budget try again (the rounding is random), else done.
            if opts.time_budget.is_some() && deficit > 0 {
                passes += 1;
                unsampled_steer += t_steer.elapsed().as_secs_f64();
                unsampled_steer_cpu += process_seconds() - cpu_steer;
                continue;
            }
            break;
        }
        // The pass stops where the budget ends, less the final reconstruction's time (the last gather's,
        // grown with the samples): a change of the machine's load within a pass cannot overrun the budget.
        // Rows go in bit-reversed order, so that a stopped pass leaves scattered rows short, not a band.
        let stored: u64 = moments.iter().map(|m| m.k as u64).sum();
        let reserve = reconstruction_seconds(&gathers, (stored + pass_total) as f64);
        let deadline = opts.time_budget.map(|b| b - reserve);
        round.steer = t_steer.elapsed().as_secs_f64() + std::mem::take(&mut unsampled_steer);
        round.steer_cpu = process_seconds() - cpu_steer + std::mem::take(&mut unsampled_steer_cpu);
        let t_pass = now();
        // Per row segment (ROW_SEGMENT pixels, so that the threads end a pass together: a row over the rotor costs
        // several mean rows): per pixel its moments with this pass's samples, the samples kept, their classes, the
        // thread seconds and the samples taken; the rays and the rejected samples.
        type Row = Vec<(Moments, Vec<([f32; 2], Color)>, Vec<u16>, f64, u32)>;
        let segments: Vec<(u32, u32)> = interleaved(h).into_iter().flat_map(|y| (0..w).step_by(ROW_SEGMENT as usize).map(move |x0| (y, x0))).collect();
        let rows: Vec<(u32, u32, Row, u64, u64)> = segments
            .into_par_iter()
            .map(|(y, x0)| {
                let mut sampler = sampler.clone();
                let mut stats = RayStats::default();
                let (mut rej, mut finite) = (0u64, 0u64);
                let x1 = (x0 + ROW_SEGMENT).min(w);
                let mut row: Row = Vec::with_capacity((x1 - x0) as usize);
                // Thread seconds at the end of the segment's last sampled pixel: a pixel's cost is the time since.
                let mut t_last = thread_now();
                for x in x0..x1 {
                    let i = (y * w + x) as usize;
                    let px = [film.crop_offset[0] + x, film.crop_offset[1] + y];
                    let first = moments[i].n;
                    let late = || deadline.is_some_and(|d| now() > d);
                    let mut m = moments[i];
                    let mut out = Vec::with_capacity(if keep[i] { add[i] as usize } else { 0 });
                    let split = edges.and_then(|e| e.edge(i).map(|p| (e, p)));
                    let mut classes = Vec::with_capacity(if split.is_some() { add[i] as usize } else { 0 });
                    let (mut albedo, mut albedo2) = ([0.0f64; 3], [0.0f64; 3]);
                    // The albedo only where it is read (`albedo_means`, `albedo_variances`: the demodulated regions).
                    let demod_here = demodulate.is_some_and(|d| d.mask[i]);
                    // The deadline is checked before the pixel and every DEADLINE_EVERY samples in it; a pixel's first
                    // sample is taken whatever the clock says (as `path` always renders one pass): a budget the
                    // covariance phase already spent still gives an image, not a black one.
                    let mut take = 0u32;
                    while take < add[i] && !(take % DEADLINE_EVERY == 0 && first + take > 0 && late()) {
                        let s = first + take;
                        take += 1;
                        sampler.start_pixel_sample(px, s);
                        let u = sampler.next_2d();
                        let pos = vec2(px[0] as f32 + u.x, px[1] as f32 + u.y);
                        let time = scene.sensor.sample_time(sampler.next_1d());
                        let u_lens = if scene.sensor.needs_aperture_sample() { sampler.next_2d() } else { vec2(0.5, 0.5) };
                        let sray = scene.sensor.sample_ray(pos, u_lens, time);
                        let (l, a) = if demod_here {
                            inner.li_albedo(scene, &sray, &mut sampler, &mut stats, &mut [])
                        } else {
                            (inner.li(scene, &sray, &mut sampler, &mut stats, &mut []), Color::WHITE)
                        };
                        let l = l * sray.weight;
                        if l.is_finite() {
                            let p = [pos.x - film.crop_offset[0] as f32, pos.y - film.crop_offset[1] as f32];
                            m.k += 1;
                            m.add_at(p, l);
                            finite += 1;
                            if keep[i] {
                                out.push((p, l));
                            }
                            for (c, x) in a.to_array().into_iter().enumerate() {
                                albedo[c] += x as f64;
                                albedo2[c] += x as f64 * x as f64;
                            }
                            if let Some((e, p)) = split {
                                classes.push(e.class_of_ray(scene, p, &sray));
                            }
                        } else {
                            rej += 1;
                        }
                    }
                    let seconds = if take > 0 {
                        let t = thread_now();
                        (t - std::mem::replace(&mut t_last, t)).max(0.0)
                    } else {
                        0.0
                    };
                    m.n += take;
                    m.timed += take;
                    m.seconds += seconds;
                    for c in 0..3 {
                        m.albedo[c] += albedo[c];
                        m.albedo2[c] += albedo2[c];
                    }
                    row.push((m, out, classes, seconds, take));
                }
                progress.advance(finite);
                (y, x0, row, stats.rays, rej)
            })
            .collect();
        round.sample = now() - t_pass;
        let t_merge = Instant::now();
        let (mut stopped, mut taken) = (false, 0u64);
        for (y, x0, row, r, rej) in rows {
            rays += r;
            rejected += rej;
            for (x, (m, samples, classes, seconds, take)) in row.into_iter().enumerate() {
                let i = (y * w + x0) as usize + x;
                stopped |= take < add[i];
                taken += take as u64;
                round.busy += seconds;
                moments[i] = m;
                kept[i].extend(samples);
                labels[i].extend(classes);
            }
        }
        done += taken;
        let took = now() - t_pass;
        round.merge = t_merge.elapsed().as_secs_f64();
        round.samples = taken;
        rounds.push(round);
        if stopped {
            passes += 1;
            break;
        }
        if !cost.is_empty() {
            let predicted: f64 = (0..n).map(|i| add[i] as f64 * cost[i]).sum::<f64>() / calibration;
            // Only a pass long enough to measure (a tiny pass is mostly thread start-up).
            if predicted > 0.0 && took > 0.05 {
                calibration = (took / predicted).clamp(0.25, 4.0);
            }
        }
        sampling_seconds += took;
        passes += 1;
        if opts.time_budget.is_none() && deficit > 0 && (0..n).all(|i| moments[i].n >= target[i]) {
            break;
        }
    }
    progress.finish();
    let spp = moments.iter().map(|m| m.n).collect();
    let store = store_of(w, h, &moments, &kept, edges.map(|_| &labels[..]));
    // With `predict_factors`, the factors the model predicts at the final counts (what the last passes minimised).
    let factors = match &steered[..] {
        [.., b] => factors_at(b, &exponents_of(&steered, factor_exponent, w, &regions), |i| moments[i].k as f64),
        [] => rho,
    };
    RadianceSamples { store, spp, rays, rejected, passes, moments, rounds, demodulated: demodulate.is_some(), factors }
}

/// One steering gather's factors ρ ([`reconstruction_factors`]) and each pixel's finite samples k when it was taken.
#[derive(Clone, Debug, Default)]
pub struct Factors {
    pub rho: Vec<f64>,
    pub k: Vec<u32>,
}

/// Growth of the stored samples after the first steering gather at which `predict_factors` takes the second.
const SLOPE_GROWTH: f64 = 2.0;

/// Largest exponent b of ρ ∝ k^b ([`factor_exponents`]): a pixel's variance ρ σ²/k then still falls as k^(b−1).
pub const MAX_FACTOR_EXPONENT: f64 = 0.9;
/// Smallest exponent: ρ may fall with k too (where the level stays, the sample variances settle), and clamping the
/// noisy slopes at 0 over-predicted ρ 1.7× on the helicopter's floor (seeds 1–3, `bench/equal_time/README.md`).
pub const MIN_FACTOR_EXPONENT: f64 = -0.5;

/// Per pixel the exponent b of ρ ∝ k^b between two gathers `a` and `b` (the levels narrow as samples arrive, the gather
/// keeps more of the own mean's variance): the least-squares slope through the origin of ln(ρ_b/ρ_a) on ln(k_b/k_a)
/// over the 5×5 pixels of its region (one pixel's level is chosen at random), clamped to [[`MIN_FACTOR_EXPONENT`],
/// [`MAX_FACTOR_EXPONENT`]];
/// 0 where the counts did not grow.
pub fn factor_exponents(a: &Factors, b: &Factors, width: u32, regions: &[u32]) -> Vec<f64> {
    let n = regions.len();
    let (w, h) = (width.max(1) as usize, n / width.max(1) as usize);
    let xy: Vec<(f64, f64)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let (ka, kb) = (a.k[i] as f64, b.k[i] as f64);
            let (ra, rb) = (a.rho[i], b.rho[i]);
            if ka >= 1.0 && kb > ka && ra > 0.0 && rb > 0.0 && (ra / rb).is_finite() {
                let x = (kb / ka).ln();
                (x * x, x * (rb / ra).ln())
            } else {
                (0.0, 0.0)
            }
        })
        .collect();
    (0..n)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let (mut sxx, mut sxy) = (0.0, 0.0);
            for yy in y.saturating_sub(VARIANCE_POOL)..(y + VARIANCE_POOL + 1).min(h) {
                for xx in x.saturating_sub(VARIANCE_POOL)..(x + VARIANCE_POOL + 1).min(w) {
                    let j = yy * w + xx;
                    if regions[j] == regions[i] {
                        sxx += xy[j].0;
                        sxy += xy[j].1;
                    }
                }
            }
            if sxx > 1e-6 { (sxy / sxx).clamp(MIN_FACTOR_EXPONENT, MAX_FACTOR_EXPONENT) } else { 0.0 }
        })
        .collect()
}

/// Per pixel the exponent of ρ ∝ k^b for [`factors_at`] of the last of the steering gathers `steered`: `fixed` at every
/// pixel when given, else [`factor_exponents`] of the last two (0 with one). A fixed 0.5 from the last gather predicted
/// the final samples' ρ better than the two gathers' noisy slopes in the model's allocation loss (helicopter and snooker,
/// `bench/equal_time/README.md`, "Session 17 (steer17)").
pub fn exponents_of(steered: &[Factors], fixed: Option<f64>, width: u32, regions: &[u32]) -> Vec<f64> {
    match (fixed, steered) {
        (Some(b), _) => vec![b; regions.len()],
        (None, [.., a, b]) => factor_exponents(a, b, width, regions),
        _ => vec![0.0; regions.len()],
    }
}

/// Per pixel ρ at `k_end(pixel)` samples from the gather `f` by ρ ∝ k^b (`exps`, [`factor_exponents`]): ρ (k_end/k)^b,
/// at most 1 (the own mean's) unless ρ already is.
pub fn factors_at(f: &Factors, exps: &[f64], k_end: impl Fn(usize) -> f64 + Sync) -> Vec<f64> {
    (0..f.rho.len())
        .into_par_iter()
        .map(|i| {
            let (r, k) = (f.rho[i], f.k[i].max(1) as f64);
            let grown = r * (k_end(i).max(k) / k).powf(exps[i]);
            if grown.is_finite() { grown.min(r.max(1.0)) } else { r }
        })
        .collect()
}

/// The gather's store of the samples: per pixel the count, mean position and sum from `moments` (the same sums,
/// in the same order, as `SampleStore::from_pixels` of the samples), the `kept` pixels' samples one by one and,
/// with `labels`, their classes.
fn store_of(w: u32, h: u32, moments: &[Moments], kept: &[Vec<([f32; 2], Color)>], labels: Option<&[Vec<u16>]>) -> SampleStore {
    let mut store = SampleStore::from_sums(w, h, moments.iter().map(|m| (m.k, m.pos, m.rgb)), kept);
    if let Some(l) = labels {
        store.set_labels(l);
    }
    store
}

/// Writes `DIR/pass_NNN.f64` (a diagnostic, `bench/equal_time/rounds.py --factors`): the rows (per crop pixel,
/// little-endian f64) one after the other. In a variance-driven pass: finite samples k, samples n, the ρ the pass
/// uses, the last steering gather's ρ, k σ̂²_rel and k times the albedo part at ρ = 0 ([`predicted_variances`]), the
/// cost per sample, and the seconds of the gather the pass took (0: none).
fn dump_rows(dir: &std::path::Path, pass: u32, rows: &[Vec<f64>]) {
    let bytes: Vec<u8> = rows.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
    let path = dir.join(format!("pass_{:03}.f64", pass));
    if let Err(e) = std::fs::create_dir_all(dir).and_then(|_| std::fs::write(&path, bytes)) {
        eprintln!("COVTRACE_FACTORS: cannot write {}: {}", path.display(), e);
    }
}

/// Sums over the passes of [`Round`]s, in wall seconds: `idle` is the sampling's wall time less the threads'
/// busy time per thread (round ends, row overhead, descheduling).
#[derive(Clone, Copy, Debug, Default)]
pub struct RoundTotals {
    pub steer: f64,
    pub gather: f64,
    pub merge: f64,
    pub idle: f64,
}

impl RoundTotals {
    pub fn of(rounds: &[Round], threads: usize) -> RoundTotals {
        let t = threads.max(1) as f64;
        rounds.iter().fold(RoundTotals::default(), |a, r| RoundTotals {
            steer: a.steer + r.steer,
            gather: a.gather + r.gather,
            merge: a.merge + r.merge,
            idle: a.idle + (r.sample - r.busy / t).max(0.0),
        })
    }
}

/// One line per pass (for `COVTRACE_ROUNDS`): kind, samples, steer (wall, CPU), gather (wall, CPU), sample and merge wall seconds,
/// the threads' busy share of the sampling, and samples per busy thread second.
pub fn round_table(rounds: &[Round], threads: usize) -> String {
    let t = threads.max(1) as f64;
    let mut out = String::from("pass kind samples steer steer_cpu gather gather_cpu sample merge busy% samples/busy_s\n");
    for (k, r) in rounds.iter().enumerate() {
        out += &format!(
            "{k} {} {} {:.4} {:.4} {:.4} {:.4} {:.4} {:.4} {:.1} {:.0}\n",
            if r.variance { "var" } else { "fill" },
            r.samples,
            r.steer,
            r.steer_cpu,
            r.gather,
            r.gather_cpu,
            r.sample,
            r.merge,
            100.0 * r.busy / (t * r.sample).max(1e-12),
            r.samples as f64 / r.busy.max(1e-12)
        );
    }
    out
}

/// Seconds on the calling thread's CPU-time clock (Linux: `CLOCK_THREAD_CPUTIME_ID`), the cost of a pixel's
/// samples: wall time also counts the time the thread was descheduled, which on a loaded machine charges a
/// whole time slice to the pixel being sampled. Costly pixels, being sampled longer, are preempted more often,
/// so the 3×3 median of [`pixel_costs`] keeps their preemptions and drops the cheap pixels' lone ones: the
/// measured cost ratio grew under load (`a_pixel_whose_samples_cost_ten_times_...` gave the costly pixels
/// 0.219 of the cheap ones' samples beside the whole suite, 0.28–0.30 alone; with thread time 0.31–0.35 beside
/// the lib suite; beside 4–6 busy loops wall time gave 0.30–0.36 there, not reproducing 0.219, but the
/// rarely-lit share test's fewest/mean fell from 0.8–0.95 to 0.24–0.90). Elsewhere: wall time since first use.
pub fn thread_seconds() -> f64 {
    cpu_seconds(CLOCK_THREAD_CPUTIME_ID)
}

/// Seconds on the process's CPU-time clock (all threads; Linux: `CLOCK_PROCESS_CPUTIME_ID`), else wall time.
pub fn process_seconds() -> f64 {
    cpu_seconds(CLOCK_PROCESS_CPUTIME_ID)
}

const CLOCK_PROCESS_CPUTIME_ID: i32 = 2;
const CLOCK_THREAD_CPUTIME_ID: i32 = 3;

#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
fn cpu_seconds(clock: i32) -> f64 {
    #[repr(C)]
    struct Timespec {
        sec: i64,
        nsec: i64,
    }
    extern "C" {
        fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
    }
    let mut ts = Timespec { sec: 0, nsec: 0 };
    // SAFETY: clock_gettime only writes a timespec (two 64-bit fields on 64-bit Linux) through the pointer.
    if unsafe { clock_gettime(clock, &mut ts) } == 0 {
        ts.sec as f64 + ts.nsec as f64 * 1e-9
    } else {
        wall_seconds()
    }
}

/// Wall time (see the Linux version): the per-pixel costs then include descheduled time.
#[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
fn cpu_seconds(_: i32) -> f64 {
    wall_seconds()
}

fn wall_seconds() -> f64 {
    static EPOCH: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    EPOCH.get_or_init(Instant::now).elapsed().as_secs_f64()
}

/// Samples between two checks of the deadline within a pixel (a pixel given a large share of a pass, a glint, must
/// stop at the deadline too; a check costs one clock read, ~70 ns here, against ≥ 1 µs per sample).
const DEADLINE_EVERY: u32 = 16;

/// The budget's clock ([`SampleOptions::clock`]).
pub trait Clock: Sync {
    /// Seconds since the render's start.
    fn elapsed(&self) -> f64;
    /// The calling thread's seconds (the cost of a pixel's samples; [`thread_seconds`]).
    fn thread(&self) -> f64;
}

/// A variance-driven pass takes at most this fraction of the sampling seconds so far (see the pass loop).
const ROUND_GROWTH: f64 = 0.5;
/// Smallest variance-driven pass, in seconds (a shorter one is mostly the threads' start-up).
const MIN_PASS_SECONDS: f64 = 0.05;
/// The variance estimate's gather is re-taken once the sampling since the last one took this many times
/// its cost (the gathers stay about a tenth of the sampling time). Skipping a gather when less than this is
/// left to steer (the last one, ~3 % of T) gave 5 % more samples but not a lower error (helicopter, 3 seeds:
/// relMSE +6 %; `bench/equal_time/decompose/README.md`, "Session 10 (alloc10)").
pub const GATHER_EVERY: f64 = 10.0;

/// Predicted seconds of a gather over `samples` stored samples from the last (up to two) measured gathers,
/// with a margin of [`RECONSTRUCTION_MARGIN`] for the machine's load: the gather weighs each neighbour's mean,
/// so its cost is mostly per pixel; a per-sample part is taken from the line through two gathers at least
/// 25 % apart in samples (slope clamped to [0, g/n]: at most proportional growth); 0 before any gather.
/// (It used to grow one gather's time by the square root of the sample ratio: on helicopter at `--time 8`
/// that reserved 1.3 s for a 0.8 s reconstruction and the render stopped at 6.8–7.3 s.)
fn reconstruction_seconds(gathers: &[(f64, f64)], samples: f64) -> f64 {
    let base = match gathers {
        [.., (n1, g1), (n2, g2)] if *n2 >= 1.25 * n1 => {
            let slope = ((g2 - g1) / (n2 - n1)).clamp(0.0, g2 / n2);
            g2 + slope * (samples - n2).max(0.0)
        }
        [.., (_, g)] => *g,
        [] => 0.0,
    };
    RECONSTRUCTION_MARGIN * base
}

/// Factor on the predicted reconstruction time reserved at the end of the budget.
const RECONSTRUCTION_MARGIN: f64 = 1.2;

/// Pixels of a row sampled by one task of a pass.
const ROW_SEGMENT: u32 = 32;

/// 0..n in bit-reversed order (of the next power of two; larger values skipped).
fn interleaved(n: u32) -> Vec<u32> {
    let bits = 32 - n.saturating_sub(1).leading_zeros();
    (0..1u64 << bits).map(|i| if bits == 0 { 0 } else { (i as u32).reverse_bits() >> (32 - bits) }).filter(|&y| y < n).collect()
}

/// The reconstructed crop-window image (eq. 5.8), with each filter checked against its pixel's samples
/// (see [`reconstruct_with_variance`]).
pub fn reconstruct_image(samples: &RadianceSamples, plans: &[PixelPlan], settings: &AdaptiveSettings) -> Vec<Color> {
    reconstruct_image_and_levels(samples, plans, settings).0
}

/// [`reconstruct_image`] and each pixel's accepted consistency level (see `gather::reconstruct_with_levels`).
pub fn reconstruct_image_and_levels(samples: &RadianceSamples, plans: &[PixelPlan], settings: &AdaptiveSettings) -> (Vec<Color>, Vec<f32>) {
    reconstruct_image_with_edges(samples, plans, settings, None)
}

/// [`reconstruct_image_and_levels`] with the pixels `edges` splits estimated by class (see
/// `gather::reconstruct_with_edges`; the samples must carry their classes, as [`sample_radiance`]'s with `edges`).
pub fn reconstruct_image_with_edges(samples: &RadianceSamples, plans: &[PixelPlan], settings: &AdaptiveSettings, edges: Option<&EdgeClasses>) -> (Vec<Color>, Vec<f32>) {
    let filters: Vec<GaussianFilter> = plans.iter().map(|p| p.filter).collect();
    let regions: Vec<u32> = plans.iter().map(|p| p.region).collect();
    let var = sample_variances(&samples.moments, samples.store.width, &regions);
    let (out, levels) = reconstruct_with_edges(&samples.store, &filters, settings.max_filter_radius, Some(&regions), Some(&var), edges, settings.fit, settings.level_cost, settings.across);
    (out.into_iter().map(|(c, _)| c).collect(), levels)
}

/// [`reconstruct_image_with_edges`] of the demodulated samples (`samples.demodulated`): per pixel its samples'
/// radiance over its mean albedo Ā_p ([`demodulated`]: the lighting E, where the texture at the camera vertex is
/// divided out), gathered with the texture-free filters `free` (same levels, consistency check and fit), times
/// Ā_p: `L̂_p = Ā_p Ê_p`. A pixel whose check keeps its own mean gets `Ā_p · mean(L)/Ā_p`, its own mean. Under
/// constant lighting `L_s = A_s E` and each pixel's `Σ L_s / Σ A_s = E` exactly: the texture takes no blur.
/// Without albedos (`samples.demodulated` false): [`reconstruct_image_with_edges`].
pub fn reconstruct_image_demodulated(
    samples: &RadianceSamples,
    plans: &[PixelPlan],
    demodulation: &Demodulation,
    settings: &AdaptiveSettings,
    edges: Option<&EdgeClasses>,
) -> (Vec<Color>, Vec<f32>) {
    if !samples.demodulated {
        return reconstruct_image_with_edges(samples, plans, settings, edges);
    }
    let regions: Vec<u32> = plans.iter().map(|p| p.region).collect();
    let (e, em) = demodulated(&samples.store, &samples.moments, &demodulation.mask);
    let var = sample_variances(&em, e.width, &regions);
    let (out, levels) = reconstruct_with_edges(&e, &demodulation.filters, settings.max_filter_radius, Some(&regions), Some(&var), edges, settings.fit, settings.level_cost, settings.across);
    let albedo = albedo_means(&samples.moments, &demodulation.mask);
    let image = out.into_iter().zip(&albedo).map(|((c, _), a)| crate::math::color::rgb(c.r * a[0], c.g * a[1], c.b * a[2])).collect();
    (image, levels)
}

/// Per pixel, the mean albedo of its finite samples per channel (`Moments::albedo`; 1 without samples and outside
/// `mask`).
pub fn albedo_means(moments: &[Moments], mask: &[bool]) -> Vec<[f32; 3]> {
    moments
        .iter()
        .zip(mask)
        .map(|(m, &on)| {
            let k = m.k as f64;
            m.albedo.map(|a| if on && m.k > 0 && a > 0.0 && (a / k).is_finite() { (a / k) as f32 } else { 1.0 })
        })
        .collect()
}

/// The demodulated samples: each of pixel p's samples over its mean albedo Ā_p ([`albedo_means`] with `mask`), and
/// their moments (count, luminance sums: what [`sample_variances`] needs; [`Moments::scaled`], from the pixel's sums). A ratio of the pixel's means, not a mean
/// of per-sample ratios: it keeps the own mean exact and cannot divide by a sample's small albedo. The gather reads
/// pixel means only: per-sample values exist only where the store keeps them (`SampleStore::kept`: split pixels).
fn demodulated(store: &SampleStore, moments: &[Moments], mask: &[bool]) -> (SampleStore, Vec<Moments>) {
    let albedo = albedo_means(moments, mask);
    let mut e = store.clone();
    let em: Vec<Moments> = moments.iter().zip(&albedo).map(|(m, a)| m.scaled(a.map(|x| 1.0 / x as f64))).collect();
    for (i, a) in albedo.iter().enumerate() {
        for c in 0..3 {
            e.sum[i][c] /= a[c] as f64;
        }
        for k in store.kept(i) {
            e.r[k] /= a[0];
            e.g[k] /= a[1];
            e.b[k] /= a[2];
        }
    }
    (e, em)
}

/// Variance of one sample's luminance per pixel (pixels with fewer than two finite samples: the mean
/// over the others; 1 if no pixel has two), raised to the median over its 3×3 neighbours in its region. A few samples
/// that happen to agree (all in shadow in a penumbra) give a sample variance of zero: such a pixel would
/// get no more samples and reject every filter (its own mean, biased dark as it was kept for being
/// dark). The median ignores a single neighbour's rare huge sample (a glint).
fn sample_variances(moments: &[Moments], width: u32, regions: &[u32]) -> Vec<f64> {
    let var: Vec<f64> = moments
        .iter()
        .map(|m| {
            if m.k >= 2 {
                let k = m.k as f64;
                ((m.sum2 - m.sum * m.sum / k) / (k - 1.0)).max(0.0)
            } else {
                f64::NAN
            }
        })
        .collect();
    let known: Vec<f64> = var.iter().copied().filter(|v| v.is_finite()).collect();
    let prior = if known.is_empty() { 1.0 } else { known.iter().sum::<f64>() / known.len() as f64 };
    let var: Vec<f64> = var.iter().map(|v| if v.is_finite() { *v } else { prior }).collect();
    (0..var.len()).into_par_iter().map(|i| var[i].max(region_median(&var, width, regions, i))).collect()
}

/// Prior strength, in samples, of the neighbourhood's pooled variance in each pixel's variance and mean
/// estimates for the allocation (and of the region's in the neighbourhood's), see [`allocation_estimates`].
pub const VARIANCE_PRIOR_SAMPLES: f64 = 8.0;
/// Half-width of the neighbourhood pooled in [`allocation_estimates`] (2: 5×5 pixels).
const VARIANCE_POOL: usize = 2;

/// Per pixel, the variance of one sample's luminance and the luminance (the allocation weighs the same estimates per RGB
/// channel: [`relative_variances`]): the pixel's
/// own sample variance and mean shrunk towards its neighbourhood's pooled ones, which are shrunk towards its
/// region's (empirical Bayes with fixed prior strengths). With d = k − 1 degrees of freedom and S the sum of
/// squared deviations of the pixel's k finite samples: σ̂² = (S + κ τ) / (d + κ), τ = (Σ S_q + κ τ_R) /
/// (Σ d_q + κ) over the 5×5 pixels q of its region, τ_R = Σ S / Σ d over the region; the mean likewise with k
/// samples (κ = [`VARIANCE_PRIOR_SAMPLES`]).
///
/// Pooled means, not medians: where radiance comes through rare paths (a highlight of a small light, a
/// floor lit through gaps) most pixels' first samples miss them, so the median of the neighbours' sample
/// variances is far below the true variance (often 0) and a pixel whose samples all missed would get no
/// more (and look dark: a high relative variance would then be credited to the wrong pixels); the pooled
/// sums count the rare samples wherever they fell. A region whose samples are all equal (a constant
/// background) keeps variance 0. A region without samples gets the image's pooled values (variance 1 if
/// none).
pub fn allocation_estimates(moments: &[Moments], width: u32, regions: &[u32]) -> (Vec<f64>, Vec<f64>) {
    pooled_estimates(moments, width, regions, |m| (m.sum, m.sum2))
}

/// Added to a channel's squared value in the relative variance (as the relative MSE the render is judged by:
/// bench/equal_time's `REL_EPS`), so that black pixels do not take the budget.
pub const RELATIVE_EPSILON: f64 = 1e-2;

/// Per pixel, one sample's variance relative to the pixel's value as the relative MSE measures it: the mean
/// over the RGB channels of σ̂_c² / (μ̂_c² + [`RELATIVE_EPSILON`]), with each channel's σ̂_c and μ̂_c the pooled
/// estimates of [`allocation_estimates`]. Per channel, not of the luminance: on a saturated colour (the red
/// helicopter body, a blue pixel) the small channels weigh by their own small values, and the luminance
/// weighs blue by 0.07 only.
pub fn relative_variances(moments: &[Moments], width: u32, regions: &[u32]) -> Vec<f64> {
    relative_of(&channel_estimates(moments, width, regions))
}

/// Per RGB channel, the pooled (variance, mean) of [`allocation_estimates`]: what [`relative_variances`] and
/// [`albedo_variances`] share (computed once per steering in [`predicted_variances`]).
fn channel_estimates(moments: &[Moments], width: u32, regions: &[u32]) -> Vec<(Vec<f64>, Vec<f64>)> {
    (0..3).into_par_iter().map(|c| pooled_estimates(moments, width, regions, |m| (m.rgb[c], m.rgb2[c]))).collect()
}

/// [`relative_variances`] from the [`channel_estimates`].
fn relative_of(channels: &[(Vec<f64>, Vec<f64>)]) -> Vec<f64> {
    let mut rel = vec![0.0f64; channels[0].0.len()];
    for (var, mean) in channels {
        for (r, (v, m)) in rel.iter_mut().zip(var.iter().zip(mean)) {
            *r += v / (m * m + RELATIVE_EPSILON) / 3.0;
        }
    }
    rel
}

/// The predicted relative variance of one pixel's reconstructed value ([`predicted_variances`]), in two parts.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Predicted {
    /// What the gather leaves of the pixel's own mean's: ρ_p σ̂²_rel / k_p ([`reconstruction_factors`], [`relative_variances`]).
    pub gathered: f64,
    /// With demodulation, what the gather cannot reduce: the variance of the pixel's own mean albedo Ā_p in
    /// L̂_p = Ā_p Ê_p, (1 − ρ_p) μ̂² CV²(A) / k_p ([`albedo_variances`]); 0 elsewhere.
    pub albedo: f64,
}

/// Per pixel, the relative variance of its reconstructed value that the variance-driven passes minimise (their sum
/// over pixels): from the gather's factors `rho` and the pixel's current moments. Demodulated (`mask`), the image is
/// L̂ = Ā Ê with Ê gathered and Ā the pixel's own mean albedo; by the delta method with L = R A + D (R = L̄/Ā),
/// k Var(L̂) ≈ ρ Var(L) + (1 − ρ) R² Var(A) when Ê keeps a share ρ of its own mean's variance: Var(L) at ρ = 1 (the
/// own mean), the albedo's variance alone where Ê is exact. Without the second part the allocation took the texture
/// noise of an out-of-focus wall for lighting noise the gather removes.
pub fn predicted_variances(moments: &[Moments], width: u32, regions: &[u32], rho: &[f64], mask: Option<&[bool]>) -> Vec<Predicted> {
    let channels = channel_estimates(moments, width, regions);
    let (rel, tex) = rayon::join(|| relative_of(&channels), || mask.map(|m| albedo_of(moments, width, regions, m, &channels)));
    (0..moments.len())
        .into_par_iter()
        .map(|i| {
            let k = moments[i].k.max(1) as f64;
            let albedo = tex.as_ref().map_or(0.0, |t| (1.0 - rho[i]).max(0.0) * t[i] / k);
            Predicted { gathered: rho[i] * rel[i] / k, albedo }
        })
        .collect()
}

/// Per pixel in `mask`, one sample's albedo variance relative as the relative MSE weighs it: the mean over the RGB
/// channels of μ̂_c² (σ̂²_A,c / Â_c²) / (μ̂_c² + [`RELATIVE_EPSILON`]), with the pooled estimates of
/// [`allocation_estimates`] of the radiance (μ̂_c) and of the albedo (Â_c, σ̂²_A,c; `Moments::albedo`, `albedo2`);
/// 0 outside `mask`.
pub fn albedo_variances(moments: &[Moments], width: u32, regions: &[u32], mask: &[bool]) -> Vec<f64> {
    albedo_of(moments, width, regions, mask, &channel_estimates(moments, width, regions))
}

/// [`albedo_variances`] with the radiance's [`channel_estimates`] given.
fn albedo_of(moments: &[Moments], width: u32, regions: &[u32], mask: &[bool], channels: &[(Vec<f64>, Vec<f64>)]) -> Vec<f64> {
    let mut out = vec![0.0f64; moments.len()];
    let albedos: Vec<(Vec<f64>, Vec<f64>)> = (0..3).into_par_iter().map(|c| pooled_estimates(moments, width, regions, |m| (m.albedo[c], m.albedo2[c]))).collect();
    for (c, (va, ma)) in albedos.iter().enumerate() {
        let mu = &channels[c].1;
        for i in 0..out.len() {
            if mask[i] && ma[i] > 0.0 {
                out[i] += mu[i] * mu[i] * va[i] / (ma[i] * ma[i]) / (mu[i] * mu[i] + RELATIVE_EPSILON) / 3.0;
            }
        }
    }
    out
}

/// [`allocation_estimates`] of the quantity whose (sum, sum of squares) over a pixel's finite samples
/// `channel` gives.
fn pooled_estimates(moments: &[Moments], width: u32, regions: &[u32], channel: impl Fn(&Moments) -> (f64, f64) + Sync) -> (Vec<f64>, Vec<f64>) {
    let n = moments.len();
    let (w, h) = (width.max(1) as usize, n / width.max(1) as usize);
    // Per pixel: sum of squared deviations, degrees of freedom, sum, finite samples.
    let stats: Vec<[f64; 4]> = moments
        .par_iter()
        .map(|m| {
            let k = m.k as f64;
            let (sum, sum2) = channel(m);
            let ss = if m.k >= 2 { (sum2 - sum * sum / k).max(0.0) } else { 0.0 };
            [ss, m.k.saturating_sub(1) as f64, sum, k]
        })
        .collect();
    let add = |a: &mut [f64; 4], b: &[f64; 4]| (0..4).for_each(|c| a[c] += b[c]);
    let mut by_region: std::collections::HashMap<u32, [f64; 4]> = std::collections::HashMap::new();
    let mut image = [0.0; 4];
    for i in 0..n {
        add(by_region.entry(regions[i]).or_default(), &stats[i]);
        add(&mut image, &stats[i]);
    }
    let ratio = |a: f64, b: f64, fallback: f64| if b > 0.0 { a / b } else { fallback };
    let image = [ratio(image[0], image[1], 1.0), ratio(image[2], image[3], 0.0)];
    let kappa = VARIANCE_PRIOR_SAMPLES;
    (0..n)
        .into_par_iter()
        .map(|i| {
            let r = &by_region[&regions[i]];
            let (var_r, mean_r) = (ratio(r[0], r[1], image[0]), ratio(r[2], r[3], image[1]));
            let (x, y) = (i % w, i / w);
            let mut local = [0.0; 4];
            for yy in y.saturating_sub(VARIANCE_POOL)..(y + VARIANCE_POOL + 1).min(h) {
                for xx in x.saturating_sub(VARIANCE_POOL)..(x + VARIANCE_POOL + 1).min(w) {
                    let j = yy * w + xx;
                    if regions[j] == regions[i] {
                        add(&mut local, &stats[j]);
                    }
                }
            }
            let var_l = (local[0] + kappa * var_r) / (local[1] + kappa);
            let mean_l = (local[2] + kappa * mean_r) / (local[3] + kappa);
            let st = &stats[i];
            ((st[0] + kappa * var_l) / (st[1] + kappa), (st[2] + kappa * mean_l) / (st[3] + kappa))
        })
        .unzip()
}

/// Extra samples per pixel costing `budget` in all (Σ cost_p add_p = budget; `cost` per sample at each pixel)
/// that bring the counts towards the allocation minimising the summed relative variance at the new total
/// cost (Neyman with cost: minimising Σ s_p²/n_p at Σ c_p n_p fixed gives n_p ∝ s_p/√c_p, s_p² = v_p n_p the
/// per-sample relative variance of the reconstructed pixel), topping up only pixels below it. Proportional
/// to v_p alone, one pass would give a dominant pixel (a glint) n ∝ s² and the samples could not be taken
/// back; without the cost, a pixel whose samples cost 10× would take √10 times its share of the time.
fn neyman_top_up(v: &[f64], moments: &[Moments], cost: &[f64], budget: f64) -> Vec<f64> {
    let s: Vec<f64> = v.iter().zip(moments).map(|(&x, m)| (x * m.n.max(1) as f64).max(0.0).sqrt()).collect();
    let weight: f64 = s.iter().zip(cost).map(|(&si, &c)| si * c.sqrt()).sum();
    let total = moments.iter().zip(cost).map(|(m, &c)| m.n as f64 * c).sum::<f64>() + budget;
    let gap: Vec<f64> = (0..s.len()).map(|i| (total * s[i] / (cost[i].sqrt() * weight) - moments[i].n as f64).max(0.0)).collect();
    let gap_cost: f64 = gap.iter().zip(cost).map(|(g, c)| g * c).sum();
    if !(gap_cost > 0.0 && weight > 0.0) {
        let v_cost: f64 = v.iter().zip(cost).map(|(x, c)| x * c).sum();
        return v.iter().map(|x| budget * x / v_cost).collect();
    }
    gap.iter().map(|g| budget * g / gap_cost).collect()
}

/// Samples at the image's mean cost added to each pixel's timed ones when estimating its cost: with a few
/// samples (a path each, of random length) the own mean is noisy, and the allocation then favours the
/// pixels whose cost it under-estimates.
const COST_PRIOR_SAMPLES: f64 = 4.0;

/// Wall seconds one more sample costs at each pixel, from the passes' timings: each pixel's mean thread time
/// per timed sample ([`thread_seconds`]: CPU time, so the shares do not depend on where the threads were
/// descheduled) with [`COST_PRIOR_SAMPLES`] at the image's mean, then the median over its 3×3 neighbours in its
/// region (one path's length is random: the median drops a lone value), scaled so that the timed samples add
/// up to `seconds`, the passes' wall time (which counts the threads' parallelism and the machine's load).
fn pixel_costs(moments: &[Moments], width: u32, regions: &[u32], seconds: f64) -> Vec<f64> {
    let (all_seconds, all_timed) = moments.iter().fold((0.0, 0.0), |(s, t), m| (s + m.seconds, t + m.timed as f64));
    let mean = if all_timed > 0.0 && all_seconds > 0.0 { all_seconds / all_timed } else { 1.0 };
    let own: Vec<f64> = moments.par_iter().map(|m| (m.seconds + COST_PRIOR_SAMPLES * mean) / (m.timed as f64 + COST_PRIOR_SAMPLES)).collect();
    let c: Vec<f64> = (0..own.len()).into_par_iter().map(|i| region_median(&own, width, regions, i)).collect();
    let timed: f64 = c.iter().zip(moments).map(|(c, m)| c * m.timed as f64).sum();
    let samples: f64 = moments.iter().map(|m| m.timed as f64).sum();
    if timed > 0.0 {
        c.iter().map(|x| x * seconds / timed).collect()
    } else {
        vec![seconds / samples.max(1.0); own.len()]
    }
}

/// The median of `values` over pixel i's 3×3 neighbours in its region.
fn region_median(values: &[f64], width: u32, regions: &[u32], i: usize) -> f64 {
    let (w, h) = (width.max(1) as usize, values.len() / width.max(1) as usize);
    let (x, y) = (i % w, i / w);
    let mut nb = [0.0f64; 9];
    let mut n = 0;
    for yy in y.saturating_sub(1)..(y + 2).min(h) {
        for xx in x.saturating_sub(1)..(x + 2).min(w) {
            let j = yy * w + xx;
            if regions[j] == regions[i] {
                nb[n] = values[j];
                n += 1;
            }
        }
    }
    let nb = &mut nb[..n];
    nb.sort_by(|a, b| a.total_cmp(b));
    nb[n / 2]
}

/// Accepted level of the consistency check (`gather`: 0 the analysis's filter, 1 its deviation halved) from which a
/// pixel counts as narrowed in full in [`narrowed_weight`] (between 0 and it, in proportion).
pub const NARROWED_LEVEL: f32 = 0.5;

/// The weight `narrowed_error` gives a pixel at accepted `level` in the variance-driven passes: 1 where the gather keeps
/// the analysis's filter, `narrowed_error` from [`NARROWED_LEVEL`] on, linear between. Where the check narrows, the
/// error across renders is larger than the model's variance ρ σ̂²/k: the level a pixel picks changes between renders
/// (the mixture over levels adds the variance of the levels' means) and its bias² falls with the samples as the level
/// narrows, so it weighs like variance (helicopter, 3 seeds, 121–216 spp: (variance + bias²) / predicted 1.20 at
/// levels 0–0.25, 1.5–2.6 narrowed; `bench/equal_time/README.md`, "Session 15 (alloc15)").
pub fn narrowed_weight(level: f32, narrowed_error: f64) -> f64 {
    1.0 + (narrowed_error - 1.0) * (level / NARROWED_LEVEL).clamp(0.0, 1.0) as f64
}

/// [`reconstruction_factors`] of the reconstruction the render makes: of the demodulated samples with the texture-free
/// filters with `demodulate`, else of the samples with the plans' filters.
pub fn gather_factors(store: &SampleStore, moments: &[Moments], plans: &[PixelPlan], settings: &AdaptiveSettings, edges: Option<&EdgeClasses>, demodulate: Option<&Demodulation>) -> Vec<f64> {
    gather_factors_and_levels(store, moments, plans, settings, edges, demodulate).0
}

/// [`gather_factors`] and each pixel's accepted level of the consistency check.
pub fn gather_factors_and_levels(store: &SampleStore, moments: &[Moments], plans: &[PixelPlan], settings: &AdaptiveSettings, edges: Option<&EdgeClasses>, demodulate: Option<&Demodulation>) -> (Vec<f64>, Vec<f32>) {
    match demodulate {
        Some(dm) => {
            let (e, em) = demodulated(store, moments, &dm.mask);
            reconstruction_factors(&e, &em, &dm.filters, plans, settings, edges)
        }
        None => reconstruction_factors(store, moments, &plans.iter().map(|p| p.filter).collect::<Vec<_>>(), plans, settings, edges),
    }
}

/// What the reconstruction makes of each pixel's samples, from one gather (eq. 5.8 with the consistency
/// check, as the final reconstruction): per pixel the factor `ρ = Var(I_p) / (σ_p² / k_p)` by which the
/// gather's estimate has less (or more) variance than the pixel's own mean (1 where the gather's one-sample
/// variance σ_p² is 0). Between gathers the variance of the estimate is predicted as `ρ σ̂_p² / k_p` with the
/// current samples' variance σ̂_p² ([`allocation_estimates`]): a gather costs a few tenths of a second, a
/// pass can then be small.
///
/// `store`, `moments` and `filters` are the reconstruction's: the radiance's, or the demodulated ([`demodulated`],
/// with the texture-free filters): ρ is a ratio of variances, the same for the product with the pixel's albedo.
fn reconstruction_factors(store: &SampleStore, moments: &[Moments], filters: &[GaussianFilter], plans: &[PixelPlan], settings: &AdaptiveSettings, edges: Option<&EdgeClasses>) -> (Vec<f64>, Vec<f32>) {
    let regions: Vec<u32> = plans.iter().map(|p| p.region).collect();
    let var = sample_variances(moments, store.width, &regions);
    let (gathered, levels) = reconstruct_with_edges(store, filters, settings.max_filter_radius, Some(&regions), Some(&var), edges, settings.fit, settings.level_cost, settings.across);
    let rho = gathered
        .into_iter()
        .zip(var.iter().zip(moments))
        .map(|((_, v), (&s2, m))| {
            let own = s2 / m.k.max(1) as f64;
            if own > 0.0 && v.is_finite() {
                v / own
            } else {
                1.0
            }
        })
        .collect();
    (rho, levels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(extra: &str) -> Scene {
        scene_with_seed(extra, 0)
    }

    fn scene_with_seed(extra: &str, seed: u32) -> Scene {
        let xml = format!(
            r#"<scene version="3.0.0">
                <integrator type="path"/>
                <sensor type="perspective"><float name="fov" value="40"/>
                    <sampler type="independent"><integer name="sample_count" value="4"/><integer name="seed" value="{seed}"/></sampler>
                    <film type="hdrfilm"><integer name="width" value="12"/><integer name="height" value="8"/></film>
                </sensor>
                {extra}
            </scene>"#
        );
        crate::scene::builder::load_str(&xml, std::path::Path::new("."), &[]).unwrap()
    }

    fn plans(density: impl Fn(usize) -> f64, n: usize) -> Vec<PixelPlan> {
        let f = GaussianFilter::new(&[[0.05, 0.0], [0.0, 0.05]], 4.0);
        (0..n).map(|i| PixelPlan { density: density(i), filter: f, region: 0 }).collect()
    }

    #[test]
    fn counts_follow_the_plan_and_a_constant_scene_reconstructs_exactly() {
        let s = scene(r#"<emitter type="constant"><rgb name="radiance" value="0.5, 1, 2"/></emitter>"#);
        let inner = s.integrator.sampling().unwrap();
        let p = plans(|i| 0.3 + (i % 7) as f64, 96);
        let settings = AdaptiveSettings { min_spp: 1, max_spp: 5, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let r = sample_radiance(&s, inner, &p, &SampleOptions { keep_samples: true, ..SampleOptions::new(settings, &RenderOptions::default(), &s.sampler) }, None);
        let density: Vec<f64> = p.iter().map(|q| q.density).collect();
        assert_eq!(r.spp, allocate(&density, 12, 1, 5, s.sampler.seed()));
        assert_eq!(r.store.len() as u32, r.spp.iter().sum::<u32>());
        for y in 0..8 {
            for x in 0..12 {
                assert_eq!(r.store.count(x, y), r.spp[(y * 12 + x) as usize]);
            }
        }
        // Every sample lies in its pixel (crop coordinates).
        for i in 0..96usize {
            let (x, y) = ((i % 12) as f32, (i / 12) as f32);
            assert_eq!(r.store.kept(i).len() as u32, r.spp[i], "every sample kept");
            for k in r.store.kept(i) {
                let q = r.store.pos(k);
                assert!(q[0] >= x && q[0] < x + 1.0 && q[1] >= y && q[1] < y + 1.0);
            }
        }
        let img = reconstruct_image(&r, &p, &settings);
        assert!(img.iter().all(|c| (c.r - 0.5).abs() < 1e-5 && (c.g - 1.0).abs() < 1e-5 && (c.b - 2.0).abs() < 1e-5));
        assert_eq!(r.rejected, 0);
    }

    #[test]
    fn the_store_of_sums_is_the_store_of_every_sample_bit_for_bit() {
        // The gather reads per-pixel counts, mean positions and sums. Accumulated pass by pass in the moments they
        // must equal those of the store of every sample (`from_pixels`, the store kept until session 12) exactly:
        // the images at a fixed seed do not change. Noisy values (BlueNoise), several passes under a budget (passes
        // append to each pixel's sums), and a plan of varying density.
        let s = scene("");
        let narrow = GaussianFilter::new(&[[10.0, 0.0], [0.0, 10.0]], 4.0);
        let p: Vec<PixelPlan> = (0..96).map(|i| PixelPlan { density: 1.0 + (i % 5) as f64, filter: narrow, region: (i % 12 >= 6) as u32 }).collect();
        let settings = AdaptiveSettings { min_spp: 2, max_spp: 6, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let opts = RenderOptions { time_budget: Some(0.3), ..RenderOptions::default() };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let all = pool.install(|| sample_radiance(&s, &BlueNoise, &p, &SampleOptions { keep_samples: true, ..SampleOptions::new(settings, &opts, &s.sampler) }, None));
        assert!(all.rounds.len() >= 3, "several passes: {}", all.rounds.len());
        let st = &all.store;
        let pixels: Vec<Vec<([f32; 2], Color)>> = (0..96).map(|i| st.kept(i).map(|k| (st.pos(k), st.value(k))).collect()).collect();
        let every = SampleStore::from_pixels(12, 8, pixels);
        assert_eq!(st.offsets, every.offsets);
        assert_eq!(st.len(), every.len());
        assert!(st.mean_pos == every.mean_pos && st.sum == every.sum, "sums differ from the samples'");
        // Without `keep_samples` nothing is kept one by one, and at a fixed count the sums are the same.
        let fixed = RenderOptions::default();
        let a = sample_radiance(&s, &BlueNoise, &p, &SampleOptions { keep_samples: true, ..SampleOptions::new(settings, &fixed, &s.sampler) }, None);
        let b = sample_radiance(&s, &BlueNoise, &p, &SampleOptions::new(settings, &fixed, &s.sampler), None);
        assert!(b.store.x.is_empty() && b.store.r.is_empty() && b.store.kept(5).is_empty());
        assert!(a.store.offsets == b.store.offsets && a.store.mean_pos == b.store.mean_pos && a.store.sum == b.store.sum);
    }

    #[test]
    fn scaled_moments_are_the_moments_of_the_scaled_samples() {
        // `demodulated` scales each channel by 1 / albedo from the per-pixel sums: the luminance's sum and sum of
        // squares must be those of the scaled samples (to rounding: relative 1e-12).
        let mut rng = 0x2545f4914f6cdd1du64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        let sc = [1.0 / 0.3, 1.0 / 0.9, 2.5];
        let (mut m, mut direct) = (Moments::default(), Moments::default());
        for _ in 0..50 {
            let c = crate::math::color::rgb(3.0 * next(), next(), 0.1 * next());
            m.add(c);
            let d = [c.r as f64 * sc[0], c.g as f64 * sc[1], c.b as f64 * sc[2]];
            let l: f64 = (0..3).map(|k| crate::math::color::LUMINANCE[k] as f64 * d[k]).sum();
            direct.sum += l;
            direct.sum2 += l * l;
        }
        let e = m.scaled(sc);
        assert!((e.sum - direct.sum).abs() < 1e-12 * direct.sum, "{} vs {}", e.sum, direct.sum);
        assert!((e.sum2 - direct.sum2).abs() < 1e-12 * direct.sum2, "{} vs {}", e.sum2, direct.sum2);
        assert!((e.rgb[0] - m.rgb[0] * sc[0]).abs() < 1e-12 * e.rgb[0]);
    }

    /// A constant sky (0.5, 1, 2) that every ray misses into, 96 pixels' plans, their filters as texture-free ones
    /// (every pixel demodulated), and settings with `min_spp` up to 5 samples.
    fn constant_sky_demodulated(min_spp: u32) -> (Scene, Vec<PixelPlan>, Demodulation, AdaptiveSettings) {
        let s = scene(r#"<emitter type="constant"><rgb name="radiance" value="0.5, 1, 2"/></emitter>"#);
        let p = plans(|i| 0.3 + (i % 7) as f64, 96);
        let free = Demodulation { filters: p.iter().map(|q| q.filter).collect(), mask: vec![true; 96] };
        let settings = AdaptiveSettings { min_spp, max_spp: 5, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        (s, p, free, settings)
    }

    #[test]
    fn the_constant_scene_stays_exact_when_demodulated() {
        // Every ray misses (albedo 1): the demodulated radiance is the radiance, the product exact.
        let (s, p, free, settings) = constant_sky_demodulated(1);
        let inner = s.integrator.sampling().unwrap();
        let r = sample_radiance(&s, inner, &p, &SampleOptions { demodulate: Some(&free), ..SampleOptions::new(settings, &RenderOptions::default(), &s.sampler) }, None);
        assert!(r.demodulated && r.moments.iter().all(|m| m.albedo == [m.k as f64; 3]), "misses have albedo 1");
        let (img, _) = reconstruct_image_demodulated(&r, &p, &free, &settings, None);
        assert!(img.iter().all(|c| (c.r - 0.5).abs() < 1e-5 && (c.g - 1.0).abs() < 1e-5 && (c.b - 2.0).abs() < 1e-5), "{img:?}");
    }

    #[test]
    fn the_albedo_is_taken_only_in_the_demodulated_pixels_and_the_others_albedo_is_never_read() {
        // Left region demodulated, right not: the right pixels' samples skip the albedo (white), the samples are the same
        // as with every albedo taken, and the reconstruction, its gather factors and the predicted variances do not
        // change when the right pixels get the albedos they would have had (the passes before session 18 took them).
        let s = scene("");
        let wide = GaussianFilter::new(&[[0.005, 0.0], [0.0, 0.005]], 4.0);
        let p: Vec<PixelPlan> = (0..96).map(|i| PixelPlan { density: 3.0 + (i % 5) as f64, filter: wide, region: (i % 12 >= 6) as u32 }).collect();
        let settings = constant_sky_demodulated(2).3;
        let free = Demodulation { filters: p.iter().map(|q| q.filter).collect(), mask: (0..96).map(|i| i % 12 < 6).collect() };
        let every = Demodulation { mask: vec![true; 96], ..free.clone() };
        let inner = TexturedLight { noise: 0.5 };
        let run = |d: &Demodulation| sample_radiance(&s, &inner, &p, &SampleOptions { demodulate: Some(d), ..SampleOptions::new(settings, &RenderOptions::default(), &s.sampler) }, None);
        let (r, all) = (run(&free), run(&every));
        for (i, (m, a)) in r.moments.iter().zip(&all.moments).enumerate() {
            assert!(m.k > 0 && (m.k, m.rgb, m.rgb2, m.pos) == (a.k, a.rgb, a.rgb2, a.pos), "pixel {i}: the same samples");
            if free.mask[i] {
                assert!(m.albedo == a.albedo && m.albedo != [m.k as f64; 3], "pixel {i}: its albedos are taken");
            } else {
                assert!(m.albedo == [m.k as f64; 3] && m.albedo2 == [m.k as f64; 3], "pixel {i}: white, not taken");
            }
        }
        let mut before = r.clone();
        for (m, a) in before.moments.iter_mut().zip(&all.moments) {
            (m.albedo, m.albedo2) = (a.albedo, a.albedo2);
        }
        assert_eq!(reconstruct_image_demodulated(&r, &p, &free, &settings, None), reconstruct_image_demodulated(&before, &p, &free, &settings, None));
        let factors = |x: &RadianceSamples| gather_factors_and_levels(&x.store, &x.moments, &p, &settings, None, Some(&free));
        assert_eq!(factors(&r), factors(&before));
        let regions: Vec<u32> = p.iter().map(|q| q.region).collect();
        let rho = factors(&r).0;
        let predicted = |x: &RadianceSamples| predicted_variances(&x.moments, 12, &regions, &rho, Some(&free.mask));
        let v = predicted(&r);
        assert!(v.iter().zip(&free.mask).all(|(v, &on)| on || v.albedo == 0.0) && v.iter().any(|v| v.albedo > 0.0), "albedo variances where demodulated");
        assert_eq!(predicted(&r), predicted(&before));
    }

    #[test]
    fn initial_samples_keep_their_albedos_when_demodulated() {
        // Two initial samples per pixel (the covariance paths) of albedo 0.5 and radiance 0.5 L, then misses (albedo 1,
        // radiance L): the albedo sums add up, the pass stays demodulated, every pixel's lighting is L and its image its
        // mean albedo times L, (k − 1)/k · L (without the albedos the gather would mix the pixels' different means).
        let (s, p, free, settings) = constant_sky_demodulated(3);
        let inner = s.integrator.sampling().unwrap();
        let l = crate::math::color::rgb(0.5, 1.0, 2.0);
        let h = l * 0.5;
        let pixels = (0..96).map(|i| ((i % 12) as f32, (i / 12) as f32)).map(|(x, y)| vec![([x + 0.25, y + 0.5], h), ([x + 0.75, y + 0.5], h)]).collect();
        let init = InitialSamples { used: vec![2; 96], pixels, rejected: 0, albedo: vec![[1.0; 3]; 96], albedo2: vec![[0.5; 3]; 96] };
        let opts = RenderOptions::default();
        let r = sample_radiance(&s, inner, &p, &SampleOptions { demodulate: Some(&free), ..SampleOptions::new(settings, &opts, &s.sampler) }, Some(init));
        assert!(r.demodulated);
        assert!(r.moments.iter().all(|m| m.k >= 3 && m.albedo == [m.k as f64 - 1.0; 3]), "2 × 0.5 + (k − 2) × 1");
        assert!(r.moments.iter().any(|m| m.k != r.moments[0].k), "the pixels' counts differ");
        let (img, _) = reconstruct_image_demodulated(&r, &p, &free, &settings, None);
        for (c, m) in img.iter().zip(&r.moments) {
            let a = (m.k as f32 - 1.0) / m.k as f32;
            assert!((c.r - 0.5 * a).abs() < 1e-5 && (c.g - a).abs() < 1e-5 && (c.b - 2.0 * a).abs() < 1e-5, "{c:?}, k {}", m.k);
        }
    }

    /// Radiance `E · A(x)` of a texture A varying along the film's x within and across pixels (period ≈ 7 pixels)
    /// under lighting E = 2 (× 1 ± `noise`, a fair coin per sample), with the albedo A as the demodulation albedo.
    #[derive(Debug)]
    struct TexturedLight {
        noise: f32,
    }

    impl TexturedLight {
        fn albedo(ray: &crate::sensors::SensorRay) -> f32 {
            0.5 + 0.4 * (15.0 * ray.ray.d.x / ray.ray.d.z).sin()
        }
    }

    impl SamplingIntegrator for TexturedLight {
        fn li(&self, _: &Scene, ray: &crate::sensors::SensorRay, sampler: &mut Sampler, _: &mut RayStats, _: &mut [f32]) -> Color {
            let z = if sampler.next_1d() < 0.5 { 1.0 } else { -1.0 };
            Color::splat(2.0 * Self::albedo(ray) * (1.0 + self.noise * z))
        }
        fn li_albedo(&self, s: &Scene, ray: &crate::sensors::SensorRay, sm: &mut Sampler, st: &mut RayStats, a: &mut [f32]) -> (Color, Color) {
            (self.li(s, ray, sm, st, a), Color::splat(Self::albedo(ray)))
        }
    }

    /// 16 samples per pixel of `TexturedLight { noise }` with a wide filter (std 3.2 px) as both filters; per pixel the
    /// error of the demodulated and of the plain reconstruction against `2 Ā_p` (Ā_p: the mean albedo at the pixel's
    /// own sample positions, what its own mean converges to given those positions), and their levels.
    fn textured_light(noise: f32) -> ([Vec<f64>; 2], [Vec<f32>; 2]) {
        let s = scene("");
        let wide = GaussianFilter::new(&[[0.005, 0.0], [0.0, 0.005]], 4.0);
        let p: Vec<PixelPlan> = (0..96).map(|_| PixelPlan { density: 16.0, filter: wide, region: 0 }).collect();
        let free = Demodulation { filters: p.iter().map(|q| q.filter).collect(), mask: vec![true; 96] };
        let settings = AdaptiveSettings { min_spp: 16, max_spp: 16, max_filter_radius: 8.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let r = sample_radiance(&s, &TexturedLight { noise }, &p, &SampleOptions { demodulate: Some(&free), ..SampleOptions::new(settings, &RenderOptions::default(), &s.sampler) }, None);
        let target: Vec<f64> = r.moments.iter().map(|m| 2.0 * m.albedo[1] / m.k as f64).collect();
        let err = |img: &[Color]| img.iter().zip(&target).map(|(c, t)| (c.g as f64 - t) / t).collect::<Vec<f64>>();
        let (demod, dl) = reconstruct_image_demodulated(&r, &p, &free, &settings, None);
        let (plain, pl) = reconstruct_image_and_levels(&r, &p, &settings);
        ([err(&demod), err(&plain)], [dl, pl])
    }

    #[test]
    fn regions_are_demodulated_whole_where_half_their_pixels_saw_a_texture() {
        let regions = [0, 0, 0, 0, 1, 1, 1, 2, 2, 3];
        let textured = [true, true, false, false, true, false, false, false, false, true];
        assert_eq!(demodulated_regions(&textured, &regions), [true, true, true, true, false, false, false, false, false, true]);
    }

    #[test]
    fn a_texture_under_constant_light_is_reconstructed_exactly_when_demodulated() {
        // Demodulated, every pixel's lighting is Σ L_s / Σ A_s = 2 to rounding, its gather keeps the wide filter
        // (level 0) and the product is 2 Ā_p: the texture takes no blur. The radiance's own gather sees the texture
        // against the pixel's samples and narrows its filter (most pixels fall back to their own mean).
        let ([d, b], [dl, bl]) = textured_light(0.0);
        let worst = |e: &[f64]| e.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let narrowed = bl.iter().filter(|&&l| l > 0.0).count();
        println!("largest relative error: demodulated {:.2e}, plain {:.2e}; plain narrowed in {narrowed} of 96 pixels", worst(&d), worst(&b));
        assert!(worst(&d) < 1e-5, "demodulated: {}", worst(&d));
        assert!(dl.iter().all(|&l| l == 0.0), "the lighting keeps the wide filter: {dl:?}");
        assert!(narrowed > 48, "the texture narrows the plain gather: {bl:?}");
    }

    #[test]
    fn noisy_light_on_a_texture_is_averaged_over_the_wide_filter_when_demodulated() {
        // Lighting 2 (1 ± 0.5): one sample's relative error 0.5, the own mean's 0.125 over 16 samples. Demodulated,
        // the lighting is gathered over the wide filter (≈ 60 pixels, error ≈ 0.02), the texture kept per pixel; the
        // plain gather must narrow on the texture and keeps most of the noise. Deterministic seeds; asserted: the
        // demodulated RMS error below 0.4 of the plain's.
        let ([d, b], _) = textured_light(0.5);
        let rms = |e: &[f64]| (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
        println!("RMS relative error: demodulated {:.4}, plain {:.4}", rms(&d), rms(&b));
        assert!(rms(&d) < 0.4 * rms(&b), "demodulated {} vs plain {}", rms(&d), rms(&b));
    }

    #[test]
    fn a_time_budget_first_fills_the_plan_then_adds_samples_where_the_variance_is() {
        // Several seeds: the background must keep its plan whatever the noise pattern. Seed 4 failed before
        // pixels touching another region diagonally were isolated: the background pixel holding the plane's
        // corner drew plane samples and its variance fed its neighbours' gathers.
        for seed in 0..6 {
            time_budget_case(seed);
        }
    }

    fn time_budget_case(seed: u32) {
        // Left: a finely checkered diffuse plane facing the camera (variance within each pixel); right:
        // the constant background (none).
        let s = scene_with_seed(
            r#"<emitter type="constant"><rgb name="radiance" value="0.5"/></emitter>
               <shape type="rectangle"><transform name="to_world"><rotate y="1" angle="180"/><scale value="0.6"/><translate x="-0.7" z="3"/></transform>
                   <bsdf type="diffuse"><texture type="checkerboard" name="reflectance">
                       <transform name="to_uv"><scale value="37"/></transform></texture></bsdf></shape>"#,
            seed,
        );
        let inner = s.integrator.sampling().unwrap();
        // The integrator's regions: the gather (and so the variance of the estimate) stays on each side.
        let regions = super::super::regions::primary_regions(&s);
        let p: Vec<PixelPlan> = plans(|_| 2.0, 96).into_iter().zip(&regions).map(|(q, &region)| PixelPlan { region, ..q }).collect();
        let settings = AdaptiveSettings { min_spp: 1, max_spp: 2, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let opts = RenderOptions { time_budget: Some(1.5), ..RenderOptions::default() };
        let r = sample_radiance(&s, inner, &p, &SampleOptions::new(settings, &opts, &s.sampler), None);
        assert!(r.spp.iter().all(|&n| n >= 2), "the plan is filled first");
        let hit = |x: f32, y: f32| {
            let sr = s.sensor.sample_ray(vec2(x, y), vec2(0.5, 0.5), 0.0);
            s.intersect(&sr.ray, sr.t_min, &mut RayStats::default()).is_some()
        };
        let corners = |x: u32, y: u32| [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)].iter().filter(|c| hit(x as f32 + c.0, y as f32 + c.1)).count();
        let (mut on, mut off) = ((0u64, 0u64), (0u64, 0u64));
        for y in 0..8 {
            for x in 0..12 {
                let n = r.spp[(y * 12 + x) as usize] as u64;
                match corners(x, y) {
                    4 => on = (on.0 + n, on.1 + 1),
                    0 => off = (off.0 + n, off.1 + 1),
                    _ => {}
                }
            }
        }
        assert!(on.1 > 0 && off.1 > 0, "both regions present");
        let (m_on, m_off) = (on.0 as f64 / on.1 as f64, off.0 as f64 / off.1 as f64);
        // The constant background's estimate has zero variance: it keeps its planned 2; the plane gets the
        // rest.
        assert!(m_off < 2.5 && m_on > 4.0, "seed {seed}: mean spp on the noisy plane {m_on}, on the background {m_off}");
    }

    // Known failure (issue 6, measured 14:00 UTC): pixels 1-2 columns from the wire, which never see it,
    // get 10^4-10^5 spp. Their estimate gathers the wire pixels' samples at a small weight, so its variance
    // w^2 n_wire var_wire / W^2 is real, but it grows as the wire columns get samples and only the wire
    // columns' samples cause it; allocating in proportion to each pixel's own estimate's variance feeds the
    // wrong pixels. Fix direction: attribute each estimate's variance to the pixels whose samples cause it.
    // Tried (session 5, commit 29cdfba, reverted): crediting Var(I_p) to the pixels q in p's filter by the
    // terms n_q w_pq^2 var_q / W_p^2 makes this test pass, but at equal time (--time 8, half resolution,
    // 2 seeds) the relative MSE rose: helicopter 3.0e-3/2.6e-3 -> 4.4e-3/8.9e-3, snooker 3.6e-3/2.4e-3 ->
    // 1.4e-2/2.6e-1. The credited pixel (a glint, the wire) takes all the samples and then outweighs its
    // unchecked neighbours' own samples in their gathers (the gather weighs samples, not pixels), so their
    // estimates drift towards it. Capping unchecked pixels at CONSISTENCY_MIN_SAMPLES per pass does not fix
    // this test either: once checked, the quiet neighbours keep a filter that gathers wire samples.
    // Session 6 (the gather now weighs pixel means, so a credited pixel no longer outweighs its
    // neighbours): allocating by `gather::variance_credit` passes this test but raised the error at
    // --time 8 (4 seeds): helicopter 7.05e-4 -> 7.39e-4, snooker 5.22e-4 -> 7.97e-4 (the glint is credited
    // the variance of every estimate it is in). A cap or the marginal gain with dilution: not tried.
    #[test]
    #[ignore = "known: variance-driven passes feed quiet pixels that gather a noisy neighbour (issue 6)"]
    fn a_wire_between_pixel_centres_does_not_pour_samples_into_its_quiet_neighbours() {
        // A thin vertical wire at x = 0 between the centres of columns 5 and 6 (no central ray hits it: one
        // region). Columns 5 and 6 hold wire samples; the others never do (zero variance), yet their
        // unchecked filters (fewer than CONSISTENCY_MIN_SAMPLES own samples) gather the wire's.
        let s = scene(
            r#"<emitter type="constant"><rgb name="radiance" value="0.5"/></emitter>
               <shape type="rectangle"><transform name="to_world"><rotate y="1" angle="180"/><scale x="0.015" y="0.6"/><translate z="3"/></transform>
                   <bsdf type="diffuse"/></shape>"#,
        );
        let inner = s.integrator.sampling().unwrap();
        let regions = super::super::regions::primary_regions(&s);
        assert!(regions.iter().all(|&r| r == 0), "no central ray hits the wire: {regions:?}");
        let p = plans(|_| 2.0, 96);
        let settings = AdaptiveSettings { min_spp: 1, max_spp: 2, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let opts = RenderOptions { time_budget: Some(1.0), ..RenderOptions::default() };
        let r = sample_radiance(&s, inner, &p, &SampleOptions::new(settings, &opts, &s.sampler), None);
        let cap = super::super::gather::CONSISTENCY_MIN_SAMPLES as u32;
        let (mut wire, mut wire_px) = (0u64, 0u64);
        for y in 0..8usize {
            for x in 0..12usize {
                let n = r.spp[y * 12 + x];
                if x == 5 || x == 6 {
                    wire += n as u64;
                    wire_px += 1;
                } else {
                    // Once checked (CONSISTENCY_MIN_SAMPLES own samples, all equal) the filter is rejected
                    // and the pixel's estimate has no variance.
                    assert!(n <= cap, "pixel ({x}, {y}) without wire samples got {n} spp: {:?}", r.spp);
                }
            }
        }
        assert!(wire as f64 / wire_px as f64 > 2.0 * cap as f64, "the wire's columns get the budget: {:?}", r.spp);
    }

    #[test]
    fn a_glint_gets_its_neyman_share_of_a_pass_not_all_of_it() {
        // One pixel with 100× the per-sample deviation of 1000 others, 10 samples each, 10 000 to add. The
        // summed variance Σ s²/n at the new total is least at n ∝ s: the glint's target is 20 010·100/1100
        // ≈ 1819 (1809 more), the others' 18.2 (8.2 more). In proportion to v = s²/n it would take 9090.
        let mut v = vec![0.1; 1001];
        v[0] = 1000.0;
        let moments = vec![Moments { n: 10, k: 10, ..Moments::default() }; 1001];
        let add = neyman_top_up(&v, &moments, &vec![1.0; 1001], 1e4);
        let total: f64 = add.iter().sum();
        assert!((total - 1e4).abs() < 1e-6, "{total}");
        let expect_glint = 20_010.0 * 100.0 / 1100.0 - 10.0;
        assert!((add[0] - expect_glint).abs() < 1e-6 * expect_glint, "glint {} vs {expect_glint}", add[0]);
        assert!((add[1] - (1e4 - expect_glint) / 1000.0).abs() < 1e-9, "other {}", add[1]);
        // A pixel already above its share (the same s = 100 at 5000 samples: v = 2) gets nothing.
        let mut m2 = moments.clone();
        m2[0].n = 5000;
        v[0] = 2.0;
        let add2 = neyman_top_up(&v, &m2, &vec![1.0; 1001], 1e4);
        assert_eq!(add2[0], 0.0);
    }

    /// Radiance 10 with probability 1/10, else 0, at every pixel (mean 1: a floor lit through rare paths).
    #[derive(Debug)]
    struct RareLight;

    impl SamplingIntegrator for RareLight {
        fn li(&self, _: &Scene, _: &crate::sensors::SensorRay, sampler: &mut Sampler, _: &mut RayStats, _: &mut [f32]) -> Color {
            Color::splat(if sampler.next_1d() < 0.1 { 10.0 } else { 0.0 })
        }
    }

    /// Renders the 12×8 film with `RareLight` (narrow filters: each estimate is its pixel's own mean) at
    /// `min_spp` = max_spp = the plan, for `seconds`; returns (pixels left black, spp per pixel, variance-driven
    /// passes).
    fn rarely_lit(min_spp: u32, seconds: f64) -> (usize, Vec<u32>, u32) {
        let s = scene("");
        let narrow = GaussianFilter::new(&[[10.0, 0.0], [0.0, 10.0]], 4.0);
        let p: Vec<PixelPlan> = (0..96).map(|_| PixelPlan { density: 1.0, filter: narrow, region: 0 }).collect();
        let settings = AdaptiveSettings { min_spp, max_spp: min_spp, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let opts = RenderOptions { time_budget: Some(seconds), ..RenderOptions::default() };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let r = pool.install(|| sample_radiance(&s, &RareLight, &p, &SampleOptions::new(settings, &opts, &s.sampler), None));
        let st = &r.store;
        // Samples are 0 or 10: a pixel is black when its sum is 0.
        let zero = (0..96).filter(|&i| st.sum[i] == [0.0; 3]).count();
        (zero, r.spp, r.rounds.iter().filter(|r| r.variance).count() as u32)
    }

    #[test]
    fn rarely_lit_pixels_are_not_left_black_at_two_first_samples() {
        // With 2 first samples a pixel is all zeros with probability 0.81, its own variance estimate 0, and so
        // was the median of its 3×3 neighbours' that the allocation used until session 7 (each non-zero with
        // probability 0.19): the variance-driven passes never returned to it and it stayed black (82 of 96
        // pixels at min_spp 2; `DEFAULT_MIN_SPP` was 16 for this). The pooled 5×5 variance counts the
        // neighbours' rare samples, so every pixel is sampled on. Deterministic seeds.
        for min_spp in [2, super::super::DEFAULT_MIN_SPP] {
            let (zero, spp, passes) = rarely_lit(min_spp, 0.5);
            println!("min_spp {min_spp}: {zero} of 96 pixels black, fewest samples {:?}, {passes} variance passes", spp.iter().min());
            assert_eq!(zero, 0, "min_spp {min_spp}: no pixel left black");
        }
    }

    #[test]
    fn a_pixel_whose_first_samples_all_missed_the_light_gets_its_share() {
        // Every pixel has the same radiance distribution (10 with probability 1/10), so the allocation that
        // minimises the summed relative variance gives every pixel the same count. A pixel whose first 2
        // samples were both 0 (81 % of them) must still end with a third of the mean count (0.92 alone; 0.82,
        // 0.90, 0.93 with the lib suite beside it; 0.80–0.95 in 6 runs beside 6 busy loops, where wall-time
        // costs gave 0.24–0.90: a pixel whose thread was descheduled looked costly). The passes
        // are rounds (each at most half the sampling time so far), so a pixel under-estimated in one round is
        // corrected in the next: at least two of them (8–10 idle, 7–9 beside 4 busy loops; the count of all
        // passes, asserted ≥ 5 until session 11, fell to 4 once inside the loaded suite). The code before session 7 (3×3 median of the sample variances, one pass of
        // at least ten gathers' time; sampling.rs of 29d0fc4 with this test) fails it: fewest 2 of mean
        // 114 772, 82 of 96 pixels kept their 2 samples (and black), the other 14 got ~786 000 each.
        let (zero, spp, passes) = rarely_lit(2, 1.0);
        let mean = spp.iter().map(|&n| n as f64).sum::<f64>() / spp.len() as f64;
        let fewest = spp.iter().copied().min().unwrap_or(0) as f64;
        println!("mean spp {mean:.0}, fewest {fewest}, {passes} variance passes, {zero} black");
        assert!(mean > 200.0, "the budget was spent: {mean}");
        assert!(passes >= 2, "variance-driven passes come in rounds: {passes} passes");
        assert!(fewest >= mean / 3.0, "fewest {fewest} of mean {mean:.0}: {spp:?}");
    }

    #[test]
    fn pooled_estimates_count_the_rare_samples_of_the_neighbours() {
        // 12×8, one region: every fifth pixel has samples {10, 0} (sum of squared deviations 50), the others
        // {0, 0}: the true one-sample variance is 9 everywhere (10 with probability 0.1 gives 100·0.1·0.9).
        let lit = Moments { n: 2, k: 2, sum: 10.0, sum2: 100.0, ..Moments::default() };
        let dark = Moments { n: 2, k: 2, ..Moments::default() };
        let moments: Vec<Moments> = (0..96).map(|i| if i % 5 == 0 { lit } else { dark }).collect();
        let regions = vec![0u32; 96];
        let (var, mean) = allocation_estimates(&moments, 12, &regions);
        let median = sample_variances(&moments, 12, &regions);
        for i in (0..96).filter(|i| i % 5 != 0) {
            // Pooled over 5×5 (4–6 lit pixels of 15–25): τ ≈ 10, the dark pixel's estimate 8/9 of it.
            assert!(var[i] > 3.0 && var[i] < 27.0, "pixel {i}: variance {} (true 9)", var[i]);
            assert!(mean[i] > 0.3 && mean[i] < 3.0, "pixel {i}: mean {} (true 1)", mean[i]);
        }
        let zeros = (0..96).filter(|&i| i % 5 != 0 && median[i] == 0.0).count();
        assert!(zeros > 40, "the 3×3 median used before leaves most dark pixels at 0 ({zeros} of 76)");
        // A constant region keeps variance 0 next to a noisy one; its mean is its own.
        let regions: Vec<u32> = (0..96).map(|i| (i % 12 >= 6) as u32).collect();
        let moments: Vec<Moments> =
            (0..96).map(|i| if i % 12 >= 6 { Moments { n: 4, k: 4, sum: 2.0, sum2: 1.0, ..Moments::default() } } else { moments[i] }).collect();
        let (var, mean) = allocation_estimates(&moments, 12, &regions);
        assert!((0..96).filter(|i| i % 12 >= 6).all(|i| var[i] == 0.0 && (mean[i] - 0.5).abs() < 1e-12), "{var:?} {mean:?}");
    }

    /// Grey 0.5 whose blue channel alone is 0.5 ± `BLUE_NOISE` where the ray goes to the left (x < 0), and grey
    /// 0.5 ± 0.072169 `BLUE_NOISE` in all three channels to the right: the same luminance mean and variance on
    /// both halves (Rec. 709 weighs blue by 0.072169), but per channel the left half's relative variance is
    /// (1/3) / 0.072169² / 3 ≈ 21 times the right's.
    #[derive(Debug)]
    struct BlueNoise;

    const BLUE_NOISE: f32 = 0.4;

    impl SamplingIntegrator for BlueNoise {
        fn li(&self, _: &Scene, ray: &crate::sensors::SensorRay, sampler: &mut Sampler, _: &mut RayStats, _: &mut [f32]) -> Color {
            let z = if sampler.next_1d() < 0.5 { 1.0 } else { -1.0 };
            if ray.ray.d.x < 0.0 {
                crate::math::color::rgb(0.5, 0.5, 0.5 + BLUE_NOISE * z)
            } else {
                Color::splat(0.5 + 0.072169 * BLUE_NOISE * z)
            }
        }
    }

    /// Left (ray d.x < 0): a texture whose albedo is 0.2 or 1 at random under constant lighting 1 (L = A: all the noise is
    /// the albedo's); right: albedo 0.6 under lighting 1/3 or 5/3 (L = 0.6 E: all the noise is the lighting's). The same
    /// radiance on both sides, 0.2 or 1 at random: only the albedo tells them apart.
    #[derive(Debug)]
    struct TextureOrLight;

    impl SamplingIntegrator for TextureOrLight {
        fn li(&self, scene: &Scene, ray: &crate::sensors::SensorRay, sampler: &mut Sampler, stats: &mut RayStats, aovs: &mut [f32]) -> Color {
            self.li_albedo(scene, ray, sampler, stats, aovs).0
        }
        fn li_albedo(&self, _: &Scene, ray: &crate::sensors::SensorRay, sampler: &mut Sampler, _: &mut RayStats, _: &mut [f32]) -> (Color, Color) {
            let u = sampler.next_1d();
            if ray.ray.d.x < 0.0 {
                let a = Color::splat(if u < 0.5 { 0.2 } else { 1.0 });
                (a, a)
            } else {
                (Color::splat(if u < 0.5 { 0.2 } else { 1.0 }), Color::splat(0.6))
            }
        }
    }

    /// The sides of the 12×8 film for [`TextureOrLight`] (true: left) and its plans: one region per side, wide filters
    /// (a deviation of 2.25 pixels).
    fn texture_or_light_plans(s: &Scene, density: f64) -> (Vec<bool>, Vec<PixelPlan>) {
        let left: Vec<bool> = (0..96u32).map(|i| s.sensor.sample_ray(vec2((i % 12) as f32 + 0.5, (i / 12) as f32 + 0.5), vec2(0.5, 0.5), 0.0).ray.d.x < 0.0).collect();
        assert_eq!(left.iter().filter(|&&c| c).count(), 48, "half the film is on the left");
        let wide = GaussianFilter::new(&[[0.005, 0.0], [0.0, 0.005]], 4.0);
        let p = (0..96).map(|i| PixelPlan { density, filter: wide, region: left[i] as u32 }).collect();
        (left, p)
    }

    #[test]
    fn the_predicted_variance_of_a_demodulated_pixel_is_the_measured_one_where_the_noise_is_the_texture_or_the_lighting() {
        // The model the variance-driven passes minimise (`predicted_variances`) against the variance of the reconstructed
        // pixel measured across 40 seeds at 32 samples a pixel, per side. Demodulated, the lighting's noise is gathered
        // (wide filters: ρ ≈ 0.1) and the texture's is not (each pixel keeps its own mean albedo): on the left the
        // measured variance is ~1/ρ times the gathered part alone (the model before session 13).
        let settings = AdaptiveSettings { min_spp: 32, max_spp: 32, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let mask = vec![true; 96];
        let seeds = 40;
        let (mut images, mut predicted, mut gathered_only) = (Vec::new(), vec![0.0f64; 96], vec![0.0f64; 96]);
        let mut left = Vec::new();
        for seed in 0..seeds {
            let s = scene_with_seed("", seed);
            let (l, p) = texture_or_light_plans(&s, 32.0);
            let free = Demodulation { filters: p.iter().map(|q| q.filter).collect(), mask: mask.clone() };
            let r = sample_radiance(&s, &TextureOrLight, &p, &SampleOptions { demodulate: Some(&free), ..SampleOptions::new(settings, &RenderOptions::default(), &s.sampler) }, None);
            let (img, _) = reconstruct_image_demodulated(&r, &p, &free, &settings, None);
            images.push(img);
            let (e, em) = demodulated(&r.store, &r.moments, &mask);
            let rho = reconstruction_factors(&e, &em, &free.filters, &p, &settings, None).0;
            let regions: Vec<u32> = p.iter().map(|q| q.region).collect();
            for (i, x) in predicted_variances(&r.moments, 12, &regions, &rho, Some(&mask)).iter().enumerate() {
                predicted[i] += (x.gathered + x.albedo) / seeds as f64;
                gathered_only[i] += x.gathered / seeds as f64;
            }
            left = l;
        }
        // Measured: per pixel and channel the variance across seeds over (mean² + ε), averaged over the channels.
        let measured: Vec<f64> = (0..96)
            .map(|i| {
                let v: Vec<[f64; 3]> = images.iter().map(|im| im[i].to_array().map(|x| x as f64)).collect();
                (0..3).map(|c| {
                    let mean = v.iter().map(|x| x[c]).sum::<f64>() / seeds as f64;
                    let var = v.iter().map(|x| (x[c] - mean).powi(2)).sum::<f64>() / (seeds - 1) as f64;
                    var / (mean * mean + RELATIVE_EPSILON) / 3.0
                }).sum()
            })
            .collect();
        let side = |x: &[f64], want: bool| x.iter().zip(&left).filter(|(_, &l)| l == want).map(|(v, _)| v).sum::<f64>();
        for want in [true, false] {
            let (m, p, g) = (side(&measured, want), side(&predicted, want), side(&gathered_only, want));
            println!("{}: measured {m:.3e}, predicted {p:.3e} (gathered part {g:.3e}): ratio {:.2}", if want { "texture" } else { "lighting" }, m / p);
            // 48 pixels × 39 degrees of freedom, correlated through the gathers: the sums' sampling error is a few %,
            // the delta method's and ρ's approximation more: within 35 %.
            assert!(m / p > 0.65 && m / p < 1.35, "measured / predicted {:.2} on the {} side", m / p, if want { "texture" } else { "lighting" });
        }
        let (m, g) = (side(&measured, true), side(&gathered_only, true));
        assert!(m / g > 3.0, "the gathered part alone under-predicts the texture's noise: {:.2}", m / g);
    }

    #[test]
    fn texture_noise_the_gather_cannot_remove_takes_samples_from_lighting_noise_it_removes() {
        // Under a budget with demodulation and `albedo_variance`: the texture side's relative variance per sample is the own mean's (the
        // gather does not reduce it), the lighting side's ρ times that, so Neyman gives the texture side 1/√ρ times the
        // lighting side's samples (ρ the lighting side's factor; both sides cost the same). Ignoring the albedo's
        // variance gives ≈ √(ρ_left/ρ_right) ≈ 1.
        let s = scene("");
        let (left, p) = texture_or_light_plans(&s, 16.0);
        let free = Demodulation { filters: p.iter().map(|q| q.filter).collect(), mask: vec![true; 96] };
        let settings = AdaptiveSettings { min_spp: 16, max_spp: 16, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let opts = RenderOptions { time_budget: Some(1.0), ..RenderOptions::default() };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let run = |albedo_variance| {
            let clock = ModelClock::default();
            let inner = Clocked { clock: &clock, cost: 1e-5, inner: &TextureOrLight };
            let o = SampleOptions { clock: Some(&clock), demodulate: Some(&free), albedo_variance, ..SampleOptions::new(settings, &opts, &s.sampler) };
            pool.install(|| sample_radiance(&s, &inner, &p, &o, None))
        };
        let (r, without) = (run(true), run(false));
        let mean = |x: &[f64], want: bool| {
            let v: Vec<f64> = x.iter().zip(&left).filter(|(_, &l)| l == want).map(|(&n, _)| n).collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let spp: Vec<f64> = r.spp.iter().map(|&n| n as f64).collect();
        let (tex, light) = (mean(&spp, true), mean(&spp, false));
        let rho = mean(&r.factors, false);
        let expect = 1.0 / rho.sqrt();
        println!("mean spp texture {tex:.0}, lighting {light:.0}: ratio {:.2} (1/√ρ = {expect:.2}, ρ {rho:.3}), {} passes", tex / light, r.passes);
        assert!(light > 16.0 && tex > 200.0, "the budget was spent: {tex} / {light}");
        assert!(expect > 2.5, "the lighting side's gather reduces its variance: ρ {rho:.3}");
        assert!(tex / light > 0.7 * expect && tex / light < 1.3 * expect, "ratio {:.2}, expected {expect:.2}", tex / light);
        // Without `albedo_variance` (the default) both sides look alike: ≈ 1 (measured 1.00).
        let spp: Vec<f64> = without.spp.iter().map(|&n| n as f64).collect();
        let ratio = mean(&spp, true) / mean(&spp, false);
        assert!(ratio > 0.7 && ratio < 1.4, "without the albedo's variance: ratio {ratio:.2}");
    }

    #[test]
    fn a_budget_spent_before_the_first_pass_still_samples_every_pixel_once() {
        // The covariance phase can take the whole of a short budget (a `--quick` run under load did): the first pass
        // must still give every pixel its first sample, as `path` always renders one pass, not write a black image.
        let s = scene("");
        let p: Vec<PixelPlan> = (0..96).map(|_| PixelPlan { density: 1.0, filter: GaussianFilter::new(&[[10.0, 0.0], [0.0, 10.0]], 4.0), region: 0 }).collect();
        let settings = AdaptiveSettings { min_spp: 16, max_spp: 16, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let opts = RenderOptions { time_budget: Some(1.0), ..RenderOptions::default() };
        let clock = ModelClock::default();
        clock.advance(2.0);
        let inner = Clocked { clock: &clock, cost: 1e-5, inner: &BlueNoise };
        let o = SampleOptions { clock: Some(&clock), ..SampleOptions::new(settings, &opts, &s.sampler) };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let r = pool.install(|| sample_radiance(&s, &inner, &p, &o, None));
        // The first pass asks one sample of every pixel (a sixteenth of each one's 16); the clock is past the budget,
        // so each pixel takes exactly that one and the render ends.
        assert!(r.spp.iter().all(|&n| n == 1), "spp per pixel: {:?}", r.spp);
        assert_eq!(r.passes, 1);
    }

    /// `inner` with every sample costing `cost` seconds of `clock` (one thread).
    struct Clocked<'a> {
        clock: &'a ModelClock,
        cost: f64,
        inner: &'a dyn SamplingIntegrator,
    }

    impl std::fmt::Debug for Clocked<'_> {
        fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "Clocked")
        }
    }

    impl SamplingIntegrator for Clocked<'_> {
        fn li(&self, scene: &Scene, ray: &crate::sensors::SensorRay, sampler: &mut Sampler, stats: &mut RayStats, aovs: &mut [f32]) -> Color {
            self.clock.advance(self.cost);
            self.inner.li(scene, ray, sampler, stats, aovs)
        }
        fn li_albedo(&self, scene: &Scene, ray: &crate::sensors::SensorRay, sampler: &mut Sampler, stats: &mut RayStats, aovs: &mut [f32]) -> (Color, Color) {
            self.clock.advance(self.cost);
            self.inner.li_albedo(scene, ray, sampler, stats, aovs)
        }
    }

    #[test]
    fn a_pixel_whose_noise_is_all_in_one_channel_gets_the_samples_the_per_channel_relative_mse_asks_for() {
        // The render is judged by the relative MSE per RGB channel, err_c² / (r_c² + 0.01) averaged over the
        // channels. Per sample: left (blue only) a² / 0.26 / 3 with a = BLUE_NOISE, right (grey)
        // 3 · (0.072169 a)² / 0.26 / 3; at equal cost the summed variance at a fixed total is least at n ∝ s
        // (Neyman), so the left half must end with s_left / s_right = 1 / (0.072169 √3) ≈ 8.0 times the
        // right's samples. Allocating by the luminance's relative variance gives both halves the same (≈ 1).
        let s = scene("");
        let left: Vec<bool> = (0..96u32).map(|i| s.sensor.sample_ray(vec2((i % 12) as f32 + 0.5, (i / 12) as f32 + 0.5), vec2(0.5, 0.5), 0.0).ray.d.x < 0.0).collect();
        assert_eq!(left.iter().filter(|&&c| c).count(), 48, "half the film is on the left");
        let narrow = GaussianFilter::new(&[[10.0, 0.0], [0.0, 10.0]], 4.0);
        let p: Vec<PixelPlan> = left.iter().map(|&l| PixelPlan { density: 1.0, filter: narrow, region: l as u32 }).collect();
        let settings = AdaptiveSettings { min_spp: 16, max_spp: 16, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let opts = RenderOptions { time_budget: Some(1.0), ..RenderOptions::default() };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let r = pool.install(|| sample_radiance(&s, &BlueNoise, &p, &SampleOptions::new(settings, &opts, &s.sampler), None));
        let mean = |want: bool| {
            let v: Vec<f64> = r.spp.iter().zip(&left).filter(|(_, &l)| l == want).map(|(&n, _)| n as f64).collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let (blue, grey) = (mean(true), mean(false));
        let expect = 1.0 / (0.072169 * 3f64.sqrt());
        println!("mean spp blue-noise half {blue:.0}, grey half {grey:.0}: ratio {:.2} (expected {expect:.2}), {} passes", blue / grey, r.passes);
        assert!(grey > 16.0 && blue > 200.0, "the budget was spent: {blue} / {grey}");
        // The rounds' estimates are noisy (±1 samples; costs measured per pixel): within 30 % of the ratio.
        assert!((blue / grey) > 0.7 * expect && (blue / grey) < 1.3 * expect, "ratio {:.2}, expected {expect:.2}", blue / grey);
    }

    /// Radiance uniform in [0, 2) everywhere (the same variance at every pixel) whose samples cost ten times
    /// as much where the ray goes to the left (x < 0): a fixed amount of integer work per sample.
    #[derive(Debug)]
    struct CostlyLeft {
        work: u64,
    }

    impl CostlyLeft {
        fn costly(ray: &crate::sensors::SensorRay) -> bool {
            ray.ray.d.x < 0.0
        }
    }

    impl SamplingIntegrator for CostlyLeft {
        fn li(&self, _: &Scene, ray: &crate::sensors::SensorRay, sampler: &mut Sampler, _: &mut RayStats, _: &mut [f32]) -> Color {
            let n = if Self::costly(ray) { 10 * self.work } else { self.work };
            let mut x = 0u64;
            for k in 0..n {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(k));
            }
            std::hint::black_box(x);
            Color::splat(2.0 * sampler.next_1d())
        }
    }

    #[test]
    fn a_pixel_whose_samples_cost_ten_times_gets_a_root_ten_smaller_share_within_the_budget() {
        // Half the film's samples cost 10×, at equal variance: minimising the summed variance Σ s²/n at a
        // fixed time Σ c n gives n ∝ s/√c, so the costly half must end with 1/√10 ≈ 0.32 of the cheap
        // half's samples (somewhat more: the fixed per-sample work outside `li` lowers the measured cost
        // ratio below 10, e.g. 8 → 0.35). Ignoring the cost gives ≈ 1. Each region's estimate is the mean
        // of its samples' (a narrow filter in its region): s is equal everywhere. And the budget holds:
        // passes are sized by what their samples cost where they go (allocating by cost while sizing passes
        // by the mean cost per sample overshot budgets by 2–5 s of 8 in session 5). The costs are thread CPU
        // time (`thread_seconds`): with wall time, other tests beside it gave a ratio of 0.219.
        let s = scene("");
        let inner = CostlyLeft { work: 3000 };
        let costly: Vec<bool> = (0..96u32).map(|i| CostlyLeft::costly(&s.sensor.sample_ray(vec2((i % 12) as f32 + 0.5, (i / 12) as f32 + 0.5), vec2(0.5, 0.5), 0.0))).collect();
        assert_eq!(costly.iter().filter(|&&c| c).count(), 48, "half the film is costly");
        let p: Vec<PixelPlan> = plans(|_| 2.0, 96).into_iter().zip(&costly).map(|(q, &c)| PixelPlan { region: c as u32, ..q }).collect();
        let settings = AdaptiveSettings { min_spp: 1, max_spp: 2, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let budget = 2.0;
        let opts = RenderOptions { time_budget: Some(budget), ..RenderOptions::default() };
        // Its own thread pool, as `render` gives every render: on the global pool, other tests' jobs queue
        // ahead of this pass's rows and are charged to its budget (2.43 s of 2 s seen in a parallel run).
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let start = Instant::now();
        let r = pool.install(|| sample_radiance(&s, &inner, &p, &SampleOptions { start, ..SampleOptions::new(settings, &opts, &s.sampler) }, None));
        let elapsed = start.elapsed().as_secs_f64();
        let mean = |want: bool| {
            let v: Vec<f64> = r.spp.iter().zip(&costly).filter(|(_, &c)| c == want).map(|(&n, _)| n as f64).collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let (dear, cheap) = (mean(true), mean(false));
        let ratio = dear / cheap;
        println!("mean spp costly {dear:.1}, cheap {cheap:.1}: ratio {ratio:.3} (1/√10 = 0.316); {elapsed:.2} s of {budget} s");
        assert!(cheap > 50.0, "the budget was spent: {cheap}");
        assert!(ratio > 0.22 && ratio < 0.45, "costly / cheap samples {ratio:.3}, expected ≈ 0.32");
        // The last pass is a quarter of what is left; the final reconstruction's time is reserved. 15 % allows
        // for a change of the machine's load within a pass (observed overshoot on an idle machine: < 3 %).
        assert!(elapsed < 1.15 * budget, "took {elapsed:.2} s of a {budget} s budget");
    }

    /// A model of the budget's clock for one thread: seconds advanced by the modelled samples only.
    #[derive(Default)]
    struct ModelClock(std::sync::atomic::AtomicU64);

    impl ModelClock {
        fn seconds(&self) -> f64 {
            self.0.load(std::sync::atomic::Ordering::Relaxed) as f64 * 1e-9
        }
        fn advance(&self, s: f64) {
            self.0.fetch_add((s * 1e9).round() as u64, std::sync::atomic::Ordering::Relaxed);
        }
    }

    impl Clock for ModelClock {
        fn elapsed(&self) -> f64 {
            self.seconds()
        }
        fn thread(&self) -> f64 {
            self.seconds()
        }
    }

    /// Every sample costs `cost` modelled seconds, twice that once the clock passes `slower` (the machine's load
    /// changed); radiance 10 with probability 1/10, and in the pixels `glint` picks (by the ray's direction) 10⁴ with
    /// probability 1/1000 (a variance 10⁴× the others': the allocation gives them a large share of a pass).
    struct ModelCost<'a> {
        clock: &'a ModelClock,
        cost: f64,
        slower: f64,
        /// The glints' side of a threshold of the ray's d.x / d.z: (threshold, a value on their side).
        glint: (f32, f32),
    }

    impl ModelCost<'_> {
        fn is_glint(&self, ray: &crate::sensors::SensorRay) -> bool {
            (ray.ray.d.x / ray.ray.d.z - self.glint.0) * (self.glint.1 - self.glint.0) > 0.0
        }
        fn cost_now(&self) -> f64 {
            if self.clock.seconds() > self.slower { 2.0 * self.cost } else { self.cost }
        }
    }

    impl std::fmt::Debug for ModelCost<'_> {
        fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "ModelCost")
        }
    }

    impl SamplingIntegrator for ModelCost<'_> {
        fn li(&self, _: &Scene, ray: &crate::sensors::SensorRay, sampler: &mut Sampler, _: &mut RayStats, _: &mut [f32]) -> Color {
            self.clock.advance(self.cost_now());
            let u = sampler.next_1d();
            Color::splat(if self.is_glint(ray) { if u < 1e-3 { 1e4 } else { 0.0 } } else if u < 0.1 { 10.0 } else { 0.0 })
        }
    }

    #[test]
    fn a_render_ends_within_its_budget_by_a_clock_the_machine_cannot_change() {
        budget_case(false);
        // The same with the factors predicted at the end counts and the narrowing pixels' marginal value.
        budget_case(true);
    }

    fn budget_case(predict: bool) {
        // Modelled time (one thread, the clock advanced by the samples alone): the passes are sized by the measured
        // costs, then every sample costs twice as much from 60 % of the budget on (a load change within a pass). The
        // deadline stops the pass within DEADLINE_EVERY samples of one pixel; the glint pixels, given a large share
        // of each pass, would otherwise finish theirs past the deadline. The budget is spent (no early stop).
        let s = scene("");
        let centre = |x: u32| {
            let r = s.sensor.sample_ray(vec2(x as f32 + 0.5, 0.5), vec2(0.5, 0.5), 0.0).ray.d;
            r.x / r.z
        };
        let (c0, c1) = (centre(0), centre(1));
        let clock = ModelClock::default();
        let budget = 2.0;
        let inner = ModelCost { clock: &clock, cost: 1e-4, slower: 0.6 * budget, glint: (0.5 * (c0 + c1), c0) };
        let glint: Vec<bool> = (0..96u32).map(|i| inner.is_glint(&s.sensor.sample_ray(vec2((i % 12) as f32 + 0.5, (i / 12) as f32 + 0.5), vec2(0.5, 0.5), 0.0))).collect();
        assert_eq!(glint.iter().filter(|&&g| g).count(), 8, "one column of glints");
        let narrow = GaussianFilter::new(&[[10.0, 0.0], [0.0, 10.0]], 4.0);
        let p: Vec<PixelPlan> = (0..96).map(|_| PixelPlan { density: 8.0, filter: narrow, region: 0 }).collect();
        let settings = AdaptiveSettings { min_spp: 8, max_spp: 8, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let opts = RenderOptions { time_budget: Some(budget), ..RenderOptions::default() };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let o = SampleOptions { clock: Some(&clock), predict_factors: predict, narrowing_marginal: predict, ..SampleOptions::new(settings, &opts, &s.sampler) };
        let r = pool.install(|| sample_radiance(&s, &inner, &p, &o, None));
        let end = clock.seconds();
        let mean = |want: bool| {
            let v: Vec<f64> = r.spp.iter().zip(&glint).filter(|(_, &g)| g == want).map(|(&n, _)| n as f64).collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let (g, other) = (mean(true), mean(false));
        println!("modelled end {end:.4} s of {budget} s; {} passes; mean spp glint {g:.0}, others {other:.0}", r.rounds.len());
        assert!(g > 5.0 * other, "the glints take a large share: {g:.0} vs {other:.0}");
        // At most 20 samples (at the doubled cost) past the deadline, whatever DEADLINE_EVERY is set to: measured 2.0024 s,
        // 12 samples; with the deadline checked only before each pixel the render ended at 2.0090 s (45).
        assert!(DEADLINE_EVERY <= 20 && end <= budget + 20.0 * 2.0 * inner.cost + 1e-9, "ended at {end:.4} s of a {budget} s budget");
        assert!(end >= 0.95 * budget, "the budget is spent: {end:.4} s of {budget} s");
    }

    #[test]
    fn the_passes_account_for_every_sample_and_their_threads_time() {
        // Under a budget: the rounds' samples are the samples taken, the fill passes come first, the first
        // variance-driven pass gathers, and the threads cannot have been busy longer than the pass's wall time.
        let s = scene("");
        let narrow = GaussianFilter::new(&[[10.0, 0.0], [0.0, 10.0]], 4.0);
        let p: Vec<PixelPlan> = (0..96).map(|_| PixelPlan { density: 4.0, filter: narrow, region: 0 }).collect();
        let settings = AdaptiveSettings { min_spp: 4, max_spp: 4, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let opts = RenderOptions { time_budget: Some(0.5), ..RenderOptions::default() };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let r = pool.install(|| sample_radiance(&s, &RareLight, &p, &SampleOptions::new(settings, &opts, &s.sampler), None));
        let taken: u64 = r.spp.iter().map(|&n| n as u64).sum();
        assert_eq!(r.rounds.iter().map(|x| x.samples).sum::<u64>(), taken);
        let first_var = r.rounds.iter().position(|x| x.variance).expect("variance-driven passes ran");
        assert!(first_var > 0 && r.rounds[first_var].gather > 0.0, "{:?}", &r.rounds[..=first_var]);
        assert!(r.rounds[first_var..].iter().all(|x| x.variance), "the plan is filled first");
        for x in &r.rounds {
            // Thread CPU time within a pass's wall time on 2 threads (1 ms for the clocks' granularity).
            assert!(x.busy <= 2.0 * x.sample + 1e-3 && x.gather <= x.steer, "{x:?}");
        }
        let t = RoundTotals::of(&r.rounds, 2);
        assert!(t.idle >= 0.0 && t.gather <= t.steer);
    }

    /// Radiance 0.5 + 0.08 sin(2π x / 6) across the film (x the film column, from the ray's direction) plus uniform
    /// noise of ±0.5: a wide filter's bias shows once the noise of the pixels' means falls below it, so the gather's
    /// consistency check narrows, and its factor ρ grows, as the samples grow.
    #[derive(Debug)]
    struct Wavy {
        /// d.x / d.z at the centre of column 0 and its step per column.
        c0: f32,
        dc: f32,
    }

    impl SamplingIntegrator for Wavy {
        fn li(&self, _: &Scene, ray: &crate::sensors::SensorRay, sampler: &mut Sampler, _: &mut RayStats, _: &mut [f32]) -> Color {
            let x = (ray.ray.d.x / ray.ray.d.z - self.c0) / self.dc + 0.5;
            Color::splat(0.5 + 0.08 * (std::f32::consts::TAU * x / 6.0).sin() + (sampler.next_1d() - 0.5))
        }
    }

    /// The gather factors of [`Wavy`] (96 pixels, wide filters, one region) at `k` samples a pixel with the scene's `seed`.
    fn wavy_factors(k: u32, seed: u32) -> Factors {
        let s = scene("");
        let centre = |x: u32| {
            let r = s.sensor.sample_ray(vec2(x as f32 + 0.5, 0.5), vec2(0.5, 0.5), 0.0).ray.d;
            r.x / r.z
        };
        let inner = Wavy { c0: centre(0), dc: centre(1) - centre(0) };
        let wide = GaussianFilter::new(&[[0.005, 0.0], [0.0, 0.005]], 4.0);
        let p: Vec<PixelPlan> = (0..96).map(|_| PixelPlan { density: 1.0, filter: wide, region: 0 }).collect();
        let s = scene_with_seed("", seed);
        let settings = AdaptiveSettings { min_spp: k, max_spp: k, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let r = sample_radiance(&s, &inner, &p, &SampleOptions::new(settings, &RenderOptions::default(), &s.sampler), None);
        Factors { rho: gather_factors(&r.store, &r.moments, &p, &settings, None, None), k: r.moments.iter().map(|m| m.k).collect() }
    }

    #[test]
    fn the_factor_predicted_from_two_gathers_is_the_one_measured_at_eight_times_the_samples() {
        // [`Wavy`] with wide filters at k = 16 and 32 samples a pixel (gathers a and b), and k = 256 (measured): ρ grows
        // with k; ρ predicted at 256 from a and b by ρ ∝ k^b ([`factor_exponents`], [`factors_at`]) must match the
        // measured mean within 25 % where the last gather's (b's, what the passes used before) is ≥ 1.5× below it.
        // Means over 96 pixels × 6 seeds (independent samples per k). Measured: 0.111 at 16, 0.138 at 32, 0.335 at 256,
        // predicted 0.318. (The power law is a local model: at amplitude 0.04 it predicted 0.142 for 0.193, at 0.15 0.722
        // for 0.526, where most pixels reach their own mean at 256.)
        let regions = vec![0u32; 96];
        let at = wavy_factors;
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        let (mut a16, mut b32, mut pred, mut meas, mut expo) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let seeds = 6;
        for seed in 0..seeds {
            let (a, b, c) = (at(16, 3 * seed), at(32, 3 * seed + 1), at(256, 3 * seed + 2));
            let e = factor_exponents(&a, &b, 12, &regions);
            a16 += mean(&a.rho) / seeds as f64;
            b32 += mean(&b.rho) / seeds as f64;
            pred += mean(&factors_at(&b, &e, |_| 256.0)) / seeds as f64;
            meas += mean(&c.rho) / seeds as f64;
            expo += mean(&e) / seeds as f64;
        }
        println!("mean ρ at 16: {a16:.3}, 32: {b32:.3}, 256 measured {meas:.3}, predicted {pred:.3} (mean exponent {expo:.2})");
        assert!(meas > 1.5 * b32, "ρ grows with k: {b32:.3} at 32, {meas:.3} at 256");
        assert!(pred > meas / 1.25 && pred < 1.25 * meas, "predicted {pred:.3}, measured {meas:.3}");
    }

    #[test]
    fn a_fixed_factor_exponent_predicts_the_factor_at_eight_times_the_samples_from_one_gather() {
        // As the test above, from the gather at 32 alone with the fixed exponent 0.5 ([`exponents_of`]): ρ predicted at 256
        // must be within 25 % of the measured mean, where the gather's own ρ is ≥ 1.5× below it. Means over 96 pixels ×
        // 6 seeds. Measured: 0.138 at 32, 0.335 at 256, predicted 0.374 (this wave's ρ grows as k^0.43 from 32 to 256;
        // the two gathers' slope does better here, 0.314, but on the rendered scenes the fixed exponent did).
        let regions = vec![0u32; 96];
        let at = wavy_factors;
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        let (mut b32, mut pred, mut meas) = (0.0, 0.0, 0.0);
        let seeds = 6;
        for seed in 0..seeds {
            let (b, c) = (at(32, 3 * seed + 1), at(256, 3 * seed + 2));
            let e = exponents_of(std::slice::from_ref(&b), Some(0.5), 12, &regions);
            assert!(e.iter().all(|&x| x == 0.5));
            b32 += mean(&b.rho) / seeds as f64;
            pred += mean(&factors_at(&b, &e, |_| 256.0)) / seeds as f64;
            meas += mean(&c.rho) / seeds as f64;
        }
        println!("mean ρ at 32: {b32:.3}, 256 measured {meas:.3}, predicted from 32 with b = 0.5 {pred:.3}");
        assert!(meas > 1.5 * b32, "ρ grows with k: {b32:.3} at 32, {meas:.3} at 256");
        assert!(pred > meas / 1.25 && pred < 1.25 * meas, "predicted {pred:.3}, measured {meas:.3}");
    }

    /// [`Wavy`] whose every sample costs `cost` modelled seconds on `clock`.
    struct TimedWavy<'a> {
        wavy: Wavy,
        clock: &'a ModelClock,
        cost: f64,
    }

    impl std::fmt::Debug for TimedWavy<'_> {
        fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "TimedWavy")
        }
    }

    impl SamplingIntegrator for TimedWavy<'_> {
        fn li(&self, s: &Scene, ray: &crate::sensors::SensorRay, sampler: &mut Sampler, st: &mut RayStats, a: &mut [f32]) -> Color {
            self.clock.advance(self.cost);
            self.wavy.li(s, ray, sampler, st, a)
        }
    }

    #[test]
    fn narrowed_error_moves_samples_to_the_pixels_the_check_narrows() {
        // [`Wavy`] under a modelled 0.3 s budget (1e-4 s a sample, one thread, wide filters, ~31 spp): the check narrows
        // at the wave's crests and troughs, where a wide filter's bias is. With `narrowed_error` = 3 the pixels the final
        // gather narrowed (level ≥ NARROWED_LEVEL) must get more samples relative to the others than with 1 (Neyman: up
        // to √3 more; measured 1.01 → 1.55), the budget still spent and kept; with 1 the allocation is the default's.
        let s = scene("");
        let centre = |x: u32| {
            let r = s.sensor.sample_ray(vec2(x as f32 + 0.5, 0.5), vec2(0.5, 0.5), 0.0).ray.d;
            r.x / r.z
        };
        let wide = GaussianFilter::new(&[[0.005, 0.0], [0.0, 0.005]], 4.0);
        let p: Vec<PixelPlan> = (0..96).map(|_| PixelPlan { density: 16.0, filter: wide, region: 0 }).collect();
        let settings = AdaptiveSettings { min_spp: 16, max_spp: 16, max_filter_radius: 6.0, fit: super::super::gather::DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let budget = 0.3;
        let opts = RenderOptions { time_budget: Some(budget), ..RenderOptions::default() };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let run = |factor: f64| {
            let clock = ModelClock::default();
            let inner = TimedWavy { wavy: Wavy { c0: centre(0), dc: centre(1) - centre(0) }, clock: &clock, cost: 1e-4 };
            let o = SampleOptions { clock: Some(&clock), predict_factors: true, narrowed_error: factor, ..SampleOptions::new(settings, &opts, &s.sampler) };
            let r = pool.install(|| sample_radiance(&s, &inner, &p, &o, None));
            let (_, levels) = reconstruct_image_and_levels(&r, &p, &settings);
            (r.spp, levels, clock.seconds())
        };
        let (spp1, lv1, end1) = run(1.0);
        let (spp3, _, end3) = run(3.0);
        let narrowed: Vec<bool> = lv1.iter().map(|&l| l >= NARROWED_LEVEL).collect();
        let count = narrowed.iter().filter(|&&x| x).count();
        assert!(count >= 8 && count <= 88, "some pixels narrowed, not all: {count} of 96");
        // Mean spp of the narrowed pixels over the others'.
        let ratio = |spp: &[u32]| {
            let mean = |want: bool| {
                let v: Vec<f64> = spp.iter().zip(&narrowed).filter(|(_, &x)| x == want).map(|(&n, _)| n as f64).collect();
                v.iter().sum::<f64>() / v.len() as f64
            };
            mean(true) / mean(false)
        };
        let (r1, r3) = (ratio(&spp1), ratio(&spp3));
        println!("{count} narrowed pixels: their mean spp over the others' {r1:.3} at narrowed_error 1, {r3:.3} at 3; ended at {end1:.4} / {end3:.4} s");
        assert!(r3 > 1.25 * r1, "narrowed pixels' spp over the others' {r1:.3} → {r3:.3}");
        for end in [end1, end3] {
            assert!(end >= 0.95 * budget && end <= budget + 20.0 * 1e-4 + 1e-9, "ended at {end:.4} s of {budget} s");
        }
        let clock = ModelClock::default();
        let inner = TimedWavy { wavy: Wavy { c0: centre(0), dc: centre(1) - centre(0) }, clock: &clock, cost: 1e-4 };
        let o = SampleOptions { clock: Some(&clock), predict_factors: true, ..SampleOptions::new(settings, &opts, &s.sampler) };
        assert_eq!(pool.install(|| sample_radiance(&s, &inner, &p, &o, None)).spp, spp1, "narrowed_error 1 is the default allocation");
    }

    #[test]
    fn the_steering_estimates_do_not_depend_on_the_thread_count() {
        // The per-pixel maps of a pass's steering run in parallel: each pixel's value is computed alone, so they must be
        // bit-equal on one thread and on three (a reduction split across threads would change the sums' order).
        let (w, h) = (40u32, 30u32);
        let n = (w * h) as usize;
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut u = move || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let regions: Vec<u32> = (0..n).map(|i| ((i % w as usize) / 14 + 3 * ((i / w as usize) / 12)) as u32).collect();
        let moments: Vec<Moments> = (0..n)
            .map(|_| {
                let k = 2 + (u() * 30.0) as u32;
                let mut m = Moments { n: k, k, seconds: 1e-6 * k as f64 * (1.0 + u()), timed: k, ..Moments::default() };
                for _ in 0..k {
                    let a = 0.2 + u();
                    m.add_at([u() as f32, u() as f32], crate::math::color::rgb(u() as f32, (2.0 * u()) as f32, (u() * u()) as f32));
                    m.albedo = m.albedo.map(|s| s + a);
                    m.albedo2 = m.albedo2.map(|s| s + a * a);
                }
                m
            })
            .collect();
        let f = |scale: f64, u: &mut dyn FnMut() -> f64| Factors { rho: (0..n).map(|_| scale * (0.05 + u())).collect(), k: moments.iter().map(|m| m.k).collect() };
        let a = f(1.0, &mut u);
        let b = Factors { k: a.k.iter().map(|&k| 3 * k).collect(), ..f(1.3, &mut u) };
        let mask: Vec<bool> = (0..n).map(|i| regions[i] % 2 == 0).collect();
        let all = || {
            let exps = factor_exponents(&a, &b, w, &regions);
            let rho = factors_at(&b, &exps, |i| 2.0 * moments[i].k as f64);
            let p = predicted_variances(&moments, w, &regions, &rho, Some(&mask));
            (pixel_costs(&moments, w, &regions, 3.0), sample_variances(&moments, w, &regions), exps, rho, p)
        };
        let on = |t: usize| rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap().install(all);
        let (one, three) = (on(1), on(3));
        assert!(one.4.iter().all(|p| p.gathered > 0.0 && p.albedo >= 0.0) && one.2.iter().any(|&e| e != 0.0), "a non-trivial case");
        assert_eq!(one, three);
    }

    #[test]
    fn a_pixel_whose_few_samples_agree_borrows_its_neighbours_variance() {
        // 4×3, one region but the last column: sample variance 1 (moments of ±1 samples), pixel 5 has
        // four equal samples (variance 0, a pixel in a penumbra that saw only shadow), pixel 6 a glint
        // (variance 1e6), the last column (region 1) variance 0.
        let m = |v: f64| Moments { n: 4, k: 4, sum: 0.0, sum2: 3.0 * v, ..Moments::default() };
        let mut moments = vec![m(1.0); 12];
        moments[5] = Moments { n: 4, k: 4, sum: 2.0, sum2: 1.0, ..Moments::default() };
        moments[6] = m(1e6);
        for i in [3, 7, 11] {
            moments[i] = m(0.0);
        }
        let regions: Vec<u32> = (0..12).map(|i| (i % 4 == 3) as u32).collect();
        let v = sample_variances(&moments, 4, &regions);
        assert!((v[5] - 1.0).abs() < 1e-12, "zero variance raised to the neighbours' median: {}", v[5]);
        assert!((v[2] - 1.0).abs() < 1e-12 && (v[10] - 1.0).abs() < 1e-12, "the glint does not raise its neighbours: {v:?}");
        assert_eq!(v[6], 1e6, "nor is it lowered");
        assert!(v[3] == 0.0 && v[7] == 0.0 && v[11] == 0.0, "other regions are not borrowed from: {v:?}");
    }
}
