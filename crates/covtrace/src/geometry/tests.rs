use super::*;
use crate::math::{vec3, warp};
use crate::shapes::test_util::{octahedron_sphere, shared_file};
use std::f32::consts::PI;

thread_local! {
    /// Makes this thread's traversals take the baseline (SSE) path even on AVX2 machines.
    pub static FORCE_BASELINE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    /// Makes this thread's top-level BVH builds keep session 9's layout: every leaf in eight-wide
    /// packets (no `Packet4`), no subtrees flattened into leaves.
    pub static REFERENCE_LAYOUT: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
    fn v2(&mut self) -> Vec2 {
        vec2(self.f(), self.f())
    }
}

fn fixed(t: Transform) -> AnimatedTransform {
    AnimatedTransform::fixed(t)
}

fn desc(kind: ShapeKind, t: Transform) -> ShapeDesc {
    ShapeDesc { kind, to_world: fixed(t), flip_normals: false, face_normals: false }
}

fn mesh_desc(m: Mesh) -> ShapeDesc {
    desc(ShapeKind::Mesh(Arc::new(m)), Transform::IDENTITY)
}

fn bunny() -> Option<Mesh> {
    let p = shared_file("scenes/mitsuba-data/common/meshes/bunny.ply")?;
    Some(crate::shapes::ply::read(&p, false).unwrap())
}

/// Closest hit over all triangles, without any acceleration structure.
fn brute_force(m: &Mesh, ray: &Ray) -> Option<(f32, u32)> {
    let r = RayPrep::from_ray(ray);
    let mut best: Option<(f32, u32)> = None;
    for i in 0..m.indices.len() {
        let [a, b, c] = m.vertices(i).map(|v| v.to_array());
        let tmax = best.map_or(ray.t_max, |b| b.0);
        if let Some((t, _, _)) = triangle::intersect(&a, &b, &c, &r, tmax) {
            best = Some((t, i as u32));
        }
    }
    best
}

fn random_ray_at(rng: &mut Rng, b: &Bbox3) -> Ray {
    let c = b.center();
    let r = b.extent().length();
    let o = c + warp::square_to_uniform_sphere(rng.v2()) * r;
    let target = b.min + b.extent().mul_elem(vec3(rng.f(), rng.f(), rng.f()));
    Ray::new(o, (target - o).normalize(), 0.0)
}

#[test]
fn bunny_bvh_matches_brute_force_and_any_hit_agrees() {
    bunny_vs_brute_force();
}

#[test]
fn baseline_traversal_matches_brute_force_too() {
    FORCE_BASELINE.with(|f| f.set(true));
    bunny_vs_brute_force();
}

fn bunny_vs_brute_force() {
    let Some(m) = bunny() else { return };
    let m2 = m.clone();
    let g = Geometry::build(vec![mesh_desc(m)], vec![], vec![], (0.0, 1.0));
    assert_eq!(g.stats().triangles, 69451);
    let mut rng = Rng(7);
    let b = g.bbox();
    let (mut hits, mut n) = (0, 0);
    while n < 400 {
        let mut ray = random_ray_at(&mut rng, &b);
        // Also short rays that stop inside the model.
        if n % 3 == 0 {
            ray.t_max = b.extent().length() * rng.f();
        }
        let got = g.intersect(&ray);
        let want = brute_force(&m2, &ray);
        match (got, want) {
            (None, None) => {}
            (Some(h), Some((t, prim))) => {
                assert_eq!(h.t, t, "same closest distance");
                if h.prim != prim {
                    // Only acceptable for coincident distances (shared edge/vertex).
                    let r = RayPrep::from_ray(&ray);
                    let [a, b, c] = m2.vertices(h.prim as usize).map(|v| v.to_array());
                    assert_eq!(triangle::intersect(&a, &b, &c, &r, f32::INFINITY).map(|x| x.0), Some(t));
                }
                hits += 1;
                assert!(g.occluded(&ray), "any-hit agrees with closest hit");
                let mut short = ray;
                short.t_max = t * 0.999;
                assert!(!g.occluded(&short), "nothing before the closest hit");
            }
            (a, b) => panic!("BVH {:?} vs brute force {:?} for {:?}", a, b, ray),
        }
        if got.is_none() {
            assert!(!g.occluded(&ray));
        }
        n += 1;
    }
    assert!(hits > 100, "the test aims at the model: {hits} hits");
}

#[test]
fn closed_mesh_is_watertight_at_vertices_and_edges() {
    let m = octahedron_sphere(4);
    let shift = vec3(0.3, -0.2, 0.1);
    let g = Geometry::build(vec![desc(ShapeKind::Mesh(Arc::new(m.clone())), Transform::translate([0.3, -0.2, 0.1]))], vec![], vec![], (0.0, 1.0));
    let mut rng = Rng(3);
    let mut count = 0;
    for (i, t) in m.indices.iter().enumerate() {
        let [a, b, c] = m.vertices(i).map(|p| p + shift);
        // Aim exactly at a vertex and at edge midpoints, from inside and from several origins.
        for target in [a, (a + b) * 0.5, (b + c) * 0.5, (c + a) * 0.5] {
            for o in [shift + vec3(rng.f(), rng.f(), rng.f()) * 0.5 - Vec3::splat(0.25), shift] {
                let ray = Ray::new(o, (target - o).normalize(), 0.0);
                assert!(g.intersect(&ray).is_some(), "ray from inside escaped through {:?} (tri {i} {:?})", target, t);
                count += 1;
            }
        }
    }
    assert!(count > 10000);
}

fn moving_sphere_geometry() -> Geometry {
    let keys = vec![(0.0, Transform::IDENTITY), (1.0, Transform::translate([10.0, 0.0, 0.0]))];
    let s = ShapeDesc {
        kind: ShapeKind::Sphere { center: Vec3::ZERO, radius: 1.0 },
        to_world: AnimatedTransform::new(keys),
        flip_normals: false,
        face_normals: false,
    };
    Geometry::build(vec![s], vec![], vec![], (0.0, 1.0))
}

#[test]
fn moving_sphere_hit_and_miss_by_time() {
    let g = moving_sphere_geometry();
    let down = |x: f32, time: f32| Ray::new(vec3(x, 0.0, 5.0), -Vec3::Z, time);
    assert!(g.intersect(&down(5.0, 0.5)).is_some(), "center passes x = 5 at t = 0.5");
    assert!(g.intersect(&down(5.0, 0.0)).is_none());
    assert!(g.intersect(&down(5.0, 1.0)).is_none());
    assert!(g.occluded(&down(10.0, 1.0)) && !g.occluded(&down(10.0, 0.7)));
    let r = down(5.5, 0.5);
    let h = g.intersect(&r).unwrap();
    let si = g.interaction(&r, &h);
    // Sphere center at (5,0,0): hit point z = sqrt(1 - 0.25).
    assert!((si.p - vec3(5.5, 0.0, 0.75f32.sqrt())).length() < 1e-5, "{:?}", si.p);
    assert!((si.ng - (si.p - vec3(5.0, 0.0, 0.0))).length() < 1e-5);
    assert!((g.surface_area(0, 0.3) - 4.0 * PI).abs() < 1e-4);
    let ps = g.sample_position(0, 0.25, vec2(0.3, 0.6));
    assert!(((ps.p - vec3(2.5, 0.0, 0.0)).length() - 1.0).abs() < 1e-5, "sample on the sphere at its time");
}

#[test]
fn instances_of_a_group_are_hit_with_their_transforms() {
    // Group: a triangle mesh cube and a sphere next to it; shape 2 is an ordinary world shape.
    let cube = crate::shapes::cube::mesh();
    let shapes = vec![
        mesh_desc(cube),
        desc(ShapeKind::Sphere { center: vec3(3.0, 0.0, 0.0), radius: 0.5 }, Transform::IDENTITY),
        desc(ShapeKind::Rectangle, Transform::translate([0.0, 0.0, -10.0])),
    ];
    let inst = vec![
        (0, fixed(Transform::translate([0.0, 20.0, 0.0]))),
        (0, fixed(Transform::translate([0.0, -20.0, 0.0]).compose(&Transform::scale([2.0, 2.0, 2.0]).unwrap()))),
    ];
    let g = Geometry::build(shapes, vec![vec![0, 1]], inst, (0.0, 1.0));
    let down = |x: f32, y: f32| Ray::new(vec3(x, y, 50.0), -Vec3::Z, 0.0);
    // The group itself at the origin is not visible: the ray reaches the rectangle.
    let h = g.intersect(&down(0.0, 0.0)).unwrap();
    assert_eq!((h.shape, h.instance), (2, NO_INSTANCE));
    let h = g.intersect(&down(0.0, 20.0)).unwrap();
    assert_eq!((h.shape, h.instance), (0, 0));
    assert!((h.t - 49.0).abs() < 1e-4);
    let r = down(0.5, -20.5);
    let h = g.intersect(&r).unwrap();
    assert_eq!((h.shape, h.instance), (0, 1));
    assert!((h.t - 48.0).abs() < 1e-4, "scaled cube top at z = 2");
    let si = g.interaction(&r, &h);
    assert!((si.p - r.at(h.t)).length() < 1e-4 && (si.ng - Vec3::Z).length() < 1e-5);
    let r = down(6.0, -20.0);
    let h = g.intersect(&r).unwrap();
    assert_eq!((h.shape, h.instance), (1, 1), "sphere scaled to radius 1 at x = 6");
    assert!((h.t - 49.0).abs() < 1e-4);
    let si = g.interaction(&r, &h);
    assert!((si.ng - Vec3::Z).length() < 1e-4);
    assert!(g.occluded(&down(3.0, 20.0)) && !g.occluded(&down(3.0, 21.0)));
}

#[test]
fn moving_instance_is_hit_where_it_is_at_the_ray_time() {
    let keys = vec![(0.0, Transform::IDENTITY), (1.0, Transform::translate([0.0, 0.0, -4.0]))];
    let shapes = vec![mesh_desc(crate::shapes::cube::mesh())];
    let g = Geometry::build(shapes, vec![vec![0]], vec![(0, AnimatedTransform::new(keys))], (0.0, 1.0));
    for (time, top) in [(0.0f32, 1.0f32), (0.5, -1.0), (1.0, -3.0)] {
        let r = Ray::new(vec3(0.2, 0.3, 10.0), -Vec3::Z, time);
        let h = g.intersect(&r).expect("the moving cube is always below the ray");
        assert_eq!(h.instance, 0);
        assert!((h.t - (10.0 - top)).abs() < 1e-4, "time {time}: t {}", h.t);
        let si = g.interaction(&r, &h);
        assert!((si.p.z - top).abs() < 1e-4 && (si.ng - Vec3::Z).length() < 1e-5);
    }
    // Segments ending above the cube at its time miss, though the swept bounds are crossed.
    assert!(!g.occluded(&Ray::segment(vec3(0.2, 0.3, 10.0), -Vec3::Z, 8.5, 0.0)), "top at z = 1 is 9 away");
    assert!(!g.occluded(&Ray::segment(vec3(0.2, 0.3, 10.0), -Vec3::Z, 8.5, 1.0)));
    assert!(g.occluded(&Ray::segment(vec3(0.2, 0.3, 10.0), -Vec3::Z, 9.5, 0.0)));
}

/// Every analytic kind and a transformed mesh: closed-form areas, samples on the surface and
/// reachable by rays, uniformity, and dp_du/dp_dv against finite differences.
#[test]
fn area_sampling_and_surface_derivatives() {
    let rot = Transform::rotate([0.3, 1.0, 0.2], 40.0).unwrap();
    // Shapes 10 apart so that rays toward one never meet another.
    let at = |i: f64| Transform::translate([1.0 + 10.0 * i, 2.0, -1.0]).compose(&rot);
    let cube = crate::shapes::cube::mesh();
    let shapes = vec![
        desc(ShapeKind::Sphere { center: vec3(0.5, 0.0, 0.0), radius: 0.7 }, at(0.0)),
        desc(ShapeKind::Disk, at(1.0).compose(&Transform::scale([2.0, 2.0, 1.0]).unwrap())),
        desc(ShapeKind::Rectangle, at(2.0).compose(&Transform::scale([3.0, 0.5, 1.0]).unwrap())),
        desc(ShapeKind::Cylinder { p0: vec3(0.0, 0.0, 0.0), p1: vec3(0.0, 1.0, 2.0), radius: 0.4 }, at(3.0)),
        desc(ShapeKind::Mesh(Arc::new(cube)), at(4.0).compose(&Transform::scale([0.5, 0.5, 0.5]).unwrap())),
    ];
    let expect = [4.0 * PI * 0.49, PI * 4.0, 4.0 * 3.0 * 0.5, 2.0 * PI * 0.4 * 5.0f32.sqrt(), 6.0];
    let g = Geometry::build(shapes, vec![], vec![], (0.0, 1.0));
    let mut rng = Rng(11);
    for (s, want) in expect.iter().enumerate() {
        let s = s as u32;
        let area = g.surface_area(s, 0.0);
        assert!((area - want).abs() < 1e-4 * want, "shape {s}: area {area} vs {want}");
        // Uniformity: the fraction of samples on the +s side of a plane through the bounding
        // box center vs the fraction of the area there, estimated by a fine stratified grid
        // (independent of the random stream).
        let grid = 300;
        let gp = |i: usize, j: usize| vec2((i as f32 + 0.5) / grid as f32, (j as f32 + 0.5) / grid as f32);
        let mut c = Vec3::ZERO;
        for i in 0..grid {
            for j in 0..grid {
                c += g.sample_position(s, 0.0, gp(i, j)).p / (grid * grid) as f32;
            }
        }
        let axis = vec3(0.6, -0.3, 0.74).normalize();
        let side = |p: Vec3| (p - c).dot(axis) > 0.0;
        let n = 20000;
        let mut inside = 0;
        for _ in 0..n {
            let ps = g.sample_position(s, 0.0, rng.v2());
            assert!((ps.pdf * area - 1.0).abs() < 1e-5);
            // A ray toward the sample from outside along its normal must hit there.
            let o = ps.p + ps.n * 0.01;
            let ray = Ray::segment(o, -ps.n, 0.02, 0.0);
            let h = g.intersect(&ray).expect("sampled point lies on the surface");
            assert_eq!(h.shape, s);
            assert!((ray.at(h.t) - ps.p).length() < 1e-4);
            inside += side(ps.p) as u32;
        }
        let mut w_in = 0.0f64;
        let mut w = 0.0f64;
        for i in 0..grid {
            for j in 0..grid {
                // Stratified points mapped by the same warp; each cell carries equal area only if
                // the warp is uniform, so weight by the Jacobian estimated from the cell corners.
                let u = gp(i, j);
                let p = g.sample_position(s, 0.0, u).p;
                let du = g.sample_position(s, 0.0, u + vec2(0.2 / grid as f32, 0.0)).p - p;
                let dv = g.sample_position(s, 0.0, u + vec2(0.0, 0.2 / grid as f32)).p - p;
                let jac = du.cross(dv).length() as f64;
                w += jac;
                if side(p) {
                    w_in += jac;
                }
            }
        }
        let frac = w_in / w;
        let got = inside as f64 / n as f64;
        // Binomial standard deviation sqrt(f(1-f)/n) <= 0.0036; 5 sigma (p < 1e-6) plus the
        // grid quadrature error.
        assert!((got - frac).abs() < 0.018 + 0.01, "shape {s}: {got} of samples vs {frac} of area on one side");
    }
    // Derivatives: hits at nearby points differ by dp_du du + dp_dv dv to first order.
    for s in 0..5u32 {
        for _ in 0..50 {
            let ps = g.sample_position(s, 0.0, vec2(0.05 + 0.9 * rng.f(), 0.05 + 0.9 * rng.f()));
            let ray = Ray::segment(ps.p + ps.n * 0.01, -ps.n, 0.02, 0.0);
            let Some(h) = g.intersect(&ray) else { continue };
            let si = g.interaction(&ray, &h);
            let f = Frame::from_z(si.ng);
            let off = f.s * 1e-3 + f.t * 0.5e-3;
            let ray2 = Ray::segment(ps.p + off + ps.n * 0.01, -ps.n, 0.02, 0.0);
            let Some(h2) = g.intersect(&ray2) else { continue };
            if h2.prim != h.prim {
                continue;
            }
            let si2 = g.interaction(&ray2, &h2);
            let duv = si2.uv - si.uv;
            if duv.x.abs() > 0.25 {
                continue; // wrapped around the u seam
            }
            let pred = si.dp_du * duv.x + si.dp_dv * duv.y;
            let dp = si2.p - si.p;
            assert!((pred - dp).length() < 0.02 * dp.length() + 1e-6, "shape {s}: {:?} vs {:?}", pred, dp);
            if (1..=3).contains(&s) {
                // Disk, rectangle, cylinder: (dp_du, dp_dv, n) right-handed (Mitsuba's sphere is not).
                assert!(si.dp_du.cross(si.dp_dv).dot(si.ng) > 0.0, "shape {s}: uv frame agrees with the normal");
            }
        }
    }
}

#[test]
fn curvature_of_sphere_and_smooth_mesh() {
    let shapes = vec![
        desc(ShapeKind::Sphere { center: Vec3::ZERO, radius: 2.0 }, Transform::IDENTITY),
        desc(ShapeKind::Mesh(Arc::new(octahedron_sphere(3))), Transform::translate([10.0, 0.0, 0.0])),
        ShapeDesc { flip_normals: true, ..desc(ShapeKind::Sphere { center: vec3(0.0, 10.0, 0.0), radius: 1.0 }, Transform::IDENTITY) },
    ];
    let g = Geometry::build(shapes, vec![], vec![], (0.0, 1.0));
    let r = Ray::new(vec3(0.3, 0.4, 10.0), -Vec3::Z, 0.0);
    let si = g.interaction(&r, &g.intersect(&r).unwrap());
    assert!((si.dn_du - si.dp_du / 2.0).length() < 1e-5 && (si.dn_dv - si.dp_dv / 2.0).length() < 1e-5);
    assert!((si.sh_frame.n - si.p / 2.0).length() < 1e-5);
    // Mitsuba's sphere uv at the +z cap region: theta small, so v near 0.
    assert!(si.uv.y < 0.1);
    let r = Ray::new(vec3(0.0, 10.0, 10.0), -Vec3::Z, 0.0);
    let si = g.interaction(&r, &g.intersect(&r).unwrap());
    assert!((si.ng + Vec3::Z).length() < 1e-5, "flip_normals points inward");
    assert!((si.dn_du + si.dp_du).length() < 1e-5);
    // Mesh: finite differences of the interpolated, normalised vertex normal over uv.
    let m = octahedron_sphere(3);
    for k in 0..20 {
        let (x, y) = (0.1 + 0.03 * k as f32, 0.2 - 0.02 * k as f32);
        let r = Ray::new(vec3(10.0 + x, y, 10.0), -Vec3::Z, 0.0);
        let h = g.intersect(&r).unwrap();
        let si = g.interaction(&r, &h);
        let idx = m.indices[h.prim as usize];
        let n_at = |b1: f32, b2: f32| {
            let [n0, n1, n2] = idx.map(|i| m.normals[i as usize]);
            (n0 * (1.0 - b1 - b2) + n1 * b1 + n2 * b2).normalize()
        };
        // Without uvs, (u, v) are the barycentrics (b1, b2).
        let e = 1e-3;
        let fd_u = (n_at(h.u + e, h.v) - n_at(h.u - e, h.v)) / (2.0 * e);
        let fd_v = (n_at(h.u, h.v + e) - n_at(h.u, h.v - e)) / (2.0 * e);
        assert!((fd_u - si.dn_du).length() < 1e-2 * fd_u.length().max(1e-3), "{:?} {:?}", fd_u, si.dn_du);
        assert!((fd_v - si.dn_dv).length() < 1e-2 * fd_v.length().max(1e-3));
        assert!(si.dn_du.length() > 0.0, "smooth normals curve");
    }
    let flat = ShapeDesc { face_normals: true, ..mesh_desc(octahedron_sphere(2)) };
    let g = Geometry::build(vec![flat], vec![], vec![], (0.0, 1.0));
    let r = Ray::new(vec3(0.1, 0.2, 10.0), -Vec3::Z, 0.0);
    let si = g.interaction(&r, &g.intersect(&r).unwrap());
    assert_eq!((si.dn_du, si.dn_dv), (Vec3::ZERO, Vec3::ZERO));
    assert!((si.sh_frame.n - si.ng).length() < 1e-6);
}

#[test]
fn spawned_rays_do_not_self_intersect() {
    spawn_test(Transform::IDENTITY, 1.0);
}

/// Far from the origin the offset grows with the coordinates; it must still suffice.
#[test]
fn spawned_rays_do_not_self_intersect_far_from_the_origin() {
    let far = Transform::translate([3000.0, -1000.0, 2000.0]).compose(&Transform::scale([20.0, 20.0, 20.0]).unwrap());
    spawn_test(far, 500.0);
}

fn spawn_test(place: Transform, sphere_radius: f32) {
    let Some(m) = bunny() else { return };
    // A sphere just below the model, in world units.
    let c = place.point(vec3(0.0, 0.0, -0.2)) - vec3(0.0, 0.0, sphere_radius);
    let shapes = vec![
        desc(ShapeKind::Mesh(Arc::new(m)), place),
        desc(ShapeKind::Sphere { center: c, radius: sphere_radius }, Transform::IDENTITY),
        desc(ShapeKind::Disk, place.compose(&Transform::translate([0.0, 0.0, 0.5]))),
    ];
    let g = Geometry::build(shapes, vec![], vec![], (0.0, 1.0));
    let mut rng = Rng(5);
    let b = g.bbox();
    let mut tested = 0;
    for _ in 0..3000 {
        let ray = random_ray_at(&mut rng, &b);
        let Some(h) = g.intersect(&ray) else { continue };
        let si = g.interaction(&ray, &h);
        // Leave on the side the ray came from, into the hemisphere of ng facing it.
        let n = if si.ng.dot(si.wi_world) > 0.0 { si.ng } else { -si.ng };
        let f = Frame::from_z(n);
        let w = f.to_world(warp::square_to_cosine_hemisphere(rng.v2()));
        let o = crate::math::offset_ray_origin(si.p, si.ng, w);
        let r2 = Ray::new(o, w, 0.0);
        if let Some(h2) = g.intersect(&r2) {
            // A sphere may be re-hit legitimately on its far side (from inside), never nearby.
            let own = h2.shape == h.shape && h2.prim == h.prim;
            assert!(!own || (h.shape == 1 && h2.t > sphere_radius * 0.01), "shape {} re-hit itself at t = {}", h.shape, h2.t);
        }
        tested += 1;
    }
    assert!(tested > 500);
}

#[test]
fn curvature_tensor_of_sphere_and_cylinder() {
    let shapes = vec![
        desc(ShapeKind::Sphere { center: Vec3::ZERO, radius: 2.0 }, Transform::IDENTITY),
        ShapeDesc { flip_normals: true, ..desc(ShapeKind::Sphere { center: vec3(0.0, 10.0, 0.0), radius: 1.0 }, Transform::IDENTITY) },
    ];
    let g = Geometry::build(shapes, vec![], vec![], (0.0, 1.0));
    for (o, k) in [(vec3(0.3, 0.4, 10.0), 0.5), (vec3(0.2, 10.1, 10.0), -1.0)] {
        let r = Ray::new(o, -Vec3::Z, 0.0);
        let si = g.interaction(&r, &g.intersect(&r).unwrap());
        let t = si.curvature_tensor();
        assert!((t[0][0] - k).abs() < 1e-4 && (t[1][1] - k).abs() < 1e-4 && t[0][1].abs() < 1e-4, "{t:?} vs {k}");
    }
    // A cylinder of radius 0.5 along z: curvature 2 around, 0 along the axis, whatever the frame.
    let cyl = desc(ShapeKind::Cylinder { p0: vec3(0.0, 0.0, -5.0), p1: vec3(0.0, 0.0, 5.0), radius: 0.5 }, Transform::IDENTITY);
    let g = Geometry::build(vec![cyl], vec![], vec![], (0.0, 1.0));
    let r = Ray::new(vec3(10.0, 0.1, 0.3), -Vec3::X, 0.0);
    let si = g.interaction(&r, &g.intersect(&r).unwrap());
    let t = si.curvature_tensor();
    let axis = [si.sh_frame.s.z as f64, si.sh_frame.t.z as f64];
    let along = axis[0] * (t[0][0] * axis[0] + t[0][1] * axis[1]) + axis[1] * (t[1][0] * axis[0] + t[1][1] * axis[1]);
    let trace = t[0][0] + t[1][1];
    assert!(along.abs() < 1e-4 && (trace - 2.0).abs() < 1e-4, "{t:?}");
}

/// Small and distant sphere lights (sin²θ_max from 1e-7 to 0.9): every cone sample lies on the sphere, is the
/// point a ray toward it reaches first (a ray–sphere solve in f64 as the reference), and its normal faces the
/// reference point.
#[test]
fn sphere_cone_samples_are_the_visible_points_for_small_and_large_cones() {
    let mut rng = Rng(11);
    for (dist, r) in [(3000.0f32, 1.0f32), (200.0, 0.5), (10.0, 1.0), (1.6, 1.5)] {
        let c = vec3(0.3, -0.4, 0.2) + vec3(0.48, 0.6, 0.64) * dist;
        let g = Geometry::build(vec![desc(ShapeKind::Sphere { center: c, radius: r }, Transform::IDENTITY)], vec![], vec![], (0.0, 1.0));
        let p = vec3(0.3, -0.4, 0.2);
        for _ in 0..2000 {
            let (ps, _) = g.sample_sphere_cone(0, p, 0.0, rng.v2(), false).unwrap();
            // f64 reference: the first root along the direction toward the sample.
            let v = |a: Vec3| [a.x as f64, a.y as f64, a.z as f64];
            let (pp, pq, pc) = (v(p), v(ps.p), v(c));
            let d: Vec<f64> = (0..3).map(|k| pq[k] - pp[k]).collect();
            let len = d.iter().map(|x| x * x).sum::<f64>().sqrt();
            let d: Vec<f64> = d.iter().map(|x| x / len).collect();
            let oc: Vec<f64> = (0..3).map(|k| pp[k] - pc[k]).collect();
            let b: f64 = (0..3).map(|k| oc[k] * d[k]).sum();
            let cc: f64 = oc.iter().map(|x| x * x).sum::<f64>() - (r as f64).powi(2);
            let t = -b - (b * b - cc).max(0.0).sqrt();
            let miss = (0..3).map(|k| (pp[k] + d[k] * t - pq[k]).powi(2)).sum::<f64>().sqrt();
            // A grazing sample's two roots merge; there the root's error is √(error of b² − c).
            let tol = 2e-4 * r as f64 + 1e-6 * dist as f64 + (1e-6 * (b * b).max(1.0)).sqrt() * ((b * b - cc) < 1e-3 * (r as f64).powi(2)) as u8 as f64;
            assert!(miss < tol, "dist {dist} r {r}: sample {:?} is {miss} from the first hit (tol {tol})", ps.p);
            assert!(((ps.p - c).length() - r).abs() < 1e-5 * dist.max(1.0), "on the sphere");
            assert!(ps.n.dot(p - ps.p) >= -1e-3 * (p - ps.p).length(), "the normal faces the reference point");
        }
    }
}

/// Cone sampling of sphere lights: every sampled direction reaches the returned point on the visible
/// cap, cos θ is uniform over [cos θ_max, 1] (chi-square on 10 bins, α = 1e-3, critical value 27.9 for
/// 9 dof), the pdf matches `sphere_cone_pdf`, and the irradiance estimate through `AreaLight` equals the
/// analytic π L sin²θ_max at a point facing the sphere (5σ of the estimator's own spread).
#[test]
fn sphere_lights_are_sampled_in_their_cone() {
    use crate::emitters::{area::AreaLight, Emitter, RefPoint};
    use crate::textures::ColorParam;
    let (c, r) = (vec3(0.5, -0.2, 3.0), 0.7);
    let g = Geometry::build(vec![desc(ShapeKind::Sphere { center: c, radius: r }, Transform::IDENTITY)], vec![], vec![], (0.0, 1.0));
    let p = vec3(0.1, 0.3, -1.0);
    let d2 = (c - p).length_squared();
    let cos_max = (1.0 - r * r / d2).sqrt();
    let mut rng = Rng(7);
    let n = 20000;
    let mut bins = [0u32; 10];
    for _ in 0..n {
        let u = rng.v2();
        let (ps, pdf) = g.sample_sphere_cone(0, p, 0.0, u, true).unwrap();
        assert!((pdf - g.sphere_cone_pdf(0, p, 0.0).unwrap()).abs() < 1e-6 * pdf);
        let (ps_no_uv, pdf_no_uv) = g.sample_sphere_cone(0, p, 0.0, u, false).unwrap();
        assert!(ps_no_uv.p == ps.p && ps_no_uv.n == ps.n && pdf_no_uv == pdf, "the uv flag changes only uv");
        let d = (ps.p - p).normalize();
        let hit = g.intersect(&Ray::new(p, d, 0.0)).expect("sampled direction hits the sphere");
        assert!(((p + d * hit.t) - ps.p).length() < 1e-3 * r, "returned point is the visible one");
        assert!((ps.n - (ps.p - c) / r).length() < 1e-3);
        let ct = d.dot((c - p).normalize());
        let k = (((1.0 - ct) / (1.0 - cos_max)) * 10.0) as usize;
        bins[k.min(9)] += 1;
    }
    let e = n as f64 / 10.0;
    let chi2: f64 = bins.iter().map(|&b| (b as f64 - e).powi(2) / e).sum();
    assert!(chi2 < 27.9, "cos θ not uniform in the cone: {bins:?} chi2 {chi2}");
    assert!(g.sample_sphere_cone(0, c + vec3(0.1, 0.0, 0.0), 0.0, vec2(0.3, 0.3), true).is_none(), "inside: area sampling");

    let light = AreaLight { radiance: ColorParam::Constant(crate::math::Color::splat(2.0)), shape: 0 };
    let axis = (c - p).normalize();
    let rp = RefPoint { p, n: axis, time: 0.0 };
    let (mut sum, mut sum2) = (0.0f64, 0.0f64);
    for _ in 0..n {
        let (ds, w) = light.sample_direction(&g, &rp, rng.v2()).unwrap();
        assert!((ds.pdf - light.pdf_direction(&g, &rp, &ds)).abs() < 1e-5 * ds.pdf, "MIS pdf agrees");
        let v = (w.r * ds.d.dot(axis)) as f64;
        sum += v;
        sum2 += v * v;
    }
    let mean = sum / n as f64;
    let sd = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
    let exact = std::f64::consts::PI * 2.0 * (r * r / d2) as f64;
    assert!((mean - exact).abs() < 5.0 * sd + 1e-6, "{mean} vs {exact} (sd {sd})");
}

/// Half packets (leaves of at most four triangles) and small subtrees flattened into leaves give
/// the hits of session 9's layout (eight-wide packets only, every interior node kept): random rays
/// (some stopping inside the model), rays from inside, and rays aimed exactly at vertices and edge
/// midpoints; on the SSE path too. The same distance always, up to two ulps where two triangles meet
/// the ray at a shared vertex or edge: there either may be reported, as traversal order decides.
#[test]
fn half_packets_and_flat_subtrees_give_the_same_hits_as_the_reference_layout() {
    let meshes: Vec<Mesh> = bunny().into_iter().chain([octahedron_sphere(5)]).collect();
    for baseline in [false, true] {
        FORCE_BASELINE.with(|f| f.set(baseline));
        for m in &meshes {
            let build = |reference: bool| {
                REFERENCE_LAYOUT.with(|f| f.set(reference));
                let g = Geometry::build(vec![mesh_desc(m.clone())], vec![], vec![], (0.0, 1.0));
                REFERENCE_LAYOUT.with(|f| f.set(false));
                g
            };
            let (new, old) = (build(false), build(true));
            assert!(old.top.packets4.is_empty());
            assert!(new.top.packets4.len() > new.top.packets.len(), "most leaves hold at most four triangles");
            assert!(new.top.nodes.len() < old.top.nodes.len(), "flattened subtrees remove nodes");
            assert!(new.stats().memory_bytes < old.stats().memory_bytes);
            let b = new.bbox();
            let mut rng = Rng(11);
            let mut rays: Vec<Ray> = (0..3000)
                .map(|n| {
                    let mut ray = random_ray_at(&mut rng, &b);
                    if n % 3 == 0 {
                        ray.t_max = b.extent().length() * rng.f();
                    }
                    ray
                })
                .collect();
            for i in (0..m.indices.len()).step_by(37) {
                let [p0, p1, p2] = m.vertices(i);
                for target in [p0, (p0 + p1) * 0.5, (p1 + p2) * 0.5] {
                    for o in [b.center(), random_ray_at(&mut rng, &b).o] {
                        rays.push(Ray::new(o, (target - o).normalize(), 0.0));
                    }
                }
            }
            let (mut hits, mut ties) = (0, 0);
            for ray in &rays {
                let got = new.intersect(ray);
                let want = old.intersect(ray);
                assert_eq!(new.occluded(ray), old.occluded(ray), "any hit of {ray:?}");
                match (got, want) {
                    (None, None) => {}
                    (Some(g), Some(w)) if g == w => hits += 1,
                    (Some(g), Some(w)) => {
                        // Triangles sharing the vertex or edge the ray hits may give distances an
                        // ulp apart; which one is kept depends on the box culling of the other's
                        // node, itself decided at rounding level.
                        let ulps = (g.t.to_bits() as i64 - w.t.to_bits() as i64).abs();
                        assert!(ulps <= 2, "closest distances {} and {} are {ulps} ulps apart for {ray:?}", g.t, w.t);
                        // Both triangles meet the ray at their reported distance.
                        let r = RayPrep::from_ray(ray);
                        for h in [g, w] {
                            let [a, b, c] = m.vertices(h.prim as usize).map(|v| v.to_array());
                            let (t, u, v) = triangle::intersect(&a, &b, &c, &r, f32::INFINITY).expect("hit");
                            assert!(t == h.t && (u - h.u).abs() < 1e-5 && (v - h.v).abs() < 1e-5, "{h:?}");
                        }
                        hits += 1;
                        ties += 1;
                    }
                    _ => panic!("{got:?} vs reference layout {want:?} for {ray:?}"),
                }
            }
            assert!(hits * 3 > rays.len(), "the rays aim at the model: {hits} of {}", rays.len());
            assert!(ties * 20 < hits, "ties are rare: {ties} of {hits}");
        }
    }
    FORCE_BASELINE.with(|f| f.set(false));
}
