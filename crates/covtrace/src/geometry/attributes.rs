//! Named per-vertex and per-face mesh attributes evaluated at a hit (Mitsuba 3's
//! `Shape::eval_attribute`), for the `mesh_attribute` texture.
use super::{Attribute, Mesh, ShapeDesc, ShapeKind, SurfaceInteraction};
use crate::math::{vec2, Vec2};

/// Where an attribute lives: "vertex_*" names are interpolated, "face_*" names are constant
/// per triangle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AttributeKind {
    Vertex,
    Face,
}

impl AttributeKind {
    /// The kind a Mitsuba attribute name implies, None unless it starts with vertex_ or face_.
    pub fn of_name(name: &str) -> Option<AttributeKind> {
        if name.starts_with("vertex_") {
            Some(AttributeKind::Vertex)
        } else if name.starts_with("face_") {
            Some(AttributeKind::Face)
        } else {
            None
        }
    }
}

impl Mesh {
    /// The attribute of this name and kind, if the mesh has it.
    pub fn attribute(&self, name: &str) -> Option<(AttributeKind, &Attribute)> {
        let kind = AttributeKind::of_name(name)?;
        let list = match kind {
            AttributeKind::Vertex => &self.vertex_attributes,
            AttributeKind::Face => &self.face_attributes,
        };
        list.iter().find(|a| a.name == name).map(|a| (kind, a))
    }

    /// Barycentrics (b0, b1, b2) of the hit `si` in triangle `si.prim` of this mesh.
    /// Recovered from the hit's uv, which is transform-independent (without texture coordinates
    /// uv is (b1, b2) itself). Triangles with degenerate uvs fall back to the hit position
    /// taken into the mesh's space by `desc.to_world` at `si.time`; that is exact for shapes
    /// placed directly in the scene, not for shapes inside instanced shapegroups, whose
    /// instance transform the interaction does not record.
    pub fn barycentrics(&self, desc: &ShapeDesc, si: &SurfaceInteraction) -> [f32; 3] {
        let i = (si.prim as usize).min(self.indices.len().saturating_sub(1));
        let idx = self.indices[i].map(|k| k as usize);
        let (uv0, uv1, uv2) = if self.uvs.is_empty() {
            (vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(0.0, 1.0))
        } else {
            (self.uvs[idx[0]], self.uvs[idx[1]], self.uvs[idx[2]])
        };
        let solve = |d: Vec2, e1: Vec2, e2: Vec2| {
            let det = e1.x * e2.y - e1.y * e2.x;
            let scale = (e1.x * e1.x + e1.y * e1.y) * (e2.x * e2.x + e2.y * e2.y);
            if !(det * det > 1e-10 * scale) || scale == 0.0 {
                return None;
            }
            Some(((d.x * e2.y - d.y * e2.x) / det, (e1.x * d.y - e1.y * d.x) / det))
        };
        let (b1, b2) = match solve(si.uv - uv0, uv1 - uv0, uv2 - uv0) {
            Some(b) => b,
            None => {
                let p = desc.to_world.eval(si.time).inverse_point(si.p);
                let [p0, p1, p2] = idx.map(|k| self.positions[k]);
                // Least squares in the triangle's plane.
                let (e1, e2, d) = (p1 - p0, p2 - p0, p - p0);
                let (a, b, c) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
                let (r1, r2) = (d.dot(e1), d.dot(e2));
                let det = a * c - b * b;
                if !(det.abs() > 0.0) {
                    (1.0 / 3.0, 1.0 / 3.0)
                } else {
                    ((c * r1 - b * r2) / det, (a * r2 - b * r1) / det)
                }
            }
        };
        let (b1, b2) = (b1.clamp(0.0, 1.0), b2.clamp(0.0, 1.0));
        let s = b1 + b2;
        let (b1, b2) = if s > 1.0 { (b1 / s, b2 / s) } else { (b1, b2) };
        [1.0 - b1 - b2, b1, b2]
    }

    /// Up to the first three channels of `attr` at triangle `prim`: interpolated with
    /// barycentrics `b` for vertex attributes, the triangle's value for face attributes.
    pub fn eval_attribute(&self, kind: AttributeKind, attr: &Attribute, prim: u32, b: [f32; 3]) -> [f32; 3] {
        let dim = attr.dim as usize;
        let n = dim.min(3);
        let mut out = [0.0; 3];
        match kind {
            AttributeKind::Face => {
                let base = prim as usize * dim;
                if let Some(v) = attr.data.get(base..base + n) {
                    out[..n].copy_from_slice(v);
                }
            }
            AttributeKind::Vertex => {
                let Some(tri) = self.indices.get(prim as usize) else { return out };
                for (k, &w) in tri.iter().zip(&b) {
                    let base = *k as usize * dim;
                    if let Some(v) = attr.data.get(base..base + n) {
                        for c in 0..n {
                            out[c] += w * v[c];
                        }
                    }
                }
            }
        }
        out
    }
}

impl ShapeDesc {
    /// The mesh of this shape, None for analytic shapes.
    pub fn mesh(&self) -> Option<&std::sync::Arc<Mesh>> {
        match &self.kind {
            ShapeKind::Mesh(m) => Some(m),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Geometry;
    use crate::math::{vec3, AnimatedTransform, Ray, Transform};
    use std::sync::Arc;

    fn quad(uvs: Vec<Vec2>) -> Mesh {
        Mesh {
            positions: vec![vec3(0.0, 0.0, 0.0), vec3(2.0, 0.0, 0.0), vec3(0.0, 2.0, 0.0), vec3(2.0, 2.0, 0.0)],
            normals: vec![],
            uvs,
            indices: vec![[0, 1, 2], [1, 3, 2]],
            vertex_attributes: vec![Attribute { name: "vertex_color".into(), dim: 3, data: vec![
                1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0,
            ] }],
            face_attributes: vec![Attribute { name: "face_weight".into(), dim: 1, data: vec![0.25, 0.75] }],
        }
    }

    /// Hits the mesh through `Geometry` at (x, y) and checks the barycentrics against the
    /// closed form for this quad: in triangle 0, p = 2 (b1, b2).
    fn check(mesh: Mesh, xf: Transform) {
        let desc = ShapeDesc {
            kind: ShapeKind::Mesh(Arc::new(mesh)),
            to_world: AnimatedTransform::fixed(xf),
            flip_normals: false,
            face_normals: false,
        };
        let g = Geometry::build(vec![desc], vec![], vec![], (0.0, 0.0));
        let (x, y) = (0.5f32, 0.3f32);
        let o = xf.point(vec3(x, y, 1.0));
        let ray = Ray::new(o, xf.vector(vec3(0.0, 0.0, -1.0)).normalize(), 0.0);
        let hit = g.intersect(&ray).expect("hit");
        let si = g.interaction(&ray, &hit);
        let desc = g.shape(0);
        let m = desc.mesh().unwrap();
        let b = m.barycentrics(desc, &si);
        let expect = [1.0 - x / 2.0 - y / 2.0, x / 2.0, y / 2.0];
        for k in 0..3 {
            assert!((b[k] - expect[k]).abs() < 1e-4, "{b:?} vs {expect:?}");
        }
        let (kind, a) = m.attribute("vertex_color").unwrap();
        let c = m.eval_attribute(kind, a, si.prim, b);
        for k in 0..3 {
            assert!((c[k] - expect[k]).abs() < 1e-4, "{c:?}");
        }
        let (kind, a) = m.attribute("face_weight").unwrap();
        assert_eq!(m.eval_attribute(kind, a, si.prim, b)[0], 0.25);
        assert!(m.attribute("vertex_missing").is_none() && m.attribute("color").is_none());
    }

    #[test]
    fn barycentrics_from_uv_or_position() {
        let scaled = Transform::scale([3.0, 1.0, 2.0]).unwrap();
        // No uvs: uv is (b1, b2).
        check(quad(vec![]), Transform::IDENTITY);
        check(quad(vec![]), scaled);
        // Non-trivial uvs (rotated and scaled in uv space).
        let uvs = vec![vec2(0.5, 0.5), vec2(0.5, 0.9), vec2(0.1, 0.5), vec2(0.1, 0.9)];
        check(quad(uvs), scaled);
        // Degenerate uvs: position fallback.
        check(quad(vec![vec2(0.2, 0.2); 4]), scaled);
    }
}
