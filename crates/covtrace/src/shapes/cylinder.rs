//! `cylinder`: an open tube (no caps) from `p0` to `p1`, placed by `to_world`;
//! uv = (phi / 2pi, height fraction from p0).
//!
//! XML parameters: `p0` (point, (0,0,0)), `p1` (point, (0,0,1)), `radius` (float, 1),
//! `to_world` (transform or animation), `flip_normals` (bool, false).
use crate::error::{Error, Result};
use crate::geometry::{ShapeDesc, ShapeKind};
use crate::math::Vec3;
use crate::scene::props::Node;

pub fn load(node: &Node) -> Result<ShapeDesc> {
    let v = |a: [f64; 3]| Vec3 { x: a[0] as f32, y: a[1] as f32, z: a[2] as f32 };
    let p0 = v(node.vector3_opt("p0")?.unwrap_or([0.0, 0.0, 0.0]));
    let p1 = v(node.vector3_opt("p1")?.unwrap_or([0.0, 0.0, 1.0]));
    let radius = node.float("radius", 1.0)?;
    if !(radius > 0.0) || !radius.is_finite() {
        return Err(Error::at(&node.loc, format!("{}: radius must be positive, got {radius}", node.describe())));
    }
    if !((p1 - p0).length() > 0.0) {
        return Err(Error::at(&node.loc, format!("{}: p0 and p1 coincide", node.describe())));
    }
    let (to_world, flip_normals) = super::common(node)?;
    Ok(ShapeDesc { kind: ShapeKind::Cylinder { p0, p1, radius: radius as f32 }, to_world, flip_normals, face_normals: false })
}
