//! Generates the procedural data of the thesis's test scenes in `scenes/` (figs. 5.9–5.14): the sky
//! environment map of the snooker scene, the helicopter's meshes and the helicopter's background texture,
//! and the curved mirror of the caustic scene (fig. 5.14).
//! The outputs are committed; rerun after changing this file:
//!     cargo run -p covtrace --example thesis_scenes -- scenes
//! Everything is a pure function of the constants below (no randomness), so reruns give the same files.
use covtrace::film::{image_io, ComponentFormat, Image};
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::Path;

type V3 = [f64; 3];

/// Triangle mesh under construction, written as OBJ (positions, normals, faces `v//vn`).
#[derive(Default)]
struct Obj {
    v: Vec<V3>,
    n: Vec<V3>,
    f: Vec<[usize; 3]>,
}

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: V3) -> V3 {
    let l = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    [a[0] / l, a[1] / l, a[2] / l]
}
fn axpy(a: V3, s: f64, d: V3) -> V3 {
    [a[0] + s * d[0], a[1] + s * d[1], a[2] + s * d[2]]
}

impl Obj {
    fn vertex(&mut self, p: V3, n: V3) -> usize {
        self.v.push(p);
        self.n.push(norm(n));
        self.v.len() - 1
    }

    /// Ellipsoid of semi-axes `r` (along x, y, z) around `c`, `nu` × `nv` quads, smooth normals.
    fn ellipsoid(&mut self, c: V3, r: V3, nu: usize, nv: usize) {
        let base = self.v.len();
        for j in 0..=nv {
            let th = PI * j as f64 / nv as f64;
            for i in 0..=nu {
                let ph = 2.0 * PI * i as f64 / nu as f64;
                let d = [th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()];
                let p = [c[0] + r[0] * d[0], c[1] + r[1] * d[1], c[2] + r[2] * d[2]];
                self.vertex(p, [d[0] / r[0], d[1] / r[1], d[2] / r[2]]);
            }
        }
        let row = nu + 1;
        for j in 0..nv {
            for i in 0..nu {
                let (a, b, c2, d) = (base + j * row + i, base + j * row + i + 1, base + (j + 1) * row + i + 1, base + (j + 1) * row + i);
                // Outward: ∂p/∂φ × ∂p/∂θ points out, so (a, a+φ, a+θ) is counter-clockwise.
                if j > 0 {
                    self.f.push([a, b, d]);
                }
                if j + 1 < nv {
                    self.f.push([b, c2, d]);
                }
            }
        }
    }

    /// Capped tube (truncated cone) from `p0` (radius `r0`) to `p1` (radius `r1`), `n` sides.
    fn tube(&mut self, p0: V3, p1: V3, r0: f64, r1: f64, n: usize) {
        let axis = norm(sub(p1, p0));
        let helper = if axis[1].abs() < 0.9 { [0.0, 1.0, 0.0] } else { [1.0, 0.0, 0.0] };
        let e1 = norm(cross(axis, helper));
        let e2 = cross(axis, e1);
        let len = (sub(p1, p0).iter().map(|x| x * x).sum::<f64>()).sqrt();
        let slope = (r0 - r1) / len;
        let ring = |obj: &mut Obj, p: V3, r: f64| -> usize {
            let base = obj.v.len();
            for i in 0..=n {
                let a = 2.0 * PI * i as f64 / n as f64;
                let d = axpy([0.0; 3], a.cos(), e1);
                let d = axpy(d, a.sin(), e2);
                obj.vertex(axpy(p, r, d), axpy(d, slope, axis));
            }
            base
        };
        let b0 = ring(self, p0, r0);
        let b1 = ring(self, p1, r1);
        for i in 0..n {
            self.f.push([b0 + i, b0 + i + 1, b1 + i + 1]);
            self.f.push([b0 + i, b1 + i + 1, b1 + i]);
        }
        for (p, r, dir) in [(p0, r0, -1.0), (p1, r1, 1.0)] {
            let nrm = axpy([0.0; 3], dir, axis);
            let c = self.vertex(p, nrm);
            let base = self.v.len();
            for i in 0..=n {
                let a = 2.0 * PI * i as f64 / n as f64;
                let d = axpy(axpy([0.0; 3], a.cos(), e1), a.sin(), e2);
                self.vertex(axpy(p, r, d), nrm);
            }
            for i in 0..n {
                if dir > 0.0 {
                    self.f.push([c, base + i, base + i + 1]);
                } else {
                    self.f.push([c, base + i + 1, base + i]);
                }
            }
        }
    }

    /// Axis-aligned box of half sizes `h` around `c`, flat normals.
    fn cuboid(&mut self, c: V3, h: V3) {
        for axis in 0..3 {
            for s in [-1.0, 1.0] {
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let mut nrm = [0.0; 3];
                nrm[axis] = s;
                let mut corner = |a: f64, b: f64| {
                    let mut p = c;
                    p[axis] += s * h[axis];
                    p[u] += a * h[u];
                    p[v] += b * h[v];
                    self.vertex(p, nrm)
                };
                let q = [corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)];
                // (e_u × e_v) = e_axis: counter-clockwise seen from outside when s > 0.
                if s > 0.0 {
                    self.f.push([q[0], q[1], q[2]]);
                    self.f.push([q[0], q[2], q[3]]);
                } else {
                    self.f.push([q[0], q[2], q[1]]);
                    self.f.push([q[0], q[3], q[2]]);
                }
            }
        }
    }

    fn write(&self, path: &Path, what: &str) {
        let mut s = format!("# {} (generated by crates/covtrace/examples/thesis_scenes.rs)\n", what);
        for p in &self.v {
            let _ = writeln!(s, "v {:.5} {:.5} {:.5}", p[0], p[1], p[2]);
        }
        for n in &self.n {
            let _ = writeln!(s, "vn {:.4} {:.4} {:.4}", n[0], n[1], n[2]);
        }
        for f in &self.f {
            let _ = writeln!(s, "f {0}//{0} {1}//{1} {2}//{2}", f[0] + 1, f[1] + 1, f[2] + 1);
        }
        std::fs::write(path, s).unwrap_or_else(|e| panic!("{}: {}", path.display(), e));
        println!("wrote {} ({} triangles)", path.display(), self.f.len());
    }
}

/// The toy helicopter (fig. 5.11), about 2.2 units long, standing on y = 0, nose toward +x. The rotor is
/// its own mesh centred on its axis (the y axis) so the scene can spin it with an animated `to_world`.
fn helicopter(dir: &Path) {
    let mut body = Obj::default();
    body.ellipsoid([0.0, 0.42, 0.0], [0.45, 0.27, 0.26], 48, 24);
    body.tube([-0.3, 0.46, 0.0], [-1.15, 0.52, 0.0], 0.085, 0.035, 24);
    body.cuboid([-1.12, 0.64, 0.0], [0.07, 0.13, 0.012]);
    body.cuboid([-0.9, 0.5, 0.0], [0.04, 0.012, 0.16]);
    body.write(&dir.join("helicopter_body.obj"), "helicopter body, tail boom and fins");

    let mut metal = Obj::default();
    for z in [-0.24, 0.24] {
        metal.tube([-0.45, 0.04, z], [0.42, 0.04, z], 0.022, 0.022, 16);
        metal.tube([0.42, 0.04, z], [0.52, 0.1, z], 0.022, 0.018, 16);
        for x in [-0.2, 0.2] {
            metal.tube([x, 0.04, z], [x * 0.8, 0.26, z * 0.6], 0.015, 0.015, 12);
        }
    }
    metal.tube([0.0, 0.66, 0.0], [0.0, 0.78, 0.0], 0.03, 0.025, 16);
    metal.tube([-1.16, 0.6, 0.015], [-1.16, 0.6, 0.06], 0.012, 0.012, 12);
    metal.write(&dir.join("helicopter_skids.obj"), "helicopter skids, struts, mast and tail rotor hub");

    let mut rotor = Obj::default();
    rotor.cuboid([0.0, 0.0, 0.0], [0.85, 0.008, 0.045]);
    rotor.cuboid([0.0, 0.0, 0.0], [0.045, 0.008, 0.85]);
    rotor.ellipsoid([0.0, 0.012, 0.0], [0.06, 0.03, 0.06], 16, 8);
    rotor.write(&dir.join("helicopter_rotor.obj"), "helicopter main rotor, axis = y through the origin");
}

/// The helicopter's background (fig. 5.11): a colourful pattern of discs on stripes with detail at several
/// scales, so that depth of field visibly blurs it. 512² sRGB PNG.
fn background(dir: &Path) {
    let n = 512u32;
    let mut img = Image::new(n, n, vec!["R".into(), "G".into(), "B".into()]);
    for y in 0..n {
        for x in 0..n {
            let (u, v) = ((x as f64 + 0.5) / n as f64, (y as f64 + 0.5) / n as f64);
            let stripe = ((u + v) * 12.0).floor() as i64 % 2 == 0;
            let mut c = if stripe { [0.75, 0.7, 0.55] } else { [0.25, 0.35, 0.55] };
            // An 8×8 lattice of discs whose radius and colour vary by cell.
            let (cu, cv) = ((u * 8.0).floor(), (v * 8.0).floor());
            let (fu, fv) = (u * 8.0 - cu - 0.5, v * 8.0 - cv - 0.5);
            let k = (cu * 8.0 + cv) as usize;
            let r = 0.2 + 0.25 * (((k * 37) % 11) as f64 / 10.0);
            if fu * fu + fv * fv < r * r {
                c = [[0.8, 0.15, 0.1], [0.1, 0.6, 0.2], [0.9, 0.75, 0.1], [0.6, 0.2, 0.7]][(k * 7) % 4];
            }
            img.pixel_mut(x, y).copy_from_slice(&[c[0] as f32, c[1] as f32, c[2] as f32]);
        }
    }
    let path = dir.join("helicopter_background.png");
    image_io::write_image(&path, &img).unwrap_or_else(|e| panic!("{}", e));
    println!("wrote {}", path.display());
}

/// A clear-sky latitude-longitude map for the snooker scene (figs. 5.9–5.10), Mitsuba's `envmap` layout
/// (+y the top row, −z the left edge): a blue gradient brightening toward the horizon, a warm glow around
/// the sun, a sun disc of 1.5° radius at 50° elevation, and a dim ground below the horizon. 256×128,
/// float16 EXR (values up to about 2·10³ in the sun).
fn sky(dir: &Path) {
    let (w, h) = (256u32, 128u32);
    let mut img = Image::new(w, h, vec!["R".into(), "G".into(), "B".into()]);
    let sun_el = 50f64.to_radians();
    let sun_az = 0.6f64;
    let sun = [sun_el.cos() * sun_az.sin(), sun_el.sin(), -sun_el.cos() * sun_az.cos()];
    let sun_radius = 1.5f64.to_radians();
    for row in 0..h {
        let theta = PI * row as f64 / (h - 1) as f64;
        for col in 0..w {
            let u = (col as f64 + 0.5) / w as f64;
            let phi = 2.0 * PI * u;
            // Inverse of u = atan2(d.x, -d.z) / 2π, v = acos(d.y) / π.
            let d = [theta.sin() * phi.sin(), theta.cos(), -theta.sin() * phi.cos()];
            let c = if d[1] >= 0.0 {
                let el = d[1].asin();
                let t = (1.0 - el / (PI / 2.0)).powi(3);
                let zenith = [0.18, 0.32, 0.75];
                let horizon = [0.75, 0.85, 1.0];
                let cos_sun = d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2];
                let glow = 0.6 * ((cos_sun - 1.0) * 12.0).exp();
                let disc = if cos_sun > sun_radius.cos() { 2000.0 } else { 0.0 };
                let mut c = [0.0; 3];
                for k in 0..3 {
                    c[k] = zenith[k] + (horizon[k] - zenith[k]) * t + glow * [1.0, 0.85, 0.6][k] + disc * [1.0, 0.95, 0.85][k];
                }
                c
            } else {
                [0.22, 0.2, 0.17]
            };
            img.pixel_mut(col, row).copy_from_slice(&[c[0] as f32, c[1] as f32, c[2] as f32]);
        }
    }
    let path = dir.join("sky.exr");
    image_io::write_image_as(&path, &img, ComponentFormat::Float16).unwrap_or_else(|e| panic!("{}", e));
    println!("wrote {}", path.display());
}

/// Fig. 5.14's curved mirror: half of an open cylinder of radius 1 about the y axis, from the floor (y = 0)
/// to y = 0.5, over azimuths 90°..270° (the x ≤ 0 half), smooth normals pointing at the axis (the concave
/// side is the mirror). 96 segments around, 4 rows up: the mesh's per-vertex curvature tensors
/// (`geometry::curvature`) give the reflection's curvature, 1 around and 0 along the axis.
fn curved_mirror(dir: &Path) {
    let (segments, rows, height) = (96usize, 4usize, 0.5);
    let mut m = Obj::default();
    let row = segments + 1;
    for j in 0..=rows {
        let y = height * j as f64 / rows as f64;
        for i in 0..=segments {
            let phi = PI * (0.5 + i as f64 / segments as f64);
            m.vertex([phi.cos(), y, phi.sin()], [-phi.cos(), 0.0, -phi.sin()]);
        }
    }
    for j in 0..rows {
        for i in 0..segments {
            let (a, b, c, d) = (j * row + i, j * row + i + 1, (j + 1) * row + i + 1, (j + 1) * row + i);
            // ∂p/∂φ × ∂p/∂y points at the axis: (a, a+φ, a+y) is counter-clockwise seen from the mirror side.
            m.f.push([a, b, d]);
            m.f.push([b, c, d]);
        }
    }
    m.write(&dir.join("fig5_14_mirror.obj"), "fig. 5.14's curved mirror: half cylinder, radius 1, height 0.5, normals toward the axis");
}

fn main() {
    let root = std::env::args().nth(1).unwrap_or_else(|| "scenes".into());
    let root = Path::new(&root);
    for sub in ["meshes", "textures"] {
        std::fs::create_dir_all(root.join(sub)).unwrap_or_else(|e| panic!("{}: {}", root.join(sub).display(), e));
    }
    helicopter(&root.join("meshes"));
    background(&root.join("textures"));
    sky(&root.join("textures"));
    curved_mirror(&root.join("meshes"));
}
