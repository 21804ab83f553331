//! Occlusion-grid resolution comparison (thesis fig. 5.12; results in bench/grid/): for one scene, per
//! grid kind and resolution, the build time, memory and the error of the occlusion window against exact
//! ray-cast occlusion.
//!
//! Segments: `n` pairs of area-sampled surface points that see each other (exact shadow ray), trimmed to
//! their middle 80% (so neither end lies on a surface). Reference window of a segment: a bundle of rays
//! parallel to it at offsets `r (cos φ u + sin φ v)`, radii `r = R k/K` (K = 24), 32 angles, each cast
//! exactly over the segment's length; hits on the plane of either end's surface (same shape, normal within
//! 1°) are not occluders, as the grids' contract says of the surfaces a path bounces on. The reference
//! distance `d*` is the smallest blocked radius, `t*_min`,
//! `t*_max` the nearest and farthest hit along the segment of the blocked rays, and the reference edge
//! normal the direction opposite to the blocked offsets' mean. `R` is the grid's voxel size `h`, the reach
//! of a grid that only looks at the voxels the segment crosses.
//!
//! Reported per resolution: detection (segments with an occluder within R = h per the reference, found by
//! the grid; segments without one, for which the grid still reports one: the over-estimate of fig. 5.12),
//! and for segments both report, mean |d − d*|, |t_min − t*_min|, |t_max − t*_max| (in voxels) and the mean
//! angle between edge normals.
//!
//! usage: bench_grid <scene.xml> [segments [resolutions...]]   (prints a Markdown table and JSON lines)
use covtrace::frequency::grid::{build_occlusion_grid, GridKind, OcclusionField};
use covtrace::math::{vec2, Ray, Vec3};
use covtrace::samplers::hash::{mix64, to_unit};

type V = [f64; 3];

fn v(p: Vec3) -> V {
    [p.x as f64, p.y as f64, p.z as f64]
}
fn f(p: V) -> Vec3 {
    Vec3 { x: p[0] as f32, y: p[1] as f32, z: p[2] as f32 }
}
fn add(a: V, s: f64, b: V) -> V {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn basis(n: V) -> (V, V) {
    let s = if n[2] >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (s + n[2]);
    let b = n[0] * n[1] * a;
    ([1.0 + s * n[0] * n[0] * a, s * b, -s * n[0]], [b, s + n[1] * n[1] * a, -n[1]])
}

struct Reference {
    d: f64,
    t_min: f64,
    t_max: f64,
    edge: V,
}

/// The surface a segment end lies on: shape and unit normal.
type End = (u32, V);

fn reference(g: &covtrace::geometry::Geometry, seg: &Seg, r_max: f64) -> Option<Reference> {
    let (o, d, len) = (seg.o, seg.d, seg.l);
    let (u, w) = basis(d);
    let (k_r, k_phi) = (24, 32);
    let mut best: Option<Reference> = None;
    let mut mean = [0.0; 3];
    let (mut t_min, mut t_max) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 1..=k_r {
        let r = r_max * k as f64 / k_r as f64;
        for j in 0..k_phi {
            let phi = std::f64::consts::TAU * (j as f64 + 0.5 * (k % 2) as f64) / k_phi as f64;
            let off = add([0.0; 3], r * phi.cos(), u);
            let off = add(off, r * phi.sin(), w);
            let mut ray = Ray::segment(f(add(o, 1.0, off)), f(d), len as f32, 0.0);
            let mut t0 = 0.0;
            let mut hit = None;
            // Walk through hits on the ends' own planes.
            for _ in 0..8 {
                let Some(h) = g.intersect(&ray) else { break };
                let si = g.interaction(&ray, &h);
                let n = v(si.ng);
                let own = seg.ends.iter().any(|e| e.0 == h.shape && dot(e.1, n).abs() > (1f64).to_radians().cos());
                if !own {
                    hit = Some(t0 + h.t as f64);
                    break;
                }
                let step = h.t as f64 + 1e-4 * len;
                t0 += step;
                ray = Ray::segment(f(add(o, 1.0, add(off, t0, d))), f(d), (len - t0).max(0.0) as f32, 0.0);
                if !(t0 < len) {
                    break;
                }
            }
            if let Some(t) = hit {
                t_min = t_min.min(t);
                t_max = t_max.max(t);
                mean = add(mean, 1.0 / r, off);
                if best.is_none() {
                    best = Some(Reference { d: r, t_min: 0.0, t_max: 0.0, edge: [0.0; 3] });
                }
            }
        }
    }
    let mut b = best?;
    let l = dot(mean, mean).sqrt();
    b.edge = if l > 0.0 { mean.map(|x| -x / l) } else { [0.0; 3] };
    b.t_min = t_min;
    b.t_max = t_max;
    Some(b)
}

struct Seg {
    o: V,
    d: V,
    l: f64,
    ends: [End; 2],
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 2 {
        eprintln!("usage: bench_grid <scene.xml> [segments [resolutions...]]");
        std::process::exit(2);
    }
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let res: Vec<u32> = if args.len() > 3 { args[3..].iter().filter_map(|s| s.parse().ok()).collect() } else { vec![16, 32, 64, 128, 256] };
    let scene = covtrace::scene::load_file(std::path::Path::new(&args[1]), &[]).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(1)
    });
    let g = &scene.geometry;
    let bb = g.bbox();
    let extent = bb.extent().max_component() as f64;
    // Area-sampled points on all top-level shapes.
    let shapes: Vec<u32> = (0..g.shape_count() as u32).filter(|&s| !g.is_grouped(s)).collect();
    let areas: Vec<f64> = shapes.iter().map(|&s| g.surface_area(s, 0.0) as f64).collect();
    let total: f64 = areas.iter().sum();
    let point = |k: u64| {
        let r = |j: u64| to_unit((mix64(k * 8 + j) >> 16) as u32);
        let mut x = r(0) as f64 * total;
        let mut s = shapes[shapes.len() - 1];
        for (i, a) in areas.iter().enumerate() {
            if x < *a {
                s = shapes[i];
                break;
            }
            x -= a;
        }
        let ps = g.sample_position(s, 0.0, vec2(r(1), r(2)));
        (v(ps.p), v(ps.n), s)
    };
    let mut segs = Vec::new();
    let mut k = 0u64;
    while segs.len() < n && k < 200 * n as u64 {
        let (p, np, sp) = point(2 * k);
        let (q, nq, sq) = point(2 * k + 1);
        k += 1;
        let dv = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
        let len = dot(dv, dv).sqrt();
        if !(len > 1e-3 * extent) {
            continue;
        }
        let d = dv.map(|x| x / len);
        // The segment leaves one surface and arrives at the other on the same sides (front to front or
        // back to back).
        if !(dot(d, np) * dot(d, nq) < 0.0) {
            continue;
        }
        let (o, l) = (add(p, 0.1 * len, d), 0.8 * len);
        if g.occluded(&Ray::segment(f(o), f(d), l as f32, 0.0)) {
            continue;
        }
        segs.push(Seg { o, d, l, ends: [(sp, np), (sq, nq)] });
    }
    println!("scene {} ({} shapes), {} segments (mean length {:.3}, scene extent {:.3})", args[1], g.shape_count(), segs.len(),
        segs.iter().map(|s| s.l).sum::<f64>() / segs.len().max(1) as f64, extent);
    println!();
    println!("| grid | res | dims | voxel h | build s | memory MB | found / with | false / without | d err (h) | t_min err (h) | t_max err (h) | edge angle ° | query µs |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut json = Vec::new();
    for kind in [GridKind::Normal, GridKind::Cone] {
        for &r in &res {
            let grid = match build_occlusion_grid(&scene, kind, r, 1) {
                Ok(g) => g,
                Err(e) => {
                    eprintln!("{e}");
                    continue;
                }
            };
            let st = grid.stats();
            let h = st.voxel_size;
            let refs: Vec<Option<Reference>> = segs.iter().map(|s| reference(g, s, h)).collect();
            let with = refs.iter().filter(|r| r.is_some()).count();
            let t0 = std::time::Instant::now();
            let wins: Vec<_> = segs.iter().map(|s| grid.occlusion(s.o, s.d, s.l, 0.0)).collect();
            let q_us = t0.elapsed().as_secs_f64() * 1e6 / segs.len().max(1) as f64;
            let (mut found, mut false_pos, mut both) = (0, 0, 0);
            let (mut ed, mut et0, mut et1, mut ang) = (0.0, 0.0, 0.0, 0.0);
            for (w, rf) in wins.iter().zip(&refs) {
                match (w, rf) {
                    (Some(w), Some(rf)) => {
                        found += 1;
                        both += 1;
                        ed += (w.distance - rf.d).abs();
                        et0 += (w.t_min - rf.t_min).abs();
                        et1 += (w.t_max - rf.t_max).abs();
                        ang += dot(w.edge_normal, rf.edge).clamp(-1.0, 1.0).acos().to_degrees();
                    }
                    (Some(_), None) => false_pos += 1,
                    _ => {}
                }
            }
            let b = both.max(1) as f64 * h;
            println!(
                "| {} | {r} | {:?} | {:.4} | {:.3} | {:.1} | {found} / {with} | {false_pos} / {} | {:.4} | {:.4} | {:.4} | {:.1} | {:.2} |",
                kind.name(),
                st.dims,
                st.voxel_size,
                st.build_seconds,
                st.memory_bytes as f64 / 1e6,
                segs.len() - with,
                ed / b,
                et0 / b,
                et1 / b,
                ang * h / b,
                q_us
            );
            json.push(format!(
                r#"{{"grid":"{}","resolution":{r},"build_seconds":{:.4},"memory_bytes":{},"samples":{},"found":{found},"with":{with},"false_positive":{false_pos},"without":{},"d_err":{:.5},"t_min_err":{:.5},"t_max_err":{:.5},"edge_angle_deg":{:.2},"query_us":{:.3}}}"#,
                kind.name(),
                st.build_seconds,
                st.memory_bytes,
                st.samples,
                segs.len() - with,
                ed / b,
                et0 / b,
                et1 / b,
                ang * h / b,
                q_us
            ));
        }
    }
    println!();
    for j in json {
        println!("{j}");
    }
}
