//! Scene geometry: meshes and analytic shapes, a two-level BVH, ray queries and surface data.
//!
//! Structure: a top-level BVH holds world-space triangles, analytic shapes with fixed
//! transforms, and *objects*. An object is an object-space BVH plus a transform: one per
//! instance (sharing its shapegroup's BVH) and one per shape with an animated `to_world`.
//! Object transforms are evaluated at `ray.time`; their top-level bounds cover the shutter.
//! Every BVH is built by binned SAH (32 bins, rayon-parallel, leaf cost counted in packets of
//! eight), collapsed to 8-wide nodes (one AVX slab test per node), with leaves stored as
//! packets of eight triangles (four for leaves of at most four) tested at once by the watertight test.
//!
//! Spawning rays (no self-intersection; intersections only report t in (0, t_max)):
//! - leaving a surface point `si` in direction `w`: origin `offset_ray_origin(si.p, si.ng, w)`;
//! - shadow ray toward a point `q` on another surface with geometric normal `n_q`: origin `o`
//!   as above, target `q' = offset_ray_origin(q, n_q, o - q)`, direction `q' - o` (not
//!   normalised) and `t_max = 1 - 1e-4`; toward a light at infinity, `t_max = inf`.
//!
//! The offset scales with the coordinates' magnitude (see `math::ray::RAY_EPSILON`).
pub mod analytic;
pub mod attributes;
pub mod bvh;
pub mod bvh8;
pub mod curvature;
pub mod packet;
pub mod triangle;
#[cfg(test)]
mod curvature_tests;
#[cfg(test)]
mod tests;

use crate::math::{vec2, AnimatedTransform, Bbox3, Frame, Ray, Transform, Vec2, Vec3};
use analytic::{Affine, Analytic, Kind};
use bvh8::{Node8, Prep8, EMPTY, LEAF};
use packet::{Packet, Packet4, Prim, KIND_ANALYTIC, KIND_OBJECT, KIND_TRIANGLE};
use rayon::prelude::*;
use std::sync::Arc;
use triangle::RayPrep;

/// A named per-vertex or per-face attribute (`dim` floats per element), e.g. "vertex_color".
#[derive(Clone, Debug, PartialEq)]
pub struct Attribute {
    pub name: String,
    pub dim: u32,
    pub data: Vec<f32>,
}

#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    /// Empty or one unit normal per vertex.
    pub normals: Vec<Vec3>,
    /// Empty or one per vertex.
    pub uvs: Vec<Vec2>,
    pub indices: Vec<[u32; 3]>,
    pub vertex_attributes: Vec<Attribute>,
    pub face_attributes: Vec<Attribute>,
}

impl Mesh {
    #[inline]
    pub fn vertices(&self, i: usize) -> [Vec3; 3] {
        let [a, b, c] = self.indices[i];
        [self.positions[a as usize], self.positions[b as usize], self.positions[c as usize]]
    }
    pub fn triangle_area(&self, i: usize) -> f32 {
        let [a, b, c] = self.vertices(i);
        0.5 * (b - a).cross(c - a).length()
    }
    pub fn surface_area(&self) -> f32 {
        (0..self.indices.len()).map(|i| self.triangle_area(i) as f64).sum::<f64>() as f32
    }
    pub fn bbox(&self) -> Bbox3 {
        let mut b = Bbox3::EMPTY;
        for p in &self.positions {
            b.expand(*p);
        }
        b
    }
    /// Applies a transform to positions and normals (normals by the inverse transpose).
    pub fn transform(&mut self, t: &Transform) {
        for p in &mut self.positions {
            *p = t.point(*p);
        }
        for n in &mut self.normals {
            let m = t.normal(*n);
            let l = m.length();
            *n = if l > 0.0 { m / l } else { m };
        }
    }
    /// Consistency of sizes and indices; `what` names the source for the message.
    pub fn validate(&self, what: &str) -> crate::Result<()> {
        let nv = self.positions.len();
        if !self.normals.is_empty() && self.normals.len() != nv {
            crate::bail!("{what}: {} normals for {} vertices", self.normals.len(), nv);
        }
        if !self.uvs.is_empty() && self.uvs.len() != nv {
            crate::bail!("{what}: {} texture coordinates for {} vertices", self.uvs.len(), nv);
        }
        if let Some((f, idx)) = self.indices.iter().enumerate().find(|(_, t)| t.iter().any(|&i| i as usize >= nv)) {
            crate::bail!("{what}: face {f} references vertex {:?} but there are only {nv} vertices", idx);
        }
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            crate::bail!("{what}: vertex {i} has a non-finite position");
        }
        for a in &self.vertex_attributes {
            if a.data.len() != nv * a.dim as usize {
                crate::bail!("{what}: vertex attribute '{}' has {} values, expected {}", a.name, a.data.len(), nv * a.dim as usize);
            }
        }
        for a in &self.face_attributes {
            let nf = self.indices.len() * a.dim as usize;
            if a.data.len() != nf {
                crate::bail!("{what}: face attribute '{}' has {} values, expected {nf}", a.name, a.data.len());
            }
        }
        Ok(())
    }
}

/// Shape geometry in object space, as Mitsuba 3 defines each plugin.
#[derive(Clone, Debug)]
pub enum ShapeKind {
    Mesh(Arc<Mesh>),
    Sphere { center: Vec3, radius: f32 },
    /// Radius 1 at z = 0, facing +z.
    Disk,
    /// [-1,1]^2 at z = 0, facing +z.
    Rectangle,
    /// From p0 to p1, open (no caps).
    Cylinder { p0: Vec3, p1: Vec3, radius: f32 },
}

#[derive(Clone, Debug)]
pub struct ShapeDesc {
    pub kind: ShapeKind,
    pub to_world: AnimatedTransform,
    pub flip_normals: bool,
    pub face_normals: bool,
}

/// A ray hit: for triangles u, v are the barycentrics of the second and third vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub u: f32,
    pub v: f32,
    pub shape: u32,
    pub prim: u32,
    /// Index into the instance list of `Geometry::build`, or `u32::MAX`.
    pub instance: u32,
}

pub const NO_INSTANCE: u32 = u32::MAX;

#[derive(Clone, Copy, Debug)]
pub struct SurfaceInteraction {
    pub p: Vec3,
    pub t: f32,
    pub time: f32,
    /// Geometric normal, unit, after flip_normals; not flipped toward the ray.
    pub ng: Vec3,
    /// Shading frame; `n` is the shading normal.
    pub sh_frame: Frame,
    pub uv: Vec2,
    pub dp_du: Vec3,
    pub dp_dv: Vec3,
    /// Shading normal derivatives (curvature).
    pub dn_du: Vec3,
    pub dn_dv: Vec3,
    pub shape: u32,
    pub prim: u32,
    /// Triangles: barycentrics of the hit's second and third vertex (`Hit::u`, `Hit::v`); else zero.
    pub bary: Vec2,
    /// `Hit::instance`: the instance the hit was found through, or `NO_INSTANCE`.
    pub instance: u32,
    /// -ray.d
    pub wi_world: Vec3,
    /// Side (scene units) of the camera path's pixel footprint here, for texture spectra at the image's
    /// scale (`textures::spectrum::footprint_window`; set by covariance tracing); 0: unknown.
    pub footprint: f32,
}

#[derive(Clone, Copy, Debug)]
pub struct PositionSample {
    pub p: Vec3,
    pub n: Vec3,
    pub uv: Vec2,
    /// Per unit area.
    pub pdf: f32,
}

#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct GeometryStats {
    pub shapes: usize,
    pub triangles: usize,
    pub bvh_nodes: usize,
    pub memory_bytes: usize,
    pub build_seconds: f64,
}

/// Traversal stack entries: each 8-wide node pushes at most 7, one per level of the tree
/// (a level of the 8-wide tree spans at least one of the binary tree).
const STACK: usize = (bvh8::W - 1) * bvh::MAX_DEPTH + 8;

/// A leaf slot's `count` with this bit set: its primitives are the one `Packet4` at the slot's index.
const HALF: u32 = 0x8000_0000;

#[derive(Default)]
struct Bvh {
    nodes: Vec<Node8>,
    packets: Vec<Packet>,
    /// Leaves of at most four triangles.
    packets4: Vec<Packet4>,
}

impl Bvh {
    fn build(prims: Vec<Prim>, bounds: &[Bbox3]) -> Bvh {
        let weights: Vec<u32> = prims.iter().map(|p| if p.kind == KIND_TRIANGLE { 1 } else { bvh::BLOCK }).collect();
        let (bin, order) = bvh::build_weighted(bounds, &weights);
        // Small subtrees become leaves if they hold triangles only (references are tested one by one).
        let flat = |first: u32, count: u32| {
            !reference_layout()
                && order[first as usize..(first + count) as usize].iter().all(|&i| prims[i as usize].kind == KIND_TRIANGLE)
        };
        let mut nodes = bvh8::collapse(&bin, &flat);
        // Leaf slots now reference leaf-order primitive ranges; repack them into packets.
        let mut packets = Vec::new();
        let mut packets4 = Vec::new();
        let mut leaf: Vec<Prim> = Vec::new();
        for n in nodes.iter_mut() {
            for s in 0..bvh8::W {
                let c = n.child[s];
                if c == EMPTY || c & LEAF == 0 {
                    continue;
                }
                let first = (c & !LEAF) as usize;
                leaf.clear();
                leaf.extend(order[first..first + n.count[s] as usize].iter().map(|&i| prims[i as usize]));
                if leaf.len() <= packet::LANES4 && leaf.iter().all(|p| p.kind == KIND_TRIANGLE) && !reference_layout() {
                    n.child[s] = LEAF | packets4.len() as u32;
                    n.count[s] = HALF | 1;
                    packets4.push(Packet4::new(&leaf));
                    continue;
                }
                let start = packets.len();
                packet::pack(&leaf, &mut packets);
                n.child[s] = LEAF | start as u32;
                n.count[s] = (packets.len() - start) as u32;
            }
        }
        Bvh { nodes, packets, packets4 }
    }
    fn bbox(&self) -> Bbox3 {
        self.nodes.first().map(|n| n.bbox()).unwrap_or(Bbox3::EMPTY)
    }
    fn memory(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node8>()
            + self.packets.capacity() * std::mem::size_of::<Packet>()
            + self.packets4.capacity() * std::mem::size_of::<Packet4>()
    }
}

/// Tests build reference BVHs with eight-wide packets only.
#[cfg(test)]
fn reference_layout() -> bool {
    tests::REFERENCE_LAYOUT.with(|f| f.get())
}
#[cfg(not(test))]
#[inline(always)]
fn reference_layout() -> bool {
    false
}

/// An object-space BVH placed in the world by a (possibly animated) transform.
struct Object {
    blas: u32,
    to_world: AnimatedTransform,
    /// World to object, when the transform is fixed.
    fixed_to_object: Option<Affine>,
    instance: u32,
}

impl Object {
    #[inline]
    fn to_object(&self, time: f32) -> Affine {
        match &self.fixed_to_object {
            Some(a) => *a,
            None => Affine::from_mat(&self.to_world.eval(time).inv),
        }
    }
}

/// Where a shape's geometry lives.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Placement {
    /// Baked in world space.
    World,
    /// Object space of its own object (animated `to_world`).
    Animated,
    /// Group space of a shapegroup, reachable only through instances.
    Grouped,
}

struct ShapeInfo {
    placement: Placement,
    /// Meshes: running sum of triangle areas (BVH space) for area sampling.
    area_cdf: Vec<f32>,
    /// Analytic shapes: index into the analytic table.
    analytic: u32,
    /// Smooth meshes: per-vertex curvature tensors (BVH space), estimated on first request.
    curvature: std::sync::OnceLock<Vec<curvature::Sym3>>,
    /// Meshes sampled by area (emitters): each triangle's vertices, normal and uvs in one place,
    /// gathered on the first `sample_position`.
    sample_tris: std::sync::OnceLock<Vec<SampleTri>>,
}

/// A mesh triangle as area sampling reads it: no index indirection, the unit geometric normal
/// computed once (the same expression `mesh_surface` evaluates, so the same bits).
#[derive(Clone, Copy, Debug)]
struct SampleTri {
    p: [Vec3; 3],
    ng: Vec3,
    uv: [Vec2; 3],
}

fn sample_tris(m: &Mesh) -> Vec<SampleTri> {
    m.indices
        .iter()
        .map(|t| {
            let idx = t.map(|k| k as usize);
            let p = idx.map(|k| m.positions[k]);
            let c = (p[1] - p[0]).cross(p[2] - p[0]);
            let ng = if c.length_squared() > 0.0 { c.normalize() } else { Vec3::Z };
            // Without uvs: the triangle's own barycentric chart, (0,0), (1,0), (0,1).
            let uv = if m.uvs.is_empty() { [vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(0.0, 1.0)] } else { idx.map(|k| m.uvs[k]) };
            SampleTri { p, ng, uv }
        })
        .collect()
}

pub struct Geometry {
    shapes: Vec<ShapeDesc>,
    info: Vec<ShapeInfo>,
    top: Bvh,
    blases: Vec<Bvh>,
    objects: Vec<Object>,
    analytic: Vec<Analytic>,
    instances: Vec<(u32, AnimatedTransform)>,
    /// Shapegroup members (global shape indices), as given to `build`.
    groups: Vec<Vec<u32>>,
    shutter: (f32, f32),
    stats: GeometryStats,
    /// `top.bbox()`, kept: environment emitters ask for it on every sample.
    bbox: Bbox3,
}

fn tri_prim(shape: u32, prim: u32, v: [Vec3; 3]) -> Prim {
    Prim { v: v.map(|p| p.to_array()), shape, prim, kind: KIND_TRIANGLE }
}

fn ref_prim(shape: u32, index: u32, kind: u32) -> Prim {
    Prim { v: [[0.0; 3]; 3], shape, prim: index, kind }
}

/// The canonical-to-object transform of an analytic shape (Mitsuba 3's placement).
fn canonical_transform(kind: &ShapeKind) -> Option<(Kind, Transform)> {
    let v = |p: Vec3| [p.x as f64, p.y as f64, p.z as f64];
    match kind {
        ShapeKind::Mesh(_) => None,
        ShapeKind::Sphere { center, radius } => {
            let r = radius.abs().max(f32::MIN_POSITIVE) as f64;
            let s = Transform::scale([r, r, r]).unwrap_or(Transform::IDENTITY);
            Some((Kind::Sphere, Transform::translate(v(*center)).compose(&s)))
        }
        ShapeKind::Disk => Some((Kind::Disk, Transform::IDENTITY)),
        ShapeKind::Rectangle => Some((Kind::Rectangle, Transform::IDENTITY)),
        ShapeKind::Cylinder { p0, p1, radius } => {
            let axis = *p1 - *p0;
            let len = axis.length().max(f32::MIN_POSITIVE) as f64;
            let f = Frame::from_z(if axis.length() > 0.0 { axis.normalize() } else { Vec3::Z });
            let mut m = crate::math::transform::IDENTITY4;
            for i in 0..3 {
                m[i][0] = f.s[i] as f64;
                m[i][1] = f.t[i] as f64;
                m[i][2] = f.n[i] as f64;
            }
            let frame = Transform::from_matrix(m).unwrap_or(Transform::IDENTITY);
            let r = radius.abs().max(f32::MIN_POSITIVE) as f64;
            let s = Transform::scale([r, r, len]).unwrap_or(Transform::IDENTITY);
            Some((Kind::Cylinder, Transform::translate(v(*p0)).compose(&frame).compose(&s)))
        }
    }
}

fn cdf_of(mesh: &Mesh) -> Vec<f32> {
    let mut acc = 0.0f64;
    (0..mesh.indices.len())
        .map(|i| {
            acc += mesh.triangle_area(i) as f64;
            acc as f32
        })
        .collect()
}

impl Geometry {
    /// `shapes`: all shapes (global indices); `groups`: shapegroups as lists of shape indices
    /// (shapes in a group are only reachable through instances); `instances`: (group index,
    /// to_world); `shutter`: (open, close) for motion bounds.
    ///
    /// Meshes with a fixed non-identity `to_world` are baked into world space here (their
    /// descriptor then reports the identity). Shapes inside groups use their transform at
    /// shutter open (Mitsuba does not animate shapes inside groups either). Out-of-range
    /// group or instance references are ignored.
    pub fn build(
        mut shapes: Vec<ShapeDesc>,
        groups: Vec<Vec<u32>>,
        instances: Vec<(u32, AnimatedTransform)>,
        shutter: (f32, f32),
    ) -> Geometry {
        let start = std::time::Instant::now();
        let n = shapes.len();
        let mut grouped = vec![false; n];
        for g in &groups {
            for &s in g {
                if (s as usize) < n {
                    grouped[s as usize] = true;
                }
            }
        }
        // Bake fixed transforms.
        shapes.par_iter_mut().enumerate().for_each(|(i, s)| {
            if s.to_world.is_animated() && !grouped[i] {
                return;
            }
            let t = s.to_world.eval(shutter.0);
            if let ShapeKind::Mesh(m) = &s.kind {
                if !t.is_identity() {
                    let mut m = (**m).clone();
                    m.transform(&t);
                    s.kind = ShapeKind::Mesh(Arc::new(m));
                }
                s.to_world = AnimatedTransform::fixed(Transform::IDENTITY);
            } else if !s.to_world.is_animated() || grouped[i] {
                s.to_world = AnimatedTransform::fixed(t);
            }
        });
        let mut analytic = Vec::new();
        let info: Vec<ShapeInfo> = shapes
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let placement = if grouped[i] {
                    Placement::Grouped
                } else if s.to_world.is_animated() {
                    Placement::Animated
                } else {
                    Placement::World
                };
                let mut a = u32::MAX;
                if let Some((kind, canon)) = canonical_transform(&s.kind) {
                    let local = if placement == Placement::Animated { canon } else { s.to_world.eval(shutter.0).compose(&canon) };
                    a = analytic.len() as u32;
                    analytic.push(Analytic::new(i as u32, kind, local));
                }
                let area_cdf = match &s.kind {
                    ShapeKind::Mesh(m) => cdf_of(m),
                    _ => Vec::new(),
                };
                ShapeInfo {
                    placement,
                    area_cdf,
                    analytic: a,
                    curvature: std::sync::OnceLock::new(),
                    sample_tris: std::sync::OnceLock::new(),
                }
            })
            .collect();

        // Primitive lists of one BVH: the given shapes' triangles and analytic references.
        let collect = |members: &[u32]| -> (Vec<Prim>, Vec<Bbox3>) {
            let mut prims = Vec::new();
            let mut bounds = Vec::new();
            for &s in members {
                match &shapes[s as usize].kind {
                    ShapeKind::Mesh(m) => {
                        prims.reserve(m.indices.len());
                        bounds.reserve(m.indices.len());
                        for t in 0..m.indices.len() {
                            let v = m.vertices(t);
                            prims.push(tri_prim(s, t as u32, v));
                            let mut b = Bbox3::from_point(v[0]);
                            b.expand(v[1]);
                            b.expand(v[2]);
                            bounds.push(b);
                        }
                    }
                    _ => {
                        let a = info[s as usize].analytic;
                        prims.push(ref_prim(s, a, KIND_ANALYTIC));
                        bounds.push(analytic[a as usize].bbox());
                    }
                }
            }
            (prims, bounds)
        };

        // Object-level BVHs: shapegroups first, then one per animated shape.
        let groups: Vec<Vec<u32>> = groups.iter().map(|g| g.iter().copied().filter(|&s| (s as usize) < n).collect()).collect();
        let mut blas_members: Vec<Vec<u32>> =
            groups.iter().map(|g| g.iter().copied().filter(|&s| (s as usize) < n).collect()).collect();
        let animated: Vec<u32> = (0..n as u32).filter(|&s| info[s as usize].placement == Placement::Animated).collect();
        blas_members.extend(animated.iter().map(|&s| vec![s]));
        let blases: Vec<Bvh> = blas_members
            .par_iter()
            .map(|m| {
                let (p, b) = collect(m);
                Bvh::build(p, &b)
            })
            .collect();

        let mut objects = Vec::new();
        for (i, (g, xf)) in instances.iter().enumerate() {
            if (*g as usize) < groups.len() {
                objects.push(Object { blas: *g, to_world: xf.clone(), fixed_to_object: None, instance: i as u32 });
            }
        }
        for (k, &s) in animated.iter().enumerate() {
            let xf = shapes[s as usize].to_world.clone();
            objects.push(Object { blas: (groups.len() + k) as u32, to_world: xf, fixed_to_object: None, instance: NO_INSTANCE });
        }
        for o in &mut objects {
            if !o.to_world.is_animated() {
                o.fixed_to_object = Some(Affine::from_mat(&o.to_world.eval(shutter.0).inv));
            }
        }

        let world: Vec<u32> = (0..n as u32).filter(|&s| info[s as usize].placement == Placement::World).collect();
        let (mut prims, mut bounds) = collect(&world);
        for (i, o) in objects.iter().enumerate() {
            let b = blases[o.blas as usize].bbox();
            if b.is_valid() {
                prims.push(ref_prim(u32::MAX, i as u32, KIND_OBJECT));
                bounds.push(o.to_world.motion_bounds(&b, shutter.0, shutter.1));
            }
        }
        let top = Bvh::build(prims, &bounds);

        let triangles = shapes
            .iter()
            .map(|s| match &s.kind {
                ShapeKind::Mesh(m) => m.indices.len(),
                _ => 0,
            })
            .sum();
        let memory_bytes = top.memory()
            + blases.iter().map(|b| b.memory()).sum::<usize>()
            + info.iter().map(|i| i.area_cdf.capacity() * 4).sum::<usize>()
            + shapes
                .iter()
                .map(|s| match &s.kind {
                    ShapeKind::Mesh(m) => {
                        (m.positions.capacity() + m.normals.capacity()) * 12 + m.uvs.capacity() * 8 + m.indices.capacity() * 12
                    }
                    _ => 0,
                })
                .sum::<usize>();
        let stats = GeometryStats {
            shapes: n,
            triangles,
            bvh_nodes: top.nodes.len() + blases.iter().map(|b| b.nodes.len()).sum::<usize>(),
            memory_bytes,
            build_seconds: 0.0,
        };
        let bbox = top.bbox();
        let mut g = Geometry { shapes, info, top, blases, objects, analytic, instances, groups, shutter, stats, bbox };
        g.stats.build_seconds = start.elapsed().as_secs_f64();
        g
    }

    pub fn shape(&self, i: u32) -> &ShapeDesc {
        &self.shapes[i as usize]
    }
    pub fn shape_count(&self) -> usize {
        self.shapes.len()
    }
    /// World bounds over the shutter.
    #[inline]
    pub fn bbox(&self) -> Bbox3 {
        self.bbox
    }
    pub fn stats(&self) -> GeometryStats {
        self.stats
    }
    pub fn shutter(&self) -> (f32, f32) {
        self.shutter
    }
    /// Instances as (shapegroup index, to_world); a group's shapes are in group space.
    pub fn instances(&self) -> &[(u32, AnimatedTransform)] {
        &self.instances
    }
    /// The shapes of shapegroup `g` (reachable only through instances).
    pub fn group(&self, g: u32) -> &[u32] {
        self.groups.get(g as usize).map(|v| &v[..]).unwrap_or(&[])
    }
    /// Whether a shape belongs to a shapegroup (then `sample_position` gives group-space points).
    pub fn is_grouped(&self, shape: u32) -> bool {
        self.info[shape as usize].placement == Placement::Grouped
    }

    /// Closest hit with t in (0, ray.t_max).
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let mut hit = Hit { t: ray.t_max, u: 0.0, v: 0.0, shape: u32::MAX, prim: 0, instance: NO_INSTANCE };
        let r = RayPrep::from_ray(ray);
        if self.traverse::<false>(&self.top, &r, ray.time, &mut hit, NO_INSTANCE) { Some(hit) } else { None }
    }

    /// Whether anything lies at t in (0, ray.t_max); stops at the first hit found.
    pub fn occluded(&self, ray: &Ray) -> bool {
        let mut hit = Hit { t: ray.t_max, u: 0.0, v: 0.0, shape: u32::MAX, prim: 0, instance: NO_INSTANCE };
        let r = RayPrep::from_ray(ray);
        self.traverse::<true>(&self.top, &r, ray.time, &mut hit, NO_INSTANCE)
    }

    #[inline(always)]
    fn leaf<const ANY: bool, const AVX: bool>(
        &self,
        packets: &[Packet],
        r: &RayPrep,
        time: f32,
        hit: &mut Hit,
        instance: u32,
    ) -> bool {
        let mut found = false;
        for pk in packets {
            if pk.is_triangles() {
                if let Some((l, t, u, v)) = triangle_test::<ANY, AVX>(pk, r, hit.t) {
                    *hit = Hit { t, u, v, shape: pk.shape[l], prim: pk.prim[l], instance };
                    if ANY {
                        return true;
                    }
                    found = true;
                }
                continue;
            }
            for l in 0..packet::LANES {
                match pk.kind[l] {
                    KIND_ANALYTIC => {
                        if let Some(h) = self.analytic[pk.prim[l] as usize].intersect(r.o, r.d, hit.t) {
                            *hit = Hit { t: h.t, u: 0.0, v: 0.0, shape: pk.shape[l], prim: 0, instance };
                            if ANY {
                                return true;
                            }
                            found = true;
                        }
                    }
                    KIND_OBJECT => {
                        let o = &self.objects[pk.prim[l] as usize];
                        let m = o.to_object(time);
                        let lr = RayPrep::new(m.point(r.o), m.vector(r.d));
                        if self.traverse::<ANY>(&self.blases[o.blas as usize], &lr, time, hit, o.instance) {
                            if ANY {
                                return true;
                            }
                            found = true;
                        }
                    }
                    // Lanes fill from the first: the rest are empty.
                    _ => break,
                }
            }
        }
        found
    }

    /// Stack-based traversal of the 8-wide BVH: all eight child boxes are tested at once, the
    /// nearest hit child is visited next and the others are pushed farthest first with their
    /// entry distances (skipped when popped behind a closer hit).
    fn traverse<const ANY: bool>(&self, bvh: &Bvh, r: &RayPrep, time: f32, hit: &mut Hit, instance: u32) -> bool {
        #[cfg(all(target_arch = "x86_64", test))]
        if tests::FORCE_BASELINE.with(|f| f.get()) {
            return self.traverse_impl::<ANY, false>(bvh, r, time, hit, instance);
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked above).
            return unsafe { self.traverse_avx2::<ANY>(bvh, r, time, hit, instance) };
        }
        self.traverse_impl::<ANY, false>(bvh, r, time, hit, instance)
    }

    /// The same traversal compiled with AVX2: 8-wide box tests in one instruction each.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn traverse_avx2<const ANY: bool>(&self, bvh: &Bvh, r: &RayPrep, time: f32, hit: &mut Hit, instance: u32) -> bool {
        self.traverse_impl::<ANY, true>(bvh, r, time, hit, instance)
    }

    #[inline(always)]
    fn traverse_impl<const ANY: bool, const AVX: bool>(
        &self,
        bvh: &Bvh,
        r: &RayPrep,
        time: f32,
        hit: &mut Hit,
        instance: u32,
    ) -> bool {
        let nodes = &bvh.nodes[..];
        if nodes.is_empty() {
            return false;
        }
        let p8 = Prep8::new(r);
        // (child code, primitive count, entry distance); left uninitialised: zeroing 2 KB per
        // ray showed up in profiles. Only entries below `sp` are ever read.
        let mut stack: [std::mem::MaybeUninit<(u32, u32, f32)>; STACK] = [std::mem::MaybeUninit::uninit(); STACK];
        let mut sp = 0usize;
        let (mut code, mut count) = (0u32, 0u32);
        let mut found = false;
        loop {
            if code & LEAF == 0 {
                let n = &nodes[code as usize];
                let (mask, t) = box_test::<AVX>(n, &p8, hit.t);
                if mask != 0 {
                    let first = mask.trailing_zeros() as usize;
                    if mask & (mask - 1) == 0 {
                        code = n.child[first];
                        count = n.count[first];
                        continue;
                    }
                    if ANY {
                        // Any hit ends the query: visit the first child hit, push the rest in slot
                        // order. Choosing the nearest (or sorting) costs more than it saves: on the
                        // BVH benchmark's incoherent Sponza shadow rays, nearest-first ran at 0.60x
                        // Embree, sorted 0.50x, slot order 0.77x (one thread).
                        let mut m = mask & (mask - 1);
                        while m != 0 {
                            let i = m.trailing_zeros() as usize;
                            m &= m - 1;
                            stack[sp] = std::mem::MaybeUninit::new((n.child[i], n.count[i], t[i]));
                            sp += 1;
                        }
                        code = n.child[first];
                        count = n.count[first];
                        continue;
                    }
                    // Two or more: push the hit children sorted in place by entry distance, farthest
                    // deepest, then take the nearest off the top.
                    let base = sp;
                    let mut m = mask;
                    while m != 0 {
                        let i = m.trailing_zeros() as usize;
                        m &= m - 1;
                        let e = (n.child[i], n.count[i], t[i]);
                        let mut j = sp;
                        // SAFETY: slots base..sp were written in this loop.
                        while j > base && unsafe { stack[j - 1].assume_init().2 } < e.2 {
                            stack[j] = stack[j - 1];
                            j -= 1;
                        }
                        stack[j] = std::mem::MaybeUninit::new(e);
                        sp += 1;
                    }
                    sp -= 1;
                    // SAFETY: written just above.
                    let (c, k, _) = unsafe { stack[sp].assume_init() };
                    code = c;
                    count = k;
                    continue;
                }
            } else if count & HALF != 0 {
                if let Some((l, t, u, v)) = packet::intersect4::<ANY>(&bvh.packets4[(code & !LEAF) as usize], r, hit.t) {
                    let pk = &bvh.packets4[(code & !LEAF) as usize];
                    *hit = Hit { t, u, v, shape: pk.shape[l], prim: pk.prim[l], instance };
                    if ANY {
                        return true;
                    }
                    found = true;
                }
            } else if code != EMPTY {
                let a = (code & !LEAF) as usize;
                if self.leaf::<ANY, AVX>(&bvh.packets[a..a + count as usize], r, time, hit, instance) {
                    if ANY {
                        return true;
                    }
                    found = true;
                }
            }
            // Pop the next entry still in range.
            loop {
                if sp == 0 {
                    return found;
                }
                sp -= 1;
                // SAFETY: every slot below the stack pointer was written by a push.
                let (c, n, t) = unsafe { stack[sp].assume_init() };
                if t <= hit.t {
                    code = c;
                    count = n;
                    break;
                }
            }
        }
    }

    /// The transform from the hit's BVH space to world at `time`.
    fn hit_to_world(&self, hit: &Hit, time: f32) -> Option<Transform> {
        if hit.instance != NO_INSTANCE {
            return Some(self.instances[hit.instance as usize].1.eval(time));
        }
        if self.info[hit.shape as usize].placement == Placement::Animated {
            return Some(self.shapes[hit.shape as usize].to_world.eval(time));
        }
        None
    }

    /// Full surface data at a hit returned by `intersect` for this ray.
    pub fn interaction(&self, ray: &Ray, hit: &Hit) -> SurfaceInteraction {
        let s = hit.shape as usize;
        let desc = &self.shapes[s];
        let xf = self.hit_to_world(hit, ray.time);
        let (o, d) = match &xf {
            Some(x) => (x.inverse_point(ray.o), x.inverse_vector(ray.d)),
            None => (ray.o, ray.d),
        };
        let mut ls = match &desc.kind {
            ShapeKind::Mesh(m) => mesh_surface(m, hit.prim as usize, hit.u, hit.v, desc.face_normals),
            _ => {
                let a = &self.analytic[self.info[s].analytic as usize];
                let l = a.surface(o, d, hit.t);
                MeshSurface { p: l.p, ng: l.n, ns: l.n, uv: l.uv, dp_du: l.dp_du, dp_dv: l.dp_dv, dn_du: l.dn_du, dn_dv: l.dn_dv }
            }
        };
        if let Some(x) = &xf {
            ls.p = x.point(ls.p);
            ls.ng = x.normal(ls.ng).normalize();
            let ns = x.normal(ls.ns);
            let inv_len = 1.0 / ns.length();
            ls.ns = ns * inv_len;
            ls.dp_du = x.vector(ls.dp_du);
            ls.dp_dv = x.vector(ls.dp_dv);
            // d(normalize(N n))/du for the world normal, from the object-space derivative.
            let tr = |dn: Vec3| {
                let w = x.normal(dn) * inv_len;
                w - ls.ns * ls.ns.dot(w)
            };
            ls.dn_du = tr(ls.dn_du);
            ls.dn_dv = tr(ls.dn_dv);
        }
        if desc.flip_normals {
            ls.ng = -ls.ng;
            ls.ns = -ls.ns;
            ls.dn_du = -ls.dn_du;
            ls.dn_dv = -ls.dn_dv;
        }
        SurfaceInteraction {
            p: ls.p,
            t: hit.t,
            time: ray.time,
            ng: ls.ng,
            sh_frame: Frame::from_normal_tangent(ls.ns, ls.dp_du),
            uv: ls.uv,
            dp_du: ls.dp_du,
            dp_dv: ls.dp_dv,
            dn_du: ls.dn_du,
            dn_dv: ls.dn_dv,
            shape: hit.shape,
            prim: hit.prim,
            bary: if matches!(desc.kind, ShapeKind::Mesh(_)) { vec2(hit.u, hit.v) } else { Vec2::default() },
            instance: hit.instance,
            wi_world: -ray.d,
            footprint: 0.0,
        }
    }

    /// The curvature tensor (shape operator) at `si`, an interaction returned by
    /// [`Geometry::interaction`], with the contract of [`SurfaceInteraction::curvature_tensor`]:
    /// in the shading frame's `(s, t)`, 1/scene units, `n(p + δp) ≈ n + K·δp`.
    ///
    /// Triangle meshes with vertex normals use per-vertex tensors estimated from the mesh
    /// ([`curvature`], estimated once per shape on the first request, so rendering without
    /// curvature pays nothing), interpolated at the hit; instance and animated transforms
    /// (non-uniform scale included) and `flip_normals` apply as to the shading normal.
    /// Flat-shaded meshes (`face_normals`, or no vertex normals) give zero. Analytic shapes give
    /// their exact tensor from the interaction's own derivatives.
    pub fn curvature_tensor(&self, si: &SurfaceInteraction) -> [[f64; 2]; 2] {
        let s = si.shape as usize;
        let Some(desc) = self.shapes.get(s) else { return [[0.0; 2]; 2] };
        let ShapeKind::Mesh(m) = &desc.kind else { return si.curvature_tensor() };
        if desc.face_normals || m.normals.len() != m.positions.len() || si.prim as usize >= m.indices.len() {
            return [[0.0; 2]; 2];
        }
        let tensors = self.info[s].curvature.get_or_init(|| curvature::vertex_tensors(m));
        // A face whose three vertex tensors are zero (a flat part of the mesh) interpolates to zero.
        let flat = m.indices[si.prim as usize].iter().all(|&i| tensors.get(i as usize).is_none_or(|t| t.iter().all(|x| *x == 0.0)));
        if flat {
            return [[0.0; 2]; 2];
        }
        let ls = mesh_surface(m, si.prim as usize, si.bary.x, si.bary.y, false);
        let k = curvature::interpolate(m, tensors, si.prim as usize, si.bary.x, si.bary.y, ls.ns);
        let (mut dn_du, mut dn_dv) = (curvature::apply(&k, ls.dp_du), curvature::apply(&k, ls.dp_dv));
        let hit = Hit { t: si.t, u: si.bary.x, v: si.bary.y, shape: si.shape, prim: si.prim, instance: si.instance };
        if let Some(x) = self.hit_to_world(&hit, si.time) {
            // d normalize(N⁻ᵀ n)/du = (I − n nᵀ) N⁻ᵀ dn/du / |N⁻ᵀ n|, as in `interaction`.
            let m_ns = x.normal(ls.ns);
            let inv_len = 1.0 / m_ns.length();
            let ns = m_ns * inv_len;
            let tr = |dn: Vec3| {
                let w = x.normal(dn) * inv_len;
                w - ns * ns.dot(w)
            };
            dn_du = tr(dn_du);
            dn_dv = tr(dn_dv);
        }
        if desc.flip_normals {
            dn_du = -dn_du;
            dn_dv = -dn_dv;
        }
        SurfaceInteraction { dn_du, dn_dv, ..*si }.curvature_tensor()
    }

    /// Surface area at `time` (world space; for shapes inside groups, group space).
    pub fn surface_area(&self, shape: u32, time: f32) -> f32 {
        let s = shape as usize;
        let info = &self.info[s];
        match &self.shapes[s].kind {
            ShapeKind::Mesh(m) => {
                if info.placement == Placement::Animated {
                    let x = self.shapes[s].to_world.eval(time);
                    (0..m.indices.len())
                        .map(|i| {
                            let [a, b, c] = m.vertices(i).map(|p| x.point(p));
                            0.5 * (b - a).cross(c - a).length() as f64
                        })
                        .sum::<f64>() as f32
                } else {
                    info.area_cdf.last().copied().unwrap_or(0.0)
                }
            }
            _ => {
                let a = &self.analytic[info.analytic as usize];
                if info.placement == Placement::Animated {
                    Analytic::new(a.shape, a.kind, self.shapes[s].to_world.eval(time).compose(&a.local)).area()
                } else {
                    a.area()
                }
            }
        }
    }

    /// Centre and radius of shape `shape` at `time` in world space, if it is an analytic sphere
    /// outside any shapegroup.
    pub fn sphere_at(&self, shape: u32, time: f32) -> Option<(Vec3, f32)> {
        let info = &self.info[shape as usize];
        if matches!(self.shapes[shape as usize].kind, ShapeKind::Mesh(_)) || info.placement == Placement::Grouped {
            return None;
        }
        let (c, r) = self.analytic[info.analytic as usize].sphere()?;
        if info.placement == Placement::Animated {
            let x = self.shapes[shape as usize].to_world.eval(time);
            return Some((x.point(c), x.vector(Vec3::X * r).length()));
        }
        Some((c, r))
    }

    /// Cosine of the half-angle of the cone a sphere subtends from `p`, if `p` is outside it.
    fn sphere_cone(&self, shape: u32, p: Vec3, time: f32) -> Option<(Vec3, f32, f32, f32)> {
        let (c, r) = self.sphere_at(shape, time)?;
        let dist2 = (c - p).length_squared();
        let sin2 = r * r / dist2;
        if !(sin2 < 0.999) {
            return None;
        }
        Some((c, r, dist2, (1.0 - sin2).max(0.0).sqrt()))
    }

    /// A direction toward a sphere seen from outside, uniform in the cone it subtends (as Mitsuba 3's
    /// sphere does), with the visible point it reaches and the solid-angle density: far less variance
    /// than area sampling for small or distant sphere lights. `None` if the shape is not a sphere or `p`
    /// is inside it (then sample by area). The sample's `uv` is computed only `with_uv` (zero otherwise:
    /// its inverse trigonometric functions cost a third of the sample).
    #[inline]
    pub fn sample_sphere_cone(&self, shape: u32, p: Vec3, time: f32, u: Vec2, with_uv: bool) -> Option<(PositionSample, f32)> {
        // Mesh lights (the common case) leave here without a call.
        if matches!(self.shapes[shape as usize].kind, ShapeKind::Mesh(_)) {
            return None;
        }
        self.sample_sphere_cone_analytic(shape, p, time, u, with_uv)
    }

    #[inline(never)]
    fn sample_sphere_cone_analytic(&self, shape: u32, p: Vec3, time: f32, u: Vec2, with_uv: bool) -> Option<(PositionSample, f32)> {
        let (c, r, dist2, cos_max) = self.sphere_cone(shape, p, time)?;
        let axis = (c - p) / dist2.sqrt();
        // The direction at θ from the axis (1 − cos θ = u.y (1 − cos θ_max), φ = 2π u.x, as
        // `square_to_uniform_cone`) first meets the sphere where the normal makes α with −axis:
        // cos α = sin²θ / sin θ_max + cos θ √(1 − sin²θ / sin²θ_max). Closed form, no ray–sphere solve; the
        // ratio s = sin²θ / sin²θ_max = u.y (1 + cos θ) / (1 + cos θ_max) keeps its precision for small cones.
        let sin2_max = r * r / dist2;
        let cos_t = 1.0 - u.y * (sin2_max / (1.0 + cos_max));
        let s = (u.y * (1.0 + cos_t) / (1.0 + cos_max)).min(1.0);
        let cos_a = (s * sin2_max.sqrt() + cos_t * (1.0 - s).sqrt()).min(1.0);
        let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
        let (sin_phi, cos_phi) = (2.0 * std::f32::consts::PI * u.x).sin_cos();
        let n_out = Frame::from_z(axis).to_world(crate::math::vec3(cos_phi * sin_a, sin_phi * sin_a, -cos_a));
        let q = c + n_out * r;
        let desc = &self.shapes[shape as usize];
        let info = &self.info[shape as usize];
        let a = &self.analytic[info.analytic as usize];
        let uv = if !with_uv {
            Vec2::default()
        } else if info.placement == Placement::Animated {
            let x = desc.to_world.eval(time);
            a.sphere_surface_at(x.inverse_vector(n_out).normalize()).uv
        } else {
            a.sphere_surface_at(n_out).uv
        };
        let n = if desc.flip_normals { -n_out } else { n_out };
        let pdf = crate::math::warp::square_to_uniform_cone_pdf(cos_max);
        Some((PositionSample { p: q, n, uv, pdf: 0.0 }, pdf))
    }

    /// Solid-angle density of [`Geometry::sample_sphere_cone`] from `p` (`None` where it does not apply).
    pub fn sphere_cone_pdf(&self, shape: u32, p: Vec3, time: f32) -> Option<f32> {
        let (_, _, _, cos_max) = self.sphere_cone(shape, p, time)?;
        Some(crate::math::warp::square_to_uniform_cone_pdf(cos_max))
    }

    /// A point uniformly distributed by area on the shape at `time`. Animated meshes pick
    /// triangles by object-space area (exact for rigid motion and uniform scaling).
    pub fn sample_position(&self, shape: u32, time: f32, u: Vec2) -> PositionSample {
        let s = shape as usize;
        let desc = &self.shapes[s];
        let info = &self.info[s];
        // The static area comes with the sample (what `surface_area` returns for fixed shapes).
        let (mut ls, static_area) = match &desc.kind {
            ShapeKind::Mesh(m) => {
                let cdf = &info.area_cdf;
                let total = cdf.last().copied().unwrap_or(0.0);
                if m.indices.is_empty() || !(total > 0.0) {
                    return PositionSample { p: Vec3::ZERO, n: Vec3::Z, uv: Vec2::default(), pdf: 0.0 };
                }
                let target = u.x * total;
                let i = cdf.partition_point(|&c| c <= target).min(cdf.len() - 1);
                let lo = if i == 0 { 0.0 } else { cdf[i - 1] };
                let w = cdf[i] - lo;
                let ux = if w > 0.0 { ((target - lo) / w).clamp(0.0, 1.0 - f32::EPSILON) } else { 0.5 };
                let b = crate::math::warp::square_to_uniform_triangle(vec2(ux, u.y));
                let tri = &info.sample_tris.get_or_init(|| sample_tris(m))[i];
                let b0 = 1.0 - b.x - b.y;
                let p = tri.p[0] * b0 + tri.p[1] * b.x + tri.p[2] * b.y;
                let uv = tri.uv[0] * b0 + tri.uv[1] * b.x + tri.uv[2] * b.y;
                let z = Vec3::ZERO;
                (MeshSurface { p, ng: tri.ng, ns: tri.ng, uv, dp_du: z, dp_dv: z, dn_du: z, dn_dv: z }, total)
            }
            _ => {
                let a = &self.analytic[info.analytic as usize];
                let (p, n, uv) = a.sample_point(u);
                let z = Vec3::ZERO;
                (MeshSurface { p, ng: n, ns: n, uv, dp_du: z, dp_dv: z, dn_du: z, dn_dv: z }, a.area())
            }
        };
        if info.placement == Placement::Animated {
            let x = desc.to_world.eval(time);
            ls.p = x.point(ls.p);
            ls.ng = x.normal(ls.ng).normalize();
        }
        if desc.flip_normals {
            ls.ng = -ls.ng;
        }
        let area = if info.placement == Placement::Animated { self.surface_area(shape, time) } else { static_area };
        PositionSample { p: ls.p, n: ls.ng, uv: ls.uv, pdf: if area > 0.0 { 1.0 / area } else { 0.0 } }
    }
}

/// The 8-wide slab test: AVX when the caller was compiled for it, else SSE or scalar.
#[inline(always)]
fn box_test<const AVX: bool>(n: &Node8, p: &Prep8, t_max: f32) -> (u32, [f32; bvh8::W]) {
    #[cfg(target_arch = "x86_64")]
    {
        if AVX {
            // SAFETY: AVX is only requested from the AVX2-compiled traversal, chosen at run time
            // after checking the CPU.
            return unsafe { bvh8::hit8_avx(n, p, t_max) };
        }
        bvh8::hit8_sse(n, p, t_max)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = AVX;
        bvh8::hit8_scalar(n, p, t_max)
    }
}

/// The packet triangle test: AVX when the caller was compiled for it, else SSE or scalar.
#[inline(always)]
fn triangle_test<const ANY: bool, const AVX: bool>(pk: &Packet, r: &RayPrep, t_max: f32) -> Option<(usize, f32, f32, f32)> {
    #[cfg(target_arch = "x86_64")]
    {
        if AVX {
            // SAFETY: as in `box_test`.
            return unsafe { packet::intersect_avx::<ANY>(pk, r, t_max) };
        }
        packet::intersect_sse::<ANY>(pk, r, t_max)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = AVX;
        packet::intersect_scalar::<ANY>(pk, r, t_max)
    }
}

struct MeshSurface {
    p: Vec3,
    ng: Vec3,
    ns: Vec3,
    uv: Vec2,
    dp_du: Vec3,
    dp_dv: Vec3,
    dn_du: Vec3,
    dn_dv: Vec3,
}

/// Surface data of triangle `i` at barycentrics (b1, b2) of its second and third vertex.
fn mesh_surface(m: &Mesh, i: usize, b1: f32, b2: f32, face_normals: bool) -> MeshSurface {
    let idx = m.indices[i].map(|k| k as usize);
    let [p0, p1, p2] = idx.map(|k| m.positions[k]);
    let b0 = 1.0 - b1 - b2;
    let p = p0 * b0 + p1 * b1 + p2 * b2;
    let (e1, e2) = (p1 - p0, p2 - p0);
    let c = e1.cross(e2);
    let ng = if c.length_squared() > 0.0 { c.normalize() } else { Vec3::Z };
    let (uv0, uv1, uv2) = if m.uvs.is_empty() {
        (vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(0.0, 1.0))
    } else {
        (m.uvs[idx[0]], m.uvs[idx[1]], m.uvs[idx[2]])
    };
    let uv = uv0 * b0 + uv1 * b1 + uv2 * b2;
    let (du1, du2) = (uv1 - uv0, uv2 - uv0);
    let det = du1.x * du2.y - du1.y * du2.x;
    // (db1, db2) per unit (u, v): the inverse of the uv Jacobian [du1 du2].
    let (db_du, db_dv, ok) = if det.abs() > 1e-20 {
        let inv = 1.0 / det;
        ((du2.y * inv, -du1.y * inv), (-du2.x * inv, du1.x * inv), true)
    } else {
        ((1.0, 0.0), (0.0, 1.0), false)
    };
    let (mut dp_du, mut dp_dv) = (e1 * db_du.0 + e2 * db_du.1, e1 * db_dv.0 + e2 * db_dv.1);
    if !ok || dp_du.cross(dp_dv).length_squared() == 0.0 {
        let f = Frame::from_z(ng);
        dp_du = f.s;
        dp_dv = f.t;
    }
    if face_normals || m.normals.is_empty() {
        return MeshSurface { p, ng, ns: ng, uv, dp_du, dp_dv, dn_du: Vec3::ZERO, dn_dv: Vec3::ZERO };
    }
    let [n0, n1, n2] = idx.map(|k| m.normals[k]);
    let nn = n0 * b0 + n1 * b1 + n2 * b2;
    let len = nn.length();
    if !(len > 0.0) {
        return MeshSurface { p, ng, ns: ng, uv, dp_du, dp_dv, dn_du: Vec3::ZERO, dn_dv: Vec3::ZERO };
    }
    let ns = nn / len;
    // d normalize(N)/db = (dN/db - n (n . dN/db)) / |N|
    let dn = |d: Vec3| (d - ns * ns.dot(d)) / len;
    let (dn_db1, dn_db2) = (dn(n1 - n0), dn(n2 - n0));
    let (dn_du, dn_dv) = if ok {
        (dn_db1 * db_du.0 + dn_db2 * db_du.1, dn_db1 * db_dv.0 + dn_db2 * db_dv.1)
    } else {
        (Vec3::ZERO, Vec3::ZERO)
    };
    MeshSurface { p, ng, ns, uv, dp_du, dp_dv, dn_du, dn_dv }
}
