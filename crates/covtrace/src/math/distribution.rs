//! Piecewise-constant distributions over [0,1) (1D) and [0,1)^2 (2D), built from
//! non-negative cell values; used for emitter selection and environment map sampling.
use super::vector::{vec2, Vec2};

/// A discrete / piecewise-constant distribution over `n` equal cells of [0,1).
#[derive(Clone, Debug, Default)]
pub struct Distribution1D {
    /// Cell values (negative and non-finite inputs stored as 0).
    func: Vec<f32>,
    /// cdf[i] = sum of func[..i] / sum; n + 1 entries, cdf[n] = 1.
    cdf: Vec<f32>,
    sum: f64,
}

impl Distribution1D {
    /// Build from cell values. With no positive value the distribution is uniform.
    pub fn new(values: &[f32]) -> Distribution1D {
        let func: Vec<f32> = values.iter().map(|&v| if v.is_finite() && v > 0.0 { v } else { 0.0 }).collect();
        let n = func.len();
        let mut acc = vec![0.0f64; n + 1];
        for i in 0..n {
            acc[i + 1] = acc[i] + func[i] as f64;
        }
        let sum = acc[n];
        let cdf = if sum > 0.0 {
            acc.iter().map(|&c| (c / sum) as f32).collect()
        } else {
            (0..=n).map(|i| i as f32 / n.max(1) as f32).collect()
        };
        Distribution1D { func, cdf, sum }
    }

    pub fn len(&self) -> usize {
        self.func.len()
    }

    pub fn is_empty(&self) -> bool {
        self.func.is_empty()
    }

    /// Sum of the cell values (0 when the distribution fell back to uniform).
    pub fn sum(&self) -> f64 {
        self.sum
    }

    /// Probability of picking cell `i`.
    #[inline]
    pub fn pmf(&self, i: usize) -> f32 {
        if i >= self.func.len() {
            return 0.0;
        }
        if self.sum > 0.0 {
            (self.func[i] as f64 / self.sum) as f32
        } else {
            1.0 / self.func.len() as f32
        }
    }

    /// Pick a cell for u in [0,1): (index, pmf, u rescaled to [0,1) within the cell).
    #[inline]
    pub fn sample_discrete(&self, u: f32) -> (usize, f32, f32) {
        let n = self.func.len();
        // First i with cdf[i + 1] > u (the cdf is non-decreasing: std's branchless binary search),
        // skipping zero-probability cells.
        let lo = self.cdf[1..].partition_point(|&c| c <= u);
        let mut i = lo.min(n - 1);
        while i > 0 && self.cdf[i + 1] - self.cdf[i] <= 0.0 {
            i -= 1;
        }
        let (c0, c1) = (self.cdf[i], self.cdf[i + 1]);
        let w = c1 - c0;
        let r = if w > 0.0 { ((u - c0) / w).clamp(0.0, 1.0 - f32::EPSILON / 2.0) } else { 0.5 };
        (i, self.pmf(i), r)
    }

    /// Sample x in [0,1) with the piecewise-constant density: (x, density).
    #[inline]
    pub fn sample_continuous(&self, u: f32) -> (f32, f32) {
        let (i, p, r) = self.sample_discrete(u);
        let n = self.func.len() as f32;
        (((i as f32 + r) / n).min(1.0 - f32::EPSILON / 2.0), p * n)
    }

    /// Density of `sample_continuous` at x.
    #[inline]
    pub fn pdf_continuous(&self, x: f32) -> f32 {
        let n = self.func.len();
        if !(0.0..1.0).contains(&x) || n == 0 {
            return 0.0;
        }
        self.pmf(((x * n as f32) as usize).min(n - 1)) * n as f32
    }
}

/// Piecewise-constant distribution over a `width` x `height` grid of cells covering
/// [0,1)^2 (x along columns, y along rows): a marginal over rows, a conditional per row.
#[derive(Clone, Debug)]
pub struct Distribution2D {
    rows: Vec<Distribution1D>,
    marginal: Distribution1D,
    width: usize,
    height: usize,
}

impl Distribution2D {
    /// `values` in row-major order, `width * height` entries (width, height ≥ 1).
    pub fn new(values: &[f32], width: usize, height: usize) -> Distribution2D {
        assert!(width >= 1 && height >= 1 && values.len() == width * height, "Distribution2D: bad grid size");
        let rows: Vec<Distribution1D> = values.chunks_exact(width).map(Distribution1D::new).collect();
        let marginal = Distribution1D::new(&rows.iter().map(|r| r.sum() as f32).collect::<Vec<f32>>());
        Distribution2D { rows, marginal, width, height }
    }

    /// Sample a point of [0,1)^2: (point, density with respect to area on [0,1)^2).
    #[inline]
    pub fn sample(&self, u: Vec2) -> (Vec2, f32) {
        let (row, p_row, ry) = self.marginal.sample_discrete(u.y);
        let (x, p_x) = self.rows[row].sample_continuous(u.x);
        let y = ((row as f32 + ry) / self.height as f32).min(1.0 - f32::EPSILON / 2.0);
        (vec2(x, y), p_row * self.height as f32 * p_x)
    }

    /// Density of `sample` at p.
    #[inline]
    pub fn pdf(&self, p: Vec2) -> f32 {
        if !(0.0..1.0).contains(&p.x) || !(0.0..1.0).contains(&p.y) {
            return 0.0;
        }
        let row = ((p.y * self.height as f32) as usize).min(self.height - 1);
        self.marginal.pmf(row) * self.height as f32 * self.rows[row].pdf_continuous(p.x)
    }

    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pmf_follows_values_and_sums_to_one() {
        let d = Distribution1D::new(&[1.0, 0.0, 3.0, f32::NAN, -2.0]);
        let total: f32 = (0..d.len()).map(|i| d.pmf(i)).sum();
        assert!((total - 1.0).abs() < 1e-6);
        assert_eq!(d.pmf(0), 0.25);
        assert_eq!(d.pmf(2), 0.75);
        assert_eq!(d.pmf(1), 0.0);
        assert_eq!(d.pmf(3), 0.0);
        // Zero-probability cells are never returned, even at the cdf plateaus.
        for k in 0..=1000 {
            let u = (k as f32 / 1000.0).min(1.0 - f32::EPSILON);
            let (i, p, r) = d.sample_discrete(u);
            assert!(i == 0 || i == 2, "u={} gave cell {}", u, i);
            assert!(p > 0.0 && (0.0..1.0).contains(&r));
        }
        assert_eq!(d.sample_discrete(0.2).0, 0);
        assert_eq!(d.sample_discrete(0.3).0, 2);
    }

    /// The binary search picks the cell a linear scan does (first i with cdf[i + 1] > u, then back
    /// over zero cells), at every cdf boundary and beside it, with zero cells at both ends and inside.
    #[test]
    fn sample_discrete_equals_a_linear_scan() {
        let mut rng = 0x2545f4914f6cdd1du64;
        for n in 1..40usize {
            let values: Vec<f32> = (0..n)
                .map(|_| {
                    rng = crate::samplers::hash::mix64(rng);
                    if rng % 3 == 0 { 0.0 } else { (rng >> 40) as f32 }
                })
                .collect();
            let d = Distribution1D::new(&values);
            let mut us: Vec<f32> = d.cdf.iter().flat_map(|&c| [c, c.next_down(), c.next_up()]).collect();
            us.extend((0..200).map(|k| k as f32 / 200.0));
            for u in us.into_iter().filter(|u| (0.0..1.0).contains(u)) {
                let mut i = (0..n).find(|&i| d.cdf[i + 1] > u).unwrap_or(n).min(n - 1);
                while i > 0 && d.cdf[i + 1] - d.cdf[i] <= 0.0 {
                    i -= 1;
                }
                assert_eq!(d.sample_discrete(u).0, i, "n {n} u {u} cdf {:?}", d.cdf);
            }
        }
    }

    #[test]
    fn all_zero_falls_back_to_uniform() {
        let d = Distribution1D::new(&[0.0, 0.0, 0.0, 0.0]);
        assert_eq!(d.pmf(3), 0.25);
        assert_eq!(d.sample_discrete(0.6).0, 2);
    }

    #[test]
    fn continuous_sample_lands_in_cell_and_density_matches_pdf() {
        let d = Distribution1D::new(&[2.0, 1.0, 0.0, 1.0]);
        for k in 0..1000 {
            let u = (k as f32 + 0.5) / 1000.0;
            let (x, pdf) = d.sample_continuous(u);
            assert!((0.0..1.0).contains(&x));
            assert!((pdf - d.pdf_continuous(x)).abs() < 1e-5, "u {} x {} pdf {} vs {}", u, x, pdf, d.pdf_continuous(x));
            assert!(!(0.5..0.75).contains(&x), "empty cell sampled");
        }
        // Density values by hand: 2/4 * 4 = 2, 1/4*4 = 1.
        assert_eq!(d.pdf_continuous(0.1), 2.0);
        assert_eq!(d.pdf_continuous(0.9), 1.0);
    }

    /// Pearson chi-squared test of 2D sampling against the cell probabilities given by the
    /// input values (not by the code under test): 6x5 grid, 200k samples from a fixed-seed
    /// hash stream; 29 degrees of freedom, critical value 58.3 at the 0.1% level.
    #[test]
    fn sample_2d_chi_squared() {
        let (w, h) = (6usize, 5usize);
        let vals: Vec<f32> = (0..w * h).map(|i| if i % 7 == 3 { 0.0 } else { 1.0 + ((i * 37) % 11) as f32 }).collect();
        let total: f64 = vals.iter().map(|&v| v as f64).sum();
        let d = Distribution2D::new(&vals, w, h);
        let n = 200_000usize;
        let mut counts = vec![0usize; w * h];
        let rnd = |k: u64| crate::samplers::hash::to_unit(crate::samplers::hash::mix64(k ^ 0x5eed) as u32);
        for k in 0..n as u64 {
            let u = vec2(rnd(2 * k), rnd(2 * k + 1));
            let (p, pdf) = d.sample(u);
            let (cx, cy) = ((p.x * w as f32) as usize, (p.y * h as f32) as usize);
            let i = cy * w + cx;
            counts[i] += 1;
            // Density: cell probability times the number of cells.
            let expect = vals[i] as f64 / total * (w * h) as f64;
            assert!((pdf as f64 - expect).abs() < 1e-4 * expect.max(1.0), "pdf {} vs {}", pdf, expect);
            assert!((d.pdf(p) - pdf).abs() < 1e-5 * pdf.max(1.0));
        }
        let mut chi2 = 0.0;
        for i in 0..w * h {
            let e = vals[i] as f64 / total * n as f64;
            if e == 0.0 {
                assert_eq!(counts[i], 0, "sampled a zero cell");
            } else {
                chi2 += (counts[i] as f64 - e).powi(2) / e;
            }
        }
        assert!(chi2 < 58.3, "chi2 = {}", chi2);
    }
}
