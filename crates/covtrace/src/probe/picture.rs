//! Pictures of a probe's measured spectrum as in thesis figs. 4.9 and 4.10: for the axis pairs
//! (x,θ), (y,φ), (x,y), (θ,φ), (x,t), the log amplitude of the measured spectrum (marginal over the other
//! three axes, noise estimate removed, zero frequency at the panel centre, first axis to the right, second
//! up, panels spanning ±Nyquist) with the 2σ ellipse of the equivalent Gaussian of the measured
//! covariance (red) and of the predicted one (green) when there is one.
use super::ProbeResult;
use crate::error::Result;
use crate::film::Image;
use crate::frequency::covariance::{T, U, V, X, Y};
use crate::frequency::linalg::{Mat2, Mat5};
use crate::frequency::Ellipse;

pub const PAIRS: [(usize, usize); 5] = [(X, U), (Y, V), (X, Y), (U, V), (X, T)];
const PANEL: u32 = 160;
const GAP: u32 = 4;
/// Decades of amplitude shown (natural-log range 8 ≈ 3.5 decades).
const LOG_RANGE: f64 = 8.0;

fn block(m: &Mat5, a: usize, b: usize) -> Mat2 {
    [[m[a][a], m[a][b]], [m[b][a], m[b][b]]]
}

/// Renders the five panels side by side.
pub fn spectrum_picture(r: &ProbeResult) -> Image {
    let width = PAIRS.len() as u32 * (PANEL + GAP) - GAP;
    let mut img = Image::new(width, PANEL, vec!["R".into(), "G".into(), "B".into()]);
    let g = &r.grid;
    let amp = &r.measurement.amplitude;
    let noise = &r.measurement.noise_amplitude;
    for (p, &(a, b)) in PAIRS.iter().enumerate() {
        let x0 = p as u32 * (PANEL + GAP);
        let (na, nb) = (g.n[a], g.n[b]);
        let mut marg = vec![0.0f64; na * nb];
        for (k, &v) in amp.iter().enumerate() {
            let idx = g.index(k);
            let ia = (idx[a] + na / 2) % na;
            let ib = (idx[b] + nb / 2) % nb;
            marg[ia * nb + ib] += v - noise.get(k).copied().unwrap_or(0.0);
        }
        let peak = marg.iter().cloned().fold(f64::MIN, f64::max).max(1e-300);
        let top = peak.ln();
        for py in 0..PANEL {
            for px in 0..PANEL {
                let ia = (px as usize * na / PANEL as usize).min(na - 1);
                let ib = nb - 1 - (py as usize * nb / PANEL as usize).min(nb - 1);
                let v = marg[ia * nb + ib].max(peak * 1e-300);
                let t = ((v.ln() - (top - LOG_RANGE)) / LOG_RANGE).clamp(0.0, 1.0) as f32;
                let px_ = img.pixel_mut(x0 + px, py);
                px_[0] = t;
                px_[1] = t;
                px_[2] = t;
            }
        }
        // Frequency → panel pixel: bin centres at (k + n/2 + ½)·PANEL/n.
        let to_px = |f: f64, i: usize, n: usize| {
            let df = 1.0 / (n as f64 * g.step(i));
            (f / df + (n / 2) as f64 + 0.5) * PANEL as f64 / n as f64
        };
        let mut draw = |m: &Mat5, color: [f32; 3]| {
            let e = Ellipse::of(&block(m, a, b));
            for q in e.outline(2.0, 720) {
                let fx = to_px(q[0], a, na);
                let fy = PANEL as f64 - to_px(q[1], b, nb);
                if fx >= 0.0 && fy >= 0.0 && fx < PANEL as f64 && fy < PANEL as f64 {
                    let px_ = img.pixel_mut(x0 + fx as u32, fy as u32);
                    px_.copy_from_slice(&color);
                }
            }
        };
        draw(&r.measurement.cov, [1.0, 0.1, 0.1]);
        if let Some(pred) = &r.predicted {
            draw(pred, [0.1, 1.0, 0.1]);
        }
    }
    img
}

/// Writes [`spectrum_picture`] (any format of `film::image_io::write_image`, PNG intended).
pub fn write_spectrum_picture(path: &std::path::Path, r: &ProbeResult) -> Result<()> {
    crate::film::image_io::write_image(path, &spectrum_picture(r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frequency::linalg;
    use crate::probe::{measure_light_field, Grid, ProbeFrame};

    fn result(predicted: Option<Mat5>) -> ProbeResult {
        let grid = Grid::new([8, 8, 8, 8, 4], [1.0; 5]);
        let data = grid.sample(|p| (-(p[0] * p[0] + (p[0] + p[2]).powi(2) + p[1] * p[1] + p[3] * p[3]) * 3.0).exp());
        let frame = ProbeFrame {
            origin: [0.0; 3],
            x: [1.0, 0.0, 0.0],
            y: [0.0, 1.0, 0.0],
            z: [0.0, 0.0, 1.0],
            t0: 0.0,
            shutter: 0.0,
            hit_distance: 1.0,
            pixel_footprint: [0.25, 0.25],
            t_min: 0.0,
        };
        let measurement = measure_light_field(&grid, &data);
        ProbeResult { frame, grid, measurement, predicted, samples: grid.len() as u64, data }
    }

    fn count(img: &Image, f: impl Fn(&[f32]) -> bool) -> usize {
        (0..img.height).flat_map(|y| (0..img.width).map(move |x| (x, y))).filter(|&(x, y)| f(img.pixel(x, y))).count()
    }

    #[test]
    fn predicted_ellipse_is_drawn_in_green_only_when_set() {
        let green = |c: &[f32]| c[1] > 0.9 && c[0] < 0.2;
        let red = |c: &[f32]| c[0] > 0.9 && c[1] < 0.2;
        let none = spectrum_picture(&result(None));
        assert_eq!((none.width, none.height), (5 * (PANEL + GAP) - GAP, PANEL));
        assert_eq!(count(&none, green), 0);
        assert!(count(&none, red) > 100);
        let pred = linalg::scale(&linalg::diag([1.0, 1.0, 1.0, 1.0, 0.5]), 0.5);
        let with = spectrum_picture(&result(Some(pred)));
        // Five ellipses of 2σ in panels spanning ±2 cycles per unit: each is well inside its panel.
        assert!(count(&with, green) > 5 * 100, "{}", count(&with, green));
        // The (θ,φ) panel's ellipse is the circle of radius 2·√0.5 cycles = 56.6 pixels (40 per cycle) about
        // the zero-frequency bin's centre, (n/2 + ½)·PANEL/n = 90 to the right, 160 − 90 = 70 down.
        let x0 = 3 * (PANEL + GAP);
        let mut far = 0;
        for y in 0..PANEL {
            for x in 0..PANEL {
                if green(with.pixel(x0 + x, y)) {
                    let r = ((x as f64 + 0.5 - 90.0).powi(2) + (y as f64 + 0.5 - 70.0).powi(2)).sqrt();
                    if (r - 56.6).abs() > 2.0 {
                        far += 1;
                    }
                }
            }
        }
        assert_eq!(far, 0, "green pixels off the predicted circle");
    }
}
