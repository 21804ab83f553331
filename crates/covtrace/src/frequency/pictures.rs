//! Pictures of a covariance buffer:
//! - [`angular_picture`]: the angular block of each pixel's 5D covariance mapped to colour as in thesis
//!   fig. 4.8 ("the θθ, θφ and φφ covariance values mapped on the RGB channels"): R = Σ_θθ / s,
//!   G = |Σ_θφ| / s, B = Σ_φφ / s, with `s` a robust maximum (the 99th percentile over covered pixels of
//!   max(Σ_θθ, Σ_φφ)) so that a few "infinite" (bounded) entries do not turn the rest black. The sign of
//!   Σ_θφ is not shown. Pixels without energy are black.
//! - [`filter_picture`]: the image-space reconstruction filters drawn over a rendered image as in figs.
//!   5.6, 5.7 and 5.14: at every `spacing`-th pixel, the 1-σ ellipse of the pixel's Gaussian filter
//!   ([`GaussianFilter`] of its `cov2`, primal covariance `(4π² Σ)⁻¹` pixels², its standard deviation
//!   capped at `spacing / 2` so flat regions show touching circles). High frequency gives small ellipses,
//!   an anisotropic spectrum gives ellipses stretched across it (along the blur).
use crate::error::Result;
use crate::film::Image;
use crate::frequency::buffer::CovarianceBuffer;
use crate::frequency::covariance::{U, V};
use crate::frequency::image_space::GaussianFilter;
use crate::frequency::Ellipse;

/// Scale of [`angular_picture`]: the 99th percentile of max(θθ, φφ) over pixels with energy (0 if none).
pub fn angular_scale(buf: &CovarianceBuffer) -> f64 {
    let mut v: Vec<f64> = buf
        .pixels
        .iter()
        .filter_map(|p| p.cov5())
        .map(|m| m[U][U].max(m[V][V]))
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * 0.99).round() as usize]
}

/// Fig. 4.8's colour map of the angular covariance (linear RGB in [0, 1]).
pub fn angular_picture(buf: &CovarianceBuffer) -> Image {
    let s = angular_scale(buf);
    let mut img = Image::new(buf.width, buf.height, vec!["R".into(), "G".into(), "B".into()]);
    for y in 0..buf.height {
        for x in 0..buf.width {
            let Some(m) = buf.at(x, y).cov5() else { continue };
            if s > 0.0 {
                let c = [m[U][U] / s, m[U][V].abs() / s, m[V][V] / s];
                img.pixel_mut(x, y).copy_from_slice(&c.map(|v| v.clamp(0.0, 1.0) as f32));
            }
        }
    }
    img
}

/// Primal standard deviation cap of [`filter_picture`]'s filters for a given ellipse spacing.
pub fn filter_cap(spacing: u32) -> f64 {
    spacing.max(2) as f64 * 0.5
}

/// The 1-σ outline (pixel offsets, x right, y down) of the filter of image covariance `cov2` with its
/// standard deviation capped at `max_std_px`.
pub fn filter_ellipse(cov2: &[[f64; 2]; 2], max_std_px: f64) -> Ellipse {
    let f = GaussianFilter::new(cov2, max_std_px);
    let mut e = Ellipse::of(&f.primal_covariance());
    for s in e.std.iter_mut() {
        *s = s.min(max_std_px);
    }
    e
}

/// The rendered `image` (its R, G, B or Y channels; the crop window's size) with the filter ellipses of
/// `buf` drawn in `color` (linear RGB) every `spacing` pixels, centred in each `spacing`² cell.
pub fn filter_picture(image: &Image, buf: &CovarianceBuffer, spacing: u32, color: [f32; 3]) -> Result<Image> {
    if (image.width, image.height) != (buf.width, buf.height) {
        return Err(crate::Error::new(format!(
            "filter picture: image is {}x{} but the covariance buffer is {}x{}",
            image.width, image.height, buf.width, buf.height
        )));
    }
    let idx = |n: &str| image.channel_index(n);
    let src = match (idx("R"), idx("G"), idx("B"), idx("Y")) {
        (Some(r), Some(g), Some(b), _) => [r, g, b],
        (_, _, _, Some(y)) => [y, y, y],
        _ => return Err(crate::Error::new(format!("filter picture: image needs R, G, B or Y channels, has {:?}", image.channels))),
    };
    let mut out = Image::new(image.width, image.height, vec!["R".into(), "G".into(), "B".into()]);
    for y in 0..image.height {
        for x in 0..image.width {
            let p = image.pixel(x, y);
            let v = [p[src[0]], p[src[1]], p[src[2]]];
            out.pixel_mut(x, y).copy_from_slice(&v);
        }
    }
    let spacing = spacing.max(2);
    let cap = filter_cap(spacing);
    let mut cy = spacing / 2;
    while cy < buf.height {
        let mut cx = spacing / 2;
        while cx < buf.width {
            let e = filter_ellipse(&buf.cov2(cx, cy), cap);
            let n = (8.0 * std::f64::consts::PI * e.std[0].max(e.std[1]).max(1.0)).ceil() as usize;
            for q in e.outline(1.0, n) {
                let (px, py) = (cx as f64 + 0.5 + q[0], cy as f64 + 0.5 + q[1]);
                if px >= 0.0 && py >= 0.0 && px < buf.width as f64 && py < buf.height as f64 {
                    out.pixel_mut(px as u32, py as u32).copy_from_slice(&color);
                }
            }
            cx += spacing;
        }
        cy += spacing;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frequency::buffer::PixelSample;
    use crate::frequency::linalg::{self, Mat2, Mat5};
    use crate::integrators::NoProgress;
    use std::f64::consts::PI;

    fn buffer(w: u32, h: u32, f: &(dyn Fn([u32; 2]) -> Option<Mat5> + Sync)) -> CovarianceBuffer {
        let trace = |p: [u32; 2]| PixelSample { cov5: f(p), cov5_texture_free: None, weight: 1.0, paths: 1, contributions: 1 };
        let slice = |_: [u32; 2], m: &Mat5| -> Mat2 { [[m[0][0], m[0][1]], [m[1][0], m[1][1]]] };
        CovarianceBuffer::compute(w, h, [0, 0], 1, 1, &NoProgress, &trace, &slice).unwrap()
    }

    #[test]
    fn angular_colours_follow_theta_theta_theta_phi_phi_phi() {
        // Left half: θθ only; right half: φφ = 2 with θφ = -1 (sign dropped); one pixel without energy.
        let buf = buffer(4, 1, &|p| match p[0] {
            0 | 1 => Some(linalg::diag([0.0, 0.0, 2.0, 0.0, 0.0])),
            2 => {
                let mut m = linalg::diag([0.0, 0.0, 1.0, 2.0, 0.0]);
                m[U][V] = -1.0;
                m[V][U] = -1.0;
                Some(m)
            }
            _ => None,
        });
        assert_eq!(angular_scale(&buf), 2.0);
        let img = angular_picture(&buf);
        assert_eq!(img.pixel(0, 0), &[1.0, 0.0, 0.0]);
        assert_eq!(img.pixel(2, 0), &[0.5, 0.5, 1.0]);
        assert_eq!(img.pixel(3, 0), &[0.0, 0.0, 0.0]);
    }

    #[test]
    fn angular_scale_ignores_a_few_infinite_pixels() {
        // 1 pixel in 200 at the "infinite" bound does not set the scale.
        let buf = buffer(200, 1, &|p| Some(linalg::diag([0.0, 0.0, if p[0] == 7 { 1e10 } else { 4.0 }, 0.0, 0.0])));
        assert_eq!(angular_scale(&buf), 4.0);
        assert_eq!(angular_picture(&buf).pixel(0, 0)[0], 1.0);
    }

    #[test]
    fn filter_ellipses_shrink_with_frequency_and_stretch_across_it() {
        // Spectrum variance σ² per axis gives a filter of primal std 1/(2πσ) pixels.
        let e = filter_ellipse(&[[0.01, 0.0], [0.0, 0.04]], 100.0);
        let (sx, sy) = (1.0 / (2.0 * PI * 0.1), 1.0 / (2.0 * PI * 0.2));
        let mut s = e.std;
        s.sort_by(|a, b| b.total_cmp(a));
        // The filter floor (1/(4π² cap²)) moves these by < 0.1 %.
        assert!((s[0] - sx).abs() < 2e-3 * sx && (s[1] - sy).abs() < 2e-3 * sy, "{:?} vs {} {}", s, sx, sy);
        // The long axis is x: the spectrum is narrow along x (low frequency), so the filter is wide there.
        let long = if e.std[0] > e.std[1] { e.axes[0] } else { e.axes[1] };
        assert!(long[0].abs() > 0.999, "{:?}", long);
        // A flat pixel (zero covariance) gets the cap.
        let flat = filter_ellipse(&[[0.0; 2]; 2], 6.0);
        assert!((flat.std[0] - 6.0).abs() < 1e-9 && (flat.std[1] - 6.0).abs() < 1e-9, "{:?}", flat.std);
    }

    #[test]
    fn filter_picture_draws_small_ellipses_where_frequency_is_high() {
        // Left half of a 64×32 buffer is high frequency (filter std 1 px), the right half flat.
        let hi = 1.0 / (4.0 * PI * PI);
        let buf = buffer(64, 32, &|p| Some(if p[0] < 32 { linalg::diag([hi, hi, 0.0, 0.0, 0.0]) } else { linalg::zero() }));
        let grey = Image { width: 64, height: 32, channels: vec!["Y".into()], data: vec![0.25; 64 * 32], srgb: false };
        let pic = filter_picture(&grey, &buf, 16, [1.0, 0.0, 0.0]).unwrap();
        let marked = |x0: u32, x1: u32| {
            let mut n = 0;
            let mut far = 0.0f64;
            for y in 0..32 {
                for x in x0..x1 {
                    if pic.pixel(x, y) == [1.0, 0.0, 0.0] {
                        n += 1;
                        // Distance to the nearest cell centre.
                        let (cx, cy) = ((x / 16) * 16 + 8, (y / 16) * 16 + 8);
                        far = far.max(((x as f64 + 0.5 - cx as f64 - 0.5).powi(2) + (y as f64 - cy as f64).powi(2)).sqrt());
                    }
                }
            }
            (n, far)
        };
        let (n_hi, r_hi) = marked(0, 32);
        let (n_lo, r_lo) = marked(32, 64);
        assert!(n_hi > 0 && n_lo > n_hi, "{} vs {}", n_hi, n_lo);
        assert!(r_hi < 2.0 && (r_lo - 8.0).abs() < 1.5, "ellipse radii {} and {}", r_hi, r_lo);
        // Unmarked pixels keep the image.
        assert_eq!(pic.pixel(20, 2), &[0.25, 0.25, 0.25]);
        assert!(filter_picture(&Image::new(8, 8, vec!["Y".into()]), &buf, 16, [1.0; 3]).is_err());
    }
}
