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
    &["to_world", "filename", "max_smooth_angle", "center", "radius", "p0", "p1", "face_normals", "flip_normals", "flip_tex_coords", "shape_index"];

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
    if let Some(angle) = node.float_opt("max_smooth_angle")? {
        if !(angle >= 0.0 && angle <= 180.0) {
            return Err(Error::at(&node.loc, format!("{}: max_smooth_angle must be in [0, 180] degrees, got {}", node.describe(), angle)));
        }
        mesh = smooth_normals(&mesh, angle as f32);
    }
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

/// Rebuild vertex normals, keeping creases: each triangle corner gets the mean of the normals
/// of the triangles around its vertex, weighted by their angle at the vertex (Thürmer and
/// Wüthrich), over the triangles that are within `max_angle_deg` of its
/// own; vertices are split where corners disagree (Mitsuba 0.x's `maxSmoothAngle`).
pub fn smooth_normals(mesh: &Mesh, max_angle_deg: f32) -> Mesh {
    use crate::math::{Vec2, Vec3};
    let cos_max = max_angle_deg.to_radians().cos();
    let nv = mesh.positions.len();
    // Area-weighted face normals (length = 2 * area) and unit ones.
    let fnorm: Vec<Vec3> = mesh
        .indices
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            (b - a).cross(c - a)
        })
        .collect();
    let unit = |v: Vec3| if v.length_squared() > 0.0 { v.normalize() } else { Vec3::ZERO };
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); nv];
    for (f, t) in mesh.indices.iter().enumerate() {
        for &i in t {
            incident[i as usize].push(f as u32);
        }
    }
    let mut out = Mesh { positions: Vec::new(), normals: Vec::new(), uvs: Vec::new(), indices: Vec::new(), ..mesh.clone() };
    out.vertex_attributes.iter_mut().for_each(|a| a.data.clear());
    let mut map: std::collections::HashMap<(u32, [u32; 3]), u32> = std::collections::HashMap::new();
    for (f, t) in mesh.indices.iter().enumerate() {
        let nf = unit(fnorm[f]);
        let mut tri = [0u32; 3];
        for (k, &v) in t.iter().enumerate() {
            let mut sum = Vec3::ZERO;
            for &g in &incident[v as usize] {
                let ng = unit(fnorm[g as usize]);
                if ng.dot(nf) >= cos_max {
                    sum += ng * corner_angle(mesh, g as usize, v);
                }
            }
            let n = if sum.length_squared() > 0.0 { sum.normalize() } else { nf };
            let key = (v, [n.x.to_bits(), n.y.to_bits(), n.z.to_bits()]);
            tri[k] = *map.entry(key).or_insert_with(|| {
                let i = out.positions.len() as u32;
                out.positions.push(mesh.positions[v as usize]);
                out.normals.push(n);
                if !mesh.uvs.is_empty() {
                    out.uvs.push(mesh.uvs.get(v as usize).copied().unwrap_or(Vec2::default()));
                }
                for (dst, src) in out.vertex_attributes.iter_mut().zip(&mesh.vertex_attributes) {
                    let d = src.dim as usize;
                    dst.data.extend_from_slice(&src.data[v as usize * d..v as usize * d + d]);
                }
                i
            });
        }
        out.indices.push(tri);
    }
    out
}

/// Interior angle of triangle `f` at its vertex `v`.
fn corner_angle(mesh: &Mesh, f: usize, v: u32) -> f32 {
    let t = mesh.indices[f];
    let k = t.iter().position(|&i| i == v).unwrap_or(0);
    let p = |i: usize| mesh.positions[t[i % 3] as usize];
    let (e1, e2) = (p(k + 1) - p(k), p(k + 2) - p(k));
    let d = e1.length() * e2.length();
    if d > 0.0 {
        (e1.dot(e2) / d).clamp(-1.0, 1.0).acos()
    } else {
        0.0
    }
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

    /// Unit sphere: an octahedron subdivided `levels` times and projected onto the sphere, shared
    /// vertices deduplicated (edges exactly shared), normals exact.
    pub fn octahedron_sphere(levels: u32) -> crate::geometry::Mesh {
        use crate::math::Vec3;
        let mut pos = vec![Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        let mut tris: Vec<[u32; 3]> =
            vec![[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
        for _ in 0..levels {
            let mut mid = std::collections::HashMap::new();
            let mut next = Vec::new();
            let mut m = |a: u32, b: u32, pos: &mut Vec<Vec3>| {
                *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    pos.push(((pos[a as usize] + pos[b as usize]) * 0.5).normalize());
                    pos.len() as u32 - 1
                })
            };
            for [a, b, c] in tris {
                let (ab, bc, ca) = (m(a, b, &mut pos), m(b, c, &mut pos), m(c, a, &mut pos));
                next.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
            }
            tris = next;
        }
        let normals = pos.clone();
        crate::geometry::Mesh { positions: pos, normals, indices: tris, ..Default::default() }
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

#[cfg(test)]
mod smooth_tests {
    use super::smooth_normals;
    use crate::geometry::Mesh;
    use crate::math::vec3;

    /// A unit cube as 12 triangles over 8 shared corners, outward winding.
    fn cube() -> Mesh {
        let p = (0..8).map(|i| vec3((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32)).collect();
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let indices = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        Mesh { positions: p, indices, ..Default::default() }
    }

    #[test]
    fn creases_sharper_than_the_angle_stay_sharp() {
        let m = smooth_normals(&cube(), 30.0);
        assert_eq!(m.positions.len(), 24, "each corner splits into one vertex per face");
        for (f, t) in m.indices.iter().enumerate() {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let n = (b - a).cross(c - a).normalize();
            for &i in t {
                assert!((m.normals[i as usize] - n).length() < 1e-6, "face {} keeps its flat normal", f);
            }
        }
    }

    #[test]
    fn creases_within_the_angle_are_smoothed() {
        let m = smooth_normals(&cube(), 100.0);
        assert_eq!(m.positions.len(), 8, "all faces at a corner are within 100 degrees: no split");
        for (p, n) in m.positions.iter().zip(&m.normals) {
            let outward = (*p - vec3(0.5, 0.5, 0.5)).normalize();
            assert!((*n - outward).length() < 1e-5, "corner normal points along the diagonal: {:?} vs {:?}", n, outward);
        }
    }
}
