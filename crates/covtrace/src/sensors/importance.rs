//! Importance toward the sensor, for light tracing: from a scene point, sample a point on the
//! sensor's aperture, find where the connecting ray lands on the film, and weigh it by the
//! sensor's importance so that splatting `weight · (transported value)` at that film position,
//! scaled by (film pixels / paths), estimates the image `sample_ray` renders.
//!
//! With the film's image rectangle of area A on the camera's z = 1 plane, the importance of a
//! pinhole is We = 1 / (A cos⁴θ) (θ from the optical axis); a thin lens spreads it over the
//! lens area; the orthographic camera emits along +z only from a rectangle of world area A.
//! `to_world` is assumed rigid (scaling it changes distances and clips as in `sample_ray`).
use super::{Projection, Sensor};
use crate::math::warp::square_to_uniform_disk_concentric;
use crate::math::{vec2, vec3, Vec2, Vec3};

/// A connection from a scene point to the sensor.
#[derive(Clone, Copy, Debug)]
pub struct SensorSample {
    /// Continuous film position (pixels of the full film, y down).
    pub film: Vec2,
    /// The point on the sensor (world space).
    pub p: Vec3,
    /// Unit direction from the scene point toward `p`.
    pub d: Vec3,
    pub dist: f32,
    /// Importance times the cosine at the sensor over the squared distance and the
    /// aperture sampling density (no cosine at the scene point).
    pub weight: f32,
}

impl Sensor {
    /// Area of the full film's image rectangle on the camera's z = 1 plane (perspective and
    /// thin lens) or in world units (orthographic).
    pub fn image_plane_area(&self, time: f32) -> f32 {
        let aspect = self.aspect();
        match &self.projection {
            Projection::Perspective(p) => 4.0 * p.tan_half_x * p.tan_half_x / aspect,
            Projection::ThinLens(t) => 4.0 * t.pinhole.tan_half_x * t.pinhole.tan_half_x / aspect,
            Projection::Orthographic(_) => {
                let x = self.to_world.eval(time);
                x.vector(Vec3::X).cross(x.vector(Vec3::Y)).length() * 4.0 / aspect
            }
        }
    }

    /// Film coordinates in [0,1)^2 of a point (x, y) on the camera's z = 1 plane.
    #[inline]
    fn plane_to_uv(&self, x: f32, y: f32, tan_half_x: f32, offset: Vec2) -> Option<Vec2> {
        let uv = vec2(0.5 * (1.0 - x / tan_half_x) + offset.x, 0.5 * (1.0 - y * self.aspect() / tan_half_x) + offset.y);
        if (0.0..1.0).contains(&uv.x) && (0.0..1.0).contains(&uv.y) { Some(uv) } else { None }
    }

    /// Connect scene point `p` at `time` to the sensor (`u` samples the aperture). None when
    /// the point is outside the view frustum or the clip range.
    pub fn sample_direction(&self, p: Vec3, time: f32, u: Vec2) -> Option<SensorSample> {
        let x = self.to_world.eval(time);
        let l = x.inverse_point(p);
        let (uv, lens) = match &self.projection {
            Projection::Perspective(c) => {
                if !(l.z > self.near_clip && l.z < self.far_clip) {
                    return None;
                }
                (self.plane_to_uv(l.x / l.z, l.y / l.z, c.tan_half_x, c.offset)?, Vec3::ZERO)
            }
            Projection::ThinLens(t) => {
                if !(l.z > self.near_clip && l.z < self.far_clip) {
                    return None;
                }
                let a = square_to_uniform_disk_concentric(u) * t.aperture_radius;
                let lens = vec3(a.x, a.y, 0.0);
                let q = l - lens;
                // Where the ray from the lens point through p crosses the focus plane,
                // scaled back to z = 1.
                let f = lens + q * (t.focus_distance / q.z);
                let (fx, fy) = (f.x / t.focus_distance, f.y / t.focus_distance);
                (self.plane_to_uv(fx, fy, t.pinhole.tan_half_x, t.pinhole.offset)?, lens)
            }
            Projection::Orthographic(_) => {
                if !(l.z > self.near_clip && l.z < self.far_clip) {
                    return None;
                }
                let uv = vec2(0.5 * (1.0 - l.x), 0.5 * (1.0 - l.y * self.aspect()));
                if !((0.0..1.0).contains(&uv.x) && (0.0..1.0).contains(&uv.y)) {
                    return None;
                }
                (uv, vec3(l.x, l.y, 0.0))
            }
        };
        let sp = x.point(lens);
        let to = sp - p;
        let dist = to.length();
        if !(dist > 0.0) {
            return None;
        }
        let area = self.image_plane_area(time);
        let weight = match &self.projection {
            Projection::Orthographic(_) => 1.0 / area,
            _ => {
                let q = l - lens;
                let cos = q.z / q.length();
                1.0 / (area * cos * cos * cos * dist * dist)
            }
        };
        let film = vec2(uv.x * self.film_size[0] as f32, uv.y * self.film_size[1] as f32);
        Some(SensorSample { film, p: sp, d: to / dist, dist, weight })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{AnimatedTransform, Transform};
    use crate::sensors::{Orthographic, Perspective, ThinLens};

    fn sensor(projection: Projection) -> Sensor {
        let t = Transform::look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]).unwrap();
        Sensor {
            projection,
            to_world: AnimatedTransform::fixed(t),
            near_clip: 0.01,
            far_clip: 100.0,
            shutter_open: 0.0,
            shutter_close: 0.0,
            film_size: [40, 30],
        }
    }

    fn rnd(k: u64) -> f32 {
        crate::samplers::hash::to_unit(crate::samplers::hash::mix64(k ^ 0x3a) as u32)
    }

    /// Connecting back from the point a camera ray reaches lands on the film position the
    /// ray came from (perspective, thin lens with the lens sample reused, orthographic).
    #[test]
    fn connection_inverts_sample_ray() {
        let cams = [
            sensor(Projection::Perspective(Perspective::new(50.0, vec2(0.0, 0.0)))),
            sensor(Projection::ThinLens(ThinLens {
                pinhole: Perspective::new(50.0, vec2(0.0, 0.0)),
                aperture_radius: 0.3,
                focus_distance: 4.0,
            })),
            sensor(Projection::Orthographic(Orthographic)),
        ];
        for cam in &cams {
            for k in 0..200u64 {
                let film = vec2(rnd(4 * k) * 40.0, rnd(4 * k + 1) * 30.0);
                let ul = vec2(rnd(4 * k + 2), rnd(4 * k + 3));
                let r = cam.sample_ray(film, ul, 0.0);
                let p = r.ray.at(2.0 + 3.0 * rnd(k + 999));
                let s = cam.sample_direction(p, 0.0, ul).expect("visible");
                assert!((s.film.x - film.x).abs() < 2e-3 && (s.film.y - film.y).abs() < 2e-3, "{:?} vs {:?}", s.film, film);
                assert!((s.d + r.ray.d).length() < 1e-3, "direction back along the ray");
                assert!((s.p - r.ray.o).length() < 1e-3);
            }
        }
    }

    /// The importance is normalised: for a plane facing a pinhole camera, summing
    /// weight · cos(at the plane) over the plane area (Monte Carlo over a square larger than
    /// the frustum) gives 1, the measure of the whole film. Tolerance 4.5 standard errors.
    #[test]
    fn pinhole_importance_integrates_to_one() {
        let cam = sensor(Projection::Perspective(Perspective::new(60.0, vec2(0.0, 0.0))));
        let half = 4.0f64;
        let n = 200_000u64;
        let (mut s, mut q) = (0.0f64, 0.0f64);
        for k in 0..n {
            let p = vec3(((rnd(2 * k) as f64 * 2.0 - 1.0) * half) as f32, ((rnd(2 * k + 1) as f64 * 2.0 - 1.0) * half) as f32, 0.0);
            let v = match cam.sample_direction(p, 0.0, vec2(0.5, 0.5)) {
                Some(c) => c.weight as f64 * c.d.z as f64 * (2.0 * half) * (2.0 * half),
                None => 0.0,
            };
            s += v;
            q += v * v;
        }
        let m = s / n as f64;
        let se = ((q / n as f64 - m * m) / n as f64).sqrt();
        assert!((m - 1.0).abs() < 4.5 * se, "{} ± {}", m, se);
    }
}
