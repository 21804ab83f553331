//! `disk`: the unit disk at z = 0 facing +z, placed by `to_world`; uv = (r, phi / 2pi).
//!
//! XML parameters: `to_world` (transform or animation), `flip_normals` (bool, false).
use crate::error::Result;
use crate::geometry::{ShapeDesc, ShapeKind};
use crate::scene::props::Node;

pub fn load(node: &Node) -> Result<ShapeDesc> {
    let (to_world, flip_normals) = super::common(node)?;
    Ok(ShapeDesc { kind: ShapeKind::Disk, to_world, flip_normals, face_normals: false })
}
