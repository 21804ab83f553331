//! Command-line arguments, parsed by hand so that every mistake gets a precise message.
use std::path::PathBuf;

pub const USAGE: &str = "usage:
  covtrace render SCENE.xml [-o OUT.exr|OUT.png] [--spp N] [--time SECONDS] [--threads N]
                  [--seed N] [-D name=value]... [--json STATS.json] [--quiet]
                  [--aov-png PREFIX (covariance_adaptive: PREFIX_spp.png, _density.png, _filters.png)]
  covtrace info SCENE.xml [-D name=value]...
  covtrace probe SCENE.xml --pixel X,Y [--json OUT.json] [--png OUT.png] [-D name=value]...
                 [--grid N | --grid Nx,Ny,Ntheta,Nphi,Nt] [--spp N] [--seed N]
                 [--extent hx,hy,htheta,hphi,ht] [--paths N (covariance paths, 64; 0: no prediction)]
                 [--occlusion normal|cone|none (prediction's grid, normal)] [--occlusion-res R (64)]
                 [--threads N]
  covtrace covariance SCENE.xml -o COV.exr [--paths N] [--grid normal|cone|none] [--grid-res R]
                      [--png-prefix P] [--png-spp N] [--seed N] [--threads N] [-D name=value]...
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
    pub scene: PathBuf,
    pub output: PathBuf,
    pub paths: u32,
    pub grid: GridChoice,
    pub grid_res: u32,
    pub png_prefix: Option<String>,
    /// Samples per pixel of the image the filter ellipses are drawn over.
    pub png_spp: u32,
    pub seed: u64,
    pub threads: usize,
    pub defines: Vec<(String, String)>,
    pub json: Option<PathBuf>,
    pub quiet: bool,
}

fn parse_covariance<'a>(mut it: impl Iterator<Item = &'a String>) -> Result<CovarianceArgs, String> {
    let mut scene = None;
    let mut output = None;
    let mut a = CovarianceArgs {
        scene: PathBuf::new(),
        output: PathBuf::new(),
        paths: 10,
        grid: GridChoice::Normal,
        grid_res: 64,
        png_prefix: None,
        png_spp: 16,
        seed: 0,
        threads: 0,
        defines: Vec::new(),
        json: None,
        quiet: false,
    };
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "-o" | "--output" => output = Some(PathBuf::from(value(&mut it, arg)?)),
            "--paths" => {
                a.paths = number(value(&mut it, arg)?, arg, "a positive integer")?;
                if a.paths == 0 {
                    return Err("--paths must be at least 1".into());
                }
            }
            "--grid" => a.grid = grid_choice(value(&mut it, arg)?, arg)?,
            "--grid-res" => a.grid_res = grid_resolution(value(&mut it, arg)?, arg)?,
            "--png-prefix" => a.png_prefix = Some(value(&mut it, arg)?.to_string()),
            "--png-spp" => {
                a.png_spp = number(value(&mut it, arg)?, arg, "a positive integer")?;
                if a.png_spp == 0 {
                    return Err("--png-spp must be at least 1".into());
                }
            }
            "--seed" => a.seed = number(value(&mut it, arg)?, arg, "a non-negative integer")?,
            "--threads" => a.threads = number(value(&mut it, arg)?, arg, "a thread count")?,
            "-D" => a.defines.push(define(value(&mut it, arg)?)?),
            "--json" => a.json = Some(PathBuf::from(value(&mut it, arg)?)),
            "--quiet" | "-q" => a.quiet = true,
            s if s.starts_with("-D") && s.len() > 2 => a.defines.push(define(&s[2..])?),
            s if s.starts_with('-') => return Err(format!("unknown option '{}'", s)),
            s => {
                if scene.is_some() {
                    return Err(format!("more than one scene given ('{}')", s));
                }
                scene = Some(PathBuf::from(s));
            }
        }
    }
    a.scene = scene.ok_or("covariance needs a scene file")?;
    a.output = output.ok_or("covariance needs an output file: -o COV.exr")?;
    if !a.output.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr")) {
        return Err(format!("covariance writes OpenEXR: -o must end in .exr, got '{}'", a.output.display()));
    }
    Ok(a)
}

#[derive(Debug, PartialEq)]
pub struct ProbeArgs {
    pub scene: PathBuf,
    pub pixel: [u32; 2],
    pub json: Option<PathBuf>,
    pub png: Option<PathBuf>,
    pub defines: Vec<(String, String)>,
    pub grid: [usize; 5],
    pub extent: Option<[f64; 5]>,
    pub spp: u32,
    pub seed: u64,
    pub threads: usize,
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

fn parse_probe<'a>(mut it: impl Iterator<Item = &'a String>) -> Result<ProbeArgs, String> {
    let mut scene = None;
    let mut pixel = None;
    let mut a = ProbeArgs {
        scene: PathBuf::new(),
        pixel: [0, 0],
        json: None,
        png: None,
        defines: Vec::new(),
        grid: [8; 5],
        extent: None,
        spp: 4,
        seed: 0,
        threads: 0,
        paths: 64,
        occlusion: GridChoice::Normal,
        occlusion_res: 64,
    };
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--pixel" => pixel = Some(list::<u32, 2>(value(&mut it, arg)?, arg, "pixel coordinates X,Y")?),
            "--json" => a.json = Some(PathBuf::from(value(&mut it, arg)?)),
            "--png" => a.png = Some(PathBuf::from(value(&mut it, arg)?)),
            "--grid" => {
                let v = value(&mut it, arg)?;
                a.grid = if v.contains(',') {
                    list::<usize, 5>(v, arg, "grid sizes")?
                } else {
                    [number::<usize>(v, arg, "a grid size")?; 5]
                };
                if a.grid.iter().any(|&n| n == 0) {
                    return Err("--grid sizes must be at least 1".into());
                }
            }
            "--extent" => {
                let e = list::<f64, 5>(value(&mut it, arg)?, arg, "half extents")?;
                if e.iter().any(|h| !(h.is_finite() && *h > 0.0)) {
                    return Err(format!("--extent half extents must be positive, got {:?}", e));
                }
                a.extent = Some(e);
            }
            "--spp" => {
                a.spp = number(value(&mut it, arg)?, arg, "a positive integer")?;
                if a.spp == 0 {
                    return Err("--spp must be at least 1".into());
                }
            }
            "--seed" => a.seed = number(value(&mut it, arg)?, arg, "a non-negative integer")?,
            "--paths" => a.paths = number(value(&mut it, arg)?, arg, "a non-negative integer")?,
            "--occlusion" => a.occlusion = grid_choice(value(&mut it, arg)?, arg)?,
            "--occlusion-res" => a.occlusion_res = grid_resolution(value(&mut it, arg)?, arg)?,
            "--threads" => a.threads = number(value(&mut it, arg)?, arg, "a thread count")?,
            "-D" => a.defines.push(define(value(&mut it, arg)?)?),
            s if s.starts_with("-D") && s.len() > 2 => a.defines.push(define(&s[2..])?),
            s if s.starts_with('-') => return Err(format!("unknown option '{}'", s)),
            s => {
                if scene.is_some() {
                    return Err(format!("more than one scene given ('{}')", s));
                }
                scene = Some(PathBuf::from(s));
            }
        }
    }
    a.scene = scene.ok_or("probe needs a scene file")?;
    a.pixel = pixel.ok_or("probe needs --pixel X,Y")?;
    Ok(a)
}

#[derive(Debug, Default, PartialEq)]
pub struct RenderArgs {
    pub scene: PathBuf,
    pub output: Option<PathBuf>,
    pub spp: Option<u32>,
    pub time: Option<f64>,
    pub threads: usize,
    pub seed: u64,
    pub defines: Vec<(String, String)>,
    pub json: Option<PathBuf>,
    pub quiet: bool,
    /// Prefix of the AOV pictures of `covariance_adaptive`.
    pub aov_png: Option<String>,
}

#[derive(Debug, PartialEq)]
pub enum Command {
    Render(RenderArgs),
    Info { scene: PathBuf, defines: Vec<(String, String)> },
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

pub fn parse(argv: &[String]) -> Result<Command, String> {
    let mut it = argv.iter();
    let Some(cmd) = it.next() else { return Err("no command given".into()) };
    match cmd.as_str() {
        "help" | "--help" | "-h" => Ok(Command::Help),
        "render" => {
            let mut a = RenderArgs::default();
            let mut scene = None;
            while let Some(arg) = it.next() {
                match arg.as_str() {
                    "-o" | "--output" => a.output = Some(PathBuf::from(value(&mut it, arg)?)),
                    "--spp" => {
                        let n: u32 = number(value(&mut it, arg)?, arg, "a positive integer")?;
                        if n == 0 {
                            return Err("--spp must be at least 1".into());
                        }
                        a.spp = Some(n);
                    }
                    "--time" => {
                        let t: f64 = number(value(&mut it, arg)?, arg, "seconds")?;
                        if !(t > 0.0 && t.is_finite()) {
                            return Err(format!("--time must be a positive number of seconds, got {}", t));
                        }
                        a.time = Some(t);
                    }
                    "--threads" => a.threads = number(value(&mut it, arg)?, arg, "a thread count")?,
                    "--seed" => a.seed = number(value(&mut it, arg)?, arg, "a non-negative integer")?,
                    "-D" => a.defines.push(define(value(&mut it, arg)?)?),
                    "--json" => a.json = Some(PathBuf::from(value(&mut it, arg)?)),
                    "--aov-png" => a.aov_png = Some(value(&mut it, arg)?.to_string()),
                    "--quiet" | "-q" => a.quiet = true,
                    s if s.starts_with("-D") && s.len() > 2 => a.defines.push(define(&s[2..])?),
                    s if s.starts_with('-') => return Err(format!("unknown option '{}'", s)),
                    s => {
                        if scene.is_some() {
                            return Err(format!("more than one scene given ('{}')", s));
                        }
                        scene = Some(PathBuf::from(s));
                    }
                }
            }
            a.scene = scene.ok_or("render needs a scene file")?;
            Ok(Command::Render(a))
        }
        "info" => {
            let mut scene = None;
            let mut defines = Vec::new();
            while let Some(arg) = it.next() {
                match arg.as_str() {
                    "-D" => defines.push(define(value(&mut it, arg)?)?),
                    s if s.starts_with("-D") && s.len() > 2 => defines.push(define(&s[2..])?),
                    s if s.starts_with('-') => return Err(format!("unknown option '{}'", s)),
                    s => scene = Some(PathBuf::from(s)),
                }
            }
            Ok(Command::Info { scene: scene.ok_or("info needs a scene file")?, defines })
        }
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
        assert_eq!(a.scene, PathBuf::from("s.xml"));
        assert_eq!(a.output, Some(PathBuf::from("x.png")));
        assert_eq!((a.spp, a.threads, a.seed, a.quiet), (Some(8), 2, 3, true));
        assert_eq!(a.defines, vec![("a".into(), "1".into()), ("b".into(), "2".into())]);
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
    }
    #[test]
    fn probe_arguments() {
        let Command::Probe(a) = parse(&v("probe s.xml --pixel 3,4 --grid 16,1,16,1,8 --spp 2 --json j --png p -D a=1")).unwrap()
        else {
            panic!()
        };
        assert_eq!((a.pixel, a.grid, a.spp), ([3, 4], [16, 1, 16, 1, 8], 2));
        assert_eq!((a.json, a.png), (Some(PathBuf::from("j")), Some(PathBuf::from("p"))));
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
        assert_eq!((a.scene, a.output), (PathBuf::from("s.xml"), PathBuf::from("c.exr")));
        assert_eq!((a.paths, a.grid, a.grid_res, a.png_spp, a.seed, a.threads, a.quiet), (12, GridChoice::Cone, 100, 4, 5, 2, true));
        assert_eq!((a.png_prefix.as_deref(), a.json), (Some("p/x"), Some(PathBuf::from("j"))));
        assert_eq!(a.defines, vec![("a".into(), "1".into())]);
        let Command::Covariance(d) = parse(&v("covariance s.xml -o c.EXR")).unwrap() else { panic!() };
        assert_eq!((d.paths, d.grid, d.grid_res, d.png_prefix), (10, GridChoice::Normal, 64, None));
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
