//! Numerical spectrum measurement (test support): a light field is sampled on a regular grid in 1–5 of
//! the local dimensions, Fourier transformed (rustfft, one axis at a time), and the covariance of its
//! normalised amplitude spectrum `|L̂|` (the thesis's definition, eq. 4.4 with B.1's normalisation) is
//! computed in cycles per unit from the discrete frequencies `k/(n h)`. The test signals carry their own
//! smooth window (a Gaussian envelope), so the measured spectrum is the windowed signal's spectrum; the
//! grid checks below make sure neither the primal signal nor its spectrum is truncated.
use crate::frequency::linalg::Mat;
use rustfft::num_complex::Complex;
use rustfft::FftPlanner;

#[derive(Clone, Copy, Debug)]
pub struct Grid<const D: usize> {
    pub n: [usize; D],
    pub half: [f64; D],
}

impl<const D: usize> Grid<D> {
    pub fn new(n: [usize; D], half: [f64; D]) -> Grid<D> {
        Grid { n, half }
    }

    pub fn step(&self, i: usize) -> f64 {
        2.0 * self.half[i] / self.n[i] as f64
    }

    pub fn len(&self) -> usize {
        self.n.iter().product()
    }

    /// Multi-index of a flat index (last dimension fastest).
    pub fn index(&self, mut flat: usize) -> [usize; D] {
        let mut idx = [0usize; D];
        for i in (0..D).rev() {
            idx[i] = flat % self.n[i];
            flat /= self.n[i];
        }
        idx
    }

    pub fn point(&self, flat: usize) -> [f64; D] {
        let idx = self.index(flat);
        let mut p = [0.0; D];
        for i in 0..D {
            p[i] = (idx[i] as f64 - (self.n[i] / 2) as f64) * self.step(i);
        }
        p
    }

    pub fn sample(&self, f: impl Fn(&[f64; D]) -> f64) -> Vec<f64> {
        (0..self.len()).map(|k| f(&self.point(k))).collect()
    }

    /// Frequency (cycles per unit) of FFT bin `k` along axis `i`.
    pub fn freq(&self, i: usize, k: usize) -> f64 {
        let n = self.n[i];
        let kk = if k < n / 2 { k as f64 } else { k as f64 - n as f64 };
        kk / (n as f64 * self.step(i))
    }
}

/// `|FFT|` of real samples, same layout (bins in FFT order).
pub fn amplitude<const D: usize>(grid: &Grid<D>, data: &[f64]) -> Vec<f64> {
    let mut buf: Vec<Complex<f64>> = data.iter().map(|&v| Complex::new(v, 0.0)).collect();
    let mut planner = FftPlanner::<f64>::new();
    let mut stride = 1usize;
    for axis in (0..D).rev() {
        let n = grid.n[axis];
        let fft = planner.plan_fft_forward(n);
        let mut line = vec![Complex::new(0.0, 0.0); n];
        let outer = grid.len() / (n * stride);
        for o in 0..outer {
            for s in 0..stride {
                let base = o * n * stride + s;
                for k in 0..n {
                    line[k] = buf[base + k * stride];
                }
                fft.process(&mut line);
                for k in 0..n {
                    buf[base + k * stride] = line[k];
                }
            }
        }
        stride *= n;
    }
    buf.iter().map(|c| c.norm()).collect()
}

/// Covariance of the normalised spectrum `w(Ω)` (`power = false`: `w = |L̂|`, the thesis's definition;
/// `power = true`: `w = |L̂|²`). Panics (test support) if the primal signal does not decay at the grid
/// border or the spectrum is not resolved (energy in the outer eighth of the band), since the
/// measurement would then be meaningless.
pub fn measure_with<const D: usize>(grid: &Grid<D>, data: &[f64], power: bool) -> Mat<D> {
    measure_opts(grid, data, power, [true; D])
}

/// [`measure_with`] where the border check is skipped on axes with `check_border[i] == false` (a signal
/// exactly constant along an axis is periodic there and needs no decay).
pub fn measure_opts<const D: usize>(grid: &Grid<D>, data: &[f64], power: bool, check_border: [bool; D]) -> Mat<D> {
    let peak = data.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for (k, v) in data.iter().enumerate() {
        let idx = grid.index(k);
        if (0..D).any(|i| check_border[i] && idx[i] == 0) {
            assert!(v.abs() <= 2e-3 * peak, "primal signal truncated at the grid border ({} of peak)", v.abs() / peak);
        }
    }
    let amp = amplitude(grid, data);
    let mut m = [[0.0; D]; D];
    let mut total = 0.0;
    let mut outer = 0.0;
    for (k, &a) in amp.iter().enumerate() {
        let w = if power { a * a } else { a };
        let idx = grid.index(k);
        let mut f = [0.0; D];
        let mut border = false;
        for i in 0..D {
            f[i] = grid.freq(i, idx[i]);
            let nyq = 0.5 / grid.step(i);
            if f[i].abs() > 0.875 * nyq {
                border = true;
            }
        }
        total += w;
        if border {
            outer += w;
        }
        for i in 0..D {
            for j in 0..D {
                m[i][j] += f[i] * f[j] * w;
            }
        }
    }
    assert!(outer <= 2e-3 * total, "spectrum not resolved by the grid ({} of the energy near Nyquist)", outer / total);
    for row in m.iter_mut() {
        for v in row.iter_mut() {
            *v /= total;
        }
    }
    m
}

pub fn measure<const D: usize>(grid: &Grid<D>, data: &[f64]) -> Mat<D> {
    measure_with(grid, data, false)
}

/// Relative error of a prediction in whitened coordinates: `‖D(Σ_m − Σ_p)D‖_F / ‖D Σ_p D‖_F` with
/// `D = diag(1/sqrt(max(Σ_p,ii, floor_i)))`, `floor_i` the squared frequency step of the grid (so a
/// Dirac dimension is compared at the grid's resolution). Unlike the plain relative Frobenius error it is
/// not dominated by the dimension with the largest units.
pub fn whitened_error<const D: usize>(grid: &Grid<D>, measured: &Mat<D>, predicted: &Mat<D>) -> f64 {
    let mut d = [0.0; D];
    for i in 0..D {
        let df = 1.0 / (grid.n[i] as f64 * grid.step(i));
        d[i] = 1.0 / predicted[i][i].max(df * df).sqrt();
    }
    let mut num = 0.0;
    let mut den = 0.0;
    for i in 0..D {
        for j in 0..D {
            let e = d[i] * d[j] * (measured[i][j] - predicted[i][j]);
            let p = d[i] * d[j] * predicted[i][j];
            num += e * e;
            den += p * p;
        }
    }
    (num / den).sqrt()
}

/// Plain relative Frobenius error `‖Σ_m − Σ_p‖_F / ‖Σ_p‖_F`.
pub fn relative_frobenius<const D: usize>(measured: &Mat<D>, predicted: &Mat<D>) -> f64 {
    let mut num = 0.0;
    let mut den = 0.0;
    for i in 0..D {
        for j in 0..D {
            num += (measured[i][j] - predicted[i][j]).powi(2);
            den += predicted[i][j].powi(2);
        }
    }
    (num / den).sqrt()
}

/// Embeds a `D×D` measured covariance on the 5D axes `dims` (zero elsewhere: the light field is constant
/// along the other axes, a Dirac spectrum there).
pub fn embed<const D: usize>(m: &Mat<D>, dims: [usize; D]) -> crate::frequency::linalg::Mat5 {
    let mut out = [[0.0; 5]; 5];
    for a in 0..D {
        for b in 0..D {
            out[dims[a]][dims[b]] = m[a][b];
        }
    }
    out
}

pub fn extract<const D: usize>(m: &crate::frequency::linalg::Mat5, dims: [usize; D]) -> Mat<D> {
    let mut out = [[0.0; D]; D];
    for a in 0..D {
        for b in 0..D {
            out[a][b] = m[dims[a]][dims[b]];
        }
    }
    out
}

/// Anisotropic correlated Gaussian `exp(−½ pᵀ C⁻¹ p)` given `C⁻¹`.
pub fn gaussian<const D: usize>(cinv: &Mat<D>, p: &[f64; D]) -> f64 {
    let mut q = 0.0;
    for i in 0..D {
        for j in 0..D {
            q += p[i] * cinv[i][j] * p[j];
        }
    }
    (-0.5 * q).exp()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn measured_gaussian_matches_closed_form() {
        // Oracle: a primal Gaussian of covariance C has |L̂| ∝ exp(−2π² Ωᵀ C Ω), covariance (4π²C)⁻¹.
        let c = [[0.04, 0.012], [0.012, 0.02]];
        let ci = crate::frequency::linalg::inverse(&c).unwrap();
        let g = Grid::new([64, 64], [1.2, 0.9]);
        let m = measure(&g, &g.sample(|p| gaussian(&ci, p)));
        let expect = crate::frequency::linalg::scale(&ci, 1.0 / (4.0 * PI * PI));
        assert!(relative_frobenius(&m, &expect) < 1e-3, "{m:?} vs {expect:?}");
        // |L̂|² halves the covariance of a Gaussian: the definition matters by a factor 2.
        let mp = measure_with(&g, &g.sample(|p| gaussian(&ci, p)), true);
        assert!(relative_frobenius(&mp, &crate::frequency::linalg::scale(&expect, 0.5)) < 1e-3);
    }

    #[test]
    #[should_panic(expected = "truncated")]
    fn truncated_signal_is_refused() {
        let g = Grid::new([32], [0.1]);
        measure(&g, &g.sample(|p| (-p[0] * p[0] / 0.02).exp()));
    }
}
