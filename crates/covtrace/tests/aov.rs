//! The `aov` integrator reports first-hit quantities that can be worked out by hand.
use covtrace::integrators::{NoProgress, RenderOptions};
use covtrace::testing::xml::Camera;
use std::path::Path;

#[test]
fn aovs_of_a_plane_seen_from_above() {
    // A 2x2 rectangle at z = 0 (normal +z), camera 3 units above looking down, 5x5 pixels
    // with a narrow field of view so every pixel sees the plane.
    let camera = Camera::new(10, "0, 0, 3", "0, 0, 0", 5, 5).sampler("independent", 16).rfilter("box");
    let xml = &format!(
        r#"<scene version="3.0.0">
        <integrator type="aov">
            <string name="aovs" value="dd:depth, nn:sh_normal, pp:position, uv:uv, ng:geo_normal, alb:albedo, sh:shape_index"/>
            <integrator type="direct"/>
        </integrator>
        {camera}
        <shape type="rectangle"><bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.4, 0.6"/></bsdf></shape>
        <emitter type="point"><point name="position" x="0" y="0" z="1"/></emitter>
    </scene>"#
    );
    let scene = covtrace::scene::load_str(xml, Path::new("aov.xml"), &[]).unwrap();
    let opts = RenderOptions { spp: None, time_budget: None, threads: 1, seed: 0 };
    let img = scene.integrator.render(&scene, &opts, &NoProgress).unwrap().image;
    let ch = |name: &str| img.channel_index(name).unwrap_or_else(|| panic!("channel {} in {:?}", name, img.channels));
    let c = img.pixel(2, 2);
    // The central pixel spans ±1° around the axis: depth 3 / cos(≤1°) ≈ 3.
    assert!((c[ch("dd")] - 3.0).abs() < 2e-3, "depth {}", c[ch("dd")]);
    for (n, want) in [("nn.X", 0.0), ("nn.Y", 0.0), ("nn.Z", 1.0), ("ng.Z", 1.0), ("pp.Z", 0.0)] {
        assert!((c[ch(n)] - want).abs() < 1e-4, "{} = {}", n, c[ch(n)]);
    }
    // Mitsuba's rectangle maps uv (0,0)-(1,1) over [-1,1]²: the centre is (0.5, 0.5).
    assert!((c[ch("uv.U")] - 0.5).abs() < 0.02 && (c[ch("uv.V")] - 0.5).abs() < 0.02);
    for (n, want) in [("alb.R", 0.2), ("alb.G", 0.4), ("alb.B", 0.6), ("sh", 0.0)] {
        assert!((c[ch(n)] - want).abs() < 1e-5, "{} = {}", n, c[ch(n)]);
    }
    // Looking down -z with up +y, the image's right is world +x (camera +x = left = world -x).
    assert!(img.pixel(0, 2)[ch("pp.X")] < -0.1 && img.pixel(4, 2)[ch("pp.X")] > 0.1);
    // The nested direct integrator fills R, G, B: point light 1 above, E = 1, L = ρ/π.
    let expect = 0.2 / std::f32::consts::PI;
    assert!((c[0] - expect).abs() < 0.01 * expect, "R = {} vs {}", c[0], expect);
}
