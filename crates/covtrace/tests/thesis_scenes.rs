//! The thesis's test scenes in `scenes/` (figs. 5.6–5.11) load and render a few samples per pixel at a
//! small resolution with every pixel finite, no rejected sample and some light; the procedural data they
//! read is where they expect it. Also fig. 5.14's claims: on its own scene (a curved mirror on a diffuse floor)
//! and on a glass ball's caustic built here.
use covtrace::integrators::{NoProgress, RenderOptions};
use covtrace::testing::xml::Camera;
use std::path::{Path, PathBuf};

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes")
}

/// (file, extra defines): the small and large lens of fig. 5.6 are one file with two apertures.
const SCENES: &[(&str, &[(&str, &str)])] = &[
    ("fig5_6_dof_checkerboard.xml", &[]),
    ("fig5_6_dof_checkerboard.xml", &[("aperture", "0.15")]),
    ("fig5_7_moving_checkerboard.xml", &[]),
    ("fig5_8_phong_spheres.xml", &[]),
    ("fig5_9_snooker.xml", &[]),
    ("fig5_11_helicopter.xml", &[]),
    ("fig5_14_curved_mirror.xml", &[]),
];

#[test]
fn thesis_scenes_load_and_render_without_nan() {
    for (file, extra) in SCENES {
        let mut defines: Vec<(String, String)> =
            [("width", "40"), ("height", "30"), ("spp", "2")].iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        defines.extend(extra.iter().map(|(k, v)| (k.to_string(), v.to_string())));
        let path = scenes_dir().join(file);
        let scene = covtrace::scene::load_file(&path, &defines).unwrap_or_else(|e| panic!("{}: {}", file, e));
        assert_eq!((scene.film.width, scene.film.height), (40, 30), "{}: the width/height defaults drive the film", file);
        let opts = RenderOptions { spp: None, time_budget: None, threads: 0, seed: 1 };
        let res = scene.integrator.render(&scene, &opts, &NoProgress).unwrap_or_else(|e| panic!("{}: {}", file, e));
        assert_eq!(res.spp, 2, "{}", file);
        assert_eq!(res.rejected, 0, "{}: NaN/Inf samples", file);
        assert!(res.image.data.iter().all(|v| v.is_finite() && *v >= 0.0), "{}: non-finite or negative pixel", file);
        let mean = res.image.data.iter().map(|&v| v as f64).sum::<f64>() / res.image.data.len() as f64;
        assert!(mean > 0.02, "{}: image mean {} is (nearly) black", file, mean);
        println!("{:34} {:?}: mean {:.4}, {:.3} s", file, extra, mean, res.seconds);
    }
}

/// The thin-lens scenes focus where their comments say: the focus distance is the lens-to-target distance.
#[test]
fn focus_distances_match_the_lookat() {
    // (origin, target, focus_distance) as written in the files.
    for (o, t, f) in [([0.0, 1.2, 4.0], [0.0, 0.0, 0.0], 4.1761), ([1.3, 1.5, 3.0], [-0.2, 0.5, 0.0], 3.5)] {
        let d: f64 = (0..3).map(|i: usize| (o[i] - t[i]) * (o[i] - t[i])).sum::<f64>().sqrt();
        assert!((d - f).abs() < 0.01, "focus {} vs lens-target distance {}", f, d);
    }
    for (file, needle) in [("fig5_6_dof_checkerboard.xml", "4.1761"), ("fig5_11_helicopter.xml", "value=\"3.5\"")] {
        let text = std::fs::read_to_string(scenes_dir().join(file)).unwrap();
        assert!(text.contains(needle), "{} no longer has focus distance {}", file, needle);
    }
}

/// Fig. 5.14's caustic: a smooth glass ball (radius 0.5, index 1.5, centre `ball_y` above the floor) under a
/// small square light 4 above the floor, seen by a 64×48 camera. At `ball_y` = 1 the ball's focal length (n r / 2(n − 1) = 0.75 from its centre)
/// images the light, 3 from the centre, 1 below the centre: on the floor, so a bright spot under the
/// ball, inside its shadow. The camera looks under the ball at the spot from the front.
fn caustic_scene(fov: f64, origin: &str, target: &str, ball_y: f64, radiance: f64) -> String {
    let camera = Camera::new(fov, origin, target, 64, 48).fov_x().sampler("independent", 256);
    format!(
        r#"<scene version="3.0.0">
    <integrator type="path"><integer name="max_depth" value="6"/></integrator>
    {camera}
    <shape type="sphere">
        <point name="center" x="0" y="{ball_y}" z="0"/><float name="radius" value="0.5"/>
        <bsdf type="dielectric"><float name="int_ior" value="1.5"/><float name="ext_ior" value="1"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="4"/><rotate x="1" angle="-90"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.1"/><rotate x="1" angle="90"/><translate y="4"/></transform>
        <emitter type="area"><rgb name="radiance" value="{radiance}"/></emitter>
    </shape>
</scene>"#
    )
}

/// Luminance of a pixel of an RGB(A) image.
fn pixel_lum(img: &covtrace::film::Image, [x, y]: [u32; 2]) -> f64 {
    let nc = img.channels.len();
    let i = (y as usize * img.width as usize + x as usize) * nc;
    (0.2126 * img.data[i] + 0.7152 * img.data[i + 1] + 0.0722 * img.data[i + 2]) as f64
}

/// Fig. 5.14's caustic claim ("the filters are small in the high frequency regions (caustic and
/// shadow)"). At 64×48 the focused spot covers pixels (31..33, 23..25), about two pixels wide, so each of
/// its pixels straddles its edge; (8, 40) is floor lit directly, far from the ball's shadow (rows 21–28).
/// The path tracer (256 spp) shows the spot where the geometry puts it: brighter than the plain floor by
/// more than 5× (measured about 15×). Covariance tracing (no occlusion field, so the contrast comes from
/// the specular chain alone: the light's window travelling through the two refractions and curvatures of
/// the ball focuses to a narrow spatial spectrum on the floor) gives the spot an image-space frequency
/// (trace of cov2, cycles²/pixel²) more than 100× the plain floor's. Inside the shadow the only light is
/// the caustic (camera → floor → refraction → refraction → light, found by BSDF sampling), so 1024 paths
/// per pixel are used to find enough of them; the tracer is deterministic for its seed. Measured: spot mean
/// 0.35 (seed 1; 0.17 with seed 7, so the spot's mean moves by about 2× with the seed), floor 6.6e-6: the
/// 100× asked for is far inside that spread.
#[test]
fn fig5_14_caustic_gives_high_frequency() {
    use covtrace::frequency::grid::NoOcclusion;
    use covtrace::frequency::tracing::{image_covariance_of, trace_pixel, TracerOptions};
    let scene = covtrace::scene::load_str(&caustic_scene(40.0, "0, 1.2, 4", "0, 0, 0", 1.0, 400.0), Path::new("caustic.xml"), &[]).unwrap();
    let opts = RenderOptions { spp: None, time_budget: None, threads: 0, seed: 1 };
    let img = scene.integrator.render(&scene, &opts, &NoProgress).unwrap().image;
    let spot: Vec<[u32; 2]> = (23..25).flat_map(|y| (31..33).map(move |x| [x, y])).collect();
    let plain = [8, 40];
    let spot_lum = spot.iter().map(|&p| pixel_lum(&img, p)).sum::<f64>() / spot.len() as f64;
    let plain_lum = pixel_lum(&img, plain);
    println!("path tracer: spot {:.3}, plain floor {:.3}", spot_lum, plain_lum);
    assert!(plain_lum > 0.0 && spot_lum > 5.0 * plain_lum, "caustic spot {} vs plain floor {}", spot_lum, plain_lum);

    let to = TracerOptions::default();
    let freq = |p: [u32; 2]| {
        let pc = trace_pixel(&scene, &NoOcclusion, p, 1024, 1, &to);
        let m = pc.cov5.unwrap_or_else(|| panic!("no traced path carried light to {:?}", p));
        let c = image_covariance_of(&scene, p, &m);
        c[0][0] + c[1][1]
    };
    let spot_f: Vec<f64> = spot.iter().map(|&p| freq(p)).collect();
    let plain_f = freq(plain);
    let mean_f = spot_f.iter().sum::<f64>() / spot_f.len() as f64;
    println!("trace of cov2: spot pixels {:?} (mean {:.3e}), plain floor {:.3e}", spot_f, mean_f, plain_f);
    assert!(plain_f > 0.0, "the plain floor should carry some frequency");
    assert!(mean_f > 100.0 * plain_f, "caustic spot {:?} vs plain floor {}", spot_f, plain_f);
}

/// The glass ball of [`caustic_scene`] lowered so that the floor (0.28 below the ball) lies before the
/// paraxial image of the light (0.98 from the centre): a focused core under the ball with a dim aberration
/// halo, all inside the ball's shadow. `integrator` is "path" or "ptracer".
fn caustic_edge_scene(integrator: &str) -> String {
    caustic_scene(12.0, "0, 1.0, 2.5", "0, 0, -0.05", 0.78, 1000.0).replace(r#"<integrator type="path">"#, &format!(r#"<integrator type="{integrator}">"#))
}

/// Is the edge of a caustic before its focus a high-frequency feature of the image? Measured on the glass
/// ball of [`caustic_edge_scene`] at 64×48 with the particle tracer (two seeds of 1024 spp: the caustic is
/// reached through the floor, which `path` finds by BSDF sampling only): no. The core is a smooth spot (the
/// light's 0.2 square imaged by the ball: along its brightest row, 26, a bell of 6 pixels above half
/// maximum, no ring at its rim), so its local image spectrum (windowed FFT, [`local_image_spectrum`]) is the
/// same on its edge pixels (x 28 and 35, 1/8 to 1/2 of the peak) as inside (x 29..=34): measured 2.37e-2 /
/// 2.24e-2 against 2.17e-2 to 2.33e-2, edge/inside ratio of the means 1.02 (the window, σ = 2 pixels, sees
/// the whole core from any of its pixels). Session 5's `fig5_14_caustic_edge_gives_higher_frequency_than_its_inside`
/// expected the traced edge above the inside; the image has no such edge, and the traced frequency is not
/// above the inside either. Asserted: the image's edge/inside ratio within [2/3, 3/2] (no edge feature), the
/// traced edge/inside ratio below 3/2 too (the tracer invents no edge; bounded as the image's, so a tracer
/// that matched the image's 1.02 passes), and the whole spot (edge included) traced at
/// more than 100× the plain floor's (as `fig5_14_caustic_gives_high_frequency`).
///
/// Not matched, measured: the traced frequency (1024 paths, no occlusion) falls at the edge where the image's
/// does not: inside 1.08e-2 to 1.51e-2, edge 0.70e-2 / 0.90e-2, ratio 0.62 against the image's 1.02; and it is
/// about half the image's inside (0.55×), a third at the edge. Not analysed (candidates: the edge pixels'
/// paths are the aberrated marginal rays, refracted near the ball's silhouette, whose first-order curvature
/// chain is least accurate; the extent window is the whole light's on every path). Where a caustic does have
/// an edge — the envelope of a mirror's catacaustic — the traced frequency rises with it:
/// `fig5_14_curved_mirror_caustic_and_penumbra_give_high_frequency`.
#[test]
fn fig5_14_glass_ball_caustic_edge_is_no_sharper_than_its_inside() {
    use covtrace::frequency::grid::NoOcclusion;
    use covtrace::frequency::tracing::{image_covariance_of, trace_pixel, TracerOptions};
    let (w, h) = (64usize, 48usize);
    let scene = covtrace::scene::load_str(&caustic_edge_scene("ptracer"), Path::new("caustic_edge.xml"), &[]).unwrap();
    let render = |seed: u64| {
        let opts = RenderOptions { spp: Some(1024), time_budget: None, threads: 0, seed };
        let img = scene.integrator.render(&scene, &opts, &NoProgress).unwrap().image;
        (0..w * h).map(|i| pixel_lum(&img, [(i % w) as u32, (i / w) as u32])).collect::<Vec<f64>>()
    };
    let (a, b) = (render(1), render(2));
    let lum: Vec<f64> = a.iter().zip(&b).map(|(x, y)| 0.5 * (x + y)).collect();
    let brightest = (0..w * h).fold(0, |best, i| if lum[i] > lum[best] { i } else { best });
    let (row, peak) = (brightest / w, lum[brightest]);
    let on_row = |x: usize| lum[row * w + x];
    let core: Vec<usize> = (8..w - 8).filter(|&x| on_row(x) > 0.5 * peak).collect();
    let (lo, hi) = (*core.first().unwrap(), *core.last().unwrap());
    let edge: Vec<usize> = [lo - 1, hi + 1].into_iter().filter(|&x| on_row(x) > peak / 8.0 && on_row(x) <= 0.5 * peak).collect();
    assert!(edge.len() == 2 && (row >= 8 && row + 8 <= h), "row {row}, core {lo}..={hi}, edge {edge:?}");
    let path_scene = covtrace::scene::load_str(&caustic_edge_scene("path"), Path::new("caustic_edge.xml"), &[]).unwrap();
    let to = TracerOptions::default();
    let traced = |x: usize| {
        let p = [x as u32, row as u32];
        let m = trace_pixel(&path_scene, &NoOcclusion, p, 1024, 1, &to).cov5.unwrap_or_else(|| panic!("no light at {p:?}"));
        let c = image_covariance_of(&path_scene, p, &m);
        c[0][0] + c[1][1]
    };
    let image = |x: usize| local_image_spectrum(&a, &b, w, [x, row]).0;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (t_in, t_edge): (Vec<f64>, Vec<f64>) = (core.iter().map(|&x| traced(x)).collect(), edge.iter().map(|&x| traced(x)).collect());
    let (m_in, m_edge): (Vec<f64>, Vec<f64>) = (core.iter().map(|&x| image(x)).collect(), edge.iter().map(|&x| image(x)).collect());
    let plain = {
        let m = trace_pixel(&path_scene, &NoOcclusion, [0, 2], 1024, 1, &to).cov5.expect("the plain floor is lit");
        let c = image_covariance_of(&path_scene, [0, 2], &m);
        c[0][0] + c[1][1]
    };
    let (rt, rm) = (mean(&t_edge) / mean(&t_in), mean(&m_edge) / mean(&m_in));
    println!("row {row}, peak {peak:.2}; row luminance {:.2?}", (lo - 3..=hi + 3).map(on_row).collect::<Vec<_>>());
    println!("core x {lo}..={hi}: traced {t_in:.4?}, image {m_in:.4?}");
    println!("edge x {edge:?}: traced {t_edge:.4?}, image {m_edge:.4?}; plain floor traced {plain:.2e}");
    println!("edge/inside: traced {rt:.3}, image {rm:.3}");
    assert!(rm > 2.0 / 3.0 && rm < 1.5, "image: edge/inside ratio {rm}");
    assert!(rt < 1.5, "traced: edge/inside ratio {rt}");
    let min_spot = t_in.iter().chain(&t_edge).cloned().fold(f64::INFINITY, f64::min);
    assert!(min_spot > 100.0 * plain, "caustic spot {min_spot} vs plain floor {plain}");
}

/// `scenes/fig5_14_curved_mirror.xml` at `spp` with `integrator` / `max_depth`, seed `seed`: per-pixel luminance.
fn fig5_14_render(integrator: &str, max_depth: u32, spp: u32, seed: u64) -> Vec<f64> {
    let defines: Vec<(String, String)> =
        [("integrator", integrator.to_string()), ("max_depth", max_depth.to_string())].into_iter().map(|(k, v)| (k.to_string(), v)).collect();
    let scene = covtrace::scene::load_file(&scenes_dir().join("fig5_14_curved_mirror.xml"), &defines).unwrap();
    let opts = RenderOptions { spp: Some(spp), time_budget: None, threads: 0, seed };
    let img = scene.integrator.render(&scene, &opts, &NoProgress).unwrap().image;
    (0..img.width * img.height).map(|i| pixel_lum(&img, [i % img.width, i / img.width])).collect()
}

/// Local image spectrum around pixel `p` of the luminance image `(a + b)/2` (two independent estimates of
/// width `w`): the probe's measurement on a 16×16 pixel grid centred on `p` (Gaussian window σ = 2 pixels,
/// noise spectrum `|(a − b)/2|` removed bin by bin, the window's own covariance removed). Returns the trace of
/// the 2×2 covariance (cycles²/pixel²) and the noise standard deviation of that trace (sum of the diagonal σ).
fn local_image_spectrum(a: &[f64], b: &[f64], w: usize, p: [usize; 2]) -> (f64, f64) {
    use covtrace::probe::measure::{measure_light_field_with_noise, Grid};
    let grid = Grid::new([16, 16, 1, 1, 1], [8.0, 8.0, 0.5, 0.5, 0.5]);
    let at = |img: &[f64], k: usize| {
        let (i, j) = (k / 16, k % 16);
        img[(p[1] + j - 8) * w + p[0] + i - 8]
    };
    let mean: Vec<f64> = (0..256).map(|k| 0.5 * (at(a, k) + at(b, k))).collect();
    let noise: Vec<f64> = (0..256).map(|k| 0.5 * (at(a, k) - at(b, k))).collect();
    let m = measure_light_field_with_noise(&grid, &mean, Some(&noise));
    (m.cov[0][0] + m.cov[1][1], m.noise_sigma[0][0] + m.noise_sigma[1][1])
}

/// Fig. 5.14's own scene (`scenes/fig5_14_curved_mirror.xml`: a half-cylinder mirror standing on a diffuse
/// floor, lit by a small square light; the mirror is a mesh whose curvature comes from its per-vertex
/// tensors): "the filters are small in the high frequency regions (caustic and shadow)".
///
/// Regions, from a reference image (160×120): the direct light `D` by `path` with `max_depth` 2 (next-event
/// estimation: converged at 256 spp) and the reflected light `R` (paths of 3 or more segments: the caustic)
/// by the particle tracer, `ptracer` at `max_depth` 6 minus `ptracer` at `max_depth` 2 with the same seed
/// (the same particles: their direct splats cancel exactly), 1024 spp; `path` alone leaves the caustic
/// noise-dominated at these counts (a floor point finds the light's thin image in the cylinder by BSDF
/// sampling only). Two seeds each give the two independent estimates of the measurement.
/// * caustic envelope: `R` above half its peak (the cusp and the bright arms of the catacaustic);
/// * penumbra: no reflected light, `D` between 0.3 and 0.7 of the largest `D` within 6 pixels, with umbra
///   (below a tenth of it) also within 6 pixels, and `R` below 2 % of that `D` within 8 pixels;
/// * open floor: directly lit, no caustic and no shadow within the measurement's 16×16 window (`R` below 2 %
///   and `D` within ±8 pixels above 0.6 of its largest there (the light's falloff alone varies by 30 % over 16 pixels); `R` is not 0 there: the floor's interreflection through the mirror).
/// Asserted, on 8 pixels spread over each region: the traced image-space frequency (trace of cov2, normal
/// occlusion grid of 64 voxels; 512 paths per pixel, 4096 on the envelope, where about 1 path in 200 finds the
/// light through the mirror: at 512 a pixel could get none, measured once 2.9e-6) of every envelope and
/// penumbra pixel is more than `MARGIN` times the open floor's largest; on the envelope also without any
/// occlusion (the contrast then comes from the specular chain alone: the mirror's curvature focusing the
/// light's extent window); and the image says the same: each region's mean local spectrum (trace,
/// cycles²/pixel², [`local_image_spectrum`]) exceeds the open floor's largest by more than 3 noise σ
/// (99.7 % one-sided per comparison if the noise were Gaussian).
///
/// Measured (seed 1): traced envelope 2.2e-2 to 7.4e-2 (without occlusion 1.0e-3 to 3.9e-2: the grid adds
/// to caustic paths, not analysed), penumbra 3.6e-3 to 1.5e-2, open floor 1.8e-6 to 5.5e-5; image envelope
/// 3.5e-2 to 4.4e-2 (mean 3.9e-2 ± 1.4e-4), penumbra −5.9e-4 to 1.9e-2 (mean 6.5e-3 ± 4.2e-4; a window
/// holding mostly umbra measures the lit fringe's shape, not the pixel's), open floor −6.7e-4 to 4.9e-4. The
/// traced and the image's values agree in order of magnitude on both high-frequency regions; on the open
/// floor the image's spectrum is the window's to within its noise.
#[test]
fn fig5_14_curved_mirror_caustic_and_penumbra_give_high_frequency() {
    use covtrace::frequency::grid::{build_occlusion_grid, GridKind, NoOcclusion};
    use covtrace::frequency::tracing::{image_covariance_of, Tracer, TracerOptions};
    const MARGIN: f64 = 10.0;
    let (w, h) = (160usize, 120usize);
    let est = |seed: u64| {
        let d = fig5_14_render("path", 2, 256, seed);
        let full = fig5_14_render("ptracer", 6, 1024, seed);
        let pd = fig5_14_render("ptracer", 2, 1024, seed);
        let r: Vec<f64> = full.iter().zip(&pd).map(|(f, p)| f - p).collect();
        (d, r)
    };
    let (d1, r1) = est(1);
    let (d2, r2) = est(2);
    let a: Vec<f64> = d1.iter().zip(&r1).map(|(d, r)| d + r).collect();
    let b: Vec<f64> = d2.iter().zip(&r2).map(|(d, r)| d + r).collect();
    let d: Vec<f64> = d1.iter().zip(&d2).map(|(x, y)| 0.5 * (x + y)).collect();
    let r: Vec<f64> = r1.iter().zip(&r2).map(|(x, y)| 0.5 * (x + y)).collect();
    let r_peak = r.iter().cloned().fold(0.0, f64::max);
    let around = |img: &[f64], x: usize, y: usize, k: usize| {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for j in y.saturating_sub(k)..(y + k + 1).min(h) {
            for i in x.saturating_sub(k)..(x + k + 1).min(w) {
                lo = lo.min(img[j * w + i]);
                hi = hi.max(img[j * w + i]);
            }
        }
        (lo, hi)
    };
    let (mut envelope, mut penumbra, mut open) = (vec![], vec![], vec![]);
    for y in 8..h - 8 {
        for x in 8..w - 8 {
            let i = y * w + x;
            let (d_lo, d_hi) = around(&d, x, y, 6);
            let (_, r_hi) = around(&r, x, y, 8);
            if r[i] > 0.5 * r_peak {
                envelope.push([x, y]);
            } else if r_hi < 0.02 * d_hi && d[i] > 0.3 * d_hi && d[i] < 0.7 * d_hi && d_lo < 0.1 * d_hi {
                penumbra.push([x, y]);
            } else if r_hi < 0.02 * d_lo && around(&d, x, y, 8).0 > 0.6 * around(&d, x, y, 8).1 {
                open.push([x, y]);
            }
        }
    }
    println!("regions: envelope {}, penumbra {}, open floor {} pixels; reflected peak {r_peak:.3}", envelope.len(), penumbra.len(), open.len());
    assert!(envelope.len() >= 4 && penumbra.len() >= 4 && open.len() >= 4);
    // At most 8 pixels per region, evenly spread over its list (rows, then columns).
    let pick = |v: &[[usize; 2]]| -> Vec<[usize; 2]> { (0..8.min(v.len())).map(|k| v[k * v.len() / 8.min(v.len())]).collect() };
    let scene = covtrace::scene::load_file(&scenes_dir().join("fig5_14_curved_mirror.xml"), &[]).unwrap();
    let grid = build_occlusion_grid(&scene, GridKind::Normal, 64, 0).unwrap();
    let tracer = Tracer::new(&scene, &grid, &TracerOptions::default());
    let unoccluded = Tracer::new(&scene, &NoOcclusion, &TracerOptions::default());
    let traced = |tracer: &Tracer, p: [usize; 2], paths: u32| {
        let px = [p[0] as u32, p[1] as u32];
        let m = tracer.trace_pixel(px, paths, 1).cov5.unwrap_or_else(|| panic!("no light at {p:?}"));
        let c = image_covariance_of(&scene, px, &m);
        c[0][0] + c[1][1]
    };
    let mut stats = vec![];
    let mut unoccluded_envelope = vec![];
    for (name, region, paths) in [("caustic envelope", &envelope, 4096), ("penumbra", &penumbra, 512), ("open floor", &open, 512)] {
        let px = pick(region);
        let t: Vec<f64> = px.iter().map(|&p| traced(&tracer, p, paths)).collect();
        let m: Vec<(f64, f64)> = px.iter().map(|&p| local_image_spectrum(&a, &b, w, p)).collect();
        println!("{name}: pixels {px:?}");
        let fmt = |v: &mut dyn Iterator<Item = f64>| v.map(|x| format!("{x:.2e}")).collect::<Vec<_>>().join(" ");
        println!("  traced trace(cov2) {}", fmt(&mut t.iter().cloned()));
        if paths > 512 {
            let free: Vec<f64> = px.iter().map(|&p| traced(&unoccluded, p, paths)).collect();
            println!("  traced without occlusion {}", fmt(&mut free.iter().cloned()));
            unoccluded_envelope = free;
        }
        println!("  image local spectrum {} (noise σ {})", fmt(&mut m.iter().map(|v| v.0)), fmt(&mut m.iter().map(|v| v.1)));
        stats.push((name, t, m));
    }
    let open_traced = stats[2].1.iter().cloned().fold(0.0, f64::max);
    let open_image = stats[2].2.iter().map(|v| v.0).fold(f64::NEG_INFINITY, f64::max);
    let free_min = unoccluded_envelope.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(free_min > MARGIN * open_traced, "caustic envelope without occlusion: {unoccluded_envelope:?} vs open floor {open_traced}");
    for (name, t, m) in &stats[..2] {
        let min_t = t.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(min_t > MARGIN * open_traced, "{name}: traced {t:?} vs open floor at most {open_traced}");
        let mean_m = m.iter().map(|v| v.0).sum::<f64>() / m.len() as f64;
        let sigma = (m.iter().map(|v| v.1 * v.1).sum::<f64>()).sqrt() / m.len() as f64;
        println!("{name}: traced min {min_t:.3e} vs open floor max {open_traced:.3e}; image mean {mean_m:.3e} ± {sigma:.1e} vs open floor max {open_image:.3e}");
        assert!(mean_m - 3.0 * sigma > open_image, "{name}: image local spectrum {mean_m} ± {sigma} vs open floor {open_image}");
    }
}

/// A sphere with the helicopter body's BSDF (`roughplastic`, base (0.7, 0.08, 0.05) times `diffuse`, Beckmann
/// α 0.12) under the helicopter's 0.8 × 0.8 light, seen through a 64×64 pinhole (radius 1 at 5, fov 30: the
/// sphere's outline is a disc of 24.5 pixels around the image centre). Direct light only (`max_depth` 2).
fn plastic_sphere_scene(diffuse: f64) -> String {
    let camera = Camera::new(30, "0, 0, 5", "0, 0, 0", 64, 64).sampler("independent", 256).rfilter("box");
    format!(
        r#"<scene version="3.0.0">
    <integrator type="path"><integer name="max_depth" value="2"/></integrator>
    {camera}
    <shape type="sphere">
        <float name="radius" value="1"/>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="{r}, {g}, {b}"/>
            <float name="alpha" value="0.12"/>
        </bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.4"/><rotate x="1" angle="90"/><translate x="0.6" y="3" z="1.2"/></transform>
        <emitter type="area"><rgb name="radiance" value="50"/></emitter>
    </shape>
</scene>"#,
        r = 0.7 * diffuse,
        g = 0.08 * diffuse,
        b = 0.05 * diffuse
    )
}

/// Thesis 5.1.4: "non-local BRDF spectra" over-estimate the frequency. On `roughplastic` (the helicopter's red
/// body) a connection to the light goes through the diffuse base and the glossy coating; the tracer used the
/// sharpest lobe (the coating's) for all of it, so the body's diffuse part got the highlight's frequency. Now
/// each lobe carries its share of the connection (`Bsdf::connection_lobes`).
///
/// Measured on [`plastic_sphere_scene`]: the image (`path`, two seeds of 256 spp) and its local spectrum
/// ([`local_image_spectrum`], trace, cycles²/pixel²) against the traced trace of cov2 (512 paths, no
/// occlusion: the lobes alone). Regions: `highlight`, the pixels where the coating alone (`diffuse` 0, same
/// seed) gives more than half of the image; `diffuse`, lit (luminance above half the sphere's median lit
/// value) with no coating light above 2 % of the image within ±6 pixels; both at least 8 pixels inside the
/// outline (the window, σ = 2 pixels, sees the sphere only); 8 pixels of each, spread over the region. Noise
/// σ of a mean: the pixels' σ added in quadrature over the count; the 3σ bounds are 99.87 % one-sided for
/// Gaussian noise. Asserted: on the highlight the traced mean is within a third of the image's (both
/// resolved: the image's mean more than 3σ above 0); on the diffuse part the traced mean is below 4× the
/// image's mean plus 3σ (the image's diffuse local spectrum is near its resolution) and below a third of
/// the highlight's traced mean.
///
/// Measured (seed 1): highlight traced 9.96e-3, image 9.70e-3 ± 2.2e-4 (1.03; 1.38e-2, 1.42, with the
/// sharpest lobe); diffuse traced 2.18e-3 (1.06e-3 to 3.03e-3), image 8.5e-4 ± 2.2e-4 (2.6×; with the sharpest lobe
/// 8.2e-3 to 1.15e-2, 12×, the highlight's level, and the test fails).
#[test]
fn roughplastic_diffuse_part_keeps_the_diffuse_lobes_frequency() {
    use covtrace::frequency::grid::NoOcclusion;
    use covtrace::frequency::tracing::{image_covariance_of, Tracer, TracerOptions};
    let w = 64usize;
    let render = |diffuse: f64, seed: u64| -> Vec<f64> {
        let scene = covtrace::scene::load_str(&plastic_sphere_scene(diffuse), Path::new("plastic.xml"), &[]).unwrap();
        let opts = RenderOptions { spp: None, time_budget: None, threads: 0, seed };
        let img = scene.integrator.render(&scene, &opts, &NoProgress).unwrap().image;
        (0..w * w).map(|i| pixel_lum(&img, [(i % w) as u32, (i / w) as u32])).collect()
    };
    let (a, b, coat) = (render(1.0, 1), render(1.0, 2), render(0.0, 1));
    let scene = covtrace::scene::load_str(&plastic_sphere_scene(1.0), Path::new("plastic.xml"), &[]).unwrap();
    let tracer = Tracer::new(&scene, &NoOcclusion, &TracerOptions::default());
    let traced = |p: [usize; 2]| {
        let px = [p[0] as u32, p[1] as u32];
        let m = tracer.trace_pixel(px, 512, 1).cov5.unwrap_or_else(|| panic!("no light at {p:?}"));
        let c = image_covariance_of(&scene, px, &m);
        c[0][0] + c[1][1]
    };
    let inside = |x: usize, y: usize| {
        let (dx, dy) = (x as f64 + 0.5 - 32.0, y as f64 + 0.5 - 32.0);
        (dx * dx + dy * dy).sqrt() < 24.5 - 8.0
    };
    let img = |x: usize, y: usize| 0.5 * (a[y * w + x] + b[y * w + x]);
    let mut lit: Vec<f64> = (0..w * w).filter(|i| inside(i % w, i / w)).map(|i| img(i % w, i / w)).collect();
    lit.sort_by(|p, q| p.total_cmp(q));
    let median_lit = lit[lit.len() * 3 / 4];
    let (mut highlight, mut diffuse) = (vec![], vec![]);
    for y in 8..w - 8 {
        for x in 8..w - 8 {
            if !inside(x, y) {
                continue;
            }
            let share = |x: usize, y: usize| coat[y * w + x] / img(x, y).max(1e-12);
            let near = (y - 6..=y + 6).flat_map(|j| (x - 6..=x + 6).map(move |i| (i, j))).map(|(i, j)| share(i, j)).fold(0.0, f64::max);
            if share(x, y) > 0.5 {
                highlight.push([x, y]);
            } else if near < 0.02 && img(x, y) > 0.5 * median_lit {
                diffuse.push([x, y]);
            }
        }
    }
    println!("highlight {} pixels, diffuse {} pixels", highlight.len(), diffuse.len());
    assert!(highlight.len() >= 4 && diffuse.len() >= 4);
    let pick = |v: &[[usize; 2]]| -> Vec<[usize; 2]> { (0..8.min(v.len())).map(|k| v[k * v.len() / 8.min(v.len())]).collect() };
    let (hp, dp) = (pick(&highlight), pick(&diffuse));
    let ht: Vec<f64> = hp.iter().map(|&p| traced(p)).collect();
    let hm: Vec<(f64, f64)> = hp.iter().map(|&p| local_image_spectrum(&a, &b, w, p)).collect();
    let dt: Vec<f64> = dp.iter().map(|&p| traced(p)).collect();
    let dm: Vec<(f64, f64)> = dp.iter().map(|&p| local_image_spectrum(&a, &b, w, p)).collect();
    for (name, p, t, m) in [("highlight", &hp, &ht, &hm), ("diffuse", &dp, &dt, &dm)] {
        for k in 0..p.len() {
            println!("{name} {:?}: traced {:.2e}, image {:.2e} ± {:.1e}", p[k], t[k], m[k].0, m[k].1);
        }
    }
    let mean = |v: &mut dyn Iterator<Item = f64>| {
        let x: Vec<f64> = v.collect();
        x.iter().sum::<f64>() / x.len() as f64
    };
    let (ht_mean, hm_mean) = (mean(&mut ht.iter().cloned()), mean(&mut hm.iter().map(|v| v.0)));
    let hm_sigma = hm.iter().map(|v| v.1 * v.1).sum::<f64>().sqrt() / hm.len() as f64;
    println!("highlight: traced mean {ht_mean:.3e}, image mean {hm_mean:.3e} ± {hm_sigma:.1e}");
    assert!(hm_mean > 3.0 * hm_sigma, "the highlight's local spectrum should be resolved: {hm_mean} ± {hm_sigma}");
    assert!(ht_mean > 0.75 * hm_mean && ht_mean < 4.0 / 3.0 * hm_mean, "highlight: traced {ht_mean} vs image {hm_mean}");
    let (dt_mean, dm_mean) = (mean(&mut dt.iter().cloned()), mean(&mut dm.iter().map(|v| v.0)));
    let dm_sigma = dm.iter().map(|v| v.1 * v.1).sum::<f64>().sqrt() / dm.len() as f64;
    println!("diffuse: traced mean {dt_mean:.3e}, image mean {dm_mean:.3e} ± {dm_sigma:.1e}");
    assert!(dt_mean < 4.0 * (dm_mean + 3.0 * dm_sigma), "diffuse: traced {dt_mean} vs image {dm_mean} ± {dm_sigma}");
    assert!(dt_mean < ht_mean / 3.0, "diffuse: traced {dt_mean} vs highlight {ht_mean}");
}

/// Fig. 5.11's helicopter (`scenes/fig5_11_helicopter.xml` at 160×120, run.py's half resolution): is the traced
/// image-space frequency the image's, region by region? Image: `path`, two seeds of 512 spp (the two estimates
/// of [`local_image_spectrum`]). Regions from the central ray of each pixel at 8 shutter times (the shape it
/// hits), at least 5 pixels inside the region (the window, σ = 2 pixels): `rotor` (any time on the rotor),
/// `body diffuse` (always on the body, and the image's green/red below 0.2 within ±6 pixels: no highlight),
/// `wall` (always on the out-of-focus wall). 8 pixels per region, 256 paths each. Noise σ of a region mean:
/// the pixels' σ in quadrature over the count (3σ: 99.87 % one-sided for Gaussian noise).
///
/// Asserted: the rotor without occlusion within [1/2, 4]× the image (motion blur of the spinning rotor; at these
/// 8 pixels 2.6×; bench/regions/spectrum.py over the whole region with the 8192-spp reference: median ratio
/// 1.02, 90 % interval [0.90, 1.57]); the body's diffuse part with the cone grid (the adaptive integrator's
/// default) below 10× the image's mean plus 3σ (measured 2.3e-3 against −2.1e-4 ± 2.1e-4: 5.6× that bound, an
/// over-estimate left; before `Bsdf::connection_lobes` the coating's spectrum made it 1.4e-2, 33×). Printed,
/// not asserted (known over-estimates, docs/probe.md "Helicopter and snooker regions"): the rotor with the
/// cone grid (measured 177× in session 7; the windows left come from the rotor's own hub and blades, which move
/// with it while the occlusion window is static: docs/probe.md, "Session 8") and the wall (40× at these pixels
/// in session 7 with the 16-texel tile spectra; 2.75× over the region since the spectra are taken at the pixel
/// footprint, [`wall_texture_spectrum_is_measured_at_the_pixel_footprint`]).
#[test]
fn fig5_11_helicopter_regions_traced_frequency_against_the_image() {
    use covtrace::frequency::grid::{build_occlusion_grid, GridKind, NoOcclusion};
    use covtrace::frequency::tracing::{image_covariance_of, Tracer, TracerOptions};
    use covtrace::math::Ray;
    let (w, h) = (160usize, 120usize);
    let defines: Vec<(String, String)> = [("width", "160"), ("height", "120")].iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let scene = covtrace::scene::load_file(&scenes_dir().join("fig5_11_helicopter.xml"), &defines).unwrap();
    let render = |seed: u64| {
        let opts = RenderOptions { spp: Some(512), time_budget: None, threads: 0, seed };
        scene.integrator.render(&scene, &opts, &NoProgress).unwrap().image
    };
    let (ia, ib) = (render(1), render(2));
    let lum = |img: &covtrace::film::Image| -> Vec<f64> { (0..w * h).map(|i| pixel_lum(img, [(i % w) as u32, (i / w) as u32])).collect() };
    let (a, b) = (lum(&ia), lum(&ib));
    let nc = ia.channels.len();
    let green_red = |i: usize| (ia.data[i * nc + 1] + ib.data[i * nc + 1]) as f64 / ((ia.data[i * nc] + ib.data[i * nc]) as f64).max(1e-9);
    // Shape hit by each pixel's central ray at 8 times (file order: body 0, skids 1, rotor 2, floor 3, wall 4).
    let mut stats = covtrace::integrators::RayStats::default();
    let hits: Vec<[i64; 8]> = (0..w * h)
        .map(|i| {
            let f = covtrace::probe::probe_frame(&scene, [(i % w) as u32, (i / w) as u32]).unwrap();
            std::array::from_fn(|k| {
                let o = covtrace::math::vec3(f.origin[0] as f32, f.origin[1] as f32, f.origin[2] as f32);
                let d = covtrace::math::vec3(f.z[0] as f32, f.z[1] as f32, f.z[2] as f32);
                let ray = Ray::new(o, d, (k as f32 + 0.5) / 8.0);
                scene.intersect(&ray, f.t_min, &mut stats).map_or(-1, |si| si.shape as i64)
            })
        })
        .collect();
    let within = |x: usize, y: usize, r: i64, ok: &dyn Fn(usize) -> bool| {
        (-r..=r).all(|dy| (-r..=r).all(|dx| dx * dx + dy * dy > r * r || ok((y as i64 + dy) as usize * w + (x as i64 + dx) as usize)))
    };
    let (mut rotor, mut body, mut wall) = (vec![], vec![], vec![]);
    for y in 8..h - 8 {
        for x in 8..w - 8 {
            if within(x, y, 5, &|i| hits[i].contains(&2)) {
                rotor.push([x, y]);
            } else if within(x, y, 5, &|i| hits[i].iter().all(|&s| s == 0)) && within(x, y, 6, &|i| green_red(i) < 0.2) {
                body.push([x, y]);
            } else if within(x, y, 5, &|i| hits[i].iter().all(|&s| s == 4)) {
                wall.push([x, y]);
            }
        }
    }
    println!("regions: rotor {}, body diffuse {}, wall {} pixels", rotor.len(), body.len(), wall.len());
    assert!(rotor.len() >= 8 && body.len() >= 8 && wall.len() >= 8);
    let pick = |v: &[[usize; 2]]| -> Vec<[usize; 2]> { (0..8).map(|k| v[k * v.len() / 8]).collect() };
    let cone = build_occlusion_grid(&scene, GridKind::Cone, 64, 0).unwrap();
    let with_grid = Tracer::new(&scene, &cone, &TracerOptions::default());
    let free = Tracer::new(&scene, &NoOcclusion, &TracerOptions::default());
    let traced = |tracer: &Tracer, p: [usize; 2]| {
        let px = [p[0] as u32, p[1] as u32];
        let m = tracer.trace_pixel(px, 256, 1).cov5.unwrap_or_else(|| panic!("no light at {p:?}"));
        let c = image_covariance_of(&scene, px, &m);
        c[0][0] + c[1][1]
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let mut out = vec![];
    for (name, region) in [("rotor", &rotor), ("body diffuse", &body), ("wall", &wall)] {
        let px = pick(region);
        let m: Vec<(f64, f64)> = px.iter().map(|&p| local_image_spectrum(&a, &b, w, p)).collect();
        let tg: Vec<f64> = px.iter().map(|&p| traced(&with_grid, p)).collect();
        let tf: Vec<f64> = px.iter().map(|&p| traced(&free, p)).collect();
        let mm = mean(&m.iter().map(|v| v.0).collect::<Vec<_>>());
        let ms = m.iter().map(|v| v.1 * v.1).sum::<f64>().sqrt() / m.len() as f64;
        let (mg, mf) = (mean(&tg), mean(&tf));
        println!("{name}: pixels {px:?}");
        println!("  image {mm:.3e} ± {ms:.1e}; traced cone 64 {mg:.3e} ({:.2}×), no occlusion {mf:.3e} ({:.2}×)", mg / mm, mf / mm);
        out.push((mm, ms, mg, mf));
    }
    let (rm, rs, _, rf) = out[0];
    assert!(rm > 3.0 * rs, "rotor: the image's local spectrum should be resolved ({rm} ± {rs})");
    assert!(rf > 0.5 * rm && rf < 4.0 * rm, "rotor without occlusion: traced {rf} vs image {rm}");
    let (bm, bs, bg, _) = out[1];
    assert!(bg < 10.0 * (bm + 3.0 * bs), "body diffuse with the cone grid: traced {bg} vs image {bm} ± {bs}");
}

/// The helicopter's wall texture (`scenes/textures/helicopter_background.png`, 512² texels of flat discs and
/// stripes with sharp edges) on a square seen face-on by a pinhole camera at 1.6 texels per pixel (the wall's
/// density at run.py's half resolution), lit by a uniform sky: the image is the texture through the pixel.
fn wall_texture_scene(width: u32) -> String {
    // The square [-1, 1]² holds 512 texels per 2 units; 64 pixels at 1.6 texels each see 0.4 units.
    let fov = 2.0 * (0.2f64 * width as f64 / 64.0).atan().to_degrees();
    let camera = Camera::new(fov, "0.13, -0.21, 1", "0.13, -0.21, 0", width, width).sampler("independent", 256).rfilter("box");
    format!(
        r#"<scene version="3.0.0">
    <integrator type="direct"><integer name="emitter_samples" value="0"/><integer name="bsdf_samples" value="1"/></integrator>
    {camera}
    <shape type="rectangle">
        <bsdf type="diffuse">
            <texture type="bitmap" name="reflectance"><string name="filename" value="textures/helicopter_background.png"/></texture>
        </bsdf>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="1"/></emitter>
</scene>"#
    )
}

/// Thesis 3.48–3.49 at the image's scale: a texture's spectrum is measured through a window of
/// `FOOTPRINT_WINDOW` (2) pixel footprints projected on the surface, the scale of the image's local spectrum
/// (σ = 2 pixels, [`local_image_spectrum`]). With the fixed 16-texel tiles (σ = 8 texels, 5 pixels here) this
/// texture's edges are in almost every window, and the traced frequency was 10.5× the image's on the
/// helicopter's wall (pinhole, docs/probe.md).
///
/// Measured on [`wall_texture_scene`] (64×64): the image (`path`, two seeds of 64 spp: the two estimates) and
/// its local spectrum (trace, cycles²/pixel²) at 36 pixels on a 6×6 lattice inside the 8-pixel margin, against the
/// traced trace of cov2 (64 paths, no occlusion) at the same pixels, and printed beside it the trace with every
/// texture at its widest window (`TracerOptions::texture_footprint` false: the behaviour before). The image is
/// `direct` with BSDF samples only (each sample is the albedo times the sky: no lighting noise; with `path`'s
/// noise at 64 spp the bin-by-bin noise removal took half the image's spectrum away). Asserted: the means
/// agree within a factor 2 (the image's mean more than 3σ above 0; noise σ of a mean: the pixels' σ in
/// quadrature over the count, 3σ is 99.87 % one-sided for Gaussian noise).
#[test]
fn wall_texture_spectrum_is_measured_at_the_pixel_footprint() {
    use covtrace::frequency::grid::NoOcclusion;
    use covtrace::frequency::tracing::{image_covariance_of, Tracer, TracerOptions};
    let w = 64usize;
    let path = scenes_dir().join("wall_texture.xml");
    let scene = covtrace::scene::load_str(&wall_texture_scene(w as u32), &path, &[]).unwrap();
    let render = |seed: u64| -> Vec<f64> {
        let opts = RenderOptions { spp: None, time_budget: None, threads: 0, seed };
        let img = scene.integrator.render(&scene, &opts, &NoProgress).unwrap().image;
        (0..w * w).map(|i| pixel_lum(&img, [(i % w) as u32, (i / w) as u32])).collect()
    };
    let (a, b) = (render(1), render(2));
    let at_footprint = Tracer::new(&scene, &NoOcclusion, &TracerOptions::default());
    let widest = Tracer::new(&scene, &NoOcclusion, &TracerOptions { texture_footprint: false, ..TracerOptions::default() });
    let trace = |tracer: &Tracer, px: [u32; 2]| {
        let m = tracer.trace_pixel(px, 64, 1).cov5.unwrap_or_else(|| panic!("no light at {px:?}"));
        let c = image_covariance_of(&scene, px, &m);
        c[0][0] + c[1][1]
    };
    let pixels: Vec<[usize; 2]> = (0..36).map(|k| [10 + (k % 6) * 9, 10 + (k / 6) * 9]).collect();
    let (mut traced, mut fixed, mut image, mut noise) = (vec![], vec![], vec![], vec![]);
    for &p in &pixels {
        let px = [p[0] as u32, p[1] as u32];
        let (t, f) = (trace(&at_footprint, px), trace(&widest, px));
        let (mm, ms) = local_image_spectrum(&a, &b, w, p);
        println!("{p:?}: traced {t:.3e} (16-texel tiles {f:.3e}), image {mm:.3e} ± {ms:.1e}");
        traced.push(t);
        fixed.push(f);
        image.push(mm);
        noise.push(ms);
    }
    let n = pixels.len() as f64;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / n;
    let (tm, fm, im) = (mean(&traced), mean(&fixed), mean(&image));
    let is = noise.iter().map(|s| s * s).sum::<f64>().sqrt() / n;
    println!("traced mean {tm:.3e} (16-texel tiles {fm:.3e}), image mean {im:.3e} ± {is:.1e}: ratio {:.2} ({:.2})", tm / im, fm / im);
    assert!(im > 3.0 * is, "the image's local spectrum should be resolved: {im} ± {is}");
    assert!(tm > 0.5 * im && tm < 2.0 * im, "traced {tm} vs image {im}");
}

/// What the occlusion grid reports between the helicopter's floor and its square light (issue 5's floor shadow,
/// covariance_adaptive's grid: cone, 64 voxels, h = 0.19 against the tail boom's 0.1 thickness). Floor points
/// of every 2nd pixel's central ray at 160×120 whose light is partly hidden (4–60 of 64 stratified light samples
/// visible: the penumbra); per point 16 light samples; for each visible segment the true distance to the toy
/// (the smallest parallel offset, 16 directions, steps of 12 % from 0.005, at which the offset segment hits
/// the toy) and the grid's window. Claims: at least 60 % of the segments passing within 0.1 of the toy report a
/// window (measured 75 %, 2042 of 2710; about 68 % at 128 voxels, 79 % at 32), and the window's distance is the
/// true one within a factor 2 at the median (measured 1.06; quartiles 0.53, 2.05). This is the shadow term the
/// traced floor spectrum gets (`helicopter_floor_penumbra_prediction_matches_the_probe`, tests/probe.rs).
#[test]
fn helicopter_penumbra_segments_find_the_toy() {
    use covtrace::frequency::grid::{build_occlusion_grid, GridKind, OcclusionField};
    use covtrace::math::{vec3, Ray, Vec3};
    let defines: Vec<(String, String)> = [("width", "160"), ("height", "120")].iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let scene = covtrace::scene::load_file(&scenes_dir().join("fig5_11_helicopter.xml"), &defines).unwrap();
    let mut stats = covtrace::integrators::RayStats::default();
    // The square light of the file: 0.8 × 0.8 at y = 3 around (0.6, 1.2), facing down.
    let light = |u: f64, v: f64| vec3((0.6 + 0.8 * (u - 0.5)) as f32, 3.0, (1.2 + 0.8 * (v - 0.5)) as f32);
    let blocked = |a: Vec3, b: Vec3| {
        let d = b - a;
        let l = d.length();
        scene.geometry.occluded(&Ray::segment(a, d / l, l * (1.0 - 1e-4), 0.5))
    };
    // Shape order of the file: body 0, skids 1, rotor 2, floor 3.
    let hits_toy = |a: Vec3, b: Vec3| {
        let d = b - a;
        let l = d.length();
        scene.geometry.intersect(&Ray::segment(a, d / l, l, 0.5)).is_some_and(|h| h.shape < 3)
    };
    let mut pts = vec![];
    for y in (0..120).step_by(2) {
        for x in (0..160).step_by(2) {
            let f = covtrace::probe::probe_frame(&scene, [x, y]).unwrap();
            let o = vec3(f.origin[0] as f32, f.origin[1] as f32, f.origin[2] as f32);
            let d = vec3(f.z[0] as f32, f.z[1] as f32, f.z[2] as f32);
            let Some(si) = scene.intersect(&Ray::new(o, d, 0.5), f.t_min, &mut stats).filter(|si| si.shape == 3) else { continue };
            let p = si.p + vec3(0.0, 1e-4, 0.0);
            let vis = (0..64).filter(|&k| !blocked(p, light((k % 8) as f64 / 8.0 + 1.0 / 16.0, (k / 8) as f64 / 8.0 + 1.0 / 16.0))).count();
            if (4..=60).contains(&vis) {
                pts.push(p);
            }
        }
    }
    let grid = build_occlusion_grid(&scene, GridKind::Cone, 64, 0).unwrap();
    let unit = |x: f64| {
        let mut h = (x.to_bits() ^ 0x5851_f42d_4c95_7f2d).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        h ^= h >> 29;
        (h.wrapping_mul(0xbf58_476d_1ce4_e5b9) >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut visible, mut near, mut found) = (0, 0, 0);
    let mut ratios = vec![];
    for (i, p) in pts.iter().enumerate() {
        for k in 0..16 {
            let l = light(unit((i * 32 + 2 * k) as f64), unit((i * 32 + 2 * k + 1) as f64));
            if blocked(*p, l) {
                continue;
            }
            visible += 1;
            let (a, b) = ([l.x, l.y, l.z].map(|x| x as f64), [p.x, p.y, p.z].map(|x| x as f64));
            let len = ((0..3).map(|m| (b[m] - a[m]).powi(2)).sum::<f64>()).sqrt();
            let dir = [0, 1, 2].map(|m| (b[m] - a[m]) / len);
            let u = covtrace::frequency::covariance::normalize(covtrace::frequency::covariance::cross(dir, [1.0, 0.0, 0.0]));
            let v = covtrace::frequency::covariance::cross(dir, u);
            // The offset segment starts 1 % along (off the light) and ends 0.02 above the floor (off the floor).
            let d_true = (1..=27).map(|s| 0.005 * 1.12f64.powi(s)).find(|&delta| {
                (0..16).any(|j| {
                    let ang = std::f64::consts::TAU * j as f64 / 16.0;
                    let off = [0, 1, 2].map(|m| delta * (ang.cos() * u[m] + ang.sin() * v[m]));
                    let o = vec3((a[0] + off[0]) as f32, (a[1] + off[1]) as f32, (a[2] + off[2]) as f32);
                    let e = vec3((b[0] + off[0]) as f32, (b[1] + off[1]) as f32 + 0.02, (b[2] + off[2]) as f32);
                    hits_toy(o + (e - o) * 0.01, e)
                })
            });
            let Some(d_true) = d_true else { continue };
            near += 1;
            if let Some(w) = grid.occlusion_between(a, dir, len, 0.5, [Some([0.0, -1.0, 0.0]), Some([0.0, 1.0, 0.0])]) {
                found += 1;
                ratios.push(w.distance / d_true);
            }
        }
    }
    ratios.sort_by(|a, b| a.total_cmp(b));
    let q = |f: f64| ratios[((ratios.len() - 1) as f64 * f) as usize];
    let share = found as f64 / near as f64;
    println!(
        "{} penumbra points, {visible} visible segments, {near} within 0.1 of the toy, {found} with a window ({:.1} %); grid/true distance quartiles {:.2} {:.2} {:.2}",
        pts.len(), 100.0 * share, q(0.25), q(0.5), q(0.75)
    );
    assert!(near >= 200, "too few segments near the toy: {near}");
    assert!(share >= 0.6, "{:.1} % of the segments passing the toy report a window", 100.0 * share);
    assert!(q(0.5) > 0.5 && q(0.5) < 2.0, "median grid/true distance {}", q(0.5));
}
