//! Area sampling of every surface of a scene for the occlusion grids: points with their normals, each
//! sample reproducible from its global index alone (counter-based random numbers), so the builder can
//! regenerate samples in several parallel passes instead of storing them, and the result does not depend
//! on the thread schedule.
//!
//! Sources: each shape (through each instance for shapes of shapegroups), sampled proportionally to its
//! area, and each open *rim* (boundary edges of meshes, the borders of rectangles and disks, the ends of
//! open cylinders). A rim is a zero-thickness edge seen from every side: its normals are the whole circle
//! orthogonal to the edge (a rim sample carries the edge tangent, and the grids add that whole circle:
//! second moment `(I − t tᵀ)/2`, aperture 90°), so a segment passing beside the edge of a flat blocker
//! seen face-on still finds an occluder (its faces alone only carry the face normal).
//!
//! Moving shapes (animated `to_world`, or animated instances) are sampled once per time bin of the shutter,
//! at times uniformly spread over the bin, into that bin's layer; static shapes go to layer 0.
use crate::frequency::covariance::Vec3d;
use crate::geometry::{Geometry, ShapeKind, NO_INSTANCE};
use crate::math::{vec2, Transform, Vec3};
use crate::samplers::hash::{mix64, to_unit};
use std::collections::HashMap;
use std::sync::Arc;

/// Segments of a circle approximated as a polyline (chord error `r(1 − cos(π/64)) ≈ 0.0012 r`).
const CIRCLE_SEGMENTS: usize = 64;

#[derive(Clone, Copy, Debug)]
pub(super) struct SurfacePoint {
    pub p: Vec3d,
    /// The unit normal; for a rim sample, the rim's unit tangent (its normals are all the directions
    /// orthogonal to it).
    pub n: Vec3d,
    /// The unit normal of the surface at `p` (sign arbitrary): `n` itself, or for a rim sample the normal of
    /// the face the rim bounds. The grids test with it whether a voxel's samples lie on one plane.
    pub face: Vec3d,
    pub layer: u32,
    pub rim: bool,
}

#[derive(Debug)]
enum What {
    /// A mesh sampled by triangle area (running sum over its triangles in its own space).
    Mesh(Arc<Vec<f32>>),
    /// An analytic shape, sampled by `Geometry::sample_position`.
    Analytic,
    /// A polyline rim in the shape's space, with its running length.
    Rim(Arc<Rim>),
}

#[derive(Debug)]
struct Rim {
    segs: Vec<[Vec3; 2]>,
    /// Per segment, the normal (shape space, not normalised) of the face it bounds.
    faces: Vec<Vec3>,
    cdf: Vec<f32>,
}

#[derive(Debug)]
struct Source {
    shape: u32,
    instance: u32,
    what: What,
    layer: u32,
    t0: f32,
    t1: f32,
    /// Whether the shape's own transform must be applied (meshes and rims; analytic samples come placed).
    own_xf: bool,
    /// Shape transform then instance transform, when neither moves.
    fixed: Option<Transform>,
    count: u64,
}

pub(super) struct SurfaceSampler<'a> {
    geom: &'a Geometry,
    sources: Vec<Source>,
    /// Global index of each source's first sample; the last entry is the total.
    offsets: Vec<u64>,
    seed: u64,
    pub layers: u32,
}

/// How many samples a source of `measure` (area, or rim length times the voxel size) gets.
fn count_for(measure: f64, per_unit: f64) -> u64 {
    if !(measure > 0.0) || !measure.is_finite() {
        return 0;
    }
    (measure * per_unit).ceil().max(1.0) as u64
}

/// Area scale of a transform's linear part (exact for rigid motions and uniform scales).
fn area_scale(t: &Transform) -> f64 {
    let m = &t.m;
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    det.abs().powf(2.0 / 3.0)
}

fn mesh_cdf(m: &crate::geometry::Mesh) -> Vec<f32> {
    let mut acc = 0.0f64;
    (0..m.indices.len())
        .map(|i| {
            acc += m.triangle_area(i) as f64;
            acc as f32
        })
        .collect()
}

/// The open boundary of a shape in its own space, as segments, each with the normal of the face it bounds.
fn rim_of(kind: &ShapeKind) -> Vec<([Vec3; 2], Vec3)> {
    // `face(p)`: the bounded face's normal at the circle point `p`.
    let circle = |c: Vec3, u: Vec3, v: Vec3, r: f32, face: &dyn Fn(Vec3) -> Vec3| -> Vec<([Vec3; 2], Vec3)> {
        let pt = |k: f32| {
            let a = std::f32::consts::TAU * k / CIRCLE_SEGMENTS as f32;
            c + u * (r * a.cos()) + v * (r * a.sin())
        };
        (0..CIRCLE_SEGMENTS).map(|k| ([pt(k as f32), pt(k as f32 + 1.0)], face(pt(k as f32 + 0.5)))).collect()
    };
    match kind {
        ShapeKind::Sphere { .. } => Vec::new(),
        ShapeKind::Disk => circle(Vec3::ZERO, Vec3::X, Vec3::Y, 1.0, &|_| Vec3::Z),
        ShapeKind::Rectangle => {
            let c = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(x, y)| Vec3 { x, y, z: 0.0 });
            (0..4).map(|k| ([c[k], c[(k + 1) % 4]], Vec3::Z)).collect()
        }
        ShapeKind::Cylinder { p0, p1, radius } => {
            let axis = *p1 - *p0;
            if !(axis.length() > 0.0) {
                return Vec::new();
            }
            let f = crate::math::Frame::from_z(axis.normalize());
            let mut s = circle(*p0, f.s, f.t, *radius, &|p| p - *p0);
            s.extend(circle(*p1, f.s, f.t, *radius, &|p| p - *p1));
            s
        }
        ShapeKind::Mesh(m) => {
            // Edges used by exactly one triangle, welded by position (seams duplicate vertices).
            let key = |p: Vec3| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
            let mut count: HashMap<([u32; 3], [u32; 3]), (u32, [Vec3; 2], Vec3)> = HashMap::new();
            for i in 0..m.indices.len() {
                let v = m.vertices(i);
                let face = (v[1] - v[0]).cross(v[2] - v[0]);
                for e in 0..3 {
                    let (a, b) = (v[e], v[(e + 1) % 3]);
                    let (ka, kb) = (key(a), key(b));
                    if ka == kb {
                        continue;
                    }
                    let k = if ka < kb { (ka, kb) } else { (kb, ka) };
                    count.entry(k).or_insert((0, [a, b], face)).0 += 1;
                }
            }
            let mut segs: Vec<([u32; 3], [u32; 3], [Vec3; 2], Vec3)> =
                count.into_iter().filter(|(_, (c, _, _))| *c == 1).map(|(k, (_, s, f))| (k.0, k.1, s, f)).collect();
            segs.sort_unstable_by(|a, b| (a.0, a.1).cmp(&(b.0, b.1)));
            segs.into_iter().map(|s| (s.2, s.3)).collect()
        }
    }
}

fn rim_cdf(segs: &[[Vec3; 2]]) -> Vec<f32> {
    let mut acc = 0.0f64;
    segs.iter()
        .map(|s| {
            acc += (s[1] - s[0]).length() as f64;
            acc as f32
        })
        .collect()
}

#[inline]
fn v3(v: Vec3) -> Vec3d {
    [v.x as f64, v.y as f64, v.z as f64]
}

fn unit(v: Vec3d) -> Vec3d {
    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if l > 0.0 { [v[0] / l, v[1] / l, v[2] / l] } else { [0.0, 0.0, 1.0] }
}

/// Two unit vectors completing `n` (unit) to an orthonormal basis.
pub(super) fn basis(n: Vec3d) -> (Vec3d, Vec3d) {
    let s = if n[2] >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (s + n[2]);
    let b = n[0] * n[1] * a;
    ([1.0 + s * n[0] * n[0] * a, s * b, -s * n[0]], [b, s + n[1] * n[1] * a, -n[1]])
}

impl<'a> SurfaceSampler<'a> {
    /// Sources for all shapes of `geom`, `per_area` samples per unit area (rims: `per_area · h` per unit
    /// length), moving shapes in `time_bins` layers over the shutter.
    pub fn new(geom: &'a Geometry, per_area: f64, h: f64, time_bins: u32, seed: u64) -> SurfaceSampler<'a> {
        let (open, close) = geom.shutter();
        let bins = if close > open { time_bins.max(1) } else { 1 };
        let mut moving_any = false;
        let mut sources = Vec::new();
        // (shape, instance) pairs: top-level shapes, then each instance's group members.
        let mut placed: Vec<(u32, u32)> =
            (0..geom.shape_count() as u32).filter(|&s| !geom.is_grouped(s)).map(|s| (s, NO_INSTANCE)).collect();
        for (i, (g, _)) in geom.instances().iter().enumerate() {
            placed.extend(geom.group(*g).iter().map(|&s| (s, i as u32)));
        }
        let mut mesh_cdfs: HashMap<u32, Arc<Vec<f32>>> = HashMap::new();
        let mut rims: HashMap<u32, Arc<Rim>> = HashMap::new();
        for (s, inst) in placed {
            let desc = geom.shape(s);
            let inst_xf = (inst != NO_INSTANCE).then(|| &geom.instances()[inst as usize].1);
            let moving = close > open && (desc.to_world.is_animated() || inst_xf.is_some_and(|x| x.is_animated()));
            moving_any |= moving;
            let full_xf = |t: f32| -> (Transform, Transform) {
                let own = desc.to_world.eval(t);
                let i = inst_xf.map(|x| x.eval(t)).unwrap_or(Transform::IDENTITY);
                (own, i)
            };
            let rim = rims
                .entry(s)
                .or_insert_with(|| {
                    let (segs, faces): (Vec<[Vec3; 2]>, Vec<Vec3>) = rim_of(&desc.kind).into_iter().unzip();
                    let cdf = rim_cdf(&segs);
                    Arc::new(Rim { segs, faces, cdf })
                })
                .clone();
            let is_mesh = matches!(desc.kind, ShapeKind::Mesh(_));
            let mesh = if let ShapeKind::Mesh(m) = &desc.kind {
                Some(mesh_cdfs.entry(s).or_insert_with(|| Arc::new(mesh_cdf(m))).clone())
            } else {
                None
            };
            let (n_layers, layer0) = if moving { (bins, 1) } else { (1, 0) };
            for k in 0..n_layers {
                let (t0, t1) = if moving {
                    let w = (close - open) / bins as f32;
                    (open + w * k as f32, open + w * (k + 1) as f32)
                } else {
                    (open, open)
                };
                let tm = 0.5 * (t0 + t1);
                let (own, ixf) = full_xf(tm);
                let fixed = (!moving).then(|| if is_mesh { ixf.compose(&own) } else { ixf });
                let area = geom.surface_area(s, tm) as f64 * area_scale(&ixf);
                let what = match &mesh {
                    Some(cdf) => What::Mesh(cdf.clone()),
                    None => What::Analytic,
                };
                let layer = layer0 + k;
                sources.push(Source { shape: s, instance: inst, what, layer, t0, t1, own_xf: is_mesh, fixed, count: count_for(area, per_area) });
                if !rim.segs.is_empty() {
                    let x = ixf.compose(&own);
                    let len: f64 = rim.segs.iter().map(|g| x.vector(g[1] - g[0]).length() as f64).sum();
                    let fixed = (!moving).then_some(x);
                    sources.push(Source {
                        shape: s,
                        instance: inst,
                        what: What::Rim(rim.clone()),
                        layer,
                        t0,
                        t1,
                        own_xf: true,
                        fixed,
                        count: count_for(len * h, per_area),
                    });
                }
            }
        }
        let mut offsets = Vec::with_capacity(sources.len() + 1);
        let mut acc = 0u64;
        for s in &sources {
            offsets.push(acc);
            acc += s.count;
        }
        offsets.push(acc);
        SurfaceSampler { geom, sources, offsets, seed, layers: if moving_any { 1 + bins } else { 1 } }
    }

    pub fn total(&self) -> u64 {
        *self.offsets.last().unwrap_or(&0)
    }

    /// The time range of a layer: (open, open) for layer 0, the bin for the others.
    pub fn bins(&self) -> u32 {
        self.layers.saturating_sub(1)
    }

    /// The source of sample `i` and the sample's index within it.
    fn source(&self, i: u64) -> (&Source, u64) {
        let src_idx = self.offsets.partition_point(|&o| o <= i) - 1;
        (&self.sources[src_idx], i - self.offsets[src_idx])
    }

    /// Sample `i`'s random number `k` (1, 2: position; 3: time).
    fn random(&self, i: u64, k: u64) -> f32 {
        let key = mix64(self.seed ^ mix64(i.wrapping_mul(0x9e3779b97f4a7c15)));
        to_unit((mix64(key ^ k) >> 16) as u32)
    }

    /// The scene time at which sample `i` is taken (a moving shape's samples spread over their bin).
    pub fn time(&self, i: u64) -> f32 {
        let (src, _) = self.source(i);
        src.t0 + (src.t1 - src.t0) * self.random(i, 3)
    }

    /// World velocity (scene units per scene time) of sample `i`'s point `p` (as [`Self::sample`] gave it),
    /// carried by its shape's and instance's animated transforms at the sample's time: central differences
    /// over 1/1000 of the shutter. Zero for a static shape.
    pub fn velocity(&self, i: u64, p: Vec3d) -> Vec3d {
        let (src, _) = self.source(i);
        if src.fixed.is_some() || !(src.t1 > src.t0) {
            return [0.0; 3];
        }
        let time = self.time(i);
        let place = |t: f32| -> Transform {
            let i = if src.instance == NO_INSTANCE {
                Transform::IDENTITY
            } else {
                self.geom.instances()[src.instance as usize].1.eval(t)
            };
            i.compose(&self.geom.shape(src.shape).to_world.eval(t))
        };
        let (open, close) = self.geom.shutter();
        let h = 1e-3 * (close - open);
        let (ta, tb) = ((time - h).max(open), (time + h).min(close));
        if !(tb > ta) {
            return [0.0; 3];
        }
        let apply = |m: &[[f64; 4]; 4], p: Vec3d| -> Vec3d {
            [0, 1, 2].map(|r| m[r][0] * p[0] + m[r][1] * p[1] + m[r][2] * p[2] + m[r][3])
        };
        let local = apply(&place(time).inv, p);
        let (a, b) = (apply(&place(ta).m, local), apply(&place(tb).m, local));
        let dt = (tb - ta) as f64;
        [0, 1, 2].map(|k| (b[k] - a[k]) / dt)
    }

    /// Sample `i` of the global sequence (`i < total()`).
    pub fn sample(&self, i: u64) -> SurfacePoint {
        let (src, j) = self.source(i);
        let r = |k: u64| self.random(i, k);
        let ux = ((j as f64 + r(1) as f64) / src.count as f64).min(1.0 - 1e-7) as f32;
        let uy = r(2);
        let time = src.t0 + (src.t1 - src.t0) * r(3);
        let xf = || -> Transform {
            if let Some(f) = &src.fixed {
                return *f;
            }
            let i = if src.instance == NO_INSTANCE {
                Transform::IDENTITY
            } else {
                self.geom.instances()[src.instance as usize].1.eval(time)
            };
            if src.own_xf { i.compose(&self.geom.shape(src.shape).to_world.eval(time)) } else { i }
        };
        let (p, n) = match &src.what {
            What::Mesh(cdf) => {
                let ShapeKind::Mesh(m) = &self.geom.shape(src.shape).kind else { unreachable!("mesh source of a mesh") };
                let total = cdf.last().copied().unwrap_or(0.0);
                let target = ux * total;
                let t = cdf.partition_point(|&c| c <= target).min(cdf.len() - 1);
                let lo = if t == 0 { 0.0 } else { cdf[t - 1] };
                let w = cdf[t] - lo;
                let u = if w > 0.0 { ((target - lo) / w).clamp(0.0, 1.0 - f32::EPSILON) } else { 0.5 };
                let b = crate::math::warp::square_to_uniform_triangle(vec2(u, uy));
                let [p0, p1, p2] = m.vertices(t);
                let p = p0 * (1.0 - b.x - b.y) + p1 * b.x + p2 * b.y;
                let n = (p1 - p0).cross(p2 - p0);
                let x = xf();
                (v3(x.point(p)), unit(v3(x.normal(n))))
            }
            What::Analytic => {
                let ps = self.geom.sample_position(src.shape, time, vec2(ux, uy));
                let x = xf();
                (v3(x.point(ps.p)), unit(v3(x.normal(ps.n))))
            }
            What::Rim(rim) => {
                let total = rim.cdf.last().copied().unwrap_or(0.0);
                let target = ux * total;
                let t = rim.cdf.partition_point(|&c| c <= target).min(rim.cdf.len() - 1);
                let lo = if t == 0 { 0.0 } else { rim.cdf[t - 1] };
                let w = rim.cdf[t] - lo;
                let u = if w > 0.0 { ((target - lo) / w).clamp(0.0, 1.0) } else { 0.5 };
                let [a, b] = rim.segs[t];
                let x = xf();
                let p = x.point(a.lerp(b, u));
                let (n, face) = (unit(v3(x.vector(b - a))), unit(v3(x.normal(rim.faces[t]))));
                return SurfacePoint { p: v3(p), n, face, layer: src.layer, rim: true };
            }
        };
        SurfacePoint { p, n, face: n, layer: src.layer, rim: false }
    }
}
