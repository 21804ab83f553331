//! The 5D light-field ray tracer: radiance of the local light field around one pixel's central camera
//! ray, sampled on a regular grid with the scene's own integrator.
//!
//! Definition. The light field is taken where the central ray leaves the camera, in the camera's frame
//! (`x` right, `y` up on the image, `z` the central ray's direction): grid point
//! `(δx, δy, δθ, δφ, δt)` is the ray from `o + δx·x + δy·y` in direction `∝ z + δθ·x + δφ·y` at time
//! `t₀ + δt·(shutter_close − shutter_open)`, `o` the central ray's origin and `t₀` the middle of the
//! shutter. `x, y` are in scene units, `θ, φ` tangent offsets, `t` shutter intervals. The value is the
//! luminance (Rec. 709 weights) of the linear RGB radiance returned by the integrator's `li`.
use super::measure::Grid;
use crate::error::{Error, Result};
use crate::frequency::covariance::{cross, dot, normalize, Vec3d};
use crate::integrators::{RayStats, SamplingIntegrator};
use crate::math::{vec2, Ray, Vec3};
use crate::scene::Scene;
use crate::sensors::SensorRay;
use rayon::prelude::*;

/// Where and how the light field is sampled.
#[derive(Clone, Copy, Debug)]
pub struct ProbeFrame {
    pub origin: Vec3d,
    pub x: Vec3d,
    pub y: Vec3d,
    pub z: Vec3d,
    /// Scene time at `δt = 0` (middle of the shutter).
    pub t0: f64,
    /// Shutter length in scene time (0 for a static camera).
    pub shutter: f64,
    /// Distance along the central ray to the first surface (the scene's bounding-box diagonal if the
    /// central ray escapes).
    pub hit_distance: f64,
    /// Size of one pixel's footprint on the plane orthogonal to the central ray at `hit_distance`
    /// (scene units), along x and y.
    pub pixel_footprint: [f64; 2],
    /// Ray start parameter of the central camera ray (the sensor's near clip).
    pub t_min: f32,
}

/// Number of pixel footprints spanned by the default grid: the step of the grid is one pixel.
pub fn default_half_extent(frame: &ProbeFrame, n: [usize; 5]) -> [f64; 5] {
    let hx = 0.5 * n[0] as f64 * frame.pixel_footprint[0];
    let hy = 0.5 * n[1] as f64 * frame.pixel_footprint[1];
    let d = frame.hit_distance;
    [hx, hy, 0.5 * n[2] as f64 * frame.pixel_footprint[0] / d, 0.5 * n[3] as f64 * frame.pixel_footprint[1] / d, 0.5]
}

fn v3(v: Vec3) -> Vec3d {
    [v.x as f64, v.y as f64, v.z as f64]
}

fn f3(v: Vec3d) -> Vec3 {
    Vec3 { x: v[0] as f32, y: v[1] as f32, z: v[2] as f32 }
}

fn add(a: Vec3d, s: f64, b: Vec3d) -> Vec3d {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

/// The camera frame of the central ray through the centre of `pixel` (full-film pixel coordinates).
pub fn probe_frame(scene: &Scene, pixel: [u32; 2]) -> Result<ProbeFrame> {
    let s = &scene.sensor;
    if pixel[0] >= s.film_size[0] || pixel[1] >= s.film_size[1] {
        return Err(Error::new(format!(
            "pixel {},{} is outside the {}x{} film",
            pixel[0], pixel[1], s.film_size[0], s.film_size[1]
        )));
    }
    let t0 = 0.5 * (s.shutter_open as f64 + s.shutter_close as f64);
    let shutter = (s.shutter_close - s.shutter_open) as f64;
    let ray_at = |fx: f32, fy: f32| s.sample_ray(vec2(fx, fy), vec2(0.5, 0.5), t0 as f32);
    let (px, py) = (pixel[0] as f32 + 0.5, pixel[1] as f32 + 0.5);
    let c = ray_at(px, py);
    let to_world = s.to_world.eval(t0 as f32);
    let z = normalize(v3(c.ray.d));
    // Mitsuba's camera +x points to the image's left: right is −x.
    let right = v3(to_world.vector(Vec3 { x: -1.0, y: 0.0, z: 0.0 }));
    let up = v3(to_world.vector(Vec3 { x: 0.0, y: 1.0, z: 0.0 }));
    let x = normalize(add(right, -dot(right, z), z));
    let y0 = add(up, -dot(up, z), z);
    let y = normalize(add(y0, -dot(y0, x), x));
    if !(dot(cross(x, y), cross(x, y)) > 0.5) {
        return Err(Error::new("degenerate camera frame (to_world has no proper right/up axes)"));
    }
    let mut stats = RayStats::default();
    let hit_distance = match scene.intersect(&c.ray, c.t_min, &mut stats) {
        Some(si) => (si.t as f64).max(1e-6),
        None => {
            let b = scene.geometry.bbox();
            let d = (b.max - b.min).length() as f64;
            if d.is_finite() && d > 0.0 {
                d
            } else {
                1.0
            }
        }
    };
    let o = v3(c.ray.o);
    // One pixel step: change of origin plus change of direction carried to the hit distance.
    let footprint = |r: SensorRay, axis: Vec3d| {
        let d = v3(r.ray.d);
        let tangent = dot(d, axis) / dot(d, z);
        (dot(add(v3(r.ray.o), -1.0, o), axis) + hit_distance * tangent).abs()
    };
    let fx = footprint(ray_at(px + 1.0, py), x);
    let fy = footprint(ray_at(px, py + 1.0), y);
    if !(fx > 0.0 && fy > 0.0 && fx.is_finite() && fy.is_finite()) {
        return Err(Error::new("cannot determine the pixel footprint of the probed pixel"));
    }
    Ok(ProbeFrame { origin: o, x, y, z, t0, shutter, hit_distance, pixel_footprint: [fx, fy], t_min: c.t_min })
}

/// Samples the light field on `grid` (axes X, Y, U, V, T of `frequency`), averaging `spp` estimates per
/// point. Every point uses the same sample indices of `scene.sampler` (common random numbers, seeded by
/// `seed`): the estimator's error is then a smooth function of the ray instead of white noise, and a
/// dimension along which the scene does not vary gives bit-identical values, hence exactly 0 frequency.
pub fn trace_light_field(
    scene: &Scene,
    integrator: &dyn SamplingIntegrator,
    frame: &ProbeFrame,
    pixel: [u32; 2],
    grid: &Grid<5>,
    spp: u32,
    seed: u64,
) -> Vec<f64> {
    let mut sampler = scene.sampler.clone();
    sampler.set_seed(seed);
    sampler.set_sample_count(spp.max(1));
    let t_min = frame.t_min;
    let n = grid.len();
    let chunk = 256;
    let mut data = vec![0.0f64; n];
    data.par_chunks_mut(chunk).enumerate().for_each(|(c, out)| {
        let mut sampler = sampler.clone();
        let mut stats = RayStats::default();
        let mut aovs = vec![0.0f32; integrator.aov_names().len()];
        for (k, v) in out.iter_mut().enumerate() {
            let p = grid.point(c * chunk + k);
            let o = add(add(frame.origin, p[0], frame.x), p[1], frame.y);
            let d = normalize(add(add(frame.z, p[2], frame.x), p[3], frame.y));
            let time = (frame.t0 + p[4] * frame.shutter) as f32;
            let mut ray = Ray::new(f3(o), f3(d), time);
            ray.t_max = scene.sensor.far_clip;
            let sray = SensorRay { ray, t_min, weight: 1.0 };
            let mut sum = 0.0f64;
            for s in 0..spp.max(1) {
                sampler.start_pixel_sample(pixel, s);
                let l = integrator.li(scene, &sray, &mut sampler, &mut stats, &mut aovs);
                let y = 0.2126 * l.r as f64 + 0.7152 * l.g as f64 + 0.0722 * l.b as f64;
                if y.is_finite() {
                    sum += y;
                }
            }
            *v = sum / spp.max(1) as f64;
        }
    });
    data
}
