//! From the property tree to a `Scene`: dispatch on each node's tag and type to the plugin
//! that understands it, share referenced plugins, and reject anything unused or unknown.
use super::loader::{LoaderCache, PluginLoader};
use super::props::{Child, Node};
use super::{unsupported, Scene, ShapeInfo};
use crate::bsdfs::{diffuse::Diffuse, Bsdf};
use crate::emitters::{self, Emitter};
use crate::error::{Error, Result};
use crate::film::Film;
use crate::geometry::{Geometry, ShapeDesc};
use crate::integrators::{self, aov::Aov, direct::Direct, path::Path, Integrator, Sampling, SamplingIntegrator};
use crate::math::{Color, Vec2};
use crate::samplers::Sampler;
use crate::sensors::{self, Orthographic, Perspective, Projection, Sensor, ThinLens};
use crate::textures::ColorParam;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

/// Load a scene file; `defines` override `<default>` values (the CLI's -D name=value).
pub fn load_file(path: &std::path::Path, defines: &[(String, String)]) -> Result<Scene> {
    let t0 = Instant::now();
    let root = super::xml::parse_file(path, defines)?;
    let mut scene = build(&root)?;
    scene.source = path.to_path_buf();
    scene.load_seconds = t0.elapsed().as_secs_f64();
    Ok(scene)
}

/// Load a scene from XML text; relative file names resolve against `base`'s folder.
pub fn load_str(xml: &str, base: &std::path::Path, defines: &[(String, String)]) -> Result<Scene> {
    let root = super::xml::parse_str(xml, base, defines)?;
    build(&root)
}

#[derive(Default)]
struct Builder {
    bsdfs: Vec<Arc<dyn Bsdf>>,
    bsdf_index: HashMap<*const Node, u32>,
    cache: LoaderCache,
    emitters: Vec<Arc<dyn Emitter>>,
    environment: Vec<u32>,
    shapes: Vec<ShapeDesc>,
    shape_info: Vec<ShapeInfo>,
    groups: Vec<Vec<u32>>,
    group_cache: HashMap<*const Node, u32>,
    instances: Vec<(u32, crate::math::AnimatedTransform)>,
    default_bsdf: Option<u32>,
}

pub fn build(root: &Node) -> Result<Scene> {
    if root.tag != "scene" {
        return Err(Error::at(&root.loc, format!("expected a <scene> root element, found <{}>", root.tag)));
    }
    let mut b = Builder::default();
    let mut sensor = None;
    let mut integrator = None;
    for child in &root.children {
        child.mark_used();
        let node = &*child.node;
        match node.tag.as_str() {
            "integrator" => {
                if integrator.is_some() {
                    return Err(Error::at(&node.loc, "a scene has one integrator; found a second"));
                }
                integrator = Some(load_integrator(node)?);
            }
            "sensor" => {
                if sensor.is_some() {
                    return Err(Error::at(&node.loc, "covtrace renders one sensor per scene; found a second"));
                }
                sensor = Some(load_sensor(node)?);
            }
            "shape" => b.top_level_shape(node)?,
            // An area emitter declared at the top level is a template that shapes <ref>erence.
            "emitter" if node.plugin == "area" && node.id.is_some() => {}
            "emitter" => {
                let e = b.load_emitter(node, None)?;
                b.push_emitter(e);
            }
            "bsdf" => {
                b.bsdf(node)?;
            }
            "texture" => {
                b.texture(node)?;
            }
            _ => return Err(unsupported(node, &["integrator", "sensor", "shape", "emitter", "bsdf", "texture"])),
        }
    }
    root.check_all_used(&[])?;
    let (sensor, film, sampler) = match sensor {
        Some(s) => s,
        None => default_sensor(root)?,
    };
    let integrator = match integrator {
        Some(i) => i,
        // Mitsuba's default integrator.
        None => Arc::new(Sampling(Box::new(Path { max_depth: u32::MAX, rr_depth: 5, hide_emitters: false }))) as Arc<dyn Integrator>,
    };
    let shutter = (sensor.shutter_open, sensor.shutter_close);
    let geometry = Geometry::build(b.shapes, b.groups, b.instances, shutter);
    for t in b.cache.textures() {
        t.bind_geometry(&geometry)?;
    }
    let emitter_distr = Scene::emitter_selection(&b.emitters, &geometry);
    Ok(Scene {
        geometry,
        emitter_distr,
        shape_info: b.shape_info,
        bsdfs: b.bsdfs,
        emitters: b.emitters,
        environment: b.environment,
        sensor,
        film,
        sampler,
        integrator,
        source: root.loc.file.to_path_buf(),
        load_seconds: 0.0,
    })
}

fn default_sensor(root: &Node) -> Result<(Sensor, Film, Sampler)> {
    let _ = root;
    let film = Film::new(768, 576, crate::film::RFilter::default());
    let sensor = Sensor {
        projection: Projection::Perspective(Perspective::new(39.3077, Vec2::default())),
        to_world: crate::math::AnimatedTransform::fixed(crate::math::Transform::IDENTITY),
        near_clip: 1e-2,
        far_clip: 1e4,
        shutter_open: 0.0,
        shutter_close: 0.0,
        film_size: [film.width, film.height],
    };
    Ok((sensor, film, Sampler::new(crate::samplers::SamplerKind::Independent, 4)))
}

fn load_sensor(node: &Node) -> Result<(Sensor, Film, Sampler)> {
    let film = match node.children_with_tag("film").next() {
        Some(c) => Film::from_node(&c.node)?,
        None => Film::new(768, 576, crate::film::RFilter::default()),
    };
    let sampler = match node.children_with_tag("sampler").next() {
        Some(c) => Sampler::from_node(&c.node)?,
        None => Sampler::new(crate::samplers::SamplerKind::Independent, 4),
    };
    let film_size = [film.width, film.height];
    let aspect = film.width as f32 / film.height as f32;
    let (to_world, near_clip, far_clip, shutter_open, shutter_close) = sensors::load_common(node, film_size)?;
    let offset = || -> Result<Vec2> {
        Ok(Vec2 {
            x: node.float("principal_point_offset_x", 0.0)? as f32,
            y: node.float("principal_point_offset_y", 0.0)? as f32,
        })
    };
    let projection = match node.plugin.as_str() {
        "perspective" => Projection::Perspective(Perspective::new(sensors::fov_x(node, aspect)?, offset()?)),
        "thinlens" => {
            let pinhole = Perspective::new(sensors::fov_x(node, aspect)?, offset()?);
            let aperture_radius = node.float("aperture_radius", 0.03)? as f32;
            let focus_distance = node.float("focus_distance", 0.0)? as f32;
            if !(aperture_radius >= 0.0 && aperture_radius.is_finite()) {
                return Err(Error::at(&node.loc, format!("thinlens: aperture_radius must be ≥ 0, got {}", aperture_radius)));
            }
            if !(focus_distance > 0.0 && focus_distance.is_finite()) {
                return Err(Error::at(&node.loc, format!("thinlens: focus_distance must be > 0, got {}", focus_distance)));
            }
            Projection::ThinLens(ThinLens { pinhole, aperture_radius, focus_distance })
        }
        "orthographic" => Projection::Orthographic(Orthographic),
        _ => return Err(unsupported(node, sensors::SUPPORTED)),
    };
    // Mitsuba's perspective also accepts focus_distance (unused without a lens).
    if node.plugin == "perspective" {
        let _ = node.float_opt("focus_distance")?;
    }
    node.check_all_used(&[
        "to_world",
        "fov",
        "fov_axis",
        "focal_length",
        "near_clip",
        "far_clip",
        "shutter_open",
        "shutter_close",
        "aperture_radius",
        "focus_distance",
        "principal_point_offset_x",
        "principal_point_offset_y",
    ])?;
    Ok((Sensor { projection, to_world, near_clip, far_clip, shutter_open, shutter_close, film_size }, film, sampler))
}

fn load_integrator(node: &Node) -> Result<Arc<dyn Integrator>> {
    if node.plugin == "ptracer" {
        return integrators::ptracer::load(node);
    }
    if node.plugin == "covariance_adaptive" {
        let nested: Vec<&Child> = node.children_with_tag("integrator").collect();
        let (inner, max_depth, same_paths) = match nested.as_slice() {
            [] => (load_sampling_integrator(&Node::new("integrator", "path", node.loc.clone()))?, 8, None),
            [one] => {
                let (depth, same) = if one.node.plugin == "path" {
                    let d = one.node.integer("max_depth", -1)?;
                    // The covariance paths are the nested path tracer's own samples when their depths match.
                    let same = if (1..=64).contains(&d) { Some((one.node.integer("rr_depth", 5)?.clamp(1, u32::MAX as i64) as u32, one.node.boolean("hide_emitters", false)?)) } else { None };
                    ((if d < 0 { 8 } else { d }).clamp(1, 64) as u32, same)
                } else {
                    (8, None)
                };
                (load_sampling_integrator(&one.node)?, depth, same)
            }
            _ => return Err(Error::at(&node.loc, "covariance_adaptive: at most one nested integrator")),
        };
        return Ok(Arc::new(integrators::covariance_adaptive::load(node, inner, max_depth, same_paths)?));
    }
    let wavefront = node.plugin == "path" && node.boolean("wavefront", false)?;
    let sampling = load_sampling_integrator(node)?;
    if wavefront {
        if let Some(w) = integrators::wavefront::Wavefront::of_sampling(&*sampling) {
            return Ok(Arc::new(w));
        }
    }
    Ok(Arc::new(Sampling(sampling)))
}

fn load_sampling_integrator(node: &Node) -> Result<Box<dyn SamplingIntegrator>> {
    let nested: Vec<&Child> = node.children_with_tag("integrator").collect();
    let integ: Box<dyn SamplingIntegrator> = match node.plugin.as_str() {
        "direct" => {
            let shading = node.integer_opt("shading_samples")?;
            let es = node.integer("emitter_samples", shading.unwrap_or(1))?;
            let bs = node.integer("bsdf_samples", shading.unwrap_or(1))?;
            if es < 0 || bs < 0 || es + bs == 0 {
                return Err(Error::at(&node.loc, "direct: emitter_samples and bsdf_samples must be ≥ 0 and not both 0"));
            }
            let hide = node.boolean("hide_emitters", false)?;
            node.check_all_used(&["emitter_samples", "bsdf_samples", "shading_samples", "hide_emitters"])?;
            Box::new(Direct { emitter_samples: es as u32, bsdf_samples: bs as u32, hide_emitters: hide })
        }
        "path" => {
            let max_depth = node.integer("max_depth", -1)?;
            let rr_depth = node.integer("rr_depth", 5)?;
            if max_depth < -1 {
                return Err(Error::at(&node.loc, format!("path: max_depth must be -1 (unbounded) or ≥ 0, got {}", max_depth)));
            }
            if rr_depth < 1 {
                return Err(Error::at(&node.loc, format!("path: rr_depth must be ≥ 1, got {}", rr_depth)));
            }
            let hide = node.boolean("hide_emitters", false)?;
            // `wavefront` is read by `load_integrator` (nested paths render per ray whatever it says).
            node.check_all_used(&["max_depth", "rr_depth", "hide_emitters", "wavefront"])?;
            let max_depth = if max_depth < 0 { u32::MAX } else { max_depth.min(u32::MAX as i64) as u32 };
            Box::new(Path { max_depth, rr_depth: rr_depth.min(u32::MAX as i64) as u32, hide_emitters: hide })
        }
        "aov" => {
            let aovs = integrators::aov::parse_aovs(node)?;
            let inner = match nested.as_slice() {
                [] => None,
                [one] => Some(load_sampling_integrator(&one.node)?),
                _ => return Err(Error::at(&node.loc, "aov: at most one nested integrator")),
            };
            node.check_all_used(&["aovs"])?;
            Box::new(Aov { aovs, inner })
        }
        // Mitsuba's moment wrapper: render the nested integrator (the moment AOV is optional).
        "moment" => {
            let [one] = nested.as_slice() else {
                return Err(Error::at(&node.loc, "moment: expects exactly one nested integrator"));
            };
            let inner = load_sampling_integrator(&one.node)?;
            node.check_all_used(&[])?;
            return Ok(inner);
        }
        _ => return Err(unsupported(node, integrators::SUPPORTED)),
    };
    Ok(integ)
}

impl PluginLoader for Builder {
    fn cache(&mut self) -> &mut LoaderCache {
        &mut self.cache
    }
}

impl Builder {
    /// A BSDF referenced by a shape: its index in the scene's table.
    fn bsdf_index(&mut self, node: &Node) -> Result<u32> {
        let key = node as *const Node;
        if let Some(&i) = self.bsdf_index.get(&key) {
            return Ok(i);
        }
        let b = self.bsdf(node)?;
        let i = self.bsdfs.len() as u32;
        self.bsdfs.push(b);
        self.bsdf_index.insert(key, i);
        Ok(i)
    }

    fn push_emitter(&mut self, e: Arc<dyn Emitter>) -> u32 {
        let i = self.emitters.len() as u32;
        if e.is_environment() {
            self.environment.push(i);
        }
        self.emitters.push(e);
        i
    }

    /// An emitter node; `shape` is the shape it is nested in (area lights).
    fn load_emitter(&mut self, node: &Node, shape: Option<u32>) -> Result<Arc<dyn Emitter>> {
        emitters::load(node, shape, self)
    }

    fn top_level_shape(&mut self, node: &Node) -> Result<()> {
        match node.plugin.as_str() {
            "shapegroup" => {
                self.shapegroup(node)?;
            }
            "instance" => {
                let group = node
                    .children_with_tag("shape")
                    .find(|c| c.node.plugin == "shapegroup")
                    .ok_or_else(|| Error::at(&node.loc, "instance: needs a <ref> to a shapegroup"))?;
                let gnode = group.node.clone();
                let g = self.shapegroup(&gnode)?;
                let to_world = node.animated_transform("to_world")?;
                node.check_all_used(&["to_world"])?;
                self.instances.push((g, to_world));
            }
            _ => {
                self.shape(node, true)?;
            }
        }
        Ok(())
    }

    fn shapegroup(&mut self, node: &Node) -> Result<u32> {
        let key = node as *const Node;
        if let Some(&g) = self.group_cache.get(&key) {
            return Ok(g);
        }
        let mut members = Vec::new();
        for c in node.children_with_tag("shape") {
            if matches!(c.node.plugin.as_str(), "shapegroup" | "instance") {
                return Err(Error::at(&c.loc, "shapegroup: nested shapegroups and instances are not supported"));
            }
            members.push(self.shape(&c.node, false)?);
        }
        node.check_all_used(&[])?;
        let g = self.groups.len() as u32;
        self.groups.push(members);
        self.group_cache.insert(key, g);
        Ok(g)
    }

    /// A geometric shape with its BSDF and (if `allow_emitter`) area emitter.
    fn shape(&mut self, node: &Node, allow_emitter: bool) -> Result<u32> {
        let desc = crate::shapes::load_shape(node)?;
        let idx = self.shapes.len() as u32;
        let bsdf = match node.children_with_tag("bsdf").collect::<Vec<_>>().as_slice() {
            [] => None,
            [one] => Some(self.bsdf_index(&one.node.clone())?),
            _ => return Err(Error::at(&node.loc, format!("{}: more than one bsdf", node.describe()))),
        };
        let bsdf = match bsdf {
            Some(b) => b,
            None => self.default_bsdf(),
        };
        let mut emitter = None;
        let em_nodes: Vec<Arc<Node>> = node.children_with_tag("emitter").map(|c| c.node.clone()).collect();
        for en in em_nodes {
            if emitter.is_some() {
                return Err(Error::at(&en.loc, format!("{}: more than one emitter", node.describe())));
            }
            if !allow_emitter {
                return Err(Error::at(&en.loc, "emitters inside a shapegroup are not supported (as in Mitsuba)"));
            }
            let e = self.load_emitter(&en, Some(idx))?;
            emitter = Some(self.push_emitter(e));
        }
        node.check_all_used(crate::shapes::PARAMETERS)?;
        self.shapes.push(desc);
        self.shape_info.push(ShapeInfo { bsdf: Some(bsdf), emitter });
        Ok(idx)
    }

    /// Mitsuba's default for shapes without a BSDF: diffuse 0.5, one instance shared.
    fn default_bsdf(&mut self) -> u32 {
        if let Some(i) = self.default_bsdf {
            return i;
        }
        let i = self.bsdfs.len() as u32;
        self.bsdfs.push(Arc::new(Diffuse { reflectance: ColorParam::Constant(Color::splat(0.5)) }));
        self.default_bsdf = Some(i);
        i
    }
}
