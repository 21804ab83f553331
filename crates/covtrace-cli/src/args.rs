//! Command-line arguments, parsed by hand so that every mistake gets a precise message.
use std::path::PathBuf;

pub const USAGE: &str = "usage:
  covtrace render SCENE.xml [-o OUT.exr|OUT.png] [--spp N] [--time SECONDS] [--threads N (0: one per core; ≤ 1024)]
                  [--seed N] [-D name=value]... [--json STATS.json] [--quiet]
                  [--aov-png PREFIX (covariance_adaptive: PREFIX_spp.png, _density.png, _filters.png)]
                  [--wavefront (a top-level path integrator renders its paths in batches: same image)]
  covtrace info SCENE.xml [-D name=value]...
  covtrace probe SCENE.xml --pixel X,Y [--json OUT.json] [--png OUT.png] [-D name=value]...
                 [--grid N | --grid Nx,Ny,Ntheta,Nphi,Nt] [--spp N] [--seed N]
                 [--extent hx,hy,htheta,hphi,ht] [--paths N (covariance paths, 64; 0: no prediction)]
                 [--occlusion normal|cone|none (prediction's grid, normal)] [--occlusion-res R (64)]
                 [--threads N]
  covtrace covariance SCENE.xml -o COV.exr [--paths N] [--grid normal|cone|none] [--grid-res R]
                      [--png-prefix P] [--png-spp N] [--seed N] [--threads N] [-D name=value]...
                      [--diffuse-vertices N (paths stop after N diffuse vertices; 0: full paths)]
                      [--chains-per-path X (chains carried per path, sampled over the pixel by weight; 0: one per path)]
                      [--connect-at-cap (the cap's diffuse vertex gathers light by its emitter connection alone)]
                      [--share-camera-march (one occlusion march for a pixel's camera segments with the same end voxels)]
                      [--no-fuse-operators (the operators one by one, as before session 18; fused by default: one bound per diffuse vertex, area emission, segment and camera change of frame)]
                      [--json STATS.json] [--quiet]
  covtrace help";

fn grid_choice(v: &str, arg: &str) -> Result<GridChoice, String> {
    match v {
        "normal" => Ok(GridChoice::Normal),
        "cone" => Ok(GridChoice::Cone),
        "none" => Ok(GridChoice::None),
        other => Err(format!("{} expects normal, cone or none, got '{}'", arg, other)),
    }
}

fn grid_resolution(v: &str, arg: &str) -> Result<u32, String> {
    let r: u32 = number(v, arg, "a positive integer")?;
    if !(1..=1024).contains(&r) {
        return Err(format!("{} must be between 1 and 1024, got {}", arg, r));
    }
    Ok(r)
}

/// Occlusion grid of `covtrace covariance` (thesis §4.3.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GridChoice {
    Normal,
    Cone,
    /// No occlusion estimate (every segment unoccluded).
    None,
}

#[derive(Debug, PartialEq)]
pub struct CovarianceArgs {
    pub common: Common,
    pub output: PathBuf,
    pub paths: u32,
    pub grid: GridChoice,
    pub grid_res: u32,
    pub png_prefix: Option<String>,
    /// Samples per pixel of the image the filter ellipses are drawn over.
    pub png_spp: u32,
    /// `TracerOptions::diffuse_vertices` (None: the tracer's default).
    pub diffuse_vertices: Option<u32>,
    /// `TracerOptions::chains_per_path` (None: the tracer's default).
    pub chains: Option<f64>,
    /// `TracerOptions::connect_at_cap`.
    pub connect_at_cap: bool,
    /// `TracerOptions::share_camera_march`.
    pub share_camera_march: bool,
    /// `TracerOptions::fuse_operators`.
    pub fuse_operators: bool,
}

fn parse_covariance<'a>(it: impl Iterator<Item = &'a String>) -> Result<CovarianceArgs, String> {
    let (mut output, mut paths, mut grid, mut grid_res, mut png_prefix, mut png_spp) =
        (None, 10, GridChoice::Normal, 64, None, 16);
    let (mut diffuse_vertices, mut chains, mut connect_at_cap, mut share_camera_march, mut fuse_operators) = (None, None, false, false, true);
    let common = parse_options(it, "covariance", |arg, it| {
        match arg {
            "-o" | "--output" => output = Some(PathBuf::from(value(it, arg)?)),
            "--paths" => paths = at_least_one(value(it, arg)?, arg)?,
            "--grid" => grid = grid_choice(value(it, arg)?, arg)?,
            "--grid-res" => grid_res = grid_resolution(value(it, arg)?, arg)?,
            "--png-prefix" => png_prefix = Some(value(it, arg)?.to_string()),
            "--png-spp" => png_spp = at_least_one(value(it, arg)?, arg)?,
            "--connect-at-cap" => connect_at_cap = true,
            "--share-camera-march" => share_camera_march = true,
            "--fuse-operators" => fuse_operators = true,
            "--no-fuse-operators" => fuse_operators = false,
            "--diffuse-vertices" => diffuse_vertices = Some(number(value(it, arg)?, arg, "a non-negative integer")?),
            "--chains-per-path" => {
                let x: f64 = number(value(it, arg)?, arg, "a non-negative number")?;
                if !(x >= 0.0 && x.is_finite()) {
                    return Err(format!("{arg} expects a non-negative number, got {x}"));
                }
                chains = Some(x)
            }
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    let output = output.ok_or("covariance needs an output file: -o COV.exr")?;
    if !output.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr")) {
        return Err(format!("covariance writes OpenEXR: -o must end in .exr, got '{}'", output.display()));
    }
    Ok(CovarianceArgs { common, output, paths, grid, grid_res, png_prefix, png_spp, diffuse_vertices, chains, connect_at_cap, share_camera_march, fuse_operators })
}

#[derive(Debug, PartialEq)]
pub struct ProbeArgs {
    pub common: Common,
    pub pixel: [u32; 2],
    pub png: Option<PathBuf>,
    pub grid: [usize; 5],
    pub extent: Option<[f64; 5]>,
    pub spp: u32,
    /// Covariance paths traced for the prediction (0: measurement only).
    pub paths: u32,
    /// Occlusion grid of the prediction and its resolution (as `covariance --grid/--grid-res`).
    pub occlusion: GridChoice,
    pub occlusion_res: u32,
}

fn list<T: std::str::FromStr + Copy, const N: usize>(s: &str, flag: &str, what: &str) -> Result<[T; N], String> {
    let parts: Vec<&str> = s.split(',').map(|p| p.trim()).collect();
    if parts.len() != N {
        return Err(format!("{} expects {} comma-separated {}, got '{}'", flag, N, what, s));
    }
    let mut out = Vec::with_capacity(N);
    for p in parts {
        out.push(number::<T>(p, flag, what)?);
    }
    out.try_into().map_err(|_| format!("{} expects {} values", flag, N))
}

fn parse_probe<'a>(it: impl Iterator<Item = &'a String>) -> Result<ProbeArgs, String> {
    let mut pixel = None;
    let (mut png, mut grid, mut extent, mut spp, mut paths, mut occlusion, mut occlusion_res) =
        (None, [8; 5], None, 4, 64, GridChoice::Normal, 64);
    let common = parse_options(it, "probe", |arg, it| {
        match arg {
            "--pixel" => pixel = Some(list::<u32, 2>(value(it, arg)?, arg, "pixel coordinates X,Y")?),
            "--png" => png = Some(PathBuf::from(value(it, arg)?)),
            "--grid" => {
                let v = value(it, arg)?;
                grid = if v.contains(',') { list::<usize, 5>(v, arg, "grid sizes")? } else { [number::<usize>(v, arg, "a grid size")?; 5] };
                if grid.iter().any(|&n| n == 0) {
                    return Err("--grid sizes must be at least 1".into());
                }
            }
            "--extent" => {
                let e = list::<f64, 5>(value(it, arg)?, arg, "half extents")?;
                if e.iter().any(|h| !(h.is_finite() && *h > 0.0)) {
                    return Err(format!("--extent half extents must be positive, got {:?}", e));
                }
                extent = Some(e);
            }
            "--spp" => spp = at_least_one(value(it, arg)?, arg)?,
            "--paths" => paths = number(value(it, arg)?, arg, "a non-negative integer")?,
            "--occlusion" => occlusion = grid_choice(value(it, arg)?, arg)?,
            "--occlusion-res" => occlusion_res = grid_resolution(value(it, arg)?, arg)?,
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    let pixel = pixel.ok_or("probe needs --pixel X,Y")?;
    Ok(ProbeArgs { common, pixel, png, grid, extent, spp, paths, occlusion, occlusion_res })
}

#[derive(Debug, Default, PartialEq)]
pub struct RenderArgs {
    pub common: Common,
    pub output: Option<PathBuf>,
    pub spp: Option<u32>,
    pub time: Option<f64>,
    /// Prefix of the AOV pictures of `covariance_adaptive`.
    pub aov_png: Option<String>,
    /// Render a top-level `path` with its batched form (`integrators::wavefront`).
    pub wavefront: bool,
}

fn parse_render<'a>(it: impl Iterator<Item = &'a String>) -> Result<RenderArgs, String> {
    let (mut output, mut spp, mut time, mut aov_png, mut wavefront) = (None, None, None, None, false);
    let common = parse_options(it, "render", |arg, it| {
        match arg {
            "-o" | "--output" => output = Some(PathBuf::from(value(it, arg)?)),
            "--spp" => spp = Some(at_least_one(value(it, arg)?, arg)?),
            "--time" => {
                let t: f64 = number(value(it, arg)?, arg, "seconds")?;
                if !(t > 0.0 && t.is_finite()) {
                    return Err(format!("--time must be a positive number of seconds, got {}", t));
                }
                time = Some(t);
            }
            "--aov-png" => aov_png = Some(value(it, arg)?.to_string()),
            "--wavefront" => wavefront = true,
            _ => return Ok(false),
        }
        Ok(true)
    })?;
    Ok(RenderArgs { common, output, spp, time, aov_png, wavefront })
}

#[derive(Debug, PartialEq)]
pub enum Command {
    Render(RenderArgs),
    Info(Common),
    Probe(ProbeArgs),
    Covariance(CovarianceArgs),
    Help,
}

fn value<'a>(it: &mut impl Iterator<Item = &'a String>, flag: &str) -> Result<&'a str, String> {
    it.next().map(|s| s.as_str()).ok_or_else(|| format!("{} needs a value", flag))
}

fn number<T: std::str::FromStr>(s: &str, flag: &str, what: &str) -> Result<T, String> {
    s.parse().map_err(|_| format!("{} expects {}, got '{}'", flag, what, s))
}

fn define(s: &str) -> Result<(String, String), String> {
    match s.split_once('=') {
        Some((k, v)) if !k.is_empty() => Ok((k.to_string(), v.to_string())),
        _ => Err(format!("-D expects name=value, got '{}'", s)),
    }
}

/// Options every command takes: the scene, `-D name=value`, `--threads`, `--seed`, `--json`, `--quiet`.
#[derive(Debug, Default, PartialEq)]
pub struct Common {
    pub scene: PathBuf,
    pub threads: usize,
    pub seed: u64,
    pub defines: Vec<(String, String)>,
    pub json: Option<PathBuf>,
    pub quiet: bool,
}

/// Parses `it`: `own` takes the command's own options (true when it knew `arg`), the rest are `Common`.
fn parse_options<'a, I: Iterator<Item = &'a String>>(
    mut it: I,
    command: &str,
    mut own: impl FnMut(&str, &mut I) -> Result<bool, String>,
) -> Result<Common, String> {
    let mut c = Common::default();
    let mut scene = None;
    while let Some(arg) = it.next() {
        if own(arg, &mut it)? {
            continue;
        }
        match arg.as_str() {
            "--threads" => c.threads = thread_count(value(&mut it, arg)?, arg)?,
            "--seed" => c.seed = number(value(&mut it, arg)?, arg, "a non-negative integer")?,
            "-D" => c.defines.push(define(value(&mut it, arg)?)?),
            "--json" => c.json = Some(PathBuf::from(value(&mut it, arg)?)),
            "--quiet" | "-q" => c.quiet = true,
            s if s.starts_with("-D") && s.len() > 2 => c.defines.push(define(&s[2..])?),
            s if s.starts_with('-') => return Err(format!("unknown option '{}'", s)),
            s => {
                if scene.is_some() {
                    return Err(format!("more than one scene given ('{}')", s));
                }
                scene = Some(PathBuf::from(s));
            }
        }
    }
    c.scene = scene.ok_or_else(|| format!("{} needs a scene file", command))?;
    Ok(c)
}

/// Most worker threads `--threads` takes (0: one per core): a pool of 100000 did not start in a minute.
const MAX_THREADS: usize = 1024;

fn thread_count(v: &str, flag: &str) -> Result<usize, String> {
    let n: usize = number(v, flag, "a thread count (0: one per core)")?;
    if n > MAX_THREADS {
        return Err(format!("{} must be at most {} (0: one per core), got {}", flag, MAX_THREADS, n));
    }
    Ok(n)
}

fn at_least_one<T: std::str::FromStr + PartialEq + From<u8>>(v: &str, flag: &str) -> Result<T, String> {
    let n: T = number(v, flag, "a positive integer")?;
    if n == T::from(0) {
        return Err(format!("{} must be at least 1", flag));
    }
    Ok(n)
}

pub fn parse(argv: &[String]) -> Result<Command, String> {
    let mut it = argv.iter();
    let Some(cmd) = it.next() else { return Err("no command given".into()) };
    match cmd.as_str() {
        "help" | "--help" | "-h" => Ok(Command::Help),
        "render" => Ok(Command::Render(parse_render(it)?)),
        "info" => Ok(Command::Info(parse_options(it, "info", |_, _| Ok(false))?)),
        "probe" => Ok(Command::Probe(parse_probe(it)?)),
        "covariance" => Ok(Command::Covariance(parse_covariance(it)?)),
        other => Err(format!("unknown command '{}'", other)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    fn v(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }
    #[test]
    fn render_arguments() {
        let Command::Render(a) = parse(&v("render s.xml -o x.png --spp 8 --threads 2 --seed 3 -D a=1 -Db=2 --json j --quiet")).unwrap()
        else {
            panic!()
        };
        assert_eq!(a.common.scene, PathBuf::from("s.xml"));
        assert_eq!(a.output, Some(PathBuf::from("x.png")));
        assert_eq!((a.spp, a.common.threads, a.common.seed, a.common.quiet), (Some(8), 2, 3, true));
        assert_eq!(a.common.defines, vec![("a".into(), "1".into()), ("b".into(), "2".into())]);
        assert!(!a.wavefront);
        let Command::Render(a) = parse(&v("render s.xml --wavefront --spp 2")).unwrap() else { panic!() };
        assert!(a.wavefront && a.spp == Some(2));
    }
    #[test]
    fn bad_arguments_are_explained() {
        assert!(parse(&v("render s.xml --spp 0")).unwrap_err().contains("at least 1"));
        assert!(parse(&v("render s.xml --spp x")).unwrap_err().contains("positive integer"));
        assert!(parse(&v("render s.xml --time -1")).unwrap_err().contains("positive"));
        assert!(parse(&v("render s.xml -D novalue")).unwrap_err().contains("name=value"));
        assert!(parse(&v("render")).unwrap_err().contains("scene"));
        assert!(parse(&v("render a.xml --bogus")).unwrap_err().contains("--bogus"));
        assert!(parse(&v("frobnicate")).unwrap_err().contains("frobnicate"));
        assert!(parse(&v("render s.xml --threads 100000")).unwrap_err().contains("at most 1024"));
        assert!(parse(&v("render s.xml --threads -1")).unwrap_err().contains("thread count"));
        let Command::Render(a) = parse(&v("render s.xml --threads 0")).unwrap() else { panic!() };
        assert_eq!(a.common.threads, 0, "0: one per core");
    }
    #[test]
    fn probe_arguments() {
        let Command::Probe(a) = parse(&v("probe s.xml --pixel 3,4 --grid 16,1,16,1,8 --spp 2 --json j --png p -D a=1")).unwrap()
        else {
            panic!()
        };
        assert_eq!((a.pixel, a.grid, a.spp), ([3, 4], [16, 1, 16, 1, 8], 2));
        assert_eq!((a.common.json, a.png), (Some(PathBuf::from("j")), Some(PathBuf::from("p"))));
        let Command::Probe(b) = parse(&v("probe s.xml --pixel 0,0 --grid 8 --extent 1,1,0.1,0.1,0.5")).unwrap() else { panic!() };
        assert_eq!((b.grid, b.extent), ([8; 5], Some([1.0, 1.0, 0.1, 0.1, 0.5])));
        assert!(parse(&v("probe s.xml")).unwrap_err().contains("--pixel"));
        assert!(parse(&v("probe s.xml --pixel 3")).unwrap_err().contains("X,Y"));
        assert!(parse(&v("probe s.xml --pixel 1,2 --grid 0")).unwrap_err().contains("at least 1"));
        assert!(parse(&v("probe s.xml --pixel 1,2 --extent 1,1,1,1,-1")).unwrap_err().contains("positive"));
        assert_eq!((b.occlusion, b.occlusion_res), (GridChoice::Normal, 64));
        let Command::Probe(c) = parse(&v("probe s.xml --pixel 0,0 --occlusion cone --occlusion-res 32")).unwrap() else { panic!() };
        assert_eq!((c.occlusion, c.occlusion_res), (GridChoice::Cone, 32));
        assert!(parse(&v("probe s.xml --pixel 1,2 --occlusion voxels")).unwrap_err().contains("normal, cone or none"));
        assert!(parse(&v("probe s.xml --pixel 1,2 --occlusion-res 0")).unwrap_err().contains("between 1 and 1024"));
    }
    #[test]
    fn covariance_arguments() {
        let Command::Covariance(a) = parse(&v(
            "covariance s.xml -o c.exr --paths 12 --grid cone --grid-res 100 --png-prefix p/x --png-spp 4 --seed 5 --threads 2 -D a=1 --json j -q",
        ))
        .unwrap() else {
            panic!()
        };
        assert_eq!((a.common.scene, a.output), (PathBuf::from("s.xml"), PathBuf::from("c.exr")));
        assert_eq!((a.paths, a.grid, a.grid_res, a.png_spp, a.common.seed, a.common.threads, a.common.quiet), (12, GridChoice::Cone, 100, 4, 5, 2, true));
        assert_eq!((a.png_prefix.as_deref(), a.common.json), (Some("p/x"), Some(PathBuf::from("j"))));
        assert_eq!(a.common.defines, vec![("a".into(), "1".into())]);
        let Command::Covariance(d) = parse(&v("covariance s.xml -o c.EXR")).unwrap() else { panic!() };
        assert_eq!((d.paths, d.grid, d.grid_res, d.png_prefix, d.diffuse_vertices), (10, GridChoice::Normal, 64, None, None));
        let Command::Covariance(f) = parse(&v("covariance s.xml -o c.exr --diffuse-vertices 0")).unwrap() else { panic!() };
        assert_eq!((f.diffuse_vertices, f.chains, f.connect_at_cap, f.share_camera_march), (Some(0), None, false, false));
        let Command::Covariance(f) = parse(&v("covariance s.xml -o c.exr --connect-at-cap --share-camera-march")).unwrap() else { panic!() };
        assert!(f.connect_at_cap && f.share_camera_march);
        assert!(f.fuse_operators, "the operators are fused by default");
        let Command::Covariance(f) = parse(&v("covariance s.xml -o c.exr --no-fuse-operators")).unwrap() else { panic!() };
        assert!(!f.fuse_operators && !f.share_camera_march);
        let Command::Covariance(c) = parse(&v("covariance s.xml -o c.exr --chains-per-path 0.4")).unwrap() else { panic!() };
        assert_eq!(c.chains, Some(0.4));
        assert!(parse(&v("covariance s.xml -o c.exr --chains-per-path -1")).unwrap_err().contains("non-negative number"));
        assert!(parse(&v("covariance s.xml -o c.exr --diffuse-vertices -1")).unwrap_err().contains("non-negative integer"));
        let Command::Covariance(g) = parse(&v("covariance s.xml -o c.exr --grid cone")).unwrap() else { panic!() };
        assert_eq!(g.grid, GridChoice::Cone);
        let Command::Covariance(n) = parse(&v("covariance s.xml -o c.exr --grid none")).unwrap() else { panic!() };
        assert_eq!(n.grid, GridChoice::None);
        assert!(parse(&v("covariance s.xml")).unwrap_err().contains("-o COV.exr"));
        assert!(parse(&v("covariance -o c.exr")).unwrap_err().contains("scene"));
        assert!(parse(&v("covariance s.xml -o c.png")).unwrap_err().contains(".exr"));
        assert!(parse(&v("covariance s.xml -o c.exr --paths 0")).unwrap_err().contains("at least 1"));
        assert!(parse(&v("covariance s.xml -o c.exr --paths many")).unwrap_err().contains("positive integer"));
        assert!(parse(&v("covariance s.xml -o c.exr --grid voxel")).unwrap_err().contains("normal, cone or none"));
        assert!(parse(&v("covariance s.xml -o c.exr --grid-res 0")).unwrap_err().contains("between 1 and 1024"));
        assert!(parse(&v("covariance s.xml -o c.exr --grid-res")).unwrap_err().contains("needs a value"));
        assert!(parse(&v("covariance s.xml -o c.exr --frobnicate")).unwrap_err().contains("--frobnicate"));
    }
}
