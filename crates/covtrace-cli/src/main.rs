//! `covtrace`: command-line front end. Parses arguments, draws progress, writes outputs;
//! all rendering lives in the library.
mod args;
mod progress;

use args::{Command, RenderArgs};
use covtrace::integrators::RenderOptions;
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
        Command::Info { scene, defines } => info(&scene, &defines),
        Command::Probe(a) => probe(&a),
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
    let scene = covtrace::scene::load_file(&a.scene, &a.defines).map_err(|e| e.to_string())?;
    let out = a.output.clone().unwrap_or_else(|| {
        let stem = a.scene.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "out".into());
        std::path::PathBuf::from(format!("{}.exr", stem))
    });
    covtrace::film::image_io::check_output_path(&out).map_err(|e| e.to_string())?;
    let opts = RenderOptions { spp: a.spp, time_budget: a.time, threads: a.threads, seed: a.seed };
    let bar = progress::Bar::new(!a.quiet, a.time);
    let res = scene.integrator.render(&scene, &opts, &bar).map_err(|e| e.to_string())?;
    covtrace::film::image_io::write_image_as(&out, &res.image, scene.film.component_format).map_err(|e| e.to_string())?;
    if !a.quiet {
        eprintln!(
            "covtrace: wrote {} ({}x{}, {} spp, {:.2} s, {:.2} Msamples/s, {} rejected samples)",
            out.display(),
            res.image.width,
            res.image.height,
            res.spp,
            res.seconds,
            res.samples as f64 / res.seconds.max(1e-9) / 1e6,
            res.rejected
        );
    }
    if let Some(json) = &a.json {
        let stats = serde_json::json!({
            "scene": a.scene.display().to_string(),
            "output": out.display().to_string(),
            "width": res.image.width,
            "height": res.image.height,
            "spp": res.spp,
            "wall_seconds": res.seconds,
            "load_seconds": scene.load_seconds,
            "samples": res.samples,
            "rays": res.rays,
            "rejected_samples": res.rejected,
            "seed": a.seed,
        });
        let text = serde_json::to_string_pretty(&stats).map_err(|e| e.to_string())?;
        covtrace::film::image_io::write_atomic(json, text.as_bytes()).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn probe(a: &args::ProbeArgs) -> Result<(), String> {
    let scene = covtrace::scene::load_file(&a.scene, &a.defines).map_err(|e| e.to_string())?;
    if let Some(p) = &a.png {
        covtrace::film::image_io::check_output_path(p).map_err(|e| e.to_string())?;
    }
    let opts = covtrace::probe::ProbeOptions { pixel: a.pixel, grid: a.grid, half_extent: a.extent, spp: a.spp, seed: a.seed, paths: a.paths };
    let res = covtrace::render::with_threads(a.threads, || covtrace::probe::probe(&scene, &opts))
        .map_err(|e| e.to_string())?
        .map_err(|e| e.to_string())?;
    print!("{}", res.report());
    if let Some(json) = &a.json {
        let text = serde_json::to_string_pretty(&res.to_json()).map_err(|e| e.to_string())?;
        covtrace::film::image_io::write_atomic(json, text.as_bytes()).map_err(|e| e.to_string())?;
    }
    if let Some(png) = &a.png {
        covtrace::probe::picture::write_spectrum_picture(png, &res).map_err(|e| e.to_string())?;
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
