//! `rectangle`: the square [-1,1]^2 at z = 0 facing +z, placed by `to_world`;
//! uv = (x, y) mapped to [0,1]^2.
//!
//! XML parameters: `to_world` (transform or animation), `flip_normals` (bool, false).
use crate::error::Result;
use crate::geometry::{ShapeDesc, ShapeKind};
use crate::scene::props::Node;

pub fn load(node: &Node) -> Result<ShapeDesc> {
    let (to_world, flip_normals) = super::common(node)?;
    Ok(ShapeDesc { kind: ShapeKind::Rectangle, to_world, flip_normals, face_normals: false })
}
