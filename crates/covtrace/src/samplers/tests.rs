use super::*;
use crate::error::SourceLoc;
use crate::scene::props::{Prop, Value};
use std::path::PathBuf;
use std::sync::Arc;

const ALL: [SamplerKind; 7] = [
    SamplerKind::Independent,
    SamplerKind::Stratified { jitter: true },
    SamplerKind::Stratified { jitter: false },
    SamplerKind::MultiJitter { jitter: true },
    SamplerKind::MultiJitter { jitter: false },
    SamplerKind::LowDiscrepancy,
    SamplerKind::PaddedSobol,
];

fn loc(line: u32) -> SourceLoc {
    SourceLoc { file: Arc::new(PathBuf::from("scene.xml")), line, col: 5 }
}

fn node(plugin: &str, props: Vec<(&str, Value)>) -> Node {
    let mut n = Node::new("sampler", plugin, loc(3));
    for (i, (k, v)) in props.into_iter().enumerate() {
        n.props.push(Prop::new(k, v, loc(4 + i as u32)));
    }
    n
}

/// Values of dims 0..ndim (alternating 1D and 2D requests) for one sample.
fn draw(s: &mut Sampler, pixel: [u32; 2], index: u32, ndim: usize) -> Vec<f32> {
    s.start_pixel_sample(pixel, index);
    let mut v = Vec::new();
    for d in 0..ndim {
        if d % 2 == 0 {
            v.push(s.next_1d());
        } else {
            let p = s.next_2d();
            v.push(p.x);
            v.push(p.y);
        }
    }
    v
}

#[test]
fn values_in_unit_interval() {
    for kind in ALL {
        for spp in [1, 3, 4, 16, 37] {
            let mut s = Sampler::new(kind, spp);
            for px in 0..8 {
                for i in 0..3 * s.sample_count() {
                    for v in draw(&mut s, [px, 7 * px], i, 9) {
                        assert!((0.0..1.0).contains(&v), "{:?} spp {} gave {}", kind, spp, v);
                    }
                }
            }
        }
    }
}

#[test]
fn deterministic_whatever_the_order() {
    for kind in ALL {
        let mut a = Sampler::new(kind, 16);
        a.set_seed(42);
        let mut b = a.clone();
        let mut order: Vec<([u32; 2], u32)> = Vec::new();
        for y in 0..4 {
            for x in 0..4 {
                for i in 0..40 {
                    order.push(([x, y], i));
                }
            }
        }
        let first: Vec<Vec<f32>> = order.iter().map(|&(p, i)| draw(&mut a, p, i, 6)).collect();
        // Reverse order, with an interleaved unrelated sample between each (a different tile).
        for (k, &(p, i)) in order.iter().enumerate().rev() {
            draw(&mut b, [p[0] + 100, p[1]], i, 3);
            assert_eq!(draw(&mut b, p, i, 6), first[k], "{:?}", kind);
        }
        let mut c = Sampler::new(kind, 16);
        c.set_seed(43);
        let differ = order.iter().enumerate().filter(|(k, &(p, i))| draw(&mut c, p, i, 6) != first[*k]).count();
        assert!(differ > order.len() * 9 / 10, "{:?}: seed barely changes values", kind);
    }
}

/// Samples drawn in turns through `save` / `restore` (as a batched integrator draws its paths' values, a
/// few dimensions of each path per stage) give every sample the values it gets when drawn alone.
#[test]
fn save_and_restore_interleave_samples_without_changing_them() {
    for kind in ALL {
        let mut alone = Sampler::new(kind, 8);
        alone.set_seed(7);
        let mut batched = alone.clone();
        let samples: Vec<([u32; 2], u32)> = (0..24).map(|k| ([k % 5, k / 5], k % 8 + 8 * (k % 3))).collect();
        let want: Vec<Vec<f32>> = samples.iter().map(|&(p, i)| draw(&mut alone, p, i, 9)).collect();
        let mut states: Vec<SampleState> = samples
            .iter()
            .map(|&(p, i)| {
                batched.start_pixel_sample(p, i);
                batched.save()
            })
            .collect();
        let mut got: Vec<Vec<f32>> = vec![Vec::new(); samples.len()];
        // Three stages of three dimensions each, every sample in turn (odd ones first: no order is favoured).
        for stage in 0..3 {
            for k in (1..samples.len()).step_by(2).chain((0..samples.len()).step_by(2)) {
                batched.restore(states[k]);
                for d in 3 * stage..3 * stage + 3 {
                    if d % 2 == 0 {
                        got[k].push(batched.next_1d());
                    } else {
                        let p = batched.next_2d();
                        got[k].extend([p.x, p.y]);
                    }
                }
                states[k] = batched.save();
            }
        }
        assert_eq!(got, want, "{:?}", kind);
    }
}

#[test]
fn sample_count_rounding() {
    assert_eq!(Sampler::new(SamplerKind::Independent, 5).sample_count(), 5);
    assert_eq!(Sampler::new(SamplerKind::Stratified { jitter: true }, 5).sample_count(), 9);
    assert_eq!(Sampler::new(SamplerKind::Stratified { jitter: true }, 16).sample_count(), 16);
    assert_eq!(Sampler::new(SamplerKind::MultiJitter { jitter: true }, 5).sample_count(), 6);
    assert_eq!(Sampler::new(SamplerKind::MultiJitter { jitter: true }, 12).sample_count(), 12);
    assert_eq!(Sampler::new(SamplerKind::LowDiscrepancy, 5).sample_count(), 8);
    let mut s = Sampler::new(SamplerKind::LowDiscrepancy, 4);
    s.set_sample_count(64);
    assert_eq!(s.sample_count(), 64);
    assert_eq!(Sampler::new(SamplerKind::PaddedSobol, 5).sample_count(), 5);
}

/// `Sampler`'s ldsampler values (index shuffle precomputed per sample count) are the functions of
/// (pixel, index, dimension, spp) in `ldsampler`, also after the sample count or seed changed.
#[test]
fn ldsampler_values_follow_the_current_sample_count() {
    let mut s = Sampler::new(SamplerKind::LowDiscrepancy, 4);
    for (spp, seed) in [(4u32, 0u64), (64, 0), (1, 3), (1 << 12, 7), (2, 7)] {
        s.set_sample_count(spp);
        s.set_seed(seed);
        for (pixel, index) in [([0u32, 0u32], 0u32), ([5, 9], spp - 1), ([300, 2], 3 * spp + 1)] {
            s.start_pixel_sample(pixel, index);
            let key = hash::pixel_key(seed, pixel);
            for d in 0..70u32 {
                if d % 3 == 0 {
                    assert_eq!(s.next_1d(), ldsampler::sample_1d(key, index, d, spp).min(ONE_MINUS_EPSILON), "spp {spp} dim {d}");
                } else {
                    let [x, y] = ldsampler::sample_2d(key, index, d, spp);
                    assert_eq!(s.next_2d(), vec2(x.min(ONE_MINUS_EPSILON), y.min(ONE_MINUS_EPSILON)), "spp {spp} dim {d}");
                }
            }
        }
    }
}

/// Asserts `cells` (one per sample) is a permutation of 0..n.
fn assert_permutation(cells: &[usize], n: usize, what: &str) {
    let mut seen = vec![0u32; n];
    for &c in cells {
        seen[c] += 1;
    }
    assert!(seen.iter().all(|&k| k == 1), "{}: strata counts {:?}", what, seen);
}

#[test]
fn stratified_each_stratum_once_per_round() {
    for jitter in [true, false] {
        let mut s = Sampler::new(SamplerKind::Stratified { jitter }, 16);
        let n = 16;
        for px in 0..5 {
            for round in 0..3 {
                let samples: Vec<Vec<f32>> = (0..n).map(|i| draw(&mut s, [px, 1], round * n + i, 4)).collect();
                // dims: 0 = 1D, 1 = 2D (v[1], v[2]), 2 = 1D (v[3]), 3 = 2D (v[4], v[5])
                for c in [0, 3] {
                    let cells: Vec<usize> = samples.iter().map(|v| (v[c] * 16.0) as usize).collect();
                    assert_permutation(&cells, 16, "stratified 1D");
                }
                for c in [1, 4] {
                    let cells: Vec<usize> =
                        samples.iter().map(|v| (v[c] * 4.0) as usize + 4 * (v[c + 1] * 4.0) as usize).collect();
                    assert_permutation(&cells, 16, "stratified 2D");
                }
            }
        }
    }
}

#[test]
fn multijitter_stratified_in_2d_and_both_projections() {
    for spp in [16, 12, 30] {
        let mut s = Sampler::new(SamplerKind::MultiJitter { jitter: true }, spp);
        let n = s.sample_count() as usize;
        let [m, rows] = multijitter::grid(spp);
        assert_eq!(m as usize * rows as usize, n);
        for px in 0..5 {
            for round in 0..2 {
                let samples: Vec<Vec<f32>> =
                    (0..n as u32).map(|i| draw(&mut s, [px, 2], round * n as u32 + i, 4)).collect();
                for c in [0, 3] {
                    let cells: Vec<usize> = samples.iter().map(|v| (v[c] * n as f32) as usize).collect();
                    assert_permutation(&cells, n, "multijitter 1D");
                }
                for c in [1, 4] {
                    let grid: Vec<usize> = samples
                        .iter()
                        .map(|v| (v[c] * m as f32) as usize + m as usize * (v[c + 1] * rows as f32) as usize)
                        .collect();
                    assert_permutation(&grid, n, "multijitter 2D grid");
                    let xs: Vec<usize> = samples.iter().map(|v| (v[c] * n as f32) as usize).collect();
                    assert_permutation(&xs, n, "multijitter x projection");
                    let ys: Vec<usize> = samples.iter().map(|v| (v[c + 1] * n as f32) as usize).collect();
                    assert_permutation(&ys, n, "multijitter y projection");
                }
            }
        }
    }
}

#[test]
fn ldsampler_rounds_are_02_nets() {
    for spp in [1u32, 2, 16, 64, 256] {
        let mut s = Sampler::new(SamplerKind::LowDiscrepancy, spp);
        let m = spp.trailing_zeros();
        for px in 0..4 {
            for round in 0..3 {
                let samples: Vec<Vec<f32>> = (0..spp).map(|i| draw(&mut s, [px, 9], round * spp + i, 6)).collect();
                for c in [0, 3, 6] {
                    let cells: Vec<usize> = samples.iter().map(|v| (v[c] * spp as f32) as usize).collect();
                    assert_permutation(&cells, spp as usize, "ldsampler 1D");
                }
                for c in [1, 4, 7] {
                    // Every elementary interval of area 1/spp: 2^a by 2^(m-a) boxes.
                    for a in 0..=m {
                        let (nx, ny) = (1u32 << a, 1u32 << (m - a));
                        let cells: Vec<usize> = samples
                            .iter()
                            .map(|v| (v[c] * nx as f32) as usize + nx as usize * (v[c + 1] * ny as f32) as usize)
                            .collect();
                        assert_permutation(&cells, spp as usize, &format!("ldsampler 2D {}x{}", nx, ny));
                    }
                }
            }
        }
    }
}

/// A later round must not repeat the first one.
#[test]
fn rounds_differ() {
    for kind in &ALL[1..] {
        if matches!(kind, SamplerKind::Stratified { jitter: false } | SamplerKind::MultiJitter { jitter: false }) {
            continue;
        }
        let mut s = Sampler::new(*kind, 16);
        let r0: Vec<Vec<f32>> = (0..16).map(|i| draw(&mut s, [3, 3], i, 4)).collect();
        let r1: Vec<Vec<f32>> = (16..32).map(|i| draw(&mut s, [3, 3], i, 4)).collect();
        assert!(r0.iter().zip(&r1).filter(|(a, b)| a == b).count() == 0, "{:?}", kind);
    }
}

/// f(x, y) = e^x sin(pi y / 2) with known integral and variance.
fn integrand(x: f32, y: f32) -> f64 {
    (x as f64).exp() * (std::f64::consts::FRAC_PI_2 * y as f64).sin()
}

/// Mean squared error over `pixels` per-pixel estimates of the integral of `integrand`,
/// sampling it with the 2D request made after one 1D request (a padded dimension).
fn integration_mse(kind: SamplerKind, spp: u32, pixels: u32) -> f64 {
    let e = std::f64::consts::E;
    let n = Sampler::new(kind, spp).sample_count();
    prefix_mse(kind, spp, n, pixels, integrand, (e - 1.0) * 2.0 / std::f64::consts::PI)
}

#[test]
fn stratified_kinds_integrate_smooth_functions_faster() {
    let e = std::f64::consts::E;
    let exact = (e - 1.0) * 2.0 / std::f64::consts::PI;
    let variance = (e * e - 1.0) / 4.0 - exact * exact;
    let pixels = 4000;
    let indep = integration_mse(SamplerKind::Independent, 64, pixels);
    // The independent estimator's MSE is variance/64; with 4000 pixels the relative standard
    // error of the measured MSE is about sqrt(2/4000) = 2.2% (f is bounded, near-Gaussian
    // means), so a 12% band is over 5 sigma (confidence > 99.9999%).
    let expected = variance / 64.0;
    assert!((indep / expected - 1.0).abs() < 0.12, "independent mse {} vs {}", indep, expected);
    for kind in [
        SamplerKind::Stratified { jitter: true },
        SamplerKind::MultiJitter { jitter: true },
        SamplerKind::LowDiscrepancy,
    ] {
        let mse = integration_mse(kind, 64, pixels);
        // Jittered strata on a smooth integrand give MSE O(N^-2) times the independent one
        // (about 1/64 here); requiring < 1/8 leaves a wide margin above the 2-3% sampling
        // error of both measurements, i.e. fails only if stratification is broken.
        assert!(mse < indep / 8.0, "{:?}: mse {} not well below independent {}", kind, mse, indep);
    }
    // Low discrepancy converges faster with more samples: 256 spp must beat 64 spp by more
    // than the independent 4x (Owen scrambled nets: ~N^-3 for smooth f, so ~64x).
    let ld64 = integration_mse(SamplerKind::LowDiscrepancy, 64, 2000);
    let ld256 = integration_mse(SamplerKind::LowDiscrepancy, 256, 2000);
    assert!(ld256 < ld64 / 8.0, "ldsampler 64 spp {} vs 256 spp {}", ld64, ld256);
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let mut sab = 0.0;
    let mut saa = 0.0;
    let mut sbb = 0.0;
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

#[test]
fn dimensions_are_uncorrelated() {
    let (spp, pixels, ndim) = (16u32, 600u32, 8usize);
    for kind in ALL {
        let mut s = Sampler::new(kind, spp);
        let n = s.sample_count();
        // columns[c][pixel * n + i]: component c (1D values and 2D x/y, dims 0..ndim).
        let mut columns: Vec<Vec<f64>> = Vec::new();
        for p in 0..pixels {
            for i in 0..n {
                let v = draw(&mut s, [p, 0], i, ndim);
                if columns.is_empty() {
                    columns = vec![Vec::new(); v.len()];
                }
                for (c, x) in v.iter().enumerate() {
                    columns[c].push(*x as f64);
                }
            }
        }
        let total = columns[0].len();
        for a in 0..columns.len() {
            for b in a + 1..columns.len() {
                // Pooled: under independence r ~ N(0, 1/total); 4.5 sigma bounds the chance of
                // any of the ~66 pairs x 6 kinds failing by accident below 0.03%.
                let r = pearson(&columns[a], &columns[b]);
                assert!(r.abs() < 4.5 / (total as f64).sqrt(), "{:?}: components {} {} pooled r = {}", kind, a, b, r);
                // Within a pixel: E[r^2] = 1/(n-1) for independent orderings; the mean over 600
                // pixels has relative standard error ~6%, so 1.5/(n-1) is an ~8 sigma bound that
                // catches a shared stratum order between dimensions (r^2 near 1).
                let mut r2 = 0.0;
                for p in 0..pixels as usize {
                    let rg = p * n as usize..(p + 1) * n as usize;
                    r2 += pearson(&columns[a][rg.clone()], &columns[b][rg]).powi(2);
                }
                r2 /= pixels as f64;
                // paddedsobol's progressive padding puts samples 2j and 2j + 1 in opposite halves of every
                // dimension (and likewise for aligned blocks of 4, 8, ...), so its orderings are not
                // independent: its mean r^2 is ~1.5/(n-1) (0.098-0.110 over the 66 pairs, session 16), by
                // design; 2/(n-1) is ~5 sigma above that and still catches a shared order.
                let bound = if kind == SamplerKind::PaddedSobol { 2.0 } else { 1.5 };
                if n > 1 {
                    assert!(r2 < bound / (n - 1) as f64, "{:?}: components {} {} mean r^2 {}", kind, a, b, r2);
                }
            }
        }
        // Neighbouring pixels, same sample and dimension: independent patterns.
        let r = pearson(&columns[0][..total - n as usize], &columns[0][n as usize..]);
        assert!(r.abs() < 4.5 / (total as f64).sqrt(), "{:?}: neighbouring pixels r = {}", kind, r);
    }
}

#[test]
fn from_node_reads_parameters() {
    let s = Sampler::from_node(&node("independent", vec![("sample_count", Value::Integer(7))])).unwrap();
    assert_eq!((s.kind(), s.sample_count(), s.seed()), (SamplerKind::Independent, 7, 0));
    let s =
        Sampler::from_node(&node("stratified", vec![("jitter", Value::Boolean(false)), ("seed", Value::Integer(3))]))
            .unwrap();
    assert_eq!((s.kind(), s.sample_count(), s.seed()), (SamplerKind::Stratified { jitter: false }, 4, 3));
    let s = Sampler::from_node(&node("multijitter", vec![])).unwrap();
    assert_eq!(s.kind(), SamplerKind::MultiJitter { jitter: true });
    let s = Sampler::from_node(&node("ldsampler", vec![("sample_count", Value::Integer(100))])).unwrap();
    assert_eq!((s.kind(), s.sample_count()), (SamplerKind::LowDiscrepancy, 256));
    let s = Sampler::from_node(&node("paddedsobol", vec![("sample_count", Value::Integer(100)), ("seed", Value::Integer(2))])).unwrap();
    assert_eq!((s.kind(), s.sample_count(), s.seed()), (SamplerKind::PaddedSobol, 100, 2));
    assert!(Sampler::from_node(&node("paddedsobol", vec![("jitter", Value::Boolean(true))])).is_err());
}

/// The XML `sample_count` of `ldsampler` becomes what Mitsuba 3.9.1 (scalar_rgb) reports: measured
/// with `mi.load_dict({'type': 'ldsampler', 'sample_count': n}).sample_count()` (session 12).
#[test]
fn ldsampler_xml_sample_count_is_mitsubas() {
    let mitsuba: [(i64, u32); 19] = [
        (1, 4), (2, 4), (3, 4), (4, 4), (5, 16), (8, 16), (9, 16), (16, 16), (17, 64), (32, 64), (33, 64),
        (64, 64), (65, 256), (100, 256), (128, 256), (256, 256), (512, 1024), (1000, 1024), (1024, 1024),
    ];
    for (n, want) in mitsuba {
        let s = Sampler::from_node(&node("ldsampler", vec![("sample_count", Value::Integer(n))])).unwrap();
        assert_eq!(s.sample_count(), want, "sample_count {n}");
    }
}

#[test]
fn from_node_errors() {
    let e = Sampler::from_node(&node("sobol", vec![])).unwrap_err();
    assert_eq!(e.loc.as_ref().map(|l| l.line), Some(3));
    assert!(e.msg.contains("sobol") && e.msg.contains("independent, stratified, multijitter, ldsampler, paddedsobol"), "{}", e);
    let e = Sampler::from_node(&node("ldsampler", vec![("jitter", Value::Boolean(true))])).unwrap_err();
    assert_eq!(e.loc.as_ref().map(|l| l.line), Some(4));
    assert!(e.msg.contains("jitter"), "{}", e);
    let e = Sampler::from_node(&node("independent", vec![("sample_count", Value::Integer(0))])).unwrap_err();
    assert!(e.msg.contains("sample_count"), "{}", e);
    let e = Sampler::from_node(&node("independent", vec![("sample_count", Value::Float(2.5))])).unwrap_err();
    assert!(e.msg.contains("integer"), "{}", e);
}

/// Per-pixel sums of every sample value, computed on `threads` threads with tiles in the
/// given order.
fn render(kind: SamplerKind, threads: usize, reverse: bool) -> Vec<u32> {
    use rayon::prelude::*;
    let (w, h, tile) = (24u32, 16u32, 8u32);
    let mut tiles: Vec<(u32, u32)> = (0..h / tile).flat_map(|ty| (0..w / tile).map(move |tx| (tx, ty))).collect();
    if reverse {
        tiles.reverse();
    }
    let proto = Sampler::new(kind, 16);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let mut out: Vec<(u32, u32, u32)> = pool.install(|| {
        tiles
            .par_iter()
            .flat_map_iter(|&(tx, ty)| {
                let mut s = proto.clone();
                let mut v = Vec::new();
                for y in ty * tile..(ty + 1) * tile {
                    for x in tx * tile..(tx + 1) * tile {
                        let mut acc = 0f32;
                        for i in 0..s.sample_count() {
                            s.start_pixel_sample([x, y], i);
                            acc += s.next_1d() + s.next_2d().x * 3.0 + s.next_2d().y * 7.0;
                        }
                        v.push((x, y, acc.to_bits()));
                    }
                }
                v
            })
            .collect()
    });
    out.sort();
    out.into_iter().map(|t| t.2).collect()
}

#[test]
fn same_values_whatever_the_thread_count_and_tile_order() {
    for kind in ALL {
        let a = render(kind, 1, false);
        assert_eq!(a, render(kind, 3, true), "{:?}", kind);
    }
}

#[test]
fn marginals_are_uniform() {
    // Chi-square over 128 bins of 65536 values per component; 127 degrees of freedom, whose
    // 99.99th percentile is about 190, so a correct sampler fails with probability < 1e-4 per
    // check (stratified ones score far lower).
    // Without jitter, stratified values sit at stratum centres by design: not uniform.
    for kind in ALL.into_iter().filter(|k| {
        !matches!(k, SamplerKind::Stratified { jitter: false } | SamplerKind::MultiJitter { jitter: false })
    }) {
        let mut s = Sampler::new(kind, 16);
        let mut bins = vec![[0u32; 128]; 5];
        for p in 0..4096u32 {
            for i in 0..16 {
                for (c, v) in draw(&mut s, [p % 64, p / 64], i, 4).iter().enumerate().take(5) {
                    bins[c][(v * 128.0) as usize] += 1;
                }
            }
        }
        for (c, b) in bins.iter().enumerate() {
            let e = 65536.0 / 128.0;
            let chi2: f64 = b.iter().map(|&n| (n as f64 - e).powi(2) / e).sum();
            assert!(chi2 < 190.0, "{:?} component {}: chi2 = {}", kind, c, chi2);
        }
    }
}

/// Rough cost per 2D sample (run with `--release --ignored --nocapture`).
#[test]
#[ignore]
fn bench_next_2d() {
    for kind in ALL {
        let mut s = Sampler::new(kind, 64);
        let t = std::time::Instant::now();
        let mut acc = 0f32;
        let n = 4_000_000u32;
        for k in 0..n / 8 {
            s.start_pixel_sample([k % 512, k / 512], k % 64);
            for _ in 0..8 {
                acc += s.next_2d().x;
            }
        }
        println!("{:?}: {:.1} ns per next_2d ({})", kind, t.elapsed().as_nanos() as f64 / n as f64, acc);
    }
}

/// Asserts the samples (component c: 1D, c + 1 and c + 2: a 2D request, as `draw` lays them out with
/// c = 0 the 1D and 1, 2 the 2D) form a (0, m, 2)-net for 2^m samples: each 1D stratum of 1/2^m and
/// each 2D elementary interval of area 1/2^m holds one point.
fn assert_net(samples: &[Vec<f32>], what: &str) {
    let n = samples.len();
    assert!(n.is_power_of_two(), "{}: {} samples", what, n);
    let m = n.trailing_zeros();
    for c in [0, 3] {
        let cells: Vec<usize> = samples.iter().map(|v| (v[c] * n as f32) as usize).collect();
        assert_permutation(&cells, n, &format!("{} 1D component {}", what, c));
    }
    for c in [1, 4] {
        for a in 0..=m {
            let (nx, ny) = (1u32 << a, 1u32 << (m - a));
            let cells: Vec<usize> =
                samples.iter().map(|v| (v[c] * nx as f32) as usize + nx as usize * (v[c + 1] * ny as f32) as usize).collect();
            assert_permutation(&cells, n, &format!("{} 2D component {} {}x{}", what, c, nx, ny));
        }
    }
}

/// `paddedsobol`'s samples 0..n of a pixel, for any n, split by the binary digits of n (largest first)
/// into (0, m, 2)-nets: stratified whatever prefix a progressive renderer stops at, for any sample count.
#[test]
fn paddedsobol_every_prefix_is_a_union_of_nets() {
    for (spp, seed) in [(4u32, 0u64), (64, 0), (1, 5), (1000, 9)] {
        let mut s = Sampler::new(SamplerKind::PaddedSobol, spp);
        s.set_seed(seed);
        for px in [[0u32, 0u32], [17, 3], [400, 299]] {
            let samples: Vec<Vec<f32>> = (0..2048).map(|i| draw(&mut s, px, i, 4)).collect();
            for m in 0..=11 {
                assert_net(&samples[..1 << m], &format!("spp {} seed {} pixel {:?} prefix 2^{}", spp, seed, px, m));
            }
            for n in [3usize, 37, 100, 1000, 1500] {
                let mut start = 0;
                for bit in (0..11).rev().filter(|b| n >> b & 1 == 1) {
                    assert_net(&samples[start..start + (1 << bit)], &format!("pixel {:?} prefix {} part {}", px, n, start));
                    start += 1 << bit;
                }
            }
        }
    }
}

/// Why `paddedsobol` exists: `ldsampler` shuffles the indices of a block of `sample_count`, so a prefix
/// of a block is a random subset of its net, not a net. A random 16 of 1024 points fill the 16 strata of
/// 1D once each with probability 16!/16^16 < 1.2e-6; over 8 pixels x 2 components none may.
#[test]
fn ldsampler_block_prefixes_are_not_stratified() {
    let mut s = Sampler::new(SamplerKind::LowDiscrepancy, 1024);
    let mut stratified = 0;
    for p in 0..8 {
        let samples: Vec<Vec<f32>> = (0..16).map(|i| draw(&mut s, [p, 1], i, 4)).collect();
        for c in [0, 3] {
            let mut seen = [0u32; 16];
            samples.iter().for_each(|v| seen[(v[c] * 16.0) as usize] += 1);
            stratified += seen.iter().all(|&k| k == 1) as u32;
        }
    }
    assert_eq!(stratified, 0);
}

/// Indicator of the disc of radius 0.4 at the square's centre (integral 0.16 pi): a discontinuous
/// integrand, as a shadow or object edge in a pixel.
fn disc(x: f32, y: f32) -> f64 {
    let (dx, dy) = (x as f64 - 0.5, y as f64 - 0.5);
    (dx * dx + dy * dy < 0.16) as u8 as f64
}

/// Mean squared error over `pixels` per-pixel estimates of the integral of `f` (exact value `exact`)
/// from samples 0..n of the 2D request after one 1D request, with the sampler's count `spp`.
fn prefix_mse(kind: SamplerKind, spp: u32, n: u32, pixels: u32, f: fn(f32, f32) -> f64, exact: f64) -> f64 {
    let mut s = Sampler::new(kind, spp);
    let mut se = 0.0;
    for p in 0..pixels {
        let mut sum = 0.0;
        for i in 0..n {
            s.start_pixel_sample([p % 64, p / 64], i);
            s.next_1d();
            let u = s.next_2d();
            sum += f(u.x, u.y);
        }
        se += (sum / n as f64 - exact).powi(2);
    }
    se / pixels as f64
}

/// Integration error of `paddedsobol` against `independent` (whose MSE is exactly variance/n) and against
/// `ldsampler` drawing more samples than its count of 64 (a full block and part of the next: what
/// covariance_adaptive's passes do with the scenes' 64), for a smooth and a discontinuous integrand, at
/// counts that are powers of two and not. Scrambled nets give MSE ~n^-3 (smooth) and ~n^-1.5 (disc). Every
/// bound leaves at least 40 % margin over the measured value (printed; session 16), over 5 sigma of the ~7 %
/// relative standard error of a ratio of two 2000-pixel MSEs (confidence > 99.99 % per check).
#[test]
fn paddedsobol_integrates_faster_than_independent_at_every_prefix() {
    let e = std::f64::consts::E;
    let smooth_exact = (e - 1.0) * 2.0 / std::f64::consts::PI;
    let smooth_var = (e * e - 1.0) / 4.0 - smooth_exact * smooth_exact;
    let disc_exact = 0.16 * std::f64::consts::PI;
    let disc_var = disc_exact * (1.0 - disc_exact);
    let pixels = 2000;
    for (name, f, exact, var) in [("smooth", integrand as fn(f32, f32) -> f64, smooth_exact, smooth_var), ("disc", disc, disc_exact, disc_var)] {
        let mut last = None;
        for n in [64u32, 100, 256, 1000, 1024] {
            let indep = var / n as f64;
            let ps = prefix_mse(SamplerKind::PaddedSobol, 64, n, pixels, f, exact);
            let ld = prefix_mse(SamplerKind::LowDiscrepancy, 64, n, pixels, f, exact);
            println!("{} n {}: paddedsobol {:.3e} ldsampler(64) {:.3e} independent {:.3e}", name, n, ps, ld, indep);
            // Smooth: n^-3 against n^-1 leaves > 100x at n = 64; disc: n^-1.5 against n^-1, > 4x at n = 64.
            let gain = if name == "smooth" { 50.0 } else { 3.0 };
            assert!(ps < indep / gain, "{} n {}: paddedsobol {} vs independent {}", name, n, ps, indep);
            if n % 64 != 0 && (name == "smooth" || n < 256) {
                // ldsampler's partial block is a random subset: paddedsobol's prefix must be below it (measured:
                // smooth 30x at 100 and 52x at 1000; disc 1.8x at 100, where the partial block is a third of the
                // samples; at 1000 the disc's edge strata dominate both: 1.27x, not asserted).
                let gain = if name == "smooth" { 10.0 } else { 1.25 };
                assert!(ps < ld / gain, "{} n {}: paddedsobol {} vs ldsampler {}", name, n, ps, ld);
            }
            if let Some((m, prev)) = last.filter(|_| n.is_power_of_two()) {
                // Faster than 1/n between powers of two (a prefix of 100 is 64 + 32 + 4: its 4-net dominates):
                // the error ratio below 0.25 of independent's m/n (smooth, measured 0.07-0.09) or 0.75 of it
                // (disc: n^-1.5 gives 0.5 for 4x the samples; measured 0.46-0.53).
                let rate = if name == "smooth" { 0.25 } else { 0.75 };
                assert!(ps / prev < rate * m as f64 / n as f64, "{} {} -> {}: {} -> {}", name, m, n, prev, ps);
            }
            if n.is_power_of_two() {
                last = Some((n, ps));
            }
        }
    }
}
