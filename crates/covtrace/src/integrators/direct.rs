//! `direct`: direct illumination with emitter and BSDF sampling combined by multiple
//! importance sampling (power heuristic), as Mitsuba's `direct`. Parameters:
//! `emitter_samples` (1), `bsdf_samples` (1), `shading_samples` (sets both), `hide_emitters`.
use super::{RayStats, SamplingIntegrator};
use crate::bsdfs::TransportMode;
use crate::math::warp::mis_power;
use crate::math::{Color, Ray};
use crate::samplers::Sampler;
use crate::scene::Scene;
use crate::sensors::SensorRay;

#[derive(Debug)]
pub struct Direct {
    pub emitter_samples: u32,
    pub bsdf_samples: u32,
    pub hide_emitters: bool,
}

impl SamplingIntegrator for Direct {
    fn li(&self, scene: &Scene, sray: &SensorRay, sampler: &mut Sampler, stats: &mut RayStats, _: &mut [f32]) -> Color {
        let ray = &sray.ray;
        let Some(si) = scene.intersect(ray, sray.t_min, stats) else {
            return if self.hide_emitters { Color::BLACK } else { scene.eval_environment(ray.d) };
        };
        let mut result = Color::BLACK;
        if !self.hide_emitters {
            result += scene.emitted(&si);
        }
        let Some(bsdf) = scene.bsdf(&si) else { return result };
        let wi = si.sh_frame.to_local(si.wi_world);
        let (ne, nb) = (self.emitter_samples as f32, self.bsdf_samples as f32);
        let (frac_e, frac_b) = (ne / (ne + nb), nb / (ne + nb));
        let smooth = bsdf.flags().has(crate::bsdfs::BsdfFlags::SMOOTH);
        let r = si.ref_point();

        if smooth {
            for _ in 0..self.emitter_samples {
                let u = sampler.next_2d();
                let Some((ds, em_weight, _)) = scene.sample_emitter_direction(&r, u, &si, stats) else { continue };
                let wo = si.sh_frame.to_local(ds.d);
                let (f, pdf_b) = bsdf.eval_pdf(&si, wi, wo, TransportMode::Radiance);
                if f.is_black() {
                    continue;
                }
                let mis = if ds.delta { 1.0 } else { mis_power(ds.pdf * frac_e, pdf_b * frac_b) };
                result += f * em_weight * (mis / ne);
            }
        }
        for _ in 0..self.bsdf_samples {
            let u1 = sampler.next_1d();
            let u2 = sampler.next_2d();
            let Some(bs) = bsdf.sample(&si, wi, u1, u2, TransportMode::Radiance) else { continue };
            if bs.weight.is_black() {
                continue;
            }
            let d = si.sh_frame.to_world(bs.wo);
            let next = Ray::new(si.spawn_origin(d), d, ray.time);
            let delta = bs.lobe.has(crate::bsdfs::BsdfFlags::DELTA);
            match scene.intersect_hit(&next, 0.0, stats) {
                Some(h) => {
                    // Only emitters contribute: the interaction is computed for them alone.
                    if scene.emitter_of_hit(&h).is_none() {
                        continue;
                    }
                    let hit = scene.interaction(&h);
                    let Some((le, pdf_e)) = scene.emitted_with_pdf(&hit, &r) else { continue };
                    let mis = if delta { 1.0 } else { mis_power(bs.pdf * frac_b, pdf_e * frac_e) };
                    result += bs.weight * le * (mis / nb);
                }
                None => {
                    let Some((le, pdf_e)) = scene.environment_with_pdf(d, &r) else { continue };
                    let mis = if delta { 1.0 } else { mis_power(bs.pdf * frac_b, pdf_e * frac_e) };
                    result += bs.weight * le * (mis / nb);
                }
            }
        }
        result
    }
}
