//! Per-sample dump of a `path` render (issue 6's sample-space reconstruction study, bench/regions/sample5d.py):
//! every camera sample the film receives, in the sample space of `frequency::image_space`
//! (`s = (p_x, p_y, l_u, l_v, τ)`: film position in pixels, x right and y down; lens position in aperture radii,
//! camera-space x and y as `SampleSpace` takes them; time), and its RGB radiance.
//!
//! The samples are those of `render::render_sampling` with the same options: the sampler is seeded as the render
//! loop seeds it and each sample is drawn by `render::camera_ray` and the scene integrator's `li`, so the per-pixel
//! means are the rendered image (test below). The lens position is read back from the camera ray's origin.
//!
//! With `--cov COV.exr` (from `covtrace covariance`) it also writes each pixel's covariance in sample units,
//! `Σ_s = Cᵀ cov5 C` (`SampleSpace::to_samples` with the pixel's `tracing::sample_space_of`), cycles² per pixel²,
//! per aperture radius², per shutter².
//!
//! usage: sample_dump SCENE.xml --spp N --seed S -o SAMPLES.npy [--cov COV.exr --sigma SIGMA.npy] [-D name=value]...
//! [--threads T]. SAMPLES.npy: float32 (H, W, N, 8) = (x, y, l_u, l_v, t, R, G, B), indexed by the pixel the sample
//! was drawn for; a sample the film rejects (non-finite) keeps its NaN/Inf radiance. The film bins a sample by its
//! position: where `px + u` rounds up to the pixel's far edge in f32 (u just below 1; ~1 in 10⁵ samples at 64 spp on
//! the helicopter) it lands in the next pixel, or off the film at the last column or row. SIGMA.npy: float64
//! (H, W, 5, 5).
use covtrace::frequency::buffer::CovarianceBuffer;
use covtrace::frequency::covariance::Covariance;
use covtrace::frequency::tracing::sample_space_of;
use covtrace::frequency::LocalFrame;
use covtrace::integrators::{RayStats, SamplingIntegrator};
use covtrace::math::Transform;
use covtrace::render::{camera_ray, with_threads};
use covtrace::scene::Scene;
use covtrace::sensors::Projection;
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Values per record: x, y, l_u, l_v, t, R, G, B.
const RECORD: usize = 8;

/// The records of every pixel of the crop window, row-major, `spp` per pixel in sample order.
fn dump(scene: &Scene, spp: u32, seed: u64, threads: usize) -> Result<Vec<f32>, String> {
    let integrator: &dyn SamplingIntegrator =
        scene.integrator.sampling().ok_or_else(|| format!("the scene's integrator has no per-ray estimator: {:?}", scene.integrator))?;
    let (off, size) = (scene.film.crop_offset, scene.film.crop_size);
    // As `render::render_blocks` seeds it.
    let mut sampler = scene.sampler.clone();
    sampler.set_seed(scene.sampler.seed().wrapping_add(seed));
    sampler.set_sample_count(spp);
    let to_camera: Option<Transform> = scene.sensor.to_world.single().map(|t| t.inverse());
    let radius = match &scene.sensor.projection {
        Projection::ThinLens(tl) => tl.aperture_radius,
        _ => 0.0,
    };
    let n_aov = integrator.aov_names().len();
    let row = size[0] as usize * spp as usize * RECORD;
    let mut out = vec![0.0f32; size[1] as usize * row];
    with_threads(threads, || {
        out.par_chunks_mut(row).enumerate().for_each(|(y, rec)| {
            let mut sampler = sampler.clone();
            let mut stats = RayStats::default();
            let mut aovs = vec![0.0f32; n_aov];
            for x in 0..size[0] as usize {
                let px = [off[0] as i64 + x as i64, off[1] as i64 + y as i64];
                for s in 0..spp {
                    sampler.start_pixel_sample([px[0] as u32, px[1] as u32], s);
                    let (pos, sray) = camera_ray(scene, &mut sampler, px);
                    let l = integrator.li(scene, &sray, &mut sampler, &mut stats, &mut aovs) * sray.weight;
                    let lens = match (&to_camera, radius > 0.0) {
                        (Some(t), true) => {
                            let o = t.point(sray.ray.o);
                            [o.x / radius, o.y / radius]
                        }
                        _ => [0.0, 0.0],
                    };
                    let c = l.to_array();
                    let i = (x * spp as usize + s as usize) * RECORD;
                    rec[i..i + RECORD].copy_from_slice(&[pos.x, pos.y, lens[0], lens[1], sray.ray.time, c[0], c[1], c[2]]);
                }
            }
        })
    })
    .map_err(|e| e.to_string())?;
    Ok(out)
}

/// Per pixel of the buffer, `Σ_s` (row-major 5×5), zero where the pixel has no sample space.
fn sigma_samples(scene: &Scene, buffer: &CovarianceBuffer) -> Vec<f64> {
    let (off, size) = (scene.film.crop_offset, scene.film.crop_size);
    let mut out = Vec::with_capacity(size[0] as usize * size[1] as usize * 25);
    for y in 0..size[1] {
        for x in 0..size[0] {
            let m = buffer.cov5(x, y);
            let s = sample_space_of(scene, [off[0] + x, off[1] + y])
                .map(|ss| ss.to_samples(&Covariance { m, frame: LocalFrame::from_z([0.0, 0.0, 1.0]) }))
                .unwrap_or([[0.0; 5]; 5]);
            out.extend(s.iter().flatten());
        }
    }
    out
}

/// Writes a little-endian `.npy` (format 1.0) of `shape` with dtype `descr` ("<f4", "<f8") from raw bytes.
fn write_npy(path: &Path, descr: &str, shape: &[usize], bytes: &[u8]) -> Result<(), String> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let tuple = if dims.len() == 1 { format!("{},", dims[0]) } else { dims.join(", ") };
    let mut header = format!("{{'descr': '{}', 'fortran_order': False, 'shape': ({}), }}", descr, tuple);
    // Magic (6) + version (2) + length (2) + header + '\n', padded to a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(|e| format!("{}: {}", path.display(), e))?);
    let io = |e: std::io::Error| format!("{}: {}", path.display(), e);
    f.write_all(b"\x93NUMPY\x01\x00").map_err(io)?;
    f.write_all(&(header.len() as u16).to_le_bytes()).map_err(io)?;
    f.write_all(header.as_bytes()).map_err(io)?;
    f.write_all(bytes).map_err(io)?;
    f.flush().map_err(io)
}

struct Args {
    scene: PathBuf,
    spp: u32,
    seed: u64,
    threads: usize,
    out: PathBuf,
    cov: Option<PathBuf>,
    sigma: Option<PathBuf>,
    defines: Vec<(String, String)>,
}

fn args() -> Result<Args, String> {
    let mut a = Args { scene: PathBuf::new(), spp: 0, seed: 0, threads: 0, out: PathBuf::new(), cov: None, sigma: None, defines: Vec::new() };
    let mut it = std::env::args().skip(1);
    let usage = "usage: sample_dump SCENE.xml --spp N --seed S -o SAMPLES.npy [--cov COV.exr --sigma SIGMA.npy] [-D name=value]... [--threads T]";
    while let Some(s) = it.next() {
        let mut val = || it.next().ok_or_else(|| format!("{} needs a value; {}", s, usage));
        match s.as_str() {
            "--spp" => a.spp = val()?.parse().map_err(|e| format!("--spp: {}", e))?,
            "--seed" => a.seed = val()?.parse().map_err(|e| format!("--seed: {}", e))?,
            "--threads" => a.threads = val()?.parse().map_err(|e| format!("--threads: {}", e))?,
            "-o" => a.out = val()?.into(),
            "--cov" => a.cov = Some(val()?.into()),
            "--sigma" => a.sigma = Some(val()?.into()),
            "-D" => {
                let d = val()?;
                let (k, v) = d.split_once('=').ok_or_else(|| format!("-D {}: expected name=value", d))?;
                a.defines.push((k.to_string(), v.to_string()));
            }
            _ if a.scene.as_os_str().is_empty() && !s.starts_with('-') => a.scene = s.into(),
            _ => return Err(format!("unknown argument '{}'; {}", s, usage)),
        }
    }
    if a.scene.as_os_str().is_empty() || a.spp == 0 || a.out.as_os_str().is_empty() || a.cov.is_some() != a.sigma.is_some() {
        return Err(usage.to_string());
    }
    Ok(a)
}

fn main() -> Result<(), String> {
    let a = args()?;
    let scene = covtrace::scene::load_file(&a.scene, &a.defines).map_err(|e| e.to_string())?;
    let size = scene.film.crop_size;
    let (w, h) = (size[0] as usize, size[1] as usize);
    if let (Some(cov), Some(sigma)) = (&a.cov, &a.sigma) {
        let img = covtrace::film::read_image(cov).map_err(|e| e.to_string())?;
        if [img.width, img.height] != size {
            return Err(format!("{}: {}×{} but the film's crop is {}×{}", cov.display(), img.width, img.height, w, h));
        }
        let buffer = CovarianceBuffer::from_image(&img, scene.film.crop_offset).map_err(|e| e.to_string())?;
        let s = sigma_samples(&scene, &buffer);
        let bytes: Vec<u8> = s.iter().flat_map(|v| v.to_le_bytes()).collect();
        write_npy(sigma, "<f8", &[h, w, 5, 5], &bytes)?;
    }
    let t0 = std::time::Instant::now();
    let rec = dump(&scene, a.spp, a.seed, a.threads)?;
    let bytes: Vec<u8> = rec.iter().flat_map(|v| v.to_le_bytes()).collect();
    write_npy(&a.out, "<f4", &[h, w, a.spp as usize, RECORD], &bytes)?;
    eprintln!("sample_dump: {}×{} px × {} spp in {:.1} s -> {}", w, h, a.spp, t0.elapsed().as_secs_f64(), a.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use covtrace::integrators::{NoProgress, RenderOptions};

    fn helicopter(w: u32, h: u32) -> Scene {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/fig5_11_helicopter.xml");
        covtrace::scene::load_file(&path, &[("width".into(), w.to_string()), ("height".into(), h.to_string())]).unwrap()
    }

    /// The records are the samples the film received: their per-pixel means equal the `path` render's pixels with
    /// the same spp and seed (box filter: each sample lands in its own pixel) to float precision, every record lies
    /// in its pixel, on the unit lens disk and in the shutter.
    #[test]
    fn the_records_average_to_the_rendered_image() {
        let scene = helicopter(32, 24);
        let (spp, seed) = (5u32, 3u64);
        let rec = dump(&scene, spp, seed, 2).unwrap();
        let res = scene.integrator.render(&scene, &RenderOptions { spp: Some(spp), time_budget: None, threads: 2, seed }, &NoProgress).unwrap();
        assert_eq!(res.rejected, 0);
        // Binned by film position, as the film bins them (a position rounded onto the far edge counts there).
        let (mut sum, mut count) = (vec![[0.0f64; 3]; 32 * 24], vec![0u32; 32 * 24]);
        let mut lens_r = 0.0f32;
        for (i, r) in rec.chunks(RECORD).enumerate() {
            let (x, y) = ((i / spp as usize) % 32, i / spp as usize / 32);
            assert!(r[0] >= x as f32 && r[0] <= x as f32 + 1.0 && r[1] >= y as f32 && r[1] <= y as f32 + 1.0, "sample in its pixel: {:?}", r);
            assert!(r[2].hypot(r[3]) <= 1.0 + 1e-4 && (0.0..=1.0).contains(&r[4]), "lens disk, shutter: {:?}", r);
            lens_r = lens_r.max(r[2].hypot(r[3]));
            let (fx, fy) = (r[0].floor() as usize, r[1].floor() as usize);
            if fx < 32 && fy < 24 {
                count[fy * 32 + fx] += 1;
                for c in 0..3 {
                    sum[fy * 32 + fx][c] += r[5 + c] as f64;
                }
            }
        }
        let (mut worst, mut lit) = (0.0f64, 0);
        for y in 0..24u32 {
            for x in 0..32u32 {
                let i = y as usize * 32 + x as usize;
                let px = res.image.pixel(x, y);
                for c in 0..3 {
                    let m = sum[i][c] / count[i].max(1) as f64;
                    worst = worst.max((m - px[c] as f64).abs() / (px[c] as f64).abs().max(1e-3));
                    lit += (px[c] > 0.0) as u32;
                }
            }
        }
        assert!(worst < 1e-5, "per-pixel means against the render: worst relative difference {worst}");
        assert!(lit > 32 * 24 * 3 / 2, "the image is mostly lit ({lit} channels)");
        assert!(lens_r > 0.9, "the lens disk is covered (largest radius {lens_r})");
    }

    /// The sample space the `Σ_s` output uses has the dump's lens units: a step of one aperture radius on the lens
    /// moves the ray by R on the lens plane and turns it by R/F (the thin lens keeps the in-focus point). The sign
    /// convention (camera-space x, y for both) is checked on rendered data by sample5d.py's shear check.
    #[test]
    fn the_dumped_lens_coordinates_are_the_sample_space_s() {
        let scene = helicopter(32, 24);
        let c = sample_space_of(&scene, [16, 12]).unwrap().matrix();
        let Projection::ThinLens(tl) = &scene.sensor.projection else { panic!("thin lens") };
        let (r, f) = (tl.aperture_radius as f64, tl.focus_distance as f64);
        // The lens columns: |δx| = R per aperture radius, |δθ| = R/F (central pixel: the probe axis is the lens axis).
        for col in [2usize, 3] {
            let dx = c[0][col].hypot(c[1][col]);
            let dth = c[2][col].hypot(c[3][col]);
            assert!((dx / r - 1.0).abs() < 1e-3, "column {col}: |δx| {dx} against R {r}");
            assert!((dth / (r / f) - 1.0).abs() < 2e-2, "column {col}: |δθ| {dth} against R/F {}", r / f);
        }
    }
}
