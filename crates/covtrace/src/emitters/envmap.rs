//! `envmap`: an infinitely distant emitter whose radiance comes from a latitude-longitude
//! image, with Mitsuba 3's conventions. Parameters: `filename` (image, required; 8-bit images
//! are sRGB-decoded), `scale` (float, 1), `to_world` (emitter-to-world transform),
//! `mis_compensation` (bool, false: sample by luminance minus its mean, clamped at 0).
//!
//! Mapping (local frame, +y up): a direction v has u = atan2(v.x, -v.z) / 2π and
//! v = acos(v.y) / π, so +y is the top row and -z the left edge. The image is a grid of
//! samples with one extra column repeating the first: rows sit at θ = π·row/(h-1), columns
//! at u = (col + 1/2)/w; lookups interpolate bilinearly between them. Sampling picks a grid
//! cell by (mean luminance of its corners)·sin θ of its centre, uniformly within the cell.
use super::constant::point_at_infinity;
use super::{ray_from_bounding_disk, DirectionSample, Emitter, EmitterRay, RefPoint};
use crate::error::{Error, Result};
use crate::geometry::{Geometry, SurfaceInteraction};
use crate::math::distribution::Distribution2D;
use crate::math::{rgb, vec2, Color, Transform, Vec2, Vec3};
use crate::scene::props::Node;
use crate::textures::bitmap::Quantisation;
use std::f32::consts::PI;
use std::sync::Arc;

pub fn load(node: &Node) -> Result<Arc<dyn Emitter>> {
    let filename = node.string_req("filename")?;
    let path = node.resolve_path(&filename, "filename")?;
    let scale = node.float("scale", 1.0)? as f32;
    let to_world = node.transform_opt("to_world")?.unwrap_or_default();
    let mis_compensation = node.boolean("mis_compensation", false)?;
    node.check_all_used(&["filename", "scale", "to_world", "mis_compensation"])?;
    if !scale.is_finite() {
        return Err(Error::at(&node.loc, format!("envmap: scale must be finite, got {}", scale)));
    }
    let mut img = crate::film::read_image(&path).map_err(|e| e.with_loc(&node.loc))?;
    let quantisation = crate::textures::image_quantisation(&img, false);
    img.linearize_srgb();
    if img.width < 2 || img.height < 3 {
        return Err(Error::at(
            &node.loc,
            format!("envmap '{}': the resolution must be at least 2x3 pixels, got {}x{}", filename, img.width, img.height),
        ));
    }
    let idx = |n: &str| img.channel_index(n);
    let (r, g, b) = match (idx("R"), idx("G"), idx("B")) {
        (Some(r), Some(g), Some(b)) => (r, g, b),
        _ => {
            let y = idx("Y").unwrap_or(0);
            (y, y, y)
        }
    };
    let n = img.num_channels();
    let texels: Vec<Color> = img.data.chunks_exact(n).map(|p| rgb(p[r], p[g], p[b])).collect();
    if texels.iter().any(|c| !c.is_finite()) {
        return Err(Error::at(&node.loc, format!("envmap '{}': the image has NaN or infinite values", filename)));
    }
    Ok(Arc::new(EnvMap::new(img.width, img.height, &texels, scale, to_world, mis_compensation).with_quantisation(quantisation)))
}

#[derive(Debug)]
pub struct EnvMap {
    /// Grid resolution: image width + 1 (periodic column), image height.
    res: [usize; 2],
    /// Linear RGB samples, row-major over `res`.
    data: Vec<Color>,
    pub scale: f32,
    pub to_world: Transform,
    distr: Distribution2D,
    /// Integral of the (scaled) radiance over the sphere, per channel mean.
    flux_per_sr: f32,
    /// Per-tile spectra of the lat-long grid (channel average), computed on first use.
    spectra: std::sync::OnceLock<crate::textures::spectrum::TileSpectra>,
    /// Integer storage of the texels (8/16-bit images), whose rounding noise the spectra remove.
    pub quantisation: Option<Quantisation>,
    /// Every texel has the same colour: no angular content.
    constant: bool,
    /// The floor of `sin θ` in [`EnvMap::angular_spectrum`]'s scale along φ: `sin` of half a row.
    min_sin_theta: f64,
}

impl EnvMap {
    /// From `width` x `height` linear RGB texels, rows top to bottom.
    pub fn new(width: u32, height: u32, texels: &[Color], scale: f32, to_world: Transform, mis_compensation: bool) -> EnvMap {
        let (w, h) = (width as usize, height as usize);
        let res = [w + 1, h];
        let mut data = Vec::with_capacity(res[0] * h);
        for y in 0..h {
            data.extend_from_slice(&texels[y * w..(y + 1) * w]);
            data.push(texels[y * w]);
        }
        let lum: Vec<f32> = data.iter().map(|c| c.luminance().max(0.0)).collect();
        let offset = if mis_compensation {
            let (mut sum, mut min) = (0.0f64, f32::INFINITY);
            for y in 0..h {
                for x in 0..w {
                    sum += lum[y * res[0] + x] as f64;
                    min = min.min(lum[y * res[0] + x]);
                }
            }
            let mean = (sum / (w * h) as f64) as f32;
            if mean - min <= 0.01 * mean { 0.0 } else { mean }
        } else {
            0.0
        };
        // Cells between grid samples: w columns, h - 1 rows.
        let mut cells = Vec::with_capacity(w * (h - 1));
        let mut flux = 0.0f64;
        let cell_solid = (2.0 * PI / w as f32) * (PI / (h - 1) as f32);
        for y in 0..h - 1 {
            let sin_t = ((y as f32 + 0.5) * PI / (h - 1) as f32).sin();
            for x in 0..w {
                let i = y * res[0] + x;
                let corners = [i, i + 1, i + res[0], i + res[0] + 1];
                let l: f32 = corners.iter().map(|&k| (lum[k] - offset).max(0.0)).sum::<f32>() * 0.25;
                // Compensation may zero cells that still emit: keep them faintly sampleable so
                // that estimators relying on this sampling alone (light tracing) stay unbiased.
                let emits = corners.iter().any(|&k| lum[k] > 0.0);
                cells.push(if l > 0.0 { l * sin_t } else if emits { 1e-3 * offset * sin_t } else { 0.0 });
                let mean: f32 = corners.iter().map(|&k| data[k].mean()).sum::<f32>() * 0.25;
                flux += (mean * sin_t * cell_solid) as f64;
            }
        }
        let distr = Distribution2D::new(&cells, w, h - 1);
        let constant = texels.iter().all(|c| *c == texels[0]);
        let spectra = std::sync::OnceLock::new();
        let min_sin_theta = (0.5 * std::f64::consts::PI / (h as f64 - 1.0)).sin();
        EnvMap { res, data, scale, to_world, distr, flux_per_sr: flux as f32 * scale.abs(), spectra, quantisation: None, constant, min_sin_theta }
    }

    /// Marks the texels as decoded from integer storage (see [`Quantisation`]).
    pub fn with_quantisation(mut self, q: Option<Quantisation>) -> EnvMap {
        self.quantisation = q;
        self.spectra = std::sync::OnceLock::new();
        self
    }

    #[inline]
    fn half_texel(&self) -> f32 {
        0.5 / (self.res[0] - 1) as f32
    }

    /// Radiance at texture coordinates uv (bilinear between grid samples), times `scale`.
    pub fn eval_uv(&self, uv: Vec2) -> Color {
        let mut u = uv.x - self.half_texel();
        u -= u.floor();
        // Mitsuba wraps v too, sending the exact south pole (v = 1) to the top row; clamping
        // keeps the bottom row there instead (the two differ on that one direction only).
        let v = uv.y.clamp(0.0, 1.0);
        let x = u * (self.res[0] - 1) as f32;
        let y = v * (self.res[1] - 1) as f32;
        if !(x.is_finite() && y.is_finite()) {
            return Color::BLACK;
        }
        let px = (x as usize).min(self.res[0] - 2);
        let py = (y as usize).min(self.res[1] - 2);
        let (fx, fy) = (x - px as f32, y - py as f32);
        let i = py * self.res[0] + px;
        let w = self.res[0];
        let a = self.data[i] * (1.0 - fx) + self.data[i + 1] * fx;
        let b = self.data[i + w] * (1.0 - fx) + self.data[i + w + 1] * fx;
        (a * (1.0 - fy) + b * fy) * self.scale
    }

    /// Local direction to texture coordinates.
    #[inline]
    pub fn direction_to_uv(d: Vec3) -> Vec2 {
        let u = d.x.atan2(-d.z) * (0.5 / PI);
        // θ = acos(d.y), by atan2 for accuracy near the poles (acos loses half the digits).
        let theta = (d.x * d.x + d.z * d.z).sqrt().atan2(d.y);
        vec2(u - u.floor(), theta / PI)
    }

    /// Texture coordinates to a local direction.
    #[inline]
    pub fn uv_to_direction(uv: Vec2) -> Vec3 {
        let (st, ct) = (uv.y * PI).sin_cos();
        let (sp, cp) = (uv.x * 2.0 * PI).sin_cos();
        Vec3 { x: sp * st, y: ct, z: -cp * st }
    }

    /// Sample a world direction toward the environment: (direction, solid-angle pdf, radiance).
    pub fn sample_world_direction(&self, u: Vec2) -> Option<(Vec3, f32, Color)> {
        let (c, pdf_c) = self.distr.sample(u);
        if !(pdf_c > 0.0) {
            return None;
        }
        let mut uv = vec2(c.x + self.half_texel(), c.y);
        uv.x -= uv.x.floor();
        let sin_t = (uv.y * PI).sin();
        if !(sin_t > 0.0) {
            return None;
        }
        let pdf = pdf_c / (2.0 * PI * PI * sin_t);
        let d = self.to_world.vector(Self::uv_to_direction(uv)).normalize();
        Some((d, pdf, self.eval_uv(uv)))
    }

    /// Solid-angle density of `sample_world_direction` for world direction `d`.
    pub fn pdf_world_direction(&self, d: Vec3) -> f32 {
        let l = self.to_world.inverse_vector(d).normalize();
        self.pdf_local(l, Self::direction_to_uv(l))
    }

    /// [`EnvMap::radiance`] and [`EnvMap::pdf_world_direction`] of `d`, the texel found once.
    pub fn radiance_with_pdf(&self, d: Vec3) -> (Color, f32) {
        let l = self.to_world.inverse_vector(d).normalize();
        let uv = Self::direction_to_uv(l);
        (self.eval_uv(uv), self.pdf_local(l, uv))
    }

    /// The density at local direction `l` whose texture coordinates are `uv`.
    #[inline]
    fn pdf_local(&self, l: Vec3, uv: Vec2) -> f32 {
        let mut x = uv.x - self.half_texel();
        x -= x.floor();
        let sin_t = (l.x * l.x + l.z * l.z).sqrt();
        if !(sin_t > 0.0) {
            return 0.0;
        }
        self.distr.pdf(vec2(x, uv.y)) / (2.0 * PI * PI * sin_t)
    }

    /// Per-tile spectra (`textures::spectrum::TILE` grid samples per tile, cycles² per sample², seen through
    /// the bilinear lookup, the quantisation floor of 8/16-bit data removed) of the lat-long grid: periodic
    /// in u, clamped at the poles. Built once (the tracer builds it with its emitter models).
    pub fn tile_spectra(&self) -> &crate::textures::spectrum::TileSpectra {
        use crate::textures::spectrum::{tent_response, TileSpectra};
        self.spectra.get_or_init(|| {
            let (w, h) = (self.res[0] - 1, self.res[1]);
            let at = |x: i64, y: i64| self.data[y.clamp(0, h as i64 - 1) as usize * self.res[0] + x.rem_euclid(w as i64) as usize];
            let texel = |x: i64, y: i64| {
                let c = at(x, y);
                ((c.r + c.g + c.b) / 3.0) as f64
            };
            let noise = |x: i64, y: i64| self.quantisation.map_or(0.0, |q| q.average_variance(at(x, y)));
            TileSpectra::compute_with_noise(w, h, true, false, texel, noise, tent_response)
        })
    }

    /// Radiance arriving from world direction `d` (toward the environment).
    pub fn radiance(&self, d: Vec3) -> Color {
        let l = self.to_world.inverse_vector(d).normalize();
        self.eval_uv(Self::direction_to_uv(l))
    }
}

impl Emitter for EnvMap {
    fn sample_direction(&self, geom: &Geometry, r: &RefPoint, u: Vec2) -> Option<(DirectionSample, Color)> {
        let (d, pdf, le) = self.sample_world_direction(u)?;
        let (p, dist) = point_at_infinity(geom, r.p, d);
        let ds = DirectionSample { p, n: Vec3::ZERO, uv: Vec2::default(), d, dist, pdf, delta: false };
        Some((ds, le / pdf))
    }
    fn pdf_direction(&self, _: &Geometry, _: &RefPoint, ds: &DirectionSample) -> f32 {
        self.pdf_world_direction(ds.d)
    }
    fn eval(&self, _: &SurfaceInteraction) -> Color {
        Color::BLACK
    }
    fn eval_environment(&self, d: Vec3) -> Color {
        self.radiance(d)
    }
    fn eval_environment_with_pdf(&self, _: &Geometry, _: &RefPoint, ds: &DirectionSample) -> (Color, f32) {
        self.radiance_with_pdf(ds.d)
    }
    fn is_environment(&self) -> bool {
        true
    }
    fn is_delta(&self) -> bool {
        false
    }
    fn power(&self, geom: &Geometry) -> f32 {
        let b = geom.bbox();
        let r = if b.is_valid() { b.extent().length() * 0.5 } else { 1.0 };
        PI * r * r * self.flux_per_sr
    }
    fn sample_ray(&self, geom: &Geometry, time: f32, u_pos: Vec2, u_dir: Vec2) -> Option<EmitterRay> {
        let (v, pdf, le) = self.sample_world_direction(u_dir)?;
        let (ray, area) = ray_from_bounding_disk(geom, -v, u_pos, time);
        Some(EmitterRay { ray, weight: le * (area / pdf) })
    }
    /// The map's local spectrum around `d` (windowed FFT per tile of the lat-long grid, bilinear between
    /// tiles) in tangent units: a tangent offset `δ_φ` along `e_φ` moves u by `δ_φ/(2π sin θ)` and `δ_θ`
    /// along `e_θ` moves v by `δ_θ/π`, so with `A = diag(w/(2π sin θ), (h−1)/π)` (grid samples per unit
    /// tangent) `Σ = Aᵀ Σ_grid A` in the basis `(e_φ, e_θ)` carried to the world by `to_world`. The window
    /// is `TILE/2` grid samples: its angular size shrinks by `sin θ` in φ towards the poles (sin θ is
    /// floored at half a row). Inside a bright disc (the sun) this is the disc's content at the tile's scale,
    /// where the log-radiance is flat. None for a constant map.
    fn angular_spectrum(&self, d: Vec3) -> Option<super::TangentSpectrum> {
        if self.constant {
            return None;
        }
        let l = self.to_world.inverse_vector(d).normalize();
        let uv = Self::direction_to_uv(l);
        let (w, h) = ((self.res[0] - 1) as f64, self.res[1] as f64);
        let x = (uv.x as f64 - 0.5 / w).rem_euclid(1.0) * w;
        let y = uv.y as f64 * (h - 1.0);
        // Grid sample i sits at integer coordinates: tile lookups take texel i as [i, i + 1).
        let local = self.tile_spectra().lookup(x + 0.5, y + 0.5);
        let (phi, theta) = (uv.x as f64 * 2.0 * std::f64::consts::PI, uv.y as f64 * std::f64::consts::PI);
        let sin_t = theta.sin().max(self.min_sin_theta);
        let cov = diagonal_congruence(&local.cov, [w / (2.0 * std::f64::consts::PI * sin_t), (h - 1.0) / std::f64::consts::PI]);
        let (sp, cp) = (phi.sin() as f32, phi.cos() as f32);
        let (st, ct) = (theta.sin() as f32, theta.cos() as f32);
        let e_phi = Vec3 { x: cp, y: 0.0, z: sp };
        let e_theta = Vec3 { x: sp * ct, y: -st, z: -cp * ct };
        let s = self.to_world.vector(e_phi).normalize();
        let t = self.to_world.vector(e_theta).normalize();
        Some(super::TangentSpectrum { cov, s, t })
    }
}

/// `Aᵀ Σ A` for `A = diag(a)`: [`crate::frequency::linalg::congruence`] of the diagonal matrix without its zero
/// products, bit for bit for finite entries (its sums start at `+0`, a skipped or zero term adds a signed zero, and
/// the off-diagonal is symmetrised as there; test `diagonal_congruence_is_the_generic_one_bit_for_bit`).
#[inline]
fn diagonal_congruence(s: &[[f64; 2]; 2], a: [f64; 2]) -> [[f64; 2]; 2] {
    let c = |i: usize, j: usize| 0.0 + a[i] * (0.0 + s[i][j] * a[j]);
    let off = 0.5 * (c(0, 1) + c(1, 0));
    [[c(0, 0), off], [off, c(1, 1)]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::warp::{square_to_uniform_sphere, UNIFORM_SPHERE_PDF};

    /// Oracle: the generic congruence with the diagonal matrix, on 5000 random 2×2 matrices (symmetric and not, over
    /// twelve decades, with ±0 entries) and positive scales: equal bit for bit.
    #[test]
    fn diagonal_congruence_is_the_generic_one_bit_for_bit() {
        let mut rnd = crate::frequency::linalg::test_rnd(41u64);
        for case in 0..5000 {
            let mut entry = |k: usize| match (case + k) % 7 {
                0 => 0.0,
                1 => -0.0,
                _ => rnd() * 10f64.powf(12.0 * (rnd() + 0.5) - 6.0),
            };
            let mut s = [[entry(0), entry(1)], [entry(2), entry(3)]];
            if case % 2 == 0 {
                s[1][0] = s[0][1];
            }
            let a = [10f64.powf(4.0 * (rnd() + 0.5) - 2.0), 10f64.powf(4.0 * (rnd() + 0.5) - 2.0)];
            let generic = crate::frequency::linalg::congruence(&s, &[[a[0], 0.0], [0.0, a[1]]]);
            let fast = diagonal_congruence(&s, a);
            assert_eq!(fast.map(|r| r.map(f64::to_bits)), generic.map(|r| r.map(f64::to_bits)), "case {case}: {s:?} {a:?}");
        }
    }

    fn rnd(k: u64) -> f32 {
        crate::samplers::hash::to_unit(crate::samplers::hash::mix64(k ^ 0xe17) as u32)
    }

    /// A 8x5 map: distinct texel colours, one bright texel, one black row segment.
    fn test_map(to_world: Transform) -> (EnvMap, Vec<Color>) {
        let (w, h) = (8u32, 5u32);
        let mut t = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let v = 0.2 + 0.1 * x as f32 + 0.3 * y as f32;
                t.push(if y >= 3 && x < 3 { Color::BLACK } else { rgb(v, 0.5 * v, 1.0) });
            }
        }
        t[(1 * w + 5) as usize] = rgb(40.0, 30.0, 20.0);
        (EnvMap::new(w, h, &t, 2.0, to_world, false), t)
    }

    #[test]
    fn uv_mapping_hand_cases() {
        let uv = EnvMap::direction_to_uv(Vec3::Y);
        assert!(uv.y.abs() < 1e-6, "+y is the top row");
        let uv = EnvMap::direction_to_uv(-Vec3::Y);
        assert!((uv.y - 1.0).abs() < 1e-6, "-y is the bottom row");
        // -z: atan2(0, 1) = 0, the left edge, on the horizon.
        let uv = EnvMap::direction_to_uv(Vec3 { x: 0.0, y: 0.0, z: -1.0 });
        assert!(uv.x.abs() < 1e-6 && (uv.y - 0.5).abs() < 1e-6);
        // +x: atan2(1, 0) = π/2, a quarter of the way across.
        let uv = EnvMap::direction_to_uv(Vec3::X);
        assert!((uv.x - 0.25).abs() < 1e-6);
        // +z: half way; -x: three quarters.
        assert!((EnvMap::direction_to_uv(Vec3::Z).x - 0.5).abs() < 1e-6);
        assert!((EnvMap::direction_to_uv(-Vec3::X).x - 0.75).abs() < 1e-6);
        for k in 0..200 {
            let d = square_to_uniform_sphere(vec2(rnd(2 * k), rnd(2 * k + 1)));
            let back = EnvMap::uv_to_direction(EnvMap::direction_to_uv(d));
            assert!((back - d).length() < 1e-4, "{:?} -> {:?}", d, back);
        }
    }

    #[test]
    fn lookup_hits_texel_values_at_grid_points() {
        let (m, t) = test_map(Transform::default());
        let (w, h) = (8usize, 5usize);
        // Row y sits at v = y/(h-1); column x at u = (x + 1/2)/w; scale 2.
        for y in 0..h {
            for x in 0..w {
                let uv = vec2((x as f32 + 0.5) / w as f32, y as f32 / (h - 1) as f32);
                let c = m.eval_uv(uv);
                let e = t[y * w + x] * 2.0;
                assert!((c - e).max_component().abs() < 1e-4 && (e - c).max_component() < 1e-4, "{} {}: {:?} vs {:?}", x, y, c, e);
            }
        }
        // Half way between the last and the first column wraps around.
        let c = m.eval_uv(vec2(0.0, 0.25));
        let e = (t[w] + t[w + w - 1]) * 0.5 * 2.0;
        assert!((c.r - e.r).abs() < 1e-4 && (c.b - e.b).abs() < 1e-4);
        // The top row maps from +y.
        let top = m.radiance(Vec3::Y);
        let row0_at_u = m.eval_uv(vec2(EnvMap::direction_to_uv(Vec3::Y).x, 0.0));
        assert!((top.r - row0_at_u.r).abs() < 1e-5);
        // Directions to grid points, through `radiance` (identity to_world), exact to f32.
        for (x, y) in [(0usize, 1usize), (5, 1), (7, 2), (2, 3)] {
            let d = EnvMap::uv_to_direction(vec2((x as f32 + 0.5) / w as f32, y as f32 / (h - 1) as f32));
            let c = m.radiance(d);
            assert!((c.r - 2.0 * t[y * w + x].r).abs() < 1e-3 * c.r.max(1.0), "{} {}: {:?}", x, y, c);
        }
    }

    /// eval/pdf against the sphere integral of the radiance estimated independently with
    /// uniform sphere sampling; both estimators have their standard errors computed, and the
    /// difference must be within 4.5 combined standard errors (two-sided, ~99.999%).
    #[test]
    fn importance_sampling_is_unbiased() {
        let rot = Transform::rotate([0.3, 1.0, 0.2], 37.0).unwrap();
        let (m, _) = test_map(rot);
        let n = 400_000u64;
        let (mut s1, mut s2, mut q1, mut q2) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let (mut pdf_mismatch, mut radiance_mismatch) = (0u64, 0u64);
        for k in 0..n {
            let u = vec2(rnd(4 * k), rnd(4 * k + 1));
            let Some((d, pdf, le)) = m.sample_world_direction(u) else {
                assert_eq!(u.y, 0.0, "no sample for {:?}", u);
                continue;
            };
            // Round-off in the rotation can move a direction across a cell edge, where the
            // piecewise-constant density jumps: allow that for a tiny fraction of samples.
            if (m.pdf_world_direction(d) - pdf).abs() > 2e-3 * pdf {
                pdf_mismatch += 1;
            }
            let lr = m.radiance(d);
            // Likewise near the poles, where u is ill-conditioned; the identity-transform round
            // trip is checked at grid points in `lookup_hits_texel_values_at_grid_points`.
            if (lr.r - le.r).abs() > 1e-3 * le.r.max(1.0) {
                radiance_mismatch += 1;
            }
            let x = (le.r / pdf) as f64;
            s1 += x;
            q1 += x * x;
            let d2 = square_to_uniform_sphere(vec2(rnd(4 * k + 2), rnd(4 * k + 3)));
            let y = (m.radiance(d2).r / UNIFORM_SPHERE_PDF) as f64;
            s2 += y;
            q2 += y * y;
        }
        assert!(pdf_mismatch * 10_000 < n, "{} pdf mismatches", pdf_mismatch);
        assert!(radiance_mismatch * 10_000 < n, "{} radiance mismatches", radiance_mismatch);
        let nf = n as f64;
        let (m1, m2) = (s1 / nf, s2 / nf);
        let v1 = (q1 / nf - m1 * m1) / nf;
        let v2 = (q2 / nf - m2 * m2) / nf;
        let z = (m1 - m2) / (v1 + v2).sqrt();
        assert!(z.abs() < 4.5, "importance {} vs uniform {} (z = {})", m1, m2, z);
        // Importance sampling should do much better than uniform on this peaked map.
        assert!(v1 < v2, "variance {} vs {}", v1, v2);
    }

    /// The density integrates to one over the sphere (uniform-sphere Monte Carlo, 4.5 σ).
    #[test]
    fn pdf_integrates_to_one() {
        let (m, _) = test_map(Transform::default());
        let n = 200_000u64;
        let (mut s, mut q) = (0.0f64, 0.0f64);
        for k in 0..n {
            let d = square_to_uniform_sphere(vec2(rnd(2 * k + 7), rnd(2 * k + 8)));
            let x = (m.pdf_world_direction(d) / UNIFORM_SPHERE_PDF) as f64;
            s += x;
            q += x * x;
        }
        let mean = s / n as f64;
        let se = ((q / n as f64 - mean * mean) / n as f64).sqrt();
        assert!((mean - 1.0).abs() < 4.5 * se, "integral {} ± {}", mean, se);
    }

    /// Rows 3 and 4 are black for columns 0..3, so the cells between them for columns 0..2
    /// have only black corners: directions there have zero radiance and are never sampled.
    #[test]
    fn black_region_is_never_sampled() {
        let (m, _) = test_map(Transform::default());
        let inside = EnvMap::uv_to_direction(vec2((1.5 + 0.5) / 8.0, 3.5 / 4.0));
        assert!(m.radiance(inside).is_black());
        assert_eq!(m.pdf_world_direction(inside), 0.0);
        for k in 0..20000u64 {
            let u = vec2(rnd(2 * k), rnd(2 * k + 1));
            // u.y = 0 lands exactly on the north pole (sin θ = 0): no sample, as Mitsuba's
            // zero weight there.
            let Some((_, pdf, le)) = m.sample_world_direction(u) else {
                assert_eq!(m.distr.sample(u).0.y, 0.0, "no sample for {:?}", u);
                continue;
            };
            assert!(!le.is_black() && pdf > 0.0, "sampled a black direction");
        }
    }

    /// Bad input gives errors naming the problem, never a panic.
    #[test]
    fn load_errors() {
        let dir = std::env::temp_dir().join(format!("covtrace-envmap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let small = dir.join("small.exr");
        let img = crate::film::Image { width: 2, height: 2, channels: vec!["R".into(), "G".into(), "B".into()], data: vec![1.0; 12], srgb: false };
        crate::film::write_image(&small, &img).unwrap();
        let ok = dir.join("ok.exr");
        let img = crate::film::Image { width: 4, height: 3, channels: vec!["R".into(), "G".into(), "B".into()], data: vec![0.5; 36], srgb: false };
        crate::film::write_image(&ok, &img).unwrap();
        let load = |inner: &str| {
            let xml = format!(r#"<scene version="3.0.0"><emitter type="envmap">{}</emitter></scene>"#, inner);
            crate::scene::load_str(&xml, &dir.join("s.xml"), &[])
        };
        let e = load("").unwrap_err().to_string();
        assert!(e.contains("filename"), "{}", e);
        let e = load(r#"<string name="filename" value="small.exr"/>"#).unwrap_err().to_string();
        assert!(e.contains("2x3"), "{}", e);
        let e = load(r#"<string name="filename" value="missing.exr"/>"#).unwrap_err().to_string();
        assert!(e.contains("missing.exr"), "{}", e);
        let e = load(r#"<string name="filename" value="ok.exr"/><float name="bogus" value="1"/>"#).unwrap_err().to_string();
        assert!(e.contains("bogus"), "{}", e);
        let s = load(r#"<string name="filename" value="ok.exr"/><float name="scale" value="2"/>"#).unwrap();
        assert_eq!(s.environment.len(), 1);
        // A constant 0.5 map scaled by 2 reads 1 everywhere.
        let c = s.eval_environment(crate::math::vec3(0.3, -0.5, 0.8).normalize());
        assert!((c.r - 1.0).abs() < 1e-6 && (c.b - 1.0).abs() < 1e-6, "{:?}", c);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
