//! Reconstruction by gathering (eq. 5.8): each pixel is the normalised sum of the samples around it
//! weighted by its own anisotropic Gaussian filter (eq. 5.7 with the corrected factor, TRAP 6).
use crate::frequency::image_space::GaussianFilter;
use crate::math::Color;
use rayon::prelude::*;

/// Samples binned by the pixel they were taken in (film coordinates of the crop window), stored as one
/// array per component so that the gather's per-sample loop runs over contiguous lanes.
#[derive(Clone, Debug, Default)]
pub struct SampleStore {
    pub width: u32,
    pub height: u32,
    /// `offsets[i]..offsets[i + 1]` are pixel i's samples.
    pub offsets: Vec<u32>,
    /// Film position of each sample.
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    /// Radiance of each sample.
    pub r: Vec<f32>,
    pub g: Vec<f32>,
    pub b: Vec<f32>,
    /// Per pixel: bounding box of its samples' positions `[x0, y0, x1, y1]` (lets the gather skip a pixel
    /// none of whose samples its radius reaches).
    pub bounds: Vec<[f32; 4]>,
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
        let v = || Vec::with_capacity(total);
        let mut s = SampleStore {
            width,
            height,
            offsets: Vec::with_capacity(n + 1),
            x: v(),
            y: v(),
            r: v(),
            g: v(),
            b: v(),
            bounds: Vec::with_capacity(n),
            mean_pos: Vec::with_capacity(n),
            sum: Vec::with_capacity(n),
        };
        s.offsets.push(0);
        for p in pixels {
            let (mut mp, mut sum) = ([0.0f64; 2], [0.0f64; 3]);
            let mut bb = [f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY];
            for &(x, v) in &p {
                mp[0] += x[0] as f64;
                mp[1] += x[1] as f64;
                sum[0] += v.r as f64;
                sum[1] += v.g as f64;
                sum[2] += v.b as f64;
                bb = [bb[0].min(x[0]), bb[1].min(x[1]), bb[2].max(x[0]), bb[3].max(x[1])];
                s.x.push(x[0]);
                s.y.push(x[1]);
                s.r.push(v.r);
                s.g.push(v.g);
                s.b.push(v.b);
            }
            let k = p.len().max(1) as f64;
            s.mean_pos.push([mp[0] / k, mp[1] / k]);
            s.sum.push(sum);
            s.bounds.push(bb);
            s.offsets.push(s.x.len() as u32);
        }
        s
    }

    pub fn count(&self, x: u32, y: u32) -> u32 {
        let i = (y * self.width + x) as usize;
        self.offsets[i + 1] - self.offsets[i]
    }

    /// Film position of sample `k`.
    pub fn pos(&self, k: usize) -> [f32; 2] {
        [self.x[k], self.y[k]]
    }

    /// Radiance of sample `k`.
    pub fn value(&self, k: usize) -> Color {
        crate::math::color::rgb(self.r[k], self.g[k], self.b[k])
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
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
/// A filter is narrowed when the squared bias estimated over its 3×3 neighbourhood exceeds this many
/// standard deviations of the estimate (2: a consistent filter is narrowed with probability ≈ 2–5 %).
pub const BIAS_Z: f64 = 2.0;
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

/// Narrowing steps of the consistency check: level `l` has the filter's spectrum × 4^l (half its
/// deviation per step); [`OWN_LEVEL`] is the pixel's own mean.
const LEVELS: u8 = 3;
pub const OWN_LEVEL: u8 = LEVELS;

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
///
/// The decision is shared by each pair of pixels: p gathers the samples of q with the narrower of their
/// two accepted levels (none of them when either settled on its own mean). The test is far sharper on a
/// quiet pixel than on a noisy one (a shadow next to a sunlit surface), so with one-sided decisions
/// bright pixels would average in dark samples that the dark pixels refused: energy lost
/// (`a_noisy_bright_side_keeps_its_energy_next_to_a_quiet_dark_side`).
pub fn reconstruct_with_variance(
    store: &SampleStore,
    filters: &[GaussianFilter],
    max_radius: f64,
    regions: Option<&[u32]>,
    sample_variance: Option<&[f64]>,
) -> Vec<(Color, f64)> {
    reconstruct_with_levels(store, filters, max_radius, regions, sample_variance).0
}

/// [`reconstruct_with_variance`] and each pixel's accepted level of the consistency check (0: the
/// analysis's filter; each step halves its deviation; [`OWN_LEVEL`]: the pixel's own mean).
pub fn reconstruct_with_levels(
    store: &SampleStore,
    filters: &[GaussianFilter],
    max_radius: f64,
    regions: Option<&[u32]>,
    sample_variance: Option<&[f64]>,
) -> (Vec<(Color, f64)>, Vec<u8>) {
    let (w, h) = (store.width as i64, store.height as i64);
    let n = (w * h) as usize;
    assert_eq!(filters.len(), n);
    let (levels, gathered0) = match sample_variance {
        Some(sv) => consistency_levels(store, filters, max_radius, regions, sv),
        None => (vec![0; n], vec![None; n]),
    };
    // Pixels whose level is not 0, summed over the rectangle [0, x) × [0, y) (index y·(w+1) + x): a pixel
    // at level 0 whose window holds only level-0 pixels gathers exactly what its level-0 check gathered.
    let wl = w as usize + 1;
    let mut above = vec![0u32; wl * (h as usize + 1)];
    for y in 0..h as usize {
        for x in 0..w as usize {
            above[(y + 1) * wl + x + 1] = above[y * wl + x + 1] + above[(y + 1) * wl + x] - above[y * wl + x] + (levels[y * w as usize + x] != 0) as u32;
        }
    }
    let (lv, above, gathered0) = (&levels, &above, &gathered0);
    let out = (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..w).map(move |x| {
                let i = (y * w + x) as usize;
                let c = [x as f64 + 0.5, y as f64 + 0.5];
                let lp = lv[i];
                let own = store.offsets[i + 1] - store.offsets[i];
                if lp == OWN_LEVEL && own > 0 {
                    return own_mean(store, sample_variance, i);
                }
                let region = regions.map(|rg| (rg, rg[i]));
                let f = narrowed(&filters[i], lp.min(OWN_LEVEL - 1));
                let r = f.radius(FILTER_REACH).min(max_radius).max(0.5);
                if let (0, Some(g)) = (lp, gathered0[i]) {
                    let (x0, x1) = (((c[0] - r).floor() as i64).max(0) as usize, ((c[0] + r).floor() as i64).min(w - 1) as usize + 1);
                    let (y0, y1) = (((c[1] - r).floor() as i64).max(0) as usize, ((c[1] + r).floor() as i64).min(h - 1) as usize + 1);
                    if above[y1 * wl + x1] + above[y0 * wl + x0] == above[y0 * wl + x1] + above[y1 * wl + x0] {
                        return g;
                    }
                }
                if let Some((v, var, _)) = gather(store, c, r, i, region, sample_variance, &Kernel::of(&f), Some((lv, lp))) {
                    return (v, var);
                }
                let mut r2 = r;
                while r2 < 4.0 * max_radius.max(1.0) {
                    r2 *= 2.0;
                    let s2 = (r2 / FILTER_REACH).powi(2);
                    let iso = Kernel { quad: [[0.5 / s2, 0.0], [0.0, 0.5 / s2]], min_var: s2 };
                    if let Some((v, var, _)) = gather(store, c, r2, i, None, sample_variance, &iso, None) {
                        return (v, var);
                    }
                }
                (Color::BLACK, 0.0)
            })
        })
        .collect();
    (out, levels)
}

/// `f` with its spectrum × 4^level (its deviation halved `level` times).
fn narrowed(f: &GaussianFilter, level: u8) -> GaussianFilter {
    let s = (1u32 << (2 * level as u32)) as f64;
    GaussianFilter { spectrum: crate::frequency::linalg::scale(&f.spectrum, s), quad: crate::frequency::linalg::scale(&f.quad, s) }
}

/// Pixel `i`'s own mean and its variance.
fn own_mean(store: &SampleStore, sample_variance: Option<&[f64]>, i: usize) -> (Color, f64) {
    let own = (store.offsets[i + 1] - store.offsets[i]).max(1) as f64;
    let s = store.sum[i];
    let mean = crate::math::color::rgb((s[0] / own) as f32, (s[1] / own) as f32, (s[2] / own) as f32);
    (mean, sample_variance.map_or(0.0, |sv| sv[i] / own))
}

/// The value pixel `i` gathers at `level` against its own samples' mean `m`: `(d², Var(d), Var(g))` with
/// `d = g − m`, `Var(d) = Var(g) + (1 − 2α) Var(m)` (α: the own samples' share of the weights, so that `g`
/// holds `α m`), at least `(1 − α)² Var(m)`. `E[d] = E[g] − E[m]` is the gathered value's bias (the own
/// mean is unbiased), so `d² − Var(d)` estimates its square. In `Var(d)` the gathered value's variance
/// counts at most as the own mean's: a neighbour holding a rare huge sample (a sun glint) has a huge
/// sample variance that would otherwise make any gathered value "consistent" and spread the glint over
/// its neighbours. Also the gathered value and its variance. `None` when the filter reaches no sample.
fn deviation(
    store: &SampleStore,
    filters: &[GaussianFilter],
    max_radius: f64,
    regions: Option<&[u32]>,
    sv: &[f64],
    i: usize,
    level: u8,
) -> Option<([f64; 3], (Color, f64))> {
    let w = store.width as usize;
    let c = [(i % w) as f64 + 0.5, (i / w) as f64 + 0.5];
    let (mean, own_var) = own_mean(store, Some(sv), i);
    let m = mean.luminance() as f64;
    let region = regions.map(|rg| (rg, rg[i]));
    let f = narrowed(&filters[i], level);
    let r = f.radius(FILTER_REACH).min(max_radius).max(0.5);
    let (g, var, alpha) = gather(store, c, r, i, region, Some(sv), &Kernel::of(&f), None)?;
    let mut d = (g.luminance() as f64) - m;
    if d.abs() <= 1e-6 * m.abs() {
        d = 0.0;
    }
    let vd = (var.min(own_var) + (1.0 - 2.0 * alpha) * own_var).max((1.0 - alpha) * (1.0 - alpha) * own_var);
    Some(([d * d, vd, var], (g, var)))
}

/// Per pixel, the first level (0: the analysis's filter, each level halves its deviation) whose bias is
/// not shown to cost more than narrowing it would (see [`reconstruct_with_variance`]); [`OWN_LEVEL`]
/// (the pixel's own mean) when none; 0 below [`CONSISTENCY_MIN_SAMPLES`] own samples. A level is refused
/// when its own deviation exceeds [`CONSISTENCY_Z`] standard deviations (an edge inside the filter), or
/// when its squared bias, estimated as the mean of `d² − Var(d)` (see [`deviation`]) over the pixel's `k`
/// checked 3×3 neighbours in its region, exceeds both the variance the next level would add and
/// [`BIAS_Z`] standard deviations of that estimate (`√(2/k)` mean `Var(d)` for a consistent filter). A
/// filter too wide for a smooth signal (a texture or a shading gradient the analysis under-estimates)
/// biases a neighbourhood by about the same amount, at deviations each pixel alone finds within 3σ:
/// accepting those keeps biases of up to 9× the own mean's variance, i.e. the gather adds error
/// (`a_filter_too_wide_for_a_smooth_texture_does_not_add_error`); the mean over nine pixels shows a bias
/// of about one σ.
fn consistency_levels(
    store: &SampleStore,
    filters: &[GaussianFilter],
    max_radius: f64,
    regions: Option<&[u32]>,
    sv: &[f64],
) -> (Vec<u8>, Vec<Option<(Color, f64)>>) {
    let (w, h) = (store.width as usize, store.height as usize);
    let n = w * h;
    let checked = |i: usize| (store.offsets[i + 1] - store.offsets[i]) as f64 >= CONSISTENCY_MIN_SAMPLES;
    let same = |i: usize, j: usize| regions.map_or(true, |rg| rg[i] == rg[j]);
    let window = |i: usize| {
        let (x, y) = (i % w, i / w);
        (y.saturating_sub(1)..(y + 2).min(h)).flat_map(move |yy| (x.saturating_sub(1)..(x + 2).min(w)).map(move |xx| yy * w + xx))
    };
    // Per pixel and level: (d², Var(d), Var(g)), computed where a pending decision needs it (NaN
    // elsewhere and where nothing is gathered). Level l + 1 is needed only by pixels that refused level
    // l or whose bias at level l exceeds its noise (they compare it with the variance at l + 1), and by
    // their neighbours (the pooled bias): most pixels settle at level 0 from level 0 alone.
    let mut dev = vec![[[f64::NAN; 3]; LEVELS as usize]; n];
    let mut gathered0: Vec<Option<(Color, f64)>> = vec![None; n];
    let mut levels: Vec<u8> = (0..n).map(|i| if checked(i) { OWN_LEVEL } else { 0 }).collect();
    // 0: decided; 1: open (testing the current level); 2: level l - 1 passed its tests if its bias is
    // below the variance that narrowing adds (needs the variance at l).
    let mut state: Vec<u8> = (0..n).map(|i| checked(i) as u8).collect();
    let pooled = |dev: &[[[f64; 3]; LEVELS as usize]], i: usize, l: usize| {
        let (mut bias2, mut vsum, mut k) = (0.0f64, 0.0f64, 0.0f64);
        for j in window(i) {
            let [d2j, vdj, _] = dev[j][l];
            if same(i, j) && d2j.is_finite() && vdj.is_finite() {
                bias2 += d2j - vdj;
                vsum += vdj;
                k += 1.0;
            }
        }
        (bias2 / k, BIAS_Z * (2.0 / k).sqrt() * vsum / k)
    };
    for level in 0..LEVELS as usize {
        let need: Vec<bool> = (0..n).map(|j| checked(j) && window(j).any(|i| state[i] != 0 && same(i, j))).collect();
        let fresh: Vec<Option<([f64; 3], (Color, f64))>> = (0..n)
            .into_par_iter()
            .map(|j| if need[j] { deviation(store, filters, max_radius, regions, sv, j, level as u8) } else { None })
            .collect();
        for (j, v) in fresh.into_iter().enumerate() {
            if let Some((d, g)) = v {
                dev[j][level] = d;
                if level == 0 {
                    gathered0[j] = Some(g);
                }
            }
        }
        let decide: Vec<(u8, u8)> = (0..n)
            .into_par_iter()
            .map(|i| {
                let own_var = || own_mean(store, Some(sv), i).1;
                let mut st = state[i];
                if st == 2 {
                    // Level - 1 passed unless its bias exceeds the variance this level adds.
                    let (bias2, _) = pooled(&dev, i, level - 1);
                    let next_var = if dev[i][level][2].is_finite() { dev[i][level][2] } else { own_var() };
                    if bias2 <= next_var - dev[i][level - 1][2] {
                        return (0, (level - 1) as u8);
                    }
                    st = 1;
                }
                if st != 1 {
                    return (st, levels[i]);
                }
                let [d2, vd, var] = dev[i][level];
                if !(d2 == 0.0 || d2 <= CONSISTENCY_Z * CONSISTENCY_Z * vd) {
                    return (1, OWN_LEVEL);
                }
                let (bias2, noise) = pooled(&dev, i, level);
                if bias2 <= noise {
                    return (0, level as u8);
                }
                if level + 1 == LEVELS as usize {
                    return (0, if bias2 <= own_var() - var { level as u8 } else { OWN_LEVEL });
                }
                (2, OWN_LEVEL)
            })
            .collect();
        for (i, (st, l)) in decide.into_iter().enumerate() {
            state[i] = st;
            levels[i] = l;
        }
    }
    (levels, gathered0)
}

/// A Gaussian weight `exp(−dᵀ·quad·d)` and its narrowest primal variance (pixels²).
struct Kernel {
    quad: crate::frequency::linalg::Mat2,
    min_var: f64,
}

impl Kernel {
    fn of(f: &GaussianFilter) -> Kernel {
        let (l, _) = crate::frequency::linalg::sym_eigen(&f.primal_covariance());
        Kernel { quad: f.quad, min_var: l[0].min(l[1]) }
    }
}

/// Eq. 5.8's sums over the samples within `r` of `c` in pixels of `own`'s region. With `levels` (the
/// per-pixel levels and `own`'s), the samples of pixel q are weighted by the kernel narrowed to the
/// larger of the two levels, and skipped when that is [`OWN_LEVEL`]. A pixel whose kernel (at that
/// level) is at least [`AGGREGATE_MIN_STD`] wide is weighed once at its samples' mean position.
fn gather(
    store: &SampleStore,
    c: [f64; 2],
    r: f64,
    own: usize,
    region: Option<(&[u32], u32)>,
    sample_variance: Option<&[f64]>,
    kernel: &Kernel,
    levels: Option<(&[u8], u8)>,
) -> Option<(Color, f64, f64)> {
    let (w, h) = (store.width as i64, store.height as i64);
    let (x0, x1) = (((c[0] - r).floor() as i64).max(0), ((c[0] + r).floor() as i64).min(w - 1));
    let (y0, y1) = (((c[1] - r).floor() as i64).max(0), ((c[1] + r).floor() as i64).min(h - 1));
    let (mut sum, mut wsum, mut var, mut wown) = ([0.0f64; 3], 0.0f64, 0.0f64, 0.0f64);
    let q = kernel.quad;
    let r2 = r * r;
    for py in y0..=y1 {
        for px in x0..=x1 {
            let i = (py * w + px) as usize;
            if let Some((labels, mine)) = region {
                if i != own && labels[i] != mine {
                    continue;
                }
            }
            let count = store.offsets[i + 1] - store.offsets[i];
            if count == 0 {
                continue;
            }
            // Kernel scale at this pair's level: the spectrum × 4^level.
            let (scale, min_var) = match levels {
                Some((lv, mine)) => {
                    let l = lv[i].max(mine);
                    if l >= OWN_LEVEL {
                        if i != own {
                            continue;
                        }
                        (1.0, kernel.min_var)
                    } else {
                        let s = (1u32 << (2 * (l - mine) as u32)) as f64;
                        (s, kernel.min_var / s)
                    }
                }
                None => (1.0, kernel.min_var),
            };
            let w0 = wsum;
            let weight = |d: [f64; 2]| (-scale * (d[0] * (q[0][0] * d[0] + q[0][1] * d[1]) + d[1] * (q[1][0] * d[0] + q[1][1] * d[1]))).exp();
            let mut w2 = 0.0;
            if min_var >= AGGREGATE_MIN_STD * AGGREGATE_MIN_STD {
                let m = store.mean_pos[i];
                let d = [m[0] - c[0], m[1] - c[1]];
                if d[0] * d[0] + d[1] * d[1] <= r2 {
                    let wt = weight(d);
                    let s = store.sum[i];
                    sum[0] += wt * s[0];
                    sum[1] += wt * s[1];
                    sum[2] += wt * s[2];
                    wsum += wt * count as f64;
                    w2 = wt * wt * count as f64;
                }
            } else {
                // Skip a pixel whose samples all lie beyond the radius (their weights would all be 0).
                let bb = store.bounds[i];
                let gx = (bb[0] as f64 - c[0]).max(c[0] - bb[2] as f64).max(0.0);
                let gy = (bb[1] as f64 - c[1]).max(c[1] - bb[3] as f64).max(0.0);
                if gx * gx + gy * gy > r2 {
                    continue;
                }
                let t = taps(store, store.offsets[i] as usize..store.offsets[i + 1] as usize, c, scale, &q, r2);
                sum[0] += t[0];
                sum[1] += t[1];
                sum[2] += t[2];
                wsum += t[3];
                w2 = t[4];
            }
            if let Some(sv) = sample_variance {
                var += w2 * sv[i];
            }
            if i == own {
                wown = wsum - w0;
            }
        }
    }
    if wsum > 1e-300 {
        let s = 1.0 / wsum;
        Some((crate::math::color::rgb((sum[0] * s) as f32, (sum[1] * s) as f32, (sum[2] * s) as f32), var * s * s, wown * s))
    } else {
        None
    }
}

/// `exp(−e)` for `e ≤ 708` (0 beyond, where the f64 result would be subnormal), to about 1e-14
/// relative: `2^n · p(r)` with `r = −e − n ln 2`, `|r| ≤ ln 2 / 2`, and `p` the Taylor polynomial of
/// degree 11 (remainder `r^12/12! < 1e-14`). Branch-free so the gather's sample loop vectorises.
#[inline(always)]
fn exp_neg(e: f64) -> f64 {
    let x = (-e).max(-708.0);
    let t = x * std::f64::consts::LOG2_E + EXP_MAGIC;
    let n = t - EXP_MAGIC;
    let r = (x - n * EXP_LN2_HI) - n * EXP_LN2_LO;
    let mut p = EXP_TAYLOR[0];
    for &c in &EXP_TAYLOR[1..] {
        p = p * r + c;
    }
    let scale = f64::from_bits(((t.to_bits().wrapping_sub(EXP_MAGIC.to_bits()) as i64 + 1023) as u64) << 52);
    if e <= 708.0 {
        p * scale
    } else {
        0.0
    }
}

/// 1.5·2^52: adding it rounds to an integer, kept in the low bits of the mantissa.
const EXP_MAGIC: f64 = 6755399441055744.0;
/// ln 2 split so that `n · EXP_LN2_HI` is exact for the exponents used.
const EXP_LN2_HI: f64 = 6.93147180369123816490e-01;
const EXP_LN2_LO: f64 = 1.90821492927058770002e-10;
/// 1/k! for k = 11 down to 0 (Horner order).
const EXP_TAYLOR: [f64; 12] = [
    1.0 / 39916800.0,
    1.0 / 3628800.0,
    1.0 / 362880.0,
    1.0 / 40320.0,
    1.0 / 5040.0,
    1.0 / 720.0,
    1.0 / 120.0,
    1.0 / 24.0,
    1.0 / 6.0,
    0.5,
    1.0,
    1.0,
];

/// Lanes of the sample loop.
const LANES: usize = 4;

/// Over samples `range` of `store`: `[Σ w r, Σ w g, Σ w b, Σ w, Σ w²]` with `w = exp(−scale·dᵀ·q·d)`,
/// `d` = position − `c`, for samples within `r2` (squared radius) of `c`. Samples are summed in
/// [`LANES`] interleaved partial sums (as [`taps_avx2`]), then the remainder.
fn taps_body(store: &SampleStore, range: std::ops::Range<usize>, c: [f64; 2], scale: f64, q: &crate::frequency::linalg::Mat2, r2: f64) -> [f64; 5] {
    let full = range.len() - range.len() % LANES;
    let mut lanes = [[0.0f64; LANES]; 5];
    for k in range.start..range.start + full {
        let l = (k - range.start) % LANES;
        let w = tap_weight(store, k, c, scale, q, r2);
        lanes[0][l] += w * store.r[k] as f64;
        lanes[1][l] += w * store.g[k] as f64;
        lanes[2][l] += w * store.b[k] as f64;
        lanes[3][l] += w;
        lanes[4][l] += w * w;
    }
    taps_finish(store, range.start + full..range.end, c, scale, q, r2, &lanes)
}

#[inline(always)]
fn tap_weight(store: &SampleStore, k: usize, c: [f64; 2], scale: f64, q: &crate::frequency::linalg::Mat2, r2: f64) -> f64 {
    let d = [store.x[k] as f64 - c[0], store.y[k] as f64 - c[1]];
    let e = scale * (d[0] * (q[0][0] * d[0] + q[0][1] * d[1]) + d[1] * (q[1][0] * d[0] + q[1][1] * d[1]));
    let w = exp_neg(e);
    if d[0] * d[0] + d[1] * d[1] <= r2 {
        w
    } else {
        0.0
    }
}

/// The lanes' partial sums combined, plus the samples of `rest` one by one.
#[inline(always)]
fn taps_finish(store: &SampleStore, rest: std::ops::Range<usize>, c: [f64; 2], scale: f64, q: &crate::frequency::linalg::Mat2, r2: f64, lanes: &[[f64; LANES]; 5]) -> [f64; 5] {
    let mut out = [0.0f64; 5];
    for (o, a) in out.iter_mut().zip(lanes) {
        *o = (a[0] + a[1]) + (a[2] + a[3]);
    }
    for k in rest {
        let w = tap_weight(store, k, c, scale, q, r2);
        out[0] += w * store.r[k] as f64;
        out[1] += w * store.g[k] as f64;
        out[2] += w * store.b[k] as f64;
        out[3] += w;
        out[4] += w * w;
    }
    out
}

/// [`taps_body`] four samples at a time with AVX2: the same operations in the same order per lane, so the
/// same results bit for bit.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn taps_avx2(store: &SampleStore, range: std::ops::Range<usize>, c: [f64; 2], scale: f64, q: &crate::frequency::linalg::Mat2, r2: f64) -> [f64; 5] {
    use std::arch::x86_64::*;
    let (start, n) = (range.start, range.len());
    assert!(range.end <= store.x.len() && range.end <= store.y.len() && range.end <= store.r.len() && range.end <= store.g.len() && range.end <= store.b.len());
    let full = n - n % LANES;
    macro_rules! set {
        ($v:expr) => {
            _mm256_set1_pd($v)
        };
    }
    macro_rules! load {
        ($v:expr, $k:expr) => {
            _mm256_cvtps_pd(_mm_loadu_ps($v.as_ptr().add($k)))
        };
    }
    let (cx, cy, sc, rr) = (set!(c[0]), set!(c[1]), set!(scale), set!(r2));
    let (q00, q01, q10, q11) = (set!(q[0][0]), set!(q[0][1]), set!(q[1][0]), set!(q[1][1]));
    let (magic, log2e, ln2_hi, ln2_lo) = (set!(EXP_MAGIC), set!(std::f64::consts::LOG2_E), set!(EXP_LN2_HI), set!(EXP_LN2_LO));
    let (lo, hi) = (set!(-708.0), set!(708.0));
    let magic_bits = _mm256_castpd_si256(magic);
    let bias = _mm256_set1_epi64x(1023);
    let mut acc = [_mm256_setzero_pd(); 5];
    let mut k = start;
    while k < start + full {
        let dx = _mm256_sub_pd(load!(store.x, k), cx);
        let dy = _mm256_sub_pd(load!(store.y, k), cy);
        let e = _mm256_mul_pd(
            sc,
            _mm256_add_pd(
                _mm256_mul_pd(dx, _mm256_add_pd(_mm256_mul_pd(q00, dx), _mm256_mul_pd(q01, dy))),
                _mm256_mul_pd(dy, _mm256_add_pd(_mm256_mul_pd(q10, dx), _mm256_mul_pd(q11, dy))),
            ),
        );
        // exp_neg(e), lane by lane as the scalar version.
        let x = _mm256_max_pd(_mm256_sub_pd(_mm256_setzero_pd(), e), lo);
        let t = _mm256_add_pd(_mm256_mul_pd(x, log2e), magic);
        let nn = _mm256_sub_pd(t, magic);
        let r = _mm256_sub_pd(_mm256_sub_pd(x, _mm256_mul_pd(nn, ln2_hi)), _mm256_mul_pd(nn, ln2_lo));
        let mut p = set!(EXP_TAYLOR[0]);
        for &cf in &EXP_TAYLOR[1..] {
            p = _mm256_add_pd(_mm256_mul_pd(p, r), set!(cf));
        }
        let bits = _mm256_slli_epi64::<52>(_mm256_add_epi64(_mm256_sub_epi64(_mm256_castpd_si256(t), magic_bits), bias));
        let w = _mm256_mul_pd(p, _mm256_castsi256_pd(bits));
        let inside = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(e, hi), _mm256_cmp_pd::<_CMP_LE_OQ>(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), rr));
        let w = _mm256_and_pd(w, inside);
        acc[0] = _mm256_add_pd(acc[0], _mm256_mul_pd(w, load!(store.r, k)));
        acc[1] = _mm256_add_pd(acc[1], _mm256_mul_pd(w, load!(store.g, k)));
        acc[2] = _mm256_add_pd(acc[2], _mm256_mul_pd(w, load!(store.b, k)));
        acc[3] = _mm256_add_pd(acc[3], w);
        acc[4] = _mm256_add_pd(acc[4], _mm256_mul_pd(w, w));
        k += LANES;
    }
    let mut lanes = [[0.0f64; LANES]; 5];
    for (l, a) in lanes.iter_mut().zip(acc) {
        _mm256_storeu_pd(l.as_mut_ptr(), a);
    }
    taps_finish(store, start + full..range.end, c, scale, q, r2, &lanes)
}

/// [`taps_body`], with AVX2 where the CPU has it (no FMA contraction: the same results either way).
fn taps(store: &SampleStore, range: std::ops::Range<usize>, c: [f64; 2], scale: f64, q: &crate::frequency::linalg::Mat2, r2: f64) -> [f64; 5] {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked above).
            return unsafe { taps_avx2(store, range, c, scale, q, r2) };
        }
    }
    taps_body(store, range, c, scale, q, r2)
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
            let d = [st.x[k] as f64 - c[0], st.y[k] as f64 - c[1]];
            if d[0] * d[0] + d[1] * d[1] <= r * r {
                s += f.weight(d) * st.r[k] as f64;
                ws += f.weight(d);
            }
        }
        assert!(((out[y * 6 + x].r as f64) - s / ws).abs() < 1e-5 * (s / ws).abs().max(1.0));
    }

    #[test]
    fn exp_neg_matches_the_library_exp() {
        // Against libm's exp over the whole range the gather uses (and just beyond it).
        let mut worst = 0.0f64;
        for k in 0..=200_000 {
            let e = k as f64 * 708.0 / 200_000.0;
            let (a, b) = (exp_neg(e), (-e).exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 1e-13, "worst relative error {worst:e}");
        assert_eq!(exp_neg(708.5), 0.0);
        assert_eq!(exp_neg(f64::INFINITY), 0.0);
        assert!((exp_neg(-1e-12) - 1.0).abs() < 1e-11);
    }

    #[test]
    fn the_lane_loop_sums_what_a_plain_loop_sums() {
        // Pixel sample counts 0..9 exercise the full lanes and the remainder; an anisotropic kernel, a
        // radius cutting through the samples.
        let st = store_of(3, 3, |x, y| x + 3 * y, |x, y| 0.2 + x * 0.7 - y * 0.1);
        let q = [[0.9, 0.3], [0.3, 0.4]];
        for i in 0..9usize {
            let range = st.offsets[i] as usize..st.offsets[i + 1] as usize;
            let (c, scale, r2) = ([1.3, 1.6], 1.7, 1.2);
            let t = taps(&st, range.clone(), c, scale, &q, r2);
            assert_eq!(t, taps_body(&st, range.clone(), c, scale, &q, r2), "the SIMD path gives the scalar path's sums");
            let mut e = [0.0f64; 5];
            for k in range {
                let d = [st.x[k] as f64 - c[0], st.y[k] as f64 - c[1]];
                if d[0] * d[0] + d[1] * d[1] > r2 {
                    continue;
                }
                let w = (-scale * (d[0] * (q[0][0] * d[0] + q[0][1] * d[1]) + d[1] * (q[1][0] * d[0] + q[1][1] * d[1]))).exp();
                let v = st.value(k);
                e = [e[0] + w * v.r as f64, e[1] + w * v.g as f64, e[2] + w * v.b as f64, e[3] + w, e[4] + w * w];
            }
            for j in 0..5 {
                assert!((t[j] - e[j]).abs() <= 1e-13 * e[j].abs().max(1e-300), "pixel {i}, sum {j}: {} vs {}", t[j], e[j]);
            }
        }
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

    /// Sample variance of one sample's luminance per pixel of `st` (equal RGB values in these tests).
    fn variances(st: &SampleStore) -> Vec<f64> {
        (0..st.offsets.len() - 1)
            .map(|i| {
                let v: Vec<f64> = (st.offsets[i] as usize..st.offsets[i + 1] as usize).map(|k| st.r[k] as f64).collect();
                let m = v.iter().sum::<f64>() / v.len() as f64;
                v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() as f64 - 1.0)
            })
            .collect()
    }

    #[test]
    fn a_noisy_bright_side_keeps_its_energy_next_to_a_quiet_dark_side() {
        // A vertical edge the filters do not know about (isotropic σ = 3 px everywhere): left of x = 16
        // radiance 1 ± 1 (noisy, like a sunlit surface), right 0.1 ± 0.01 (quiet, like its shadow). The
        // consistency check rejects the wide filter on the quiet side easily but not on the noisy side,
        // so a bright pixel may gather dark samples while no dark pixel gathers bright ones: energy is
        // lost unless the pair's decision is shared (a pixel only gathers from pixels that accept it).
        let (w, h) = (32u32, 64u32);
        let seed = std::cell::Cell::new(5u64);
        let st = store_of(w, h, |_, _| 16, |x, _| {
            let mut s = seed.get();
            let sign = if lcg(&mut s) < 0.5 { -1.0 } else { 1.0 };
            seed.set(s);
            if x < 16.0 { 1.0 + sign } else { 0.1 + 0.01 * sign }
        });
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 9.0);
        let f = GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0);
        let var = variances(&st);
        let out = reconstruct_with_variance(&st, &vec![f; (w * h) as usize], 16.0, None, Some(&var));
        let col = |x: u32| (0..h).map(|y| out[(y * w + x) as usize].0.r as f64).sum::<f64>() / h as f64;
        let mean = (0..w).map(col).sum::<f64>() / w as f64;
        // The true mean is 0.55. The image mean's noise: at most that of the bright half's 16·512 samples
        // (sd 1) spread over twice the pixels, σ ≤ 0.5/√8192 ≈ 0.0055; 0.022 is 4σ (false failure < 1e-4).
        println!("image mean {mean}, columns 14..18: {:?}", (14..18).map(col).collect::<Vec<_>>());
        assert!((mean - 0.55).abs() < 0.022, "image mean {mean}, expected 0.55");
        // The edge stays: the bright column next to it is not pulled towards the dark side (its own
        // mean's sd is 1/√(16·64) ≈ 0.03 over the column) nor the dark one towards the bright side.
        assert!(col(15) > 0.88 && col(16) < 0.13, "columns 15, 16: {} {}", col(15), col(16));
    }

    /// Mean squared error over columns `x0..x1` of the gathered image and of each pixel's own mean (the
    /// box filter of the same samples) against `truth(x)` (the pixel integral).
    fn errors_against(st: &SampleStore, out: &[(Color, f64)], x0: u32, x1: u32, truth: impl Fn(u32) -> f64) -> (f64, f64) {
        let (mut g, mut b, mut k) = (0.0, 0.0, 0.0);
        for y in 0..st.height {
            for x in x0..x1 {
                let i = (y * st.width + x) as usize;
                let t = truth(x);
                let own = st.sum[i][0] / (st.offsets[i + 1] - st.offsets[i]) as f64;
                g += (out[i].0.r as f64 - t).powi(2);
                b += (own - t).powi(2);
                k += 1.0;
            }
        }
        (g / k, b / k)
    }

    #[test]
    fn a_filter_too_wide_for_a_smooth_texture_does_not_add_error() {
        // A sine texture along x (period 12 px, amplitude 0.4) that the analysis missed: isotropic filters
        // of σ = 2.5 px blur it to 0.42 of its amplitude, a bias of up to 0.23, while each pixel's own mean
        // (16 samples of ±0.4 noise) has σ = 0.1: each pixel alone finds its filter within 3σ (2.3σ at the
        // crests) and keeps it, so the gather's error would be 2.4× the box filter's (0.025 vs 0.010, measured). The
        // pooled test over 3×3 neighbours refuses it and the narrower filters that remain remove error.
        // With no texture the same filters must keep their variance reduction.
        let (w, h) = (48u32, 48u32);
        let period = 12.0f64;
        for amplitude in [0.4f64, 0.0] {
            let seed = std::cell::Cell::new(17u64);
            let st = store_of(w, h, |_, _| 16, |x, _| {
                let mut s = seed.get();
                let sign = if lcg(&mut s) < 0.5 { -1.0 } else { 1.0 };
                seed.set(s);
                (0.5 + amplitude * (2.0 * std::f64::consts::PI * x as f64 / period).sin()) as f32 + 0.4 * sign
            });
            let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 2.5 * 2.5);
            let f = GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0);
            let out = reconstruct_with_variance(&st, &vec![f; (w * h) as usize], 8.0, None, Some(&variances(&st)));
            // The pixel integral of the texture over [x, x + 1).
            let truth = |x: u32| {
                let a = 2.0 * std::f64::consts::PI / period;
                0.5 + amplitude * ((a * x as f64).cos() - (a * (x + 1) as f64).cos()) / a
            };
            // Columns 8..40: away from the image's left and right borders (one-sided filters there).
            let (gathered, boxed) = errors_against(&st, &out, 8, 40, truth);
            println!("amplitude {amplitude}: gathered MSE {gathered:.5}, box MSE {boxed:.5}");
            // 1536 pixels: the box MSE's relative spread is ≈ √(2/1536) ≈ 4 %, so the factors below
            // (0.6, 0.25) are far beyond chance. Measured: before the pooled test 0.025 (2.4× the box's);
            // after it 0.0057 (0.55×) and, without texture, 0.0012 (0.12×).
            if amplitude > 0.0 {
                assert!(gathered < 0.6 * boxed, "the gather adds error: {gathered} vs box {boxed}");
            } else {
                assert!(gathered < 0.25 * boxed, "the filters lost their variance reduction: {gathered} vs box {boxed}");
            }
        }
    }
}
