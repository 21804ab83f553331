use super::Wavefront;
use crate::film::Image;
use crate::integrators::{Integrator, NoProgress, RenderOptions};
use crate::scene::Scene;
use crate::testing::xml::Camera;
use crate::testing::{sidak_level, welch_p_value, MeanEstimate};

/// A small scene with every kind of vertex `path` handles: diffuse, glossy (roughconductor, roughplastic,
/// phong), delta (dielectric, conductor) and pass-through (twosided over mask/null is not needed) surfaces,
/// a textured diffuse floor, an area rectangle, a sphere light, a point light and a constant environment.
fn mixed_scene(integrator: &str, sampler: &str, spp: u32) -> String {
    let camera = Camera::new(50, "0, 1.2, 4", "0, 0.6, 0", 24, 16).sampler(sampler, spp).rfilter("gaussian");
    format!(
        r#"<scene version="3.0.0">
        {integrator}
        {camera}
        <shape type="rectangle">
            <transform name="to_world"><rotate x="1" angle="-90"/><scale value="3"/></transform>
            <bsdf type="diffuse"><texture type="checkerboard" name="reflectance">
                <rgb name="color0" value="0.2, 0.3, 0.7"/><rgb name="color1" value="0.8, 0.7, 0.3"/></texture></bsdf>
        </shape>
        <shape type="sphere"><point name="center" x="-1.1" y="0.5" z="0"/><float name="radius" value="0.5"/>
            <bsdf type="roughconductor"><float name="alpha" value="0.2"/></bsdf></shape>
        <shape type="sphere"><point name="center" x="0" y="0.5" z="0.3"/><float name="radius" value="0.5"/>
            <bsdf type="dielectric"/></shape>
        <shape type="sphere"><point name="center" x="1.1" y="0.5" z="0"/><float name="radius" value="0.5"/>
            <bsdf type="roughplastic"><float name="alpha" value="0.1"/><rgb name="diffuse_reflectance" value="0.6, 0.2, 0.2"/></bsdf></shape>
        <shape type="cube"><transform name="to_world"><scale value="0.3"/><translate x="0.3" y="0.3" z="-1.2"/></transform>
            <bsdf type="phong"><float name="exponent" value="40"/></bsdf></shape>
        <shape type="rectangle"><transform name="to_world"><scale value="0.4"/><translate x="-0.6" y="1.2" z="-1.5"/></transform>
            <bsdf type="conductor"/></shape>
        <shape type="rectangle">
            <transform name="to_world"><scale value="0.5"/><rotate x="1" angle="90"/><translate y="2.5"/></transform>
            <emitter type="area"><rgb name="radiance" value="6"/></emitter>
        </shape>
        <shape type="sphere"><point name="center" x="1.5" y="1.6" z="-0.8"/><float name="radius" value="0.15"/>
            <emitter type="area"><rgb name="radiance" value="10, 8, 5"/></emitter></shape>
        <emitter type="point"><point name="position" x="-1.5" y="2" z="1"/><rgb name="intensity" value="2"/></emitter>
        <emitter type="constant"><rgb name="radiance" value="0.1, 0.15, 0.2"/></emitter>
    </scene>"#
    )
}

fn load(xml: &str) -> Scene {
    crate::scene::load_str(xml, std::path::Path::new("wavefront_test.xml"), &[]).unwrap()
}

fn render(integrator: &dyn Integrator, scene: &Scene, spp: u32, seed: u64) -> Image {
    let opts = RenderOptions { spp: Some(spp), time_budget: None, threads: 2, seed };
    integrator.render(scene, &opts, &NoProgress).unwrap().image
}

/// The wavefront integrator draws the same sampler dimensions, makes the same calls and splats in the same
/// order as `path`: every pixel value is equal, for each depth setting, with emitters hidden or not, and for
/// a stateless (independent) and a cached (ldsampler) sampler. Also selected by the XML parameter.
#[test]
fn wavefront_image_equals_path_bit_for_bit() {
    for (params, sampler) in [
        ("", "independent"),
        (r#"<integer name="max_depth" value="1"/>"#, "independent"),
        (r#"<integer name="max_depth" value="2"/>"#, "ldsampler"),
        (r#"<integer name="max_depth" value="6"/><integer name="rr_depth" value="2"/><boolean name="hide_emitters" value="true"/>"#, "ldsampler"),
        (r#"<integer name="max_depth" value="0"/>"#, "independent"),
    ] {
        let scalar = load(&mixed_scene(&format!(r#"<integrator type="path">{params}</integrator>"#), sampler, 4));
        let wave = load(&mixed_scene(&format!(r#"<integrator type="path">{params}<boolean name="wavefront" value="true"/></integrator>"#), sampler, 4));
        assert!(format!("{:?}", wave.integrator).contains("Wavefront"), "the XML parameter selects it");
        assert!(!format!("{:?}", scalar.integrator).contains("Wavefront"));
        let a = render(&*scalar.integrator, &scalar, 4, 3);
        let b = render(&*wave.integrator, &scalar, 4, 3);
        let from_cli = render(&Wavefront::of(&*scalar.integrator).unwrap(), &scalar, 4, 3);
        assert_eq!(a.data.len(), b.data.len());
        let differ = a.data.iter().zip(&b.data).filter(|(x, y)| x.to_bits() != y.to_bits()).count();
        assert_eq!(differ, 0, "{params} {sampler}: {differ} of {} values differ", a.data.len());
        assert!(a.data.iter().zip(&from_cli.data).all(|(x, y)| x.to_bits() == y.to_bits()));
        if !params.contains("\"0\"") {
            assert!(a.data.iter().any(|&v| v > 0.0), "the scene renders something");
        }
    }
}

/// Per pixel and channel, batch means over `batches` renders of `spp` samples (seeds from `seed0`).
fn batch_stats(integrator: &dyn Integrator, scene: &Scene, spp: u32, batches: u32, seed0: u64) -> Vec<MeanEstimate> {
    let mut sum: Vec<f64> = Vec::new();
    let mut sum2: Vec<f64> = Vec::new();
    for k in 0..batches {
        let img = render(integrator, scene, spp, seed0 + k as u64);
        let rgb: Vec<f64> = (0..img.width as usize * img.height as usize).flat_map(|i| (0..3).map(move |c| (i, c))).map(|(i, c)| img.data[i * img.channels.len() + c] as f64).collect();
        if sum.is_empty() {
            sum = vec![0.0; rgb.len()];
            sum2 = vec![0.0; rgb.len()];
        }
        for (j, v) in rgb.iter().enumerate() {
            sum[j] += v;
            sum2[j] += v * v;
        }
    }
    let n = batches as f64;
    sum.iter()
        .zip(&sum2)
        .map(|(&s, &s2)| {
            let mean = s / n;
            let var = ((s2 - n * mean * mean) / (n - 1.0)).max(0.0);
            MeanEstimate { mean, var_of_mean: var / n, dof: n - 1.0 }
        })
        .collect()
}

/// Independent renders (different seeds) of `path` and of its wavefront form have the same expectation
/// in every pixel: Welch's test per pixel and channel on batch means, at a family-wise level of 1 %
/// (Šidák-corrected over all tests), so an unchanged estimator fails this test 1 time in 100.
/// Returns the number of rejected tests and how many there were.
fn same_expectation(scene: &Scene, spp: u32, batches: u32) -> (usize, usize, f64) {
    let wave = Wavefront::of(&*scene.integrator).expect("a path integrator");
    let a = batch_stats(&*scene.integrator, scene, spp, batches, 1);
    let b = batch_stats(&wave, scene, spp, batches, 1000);
    let alpha = sidak_level(0.01, a.len());
    let mut min_p = 1.0f64;
    let rejected = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| {
            // Floor: two values equal but for rounding (black pixels) are not significant.
            let p = welch_p_value(**x, **y, 1e-12);
            min_p = min_p.min(p);
            !(p > alpha)
        })
        .count();
    (rejected, a.len(), min_p)
}

#[test]
fn wavefront_and_path_agree_in_expectation_on_non_diffuse_surfaces() {
    let scene = load(&mixed_scene(r#"<integrator type="path"><integer name="max_depth" value="8"/></integrator>"#, "independent", 16));
    let (rejected, tests, min_p) = same_expectation(&scene, 16, 12);
    println!("mixed scene: {rejected} of {tests} rejected, min p {min_p:.3e}");
    assert_eq!(rejected, 0, "min p {min_p:.3e}");
}

#[test]
fn wavefront_and_path_agree_in_expectation_on_cbox() {
    let Some(shared) = crate::testing::shared_dir("wavefront cbox test") else { return };
    let xml = shared.join("scenes/mitsuba-data/scenes/cbox/cbox.xml");
    let defines = [("res".to_string(), "24".to_string()), ("max_depth".to_string(), "6".to_string())];
    let scene = crate::scene::load_file(&xml, &defines).unwrap();
    let (rejected, tests, min_p) = same_expectation(&scene, 16, 12);
    println!("cbox: {rejected} of {tests} rejected, min p {min_p:.3e}");
    assert_eq!(rejected, 0, "min p {min_p:.3e}");
}

/// The test above can fail: the wavefront render of a scene whose emitters are 10 % brighter is rejected.
#[test]
fn the_expectation_test_detects_a_ten_percent_brighter_scene() {
    let base = mixed_scene(r#"<integrator type="path"><integer name="max_depth" value="3"/></integrator>"#, "independent", 16);
    let scene = load(&base);
    let brighter = load(&base.replace(r#"<rgb name="radiance" value="6"/>"#, r#"<rgb name="radiance" value="6.6"/>"#)
        .replace(r#"value="10, 8, 5""#, r#"value="11, 8.8, 5.5""#)
        .replace(r#"<rgb name="intensity" value="2"/>"#, r#"<rgb name="intensity" value="2.2"/>"#)
        .replace(r#"value="0.1, 0.15, 0.2""#, r#"value="0.11, 0.165, 0.22""#));
    let a = batch_stats(&*scene.integrator, &scene, 64, 12, 1);
    let b = batch_stats(&Wavefront::of(&*brighter.integrator).unwrap(), &brighter, 64, 12, 1000);
    let alpha = sidak_level(0.01, a.len());
    let rejected = a.iter().zip(&b).filter(|(x, y)| !(welch_p_value(**x, **y, 1e-12) > alpha)).count();
    println!("10 % brighter: {rejected} of {} rejected", a.len());
    assert!(rejected > 0, "a 10 % brighter scene passes");
}
