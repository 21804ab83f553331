//! Numerical spectrum measurement (test support) on top of the library's `probe::measure` (grid, FFT,
//! spectrum moments, error metrics), which the light-field probe uses too. The test signals carry their own
//! smooth window (a Gaussian envelope), so the measured spectrum is the windowed signal's spectrum; the
//! grid checks below make sure neither the primal signal nor its spectrum is truncated.
use crate::frequency::linalg::Mat;
pub use crate::probe::measure::{amplitude, embed, extract, relative_frobenius, whitened_error, Grid};
use crate::probe::measure::{border_fraction, spectrum_moments};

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
    let cut = border_fraction(grid, data, check_border);
    assert!(cut <= 2e-3, "primal signal truncated at the grid border ({} of peak)", cut);
    let m = spectrum_moments(grid, &amplitude(grid, data), power, 0.0);
    assert!(m.near_nyquist <= 2e-3, "spectrum not resolved by the grid ({} of the energy near Nyquist)", m.near_nyquist);
    m.cov
}

pub fn measure<const D: usize>(grid: &Grid<D>, data: &[f64]) -> Mat<D> {
    measure_with(grid, data, false)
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
