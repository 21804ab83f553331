//! `path`: unidirectional path tracing with next-event estimation, MIS (power heuristic)
//! and Russian roulette, as Mitsuba's `path`. Parameters: `max_depth` (-1 = unbounded; 1 =
//! visible emitters only, 2 = direct light), `rr_depth` (5), `hide_emitters` (false), `wavefront` (false:
//! true renders the same estimator in batches, see `integrators::wavefront`).
use super::{RayStats, SamplingIntegrator};
use crate::bsdfs::{BsdfFlags, TransportMode};
use crate::emitters::RefPoint;
use crate::math::warp::mis_power;
use crate::math::{Color, Ray};
use crate::samplers::Sampler;
use crate::scene::Scene;
use crate::sensors::SensorRay;

#[derive(Debug)]
pub struct Path {
    /// Longest path in segments; u32::MAX for unbounded.
    pub max_depth: u32,
    pub rr_depth: u32,
    pub hide_emitters: bool,
}

impl SamplingIntegrator for Path {
    fn as_path(&self) -> Option<&Path> {
        Some(self)
    }
    fn li(&self, scene: &Scene, sray: &SensorRay, sampler: &mut Sampler, stats: &mut RayStats, _: &mut [f32]) -> Color {
        self.trace(scene, sray, sampler, stats, None)
    }
    fn li_albedo(&self, scene: &Scene, sray: &SensorRay, sampler: &mut Sampler, stats: &mut RayStats, _: &mut [f32]) -> (Color, Color) {
        let mut a = Color::WHITE;
        let l = self.trace(scene, sray, sampler, stats, Some(&mut a));
        (l, a)
    }
}

impl Path {
    /// The path's radiance; with `albedo`, also `demodulation_albedo` at the first hit (white if there is none).
    #[inline(always)]
    fn trace(&self, scene: &Scene, sray: &SensorRay, sampler: &mut Sampler, stats: &mut RayStats, mut albedo: Option<&mut Color>) -> Color {
        if self.max_depth == 0 {
            return Color::BLACK;
        }
        let mut ray: Ray = sray.ray;
        let mut t_min = sray.t_min;
        let mut throughput = Color::WHITE;
        let mut result = Color::BLACK;
        let mut eta = 1.0f32;
        let mut depth = 0u32;
        // The previous vertex and how its BSDF chose this ray (for MIS on emitter hits).
        let mut prev: Option<RefPoint> = None;
        let mut prev_pdf = 1.0f32;
        let mut prev_delta = true;

        loop {
            let hit = scene.intersect_hit(&ray, t_min, stats);
            t_min = 0.0;
            let show = depth > 0 || !self.hide_emitters;
            let last = depth + 1 >= self.max_depth;
            let si = match hit {
                None => {
                    if show {
                        let le = match (prev, prev_delta) {
                            (Some(r), false) => match scene.environment_with_pdf(ray.d, &r) {
                                Some((le, pdf_e)) => le * mis_power(prev_pdf, pdf_e),
                                None => Color::BLACK,
                            },
                            _ => scene.eval_environment(ray.d),
                        };
                        result += throughput * le;
                    }
                    break;
                }
                // The last vertex only adds emission: no interaction unless it is shown and emits.
                Some(h) if last && (!show || scene.emitter_of_hit(&h).is_none()) => break,
                Some(h) => scene.interaction(&h),
            };
            if let Some(a) = albedo.take() {
                *a = super::demodulation_albedo(scene, &si);
            }
            if show && scene.emitter_of(&si).is_some() {
                let le = match (prev, prev_delta) {
                    (Some(r), false) => match scene.emitted_with_pdf(&si, &r) {
                        Some((le, pdf_e)) => le * mis_power(prev_pdf, pdf_e),
                        None => Color::BLACK,
                    },
                    _ => scene.emitted(&si),
                };
                result += throughput * le;
            }
            if last {
                break;
            }
            let Some(bsdf) = scene.bsdf(&si) else { break };
            let wi = si.sh_frame.to_local(si.wi_world);
            let r = si.ref_point();

            if bsdf.flags().has(BsdfFlags::SMOOTH) {
                let u = sampler.next_2d();
                if let Some((ds, em_weight, _)) = scene.sample_emitter_direction(&r, u, &si, stats) {
                    let wo = si.sh_frame.to_local(ds.d);
                    let (f, pdf_b) = bsdf.eval_pdf(&si, wi, wo, TransportMode::Radiance);
                    if !f.is_black() {
                        let mis = if ds.delta { 1.0 } else { mis_power(ds.pdf, pdf_b) };
                        result += throughput * f * em_weight * mis;
                    }
                }
            }

            let u1 = sampler.next_1d();
            let u2 = sampler.next_2d();
            let Some(bs) = bsdf.sample(&si, wi, u1, u2, TransportMode::Radiance) else { break };
            throughput *= bs.weight;
            eta *= bs.eta;
            if throughput.is_black() || !throughput.is_finite() {
                break;
            }
            let d = si.sh_frame.to_world(bs.wo);
            ray = Ray::new(si.spawn_origin(d), d, ray.time);
            prev = Some(r);
            prev_pdf = bs.pdf;
            prev_delta = bs.lobe.has(BsdfFlags::DELTA);
            depth += 1;

            if depth >= self.rr_depth {
                let q = ((throughput * (eta * eta)).max_component()).min(0.95);
                if sampler.next_1d() >= q {
                    break;
                }
                throughput = throughput / q;
            }
        }
        result
    }
}
