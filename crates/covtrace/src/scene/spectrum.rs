//! Spectra written in scene files, reduced to linear sRGB the way Mitsuba 3's rgb variants do it.
//!
//! The rule of Mitsuba 3.9 (`Properties::get_texture` and `spectrum_list_to_srgb`, for a
//! non-spectral variant), checked value by value against Mitsuba 3.9.1's loaded parameters
//! (`mi.traverse`, see `bench/mitsuba/spectrum_oracle.py` and the tests below):
//! - "within an emitter" means the spectrum is a parameter of an `<emitter>` element itself
//!   (`radiance`, `intensity`, `irradiance` ...); a spectrum of a texture nested in an emitter
//!   is a reflectance like any other;
//! - a constant spectrum (`value="0.5"`) outside an emitter is a uniform value, unchanged (the
//!   XML reader stores it as a plain float, which `Node::color_opt` reads as grey); inside an
//!   emitter it is the RGB appearance of a uniform spectral emitter, v·M·(1,1,1) with M the
//!   XYZ → linear sRGB matrix (≈ v·(1.2048, 0.9483, 0.9089)), see [`uniform_emitter_rgb`];
//! - a `wavelength:value` list (inline or from an `.spd` file) is multiplied by
//!   [`CIE_Y_NORMALIZATION`], outside emitters also by the D65 illuminant ([`cie_d65`], itself
//!   normalised by [`CIE_D65_NORMALIZATION`]), integrated against the CIE 1931 2° matching
//!   functions with a 1000-point Riemann sum over 360–830 nm (points outside the list's
//!   first..last wavelength contribute nothing, the list is linearly interpolated, the tables are
//!   linearly interpolated at 5 nm), multiplied by 470/1000, and converted XYZ → linear sRGB
//!   (Rec. 709 primaries). So a flat reflectance list is (nearly) grey of its value, while a flat
//!   emitter list is equal-energy white (the same colour as a uniform emitter spectrum);
//! - clamping: inside an emitter and for the unbounded parameters `eta`, `k`, `int_ior`,
//!   `ext_ior` only negative components are clamped to 0; every other spectrum (reflectances) is
//!   clamped to [0, 1]. (Unbounded parameters still get the D65 weighting: it depends on the
//!   emitter only.)
//!
//! Older Mitsuba 3 releases converted lists without the D65 weighting (their
//! `spectrum_list_to_srgb` had no such argument) and kept uniform emitter spectra grey; the
//! matching-function table here is the one of Mitsuba 3.9 (identical to its `cie1931_xyz` at all
//! 95 nodes).
use crate::error::{Error, Result};
use std::path::Path;

pub const CIE_MIN: f64 = 360.0;
pub const CIE_MAX: f64 = 830.0;
pub const CIE_SAMPLES: usize = 95;

/// Mitsuba 3's scale that makes a unit spectrum over 360–830 nm integrate to luminance 1 with
/// its 1000-step quadrature (MI_CIE_Y_NORMALIZATION).
pub const CIE_Y_NORMALIZATION: f64 = 1.0 / 106.7502593994140625;

/// CIE 1931 2° standard observer x̄(λ), 360..=830 nm every 5 nm.
#[rustfmt::skip]
const CIE_X: [f32; CIE_SAMPLES] = [
    0.0001299, 0.0002321, 0.0004149, 0.0007416, 0.001368, 0.002236, 0.004243, 0.00765, 0.01431, 0.02319,
    0.04351, 0.07763, 0.13438, 0.21477, 0.2839, 0.3285, 0.34828, 0.34806, 0.3362, 0.3187,
    0.2908, 0.2511, 0.19536, 0.1421, 0.09564, 0.05795001, 0.03201, 0.0147, 0.0049, 0.0024,
    0.0093, 0.0291, 0.06327, 0.1096, 0.1655, 0.2257499, 0.2904, 0.3597, 0.4334499, 0.5120501,
    0.5945, 0.6784, 0.7621, 0.8425, 0.9163, 0.9786, 1.0263, 1.0567, 1.0622, 1.0456,
    1.0026, 0.9384, 0.8544499, 0.7514, 0.6424, 0.5419, 0.4479, 0.3608, 0.2835, 0.2187,
    0.1649, 0.1212, 0.0874, 0.0636, 0.04677, 0.0329, 0.0227, 0.01584, 0.01135916, 0.008110916,
    0.005790346, 0.004109457, 0.002899327, 0.00204919, 0.001439971, 0.0009999493, 0.0006900786, 0.0004760213,
    0.0003323011, 0.0002348261, 0.0001661505, 0.000117413, 0.00008307527, 0.00005870652, 0.00004150994,
    0.00002935326, 0.00002067383, 0.00001455977, 0.00001025398, 0.000007221456, 0.000005085868,
    0.000003581652, 0.000002522525, 0.000001776509, 0.000001251141,
];

/// CIE 1931 2° standard observer ȳ(λ), 360..=830 nm every 5 nm.
#[rustfmt::skip]
const CIE_Y: [f32; CIE_SAMPLES] = [
    0.000003917, 0.000006965, 0.00001239, 0.00002202, 0.000039, 0.000064, 0.00012, 0.000217, 0.000396, 0.00064,
    0.00121, 0.00218, 0.004, 0.0073, 0.0116, 0.01684, 0.023, 0.0298, 0.038, 0.048,
    0.06, 0.0739, 0.09098, 0.1126, 0.13902, 0.1693, 0.20802, 0.2586, 0.323, 0.4073,
    0.503, 0.6082, 0.71, 0.7932, 0.862, 0.9148501, 0.954, 0.9803, 0.9949501, 1.0,
    0.995, 0.9786, 0.952, 0.9154, 0.87, 0.8163, 0.757, 0.6949, 0.631, 0.5668,
    0.503, 0.4412, 0.381, 0.321, 0.265, 0.217, 0.175, 0.1382, 0.107, 0.0816,
    0.061, 0.04458, 0.032, 0.0232, 0.017, 0.01192, 0.00821, 0.005723, 0.004102, 0.002929,
    0.002091, 0.001484, 0.001047, 0.00074, 0.00052, 0.0003611, 0.0002492, 0.0001719, 0.00012, 0.0000848,
    0.00006, 0.0000424, 0.00003, 0.0000212, 0.00001499, 0.0000106, 0.0000074657, 0.0000052578, 0.0000037029,
    0.0000026078, 0.0000018366, 0.0000012934, 0.00000091093, 0.00000064153, 0.00000045181,
];

/// CIE 1931 2° standard observer z̄(λ), 360..=830 nm every 5 nm (zero from 650 nm on).
#[rustfmt::skip]
const CIE_Z: [f32; CIE_SAMPLES] = [
    0.0006061, 0.001086, 0.001946, 0.003486, 0.006450001, 0.01054999, 0.02005001, 0.03621, 0.06785001, 0.1102,
    0.2074, 0.3713, 0.6456, 1.0390501, 1.3856, 1.62296, 1.74706, 1.7826, 1.77211, 1.7441,
    1.6692, 1.5281, 1.28764, 1.0419, 0.8129501, 0.6162, 0.46518, 0.3533, 0.272, 0.2123,
    0.1582, 0.1117, 0.07824999, 0.05725001, 0.04216, 0.02984, 0.0203, 0.0134, 0.008749999, 0.005749999,
    0.0039, 0.002749999, 0.0021, 0.0018, 0.001650001, 0.0014, 0.0011, 0.001, 0.0008, 0.0006,
    0.00034, 0.00024, 0.00019, 0.0001, 0.00004999999, 0.00003, 0.00002, 0.00001, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0, 0.0,
];

/// CIE standard illuminant D65, relative spectral power (100 at 560 nm), 360..=830 nm every
/// 5 nm: the published CIE table (CIE 15:2004, table T.1).
#[rustfmt::skip]
const CIE_D65: [f32; CIE_SAMPLES] = [
    46.6383, 49.3637, 52.0891, 51.0323, 49.9755, 52.3118, 54.6482, 68.7015, 82.7549, 87.1204,
    91.486, 92.4589, 93.4318, 90.057, 86.6823, 95.7736, 104.865, 110.936, 117.008, 117.41,
    117.812, 116.336, 114.861, 115.392, 115.923, 112.367, 108.811, 109.082, 109.354, 108.578,
    107.802, 106.296, 104.79, 106.239, 107.689, 106.047, 104.405, 104.225, 104.046, 102.023,
    100.0, 98.1671, 96.3342, 96.0611, 95.788, 92.2368, 88.6856, 89.3459, 90.0062, 89.8026,
    89.5991, 88.6489, 87.6987, 85.4936, 83.2886, 83.4939, 83.6992, 81.863, 80.0268, 80.1207,
    80.2146, 81.2462, 82.2778, 80.281, 78.2842, 74.0027, 69.7213, 70.6652, 71.6091, 72.979,
    74.349, 67.9765, 61.604, 65.7448, 69.8856, 72.4863, 75.087, 69.3398, 63.5927, 55.0054,
    46.4182, 56.6118, 66.8054, 65.0941, 63.3828, 63.8434, 64.304, 61.8779, 59.4519, 55.7054,
    51.959, 54.6998, 57.4406, 58.8765, 60.3125,
];

/// Mitsuba 3's scale of D65 (MI_CIE_D65_NORMALIZATION); with [`CIE_Y_NORMALIZATION`] it makes a
/// unit reflectance under D65 integrate to luminance ≈ 1 (0.9989 with the 1000-step quadrature).
pub const CIE_D65_NORMALIZATION: f64 = 1.0 / 98.99741751876255;

fn lerp_table(tab: &[f32; CIE_SAMPLES], lambda: f64) -> Option<f64> {
    if !(CIE_MIN..=CIE_MAX).contains(&lambda) {
        return None;
    }
    let t = (lambda - CIE_MIN) * ((CIE_SAMPLES - 1) as f64 / (CIE_MAX - CIE_MIN));
    let i0 = (t as usize).min(CIE_SAMPLES - 2);
    let w1 = t - i0 as f64;
    Some((1.0 - w1) * tab[i0] as f64 + w1 * tab[i0 + 1] as f64)
}

/// D65 at `lambda` nm, linearly interpolated and scaled by [`CIE_D65_NORMALIZATION`]; zero
/// outside 360–830 nm.
pub fn cie_d65(lambda: f64) -> f64 {
    lerp_table(&CIE_D65, lambda).map_or(0.0, |v| v * CIE_D65_NORMALIZATION)
}

/// The CIE 1931 matching functions at `lambda` nm, linearly interpolated; zero outside 360–830.
pub fn cie1931_xyz(lambda: f64) -> [f64; 3] {
    match (lerp_table(&CIE_X, lambda), lerp_table(&CIE_Y, lambda), lerp_table(&CIE_Z, lambda)) {
        (Some(x), Some(y), Some(z)) => [x, y, z],
        _ => [0.0; 3],
    }
}

/// XYZ to linear sRGB (Rec. 709 primaries, D65 white), with Mitsuba's single-precision constants.
pub fn xyz_to_linear_srgb(xyz: [f64; 3]) -> [f64; 3] {
    const M: [[f32; 3]; 3] =
        [[3.240479, -1.537150, -0.498535], [-0.969256, 1.875991, 0.041556], [0.055648, -0.204043, 1.057311]];
    let mut r = [0.0; 3];
    for i in 0..3 {
        r[i] = (0..3).map(|j| M[i][j] as f64 * xyz[j]).sum();
    }
    r
}

/// Whether Mitsuba treats a spectrum parameter of this name as unbounded (not clamped to 1).
pub fn is_unbounded_name(name: &str) -> bool {
    matches!(name, "eta" | "k" | "int_ior" | "ext_ior")
}

/// Integrate a sampled spectrum (strictly increasing wavelengths in nm, at least two) to linear
/// sRGB as Mitsuba's `spectrum_list_to_srgb`; `bounded` clamps to [0, 1], otherwise only
/// negative components are clamped; `d65` weights the spectrum by [`cie_d65`] (a reflectance
/// seen under D65). The values are used as given (callers apply [`CIE_Y_NORMALIZATION`], see
/// [`list_to_rgb`]).
pub fn spectrum_list_to_srgb(wavelengths: &[f64], values: &[f64], bounded: bool, d65: bool) -> [f64; 3] {
    debug_assert!(wavelengths.len() >= 2 && wavelengths.len() == values.len());
    const STEPS: usize = 1000;
    let (first, last) = (wavelengths[0], wavelengths[wavelengths.len() - 1]);
    let mut xyz = [0.0f64; 3];
    for i in 0..STEPS {
        let w = CIE_MIN + (i as f64 / (STEPS - 1) as f64) * (CIE_MAX - CIE_MIN);
        if w < first || w > last {
            continue;
        }
        // Last interval start at or below w, as Mitsuba's find_interval.
        let n = wavelengths.len();
        let idx = wavelengths[1..n - 1].partition_point(|&x| x <= w);
        let (w0, w1, v0, v1) = (wavelengths[idx], wavelengths[idx + 1], values[idx], values[idx + 1]);
        let mut v = ((w - w1) * v0 + (w0 - w) * v1) / (w0 - w1);
        if d65 {
            v *= cie_d65(w);
        }
        let c = cie1931_xyz(w);
        for k in 0..3 {
            xyz[k] += c[k] * v;
        }
    }
    let scale = (CIE_MAX - CIE_MIN) / STEPS as f64;
    let rgb = xyz_to_linear_srgb([xyz[0] * scale, xyz[1] * scale, xyz[2] * scale]);
    rgb.map(|c| if bounded { c.clamp(0.0, 1.0) } else { c.max(0.0) })
}

/// A `wavelength:value` list as covtrace stores it: Mitsuba's rgb-variant conversion including
/// the luminance normalisation; `within_emitter` selects the D65 weighting (reflectances and
/// other non-emitted spectra only), it and `name` the clamping rule.
pub fn list_to_rgb(wavelengths: &[f64], values: &[f64], name: &str, within_emitter: bool) -> [f64; 3] {
    let scaled: Vec<f64> = values.iter().map(|v| v * CIE_Y_NORMALIZATION).collect();
    spectrum_list_to_srgb(wavelengths, &scaled, !(within_emitter || is_unbounded_name(name)), !within_emitter)
}

/// A uniform spectrum `<spectrum value="v">` given to an emitter: the RGB appearance of a
/// uniform spectral emitter, v·M·(1,1,1) (XYZ = (v,v,v) in linear sRGB).
pub fn uniform_emitter_rgb(v: f64) -> [f64; 3] {
    xyz_to_linear_srgb([v; 3])
}

/// Check that a parsed list is usable: at least two samples, strictly increasing, finite.
pub fn check_list(wavelengths: &[f64], values: &[f64]) -> std::result::Result<(), String> {
    if wavelengths.len() < 2 {
        return Err(format!("a spectrum list needs at least two wavelength:value pairs (got {})", wavelengths.len()));
    }
    if let Some(w) = wavelengths.windows(2).find(|w| !(w[1] > w[0])) {
        return Err(format!("wavelengths must be strictly increasing ({} then {})", w[0], w[1]));
    }
    if let Some(v) = wavelengths.iter().chain(values).find(|v| !v.is_finite()) {
        return Err(format!("non-finite number {} in spectrum", v));
    }
    Ok(())
}

/// Read an `.spd` file: one `wavelength value` pair per line, `#` starts a comment.
pub fn read_spd(path: &Path) -> Result<(Vec<f64>, Vec<f64>)> {
    let is_spd = path.extension().map(|e| e.eq_ignore_ascii_case("spd")).unwrap_or(false);
    if !is_spd {
        return Err(Error::new(format!("{}: spectrum files must have the .spd extension", path.display())));
    }
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
    parse_spd(&text).map_err(|(line, msg)| Error::new(format!("{}:{}: {}", path.display(), line, msg)))
}

/// Parse `.spd` text; the error carries the 1-based line number.
pub fn parse_spd(text: &str) -> std::result::Result<(Vec<f64>, Vec<f64>), (usize, String)> {
    let (mut wl, mut vals) = (Vec::new(), Vec::new());
    for (i, line) in text.lines().enumerate() {
        let content = line.split('#').next().unwrap_or("");
        let toks: Vec<&str> = content.split_whitespace().collect();
        if toks.is_empty() {
            continue;
        }
        if toks.len() != 2 {
            return Err((i + 1, format!("expected 'wavelength value', found '{}'", content.trim())));
        }
        let num = |s: &str| s.parse::<f64>().map_err(|_| (i + 1, format!("'{}' is not a number", s)));
        wl.push(num(toks[0])?);
        vals.push(num(toks[1])?);
    }
    check_list(&wl, &vals).map_err(|m| (0, m))?;
    Ok((wl, vals))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tables against known facts: equal-energy white has chromaticity (1/3, 1/3) in CIE
    /// 1931 (to 1e-4), and 5·Σȳ at 5 nm ≈ 106.857 (the 1 nm constant is 106.856895; 5 nm
    /// subsampling moves it by ~1e-4).
    #[test]
    fn cie_tables_match_published_facts() {
        let s = |t: &[f32]| t.iter().map(|&v| v as f64).sum::<f64>();
        assert!((5.0 * s(&CIE_Y) - 106.857).abs() < 3e-4, "{}", 5.0 * s(&CIE_Y));
        let total = s(&CIE_X) + s(&CIE_Y) + s(&CIE_Z);
        assert!((s(&CIE_X) / total - 1.0 / 3.0).abs() < 1e-4, "x_E = {}", s(&CIE_X) / total);
        assert!((s(&CIE_Y) / total - 1.0 / 3.0).abs() < 1e-4, "y_E = {}", s(&CIE_Y) / total);
        // Peaks: ȳ(555) = 1, x̄(600) = 1.0622, z̄(445) = 1.7826.
        assert_eq!(cie1931_xyz(555.0)[1], 1.0);
        assert!((cie1931_xyz(600.0)[0] - 1.0622).abs() < 1e-6);
        assert!((cie1931_xyz(445.0)[2] - 1.7826).abs() < 1e-6);
        // Halfway between 555 (1.0) and 560 (0.995).
        assert!((cie1931_xyz(557.5)[1] - 0.9975).abs() < 1e-6);
        assert_eq!(cie1931_xyz(359.0), [0.0; 3]);
    }

    /// Mitsuba's normalisation constant is its own 1000-point quadrature of ȳ (a single-precision
    /// number): ours, in double precision on the same table, agrees to 1e-6 relative (an f32
    /// emulation of the loop agrees to 1e-7), which also checks the typed ȳ table.
    #[test]
    fn normalisation_is_the_quadrature_of_y() {
        const STEPS: usize = 1000;
        let mut y = 0.0;
        for i in 0..STEPS {
            let w = CIE_MIN + (i as f64 / (STEPS - 1) as f64) * (CIE_MAX - CIE_MIN);
            y += cie1931_xyz(w)[1];
        }
        y *= (CIE_MAX - CIE_MIN) / STEPS as f64;
        assert!((y * CIE_Y_NORMALIZATION - 1.0).abs() < 1e-6, "quadrature {} vs {}", y, 1.0 / CIE_Y_NORMALIZATION);
    }

    /// Hand-derived: for a flat list of value c over [first, last], the result is
    /// c·N·M·∫xyz, linear in c; over the whole table it is c·M·(X,Y,Z)/Y with the
    /// equal-energy chromaticity (1/3,1/3) → XYZ = (1,1,1) up to table rounding, and
    /// M·(1,1,1) = row sums of the matrix = (1.204794, 0.948291, 0.908916). A uniform emitter
    /// spectrum is that colour exactly.
    #[test]
    fn flat_emitter_spectrum_is_equal_energy_white() {
        let rgb = list_to_rgb(&[360.0, 830.0], &[0.5, 0.5], "radiance", true);
        let expect = [1.204794 * 0.5, 0.948291 * 0.5, 0.908916 * 0.5];
        let uniform = uniform_emitter_rgb(0.5);
        for k in 0..3 {
            assert!((rgb[k] - expect[k]).abs() < 2e-3, "{:?} vs {:?}", rgb, expect);
            assert!((uniform[k] - expect[k]).abs() < 1e-6, "{:?} vs {:?}", uniform, expect);
        }
        // The emitter rule does not clamp at 1.
        let bright_e = list_to_rgb(&[360.0, 830.0], &[1.0, 1.0], "radiance", true);
        assert!(bright_e[0] > 1.2);
    }

    /// A flat reflectance is seen under D65, whose XYZ maps to linear sRGB (1, 1, 1) (sRGB's
    /// white point is D65): grey of the reflectance's value, to the quadrature's 0.2 %. Bounded
    /// reflectances clamp at 1; eta is unbounded but also under D65.
    #[test]
    fn flat_reflectance_is_grey_under_d65() {
        let refl = list_to_rgb(&[360.0, 830.0], &[0.5, 0.5], "reflectance", false);
        let eta = list_to_rgb(&[360.0, 830.0], &[3.0, 3.0], "eta", false);
        for k in 0..3 {
            assert!((refl[k] - 0.5).abs() < 1e-3, "{:?}", refl);
            assert!((eta[k] - 3.0).abs() < 6e-3, "{:?}", eta);
        }
        assert_eq!(list_to_rgb(&[360.0, 830.0], &[1.5, 1.5], "reflectance", false), [1.0; 3]);
    }

    /// The D65 table against published facts: 100 at 560 nm (its normalisation), and the
    /// chromaticity of D65 under the CIE 1931 observer (trapezoid sum over the 5 nm rows, exact
    /// for piecewise-linear tables) is the sRGB white point x = 0.3127, y = 0.3290 (to 2e-4).
    #[test]
    fn d65_table_matches_published_facts() {
        assert_eq!(CIE_D65[40], 100.0);
        assert!((cie_d65(560.0) / CIE_D65_NORMALIZATION - 100.0).abs() < 1e-9);
        assert_eq!(cie_d65(359.0), 0.0);
        let mut xyz = [0.0; 3];
        for i in 0..CIE_SAMPLES {
            let w = if i == 0 || i == CIE_SAMPLES - 1 { 0.5 } else { 1.0 };
            let (c, d) = ([CIE_X[i], CIE_Y[i], CIE_Z[i]], CIE_D65[i] as f64);
            for k in 0..3 {
                xyz[k] += w * c[k] as f64 * d;
            }
        }
        let sum = xyz[0] + xyz[1] + xyz[2];
        assert!((xyz[0] / sum - 0.3127).abs() < 2e-4, "x = {}", xyz[0] / sum);
        assert!((xyz[1] / sum - 0.3290).abs() < 2e-4, "y = {}", xyz[1] / sum);
    }

    /// Monochromatic-ish 555 nm light (553–557 nm box): by hand from the table, XYZ ∝
    /// (0.512, 1.0, 0.00575), so R ∝ 3.2405·0.512 − 1.5372 − 0.4985·0.00575 ≈ +0.119,
    /// G ∝ 1.38 and B ∝ 0.0556·0.512 − 0.2040 + 1.0573·0.00575 ≈ −0.170: out of gamut, B clamps to 0.
    #[test]
    fn narrow_box_spectrum_clamps_negative_blue() {
        let rgb = spectrum_list_to_srgb(&[553.0, 557.0], &[1.0, 1.0], false, false);
        assert_eq!(rgb[2], 0.0, "{:?}", rgb);
        let ratio = rgb[0] / rgb[1];
        assert!((ratio - 0.119 / 1.38).abs() < 0.01, "{:?}", rgb);
    }

    /// A 450–650 nm box of value 1, integrated independently: the trapezoid rule on the 5 nm
    /// table rows is exact for the piecewise-linear matching functions, and the box edges fall
    /// on table rows. Mitsuba's 1000-point Riemann sum agrees to about one sample spacing
    /// (0.47 nm of 200 nm, i.e. < 0.5 %).
    #[test]
    fn wide_box_matches_trapezoid_integral() {
        let rgb = spectrum_list_to_srgb(&[450.0, 650.0], &[1.0, 1.0], false, false);
        let (i0, i1) = (18, 58); // 450 nm and 650 nm rows
        let trap = |t: &[f32; CIE_SAMPLES]| (i0..i1).map(|i| 0.5 * 5.0 * (t[i] as f64 + t[i + 1] as f64)).sum::<f64>();
        let expect = xyz_to_linear_srgb([trap(&CIE_X), trap(&CIE_Y), trap(&CIE_Z)]);
        for k in 0..3 {
            assert!(expect[k] > 0.0);
            assert!((rgb[k] / expect[k] - 1.0).abs() < 0.006, "{:?} vs {:?}", rgb, expect);
        }
    }

    #[test]
    fn spd_text_parsing() {
        let (w, v) = parse_spd("# comment\n400 0.5\n  500\t0.25 # tail\n\n600 1\n").unwrap();
        assert_eq!(w, vec![400.0, 500.0, 600.0]);
        assert_eq!(v, vec![0.5, 0.25, 1.0]);
        let e = parse_spd("400 0.5\n500 x\n").unwrap_err();
        assert_eq!(e.0, 2);
        assert!(parse_spd("500 1\n400 1\n").is_err());
    }
}
