//! Behaviour of the occlusion grids against the exact geometry of hand-built scenes.
use super::*;
use crate::geometry::{Mesh, ShapeDesc, ShapeKind};
use crate::math::{vec3, AnimatedTransform, Transform, Vec3};
use std::sync::Arc;

fn shape(kind: ShapeKind, to_world: AnimatedTransform) -> ShapeDesc {
    ShapeDesc { kind, to_world, flip_normals: false, face_normals: false }
}

fn fixed(t: Transform) -> AnimatedTransform {
    AnimatedTransform::fixed(t)
}

/// An axis-aligned closed box mesh of half-size `r` around `c` (outward normals).
fn cube(c: Vec3, r: f32) -> ShapeKind {
    slab(c, [r; 3])
}

/// An axis-aligned closed box mesh of half-sizes `r` around `c` (outward normals).
fn slab(c: Vec3, r: [f32; 3]) -> ShapeKind {
    let mut positions = Vec::new();
    for i in 0..8 {
        let s = |b: usize| if i >> b & 1 == 1 { r[b] } else { -r[b] };
        positions.push(c + vec3(s(0), s(1), s(2)));
    }
    // Faces as quads of corner indices (bit 0: x, bit 1: y, bit 2: z), counter-clockwise seen from outside.
    let quads = [[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4], [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]];
    let mut indices = Vec::new();
    for q in quads {
        indices.push([q[0], q[1], q[2]]);
        indices.push([q[0], q[2], q[3]]);
    }
    ShapeKind::Mesh(Arc::new(Mesh { positions, indices, ..Default::default() }))
}

/// A floor rectangle of half-size `r` at height `y`, facing +y (it also sets the scene bounds).
fn floor(y: f64, r: f64) -> ShapeDesc {
    let t = Transform::translate([0.0, y, 0.0])
        .compose(&Transform::rotate([1.0, 0.0, 0.0], -90.0).unwrap())
        .compose(&Transform::scale([r, r, r]).unwrap());
    shape(ShapeKind::Rectangle, fixed(t))
}

fn build(shapes: Vec<ShapeDesc>, shutter: (f32, f32), kind: GridKind, res: u32) -> OcclusionGrid {
    let g = Geometry::build(shapes, Vec::new(), Vec::new(), shutter);
    build_occlusion_grid_with(&g, kind, res, 7, &GridParams::default()).unwrap()
}

fn seg(a: Vec3d, b: Vec3d) -> (Vec3d, Vec3d, f64) {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    (a, d.map(|x| x / l), l)
}

/// Top of the voxel layer (along axis `a`) containing coordinate `x`.
fn layer_top(geom: &dda::GridGeom, a: usize, x: f64) -> f64 {
    geom.origin[a] + (((x - geom.origin[a]) / geom.h).floor() + 1.0) * geom.h
}

/// Halfway between `x` and the top of its voxel layer along axis `a`: a segment there passes just above a face at `x`.
fn mid_layer(geom: &dda::GridGeom, a: usize, x: f64) -> f64 {
    x + 0.5 * (layer_top(geom, a, x) - x)
}

/// The cube of half-size 0.3 sliding along x from −1.5 (time 0) to 1.5 (time 1): 3 units per unit time.
fn sliding_cube() -> ShapeDesc {
    let motion = AnimatedTransform::new(vec![(0.0, Transform::translate([-1.5, 0.0, 0.0])), (1.0, Transform::translate([1.5, 0.0, 0.0]))]);
    shape(cube(Vec3::ZERO, 0.3), motion)
}

/// [`sliding_cube`], a still cube of half-size 0.4 at (0.5, 1, −0.8) and the floor of half-size 3 at y = −2.
fn moving_and_still_cubes() -> Vec<ShapeDesc> {
    vec![sliding_cube(), shape(cube(vec3(0.5, 1.0, -0.8), 0.4), fixed(Transform::IDENTITY)), floor(-2.0, 3.0)]
}

/// A segment passing 0.5·(distance to the next voxel face) beside the +z face of a cube, parallel to it:
/// both grids find the cube between the segment's end points with t within a voxel diagonal of the exact
/// [1.5, 2.5], d within a voxel of the exact distance, and the edge normal pointing from the face to the
/// segment (+z). Moved two voxels away from the face, the segment is beside nothing.
#[test]
fn blocker_between_two_points_is_found() {
    for kind in [GridKind::Normal, GridKind::Cone] {
        let grid = build(vec![shape(cube(Vec3::ZERO, 0.5), fixed(Transform::IDENTITY)), floor(-2.0, 3.0)], (0.0, 0.0), kind, 32);
        let geom = grid.geom();
        let h = geom.h;
        let top = layer_top(&geom, 2, 0.5);
        let z = 0.5 + 0.5 * (top - 0.5);
        let exact_d = z - 0.5;
        let (o, d, l) = seg([-2.0, 0.1, z], [2.0, 0.1, z]);
        let w = grid.occlusion(o, d, l, 0.0).unwrap_or_else(|| panic!("{kind:?}: the cube beside the segment is missed"));
        let diag = h * 3f64.sqrt();
        assert!((w.t_min - 1.5).abs() <= diag && (w.t_max - 2.5).abs() <= diag, "{kind:?}: {w:?}, h = {h}");
        assert!(w.distance >= 0.0 && (w.distance - exact_d).abs() <= h, "{kind:?}: d {} vs {exact_d} (h {h})", w.distance);
        assert!(w.edge_normal[2] > 0.9, "{kind:?}: edge normal {:?}", w.edge_normal);
        let n = w.edge_normal;
        assert!((n[0] * n[0] + n[1] * n[1] + n[2] * n[2] - 1.0).abs() < 1e-9 && (n[0] * d[0]).abs() < 1e-9);

        let z2 = top + 1.5 * h;
        let (o, d, l) = seg([-2.0, 0.1, z2], [2.0, 0.1, z2]);
        assert_eq!(grid.occlusion(o, d, l, 0.0), None, "{kind:?}: a segment two voxels beside the cube");
        // Free space above the floor.
        let (o, d, l) = seg([-2.5, -1.0, -2.5], [2.5, -1.2, 2.5]);
        assert_eq!(grid.occlusion(o, d, l, 0.0), None, "{kind:?}: free space");
        // A segment leaving the floor at 45° and ending on the cube's -x face: the surfaces at its ends are
        // not occluders (flat surfaces: no leaking for either grid).
        let (o, d, l) = seg([-2.5, -2.0, 0.1], [-0.5, 0.0, 0.1]);
        assert_eq!(grid.occlusion(o, d, l, 0.0), None, "{kind:?}: the segment's own end surfaces");
    }
}

/// A flat square blocker seen face-on (its faces' normals along the segment): only its rim occludes, and
/// a segment passing beside the rim finds it with the edge normal pointing outward in the square's plane.
#[test]
fn flat_blocker_seen_face_on_is_found_by_its_rim() {
    for kind in [GridKind::Normal, GridKind::Cone] {
        let sq = shape(ShapeKind::Rectangle, fixed(Transform::scale([0.5, 0.5, 0.5]).unwrap()));
        let grid = build(vec![sq, floor(-2.0, 3.0)], (0.0, 0.0), kind, 32);
        let geom = grid.geom();
        let x = mid_layer(&geom, 0, 0.5);
        let (o, d, l) = seg([x, 0.05, -1.0], [x, 0.05, 1.0]);
        let w = grid.occlusion(o, d, l, 0.0).unwrap_or_else(|| panic!("{kind:?}: rim missed"));
        assert!((w.t_min - 1.0).abs() <= geom.h * 1.8 && (w.t_max - 1.0).abs() <= geom.h * 1.8, "{kind:?}: {w:?}");
        assert!((w.distance - (x - 0.5)).abs() <= geom.h, "{kind:?}: {w:?}");
        assert!(w.edge_normal[0] > 0.8, "{kind:?}: {w:?}");
        // Through the middle of the square's face-on voxels, far from the rim: no occluder (the segment
        // would be blocked; the grid does not report the face itself).
        let (o, d, l) = seg([0.01, 0.02, -1.0], [0.01, 0.02, 1.0]);
        assert_eq!(grid.occlusion(o, d, l, 0.0), None, "{kind:?}");
    }
}

/// A cube moving along x over the shutter: a segment beside its position at t = 0.94 finds it at that
/// time and not at t = 0.06, when the cube is 2.6 units away; a segment beside its t = 0.06 position
/// finds it only at t = 0.06.
#[test]
fn moving_occluder_is_found_where_it_is_at_the_query_time() {
    for kind in [GridKind::Normal, GridKind::Cone] {
        let grid = build(vec![sliding_cube(), floor(-2.0, 3.0)], (0.0, 1.0), kind, 32);
        assert_eq!(grid.stats().time_bins, 8);
        let geom = grid.geom();
        let z = mid_layer(&geom, 2, 0.3);
        for (x, t_at, t_away) in [(1.32, 0.94, 0.06), (-1.32, 0.06, 0.94)] {
            let (o, d, l) = seg([x, -1.5, z], [x, 1.5, z]);
            let w = grid.occlusion(o, d, l, t_at).unwrap_or_else(|| panic!("{kind:?}: moving cube missed at {t_at}"));
            assert!((w.t_min - 1.2).abs() < 2.0 * geom.h && (w.t_max - 1.8).abs() < 2.0 * geom.h, "{kind:?}: {w:?}");
            assert!(w.edge_normal[2] > 0.9, "{kind:?}: {w:?}");
            assert_eq!(grid.occlusion(o, d, l, t_away), None, "{kind:?}: the cube's old position at {t_away}");
        }
    }
}

/// A moving occluder's window carries the occluder's world velocity at its stand-in (scene units per scene
/// time), a still one zero. Translating cube (3 units per unit time along x): its velocity to 0.1 %. Blade
/// (a thin slab) turning about z by 30° over the shutter, seen from a segment along y passing over its face
/// at x = 0.7, at three times: `ω × (q − c)` at the stand-in `q`, which lies on the segment's voxels (the
/// offset along x is known to a voxel diagonal, hence the tolerance `ω·2h`, against |v| ≈ 0.37); the centre's
/// velocity (zero) would be rejected by 8 times that.
#[test]
fn moving_occluders_windows_carry_their_velocity() {
    for kind in [GridKind::Normal, GridKind::Cone] {
        let still = shape(cube(vec3(0.0, 0.0, -1.2), 0.3), fixed(Transform::IDENTITY));
        let grid = build(vec![sliding_cube(), still, floor(-2.0, 3.0)], (0.0, 1.0), kind, 32);
        let geom = grid.geom();
        let z = mid_layer(&geom, 2, 0.3);
        let (o, d, l) = seg([1.32, -1.5, z], [1.32, 1.5, z]);
        let w = grid.occlusion(o, d, l, 0.94).unwrap_or_else(|| panic!("{kind:?}: moving cube missed"));
        let err = [w.velocity[0] - 3.0, w.velocity[1], w.velocity[2]].iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(err < 3e-3, "{kind:?}: velocity {:?}, expected (3, 0, 0)", w.velocity);
        assert!(w.end_velocities.iter().all(|v| (v[0] - 3.0).abs() < 3e-3), "{kind:?}: {w:?}");
        let zs = -1.2 + 0.3 + 0.5 * (layer_top(&geom, 2, -0.9) + 1.2 - 0.3);
        let (o, d, l) = seg([0.0, -1.5, zs], [0.0, 1.5, zs]);
        let w = grid.occlusion(o, d, l, 0.5).unwrap_or_else(|| panic!("{kind:?}: still cube missed"));
        assert_eq!((w.velocity, w.end_velocities), ([0.0; 3], [[0.0; 3]; 2]), "{kind:?}: still cube {w:?}");

        let omega = 30f64.to_radians();
        let turn = AnimatedTransform::new(vec![
            (0.0, Transform::IDENTITY),
            (1.0, Transform::rotate([0.0, 0.0, 1.0], 30.0).unwrap()),
        ]);
        let grid = build(vec![shape(slab(Vec3::ZERO, [1.0, 0.2, 0.05]), turn), floor(-1.0, 1.2)], (0.0, 1.0), kind, 64);
        let geom = grid.geom();
        let h = geom.h;
        let z = mid_layer(&geom, 2, 0.05);
        let (o, d, l) = seg([0.7, -0.9, z], [0.7, 0.6, z]);
        for t_at in [0.3, 0.5, 0.7] {
            let w = grid.occlusion(o, d, l, t_at).unwrap_or_else(|| panic!("{kind:?}: blade missed at {t_at}"));
            let q = [0.7, o[1] + w.t_nearest, z - w.distance];
            let expect = [-omega * q[1], omega * q[0], 0.0];
            let err = (0..3).map(|k| (w.velocity[k] - expect[k]).abs()).fold(0.0f64, f64::max);
            println!("{kind:?} t {t_at}: velocity {:?}, ω × q {expect:?}, error {err:.3} (tolerance {:.3})", w.velocity, omega * 2.0 * h);
            assert!(err < omega * 2.0 * h, "{kind:?} at {t_at}: velocity {:?} vs ω × q {expect:?} (h {h})", w.velocity);
            assert!(omega * 0.7 > 8.0 * omega * 2.0 * h);
        }
    }
}

/// A moving stand-in is moved from its sample's time to the query's: a cube translating 3 units per unit time
/// along x (0.375 per time bin, two voxels) seen from a segment along x over its +z face. Within one bin the
/// same records answer every query, so the window's centre minus the cube's centre is the same at 16 times
/// across the bin (to 1e-4; records frozen at their samples' positions would span 0.35, the cube's travel over the bin),
/// and within two voxels of zero.
#[test]
fn moving_stand_ins_follow_their_occluder_within_a_time_bin() {
    for kind in [GridKind::Normal, GridKind::Cone] {
        let grid = build(vec![sliding_cube(), floor(-2.0, 3.0)], (0.0, 1.0), kind, 32);
        let geom = grid.geom();
        let z = mid_layer(&geom, 2, 0.3);
        let (o, d, l) = seg([-2.9, 0.05, z], [2.9, 0.05, z]);
        let offsets: Vec<f64> = (0..16)
            .map(|k| {
                let t = 0.5 + 0.125 * (k as f64 + 0.5) / 16.0;
                let w = grid.occlusion(o, d, l, t).unwrap_or_else(|| panic!("{kind:?}: moving cube missed at {t}"));
                let centre = -1.5 + 3.0 * t - o[0];
                0.5 * (w.t_min + w.t_max) - centre
            })
            .collect();
        let (lo, hi) = offsets.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        println!("{kind:?}: window centre − cube centre over one bin in [{lo:.5}, {hi:.5}] (h {})", geom.h);
        assert!(hi - lo < 1e-4, "{kind:?}: offsets {offsets:?}");
        assert!(lo.abs() < 2.0 * geom.h, "{kind:?}: offsets {offsets:?}");
    }
}

/// `moving_half_planes` gives `half_planes` with each occluder's speed along the edge normal (`e·v`).
#[test]
fn moving_half_planes_are_the_half_planes_with_edge_speeds() {
    let mut w = OcclusionWindow::single(0.5, 0.02, [0.0, 0.0, 1.0]);
    w.velocity = [1.0, 2.0, -0.5];
    let (p, n) = w.moving_half_planes();
    assert_eq!((n, p[0]), (1, HalfPlane { t: 0.5, d: 0.02, speed: -0.5 }));
    w.t_max = 0.9;
    w.end_distances[1] = 0.05;
    w.end_velocities[1] = [0.0, 0.0, 0.25];
    let (p, n) = w.moving_half_planes();
    let (still, m) = w.half_planes();
    assert_eq!((n, m), (2, 2));
    assert_eq!(p.map(|h| (h.t, h.d)), still);
    assert_eq!(p.map(|h| h.speed), [-0.5, 0.25]);
}

/// A square area light (half-size 0.25, tilted against the grid axes) 1.5 above a floor, at 64 voxels
/// along the scene: 2000 segments leaving the light within 0.8 voxel of one of its edges toward random
/// floor points. The light's face and rim fill the voxels beside each segment's start; they lie on the
/// plane the segment leaves, so neither grid reports an occluder (without the planar-voxel skip the normal
/// grid reported 869 of the 2000 segments occluded).
/// Control: segments lying in the light's plane, half a voxel beside an edge (both ends on the plane), still
/// find the rim.
#[test]
fn segments_leaving_an_area_light_do_not_see_its_own_rim() {
    rim_case([0.0; 3]);
}

/// A unit box standing on a floor (32 voxels along the floor's 6 units, h ≈ 0.19; the floor lies 0.006
/// above the bottom of its voxel layer): 100 segments leave the floor 0.3–0.5 beside the box's −x face at
/// slopes 0.02–0.05, cross the box in the floor's voxel layer (below 0.09 at both faces) and end 0.05–0.13
/// above the floor beyond it. The floor voxels along them are planar and hold the start, so they are
/// skipped; the voxels where the box meets the floor hold both, are not planar, and must report the box,
/// within a voxel diagonal of where the segment is inside it; the same for the reversed segments (ending
/// on the floor). Controls: without the box (the floor is edge-on to these segments: only the skip keeps
/// it silent) and with a coplanar square lying on the floor where the box stood, no occluder.
#[test]
fn box_standing_on_a_floor_occludes_segments_leaving_the_floor() {
    use crate::samplers::hash::{mix64, to_unit};
    let segs: Vec<(Vec3d, Vec3d)> = (0..100u64)
        .map(|i| {
            let r = |k: u64| to_unit((mix64(i * 8 + k) >> 16) as u32) as f64;
            let (a, slope, z) = (0.3 + 0.2 * r(0), 0.02 + 0.03 * r(1), 0.7 * r(2) - 0.35);
            let o = [-0.5 - a, 0.0, z];
            (o, [1.5, (2.0 + a) * slope, z])
        })
        .collect();
    for kind in [GridKind::Normal, GridKind::Cone] {
        let bx = shape(cube(vec3(0.0, 0.5, 0.0), 0.5), fixed(Transform::IDENTITY));
        let grid = build(vec![bx, floor(0.0, 3.0)], (0.0, 0.0), kind, 32);
        let geom = grid.geom();
        let diag = geom.h * 3f64.sqrt();
        assert!(geom.origin[1] < 0.0 && layer_top(&geom, 1, 0.0) > 0.15, "{geom:?}");
        let bare = build(vec![floor(0.0, 3.0)], (0.0, 0.0), kind, 32);
        let rug = build(vec![floor(0.0, 3.0), floor(0.0, 0.4)], (0.0, 0.0), kind, 32);
        let (mut found, mut inside, mut quiet, mut with_normals) = (0, 0, 0, 0);
        for &(p, q) in &segs {
            for (a, b) in [(p, q), (q, p)] {
                let (o, d, l) = seg(a, b);
                let faces = [(-0.5 - o[0]) / d[0], (0.5 - o[0]) / d[0]];
                let (s0, s1) = (faces[0].min(faces[1]), faces[0].max(faces[1]));
                if let Some(w) = grid.occlusion(o, d, l, 0.0) {
                    found += 1;
                    inside += (w.t_min >= s0 - diag && w.t_max <= s1 + diag) as usize;
                }
                // Told that the floor is the end surface (the box stands in front of it): the same window.
                let at_floor = if a == p { [Some([0.0, 1.0, 0.0]), None] } else { [None, Some([0.0, -1.0, 0.0])] };
                with_normals += (grid.occlusion_between(o, d, l, 0.0, at_floor) == grid.occlusion(o, d, l, 0.0)) as usize;
                quiet += (bare.occlusion(o, d, l, 0.0).is_none() && rug.occlusion(o, d, l, 0.0).is_none()) as usize;
            }
        }
        println!("{kind:?}: box reported {found} / 200 ({inside} within it); floor and coplanar square silent {quiet} / 200");
        assert_eq!(found, 200, "{kind:?}: the box standing on the floor is missed");
        assert_eq!(inside, 200, "{kind:?}: the box is reported outside its extent");
        assert_eq!(quiet, 200, "{kind:?}: the floor or a square lying on it occludes segments leaving it");
        assert_eq!(with_normals, 200, "{kind:?}: the floor's normal changed the box's window");
    }
}

/// Segments leaving (or reaching) a convex body's surface on its outer side never meet the body (exact
/// geometry): a thin blade (a 1 × 0.03 × 0.2 box, the helicopter rotor's proportions) and a small sphere
/// (radius 0.1, a hub), 32³ over a 4-unit floor (h ≈ 0.13: blade and sphere fill one or two voxel layers,
/// as the rotor at the helicopter's 64³). 2000 segments of length 0.5 from area-uniform points, directions
/// uniform in elevation 1°–89° above the tangent plane. Without the end normals both grids report
/// self-occlusion (the voxels next to the start hold the body's other faces); told the start's (reversed:
/// the end's) geometric normal, neither grid may report any: every sample of a convex body lies behind its
/// tangent plane at the end point. Deterministic samples: no confidence level.
#[test]
fn convex_end_surfaces_do_not_occlude_their_own_segments() {
    use crate::samplers::hash::{mix64, to_unit};
    let blade = shape(slab(vec3(0.0, 0.5, 0.0), [0.5, 0.015, 0.1]), fixed(Transform::IDENTITY));
    let hub = shape(ShapeKind::Sphere { center: vec3(0.0, 0.5, 0.0), radius: 0.1 }, fixed(Transform::IDENTITY));
    for (name, body) in [("blade", blade), ("hub", hub)] {
        for kind in [GridKind::Normal, GridKind::Cone] {
            let g = Geometry::build(vec![body.clone(), floor(-1.5, 2.0)], Vec::new(), Vec::new(), (0.0, 0.0));
            let grid = build_occlusion_grid_with(&g, kind, 32, 7, &GridParams::default()).unwrap();
            let (mut without, mut with) = (0, 0);
            let n = 2000u64;
            for i in 0..n {
                let r = |k: u64| to_unit((mix64(i * 8 + k + 1) >> 16) as u32) as f64;
                let ps = g.sample_position(0, 0.0, crate::math::vec2(r(0) as f32, r(1) as f32));
                let p = [ps.p.x as f64, ps.p.y as f64, ps.p.z as f64];
                let nn = ps.n.normalize();
                let nrm = [nn.x as f64, nn.y as f64, nn.z as f64];
                let elev = (1.0 + 88.0 * r(2)).to_radians();
                let phi = std::f64::consts::TAU * r(3);
                let (u, v) = super::sampling::basis(nrm);
                let d = [0, 1, 2].map(|k| elev.sin() * nrm[k] + elev.cos() * (phi.cos() * u[k] + phi.sin() * v[k]));
                let q = [0, 1, 2].map(|k| p[k] + 0.5 * d[k]);
                for (a, b, normals) in [(p, q, [Some(nrm), None]), (q, p, [None, Some(nrm)])] {
                    let (o, dd, l) = seg(a, b);
                    without += grid.occlusion(o, dd, l, 0.0).is_some() as usize;
                    with += grid.occlusion_between(o, dd, l, 0.0, normals).is_some() as usize;
                }
            }
            println!("{name}, {kind:?} (h {:.3}): segments leaving or reaching it reported occluded: {without} / {} without the end normal, {with} with it", grid.geom().h, 2 * n);
            assert!(without > 0, "{name} {kind:?}: the grid should show the self-occlusion this guards against");
            assert_eq!(with, 0, "{name} {kind:?}: a convex end surface occludes its own segment");
        }
    }
}

/// The same scene moved by 1e4 along each axis: the f32 spacing of the coordinates (9.8e-4) is 1.6% of a
/// voxel (h = 0.0625), the plane tolerance stays below h/8 (the former `1e-6·max|coord|` term alone was
/// 0.01 = h/6) and the skip still works, with the rim found in the light's plane.
#[test]
fn segments_leaving_an_area_light_do_not_see_its_own_rim_far_from_the_origin() {
    rim_case([1e4; 3]);
}

/// The plane tolerance: a small fraction of the voxel near the origin, the f32 round-off far from it, and
/// no planar-voxel skip when that round-off is not small against the voxel (coordinates 1e4, f32 spacing
/// 2^-10, against voxels of 0.01: the former `1e-3·h + 1e-6·max|coord|` was 1.001·h there).
#[test]
fn plane_tolerance_stays_a_small_fraction_of_the_voxel() {
    use super::voxels::plane_tolerance;
    let t = plane_tolerance(0.01, 2.0).unwrap();
    assert!(t > 1e-5 && t < 1.1e-5, "{t}");
    // The far rim case: 4 f32 spacings at 1e4 (2^-10 each) plus 1e-3·h, below h/8.
    let t = plane_tolerance(0.0625, 1e4).unwrap();
    assert!((t - (4.0 * 2f64.powi(-10) + 6.25e-5)).abs() < 1e-12, "{t}");
    assert!(t <= 0.0625 / 8.0);
    assert_eq!(plane_tolerance(0.01, 1e4), None);
    assert_eq!(plane_tolerance(0.01, 1e6), None);
    assert_eq!(plane_tolerance(0.01, f64::INFINITY), None);
}

fn rim_case(off: [f64; 3]) {
    use crate::samplers::hash::{mix64, to_unit};
    let shift = Transform::translate(off);
    let light_xf = shift
        .compose(&Transform::translate([0.3, 1.5, -0.2]))
        .compose(&Transform::rotate([0.0, 0.0, 1.0], 30.0).unwrap())
        .compose(&Transform::rotate([0.0, 1.0, 0.0], 20.0).unwrap())
        .compose(&Transform::rotate([1.0, 0.0, 0.0], 90.0).unwrap())
        .compose(&Transform::scale([0.25, 0.25, 0.25]).unwrap());
    let on_light = |u: f64, v: f64| -> Vec3d {
        let p = light_xf.point(vec3(u as f32, v as f32, 0.0));
        [p.x as f64, p.y as f64, p.z as f64]
    };
    for kind in [GridKind::Normal, GridKind::Cone] {
        let light = shape(ShapeKind::Rectangle, fixed(light_xf));
        let mut fl = floor(0.0, 2.0);
        fl.to_world = fixed(shift.compose(&fl.to_world.eval(0.0)));
        let grid = build(vec![light, fl], (0.0, 0.0), kind, 64);
        let h = grid.geom().h;
        assert!((grid.geom().origin[0] - off[0]).abs() < 3.0, "{:?}", grid.geom());
        // Within 0.8 voxel of an edge, in the light's units (half-size 1 ↔ 0.25 scene units).
        let band = 0.8 * h / 0.25;
        let (mut occluded, mut first) = (0, None);
        let n = 2000;
        for i in 0..n {
            let r = |k: u64| to_unit((mix64(i as u64 * 8 + k) >> 16) as u32) as f64;
            let (a, b) = (1.0 - band * r(0), 2.0 * r(1) - 1.0);
            let (u, v) = match i % 4 {
                0 => (a, b),
                1 => (-a, b),
                2 => (b, a),
                _ => (b, -a),
            };
            let o = on_light(u, v);
            let (o, d, l) = seg(o, [off[0] + 2.0 * r(2) - 1.0, off[1], off[2] + 2.0 * r(3) - 1.0]);
            if let Some(w) = grid.occlusion(o, d, l, 0.0) {
                occluded += 1;
                first.get_or_insert(w);
            }
        }
        // In the plane of the light, beside its u = 1 edge: both ends on the plane, the rim occludes.
        let mut in_plane = 0;
        for i in 0..200 {
            let v = -0.9 + 1.8 * i as f64 / 199.0;
            let off = 1.0 + 0.5 * h / 0.25;
            let (o, d, l) = seg(on_light(off, v - 0.6), on_light(off, v + 0.6));
            in_plane += grid.occlusion(o, d, l, 0.0).is_some() as usize;
        }
        println!("{kind:?}: segments leaving the light near its rim reported occluded {occluded} / {n}; in-plane control {in_plane} / 200");
        assert_eq!(occluded, 0, "{kind:?}: the light's own face or rim occludes segments leaving it, e.g. {first:?}");
        assert!(in_plane > 150, "{kind:?}: the rim is not found by segments in its plane: {in_plane} / 200");
    }
}

/// Fig. 4.11: segments leaving a diffuse sphere toward directions above the local horizon (elevation at
/// least 15°, uniform over that solid angle, 4000 segments of length 0.5 from area-uniform points). The
/// normal grid's Gaussian leaks into the tangent plane of these rays (spurious self-occlusion); the cone
/// grid's bi-cone does not. Measured at 32³ (h/r ≈ 1/16): see the printed counts.
#[test]
fn cone_grid_removes_the_self_occlusion_of_the_normal_grid() {
    let sphere = || shape(ShapeKind::Sphere { center: Vec3::ZERO, radius: 1.0 }, fixed(Transform::IDENTITY));
    let normal = build(vec![sphere()], (0.0, 0.0), GridKind::Normal, 32);
    let cone = build(vec![sphere()], (0.0, 0.0), GridKind::Cone, 32);
    let (counts, n) = self_occlusion_counts(&[&normal, &cone], 0.5, |k| {
        // Area-uniform point on the unit sphere.
        let z = 1.0 - 2.0 * k[0];
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = std::f64::consts::TAU * k[1];
        let p = [r * phi.cos(), r * phi.sin(), z];
        (p, p)
    });
    println!("sphere, 32³: segments above the horizon reported occluded: normal grid {} / {n}, cone grid {} / {n}", counts[0], counts[1]);
    assert!(counts[0] as f64 > 0.1 * n as f64, "the normal grid should show self-occlusion: {}", counts[0]);
    assert!((counts[1] as f64) < 0.01 * n as f64, "the cone grid should remove it: {}", counts[1]);
}

/// Counts of segments reported occluded per grid; `surface(u)` gives a point and its unit normal.
fn self_occlusion_counts(
    grids: &[&OcclusionGrid],
    len: f64,
    surface: impl Fn([f64; 2]) -> (Vec3d, Vec3d),
) -> (Vec<usize>, usize) {
    use crate::samplers::hash::{mix64, to_unit};
    let n = 4000;
    let mut counts = vec![0; grids.len()];
    let cos_max = (75f64).to_radians().cos();
    for i in 0..n {
        let r = |k: u64| to_unit((mix64(i as u64 * 8 + k) >> 16) as u32) as f64;
        let (p, nrm) = surface([r(0), r(1)]);
        // Uniform over the cap cos θ ∈ [cos 75°, 1] around the normal.
        let c = 1.0 - r(2) * (1.0 - cos_max);
        let s = (1.0 - c * c).max(0.0).sqrt();
        let phi = std::f64::consts::TAU * r(3);
        let (u, v) = super::sampling::basis(nrm);
        let d = [0, 1, 2].map(|k| c * nrm[k] + s * (phi.cos() * u[k] + phi.sin() * v[k]));
        for (g, cnt) in grids.iter().zip(counts.iter_mut()) {
            if g.occlusion(p, d, len, 0.0).is_some() {
                *cnt += 1;
            }
        }
    }
    (counts, n)
}

/// The bunny (mesh, if the shared scenes are present): the same measurement with segments of three voxels.
/// The bunny has concave regions where occlusion above the horizon is real, so only the ordering is
/// asserted.
#[test]
fn bunny_self_occlusion_counts() {
    let Some(dir) = crate::testing::shared_dir("the bunny mesh") else { return };
    let path = dir.join("scenes/mitsuba-data/common/meshes/bunny.ply");
    let xml = format!(r#"<scene version="3.0.0"><shape type="ply"><string name="filename" value="{}"/></shape></scene>"#, path.display());
    let scene = crate::scene::load_str(&xml, std::path::Path::new("bunny.xml"), &[]).unwrap();
    let normal = build_occlusion_grid(&scene, GridKind::Normal, 64, 3).unwrap();
    let cone = build_occlusion_grid(&scene, GridKind::Cone, 64, 3).unwrap();
    let g = &scene.geometry;
    // Segments of three voxels: the neighbourhood of the surface, where the bunny's convex parts dominate.
    let len = 3.0 * normal.geom().h;
    let (counts, n) = self_occlusion_counts(&[&normal, &cone], len, |k| {
        let ps = g.sample_position(0, 0.0, crate::math::vec2(k[0] as f32, k[1] as f32));
        let nn = ps.n.normalize();
        // Start just off the surface, as a path would.
        let p = ps.p + nn * 1e-4;
        ([p.x as f64, p.y as f64, p.z as f64], [nn.x as f64, nn.y as f64, nn.z as f64])
    });
    println!(
        "bunny, 64³ ({:?} voxels, h {:.4}): segments above the horizon reported occluded: normal grid {} / {n}, cone grid {} / {n}",
        normal.geom().dims,
        normal.geom().h,
        counts[0],
        counts[1]
    );
    assert!(counts[0] > 2 * counts[1], "normal {} vs cone {}", counts[0], counts[1]);
}

/// Same seed, same grid, whatever the number of threads; resolution and parameters are checked.
#[test]
fn build_is_deterministic_and_checks_its_parameters() {
    let shapes = || vec![shape(cube(Vec3::ZERO, 0.5), fixed(Transform::IDENTITY)), floor(-2.0, 3.0)];
    let g = Geometry::build(shapes(), Vec::new(), Vec::new(), (0.0, 0.0));
    let p = GridParams::default();
    let a = build_occlusion_grid_with(&g, GridKind::Cone, 24, 11, &p).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let b = pool.install(|| build_occlusion_grid_with(&g, GridKind::Cone, 24, 11, &p).unwrap());
    assert_eq!(a.stats().occupied_voxels, b.stats().occupied_voxels);
    assert!(a.stats().samples > 10_000 && a.stats().memory_bytes > 0);
    let mut some = 0;
    for i in 0..2000 {
        let r = |k: u64| crate::samplers::hash::to_unit(crate::samplers::hash::mix64(i * 4 + k) as u32) as f64;
        let o = [r(0) * 4.0 - 2.0, r(1) * 2.5 - 2.0, r(2) * 4.0 - 2.0];
        let (o, d, l) = seg(o, [0.0, 0.0, 0.7]);
        let (wa, wb) = (a.occlusion(o, d, l, 0.0), b.occlusion(o, d, l, 0.0));
        assert_eq!(wa, wb);
        some += wa.is_some() as usize;
    }
    assert!(some > 100, "{some}");
    for res in [0, MAX_RESOLUTION + 1, 100_000] {
        let e = build_occlusion_grid_with(&g, GridKind::Normal, res, 1, &p).unwrap_err();
        assert!(e.to_string().contains("resolution"), "{e}");
    }
    let bad = GridParams { samples_per_voxel: f64::NAN, ..p };
    assert!(build_occlusion_grid_with(&g, GridKind::Normal, 8, 1, &bad).is_err());
    assert!(GridKind::parse("cones").is_err());
    assert_eq!(GridKind::parse("cone").unwrap(), GridKind::Cone);
}

/// A shapegroup's cube seen only through an instance translated by +2 in x: the grid finds it at the
/// instance's position and not at the group-space position.
#[test]
fn instanced_shapes_are_sampled_where_the_instance_puts_them() {
    let shapes = vec![shape(cube(Vec3::ZERO, 0.5), fixed(Transform::IDENTITY)), floor(-2.0, 3.0)];
    let inst = vec![(0u32, fixed(Transform::translate([2.0, 0.0, 0.0])))];
    let g = Geometry::build(shapes, vec![vec![0]], inst, (0.0, 0.0));
    let grid = build_occlusion_grid_with(&g, GridKind::Cone, 32, 5, &GridParams::default()).unwrap();
    let geom = grid.geom();
    let z = mid_layer(&geom, 2, 0.5);
    let (o, d, l) = seg([2.0, -1.5, z], [2.0, 1.5, z]);
    let w = grid.occlusion(o, d, l, 0.0).expect("the instanced cube");
    assert!((w.t_min - 1.0).abs() < 2.0 * geom.h && (w.t_max - 2.0).abs() < 2.0 * geom.h, "{w:?}");
    let (o, d, l) = seg([0.0, -1.5, z], [0.0, 1.5, z]);
    assert_eq!(grid.occlusion(o, d, l, 0.0), None, "nothing at the group-space position");
}

/// The march's leaps over empty space change nothing: on a scene with a moving cube (time layers), a
/// static cube and a floor, both grids give the same window, bit for bit, with and without the distance
/// field, for 4000 random segments at random times (every 10th along an axis, every 10th level in one axis,
/// so that every octant and the axes the march does not move along are met); and the field is, per direction
/// octant, the brute-force forward Chebyshev distance (capped) to the voxels that hold a record in any layer.
#[test]
fn leaps_over_empty_space_keep_every_window() {
    for kind in [GridKind::Normal, GridKind::Cone] {
        let shapes = moving_and_still_cubes;
        let a = build(shapes(), (0.0, 1.0), kind, 48);
        let b = build(shapes(), (0.0, 1.0), kind, 48).without_distance_field();
        assert!(a.has_distance_field() && !b.has_distance_field());
        let (mut some, mut n) = (0, 0);
        for i in 0..4000u64 {
            let r = |k: u64| crate::samplers::hash::to_unit(crate::samplers::hash::mix64(i * 8 + k) as u32) as f64;
            let p = [r(0) * 6.4 - 3.2, r(1) * 3.4 - 2.1, r(2) * 6.4 - 3.2];
            let mut q = [r(3) * 6.4 - 3.2, r(4) * 3.4 - 2.1, r(5) * 6.4 - 3.2];
            if i % 10 == 3 {
                q[(i / 10 % 3) as usize] = p[(i / 10 % 3) as usize];
            }
            if i % 10 == 7 {
                let k = (i / 10 % 3) as usize;
                q = [0, 1, 2].map(|a| if a == k { q[a] } else { p[a] });
            }
            let (o, d, l) = seg(p, q);
            let t = r(6);
            let (wa, wb) = (a.occlusion(o, d, l, t), b.occlusion(o, d, l, t));
            assert_eq!(wa, wb, "{kind:?}: segment {i}");
            some += wa.is_some() as usize;
            n += 1;
        }
        assert!(some > 200 && some < n - 200, "{kind:?}: {some} of {n} occluded");
    }
    // The field against brute force.
    let grid = build(vec![shape(cube(vec3(0.5, 1.0, -0.8), 0.4), fixed(Transform::IDENTITY)), floor(-2.0, 3.0)], (0.0, 0.0), GridKind::Normal, 24);
    let Inner::Normal(g) = &grid.inner else { unreachable!() };
    let geom = g.geom;
    let dims = geom.dims;
    let all: Vec<[u32; 3]> = (0..dims[2]).flat_map(|z| (0..dims[1]).flat_map(move |y| (0..dims[0]).map(move |x| [x, y, z]))).collect();
    let occupied: Vec<[u32; 3]> = all.iter().copied().filter(|&c| g.has_record(c)).collect();
    assert!(occupied.len() > 100, "{}", occupied.len());
    let lin = |c: [u32; 3]| ((c[2] as u64 * dims[1] as u64) + c[1] as u64) * dims[0] as u64 + c[0] as u64;
    let field = voxels::octant_field(&geom, &occupied.iter().map(|&c| lin(c)).collect::<Vec<_>>());
    let mut far = [0; 8];
    for &c in &all {
        for o in 0..8 {
            // Signed offsets ahead along each axis of octant o (bit k: toward −k).
            let ahead = |w: [u32; 3]| -> Option<u32> {
                let mut m = 0;
                for k in 0..3 {
                    let off = if (o >> k) & 1 == 1 { c[k] as i64 - w[k] as i64 } else { w[k] as i64 - c[k] as i64 };
                    if off < 0 {
                        return None;
                    }
                    m = m.max(off as u32);
                }
                Some(m)
            };
            let brute = occupied.iter().filter_map(|&w| ahead(w)).min().unwrap_or(15).min(15);
            assert_eq!((field[lin(c) as usize] >> (4 * o)) & 15, brute, "voxel {c:?}, octant {o}");
            far[o] += (brute >= 4) as usize;
        }
    }
    let far = *far.iter().min().unwrap();
    assert!(far > 100, "{far}");
}

/// One axis of the octant field's separable transform is the brute-force `min over j ≥ 0 of max(j, src)` ahead
/// along that axis (capped at 15): random values 0–15 (a third of them 15, as in empty space) on a grid with
/// lines shorter and longer than the 16-voxel window, every axis, both directions.
#[test]
fn octant_field_axis_pass_is_the_one_sided_min_max() {
    let dims = [5u32, 23, 37];
    let [nx, ny, nz] = dims.map(|d| d as usize);
    let src: Vec<u8> = (0..nx * ny * nz)
        .map(|i| {
            let h = crate::samplers::hash::mix64(i as u64 ^ 0xabc);
            if h % 3 == 0 { 15 } else { ((h >> 8) % 16) as u8 }
        })
        .collect();
    let mut lowered = 0;
    for axis in 0..3 {
        for back in [false, true] {
            let out = voxels::forward_min_max(&src, dims, axis, back);
            let stride = [1, nx, nx * ny][axis];
            for v in 0..src.len() {
                let c = [v % nx, v / nx % ny, v / (nx * ny)][axis];
                let room = if back { c } else { dims[axis] as usize - 1 - c };
                let brute = (0..=room).map(|j| src[if back { v - j * stride } else { v + j * stride }].max(j.min(15) as u8)).min().unwrap().min(15);
                assert_eq!(out[v], brute, "axis {axis}, back {back}, voxel {v}");
                lowered += (brute < src[v]) as usize;
            }
        }
    }
    assert!(lowered > 10_000, "the offsets ahead must matter ({lowered})");
}

/// A shared march (`OcclusionField::occlusion_shared`, the tracer's `share_camera_march`): a segment that marches gets
/// `occlusion_between`'s window bit for bit (with and without the distance field, the moving layer included), and so
/// does the same segment again from the kept march. A segment moved by 1e-6 (its ends almost always in the same
/// voxels) at another time is answered from the kept march with its own ray and time layer (with the distance field
/// whatever its layer: the march visits the voxels occupied in any layer; without it only in the same layer): the same
/// window as its own march unless its voxels differ (asserted for 99 % of them, and never empty where its own is not).
#[test]
fn a_shared_march_keeps_the_marching_segments_window() {
    for kind in [GridKind::Normal, GridKind::Cone] {
        let shapes = moving_and_still_cubes;
        for grid in [build(shapes(), (0.0, 1.0), kind, 48), build(shapes(), (0.0, 1.0), kind, 48).without_distance_field()] {
            let mut sh = SharedMarch::default();
            let (mut some, mut near, mut near_equal, mut lost) = (0, 0, 0, 0);
            for i in 0..3000u64 {
                let r = |k: u64| crate::samplers::hash::to_unit(crate::samplers::hash::mix64(i * 8 + k) as u32) as f64;
                let p = [r(0) * 6.4 - 3.2, r(1) * 3.4 - 2.1, r(2) * 6.4 - 3.2];
                let q = [r(3) * 6.4 - 3.2, r(4) * 3.4 - 2.1, r(5) * 6.4 - 3.2];
                let normals = if i % 2 == 0 { [None, None] } else { [Some([0.0, 1.0, 0.0]), None] };
                let (o, d, l) = seg(p, q);
                let t = r(6);
                let exact = grid.occlusion_between(o, d, l, t, normals);
                sh.clear();
                let marched = sh.marched;
                assert_eq!(grid.occlusion_shared(o, d, l, t, normals, &mut sh), exact, "{kind:?}: segment {i}");
                assert_eq!(sh.marched, marched + 1);
                let shared = sh.shared;
                assert_eq!(grid.occlusion_shared(o, d, l, t, normals, &mut sh), exact, "{kind:?}: segment {i} again");
                assert_eq!(sh.shared, shared + 1);
                some += exact.is_some() as usize;
                let (o2, d2, l2) = seg(p.map(|x| x + 1e-6), q.map(|x| x - 1e-6));
                let t2 = r(7);
                let own = grid.occlusion_between(o2, d2, l2, t2, normals);
                let (shared, w) = (sh.shared, grid.occlusion_shared(o2, d2, l2, t2, normals, &mut sh));
                if sh.shared == shared + 1 {
                    near += 1;
                    near_equal += (w == own) as usize;
                    lost += (own.is_some() && w.is_none()) as usize;
                } else {
                    assert_eq!(w, own, "{kind:?}: segment {i} moved to other end voxels marches");
                }
            }
            println!("{kind:?}: {some} occluded, {near} moved segments shared, {near_equal} of them equal, {lost} lost");
            assert!(some > 200, "{kind:?}: {some} occluded");
            // Without the distance field 1 in 8 of the moved segments has its time bin (8 bins).
            let expected = if grid.has_distance_field() { 2900 } else { 250 };
            assert!(near > expected && near_equal * 100 >= near * 99 && lost == 0, "{kind:?}: {near_equal} of {near} equal, {lost} lost");
        }
    }
}
