//! Reconstruction by gathering (eq. 5.8): each pixel is the normalised sum of its neighbours' means
//! weighted by its own anisotropic Gaussian filter (eq. 5.7 with the corrected factor, TRAP 6) over each
//! neighbour pixel. Weighing pixel means, not samples, keeps a pixel that took many samples (a glint, a
//! wire) from outweighing its neighbours' own estimates, and makes each estimate's variance
//! `Σ w² σ²/n / W²` a sum of per-pixel terms that fall as each pixel takes samples.
use super::regions::{gathers_across, EdgeClasses, COVERAGE_RAYS, MAX_CLASSES};
use crate::frequency::image_space::GaussianFilter;
use crate::math::Color;
use rayon::prelude::*;

/// Samples binned by the pixel they were taken in (film coordinates of the crop window): per pixel their count,
/// mean position and sum (what the gather reads), and one by one, one array per component, only the samples of the
/// pixels that keep them (all of a pixel's samples or none; [`Self::kept`]).
#[derive(Clone, Debug, Default)]
pub struct SampleStore {
    pub width: u32,
    pub height: u32,
    /// `offsets[i + 1] - offsets[i]` is pixel i's sample count.
    pub offsets: Vec<u32>,
    /// Per pixel: mean sample position and sum of values (the gather uses each pixel's mean).
    pub mean_pos: Vec<[f64; 2]>,
    pub sum: Vec<[f64; 3]>,
    /// `sample_offsets[i]..sample_offsets[i + 1]` index pixel i's kept samples in `x`, `y`, `r`, `g`, `b`, `label`.
    pub sample_offsets: Vec<u32>,
    /// Film position of each kept sample.
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    /// Radiance of each kept sample.
    pub r: Vec<f32>,
    pub g: Vec<f32>,
    pub b: Vec<f32>,
    /// Per kept sample, its class in its pixel (`regions::EdgeClasses`; 0 in pixels that are not split), or empty
    /// when the samples carry no classes.
    pub label: Vec<u16>,
}

impl SampleStore {
    /// From per-pixel sample lists in row-major order, every sample kept.
    pub fn from_pixels(width: u32, height: u32, pixels: Vec<Vec<([f32; 2], Color)>>) -> SampleStore {
        let sums: Vec<(u32, [f64; 2], [f64; 3])> = pixels
            .iter()
            .map(|p| {
                let (mut mp, mut sum) = ([0.0f64; 2], [0.0f64; 3]);
                for &(x, v) in p {
                    mp[0] += x[0] as f64;
                    mp[1] += x[1] as f64;
                    sum[0] += v.r as f64;
                    sum[1] += v.g as f64;
                    sum[2] += v.b as f64;
                }
                (p.len() as u32, mp, sum)
            })
            .collect();
        SampleStore::from_sums(width, height, sums.into_iter(), &pixels)
    }

    /// From per pixel (row-major) its count, sum of positions and sum of values, keeping the samples listed in
    /// `kept` (per pixel all of its samples or none).
    pub fn from_sums(width: u32, height: u32, sums: impl ExactSizeIterator<Item = (u32, [f64; 2], [f64; 3])>, kept: &[Vec<([f32; 2], Color)>]) -> SampleStore {
        let n = sums.len();
        assert_eq!(n, (width * height) as usize);
        assert_eq!(kept.len(), n);
        let total: usize = kept.iter().map(|p| p.len()).sum();
        let v = || Vec::with_capacity(total);
        let mut s = SampleStore {
            width,
            height,
            offsets: Vec::with_capacity(n + 1),
            mean_pos: Vec::with_capacity(n),
            sum: Vec::with_capacity(n),
            sample_offsets: Vec::with_capacity(n + 1),
            x: v(),
            y: v(),
            r: v(),
            g: v(),
            b: v(),
            label: Vec::new(),
        };
        let mut count = 0u32;
        s.offsets.push(0);
        s.sample_offsets.push(0);
        for ((k, mp, sum), p) in sums.zip(kept) {
            assert!(p.is_empty() || p.len() == k as usize, "a pixel keeps all of its samples or none");
            for &(x, v) in p {
                s.x.push(x[0]);
                s.y.push(x[1]);
                s.r.push(v.r);
                s.g.push(v.g);
                s.b.push(v.b);
            }
            let kf = k.max(1) as f64;
            s.mean_pos.push([mp[0] / kf, mp[1] / kf]);
            s.sum.push(sum);
            count += k;
            s.offsets.push(count);
            s.sample_offsets.push(s.x.len() as u32);
        }
        s
    }

    /// Sets each kept sample's class from per-pixel lists in row-major order (an empty list: all class 0; else one
    /// class per kept sample of the pixel).
    pub fn set_labels(&mut self, labels: &[Vec<u16>]) {
        assert_eq!(labels.len() + 1, self.offsets.len());
        self.label = vec![0; self.x.len()];
        for (i, l) in labels.iter().enumerate() {
            if !l.is_empty() {
                let k = self.kept(i);
                assert_eq!(l.len(), k.len(), "pixel {i}: one class per kept sample");
                self.label[k].copy_from_slice(l);
            }
        }
    }

    pub fn count(&self, x: u32, y: u32) -> u32 {
        let i = (y * self.width + x) as usize;
        self.offsets[i + 1] - self.offsets[i]
    }

    /// Indices of pixel i's kept samples (empty where they are not kept).
    pub fn kept(&self, i: usize) -> std::ops::Range<usize> {
        self.sample_offsets[i] as usize..self.sample_offsets[i + 1] as usize
    }

    /// Film position of kept sample `k`.
    pub fn pos(&self, k: usize) -> [f32; 2] {
        [self.x[k], self.y[k]]
    }

    /// Radiance of kept sample `k`.
    pub fn value(&self, k: usize) -> Color {
        crate::math::color::rgb(self.r[k], self.g[k], self.b[k])
    }

    /// Samples in all (kept or not).
    pub fn len(&self) -> usize {
        self.offsets.last().map_or(0, |&n| n as usize)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Filter reach in standard deviations of its widest primal axis (weights beyond are < e^{−4.5}).
pub const FILTER_REACH: f64 = 3.0;
/// Filters whose narrowest primal standard deviation is at least this many pixels weigh each pixel at
/// its centre (the kernel then varies little across a pixel); narrower ones average it over the pixel.
pub const AGGREGATE_MIN_STD: f64 = 1.0;

/// A reconstruction filter is kept where the gathered value agrees with the pixel's own samples' mean
/// within this many standard deviations of their difference (3: a consistent filter is narrowed with
/// probability ≈ 0.3% for Gaussian noise).
pub const CONSISTENCY_Z: f64 = 3.0;
/// Half-width of the neighbourhood the bias is pooled over (2: 5×5 pixels).
const POOL: usize = 2;
/// Own samples a pixel needs before its filter is checked (below, the sample variance is too unreliable
/// for the test: with 2 samples it is below a tenth of the true one 8% of the time).
pub const CONSISTENCY_MIN_SAMPLES: f64 = 8.0;

/// Eq. 5.8 for every pixel: `I(p) = Σ h_p(s − p) L(s) / Σ h_p(s − p)` over the samples within
/// `FILTER_REACH` standard deviations (at most `max_radius` pixels) taken in pixels of p's region (see
/// `regions`; `None`: one region) and always p's own samples. A pixel whose filter reaches no sample
/// (density far below one) widens its search by doubling the radius (up to 4× `max_radius`) with the
/// filter made isotropic at that radius and regions ignored, so every pixel gets a value when samples
/// exist. With [`GatherFit::Linear`] each sum is the plane fitted over the same weights instead of their mean.
pub fn reconstruct(store: &SampleStore, filters: &[GaussianFilter], max_radius: f64, regions: Option<&[u32]>, fit: GatherFit) -> Vec<Color> {
    reconstruct_with_variance(store, filters, max_radius, regions, None, fit).into_iter().map(|(c, _)| c).collect()
}

/// A split pixel's class estimate is narrowed when it differs from the pixel's own samples of the class by more
/// than this many standard deviations (2: a consistent filter is narrowed with probability ≈ 5 %).
pub const CLASS_Z: f64 = 2.0;

/// Narrowing steps of the consistency check: level `l` has the filter's spectrum × 4^l (half its
/// deviation per step); [`OWN_LEVEL`] is the pixel's own mean. Levels are continuous (see [`consistency_levels`]):
/// between integers the filter is narrowed by 4^λ, between 2 and [`OWN_LEVEL`] its neighbours fade out ([`pair_weight`]).
const LEVELS: u8 = 3;
pub const OWN_LEVEL: f32 = LEVELS as f32;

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
/// two accepted levels (none of them when either settled on its own mean; fractional levels: [`pair_weight`]). The test is far sharper on a
/// quiet pixel than on a noisy one (a shadow next to a sunlit surface), so with one-sided decisions
/// bright pixels would average in dark samples that the dark pixels refused: energy lost
/// (`a_noisy_bright_side_keeps_its_energy_next_to_a_quiet_dark_side`).
pub fn reconstruct_with_variance(
    store: &SampleStore,
    filters: &[GaussianFilter],
    max_radius: f64,
    regions: Option<&[u32]>,
    sample_variance: Option<&[f64]>,
    fit: GatherFit,
) -> Vec<(Color, f64)> {
    reconstruct_with_levels(store, filters, max_radius, regions, sample_variance, fit).0
}

/// [`reconstruct_with_variance`] and each pixel's accepted level of the consistency check (0: the
/// analysis's filter; each step halves its deviation; [`OWN_LEVEL`]: the pixel's own mean; fractions between).
pub fn reconstruct_with_levels(
    store: &SampleStore,
    filters: &[GaussianFilter],
    max_radius: f64,
    regions: Option<&[u32]>,
    sample_variance: Option<&[f64]>,
    fit: GatherFit,
) -> (Vec<(Color, f64)>, Vec<f32>) {
    blended_levels(&Gather { store, filters, max_radius, regions, sample_variance, fit, cost: LevelCost::Pixel, across: Across::Off, frame: None }, BLEND_WIDTH)
}

/// What every gather of one reconstruction shares (the arguments of [`reconstruct_with_variance`]): the samples,
/// each pixel's filter (eqs. 5.7–5.8), the radius cap, the regions, one sample's variance per pixel, the fit.
#[derive(Clone, Copy)]
struct Gather<'a> {
    store: &'a SampleStore,
    filters: &'a [GaussianFilter],
    max_radius: f64,
    regions: Option<&'a [u32]>,
    sample_variance: Option<&'a [f64]>,
    fit: GatherFit,
    cost: LevelCost,
    across: Across,
    /// With [`Across::Lattice`] after the level check: each pixel's direction across its edge and its isotropic level.
    frame: Option<Frame<'a>>,
}

/// What the final gather of [`Across::Lattice`] needs besides each pixel's level: per pixel the unit direction n across
/// its edge ([`gradient_directions`]) and b, the number of its level's halvings taken along n too (b ≤ min(level, 2)).
#[derive(Clone, Copy)]
struct Frame<'a> {
    normals: &'a [[f64; 2]],
    along: &'a [f32],
}

impl Gather<'_> {
    /// The region pixel `i` gathers in (`None`: every pixel, as for an isolated pixel labelled to gather across
    /// regions, `regions::gathers_across`).
    fn region(&self, i: usize) -> Option<(&[u32], u32)> {
        self.regions.filter(|rg| !gathers_across(rg[i], rg.len())).map(|rg| (rg, rg[i]))
    }

    /// Whether pixel `i` is an isolated pixel that gathers across regions.
    fn across(&self, i: usize) -> bool {
        self.regions.is_some_and(|rg| gathers_across(rg[i], rg.len()))
    }
}

/// [`reconstruct_with_levels`] with the soft steps' width `width` ([`BLEND_WIDTH`]; 0: the discrete choice).
fn blended_levels(gs: &Gather, width: f64) -> (Vec<(Color, f64)>, Vec<f32>) {
    let floored = gs.sample_variance.filter(|_| gs.cost.rare()).and_then(|sv| rare_floor(gs.store, sv, gs.regions));
    let gs = &Gather { sample_variance: floored.as_deref().or(gs.sample_variance), ..*gs };
    let Gather { store, filters, max_radius, sample_variance, .. } = *gs;
    let (w, h) = (store.width as i64, store.height as i64);
    let n = (w * h) as usize;
    assert_eq!(filters.len(), n);
    let Checked { levels, gathered, normals, along } = match sample_variance {
        Some(_) => consistency_levels(gs, width),
        None => Checked { levels: vec![0.0; n], gathered: vec![[None; NODES]; n], normals: Vec::new(), along: Vec::new() },
    };
    // On the lattice every pixel's value is its final gather (the shortcut below holds for isotropic levels only).
    let lattice = (!normals.is_empty()).then_some(Frame { normals: &normals, along: &along });
    let gs = &Gather { frame: lattice, ..*gs };
    // Per integer level l, the pixels whose level is above l, summed over the rectangle [0, x) × [0, y) (index
    // y·(w+1) + x): a pixel at level l whose window holds no pixel above l gathers exactly what its level-l check
    // gathered (every pair then takes its kernel at l: [`pair_weight`]).
    let wl = w as usize + 1;
    let above: Vec<Vec<u32>> = (0..if lattice.is_some() { 0 } else { LEVELS })
        .map(|l| {
            let mut a = vec![0u32; wl * (h as usize + 1)];
            for y in 0..h as usize {
                for x in 0..w as usize {
                    a[(y + 1) * wl + x + 1] = a[y * wl + x + 1] + a[(y + 1) * wl + x] - a[y * wl + x] + (levels[y * w as usize + x] > l as f32) as u32;
                }
            }
            a
        })
        .collect();
    let (lv, above, gathered) = (&levels, &above, &gathered);
    let out = (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..w).map(move |x| {
                let i = (y * w + x) as usize;
                let c = [x as f64 + 0.5, y as f64 + 0.5];
                let lp = lv[i];
                let own = store.offsets[i + 1] - store.offsets[i];
                if lp >= OWN_LEVEL && own > 0 {
                    return own_mean(store, sample_variance, i);
                }
                if let Some(g) = (lattice.is_none() && lp.fract() == 0.0 && lp < OWN_LEVEL).then(|| gathered[i][node(lp as usize, lp as usize)]).flatten() {
                    let (f, above) = (narrowed(&filters[i], lp), &above[lp as usize]);
                    let r = f.radius(FILTER_REACH).min(max_radius).max(0.5);
                    let (x0, x1) = (((c[0] - r).floor() as i64).max(0) as usize, ((c[0] + r).floor() as i64).min(w - 1) as usize + 1);
                    let (y0, y1) = (((c[1] - r).floor() as i64).max(0) as usize, ((c[1] + r).floor() as i64).min(h - 1) as usize + 1);
                    if above[y1 * wl + x1] + above[y0 * wl + x0] == above[y0 * wl + x1] + above[y1 * wl + x0] {
                        return g;
                    }
                }
                if let Some(Frame { normals, along }) = lattice {
                    // On the lattice at a whole node, where no pixel in reach is narrower along either axis (or at its own
                    // mean), the final gather is the check's ([`lattice_pair`]).
                    let b = along[i];
                    if let Some(g) = (lp.fract() == 0.0 && b.fract() == 0.0 && lp < OWN_LEVEL).then(|| gathered[i][node(lp as usize, b as usize)]).flatten() {
                        let r = lattice_filter(&filters[i], normals[i], lp, b).radius(FILTER_REACH).min(max_radius).max(0.5);
                        let (x0, x1) = (((c[0] - r).floor() as i64).max(0), ((c[0] + r).floor() as i64).min(w - 1));
                        let (y0, y1) = (((c[1] - r).floor() as i64).max(0), ((c[1] + r).floor() as i64).min(h - 1));
                        let wider = |q: usize| lv[q] <= lp && along[q] <= b;
                        if (y0..=y1).all(|yy| (x0..=x1).all(|xx| wider((yy * w + xx) as usize))) {
                            return g;
                        }
                    }
                }
                let (v, var, _) = final_gather(gs, lv, i, &mut |_, _| {});
                (v, var)
            })
        })
        .collect();
    (out, levels)
}

/// [`reconstruct_with_levels`] with the pixels `edges` splits (isolated: a still edge crosses them) estimated
/// by class instead of by their own mean: each class c ≥ 1 (a surface continuous with a neighbour region R_c)
/// is the gather (eq. 5.8) of R_c's pixel means and of the other split pixels' R_c samples (their class mean,
/// weighed by its share of their samples), with the filter of the class's neighbour at its accepted level
/// (pairs as in the gather: a pixel at [`OWN_LEVEL`] is left out); class 0 (surfaces no neighbour region shows)
/// is the mean of the pixel's own class-0 samples. The classes are weighed by the pixel's coverage
/// `F_c = (k_c + n_c) / (K + n)`, its K stratified coverage rays (`regions::COVERAGE_RAYS`) and n own samples
/// counted together: F_c converges to the pixel's coverage as samples are added, and with K the fractions are
/// far less noisy than the own samples' alone (the between-surface part of an edge pixel's own variance). The
/// pixel keeps its own mean when a covered class has no estimate (class 0 without own samples), when the
/// estimate disagrees with the own mean by more than [`CONSISTENCY_Z`] standard deviations, or when its variance
/// plus its squared bias (`d² − Var(d)` against the own mean, pooled over the split pixels of its 5×5 window: an
/// edge's classes are biased alike along it) exceeds the own mean's variance (both with at least
/// [`CONSISTENCY_MIN_SAMPLES`] own samples): with many samples the own mean is better than a biased split.
/// Needs `regions` and the samples' classes (`store.label`).
pub fn reconstruct_with_edges(
    store: &SampleStore,
    filters: &[GaussianFilter],
    max_radius: f64,
    regions: Option<&[u32]>,
    sample_variance: Option<&[f64]>,
    edges: Option<&EdgeClasses>,
    fit: GatherFit,
    cost: LevelCost,
    across: Across,
) -> (Vec<(Color, f64)>, Vec<f32>) {
    let (mut out, levels) = blended_levels(&Gather { store, filters, max_radius, regions, sample_variance, fit, cost, across, frame: None }, BLEND_WIDTH);
    if let (Some(edges), Some(rg)) = (edges, regions) {
        if !store.label.is_empty() && !edges.is_empty() {
            let (sums, class_var) = class_sums(store, edges);
            // The class gathers take the nearest integer levels.
            let whole: Vec<u8> = levels.iter().map(|&l| l.round() as u8).collect();
            let split = EdgeGather { gs: Gather { store, filters, max_radius, regions, sample_variance, fit, cost, across, frame: None }, regions: rg, levels: &whole, edges, sums: &sums, class_var: &class_var };
            let est: Vec<Option<(Color, f64, Option<[f64; 3]>)>> = (0..edges.pixels.len()).into_par_iter().map(|k| split.estimate(k)).collect();
            let w = store.width as usize;
            let h = store.height as usize;
            for (k, e) in est.iter().enumerate() {
                let Some((v, var, check)) = *e else { continue };
                let i = edges.pixels[k].pixel as usize;
                if let Some([_, _, own_var]) = check {
                    // The split estimate's squared bias, pooled over the split pixels of the 5×5 window.
                    let (x, y) = (i % w, i / w);
                    let (mut b2, mut m) = (0.0f64, 0.0f64);
                    for yy in y.saturating_sub(POOL)..(y + POOL + 1).min(h) {
                        for xx in x.saturating_sub(POOL)..(x + POOL + 1).min(w) {
                            if let Some(Some((_, _, Some([d2, vd, _])))) = edges.slot(yy * w + xx).map(|s| est[s]) {
                                b2 += d2 - vd;
                                m += 1.0;
                            }
                        }
                    }
                    if var + (b2 / m).max(0.0) > own_var {
                        continue;
                    }
                }
                out[i] = (v, var);
            }
        }
    }
    (out, levels)
}

/// Per split pixel and class: the count and sum of its samples of that class, and their luminance's sample
/// variance (NaN below two samples).
fn class_sums(store: &SampleStore, edges: &EdgeClasses) -> (Vec<[(u32, [f64; 3]); MAX_CLASSES]>, Vec<[f64; MAX_CLASSES]>) {
    edges
        .pixels
        .iter()
        .map(|e| {
            let i = e.pixel as usize;
            let mut s = [(0u32, [0.0f64; 3]); MAX_CLASSES];
            let mut lum = [(0.0f64, 0.0f64); MAX_CLASSES];
            for k in store.kept(i) {
                let c = (store.label[k] as usize).min(MAX_CLASSES - 1);
                s[c].0 += 1;
                s[c].1[0] += store.r[k] as f64;
                s[c].1[1] += store.g[k] as f64;
                s[c].1[2] += store.b[k] as f64;
                let l = store.value(k).luminance() as f64;
                lum[c].0 += l;
                lum[c].1 += l * l;
            }
            let var = std::array::from_fn(|c| {
                let n = s[c].0 as f64;
                if n >= 2.0 {
                    ((lum[c].1 - lum[c].0 * lum[c].0 / n) / (n - 1.0)).max(0.0)
                } else {
                    f64::NAN
                }
            });
            (s, var)
        })
        .unzip()
}

/// What [`reconstruct_with_edges`] needs to estimate a split pixel.
struct EdgeGather<'a> {
    gs: Gather<'a>,
    regions: &'a [u32],
    levels: &'a [u8],
    edges: &'a EdgeClasses,
    sums: &'a [[(u32, [f64; 3]); MAX_CLASSES]],
    class_var: &'a [[f64; MAX_CLASSES]],
}

impl EdgeGather<'_> {
    fn count(&self, i: usize) -> u32 {
        self.gs.store.offsets[i + 1] - self.gs.store.offsets[i]
    }

    fn var_of(&self, i: usize) -> f64 {
        self.gs.sample_variance.map_or(0.0, |sv| sv[i])
    }

    /// The `k`-th split pixel's value and variance (see [`reconstruct_with_edges`]), with `(d², Var(d), Var(own
    /// mean))` of its difference d from the own mean's luminance from [`CONSISTENCY_MIN_SAMPLES`] own samples;
    /// `None`: keep its own mean.
    fn estimate(&self, k: usize) -> Option<(Color, f64, Option<[f64; 3]>)> {
        let e = &self.edges.pixels[k];
        let i = e.pixel as usize;
        let n = self.count(i);
        let total = COVERAGE_RAYS as f64 + n as f64;
        let (mut value, mut var) = ([0.0f64; 3], 0.0f64);
        for c in 0..e.classes as usize {
            let (nc, sc) = self.sums[k][c];
            let frac = (e.coverage[c] as f64 + nc as f64) / total;
            if frac == 0.0 {
                continue;
            }
            let (v, vv) = if c == 0 {
                if nc == 0 {
                    return None;
                }
                let inv = 1.0 / nc as f64;
                ([sc[0] * inv, sc[1] * inv, sc[2] * inv], self.var_of(i) * inv)
            } else {
                self.class_value(k, c)?
            };
            for ch in 0..3 {
                value[ch] += frac * v[ch];
            }
            var += frac * frac * vv;
        }
        let value = crate::math::color::rgb(value[0] as f32, value[1] as f32, value[2] as f32);
        let mut check = None;
        if n as f64 >= CONSISTENCY_MIN_SAMPLES && self.gs.sample_variance.is_some() {
            let (m, own_var) = own_mean(self.gs.store, self.gs.sample_variance, i);
            let d = (value.luminance() - m.luminance()) as f64;
            if d * d > CONSISTENCY_Z * CONSISTENCY_Z * (own_var + var) {
                return None;
            }
            check = Some([d * d, own_var + var, own_var]);
        }
        Some((value, var, check))
    }

    /// Class `c` (≥ 1) of the `k`-th split pixel and its variance: the gather over its region's pixels and the
    /// other split pixels' samples of that region at the first level (from the class's neighbour's) whose value
    /// agrees with the pixel's own samples of the class within [`CLASS_Z`] standard deviations (checked from
    /// [`CONSISTENCY_MIN_SAMPLES`] of them; the class's value near an edge may differ from its region's a few
    /// pixels away: a contact shadow, a sphere's rim); else the own samples' mean.
    fn class_value(&self, k: usize, c: usize) -> Option<([f64; 3], f64)> {
        let e = &self.edges.pixels[k];
        let j = e.filter_pixel[c] as usize;
        let (nc, sc) = self.sums[k][c];
        let own = if nc > 0 {
            let inv = 1.0 / nc as f64;
            let var = if self.class_var[k][c].is_finite() { self.class_var[k][c] } else { self.var_of(e.pixel as usize) };
            Some(([sc[0] * inv, sc[1] * inv, sc[2] * inv], var * inv))
        } else {
            None
        };
        let checked = own.filter(|_| nc as f64 >= CONSISTENCY_MIN_SAMPLES);
        for level in self.levels[j].min(LEVELS - 1)..LEVELS {
            let Some((v, var)) = self.class_gather(k, c, level) else { break };
            let Some((m, own_var)) = checked else { return Some((v, var)) };
            let lum = |x: &[f64; 3]| crate::math::color::rgb(x[0] as f32, x[1] as f32, x[2] as f32).luminance() as f64;
            let d = lum(&v) - lum(&m);
            if d * d <= CLASS_Z * CLASS_Z * (own_var + var) {
                return Some((v, var));
            }
        }
        own.or_else(|| {
            let cnt = self.count(j);
            let inv = 1.0 / cnt.max(1) as f64;
            let s = self.gs.store.sum[j];
            (cnt > 0).then(|| ([s[0] * inv, s[1] * inv, s[2] * inv], self.var_of(j) * inv))
        })
    }

    /// The gather of [`Self::class_value`] at `mine` (the class neighbour's filter narrowed `mine` times); `None`
    /// when it reaches no sample.
    fn class_gather(&self, k: usize, c: usize, mine: u8) -> Option<([f64; 3], f64)> {
        let e = &self.edges.pixels[k];
        let (i, region, j) = (e.pixel as usize, e.region[c], e.filter_pixel[c] as usize);
        let store = self.gs.store;
        let f = narrowed(&self.gs.filters[j], mine as f32);
        let kernel = Kernel::of(&f);
        let r = f.radius(FILTER_REACH).min(self.gs.max_radius).max(0.5);
        let (w, h) = (store.width as i64, store.height as i64);
        let centre = [(i as i64 % w) as f64 + 0.5, (i as i64 / w) as f64 + 0.5];
        let (x0, x1) = (((centre[0] - r).floor() as i64).max(0), ((centre[0] + r).floor() as i64).min(w - 1));
        let (y0, y1) = (((centre[1] - r).floor() as i64).max(0), ((centre[1] + r).floor() as i64).min(h - 1));
        let (mut sum, mut wsum, mut var) = ([0.0f64; 3], 0.0f64, 0.0f64);
        for py in y0..=y1 {
            for px in x0..=x1 {
                let q = (py * w + px) as usize;
                // (sum of the samples standing for the class, their count, the share of q's weight, pair level)
                let (s, nq, share, level) = if self.regions[q] == region {
                    let cnt = self.count(q);
                    if cnt == 0 {
                        continue;
                    }
                    let lq = if q == j { mine } else { self.levels[q].max(mine) };
                    if lq >= LEVELS {
                        continue;
                    }
                    (store.sum[q], cnt, 1.0, lq)
                } else if let (Some(sq), Some(eq)) = (self.edges.slot(q), self.edges.edge(q)) {
                    let Some(cq) = (1..eq.classes as usize).find(|&cq| eq.region[cq] == region) else { continue };
                    let (nc, sc) = self.sums[sq][cq];
                    if nc == 0 {
                        continue;
                    }
                    (sc, nc, nc as f64 / self.count(q) as f64, mine)
                } else {
                    continue;
                };
                let scale = (1u32 << (2 * (level - mine) as u32)) as f64;
                let wt = share * pixel_weight(px, py, centre, scale, &kernel.quad, r * r, kernel.min_var / scale);
                if wt == 0.0 {
                    continue;
                }
                let inv = 1.0 / nq as f64;
                for ch in 0..3 {
                    sum[ch] += wt * s[ch] * inv;
                }
                wsum += wt;
                var += wt * wt * self.var_of(q) * inv;
            }
        }
        (wsum > 1e-300).then(|| {
            let s = 1.0 / wsum;
            ([sum[0] * s, sum[1] * s, sum[2] * s], var * s * s)
        })
    }
}

/// Pixel `i`'s reconstructed value, variance and effective-weight coefficients ([`Fitted`]) given every pixel's
/// accepted `levels` (pixel `i` not at [`OWN_LEVEL`]), calling `visit(q, w_q)` for each pixel q gathered.
fn final_gather(gs: &Gather, levels: &[f32], i: usize, visit: &mut impl FnMut(usize, f64)) -> (Color, f64, [f64; 3]) {
    let Gather { store, filters, max_radius, sample_variance, fit, .. } = *gs;
    let w = store.width as usize;
    let c = [(i % w) as f64 + 0.5, (i / w) as f64 + 0.5];
    let lp = levels[i];
    let region = gs.region(i);
    let (f, pairs) = match gs.frame {
        Some(Frame { normals, along }) => {
            let f = lattice_filter(&filters[i], normals[i], lp.min(MAX_NARROWING), along[i]);
            (f, Pairs::Lattice { levels, along, mine: (lp, along[i]), filter: &filters[i], n: normals[i] })
        }
        None => (narrowed(&filters[i], lp.min(MAX_NARROWING)), Pairs::Levels(levels, lp)),
    };
    let r = f.radius(FILTER_REACH).min(max_radius).max(0.5);
    if let Some(g) = gather(store, c, r, i, region, sample_variance, &Kernel::of(&f), pairs, fit, visit) {
        return (g.value, g.var, g.u);
    }
    let mut r2 = r;
    while r2 < 4.0 * max_radius.max(1.0) {
        r2 *= 2.0;
        let s2 = (r2 / FILTER_REACH).powi(2);
        let iso = Kernel { quad: [[0.5 / s2, 0.0], [0.0, 0.5 / s2]], min_var: s2 };
        if let Some(g) = gather(store, c, r2, i, None, sample_variance, &iso, Pairs::All, fit, visit) {
            return (g.value, g.var, g.u);
        }
    }
    (Color::BLACK, 0.0, [0.0; 3])
}

/// Per pixel q, the variance its own samples add to the reconstruction: `Σ_p g_p w_pq² σ_q²/n_q / W_p²`
/// over the pixels p whose gather (at the `levels` of [`reconstruct_with_levels`]) holds q, so that
/// `Σ_q credit_q = Σ_p g_p Var(I_p)` (`g`: a weight per estimate, e.g. 1/(I_p² + 0.01) for the relative
/// MSE; `sample_variance`: one sample's variance per pixel, as given to the reconstruction). A pixel's
/// credit falls as 1/n_q with its own samples, so an allocation driven by it gives samples to the
/// pixels whose samples cause the variance (a wire's), not to quiet neighbours whose estimates merely
/// show it (`a_wire_between_pixel_centres_does_not_pour_samples_into_its_quiet_neighbours`).
pub fn variance_credit(
    store: &SampleStore,
    filters: &[GaussianFilter],
    max_radius: f64,
    regions: Option<&[u32]>,
    sample_variance: &[f64],
    levels: &[f32],
    g: &[f64],
    fit: GatherFit,
) -> Vec<f64> {
    let n = (store.width * store.height) as usize;
    assert!(filters.len() == n && sample_variance.len() == n && levels.len() == n && g.len() == n);
    let per_sample = |q: usize| sample_variance[q] / (store.offsets[q + 1] - store.offsets[q]).max(1) as f64;
    let gathers = Gather { store, filters, max_radius, regions, sample_variance: Some(sample_variance), fit, cost: LevelCost::Pixel, across: Across::Off, frame: None };
    (0..n)
        .into_par_iter()
        .fold(
            || (vec![0.0f64; n], Vec::new()),
            |(mut acc, mut taps): (Vec<f64>, Vec<(usize, f64)>), i| {
                let own = store.offsets[i + 1] - store.offsets[i];
                if levels[i] >= OWN_LEVEL && own > 0 {
                    acc[i] += g[i] * per_sample(i);
                    return (acc, taps);
                }
                taps.clear();
                let (_, _, u) = final_gather(&gathers, levels, i, &mut |q, wq| taps.push((q, wq)));
                let c = [(i % store.width as usize) as f64 + 0.5, (i / store.width as usize) as f64 + 0.5];
                for &(q, wq) in &taps {
                    let d = store.mean_pos[q];
                    let l = wq * (u[0] + u[1] * (d[0] - c[0]) + u[2] * (d[1] - c[1]));
                    acc[q] += g[i] * l * l * per_sample(q);
                }
                (acc, taps)
            },
        )
        .map(|(acc, _)| acc)
        .reduce(
            || vec![0.0f64; n],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x += y;
                }
                a
            },
        )
}

/// `f` with its spectrum × 4^level (its deviation halved `level` times).
fn narrowed(f: &GaussianFilter, level: f32) -> GaussianFilter {
    let s = pow4(level);
    GaussianFilter { spectrum: crate::frequency::linalg::scale(&f.spectrum, s), quad: crate::frequency::linalg::scale(&f.quad, s) }
}

/// 4^x, exact at integers.
#[inline(always)]
fn pow4(x: f32) -> f64 {
    if x.fract() == 0.0 && (0.0..=26.0).contains(&x) {
        (1u64 << (2 * x as u32)) as f64
    } else {
        (2.0 * x as f64).exp2()
    }
}

/// The narrowest level that is a filter (2): between it and [`OWN_LEVEL`] the neighbours fade out.
const MAX_NARROWING: f32 = (LEVELS - 1) as f32;

/// How pixel p (level `lp`) weighs pixel q (level `lq`, `is_own`: q = p) in its gather (eq. 5.8 with the pair rule of
/// [`reconstruct_with_variance`]): at the pair's level λ = max(lp, lq), its kernel scale relative to p's own kernel
/// (4^(min(λ, 2) − min(lp, 2))) and a factor on its weight (3 − λ between level 2 and [`OWN_LEVEL`], 1 below); `None` at
/// [`OWN_LEVEL`]. p's own samples keep their weight. Continuous in both levels, so the gathered value is continuous in
/// the decisions' statistics; at integer levels the gather of the discrete check.
#[inline(always)]
fn pair_weight(lp: f32, lq: f32, is_own: bool) -> Option<(f64, f64)> {
    if is_own || lq <= lp {
        return Some((1.0, if is_own || lp <= MAX_NARROWING { 1.0 } else { (OWN_LEVEL - lp) as f64 }));
    }
    if lq >= OWN_LEVEL {
        return None;
    }
    let fade = if lq > MAX_NARROWING { (OWN_LEVEL - lq) as f64 } else { 1.0 };
    let d = lq.min(MAX_NARROWING) - lp.min(MAX_NARROWING);
    Some((if d == 0.0 { 1.0 } else { pow4(d) }, fade))
}

/// Which kernel a gather ([`gather`]) weighs each pixel q with.
#[derive(Clone, Copy)]
enum Pairs<'a> {
    /// Its own kernel for every pixel.
    All,
    /// The pair rule ([`pair_weight`]): every pixel's level and the gathering pixel's.
    Levels(&'a [f32], f32),
    /// The pair rule on the lattice ([`lattice_pair`]): every pixel's level and isotropic level ([`Frame`]), the gathering
    /// pixel's two, its level-0 filter and its direction n.
    Lattice { levels: &'a [f32], along: &'a [f32], mine: (f32, f32), filter: &'a GaussianFilter, n: [f64; 2] },
}

/// [`pair_weight`] on the lattice ([`Across::Lattice`]): pixel p at level `mine` = (a, b) (a halvings across p's n, b of
/// them along it too) weighs q at `theirs` with p's filter at the node (min(max(a_p, a_q), 2), max(b_p, b_q)), the
/// narrower of the two along each axis, and the factor `3 − max(a_p, a_q)` beyond level 2; `None` where q is at
/// [`OWN_LEVEL`]. Returns (factor, node). Where every b equals min(a, 2) this is [`pair_weight`]'s kernel.
#[inline(always)]
fn lattice_pair(mine: (f32, f32), theirs: (f32, f32), is_own: bool) -> Option<(f64, (f32, f32))> {
    if is_own {
        return Some((1.0, (mine.0.min(MAX_NARROWING), mine.1)));
    }
    if theirs.0 >= OWN_LEVEL {
        return None;
    }
    let a = mine.0.max(theirs.0);
    let fade = if a > MAX_NARROWING { (OWN_LEVEL - a) as f64 } else { 1.0 };
    Some((fade, (a.min(MAX_NARROWING), mine.1.max(theirs.1))))
}

/// `f` narrowed on the lattice: its deviation across the unit direction `n` halved `a` times and along it `b ≤ a` times,
/// spectrum and quad `4^b P M P` with `P = I + (2^(a − b) − 1) n nᵀ` (bench/regions/README.md, "Session 17 (narrow17)");
/// [`narrowed`]`(f, a)` where `a = b`.
fn lattice_filter(f: &GaussianFilter, n: [f64; 2], a: f32, b: f32) -> GaussianFilter {
    if a == b {
        return narrowed(f, a);
    }
    let e = ((a - b) as f64).exp2() - 1.0;
    let p = [[1.0 + e * n[0] * n[0], e * n[0] * n[1]], [e * n[0] * n[1], 1.0 + e * n[1] * n[1]]];
    let k = pow4(b);
    let squeeze = |m: &crate::frequency::linalg::Mat2| crate::frequency::linalg::scale(&crate::frequency::linalg::congruence(m, &p), k);
    GaussianFilter { spectrum: squeeze(&f.spectrum), quad: squeeze(&f.quad) }
}

/// [`Kernel::of`]`(`[`lattice_filter`]`(f, n, a, b))` from the quad alone, its narrowest primal variance `1 / (2 λ_max)`
/// in closed form (the final gather forms one for each pair node it meets: [`lattice_pair`]).
fn lattice_kernel(f: &GaussianFilter, n: [f64; 2], a: f32, b: f32) -> Kernel {
    let q = lattice_filter(&GaussianFilter { spectrum: f.quad, quad: f.quad }, n, a, b).quad;
    let half = 0.5 * (q[0][0] + q[1][1]);
    let top = half + (0.25 * (q[0][0] - q[1][1]).powi(2) + q[0][1] * q[0][1]).sqrt();
    Kernel { quad: q, min_var: 0.5 / top }
}

/// The level check's candidate filters (`across`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Across {
    /// The isotropic levels: each step halves the filter's deviation ([`narrowed`]).
    Off,
    /// The lattice: from each level both the isotropic step and the step across the pixel's edge ([`lattice_filter`],
    /// n from [`gradient_directions`]) are weighed, the larger net gain taken ([`consistency_levels`]).
    Lattice,
    /// [`Across::Lattice`] with n turned 90° (narrowing along the edge): a control, which must not gain.
    Turned,
}

impl Across {
    pub fn parse(s: &str) -> Option<Across> {
        match s {
            "off" => Some(Across::Off),
            "lattice" => Some(Across::Lattice),
            "turned" => Some(Across::Turned),
            _ => None,
        }
    }
}

/// Nodes of the lattice with levels 0..[`LEVELS`]: (a, b) at `node(a, b)`; the isotropic levels are (l, l).
const NODES: usize = (LEVELS as usize) * (LEVELS as usize + 1) / 2;

/// Index of the lattice node (a, b), b ≤ a: a halvings of the deviation across n, b of them along it too.
#[inline(always)]
fn node(a: usize, b: usize) -> usize {
    a * (a + 1) / 2 + b
}

/// Deviation of the Gaussian the structure tensor's products are smoothed with (px; as bench/regions/rotor.py).
const STRUCTURE_SIGMA: f64 = 1.5;

/// Per pixel of a `w`-wide luminance image, the unit direction of its dominant gradient: the leading eigenvector of
/// the structure tensor of `ln(max(L, 0) + 10⁻³)` (central differences, one-sided at the border; the products
/// smoothed by a Gaussian of [`STRUCTURE_SIGMA`] px, normalised within the image), `(1, 0)` where it is flat.
fn gradient_directions(lum: &[f64], w: usize) -> Vec<[f64; 2]> {
    let h = lum.len() / w;
    let l: Vec<f64> = lum.iter().map(|&v| (v.max(0.0) + 1e-3).ln()).collect();
    let grad = |i: usize| {
        let (x, y) = (i % w, i / w);
        let d = |a: usize, b: usize, span: usize| if span == 0 { 0.0 } else { (l[b] - l[a]) / span as f64 };
        let (xa, xb) = (x.saturating_sub(1), (x + 1).min(w - 1));
        let (ya, yb) = (y.saturating_sub(1), (y + 1).min(h - 1));
        [d(y * w + xa, y * w + xb, xb - xa), d(ya * w + x, yb * w + x, yb - ya)]
    };
    let products: Vec<[f64; 3]> = (0..w * h).map(|i| { let [gx, gy] = grad(i); [gx * gx, gx * gy, gy * gy] }).collect();
    let reach = (4.0 * STRUCTURE_SIGMA).ceil() as i64;
    let taps: Vec<f64> = (-reach..=reach).map(|d| (-0.5 * (d as f64 / STRUCTURE_SIGMA).powi(2)).exp()).collect();
    // Separable: along rows, then along columns.
    let smooth = |src: &[[f64; 3]], horizontal: bool| -> Vec<[f64; 3]> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                let (mut acc, mut wsum) = ([0.0; 3], 0.0);
                for (k, &t) in taps.iter().enumerate() {
                    let (xx, yy) = if horizontal { (x + k as i64 - reach, y) } else { (x, y + k as i64 - reach) };
                    if xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64 {
                        continue;
                    }
                    let v = src[(yy * w as i64 + xx) as usize];
                    for c in 0..3 {
                        acc[c] += t * v[c];
                    }
                    wsum += t;
                }
                [acc[0] / wsum, acc[1] / wsum, acc[2] / wsum]
            })
            .collect()
    };
    let j = smooth(&smooth(&products, true), false);
    j.iter()
        .map(|&[jxx, jxy, jyy]| {
            let ang = 0.5 * (2.0 * jxy).atan2(jxx - jyy);
            [ang.cos(), ang.sin()]
        })
        .collect()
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
fn deviation(gs: &Gather, i: usize, f: &GaussianFilter) -> Option<([f64; 4], (Color, f64))> {
    let Gather { store, max_radius, fit, sample_variance, .. } = *gs;
    let sv = sample_variance.expect("the consistency check needs each pixel's sample variance");
    let w = store.width as usize;
    let c = [(i % w) as f64 + 0.5, (i / w) as f64 + 0.5];
    let (mean, own_var) = own_mean(store, Some(sv), i);
    let m = mean.luminance() as f64;
    let region = gs.region(i);
    let r = f.radius(FILTER_REACH).min(max_radius).max(0.5);
    let Fitted { value: g, var, own: alpha, .. } = gather(store, c, r, i, region, Some(sv), &Kernel::of(f), Pairs::All, fit, &mut |_, _| {})?;
    let mut d = (g.luminance() as f64) - m;
    if d.abs() <= 1e-6 * m.abs() {
        d = 0.0;
    }
    Some(([d * d, deviation_variance(var, own_var, alpha), var, alpha], (g, var)))
}

/// `Var(d)` of [`deviation`] for a gathered value of variance `var` holding the share `alpha` of an own mean of variance `own`.
fn deviation_variance(var: f64, own: f64, alpha: f64) -> f64 {
    (var.min(own) + (1.0 - 2.0 * alpha) * own).max((1.0 - alpha) * (1.0 - alpha) * own)
}

/// A level is narrowed only when the error it removes exceeds the variance narrowing adds by this many standard
/// deviations of the pooled estimate (2: where the pixels' variances are under-estimated, as where rare bright
/// samples are missed, the estimate's excess alone does not narrow: snooker's cloth at 256 spp lost its variance
/// reduction without it, variance +33 %).
pub const BIAS_Z: f64 = 2.0;

/// `b_l² − b_{l+1}²` per `E[δ]²` (see [`consistency_levels`]) for a smooth signal, whose bias scales as σ²:
/// `b_{l+1} = b_l / 4`, `E[δ] = 3/4 b_l`, so `(1 − 1/16) / (3/4)² = 5/3`.
const STEP_GAIN: f64 = 5.0 / 3.0;

/// Width of the soft decision, in standard deviations of its pooled estimate (see [`consistency_levels`]): a step is
/// taken by the fraction `t = ½ + excess / (BLEND_WIDTH · sd)`, clamped to [0, 1] (`excess`: by how much the estimated
/// gain of narrowing exceeds its cost plus [`BIAS_Z`] sd, the discrete rule's narrow-iff-positive). 4: at 256 uniform
/// spp, full resolution, the helicopter is better on 3 of 3 seeds at widths 2, 4, 8 and 16 (−1.7, −3.0, −5.0, −6.3 %:
/// bias² and variance both fall), the snooker equal at 4 and worse at 8 and 16 (+4 %, +8 %; balls and glint variance).
/// `bench/equal_time/decompose/README.md`, "Session 12 (var12)".
pub const BLEND_WIDTH: f64 = 4.0;

/// The soft step's fraction for `excess` over an estimate of standard deviation `sd` (see [`BLEND_WIDTH`], here
/// `width`); the discrete step (0 or 1) where `width · sd` is 0 or not finite.
fn blend(excess: f64, sd: f64, width: f64) -> f64 {
    let width = width * sd;
    if width > 0.0 && width.is_finite() && excess.is_finite() {
        (0.5 + excess / width).clamp(0.0, 1.0)
    } else {
        // As the discrete rule, which narrows unless the excess is shown not positive.
        !(excess <= 0.0) as u8 as f64
    }
}

/// Margin of an isolated pixel's level choice across regions, in sd of its pooled squared-bias estimate (see
/// [`consistency_levels`]).
const ACROSS_Z: f64 = 1.0;
/// Half-width of the neighbourhood an isolated pixel's estimates across regions are pooled over (its fellow isolated
/// pixels along the edge; 4: 9×9 pixels).
const ACROSS_POOL: usize = 4;

/// `Var(g_l − g_{l+1}) / Var(g_{l+1})` for nested Gaussian gathers of σ and σ/2 over pixels of equal variance
/// (`Var(g) ∝ 1/σ²`, `Cov(g_l, g_{l+1}) = 1.6 Var(g_l)`: `1/4 + 1 − 2 · 0.4 = 0.45`).
const STEP_VARIANCE: f64 = 0.45;

/// [`STEP_VARIANCE`] for the step across the edge only ([`lattice_filter`]: σ to σ/2 across n, σ along it): the
/// along axis' factors cancel and across `Var(g_l) = ½ Var(g_{l+1})`, `Cov = Var(g_{l+1}) / √2.5`, so
/// `½ + 1 − 2/√2.5 = 0.235` (continuous gather; `the_step_variances_are_the_measured_ones`).
const ACROSS_STEP_VARIANCE: f64 = 0.235;

/// Per pixel, the widest level (0: the analysis's filter, each level halves its deviation; [`OWN_LEVEL`]: the
/// pixel's own mean) whose estimated error is not above the next narrower one's; 0 below
/// [`CONSISTENCY_MIN_SAMPLES`] own samples. Narrowing from level l to l + 1 removes squared bias
/// `b_l² − b_{l+1}²`, [`STEP_GAIN`] `E[δ]²` for a smooth signal (δ = g_l − g_{l+1}, the step between the two
/// gathered luminances; `E[δ]²` when the narrower level is unbiased), and adds the variance
/// `Var(g_{l+1}) − Var(g_l)`: level l is kept unless [`STEP_GAIN`] `E[δ]²`, estimated as the mean of
/// `δ² − Var(δ)` over the pixel's checked 5×5 neighbours in its region (`Var(δ)` = [`STEP_VARIANCE`]
/// `Var(g_{l+1})`), exceeds that variance by [`BIAS_Z`] standard deviations of the estimate (an estimate of the
/// risk difference, as Stein's unbiased risk estimate chooses a filter: Li, Wu and Chuang 2012). From level 2 to
/// the own mean the same with the deviation from the own mean ([`deviation`]: `d² − Var(d)` against the own
/// mean's variance less level 2's). A level whose own deviation exceeds [`CONSISTENCY_Z`] standard deviations
/// (an edge inside the filter) is refused outright.
///
/// Each step is soft (a fraction `t_l` of [`blend`], 0 or 1 away from the rule's threshold): the level is
/// `λ = t_0 + t_0 t_1 + t_0 t_1 t_2` (a refused level l: `t_l = 1`), continuous in the statistics, so that
/// the gathered value ([`pair_weight`]) does not jump between seeds whose statistics fall on either side of the
/// threshold (at uniform 420 spp the level switching was ≈ 13 % of the helicopter's error).
///
/// Why the risk and not a test against the own mean: the previous rule kept a level unless its pooled squared
/// bias against the own mean was shown beyond that estimate's noise, which lets through biases of about half the
/// own mean's variance, far more than narrowing adds at hundreds of samples a pixel: a filter too wide for a
/// smooth signal (a texture, a penumbra) kept its bias as the samples grew (helicopter, `--time 8` at 90–130
/// spp: the chosen levels' modelled error 1.8× the per-pixel oracle's over {0, 1, 2, own}, two thirds of the
/// excess from levels wider than the oracle's; `bench/equal_time/decompose/README.md`, "Session 9"). The step
/// between levels holds no own-mean noise, so its estimate is several times sharper. Tests:
/// `a_filter_too_wide_for_a_smooth_texture_does_not_add_error`, `the_level_choice_stays_within_a_bound_of_the_oracle_on_a_gradient_with_an_edge`.
/// Also each pixel's gathered value and variance at each level it checked (`None` where it did not).
///
/// With [`Across::Lattice`] the levels are a path on the lattice of [`lattice_filter`]: from node (l, b) both the
/// isotropic step to (l + 1, b + 1) and the step across the pixel's edge to (l + 1, b) are weighed with the rule's
/// excess (the across step's `Var(δ)` = [`ACROSS_STEP_VARIANCE`] `Var(g_{l+1})`; [`STEP_GAIN`] holds for it where the
/// signal varies across n only, whose bias falls 4× a step), and the larger one is taken (a refused level: taken
/// whole), softly as above: the level λ counts every step, the isotropic level every isotropic step. n is the
/// dominant gradient of the level-0 gather ([`gradient_directions`]). bench/regions/README.md, "Session 17 (narrow17)".
fn consistency_levels(gs: &Gather, width: f64) -> Checked {
    let Gather { store, filters, regions, sample_variance, .. } = *gs;
    let sv = sample_variance.expect("the consistency check needs each pixel's sample variance");
    let (w, h) = (store.width as usize, store.height as usize);
    let n = w * h;
    const L: usize = LEVELS as usize;
    let lattice = gs.across != Across::Off;
    let checked = |i: usize| (store.offsets[i + 1] - store.offsets[i]) as f64 >= CONSISTENCY_MIN_SAMPLES;
    // Isolated pixels that gather across regions pool their estimates over each other (along their edge).
    let same = |i: usize, j: usize| regions.map_or(true, |rg| rg[i] == rg[j]) || (gs.across(i) && gs.across(j));
    let window = |i: usize| {
        let (x, y) = (i % w, i / w);
        let p = if gs.across(i) { ACROSS_POOL } else { POOL };
        (y.saturating_sub(p)..(y + p + 1).min(h)).flat_map(move |yy| (x.saturating_sub(p)..(x + p + 1).min(w)).map(move |xx| yy * w + xx))
    };
    // Per pixel and lattice node: (d², Var(d), Var(g), g's luminance), computed where a pending decision needs it (NaN
    // elsewhere and where nothing is gathered). Level l + 1's nodes are needed by the pixels that passed level l's own
    // test (to weigh narrowing) or failed it, and by their neighbours (the pooled estimates); narrower levels
    // cost a quarter as much each (half, across only). Without the lattice only the nodes (l, l).
    let mut dev = vec![[[f64::NAN; 5]; NODES]; n];
    let mut gathered: Vec<[Option<(Color, f64)>; NODES]> = vec![[None; NODES]; n];
    // Unchecked, an isolated pixel keeps its own mean (level 0 across regions would blur its edge unchecked).
    let mut levels: Vec<f32> = (0..n).map(|i| if checked(i) || gs.across(i) { OWN_LEVEL } else { 0.0 }).collect();
    // Per pixel the level so far, the product of its steps' fractions (the weight of any further step), its isotropic
    // level so far and the b of the node its steps reached.
    let mut acc: Vec<f64> = vec![0.0; n];
    let mut prod: Vec<f64> = vec![1.0; n];
    let mut acc_b: Vec<f64> = vec![0.0; n];
    let mut at: Vec<u8> = vec![0; n];
    let mut normals: Vec<[f64; 2]> = Vec::new();
    // 0: decided; 1: open (testing the current level); 2: level l − 1 passed its own test, kept unless
    // narrowing gains (needs level l); 3: level l − 1 refused, level l taken whole (and tested as level l − 1 was).
    // (Isolated pixels gathering across regions are decided after the loop.)
    let mut state: Vec<u8> = (0..n).map(|i| (checked(i) && !gs.across(i)) as u8).collect();
    // Over i's checked window in its region: the mean of `e(j) − v(j)` and its noise `√(2/k)` mean v.
    let pooled = |dev: &[[[f64; 5]; NODES]], i: usize, f: &dyn Fn(&[[f64; 5]; NODES]) -> [f64; 2]| {
        let (mut s, mut vs, mut k) = (0.0f64, 0.0f64, 0.0f64);
        for j in window(i) {
            let [e, v] = f(&dev[j]);
            if same(i, j) && e.is_finite() && v.is_finite() {
                s += e - v;
                vs += v;
                k += 1.0;
            }
        }
        (s / k, (2.0 / k).sqrt() * vs / k)
    };
    // With [`LevelCost::Pooled`], a step's variance cost `c(j)` averaged over i's checked window in its region as the gain
    // (`c(i)` itself otherwise, or where it is not finite).
    let pooled_own = |i: usize| {
        let (s, k) = window(i).filter(|&j| same(i, j) && checked(j)).map(|j| own_mean(store, Some(sv), j).1).fold((0.0, 0.0), |(s, k), v| (s + v, k + 1.0));
        s / k
    };
    let cost_of = |dev: &[[[f64; 5]; NODES]], i: usize, c: &dyn Fn(usize, &[[f64; 5]; NODES]) -> f64| {
        let own = c(i, &dev[i]);
        if !gs.cost.pooled() || !own.is_finite() {
            return own;
        }
        let (s, k) = window(i).filter(|&j| same(i, j)).map(|j| c(j, &dev[j])).filter(|v| v.is_finite()).fold((0.0, 0.0), |(s, k), v| (s + v, k + 1.0));
        s / k
    };
    // The b of the nodes a step from (l, b) may reach, as bits: the isotropic (l + 1, b + 1) and on the lattice (l + 1, b).
    let steps = |b: u8| (1u8 << (b + 1)) | if lattice { 1u8 << b } else { 0 };
    for level in 0..L {
        // Per pixel the b of the nodes (level, b) to gather, as bits.
        let need: Vec<u8> = (0..n)
            .map(|j| {
                if !checked(j) {
                    return 0;
                }
                let iso = if gs.across(j) { 1u8 << level } else { 0 };
                if level == 0 {
                    return (iso != 0 || window(j).any(|i| state[i] != 0 && same(i, j))) as u8;
                }
                window(j).filter(|&i| state[i] != 0 && same(i, j)).fold(iso, |m, i| m | steps(at[i]))
            })
            .collect();
        let frame = &normals;
        let fresh: Vec<[Option<([f64; 4], (Color, f64))>; L]> = (0..n)
            .into_par_iter()
            .map(|j| {
                let mut out = [None; L];
                for (b, o) in out.iter_mut().enumerate().take(level + 1) {
                    if need[j] & (1 << b) != 0 {
                        let f = if b == level { narrowed(&filters[j], level as f32) } else { lattice_filter(&filters[j], frame[j], level as f32, b as f32) };
                        *o = deviation(gs, j, &f);
                    }
                }
                out
            })
            .collect();
        for (j, v) in fresh.into_iter().enumerate() {
            for (b, v) in v.into_iter().enumerate() {
                if let Some(([d2, vd, var, alpha], g)) = v {
                    dev[j][node(level, b)] = [d2, vd, var, g.0.luminance() as f64, alpha];
                    gathered[j][node(level, b)] = Some(g);
                }
            }
        }
        if level == 0 && lattice {
            // n from the level-0 gather (the own mean where it was not gathered).
            let lum: Vec<f64> = (0..n).map(|j| if dev[j][0][3].is_finite() { dev[j][0][3] } else { own_mean(store, Some(sv), j).0.luminance() as f64 }).collect();
            normals = gradient_directions(&lum, w);
            if gs.across == Across::Turned {
                normals.iter_mut().for_each(|v| *v = [-v[1], v[0]]);
            }
        }
        // (state, level so far, product of fractions, isotropic level so far, b of the node).
        let decide: Vec<(u8, f64, f64, f64, u8)> = (0..n)
            .into_par_iter()
            .map(|i| {
                let (mut st, mut lam, mut pr, mut lb, mut b) = (state[i], acc[i], prod[i], acc_b[i], at[i] as usize);
                if st == 2 || st == 3 {
                    // Level − 1 is kept unless the bias narrowing removes exceeds the variance it adds (2), or is left
                    // whole (3); on the lattice the step of the larger excess is taken.
                    let from = node(level - 1, b);
                    // Per candidate b': the excess of the step's gain, the sd it is blended over, whether its cost is finite.
                    let weigh = |to_b: usize| {
                        let to = node(level, to_b);
                        let sdv = if to_b > b { STEP_VARIANCE } else { ACROSS_STEP_VARIANCE };
                        let (gain, noise) = pooled(&dev, i, &|d| [(d[from][3] - d[to][3]).powi(2), sdv * d[to][2]]);
                        let cost = cost_of(&dev, i, &|_, d| d[to][2] - d[from][2]);
                        (STEP_GAIN * gain - cost - BIAS_Z * STEP_GAIN * noise, STEP_GAIN * noise, cost.is_finite())
                    };
                    let iso = weigh(b + 1);
                    let (to_b, (excess, sd, finite)) = match lattice.then(|| weigh(b)) {
                        Some(a) if a.2 && a.0.is_finite() && !(iso.2 && iso.0 >= a.0) => (b, a),
                        _ => (b + 1, iso),
                    };
                    if st == 2 {
                        let t = if finite { blend(excess, sd, width) } else { 0.0 };
                        if t == 0.0 {
                            return (0, lam, pr, lb, b as u8);
                        }
                        pr *= t;
                    }
                    lam += pr;
                    if to_b > b {
                        lb += pr;
                    }
                    b = to_b;
                    st = 1;
                }
                if st != 1 {
                    return (st, lam, pr, lb, b as u8);
                }
                let here = node(level, b);
                let [d2, vd, var, _, alpha] = dev[i][here];
                // With pooled_floor the refusal's own variance is at least the window's mean own variance (a pixel whose samples all
                // missed the light has none, and would refuse every filter for its own mean).
                let vd = if gs.cost == LevelCost::PooledFloor { vd.max(deviation_variance(var, pooled_own(i), alpha)) } else { vd };
                if !(d2 == 0.0 || d2 <= CONSISTENCY_Z * CONSISTENCY_Z * vd) {
                    // Refused: the step to the next level is taken whole, and that level tested as this one.
                    return if level + 1 < L { (3, lam, pr, lb, b as u8) } else { (0, lam + pr, pr, lb, b as u8) };
                }
                if level + 1 < L {
                    return (2, lam, pr, lb, b as u8);
                }
                let (bias2, noise) = pooled(&dev, i, &|d| [d[here][0], d[here][1]]);
                let cost = cost_of(&dev, i, &|j, d| own_mean(store, Some(sv), j).1 - d[here][2]);
                let t = blend(bias2 - cost - BIAS_Z * noise, noise, width);
                (0, lam + pr * t, pr, lb, b as u8)
            })
            .collect();
        for (i, (st, lam, pr, lb, b)) in decide.into_iter().enumerate() {
            state[i] = st;
            acc[i] = lam;
            prod[i] = pr;
            acc_b[i] = lb;
            at[i] = b;
            if st == 0 && checked(i) && !gs.across(i) {
                levels[i] = lam as f32;
            }
        }
    }
    // An isolated pixel gathering across regions takes the level of least estimated error, its pooled squared bias
    // against the own mean (`d² − Var(d)`) plus its variance plus [`ACROSS_Z`] sd of the estimate, if below the own
    // mean's variance: the own mean is the only unbiased reference there, and narrowing does not shrink a step's
    // bias as it does a smooth signal's (the steps' rule let the kernel's mix of the two sides through). Its levels
    // are the isotropic ones.
    let own_var: Vec<f64> = (0..n).map(|i| if gs.across(i) { own_mean(store, Some(sv), i).1 } else { f64::NAN }).collect();
    for i in (0..n).filter(|&i| checked(i) && gs.across(i)) {
        // Errors and the own mean's variance pooled alike (a pixel's own sample variance alone is too noisy).
        let own = window(i).filter(|&j| same(i, j) && checked(j)).map(|j| own_var[j]).fold((0.0, 0.0), |(s, k), v| (s + v, k + 1.0));
        let mut best = (own.0 / own.1, OWN_LEVEL);
        for l in 0..L {
            let (e, noise) = pooled(&dev, i, &|d| [d[node(l, l)][0] + d[node(l, l)][2], d[node(l, l)][1]]);
            if e + ACROSS_Z * noise < best.0 {
                best = (e + ACROSS_Z * noise, l as f32);
            }
        }
        levels[i] = best.1;
        acc_b[i] = best.1.min(MAX_NARROWING) as f64;
    }
    // b ≤ min(level, 2) by construction; as f32 after the level's rounding.
    let along = if lattice { (0..n).map(|i| (acc_b[i] as f32).min(levels[i]).min(MAX_NARROWING)).collect() } else { Vec::new() };
    Checked { levels, gathered, normals, along }
}

/// What [`consistency_levels`] returns: per pixel its level, its gathered value and variance at each lattice node it
/// checked (`None` where it did not), and with [`Across::Lattice`] its direction n and isotropic level ([`Frame`]).
struct Checked {
    levels: Vec<f32>,
    gathered: Vec<[Option<(Color, f64)>; NODES]>,
    normals: Vec<[f64; 2]>,
    along: Vec<f32>,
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

/// The local model each pixel's gather fits to its neighbours' means (`gather_fit`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GatherFit {
    /// Eq. 5.8: the weighted mean (a constant fit).
    Constant,
    /// A plane fitted by weighted least squares over eq. 5.8's weights at the pixels' mean sample positions,
    /// valued at the pixel centre (local linear regression): exact on a linear signal, so a footprint cut by
    /// the image border or a region boundary, or lopsided by its neighbours' levels, takes no first-order bias.
    Linear,
}

impl GatherFit {
    pub fn parse(s: &str) -> Option<GatherFit> {
        match s {
            "constant" => Some(GatherFit::Constant),
            "linear" => Some(GatherFit::Linear),
            _ => None,
        }
    }
}

/// Where the level check ([`consistency_levels`]) takes a step's variance cost and its own-deviation test's own-mean
/// variance from (`level_cost`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LevelCost {
    /// The pixel's own: `Var(g_{l+1}) − Var(g_l)` (from the sample variances its gathers weigh; at level 2 mostly its
    /// own, and to the own mean wholly its own).
    Pixel,
    /// The mean of the pixels' costs over the window the gain is pooled over (its checked 5×5 in its region): in an
    /// umbra most samples are 0 and a few see the light, so one pixel's sample variance is heavy-tailed, and the pixels
    /// that saw no light would narrow for a cost they under-estimate.
    Pooled,
    /// [`LevelCost::Pooled`] and the own-deviation test's own-mean variance floored by the window's mean: a pixel whose
    /// samples all missed the light has an own variance of 0 and refuses every filter.
    PooledFloor,
    /// [`LevelCost::Pixel`] with the sample variance of a pixel whose samples are all 0 bounded by [`rare_floor`].
    Rare,
    /// [`LevelCost::Pooled`] and [`rare_floor`].
    PooledRare,
}

impl LevelCost {
    pub fn parse(s: &str) -> Option<LevelCost> {
        match s {
            "pixel" => Some(LevelCost::Pixel),
            "pooled" => Some(LevelCost::Pooled),
            "pooled_floor" => Some(LevelCost::PooledFloor),
            "rare" => Some(LevelCost::Rare),
            "pooled_rare" => Some(LevelCost::PooledRare),
            _ => None,
        }
    }

    /// Whether a step's cost is pooled over the gain's window.
    fn pooled(self) -> bool {
        matches!(self, LevelCost::Pooled | LevelCost::PooledFloor | LevelCost::PooledRare)
    }

    /// Whether the rare-light pixels' sample variances are floored ([`rare_floor`]).
    fn rare(self) -> bool {
        matches!(self, LevelCost::Rare | LevelCost::PooledRare)
    }
}

/// The one-sided 95 % upper bound on a light's probability per sample, times n, when n samples all missed it (the
/// rule of three: `(1 − p)^n ≥ 0.05` gives `p ≤ −ln 0.05 / n ≈ 3/n`).
const RULE_OF_THREE: f64 = 3.0;

/// Each pixel's one-sample luminance variance `sv`, raised where all its n ≥ 2 samples are 0 (they missed a rare light)
/// to the 95 % bound `p (1 − p) L²` of a light seen with probability `p = 3/n` ([`RULE_OF_THREE`]) and lit value L,
/// the window's `Σ x² / Σ x` over the 5×5 pixels of its region (exact for samples that are 0 or L). Without it such a
/// pixel has a sample variance of 0 (or its neighbours' median, as dark) and refuses every filter for an own mean of
/// 0; every pixel with a non-zero sample keeps its own (`a_rare_light_umbra_keeps_its_level_choice_within_a_bound_of_the_oracle`).
/// None (`sv` as it is) when no pixel's samples are all 0.
fn rare_floor(store: &SampleStore, sv: &[f64], regions: Option<&[u32]>) -> Option<Vec<f64>> {
    let (w, h) = (store.width as usize, store.height as usize);
    // Per pixel: (n, Σx) of its luminances.
    let count_sum = |i: usize| {
        let s = store.sum[i];
        let s1 = crate::math::color::rgb(s[0] as f32, s[1] as f32, s[2] as f32).luminance() as f64;
        ((store.offsets[i + 1] - store.offsets[i]) as f64, s1)
    };
    // Whether pixel i's n ≥ 2 samples are all 0 (and its variance finite): the pixels the floor may raise.
    let all_missed = |i: usize, (n, s1): (f64, f64)| n >= 2.0 && s1 == 0.0 && sv[i].is_finite();
    if !(0..w * h).any(|i| all_missed(i, count_sum(i))) {
        return None;
    }
    // Per pixel: (n, Σx, Σx²) of its luminances (Σx² from the unbiased sample variance).
    let moments: Vec<(f64, f64, f64)> = (0..w * h)
        .map(|i| {
            let (n, s1) = count_sum(i);
            let s2 = if n >= 1.0 { (n - 1.0).max(0.0) * sv[i] + s1 * s1 / n } else { 0.0 };
            (n, s1, s2)
        })
        .collect();
    let floored = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (n, s1, _) = moments[i];
            if !all_missed(i, (n, s1)) {
                return sv[i];
            }
            let (x, y) = (i % w, i / w);
            let (mut t1, mut t2) = (0.0f64, 0.0f64);
            for yy in y.saturating_sub(POOL)..(y + POOL + 1).min(h) {
                for xx in x.saturating_sub(POOL)..(x + POOL + 1).min(w) {
                    let j = yy * w + xx;
                    if regions.map_or(true, |rg| rg[j] == rg[i]) && moments[j].1 > 0.0 && moments[j].2.is_finite() {
                        t1 += moments[j].1;
                        t2 += moments[j].2;
                    }
                }
            }
            if !(t1 > 0.0 && t2 > 0.0) {
                return sv[i];
            }
            let p = (RULE_OF_THREE / n).min(0.5);
            let l = t2 / t1;
            sv[i].max(p * (1.0 - p) * l * l)
        })
        .collect();
    Some(floored)
}

/// The fit used unless `gather_fit` says otherwise: linear (idle `--time 8`, 3 seeds: helicopter relMSE 2.17e-4 -> 1.58e-4,
/// 3 of 3 seeds; snooker 1.93e-4 -> 2.05e-4, paired 0.89 / 1.28 / 1.07).
pub const DEFAULT_FIT: GatherFit = GatherFit::Linear;

/// The linear fit leaves out the slope along a direction in which its footprint's weighted positions spread
/// less than this variance (px²): one row or column of pixels, whose positions differ only by where the
/// samples fell (at most 1/12 px² for one sample), or a footprint of a pixel or two; there it is constant.
pub const MIN_SPREAD: f64 = 0.25;

/// Glint guard of the linear fit: where the plane's variance exceeds the weighted mean's by this factor (a
/// footprint lopsided by a boundary or its neighbours' levels, extrapolating a noisy pixel: a glint) the plane
/// is kept only if the bias it removes, `δ² − Var(δ)` with δ the difference of the two fits, exceeds the
/// variance it adds. 5: above an image corner's 4.5× (a border's 2.6×), whose planes are kept unchecked.
pub const LINEAR_GUARD: f64 = 5.0;

/// A gathered estimate: value, variance, the own pixel's share of the weights and the coefficients `u` of
/// each gathered pixel's effective weight `ℓ_q = w_q (u₀ + u₁ dx_q + u₂ dy_q)` (d_q: its mean sample position
/// less the centre; `Σ ℓ_q = 1`; the constant fit: `u = (1/Σw, 0, 0)`).
#[derive(Clone, Copy, Debug)]
struct Fitted {
    value: Color,
    var: f64,
    own: f64,
    u: [f64; 3],
}

impl Fitted {
    /// `ℓ_q` of a pixel of weight `wt` at offset `d`.
    fn weight(&self, wt: f64, d: [f64; 2]) -> f64 {
        wt * (self.u[0] + self.u[1] * d[0] + self.u[2] * d[1])
    }
}

/// The weighted sums both fits need: `Σw`, `Σw·d`, `Σw·ddᵀ` (xx, xy, yy), `Σw·m` and `Σw·m·d` per channel, and
/// for the variance `Σw²v`, `Σw²v·d`, `Σw²v·ddᵀ` (v: the pixel mean's variance σ²/n).
#[derive(Clone, Copy, Default)]
struct FitSums {
    w: f64,
    wd: [f64; 2],
    wdd: [f64; 3],
    wm: [f64; 3],
    wmd: [[f64; 2]; 3],
    v0: f64,
    v1: [f64; 2],
    v2: [f64; 3],
    own_w: f64,
    own_d: [f64; 2],
}

/// [`FitSums`] while summing, as one array (w, wd, wdd, wm, wmd by channel, v0, v1, v2; then padding) to which each
/// pixel adds its terms in one loop the compiler vectorises: every sum takes the same terms in the same order.
#[derive(Clone, Copy, Default)]
struct FlatSums([f64; 24]);

impl FlatSums {
    #[inline(always)]
    fn add(&mut self, linear: bool, wt: f64, d: [f64; 2], m: [f64; 3], v: f64) {
        let wv = wt * wt * v;
        let s = &mut self.0;
        if !linear {
            s[0] += wt;
            s[15] += wv;
            for ch in 0..3 {
                s[6 + ch] += wt * m[ch];
            }
            return;
        }
        let dd = [d[0] * d[0], d[0] * d[1], d[1] * d[1]];
        let wm = [wt * m[0], wt * m[1], wt * m[2]];
        #[rustfmt::skip]
        let t = [
            wt, wt * d[0], wt * d[1], wt * dd[0], wt * dd[1], wt * dd[2], wm[0], wm[1], wm[2],
            wm[0] * d[0], wm[0] * d[1], wm[1] * d[0], wm[1] * d[1], wm[2] * d[0], wm[2] * d[1],
            wv, wv * d[0], wv * d[1], wv * dd[0], wv * dd[1], wv * dd[2], 0.0, 0.0, 0.0,
        ];
        for k in 0..24 {
            s[k] += t[k];
        }
    }

    /// The sums, with the own pixel's weight and offset.
    fn sums(&self, own_w: f64, own_d: [f64; 2]) -> FitSums {
        let s = &self.0;
        FitSums {
            w: s[0],
            wd: [s[1], s[2]],
            wdd: [s[3], s[4], s[5]],
            wm: [s[6], s[7], s[8]],
            wmd: [[s[9], s[10]], [s[11], s[12]], [s[13], s[14]]],
            v0: s[15],
            v1: [s[16], s[17]],
            v2: [s[18], s[19], s[20]],
            own_w,
            own_d,
        }
    }
}

impl FitSums {
    /// The estimate at d = 0; `None` without weight. The linear fit's intercept is `m̄ − βᵀd̄` with the slope
    /// `β = C⁺ s` (C: the weighted covariance of the positions, its pseudo-inverse over the directions spread
    /// at least [`MIN_SPREAD`]; s: their covariance with the means); where it is negative or not finite (a
    /// bright neighbour's noise extrapolated), or fails the glint guard ([`LINEAR_GUARD`]), the constant fit is used.
    fn solve(&self, fit: GatherFit) -> Option<Fitted> {
        if !(self.w > 1e-300) {
            return None;
        }
        let inv = 1.0 / self.w;
        let constant = Fitted {
            value: crate::math::color::rgb((self.wm[0] * inv) as f32, (self.wm[1] * inv) as f32, (self.wm[2] * inv) as f32),
            var: self.v0 * inv * inv,
            own: self.own_w * inv,
            u: [inv, 0.0, 0.0],
        };
        if fit == GatherFit::Constant {
            return Some(constant);
        }
        let db = [self.wd[0] * inv, self.wd[1] * inv];
        let c = [[self.wdd[0] * inv - db[0] * db[0], self.wdd[1] * inv - db[0] * db[1]], [self.wdd[1] * inv - db[0] * db[1], self.wdd[2] * inv - db[1] * db[1]]];
        let (l, e) = crate::frequency::linalg::sym_eigen(&c);
        // g = C⁺ d̄ (eigenvectors are the columns of e).
        let mut g = [0.0f64; 2];
        let mut any = false;
        for k in 0..2 {
            if l[k] >= MIN_SPREAD {
                let ek = [e[0][k], e[1][k]];
                let p = (ek[0] * db[0] + ek[1] * db[1]) / l[k];
                g[0] += p * ek[0];
                g[1] += p * ek[1];
                any = true;
            }
        }
        if !any {
            return Some(constant);
        }
        let u0 = (1.0 + g[0] * db[0] + g[1] * db[1]) * inv;
        let u = [u0, -g[0] * inv, -g[1] * inv];
        let mut value = [0.0f64; 3];
        for ch in 0..3 {
            value[ch] = u0 * self.wm[ch] + u[1] * self.wmd[ch][0] + u[2] * self.wmd[ch][1];
        }
        if !value.iter().all(|v| *v >= 0.0 && v.is_finite()) {
            return Some(constant);
        }
        let var = u0 * u0 * self.v0
            + 2.0 * u0 * (u[1] * self.v1[0] + u[2] * self.v1[1])
            + u[1] * u[1] * self.v2[0]
            + 2.0 * u[1] * u[2] * self.v2[1]
            + u[2] * u[2] * self.v2[2];
        if var > LINEAR_GUARD * constant.var {
            // δ = plane − mean = −βᵀd̄ estimates the mean's bias; Var(δ) = Var(plane) − 2 Cov + Var(mean) with
            // Cov = Σ ℓ_q (w_q/W) v_q.
            let cov = (u0 * self.v0 + u[1] * self.v1[0] + u[2] * self.v1[1]) * inv;
            let var_delta = (var - 2.0 * cov + constant.var).max(0.0);
            let c = constant.value;
            let delta = crate::math::color::rgb(value[0] as f32 - c.r, value[1] as f32 - c.g, value[2] as f32 - c.b).luminance() as f64;
            if delta * delta - var_delta <= var - constant.var {
                return Some(constant);
            }
        }
        let fitted = Fitted { value: crate::math::color::rgb(value[0] as f32, value[1] as f32, value[2] as f32), var: var.max(0.0), own: 0.0, u };
        Some(Fitted { own: fitted.weight(self.own_w, self.own_d), ..fitted })
    }
}

/// Eq. 5.8's sums over the pixels of `own`'s region near `c` (see [`pixel_weight`]): each pixel's mean
/// weighted by the kernel over the pixel, `Σ w_q m_q / Σ w_q`, with variance `Σ w_q² σ_q²/n_q / (Σ w_q)²`, or
/// with [`GatherFit::Linear`] the plane through them ([`FitSums::solve`]). With `levels` (the per-pixel levels
/// and `own`'s), pixel q is weighted by the kernel narrowed to the larger of the two levels, and skipped when
/// that is [`OWN_LEVEL`]. `visit(q, w_q)` sees each pixel's kernel weight (its effective weight:
/// [`Fitted::weight`]).
#[allow(clippy::too_many_arguments)]
fn gather(
    store: &SampleStore,
    c: [f64; 2],
    r: f64,
    own: usize,
    region: Option<(&[u32], u32)>,
    sample_variance: Option<&[f64]>,
    kernel: &Kernel,
    pairs: Pairs,
    fit: GatherFit,
    visit: &mut impl FnMut(usize, f64),
) -> Option<Fitted> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { gather_avx2(store, c, r, own, region, sample_variance, kernel, pairs, fit, visit) };
    }
    gather_sums(store, c, r, own, region, sample_variance, kernel, pairs, fit, visit)
}

/// [`gather_sums`] compiled for AVX2: wider vectors, and no fused multiply-add (the `fma` feature stays off),
/// so every operation rounds as in the plain build and the result is bit-equal to it.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn gather_avx2(
    store: &SampleStore,
    c: [f64; 2],
    r: f64,
    own: usize,
    region: Option<(&[u32], u32)>,
    sample_variance: Option<&[f64]>,
    kernel: &Kernel,
    pairs: Pairs,
    fit: GatherFit,
    visit: &mut impl FnMut(usize, f64),
) -> Option<Fitted> {
    gather_sums(store, c, r, own, region, sample_variance, kernel, pairs, fit, visit)
}

/// The body of [`gather`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gather_sums(
    store: &SampleStore,
    c: [f64; 2],
    r: f64,
    own: usize,
    region: Option<(&[u32], u32)>,
    sample_variance: Option<&[f64]>,
    kernel: &Kernel,
    pairs: Pairs,
    fit: GatherFit,
    visit: &mut impl FnMut(usize, f64),
) -> Option<Fitted> {
    let (w, h) = (store.width as i64, store.height as i64);
    let (x0, x1) = (((c[0] - r).floor() as i64).max(0), ((c[0] + r).floor() as i64).min(w - 1));
    let (y0, y1) = (((c[1] - r).floor() as i64).max(0), ((c[1] + r).floor() as i64).min(h - 1));
    let mut sums = FlatSums::default();
    let (mut own_w, mut own_d) = (0.0, [0.0; 2]);
    let linear = fit == GatherFit::Linear;
    let q = kernel.quad;
    let r2 = r * r;
    // On the lattice, the last pair node's kernel (own pixel's first).
    let mut memo = match pairs {
        Pairs::Lattice { mine, .. } => ((mine.0.min(MAX_NARROWING), mine.1), Kernel { quad: kernel.quad, min_var: kernel.min_var }),
        _ => ((0.0, 0.0), Kernel { quad: q, min_var: kernel.min_var }),
    };
    for py in y0..=y1 {
        // Rows whose nearest point lies beyond the radius add nothing.
        let gy = (py as f64 - c[1]).max(c[1] - (py + 1) as f64).max(0.0);
        if gy * gy > r2 {
            continue;
        }
        for px in row_span(c[0], r2 - gy * gy, x0, x1) {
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
            // Kernel scale and weight factor at this pair's level.
            let wt = match pairs {
                Pairs::All => pixel_weight(px, py, c, 1.0, &q, r2, kernel.min_var),
                Pairs::Levels(lv, mine) => match pair_weight(mine, lv[i], i == own) {
                    Some((scale, fade)) => fade * pixel_weight(px, py, c, scale, &q, r2, kernel.min_var / scale),
                    None => continue,
                },
                Pairs::Lattice { levels: lv, along, mine, filter, n } => match lattice_pair(mine, (lv[i], along[i]), i == own) {
                    Some((fade, node)) => {
                        if node != memo.0 {
                            memo = (node, lattice_kernel(filter, n, node.0, node.1));
                        }
                        fade * pixel_weight(px, py, c, 1.0, &memo.1.quad, r2, memo.1.min_var)
                    }
                    None => continue,
                },
            };
            if wt == 0.0 {
                continue;
            }
            let s = store.sum[i];
            let inv = 1.0 / count as f64;
            let d = [store.mean_pos[i][0] - c[0], store.mean_pos[i][1] - c[1]];
            let v = sample_variance.map_or(0.0, |sv| sv[i] * inv);
            sums.add(linear, wt, d, [s[0] * inv, s[1] * inv, s[2] * inv], v);
            if i == own {
                own_w = wt;
                own_d = d;
            }
            visit(i, wt);
        }
    }
    sums.sums(own_w, own_d).solve(fit)
}

/// The columns of `x0..=x1` a row can reach: those whose pixel `[px, px + 1]` comes within `√h2` of `cx` (`h2`: the
/// squared radius less the row's squared distance). A kernel point lies at least 1/8 pixel inside its pixel, so
/// the pixels left out have no point within the radius: their weight is 0 ([`pixel_weight`]).
#[inline(always)]
fn row_span(cx: f64, h2: f64, x0: i64, x1: i64) -> std::ops::RangeInclusive<i64> {
    let hw = h2.max(0.0).sqrt();
    ((cx - hw - 1.0).ceil() as i64).max(x0)..=((cx + hw).floor() as i64).min(x1)
}

/// Weight of pixel `(px, py)` in the gather centred at `c`: the kernel `exp(−scale·dᵀ·q·d)` averaged over
/// the pixel, at its centre when the kernel's narrowest primal variance `min_var` is at least
/// [`AGGREGATE_MIN_STD`]² and at 4×4 midpoints otherwise; points beyond `r2` (squared radius) count 0.
/// The weight depends on the filter and the pixel only, not on where the pixel's samples fell: the
/// gathered value is a fixed linear combination of pixel means, and a pixel with many samples does not
/// outweigh its neighbours (`a_wire_between_pixel_centres_does_not_pour_samples_into_its_quiet_neighbours`).
#[inline(always)]
fn pixel_weight(px: i64, py: i64, c: [f64; 2], scale: f64, q: &crate::frequency::linalg::Mat2, r2: f64, min_var: f64) -> f64 {
    let o = [px as f64 - c[0], py as f64 - c[1]];
    if min_var >= AGGREGATE_MIN_STD * AGGREGATE_MIN_STD {
        return kernel_at([o[0] + 0.5, o[1] + 0.5], scale, q, r2);
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { pixel_average_avx2(o, scale, q, r2) };
    }
    pixel_average(o, scale, q, r2)
}

/// Points per side of the pixel average of [`pixel_weight`].
const SUB: usize = 4;

/// The kernel averaged over the pixel at offset `o` from the centre at [`SUB`]×[`SUB`] midpoints (see [`pixel_weight`]).
fn pixel_average(o: [f64; 2], scale: f64, q: &crate::frequency::linalg::Mat2, r2: f64) -> f64 {
    let mut w = 0.0;
    for a in 0..SUB {
        for b in 0..SUB {
            w += kernel_at([o[0] + (a as f64 + 0.5) / SUB as f64, o[1] + (b as f64 + 0.5) / SUB as f64], scale, q, r2);
        }
    }
    w / (SUB * SUB) as f64
}

/// [`pixel_average`] with the four points of a column in the lanes of one AVX2 vector: the same operations
/// lane by lane (no fused multiply-add) summed in the same order, so bit-equal to it.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn pixel_average_avx2(o: [f64; 2], scale: f64, q: &crate::frequency::linalg::Mat2, r2: f64) -> f64 {
    use std::arch::x86_64::*;
    let dy = _mm256_add_pd(_mm256_set1_pd(o[1]), _mm256_setr_pd(0.125, 0.375, 0.625, 0.875));
    let (q00, q01, q10, q11) = (_mm256_set1_pd(q[0][0]), _mm256_set1_pd(q[0][1]), _mm256_set1_pd(q[1][0]), _mm256_set1_pd(q[1][1]));
    let (vs, vr2, inf) = (_mm256_set1_pd(scale), _mm256_set1_pd(r2), _mm256_set1_pd(f64::INFINITY));
    let mut w = 0.0;
    for a in 0..SUB {
        let dx = _mm256_set1_pd(o[0] + (a as f64 + 0.5) / SUB as f64);
        let inside = _mm256_cmp_pd::<_CMP_LE_OQ>(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), vr2);
        let quad = _mm256_add_pd(
            _mm256_mul_pd(dx, _mm256_add_pd(_mm256_mul_pd(q00, dx), _mm256_mul_pd(q01, dy))),
            _mm256_mul_pd(dy, _mm256_add_pd(_mm256_mul_pd(q10, dx), _mm256_mul_pd(q11, dy))),
        );
        let e = _mm256_blendv_pd(inf, _mm256_mul_pd(vs, quad), inside);
        let mut lanes = [0.0f64; SUB];
        _mm256_storeu_pd(lanes.as_mut_ptr(), exp_neg_avx2(e));
        for x in lanes {
            w += x;
        }
    }
    w / (SUB * SUB) as f64
}

/// [`exp_neg`] lane by lane, bit-equal to it (`max` keeps its second operand where the first is NaN, as
/// `f64::max` does here).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn exp_neg_avx2(e: std::arch::x86_64::__m256d) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let x = _mm256_max_pd(_mm256_xor_pd(e, _mm256_set1_pd(-0.0)), _mm256_set1_pd(-708.0));
    let magic = _mm256_set1_pd(EXP_MAGIC);
    let t = _mm256_add_pd(_mm256_mul_pd(x, _mm256_set1_pd(std::f64::consts::LOG2_E)), magic);
    let n = _mm256_sub_pd(t, magic);
    let r = _mm256_sub_pd(_mm256_sub_pd(x, _mm256_mul_pd(n, _mm256_set1_pd(EXP_LN2_HI))), _mm256_mul_pd(n, _mm256_set1_pd(EXP_LN2_LO)));
    let mut p = _mm256_set1_pd(EXP_TAYLOR[0]);
    for &c in &EXP_TAYLOR[1..] {
        p = _mm256_add_pd(_mm256_mul_pd(p, r), _mm256_set1_pd(c));
    }
    let bits = _mm256_slli_epi64::<52>(_mm256_add_epi64(_mm256_sub_epi64(_mm256_castpd_si256(t), _mm256_castpd_si256(magic)), _mm256_set1_epi64x(1023)));
    let keep = _mm256_cmp_pd::<_CMP_LE_OQ>(e, _mm256_set1_pd(708.0));
    _mm256_and_pd(_mm256_mul_pd(p, _mm256_castsi256_pd(bits)), keep)
}

/// `scale·dᵀ·q·d`, or ∞ where `d` lies beyond `r2` (squared radius).
#[inline(always)]
fn kernel_exponent(d: [f64; 2], scale: f64, q: &crate::frequency::linalg::Mat2, r2: f64) -> f64 {
    if d[0] * d[0] + d[1] * d[1] <= r2 {
        scale * (d[0] * (q[0][0] * d[0] + q[0][1] * d[1]) + d[1] * (q[1][0] * d[0] + q[1][1] * d[1]))
    } else {
        f64::INFINITY
    }
}

/// The kernel `exp(−scale·dᵀ·q·d)` at `d`, 0 beyond `r2`.
#[inline(always)]
fn kernel_at(d: [f64; 2], scale: f64, q: &crate::frequency::linalg::Mat2, r2: f64) -> f64 {
    exp_neg(kernel_exponent(d, scale, q, r2))
}

/// `exp(−e)` for `e ≤ 708` (0 beyond, where the f64 result would be subnormal), to about 1e-14
/// relative: `2^n · p(r)` with `r = −e − n ln 2`, `|r| ≤ ln 2 / 2`, and `p` the Taylor polynomial of
/// degree 11 (remainder `r^12/12! < 1e-14`).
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
    fn gather_is_the_normalised_filter_sum_of_eq_5_8_over_pixel_means() {
        let st = store_of(6, 5, |x, y| (x + y) % 3, |x, y| x * 0.3 + y * y * 0.1);
        let (x, y) = (2usize, 3usize);
        let c = [x as f64 + 0.5, y as f64 + 0.5];
        // A narrow filter (averaged over each pixel) and a wide one (weighed at pixel centres).
        for sigma in [[[0.02, 0.01], [0.01, 0.05]], [[0.002, 0.0005], [0.0005, 0.004]]] {
            let f = GaussianFilter::new(&sigma, 8.0);
            let narrow = {
                let (l, _) = crate::frequency::linalg::sym_eigen(&f.primal_covariance());
                l[0].min(l[1]) < AGGREGATE_MIN_STD * AGGREGATE_MIN_STD
            };
            let out = reconstruct(&st, &vec![f; 30], 100.0, None, GatherFit::Constant);
            let r = f.radius(FILTER_REACH).max(0.5);
            // Brute force: every pixel with samples, its mean, the filter over it (4×4 midpoints or centre).
            let (mut s, mut ws) = (0.0, 0.0);
            for j in 0..30usize {
                let n = st.offsets[j + 1] - st.offsets[j];
                if n == 0 {
                    continue;
                }
                let mean = (st.offsets[j]..st.offsets[j + 1]).map(|k| st.r[k as usize] as f64).sum::<f64>() / n as f64;
                let pts: Vec<[f64; 2]> = if narrow {
                    (0..16).map(|k| [(k % 4) as f64 / 4.0 + 0.125, (k / 4) as f64 / 4.0 + 0.125]).collect()
                } else {
                    vec![[0.5, 0.5]]
                };
                let mut wq = 0.0;
                for p in &pts {
                    let d = [(j % 6) as f64 + p[0] - c[0], (j / 6) as f64 + p[1] - c[1]];
                    if d[0] * d[0] + d[1] * d[1] <= r * r {
                        wq += f.weight(d) / pts.len() as f64;
                    }
                }
                s += wq * mean;
                ws += wq;
            }
            assert!(((out[y * 6 + x].r as f64) - s / ws).abs() < 1e-5 * (s / ws).abs().max(1.0), "narrow {narrow}: {} vs {}", out[y * 6 + x].r, s / ws);
        }
    }

    #[test]
    fn a_linear_ramp_is_reconstructed_exactly_by_the_linear_fit_up_to_borders_and_region_boundaries() {
        // L = 0.3 + 0.02 x + 0.015 y at 1-3 random positions a pixel, isotropic filters of σ = 2.5 px, two regions
        // split at x = 10: footprints cut by the image border or the boundary are lopsided. Each pixel mean is L at
        // the pixel's mean sample position, and the truth (the pixel integral) is L at its centre, so the plane
        // through the means reproduces it to rounding everywhere; the weighted mean is off by the slope times the
        // footprint's offset, up to 0.02 × 0.8σ ≈ 0.04 at a border (measured below: > 0.01).
        let (w, h) = (24u32, 18u32);
        let ramp = |x: f32, y: f32| 0.3 + 0.02 * x + 0.015 * y;
        let st = store_of(w, h, |x, y| 1 + (x + 2 * y) % 3, ramp);
        let regions: Vec<u32> = (0..w * h).map(|i| (i % w >= 10) as u32).collect();
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 2.5 * 2.5);
        let filters = vec![GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0); (w * h) as usize];
        let truth = |i: usize| ramp((i % w as usize) as f32 + 0.5, (i / w as usize) as f32 + 0.5) as f64;
        let max_err = |out: &[Color], cut: &dyn Fn(usize) -> bool| (0..out.len()).filter(|&i| cut(i)).map(|i| (out[i].r as f64 - truth(i)).abs()).fold(0.0f64, f64::max);
        let border = |i: usize| {
            let (x, y) = (i % w as usize, i / w as usize);
            x == 0 || y == 0 || x + 1 == w as usize || y + 1 == h as usize
        };
        let boundary = |i: usize| matches!(i % w as usize, 9 | 10);
        let linear = reconstruct(&st, &filters, 8.0, Some(&regions), GatherFit::Linear);
        let constant = reconstruct(&st, &filters, 8.0, Some(&regions), GatherFit::Constant);
        let (l_all, l_border, l_boundary) = (max_err(&linear, &|_| true), max_err(&linear, &border), max_err(&linear, &boundary));
        let (c_border, c_boundary) = (max_err(&constant, &border), max_err(&constant, &boundary));
        println!("max error: linear {l_all:.1e} (border {l_border:.1e}, boundary {l_boundary:.1e}); constant border {c_border:.3}, boundary {c_boundary:.3}");
        // f32 output of values near 1: rounding ≈ 1e-7.
        assert!(l_all < 1e-6, "linear fit: max error {l_all}");
        assert!(c_border > 1e-2 && c_boundary > 1e-2, "the constant fit is exact too: border {c_border}, boundary {c_boundary}");
        // With the level choice (the samples' own variance): each gathered level is exact, so every pixel not
        // left at its own mean (L at its mean sample position, not at its centre) is.
        let sv: Vec<f64> = (0..(w * h) as usize).map(|_| 1e-4).collect();
        let (out, levels) = reconstruct_with_levels(&st, &filters, 8.0, Some(&regions), Some(&sv), GatherFit::Linear);
        let gathered: Vec<usize> = (0..out.len()).filter(|&i| levels[i] != OWN_LEVEL).collect();
        assert!(gathered.len() > out.len() / 2, "{} of {} pixels gathered", gathered.len(), out.len());
        for &i in &gathered {
            assert!((out[i].0.r as f64 - truth(i)).abs() < 1e-6, "pixel {i} at level {}: {} vs {}", levels[i], out[i].0.r, truth(i));
        }
    }

    #[test]
    fn the_linear_fit_falls_back_to_the_mean_beside_a_glint_but_keeps_a_real_slope() {
        // A footprint cut to a quarter (pixels dx, dy = 0..6 of a Gaussian of σ = 2.5 px: a region's corner), pixel
        // means of variance 1e-4 and one pixel (4, 4) holding a glint: variance 100, its mean 10 (one standard
        // deviation) above the signal. Without the glint the plane's variance is 4.5× the mean's (below
        // LINEAR_GUARD: kept unchecked); with it 5.8×. The plane through a flat 0.5 extrapolates the glint to the
        // centre (0.357, the mean 0.559); the guard returns the weighted mean. With a slope of 0.2 per pixel the
        // mean's bias (0.33) exceeds the variance the plane adds (0.017) beyond the noise of its estimate, and the
        // plane is kept.
        let k = 0.5 / (2.5f64 * 2.5);
        let fit = |slope: f64, glint: Option<f64>| {
            let mut flat = FlatSums::default();
            for dy in 0i32..=6 {
                for dx in 0i32..=6 {
                    let d = [dx as f64, dy as f64];
                    let wt = (-k * (d[0] * d[0] + d[1] * d[1])).exp();
                    let truth = 0.5 + slope * d[0];
                    let (m, v) = match glint {
                        Some(g) if (dx, dy) == (4, 4) => (truth + g, 100.0),
                        _ => (truth, 1e-4),
                    };
                    flat.add(true, wt, d, [m; 3], v);
                }
            }
            let sums = flat.sums(0.0, [0.0; 2]);
            (sums.solve(GatherFit::Linear).unwrap(), sums.solve(GatherFit::Constant).unwrap())
        };
        let (corner, corner_mean) = fit(0.2, None);
        println!("corner, no glint: plane variance {:.2}× the mean's, plane {}", corner.var / corner_mean.var, corner.value.r);
        assert!(corner.var < LINEAR_GUARD * corner_mean.var && (corner.value.r as f64 - 0.5).abs() < 1e-5, "corner: {corner:?}");
        let (lin, mean) = fit(0.0, Some(10.0));
        println!("flat + glint: fit {} (var {:.2e}), mean {} (var {:.2e})", lin.value.r, lin.var, mean.value.r, mean.var);
        assert_eq!((lin.value.r, lin.var), (mean.value.r, mean.var), "the plane extrapolated the glint");
        let (lin, mean) = fit(0.2, Some(0.0));
        println!("slope 0.2 + glint: fit {} (var {:.2e}), mean {} (var {:.2e})", lin.value.r, lin.var, mean.value.r, mean.var);
        assert!(lin.var > LINEAR_GUARD * mean.var, "the guard is not exercised: {} vs {}", lin.var, mean.var);
        assert!((lin.value.r as f64 - 0.5).abs() < 1e-5, "the plane is exact on a ramp: {}", lin.value.r);
        assert!((mean.value.r as f64 - 0.5).abs() > 0.2, "the mean is biased on the ramp: {}", mean.value.r);
    }

    #[test]
    fn variance_is_credited_to_the_pixels_whose_samples_cause_it() {
        // A noisy column (x = 5: ±1 noise, 64 samples a pixel) in a quiet image (4 samples of 0.5: too
        // few for the consistency check, so their wide isotropic filters gather the column): estimates
        // near the column show its variance, but only the column's samples cause it.
        let (w, h) = (12u32, 8u32);
        let seed = std::cell::Cell::new(3u64);
        let st = store_of(w, h, |x, _| if x == 5 { 64 } else { 4 }, |x, _| {
            if x >= 5.0 && x < 6.0 {
                let mut s = seed.get();
                let v = if lcg(&mut s) < 0.5 { -0.5 } else { 1.5 };
                seed.set(s);
                v
            } else {
                0.5
            }
        });
        let var = variances(&st);
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 1.5 * 1.5);
        let filters = vec![GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0); (w * h) as usize];
        let (out, levels) = reconstruct_with_levels(&st, &filters, 6.0, None, Some(&var), DEFAULT_FIT);
        let g: Vec<f64> = out.iter().map(|(c, _)| 1.0 / ((c.r as f64).powi(2) + 0.01)).collect();
        let credit = variance_credit(&st, &filters, 6.0, None, &var, &levels, &g, DEFAULT_FIT);
        // Conservation: the credits add up to the (weighted) variance of the estimates.
        let total: f64 = out.iter().zip(&g).map(|((_, v), gi)| gi * v).sum();
        let credited: f64 = credit.iter().sum();
        assert!((credited - total).abs() < 1e-9 * total, "{credited} vs {total}");
        // All of it goes to the noisy column (the others' samples have no variance), though the quiet
        // neighbours' estimates carry most of it.
        let column: f64 = (0..h).map(|y| credit[(y * w + 5) as usize]).sum();
        assert!((column - total).abs() < 1e-9 * total, "column {column} of {total}");
        let shown: f64 = (0..(w * h) as usize).filter(|i| i % w as usize != 5).map(|i| g[i] * out[i].1).sum();
        assert!(shown > 0.5 * total, "the neighbours' estimates show {shown} of {total}");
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
        let along = reconstruct(&st, &vec![spec(0.3, 4.0); n], 16.0, None, DEFAULT_FIT);
        let iso = reconstruct(&st, &vec![spec(4.0, 4.0); n], 16.0, None, DEFAULT_FIT);
        let narrow = reconstruct(&st, &vec![spec(0.3, 0.3); n], 16.0, None, DEFAULT_FIT);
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
        let out = reconstruct(&st, &vec![f; 81], 2.0, None, DEFAULT_FIT);
        assert!(out.iter().all(|c| (c.r - 2.5).abs() < 1e-5), "{:?}", out.iter().map(|c| c.r).collect::<Vec<_>>());
        let empty = SampleStore::from_pixels(2, 2, vec![vec![]; 4]);
        assert!(reconstruct(&empty, &vec![f; 4], 2.0, None, DEFAULT_FIT).iter().all(|c| c.r == 0.0));
    }

    /// Sample variance of one sample's luminance per pixel of `st` (equal RGB values in these tests).
    fn variances(st: &SampleStore) -> Vec<f64> {
        (0..st.offsets.len() - 1)
            .map(|i| {
                let v: Vec<f64> = st.kept(i).map(|k| st.r[k] as f64).collect();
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
        let out = reconstruct_with_variance(&st, &vec![f; (w * h) as usize], 16.0, None, Some(&var), DEFAULT_FIT);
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


    /// Radiance `base[shape]` of the primary hit's shape (the plane 0.2, the bar 1.0), times `1 + noise·(2u − 1)`.
    #[derive(Debug)]
    struct TwoColour {
        noise: f32,
    }

    impl crate::integrators::SamplingIntegrator for TwoColour {
        fn li(&self, scene: &crate::scene::Scene, ray: &crate::sensors::SensorRay, sampler: &mut crate::samplers::Sampler, stats: &mut crate::integrators::RayStats, _: &mut [f32]) -> Color {
            let base = match scene.intersect(&ray.ray, ray.t_min, stats) {
                Some(si) if si.shape == 1 => 1.0,
                Some(_) => 0.2,
                None => 0.0,
            };
            Color::splat(base * (1.0 + self.noise * (2.0 * sampler.next_1d() - 1.0)))
        }
    }

    /// A plane at z = 5 behind a still bar at z = 3 whose edges fall 0.3 px into columns 12 and 19 (px 12.3 and
    /// 19.7, see `regions`' tests): the bar covers 0.7 of those columns' pixels. 32 × 16 pixels.
    fn edge_scene(seed: u32) -> crate::scene::Scene {
        let xml = format!(
            r#"<scene version="3.0.0">
            <sensor type="perspective"><float name="fov" value="40"/>
                <sampler type="independent"><integer name="sample_count" value="4"/><integer name="seed" value="{seed}"/></sampler>
                <film type="hdrfilm"><integer name="width" value="32"/><integer name="height" value="16"/></film></sensor>
            <shape type="rectangle"><transform name="to_world"><scale value="10"/><translate z="5"/></transform></shape>
            <shape type="rectangle"><transform name="to_world"><scale x="0.25249" y="2"/><translate z="3"/></transform></shape>
        </scene>"#
        );
        crate::scene::builder::load_str(&xml, std::path::Path::new("."), &[]).unwrap()
    }

    /// The pixel integral of the edge scene's noiseless radiance in column `x`.
    fn edge_truth(x: u32) -> f64 {
        match x {
            12 | 19 => 0.7 * 1.0 + 0.3 * 0.2,
            13..=18 => 1.0,
            _ => 0.2,
        }
    }

    /// Renders the edge scene with `spp` samples a pixel and isotropic filters of σ = 1.5 px; returns the split
    /// reconstruction, the samples and the classes.
    fn render_edge(seed: u32, noise: f32, spp: u32) -> (Vec<(Color, f64)>, super::super::sampling::RadianceSamples, EdgeClasses, Vec<u32>) {
        use super::super::sampling::{sample_radiance, AdaptiveSettings, PixelPlan, SampleOptions};
        let s = edge_scene(seed);
        let (regions, edges) = super::super::regions::primary_regions_and_edges(&s);
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 1.5 * 1.5);
        let f = GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0);
        let plans: Vec<PixelPlan> = regions.iter().map(|&region| PixelPlan { density: spp as f64, filter: f, region }).collect();
        let settings = AdaptiveSettings { min_spp: spp, max_spp: spp, max_filter_radius: 8.0, fit: DEFAULT_FIT, level_cost: LevelCost::Pixel, across: Across::Off };
        let opts = crate::integrators::RenderOptions::default();
        let inner = TwoColour { noise };
        let r = sample_radiance(&s, &inner, &plans, &SampleOptions { edges: Some(&edges), keep_samples: true, ..SampleOptions::new(settings, &opts, &s.sampler) }, None);
        let filters = vec![f; regions.len()];
        let (out, _) = reconstruct_with_edges(&r.store, &filters, 8.0, Some(&regions), Some(&variances(&r.store)), Some(&edges), DEFAULT_FIT, LevelCost::Pixel, Across::Off);
        (out, r, edges, regions)
    }

    #[test]
    fn a_two_colour_still_edge_is_reconstructed_exactly_at_every_pixel() {
        // Constant radiance on each side of a still edge (the constant-radiance exactness of issue 6, made
        // piecewise constant). Away from the edge every pixel gathers its own surface's samples only: exact.
        // The edge columns are split into the bar's and the plane's classes: each class's value is exact, so
        // the estimate is exactly Σ F_c L_c with the pixel's fractions F_c = (k_c + n_c)/(K + n) (its coverage
        // rays and own samples); and F_bar is within 0.05 of the true coverage 0.7 (its noise: the strata the
        // edge crosses, sd ≈ 1.6/256, and the 16 own samples' binomial share, sd ≈ 1.8/272: together
        // σ ≈ 0.009, so 0.05 is 5.5σ; the own mean's fraction n_c/n has σ = 0.115 and fails it at most edge pixels).
        let (out, r, edges, regions) = render_edge(1, 0.0, 16);
        let st = &r.store;
        for y in 0..16u32 {
            for x in 0..32u32 {
                let i = (y * 32 + x) as usize;
                // The bar's region and the plane's on this side of it.
                let (bar, plane) = (regions[(y * 32 + 15) as usize], regions[(y * 32 + if x < 16 { 0 } else { 31 }) as usize]);
                let v = out[i].0.r as f64;
                if x != 12 && x != 19 {
                    assert!(edges.edge(i).is_none(), "({x}, {y}) is not split");
                    assert!((v - edge_truth(x)).abs() < 1e-4, "({x}, {y}): {v} vs {}", edge_truth(x));
                    continue;
                }
                let e = edges.edge(i).unwrap_or_else(|| panic!("({x}, {y}) is split"));
                assert_eq!(e.classes, 3, "({x}, {y}): the rest, the bar and the plane");
                assert_eq!(e.coverage[0], 0, "({x}, {y}): every coverage ray sees the bar or the plane");
                let class_of = |region: u32| (1..3).find(|&c| e.region[c] == region).unwrap_or_else(|| panic!("({x}, {y}): {:?}", e.region));
                let (cb, cp) = (class_of(bar), class_of(plane));
                let (a, b) = (st.kept(i).start, st.kept(i).end);
                let mut n_c = [0.0f64; MAX_CLASSES];
                for k in a..b {
                    // Each sample's class is the surface it shows.
                    let c = st.label[k] as usize;
                    assert_eq!(c, if st.r[k] == 1.0 { cb } else { cp }, "({x}, {y}): sample {k} of value {}", st.r[k]);
                    n_c[c] += 1.0;
                }
                let frac = |c: usize| (e.coverage[c] as f64 + n_c[c]) / (COVERAGE_RAYS as f64 + (b - a) as f64);
                let expect = frac(cb) * 1.0 + frac(cp) * 0.2;
                assert!((v - expect).abs() < 1e-4, "({x}, {y}): {v} vs Σ F_c L_c = {expect}");
                assert!((frac(cb) - 0.7).abs() < 0.05, "({x}, {y}): bar fraction {}", frac(cb));
            }
        }
    }

    #[test]
    fn a_noisy_edge_is_estimated_better_by_class_than_by_the_pixels_own_mean() {
        // The same edge with ±80 % uniform noise on each surface, 16 samples a pixel, 8 seeds: 256 estimates of
        // the 32 edge pixels (truth 0.76). The own mean keeps the between-surface variance (0.7·0.3·0.8² per
        // sample) and the noise: ≈ 0.29/16 = 0.018; the split estimate averages each class over its side's pixels
        // (σ = 1.5 px) and its fractions over 256 coverage rays: measured 2.7e-3 (ratio 0.15; 0.095 before the pooled bias test). Over 256 estimates
        // each MSE has a relative sd of about √(2/256) ≈ 9 % (more for heavy tails), so the bound of half the own
        // mean's fails by chance with probability far below 1e-6 at an expected ratio of 0.1.
        let (mut split, mut own, mut mean, mut k) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for seed in 0..8 {
            let (out, r, _, _) = render_edge(seed, 0.8, 16);
            let st = &r.store;
            for y in 0..16u32 {
                for x in [12u32, 19] {
                    let i = (y * 32 + x) as usize;
                    let own_mean = st.sum[i][0] / (st.offsets[i + 1] - st.offsets[i]) as f64;
                    split += (out[i].0.r as f64 - edge_truth(x)).powi(2);
                    own += (own_mean - edge_truth(x)).powi(2);
                    mean += out[i].0.r as f64;
                    k += 1.0;
                }
            }
        }
        let (split, own, mean) = (split / k, own / k, mean / k);
        println!("edge pixels: split MSE {split:.2e}, own mean MSE {own:.2e} (ratio {:.3}), split mean {mean:.4} (truth 0.76)", split / own);
        assert!(split < 0.5 * own, "split MSE {split} vs own mean {own}");
        // Unbiased: the mean over 256 estimates within 0.01 of the truth (their sd is 0.05, measured: the mean's
        // 3.2e-3, plus the fixed coverage rays' error averaged over 32 pixels, ≈ 1e-3: about 3σ; measured 0.7523).
        assert!((mean - 0.76).abs() < 0.01, "split mean {mean}");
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
            let out = reconstruct_with_variance(&st, &vec![f; (w * h) as usize], 8.0, None, Some(&variances(&st)), DEFAULT_FIT);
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

    #[test]
    fn the_level_choice_stays_within_a_bound_of_the_oracle_on_a_gradient_with_an_edge() {
        // A smooth signal the analysis under-estimates (a sine along x, period 16 px, amplitude 0.3) with an edge
        // it does not know (+0.5 from y = 24), ±0.4 noise, 64 samples a pixel (own mean σ = 0.05), isotropic
        // filters of σ = 2.5 px: level 0 blurs the sine's crests by up to 0.11, level 2 by 0.01, and only the
        // own mean keeps the edge. The oracle knows each level's bias (the gather of the noiseless samples,
        // same positions, against their own mean) and its variance (the gather's, from the true noise
        // variance 0.16) and takes the best per pixel. Measured (sums over the pixels): oracle 1.29, chosen 2.83
        // (2.2×; the previous significance test against the own mean: 2.59, 2.0×), level 0 everywhere 20.8,
        // level 2 everywhere 2.23, the box filter 5.76. The gap to the oracle is not explained: the chosen levels'
        // shares (L1 1225, L2 853, own 226 pixels) are nearer the oracle's (766, 1403, 96) than the previous
        // rule's (1586, 441, 268), but mixed levels make the pair rule's footprints lopsided on the gradient.
        // With the linear fit (its own oracle, 1.21): chosen 1.97, 1.63× (levels [3, 1369, 701, 231]), 0.34× the box.
        for (fit, bound) in [(GatherFit::Constant, 2.5), (GatherFit::Linear, 2.0)] {
            level_choice_case(fit, bound);
        }
    }

    #[test]
    fn a_soft_step_is_the_discrete_one_far_from_its_threshold_and_continuous_across_it() {
        for sd in [1e-3, 1.0, 50.0] {
            assert_eq!(blend(-1.001 * sd, sd, 2.0), 0.0, "sd {sd}: far below the threshold, kept");
            assert_eq!(blend(1.001 * sd, sd, 2.0), 1.0, "sd {sd}: far above, taken");
            assert_eq!(blend(0.0, sd, 2.0), 0.5, "sd {sd}: at the threshold, half");
            // Monotone, with slope 1/(width·sd): no jump.
            let mut last = 0.0;
            for k in -300..=300 {
                let t = blend(k as f64 * 0.005 * sd, sd, 2.0);
                assert!(t >= last && t - last <= 0.0025 + 1e-12, "sd {sd}, step {k}: {last} -> {t}");
                last = t;
            }
        }
        // Without a spread (a constant signal: every statistic 0) or at width 0 the discrete rule: narrow iff the
        // excess is positive or unknown.
        assert_eq!(blend(0.0, 0.0, 2.0), 0.0);
        assert_eq!(blend(1e-12, 0.0, 2.0), 1.0);
        assert_eq!(blend(-1.0, 1.0, 0.0), 0.0);
        assert_eq!(blend(1e-12, 1.0, 0.0), 1.0);
        assert_eq!(blend(f64::NAN, 1.0, 2.0), 1.0);
    }

    /// `n` samples a pixel of `f` plus a fair ±`noise` drawn from `seed` (positions as [`store_of`]'s: the same for
    /// every seed).
    fn noisy_store(w: u32, h: u32, n: u32, seed: u64, noise: f32, f: impl Fn(f32, f32) -> f32) -> SampleStore {
        let s = std::cell::Cell::new(seed);
        store_of(w, h, |_, _| n, |x, y| {
            let mut t = s.get();
            let sign = if lcg(&mut t) < 0.5 { -1.0 } else { 1.0 };
            s.set(t);
            f(x, y) + noise * sign
        })
    }

    #[test]
    fn the_soft_level_choice_gives_the_discrete_gather_where_no_statistic_is_near_its_threshold() {
        // A flat signal the filters fit (0.5 ± 0.4, 64 samples a pixel, σ = 2.5 px) beside an edge they do not know
        // (+1 from x = 24): most flat pixels keep level 0 (the step's gain is noise, far below its cost), the edge
        // columns refuse their filters. Where a pixel's level is an integer its decisions were all far from their
        // thresholds: it is the discrete rule's level; where every level its filter reaches is such, its value is
        // the discrete rule's, to rounding.
        let (w, h) = (48u32, 32u32);
        let st = noisy_store(w, h, 64, 7, 0.4, |x, _| if x >= 24.0 { 1.5 } else { 0.5 });
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 2.5 * 2.5);
        let filters = vec![GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0); (w * h) as usize];
        let reach = filters[0].radius(FILTER_REACH).ceil() as i64;
        let sv = variances(&st);
        for fit in [GatherFit::Constant, GatherFit::Linear] {
            let (soft, sl) = blended_levels(&Gather { store: &st, filters: &filters, max_radius: 8.0, regions: None, sample_variance: Some(&sv), fit, cost: LevelCost::Pixel, across: Across::Off, frame: None }, BLEND_WIDTH);
            let (hard, hl) = blended_levels(&Gather { store: &st, filters: &filters, max_radius: 8.0, regions: None, sample_variance: Some(&sv), fit, cost: LevelCost::Pixel, across: Across::Off, frame: None }, 0.0);
            let whole = |i: usize| sl[i].fract() == 0.0;
            let (mut settled, mut own) = (0usize, 0usize);
            for i in 0..sl.len() {
                if whole(i) {
                    assert_eq!(sl[i], hl[i], "{fit:?}: pixel {i}'s level");
                }
                own += (hl[i] == OWN_LEVEL) as usize;
                let (x, y) = ((i % w as usize) as i64, (i / w as usize) as i64);
                let near = (y - reach..=y + reach).flat_map(|yy| (x - reach..=x + reach).map(move |xx| (xx, yy)));
                if near.filter(|&(xx, yy)| xx >= 0 && yy >= 0 && xx < w as i64 && yy < h as i64).all(|(xx, yy)| whole((yy * w as i64 + xx) as usize)) {
                    settled += 1;
                    let (a, b) = (soft[i].0.r, hard[i].0.r);
                    assert!((a - b).abs() <= 1e-6 * b.abs().max(1.0), "{fit:?}: pixel {i}: {a} vs {b}");
                }
            }
            let blended = sl.iter().filter(|l| l.fract() != 0.0).count();
            println!("{fit:?}: {blended} blended levels, {settled} pixels whose reach holds none, {own} at their own mean");
            assert!(own >= 2 * h as usize, "{fit:?}: the edge columns keep their own means ({own})");
            // Measured: 223 (constant fit) and 27 (linear) of 1536.
            assert!(settled >= 20, "{fit:?}: too few settled pixels to test ({settled})");
        }
    }

    /// A random filter: spectrum covariance of deviations `0.05..2` px along a random axis, anisotropy up to 40.
    fn random_filter(t: &mut u64) -> GaussianFilter {
        let (s0, s1) = (0.05 + 2.0 * lcg(t) as f64, 0.05 + 2.0 * lcg(t) as f64 / (1.0 + 39.0 * lcg(t) as f64));
        let a = std::f64::consts::PI * lcg(t) as f64;
        let (c, s) = (a.cos(), a.sin());
        let k = |sd: f64| 1.0 / (4.0 * std::f64::consts::PI.powi(2) * sd * sd);
        let (k0, k1) = (k(s0), k(s1));
        GaussianFilter::new(&[[c * c * k0 + s * s * k1, c * s * (k0 - k1)], [c * s * (k0 - k1), s * s * k0 + c * c * k1]], 100.0)
    }

    #[test]
    fn the_vectorised_pixel_average_is_bit_equal_to_the_scalar_one() {
        // Random anisotropic kernels at random narrowings and offsets (inside, across and beyond the radius, exponents
        // past exp_neg's 708): every weight is the scalar average's to the bit.
        let mut t = 11u64;
        let (mut n, mut nonzero) = (0, 0);
        for _ in 0..2000 {
            let f = random_filter(&mut t);
            let scale = pow4(3.0 * lcg(&mut t));
            let r = f.radius(FILTER_REACH).min(8.0).max(0.5);
            let o = [(lcg(&mut t) as f64 - 0.5) * 3.0 * r, (lcg(&mut t) as f64 - 0.5) * 3.0 * r];
            let a = pixel_average(o, scale, &f.quad, r * r);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                let b = unsafe { pixel_average_avx2(o, scale, &f.quad, r * r) };
                assert_eq!(a.to_bits(), b.to_bits(), "offset {o:?}, scale {scale}, quad {:?}: {a} vs {b}", f.quad);
                n += 1;
            }
            nonzero += (a > 0.0) as u32;
        }
        println!("{n} compared, {nonzero} of 2000 non-zero");
        assert!(nonzero > 200 && nonzero < 1800, "the offsets cover both sides of the radius ({nonzero})");
    }

    #[test]
    fn the_gather_built_for_avx2_is_bit_equal_to_the_plain_one() {
        // Random anisotropic filters, centres, narrowings, neighbour levels and both fits over a noisy store: the
        // AVX2 build's value, variance and weights equal the plain build's to the bit.
        let (w, h) = (24u32, 20u32);
        let st = noisy_store(w, h, 12, 4, 0.3, |x, y| 0.5 + 0.03 * x + 0.02 * y);
        let sv = variances(&st);
        let mut t = 21u64;
        let levels: Vec<f32> = (0..w * h).map(|_| [0.0, 1.0, 2.0, 2.5, 3.0, 0.7][(6.0 * lcg(&mut t)) as usize % 6]).collect();
        let bits = |g: &Option<Fitted>| g.map(|g| (g.value.r.to_bits(), g.value.g.to_bits(), g.value.b.to_bits(), g.var.to_bits(), g.own.to_bits(), g.u.map(f64::to_bits)));
        // On the lattice: each pixel's isotropic level b ≤ min(level, 2) (whole or fractional).
        let along: Vec<f32> = levels.iter().map(|&l| (l.min(2.0) * lcg(&mut t)).floor().max(l.min(2.0) - 1.0)).collect();
        let mut compared = 0;
        for k in 0..600 {
            let base_filter = random_filter(&mut t);
            let base = std::f64::consts::PI * lcg(&mut t) as f64;
            let own = ((w * h) as f32 * lcg(&mut t)) as usize % (w * h) as usize;
            let f = if k % 3 == 1 { lattice_filter(&base_filter, [base.cos(), base.sin()], levels[own].min(2.0), along[own]) } else { narrowed(&base_filter, (2.0 * lcg(&mut t)).floor()) };
            let kernel = Kernel::of(&f);
            let r = f.radius(FILTER_REACH).min(8.0).max(0.5);
            let c = [(own % w as usize) as f64 + 0.5, (own / w as usize) as f64 + 0.5];
            let fit = if k % 2 == 0 { GatherFit::Linear } else { GatherFit::Constant };
            let n = [base.cos(), base.sin()];
            let lv = match k % 3 {
                0 => Pairs::Levels(&levels, levels[own].min(2.0)),
                1 => Pairs::Lattice { levels: &levels, along: &along, mine: (levels[own], along[own]), filter: &base_filter, n },
                _ => Pairs::All,
            };
            let (mut ta, mut tb) = (Vec::new(), Vec::new());
            let a = gather_sums(&st, c, r, own, None, Some(&sv), &kernel, lv, fit, &mut |q, wq| ta.push((q, wq.to_bits())));
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                let b = unsafe { gather_avx2(&st, c, r, own, None, Some(&sv), &kernel, lv, fit, &mut |q, wq| tb.push((q, wq.to_bits()))) };
                assert_eq!(bits(&a), bits(&b), "gather {k}");
                assert_eq!(ta, tb, "gather {k}'s weights");
                compared += 1;
            }
        }
        println!("{compared} gathers compared");
    }

    #[test]
    fn the_rows_columns_leave_out_only_pixels_of_zero_weight() {
        // Random centres, radii and kernels: every pixel of a row outside `row_span` weighs 0, and the span is at most
        // the box.
        let mut t = 5u64;
        for _ in 0..500 {
            let f = random_filter(&mut t);
            let c = [20.0 * lcg(&mut t) as f64, 20.0 * lcg(&mut t) as f64];
            let r = f.radius(FILTER_REACH).min(8.0).max(0.5);
            let (x0, x1) = ((c[0] - r).floor() as i64, (c[0] + r).floor() as i64);
            for py in (c[1] - r).floor() as i64..=(c[1] + r).floor() as i64 {
                let gy = (py as f64 - c[1]).max(c[1] - (py + 1) as f64).max(0.0);
                let span = row_span(c[0], r * r - gy * gy, x0, x1);
                assert!(*span.start() >= x0 && *span.end() <= x1);
                for px in x0..=x1 {
                    if !span.contains(&px) {
                        for min_var in [0.5, 2.0] {
                            assert_eq!(pixel_weight(px, py, c, 1.0, &f.quad, r * r, min_var), 0.0, "pixel ({px}, {py}), centre {c:?}, r {r}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_reconstruction_is_the_reference_gather_at_every_pixel() {
        // Where the reconstruction reuses a level's check (a whole level whose reach holds no pixel above it) and where
        // it gathers again, each pixel is bit-equal to the final gather of every pixel at the accepted levels. A signal
        // with an edge and a smooth slope under noise, random filters per pixel: levels 0, 1, 2, own and between.
        let (w, h) = (40u32, 30u32);
        for fit in [GatherFit::Constant, GatherFit::Linear] {
            let st = noisy_store(w, h, 24, 3, 0.3, |x, y| if x >= 20.0 { 1.5 } else { 0.5 + 0.02 * y });
            let mut t = 9u64;
            let filters: Vec<GaussianFilter> = (0..w * h).map(|_| random_filter(&mut t)).collect();
            let sv = variances(&st);
            let gs = Gather { store: &st, filters: &filters, max_radius: 8.0, regions: None, sample_variance: Some(&sv), fit, cost: LevelCost::Pixel, across: Across::Off, frame: None };
            let (out, levels) = blended_levels(&gs, BLEND_WIDTH);
            let mut at = [0usize; 5];
            for i in 0..out.len() {
                let own = st.offsets[i + 1] - st.offsets[i];
                let want = if levels[i] >= OWN_LEVEL && own > 0 {
                    own_mean(&st, Some(&sv), i)
                } else {
                    let (v, var, _) = final_gather(&gs, &levels, i, &mut |_, _| {});
                    (v, var)
                };
                assert_eq!((out[i].0.r.to_bits(), out[i].0.g.to_bits(), out[i].0.b.to_bits(), out[i].1.to_bits()), (want.0.r.to_bits(), want.0.g.to_bits(), want.0.b.to_bits(), want.1.to_bits()), "{fit:?}: pixel {i} at level {}", levels[i]);
                at[if levels[i].fract() != 0.0 { 4 } else { levels[i] as usize }] += 1;
            }
            println!("{fit:?}: pixels at levels 0, 1, 2, own, between: {at:?}");
            assert!(at.iter().all(|&k| k > 0), "{fit:?}: every kind of level is tested ({at:?})");
        }
    }

    #[test]
    fn the_soft_level_choice_makes_the_gathered_value_continuous_in_the_signal() {
        // A sine the analysis under-estimates (period 16 px) under a fixed ±0.4 noise at 64 samples a pixel, σ = 2.5 px
        // filters, its amplitude swept from 0 to 0.3 in 300 steps: the decisions' statistics move continuously with
        // it, and the discrete choice's value jumps by the difference of two levels' gathers where one crosses its
        // threshold. Summed over the pixels and steps, the squared change of each pixel's value (the quadratic
        // variation): a continuous value's falls as the steps shrink (each change is O(step)), a jump's does not. The
        // pixels' own means change continuously and most (they follow the sine unblurred): what a gather's variation
        // exceeds theirs by is its jumps. Measured (BLEND_WIDTH 4): constant fit soft 0.1278, discrete 0.4455, own
        // means 0.1137 (jumps 0.014 vs 0.33); linear 0.1319 vs 0.3533 (0.018 vs 0.24). Deterministic (fixed samples).
        let (w, h) = (32u32, 24u32);
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 2.5 * 2.5);
        let filters = vec![GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0); (w * h) as usize];
        let steps = 300;
        for fit in [GatherFit::Constant, GatherFit::Linear] {
            let (mut qv, mut last, mut blended) = ([0.0f64; 3], [Vec::new(), Vec::new(), Vec::new()], 0usize);
            for s in 0..=steps {
                let a = 0.3 * s as f32 / steps as f32;
                let st = noisy_store(w, h, 64, 31, 0.4, |x, _| 0.5 + a * (2.0 * std::f32::consts::PI * x / 16.0).sin());
                let sv = variances(&st);
                for (m, width) in [BLEND_WIDTH, 0.0, -1.0].into_iter().enumerate() {
                    // Width −1: the own means.
                    let (out, lv) = if width >= 0.0 { blended_levels(&Gather { store: &st, filters: &filters, max_radius: 8.0, regions: None, sample_variance: Some(&sv), fit, cost: LevelCost::Pixel, across: Across::Off, frame: None }, width) } else { (st.sum.iter().map(|s| (Color::splat((s[0] / 64.0) as f32), 0.0)).collect(), Vec::new()) };
                    let v: Vec<f64> = out.iter().map(|(c, _)| c.r as f64).collect();
                    if m == 0 {
                        blended += lv.iter().filter(|l| l.fract() != 0.0).count();
                    }
                    if !last[m].is_empty() {
                        qv[m] += v.iter().zip(&last[m]).map(|(a, b)| (a - b) * (a - b)).sum::<f64>();
                    }
                    last[m] = v;
                }
            }
            println!("{fit:?}: quadratic variation soft {:.3e}, discrete {:.3e} ({:.3}), own means {:.3e}; {blended} blended levels", qv[0], qv[1], qv[0] / qv[1], qv[2]);
            assert!(qv[1] - qv[2] > 0.1 * qv[2], "{fit:?}: the discrete choice does not jump here: {} vs {}", qv[1], qv[2]);
            assert!(qv[0] - qv[2] < 0.1 * (qv[1] - qv[2]), "{fit:?}: soft {} vs discrete {} (own means {})", qv[0], qv[1], qv[2]);
        }
    }

    fn level_choice_case(fit: GatherFit, bound: f64) {
        let (w, h) = (48u32, 48u32);
        let signal = |x: f32, y: f32| 0.5 + 0.3 * (2.0 * std::f32::consts::PI * x / 16.0).sin() + if y >= 24.0 { 0.5 } else { 0.0 };
        let seed = std::cell::Cell::new(23u64);
        let st = store_of(w, h, |_, _| 64, |x, y| {
            let mut s = seed.get();
            let sign = if lcg(&mut s) < 0.5 { -1.0 } else { 1.0 };
            seed.set(s);
            signal(x, y) + 0.4 * sign
        });
        let clean = store_of(w, h, |_, _| 64, signal);
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 2.5 * 2.5);
        let filters = vec![GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0); (w * h) as usize];
        let (out, levels) = reconstruct_with_levels(&st, &filters, 8.0, None, Some(&variances(&st)), fit);
        let true_var = vec![0.16f64; (w * h) as usize];
        let (mut chosen, mut oracle, mut level0, mut boxed) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let (mut fixed, mut oracle_levels) = ([0.0f64; 3], [0usize; 4]);
        for i in 0..(w * h) as usize {
            let truth = clean.sum[i][0] / 64.0;
            let own_err = 0.16f64 / 64.0;
            let mut best = (own_err, LEVELS);
            for l in 0..LEVELS {
                let Some((_, (g, _))) = deviation(&Gather { store: &clean, filters: &filters, max_radius: 8.0, regions: None, sample_variance: Some(&true_var), fit, cost: LevelCost::Pixel, across: Across::Off, frame: None }, i, &narrowed(&filters[i], l as f32)) else { continue };
                let Some((_, (noisy, var))) = deviation(&Gather { store: &st, filters: &filters, max_radius: 8.0, regions: None, sample_variance: Some(&true_var), fit, cost: LevelCost::Pixel, across: Across::Off, frame: None }, i, &narrowed(&filters[i], l as f32)) else { continue };
                fixed[l as usize] += (noisy.r as f64 - truth).powi(2);
                let err = (g.r as f64 - truth).powi(2) + var;
                if err < best.0 {
                    best = (err, l);
                }
                if l == 0 {
                    level0 += err;
                }
            }
            oracle += best.0;
            oracle_levels[best.1 as usize] += 1;
            boxed += own_err;
            chosen += (out[i].0.r as f64 - truth).powi(2);
        }
        let shares: Vec<usize> = (0..=LEVELS).map(|l| levels.iter().filter(|&&x| x.round() as u8 == l).count()).collect();
        println!("{fit:?}: chosen {chosen:.3e} (levels {shares:?}), oracle {oracle:.3e} (levels {oracle_levels:?}), level 0 {level0:.3e}, box {boxed:.3e}, each level everywhere {fixed:?}");
        // 2304 pixels: the realised error's relative spread is a few per cent (the noise of 2304 nearly
        // independent estimates; √(2/2304) ≈ 3 % for the variance part), far below the margins (2.5× the oracle for
        // the constant fit, 2.0× for the linear; 0.6× the box filter) against the measured 2.2×, 1.63× and 0.49×, 0.34×.
        assert!(chosen < bound * oracle, "{fit:?}: chosen levels' error {chosen:.3e} vs oracle {oracle:.3e}");
        assert!(chosen < 0.6 * boxed, "{fit:?}: the gather does not beat the own mean: {chosen:.3e} vs {boxed:.3e}");
    }

    /// The level choice's error with `cost` (the sum over pixels of the squared error of the red channel against the
    /// pixel integral, the mean of `clean`'s samples at the same positions), the oracle's (per pixel the best of levels
    /// 0–2 and the own mean, knowing each level's bias from `clean` and its variance from the one-sample variance
    /// `true_var`) and the own mean's.
    fn level_choice_errors(st: &SampleStore, clean: &SampleStore, true_var: &[f64], filters: &[GaussianFilter], fit: GatherFit, cost: LevelCost, median: bool) -> (f64, f64, f64) {
        let sv = if median { median_floored(st.width as usize, &variances(st)) } else { variances(st) };
        let gs = Gather { store: st, filters, max_radius: 8.0, regions: None, sample_variance: Some(&sv), fit, cost, across: Across::Off, frame: None };
        let (out, _) = blended_levels(&gs, BLEND_WIDTH);
        let (mut chosen, mut oracle, mut boxed) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..out.len() {
            let k = st.kept(i).len() as f64;
            let truth = clean.sum[i][0] / k;
            let own_err = true_var[i] / k;
            let mut best = own_err;
            for l in 0..LEVELS {
                let exact = Gather { sample_variance: Some(true_var), ..gs };
                let (Some((_, (g, _))), Some((_, (_, var)))) = (deviation(&Gather { store: clean, ..exact }, i, &narrowed(&filters[i], l as f32)), deviation(&exact, i, &narrowed(&filters[i], l as f32))) else { continue };
                best = best.min((g.r as f64 - truth).powi(2) + var);
            }
            oracle += best;
            boxed += own_err;
            chosen += (out[i].0.r as f64 - truth).powi(2);
        }
        (chosen, oracle, boxed)
    }

    /// Each of `sv` raised to the median over its 3×3 neighbours (as `sampling::sample_variances` gives the gather).
    fn median_floored(w: usize, sv: &[f64]) -> Vec<f64> {
        let h = sv.len() / w;
        (0..sv.len())
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let mut nb: Vec<f64> = (y.saturating_sub(1)..(y + 2).min(h)).flat_map(|yy| (x.saturating_sub(1)..(x + 2).min(w)).map(move |xx| yy * w + xx)).map(|j| sv[j]).collect();
                nb.sort_by(|a, b| a.total_cmp(b));
                sv[i].max(nb[nb.len() / 2])
            })
            .collect()
    }

    #[test]
    fn a_rare_light_umbra_keeps_its_level_choice_within_a_bound_of_the_oracle() {
        // An umbra lit through a few gaps: a sample sees the light (value 8) with probability p(x) = 0.04 + 0.02 sin(2πx/24),
        // else 0 (mean 0.16–0.48, one sample's variance 64 p(1 − p)), 64 samples a pixel (a pixel sees no light at all
        // with probability 0.03–0.21, its sample variance then 0), isotropic filters of σ = 2.5 px (the smooth signal
        // wants level 0–1). Measured (sums over the 2304 pixels), constant / linear fit: oracle 2.60 / 2.71, box 88.0;
        // `pixel` 19.8 / 19.0 (7.6× / 7.0×: the pixels that saw no light refuse every filter, their own variance 0, and
        // keep an own mean of 0); `pooled` 19.7 / 18.9; `pooled_floor` 3.09 / 2.90 (1.19× / 1.07×); `rare` 2.61 / 2.42
        // (1.01× / 0.89×), `pooled_rare` 2.64 / 2.47. With the variances raised to their 3×3 median as the renderer
        // gives them (`sampling::sample_variances`): `pixel` 3.51 / 3.36 (1.35× / 1.24×), `rare` 2.48 / 2.39. The
        // realised error's spread over 2304 nearly independent pixels is a few per cent, far below the 1.15× margin.
        let (w, h) = (48u32, 48u32);
        let p = |x: f32| 0.04 + 0.02 * (2.0 * std::f32::consts::PI * x / 24.0).sin();
        let seed = std::cell::Cell::new(41u64);
        let st = store_of(w, h, |_, _| 64, |x, _| {
            let mut s = seed.get();
            let u = lcg(&mut s);
            seed.set(s);
            if u < p(x) { 8.0 } else { 0.0 }
        });
        let clean = store_of(w, h, |_, _| 64, |x, _| 8.0 * p(x));
        let true_var: Vec<f64> = (0..(w * h) as usize)
            .map(|i| st.kept(i).map(|k| 64.0 * (p(st.pos(k)[0]) * (1.0 - p(st.pos(k)[0]))) as f64).sum::<f64>() / st.kept(i).len() as f64)
            .collect();
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 2.5 * 2.5);
        let filters = vec![GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0); (w * h) as usize];
        for fit in [GatherFit::Constant, GatherFit::Linear] {
            let (pixel, oracle, boxed) = level_choice_errors(&st, &clean, &true_var, &filters, fit, LevelCost::Pixel, false);
            let (pooled, _, _) = level_choice_errors(&st, &clean, &true_var, &filters, fit, LevelCost::Pooled, false);
            let (floor, _, _) = level_choice_errors(&st, &clean, &true_var, &filters, fit, LevelCost::PooledFloor, false);
            let (rare, _, _) = level_choice_errors(&st, &clean, &true_var, &filters, fit, LevelCost::Rare, false);
            let (pooled_rare, _, _) = level_choice_errors(&st, &clean, &true_var, &filters, fit, LevelCost::PooledRare, false);
            let (pixel_m, _, _) = level_choice_errors(&st, &clean, &true_var, &filters, fit, LevelCost::Pixel, true);
            let (rare_m, _, _) = level_choice_errors(&st, &clean, &true_var, &filters, fit, LevelCost::Rare, true);
            println!("{fit:?}: pixel cost {pixel:.3e}, pooled {pooled:.3e}, pooled_floor {floor:.3e}, rare {rare:.3e}, pooled_rare {pooled_rare:.3e}, oracle {oracle:.3e}, box {boxed:.3e}; median-floored: pixel {pixel_m:.3e}, rare {rare_m:.3e}");
            assert!(floor < 1.5 * oracle, "{fit:?}: pooled_floor {floor:.3e} vs oracle {oracle:.3e} (pixel {pixel:.3e}, pooled {pooled:.3e}, box {boxed:.3e})");
            for (name, e) in [("rare", rare), ("pooled_rare", pooled_rare), ("rare, median-floored variances", rare_m)] {
                assert!(e < 1.15 * oracle, "{fit:?}: {name} {e:.3e} vs oracle {oracle:.3e} (pixel {pixel:.3e}, median-floored {pixel_m:.3e})");
            }
        }
    }

    #[test]
    fn the_rare_light_floor_leaves_every_pixel_with_a_lit_sample_unchanged() {
        // Honest variances (the snooker's balls): a gradient with an edge and a glint, every pixel's samples all
        // non-zero but for one pixel of a dark strip with a single lit sample: `rare` is `pixel`, bit for bit, in every
        // gathered value, variance and level (the floor touches only pixels whose samples are all 0).
        let (w, h) = (40u32, 40u32);
        let mut st = noisy_store(w, h, 32, 5, 0.3, |x, y| if x < 20.0 { 0.4 + 0.01 * y } else { 1.2 } + if (x as u32, y as u32) == (30, 10) { 40.0 } else { 0.0 });
        let dark = (12 * w + 8) as usize;
        let kept = st.kept(dark);
        for k in kept.clone() {
            (st.r[k], st.g[k], st.b[k]) = (0.0, 0.0, 0.0);
        }
        st.r[kept.start] = 3.0;
        (st.g[kept.start], st.b[kept.start]) = (3.0, 3.0);
        st.sum[dark] = [3.0; 3];
        let sv = variances(&st);
        assert!((0..st.offsets.len() - 1).all(|i| st.sum[i][0] > 0.0), "a pixel without a lit sample");
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 2.0 * 2.0);
        let filters = vec![GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0); (w * h) as usize];
        let regions: Vec<u32> = (0..w * h).map(|i| (i % w >= 20) as u32).collect();
        for fit in [GatherFit::Constant, GatherFit::Linear] {
            let run = |cost| reconstruct_with_edges(&st, &filters, 8.0, Some(&regions), Some(&sv), None, fit, cost, Across::Off);
            let ((a, la), (b, lb)) = (run(LevelCost::Pixel), run(LevelCost::Rare));
            assert_eq!(la, lb, "{fit:?}: levels");
            assert!(a.iter().zip(&b).all(|(p, q)| p.0 == q.0 && p.1.to_bits() == q.1.to_bits()), "{fit:?}: gathered values");
            assert!(la.iter().any(|&l| l > 0.0), "{fit:?}: the check narrows nowhere");
        }
    }

    /// A vertical edge at `edge` (in column 16) between 0.2 (left) and 1.0 (right), ± `noise`, 16 samples a pixel; the
    /// regions: columns < 16 and > 16, column 16 isolated (label `n + i`, or with `across` `2n + i`). Per seed the
    /// reconstruction, and the pixel integral of column 16.
    fn isolated_column(seed: u64, edge: f32, noise: f32, across: bool) -> (SampleStore, Vec<(Color, f64)>, Vec<u32>, f64) {
        let (w, h) = (32u32, 48u32);
        let n = (w * h) as usize;
        let st = noisy_store(w, h, 16, seed, noise, |x, _| if x < edge { 0.2 } else { 1.0 });
        let labels: Vec<u32> = (0..n)
            .map(|i| match (i as u32 % w).cmp(&16) {
                std::cmp::Ordering::Less => 0,
                std::cmp::Ordering::Greater => 1,
                std::cmp::Ordering::Equal => (if across { 2 * n } else { n } + i) as u32,
            })
            .collect();
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 4.0);
        let f = GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0);
        let var = variances(&st);
        let out = reconstruct_with_variance(&st, &vec![f; n], 8.0, Some(&labels), Some(&var), DEFAULT_FIT);
        let c = (edge - 16.0) as f64;
        (st, out, labels, 0.2 * c + 1.0 * (1.0 - c))
    }

    #[test]
    fn an_isolated_pixel_gathered_across_regions_beats_its_own_mean_and_its_neighbours_do_not_change() {
        // Column 16 holds the edge (σ = 2 px filters that do not know it). Its own mean is unbiased with the variance of
        // the mixture (16 samples: (c(1−c)·0.64 + 0.09)/16). Gathered across regions, the consistency check keeps a
        // level whose bias (the kernel's mix of the two sides against the pixel's coverage) is below what it removes.
        for (edge, max_ratio) in [(16.5f32, 0.5), (16.25, 1.0), (16.1, 1.25)] {
            let (mut new, mut old, mut k) = (0.0f64, 0.0f64, 0.0f64);
            for seed in 1..=8u64 {
                let (st, a, labels, truth) = isolated_column(seed, edge, 0.3, true);
                let (_, b, _, _) = isolated_column(seed, edge, 0.3, false);
                for i in 0..labels.len() {
                    if i as u32 % st.width == 16 {
                        let own = st.sum[i][0] / (st.offsets[i + 1] - st.offsets[i]) as f64;
                        // The old reconstruction of an isolated pixel is its own mean.
                        assert!((b[i].0.r as f64 - own).abs() < 1e-6, "pixel {i}: {} vs own {own}", b[i].0.r);
                        new += (a[i].0.r as f64 - truth).powi(2);
                        old += (own - truth).powi(2);
                        k += 1.0;
                    } else {
                        // The other pixels never gather an isolated one: bit-identical.
                        assert_eq!(a[i], b[i], "pixel {i} changed");
                    }
                }
            }
            let (new, old) = (new / k, old / k);
            println!("edge at {edge}: column 16's MSE across regions {new:.3e}, own mean {old:.3e} ({:.2}x)", new / old);
            // Measured 0.25×, 0.72×, 1.08× (edge at a tenth of the pixel: the kernel's mix of the sides is mostly refused, the
            // own mean kept). 384 estimates: each MSE has a relative sd of about √(2/384) ≈ 7 %; the margins are 2.5–3.5 sd.
            assert!(new < max_ratio * old, "edge at {edge}: {new:.3e} vs own mean {old:.3e}");
        }
        // Constant radiance is reconstructed exactly across regions.
        let (_, a, _, _) = isolated_column(1, 40.0, 0.0, true);
        assert!(a.iter().all(|(c, _)| (c.r - 0.2).abs() < 1e-6), "a constant image is not reconstructed exactly");
    }

    /// Pixel `i`'s effective weights under `f` (`Σ_q ℓ_q m_q` is its gathered value: [`Fitted::weight`]) over `st`.
    fn effective_weights(st: &SampleStore, sv: &[f64], f: &GaussianFilter, i: usize, fit: GatherFit) -> Vec<(usize, f64)> {
        let w = st.width as usize;
        let c = [(i % w) as f64 + 0.5, (i / w) as f64 + 0.5];
        let r = f.radius(FILTER_REACH).min(8.0).max(0.5);
        let mut taps = Vec::new();
        let g = gather(st, c, r, i, None, Some(sv), &Kernel::of(f), Pairs::All, fit, &mut |q, wq| taps.push((q, wq))).expect("samples in reach");
        taps.into_iter().map(|(q, wq)| (q, wq * (g.u[0] + g.u[1] * (st.mean_pos[q][0] - c[0]) + g.u[2] * (st.mean_pos[q][1] - c[1])))).collect()
    }

    #[test]
    fn the_step_variances_are_the_measured_ones() {
        // Exact variances (Σ ℓ² v over the effective weights ℓ, every pixel mean of variance 1) of a gather at level 0 and
        // of its step to level 1, isotropic (STEP_VARIANCE) and across n only (ACROSS_STEP_VARIANCE), for σ 2–4 px, n at
        // 0° and 30°, both fits, at the centre of a 40×40 image. The constants are the continuous limits; the pixel grid
        // and the reach's cut at 8 px (σ ≥ 3 px) lower both alike (constant fit: isotropic 0.422 / 0.444 / 0.408, across
        // 0.212 / 0.229 / 0.207 at σ 2 / 3 / 4 px): the across step's ratio to the isotropic one within 10 % of the
        // constants' (measured 0.50–0.52 against 0.522), each within 15 % of its constant.
        let (w, h) = (40u32, 40u32);
        let st = store_of(w, h, |_, _| 16, |_, _| 0.5);
        let sv: Vec<f64> = vec![16.0; (w * h) as usize];
        let i = (20 * w + 20) as usize;
        let var_of = |a: &[(usize, f64)], b: &[(usize, f64)]| {
            let mut m = std::collections::HashMap::new();
            for &(q, l) in a {
                *m.entry(q).or_insert(0.0) += l;
            }
            for &(q, l) in b {
                *m.entry(q).or_insert(0.0) -= l;
            }
            m.values().map(|d| d * d).sum::<f64>()
        };
        for fit in [GatherFit::Constant, GatherFit::Linear] {
            for sd in [2.0f64, 3.0, 4.0] {
                for deg in [0.0f64, 30.0] {
                    let n = [deg.to_radians().cos(), deg.to_radians().sin()];
                    let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * sd * sd);
                    let f0 = GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0);
                    let l0 = effective_weights(&st, &sv, &f0, i, fit);
                    let ratio = |f1: &GaussianFilter| {
                        let l1 = effective_weights(&st, &sv, f1, i, fit);
                        var_of(&l0, &l1) / var_of(&l1, &[])
                    };
                    let (iso, across) = (ratio(&narrowed(&f0, 1.0)), ratio(&lattice_filter(&f0, n, 1.0, 0.0)));
                    println!("{fit:?} σ {sd} px, n at {deg}°: isotropic {iso:.3} (model {STEP_VARIANCE}), across {across:.3} (model {ACROSS_STEP_VARIANCE})");
                    assert!(((across / iso) / (ACROSS_STEP_VARIANCE / STEP_VARIANCE) - 1.0).abs() < 0.1, "{fit:?} σ {sd}: across / isotropic {:.3}", across / iso);
                    assert!((iso / STEP_VARIANCE - 1.0).abs() < 0.15, "{fit:?} σ {sd}: isotropic step {iso:.3}");
                    assert!((across / ACROSS_STEP_VARIANCE - 1.0).abs() < 0.15, "{fit:?} σ {sd}: across step {across:.3}");
                }
            }
        }
    }

    /// Over `seeds` noisy renders of a vertical edge (0.2 to 0.8 at x = 32, a logistic of 0.3 px ≈ a 0.5 px blur) with
    /// σ 3 px level-0 filters, 16 samples a pixel of variance 0.16 (pixel means 0.01): the squared error of the
    /// reconstruction (red channel, against the pixel integral) within 3 px of the edge, with `across`.
    fn edge_error(across: Across, seeds: &[u64]) -> f64 {
        let (w, h) = (64u32, 40u32);
        let signal = |x: f32, _: f32| 0.2 + 0.6 / (1.0 + (-(x - 32.0) / 0.3).exp());
        let clean = store_of(w, h, |_, _| 16, signal);
        let k = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 3.0 * 3.0);
        let filters = vec![GaussianFilter::new(&[[k, 0.0], [0.0, k]], 100.0); (w * h) as usize];
        let mut err = 0.0;
        for &seed in seeds {
            let st = noisy_store(w, h, 16, seed, 0.4, signal);
            let sv = variances(&st);
            let gs = Gather { store: &st, filters: &filters, max_radius: 8.0, regions: None, sample_variance: Some(&sv), fit: DEFAULT_FIT, cost: LevelCost::Pixel, across, frame: None };
            let (out, _) = blended_levels(&gs, BLEND_WIDTH);
            for i in (0..out.len()).filter(|i| (29..35).contains(&(i % w as usize))) {
                err += (out[i].0.r as f64 - clean.sum[i][0] / 16.0).powi(2);
            }
        }
        err
    }

    #[test]
    fn on_an_edge_the_lattice_narrows_across_it_and_beats_the_isotropic_levels() {
        // narrow17's offline measure (bench/regions/test_across.py: 0.72–0.77, bound 0.85) in the renderer: the lattice's
        // error is below 0.85× the isotropic levels'; with n turned 90° (narrowing along the edge) it is not below 0.95×.
        // 4 seeds × 240 pixels.
        let seeds = [7, 8, 9, 10];
        let (iso, lattice, turned) = (edge_error(Across::Off, &seeds), edge_error(Across::Lattice, &seeds), edge_error(Across::Turned, &seeds));
        println!("edge: isotropic {iso:.4e}, lattice {lattice:.4e} ({:.3}×), turned {turned:.4e} ({:.3}×)", lattice / iso, turned / iso);
        assert!(lattice < 0.85 * iso, "lattice {lattice:.4e} against isotropic {iso:.4e}");
        assert!(turned > 0.95 * iso, "turned {turned:.4e} against isotropic {iso:.4e}");
    }
}
