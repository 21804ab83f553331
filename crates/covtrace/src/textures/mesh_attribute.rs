//! `mesh_attribute`: a mesh's named per-vertex or per-face attribute at the hit, as Mitsuba 3
//! (vertex attributes interpolated with the hit's barycentrics, face attributes constant per
//! triangle), times `scale`. One-channel attributes give grey, three-channel ones RGB.
//!
//! Parameters: `name` (string, "vertex_*" or "face_*", e.g. "vertex_color", "face_color"),
//! `scale` (1).
//!
//! The texture reads the meshes once the scene geometry exists: the scene builder must call
//! [`Texture::bind_geometry`] (`Scene` construction, after `Geometry::build`). On shapes that
//! lack the attribute (or analytic shapes) it is black; binding fails with a located error if
//! no mesh in the scene has it or its dimension is not 1 or 3. Before binding, `eval` is black
//! and `mean` is 0.5 · scale (only plugins that precompute from means while loading see that,
//! e.g. phong's lobe-selection probability, which steers sampling but not the estimate).
use super::Texture;
use crate::error::{Error, Result, SourceLoc};
use crate::geometry::attributes::AttributeKind;
use crate::geometry::{Geometry, Mesh, ShapeDesc, SurfaceInteraction};
use crate::math::{rgb, Color};
use crate::scene::props::Node;
use std::sync::{Arc, OnceLock};

pub fn load(node: &Node) -> Result<Arc<dyn Texture>> {
    let name = node.string_req("name")?;
    let scale = node.float("scale", 1.0)? as f32;
    node.check_all_used(&["name", "scale"])?;
    let kind = AttributeKind::of_name(&name).ok_or_else(|| {
        Error::at(&node.loc, format!("mesh_attribute: name '{name}' must start with 'vertex_' or 'face_'"))
    })?;
    Ok(Arc::new(MeshAttribute { name, kind, scale, loc: node.loc.clone(), bound: OnceLock::new() }))
}

/// Per shape: the mesh, its descriptor, and the attribute's index in its list.
#[derive(Debug)]
struct Bound {
    shapes: Vec<Option<(ShapeDesc, usize)>>,
    mean: Color,
}

#[derive(Debug)]
pub struct MeshAttribute {
    pub name: String,
    pub kind: AttributeKind,
    pub scale: f32,
    loc: SourceLoc,
    bound: OnceLock<Bound>,
}

impl MeshAttribute {
    fn list<'a>(&self, m: &'a Mesh) -> &'a [crate::geometry::Attribute] {
        match self.kind {
            AttributeKind::Vertex => &m.vertex_attributes,
            AttributeKind::Face => &m.face_attributes,
        }
    }
    fn color(v: [f32; 3], dim: u32) -> Color {
        if dim == 1 { Color::splat(v[0]) } else { rgb(v[0], v[1], v[2]) }
    }
}

impl Texture for MeshAttribute {
    fn eval(&self, si: &SurfaceInteraction) -> Color {
        let Some(b) = self.bound.get() else { return Color::BLACK };
        let Some(Some((desc, k))) = b.shapes.get(si.shape as usize) else { return Color::BLACK };
        let Some(m) = desc.mesh() else { return Color::BLACK };
        let attr = &self.list(m)[*k];
        let bary = if self.kind == AttributeKind::Vertex { m.barycentrics(desc, si) } else { [1.0, 0.0, 0.0] };
        Self::color(m.eval_attribute(self.kind, attr, si.prim, bary), attr.dim) * self.scale
    }
    fn mean(&self) -> Color {
        match self.bound.get() {
            Some(b) => b.mean,
            None => Color::splat(0.5 * self.scale),
        }
    }
    fn bind_geometry(&self, geometry: &Geometry) -> Result<()> {
        let mut shapes = Vec::with_capacity(geometry.shape_count());
        let (mut sum, mut count) = (Color::BLACK, 0usize);
        for i in 0..geometry.shape_count() {
            let desc = geometry.shape(i as u32);
            let found = desc.mesh().and_then(|m| self.list(m).iter().position(|a| a.name == self.name).map(|k| (m, k)));
            match found {
                Some((m, k)) => {
                    let a = &self.list(m)[k];
                    if a.dim != 1 && a.dim != 3 {
                        return Err(Error::at(
                            &self.loc,
                            format!("mesh_attribute: '{}' has {} channels; 1 or 3 are supported", self.name, a.dim),
                        ));
                    }
                    for v in a.data.chunks_exact(a.dim as usize) {
                        sum += if a.dim == 1 { Color::splat(v[0]) } else { rgb(v[0], v[1], v[2]) };
                        count += 1;
                    }
                    shapes.push(Some((desc.clone(), k)));
                }
                None => shapes.push(None),
            }
        }
        if shapes.iter().all(|s| s.is_none()) {
            return Err(Error::at(&self.loc, format!("mesh_attribute: no mesh in the scene has the attribute '{}'", self.name)));
        }
        let mean = if count > 0 { sum * (self.scale / count as f32) } else { Color::BLACK };
        // A second binding (same scene) keeps the first.
        let _ = self.bound.set(Bound { shapes, mean });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Attribute, ShapeKind};
    use crate::math::{vec3, AnimatedTransform, Ray, Transform};

    fn scene_geometry() -> Geometry {
        let tri = Mesh {
            positions: vec![vec3(0.0, 0.0, 0.0), vec3(1.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0)],
            indices: vec![[0, 1, 2]],
            vertex_attributes: vec![Attribute { name: "vertex_color".into(), dim: 3, data: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] }],
            face_attributes: vec![Attribute { name: "face_weight".into(), dim: 1, data: vec![0.4] }],
            ..Mesh::default()
        };
        let desc = |kind| ShapeDesc { kind, to_world: AnimatedTransform::fixed(Transform::IDENTITY), flip_normals: false, face_normals: false };
        let sphere = ShapeKind::Sphere { center: vec3(5.0, 5.0, 0.0), radius: 1.0 };
        Geometry::build(vec![desc(ShapeKind::Mesh(Arc::new(tri))), desc(sphere)], vec![], vec![], (0.0, 0.0))
    }

    fn attr(name: &str, scale: f32) -> MeshAttribute {
        MeshAttribute {
            name: name.into(),
            kind: AttributeKind::of_name(name).unwrap(),
            scale,
            loc: SourceLoc { file: Arc::new("test.xml".into()), line: 3, col: 1 },
            bound: OnceLock::new(),
        }
    }

    #[test]
    fn interpolates_vertex_and_face_attributes_at_hits() {
        let g = scene_geometry();
        let ray = Ray::new(vec3(0.2, 0.5, 1.0), vec3(0.0, 0.0, -1.0), 0.0);
        let si = g.interaction(&ray, &g.intersect(&ray).unwrap());
        let vc = attr("vertex_color", 2.0);
        assert!(vc.eval(&si).is_black(), "unbound");
        vc.bind_geometry(&g).unwrap();
        // Barycentrics of (0.2, 0.5): (0.3, 0.2, 0.5), times scale 2.
        let c = vc.eval(&si);
        assert!((c.r - 0.6).abs() < 1e-4 && (c.g - 0.4).abs() < 1e-4 && (c.b - 1.0).abs() < 1e-4, "{c:?}");
        assert!((vc.mean().r - 2.0 / 3.0).abs() < 1e-5);
        let fw = attr("face_weight", 1.0);
        fw.bind_geometry(&g).unwrap();
        assert_eq!(fw.eval(&si), Color::splat(0.4));
        // The sphere has no attributes: black.
        let ray = Ray::new(vec3(5.0, 5.0, 3.0), vec3(0.0, 0.0, -1.0), 0.0);
        let si = g.interaction(&ray, &g.intersect(&ray).unwrap());
        assert_eq!(si.shape, 1);
        assert!(fw.eval(&si).is_black());
    }

    #[test]
    fn bad_names_are_located_errors() {
        let g = scene_geometry();
        let e = attr("vertex_missing", 1.0).bind_geometry(&g).unwrap_err().to_string();
        assert!(e.contains("test.xml") && e.contains("vertex_missing"), "{e}");
        assert!(AttributeKind::of_name("color").is_none());
    }
}
