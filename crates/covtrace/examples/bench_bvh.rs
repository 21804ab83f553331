//! BVH benchmark (driven by bench/bvh/run.py): loads bunny.ply and all of sponza.serialized,
//! builds our BVH, writes the world-space triangles and two ray sets (pinhole primary rays,
//! cosine-distributed diffuse bounces from the primary hits) as binary files for the Embree
//! side, and measures build time and rays/s with 1 and 2 threads. Prints one JSON object.
//!
//! usage: bench_bvh <shared dir> <out dir> [width [reps]] [--serve]
//! The printed rates are one-thread rates in thread CPU time (best of `reps`). With `--serve`
//! the program then reads commands `scene set query threads passes` (query: intersect or
//! occluded) on stdin, one a line, and answers each with the wall-time rays/s of tracing the set
//! `passes` times on a pool of `threads` threads: run.py interleaves these with Embree's runs.
use covtrace::geometry::{Geometry, Mesh, ShapeDesc, ShapeKind};
use covtrace::math::{offset_ray_origin, vec2, vec3, AnimatedTransform, Frame, Ray, Transform, Vec3};
use covtrace::shapes::{ply, serialized};
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

struct Scene {
    name: &'static str,
    meshes: Vec<Mesh>,
    eye: Vec3,
    target: Vec3,
    up: Vec3,
    fov_x_deg: f32,
}

fn load_scenes(shared: &Path) -> Vec<Scene> {
    let meshes = shared.join("scenes/mitsuba-data/common/meshes");
    let bunny = ply::read(&meshes.join("bunny.ply"), false).expect("bunny.ply");
    let c = bunny.bbox().center();
    let sp = shared.join("scenes/lajolla/sponza/sponza.serialized");
    let n = serialized::count(&sp).expect("sponza.serialized");
    // Every shape of sponza.xml has this to_world.
    let xf = Transform::from_matrix([
        [1.0, 0.0, 0.0, 0.00724],
        [0.0, 1.0, 1.39626e-07, 0.093312],
        [0.0, -1.39626e-07, 1.0, 0.00149],
        [0.0, 0.0, 0.0, 1.0],
    ])
    .expect("matrix");
    let sponza = (0..n)
        .map(|i| {
            let (mut m, _) = serialized::read(&sp, i).expect("sponza mesh");
            m.transform(&xf);
            m
        })
        .collect();
    vec![
        Scene { name: "bunny", meshes: vec![bunny], eye: c + vec3(0.0, 0.0, 0.35), target: c, up: Vec3::Y, fov_x_deg: 40.0 },
        Scene {
            name: "sponza",
            meshes: sponza,
            eye: vec3(14.4499, 6.89415, -1.18547),
            target: vec3(13.4563, 6.78438, -1.15861),
            up: vec3(-0.109708, 0.993957, 0.00374357),
            fov_x_deg: 90.4701,
        },
    ]
}

fn shapes_of(s: &Scene) -> Vec<ShapeDesc> {
    s.meshes
        .iter()
        .map(|m| ShapeDesc {
            kind: ShapeKind::Mesh(Arc::new(m.clone())),
            to_world: AnimatedTransform::fixed(Transform::IDENTITY),
            flip_normals: false,
            face_normals: false,
        })
        .collect()
}

fn primary_rays(s: &Scene, w: usize, h: usize) -> Vec<Ray> {
    let dir = (s.target - s.eye).normalize();
    let right = dir.cross(s.up).normalize();
    let up = right.cross(dir);
    let tx = (s.fov_x_deg.to_radians() * 0.5).tan();
    let ty = tx * h as f32 / w as f32;
    let mut rays = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let sx = (2.0 * (x as f32 + 0.5) / w as f32 - 1.0) * tx;
            let sy = (1.0 - 2.0 * (y as f32 + 0.5) / h as f32) * ty;
            rays.push(Ray::new(s.eye, (dir + right * sx + up * sy).normalize(), 0.0));
        }
    }
    rays
}

fn hash(i: u64) -> f32 {
    let mut x = i.wrapping_mul(0x9E3779B97F4A7C15) ^ 0x5851F42D4C957F2D;
    x ^= x >> 33;
    x = x.wrapping_mul(0xFF51AFD7ED558CCD);
    x ^= x >> 33;
    ((x >> 40) as f32) / (1u64 << 24) as f32
}

fn diffuse_rays(g: &Geometry, primary: &[Ray]) -> Vec<Ray> {
    primary
        .par_iter()
        .enumerate()
        .filter_map(|(i, r)| {
            let h = g.intersect(r)?;
            let si = g.interaction(r, &h);
            let n = if si.ng.dot(si.wi_world) > 0.0 { si.ng } else { -si.ng };
            let u = vec2(hash(2 * i as u64), hash(2 * i as u64 + 1));
            let w = Frame::from_z(n).to_world(covtrace::math::warp::square_to_cosine_hemisphere(u)).normalize();
            Some(Ray::new(offset_ray_origin(si.p, si.ng, w), w, 0.0))
        })
        .collect()
}

fn write_rays(path: &Path, rays: &[Ray]) {
    let mut b = Vec::with_capacity(8 + rays.len() * 32);
    b.extend(b"RAYS");
    b.extend((rays.len() as u32).to_le_bytes());
    for r in rays {
        for v in [r.o.x, r.o.y, r.o.z, r.d.x, r.d.y, r.d.z, r.t_max, 0.0] {
            b.extend(v.to_le_bytes());
        }
    }
    std::fs::write(path, b).expect("write rays");
}

fn write_mesh(path: &Path, meshes: &[Mesh]) {
    let nv: usize = meshes.iter().map(|m| m.positions.len()).sum();
    let nt: usize = meshes.iter().map(|m| m.indices.len()).sum();
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("mesh file"));
    f.write_all(b"MESH").unwrap();
    f.write_all(&(nv as u32).to_le_bytes()).unwrap();
    f.write_all(&(nt as u32).to_le_bytes()).unwrap();
    for m in meshes {
        for p in &m.positions {
            for v in p.to_array() {
                f.write_all(&v.to_le_bytes()).unwrap();
            }
        }
    }
    let mut base = 0u32;
    for m in meshes {
        for t in &m.indices {
            for i in t {
                f.write_all(&(i + base).to_le_bytes()).unwrap();
            }
        }
        base += m.positions.len() as u32;
    }
}

/// Best-of-`reps` rays/s for a query over all rays, in this thread's CPU time (robust when
/// other processes share the machine).
fn measure_cpu(rays: &[Ray], reps: usize, f: &(dyn Fn(&Ray) -> f32 + Sync)) -> (f64, Vec<f32>) {
    let mut best = f64::INFINITY;
    let mut out = vec![0.0f32; rays.len()];
    for _ in 0..reps {
        let t = covtrace::integrators::covariance_adaptive::sampling::thread_seconds();
        for (o, r) in out.iter_mut().zip(rays) {
            *o = f(r);
        }
        best = best.min(covtrace::integrators::covariance_adaptive::sampling::thread_seconds() - t);
    }
    (rays.len() as f64 / best, out)
}

/// Wall-time rays/s of tracing all rays `passes` times on `pool` (chunks of 1024 rays).
fn measure_wall(pool: &rayon::ThreadPool, rays: &[Ray], passes: usize, f: &(dyn Fn(&Ray) -> f32 + Sync)) -> f64 {
    let mut out = vec![0.0f32; rays.len()];
    let t = Instant::now();
    for _ in 0..passes {
        pool.install(|| {
            out.par_chunks_mut(1024).zip(rays.par_chunks(1024)).for_each(|(o, r)| {
                for (o, r) in o.iter_mut().zip(r) {
                    *o = f(r);
                }
            })
        });
    }
    std::hint::black_box(&out);
    (passes * rays.len()) as f64 / t.elapsed().as_secs_f64()
}

fn closest(g: &Geometry) -> impl Fn(&Ray) -> f32 + Sync + '_ {
    move |r| g.intersect(r).map_or(-1.0, |h| h.t)
}

fn any_hit(g: &Geometry) -> impl Fn(&Ray) -> f32 + Sync + '_ {
    move |r| if g.occluded(r) { 1.0 } else { 0.0 }
}

struct Prepared {
    name: &'static str,
    geometry: Geometry,
    sets: Vec<(&'static str, Vec<Ray>)>,
}

/// Answer `scene set query threads passes` lines on stdin until it closes.
fn serve(prepared: &[Prepared]) {
    use std::io::BufRead;
    let pools: Vec<rayon::ThreadPool> =
        (1..=2).map(|n| rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("thread pool")).collect();
    let stdout = std::io::stdout();
    for line in std::io::stdin().lock().lines() {
        let line = line.expect("stdin");
        let t: Vec<&str> = line.split_whitespace().collect();
        let answer = (|| -> Result<f64, String> {
            let [scene, set, query, threads, passes] = t.as_slice() else {
                return Err(format!("expected 'scene set query threads passes', got '{}'", line));
            };
            let p = prepared.iter().find(|p| p.name == *scene).ok_or(format!("no scene {}", scene))?;
            let rays = &p.sets.iter().find(|s| s.0 == *set).ok_or(format!("no ray set {}", set))?.1;
            let threads: usize = threads.parse().map_err(|_| format!("bad thread count {}", threads))?;
            let pool = pools.get(threads.wrapping_sub(1)).ok_or(format!("threads must be 1 or 2, got {}", threads))?;
            let passes: usize = passes.parse().map_err(|_| format!("bad pass count {}", passes))?;
            match *query {
                "intersect" => Ok(measure_wall(pool, rays, passes, &closest(&p.geometry))),
                "occluded" => Ok(measure_wall(pool, rays, passes, &any_hit(&p.geometry))),
                q => Err(format!("unknown query {}", q)),
            }
        })();
        let mut out = stdout.lock();
        match answer {
            Ok(rate) => writeln!(out, "{}", rate).expect("stdout"),
            Err(e) => writeln!(out, "error: {}", e).expect("stdout"),
        }
        out.flush().expect("stdout");
    }
}

fn main() {
    let mut args: Vec<String> = std::env::args().collect();
    let serve_mode = args.iter().any(|a| a == "--serve");
    args.retain(|a| a != "--serve");
    if args.len() < 3 {
        eprintln!("usage: bench_bvh <shared dir> <out dir> [width [reps]] [--serve]");
        std::process::exit(2);
    }
    let shared = PathBuf::from(&args[1]);
    let out = PathBuf::from(&args[2]);
    let width: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(512);
    let reps: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(5);
    std::fs::create_dir_all(&out).expect("out dir");
    let mut results = Vec::new();
    let mut prepared = Vec::new();
    for scene in load_scenes(&shared) {
        let shapes = shapes_of(&scene);
        let mut builds = Vec::new();
        let mut g = None;
        for _ in 0..3 {
            let s = shapes.clone();
            let t = Instant::now();
            let geo = Geometry::build(s, vec![], vec![], (0.0, 1.0));
            builds.push(t.elapsed().as_secs_f64());
            g = Some(geo);
        }
        let g = g.unwrap();
        let build = builds.iter().cloned().fold(f64::INFINITY, f64::min);
        write_mesh(&out.join(format!("{}.mesh", scene.name)), &scene.meshes);
        let primary = primary_rays(&scene, width, width);
        let diffuse = diffuse_rays(&g, &primary);
        let mut sets = serde_json::Map::new();
        for (set, rays) in [("primary", &primary), ("diffuse", &diffuse)] {
            write_rays(&out.join(format!("{}_{}.rays", scene.name, set)), rays);
            let mut entry = serde_json::Map::new();
            entry.insert("rays".into(), rays.len().into());
            let (closest_rate, t) = measure_cpu(rays, reps, &closest(&g));
            let (any_rate, _) = measure_cpu(rays, reps, &any_hit(&g));
            entry.insert("intersect_rays_per_s_1t".into(), closest_rate.into());
            entry.insert("occluded_rays_per_s_1t".into(), any_rate.into());
            let mut b = Vec::with_capacity(t.len() * 4);
            for v in &t {
                b.extend(v.to_le_bytes());
            }
            std::fs::write(out.join(format!("{}_{}.ours_t", scene.name, set)), b).expect("write t");
            entry.insert("hits".into(), t.iter().filter(|&&v| v >= 0.0).count().into());
            sets.insert(set.into(), entry.into());
        }
        let st = g.stats();
        results.push(serde_json::json!({
            "scene": scene.name,
            "triangles": st.triangles,
            "bvh_nodes": st.bvh_nodes,
            "memory_bytes": st.memory_bytes,
            "build_seconds_2t": build,
            "sets": sets,
        }));
        prepared.push(Prepared { name: scene.name, geometry: g, sets: vec![("primary", primary), ("diffuse", diffuse)] });
    }
    // One line, so that a driver can read it before sending commands.
    println!("{}", serde_json::to_string(&serde_json::Value::Array(results)).unwrap());
    std::io::stdout().flush().expect("stdout");
    if serve_mode {
        serve(&prepared);
    }
}
