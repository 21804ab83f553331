//! Pictures of a probe's measured spectrum as in thesis figs. 4.9 and 4.10: for the axis pairs
//! (x,θ), (y,φ), (x,y), (θ,φ), (x,t), the log amplitude of the measured spectrum (marginal over the other
//! three axes, noise floor removed, zero frequency at the panel centre, first axis to the right, second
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
    let floor = r.measurement.noise_floor;
    for (p, &(a, b)) in PAIRS.iter().enumerate() {
        let x0 = p as u32 * (PANEL + GAP);
        let (na, nb) = (g.n[a], g.n[b]);
        let mut marg = vec![0.0f64; na * nb];
        for (k, &v) in amp.iter().enumerate() {
            let idx = g.index(k);
            let ia = (idx[a] + na / 2) % na;
            let ib = (idx[b] + nb / 2) % nb;
            marg[ia * nb + ib] += v - floor;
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
