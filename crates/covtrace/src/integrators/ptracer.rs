//! `ptracer`: particle (light) tracing as Mitsuba 3's `ptracer`. Light paths start on
//! emitters (picked by power); every surface vertex is connected to the sensor and the
//! result splatted onto the film where the connection lands. Directly visible area and
//! environment emitters are connected from a point sampled on them. Parameters:
//! `max_depth` (-1 = unbounded; 1 = visible emitters only, 2 = direct light), `rr_depth`
//! (5), `hide_emitters` (false), `samples_per_pass` (all at once by default).
//!
//! `spp` counts light paths per pixel of the crop window. Each crop pixel's index only
//! seeds its paths; the pixels are split into a fixed number of chunks (depending on the crop
//! size alone), each accumulating into its own crop-sized buffer, merged in chunk order: the
//! image depends on the seed, never on the thread count.
use super::{Integrator, Progress, RayStats, RenderOptions, RenderResult};
use crate::bsdfs::{BsdfFlags, TransportMode};
use crate::emitters::{DirectionSample, RefPoint};
use crate::error::{Error, Result};
use crate::film::RFilter;
use crate::geometry::SurfaceInteraction;
use crate::math::{vec2, Color, Ray, Vec2, Vec3};
use crate::samplers::Sampler;
use crate::scene::props::Node;
use crate::scene::Scene;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;

pub fn load(node: &Node) -> Result<Arc<dyn Integrator>> {
    let max_depth = node.integer("max_depth", -1)?;
    let rr_depth = node.integer("rr_depth", 5)?;
    let hide_emitters = node.boolean("hide_emitters", false)?;
    let spp_pass = node.integer_opt("samples_per_pass")?;
    node.check_all_used(&["max_depth", "rr_depth", "hide_emitters", "samples_per_pass"])?;
    if max_depth < -1 {
        return Err(Error::at(&node.loc, format!("ptracer: max_depth must be -1 (unbounded) or ≥ 0, got {}", max_depth)));
    }
    if rr_depth < 1 {
        return Err(Error::at(&node.loc, format!("ptracer: rr_depth must be ≥ 1, got {}", rr_depth)));
    }
    // Mitsuba's default, (size_t) -1, means "everything in one pass".
    let samples_per_pass = match spp_pass {
        None | Some(-1) => None,
        Some(n) if n >= 1 => Some(n.min(u32::MAX as i64) as u32),
        Some(n) => return Err(Error::at(&node.loc, format!("ptracer: samples_per_pass must be ≥ 1, got {}", n))),
    };
    Ok(Arc::new(PTracer {
        max_depth: if max_depth < 0 { u32::MAX } else { max_depth.min(u32::MAX as i64) as u32 },
        rr_depth: rr_depth.min(u32::MAX as i64) as u32,
        hide_emitters,
        samples_per_pass,
    }))
}

#[derive(Debug)]
pub struct PTracer {
    /// Longest path in segments; u32::MAX for unbounded.
    pub max_depth: u32,
    pub rr_depth: u32,
    pub hide_emitters: bool,
    pub samples_per_pass: Option<u32>,
}

/// Crop-sized RGB accumulation of filtered splats (filter normalised to unit integral).
struct Splats {
    filter: RFilter,
    inv_norm: f32,
    crop_offset: [u32; 2],
    crop_size: [u32; 2],
    data: Vec<f32>,
    rejected: u64,
}

impl Splats {
    fn new(filter: RFilter, crop_offset: [u32; 2], crop_size: [u32; 2]) -> Splats {
        let i = filter.integral();
        let inv_norm = if i > 0.0 { (1.0 / (i * i)) as f32 } else { 0.0 };
        Splats { filter, inv_norm, crop_offset, crop_size, data: vec![0.0; crop_size[0] as usize * crop_size[1] as usize * 3], rejected: 0 }
    }

    /// Add `v` around continuous full-film position `pos` to every pixel whose centre is
    /// within the filter radius (half-open, as `ImageBlock::put`).
    fn splat(&mut self, pos: Vec2, v: Color) {
        if !(v.is_finite() && pos.x.is_finite() && pos.y.is_finite()) {
            self.rejected += 1;
            return;
        }
        if v.is_black() {
            return;
        }
        let r = self.filter.radius() as f64;
        let px = pos.x as f64 - self.crop_offset[0] as f64;
        let py = pos.y as f64 - self.crop_offset[1] as f64;
        let x0 = ((px - r - 0.5).floor() + 1.0).max(0.0) as i64;
        let x1 = ((px + r - 0.5).floor()).min(self.crop_size[0] as f64 - 1.0) as i64;
        let y0 = ((py - r - 0.5).floor() + 1.0).max(0.0) as i64;
        let y1 = ((py + r - 0.5).floor()).min(self.crop_size[1] as f64 - 1.0) as i64;
        let w = self.crop_size[0] as usize;
        for y in y0..=y1 {
            let wy = self.filter.eval((y as f64 + 0.5 - py) as f32) * self.inv_norm;
            if wy == 0.0 {
                continue;
            }
            for x in x0..=x1 {
                let wt = self.filter.eval((x as f64 + 0.5 - px) as f32) * wy;
                if wt == 0.0 {
                    continue;
                }
                let i = (y as usize * w + x as usize) * 3;
                self.data[i] += v.r * wt;
                self.data[i + 1] += v.g * wt;
                self.data[i + 2] += v.b * wt;
            }
        }
    }
}

/// Number of accumulation chunks for a crop of `pixels`: at most 16, and at most ~48M
/// floats of buffers in all; a function of the crop size only (determinism).
fn chunk_count(pixels: usize) -> usize {
    (48_000_000 / (3 * pixels.max(1))).clamp(1, 16).min(pixels.max(1))
}

impl PTracer {
    /// Splat a connection from a point on an emitter (or at infinity) to the sensor.
    fn visible_emitters(&self, scene: &Scene, sampler: &mut Sampler, time: f32, out: &mut Splats, stats: &mut RayStats) {
        let u_sel = sampler.next_1d();
        let u_pos = sampler.next_2d();
        let u_sensor = sampler.next_2d();
        let Some((idx, pmf, _)) = scene.sample_emitter(u_sel) else { return };
        let e = &scene.emitters[idx as usize];
        if e.is_delta() {
            return;
        }
        let sensor = &scene.sensor;
        if e.is_environment() {
            // Sample a direction from the camera's position, convert to area measure at a
            // far point (Mitsuba's approach); orthographic cameras see the environment along
            // a single direction, which this cannot sample.
            if matches!(sensor.projection, crate::sensors::Projection::Orthographic(_)) {
                return;
            }
            let cam = sensor.to_world.eval(time).point(Vec3::ZERO);
            let r = RefPoint { p: cam, n: Vec3::ZERO, time };
            let Some((ds, w)) = e.sample_direction(&scene.geometry, &r, u_pos) else { return };
            let Some(ss) = sensor.sample_direction(ds.p, time, u_sensor) else { return };
            let v = w * (ds.dist * ds.dist * ss.weight / pmf);
            if v.is_black() {
                return;
            }
            let to = DirectionSample { p: ss.p, n: Vec3::ZERO, uv: Vec2::default(), d: ss.d, dist: ss.dist, pdf: 1.0, delta: true };
            if !scene.occluded(ds.p, Vec3::ZERO, &to, time, stats) {
                out.splat(ss.film, v);
            }
            return;
        }
        let Some(ps) = e.sample_position(&scene.geometry, time, u_pos) else { return };
        let Some(ss) = sensor.sample_direction(ps.p, time, u_sensor) else { return };
        let cos_e = ps.n.dot(ss.d);
        if !(cos_e > 0.0) {
            return;
        }
        let mut si = SurfaceInteraction::at_point(ps.p, ps.n, ps.uv, time, e.shape().unwrap_or(0));
        si.wi_world = ss.d;
        let le = e.eval(&si);
        let v = le * (cos_e / ps.pdf * ss.weight / pmf);
        if v.is_black() {
            return;
        }
        let to = DirectionSample { p: ss.p, n: Vec3::ZERO, uv: Vec2::default(), d: ss.d, dist: ss.dist, pdf: 1.0, delta: true };
        if !scene.occluded(ps.p, ps.n, &to, time, stats) {
            out.splat(ss.film, v);
        }
    }

    /// One light path: emitter ray, then connect every surface vertex to the sensor.
    fn light_path(&self, scene: &Scene, sampler: &mut Sampler, out: &mut Splats, stats: &mut RayStats) {
        if self.max_depth == 0 {
            return;
        }
        let time = scene.sensor.sample_time(sampler.next_1d());
        if !self.hide_emitters {
            self.visible_emitters(scene, sampler, time, out, stats);
        }
        let u_sel = sampler.next_1d();
        let u_pos = sampler.next_2d();
        let u_dir = sampler.next_2d();
        let Some((idx, pmf, _)) = scene.sample_emitter(u_sel) else { return };
        let Some(er) = scene.emitters[idx as usize].sample_ray(&scene.geometry, time, u_pos, u_dir) else { return };
        let mut throughput = er.weight / pmf;
        if throughput.is_black() || !throughput.is_finite() {
            return;
        }
        let mut eta = 1.0f32;
        let mut depth = 1u32;
        let Some(mut si) = scene.intersect(&er.ray, 0.0, stats) else { return };
        if depth >= self.max_depth {
            return;
        }
        let sensor = &scene.sensor;
        loop {
            let Some(bsdf) = scene.bsdf(&si) else { break };
            let wi = si.sh_frame.to_local(si.wi_world);
            let wi_ng = si.ng.dot(si.wi_world);
            let u_sensor = sampler.next_2d();
            if bsdf.flags().has(BsdfFlags::SMOOTH) {
                if let Some(ss) = sensor.sample_direction(si.p, time, u_sensor) {
                    let wo = si.sh_frame.to_local(ss.d);
                    let wo_ng = si.ng.dot(ss.d);
                    // No light leaks through shading normals; adjoint correction (Veach 5.3).
                    if wi_ng * wi.z > 0.0 && wo_ng * wo.z > 0.0 {
                        let f = bsdf.eval(&si, wi, wo, TransportMode::Importance);
                        let correction = ((wi.z * wo_ng) / (wo.z * wi_ng)).abs();
                        let v = throughput * f * (ss.weight * correction);
                        if !v.is_black() {
                            let to =
                                DirectionSample { p: ss.p, n: Vec3::ZERO, uv: Vec2::default(), d: ss.d, dist: ss.dist, pdf: 1.0, delta: true };
                            if !scene.occluded(si.p, si.ng, &to, time, stats) {
                                out.splat(ss.film, v);
                            }
                        }
                    }
                }
            }
            let u1 = sampler.next_1d();
            let u2 = sampler.next_2d();
            let Some(bs) = bsdf.sample(&si, wi, u1, u2, TransportMode::Importance) else { break };
            let d = si.sh_frame.to_world(bs.wo);
            let wo_ng = si.ng.dot(d);
            if !(wi_ng * wi.z > 0.0 && wo_ng * bs.wo.z > 0.0) {
                break;
            }
            let correction = ((wi.z * wo_ng) / (bs.wo.z * wi_ng)).abs();
            throughput *= bs.weight * correction;
            eta *= bs.eta;
            if throughput.is_black() || !throughput.is_finite() {
                break;
            }
            let ray = Ray::new(si.spawn_origin(d), d, time);
            let Some(next) = scene.intersect(&ray, 0.0, stats) else { break };
            si = next;
            depth += 1;
            if depth >= self.max_depth {
                break;
            }
            if depth > self.rr_depth {
                let q = (throughput.max_component() * eta * eta).min(0.95);
                if sampler.next_1d() >= q {
                    break;
                }
                throughput = throughput / q;
            }
        }
    }
}

impl Integrator for PTracer {
    fn render(&self, scene: &Scene, opts: &RenderOptions, progress: &dyn Progress) -> Result<RenderResult> {
        let start = Instant::now();
        let film = &scene.film;
        let target_spp = match (opts.spp, opts.time_budget) {
            (Some(s), _) => s,
            (None, Some(_)) => u32::MAX,
            (None, None) => scene.sampler.sample_count().max(1),
        };
        if target_spp == 0 {
            return Err(Error::new("spp must be at least 1"));
        }
        let (co, cs) = (film.crop_offset, film.crop_size);
        let pixels = cs[0] as usize * cs[1] as usize;
        progress.start(if opts.time_budget.is_none() { Some(pixels as u64 * target_spp as u64) } else { None });
        let mut sampler = scene.sampler.clone();
        sampler.set_seed(opts.seed);
        if opts.spp.is_some() {
            sampler.set_sample_count(target_spp);
        }
        let chunks = chunk_count(pixels);
        let ranges: Vec<(usize, usize)> = (0..chunks).map(|c| (c * pixels / chunks, (c + 1) * pixels / chunks)).collect();
        let mut total = vec![0.0f32; pixels * 3];
        let (mut done_spp, mut rays, mut rejected) = (0u32, 0u64, 0u64);

        crate::render::with_threads(opts.threads, || {
            while done_spp < target_spp {
                let remaining = target_spp - done_spp;
                let pass = match opts.time_budget {
                    None => self.samples_per_pass.unwrap_or(remaining).min(remaining),
                    Some(budget) => {
                        let elapsed = start.elapsed().as_secs_f64();
                        if done_spp == 0 {
                            1
                        } else {
                            let per_spp = elapsed / done_spp as f64;
                            let left = budget - elapsed;
                            if left < per_spp {
                                break;
                            }
                            let n = ((left * 0.25 / per_spp).floor() as u32).clamp(1, remaining);
                            self.samples_per_pass.map_or(n, |p| n.min(p))
                        }
                    }
                };
                let s0 = done_spp;
                let results: Vec<(Splats, u64)> = ranges
                    .par_iter()
                    .map(|&(a, b)| {
                        let mut out = Splats::new(film.filter, co, cs);
                        let mut sampler = sampler.clone();
                        let mut stats = RayStats::default();
                        let mut since = 0u64;
                        for i in a..b {
                            let px = [co[0] + (i % cs[0] as usize) as u32, co[1] + (i / cs[0] as usize) as u32];
                            for s in s0..s0 + pass {
                                sampler.start_pixel_sample(px, s);
                                self.light_path(scene, &mut sampler, &mut out, &mut stats);
                            }
                            since += pass as u64;
                            if since >= 4096 {
                                progress.advance(since);
                                since = 0;
                            }
                        }
                        progress.advance(since);
                        (out, stats.rays)
                    })
                    .collect();
                for (out, r) in &results {
                    for (t, v) in total.iter_mut().zip(&out.data) {
                        *t += *v;
                    }
                    rays += r;
                    rejected += out.rejected;
                }
                done_spp += pass;
            }
        })?;
        progress.finish();

        // Each path carries importance normalised over the full film.
        let full = film.width as f64 * film.height as f64;
        let scale = if done_spp > 0 { (full / (pixels as f64 * done_spp as f64)) as f32 } else { 0.0 };
        let mut dev = film.fresh(Vec::new());
        dev.filter = RFilter::Box { radius: 0.5 };
        let mut block = dev.block([0, 0], cs);
        for y in 0..cs[1] {
            for x in 0..cs[0] {
                let i = (y as usize * cs[0] as usize + x as usize) * 3;
                let c = Color { r: total[i] * scale, g: total[i + 1] * scale, b: total[i + 2] * scale };
                block.put(vec2((co[0] + x) as f32 + 0.5, (co[1] + y) as f32 + 0.5), c, &[]);
            }
        }
        dev.put_block(&block);
        Ok(RenderResult {
            image: dev.develop(),
            spp: done_spp,
            seconds: start.elapsed().as_secs_f64(),
            rays,
            samples: pixels as u64 * done_spp as u64,
            rejected,
            phases: Vec::new(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrators::path::Path;
    use crate::integrators::{NoProgress, Sampling};
    use crate::scene::Scene;

    fn cornell(res: u32, extra: &str) -> Option<Scene> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cornell-box.xml");
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(_) => {
                eprintln!("SKIPPED: {} not found", path.display());
                return None;
            }
        };
        let text = text.replace("</scene>", &format!("{}</scene>", extra));
        let defs = [("res".to_string(), res.to_string())];
        Some(crate::scene::load_str(&text, path.parent().unwrap(), &defs).expect("cornell box loads"))
    }

    fn opts(spp: u32, seed: u64, threads: usize) -> RenderOptions {
        RenderOptions { spp: Some(spp), time_budget: None, threads, seed }
    }

    /// Means of the luminance over 8x8-pixel blocks.
    fn block_means(img: &crate::film::Image) -> Vec<f64> {
        let (bw, bh) = (img.width / 8, img.height / 8);
        let mut out = vec![0.0f64; (bw * bh) as usize];
        for y in 0..bh * 8 {
            for x in 0..bw * 8 {
                let p = img.pixel(x, y);
                let l = 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
                out[((y / 8) * bw + x / 8) as usize] += l / 64.0;
            }
        }
        out
    }

    /// Mean and standard error over independent runs, per block.
    fn stats(runs: &[Vec<f64>]) -> Vec<(f64, f64)> {
        let k = runs.len() as f64;
        (0..runs[0].len())
            .map(|b| {
                let m = runs.iter().map(|r| r[b]).sum::<f64>() / k;
                let v = runs.iter().map(|r| (r[b] - m).powi(2)).sum::<f64>() / (k - 1.0);
                (m, (v / k).sqrt())
            })
            .collect()
    }

    /// Light tracing and path tracing estimate the same image of the diffuse Cornell box
    /// (max_depth 6, direct view of the light included). 16 independent runs of each give a
    /// mean and standard error per 8x8 block (luminance); every block's difference must be
    /// within 6 combined standard errors (Student t with 15+ dof: two-sided p < 1e-4 per
    /// block, < 0.2% over the 16 blocks), and the image totals within 4.
    #[test]
    fn ptracer_matches_path_on_cornell_box() {
        let Some(scene) = cornell(32, "") else { return };
        let path = Sampling(Box::new(Path { max_depth: 6, rr_depth: 5, hide_emitters: false }));
        let pt = PTracer { max_depth: 6, rr_depth: 5, hide_emitters: false, samples_per_pass: None };
        let runs = 16u64;
        let mut a = Vec::new();
        let mut b = Vec::new();
        for s in 0..runs {
            a.push(block_means(&path.render(&scene, &opts(64, 100 + s, 0), &NoProgress).unwrap().image));
            b.push(block_means(&pt.render(&scene, &opts(64, 200 + s, 0), &NoProgress).unwrap().image));
        }
        let (sa, sb) = (stats(&a), stats(&b));
        let mut worst = 0.0f64;
        for (i, (x, y)) in sa.iter().zip(&sb).enumerate() {
            let z = (x.0 - y.0) / (x.1 * x.1 + y.1 * y.1).sqrt();
            eprintln!("block {:2}: path {:.5} ± {:.5}  ptracer {:.5} ± {:.5}  z {:+.2}", i, x.0, x.1, y.0, y.1, z);
            worst = worst.max(z.abs());
        }
        assert!(worst < 6.0, "a block differs by {} standard errors", worst);
        let tot = |s: &[(f64, f64)]| (s.iter().map(|v| v.0).sum::<f64>(), s.iter().map(|v| v.1 * v.1).sum::<f64>().sqrt());
        let (ta, tb) = (tot(&sa), tot(&sb));
        let z = (ta.0 - tb.0) / (ta.1 * ta.1 + tb.1 * tb.1).sqrt();
        assert!(z.abs() < 4.0, "totals {} ± {} vs {} ± {}", ta.0, ta.1, tb.0, tb.1);
        assert!(ta.0 > 0.05, "the image is lit");
    }

    /// max_depth 1 shows only the directly visible light; with hide_emitters, nothing; the
    /// light's own pixels under path tracing match (same 6-sigma rule over 16 runs).
    #[test]
    fn max_depth_one_is_the_visible_light_only() {
        let Some(scene) = cornell(32, "") else { return };
        let pt = PTracer { max_depth: 1, rr_depth: 5, hide_emitters: false, samples_per_pass: None };
        let path = Sampling(Box::new(Path { max_depth: 1, rr_depth: 5, hide_emitters: false }));
        let mut a = Vec::new();
        let mut b = Vec::new();
        for s in 0..16 {
            a.push(block_means(&path.render(&scene, &opts(16, 10 + s, 0), &NoProgress).unwrap().image));
            b.push(block_means(&pt.render(&scene, &opts(16, 50 + s, 0), &NoProgress).unwrap().image));
        }
        for (x, y) in stats(&a).iter().zip(&stats(&b)) {
            let se = (x.1 * x.1 + y.1 * y.1).sqrt();
            assert!((x.0 - y.0).abs() <= 6.0 * se + 1e-6, "{:?} vs {:?}", x, y);
        }
        assert!(stats(&b).iter().any(|v| v.0 > 0.1), "the light is visible");
        let black = |img: &crate::film::Image| img.data.chunks(img.channels.len()).all(|p| p[0] == 0.0 && p[1] == 0.0 && p[2] == 0.0);
        let hidden = PTracer { max_depth: 1, rr_depth: 5, hide_emitters: true, samples_per_pass: None };
        assert!(black(&hidden.render(&scene, &opts(4, 1, 0), &NoProgress).unwrap().image));
        let none = PTracer { max_depth: 0, rr_depth: 5, hide_emitters: false, samples_per_pass: None };
        assert!(black(&none.render(&scene, &opts(4, 1, 0), &NoProgress).unwrap().image));
    }

    /// Same seed, different thread counts and pass splits: bit-identical images.
    #[test]
    fn deterministic_across_threads_and_passes() {
        let Some(scene) = cornell(24, "") else { return };
        let pt = PTracer { max_depth: 4, rr_depth: 2, hide_emitters: false, samples_per_pass: None };
        let one = pt.render(&scene, &opts(6, 9, 1), &NoProgress).unwrap();
        let two = pt.render(&scene, &opts(6, 9, 2), &NoProgress).unwrap();
        assert_eq!(one.image, two.image);
        assert_eq!(one.spp, 6);
        assert_eq!(one.samples, 24 * 24 * 6);
        let split = PTracer { samples_per_pass: Some(4), ..pt };
        let three = split.render(&scene, &opts(6, 9, 2), &NoProgress).unwrap();
        // Passes change the summation order only: equal up to rounding.
        for (x, y) in one.image.data.iter().zip(&three.image.data) {
            assert!((x - y).abs() <= 1e-4 * x.abs().max(1.0), "{} vs {}", x, y);
        }
        let other = pt.render(&scene, &opts(6, 10, 2), &NoProgress).unwrap();
        assert_ne!(one.image, other.image, "the seed matters");
    }

    #[test]
    fn xml_parameters() {
        let ok = |xml: &str| {
            let root = crate::scene::parse_str(&format!(r#"<scene version="3.0.0">{}</scene>"#, xml), std::path::Path::new("t.xml"), &[])
                .unwrap();
            let child = root.children_with_tag("integrator").next().unwrap();
            load(&child.node)
        };
        assert!(ok(r#"<integrator type="ptracer"><integer name="max_depth" value="3"/><integer name="samples_per_pass" value="2"/></integrator>"#).is_ok());
        let e = ok(r#"<integrator type="ptracer"><integer name="max_depth" value="-3"/></integrator>"#).unwrap_err();
        assert!(e.to_string().contains("max_depth"), "{}", e);
        let e = ok(r#"<integrator type="ptracer"><integer name="samples_per_pass" value="0"/></integrator>"#).unwrap_err();
        assert!(e.to_string().contains("samples_per_pass"), "{}", e);
        let e = ok(r#"<integrator type="ptracer"><float name="bogus" value="1"/></integrator>"#).unwrap_err();
        assert!(e.to_string().contains("bogus"), "{}", e);
    }

    /// Thin lens and orthographic sensors: light tracing against path tracing on the Cornell
    /// box (8x8 blocks, 12 runs each, 6 combined standard errors; Student t with 11+ dof,
    /// p < 2e-4 per block).
    #[test]
    fn ptracer_matches_path_with_thinlens_and_orthographic() {
        use crate::sensors::{Orthographic, Projection, ThinLens};
        let Some(base) = cornell(32, "") else { return };
        let Projection::Perspective(pinhole) = base.sensor.projection.clone() else { panic!("perspective expected") };
        let variants = [
            Projection::ThinLens(ThinLens { pinhole, aperture_radius: 0.08, focus_distance: 3.0 }),
            Projection::Orthographic(Orthographic),
        ];
        for proj in variants {
            let mut scene = cornell(32, "").unwrap();
            scene.sensor.projection = proj.clone();
            let path = Sampling(Box::new(Path { max_depth: 4, rr_depth: 5, hide_emitters: false }));
            let pt = PTracer { max_depth: 4, rr_depth: 5, hide_emitters: false, samples_per_pass: None };
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for s in 0..12 {
                a.push(block_means(&path.render(&scene, &opts(32, 500 + s, 0), &NoProgress).unwrap().image));
                b.push(block_means(&pt.render(&scene, &opts(32, 600 + s, 0), &NoProgress).unwrap().image));
            }
            let mut worst = 0.0f64;
            for (x, y) in stats(&a).iter().zip(&stats(&b)) {
                let z = (x.0 - y.0) / (x.1 * x.1 + y.1 * y.1).sqrt().max(1e-12);
                worst = worst.max(z.abs());
            }
            assert!(worst < 6.0, "{:?}: a block differs by {} standard errors", proj, worst);
            assert!(stats(&b).iter().map(|v| v.0).sum::<f64>() > 0.5, "{:?}: the image is lit", proj);
        }
    }

    /// An environment-lit scene (Mitsuba's museum.exr, rotated, scaled; a diffuse sphere on
    /// a plane; plus a directional light and a constant fill, so every infinite emitter's
    /// `sample_ray` runs): light tracing against path tracing, both ours, 8x8 blocks, 16
    /// runs each, 6 combined standard errors (Student t, 15 dof: p < 1e-4 per block).
    #[test]
    fn envmap_scene_ptracer_matches_path() {
        let Some(shared) = crate::testing::shared_dir("envmap scene") else { return };
        let exr = shared.join("scenes/mitsuba-data/common/textures/museum.exr");
        let xml = format!(
            r#"<scene version="3.0.0">
            <sensor type="perspective">
                <float name="fov" value="45"/>
                <transform name="to_world"><lookat origin="0, 1.5, 4" target="0, 0.4, 0" up="0, 1, 0"/></transform>
                <film type="hdrfilm"><integer name="width" value="32"/><integer name="height" value="32"/>
                    <rfilter type="box"/></film>
            </sensor>
            <bsdf type="diffuse" id="w"><rgb name="reflectance" value="0.7, 0.6, 0.5"/></bsdf>
            <shape type="sphere"><point name="center" x="0" y="0.5" z="0"/><float name="radius" value="0.5"/><ref id="w"/></shape>
            <shape type="rectangle"><transform name="to_world"><scale value="2"/><rotate x="1" angle="-90"/></transform><ref id="w"/></shape>
            <emitter type="envmap"><string name="filename" value="{}"/><float name="scale" value="0.5"/>
                <transform name="to_world"><rotate y="1" angle="60"/></transform></emitter>
            <emitter type="directional"><vector name="direction" x="0.3" y="-1" z="-0.2"/><rgb name="irradiance" value="0.8"/></emitter>
            <emitter type="constant"><rgb name="radiance" value="0.05"/></emitter>
            </scene>"#,
            exr.display()
        );
        let scene = crate::scene::load_str(&xml, std::path::Path::new("env.xml"), &[]).expect("loads");
        let path = Sampling(Box::new(Path { max_depth: 3, rr_depth: 5, hide_emitters: false }));
        let pt = PTracer { max_depth: 3, rr_depth: 5, hide_emitters: false, samples_per_pass: None };
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for s in 0..16 {
            a.push(block_means(&path.render(&scene, &opts(32, 300 + s, 0), &NoProgress).unwrap().image));
            b.push(block_means(&pt.render(&scene, &opts(32, 400 + s, 0), &NoProgress).unwrap().image));
        }
        let mut worst = 0.0f64;
        for (i, (x, y)) in stats(&a).iter().zip(&stats(&b)).enumerate() {
            let z = (x.0 - y.0) / (x.1 * x.1 + y.1 * y.1).sqrt();
            eprintln!("env block {:2}: path {:.5} ± {:.5}  ptracer {:.5} ± {:.5}  z {:+.2}", i, x.0, x.1, y.0, y.1, z);
            worst = worst.max(z.abs());
        }
        assert!(worst < 6.0, "a block differs by {} standard errors", worst);
    }
}

/// Renders of Mitsuba 3's regression scenes against Mitsuba's reference images.
#[cfg(test)]
mod reference_tests {
    use crate::integrators::{NoProgress, RenderOptions};

    /// Render `scene` (relative to the shared tests folder) `runs` times with different
    /// seeds and compare region means (`block` x `block` pixels, luminance) with Mitsuba's
    /// reference. The reference's own noise is taken as 1% relative (its `_var` files hold
    /// per-sample variances of an unknown sample count); our standard error comes from the
    /// runs. |ours - ref| must be within `k` combined standard errors on every block whose
    /// reference value is at least 5% of the brightest block's (dimmer blocks are filter
    /// spill around hard edges, see the report).
    fn compare(rel: &str, reference: &str, defs: &[(&str, &str)], spp: u32, runs: u64, block: u32, k: f64) {
        let Some(shared) = crate::testing::shared_dir(rel) else { return };
        let dir = shared.join("scenes/mitsuba-data/tests/scenes");
        let defs: Vec<(String, String)> = defs.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
        let scene = crate::scene::load_file(&dir.join(rel), &defs).expect("scene loads");
        let r = crate::film::read_image(&dir.join(reference)).expect("reference");
        let lum = |p: &[f32]| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
        let (bw, bh) = (r.width / block, r.height / block);
        let nb = (bw * bh) as usize;
        let means = |img: &crate::film::Image| {
            assert_eq!((img.width, img.height), (r.width, r.height), "resolution differs from the reference");
            let mut m = vec![0.0f64; nb];
            for y in 0..bh * block {
                for x in 0..bw * block {
                    m[((y / block) * bw + x / block) as usize] += lum(img.pixel(x, y)) / (block * block) as f64;
                }
            }
            m
        };
        let rm = means(&r);
        let brightest = rm.iter().cloned().fold(0.0f64, f64::max);
        let all: Vec<Vec<f64>> = (0..runs)
            .map(|s| {
                let o = RenderOptions { spp: Some(spp), time_budget: None, threads: 0, seed: 1000 + s };
                means(&scene.integrator.render(&scene, &o, &NoProgress).expect("render").image)
            })
            .collect();
        let mut worst = (0.0f64, 0usize);
        let mut compared = 0;
        for b in 0..nb {
            if rm[b] < 0.05 * brightest {
                continue;
            }
            compared += 1;
            let m = all.iter().map(|r| r[b]).sum::<f64>() / runs as f64;
            let v = all.iter().map(|r| (r[b] - m).powi(2)).sum::<f64>() / (runs as f64 - 1.0) / runs as f64;
            let se = (v + (0.01 * rm[b]).powi(2)).sqrt();
            let z = (m - rm[b]) / se;
            eprintln!("{} block {:3}: ours {:.5} ± {:.5}  ref {:.5}  z {:+.2}", rel, b, m, v.sqrt(), rm[b], z);
            if z.abs() > worst.0 {
                worst = (z.abs(), b);
            }
        }
        assert!(compared * 3 >= nb, "{}: only {} of {} blocks compared", rel, compared, nb);
        assert!(worst.0 < k, "{}: block {} differs by {:.1} standard errors", rel, worst.1, worst.0);
    }

    /// Mitsuba's `ptracer` regression scene: area lights (textured, meshes), spots (one
    /// textured), a projector and a point light, light traced. 32x32 blocks, 8 runs:
    /// 6 standard errors (Student t, 7 dof: two-sided p ≈ 5e-4 per block, 32 blocks; the
    /// 1% reference term makes it more lenient still).
    #[test]
    fn various_emitters_ptracer_matches_mitsuba() {
        compare("various_emitters/test_various_emitters_ptracer.xml", "various_emitters/refs/test_various_emitters_ref_rgb.exr", &[], 32, 8, 32, 6.0);
    }

    /// The same scene through the path tracer (checks sampling from a reference point).
    #[test]
    fn various_emitters_path_matches_mitsuba() {
        compare(
            "various_emitters/test_various_emitters_ptracer.xml",
            "various_emitters/refs/test_various_emitters_ref_rgb.exr",
            &[("integrator", "path")],
            32,
            8,
            32,
            6.0,
        );
    }

    /// Mitsuba's projector scenes (direct illumination, 8x8 blocks, 8 runs, 6 σ as above):
    /// the constant one checks the π normalisation (a white diffuse plane reads exactly 1).
    #[test]
    fn projector_constant_matches_mitsuba() {
        compare("projector/test_projector_constant_direct.xml", "projector/refs/test_projector_constant_ref_rgb.exr", &[], 16, 8, 8, 6.0);
    }

    #[test]
    fn projector_textured_matches_mitsuba() {
        compare("projector/test_projector_textured_direct.xml", "projector/refs/test_projector_textured_ref_rgb.exr", &[], 16, 8, 8, 6.0);
    }
}
