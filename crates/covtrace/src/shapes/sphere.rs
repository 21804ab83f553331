//! `sphere`: center and radius in object space, placed by `to_world` (taken as a similarity,
//! as Mitsuba 3 does); uv = (phi / 2pi, theta / pi) with theta measured from +z.
//!
//! XML parameters: `center` (point, origin), `radius` (float, 1), `to_world` (transform or
//! animation), `flip_normals` (bool, false).
use crate::error::{Error, Result};
use crate::geometry::{ShapeDesc, ShapeKind};
use crate::math::Vec3;
use crate::scene::props::Node;

pub fn load(node: &Node) -> Result<ShapeDesc> {
    let c = node.vector3_opt("center")?.unwrap_or([0.0; 3]);
    let radius = node.float("radius", 1.0)?;
    if !(radius > 0.0) || !radius.is_finite() {
        let loc = node.get("radius").map(|p| p.loc.clone()).unwrap_or_else(|| node.loc.clone());
        return Err(Error::at(&loc, format!("{}: radius must be positive, got {radius}", node.describe())));
    }
    let (to_world, flip_normals) = super::common(node)?;
    let center = Vec3 { x: c[0] as f32, y: c[1] as f32, z: c[2] as f32 };
    Ok(ShapeDesc { kind: ShapeKind::Sphere { center, radius: radius as f32 }, to_world, flip_normals, face_normals: false })
}
