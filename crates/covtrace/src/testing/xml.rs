//! Mitsuba-style XML of the tests' scenes: the camera they all write, the square light several do.
use std::fmt::{self, Display};

/// A `<sensor>`: `perspective` (`thinlens` with [`Camera::lens`]) of field of view `fov` degrees (`fov_axis` x
/// with [`Camera::fov_x`], else the loader's default), looking from `origin` at `target` with up y (or
/// [`Camera::up`]), a `width` × `height` film; no `<sampler>` unless [`Camera::sampler`]. Values are written as
/// given (`Display`), so `$name` defines work too.
#[derive(Clone, Debug)]
pub struct Camera {
    fov: String,
    fov_x: bool,
    lens: Option<(String, String)>,
    shutter: Option<(String, String)>,
    lookat: [String; 3],
    sampler: Option<(String, String)>,
    film: [String; 2],
    rfilter: Option<String>,
}

impl Camera {
    pub fn new(fov: impl Display, origin: &str, target: &str, width: impl Display, height: impl Display) -> Camera {
        Camera {
            fov: fov.to_string(),
            fov_x: false,
            lens: None,
            shutter: None,
            lookat: [origin.to_string(), target.to_string(), "0, 1, 0".to_string()],
            sampler: None,
            film: [width.to_string(), height.to_string()],
            rfilter: None,
        }
    }

    /// The field of view is along the image's x axis.
    pub fn fov_x(mut self) -> Camera {
        self.fov_x = true;
        self
    }

    /// A thin lens of radius `aperture` focused at `focus`.
    pub fn lens(mut self, aperture: impl Display, focus: impl Display) -> Camera {
        self.lens = Some((aperture.to_string(), focus.to_string()));
        self
    }

    /// The shutter opens at `open` and closes at `close`.
    pub fn shutter(mut self, open: impl Display, close: impl Display) -> Camera {
        self.shutter = Some((open.to_string(), close.to_string()));
        self
    }

    /// The up vector (default "0, 1, 0").
    pub fn up(mut self, up: &str) -> Camera {
        self.lookat[2] = up.to_string();
        self
    }

    /// A sampler of type `kind` with `spp` samples per pixel.
    pub fn sampler(mut self, kind: &str, spp: impl Display) -> Camera {
        self.sampler = Some((kind.to_string(), spp.to_string()));
        self
    }

    /// The film's reconstruction filter.
    pub fn rfilter(mut self, kind: &str) -> Camera {
        self.rfilter = Some(kind.to_string());
        self
    }
}

impl Display for Camera {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let kind = if self.lens.is_some() { "thinlens" } else { "perspective" };
        write!(f, r#"<sensor type="{kind}"><float name="fov" value="{}"/>"#, self.fov)?;
        if self.fov_x {
            write!(f, r#"<string name="fov_axis" value="x"/>"#)?;
        }
        if let Some((a, d)) = &self.lens {
            write!(f, r#"<float name="aperture_radius" value="{a}"/><float name="focus_distance" value="{d}"/>"#)?;
        }
        if let Some((o, c)) = &self.shutter {
            write!(f, r#"<float name="shutter_open" value="{o}"/><float name="shutter_close" value="{c}"/>"#)?;
        }
        let [o, t, u] = &self.lookat;
        write!(f, r#"<transform name="to_world"><lookat origin="{o}" target="{t}" up="{u}"/></transform>"#)?;
        if let Some((kind, spp)) = &self.sampler {
            write!(f, r#"<sampler type="{kind}"><integer name="sample_count" value="{spp}"/></sampler>"#)?;
        }
        let [w, h] = &self.film;
        write!(f, r#"<film type="hdrfilm"><integer name="width" value="{w}"/><integer name="height" value="{h}"/>"#)?;
        if let Some(r) = &self.rfilter {
            write!(f, r#"<rfilter type="{r}"/>"#)?;
        }
        write!(f, "</film></sensor>")
    }
}

/// A square area light: the `rectangle` of half-size `half` at `origin` facing `target` (up y), of RGB `radiance`.
pub fn square_light(half: impl Display, origin: &str, target: &str, radiance: impl Display) -> String {
    format!(
        r#"<shape type="rectangle"><transform name="to_world"><scale value="{half}"/><lookat origin="{origin}" target="{target}" up="0, 1, 0"/></transform><emitter type="area"><rgb name="radiance" value="{radiance}"/></emitter></shape>"#
    )
}

#[cfg(test)]
mod tests {
    use super::Camera;
    use crate::math::vec2;

    fn scene(sensor: &str) -> crate::scene::Scene {
        let xml = format!(r#"<scene version="3.0.0"><integrator type="direct"/>{sensor}<shape type="sphere"/></scene>"#);
        crate::scene::load_str(&xml, std::path::Path::new("camera.xml"), &[]).unwrap()
    }

    /// Oracle: the sensor written out by hand. A camera's XML loads as the same film, sampler and sensor: the same
    /// rays (bit for bit) at film positions, lens samples and times across the image.
    #[test]
    fn a_camera_is_the_sensor_it_describes() {
        let cases = [
            (
                Camera::new(35, "0.5, 1, 4", "0, 0.2, 0", 40, 30).fov_x().lens(0.1, 3.5).shutter(0.2, 0.8).up("0, 0, -1").sampler("independent", 7).rfilter("box"),
                r#"<sensor type="thinlens">
                    <float name="fov" value="35"/><string name="fov_axis" value="x"/>
                    <float name="aperture_radius" value="0.1"/><float name="focus_distance" value="3.5"/>
                    <float name="shutter_open" value="0.2"/><float name="shutter_close" value="0.8"/>
                    <transform name="to_world"><lookat origin="0.5, 1, 4" target="0, 0.2, 0" up="0, 0, -1"/></transform>
                    <sampler type="independent"><integer name="sample_count" value="7"/></sampler>
                    <film type="hdrfilm"><integer name="width" value="40"/><integer name="height" value="30"/><rfilter type="box"/></film>
                </sensor>"#,
            ),
            (
                Camera::new(20, "0, 0, 4", "0, 0, 0", 33, 20),
                r#"<sensor type="perspective">
                    <float name="fov" value="20"/>
                    <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
                    <film type="hdrfilm"><integer name="width" value="33"/><integer name="height" value="20"/></film>
                </sensor>"#,
            ),
        ];
        for (camera, by_hand) in &cases {
            let (a, b) = (scene(&camera.to_string()), scene(by_hand));
            assert_eq!((a.film.width, a.film.height, a.film.filter), (b.film.width, b.film.height, b.film.filter), "{camera}");
            assert_eq!(a.sampler.sample_count(), b.sampler.sample_count(), "{camera}");
            assert_eq!(a.sensor.needs_aperture_sample(), b.sensor.needs_aperture_sample(), "{camera}");
            for (i, u) in [0.05f32, 0.3, 0.5, 0.77, 0.95].into_iter().enumerate() {
                let pos = vec2(u * a.film.width as f32, (1.0 - u) * a.film.height as f32);
                let (lens, time) = (vec2(u, 0.9 - 0.1 * i as f32), a.sensor.sample_time(u));
                assert_eq!(time, b.sensor.sample_time(u), "{camera}");
                let (ra, rb) = (a.sensor.sample_ray(pos, lens, time), b.sensor.sample_ray(pos, lens, time));
                assert_eq!((ra.ray.o, ra.ray.d, ra.ray.time, ra.weight), (rb.ray.o, rb.ray.d, rb.ray.time, rb.weight), "{camera} at {pos:?}");
            }
        }
        // The shutter and the lens are read: without them the rays differ.
        let moving = scene(&cases[0].0.to_string());
        let still = scene(&Camera::new(35, "0.5, 1, 4", "0, 0.2, 0", 40, 30).fov_x().up("0, 0, -1").to_string());
        assert!(moving.sensor.needs_aperture_sample() && !still.sensor.needs_aperture_sample());
        assert_ne!(moving.sensor.sample_time(0.0), still.sensor.sample_time(0.0));
    }
}
