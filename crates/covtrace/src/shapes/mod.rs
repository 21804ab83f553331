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
        other => Err(Error::at(
            &node.loc,
            format!("unknown shape type '{}'; supported: {}", other, SUPPORTED.join(", ")),
        )),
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

    /// Parses `data` as the given format with every panic caught and reported.
    fn parse_as(kind: &str, data: &[u8]) -> std::thread::Result<Result<()>> {
        std::panic::catch_unwind(|| match kind {
            "ply" => ply::parse(data, "fuzz.ply", false).map(|_| ()),
            "obj" => obj::parse(&String::from_utf8_lossy(data), "fuzz.obj", true).map(|_| ()),
            _ => {
                let n = serialized::offsets(data, "fuzz.serialized")?.len();
                for i in 0..n.min(4) {
                    serialized::parse(data, "fuzz.serialized", i)?;
                }
                Ok(())
            }
        })
    }

    /// Real files truncated at many lengths and with flipped bytes: binary formats must fail with
    /// an error naming the file; nothing may panic.
    #[test]
    fn truncated_and_corrupted_files_give_errors_not_panics() {
        let files = [
            ("ply", "scenes/mitsuba-data/common/meshes/bunny.ply"),
            ("ply", "scenes/mitsuba-data/common/meshes/teapot.ply"),
            ("obj", "scenes/mitsuba-data/common/meshes/rectangle.obj"),
            ("serialized", "scenes/mitsuba-data/common/meshes/matpreview.serialized"),
            ("serialized", "scenes/lajolla/sponza/sponza.serialized"),
        ];
        for (kind, rel) in files {
            let Some(p) = shared_file(rel) else { continue };
            let data = std::fs::read(&p).unwrap();
            assert!(matches!(parse_as(kind, &data), Ok(Ok(()))), "{rel} parses intact");
            let n = data.len();
            let mut cuts: Vec<usize> = (0..24).map(|k| n * k / 24).collect();
            cuts.extend([1, 3, 5, 9, n - 1, n - 5]);
            for cut in cuts {
                let r = parse_as(kind, &data[..cut]);
                let r = r.unwrap_or_else(|_| panic!("{rel} truncated to {cut} bytes panicked"));
                let binary = kind != "obj" && !rel.ends_with("teapot.ply");
                if binary {
                    let e = r.expect_err(&format!("{rel} truncated to {cut} bytes must fail")).to_string();
                    assert!(e.contains("fuzz."), "error names the file: {e}");
                }
            }
            let mut rng = 0x9e3779b97f4a7c15u64;
            for k in 0..40 {
                rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let mut bad = data.clone();
                // Half the flips in the first 600 bytes (headers, counts), half anywhere.
                let pos = if k % 2 == 0 { (rng >> 33) as usize % n.min(600) } else { (rng >> 33) as usize % n };
                bad[pos] ^= 1 << ((rng >> 20) % 8);
                bad[(pos + 1) % n] ^= 0xff;
                assert!(parse_as(kind, &bad).is_ok(), "{rel} with bytes flipped at {pos} panicked");
            }
        }
    }

    #[test]
    fn unknown_type_names_location_and_supported_types() {
        let e = load_shape(&node("teapotahedron", vec![])).unwrap_err();
        let s = e.to_string();
        assert!(s.contains("/tmp/test.xml:7:3") && s.contains("teapotahedron") && s.contains("serialized"), "{s}");
    }
}
