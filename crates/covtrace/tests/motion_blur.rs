//! Motion blur is validated against its definition: a render of a moving sphere over the
//! shutter equals the average of static renders at stratified times across the shutter.
use covtrace::film::Image;
use covtrace::integrators::{NoProgress, RenderOptions};
use covtrace::testing::xml::Camera;
use std::path::Path;

/// A sphere sliding along x (and spinning about y, which shows rotation keys too) between
/// shutter times 0 and 1, over a floor, lit by a point light and a dim sky.
fn scene(shutter_open: f32, shutter_close: f32, spp: u32) -> String {
    let camera = Camera::new(40, "0, 1.5, 5", "0, 0.3, 0", 64, 48).shutter(shutter_open, shutter_close).sampler("ldsampler", spp);
    format!(
        r#"<scene version="3.0.0">
    <integrator type="direct"/>
    {camera}
    <shape type="rectangle">
        <transform name="to_world"><scale value="4"/><rotate x="1" angle="-90"/></transform>
    </shape>
    <shape type="sphere">
        <animation name="to_world">
            <transform time="0"><scale value="0.5"/><rotate y="1" angle="0"/><translate x="-1" y="0.5"/></transform>
            <transform time="1"><scale value="0.5"/><rotate y="1" angle="60"/><translate x="1" y="0.5"/></transform>
        </animation>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.8, 0.3, 0.2"/></bsdf>
    </shape>
    <emitter type="point"><point name="position" x="1" y="3" z="2"/><rgb name="intensity" value="8"/></emitter>
    <emitter type="constant"><rgb name="radiance" value="0.1"/></emitter>
</scene>"#
    )
}

fn render(xml: &str, seed: u64) -> Image {
    let scene = covtrace::scene::load_str(xml, Path::new("motion.xml"), &[]).expect("scene loads");
    let opts = RenderOptions { spp: None, time_budget: None, threads: 0, seed };
    scene.integrator.render(&scene, &opts, &NoProgress).expect("renders").image
}

/// Means of the R, G, B values over 8x8-pixel blocks.
fn block_means(img: &Image) -> Vec<f64> {
    let (bw, bh) = (img.width / 8, img.height / 8);
    let mut out = vec![0.0; (bw * bh * 3) as usize];
    for y in 0..bh * 8 {
        for x in 0..bw * 8 {
            let p = img.pixel(x, y);
            let b = ((y / 8) * bw + x / 8) as usize;
            for c in 0..3 {
                out[b * 3 + c] += p[c] as f64 / 64.0;
            }
        }
    }
    out
}

fn rms_diff(a: &[f64], b: &[f64]) -> f64 {
    (a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>() / a.len() as f64).sqrt()
}

fn mean2(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| 0.5 * (x + y)).collect()
}

/// Two independent replicates of the time-averaged image: blurred renders, and averages of
/// static renders at K stratified times (each replicate with its own seeds and time jitter).
#[test]
fn moving_render_matches_average_of_static_renders() {
    const K: u32 = 32;
    let blurred = [render(&scene(0.0, 1.0, 128), 1), render(&scene(0.0, 1.0, 128), 2)].map(|i| block_means(&i));
    let statics: Vec<Vec<f64>> = (0..2u64)
        .map(|rep| {
            let mut acc = vec![0.0; blurred[0].len()];
            for k in 0..K {
                // Stratified times, jittered per replicate so the two replicates are independent.
                let jitter = if rep == 0 { 0.25 } else { 0.75 };
                let t = (k as f32 + jitter) / K as f32;
                let img = block_means(&render(&scene(t, t, 8), 100 + rep * 1000 + k as u64));
                for (a, v) in acc.iter_mut().zip(img) {
                    *a += v / K as f64;
                }
            }
            acc
        })
        .collect();

    // Noise of one replicate, measured from the spread between replicates of the same thing.
    let noise_blur = rms_diff(&blurred[0], &blurred[1]) / 2f64.sqrt();
    let noise_static = rms_diff(&statics[0], &statics[1]) / 2f64.sqrt();
    // The difference of the two two-replicate means has variance (σa² + σb²) / 2.
    let expected = ((noise_blur * noise_blur + noise_static * noise_static) / 2.0).sqrt();
    let diff = rms_diff(&mean2(&blurred[0], &blurred[1]), &mean2(&statics[0], &statics[1]));
    // 144 block-channel values: an RMS estimated from them has a relative spread of about
    // 1/sqrt(2·144) ≈ 6%, so exceeding 1.6× (plus a 0.2% floor for the time quadrature of K=32
    // strata) has a chance far below 0.1% if the two agree in expectation.
    let scale = mean2(&blurred[0], &blurred[1]).iter().sum::<f64>() / blurred[0].len() as f64;
    let bound = 1.6 * expected + 0.002 * scale;
    println!("rms difference {:.5}, expected from noise {:.5} (blur {:.5}, static {:.5}), bound {:.5}", diff, expected, noise_blur, noise_static, bound);
    assert!(diff <= bound, "blurred render differs from the time average: {} > {}", diff, bound);

    // The same test must reject a render that is not blurred (the sphere frozen mid-shutter).
    let frozen = [render(&scene(0.5, 0.5, 128), 3), render(&scene(0.5, 0.5, 128), 4)].map(|i| block_means(&i));
    let diff_frozen = rms_diff(&mean2(&frozen[0], &frozen[1]), &mean2(&statics[0], &statics[1]));
    println!("frozen render: rms difference {:.5}", diff_frozen);
    assert!(diff_frozen > 3.0 * bound, "the comparison is sensitive enough to see missing motion blur");
}
