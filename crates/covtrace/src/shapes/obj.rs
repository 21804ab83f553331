//! `obj`: Wavefront OBJ triangle/polygon meshes (positions, normals, texture coordinates;
//! polygons fan-triangulated; negative indices relative to the end; one mesh vertex per
//! distinct v/vt/vn triple).
//!
//! XML parameters: `filename` (string), `to_world` (transform or animation),
//! `face_normals` (bool, false), `flip_normals` (bool, false),
//! `flip_tex_coords` (bool, true: v becomes 1 - v, as Mitsuba 3).
use crate::error::{Error, Result};
use crate::geometry::{Mesh, ShapeDesc};
use crate::math::{vec2, vec3, Vec2, Vec3};
use crate::scene::props::Node;
use std::collections::HashMap;
use std::path::Path;

pub fn load(node: &Node) -> Result<ShapeDesc> {
    let path = super::mesh_file(node)?;
    let face_normals = node.boolean("face_normals", false)?;
    let flip_tex = node.boolean("flip_tex_coords", true)?;
    let mesh = read(&path, flip_tex).map_err(|e| e.with_loc(&node.loc))?;
    super::mesh_shape(node, mesh, face_normals)
}

/// Parses an OBJ file.
pub fn read(path: &Path, flip_tex_coords: bool) -> Result<Mesh> {
    let bytes = super::read_file(path)?;
    let text = String::from_utf8_lossy(&bytes);
    parse(&text, &path.display().to_string(), flip_tex_coords)
}

fn parse_floats<const N: usize>(it: &mut std::str::SplitWhitespace, at: &str, what: &str) -> Result<[f32; N]> {
    let mut r = [0.0f32; N];
    for (k, v) in r.iter_mut().enumerate() {
        let s = it.next().ok_or_else(|| Error::new(format!("{at}: {what} needs {N} numbers, found {k}")))?;
        *v = s.parse().map_err(|_| Error::new(format!("{at}: {what}: '{s}' is not a number")))?;
        if !v.is_finite() {
            return Err(Error::new(format!("{at}: {what}: '{s}' is not finite")));
        }
    }
    Ok(r)
}

/// Resolves a 1-based (or negative, relative) OBJ index against `count` elements.
fn resolve(s: &str, count: usize, at: &str, kind: &str) -> Result<u32> {
    let i: i64 = s.parse().map_err(|_| Error::new(format!("{at}: face {kind} index '{s}' is not an integer")))?;
    let r = if i > 0 { i - 1 } else { count as i64 + i };
    if i == 0 || r < 0 || r >= count as i64 {
        return Err(Error::new(format!("{at}: face {kind} index {i} out of range (1..={count} or negative)")));
    }
    Ok(r as u32)
}

pub fn parse(text: &str, name: &str, flip_tex_coords: bool) -> Result<Mesh> {
    let mut v: Vec<Vec3> = Vec::new();
    let mut vt: Vec<Vec2> = Vec::new();
    let mut vn: Vec<Vec3> = Vec::new();
    // (position, texcoord or -1, normal or -1) -> mesh vertex
    let mut map: HashMap<(u32, u32, u32), u32> = HashMap::new();
    let mut keys: Vec<(u32, u32, u32)> = Vec::new();
    let mut indices: Vec<[u32; 3]> = Vec::new();
    let mut poly: Vec<u32> = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let at = format!("{name}:{}", ln + 1);
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => v.push(Vec3::from_array(parse_floats::<3>(&mut it, &at, "vertex 'v'")?)),
            Some("vn") => {
                let n = parse_floats::<3>(&mut it, &at, "normal 'vn'")?;
                vn.push(vec3(n[0], n[1], n[2]));
            }
            Some("vt") => {
                let t = parse_floats::<2>(&mut it, &at, "texture coordinate 'vt'")?;
                vt.push(vec2(t[0], if flip_tex_coords { 1.0 - t[1] } else { t[1] }));
            }
            Some("f") => {
                poly.clear();
                for corner in it {
                    let mut parts = corner.split('/');
                    let p = resolve(parts.next().unwrap_or(""), v.len(), &at, "vertex")?;
                    let t = match parts.next() {
                        Some(s) if !s.is_empty() => resolve(s, vt.len(), &at, "texture coordinate")?,
                        _ => u32::MAX,
                    };
                    let n = match parts.next() {
                        Some(s) if !s.is_empty() => resolve(s, vn.len(), &at, "normal")?,
                        _ => u32::MAX,
                    };
                    let key = (p, t, n);
                    let id = *map.entry(key).or_insert_with(|| {
                        keys.push(key);
                        (keys.len() - 1) as u32
                    });
                    poly.push(id);
                }
                if poly.len() < 3 {
                    return Err(Error::new(format!("{at}: face with {} vertices (at least 3 expected)", poly.len())));
                }
                for k in 1..poly.len() - 1 {
                    indices.push([poly[0], poly[k], poly[k + 1]]);
                }
            }
            _ => {} // o, g, s, usemtl, mtllib, l, p: not geometry we keep
        }
    }
    let has_uv = !keys.is_empty() && keys.iter().all(|k| k.1 != u32::MAX);
    let has_n = !keys.is_empty() && keys.iter().all(|k| k.2 != u32::MAX);
    let mesh = Mesh {
        positions: keys.iter().map(|k| v[k.0 as usize]).collect(),
        normals: if has_n {
            keys.iter()
                .map(|k| {
                    let n = vn[k.2 as usize];
                    let l = n.length();
                    if l > 0.0 { n / l } else { n }
                })
                .collect()
        } else {
            Vec::new()
        },
        uvs: if has_uv { keys.iter().map(|k| vt[k.1 as usize]).collect() } else { Vec::new() },
        indices,
        vertex_attributes: Vec::new(),
        face_attributes: Vec::new(),
    };
    if mesh.indices.is_empty() {
        return Err(Error::new(format!("{name}: no faces")));
    }
    mesh.validate(name)?;
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::test_util::*;

    #[test]
    fn polygons_negative_indices_and_flipped_v() {
        let m = parse("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0.25\nf -4/1 -3/1 -2/1 -1/1\n", "q.obj", true).unwrap();
        assert_eq!(m.indices, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.uvs[0], vec2(0.0, 0.75));
        assert!(m.normals.is_empty());
        assert!((m.surface_area() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn bad_lines_report_file_and_line() {
        let e = parse("v 0 0 0\nv 1 0 0\nf 1 2 5\n", "bad.obj", true).unwrap_err().to_string();
        assert!(e.contains("bad.obj:3") && e.contains("out of range"), "{e}");
        let e = parse("v 0 zero 0\n", "bad.obj", true).unwrap_err().to_string();
        assert!(e.contains("bad.obj:1") && e.contains("zero"), "{e}");
    }

    #[test]
    fn real_sphere_obj() {
        let Some(p) = shared_file("scenes/mitsuba-data/common/meshes/sphere.obj") else { return };
        let m = read(&p, true).unwrap();
        // Counted independently from the file: 32512 'f' lines, all triangles.
        assert_eq!(m.indices.len(), 32512);
        assert_eq!(m.normals.len(), m.positions.len());
        assert_eq!(m.uvs.len(), m.positions.len());
        // A unit sphere: every vertex at distance ~1 and the area close to 4 pi.
        assert!(m.positions.iter().all(|p| (p.length() - 1.0).abs() < 1e-3));
        assert!((m.surface_area() - 4.0 * std::f32::consts::PI).abs() < 0.01);
    }

    #[test]
    fn rectangle_obj_through_load_shape() {
        let Some(p) = shared_file("scenes/mitsuba-data/common/meshes/rectangle.obj") else { return };
        let s = crate::shapes::load_shape(&file_node("obj", &p, vec![])).unwrap();
        let crate::geometry::ShapeKind::Mesh(m) = &s.kind else { panic!("mesh expected") };
        assert_eq!(m.indices.len(), 2);
        // 'f 2/1 ...': vertex 2 is (1,-1,0) with vt 1 (1,1) flipped to (1,0).
        assert_eq!(m.positions[0], vec3(1.0, -1.0, 0.0));
        assert_eq!(m.uvs[0], vec2(1.0, 0.0));
    }
}
