//! `serialized`: Mitsuba's compressed mesh format. A file holds several meshes, each a 2-byte
//! magic 0x041C and 2-byte version (3 or 4) followed by a zlib stream with flags (normals 0x1,
//! uvs 0x2, colors 0x8, face normals 0x10, single 0x1000 / double 0x2000 precision), a name
//! (version 4), vertex and triangle counts and the arrays; the file ends with the offsets of
//! all meshes (u32 in version 3, u64 in version 4) and their count (u32).
//!
//! XML parameters: `filename` (string), `shape_index` (integer, 0), `to_world` (transform or
//! animation), `face_normals` (bool, false; also set by the file's flag), `flip_normals`
//! (bool, false). Vertex colors become the attribute "vertex_color".
use super::reader::Reader;
use crate::error::{Error, Result};
use crate::geometry::{Attribute, Mesh, ShapeDesc};
use crate::math::{vec2, vec3, Vec3};
use crate::scene::props::Node;
use std::io::Read;
use std::path::Path;

const MAGIC: u16 = 0x041C;
const HAS_NORMALS: u32 = 0x0001;
const HAS_UVS: u32 = 0x0002;
const HAS_COLORS: u32 = 0x0008;
const FACE_NORMALS: u32 = 0x0010;
const SINGLE: u32 = 0x1000;
const DOUBLE: u32 = 0x2000;

pub fn load(node: &Node) -> Result<ShapeDesc> {
    let path = super::mesh_file(node)?;
    let index = node.integer("shape_index", 0)?;
    let face_normals = node.boolean("face_normals", false)?;
    if index < 0 {
        return Err(Error::at(&node.loc, format!("{}: shape_index {index} is negative", node.describe())));
    }
    let (mesh, file_face_normals) = read(&path, index as usize).map_err(|e| e.with_loc(&node.loc))?;
    super::mesh_shape(node, mesh, face_normals || file_face_normals)
}

/// Offsets of the meshes in a file.
pub fn offsets(data: &[u8], name: &str) -> Result<Vec<usize>> {
    let mut r = Reader::new(data, name, false);
    if r.u16("file header")? != MAGIC {
        return Err(Error::new(format!("{name}: not a Mitsuba serialized mesh (bad magic)")));
    }
    let version = r.u16("file header")?;
    if version != 3 && version != 4 {
        return Err(Error::new(format!("{name}: unsupported serialized version {version} (3 and 4 are)")));
    }
    if data.len() < 8 {
        return Err(Error::new(format!("{name}: truncated (no offset table)")));
    }
    let count = u32::from_le_bytes(data[data.len() - 4..].try_into().unwrap_or([0; 4])) as usize;
    let width = if version == 4 { 8 } else { 4 };
    let table = count.checked_mul(width).filter(|&t| t + 4 <= data.len()).ok_or_else(|| {
        Error::new(format!("{name}: offset table claims {count} meshes, more than the file can hold (truncated?)"))
    })?;
    let mut t = Reader::new(&data[data.len() - 4 - table..data.len() - 4], name, false);
    let mut offs = Vec::with_capacity(count);
    for i in 0..count {
        let o = if version == 4 { t.u64("offset table")? as usize } else { t.u32("offset table")? as usize };
        if o.checked_add(4).map_or(true, |end| end > data.len() - 4 - table) {
            return Err(Error::new(format!("{name}: mesh {i} offset {o} lies outside the data (truncated?)")));
        }
        offs.push(o);
    }
    Ok(offs)
}

pub fn count(path: &Path) -> Result<usize> {
    let data = super::read_file(path)?;
    Ok(offsets(&data, &path.display().to_string())?.len())
}

/// Reads mesh `index`; also returns whether the file asks for face normals.
pub fn read(path: &Path, index: usize) -> Result<(Mesh, bool)> {
    let data = super::read_file(path)?;
    parse(&data, &path.display().to_string(), index)
}

pub fn parse(data: &[u8], name: &str, index: usize) -> Result<(Mesh, bool)> {
    let offs = offsets(data, name)?;
    let &start = offs.get(index).ok_or_else(|| {
        Error::new(format!("{name}: shape_index {index} out of range (the file has {} meshes)", offs.len()))
    })?;
    let what = format!("{name} (mesh {index})");
    let mut hr = Reader::new(&data[start..], &what, false);
    let (magic, version) = (hr.u16("mesh header")?, hr.u16("mesh header")?);
    if magic != MAGIC || (version != 3 && version != 4) {
        return Err(Error::new(format!("{what}: bad mesh header (magic {magic:#x}, version {version})")));
    }
    let mut raw = Vec::new();
    flate2::read::ZlibDecoder::new(&data[start + 4..])
        .read_to_end(&mut raw)
        .map_err(|e| Error::new(format!("{what}: corrupt compressed data ({e})")))?;
    let mut r = Reader::new(&raw, &what, false);
    let flags = r.u32("flags")?;
    if version == 4 {
        let end = raw[r.pos..]
            .iter()
            .position(|&b| b == 0)
            .ok_or_else(|| Error::new(format!("{what}: unterminated mesh name")))?;
        r.pos += end + 1;
    }
    let nv = r.u64("vertex count")? as usize;
    let nt = r.u64("triangle count")? as usize;
    let double = match (flags & SINGLE != 0, flags & DOUBLE != 0) {
        (true, false) => false,
        (false, true) => true,
        _ => return Err(Error::new(format!("{what}: flags {flags:#x} give no single/double precision"))),
    };
    let fsize = if double { 8 } else { 4 };
    let per_vertex = fsize
        * (3 + if flags & HAS_NORMALS != 0 { 3 } else { 0 }
            + if flags & HAS_UVS != 0 { 2 } else { 0 }
            + if flags & HAS_COLORS != 0 { 3 } else { 0 });
    let isize = if nv > u32::MAX as usize { 8 } else { 4 };
    let need = nv.checked_mul(per_vertex).and_then(|a| nt.checked_mul(3 * isize).and_then(|b| a.checked_add(b)));
    if need.map_or(true, |n| n > r.remaining()) {
        return Err(Error::new(format!(
            "{what}: {nv} vertices and {nt} triangles need more data than the {} decompressed bytes left (truncated?)",
            r.remaining()
        )));
    }
    let read_vec3s = |r: &mut Reader, ctx: &str| -> Result<Vec<Vec3>> {
        (0..nv)
            .map(|_| {
                Ok(if double {
                    vec3(r.f64(ctx)? as f32, r.f64(ctx)? as f32, r.f64(ctx)? as f32)
                } else {
                    vec3(r.f32(ctx)?, r.f32(ctx)?, r.f32(ctx)?)
                })
            })
            .collect()
    };
    let positions = read_vec3s(&mut r, "positions")?;
    let normals = if flags & HAS_NORMALS != 0 {
        read_vec3s(&mut r, "normals")?
            .into_iter()
            .map(|n| {
                let l = n.length();
                if l > 0.0 { n / l } else { n }
            })
            .collect()
    } else {
        Vec::new()
    };
    let uvs = if flags & HAS_UVS != 0 {
        (0..nv)
            .map(|_| {
                Ok(if double {
                    vec2(r.f64("uvs")? as f32, r.f64("uvs")? as f32)
                } else {
                    vec2(r.f32("uvs")?, r.f32("uvs")?)
                })
            })
            .collect::<Result<Vec<_>>>()?
    } else {
        Vec::new()
    };
    let mut vertex_attributes = Vec::new();
    if flags & HAS_COLORS != 0 {
        let c = read_vec3s(&mut r, "colors")?;
        vertex_attributes.push(Attribute { name: "vertex_color".into(), dim: 3, data: c.iter().flat_map(|v| v.to_array()).collect() });
    }
    let indices = (0..nt)
        .map(|_| {
            let mut t = [0u32; 3];
            for v in t.iter_mut() {
                let i = if isize == 8 { r.u64("indices")? } else { r.u32("indices")? as u64 };
                *v = u32::try_from(i).map_err(|_| Error::new(format!("{what}: index {i} too large")))?;
            }
            Ok(t)
        })
        .collect::<Result<Vec<_>>>()?;
    let mesh = Mesh { positions, normals, uvs, indices, vertex_attributes, face_attributes: Vec::new() };
    mesh.validate(&what)?;
    Ok((mesh, flags & FACE_NORMALS != 0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::test_util::*;

    /// Per-mesh (vertices, triangles) of sponza.serialized, read with an independent Python
    /// zlib/struct script (first and last mesh) and summed over all 37 meshes.
    #[test]
    fn sponza_counts() {
        let Some(p) = shared_file("scenes/lajolla/sponza/sponza.serialized") else { return };
        assert_eq!(count(&p).unwrap(), 37);
        let (m0, _) = read(&p, 0).unwrap();
        assert_eq!((m0.positions.len(), m0.indices.len()), (200, 192));
        let (m36, _) = read(&p, 36).unwrap();
        assert_eq!((m36.positions.len(), m36.indices.len()), (706, 813));
        let (mut v, mut t) = (0, 0);
        for i in 0..37 {
            let (m, _) = read(&p, i).unwrap();
            assert_eq!(m.normals.len(), m.positions.len(), "flags 0x1003: normals and uvs");
            assert_eq!(m.uvs.len(), m.positions.len());
            v += m.positions.len();
            t += m.indices.len();
        }
        assert_eq!((v, t), (66350, 66445));
        let e = read(&p, 37).unwrap_err().to_string();
        assert!(e.contains("out of range") && e.contains("37 meshes"), "{e}");
    }

    #[test]
    fn matpreview_counts() {
        let Some(p) = shared_file("scenes/mitsuba-data/common/meshes/matpreview.serialized") else { return };
        assert_eq!(count(&p).unwrap(), 3);
        let (m, _) = read(&p, 0).unwrap();
        assert_eq!((m.positions.len(), m.indices.len()), (289, 512));
        let (m, _) = read(&p, 2).unwrap();
        assert_eq!((m.positions.len(), m.indices.len()), (29439, 57152));
    }
}
