//! Per-vertex mesh curvature against analytic shape operators: tessellated spheres, ellipsoids
//! (a sphere under a non-uniform scale), a cylinder, a saddle, a plane, and the Stanford bunny.
use super::*;
use crate::math::vec3;
use crate::shapes::test_util::{octahedron_sphere, shared_file};
use std::f64::consts::PI;

type K2 = [[f64; 2]; 2];

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f64) / (1u64 << 24) as f64
    }
}

fn desc(m: Mesh, t: Transform) -> ShapeDesc {
    ShapeDesc { kind: ShapeKind::Mesh(Arc::new(m)), to_world: AnimatedTransform::fixed(t), flip_normals: false, face_normals: false }
}

fn build(shapes: Vec<ShapeDesc>) -> Geometry {
    Geometry::build(shapes, vec![], vec![], (0.0, 1.0))
}

/// Latitude-longitude sphere of radius r about the origin, with exact normals p / r.
fn uv_sphere(r: f32, rings: u32, segments: u32) -> Mesh {
    let mut pos = vec![vec3(0.0, 0.0, r)];
    for i in 1..rings {
        let th = PI * i as f64 / rings as f64;
        for j in 0..segments {
            let ph = 2.0 * PI * j as f64 / segments as f64;
            let d = vec3((th.sin() * ph.cos()) as f32, (th.sin() * ph.sin()) as f32, th.cos() as f32);
            pos.push(d * r);
        }
    }
    pos.push(vec3(0.0, 0.0, -r));
    let last = pos.len() as u32 - 1;
    let at = |i: u32, j: u32| 1 + (i - 1) * segments + j % segments;
    let mut tris = Vec::new();
    for j in 0..segments {
        tris.push([0, at(1, j), at(1, j + 1)]);
        tris.push([at(rings - 1, j + 1), at(rings - 1, j), last]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            tris.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            tris.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    let normals = pos.iter().map(|p| p.normalize()).collect();
    Mesh { positions: pos, normals, indices: tris, ..Default::default() }
}

/// Open cylinder of radius r along z over [-h, h], exact radial normals.
fn cylinder(r: f32, h: f32, around: u32, along: u32) -> Mesh {
    let mut pos = Vec::new();
    let mut normals = Vec::new();
    for i in 0..=along {
        let z = -h + 2.0 * h * i as f32 / along as f32;
        for j in 0..around {
            let ph = 2.0 * PI * j as f64 / around as f64;
            let n = vec3(ph.cos() as f32, ph.sin() as f32, 0.0);
            pos.push(n * r + vec3(0.0, 0.0, z));
            normals.push(n);
        }
    }
    let at = |i: u32, j: u32| i * around + j % around;
    let mut tris = Vec::new();
    for i in 0..along {
        for j in 0..around {
            tris.push([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
            tris.push([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    Mesh { positions: pos, normals, indices: tris, ..Default::default() }
}

/// The graph z = f(x, y) over [-a, a]² on an n × n grid, normals (−f_x, −f_y, 1) normalised.
fn graph(a: f32, n: u32, f: impl Fn(f32, f32) -> f32, grad: impl Fn(f32, f32) -> (f32, f32)) -> Mesh {
    let mut pos = Vec::new();
    let mut normals = Vec::new();
    for i in 0..=n {
        for j in 0..=n {
            let (x, y) = (-a + 2.0 * a * j as f32 / n as f32, -a + 2.0 * a * i as f32 / n as f32);
            pos.push(vec3(x, y, f(x, y)));
            let (fx, fy) = grad(x, y);
            normals.push(vec3(-fx, -fy, 1.0).normalize());
        }
    }
    let at = |i: u32, j: u32| i * (n + 1) + j;
    let mut tris = Vec::new();
    for i in 0..n {
        for j in 0..n {
            tris.push([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
            tris.push([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    Mesh { positions: pos, normals, indices: tris, ..Default::default() }
}

/// The tensor `[s t]ᵀ K3 [s t]` of a world-space 3×3 tangent map in the interaction's frame.
fn in_frame(si: &SurfaceInteraction, k3: impl Fn(Vec3) -> [f64; 3]) -> K2 {
    let (s, t) = (si.sh_frame.s, si.sh_frame.t);
    let c = |a: Vec3, b: [f64; 3]| a.x as f64 * b[0] + a.y as f64 * b[1] + a.z as f64 * b[2];
    let (ks, kt) = (k3(s), k3(t));
    [[c(s, ks), c(s, kt)], [c(t, ks), c(t, kt)]]
}

/// Frobenius norm of a − b.
fn diff(a: &K2, b: &K2) -> f64 {
    (0..2).flat_map(|i| (0..2).map(move |j| (i, j))).map(|(i, j)| (a[i][j] - b[i][j]).powi(2)).sum::<f64>().sqrt()
}

fn hit(g: &Geometry, o: Vec3, d: Vec3, time: f32) -> Option<SurfaceInteraction> {
    let mut r = Ray::new(o, d.normalize(), 0.0);
    r.time = time;
    let h = g.intersect(&r)?;
    Some(g.interaction(&r, &h))
}

/// Largest error, relative to `scale`, between the estimate and `exact` over hits from random
/// directions toward `center` from distance `dist`.
fn max_error(g: &Geometry, center: Vec3, dist: f32, scale: f64, exact: impl Fn(&SurfaceInteraction) -> K2) -> f64 {
    let mut rng = Rng(11);
    let mut worst = 0.0f64;
    let mut n = 0;
    for _ in 0..400 {
        let d = crate::math::warp::square_to_uniform_sphere(vec2(rng.f() as f32, rng.f() as f32));
        let jitter = vec3(rng.f() as f32 - 0.5, rng.f() as f32 - 0.5, rng.f() as f32 - 0.5) * (0.2 * dist);
        let Some(si) = hit(g, center + d * dist, -d * dist + jitter, 0.0) else { continue };
        let k = g.curvature_tensor(&si);
        assert!(k.iter().flatten().all(|x| x.is_finite()));
        worst = worst.max(diff(&k, &exact(&si)) / scale);
        n += 1;
    }
    assert!(n > 200, "{n} hits");
    worst
}

/// The ellipsoid pᵀDp = 1 (D = diag(1/a²)), outward normals: n = Dp/|Dp|, and
/// dn = (I − n nᵀ) D δp / |Dp|, so K = [s t]ᵀ D [s t] / |Dp| at the point projected onto it.
fn ellipsoid_exact(axes: [f64; 3], si: &SurfaceInteraction) -> K2 {
    let d = axes.map(|a| 1.0 / (a * a));
    let p = [si.p.x as f64, si.p.y as f64, si.p.z as f64];
    let q = (0..3).map(|i| d[i] * p[i] * p[i]).sum::<f64>().sqrt();
    let p = p.map(|x| x / q);
    let dp_len = (0..3).map(|i| (d[i] * p[i]).powi(2)).sum::<f64>().sqrt();
    in_frame(si, |x| [d[0] * x.x as f64 / dp_len, d[1] * x.y as f64 / dp_len, d[2] * x.z as f64 / dp_len])
}

#[test]
fn mesh_sphere_curvature_is_one_over_radius() {
    // Exact vertex normals: the normal differences along every edge are the edge over r, so the
    // per-face fit is exact and every estimate is I/r up to rounding, at any resolution.
    for r in [0.25f32, 1.0, 7.0] {
        for (rings, seg) in [(6, 12), (16, 32), (48, 96)] {
            let g = build(vec![desc(uv_sphere(r, rings, seg), Transform::translate([1.0, -2.0, 0.5]))]);
            let c = vec3(1.0, -2.0, 0.5);
            let inv = 1.0 / r as f64;
            let e = max_error(&g, c, 3.0 * r, inv, |_| [[inv, 0.0], [0.0, inv]]);
            assert!(e < 2e-4, "r {r}, {rings}x{seg}: relative error {e}");
        }
    }
    // Normals recomputed from the mesh (angle-weighted face normals): the error shrinks with the
    // resolution (first order). On a regular latitude-longitude mesh; on an octahedral subdivision
    // the worst case stays near 7% at the valence-4 vertices, where angle-weighted normals are off
    // by O(h), a known limit of normal-based estimates, so it is not used here.
    let mut last = f64::INFINITY;
    for rings in [16, 32, 64, 128] {
        let m = crate::shapes::smooth_normals(&uv_sphere(1.0, rings, 2 * rings), 180.0);
        let g = build(vec![desc(m, Transform::scale([2.0, 2.0, 2.0]).unwrap())]);
        let e = max_error(&g, Vec3::ZERO, 6.0, 0.5, |_| [[0.5, 0.0], [0.0, 0.5]]);
        eprintln!("uv sphere, {rings} rings, recomputed normals: max relative error {e:.4}");
        assert!(e < 0.7 * last, "{rings} rings: {e} after {last}");
        last = e;
    }
    assert!(last < 0.01, "{last}");
}

#[test]
fn mesh_curvature_follows_flip_normals_and_transforms() {
    // Flipped normals: −I/r.
    let flipped = ShapeDesc { flip_normals: true, ..desc(uv_sphere(2.0, 16, 32), Transform::IDENTITY) };
    let g = build(vec![flipped]);
    let e = max_error(&g, Vec3::ZERO, 6.0, 0.5, |_| [[-0.5, 0.0], [0.0, -0.5]]);
    assert!(e < 2e-4, "{e}");

    // A unit sphere under a non-uniform scale (and a rotation) is an ellipsoid: baked into world
    // space (fixed transform), as an instance, and with an animated transform (evaluated at t=0).
    let axes = [1.0, 2.0, 0.5];
    let rot = Transform::rotate([1.0, 1.0, 0.0], 30.0).unwrap();
    let place = Transform::scale(axes).unwrap();
    // The oracle is in the ellipsoid's own axes: rotate the world back.
    let exact = |si: &SurfaceInteraction| {
        let inv = rot.inverse();
        let mut local = *si;
        local.p = inv.point(si.p);
        local.sh_frame.s = inv.vector(si.sh_frame.s);
        local.sh_frame.t = inv.vector(si.sh_frame.t);
        ellipsoid_exact(axes, &local)
    };
    let to_world = rot.compose(&place);
    let mesh = || octahedron_sphere(6);
    let baked = build(vec![desc(mesh(), to_world)]);
    let grouped = Geometry::build(
        vec![desc(mesh(), Transform::IDENTITY)],
        vec![vec![0]],
        vec![(0, AnimatedTransform::fixed(to_world))],
        (0.0, 1.0),
    );
    let moved = Transform::translate([0.0, 0.0, 0.01]).compose(&to_world);
    let animated = ShapeDesc { to_world: AnimatedTransform::new(vec![(0.0, to_world), (1.0, moved)]), ..desc(mesh(), Transform::IDENTITY) };
    let animated = build(vec![animated]);
    assert!(animated.info[0].placement == Placement::Animated && grouped.info[0].placement == Placement::Grouped);
    for (name, g) in [("baked", &baked), ("instance", &grouped), ("animated", &animated)] {
        // Curvatures range over [0.125, 8]: relative to the largest.
        let e = max_error(g, Vec3::ZERO, 6.0, 8.0, exact);
        eprintln!("ellipsoid {name}: max error / 8 = {e:.5}");
        assert!(e < 0.01, "{name}: {e}");
    }
    // At the pole (0, 0, 0.5) before the rotation: principal curvatures c/a² = 0.5 along x and
    // c/b² = 0.125 along y.
    let si = hit(&baked, rot.point(vec3(0.0, 0.0, 5.0)), rot.vector(-Vec3::Z), 0.0).unwrap();
    let k = baked.curvature_tensor(&si);
    let along = |d: Vec3| {
        let d = rot.vector(d);
        let (a, b) = (d.dot(si.sh_frame.s) as f64, d.dot(si.sh_frame.t) as f64);
        a * (k[0][0] * a + k[0][1] * b) + b * (k[1][0] * a + k[1][1] * b)
    };
    assert!((along(Vec3::X) - 0.5).abs() < 0.01 && (along(Vec3::Y) - 0.125).abs() < 0.01, "{k:?}");
}

#[test]
fn mesh_cylinder_curvature() {
    for (r, around) in [(0.5f32, 12), (3.0, 64)] {
        let g = build(vec![desc(cylinder(r, 4.0 * r, around, 8), Transform::IDENTITY)]);
        let mut rng = Rng(5);
        for _ in 0..200 {
            let ph = 2.0 * PI * rng.f();
            let z = (rng.f() as f32 - 0.5) * 6.0 * r;
            let o = vec3(ph.cos() as f32, ph.sin() as f32, 0.0) * (3.0 * r) + vec3(0.0, 0.0, z);
            let Some(si) = hit(&g, o, vec3(0.0, 0.0, z) - o + vec3(0.0, 0.0, 0.3 * r), 0.0) else { continue };
            let k = g.curvature_tensor(&si);
            // 1/r around the axis, 0 along it: K3 = (I − z zᵀ − n nᵀ)/r with n radial.
            let n = vec3(si.p.x, si.p.y, 0.0).normalize();
            let around = Vec3::Z.cross(n);
            let exact = in_frame(&si, |x| {
                let a = x.dot(around) as f64 / r as f64;
                [a * around.x as f64, a * around.y as f64, a * around.z as f64]
            });
            assert!(diff(&k, &exact) * (r as f64) < 2e-4, "r {r}: {k:?} vs {exact:?}");
        }
    }
}

#[test]
fn mesh_saddle_curvature() {
    // z = (x² − y²)/2 with normals (−x, y, 1)/w: K = −[s t]ᵀ [H (δx, δy); 0] / w, H = diag(1, −1),
    // so at the origin the principal curvatures are −1 along x and +1 along y.
    let exact = |si: &SurfaceInteraction| {
        let (x, y) = (si.p.x as f64, si.p.y as f64);
        let w = (1.0 + x * x + y * y).sqrt();
        in_frame(si, |d| [-(d.x as f64) / w, d.y as f64 / w, 0.0])
    };
    let mut last = f64::INFINITY;
    for n in [8, 16, 32, 64] {
        let m = graph(1.0, n, |x, y| 0.5 * (x * x - y * y), |x, y| (x, -y));
        let g = build(vec![desc(m, Transform::IDENTITY)]);
        let mut worst = 0.0f64;
        let mut rng = Rng(9);
        for _ in 0..200 {
            let (x, y) = (rng.f() as f32 - 0.5, rng.f() as f32 - 0.5);
            let si = hit(&g, vec3(x, y, 3.0), -Vec3::Z, 0.0).unwrap();
            let k = g.curvature_tensor(&si);
            worst = worst.max(diff(&k, &exact(&si)));
        }
        eprintln!("saddle {n}x{n}: max error {worst:.5}");
        assert!(worst < 0.8 * last, "{n}: {worst} after {last}");
        last = worst;
        if n == 64 {
            assert!(worst < 0.01, "{worst}");
            // Near the origin: eigenvalues ±1 with the −1 direction along x.
            let si = hit(&g, vec3(0.003, -0.002, 3.0), -Vec3::Z, 0.0).unwrap();
            let k = g.curvature_tensor(&si);
            let (tr, det) = (k[0][0] + k[1][1], k[0][0] * k[1][1] - k[0][1] * k[1][0]);
            let disc = (0.25 * tr * tr - det).sqrt();
            let (lo, hi) = (0.5 * tr - disc, 0.5 * tr + disc);
            assert!((lo + 1.0).abs() < 0.01 && (hi - 1.0).abs() < 0.01, "{lo} {hi}");
            // Eigenvector of lo in (s, t), then in world.
            let ev = if k[0][1].abs() > 1e-9 { (k[0][1], lo - k[0][0]) } else if k[0][0] < k[1][1] { (1.0, 0.0) } else { (0.0, 1.0) };
            let w = (si.sh_frame.s * ev.0 as f32 + si.sh_frame.t * ev.1 as f32).normalize();
            assert!(w.x.abs() > 0.999, "−1 direction {w:?}");
        }
    }
}

#[test]
fn mesh_plane_has_no_curvature() {
    let m = graph(1.0, 10, |_, _| 0.0, |_, _| (0.0, 0.0));
    let t = Transform::rotate([0.3, 1.0, 0.2], 40.0).unwrap().compose(&Transform::scale([3.0, 0.5, 1.0]).unwrap());
    for (g, o, d) in [
        (build(vec![desc(m.clone(), Transform::IDENTITY)]), vec3(0.2, 0.3, 2.0), -Vec3::Z),
        (build(vec![desc(m, t)]), t.point(vec3(0.2, 0.3, 2.0)), t.vector(-Vec3::Z)),
    ] {
        let si = hit(&g, o, d, 0.0).unwrap();
        let k = g.curvature_tensor(&si);
        assert!(k.iter().flatten().all(|x| x.abs() < 1e-5), "{k:?}");
    }
}

#[test]
fn flat_shaded_meshes_have_no_curvature_and_estimates_are_lazy() {
    let m = uv_sphere(1.0, 8, 16);
    let bare = Mesh { normals: Vec::new(), ..m.clone() };
    let shapes = vec![
        ShapeDesc { face_normals: true, ..desc(m.clone(), Transform::translate([0.0, 0.0, 0.0])) },
        desc(bare, Transform::translate([5.0, 0.0, 0.0])),
        desc(m, Transform::translate([10.0, 0.0, 0.0])),
    ];
    let g = build(shapes);
    let at = |x: f32| hit(&g, vec3(x + 0.1, 0.2, 5.0), -Vec3::Z, 0.0).unwrap();
    for x in [0.0, 5.0] {
        assert_eq!(g.curvature_tensor(&at(x)), [[0.0; 2]; 2]);
    }
    let si = at(10.0);
    assert!(g.info.iter().all(|i| i.curvature.get().is_none()), "interactions alone estimate nothing");
    let k = g.curvature_tensor(&si);
    assert!((k[0][0] - 1.0).abs() < 1e-3 && (k[1][1] - 1.0).abs() < 1e-3, "{k:?}");
    assert!(g.info[2].curvature.get().is_some() && g.info[0].curvature.get().is_none());
}

#[test]
fn bunny_curvature_is_finite_and_symmetric() {
    let Some(p) = shared_file("scenes/mitsuba-data/common/meshes/bunny.ply") else { return };
    let m = crate::shapes::ply::read(&p, false).unwrap();
    // The file has no normals: smooth ones as a renderer would compute them.
    let m = crate::shapes::smooth_normals(&m, 180.0);
    let tensors = curvature::vertex_tensors(&m);
    assert_eq!(tensors.len(), m.positions.len());
    assert!(tensors.iter().flatten().all(|x| x.is_finite()));
    let size = m.bbox().extent().length() as f64;
    let g = build(vec![desc(m.clone(), Transform::IDENTITY)]);
    let b = g.bbox();
    let mut rng = Rng(3);
    let mut hits = 0;
    let mut mean_abs = 0.0;
    for _ in 0..2000 {
        let d = crate::math::warp::square_to_uniform_sphere(vec2(rng.f() as f32, rng.f() as f32));
        let target = b.min + b.extent().mul_elem(vec3(rng.f() as f32, rng.f() as f32, rng.f() as f32));
        let Some(si) = hit(&g, target + d * b.extent().length(), -d, 0.0) else { continue };
        let k = g.curvature_tensor(&si);
        assert!(k.iter().flatten().all(|x| x.is_finite()), "{k:?}");
        // The interpolated 3×3 tensor itself: symmetric and tangent to the shading normal.
        let k3 = curvature::interpolate(&m, &tensors, si.prim as usize, si.bary.x, si.bary.y, si.sh_frame.n);
        let scale = k3.iter().flatten().map(|x| x.abs()).fold(1e-9, f64::max);
        for i in 0..3 {
            for j in 0..3 {
                assert!((k3[i][j] - k3[j][i]).abs() < 1e-6 * scale, "{k3:?}");
            }
        }
        let kn = curvature::apply(&k3, si.sh_frame.n);
        assert!((kn.length() as f64) < 1e-4 * scale, "K n = {kn:?}");
        // The frame tensor is K3 restricted to the tangent plane.
        let exact = in_frame(&si, |x| {
            let y = curvature::apply(&k3, x);
            [y.x as f64, y.y as f64, y.z as f64]
        });
        assert!(diff(&k, &exact) < 1e-3 * scale, "{k:?} vs {exact:?}");
        mean_abs += (k[0][0].abs() + k[1][1].abs()) * size;
        hits += 1;
    }
    assert!(hits > 1000);
    eprintln!("bunny: mean |κ| × diagonal = {:.2} over {hits} hits", mean_abs / hits as f64);
}
