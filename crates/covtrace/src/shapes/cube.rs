//! `cube`: the box [-1,1]^3 as a triangle mesh (as Mitsuba 3): 6 faces of 4 vertices with
//! outward face normals and uv [0,1]^2 per face, placed by `to_world`.
//!
//! XML parameters: `to_world` (transform or animation), `flip_normals` (bool, false).
use crate::error::Result;
use crate::geometry::{Mesh, ShapeDesc};
use crate::math::{vec2, Vec3};
use crate::scene::props::Node;

/// The unit cube mesh in object space.
pub fn mesh() -> Mesh {
    let mut m = Mesh::default();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut n = Vec3::ZERO;
            n[axis] = sign;
            // Tangents chosen so that (s, t, n) is right-handed: counter-clockwise seen from outside.
            let mut s = Vec3::ZERO;
            s[(axis + 1) % 3] = 1.0;
            let t = n.cross(s);
            let base = m.positions.len() as u32;
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                m.positions.push(n + s * a + t * b);
                m.normals.push(n);
                m.uvs.push(vec2(0.5 * (a + 1.0), 0.5 * (b + 1.0)));
            }
            m.indices.push([base, base + 1, base + 2]);
            m.indices.push([base, base + 2, base + 3]);
        }
    }
    m
}

pub fn load(node: &Node) -> Result<ShapeDesc> {
    super::mesh_shape(node, mesh(), false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_wind_outward_and_cover_area_24() {
        let m = mesh();
        assert_eq!((m.positions.len(), m.indices.len()), (24, 12));
        assert!((m.surface_area() - 24.0).abs() < 1e-5);
        for (i, t) in m.indices.iter().enumerate() {
            let [a, b, c] = m.vertices(i);
            let ng = (b - a).cross(c - a).normalize();
            assert!((ng - m.normals[t[0] as usize]).length() < 1e-6, "winding agrees with the outward normal");
            assert!(ng.dot((a + b + c) / 3.0) > 0.0);
        }
    }
}
