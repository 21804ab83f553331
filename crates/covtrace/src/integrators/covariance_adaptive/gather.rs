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
    /// Per pixel: mean sample position and sum of values (for wide filters, see [`reconstruct`]).
    pub mean_pos: Vec<[f64; 2]>,
    pub sum: Vec<[f64; 3]>,
}

impl SampleStore {
    /// From per-pixel sample lists in row-major order.
    pub fn from_pixels(width: u32, height: u32, pixels: Vec<Vec<([f32; 2], Color)>>) -> SampleStore {
        assert_eq!(pixels.len(), (width * height) as usize);
        let total: usize = pixels.iter().map(|p| p.len()).sum();
        let n = pixels.len();
        let mut s = SampleStore {
            width,
            height,
            offsets: Vec::with_capacity(n + 1),
            pos: Vec::with_capacity(total),
            value: Vec::with_capacity(total),
            mean_pos: Vec::with_capacity(n),
            sum: Vec::with_capacity(n),
        };
        s.offsets.push(0);
        for p in pixels {
            let (mut mp, mut sum) = ([0.0f64; 2], [0.0f64; 3]);
            for &(x, v) in &p {
                mp[0] += x[0] as f64;
                mp[1] += x[1] as f64;
                sum[0] += v.r as f64;
                sum[1] += v.g as f64;
                sum[2] += v.b as f64;
                s.pos.push(x);
                s.value.push(v);
            }
            let k = p.len().max(1) as f64;
            s.mean_pos.push([mp[0] / k, mp[1] / k]);
            s.sum.push(sum);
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
/// Filters whose narrowest primal standard deviation is at least this many pixels weigh each pixel's
/// samples at their mean position (positions within a pixel then differ by at most half a deviation):
/// one weight per pixel instead of one per sample.
pub const AGGREGATE_MIN_STD: f64 = 1.0;

/// A reconstruction filter is kept where the gathered value agrees with the pixel's own samples' mean
/// within this many standard deviations of their difference (3: a consistent filter is narrowed with
/// probability ≈ 0.3% for Gaussian noise).
pub const CONSISTENCY_Z: f64 = 3.0;
/// Own samples a pixel needs before its filter is checked (below, the sample variance is too unreliable
/// for the test: with 2 samples it is below a tenth of the true one 8% of the time).
pub const CONSISTENCY_MIN_SAMPLES: f64 = 8.0;

/// Eq. 5.8 for every pixel: `I(p) = Σ h_p(s − p) L(s) / Σ h_p(s − p)` over the samples within
/// `FILTER_REACH` standard deviations (at most `max_radius` pixels) taken in pixels of p's region (see
/// `regions`; `None`: one region) and always p's own samples. A pixel whose filter reaches no sample
/// (density far below one) widens its search by doubling the radius (up to 4× `max_radius`) with the
/// filter made isotropic at that radius and regions ignored, so every pixel gets a value when samples
/// exist.
pub fn reconstruct(store: &SampleStore, filters: &[GaussianFilter], max_radius: f64, regions: Option<&[u32]>) -> Vec<Color> {
    reconstruct_with_variance(store, filters, max_radius, regions, None).into_iter().map(|(c, _)| c).collect()
}

/// [`reconstruct`] and, given the variance of one sample's luminance in each pixel, the variance of each
/// reconstructed luminance `Σ w_s² σ²_q(s) / (Σ w_s)²` (0 without `sample_variance`).
///
/// With `sample_variance`, each filter is also checked a posteriori: the analysis predicts a spectrum
/// from a few paths, and where it under-estimates the frequency (a highlight of an unresolved light, an
/// edge the grid misses) the filter averages in samples of a different signal. The pixel's own samples
/// are an unbiased estimate of its value, so a gathered value farther from their mean than
/// [`CONSISTENCY_Z`] standard deviations of the difference rejects the filter: it is narrowed to half its
/// deviation, twice, and then replaced by the pixel's own mean (a box filter). The more samples a pixel
/// has, the sharper the test, so the estimate converges to the pixel integral as the budget grows.
pub fn reconstruct_with_variance(
    store: &SampleStore,
    filters: &[GaussianFilter],
    max_radius: f64,
    regions: Option<&[u32]>,
    sample_variance: Option<&[f64]>,
) -> Vec<(Color, f64)> {
    let (w, h) = (store.width as i64, store.height as i64);
    assert_eq!(filters.len(), (w * h) as usize);
    (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..w).map(move |x| {
                let i = (y * w + x) as usize;
                let c = [x as f64 + 0.5, y as f64 + 0.5];
                let region = regions.map(|rg| (rg, rg[i]));
                let with = |f: &GaussianFilter| {
                    let r = f.radius(FILTER_REACH).min(max_radius).max(0.5);
                    let (l, _) = crate::frequency::linalg::sym_eigen(&f.primal_covariance());
                    let aggregate = l[1].min(l[0]) >= AGGREGATE_MIN_STD * AGGREGATE_MIN_STD;
                    gather(store, c, r, i, region, sample_variance, aggregate, |d| f.weight(d))
                };
                let first = with(&filters[i]);
                let own = (store.offsets[i + 1] - store.offsets[i]) as f64;
                if let (Some(sv), true) = (sample_variance, own >= CONSISTENCY_MIN_SAMPLES) {
                    let s = store.sum[i];
                    let mean = crate::math::color::rgb((s[0] / own) as f32, (s[1] / own) as f32, (s[2] / own) as f32);
                    let own_var = sv[i] / own;
                    let m = mean.luminance() as f64;
                    let consistent = |v: &Option<(Color, f64)>| match v {
                        Some((c, var)) => ((c.luminance() as f64) - m).abs() <= CONSISTENCY_Z * (own_var + var).sqrt() + 1e-6 * m.abs(),
                        None => false,
                    };
                    let mut f = filters[i];
                    let mut out = first;
                    for _ in 0..2 {
                        if consistent(&out) {
                            return out.unwrap_or((Color::BLACK, 0.0));
                        }
                        f = GaussianFilter { spectrum: crate::frequency::linalg::scale(&f.spectrum, 4.0), quad: crate::frequency::linalg::scale(&f.quad, 4.0) };
                        out = with(&f);
                    }
                    if consistent(&out) {
                        return out.unwrap_or((Color::BLACK, 0.0));
                    }
                    return (mean, own_var);
                }
                if let Some(v) = first {
                    return v;
                }
                let f = &filters[i];
                let mut r2 = f.radius(FILTER_REACH).min(max_radius).max(0.5);
                while r2 < 4.0 * max_radius.max(1.0) {
                    r2 *= 2.0;
                    let s2 = (r2 / FILTER_REACH).powi(2);
                    if let Some(v) = gather(store, c, r2, i, None, sample_variance, false, |d| (-(d[0] * d[0] + d[1] * d[1]) / (2.0 * s2)).exp()) {
                        return v;
                    }
                }
                (Color::BLACK, 0.0)
            })
        })
        .collect()
}

fn gather(
    store: &SampleStore,
    c: [f64; 2],
    r: f64,
    own: usize,
    region: Option<(&[u32], u32)>,
    sample_variance: Option<&[f64]>,
    aggregate: bool,
    weight: impl Fn([f64; 2]) -> f64,
) -> Option<(Color, f64)> {
    let (w, h) = (store.width as i64, store.height as i64);
    let (x0, x1) = (((c[0] - r).floor() as i64).max(0), ((c[0] + r).floor() as i64).min(w - 1));
    let (y0, y1) = (((c[1] - r).floor() as i64).max(0), ((c[1] + r).floor() as i64).min(h - 1));
    let (mut sum, mut wsum, mut var) = ([0.0f64; 3], 0.0f64, 0.0f64);
    for py in y0..=y1 {
        for px in x0..=x1 {
            let i = (py * w + px) as usize;
            if let Some((labels, mine)) = region {
                if i != own && labels[i] != mine {
                    continue;
                }
            }
            let mut w2 = 0.0;
            let count = store.offsets[i + 1] - store.offsets[i];
            if aggregate && count > 0 {
                let m = store.mean_pos[i];
                let d = [m[0] - c[0], m[1] - c[1]];
                if d[0] * d[0] + d[1] * d[1] <= r * r {
                    let wt = weight(d);
                    let s = store.sum[i];
                    sum[0] += wt * s[0];
                    sum[1] += wt * s[1];
                    sum[2] += wt * s[2];
                    wsum += wt * count as f64;
                    w2 = wt * wt * count as f64;
                }
                if let Some(sv) = sample_variance {
                    var += w2 * sv[i];
                }
                continue;
            }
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
                w2 += wt * wt;
            }
            if let Some(sv) = sample_variance {
                var += w2 * sv[i];
            }
        }
    }
    if wsum > 1e-300 {
        let s = 1.0 / wsum;
        Some((crate::math::color::rgb((sum[0] * s) as f32, (sum[1] * s) as f32, (sum[2] * s) as f32), var * s * s))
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
        let out = reconstruct(&st, &vec![f; 30], 100.0, None);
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
        let along = reconstruct(&st, &vec![spec(0.3, 4.0); n], 16.0, None);
        let iso = reconstruct(&st, &vec![spec(4.0, 4.0); n], 16.0, None);
        let narrow = reconstruct(&st, &vec![spec(0.3, 0.3); n], 16.0, None);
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
        let out = reconstruct(&st, &vec![f; 81], 2.0, None);
        assert!(out.iter().all(|c| (c.r - 2.5).abs() < 1e-5), "{:?}", out.iter().map(|c| c.r).collect::<Vec<_>>());
        let empty = SampleStore::from_pixels(2, 2, vec![vec![]; 4]);
        assert!(reconstruct(&empty, &vec![f; 4], 2.0, None).iter().all(|c| c.r == 0.0));
    }
}
