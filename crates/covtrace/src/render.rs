//! The block-parallel render loop shared by sampling integrators: passes over the image,
//! each pass a fixed number of samples per pixel in every block, blocks merged into the film
//! in a fixed order so that the image depends only on the seed, never on the thread count.
use crate::error::{Error, Result};
use crate::integrators::{Progress, RayStats, RenderOptions, RenderResult, SamplingIntegrator};
use crate::film::ImageBlock;
use crate::math::{vec2, Color};
use crate::samplers::Sampler;
use crate::scene::Scene;
use rayon::prelude::*;
use std::time::Instant;

pub const BLOCK_SIZE: u32 = 32;

/// Run `f` on a pool of `threads` workers (0: all cores).
pub fn with_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> Result<R> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::new(format!("cannot start {} worker threads: {}", threads, e)))?;
    Ok(pool.install(f))
}

pub fn render_sampling(
    scene: &Scene,
    integrator: &dyn SamplingIntegrator,
    opts: &RenderOptions,
    progress: &dyn Progress,
) -> Result<RenderResult> {
    let aov_names = integrator.aov_names();
    let n_aov = aov_names.len();
    render_blocks(scene, aov_names, opts, progress, &|block, sampler, s0, pass, stats| {
        let mut aovs = vec![0.0f32; n_aov];
        let (so, ss) = (block.sample_offset, block.sample_size);
        for y in 0..ss[1] as i64 {
            for x in 0..ss[0] as i64 {
                let px = [so[0] + x, so[1] + y];
                for s in s0..s0 + pass {
                    // Border pixels (sample_border) may be negative: wrap for the seed.
                    sampler.start_pixel_sample([px[0] as u32, px[1] as u32], s);
                    let value = sample_pixel(scene, integrator, sampler, px, stats, &mut aovs);
                    block.put(value.0, value.1, &aovs);
                }
            }
        }
    })
}

/// What one block of one pass renders: samples `s0..s0 + pass` of each of the block's sample pixels
/// (`ImageBlock::sample_offset`, `sample_size`), splatted into the block.
pub type BlockRenderer<'a> = dyn Fn(&mut ImageBlock, &mut Sampler, u32, u32, &mut RayStats) + Sync + 'a;

/// The pass loop over the film's blocks (in parallel, merged in a fixed order), for integrators that
/// render a block's samples themselves; `aov_names` are the film's extra channels.
pub fn render_blocks(
    scene: &Scene,
    aov_names: Vec<String>,
    opts: &RenderOptions,
    progress: &dyn Progress,
    render_block: &BlockRenderer,
) -> Result<RenderResult> {
    let start = Instant::now();
    let film_local = scene.film.fresh(aov_names);
    let film = &film_local;
    let scene_spp = scene.sampler.sample_count().max(1);
    let target_spp = match (opts.spp, opts.time_budget) {
        (Some(s), _) => s,
        (None, Some(_)) => u32::MAX,
        (None, None) => scene_spp,
    };
    if target_spp == 0 {
        return Err(Error::new("spp must be at least 1"));
    }
    let pixels = film.crop_size[0] as u64 * film.crop_size[1] as u64;
    progress.start(if opts.time_budget.is_none() { Some(pixels * target_spp as u64) } else { None });
    let blocks = film.tiles(BLOCK_SIZE);
    let mut sampler = scene.sampler.clone();
    // The scene's `seed` and the caller's combine, so either changes the noise.
    sampler.set_seed(scene.sampler.seed().wrapping_add(opts.seed));
    if opts.spp.is_some() {
        sampler.set_sample_count(target_spp);
    }
    let mut done_spp = 0u32;
    let mut rays = 0u64;

    with_threads(opts.threads, || {
        while done_spp < target_spp {
            // Pass size: everything at once for a fixed count; for a time budget, start with
            // one sample and size later passes to a quarter of the remaining time.
            let pass = match opts.time_budget {
                None => target_spp - done_spp,
                Some(budget) => {
                    let elapsed = start.elapsed().as_secs_f64();
                    if done_spp == 0 {
                        1
                    } else {
                        let per_spp = elapsed / done_spp as f64;
                        let remaining = budget - elapsed;
                        if remaining < per_spp {
                            break;
                        }
                        ((remaining * 0.25 / per_spp).floor() as u32).clamp(1, target_spp - done_spp)
                    }
                }
            };
            let s0 = done_spp;
            let results: Vec<_> = blocks
                .par_iter()
                .map(|&(offset, size)| {
                    let mut block = film.block(offset, size);
                    let mut sampler = sampler.clone();
                    let mut stats = RayStats::default();
                    render_block(&mut block, &mut sampler, s0, pass, &mut stats);
                    progress.advance(size[0] as u64 * size[1] as u64 * pass as u64);
                    (block, stats.rays)
                })
                .collect();
            for (block, r) in &results {
                film.put_block(block);
                rays += r;
            }
            done_spp += pass;
        }
    })?;
    progress.finish();
    let image = film.develop();
    Ok(RenderResult {
        image,
        spp: done_spp,
        seconds: start.elapsed().as_secs_f64(),
        rays,
        samples: pixels * done_spp as u64,
        rejected: film.rejected_samples(),
        phases: Vec::new(),
    })
}

/// One camera sample: where it lands on the film and its radiance.
#[inline]
fn sample_pixel(
    scene: &Scene,
    integrator: &dyn SamplingIntegrator,
    sampler: &mut crate::samplers::Sampler,
    px: [i64; 2],
    stats: &mut RayStats,
    aovs: &mut [f32],
) -> (crate::math::Vec2, Color) {
    let (pos, sray) = camera_ray(scene, sampler, px);
    let l = integrator.li(scene, &sray, sampler, stats, aovs) * sray.weight;
    (pos, l)
}

/// A camera sample's first dimensions: film position within pixel `px`, time, aperture; returns where
/// it lands on the film and its ray.
#[inline]
pub fn camera_ray(scene: &Scene, sampler: &mut Sampler, px: [i64; 2]) -> (crate::math::Vec2, crate::sensors::SensorRay) {
    let u = sampler.next_2d();
    let pos = vec2(px[0] as f32 + u.x, px[1] as f32 + u.y);
    let time = scene.sensor.sample_time(sampler.next_1d());
    let u_lens = if scene.sensor.needs_aperture_sample() { sampler.next_2d() } else { vec2(0.5, 0.5) };
    (pos, scene.sensor.sample_ray(pos, u_lens, time))
}
