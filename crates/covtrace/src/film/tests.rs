use super::image_io::encode_srgb8;
use super::*;
use crate::error::SourceLoc;
use crate::math::{rgb, vec2, Color};
use crate::scene::props::{Child, Node, Prop, Value};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn shared_dir() -> PathBuf {
    match std::env::var("COVTRACE_SHARED") {
        Ok(p) => PathBuf::from(p),
        Err(_) => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared"),
    }
}

fn textures() -> Option<PathBuf> {
    let d = shared_dir().join("scenes/mitsuba-data/common/textures");
    if d.is_dir() {
        Some(d)
    } else {
        println!("skipping: {} not found", d.display());
        None
    }
}

/// A fresh empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("covtrace-film-{}-{}", std::process::id(), name));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn loc(line: u32) -> SourceLoc {
    SourceLoc { file: Arc::new(PathBuf::from("scene.xml")), line, col: 1 }
}

fn node(tag: &str, plugin: &str, props: Vec<(&str, Value)>) -> Node {
    let mut n = Node::new(tag, plugin, loc(10));
    for (i, (k, v)) in props.into_iter().enumerate() {
        n.props.push(Prop::new(k, v, loc(11 + i as u32)));
    }
    n
}

/// Small deterministic generator for test positions (SplitMix64).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn all_filters() -> Vec<RFilter> {
    vec![
        RFilter::Box { radius: 0.5 },
        RFilter::Box { radius: 1.3 },
        RFilter::Tent { radius: 1.0 },
        RFilter::Tent { radius: 2.5 },
        RFilter::default(),
        rfilters::gaussian::new(1.0),
        RFilter::Mitchell { b: 1.0 / 3.0, c: 1.0 / 3.0, radius: 2.0 },
        RFilter::Mitchell { b: 0.0, c: 0.5, radius: 3.0 },
    ]
}

fn erf(x: f64) -> f64 {
    // Maclaurin series; converges for all x, accurate to ~1e-13 for |x| < 3.
    let mut sum = 0.0;
    let mut term = x; // (-1)^n x^(2n+1) / n!
    for n in 0..100 {
        sum += term / (2 * n + 1) as f64;
        term *= -x * x / (n + 1) as f64;
    }
    sum * 2.0 / std::f64::consts::PI.sqrt()
}

#[test]
fn filter_integrals_match_closed_forms() {
    for f in all_filters() {
        let expected = match f {
            RFilter::Box { radius } => 2.0 * radius as f64,
            RFilter::Tent { radius } => radius as f64,
            // The Mitchell-Netravali cubic integrates to 1 over [-2, 2] for every B, C.
            RFilter::Mitchell { radius, .. } => radius as f64 / 2.0,
            RFilter::Gaussian { stddev, radius } => {
                let (s, r) = (stddev as f64, radius as f64);
                s * (2.0 * std::f64::consts::PI).sqrt() * erf(r / (s * 2f64.sqrt()))
                    - 2.0 * r * (-r * r / (2.0 * s * s)).exp()
            }
        };
        assert!((f.integral() / expected - 1.0).abs() < 1e-5, "{:?}: {} vs {}", f, f.integral(), expected);
        // Normalised by the closed form, eval integrates to one (midpoint rule on 200k cells over
        // a range wider than the support).
        let (r, n) = (f.radius() as f64 + 0.25, 200_000);
        let h = 2.0 * r / n as f64;
        let s: f64 = (0..n).map(|i| f.eval((-r + (i as f64 + 0.5) * h) as f32) as f64 * h).sum::<f64>() / expected;
        assert!((s - 1.0).abs() < 1e-4, "{:?}: normalised integral {}", f, s);
        assert_eq!(f.eval(f.radius() + 1e-3), 0.0, "{:?} nonzero outside its radius", f);
    }
}

#[test]
fn filter_shapes() {
    // Mitchell-Netravali with B = C = 1/3: (6 - 2B)/6 at 0, zero at +-2 and a negative lobe
    // around 1.5 (value from the formula: (-B-6C)x^3 + (6B+30C)x^2 + (-12B-48C)x + 8B+24C, / 6).
    let m = RFilter::Mitchell { b: 1.0 / 3.0, c: 1.0 / 3.0, radius: 2.0 };
    assert!((m.eval(0.0) - 8.0 / 9.0).abs() < 1e-6);
    let x = 1.5f64;
    let (b, c) = (1.0 / 3.0, 1.0 / 3.0);
    let lobe =
        ((-b - 6.0 * c) * x * x * x + (6.0 * b + 30.0 * c) * x * x + (-12.0 * b - 48.0 * c) * x + 8.0 * b + 24.0 * c)
            / 6.0;
    assert!(lobe < 0.0);
    assert!((m.eval(1.5) as f64 - lobe).abs() < 1e-6 && (m.eval(-1.5) as f64 - lobe).abs() < 1e-6);
    // Gaussian: Mitsuba's windowed form, radius 4 stddev.
    let g = RFilter::default();
    assert_eq!(g, RFilter::Gaussian { stddev: 0.5, radius: 2.0 });
    // exp(-x^2 / (2 stddev^2)) - exp(-r^2 / (2 stddev^2)) at x = 0.5: exp(-0.5) - exp(-8).
    let expect = (-0.5f64).exp() - (-8.0f64).exp();
    assert!((g.eval(0.5) as f64 - expect).abs() < 1e-6);
    assert_eq!(RFilter::Tent { radius: 2.0 }.eval(1.0), 0.5);
}

#[test]
fn rfilter_from_node_defaults_and_errors() {
    let f = RFilter::from_node(&node("rfilter", "box", vec![])).unwrap();
    assert_eq!(f, RFilter::Box { radius: 0.5 });
    let f = RFilter::from_node(&node("rfilter", "tent", vec![])).unwrap();
    assert_eq!(f, RFilter::Tent { radius: 1.0 });
    let f = RFilter::from_node(&node("rfilter", "gaussian", vec![("stddev", Value::Float(0.25))])).unwrap();
    assert_eq!(f, RFilter::Gaussian { stddev: 0.25, radius: 1.0 });
    let f = RFilter::from_node(&node("rfilter", "mitchell", vec![("B", Value::Float(0.5))])).unwrap();
    assert_eq!(f, RFilter::Mitchell { b: 0.5, c: 1.0 / 3.0, radius: 2.0 });
    let e = RFilter::from_node(&node("rfilter", "lanczos", vec![])).unwrap_err();
    assert!(e.msg.contains("lanczos") && e.msg.contains("box, tent, gaussian, mitchell"), "{}", e);
    assert_eq!(e.loc.unwrap().line, 10);
    let e = RFilter::from_node(&node("rfilter", "box", vec![("radius", Value::Float(-1.0))])).unwrap_err();
    assert_eq!(e.loc.unwrap().line, 11);
    let e = RFilter::from_node(&node("rfilter", "gaussian", vec![("radius", Value::Float(1.0))])).unwrap_err();
    assert!(e.msg.contains("radius"), "{}", e);
}

/// Puts (pos, value) samples through blocks of `tile` pixels, each sample into the block whose
/// interior contains it, and develops.
fn splat(film: &Film, samples: &[Sample], tile: u32) -> Image {
    for (off, size) in film.tiles(tile) {
        let mut b = film.block(off, size);
        let (x0, y0) = (b.offset[0] as f32, b.offset[1] as f32);
        let (x1, y1) = (x0 + b.size[0] as f32, y0 + b.size[1] as f32);
        for (p, c, e) in samples {
            if p.x >= x0 && p.x < x1 && p.y >= y0 && p.y < y1 {
                b.put(*p, *c, e);
            }
        }
        film.put_block(&b);
    }
    film.develop()
}

type Vec2f = crate::math::Vec2;
type Sample = (Vec2f, Color, Vec<f32>);

#[test]
fn box_filter_develops_to_the_pixel_average() {
    let film = Film::new(5, 4, RFilter::Box { radius: 0.5 });
    let mut rng = Rng(1);
    let mut samples = Vec::new();
    let mut sums = vec![[0f64; 4]; 20];
    for _ in 0..400 {
        let p = vec2((rng.next() * 5.0) as f32, (rng.next() * 4.0) as f32);
        let c = rgb(rng.next() as f32, (rng.next() * 10.0) as f32, -(rng.next() as f32));
        let s = &mut sums[p.y as usize * 5 + p.x as usize];
        s[0] += c.r as f64;
        s[1] += c.g as f64;
        s[2] += c.b as f64;
        s[3] += 1.0;
        samples.push((p, c, vec![]));
    }
    // Samples exactly on pixel edges belong to the pixel to their right / below.
    samples.push((vec2(2.0, 1.0), rgb(100.0, 0.0, 0.0), vec![]));
    sums[5 + 2][0] += 100.0;
    sums[5 + 2][3] += 1.0;
    let img = splat(&film, &samples, 2);
    assert_eq!((img.width, img.height, img.channels.clone()), (5, 4, vec!["R".to_string(), "G".into(), "B".into()]));
    for (i, s) in sums.iter().enumerate() {
        for c in 0..3 {
            let expect = s[c] / s[3];
            let got = img.data[i * 3 + c] as f64;
            assert!((got - expect).abs() <= 1e-5 * (1.0 + expect.abs()), "pixel {} ch {}: {} vs {}", i, c, got, expect);
        }
    }
}

#[test]
fn constant_radiance_develops_to_the_constant_with_any_filter() {
    for f in all_filters() {
        let mut film = Film::new(19, 13, f);
        film.set_extra_channels(vec!["depth".into(), "nn.X".into()]);
        let mut rng = Rng(7);
        let mut samples = Vec::new();
        for y in 0..13 {
            for x in 0..19 {
                for _ in 0..16 {
                    let p = vec2((x as f64 + rng.next()) as f32, (y as f64 + rng.next()) as f32);
                    samples.push((p, rgb(0.25, 2.0, 7.5), vec![3.5, -0.75]));
                }
            }
        }
        let img = splat(&film, &samples, 8);
        assert_eq!(img.channels, vec!["R", "G", "B", "depth", "nn.X"]);
        for px in img.data.chunks_exact(5) {
            for (v, e) in px.iter().zip([0.25f32, 2.0, 7.5, 3.5, -0.75]) {
                assert!((v - e).abs() < 2e-5 * e.abs().max(1.0), "{:?}: {:?}", f, px);
            }
        }
    }
}

/// Reference: every pixel's weighted mean over all samples, by brute force.
#[test]
fn tiled_splatting_matches_brute_force_filtering() {
    for f in all_filters() {
        let (w, h) = (11u32, 9u32);
        let film = Film::new(w, h, f);
        let mut rng = Rng(3);
        let samples: Vec<_> = (0..900)
            .map(|_| {
                let p = vec2((rng.next() * w as f64) as f32, (rng.next() * h as f64) as f32);
                (p, rgb(rng.next() as f32, 1.0 + rng.next() as f32, 0.5), vec![])
            })
            .collect();
        let img = splat(&film, &samples, 4);
        let r = f.radius() as f64;
        for j in 0..h {
            for i in 0..w {
                let (cx, cy) = (i as f64 + 0.5, j as f64 + 0.5);
                let (mut sw, mut sr, mut sg) = (0.0, 0.0, 0.0);
                for (p, c, _) in &samples {
                    let (dx, dy) = (cx - p.x as f64, cy - p.y as f64);
                    if dx.abs() < r && dy.abs() < r {
                        let wt = f.eval(dx as f32) as f64 * f.eval(dy as f32) as f64;
                        sw += wt;
                        sr += wt * c.r as f64;
                        sg += wt * c.g as f64;
                    }
                }
                let px = img.pixel(i, j);
                assert!((px[0] as f64 - sr / sw).abs() < 1e-4, "{:?} ({}, {}): {} vs {}", f, i, j, px[0], sr / sw);
                assert!((px[1] as f64 - sg / sw).abs() < 1e-4, "{:?} ({}, {})", f, i, j);
            }
        }
    }
}

#[test]
fn non_finite_samples_are_rejected_and_counted() {
    let mut film = Film::new(4, 4, RFilter::Tent { radius: 1.0 });
    film.set_extra_channels(vec!["depth".into()]);
    let mut b = film.block([0, 0], [4, 4]);
    assert!(b.put(vec2(1.5, 1.5), rgb(1.0, 1.0, 1.0), &[2.0]));
    assert!(!b.put(vec2(1.5, 1.5), rgb(f32::NAN, 0.0, 0.0), &[2.0]));
    assert!(!b.put(vec2(1.5, 1.5), rgb(0.0, f32::INFINITY, 0.0), &[2.0]));
    assert!(!b.put(vec2(1.5, 1.5), rgb(0.0, 0.0, 1.0), &[f32::NEG_INFINITY]));
    assert!(!b.put(vec2(f32::NAN, 1.5), rgb(0.0, 0.0, 1.0), &[1.0]));
    assert!(!b.put_alpha(vec2(2.5, 1.5), rgb(0.0, 0.0, 1.0), f32::NAN, &[1.0]));
    // Negative finite values are legitimate (e.g. normals in AOVs).
    assert!(b.put(vec2(2.5, 2.5), rgb(-1.0, 0.0, 0.0), &[-3.0]));
    // Finite positions far off the block store nothing and are not errors.
    assert!(b.put(vec2(3e9, 1.0), rgb(5.0, 5.0, 5.0), &[1.0]));
    assert!(b.put(vec2(1.0, -1e30), rgb(5.0, 5.0, 5.0), &[1.0]));
    assert!(b.put(vec2(-1e30, f32::MAX), rgb(5.0, 5.0, 5.0), &[1.0]));
    assert_eq!(b.rejected(), 5);
    film.put_block(&b);
    assert_eq!(film.rejected_samples(), 5);
    let img = film.develop();
    assert!(img.data.iter().all(|v| v.is_finite()));
    // Only the two valid samples arrived: pixel (1, 1) has only the first one.
    assert_eq!(img.pixel(1, 1), &[1.0, 1.0, 1.0, 2.0]);
    film.clear();
    assert_eq!(film.rejected_samples(), 0);
    assert!(film.develop().data.iter().all(|&v| v == 0.0));
}

#[test]
fn crop_window_and_block_geometry() {
    let mut n = node(
        "film",
        "hdrfilm",
        vec![
            ("width", Value::Integer(10)),
            ("height", Value::Integer(8)),
            ("crop_offset_x", Value::Integer(2)),
            ("crop_offset_y", Value::Integer(3)),
            ("crop_width", Value::Integer(5)),
            ("crop_height", Value::Integer(4)),
            ("pixel_format", Value::String("rgb".into())),
        ],
    );
    n.children.push(Child::new(None, Arc::new(node("rfilter", "box", vec![])), loc(20)));
    let film = Film::from_node(&n).unwrap();
    assert_eq!((film.width, film.height, film.crop_offset, film.crop_size), (10, 8, [2, 3], [5, 4]));
    assert_eq!(film.filter, RFilter::Box { radius: 0.5 });
    let mut b = film.block([0, 0], [5, 4]);
    assert_eq!((b.offset, b.size, b.border), ([2, 3], [5, 4], 0));
    // Value = full-film x coordinate, so the developed image shows which pixels were kept.
    for y in 0..8 {
        for x in 0..10 {
            b.put(vec2(x as f32 + 0.5, y as f32 + 0.5), rgb(x as f32, y as f32, 1.0), &[]);
        }
    }
    film.put_block(&b);
    let img = film.develop();
    assert_eq!((img.width, img.height), (5, 4));
    for j in 0..4 {
        for i in 0..5 {
            assert_eq!(img.pixel(i, j), &[(i + 2) as f32, (j + 3) as f32, 1.0]);
        }
    }
    // Blocks clamp to the crop window; the gaussian's border is ceil(2 - 0.5) = 2.
    let g = Film::new(10, 10, RFilter::default());
    let b = g.block([8, 8], [4, 4]);
    assert_eq!((b.offset, b.size, b.border), ([8, 8], [2, 2], 2));
    assert_eq!(g.tiles(4).len(), 9);
    let mut g = g;
    assert!(g.set_crop_window([8, 0], [3, 10]).is_err());
    g.set_crop_window([8, 1], [2, 9]).unwrap();
    assert_eq!((g.crop_offset, g.crop_size, g.develop().width), ([8, 1], [2, 9], 2));
}

#[test]
fn sample_border_extends_only_on_crop_edges() {
    let mut film = Film::new(8, 8, RFilter::default());
    film.sample_border = true;
    let b = film.block([0, 0], [4, 4]);
    assert_eq!((b.sample_offset, b.sample_size), ([-2, -2], [6, 6]));
    let b = film.block([4, 0], [4, 4]);
    assert_eq!((b.sample_offset, b.sample_size), ([4, -2], [6, 6]));
    film.sample_border = false;
    let b = film.block([4, 0], [4, 4]);
    assert_eq!((b.sample_offset, b.sample_size), ([4, 0], [4, 4]));
}

#[test]
fn film_from_node_defaults_and_validation() {
    let f = Film::from_node(&node("film", "hdrfilm", vec![])).unwrap();
    assert_eq!((f.width, f.height, f.crop_size), (768, 576, [768, 576]));
    assert_eq!(f.filter, RFilter::Gaussian { stddev: 0.5, radius: 2.0 });
    assert_eq!(
        (f.pixel_format, f.component_format, f.sample_border),
        (PixelFormat::Rgba, ComponentFormat::Float16, false)
    );
    assert_eq!(f.channel_names(), vec!["R", "G", "B", "A"]);
    type Case<'a> = (Vec<(&'a str, Value)>, &'a str, u32);
    let bad: Vec<Case> = vec![
        (vec![("width", Value::Integer(0))], "width", 11),
        (vec![("height", Value::Integer(70000))], "height", 11),
        (vec![("width", Value::Integer(10)), ("crop_width", Value::Integer(11))], "crop_width", 12),
        (
            vec![
                ("width", Value::Integer(10)),
                ("crop_offset_x", Value::Integer(6)),
                ("crop_width", Value::Integer(5)),
            ],
            "crop_width",
            13,
        ),
        (vec![("crop_offset_y", Value::Integer(-1))], "crop_offset_y", 11),
        (vec![("pixel_format", Value::String("rgbw".into()))], "pixel_format", 11),
        (vec![("component_format", Value::String("uint32".into()))], "component_format", 11),
        (vec![("file_format", Value::String("rgbe".into()))], "file_format", 11),
        (vec![("width", Value::Float(3.0))], "integer", 11),
        // 160 GiB of storage: more than any machine of this project has (overcommit refuses it), an error, not an abort.
        (vec![("width", Value::Integer(65535)), ("height", Value::Integer(65535))], "65535x65535 film needs 160.0 GiB", 11),
    ];
    for (props, word, line) in bad {
        let e = Film::from_node(&node("film", "hdrfilm", props)).err().expect(word);
        assert!(e.msg.contains(word), "{}", e);
        assert_eq!(e.loc.as_ref().map(|l| l.line), Some(line), "{}", e);
    }
    let e = Film::from_node(&node("film", "specfilm", vec![])).err().unwrap();
    assert!(e.msg.contains("hdrfilm"), "{}", e);
    let mut n = node("film", "hdrfilm", vec![]);
    n.children.push(Child::new(None, Arc::new(node("rfilter", "catmullrom", vec![])), loc(30)));
    let e = Film::from_node(&n).err().unwrap();
    assert!(e.msg.contains("catmullrom"), "{}", e);
}

#[test]
fn pixel_formats() {
    let mut film = Film::new(2, 1, RFilter::Box { radius: 0.5 });
    let mut b = film.block([0, 0], [2, 1]);
    b.put_alpha(vec2(0.5, 0.5), rgb(1.0, 0.5, 0.25), 0.0, &[]);
    b.put(vec2(0.5, 0.5), rgb(1.0, 0.5, 0.25), &[]);
    b.put(vec2(1.5, 0.5), rgb(0.0, 1.0, 0.0), &[]);
    film.put_block(&b);
    film.pixel_format = PixelFormat::Rgba;
    let img = film.develop();
    assert_eq!(img.channels, vec!["R", "G", "B", "A"]);
    assert_eq!(img.pixel(0, 0), &[1.0, 0.5, 0.25, 0.5]);
    film.pixel_format = PixelFormat::Luminance;
    let img = film.develop();
    assert_eq!(img.channels, vec!["Y"]);
    // Rec. 709 luminance weights.
    assert!((img.pixel(1, 0)[0] - 0.715160).abs() < 1e-6);
    film.pixel_format = PixelFormat::Xyza;
    let img = film.develop();
    assert_eq!(img.channels, vec!["X", "Y", "Z", "A"]);
    assert!((img.pixel(1, 0)[0] - 0.357580).abs() < 1e-6 && (img.pixel(1, 0)[2] - 0.119193).abs() < 1e-6);
}

fn test_image() -> Image {
    let names = ["R", "G", "B", "depth", "nn.X"];
    let mut img = Image::new(7, 5, names.iter().map(|s| s.to_string()).collect());
    for (i, v) in img.data.iter_mut().enumerate() {
        *v = (i as f32 * 0.37).sin() * 100.0 + 1e-3 * i as f32;
    }
    img
}

#[test]
fn exr_round_trip_read_independently() {
    let dir = scratch("exr");
    let img = test_image();
    let path = dir.join("out.exr");
    write_image(&path, &img).unwrap();
    // Independent reader: the exr crate's flat layer API.
    let file = exr::prelude::read_all_flat_layers_from_file(&path).unwrap();
    let layer = &file.layer_data[0];
    assert_eq!((layer.size.width(), layer.size.height()), (7, 5));
    let mut found = 0;
    for ch in &layer.channel_data.list {
        let name = ch.name.to_string();
        let c = img.channel_index(&name).expect("unexpected channel");
        assert!(matches!(ch.sample_data, exr::prelude::FlatSamples::F32(_)), "not float32");
        for (i, v) in ch.sample_data.values_as_f32().enumerate() {
            assert_eq!(v, img.data[i * 5 + c], "{} sample {}", name, i);
        }
        found += 1;
    }
    assert_eq!(found, 5);
    // Our reader returns the colour channels first, then the others.
    let back = read_image(&path).unwrap();
    assert_eq!(back.channels, vec!["R", "G", "B", "depth", "nn.X"]);
    assert_eq!((back.data, back.srgb), (img.data.clone(), false));
    // Half precision: values rounded to f16.
    let p16 = dir.join("half.exr");
    write_image_as(&p16, &img, ComponentFormat::Float16).unwrap();
    let back = read_image(&p16).unwrap();
    for (a, b) in back.data.iter().zip(&img.data) {
        assert_eq!(*a, exr::prelude::f16::from_f32(*b).to_f32());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn png_encodes_srgb() {
    // Codes from the sRGB curve (IEC 61966-2-1), computed independently:
    // 0.5 -> 1.055 * 0.5^(1/2.4) - 0.055 = 0.73536 -> 187.5 -> 188; 0.0031308 -> 0.04045 -> 10;
    // 0.2140 -> 0.49990 -> 127.5 -> 127 or 128 (on the rounding edge, skipped);
    // 0.01 -> 0.09985 -> 25.5 (edge, skipped); 0.18 -> 0.46135 -> 117.6 -> 118; 0.8 -> 0.90633 -> 231.
    let values = [0.0f32, 1.0, 0.5, 0.0031308, 0.18, 0.8, 4.0, -1.0, f32::NAN];
    let codes = [0u8, 255, 188, 10, 118, 231, 255, 0, 0];
    let mut img = Image::new(values.len() as u32, 1, vec!["R".into(), "G".into(), "B".into(), "A".into()]);
    for (i, v) in values.iter().enumerate() {
        img.data[4 * i..4 * i + 4].copy_from_slice(&[*v, *v, 0.5, 0.25]);
    }
    let dir = scratch("png");
    let path = dir.join("out.png");
    write_image(&path, &img).unwrap();
    let dec = png::Decoder::new(std::fs::File::open(&path).unwrap());
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    r.next_frame(&mut buf).unwrap();
    assert_eq!(r.info().color_type, png::ColorType::Rgb);
    assert_eq!(r.info().bit_depth, png::BitDepth::Eight);
    for (i, c) in codes.iter().enumerate() {
        assert_eq!(&buf[3 * i..3 * i + 3], &[*c, *c, 188], "value {}", values[i]);
    }
    assert_eq!(encode_srgb8(0.5), 188);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn reads_the_shared_textures() {
    let Some(t) = textures() else { return };
    // carrot.png: 10x9 RGBA 8-bit; pixel values decoded by hand (zlib + PNG filters in Python).
    let img = read_image(&t.join("carrot.png")).unwrap();
    assert_eq!((img.width, img.height, img.channels.len(), img.srgb), (10, 9, 4, true));
    assert_eq!(img.pixel(3, 4), &[1.0, 153.0 / 255.0, 0.0, 1.0]);
    assert_eq!(img.pixel(9, 8), &[247.0 / 255.0, 247.0 / 255.0, 247.0 / 255.0, 1.0]);
    // flower.bmp: 100x67, 24-bit, bottom-up; values from a hand parse of the file.
    let img = read_image(&t.join("flower.bmp")).unwrap();
    assert_eq!((img.width, img.height, img.channels.clone()), (100, 67, vec!["R".to_string(), "G".into(), "B".into()]));
    for ((x, y), c) in
        [((0, 0), [146, 168, 98]), ((99, 0), [110, 124, 71]), ((0, 66), [133, 153, 96]), ((50, 33), [252, 226, 184])]
    {
        assert_eq!(img.pixel(x, y), &c.map(|v| v as f32 / 255.0), "flower ({}, {})", x, y);
    }
    // wood.jpg: 2048x1571 RGB; compare with jpeg-decoder used directly.
    let img = read_image(&t.join("wood.jpg")).unwrap();
    assert_eq!((img.width, img.height, img.channels.len(), img.srgb), (2048, 1571, 3, true));
    let mut d = jpeg_decoder::Decoder::new(std::fs::File::open(t.join("wood.jpg")).unwrap());
    let raw = d.decode().unwrap();
    for i in [0usize, 12345, 3 * (2048 * 1571) - 1] {
        assert_eq!(img.data[i], raw[i] as f32 / 255.0);
    }
    // museum.exr: 512x256 linear RGB(A); compare with the exr crate's RGBA reader.
    let img = read_image(&t.join("museum.exr")).unwrap();
    assert_eq!((img.width, img.height, img.srgb), (512, 256, false));
    assert_eq!(&img.channels[..3], &["R", "G", "B"]);
    let reference = exr::prelude::read_first_rgba_layer_from_file(
        t.join("museum.exr"),
        |r, _| vec![[0f32; 3]; r.width() * r.height()],
        |px: &mut Vec<[f32; 3]>, p, (r, g, b, _a): (f32, f32, f32, f32)| px[p.y() * 512 + p.x()] = [r, g, b],
    )
    .unwrap();
    for (x, y) in [(0u32, 0u32), (100, 50), (511, 255), (300, 200)] {
        let want = reference.layer_data.channel_data.pixels[(y * 512 + x) as usize];
        assert_eq!(&img.pixel(x, y)[..3], &want, "museum ({}, {})", x, y);
    }
    // noise_8x8.png: 16-bit RGB; leaf_mask.png: grey + alpha (hand-decoded values).
    let img = read_image(&t.join("noise_8x8.png")).unwrap();
    assert_eq!((img.width, img.height, img.channels.len()), (8, 8, 3));
    assert_eq!(img.pixel(5, 2), &[43541.0 / 65535.0; 3]);
    assert_eq!(img.pixel(0, 7)[0], 32171.0 / 65535.0);
    let img = read_image(&t.join("leaf_mask.png")).unwrap();
    assert_eq!((img.width, img.height, img.channels.clone()), (239, 241, vec!["Y".to_string(), "A".into()]));
    assert_eq!(img.pixel(120, 120), &[1.0, 1.0]);
    assert_eq!(img.pixel(0, 0), &[0.0, 1.0]);
}

#[test]
fn linearize_decodes_colour_channels_only() {
    let mut img = Image::new(1, 1, vec!["R".into(), "G".into(), "B".into(), "A".into()]);
    img.data.copy_from_slice(&[0.5, 1.0, 0.04045, 0.5]);
    img.srgb = true;
    img.linearize_srgb();
    // ((0.5 + 0.055) / 1.055)^2.4 = 0.21404; 0.04045 / 12.92 = 0.0031308.
    assert!((img.data[0] - 0.214041).abs() < 1e-5);
    assert_eq!(img.data[1], 1.0);
    assert!((img.data[2] - 0.0031308).abs() < 1e-6);
    assert_eq!(img.data[3], 0.5);
    assert!(!img.srgb);
}

#[test]
fn failed_writes_leave_no_file() {
    let dir = scratch("fail");
    let img = test_image();
    // Folder does not exist.
    assert!(write_image(&dir.join("missing/out.exr"), &img).is_err());
    // Target is an existing directory: the rename fails after the data was written.
    std::fs::create_dir(dir.join("taken.exr")).unwrap();
    let e = write_image(&dir.join("taken.exr"), &img).unwrap_err();
    assert!(e.msg.contains("taken.exr"), "{}", e);
    // Encoder failure (no colour channels for PNG) and inconsistent data.
    let mut aov = Image::new(2, 2, vec!["depth".into()]);
    assert!(write_image(&dir.join("a.png"), &aov).is_err());
    aov.data.pop();
    assert!(write_image(&dir.join("b.exr"), &aov).is_err());
    assert!(write_image(&dir.join("c.tiff"), &img).is_err());
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left, vec![std::ffi::OsString::from("taken.exr")]);
    // Existing file is replaced whole on success, untouched on failure.
    let good = dir.join("good.png");
    write_image(&good, &img).unwrap();
    let before = std::fs::read(&good).unwrap();
    assert!(write_image(&good, &aov).is_err());
    assert_eq!(std::fs::read(&good).unwrap(), before);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn valid_files(dir: &Path) -> Vec<(&'static str, Vec<u8>)> {
    let mut v = Vec::new();
    write_image(&dir.join("v.exr"), &test_image()).unwrap();
    v.push(("exr", std::fs::read(dir.join("v.exr")).unwrap()));
    write_image(&dir.join("v.png"), &test_image()).unwrap();
    v.push(("png", std::fs::read(dir.join("v.png")).unwrap()));
    // A 3x2 24-bit BMP written by hand: 14 + 40 byte headers, rows padded to 12 bytes.
    let mut bmp = b"BM".to_vec();
    let size = 54 + 24u32;
    bmp.extend(size.to_le_bytes());
    bmp.extend([0u8; 4]);
    bmp.extend(54u32.to_le_bytes());
    bmp.extend(40u32.to_le_bytes());
    bmp.extend(3i32.to_le_bytes());
    bmp.extend(2i32.to_le_bytes());
    bmp.extend(1u16.to_le_bytes());
    bmp.extend(24u16.to_le_bytes());
    bmp.extend([0u8; 24]);
    for row in 0..2u8 {
        for x in 0..3u8 {
            bmp.extend([x, row, 200]); // B, G, R
        }
        bmp.extend([0u8; 3]);
    }
    v.push(("bmp", bmp));
    v
}

#[test]
fn hand_written_bmp_decodes() {
    let dir = scratch("bmp");
    let bmp = valid_files(&dir).pop().unwrap().1;
    std::fs::write(dir.join("t.bmp"), &bmp).unwrap();
    let img = read_image(&dir.join("t.bmp")).unwrap();
    assert_eq!((img.width, img.height), (3, 2));
    // Bottom-up: file row 0 is the image's last row.
    assert_eq!(img.pixel(2, 1), &[200.0 / 255.0, 0.0, 2.0 / 255.0]);
    assert_eq!(img.pixel(1, 0), &[200.0 / 255.0, 1.0 / 255.0, 1.0 / 255.0]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn corrupt_and_truncated_files_give_errors() {
    let dir = scratch("corrupt");
    let mut files = valid_files(&dir);
    if let Some(t) = textures() {
        for name in ["carrot.png", "flower.bmp", "gradient.jpg", "noise_8x8.png"] {
            files.push(("tex", std::fs::read(t.join(name)).unwrap()));
        }
    }
    let p = dir.join("bad");
    for (kind, bytes) in &files {
        std::fs::write(&p, bytes).unwrap();
        assert!(read_image(&p).is_ok(), "{} valid file rejected", kind);
        // Truncations: every one must fail cleanly (header or data missing).
        for cut in [0, 1, 4, 8, 20, 33, 60, bytes.len() / 2, bytes.len() - 10] {
            std::fs::write(&p, &bytes[..cut.min(bytes.len() - 1)]).unwrap();
            let r = read_image(&p);
            assert!(r.is_err(), "{} truncated to {} accepted", kind, cut);
            assert!(!r.unwrap_err().msg.contains("decoder failure"), "{}: decoder panicked at cut {}", kind, cut);
        }
        // Random byte corruption: must not panic (the result may be Ok when only pixels changed).
        let mut rng = Rng(11);
        for _ in 0..60 {
            let mut b = bytes.clone();
            for _ in 0..4 {
                let i = 2 + (rng.next() * (b.len() - 2) as f64) as usize;
                b[i] = (rng.next() * 256.0) as u8;
            }
            std::fs::write(&p, &b).unwrap();
            if let Err(e) = read_image(&p) {
                assert!(!e.msg.contains("decoder failure"), "{}: decoder panicked: {}", kind, e);
            }
        }
    }
    std::fs::write(&p, b"not an image at all").unwrap();
    assert!(read_image(&p).unwrap_err().msg.contains("unrecognised"));
    assert!(read_image(&dir.join("does-not-exist.png")).is_err());
    // A BMP claiming a huge size is refused before allocating.
    let mut bmp = files.iter().find(|f| f.0 == "bmp").unwrap().1.clone();
    bmp[18..22].copy_from_slice(&100000i32.to_le_bytes());
    std::fs::write(&p, &bmp).unwrap();
    assert!(read_image(&p).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn developed_image_independent_of_block_order_and_threads() {
    use rayon::prelude::*;
    let mut rng = Rng(5);
    let samples: Vec<Sample> = (0..20000)
        .map(|_| {
            let p = vec2((rng.next() * 40.0) as f32, (rng.next() * 24.0) as f32);
            let v = (rng.next() * 10.0).exp() as f32;
            (p, rgb(v, 0.1 * v, 1.0 / v), vec![rng.next() as f32])
        })
        .collect();
    let run = |threads: usize, reverse: bool| {
        let mut film = Film::new(40, 24, RFilter::Mitchell { b: 1.0 / 3.0, c: 1.0 / 3.0, radius: 2.0 });
        film.set_extra_channels(vec!["depth".into()]);
        let mut tiles = film.tiles(8);
        if reverse {
            tiles.reverse();
        }
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            tiles.par_iter().for_each(|&(off, size)| {
                let mut b = film.block(off, size);
                let (x0, y0) = (b.offset[0] as f32, b.offset[1] as f32);
                for (p, c, e) in &samples {
                    if p.x >= x0 && p.x < x0 + b.size[0] as f32 && p.y >= y0 && p.y < y0 + b.size[1] as f32 {
                        b.put(*p, *c, e);
                    }
                }
                film.put_block(&b);
            })
        });
        film.develop().data.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()
    };
    assert_eq!(run(1, false), run(3, true));
}

/// Rough cost per splat (run with `--release --ignored --nocapture`).
#[test]
#[ignore]
fn bench_put() {
    for f in [
        RFilter::Box { radius: 0.5 },
        RFilter::Tent { radius: 1.0 },
        RFilter::default(),
        RFilter::Mitchell { b: 1.0 / 3.0, c: 1.0 / 3.0, radius: 2.0 },
    ] {
        let film = Film::new(64, 64, f);
        let mut b = film.block([0, 0], [64, 64]);
        let mut rng = Rng(1);
        let pts: Vec<Vec2f> = (0..4096).map(|_| vec2((rng.next() * 64.0) as f32, (rng.next() * 64.0) as f32)).collect();
        let t = std::time::Instant::now();
        let n = 2_000_000;
        for k in 0..n {
            b.put(pts[k & 4095], rgb(1.0, 0.5, 0.25), &[]);
        }
        println!("{:?}: {:.1} ns per put", f, t.elapsed().as_nanos() as f64 / n as f64);
    }
}

/// BMP file from a DIB header, palette/masks and pixel rows (already padded).
fn bmp_file(dib: &[u8], extra: &[u8], rows: &[u8]) -> Vec<u8> {
    let off = 14 + dib.len() + extra.len();
    let mut b = b"BM".to_vec();
    b.extend(((off + rows.len()) as u32).to_le_bytes());
    b.extend([0u8; 4]);
    b.extend((off as u32).to_le_bytes());
    b.extend(dib);
    b.extend(extra);
    b.extend(rows);
    b
}

fn info_header(w: i32, h: i32, bpp: u16, compression: u32, colours: u32) -> Vec<u8> {
    let mut d = 40u32.to_le_bytes().to_vec();
    d.extend(w.to_le_bytes());
    d.extend(h.to_le_bytes());
    d.extend(1u16.to_le_bytes());
    d.extend(bpp.to_le_bytes());
    d.extend(compression.to_le_bytes());
    d.extend([0u8; 12]);
    d.extend(colours.to_le_bytes());
    d.extend(0u32.to_le_bytes());
    d
}

#[test]
fn bmp_palette_bitfield_and_top_down_variants() {
    let dir = scratch("bmpvar");
    let p = dir.join("t.bmp");
    // 8-bit palette, 2 colours used, 3x1 top-down (negative height); row padded to 4 bytes.
    let palette = [10u8, 20, 30, 0, 200, 100, 50, 0]; // B, G, R, reserved
    std::fs::write(&p, bmp_file(&info_header(3, -1, 8, 0, 2), &palette, &[1, 0, 1, 0])).unwrap();
    let img = read_image(&p).unwrap();
    assert_eq!(img.data, [50, 100, 200, 30, 20, 10, 50, 100, 200].map(|v| v as f32 / 255.0).to_vec());
    // 1-bit palette, 10x2 bottom-up: bits are read most significant first.
    let palette = [0u8, 0, 0, 0, 255, 255, 255, 0];
    let rows = [0b1000_0000, 0b0100_0000, 0, 0, 0b0000_0000, 0b0000_0000, 0, 0];
    std::fs::write(&p, bmp_file(&info_header(10, 2, 1, 0, 0), &palette, &rows)).unwrap();
    let img = read_image(&p).unwrap();
    assert_eq!(img.pixel(0, 1), &[1.0, 1.0, 1.0]); // file row 0 = bottom image row
    assert_eq!(img.pixel(9, 1), &[1.0, 1.0, 1.0]);
    assert_eq!(img.pixel(1, 1), &[0.0, 0.0, 0.0]);
    assert_eq!(img.pixel(0, 0), &[0.0, 0.0, 0.0]);
    // 32-bit BI_BITFIELDS with masks R=0xff000000, G=0x00ff0000, B=0x0000ff00 after the header.
    let mut masks = Vec::new();
    for m in [0xff000000u32, 0x00ff0000, 0x0000ff00] {
        masks.extend(m.to_le_bytes());
    }
    let px = 0x11223344u32.to_le_bytes();
    std::fs::write(&p, bmp_file(&info_header(1, 1, 32, 3, 0), &masks, &px)).unwrap();
    let img = read_image(&p).unwrap();
    assert_eq!(img.data, vec![0x11 as f32 / 255.0, 0x22 as f32 / 255.0, 0x33 as f32 / 255.0]);
    // 16-bit default 5-5-5: 0x7c00 is pure red.
    std::fs::write(&p, bmp_file(&info_header(1, 1, 16, 0, 0), &[], &[0x00, 0x7c, 0, 0])).unwrap();
    assert_eq!(read_image(&p).unwrap().data, vec![1.0, 0.0, 0.0]);
    // RLE is refused with a clear message.
    std::fs::write(&p, bmp_file(&info_header(1, 1, 8, 1, 0), &[0; 1024], &[0, 0, 0, 0])).unwrap();
    assert!(read_image(&p).unwrap_err().msg.contains("RLE"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn png_palette_is_expanded() {
    let dir = scratch("pngpal");
    let p = dir.join("pal.png");
    {
        let f = std::fs::File::create(&p).unwrap();
        let mut e = png::Encoder::new(std::io::BufWriter::new(f), 2, 1);
        e.set_color(png::ColorType::Indexed);
        e.set_depth(png::BitDepth::Eight);
        e.set_palette(vec![255, 0, 0, 0, 0, 255]);
        let mut w = e.write_header().unwrap();
        w.write_image_data(&[1, 0]).unwrap();
    }
    let img = read_image(&p).unwrap();
    assert_eq!(img.channels, vec!["R", "G", "B"]);
    assert_eq!(img.data, vec![0.0, 0.0, 1.0, 1.0, 0.0, 0.0]);
    std::fs::remove_dir_all(&dir).unwrap();
}
