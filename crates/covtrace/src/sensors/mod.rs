//! Sensors: generate primary rays from a film position, an aperture sample and a time sample.
//! Camera space as in Mitsuba: +z forward, +y up, +x toward the image's left.
pub mod importance;
pub mod orthographic;
pub mod perspective;
pub mod thinlens;

use crate::error::{Error, Result};
use crate::math::{AnimatedTransform, Ray, Vec2};
use crate::scene::props::Node;

pub use orthographic::Orthographic;
pub use perspective::Perspective;
pub use thinlens::ThinLens;

#[derive(Clone, Debug)]
pub enum Projection {
    Perspective(Perspective),
    ThinLens(ThinLens),
    Orthographic(Orthographic),
}

#[derive(Clone, Debug)]
pub struct Sensor {
    pub projection: Projection,
    pub to_world: AnimatedTransform,
    pub near_clip: f32,
    pub far_clip: f32,
    pub shutter_open: f32,
    pub shutter_close: f32,
    /// Full film size in pixels (crop windows are applied by the film).
    pub film_size: [u32; 2],
}

/// A primary ray and its importance weight.
#[derive(Clone, Copy, Debug)]
pub struct SensorRay {
    pub ray: Ray,
    /// Ray start parameter (near clip along the ray).
    pub t_min: f32,
    pub weight: f32,
}

/// The common sensor parameters; `to_world`, clips and shutter.
pub fn load_common(node: &Node, film_size: [u32; 2]) -> Result<(AnimatedTransform, f32, f32, f32, f32)> {
    let to_world = node.animated_transform("to_world")?;
    let near = node.float("near_clip", 1e-2)? as f32;
    let far = node.float("far_clip", 1e4)? as f32;
    if !(near > 0.0 && far > near && far.is_finite()) {
        return Err(Error::at(&node.loc, format!("{}: need 0 < near_clip < far_clip, got {} and {}", node.describe(), near, far)));
    }
    let open = node.float("shutter_open", 0.0)? as f32;
    let close = node.float("shutter_close", open as f64)? as f32;
    if !(close >= open && open.is_finite() && close.is_finite()) {
        return Err(Error::at(&node.loc, format!("{}: shutter_close ({}) must be ≥ shutter_open ({})", node.describe(), close, open)));
    }
    let _ = film_size;
    Ok((to_world, near, far, open, close))
}

impl Sensor {
    pub fn aspect(&self) -> f32 {
        self.film_size[0] as f32 / self.film_size[1] as f32
    }
    /// Time for a sample in [0,1) over the shutter interval.
    #[inline]
    pub fn sample_time(&self, u: f32) -> f32 {
        self.shutter_open + u * (self.shutter_close - self.shutter_open)
    }
    pub fn needs_aperture_sample(&self) -> bool {
        matches!(self.projection, Projection::ThinLens(_))
    }
    /// Ray through continuous film position `film` (pixels of the full film, y down), with
    /// aperture sample `u_lens` and scene time `time`.
    pub fn sample_ray(&self, film: Vec2, u_lens: Vec2, time: f32) -> SensorRay {
        let uv = Vec2 { x: film.x / self.film_size[0] as f32, y: film.y / self.film_size[1] as f32 };
        let aspect = self.aspect();
        let (o, d) = match &self.projection {
            Projection::Perspective(p) => p.camera_ray(uv, aspect),
            Projection::ThinLens(p) => p.camera_ray(uv, aspect, u_lens),
            Projection::Orthographic(p) => p.camera_ray(uv, aspect),
        };
        let animated;
        let to_world = match self.to_world.single() {
            Some(t) => t,
            None => {
                animated = self.to_world.eval(time);
                &animated
            }
        };
        let dw = to_world.vector(d);
        let len = dw.length();
        let dw = dw / len;
        // Clip distances are measured along camera z; the camera-space direction is not unit.
        let (t_min, t_max) = match &self.projection {
            Projection::Orthographic(_) => (self.near_clip * len, self.far_clip * len),
            _ => (self.near_clip / d.z * len, self.far_clip / d.z * len),
        };
        let mut ray = Ray::new(to_world.point(o), dw, time);
        ray.t_max = t_max;
        SensorRay { ray, t_min, weight: 1.0 }
    }
}

/// Horizontal field of view in degrees from `fov` and `fov_axis` (x, y, diagonal, smaller, larger).
pub fn fov_x(node: &Node, aspect: f32) -> Result<f32> {
    let fov = node.float("fov", 0.0)? as f32;
    let focal = node.string_opt("focal_length")?;
    let fov = if let Some(f) = focal {
        if node.has("fov") {
            return Err(Error::at(&node.loc, format!("{}: give either fov or focal_length, not both", node.describe())));
        }
        let mm: f32 = f.trim_end_matches("mm").trim().parse().map_err(|_| {
            Error::at(&node.loc, format!("{}: focal_length '{}' is not a length in mm like \"50mm\"", node.describe(), f))
        })?;
        // 35 mm film diagonal convention, as Mitsuba.
        2.0 * (36.0f32.hypot(24.0) / (2.0 * mm)).atan().to_degrees()
    } else if node.has("fov") {
        fov
    } else {
        // Mitsuba's default focal length of 50mm on the diagonal.
        2.0 * (36.0f32.hypot(24.0) / 100.0).atan().to_degrees()
    };
    let axis = node.string("fov_axis", if focal.is_some() || !node.has("fov") { "diagonal" } else { "x" })?;
    if !(fov > 0.0 && fov < 180.0) {
        return Err(Error::at(&node.loc, format!("{}: fov must be in (0, 180) degrees, got {}", node.describe(), fov)));
    }
    let t = (fov.to_radians() * 0.5).tan();
    let tx = match axis.as_str() {
        "x" => t,
        "y" => t * aspect,
        "diagonal" => t * aspect / (aspect * aspect + 1.0).sqrt(),
        "smaller" => {
            if aspect > 1.0 {
                t * aspect
            } else {
                t
            }
        }
        "larger" => {
            if aspect > 1.0 {
                t
            } else {
                t * aspect
            }
        }
        other => {
            return Err(Error::at(
                &node.loc,
                format!("{}: fov_axis '{}' unknown; expected x, y, diagonal, smaller or larger", node.describe(), other),
            ))
        }
    };
    Ok(2.0 * tx.atan().to_degrees())
}

/// Sensor plugin types, for messages.
pub const SUPPORTED: &[&str] = &["perspective", "thinlens", "orthographic"];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{vec2, vec3, Transform};

    fn sensor(projection: Projection, w: u32, h: u32) -> Sensor {
        let to_world = Transform::look_at([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]).unwrap();
        Sensor {
            projection,
            to_world: AnimatedTransform::fixed(to_world),
            near_clip: 0.1,
            far_clip: 100.0,
            shutter_open: 0.0,
            shutter_close: 0.0,
            film_size: [w, h],
        }
    }

    #[test]
    fn perspective_fov_spans_the_film_width() {
        let s = sensor(Projection::Perspective(Perspective::new(90.0, Vec2::default())), 200, 100);
        // Left edge of the image looks 45° to camera +x (Mitsuba: +x is the image's left).
        let r = s.sample_ray(vec2(0.0, 50.0), vec2(0.5, 0.5), 0.0).ray;
        assert!((r.d - vec3(1.0, 0.0, 1.0).normalize()).length() < 1e-5, "{:?}", r.d);
        let r = s.sample_ray(vec2(200.0, 50.0), vec2(0.5, 0.5), 0.0).ray;
        assert!((r.d - vec3(-1.0, 0.0, 1.0).normalize()).length() < 1e-5);
        // Top edge: half the width's tangent because the aspect is 2.
        let r = s.sample_ray(vec2(100.0, 0.0), vec2(0.5, 0.5), 0.0).ray;
        assert!((r.d - vec3(0.0, 0.5, 1.0).normalize()).length() < 1e-5);
    }

    #[test]
    fn near_clip_is_measured_along_the_optical_axis() {
        let s = sensor(Projection::Perspective(Perspective::new(90.0, Vec2::default())), 200, 100);
        let sr = s.sample_ray(vec2(0.0, 50.0), vec2(0.5, 0.5), 0.0);
        let start = sr.ray.at(sr.t_min);
        assert!((start.z - 0.1).abs() < 1e-6, "the ray starts on the plane z = near_clip: {:?}", start);
        let end = sr.ray.at(sr.ray.t_max);
        assert!((end.z - 100.0).abs() < 1e-3);
    }

    #[test]
    fn thin_lens_focuses_on_the_focus_plane() {
        let lens = ThinLens { pinhole: Perspective::new(40.0, Vec2::default()), aperture_radius: 0.2, focus_distance: 3.0 };
        let s = sensor(Projection::ThinLens(lens), 64, 64);
        let pin = sensor(Projection::Perspective(Perspective::new(40.0, Vec2::default())), 64, 64);
        let film = vec2(10.3, 50.7);
        let target = {
            let r = pin.sample_ray(film, vec2(0.5, 0.5), 0.0).ray;
            r.at(3.0 / r.d.z)
        };
        let mut spread = 0.0f32;
        for i in 0..16 {
            let u = vec2((i % 4) as f32 / 4.0 + 0.1, (i / 4) as f32 / 4.0 + 0.1);
            let r = s.sample_ray(film, u, 0.0).ray;
            assert!(r.o.length() <= 0.2 + 1e-6 && r.o.z.abs() < 1e-6, "origins lie on the aperture disk");
            spread = spread.max(r.o.length());
            let p = r.at((3.0 - r.o.z) / r.d.z);
            assert!((p - target).length() < 1e-4, "every lens sample meets the pinhole ray on the focus plane");
        }
        assert!(spread > 0.1, "the aperture is actually sampled");
    }

    #[test]
    fn orthographic_rays_are_parallel_over_the_unit_square() {
        let s = sensor(Projection::Orthographic(Orthographic), 100, 50);
        let a = s.sample_ray(vec2(0.0, 0.0), vec2(0.5, 0.5), 0.0).ray;
        let b = s.sample_ray(vec2(100.0, 50.0), vec2(0.5, 0.5), 0.0).ray;
        assert_eq!(a.d, b.d);
        assert!((a.o - vec3(1.0, 0.5, 0.0)).length() < 1e-6, "{:?}", a.o);
        assert!((b.o - vec3(-1.0, -0.5, 0.0)).length() < 1e-6, "{:?}", b.o);
    }

    #[test]
    fn shutter_times_span_the_interval() {
        let mut s = sensor(Projection::Orthographic(Orthographic), 4, 4);
        s.shutter_open = 2.0;
        s.shutter_close = 3.0;
        assert_eq!(s.sample_time(0.0), 2.0);
        assert_eq!(s.sample_time(0.5), 2.5);
    }
}
