//! Pictures of `covariance_adaptive`'s AOVs (from the rendered image's channels): samples taken and
//! predicted density per pixel on a logarithmic colour scale, and the reconstruction filters drawn as
//! 1-σ ellipses over the image (as thesis figs. 5.6–5.8; `frequency::pictures::filter_ellipse`).
use crate::error::{Error, Result};
use crate::film::Image;
use crate::frequency::pictures::{filter_cap, filter_ellipse};

/// Logarithmic colour scale of a per-pixel count: black at `lo`, through blue, magenta and orange, to
/// pale yellow at `hi`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogScale {
    pub lo: f64,
    pub hi: f64,
}

const RAMP: [[f32; 3]; 5] = [[0.0, 0.0, 0.0], [0.05, 0.05, 0.6], [0.75, 0.1, 0.55], [1.0, 0.55, 0.05], [1.0, 1.0, 0.7]];

impl LogScale {
    /// Linear RGB of `v` (clamped to the scale).
    pub fn color(&self, v: f64) -> [f32; 3] {
        let t = if self.hi > self.lo && v > self.lo { ((v.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())).clamp(0.0, 1.0) } else { 0.0 };
        let x = t * (RAMP.len() - 1) as f64;
        let k = (x.floor() as usize).min(RAMP.len() - 2);
        let f = (x - k as f64) as f32;
        let (a, b) = (RAMP[k], RAMP[k + 1]);
        // The ramp is given in display (sRGB-like) values; PNG encoding applies the sRGB curve again.
        [0, 1, 2].map(|c| srgb_to_linear(a[c] + f * (b[c] - a[c])))
    }
}

fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// The three pictures and the scales used.
pub struct AovPictures {
    pub spp: Image,
    pub spp_scale: LogScale,
    pub density: Image,
    pub density_scale: LogScale,
    pub filters: Image,
    /// Ellipses are drawn every `spacing` pixels, their deviation capped at `spacing / 2`.
    pub spacing: u32,
}

fn channel(img: &Image, name: &str) -> Result<usize> {
    img.channel_index(name).ok_or_else(|| {
        Error::new(format!("AOV pictures need the '{}' channel of the covariance_adaptive integrator; the image has {:?}", name, img.channels))
    })
}

/// Pictures of `img`, the output of `covariance_adaptive` (channels R, G, B, spp, density, filter.xx,
/// filter.xy, filter.yy). The count scales run from 1 to the largest value (at least 2).
pub fn aov_pictures(img: &Image) -> Result<AovPictures> {
    let (ispp, iden) = (channel(img, "spp")?, channel(img, "density")?);
    let (ixx, ixy, iyy) = (channel(img, "filter.xx")?, channel(img, "filter.xy")?, channel(img, "filter.yy")?);
    let rgb = [channel(img, "R")?, channel(img, "G")?, channel(img, "B")?];
    let (w, h) = (img.width, img.height);
    let max_of = |c: usize| {
        let mut m = 2.0f64;
        for y in 0..h {
            for x in 0..w {
                let v = img.pixel(x, y)[c] as f64;
                if v.is_finite() {
                    m = m.max(v);
                }
            }
        }
        m
    };
    let spp_scale = LogScale { lo: 1.0, hi: max_of(ispp) };
    let density_scale = LogScale { lo: 1.0, hi: max_of(iden) };
    let names = || vec!["R".to_string(), "G".to_string(), "B".to_string()];
    let (mut spp, mut density, mut filters) = (Image::new(w, h, names()), Image::new(w, h, names()), Image::new(w, h, names()));
    for y in 0..h {
        for x in 0..w {
            let p = img.pixel(x, y);
            spp.pixel_mut(x, y).copy_from_slice(&spp_scale.color(p[ispp] as f64));
            density.pixel_mut(x, y).copy_from_slice(&density_scale.color(p[iden] as f64));
            filters.pixel_mut(x, y).copy_from_slice(&[p[rgb[0]], p[rgb[1]], p[rgb[2]]]);
        }
    }
    let spacing = 16u32;
    let cap = filter_cap(spacing);
    let green = [0.1f32, 1.0, 0.1];
    let mut cy = spacing / 2;
    while cy < h {
        let mut cx = spacing / 2;
        while cx < w {
            let p = img.pixel(cx, cy);
            let cov2 = [[p[ixx] as f64, p[ixy] as f64], [p[ixy] as f64, p[iyy] as f64]];
            let e = filter_ellipse(&cov2, cap);
            let n = (8.0 * std::f64::consts::PI * e.std[0].max(e.std[1]).max(1.0)).ceil() as usize;
            for q in e.outline(1.0, n) {
                let (px, py) = (cx as f64 + 0.5 + q[0], cy as f64 + 0.5 + q[1]);
                if px >= 0.0 && py >= 0.0 && px < w as f64 && py < h as f64 {
                    filters.pixel_mut(px as u32, py as u32).copy_from_slice(&green);
                }
            }
            cx += spacing;
        }
        cy += spacing;
    }
    Ok(AovPictures { spp, spp_scale, density, density_scale, filters, spacing })
}

/// Colours of [`classes_picture`]: 0 classes (a split pixel whose coverage rays saw nothing), 2, 3 and more.
pub const CLASS_COLOURS: [[f32; 3]; 3] = [[0.0, 0.3, 1.0], [1.0, 0.45, 0.0], [1.0, 0.0, 0.0]];

/// Picture of the `classes` diagnostic AOV (`covariance_adaptive` with `diagnostic_aovs` and `split_edges`): the
/// image's luminance in grey where a pixel is not split (1 class), [`CLASS_COLOURS`] where it is (2: orange,
/// 3 or more: red; 0: blue).
pub fn classes_picture(img: &Image) -> Result<Image> {
    let ic = channel(img, "classes")?;
    let rgb = [channel(img, "R")?, channel(img, "G")?, channel(img, "B")?];
    let mut out = Image::new(img.width, img.height, vec!["R".to_string(), "G".to_string(), "B".to_string()]);
    for y in 0..img.height {
        for x in 0..img.width {
            let p = img.pixel(x, y);
            let c = match p[ic].round() as i64 {
                1 => {
                    let l = (0.2126 * p[rgb[0]] + 0.7152 * p[rgb[1]] + 0.0722 * p[rgb[2]]).clamp(0.0, 1.0) * 0.5;
                    [l, l, l]
                }
                0 => CLASS_COLOURS[0],
                2 => CLASS_COLOURS[1],
                _ => CLASS_COLOURS[2],
            };
            out.pixel_mut(x, y).copy_from_slice(&c);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_runs_black_to_yellow_and_pictures_need_the_channels() {
        let s = LogScale { lo: 1.0, hi: 64.0 };
        assert_eq!(s.color(1.0), [0.0, 0.0, 0.0]);
        assert_eq!(s.color(0.5), [0.0, 0.0, 0.0]);
        let top = s.color(64.0);
        assert!(top[0] > 0.99 && top[1] > 0.99 && top[2] > 0.4);
        assert_eq!(s.color(1e9), top);
        // Halfway in log (8 = 64^(1/2)) is the ramp's middle stop (magenta).
        let mid = s.color(8.0);
        assert!(mid[0] > mid[1] && mid[2] > mid[1], "{mid:?}");
        let plain = Image::new(4, 4, vec!["R".into(), "G".into(), "B".into()]);
        let e = aov_pictures(&plain).err().expect("no AOVs");
        assert!(e.msg.contains("'spp'") && e.msg.contains("covariance_adaptive"), "{}", e.msg);
    }

    #[test]
    fn filter_ellipses_are_drawn_over_the_image() {
        let chans = ["R", "G", "B", "spp", "density", "filter.xx", "filter.xy", "filter.yy"];
        let mut img = Image::new(32, 32, chans.iter().map(|s| s.to_string()).collect());
        // A filter of primal deviation 3 px: spectrum 1/(4π² · 9).
        let s = 1.0 / (4.0 * std::f64::consts::PI.powi(2) * 9.0);
        for y in 0..32 {
            for x in 0..32 {
                img.pixel_mut(x, y).copy_from_slice(&[0.2, 0.2, 0.2, 4.0, 3.0, s as f32, 0.0, s as f32]);
            }
        }
        let p = aov_pictures(&img).unwrap();
        assert_eq!(p.spp_scale, LogScale { lo: 1.0, hi: 4.0 });
        assert_eq!(p.density_scale, LogScale { lo: 1.0, hi: 3.0 });
        // Ellipse centred on (8.5, 8.5), radius ≈ 3 px: green on it, the image inside and outside.
        let green = |x: u32, y: u32| p.filters.pixel(x, y)[1] == 1.0;
        assert!(green(11, 8) || green(12, 8));
        assert!(!green(8, 8) && !green(15, 15) && p.filters.pixel(8, 8)[0] == 0.2);
        assert_eq!(p.spp.pixel(0, 0), &s_color(4.0, 4.0)[..]);
    }

    #[test]
    fn split_pixels_are_coloured_by_their_class_count() {
        let chans = ["R", "G", "B", "classes"];
        let mut img = Image::new(4, 1, chans.iter().map(|s| s.to_string()).collect());
        for (x, k) in [1.0f32, 2.0, 3.0, 0.0].iter().enumerate() {
            img.pixel_mut(x as u32, 0).copy_from_slice(&[0.8, 0.8, 0.8, *k]);
        }
        let p = classes_picture(&img).unwrap();
        assert_eq!(p.pixel(0, 0), &[0.4f32, 0.4, 0.4][..], "not split: half the luminance");
        assert_eq!(p.pixel(1, 0), &CLASS_COLOURS[1][..]);
        assert_eq!(p.pixel(2, 0), &CLASS_COLOURS[2][..]);
        assert_eq!(p.pixel(3, 0), &CLASS_COLOURS[0][..]);
        let plain = Image::new(2, 2, vec!["R".into(), "G".into(), "B".into()]);
        assert!(classes_picture(&plain).err().expect("no AOV").msg.contains("'classes'"));
    }

    fn s_color(v: f64, hi: f64) -> [f32; 3] {
        LogScale { lo: 1.0, hi }.color(v)
    }
}
