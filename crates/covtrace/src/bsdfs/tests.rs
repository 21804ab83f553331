//! Loading the BSDF plugins from XML: defaults, nesting, and located errors.
use super::chi2::{load_bsdf_xml, test_directions, test_si};
use super::phong::Phong;
use super::{Bsdf, BsdfFlags, TransportMode};
use crate::math::{vec3, Color};
use crate::textures::{ColorParam, FloatParam};

fn same_eval(a: &dyn Bsdf, b: &dyn Bsdf) {
    let si = test_si();
    for wi in test_directions() {
        for wo in test_directions() {
            let wo = vec3(-wo.x, wo.y, wo.z);
            let (x, y) = (a.eval(&si, wi, wo, TransportMode::Radiance), b.eval(&si, wi, wo, TransportMode::Radiance));
            assert!((x.r - y.r).abs() <= 1e-5 * x.r.abs().max(1.0), "{x:?} vs {y:?}");
        }
    }
}

fn err(version: &str, body: &str) -> String {
    match load_bsdf_xml(version, body) {
        Ok(b) => panic!("expected an error, loaded {b:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn phong_defaults_and_parameters() {
    let b = load_bsdf_xml("3.0.0", "<bsdf type=\"phong\"/>").unwrap();
    let d = Phong::new(FloatParam::Constant(30.0), ColorParam::Constant(Color::splat(0.2)), ColorParam::Constant(Color::splat(0.5)));
    same_eval(&*b, &d);
    assert_eq!(b.lobe_spectrum(&test_si(), b.flags()), super::LobeSpectrum::Phong { exponent: 30.0 });
    let b = load_bsdf_xml(
        "3.0.0",
        "<bsdf type=\"phong\"><float name=\"exponent\" value=\"12\"/><rgb name=\"specular_reflectance\" value=\"0.3\"/>\
         <rgb name=\"diffuse_reflectance\" value=\"0.1\"/></bsdf>",
    )
    .unwrap();
    let d = Phong::new(FloatParam::Constant(12.0), ColorParam::Constant(Color::splat(0.3)), ColorParam::Constant(Color::splat(0.1)));
    same_eval(&*b, &d);
    // Mitsuba 0.5 camelCase names go through the XML upgrade.
    let b = load_bsdf_xml(
        "0.5.0",
        "<bsdf type=\"phong\"><float name=\"exponent\" value=\"12\"/><spectrum name=\"specularReflectance\" value=\"0.3\"/>\
         <spectrum name=\"diffuseReflectance\" value=\"0.1\"/></bsdf>",
    )
    .unwrap();
    same_eval(&*b, &d);
    // Energy conservation as Mitsuba 0.5: 0.8 + 0.6 > 1 scales both by 0.99 / 1.4.
    let b = load_bsdf_xml(
        "3.0.0",
        "<bsdf type=\"phong\"><rgb name=\"specular_reflectance\" value=\"0.8\"/><rgb name=\"diffuse_reflectance\" value=\"0.6\"/></bsdf>",
    )
    .unwrap();
    let s = 0.99 / 1.4;
    let d = Phong::new(FloatParam::Constant(30.0), ColorParam::Constant(Color::splat(0.8 * s)), ColorParam::Constant(Color::splat(0.6 * s)));
    same_eval(&*b, &d);
    let e = err("3.0.0", "<bsdf type=\"phong\">\n<float name=\"exponnt\" value=\"3\"/></bsdf>");
    assert!(e.contains("test.xml") && e.contains(":3") && e.contains("exponnt"), "{e}");
    let e = err("3.0.0", "<bsdf type=\"phong\">\n<float name=\"exponent\" value=\"-3\"/></bsdf>");
    assert!(e.contains("exponent must be"), "{e}");
}

#[test]
fn wrappers_load_with_their_nested_plugins() {
    let two = load_bsdf_xml("3.0.0", "<bsdf type=\"twosided\"><bsdf type=\"diffuse\"/></bsdf>").unwrap();
    assert!(two.flags().has(BsdfFlags::TWO_SIDED));
    let back = two.eval(&test_si(), vec3(0.0, 0.0, -1.0), vec3(0.0, 0.0, -1.0), TransportMode::Radiance);
    assert!((back.r - 0.5 / std::f32::consts::PI).abs() < 1e-6);
    let two = load_bsdf_xml(
        "3.0.0",
        "<bsdf type=\"twosided\"><bsdf type=\"diffuse\"/><bsdf type=\"diffuse\"><rgb name=\"reflectance\" value=\"0.1\"/></bsdf></bsdf>",
    )
    .unwrap();
    let back = two.eval(&test_si(), vec3(0.0, 0.0, -1.0), vec3(0.0, 0.0, -1.0), TransportMode::Radiance);
    assert!((back.r - 0.1 / std::f32::consts::PI).abs() < 1e-6);
    let m = load_bsdf_xml(
        "3.0.0",
        "<bsdf type=\"mask\"><texture type=\"checkerboard\" name=\"opacity\"/><bsdf type=\"diffuse\"/></bsdf>",
    )
    .unwrap();
    assert!(m.flags().has(BsdfFlags::NULL) && m.flags().has(BsdfFlags::DIFFUSE_REFLECTION));
    let m = load_bsdf_xml("3.0.0", "<bsdf type=\"mask\"><float name=\"opacity\" value=\"0.25\"/><bsdf type=\"diffuse\"/></bsdf>").unwrap();
    let (wi, wo) = (test_directions()[0], test_directions()[1]);
    let e = m.eval(&test_si(), wi, wo, TransportMode::Radiance).r;
    assert!((e - 0.25 * 0.5 * wo.z / std::f32::consts::PI).abs() < 1e-6);
    let bl = load_bsdf_xml(
        "3.0.0",
        "<bsdf type=\"blendbsdf\"><float name=\"weight\" value=\"0.2\"/><bsdf type=\"diffuse\"/><bsdf type=\"phong\"/></bsdf>",
    )
    .unwrap();
    assert!(bl.flags().has(BsdfFlags::GLOSSY_REFLECTION));
    let n = load_bsdf_xml("3.0.0", "<bsdf type=\"null\"/>").unwrap();
    assert!(n.flags().has(BsdfFlags::NULL));
    let bm = load_bsdf_xml(
        "3.0.0",
        "<bsdf type=\"bumpmap\"><float name=\"scale\" value=\"0.5\"/><texture type=\"checkerboard\" name=\"anything\"/><bsdf type=\"diffuse\"/></bsdf>",
    )
    .unwrap();
    assert_eq!(bm.flags(), BsdfFlags::DIFFUSE_REFLECTION);
    let nm = load_bsdf_xml(
        "3.0.0",
        "<bsdf type=\"normalmap\"><texture type=\"checkerboard\" name=\"normalmap\"/><bsdf type=\"diffuse\"/></bsdf>",
    )
    .unwrap();
    assert_eq!(nm.flags(), BsdfFlags::DIFFUSE_REFLECTION);
    // A shared nested BSDF given by reference.
    let r = load_bsdf_xml(
        "3.0.0",
        "<bsdf type=\"diffuse\" id=\"d\"/><bsdf type=\"twosided\"><ref id=\"d\"/></bsdf>",
    )
    .unwrap();
    assert!(r.flags().has(BsdfFlags::TWO_SIDED));
}

#[test]
fn wrapper_errors_are_located() {
    let e = err("3.0.0", "<bsdf type=\"twosided\">\n</bsdf>");
    assert!(e.contains("test.xml:2") && e.contains("one or two nested bsdfs"), "{e}");
    let e = err("3.0.0", "<bsdf type=\"twosided\"><bsdf type=\"diffuse\"/><bsdf type=\"diffuse\"/><bsdf type=\"diffuse\"/></bsdf>");
    assert!(e.contains("found 3"), "{e}");
    let e = err("3.0.0", "<bsdf type=\"twosided\">\n<bsdf type=\"null\"/></bsdf>");
    assert!(e.contains("test.xml:3") && e.contains("without transmission"), "{e}");
    let e = err("3.0.0", "<bsdf type=\"mask\"/>");
    assert!(e.contains("exactly one nested bsdf"), "{e}");
    let e = err("3.0.0", "<bsdf type=\"blendbsdf\"><bsdf type=\"diffuse\"/></bsdf>");
    assert!(e.contains("two nested bsdfs, found 1"), "{e}");
    let e = err("3.0.0", "<bsdf type=\"bumpmap\"><bsdf type=\"diffuse\"/></bsdf>");
    assert!(e.contains("one nested texture"), "{e}");
    let e = err("3.0.0", "<bsdf type=\"normalmap\"><texture type=\"checkerboard\" name=\"normals\"/><bsdf type=\"diffuse\"/></bsdf>");
    assert!(e.contains("'normalmap'"), "{e}");
    let e = err("3.0.0", "<bsdf type=\"null\"><float name=\"x\" value=\"1\"/></bsdf>");
    assert!(e.contains("unsupported parameter 'x'"), "{e}");
    let e = err("3.0.0", "<bsdf type=\"diffuse\"><texture type=\"mesh_attribute\" name=\"reflectance\"><string name=\"name\" value=\"color\"/></texture></bsdf>");
    assert!(e.contains("must start with 'vertex_' or 'face_'"), "{e}");
}
