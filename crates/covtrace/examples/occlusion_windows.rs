//! Which occlusion windows make the helicopter rotor's traced image-space frequency (issue 5; results in
//! bench/regions/README.md, "Session 10 (occl10)").
//!
//! For the rotor pixels of `scenes/fig5_11_helicopter.xml` at 160×120 (the pixel's central ray hits the rotor
//! at one of 8 shutter times, within 2 pixels around), traces `paths` covariance paths per pixel with the cone
//! grid 64 (covariance_adaptive's default) through an occlusion field that drops the windows of one class, and
//! prints per class the median traced trace (cycles²/px²) over the pixels and its yy part. Classes: moving
//! occluders (the window's nearest occluder is in a time layer), moving occluders whose edge moves along itself
//! (|ê·v̂| < 0.2), segments with an end on the rotor, windows nearer than 0.01. Then, for the pixels of highest
//! traced yy, every window of their chains: t, d, speed e·v, |v|, the angle between the edge normal and the
//! velocity, the segment's length and whether its ends lie on the rotor.
//!
//! usage: occlusion_windows [paths (256)] [pixels to list (4)]
use covtrace::frequency::covariance::Vec3d;
use covtrace::frequency::grid::{build_occlusion_grid, GridKind, NoOcclusion, OcclusionField, OcclusionWindow};
use covtrace::frequency::tracing::{image_covariance_of, Tracer, TracerOptions};
use covtrace::math::Ray;
use std::sync::Mutex;

type Log = Vec<(Vec3d, Vec3d, f64, f64, OcclusionWindow)>;

/// A class of windows to drop: its name and its test on (origin, end, window).
type Drop = (&'static str, fn(Vec3d, Vec3d, &OcclusionWindow) -> bool);

fn speed_ratio(w: &OcclusionWindow) -> f64 {
    let v = w.velocity;
    let vl = dot(v, v).sqrt();
    if vl > 0.0 { dot(w.edge_normal, v).abs() / vl } else { f64::NAN }
}
fn moving(w: &OcclusionWindow) -> bool {
    dot(w.velocity, w.velocity) > 0.0
}
/// The segment reaches the camera (the lens at (1.3, 1.5, 3.0), aperture 0.05).
fn camera(e: Vec3d) -> bool {
    let c = [e[0] - 1.3, e[1] - 1.5, e[2] - 3.0];
    dot(c, c) < 0.01
}
/// The segment leaves the square light (height 3).
fn light(o: Vec3d) -> bool {
    o[1] > 2.9
}
const DROPS: [Drop; 11] = [
    ("nothing", |_, _, _| false),
    ("moving", |_, _, w| moving(w)),
    ("moving along itself (|ê·v̂| < 0.2)", |_, _, w| moving(w) && speed_ratio(w) < 0.2),
    ("moving, |ê·v̂| ≥ 0.2", |_, _, w| moving(w) && speed_ratio(w) >= 0.2),
    ("camera segment, moving", |_, e, w| camera(e) && moving(w)),
    ("camera segment, still", |_, e, w| camera(e) && !moving(w)),
    ("light segment, moving", |o, _, w| light(o) && moving(w)),
    ("light segment, still", |o, _, w| light(o) && !moving(w)),
    ("other segments", |o, e, _| !light(o) && !camera(e)),
    ("an end on the rotor", |o, e, _| on_rotor(o) || on_rotor(e)),
    ("d < 0.01", |_, _, w| w.distance < 0.01),
];

fn dot(a: Vec3d, b: Vec3d) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Whether `p` lies on the rotor (hub at y 0.79, blades 0.85 long, 0.016 thick; hub ellipsoid 0.03 high).
fn on_rotor(p: Vec3d) -> bool {
    (p[1] - 0.80).abs() < 0.05 && (p[0] * p[0] + p[2] * p[2]).sqrt() < 0.9
}

struct Filtered<'a> {
    inner: &'a dyn OcclusionField,
    drop: Drop,
    log: Option<Mutex<Log>>,
}

impl std::fmt::Debug for Filtered<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.drop.0)
    }
}

impl OcclusionField for Filtered<'_> {
    fn occlusion(&self, o: Vec3d, d: Vec3d, len: f64, time: f64) -> Option<OcclusionWindow> {
        self.occlusion_between(o, d, len, time, [None, None])
    }
    fn occlusion_between(&self, o: Vec3d, d: Vec3d, len: f64, time: f64, n: [Option<Vec3d>; 2]) -> Option<OcclusionWindow> {
        let w = self.inner.occlusion_between(o, d, len, time, n)?;
        let v = w.velocity;
        let vl = dot(v, v).sqrt();
        let end = [o[0] + len * d[0], o[1] + len * d[1], o[2] + len * d[2]];
        let _ = vl;
        let dropped = (self.drop.1)(o, end, &w);
        if let Some(log) = &self.log {
            log.lock().unwrap().push((o, d, len, time, w));
        }
        (!dropped).then_some(w)
    }
}

/// Points spread over the rotor mesh's triangles (spacing about 0.005), in the mesh's frame.
fn rotor_points() -> Vec<Vec3d> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/meshes/helicopter_rotor.obj");
    let text = std::fs::read_to_string(root).expect("rotor mesh");
    let mut vs: Vec<Vec3d> = vec![];
    let mut pts = vec![];
    for line in text.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        match f.first() {
            Some(&"v") => vs.push([1, 2, 3].map(|k| f[k].parse().unwrap())),
            Some(&"f") => {
                let idx: Vec<usize> = f[1..].iter().map(|x| x.split('/').next().unwrap().parse::<usize>().unwrap() - 1).collect();
                for k in 1..idx.len() - 1 {
                    let (a, b, c) = (vs[idx[0]], vs[idx[k]], vs[idx[k + 1]]);
                    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                    let ac = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                    let cr = [ab[1] * ac[2] - ab[2] * ac[1], ab[2] * ac[0] - ab[0] * ac[2], ab[0] * ac[1] - ab[1] * ac[0]];
                    let area = 0.5 * dot(cr, cr).sqrt();
                    let n = ((area / 0.005f64.powi(2)).ceil() as usize).max(3);
                    let m = (n as f64).sqrt().ceil() as usize * 2;
                    for i in 0..m {
                        for j in 0..m - i {
                            let (u, v) = ((i as f64 + 0.33) / m as f64, (j as f64 + 0.33) / m as f64);
                            pts.push([0, 1, 2].map(|q| a[q] + u * ab[q] + v * ac[q]));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    pts
}

const SPIN: f64 = 120.0f64 * std::f64::consts::PI / 180.0;

/// A rotor point at scene time `t` (rotate about y by SPIN·t, right-handed, then up 0.79) and its velocity.
fn rotor_at(p: Vec3d, t: f64) -> (Vec3d, Vec3d) {
    let (s, c) = (SPIN * t).sin_cos();
    let q = [p[0] * c + p[2] * s, p[1] + 0.79, -p[0] * s + p[2] * c];
    (q, [SPIN * q[2], 0.0, -SPIN * q[0]])
}

/// The exact rotor's window on `o + s d` (its surface point nearest to the line, between the ends), if the
/// segment has no end on the rotor and passes within 0.3 of it.
fn exact_rotor(pts: &[Vec3d], o: Vec3d, d: Vec3d, len: f64, time: f64) -> Option<OcclusionWindow> {
    let end = [o[0] + len * d[0], o[1] + len * d[1], o[2] + len * d[2]];
    if on_rotor(o) || on_rotor(end) {
        return None;
    }
    // Cheap reject: the line's distance to the hub > 1.2.
    let hub = [0.0, 0.8, 0.0];
    let rel = [hub[0] - o[0], hub[1] - o[1], hub[2] - o[2]];
    let s = dot(rel, d).clamp(0.0, len);
    let c = [o[0] + s * d[0] - hub[0], o[1] + s * d[1] - hub[1], o[2] + s * d[2] - hub[2]];
    if dot(c, c) > 1.44 {
        return None;
    }
    let mut best: Option<(f64, f64, Vec3d, Vec3d)> = None;
    for &p in pts {
        let (q, v) = rotor_at(p, time);
        let rel = [q[0] - o[0], q[1] - o[1], q[2] - o[2]];
        let s = dot(rel, d);
        if !(s > 0.0 && s < len) {
            continue;
        }
        let w = [rel[0] - s * d[0], rel[1] - s * d[1], rel[2] - s * d[2]];
        let wl = dot(w, w).sqrt();
        if best.map_or(true, |b| wl < b.1) {
            best = Some((s, wl, w, v));
        }
    }
    let (s, wl, w, v) = best?;
    if wl > 0.3 {
        return None;
    }
    let e = w.map(|x| -x / wl.max(1e-12));
    Some(OcclusionWindow { velocity: v, end_velocities: [v, v], ..OcclusionWindow::single(s, wl, e) })
}

/// The union of two windows (nearest occluder, span ends).
fn merge(a: Option<OcclusionWindow>, b: Option<OcclusionWindow>) -> Option<OcclusionWindow> {
    match (a, b) {
        (None, x) | (x, None) => x,
        (Some(a), Some(b)) => {
            let mut m = if b.distance < a.distance {
                OcclusionWindow { t_min: a.t_min, t_max: a.t_max, end_distances: a.end_distances, end_velocities: a.end_velocities, ..b }
            } else {
                a
            };
            if b.t_min < m.t_min {
                m.t_min = b.t_min;
                m.end_distances[0] = b.end_distances[0];
                m.end_velocities[0] = b.end_velocities[0];
            }
            if b.t_max > m.t_max {
                m.t_max = b.t_max;
                m.end_distances[1] = b.end_distances[1];
                m.end_velocities[1] = b.end_velocities[1];
            }
            m.t_min = m.t_min.min(a.t_min);
            m.t_max = m.t_max.max(a.t_max);
            Some(m)
        }
    }
}

/// The grid of the scene without its rotor for the still shapes, and the exact rotor.
struct ExactRotor<'a> {
    still: &'a dyn OcclusionField,
    pts: &'a [Vec3d],
}

impl std::fmt::Debug for ExactRotor<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("exact rotor")
    }
}

impl OcclusionField for ExactRotor<'_> {
    fn occlusion(&self, o: Vec3d, d: Vec3d, len: f64, time: f64) -> Option<OcclusionWindow> {
        self.occlusion_between(o, d, len, time, [None, None])
    }
    fn occlusion_between(&self, o: Vec3d, d: Vec3d, len: f64, time: f64, n: [Option<Vec3d>; 2]) -> Option<OcclusionWindow> {
        merge(self.still.occlusion_between(o, d, len, time, n), exact_rotor(self.pts, o, d, len, time))
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let paths: u32 = args.get(1).map_or(256, |s| s.parse().expect("paths"));
    let list: usize = args.get(2).map_or(4, |s| s.parse().expect("pixels to list"));
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/fig5_11_helicopter.xml");
    let defines: Vec<(String, String)> = [("width", "160"), ("height", "120")].iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let scene = covtrace::scene::load_file(&root, &defines).expect("scene");
    let (w, h) = (160usize, 120usize);
    let mut stats = covtrace::integrators::RayStats::default();
    let hits: Vec<bool> = (0..w * h)
        .map(|i| {
            let f = covtrace::probe::probe_frame(&scene, [(i % w) as u32, (i / w) as u32]).unwrap();
            (0..8).any(|k| {
                let o = covtrace::math::vec3(f.origin[0] as f32, f.origin[1] as f32, f.origin[2] as f32);
                let d = covtrace::math::vec3(f.z[0] as f32, f.z[1] as f32, f.z[2] as f32);
                let ray = Ray::new(o, d, (k as f32 + 0.5) / 8.0);
                scene.intersect(&ray, f.t_min, &mut stats).is_some_and(|si| si.shape == 2)
            })
        })
        .collect();
    let r = 2i64;
    let pixels: Vec<[u32; 2]> = (0..w * h)
        .filter(|&i| {
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            (-r..=r).all(|dy| (-r..=r).all(|dx| {
                let (xx, yy) = (x + dx, y + dy);
                xx >= 0 && yy >= 0 && xx < w as i64 && yy < h as i64 && hits[yy as usize * w + xx as usize]
            }))
        })
        .map(|i| [(i % w) as u32, (i / w) as u32])
        .collect();
    println!("rotor pixels: {}", pixels.len());
    let grid = build_occlusion_grid(&scene, GridKind::Cone, 64, 0).expect("grid");
    let opts = TracerOptions::default();
    let image = |field: &dyn OcclusionField, p: [u32; 2]| {
        let t = Tracer::new(&scene, field, &opts).trace_pixel(p, paths, 1);
        t.cov5.map_or([[0.0; 2]; 2], |m| image_covariance_of(&scene, p, &m))
    };
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let mut full = vec![];
    for drop in DROPS {
        let field = Filtered { inner: &grid, drop, log: None };
        let c: Vec<[[f64; 2]; 2]> = pixels.iter().map(|&p| image(&field, p)).collect();
        let tr: Vec<f64> = c.iter().map(|m| m[0][0] + m[1][1]).collect();
        let yy: Vec<f64> = c.iter().map(|m| m[1][1]).collect();
        let big = yy.iter().filter(|&&y| y > 0.1).count();
        println!("drop {}: median trace {:.4e}, median xx {:.4e}, yy {:.4e}; mean trace {:.4e}; yy > 0.1 at {big} px", drop.0, median(tr.clone()), median(c.iter().map(|m| m[0][0]).collect()), median(yy.clone()), tr.iter().sum::<f64>() / tr.len() as f64);
        if drop.0 == "nothing" {
            full = yy;
        }
    }
    let c: Vec<f64> = pixels.iter().map(|&p| { let m = image(&NoOcclusion, p); m[0][0] + m[1][1] }).collect();
    println!("no occlusion: median trace {:.4e}", median(c));
    let pts = rotor_points();
    println!("rotor points: {}", pts.len());
    // The scene without the rotor (its <shape> block) for the still occluders' grid.
    let xml = std::fs::read_to_string(&root).unwrap();
    let a = xml.find("meshes/helicopter_rotor.obj").unwrap();
    let (start, stop) = (xml[..a].rfind("<shape").unwrap(), a + xml[a..].find("</shape>").unwrap() + "</shape>".len());
    let stripped = format!("{}{}", &xml[..start], &xml[stop..]);
    let bare = covtrace::scene::load_str(&stripped, &root, &defines).expect("scene without the rotor");
    let still = build_occlusion_grid(&bare, GridKind::Cone, 64, 0).expect("grid");
    let exact = ExactRotor { still: &still, pts: &pts };
    let c: Vec<[[f64; 2]; 2]> = pixels.iter().map(|&p| image(&exact, p)).collect();
    println!(
        "still grid + exact rotor: median trace {:.4e}, xx {:.4e}, yy {:.4e}",
        median(c.iter().map(|m| m[0][0] + m[1][1]).collect()),
        median(c.iter().map(|m| m[0][0]).collect()),
        median(c.iter().map(|m| m[1][1]).collect())
    );
    let c: Vec<f64> = pixels.iter().map(|&p| { let m = image(&still, p); m[0][0] + m[1][1] }).collect();
    println!("still grid only (no rotor occluder): median trace {:.4e}", median(c));
    // The grid's moving windows on camera segments against the exact rotor's distance at the same query.
    let mut ratios = vec![];
    let mut along = vec![];
    for &p in pixels.iter().step_by(4) {
        let field = Filtered { inner: &grid, drop: DROPS[0], log: Some(Mutex::new(vec![])) };
        let _ = image(&field, p);
        for (o, d, len, time, w) in field.log.unwrap().into_inner().unwrap() {
            let end = [o[0] + len * d[0], o[1] + len * d[1], o[2] + len * d[2]];
            if !(moving(&w) && camera(end)) {
                continue;
            }
            if let Some(x) = exact_rotor(&pts, o, d, len, time) {
                ratios.push(w.distance / x.distance);
                along.push(speed_ratio(&w));
            }
        }
    }
    let q = |v: &[f64], f: f64| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * f) as usize]
    };
    if !ratios.is_empty() {
        println!(
            "moving camera-segment windows: {} with the exact rotor near; grid d / exact d quartiles {:.3} {:.3} {:.3}, below 0.1: {}",
            ratios.len(),
            q(&ratios, 0.25),
            q(&ratios, 0.5),
            q(&ratios, 0.75),
            ratios.iter().filter(|&&r| r < 0.1).count()
        );
        let frac = |f: &dyn Fn(f64) -> bool| ratios.iter().filter(|&&r| f(r)).count() as f64 / ratios.len() as f64;
        let gm = (ratios.iter().map(|r| r.ln()).sum::<f64>() / ratios.len() as f64).exp();
        let w = ratios.iter().map(|r| 1.0 / (r * r)).sum::<f64>() / ratios.len() as f64;
        println!(
            "  geometric mean {gm:.3}; below 0.5: {:.3}, above 2: {:.3}; mean (exact d / grid d)² (the window's weight ratio) {w:.3}",
            frac(&|r| r < 0.5),
            frac(&|r| r > 2.0)
        );
        let low: Vec<f64> = ratios.iter().zip(&along).filter(|(r, _)| **r < 0.1).map(|(_, a)| *a).collect();
        if !low.is_empty() {
            println!("  of those below 0.1: |ê·v̂| quartiles {:.3} {:.3} {:.3}", q(&low, 0.25), q(&low, 0.5), q(&low, 0.75));
        }
    }
    let mut order: Vec<usize> = (0..pixels.len()).collect();
    order.sort_by(|&a, &b| full[b].total_cmp(&full[a]));
    for &i in order.iter().take(list) {
        let p = pixels[i];
        let field = Filtered { inner: &grid, drop: DROPS[0], log: Some(Mutex::new(vec![])) };
        let m = image(&field, p);
        let log = field.log.unwrap().into_inner().unwrap();
        println!("pixel {p:?}: traced xx {:.3e} xy {:.3e} yy {:.3e}; {} windows", m[0][0], m[0][1], m[1][1], log.len());
        let mut rows: Vec<_> = log.iter().collect();
        rows.sort_by(|a, b| a.4.distance.total_cmp(&b.4.distance));
        for (o, d, len, time, w) in rows.iter().take(12) {
            let v = w.velocity;
            let vl = dot(v, v).sqrt();
            let angle = if vl > 0.0 { (dot(w.edge_normal, v) / vl).clamp(-1.0, 1.0).acos().to_degrees() } else { f64::NAN };
            let end = [o[0] + len * d[0], o[1] + len * d[1], o[2] + len * d[2]];
            let (planes, n) = w.moving_half_planes();
            println!(
                "  t {:.4} d {:.5} (planes {n}: {:?}) |v| {vl:.3} e·v {:.3} angle(e, v) {angle:.1}° len {len:.3} time {time:.3} start {} end {} o {:.3?} dir {:.3?} e {:.3?}",
                w.t_nearest,
                w.distance,
                planes[..n].iter().map(|p| (format!("{:.4}", p.t), format!("{:.5}", p.d), format!("{:.3}", p.speed))).collect::<Vec<_>>(),
                dot(w.edge_normal, v),
                if on_rotor(*o) { "rotor" } else { "-" },
                if on_rotor(end) { "rotor" } else { "-" },
                o,
                d,
                w.edge_normal
            );
        }
    }
}
