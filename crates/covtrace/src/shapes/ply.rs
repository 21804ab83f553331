//! `ply`: Stanford PLY meshes, ascii and binary (little and big endian). Vertex x y z,
//! nx ny nz, texture coordinates (u v, s t, texture_u texture_v, texture_s texture_t);
//! faces as lists (polygons fan-triangulated). Colors (r g b [a] or red green blue [alpha])
//! become the vertex attribute "vertex_color" (integer types scaled to [0,1]); any other vertex
//! or face property becomes "vertex_<name>" / "face_<name>" (one float per element).
//!
//! XML parameters: `filename` (string), `to_world` (transform or animation),
//! `face_normals` (bool, false), `flip_normals` (bool, false). (Unlike `obj`, no
//! `flip_tex_coords`, as in Mitsuba 3.)
use super::reader::Reader;
use crate::error::{Error, Result};
use crate::geometry::{Attribute, Mesh, ShapeDesc};
use crate::math::{vec2, vec3};
use crate::scene::props::Node;
use std::path::Path;

pub fn load(node: &Node) -> Result<ShapeDesc> {
    let path = super::mesh_file(node)?;
    let face_normals = node.boolean("face_normals", false)?;
    let mesh = read(&path, false).map_err(|e| e.with_loc(&node.loc))?;
    super::mesh_shape(node, mesh, face_normals)
}

pub fn read(path: &Path, flip_tex_coords: bool) -> Result<Mesh> {
    let bytes = super::read_file(path)?;
    let mut mesh = parse(&bytes, &path.display().to_string(), flip_tex_coords)?;
    mesh.vertex_attributes = group_components(std::mem::take(&mut mesh.vertex_attributes));
    mesh.face_attributes = group_components(std::mem::take(&mut mesh.face_attributes));
    Ok(mesh)
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    /// Full-scale value of integer types (for colors).
    fn norm(self) -> f64 {
        match self {
            Scalar::U8 | Scalar::I8 => 255.0,
            Scalar::U16 | Scalar::I16 => 65535.0,
            _ => 1.0,
        }
    }
}

#[derive(Debug)]
struct Property {
    name: String,
    ty: Scalar,
    /// Count type of a list property.
    list: Option<Scalar>,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

#[derive(PartialEq)]
enum Format {
    Ascii,
    Binary,
}

/// Value source: binary reader or ascii tokens.
enum Src<'a> {
    Bin(Reader<'a>),
    Ascii { tokens: std::str::SplitAsciiWhitespace<'a>, what: &'a str },
}

impl Src<'_> {
    fn get(&mut self, ty: Scalar, ctx: &str) -> Result<f64> {
        match self {
            Src::Bin(r) => Ok(match ty {
                Scalar::I8 => r.i8(ctx)? as f64,
                Scalar::U8 => r.u8(ctx)? as f64,
                Scalar::I16 => r.i16(ctx)? as f64,
                Scalar::U16 => r.u16(ctx)? as f64,
                Scalar::I32 => r.i32(ctx)? as f64,
                Scalar::U32 => r.u32(ctx)? as f64,
                Scalar::F32 => r.f32(ctx)? as f64,
                Scalar::F64 => r.f64(ctx)?,
            }),
            Src::Ascii { tokens, what } => {
                let t = tokens.next().ok_or_else(|| Error::new(format!("{what}: file ends while reading {ctx}")))?;
                t.parse::<f64>().map_err(|_| Error::new(format!("{what}: '{t}' is not a number (reading {ctx})")))
            }
        }
    }
}

fn parse_header(text: &str, name: &str) -> Result<(Format, bool, Vec<Element>)> {
    let mut lines = text.lines();
    if lines.next().map(|l| l.trim()) != Some("ply") {
        return Err(Error::new(format!("{name}: not a PLY file (missing 'ply' magic)")));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (i, line) in lines.enumerate() {
        let at = format!("{name}:{}", i + 2);
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.first().copied() {
            Some("format") => {
                format = Some(match w.get(1).copied() {
                    Some("ascii") => (Format::Ascii, false),
                    Some("binary_little_endian") => (Format::Binary, false),
                    Some("binary_big_endian") => (Format::Binary, true),
                    other => return Err(Error::new(format!("{at}: unknown PLY format {:?}", other.unwrap_or("")))),
                })
            }
            Some("element") => {
                let (Some(n), Some(c)) = (w.get(1), w.get(2)) else {
                    return Err(Error::new(format!("{at}: 'element' needs a name and a count")));
                };
                let count = c.parse().map_err(|_| Error::new(format!("{at}: element count '{c}' is not an integer")))?;
                elements.push(Element { name: n.to_string(), count, props: Vec::new() });
            }
            Some("property") => {
                let el = elements.last_mut().ok_or_else(|| Error::new(format!("{at}: property before any element")))?;
                let bad = || Error::new(format!("{at}: malformed property line '{}'", line.trim()));
                let p = if w.get(1) == Some(&"list") {
                    let ct = w.get(2).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    let it = w.get(3).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    Property { name: w.get(4).ok_or_else(bad)?.to_string(), ty: it, list: Some(ct) }
                } else {
                    let t = w.get(1).and_then(|s| Scalar::parse(s)).ok_or_else(bad)?;
                    Property { name: w.get(2).ok_or_else(bad)?.to_string(), ty: t, list: None }
                };
                el.props.push(p);
            }
            Some("end_header") => {
                let (f, be) = format.ok_or_else(|| Error::new(format!("{name}: header has no 'format' line")))?;
                return Ok((f, be, elements));
            }
            _ => {} // comment, obj_info
        }
    }
    Err(Error::new(format!("{name}: header has no 'end_header'")))
}

const UV_NAMES: &[(&str, &str)] = &[("u", "v"), ("s", "t"), ("texture_u", "texture_v"), ("texture_s", "texture_t")];

pub fn parse(bytes: &[u8], name: &str, flip_tex_coords: bool) -> Result<Mesh> {
    // Header is ascii up to "end_header\n".
    let marker = b"end_header";
    let hend = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .ok_or_else(|| Error::new(format!("{name}: header has no 'end_header' (not a PLY file or truncated)")))?;
    let mut body = hend + marker.len();
    while body < bytes.len() && bytes[body] != b'\n' {
        body += 1;
    }
    body = (body + 1).min(bytes.len());
    let header = String::from_utf8_lossy(&bytes[..body]);
    let (format, big_endian, elements) = parse_header(&header, name)?;
    let ascii_text;
    let mut src = if format == Format::Ascii {
        ascii_text = std::str::from_utf8(&bytes[body..])
            .map_err(|e| Error::new(format!("{name}: ascii body is not text ({e})")))?;
        Src::Ascii { tokens: ascii_text.split_ascii_whitespace(), what: name }
    } else {
        Src::Bin(Reader::new(&bytes[body..], name, big_endian))
    };
    // Smallest possible size of an element, to reject absurd counts before allocating.
    let body_len = bytes.len() - body;
    let mut mesh = Mesh::default();
    for el in &elements {
        // At least one byte per property in binary, a digit and a separator in ascii.
        let min_size: usize = if format == Format::Ascii { 2 * el.props.len() } else { el.props.len() };
        if el.count.saturating_mul(min_size.max(1)) > body_len + 1 {
            return Err(Error::new(format!(
                "{name}: element '{}' claims {} entries but the file body has only {} bytes",
                el.name, el.count, body_len
            )));
        }
        match el.name.as_str() {
            "vertex" => read_vertices(&mut src, el, name, flip_tex_coords, &mut mesh)?,
            "face" => read_faces(&mut src, el, name, &mut mesh)?,
            _ => {
                for i in 0..el.count {
                    for p in &el.props {
                        let ctx = format!("{} {} property '{}'", el.name, i, p.name);
                        let n = match p.list {
                            Some(ct) => src.get(ct, &ctx)? as usize,
                            None => 1,
                        };
                        for _ in 0..n {
                            src.get(p.ty, &ctx)?;
                        }
                    }
                }
            }
        }
    }
    if mesh.positions.is_empty() || mesh.indices.is_empty() {
        return Err(Error::new(format!("{name}: needs 'vertex' and 'face' elements with entries")));
    }
    mesh.validate(name)?;
    Ok(mesh)
}

fn read_vertices(src: &mut Src, el: &Element, name: &str, flip: bool, mesh: &mut Mesh) -> Result<()> {
    let find = |n: &str| el.props.iter().position(|p| p.name == n && p.list.is_none());
    let (Some(x), Some(y), Some(z)) = (find("x"), find("y"), find("z")) else {
        return Err(Error::new(format!("{name}: vertex element lacks x, y, z properties")));
    };
    let normal = match (find("nx"), find("ny"), find("nz")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let uv = UV_NAMES.iter().find_map(|(a, b)| Some([find(a)?, find(b)?]));
    let color = match (find("r"), find("g"), find("b")) {
        (Some(r), Some(g), Some(b)) => Some((vec![r, g, b], find("a"))),
        _ => match (find("red"), find("green"), find("blue")) {
            (Some(r), Some(g), Some(b)) => Some((vec![r, g, b], find("alpha"))),
            _ => None,
        },
    };
    let mut used = vec![x, y, z];
    used.extend(normal.iter().flatten());
    used.extend(uv.iter().flatten());
    let mut color_idx = Vec::new();
    if let Some((c, a)) = &color {
        color_idx = c.clone();
        color_idx.extend(a.iter());
        used.extend(color_idx.iter());
    }
    let extra: Vec<usize> = (0..el.props.len()).filter(|i| !used.contains(i)).collect();
    let mut vals = vec![0.0f64; el.props.len()];
    mesh.positions.reserve(el.count);
    let mut colors = Vec::new();
    let mut extras: Vec<Vec<f32>> = vec![Vec::new(); extra.len()];
    for i in 0..el.count {
        for (k, p) in el.props.iter().enumerate() {
            match p.list {
                Some(ct) => {
                    let ctx = format!("vertex {i} list '{}'", p.name);
                    let n = src.get(ct, &ctx)? as usize;
                    for _ in 0..n {
                        src.get(p.ty, &ctx)?;
                    }
                }
                None => vals[k] = src.get(p.ty, "vertex data")?,
            }
        }
        mesh.positions.push(vec3(vals[x] as f32, vals[y] as f32, vals[z] as f32));
        if let Some([a, b, c]) = normal {
            let n = vec3(vals[a] as f32, vals[b] as f32, vals[c] as f32);
            let l = n.length();
            mesh.normals.push(if l > 0.0 { n / l } else { n });
        }
        if let Some([a, b]) = uv {
            let v = vals[b] as f32;
            mesh.uvs.push(vec2(vals[a] as f32, if flip { 1.0 - v } else { v }));
        }
        for &c in &color_idx {
            colors.push((vals[c] / el.props[c].ty.norm()) as f32);
        }
        for (e, &k) in extra.iter().enumerate() {
            if el.props[k].list.is_none() {
                extras[e].push(vals[k] as f32);
            }
        }
    }
    if !color_idx.is_empty() {
        mesh.vertex_attributes.push(Attribute { name: "vertex_color".into(), dim: color_idx.len() as u32, data: colors });
    }
    for (e, &k) in extra.iter().enumerate() {
        if el.props[k].list.is_none() {
            let data = std::mem::take(&mut extras[e]);
            mesh.vertex_attributes.push(Attribute { name: format!("vertex_{}", el.props[k].name), dim: 1, data });
        }
    }
    Ok(())
}

/// Merge per-component attributes named `<prefix>_0`, `<prefix>_1`, … (each of dimension 1)
/// into one attribute `<prefix>` of that dimension, as Mitsuba's PLY loader does
/// (`color_0..2` becomes `vertex_color` / `face_color`).
pub(crate) fn group_components(attrs: Vec<Attribute>) -> Vec<Attribute> {
    let split = |n: &str| -> Option<(String, usize)> {
        let (prefix, idx) = n.rsplit_once('_')?;
        Some((prefix.to_string(), idx.parse().ok()?))
    };
    let mut out: Vec<Attribute> = Vec::new();
    let mut i = 0;
    while i < attrs.len() {
        match split(&attrs[i].name) {
            Some((prefix, 0)) if attrs[i].dim == 1 => {
                let mut j = i + 1;
                while j < attrs.len() && attrs[j].dim == 1 && split(&attrs[j].name) == Some((prefix.clone(), j - i)) {
                    j += 1;
                }
                let dim = j - i;
                let n = attrs[i].data.len();
                let mut data = Vec::with_capacity(n * dim);
                for k in 0..n {
                    for a in &attrs[i..j] {
                        data.push(a.data[k]);
                    }
                }
                out.push(Attribute { name: prefix, dim: dim as u32, data });
                i = j;
            }
            _ => {
                out.push(attrs[i].clone());
                i += 1;
            }
        }
    }
    out
}

fn read_faces(src: &mut Src, el: &Element, name: &str, mesh: &mut Mesh) -> Result<()> {
    let li = el
        .props
        .iter()
        .position(|p| p.list.is_some() && (p.name == "vertex_indices" || p.name == "vertex_index"))
        .ok_or_else(|| Error::new(format!("{name}: face element lacks a 'vertex_indices' list")))?;
    let mut extras: Vec<(usize, Vec<f32>)> =
        (0..el.props.len()).filter(|&k| k != li && el.props[k].list.is_none()).map(|k| (k, Vec::new())).collect();
    let mut poly: Vec<u32> = Vec::new();
    let nv = mesh.positions.len();
    mesh.indices.reserve(el.count);
    // Per-face attributes are repeated for each triangle of a fan-triangulated polygon.
    let mut tris_per_face: Vec<usize> = Vec::with_capacity(if extras.is_empty() { 0 } else { el.count });
    for i in 0..el.count {
        for (k, p) in el.props.iter().enumerate() {
            match p.list {
                Some(ct) => {
                    let ctx = format!("face {i} list '{}'", p.name);
                    let n = src.get(ct, &ctx)?;
                    if !(n >= 0.0) || n > 1.0e6 {
                        return Err(Error::new(format!("{name}: face {i} has an invalid list length {n}")));
                    }
                    poly.clear();
                    for _ in 0..n as usize {
                        let v = src.get(p.ty, &ctx)?;
                        if k == li {
                            if !(v >= 0.0) || v as usize >= nv {
                                return Err(Error::new(format!(
                                    "{name}: face {i} references vertex {v} but there are {nv} vertices"
                                )));
                            }
                            poly.push(v as u32);
                        }
                    }
                    if k == li {
                        if poly.len() < 3 {
                            return Err(Error::new(format!("{name}: face {i} has {} vertices (at least 3)", poly.len())));
                        }
                        for t in 1..poly.len() - 1 {
                            mesh.indices.push([poly[0], poly[t], poly[t + 1]]);
                        }
                        if !extras.is_empty() {
                            tris_per_face.push(poly.len() - 2);
                        }
                    }
                }
                None => {
                    let v = src.get(p.ty, "face data")? as f32;
                    if let Some(e) = extras.iter_mut().find(|e| e.0 == k) {
                        e.1.push(v);
                    }
                }
            }
        }
    }
    for (k, vals) in extras.iter_mut() {
        let data = vals.iter().zip(&tris_per_face).flat_map(|(&v, &n)| std::iter::repeat(v).take(n)).collect();
        mesh.face_attributes.push(Attribute { name: format!("face_{}", el.props[*k].name), dim: 1, data });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::test_util::*;

    const ASCII: &str = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
        property float u\nproperty float v\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty float quality\n\
        element face 1\nproperty list uchar int vertex_indices\nproperty int tag\nend_header\n\
        0 0 0 0 0 255 0 0 1\n1 0 0 1 0 0 255 0 2\n1 1 0 1 1 0 0 255 3\n0 1 0 0 1 255 255 255 4\n4 0 1 2 3 9\n";

    #[test]
    fn ascii_quad_with_uv_colors_and_extra_properties() {
        let m = parse(ASCII.as_bytes(), "quad.ply", false).unwrap();
        assert_eq!(m.indices, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.uvs[2], vec2(1.0, 1.0));
        let c = m.vertex_attributes.iter().find(|a| a.name == "vertex_color").unwrap();
        assert_eq!((c.dim, &c.data[3..6]), (3, &[0.0, 1.0, 0.0][..]));
        let q = m.vertex_attributes.iter().find(|a| a.name == "vertex_quality").unwrap();
        assert_eq!(q.data, vec![1.0, 2.0, 3.0, 4.0]);
        let t = m.face_attributes.iter().find(|a| a.name == "face_tag").unwrap();
        assert_eq!(t.data, vec![9.0, 9.0], "one value per triangle of the fan");
    }

    /// Writes a binary version of a small mesh by hand (independent of the reader).
    fn binary(big: bool) -> Vec<u8> {
        let fmt = if big { "binary_big_endian" } else { "binary_little_endian" };
        let mut b = format!(
            "ply\nformat {fmt} 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\n\
             property float nx\nproperty float ny\nproperty float nz\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n"
        )
        .into_bytes();
        let pts = [[0.0f64, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0]];
        for p in pts {
            for c in p {
                b.extend(if big { c.to_be_bytes() } else { c.to_le_bytes() });
            }
            for c in [0.0f32, 0.0, 1.0] {
                b.extend(if big { c.to_be_bytes() } else { c.to_le_bytes() });
            }
        }
        b.push(3);
        for i in 0u32..3 {
            b.extend(if big { i.to_be_bytes() } else { i.to_le_bytes() });
        }
        b
    }

    #[test]
    fn binary_both_endiannesses() {
        for big in [false, true] {
            let m = parse(&binary(big), "t.ply", false).unwrap();
            assert_eq!(m.positions[2], vec3(0.0, 3.0, 0.0));
            assert_eq!(m.normals[1], vec3(0.0, 0.0, 1.0));
            assert!((m.surface_area() - 3.0).abs() < 1e-6);
        }
        let mut short = binary(false);
        short.truncate(short.len() - 2);
        let e = parse(&short, "t.ply", false).unwrap_err().to_string();
        assert!(e.contains("t.ply") && e.contains("truncated"), "{e}");
    }

    #[test]
    fn real_files_have_known_counts() {
        // Counts from the files' headers; bunny bounds from a Python struct read of the file.
        let Some(p) = shared_file("scenes/mitsuba-data/common/meshes/bunny.ply") else { return };
        let m = read(&p, false).unwrap();
        assert_eq!((m.positions.len(), m.indices.len()), (35947, 69451));
        let b = m.bbox();
        assert!((b.min.x - -0.0946899).abs() < 1e-6 && (b.max.y - 0.187321).abs() < 1e-6, "{:?}", b);
        let Some(p) = shared_file("scenes/mitsuba-data/common/meshes/teapot.ply") else { return };
        let m = read(&p, false).unwrap();
        assert_eq!((m.positions.len(), m.indices.len()), (1177, 2256));
        assert_eq!(m.positions[1], vec3(1.4, 0.0, 2.4), "second vertex line of the file");
    }
}

#[cfg(test)]
mod component_tests {
    use super::group_components;
    use crate::geometry::Attribute;

    fn a(name: &str, data: &[f32]) -> Attribute {
        Attribute { name: name.into(), dim: 1, data: data.to_vec() }
    }

    #[test]
    fn numbered_components_become_one_attribute() {
        let g = group_components(vec![
            a("face_color_0", &[1.0, 2.0]),
            a("face_color_1", &[3.0, 4.0]),
            a("face_color_2", &[5.0, 6.0]),
            a("face_weight_0", &[7.0, 8.0]),
            a("face_other", &[9.0, 9.5]),
        ]);
        let names: Vec<_> = g.iter().map(|x| (x.name.as_str(), x.dim)).collect();
        assert_eq!(names, vec![("face_color", 3), ("face_weight", 1), ("face_other", 1)]);
        assert_eq!(g[0].data, vec![1.0, 3.0, 5.0, 2.0, 4.0, 6.0], "interleaved per face");
        assert_eq!(g[1].data, vec![7.0, 8.0]);
    }

    #[test]
    fn the_shared_attribute_mesh_has_mitsubas_names() {
        let Some(dir) = crate::testing::shared_dir("mesh_attributes PLY") else { return };
        let p = dir.join("scenes/mitsuba-data/tests/scenes/mesh_attributes/meshes/sphere_attribute.ply");
        let m = super::read(&p, false).unwrap();
        let v: Vec<_> = m.vertex_attributes.iter().map(|x| (x.name.as_str(), x.dim)).collect();
        let f: Vec<_> = m.face_attributes.iter().map(|x| (x.name.as_str(), x.dim)).collect();
        assert_eq!(v, vec![("vertex_color", 3)]);
        assert_eq!(f, vec![("face_color", 3), ("face_weight", 1)]);
    }
}
