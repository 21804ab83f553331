//! Shape plugins: one file per Mitsuba 3 XML shape type. Each reads only geometric parameters;
//! the scene builder handles bsdf/emitter children and unused-parameter checks.
//! Shapegroups and instances are assembled by the builder through `Geometry::build`.
pub mod cube;
pub mod cylinder;
pub mod disk;
pub mod obj;
pub mod ply;
pub mod rectangle;
pub mod serialized;
pub mod sphere;

mod reader;

use crate::error::{Error, Result};
use crate::geometry::{Mesh, ShapeDesc, ShapeKind};
use crate::math::{AnimatedTransform, Transform};
use crate::scene::props::Node;
use std::sync::Arc;

pub const SUPPORTED: &[&str] = &["obj", "ply", "serialized", "rectangle", "disk", "cube", "sphere", "cylinder"];

/// Every geometric parameter some shape type reads, for messages about unknown ones.
pub const PARAMETERS: &[&str] =
    &["to_world", "filename", "center", "radius", "p0", "p1", "face_normals", "flip_normals", "flip_tex_coords", "shape_index"];

/// Builds the geometric description of a `<shape>` node.
pub fn load_shape(node: &Node) -> Result<ShapeDesc> {
    match node.plugin.as_str() {
        "obj" => obj::load(node),
        "ply" => ply::load(node),
        "serialized" => serialized::load(node),
        "rectangle" => rectangle::load(node),
        "disk" => disk::load(node),
        "cube" => cube::load(node),
        "sphere" => sphere::load(node),
        "cylinder" => cylinder::load(node),
        _ => Err(crate::scene::unsupported(node, SUPPORTED)),
    }
}

/// The `to_world` and `flip_normals` every shape takes.
pub(crate) fn common(node: &Node) -> Result<(AnimatedTransform, bool)> {
    Ok((node.animated_transform("to_world")?, node.boolean("flip_normals", false)?))
}

/// Wraps a loaded mesh: a fixed transform is applied to the vertices now (the descriptor then
/// holds the identity); an animated one stays with the descriptor, the mesh in object space.
pub(crate) fn mesh_shape(node: &Node, mut mesh: Mesh, face_normals: bool) -> Result<ShapeDesc> {
    let (to_world, flip_normals) = common(node)?;
    let to_world = if to_world.is_animated() {
        to_world
    } else {
        let t = to_world.eval(0.0);
        if !t.is_identity() {
            mesh.transform(&t);
        }
        AnimatedTransform::fixed(Transform::IDENTITY)
    };
    Ok(ShapeDesc { kind: ShapeKind::Mesh(Arc::new(mesh)), to_world, flip_normals, face_normals })
}

/// The mesh file a node names, resolved against its search paths.
pub(crate) fn mesh_file(node: &Node) -> Result<std::path::PathBuf> {
    let name = node.string_req("filename")?;
    node.resolve_path(&name, "filename")
}

/// Reads a whole file, the error naming it.
pub(crate) fn read_file(path: &std::path::Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, &e))
}

#[cfg(test)]
pub(crate) mod test_util {
    use crate::error::SourceLoc;
    use crate::scene::props::{Node, Prop, Value};
    use std::path::PathBuf;
    use std::sync::Arc;

    pub fn shared_dir() -> PathBuf {
        match std::env::var("COVTRACE_SHARED") {
            Ok(p) => PathBuf::from(p),
            Err(_) => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"),
        }
    }

    /// A shared file, or None (with a message) when the shared folder is absent.
    pub fn shared_file(rel: &str) -> Option<PathBuf> {
        let p = shared_dir().join(rel);
        if p.exists() {
            Some(p)
        } else {
            eprintln!("skipping: {} not found", p.display());
            None
        }
    }

    pub fn loc() -> SourceLoc {
        SourceLoc { file: Arc::new(PathBuf::from("/tmp/test.xml")), line: 7, col: 3 }
    }

    pub fn node(plugin: &str, props: Vec<(&str, Value)>) -> Node {
        let mut n = Node::new("shape", plugin, loc());
        for (k, v) in props {
            n.props.push(Prop::new(k, v, loc()));
        }
        n
    }

    pub fn file_node(plugin: &str, path: &std::path::Path, mut extra: Vec<(&str, Value)>) -> Node {
        extra.push(("filename", Value::String(path.to_string_lossy().into_owned())));
        node(plugin, extra)
    }
}

#[cfg(test)]
mod tests {
    use super::test_util::*;
    use super::*;

    #[test]
    fn unknown_type_names_location_and_supported_types() {
        let e = load_shape(&node("teapotahedron", vec![])).unwrap_err();
        let s = e.to_string();
        assert!(s.contains("/tmp/test.xml:7:3") && s.contains("teapotahedron") && s.contains("serialized"), "{s}");
    }
}
