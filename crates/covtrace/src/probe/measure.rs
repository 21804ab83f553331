//! Measurement of the covariance of a sampled light field's amplitude spectrum (thesis eq. 4.4 with
//! B.1's normalisation): the samples on a regular grid in 1–5 of the local dimensions are Fourier
//! transformed (rustfft, one axis at a time) and the second moments of the normalised amplitude `|L̂|`
//! are taken in cycles per unit from the discrete frequencies `k/(n h)`. Shared by the operator tests
//! (`frequency/validation`) and the light-field probe.
use crate::frequency::linalg::{Mat, Mat5};
use rustfft::num_complex::Complex;
use rustfft::FftPlanner;

/// A regular grid of `n[i]` points over `[−half[i], half[i])` on each axis (point `k` at
/// `(k − n/2)·step`, so the centre `0` is a grid point).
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
        if n < 2 {
            return 0.0;
        }
        let kk = if k < n / 2 { k as f64 } else { k as f64 - n as f64 };
        kk / (n as f64 * self.step(i))
    }

    /// Nyquist frequency of axis `i` (cycles per unit).
    pub fn nyquist(&self, i: usize) -> f64 {
        0.5 / self.step(i)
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

/// Largest `|value|` on the lower grid border of the axes with `axes[i] == true`, relative to the peak:
/// how much of the primal signal is cut off by the grid.
pub fn border_fraction<const D: usize>(grid: &Grid<D>, data: &[f64], axes: [bool; D]) -> f64 {
    let peak = data.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let mut worst = 0.0f64;
    for (k, v) in data.iter().enumerate() {
        let idx = grid.index(k);
        if (0..D).any(|i| axes[i] && idx[i] == 0) {
            worst = worst.max(v.abs());
        }
    }
    if peak > 0.0 {
        worst / peak
    } else {
        0.0
    }
}

/// Second moments of a spectrum.
#[derive(Clone, Copy, Debug)]
pub struct SpectrumMoments<const D: usize> {
    /// Covariance of the normalised weight (cycles² per unit²).
    pub cov: Mat<D>,
    /// Total weight.
    pub total: f64,
    /// Fraction of the weight in bins beyond 7/8 of the Nyquist frequency on some axis: a spectrum not
    /// resolved by the grid has a large value.
    pub near_nyquist: f64,
}

/// Moments of `w(Ω) = |L̂|` (`power = false`, the thesis's definition) or `|L̂|²` (`power = true`) given the
/// amplitudes `amp` of [`amplitude`], after subtracting the constant `floor` from every bin's weight (a
/// flat noise pedestal; bins are not clamped, so a pure pedestal cancels exactly in expectation).
pub fn spectrum_moments<const D: usize>(grid: &Grid<D>, amp: &[f64], power: bool, floor: f64) -> SpectrumMoments<D> {
    let mut m = [[0.0; D]; D];
    let mut total = 0.0;
    let mut outer = 0.0;
    let mut f = [0.0; D];
    for (k, &a) in amp.iter().enumerate() {
        let w = if power { a * a } else { a } - floor;
        let idx = grid.index(k);
        let mut border = false;
        for i in 0..D {
            f[i] = grid.freq(i, idx[i]);
            if grid.n[i] > 1 && f[i].abs() > 0.875 * grid.nyquist(i) {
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
    if total != 0.0 {
        for row in m.iter_mut() {
            for v in row.iter_mut() {
                *v /= total;
            }
        }
    }
    SpectrumMoments { cov: m, total, near_nyquist: if total != 0.0 { outer / total } else { 0.0 } }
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
pub fn embed<const D: usize>(m: &Mat<D>, dims: [usize; D]) -> Mat5 {
    let mut out = [[0.0; 5]; 5];
    for a in 0..D {
        for b in 0..D {
            out[dims[a]][dims[b]] = m[a][b];
        }
    }
    out
}

pub fn extract<const D: usize>(m: &Mat5, dims: [usize; D]) -> Mat<D> {
    let mut out = [[0.0; D]; D];
    for a in 0..D {
        for b in 0..D {
            out[a][b] = m[dims[a]][dims[b]];
        }
    }
    out
}

/// The probe's window: the Gaussian of standard deviation `half/WINDOW_SIGMAS` on each sampled axis, so
/// that it is below `e^{−WINDOW_SIGMAS²/2} ≈ 3.4e-4` at the grid border. At 3.5 (2e-3) the measured
/// covariance of the window itself came out 0.006 cycles² too large on every axis of a 16-point grid
/// (its border sample is not negligible, the DFT sees the jump of the periodised window) and the
/// deconvolved Gaussian of `window_removal_recovers_a_gaussian_light_field` was off by 2.2%. Its
/// spectrum reaches Nyquist at `πn/(2·4) ≈ 3.1` standard deviations for n = 8 points, 6.3 for 16.
pub const WINDOW_SIGMAS: f64 = 4.0;

/// Light-field spectrum measurement.
#[derive(Clone, Debug)]
pub struct Measurement {
    /// Covariance of the light field's amplitude spectrum, window removed (see [`measure_light_field`]).
    pub cov: Mat5,
    /// Covariance of the windowed light field's spectrum, noise floor removed, before the window is removed.
    pub windowed: Mat5,
    /// Covariance of the window's own spectrum on the same grid.
    pub window: Mat5,
    /// Mean amplitude of the windowed noise estimate's spectrum (0 without a noise estimate).
    pub noise_floor: f64,
    /// Amplitude spectrum of the windowed noise estimate (FFT bin order; empty without one), subtracted
    /// bin by bin from `amplitude`.
    pub noise_amplitude: Vec<f64>,
    /// Standard deviation of each entry of `cov` caused by the noise ([`noise_sigma`]; 0 without a noise
    /// estimate): a measurement is trustworthy where it is small against `cov`.
    pub noise_sigma: Mat5,
    /// Fraction of the spectrum's weight beyond 7/8 of Nyquist (a large value: not resolved by the grid).
    pub near_nyquist: f64,
    /// Axes along which the sampled light field is constant (their rows and columns are exactly 0).
    pub constant_axes: [bool; 5],
    /// Amplitude spectrum of the windowed light field (FFT bin order), noise not removed.
    pub amplitude: Vec<f64>,
}

fn window<const D: usize>(grid: &Grid<D>, p: &[f64; D]) -> f64 {
    let mut q = 0.0;
    for i in 0..D {
        if grid.n[i] > 1 {
            let s = grid.half[i] / WINDOW_SIGMAS;
            q += (p[i] / s).powi(2);
        }
    }
    (-0.5 * q).exp()
}

/// Standard deviation of the covariance entries caused by the noise whose windowed amplitude spectrum is
/// `noise_amp`, for a spectrum of total weight `total`: each bin's weight `|S + N| − |N'|` fluctuates by
/// about `0.74 |N̄|` (two independent Rayleigh amplitudes of mean `|N̄|`: variance `2(4/π − 1)|N̄|²`), and
/// entry `ij` sums them with weights `f_i f_j / total`.
pub fn noise_sigma(grid: &Grid<5>, noise_amp: &[f64], total: f64) -> Mat5 {
    let mut var = [[0.0; 5]; 5];
    if noise_amp.is_empty() || total == 0.0 {
        return var;
    }
    let k2 = 2.0 * (4.0 / std::f64::consts::PI - 1.0);
    for (k, &n) in noise_amp.iter().enumerate() {
        let idx = grid.index(k);
        let f: [f64; 5] = std::array::from_fn(|i| grid.freq(i, idx[i]));
        for i in 0..5 {
            for j in 0..5 {
                var[i][j] += k2 * (f[i] * f[j] * n).powi(2);
            }
        }
    }
    var.map(|row| row.map(|v| v.sqrt() / total.abs()))
}

/// Is `data` constant along `axis` (to a relative 1e-9 of its peak)?
fn constant_along(grid: &Grid<5>, data: &[f64], axis: usize) -> bool {
    if grid.n[axis] < 2 {
        return true;
    }
    let peak = data.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let stride: usize = grid.n[axis + 1..].iter().product();
    (0..data.len()).all(|k| {
        let i = grid.index(k)[axis];
        let base = k - i * stride;
        (data[k] - data[base]).abs() <= 1e-9 * peak
    })
}

/// Measures the covariance of the amplitude spectrum of a noiseless `data` sampled on `grid`
/// ([`measure_light_field_with_noise`] without a noise estimate).
pub fn measure_light_field(grid: &Grid<5>, data: &[f64]) -> Measurement {
    measure_light_field_with_noise(grid, data, None)
}

/// Measures the covariance of the amplitude spectrum of `data` sampled on `grid`:
/// 1. the samples are multiplied by the Gaussian window (standard deviation `half/WINDOW_SIGMAS` per
///    sampled axis);
/// 2. the amplitude spectrum is computed; if `noise` is given (an independent realisation of the error of
///    `data`, e.g. `(a − b)/2` for `data = (a + b)/2` of two independently seeded estimates), the amplitude
///    spectrum of the windowed noise is subtracted bin by bin (unclamped: in bins where the error
///    dominates the difference is 0 in expectation whatever the error's spectrum, white or the
///    stair-case of common random numbers);
/// 3. the window's own spectrum covariance, measured on the same grid, is subtracted (deconvolution of
///    the window, exact for Gaussian spectra: a product in the primal adds the covariances);
/// 4. axes along which the samples are constant have their rows and columns set to exactly 0.
pub fn measure_light_field_with_noise(grid: &Grid<5>, data: &[f64], noise: Option<&[f64]>) -> Measurement {
    let w: Vec<f64> = (0..grid.len()).map(|k| window(grid, &grid.point(k))).collect();
    let windowed: Vec<f64> = data.iter().zip(&w).map(|(d, w)| d * w).collect();
    let mut amp = amplitude(grid, &windowed);
    let noise_amp = match noise {
        Some(n) if n.iter().any(|&v| v != 0.0) => {
            let wn: Vec<f64> = n.iter().zip(&w).map(|(d, w)| d * w).collect();
            amplitude(grid, &wn)
        }
        _ => Vec::new(),
    };
    let noise_floor = if noise_amp.is_empty() { 0.0 } else { noise_amp.iter().sum::<f64>() / noise_amp.len() as f64 };
    // Amplitude, not power, is subtracted: it biases a signal bin by −|N̄| and under-reads bins below the
    // noise (Rice), whereas the signed root of a power difference fluctuates more (measured: 2x the error
    // in `independent_noise_estimate_removes_white_noise`).
    let signal: Vec<f64> =
        if noise_amp.is_empty() { amp.clone() } else { amp.iter().zip(&noise_amp).map(|(a, n)| a - n).collect() };
    let m = spectrum_moments(grid, &signal, false, 0.0);
    let wm = spectrum_moments(grid, &amplitude(grid, &w), false, 0.0);
    let noise_sigma = noise_sigma(grid, &noise_amp, m.total);
    let mut cov = [[0.0; 5]; 5];
    let constant_axes: [bool; 5] = std::array::from_fn(|i| constant_along(grid, data, i));
    for i in 0..5 {
        for j in 0..5 {
            if !constant_axes[i] && !constant_axes[j] {
                cov[i][j] = m.cov[i][j] - wm.cov[i][j];
            }
        }
    }
    amp.shrink_to_fit();
    Measurement {
        cov,
        windowed: m.cov,
        window: wm.cov,
        noise_floor,
        noise_amplitude: noise_amp,
        noise_sigma,
        near_nyquist: m.near_nyquist,
        constant_axes,
        amplitude: amp,
    }
}

/// [`Measurement::cov`] restricted to the bins of integer frequency `|k| < band` on every sampled axis of
/// `grid` (`f = k/(2·half)`), noise estimate and window removed as in [`measure_light_field_with_noise`].
/// Over a fixed extent the bins of a finer grid are the same frequencies, so a fixed band compares grids on
/// the same part of the spectrum: it converges with the grid where the full band does not (a field with
/// kinks, whose amplitude spectrum decays like a power law, gains second moment with every extra bin; see
/// docs/probe.md, soft shadow). The window's spectrum lies within about 6 bins of 0 (`WINDOW_SIGMAS` 4:
/// standard deviation 1.3 bins), so removing its whole covariance is right for `band ≥ 8`.
pub fn band_limited(grid: &Grid<5>, m: &Measurement, band: usize) -> Mat5 {
    let signal: Vec<f64> = m
        .amplitude
        .iter()
        .enumerate()
        .map(|(k, &a)| {
            let idx = grid.index(k);
            let inside = (0..5).all(|i| {
                let n = grid.n[i];
                n == 1 || idx[i].min(n - idx[i]) < band
            });
            match (inside, m.noise_amplitude.get(k)) {
                (false, _) => 0.0,
                (true, Some(nz)) => a - nz,
                (true, None) => a,
            }
        })
        .collect();
    let b = spectrum_moments(grid, &signal, false, 0.0);
    let mut out = [[0.0; 5]; 5];
    for i in 0..5 {
        for j in 0..5 {
            if !m.constant_axes[i] && !m.constant_axes[j] {
                out[i][j] = b.cov[i][j] - m.window[i][j];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frequency::covariance::{T, U, V, X, Y};
    use crate::frequency::linalg;
    use std::f64::consts::PI;

    fn gaussian_field(grid: &Grid<5>, c: &Mat5) -> Vec<f64> {
        let ci = linalg::inverse(c).unwrap();
        grid.sample(|p| {
            let mut q = 0.0;
            for i in 0..5 {
                for j in 0..5 {
                    q += p[i] * ci[i][j] * p[j];
                }
            }
            (-0.5 * q).exp()
        })
    }

    #[test]
    fn window_removal_recovers_a_gaussian_light_field() {
        // Oracle: a primal Gaussian of covariance C has amplitude covariance (4π²C)⁻¹ (closed form); the
        // window's Gaussian multiplies it, so removing its covariance must give back (4π²C)⁻¹. Grid wide
        // enough that neither the field nor its spectrum is truncated (asserted below).
        let g = Grid::new([16; 5], [1.0; 5]);
        let mut c = linalg::diag([0.09, 0.2, 0.06, 0.2, 0.15]);
        c[X][U] = 0.04;
        c[U][X] = 0.04;
        c[X][T] = -0.03;
        c[T][X] = -0.03;
        let m = measure_light_field(&g, &gaussian_field(&g, &c));
        assert!(m.near_nyquist < 2e-3, "{}", m.near_nyquist);
        let expect = linalg::scale(&linalg::inverse(&c).unwrap(), 1.0 / (4.0 * PI * PI));
        let e = whitened_error(&g, &m.cov, &expect);
        assert!(e < 0.01, "{e}: {:?} vs {expect:?}", m.cov);
    }

    #[test]
    fn constant_axes_are_exactly_zero() {
        let g = Grid::new([8, 4, 8, 4, 8], [1.0; 5]);
        let data = g.sample(|p| (-(p[0] * p[0] + p[2] * p[2]) * 2.0).exp());
        let m = measure_light_field(&g, &data);
        assert_eq!(m.constant_axes, [false, true, false, true, true]);
        for i in [Y, V, T] {
            for j in 0..5 {
                assert_eq!(m.cov[i][j], 0.0);
                assert_eq!(m.cov[j][i], 0.0);
            }
        }
        assert!(m.cov[X][X] > 0.0 && m.cov[U][U] > 0.0, "{:?}", m.cov);
    }

    /// Deterministic Gaussian white noise (Box–Muller on an LCG stream).
    fn white_noise(n: usize, mut state: u64) -> Vec<f64> {
        let mut uniform = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n).map(|_| (-2.0 * uniform().ln()).sqrt() * (2.0 * PI * uniform()).cos()).collect()
    }

    #[test]
    fn independent_noise_estimate_removes_white_noise() {
        // A Gaussian light field plus white noise, estimated twice with independent noise: the mean with the
        // half-difference as noise estimate must give the noiseless measurement back, whereas ignoring the
        // noise must not. The residual is a bias linear in the noise (a signal bin loses |N̄|, bins below the
        // noise are under-read): measured 0.48 at a noise of 5% of the peak, 0.089 at 1%.
        const NOISE: f64 = 0.002;
        let g = Grid::new([16, 1, 16, 16, 16], [1.0; 5]);
        let mut c = linalg::diag([0.09, 1.0, 0.06, 0.2, 0.15]);
        c[X][U] = 0.04;
        c[U][X] = 0.04;
        let clean = gaussian_field(&g, &c);
        let exact = measure_light_field(&g, &clean);
        let (na, nb) = (white_noise(g.len(), 1), white_noise(g.len(), 2));
        let a: Vec<f64> = clean.iter().zip(&na).map(|(v, n)| v + NOISE * n).collect();
        let b: Vec<f64> = clean.iter().zip(&nb).map(|(v, n)| v + NOISE * n).collect();
        let mean: Vec<f64> = a.iter().zip(&b).map(|(a, b)| 0.5 * (a + b)).collect();
        let half_diff: Vec<f64> = a.iter().zip(&b).map(|(a, b)| 0.5 * (a - b)).collect();
        let m = measure_light_field_with_noise(&g, &mean, Some(&half_diff));
        let raw = measure_light_field(&g, &mean);
        let e = whitened_error(&g, &m.cov, &exact.cov);
        let e_raw = whitened_error(&g, &raw.cov, &exact.cov);
        let e_sigma = whitened_error(&g, &linalg::add(&exact.cov, &m.noise_sigma), &exact.cov);
        println!("with the noise estimate {e:.4} (noise σ {e_sigma:.4}), without {e_raw:.4}; floor {}", m.noise_floor);
        // At 0.2% the bias is ~2% (linear scaling of the measured values above); the noise-induced standard
        // deviation is printed; 3% leaves a margin of 1.5 over the bias for this fixed noise stream.
        assert!(e < 0.03, "{e}");
        assert!(e_raw > 0.15, "{e_raw}");
        // Deterministic data (a == b) give a zero noise estimate and exactly the noiseless measurement.
        let zero = vec![0.0; g.len()];
        let m0 = measure_light_field_with_noise(&g, &clean, Some(&zero));
        assert_eq!(m0.cov, exact.cov);
        assert_eq!(m0.noise_floor, 0.0);
    }

    /// A Gaussian field plus a cosine at 14 bins on a 32-point axis: the full measurement carries the
    /// cosine's weight at 14 bins, the band |k| < 8 gives the Gaussian's own band-limited measurement back
    /// (the cosine's windowed spectrum is 4.7 window standard deviations outside the band); a band covering
    /// the whole grid is the full measurement.
    #[test]
    fn band_limited_measurement_excludes_the_bins_outside_the_band() {
        let g = Grid::new([32, 1, 1, 1, 1], [1.0, 1.0, 1.0, 1.0, 1.0]);
        let gauss = g.sample(|p| (-0.5 * (p[0] / 0.5).powi(2)).exp());
        let f = 14.0 / (2.0 * g.half[0]);
        let both: Vec<f64> = gauss.iter().zip(g.sample(|p| (2.0 * PI * f * p[0]).cos())).map(|(a, b)| a + 0.5 * b).collect();
        let (mg, mb) = (measure_light_field(&g, &gauss), measure_light_field(&g, &both));
        assert!(mb.cov[X][X] > 3.0 * mg.cov[X][X], "{} vs {}", mb.cov[X][X], mg.cov[X][X]);
        // Against the Gaussian's own measurement within the same band (its full band also holds the flat
        // amplitude floor of the periodised window's border, 0.5% of Σ_xx here).
        let (bl, bg) = (band_limited(&g, &mb, 8), band_limited(&g, &mg, 8));
        assert!((bl[X][X] / bg[X][X] - 1.0).abs() < 1e-3, "{} vs {}", bl[X][X], bg[X][X]);
        assert!((bg[X][X] / mg.cov[X][X] - 1.0).abs() < 0.01, "{} vs {}", bg[X][X], mg.cov[X][X]);
        assert!((band_limited(&g, &mb, 17)[X][X] / mb.cov[X][X] - 1.0).abs() < 1e-12);
    }
}
