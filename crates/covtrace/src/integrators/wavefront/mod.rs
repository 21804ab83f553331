//! `path` rendered in waves: a block's paths advance together, one stage at a time over all of them
//! (closest hits, emission and interactions, emitter samples, shadow rays, BSDF samples and Russian
//! roulette), with the shading stages in BSDF order so consecutive paths call the same BSDF code.
//!
//! Selected by `<boolean name="wavefront" value="true"/>` inside `<integrator type="path">` (default
//! false) or by `covtrace render --wavefront`; everything else is `path`'s (`max_depth`, `rr_depth`,
//! `hide_emitters`). A `path` nested in another integrator (`aov`, `moment`, `covariance_adaptive`)
//! is always rendered per ray.
//!
//! The estimator is `path`'s, value for value: each path draws its sampler dimensions in `path`'s
//! order (the sampler's state is saved per path between stages) and makes the same calls with the
//! same arguments, and the block's samples are splatted in the same order, so the image equals
//! `path`'s bit for bit (see the tests).
use super::path::Path;
use super::{Integrator, Progress, RayStats, RenderOptions, RenderResult, SamplingIntegrator};
use crate::bsdfs::{BsdfFlags, TransportMode};
use crate::emitters::{DirectionSample, RefPoint};
use crate::error::Result;
use crate::film::ImageBlock;
use crate::geometry::SurfaceInteraction;
use crate::math::warp::mis_power;
use crate::math::{Color, Ray, Vec2, Vec3};
use crate::samplers::{SampleState, Sampler};
use crate::scene::{RayHit, Scene};

#[cfg(test)]
mod tests;

/// Paths advanced together: enough to batch each stage, few enough that a wave's state stays in L2.
pub const WAVE: usize = 512;

#[derive(Debug)]
pub struct Wavefront {
    pub path: Path,
}

impl Wavefront {
    pub fn new(path: Path) -> Wavefront {
        Wavefront { path }
    }

    /// The wavefront form of `integrator` if it is a top-level `path`.
    pub fn of(integrator: &dyn Integrator) -> Option<Wavefront> {
        Wavefront::of_sampling(integrator.sampling()?)
    }

    /// The wavefront form of a `path` sampling integrator.
    pub fn of_sampling(integrator: &dyn SamplingIntegrator) -> Option<Wavefront> {
        let p = integrator.as_path()?;
        Some(Wavefront::new(Path { max_depth: p.max_depth, rr_depth: p.rr_depth, hide_emitters: p.hide_emitters }))
    }
}

impl Integrator for Wavefront {
    fn render(&self, scene: &Scene, opts: &RenderOptions, progress: &dyn Progress) -> Result<RenderResult> {
        crate::render::render_blocks(scene, Vec::new(), opts, progress, &|block, sampler, s0, pass, stats| {
            let mut wave = Wave::with_capacity(WAVE);
            let (so, ss) = (block.sample_offset, block.sample_size);
            let per_row = ss[0] as u64 * pass as u64;
            let total = per_row * ss[1] as u64;
            let mut next = 0u64;
            while next < total {
                let end = (next + WAVE as u64).min(total);
                wave.lanes.clear();
                for k in next..end {
                    let (y, rest) = (k / per_row, k % per_row);
                    let (x, s) = (rest / pass as u64, s0 + (rest % pass as u64) as u32);
                    let px = [so[0] + x as i64, so[1] + y as i64];
                    // Border pixels (sample_border) may be negative: wrap for the seed, as `path` does.
                    sampler.start_pixel_sample([px[0] as u32, px[1] as u32], s);
                    let (pos, sray) = crate::render::camera_ray(scene, sampler, px);
                    wave.lanes.push(Lane::new(pos, sray.weight, sray.ray, sray.t_min, sampler.save()));
                }
                self.trace(scene, &mut wave, sampler, stats);
                splat(block, &wave.lanes);
                next = end;
            }
        })
    }
    fn sampling(&self) -> Option<&dyn SamplingIntegrator> {
        Some(&self.path)
    }
}

/// One path's state between stages.
#[derive(Clone, Copy, Debug)]
struct Lane {
    pos: Vec2,
    weight: f32,
    ray: Ray,
    t_min: f32,
    throughput: Color,
    result: Color,
    eta: f32,
    depth: u32,
    /// The previous vertex and how its BSDF chose this ray (for MIS on emitter hits).
    prev: Option<RefPoint>,
    prev_pdf: f32,
    prev_delta: bool,
    sample: SampleState,
}

impl Lane {
    fn new(pos: Vec2, weight: f32, ray: Ray, t_min: f32, sample: SampleState) -> Lane {
        Lane {
            pos,
            weight,
            ray,
            t_min,
            throughput: Color::WHITE,
            result: Color::BLACK,
            eta: 1.0,
            depth: 0,
            prev: None,
            prev_pdf: 1.0,
            prev_delta: true,
            sample,
        }
    }
}

/// A path at a surface it scatters from.
#[derive(Clone, Copy, Debug)]
struct Shading {
    lane: u32,
    bsdf: u32,
}

/// An emitter sample waiting for its shadow ray.
#[derive(Clone, Copy, Debug)]
struct Shadow {
    /// Index into `Wave::shading`.
    at: u32,
    ds: DirectionSample,
    /// Radiance over the sample's density (selection included).
    weight: Color,
}

/// A wave's buffers, reused from bounce to bounce and wave to wave.
struct Wave {
    lanes: Vec<Lane>,
    /// Per lane: the surface interaction of its current vertex (valid for lanes in `shading`).
    sis: Vec<SurfaceInteraction>,
    active: Vec<u32>,
    hits: Vec<Option<RayHit>>,
    shading: Vec<Shading>,
    /// `shading` indices in BSDF order.
    order: Vec<u32>,
    /// Per BSDF: the paths at it, then where they start in `order`.
    counts: Vec<u32>,
    shadows: Vec<Shadow>,
    visible: Vec<bool>,
}

impl Wave {
    fn with_capacity(n: usize) -> Wave {
        Wave {
            lanes: Vec::with_capacity(n),
            sis: vec![SurfaceInteraction::at_point(Vec3::ZERO, Vec3::Z, Vec2::default(), 0.0, 0); n],
            active: Vec::with_capacity(n),
            hits: Vec::with_capacity(n),
            shading: Vec::with_capacity(n),
            order: Vec::with_capacity(n),
            counts: Vec::new(),
            shadows: Vec::with_capacity(n),
            visible: Vec::with_capacity(n),
        }
    }
}

impl Wavefront {
    fn trace(&self, scene: &Scene, w: &mut Wave, sampler: &mut Sampler, stats: &mut RayStats) {
        let p = &self.path;
        w.active.clear();
        if p.max_depth == 0 {
            return;
        }
        w.active.extend(0..w.lanes.len() as u32);
        while !w.active.is_empty() {
            // Closest hits.
            w.hits.clear();
            for &l in &w.active {
                let lane = &mut w.lanes[l as usize];
                w.hits.push(scene.intersect_hit(&lane.ray, lane.t_min, stats));
                lane.t_min = 0.0;
            }

            // Escaped rays and emitters reached; the interactions of the paths that go on.
            w.shading.clear();
            for (k, &l) in w.active.iter().enumerate() {
                let lane = &mut w.lanes[l as usize];
                let show = lane.depth > 0 || !p.hide_emitters;
                let last = lane.depth + 1 >= p.max_depth;
                let si = match &w.hits[k] {
                    None => {
                        if show {
                            let le = match (lane.prev, lane.prev_delta) {
                                (Some(r), false) => match scene.environment_with_pdf(lane.ray.d, &r) {
                                    Some((le, pdf_e)) => le * mis_power(lane.prev_pdf, pdf_e),
                                    None => Color::BLACK,
                                },
                                _ => scene.eval_environment(lane.ray.d),
                            };
                            lane.result += lane.throughput * le;
                        }
                        continue;
                    }
                    // The last vertex only adds emission: no interaction unless it is shown and emits.
                    Some(h) if last && (!show || scene.emitter_of_hit(h).is_none()) => continue,
                    Some(h) => {
                        // Written in place: a surface interaction is ~180 bytes.
                        w.sis[l as usize] = scene.interaction(h);
                        &w.sis[l as usize]
                    }
                };
                if show && scene.emitter_of(si).is_some() {
                    let le = match (lane.prev, lane.prev_delta) {
                        (Some(r), false) => match scene.emitted_with_pdf(si, &r) {
                            Some((le, pdf_e)) => le * mis_power(lane.prev_pdf, pdf_e),
                            None => Color::BLACK,
                        },
                        _ => scene.emitted(si),
                    };
                    lane.result += lane.throughput * le;
                }
                if last {
                    continue;
                }
                let Some(bsdf) = scene.shape_info[si.shape as usize].bsdf else { continue };
                w.shading.push(Shading { lane: l, bsdf });
            }
            bsdf_order(&w.shading, scene.bsdfs.len(), &mut w.counts, &mut w.order);

            // Emitter samples from smooth surfaces.
            w.shadows.clear();
            for &i in &w.order {
                let sh = &w.shading[i as usize];
                if !scene.bsdfs[sh.bsdf as usize].flags().has(BsdfFlags::SMOOTH) {
                    continue;
                }
                let lane = &mut w.lanes[sh.lane as usize];
                sampler.restore(lane.sample);
                let u = sampler.next_2d();
                lane.sample = sampler.save();
                let Some((e, pmf, ux)) = scene.sample_emitter(u.x) else { continue };
                let r = w.sis[sh.lane as usize].ref_point();
                let Some((mut ds, weight)) = scene.emitters[e as usize].sample_direction(&scene.geometry, &r, Vec2 { x: ux, y: u.y })
                else {
                    continue;
                };
                if weight.is_black() {
                    continue;
                }
                ds.pdf *= pmf;
                w.shadows.push(Shadow { at: i, ds, weight: weight / pmf });
            }

            // Shadow rays.
            w.visible.clear();
            for s in &w.shadows {
                let si = &w.sis[w.shading[s.at as usize].lane as usize];
                w.visible.push(!scene.occluded(si.p, si.ng, &s.ds, si.time, stats));
            }

            // Unoccluded emitter samples through the BSDF.
            for (s, _) in w.shadows.iter().zip(&w.visible).filter(|(_, &v)| v) {
                let sh = &w.shading[s.at as usize];
                let bsdf = &*scene.bsdfs[sh.bsdf as usize];
                let si = &w.sis[sh.lane as usize];
                let wi = si.sh_frame.to_local(si.wi_world);
                let wo = si.sh_frame.to_local(s.ds.d);
                let (f, pdf_b) = bsdf.eval_pdf(si, wi, wo, TransportMode::Radiance);
                if !f.is_black() {
                    let mis = if s.ds.delta { 1.0 } else { mis_power(s.ds.pdf, pdf_b) };
                    let lane = &mut w.lanes[sh.lane as usize];
                    lane.result += lane.throughput * f * s.weight * mis;
                }
            }

            // BSDF samples, Russian roulette and the next rays.
            w.active.clear();
            for &i in &w.order {
                let sh = &w.shading[i as usize];
                let bsdf = &*scene.bsdfs[sh.bsdf as usize];
                let si = &w.sis[sh.lane as usize];
                let lane = &mut w.lanes[sh.lane as usize];
                sampler.restore(lane.sample);
                let u1 = sampler.next_1d();
                let u2 = sampler.next_2d();
                let wi = si.sh_frame.to_local(si.wi_world);
                let Some(bs) = bsdf.sample(si, wi, u1, u2, TransportMode::Radiance) else { continue };
                lane.throughput *= bs.weight;
                lane.eta *= bs.eta;
                if lane.throughput.is_black() || !lane.throughput.is_finite() {
                    continue;
                }
                let d = si.sh_frame.to_world(bs.wo);
                lane.ray = Ray::new(si.spawn_origin(d), d, lane.ray.time);
                lane.prev = Some(si.ref_point());
                lane.prev_pdf = bs.pdf;
                lane.prev_delta = bs.lobe.has(BsdfFlags::DELTA);
                lane.depth += 1;
                if lane.depth >= p.rr_depth {
                    let q = ((lane.throughput * (lane.eta * lane.eta)).max_component()).min(0.95);
                    if sampler.next_1d() >= q {
                        continue;
                    }
                    lane.throughput = lane.throughput / q;
                }
                lane.sample = sampler.save();
                w.active.push(sh.lane);
            }
        }
    }
}

/// Indices of `shading` grouped by BSDF (counting sort: stable, so each BSDF's paths keep their order).
fn bsdf_order(shading: &[Shading], bsdfs: usize, counts: &mut Vec<u32>, order: &mut Vec<u32>) {
    counts.clear();
    counts.resize(bsdfs + 1, 0);
    for sh in shading {
        counts[sh.bsdf as usize + 1] += 1;
    }
    for b in 1..counts.len() {
        counts[b] += counts[b - 1];
    }
    order.clear();
    order.resize(shading.len(), 0);
    for (i, sh) in shading.iter().enumerate() {
        let at = &mut counts[sh.bsdf as usize];
        order[*at as usize] = i as u32;
        *at += 1;
    }
}

/// The wave's samples into the block, in the order they were generated.
fn splat(block: &mut ImageBlock, lanes: &[Lane]) {
    for lane in lanes {
        block.put(lane.pos, lane.result * lane.weight, &[]);
    }
}
