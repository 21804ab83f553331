//! The covariance buffer (thesis §5.1.1.1): per pixel of the film's crop window, the Monte Carlo
//! average of the covariances traced along light paths reaching that pixel (property 5: intensity
//! weighted, `Σ = Σₖ wₖ Σₖ / Σₖ wₖ`) as a 5×5 matrix in the probe's frame and units (x, y scene units at
//! the lens, u = θ, v = φ tangents, t shutter intervals; see docs/probe.md), and the 2×2 image-space
//! covariance derived from that average, in cycles² per pixel² with x right and y down the image.
//!
//! EXR layout ([`CovarianceBuffer::to_image`]): `cov5.AB` for the 15 upper-triangle entries (A ≤ B in
//! `x y u v t`), `cov2.xx`, `cov2.xy`, `cov2.yy`, and two bookkeeping channels: `cov.luminance` (the luminance the
//! pixel's covariance paths carried, per path: the pixel's luminance estimate, whose product with the
//! path count is the property-5 weight) and `cov.paths` (covariance paths traced for the pixel). A pixel
//! whose paths carried no energy has luminance 0 and zero matrices.
//!
//! Computation ([`CovarianceBuffer::compute`]) is parallel over rows (rayon); each pixel's value is a
//! function of the pixel alone (the tracer derives its random numbers from the seed and the pixel), so the
//! buffer is the same whatever the thread count.
use crate::error::{Error, Result};
use crate::film::Image;
use crate::frequency::grid::OcclusionField;
use crate::frequency::linalg::{Mat2, Mat5};
use crate::frequency::image_space::SampleSpace;
use crate::frequency::tracing::{image_covariance_in, image_covariance_of, FilmSample, Tracer, TracerOptions};
use crate::integrators::Progress;
use crate::scene::Scene;
use rayon::prelude::*;
use std::time::Instant;

/// Axis letters of the 5D covariance, in index order (X, Y, U, V, T).
pub const AXES: [char; 5] = ['x', 'y', 'u', 'v', 't'];
pub const LUMINANCE_CHANNEL: &str = "cov.luminance";
pub const PATHS_CHANNEL: &str = "cov.paths";
pub const COV2_CHANNELS: [&str; 3] = ["cov2.xx", "cov2.xy", "cov2.yy"];

/// The 15 `cov5.AB` channel names, upper triangle in row order, with their (row, column).
pub fn cov5_channels() -> Vec<(String, usize, usize)> {
    let mut v = Vec::with_capacity(15);
    for i in 0..5 {
        for j in i..5 {
            v.push((format!("cov5.{}{}", AXES[i], AXES[j]), i, j));
        }
    }
    v
}

/// What the tracer returns for one pixel: the weighted mean of its paths' covariances (`None` when no
/// path carried energy), the total weight (sum over the paths of the luminance each carried) and the
/// path counts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelSample {
    pub cov5: Option<Mat5>,
    /// The mean without the camera vertex's texture (`TracerOptions::texture_free`); `None`: as `cov5`.
    pub cov5_texture_free: Option<Mat5>,
    pub weight: f64,
    pub paths: u32,
    /// Paths that reached an emitter with non-zero weight.
    pub contributions: u32,
}

/// Accumulated state of one pixel: the weight-times-covariance sum (so that batches merge by property 5).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PixelAccum {
    pub sum5: Mat5,
    /// `sum5` of the texture-free means ([`PixelSample::cov5_texture_free`]).
    pub sum5_texture_free: Mat5,
    pub weight: f64,
    pub paths: u32,
    pub contributions: u32,
    /// Image-space covariance of the current mean, set by [`CovarianceBuffer::finish`].
    pub cov2: Mat2,
    /// Image-space covariance of the texture-free mean, set by [`CovarianceBuffer::finish`].
    pub cov2_texture_free: Mat2,
    /// The pixel's sample space as the tracer found it (`PixelCovariance::sample_space`); None: not known
    /// (the image-space conversion builds it).
    pub sample_space: Option<SampleSpace>,
}

impl PixelAccum {
    /// Adds a batch whose mean covariance is `s.cov5` with total weight `s.weight`. Batches without energy
    /// (or with a non-finite matrix or weight) only add to the path counts.
    pub fn add(&mut self, s: &PixelSample) {
        self.paths += s.paths;
        self.contributions += s.contributions;
        let Some(m) = s.cov5 else { return };
        let f = s.cov5_texture_free.unwrap_or(m);
        if !(s.weight > 0.0 && s.weight.is_finite()) || m.iter().chain(&f).flatten().any(|v| !v.is_finite()) {
            return;
        }
        for i in 0..5 {
            for j in 0..5 {
                self.sum5[i][j] += s.weight * m[i][j];
                self.sum5_texture_free[i][j] += s.weight * f[i][j];
            }
        }
        self.weight += s.weight;
    }

    /// The intensity-weighted texture-free mean, `None` without energy. Computed as [`Self::cov5`] (a division
    /// per entry), so a pixel without a texture fork has the same mean bit for bit.
    pub fn cov5_texture_free(&self) -> Option<Mat5> {
        self.mean(&self.sum5_texture_free)
    }

    /// The intensity-weighted mean, `None` without energy.
    pub fn cov5(&self) -> Option<Mat5> {
        self.mean(&self.sum5)
    }

    fn mean(&self, sum: &Mat5) -> Option<Mat5> {
        (self.weight > 0.0).then(|| sum.map(|row| row.map(|v| v / self.weight)))
    }
}

/// Timing and counts of a buffer computation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BufferStats {
    pub seconds: f64,
    pub paths: u64,
    pub contributions: u64,
    /// Pixels with energy (a covariance).
    pub covered_pixels: u64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct CovarianceBuffer {
    /// Crop window size in pixels.
    pub width: u32,
    pub height: u32,
    /// Film coordinates of the crop window's top-left pixel.
    pub offset: [u32; 2],
    /// Row-major over the crop window.
    pub pixels: Vec<PixelAccum>,
    pub stats: BufferStats,
}

impl CovarianceBuffer {
    pub fn new(width: u32, height: u32, offset: [u32; 2]) -> CovarianceBuffer {
        CovarianceBuffer {
            width,
            height,
            offset,
            pixels: vec![PixelAccum::default(); width as usize * height as usize],
            stats: BufferStats::default(),
        }
    }

    /// Traces every pixel of a `width × height` crop window at `offset` with `trace(film_pixel)`, then
    /// derives each image-space covariance with `image_cov(film_pixel, mean cov5)`. Progress counts
    /// covariance paths (`paths_per_pixel` per pixel, for the total). Runs on `threads` workers (0: all).
    pub fn compute(
        width: u32,
        height: u32,
        offset: [u32; 2],
        paths_per_pixel: u32,
        threads: usize,
        progress: &dyn Progress,
        trace: &(dyn Fn([u32; 2]) -> PixelSample + Sync),
        image_cov: &(dyn Fn([u32; 2], &Mat5) -> Mat2 + Sync),
    ) -> Result<CovarianceBuffer> {
        let trace = |p: [u32; 2], _: &mut Vec<FilmSample>| (trace(p), None);
        let image_cov = |p: [u32; 2], m: &Mat5, _: Option<&SampleSpace>| image_cov(p, m);
        Ok(Self::compute_with_samples(width, height, offset, paths_per_pixel, threads, progress, false, &trace, &image_cov)?.0)
    }

    /// [`CovarianceBuffer::compute`] where `trace` may also append film samples for its pixel (with
    /// `keep_samples` they are returned per crop-window pixel, row-major, otherwise the list is empty) and
    /// return the pixel's sample space, kept in [`PixelAccum::sample_space`] and given to `image_cov`.
    pub fn compute_with_samples(
        width: u32,
        height: u32,
        offset: [u32; 2],
        paths_per_pixel: u32,
        threads: usize,
        progress: &dyn Progress,
        keep_samples: bool,
        trace: &(dyn Fn([u32; 2], &mut Vec<FilmSample>) -> (PixelSample, Option<SampleSpace>) + Sync),
        image_cov: &(dyn Fn([u32; 2], &Mat5, Option<&SampleSpace>) -> Mat2 + Sync),
    ) -> Result<(CovarianceBuffer, Vec<Vec<FilmSample>>)> {
        if width == 0 || height == 0 {
            return Err(Error::new(format!("covariance buffer: empty crop window {}x{}", width, height)));
        }
        if paths_per_pixel == 0 {
            return Err(Error::new("covariance buffer: at least one covariance path per pixel is needed"));
        }
        let start = Instant::now();
        let mut buf = CovarianceBuffer::new(width, height, offset);
        let mut samples: Vec<Vec<FilmSample>> = vec![Vec::new(); if keep_samples { buf.pixels.len() } else { 0 }];
        progress.start(Some(width as u64 * height as u64 * paths_per_pixel as u64));
        crate::render::with_threads(threads, || {
            let row = |(row, line): (usize, &mut [PixelAccum]), mut kept: Option<&mut [Vec<FilmSample>]>| {
                let mut traced = 0u64;
                let mut scratch = Vec::new();
                for (col, px) in line.iter_mut().enumerate() {
                    let p = [offset[0] + col as u32, offset[1] + row as u32];
                    let out = match kept.as_deref_mut() {
                        Some(k) => &mut k[col],
                        None => {
                            scratch.clear();
                            &mut scratch
                        }
                    };
                    let (s, ss) = trace(p, out);
                    px.add(&s);
                    px.sample_space = px.sample_space.or(ss);
                    traced += s.paths as u64;
                }
                progress.advance(traced);
            };
            let lines = buf.pixels.par_chunks_mut(width as usize).enumerate();
            if keep_samples {
                lines.zip(samples.par_chunks_mut(width as usize)).for_each(|(l, k)| row(l, Some(k)));
            } else {
                lines.for_each(|l| row(l, None));
            }
        })?;
        buf.finish(threads, image_cov)?;
        progress.finish();
        buf.stats.seconds = start.elapsed().as_secs_f64();
        Ok((buf, samples))
    }

    /// Recomputes every pixel's image-space covariance from its current mean (`image_cov(film_pixel, mean, its
    /// sample space if known)`), and the statistics.
    pub fn finish(&mut self, threads: usize, image_cov: &(dyn Fn([u32; 2], &Mat5, Option<&SampleSpace>) -> Mat2 + Sync)) -> Result<()> {
        let (w, off) = (self.width as usize, self.offset);
        crate::render::with_threads(threads, || {
            self.pixels.par_iter_mut().enumerate().for_each(|(i, px)| {
                let ss = px.sample_space;
                let image = |m: Option<Mat5>| match m {
                    Some(m) => {
                        let c = image_cov([off[0] + (i % w) as u32, off[1] + (i / w) as u32], &m, ss.as_ref());
                        if c.iter().flatten().all(|v| v.is_finite()) {
                            c
                        } else {
                            [[0.0; 2]; 2]
                        }
                    }
                    None => [[0.0; 2]; 2],
                };
                px.cov2 = image(px.cov5());
                px.cov2_texture_free = if px.sum5_texture_free == px.sum5 { px.cov2 } else { image(px.cov5_texture_free()) };
            });
        })?;
        let seconds = self.stats.seconds;
        self.stats = BufferStats {
            seconds,
            paths: self.pixels.iter().map(|p| p.paths as u64).sum(),
            contributions: self.pixels.iter().map(|p| p.contributions as u64).sum(),
            covered_pixels: self.pixels.iter().filter(|p| p.weight > 0.0).count() as u64,
        };
        Ok(())
    }

    /// Pixel of the crop window at (x, y), relative to the window.
    pub fn at(&self, x: u32, y: u32) -> &PixelAccum {
        &self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// The mean 5D covariance at crop-window pixel (x, y), zero without energy.
    pub fn cov5(&self, x: u32, y: u32) -> Mat5 {
        self.at(x, y).cov5().unwrap_or([[0.0; 5]; 5])
    }

    pub fn cov2(&self, x: u32, y: u32) -> Mat2 {
        self.at(x, y).cov2
    }

    /// Image-space covariance without the camera vertex's texture (`TracerOptions::texture_free`; else `cov2`).
    pub fn cov2_texture_free(&self, x: u32, y: u32) -> Mat2 {
        self.at(x, y).cov2_texture_free
    }

    /// Channel names of [`to_image`](Self::to_image), in order.
    pub fn channel_names() -> Vec<String> {
        let mut names: Vec<String> = cov5_channels().into_iter().map(|(n, _, _)| n).collect();
        names.extend(COV2_CHANNELS.iter().map(|s| s.to_string()));
        names.push(LUMINANCE_CHANNEL.into());
        names.push(PATHS_CHANNEL.into());
        names
    }

    /// The buffer as a float image with the named channels of the module documentation. Values are
    /// stored as f32 (the largest, [`MAX_VARIANCE`](crate::frequency::MAX_VARIANCE) = 1e10, fits).
    pub fn to_image(&self) -> Image {
        let names = Self::channel_names();
        let tri = cov5_channels();
        let mut img = Image::new(self.width, self.height, names);
        for y in 0..self.height {
            for x in 0..self.width {
                let px = self.at(x, y);
                let m = px.cov5().unwrap_or([[0.0; 5]; 5]);
                let out = img.pixel_mut(x, y);
                for (k, (_, i, j)) in tri.iter().enumerate() {
                    out[k] = m[*i][*j] as f32;
                }
                out[15] = px.cov2[0][0] as f32;
                out[16] = px.cov2[0][1] as f32;
                out[17] = px.cov2[1][1] as f32;
                out[18] = if px.paths > 0 { (px.weight / px.paths as f64) as f32 } else { 0.0 };
                out[19] = px.paths as f32;
            }
        }
        img
    }

    /// Reads back a buffer written by [`to_image`](Self::to_image) (channels in any order). Luminance
    /// times paths restores the property-5 weight; `offset` is not stored in the image and is given.
    pub fn from_image(img: &Image, offset: [u32; 2]) -> Result<CovarianceBuffer> {
        let idx = |n: &str| {
            img.channel_index(n).ok_or_else(|| Error::new(format!("covariance buffer image lacks channel '{}' (has {:?})", n, img.channels)))
        };
        let tri: Vec<(usize, usize, usize)> =
            cov5_channels().into_iter().map(|(n, i, j)| idx(&n).map(|c| (c, i, j))).collect::<Result<_>>()?;
        let c2 = [idx(COV2_CHANNELS[0])?, idx(COV2_CHANNELS[1])?, idx(COV2_CHANNELS[2])?];
        let (cl, cp) = (idx(LUMINANCE_CHANNEL)?, idx(PATHS_CHANNEL)?);
        let mut buf = CovarianceBuffer::new(img.width, img.height, offset);
        for y in 0..img.height {
            for x in 0..img.width {
                let v = img.pixel(x, y);
                let w = v[cl] as f64 * v[cp] as f64;
                let mut m = [[0.0; 5]; 5];
                for &(c, i, j) in &tri {
                    m[i][j] = v[c] as f64;
                    m[j][i] = v[c] as f64;
                }
                let px = &mut buf.pixels[y as usize * img.width as usize + x as usize];
                px.weight = if w > 0.0 { w } else { 0.0 };
                px.sum5 = m;
                px.sum5.iter_mut().flatten().for_each(|e| *e *= px.weight);
                px.paths = v[cp] as u32;
                px.cov2 = [[v[c2[0]] as f64, v[c2[1]] as f64], [v[c2[1]] as f64, v[c2[2]] as f64]];
                // The image does not store the texture-free covariance: as the full one.
                px.sum5_texture_free = px.sum5;
                px.cov2_texture_free = px.cov2;
            }
        }
        buf.stats.covered_pixels = buf.pixels.iter().filter(|p| p.weight > 0.0).count() as u64;
        buf.stats.paths = buf.pixels.iter().map(|p| p.paths as u64).sum();
        Ok(buf)
    }
}

/// Options of [`trace_scene`].
#[derive(Clone, Copy, Debug)]
pub struct SceneBufferOptions {
    /// Covariance paths per pixel (the thesis uses 10–15).
    pub paths: u32,
    /// Added to the scene sampler's seed, as `covtrace render --seed` does.
    pub seed: u64,
    /// Worker threads (0: all cores).
    pub threads: usize,
    pub tracer: TracerOptions,
}

impl Default for SceneBufferOptions {
    fn default() -> SceneBufferOptions {
        SceneBufferOptions { paths: 10, seed: 0, threads: 0, tracer: TracerOptions::default() }
    }
}

/// The covariance buffer of `scene` over its film's crop window: [`CovarianceBuffer::compute`] with the
/// covariance tracer ([`Tracer::trace_pixel`]) and its image-space conversion ([`image_covariance_of`]).
pub fn trace_scene(
    scene: &Scene,
    occlusion: &dyn OcclusionField,
    opts: &SceneBufferOptions,
    progress: &dyn Progress,
) -> Result<CovarianceBuffer> {
    Ok(trace_scene_impl(scene, occlusion, opts, progress, false)?.0)
}

/// [`trace_scene`] and the covariance paths as radiance samples: per crop-window pixel (row-major), the
/// [`FilmSample`] of each of its `opts.paths` paths in sample-index order (film positions in full-film
/// pixels). They are the `path` integrator's estimates for sampler seed `scene.sampler.seed() +
/// opts.seed` and sample indices `0..opts.paths` of the pixel, with `opts.tracer`'s `max_depth`,
/// `rr_depth` and `hide_emitters` (see [`FilmSample`]): a radiance pass can splat them as its first
/// samples and continue at sample index `opts.paths`.
pub fn trace_scene_with_samples(
    scene: &Scene,
    occlusion: &dyn OcclusionField,
    opts: &SceneBufferOptions,
    progress: &dyn Progress,
) -> Result<(CovarianceBuffer, Vec<Vec<FilmSample>>)> {
    trace_scene_impl(scene, occlusion, opts, progress, true)
}

fn trace_scene_impl(
    scene: &Scene,
    occlusion: &dyn OcclusionField,
    opts: &SceneBufferOptions,
    progress: &dyn Progress,
    keep_samples: bool,
) -> Result<(CovarianceBuffer, Vec<Vec<FilmSample>>)> {
    let tracer = Tracer::new(scene, occlusion, &opts.tracer);
    let seed = scene.sampler.seed().wrapping_add(opts.seed);
    let trace = |p: [u32; 2], out: &mut Vec<FilmSample>| {
        let r = tracer.trace_pixel_with_samples(p, opts.paths, seed, keep_samples.then_some(out));
        // The tracer reports the mean luminance per path; property 5 weighs by the total.
        (PixelSample { cov5: r.cov5, cov5_texture_free: r.cov5_texture_free, weight: r.weight * r.paths as f64, paths: r.paths, contributions: r.contributions }, r.sample_space)
    };
    // The tracer's sample space (from its probe frame) where it has one: no second probe frame per pixel.
    let image = |p: [u32; 2], m: &Mat5, ss: Option<&SampleSpace>| match ss {
        Some(ss) => image_covariance_in(ss, m),
        None => image_covariance_of(scene, p, m),
    };
    let f = &scene.film;
    CovarianceBuffer::compute_with_samples(
        f.crop_size[0],
        f.crop_size[1],
        f.crop_offset,
        opts.paths,
        opts.threads,
        progress,
        keep_samples,
        &trace,
        &image,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frequency::linalg;
    use crate::integrators::NoProgress;
    use std::sync::atomic::{AtomicU64, Ordering};

    /// A synthetic tracer: a pixel-dependent diagonal covariance and weight, with the number of paths.
    fn synthetic(p: [u32; 2]) -> PixelSample {
        let (x, y) = (p[0] as f64, p[1] as f64);
        if (p[0] + p[1]) % 7 == 3 {
            return PixelSample { cov5: None, cov5_texture_free: None, weight: 0.0, paths: 4, contributions: 0 };
        }
        let mut m = linalg::diag([1.0 + x, 2.0 + y, 0.5 * x, 0.25 * y, 3.0]);
        m[0][2] = 0.1 * x;
        m[2][0] = 0.1 * x;
        PixelSample { cov5: Some(m), cov5_texture_free: None, weight: 1.0 + 0.5 * x, paths: 4, contributions: 3 }
    }

    fn slice2(_: [u32; 2], m: &Mat5) -> Mat2 {
        [[m[0][0], m[0][1]], [m[1][0], m[1][1]]]
    }

    #[test]
    fn property_5_merges_batches_by_weight() {
        let a = linalg::diag([4.0, 1.0, 0.0, 0.0, 0.0]);
        let b = linalg::diag([1.0, 9.0, 2.0, 0.0, 0.0]);
        let mut px = PixelAccum::default();
        px.add(&PixelSample { cov5: Some(a), cov5_texture_free: None, weight: 3.0, paths: 5, contributions: 2 });
        px.add(&PixelSample { cov5: Some(b), cov5_texture_free: None, weight: 1.0, paths: 5, contributions: 1 });
        // No energy: counted, not averaged; non-finite matrices are dropped the same way.
        px.add(&PixelSample { cov5: None, cov5_texture_free: None, weight: 0.0, paths: 5, contributions: 0 });
        px.add(&PixelSample { cov5: Some(linalg::diag([f64::NAN, 0.0, 0.0, 0.0, 0.0])), cov5_texture_free: None, weight: 2.0, paths: 1, contributions: 1 });
        let m = px.cov5().unwrap();
        // (3·4 + 1·1)/4, (3·1 + 1·9)/4, (3·0 + 1·2)/4.
        assert_eq!((m[0][0], m[1][1], m[2][2]), (13.0 / 4.0, 3.0, 0.5));
        assert_eq!((px.weight, px.paths, px.contributions), (4.0, 16, 4));
        assert!(PixelAccum::default().cov5().is_none());
    }

    #[test]
    fn compute_covers_the_crop_window_in_film_coordinates() {
        let done = AtomicU64::new(0);
        struct Count<'a>(&'a AtomicU64);
        impl Progress for Count<'_> {
            fn start(&self, total: Option<u64>) {
                assert_eq!(total, Some(5 * 3 * 4));
            }
            fn advance(&self, n: u64) {
                self.0.fetch_add(n, Ordering::Relaxed);
            }
            fn finish(&self) {}
        }
        let buf = CovarianceBuffer::compute(5, 3, [10, 20], 4, 2, &Count(&done), &synthetic, &slice2).unwrap();
        assert_eq!(done.load(Ordering::Relaxed), 5 * 3 * 4);
        assert_eq!(buf.stats.paths, 60);
        for y in 0..3 {
            for x in 0..5 {
                let film = [10 + x, 20 + y];
                let s = synthetic(film);
                match s.cov5 {
                    Some(m) => {
                        // The mean of one batch is its matrix, up to the rounding of w·m/w.
                        assert!(linalg::frobenius(&linalg::sub(&buf.cov5(x, y), &m)) < 1e-12, "pixel {:?}", film);
                        let c2 = linalg::sub(&buf.cov2(x, y), &slice2(film, &m));
                        assert!(linalg::frobenius(&c2) < 1e-12, "pixel {:?}", film);
                        assert_eq!(buf.at(x, y).weight, s.weight);
                    }
                    None => {
                        assert_eq!(buf.cov5(x, y), [[0.0; 5]; 5]);
                        assert_eq!(buf.cov2(x, y), [[0.0; 2]; 2]);
                    }
                }
            }
        }
        let uncovered = (0..15).filter(|i| (10 + i % 5 + 20 + i / 5) % 7 == 3).count() as u64;
        assert_eq!(buf.stats.covered_pixels, 15 - uncovered);
        assert!(CovarianceBuffer::compute(0, 3, [0, 0], 4, 1, &NoProgress, &synthetic, &slice2).is_err());
        assert!(CovarianceBuffer::compute(2, 3, [0, 0], 0, 1, &NoProgress, &synthetic, &slice2).is_err());
    }

    #[test]
    fn same_buffer_whatever_the_thread_count() {
        let a = CovarianceBuffer::compute(17, 9, [0, 0], 4, 1, &NoProgress, &synthetic, &slice2).unwrap();
        let b = CovarianceBuffer::compute(17, 9, [0, 0], 4, 3, &NoProgress, &synthetic, &slice2).unwrap();
        assert_eq!(a.pixels, b.pixels);
    }

    #[test]
    fn exr_channels_round_trip() {
        let buf = CovarianceBuffer::compute(6, 4, [2, 1], 4, 1, &NoProgress, &synthetic, &slice2).unwrap();
        let names = CovarianceBuffer::channel_names();
        assert_eq!(names.len(), 20);
        assert_eq!(&names[..6], &["cov5.xx", "cov5.xy", "cov5.xu", "cov5.xv", "cov5.xt", "cov5.yy"]);
        assert_eq!(names[14], "cov5.tt");
        let dir = std::env::temp_dir().join(format!("covtrace-buffer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cov.exr");
        crate::film::write_image(&path, &buf.to_image()).unwrap();
        let img = crate::film::read_image(&path).unwrap();
        let mut sorted = names.clone();
        sorted.sort();
        let mut got = img.channels.clone();
        got.sort();
        assert_eq!(got, sorted, "every named channel is in the file");
        let back = CovarianceBuffer::from_image(&img, [2, 1]).unwrap();
        for y in 0..4 {
            for x in 0..6 {
                let (m, n) = (buf.cov5(x, y), back.cov5(x, y));
                for i in 0..5 {
                    for j in 0..5 {
                        assert!((m[i][j] - n[i][j]).abs() <= 1e-6 * m[i][j].abs().max(1.0), "({}, {}) [{}][{}]", x, y, i, j);
                    }
                }
                assert_eq!(buf.cov2(x, y), back.cov2(x, y), "integers and halves are exact in f32");
                assert_eq!(buf.at(x, y).paths, back.at(x, y).paths);
                let (w, wb) = (buf.at(x, y).weight, back.at(x, y).weight);
                assert!((w - wb).abs() <= 1e-6 * w, "weight {} read back as {}", w, wb);
            }
        }
        let mut missing = img.clone();
        missing.channels[0] = "other".into();
        assert!(CovarianceBuffer::from_image(&missing, [0, 0]).unwrap_err().to_string().contains("lacks channel"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
