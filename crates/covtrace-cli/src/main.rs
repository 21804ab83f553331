//! `covtrace`: command-line front end. Parses arguments, draws progress, writes outputs;
//! all rendering lives in the library.
mod args;
mod progress;

use args::{Command, RenderArgs};
use covtrace::integrators::{Integrator, RenderOptions};
use std::process::ExitCode;

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let cmd = match args::parse(&argv) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("covtrace: {}", e);
            eprintln!("{}", args::USAGE);
            return ExitCode::from(2);
        }
    };
    let result = match cmd {
        Command::Help => {
            println!("{}", args::USAGE);
            Ok(())
        }
        Command::Render(a) => render(&a),
        Command::Info(c) => info(&c.scene, &c.defines),
        Command::Probe(a) => probe(&a),
        Command::Covariance(a) => covariance(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("covtrace: error: {}", e);
            ExitCode::from(1)
        }
    }
}

fn render(a: &RenderArgs) -> Result<(), String> {
    let scene = covtrace::scene::load_file(&a.common.scene, &a.common.defines).map_err(|e| e.to_string())?;
    let out = a.output.clone().unwrap_or_else(|| {
        let stem = a.common.scene.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "out".into());
        std::path::PathBuf::from(format!("{}.exr", stem))
    });
    covtrace::film::image_io::check_output_path(&out).map_err(|e| e.to_string())?;
    let aov_pngs = a.aov_png.as_ref().map(|p| ["spp", "density", "filters"].map(|k| std::path::PathBuf::from(format!("{}_{}.png", p, k))));
    if let Some(paths) = &aov_pngs {
        for p in paths {
            covtrace::film::image_io::check_output_path(p).map_err(|e| e.to_string())?;
        }
    }
    if let Some(j) = &a.common.json {
        check_folder(j)?;
    }
    let opts = RenderOptions { spp: a.spp, time_budget: a.time, threads: a.common.threads, seed: a.common.seed };
    let bar = progress::Bar::new(!a.common.quiet, a.time);
    let res = if a.wavefront {
        let w = covtrace::integrators::wavefront::Wavefront::of(&*scene.integrator)
            .ok_or_else(|| format!("--wavefront: the scene's integrator is not path ({:?})", scene.integrator))?;
        w.render(&scene, &opts, &bar)
    } else {
        scene.integrator.render(&scene, &opts, &bar)
    }
    .map_err(|e| e.to_string())?;
    // The pictures before any file, so that an image without their channels writes nothing.
    let pictures = match &aov_pngs {
        Some(paths) => Some((paths, covtrace::integrators::covariance_adaptive::pictures::aov_pictures(&res.image).map_err(|e| format!("--aov-png: {}", e))?)),
        None => None,
    };
    covtrace::film::image_io::write_image_as(&out, &res.image, scene.film.component_format).map_err(|e| e.to_string())?;
    let mut aov_scales = serde_json::Value::Null;
    if let Some((paths, pics)) = pictures {
        for (p, img) in paths.iter().zip([&pics.spp, &pics.density, &pics.filters]) {
            covtrace::film::image_io::write_image(p, img).map_err(|e| e.to_string())?;
        }
        aov_scales = serde_json::json!({
            "spp_png": paths[0].display().to_string(),
            "spp_log_scale": [pics.spp_scale.lo, pics.spp_scale.hi],
            "density_png": paths[1].display().to_string(),
            "density_log_scale": [pics.density_scale.lo, pics.density_scale.hi],
            "filters_png": paths[2].display().to_string(),
            "filter_spacing": pics.spacing,
        });
        if !a.common.quiet {
            eprintln!(
                "covtrace: wrote {} (samples per pixel, log scale: black = {}, yellow = {:.0}), {} (predicted density, log scale: black = {}, yellow = {:.1}), {} (1-σ filter ellipses every {} pixels)",
                paths[0].display(),
                pics.spp_scale.lo,
                pics.spp_scale.hi,
                paths[1].display(),
                pics.density_scale.lo,
                pics.density_scale.hi,
                paths[2].display(),
                pics.spacing
            );
        }
    }
    if !a.common.quiet {
        let uniform = res.samples == res.spp as u64 * res.image.width as u64 * res.image.height as u64;
        let spp = if uniform { format!("{} spp", res.spp) } else { format!("{:.2} spp mean", res.spp_mean()) };
        eprintln!(
            "covtrace: wrote {} ({}x{}, {}, {:.2} s, {:.2} Msamples/s, {} rejected samples)",
            out.display(),
            res.image.width,
            res.image.height,
            spp,
            res.seconds,
            res.samples as f64 / res.seconds.max(1e-9) / 1e6,
            res.rejected
        );
    }
    if let Some(json) = &a.common.json {
        let stats = serde_json::json!({
            "scene": a.common.scene.display().to_string(),
            "output": out.display().to_string(),
            "width": res.image.width,
            "height": res.image.height,
            "spp": res.spp,
            "spp_mean": res.spp_mean(),
            "wall_seconds": res.seconds,
            "phases": res.phases.iter().map(|(k, v)| (k.to_string(), serde_json::json!(v))).collect::<serde_json::Map<_, _>>(),
            "load_seconds": scene.load_seconds,
            "samples": res.samples,
            "rays": res.rays,
            "rejected_samples": res.rejected,
            "seed": a.common.seed,
            "aov_pictures": aov_scales,
        });
        let text = serde_json::to_string_pretty(&stats).map_err(|e| e.to_string())?;
        covtrace::film::image_io::write_atomic(json, text.as_bytes()).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn probe(a: &args::ProbeArgs) -> Result<(), String> {
    let scene = covtrace::scene::load_file(&a.common.scene, &a.common.defines).map_err(|e| e.to_string())?;
    if let Some(p) = &a.png {
        covtrace::film::image_io::check_output_path(p).map_err(|e| e.to_string())?;
    }
    if let Some(j) = &a.common.json {
        check_folder(j)?;
    }
    use covtrace::frequency::grid::GridKind;
    let occlusion = match a.occlusion {
        args::GridChoice::None => None,
        args::GridChoice::Normal => Some((GridKind::Normal, a.occlusion_res)),
        args::GridChoice::Cone => Some((GridKind::Cone, a.occlusion_res)),
    };
    let opts = covtrace::probe::ProbeOptions {
        pixel: a.pixel,
        grid: a.grid,
        half_extent: a.extent,
        spp: a.spp,
        seed: a.common.seed,
        paths: a.paths,
        occlusion,
    };
    let res = covtrace::render::with_threads(a.common.threads, || covtrace::probe::probe(&scene, &opts))
        .map_err(|e| e.to_string())?
        .map_err(|e| e.to_string())?;
    print!("{}", res.report());
    if let Some(json) = &a.common.json {
        let text = serde_json::to_string_pretty(&res.to_json()).map_err(|e| e.to_string())?;
        covtrace::film::image_io::write_atomic(json, text.as_bytes()).map_err(|e| e.to_string())?;
    }
    if let Some(png) = &a.png {
        covtrace::probe::picture::write_spectrum_picture(png, &res).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Fails early if `path` could not be written (for files written after a long computation).
fn check_folder(path: &std::path::Path) -> Result<(), String> {
    covtrace::film::image_io::check_writable(path).map_err(|e| e.to_string())
}

/// The occlusion estimate chosen by `--grid`, and the seconds it took to build.
fn occlusion_field(
    a: &args::CovarianceArgs,
    scene: &covtrace::scene::Scene,
) -> Result<(Box<dyn covtrace::frequency::grid::OcclusionField>, f64), String> {
    use covtrace::frequency::grid::{build_occlusion_grid, GridKind, NoOcclusion};
    let kind = match a.grid {
        args::GridChoice::None => return Ok((Box::new(NoOcclusion), 0.0)),
        args::GridChoice::Normal => GridKind::Normal,
        args::GridChoice::Cone => GridKind::Cone,
    };
    let t0 = std::time::Instant::now();
    let grid = build_occlusion_grid(scene, kind, a.grid_res, a.common.seed).map_err(|e| e.to_string())?;
    Ok((Box::new(grid), t0.elapsed().as_secs_f64()))
}

fn covariance(a: &args::CovarianceArgs) -> Result<(), String> {
    use covtrace::film::image_io;
    use covtrace::frequency::{buffer, pictures};
    let scene = covtrace::scene::load_file(&a.common.scene, &a.common.defines).map_err(|e| e.to_string())?;
    image_io::check_output_path(&a.output).map_err(|e| e.to_string())?;
    let pngs = a.png_prefix.as_ref().map(|p| (format!("{}_angular.png", p), format!("{}_filters.png", p)));
    if let Some((ang, fil)) = &pngs {
        image_io::check_output_path(std::path::Path::new(ang)).map_err(|e| e.to_string())?;
        image_io::check_output_path(std::path::Path::new(fil)).map_err(|e| e.to_string())?;
    }
    if let Some(j) = &a.common.json {
        check_folder(j)?;
    }
    let t0 = std::time::Instant::now();
    let (occlusion, grid_seconds) =
        covtrace::render::with_threads(a.common.threads, || occlusion_field(a, &scene)).map_err(|e| e.to_string())??;
    let mut opts = buffer::SceneBufferOptions { paths: a.paths, seed: a.common.seed, threads: a.common.threads, ..Default::default() };
    if let Some(n) = a.diffuse_vertices {
        opts.tracer.diffuse_vertices = n;
    }
    if let Some(n) = a.chains {
        opts.tracer.chains_per_path = n;
    }
    opts.tracer.connect_at_cap = a.connect_at_cap;
    opts.tracer.share_camera_march = a.share_camera_march;
    opts.tracer.fuse_operators = a.fuse_operators;
    let bar = progress::Bar::new(!a.common.quiet, None);
    let buf = buffer::trace_scene(&scene, &*occlusion, &opts, &bar).map_err(|e| e.to_string())?;
    let seconds = t0.elapsed().as_secs_f64();
    image_io::write_image(&a.output, &buf.to_image()).map_err(|e| e.to_string())?;
    let mut picture_seconds = 0.0;
    if let Some((ang, fil)) = &pngs {
        let t1 = std::time::Instant::now();
        image_io::write_image(std::path::Path::new(ang), &pictures::angular_picture(&buf)).map_err(|e| e.to_string())?;
        let ropts = RenderOptions { spp: Some(a.png_spp), time_budget: None, threads: a.common.threads, seed: a.common.seed };
        let img = scene.integrator.render(&scene, &ropts, &covtrace::integrators::NoProgress).map_err(|e| e.to_string())?.image;
        let pic = pictures::filter_picture(&img, &buf, 16, [0.1, 1.0, 0.1]).map_err(|e| e.to_string())?;
        image_io::write_image(std::path::Path::new(fil), &pic).map_err(|e| e.to_string())?;
        picture_seconds = t1.elapsed().as_secs_f64();
    }
    let s = buf.stats;
    if !a.common.quiet {
        eprintln!(
            "covtrace: wrote {} ({}x{}, {} covariance paths per pixel, {} pixels with light; grid {:.2} s, tracing {:.2} s, total {:.2} s)",
            a.output.display(),
            buf.width,
            buf.height,
            a.paths,
            s.covered_pixels,
            grid_seconds,
            s.seconds,
            seconds
        );
        if let Some((ang, fil)) = &pngs {
            eprintln!("covtrace: wrote {} and {} ({} spp background, {:.2} s)", ang, fil, a.png_spp, picture_seconds);
        }
    }
    if let Some(json) = &a.common.json {
        let stats = serde_json::json!({
            "scene": a.common.scene.display().to_string(),
            "output": a.output.display().to_string(),
            "width": buf.width,
            "height": buf.height,
            "paths_per_pixel": a.paths,
            "grid": format!("{:?}", a.grid).to_lowercase(),
            "grid_res": a.grid_res,
            "grid_seconds": grid_seconds,
            "trace_seconds": s.seconds,
            "wall_seconds": seconds,
            "picture_seconds": picture_seconds,
            "load_seconds": scene.load_seconds,
            "paths": s.paths,
            "contributions": s.contributions,
            "covered_pixels": s.covered_pixels,
            "seed": a.common.seed,
        });
        let text = serde_json::to_string_pretty(&stats).map_err(|e| e.to_string())?;
        image_io::write_atomic(json, text.as_bytes()).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn info(scene: &std::path::Path, defines: &[(String, String)]) -> Result<(), String> {
    let s = covtrace::scene::load_file(scene, defines).map_err(|e| e.to_string())?;
    let g = s.geometry.stats();
    println!("scene        {}", scene.display());
    println!("load time    {:.3} s", s.load_seconds);
    println!("shapes       {}", g.shapes);
    println!("triangles    {}", g.triangles);
    println!("emitters     {}", s.emitters.len());
    println!("bsdfs        {}", s.bsdfs.len());
    println!("bvh          {} nodes, {:.1} MiB, built in {:.3} s", g.bvh_nodes, g.memory_bytes as f64 / (1 << 20) as f64, g.build_seconds);
    println!("film         {}x{} (crop {}x{} at {},{})", s.film.width, s.film.height, s.film.crop_size[0], s.film.crop_size[1], s.film.crop_offset[0], s.film.crop_offset[1]);
    println!("sampler      {} spp", s.sampler.sample_count());
    println!("integrator   {:?}", s.integrator);
    let b = s.geometry.bbox();
    println!("bounds       [{:.3}, {:.3}, {:.3}] - [{:.3}, {:.3}, {:.3}]", b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z);
    Ok(())
}
