//! Reconstruction by gathering (eq. 5.8): each pixel is the normalised sum of the samples around it
//! weighted by its own anisotropic Gaussian filter (eq. 5.7 with the corrected factor, TRAP 6).
use crate::frequency::image_space::GaussianFilter;
use crate::math::Color;
use rayon::prelude::*;

/// Samples binned by the pixel they were taken in (film coordinates of the crop window).
#[derive(Clone, Debug, Default)]
pub struct SampleStore {
    pub width: u32,
    pub height: u32,
    /// `offsets[i]..offsets[i + 1]` are pixel i's samples.
    pub offsets: Vec<u32>,
    pub pos: Vec<[f32; 2]>,
    pub value: Vec<Color>,
}

impl SampleStore {
    /// From per-pixel sample lists in row-major order.
    pub fn from_pixels(width: u32, height: u32, pixels: Vec<Vec<([f32; 2], Color)>>) -> SampleStore {
        assert_eq!(pixels.len(), (width * height) as usize);
        let total: usize = pixels.iter().map(|p| p.len()).sum();
        let mut s = SampleStore { width, height, offsets: Vec::with_capacity(pixels.len() + 1), pos: Vec::with_capacity(total), value: Vec::with_capacity(total) };
        s.offsets.push(0);
        for p in pixels {
            for (x, v) in p {
                s.pos.push(x);
                s.value.push(v);
            }
            s.offsets.push(s.pos.len() as u32);
        }
        s
    }

    pub fn count(&self, x: u32, y: u32) -> u32 {
        let i = (y * self.width + x) as usize;
        self.offsets[i + 1] - self.offsets[i]
    }

    pub fn len(&self) -> usize {
        self.pos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
}

/// Filter reach in standard deviations of its widest primal axis (weights beyond are < e^{−4.5}).
pub const FILTER_REACH: f64 = 3.0;

/// Eq. 5.8 for every pixel: `I(p) = Σ h_p(s − p) L(s) / Σ h_p(s − p)` over the samples within
/// `FILTER_REACH` standard deviations (at most `max_radius` pixels). A pixel whose filter reaches no
/// sample (density far below one) widens its search by doubling the radius (up to 4× `max_radius`)
/// with the filter made isotropic at that radius, so every pixel gets a value when samples exist.
pub fn reconstruct(store: &SampleStore, filters: &[GaussianFilter], max_radius: f64) -> Vec<Color> {
    let (w, h) = (store.width as i64, store.height as i64);
    assert_eq!(filters.len(), (w * h) as usize);
    (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..w).map(move |x| {
                let f = &filters[(y * w + x) as usize];
                let c = [x as f64 + 0.5, y as f64 + 0.5];
                let r = f.radius(FILTER_REACH).min(max_radius).max(0.5);
                if let Some(v) = gather(store, c, r, |d| f.weight(d)) {
                    return v;
                }
                let mut r2 = r;
                while r2 < 4.0 * max_radius.max(1.0) {
                    r2 *= 2.0;
                    let s2 = (r2 / FILTER_REACH).powi(2);
                    if let Some(v) = gather(store, c, r2, |d| (-(d[0] * d[0] + d[1] * d[1]) / (2.0 * s2)).exp()) {
                        return v;
                    }
                }
                Color::BLACK
            })
        })
        .collect()
}

fn gather(store: &SampleStore, c: [f64; 2], r: f64, weight: impl Fn([f64; 2]) -> f64) -> Option<Color> {
    let (w, h) = (store.width as i64, store.height as i64);
    let (x0, x1) = (((c[0] - r).floor() as i64).max(0), ((c[0] + r).floor() as i64).min(w - 1));
    let (y0, y1) = (((c[1] - r).floor() as i64).max(0), ((c[1] + r).floor() as i64).min(h - 1));
    let (mut sum, mut wsum) = ([0.0f64; 3], 0.0f64);
    for py in y0..=y1 {
        for px in x0..=x1 {
            let i = (py * w + px) as usize;
            for k in store.offsets[i] as usize..store.offsets[i + 1] as usize {
                let d = [store.pos[k][0] as f64 - c[0], store.pos[k][1] as f64 - c[1]];
                if d[0] * d[0] + d[1] * d[1] > r * r {
                    continue;
                }
                let wt = weight(d);
                let v = store.value[k];
                sum[0] += wt * v.r as f64;
                sum[1] += wt * v.g as f64;
                sum[2] += wt * v.b as f64;
                wsum += wt;
            }
        }
    }
    if wsum > 1e-300 {
        Some(crate::math::color::rgb((sum[0] / wsum) as f32, (sum[1] / wsum) as f32, (sum[2] / wsum) as f32))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frequency::image_space::GaussianFilter;

    fn lcg(s: &mut u64) -> f32 {
        *s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*s >> 40) as f32) / (1u64 << 24) as f32
    }

    /// Samples of `f` at random positions, `n` per pixel.
    fn store_of(w: u32, h: u32, n: impl Fn(u32, u32) -> u32, f: impl Fn(f32, f32) -> f32) -> SampleStore {
        let mut s = 1u64;
        let mut pixels = Vec::new();
        for y in 0..h {
            for x in 0..w {
                pixels.push(
                    (0..n(x, y))
                        .map(|_| {
                            let p = [x as f32 + lcg(&mut s), y as f32 + lcg(&mut s)];
                            (p, Color::splat(f(p[0], p[1])))
                        })
                        .collect(),
                );
            }
        }
        SampleStore::from_pixels(w, h, pixels)
    }

    #[test]
    fn gather_is_the_normalised_filter_sum_of_eq_5_8() {
        let st = store_of(6, 5, |x, y| (x + y) % 3, |x, y| x * 0.3 + y * y * 0.1);
        let sigma = [[0.02, 0.01], [0.01, 0.05]];
        let f = GaussianFilter::new(&sigma, 8.0);
        let out = reconstruct(&st, &vec![f; 30], 100.0);
        // Brute force over every sample of the image (the filter reaches the whole 6×5 image).
        let (x, y) = (2usize, 3usize);
        let c = [x as f64 + 0.5, y as f64 + 0.5];
        let r = f.radius(FILTER_REACH).max(0.5);
        let (mut s, mut ws) = (0.0, 0.0);
        for k in 0..st.len() {
            let d = [st.pos[k][0] as f64 - c[0], st.pos[k][1] as f64 - c[1]];
            if d[0] * d[0] + d[1] * d[1] <= r * r {
                s += f.weight(d) * st.value[k].r as f64;
                ws += f.weight(d);
            }
        }
        assert!(((out[y * 6 + x].r as f64) - s / ws).abs() < 1e-5 * (s / ws).abs().max(1.0));
    }

    #[test]
    fn wide_filters_smooth_noise_and_narrow_filters_keep_an_edge() {
        // A vertical edge at x = 16 with noise. Narrow isotropic filters (σ ≈ 0.3 px) keep the edge
        // within a pixel; wide filters elongated along the edge (σ_y = 4 px, σ_x ≈ 0.3 px) keep it too
        // and reduce the noise; wide isotropic filters blur it.
        let (w, h) = (32u32, 32u32);
        let mut seed = 9u64;
        let noise: Vec<f32> = (0..w * h * 8).map(|_| lcg(&mut seed) - 0.5).collect();
        let cnt = std::cell::Cell::new(0usize);
        let st = store_of(w, h, |_, _| 8, |x, _| {
            let i = cnt.get();
            cnt.set(i + 1);
            (if x < 16.0 { 0.0 } else { 1.0 }) + 0.5 * noise[i]
        });
        let spec = |sx: f64, sy: f64| {
            let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2));
            GaussianFilter::new(&[[k / (sx * sx), 0.0], [0.0, k / (sy * sy)]], 100.0)
        };
        let n = (w * h) as usize;
        let along = reconstruct(&st, &vec![spec(0.3, 4.0); n], 16.0);
        let iso = reconstruct(&st, &vec![spec(4.0, 4.0); n], 16.0);
        let narrow = reconstruct(&st, &vec![spec(0.3, 0.3); n], 16.0);
        let at = |img: &[Color], x: u32| (0..h).map(|y| img[(y * w + x) as usize].r as f64).sum::<f64>() / h as f64;
        assert!(at(&along, 14) < 0.1 && at(&along, 17) > 0.9, "elongated along the edge keeps it");
        assert!(at(&iso, 14) > 0.2 && at(&iso, 17) < 0.8, "isotropic wide blurs it");
        let rms = |img: &[Color]| {
            let v: Vec<f64> = (0..h).map(|y| img[(y * w + 8) as usize].r as f64).collect();
            (v.iter().map(|a| a * a).sum::<f64>() / v.len() as f64).sqrt()
        };
        assert!(rms(&along) < 0.5 * rms(&narrow), "noise {} vs {}", rms(&along), rms(&narrow));
    }

    #[test]
    fn pixels_without_samples_in_reach_borrow_from_farther_ones() {
        let st = store_of(9, 9, |x, y| (x == 4 && y == 4) as u32 * 3, |_, _| 2.5);
        let f = GaussianFilter::new(&[[1.0, 0.0], [0.0, 1.0]], 0.5);
        let out = reconstruct(&st, &vec![f; 81], 2.0);
        assert!(out.iter().all(|c| (c.r - 2.5).abs() < 1e-5), "{:?}", out.iter().map(|c| c.r).collect::<Vec<_>>());
        let empty = SampleStore::from_pixels(2, 2, vec![vec![]; 4]);
        assert!(reconstruct(&empty, &vec![f; 4], 2.0).iter().all(|c| c.r == 0.0));
    }
}
