//! The covariance buffer on the thesis's scenes (`scenes/fig5_*.xml`) responds as figs. 5.6–5.8 describe.
//! Each test traces crop windows of a scene at a small resolution and compares window means of the
//! image-space covariance `cov2` (cycles² per pixel²; larger = higher frequency = smaller filters).
//! The tracer is deterministic for a seed, so the comparisons are repeatable; window means over 64 pixels
//! of 16–32 paths keep the Monte Carlo spread of the compared quantities to a few percent, far below the
//! factors the tests ask for (the in-focus bound of the lens test is the exception, see there).
use covtrace::frequency::buffer::{trace_scene, CovarianceBuffer, SceneBufferOptions};
use covtrace::frequency::grid::NoOcclusion;
use covtrace::frequency::linalg::{self, Mat2};
use covtrace::integrators::NoProgress;
use covtrace::testing::xml::Camera;
use std::path::Path;

fn scene_path(file: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes").join(file)
}

/// The buffer of a `size`² window centred on `centre` (film pixels) of `file` at `res`, with defines.
fn window(file: &str, res: [u32; 2], defines: &[(&str, &str)], centre: [u32; 2], size: u32, paths: u32, seed: u64) -> CovarianceBuffer {
    let mut d: Vec<(String, String)> = vec![("width".into(), res[0].to_string()), ("height".into(), res[1].to_string())];
    d.extend(defines.iter().map(|(k, v)| (k.to_string(), v.to_string())));
    let scene = covtrace::scene::load_file(&scene_path(file), &d).unwrap_or_else(|e| panic!("{}: {}", file, e));
    window_of(scene, centre, size, paths, seed)
}

fn window_of(scene: covtrace::scene::Scene, centre: [u32; 2], size: u32, paths: u32, seed: u64) -> CovarianceBuffer {
    window_with(scene, &NoOcclusion, centre, size, paths, seed)
}

fn window_with(
    mut scene: covtrace::scene::Scene,
    occlusion: &dyn covtrace::frequency::grid::OcclusionField,
    centre: [u32; 2],
    size: u32,
    paths: u32,
    seed: u64,
) -> CovarianceBuffer {
    let offset = [centre[0] - size / 2, centre[1] - size / 2];
    scene.film.set_crop_window(offset, [size, size]).unwrap();
    let opts = SceneBufferOptions { paths, seed, threads: 0, ..Default::default() };
    trace_scene(&scene, occlusion, &opts, &NoProgress).unwrap()
}

/// Mean image covariance over the window's pixels with light.
fn mean_cov2(b: &CovarianceBuffer) -> Mat2 {
    let lit: Vec<&_> = b.pixels.iter().filter(|p| p.weight > 0.0).collect();
    assert!(lit.len() * 2 > b.pixels.len(), "most of the window should receive light");
    let mut m = [[0.0; 2]; 2];
    for p in &lit {
        m = linalg::add(&m, &p.cov2);
    }
    linalg::scale(&m, 1.0 / lit.len() as f64)
}

fn tr(m: &Mat2) -> f64 {
    m[0][0] + m[1][1]
}

const PHONG: &str = "fig5_8_phong_spheres.xml";
const PHONG_RES: [u32; 2] = [192, 96];
/// Image centres of the four spheres' upper halves (where the highlights are) at 192×96.
const SPHERES: [[u32; 2]; 4] = [[24, 38], [72, 38], [120, 38], [168, 38]];

#[test]
fn fig5_8_higher_phong_exponent_gives_smaller_filters() {
    let f: Vec<f64> = SPHERES.iter().map(|&c| tr(&mean_cov2(&window(PHONG, PHONG_RES, &[], c, 8, 16, 1)))).collect();
    println!("trace of mean cov2 for exponents 10, 50, 250, 2000: {:?}", f);
    for k in 0..3 {
        assert!(f[k + 1] > f[k], "exponent rises from sphere {} to {} but the frequency does not: {:?}", k, k + 1, f);
    }
}

/// Fig. 5.7's effect on a glossy object: the third sphere moving along the image's y (`-D motion=0.1`,
/// 0.2 units over the shutter, about 6 pixels at 192×96) gets filters stretched along y: the image
/// spectrum loses frequency along y much more than along x.
#[test]
fn fig5_7_motion_elongates_filters_along_the_motion() {
    let still = mean_cov2(&window(PHONG, PHONG_RES, &[], SPHERES[2], 8, 16, 1));
    let moving = mean_cov2(&window(PHONG, PHONG_RES, &[("motion", "0.1")], SPHERES[2], 8, 16, 1));
    println!("static {:?}\nmoving {:?}", still, moving);
    let (ry, rx) = (moving[1][1] / still[1][1], moving[0][0] / still[0][0]);
    assert!(ry < 0.5, "motion along y should remove most of the y frequency: yy ratio {}", ry);
    assert!(ry < 0.6 * rx, "the loss should be along the motion: yy ratio {} vs xx ratio {}", ry, rx);
    // Filter elongation: the filter's long axis (the spectrum's short one) points along y.
    let e = covtrace::frequency::Ellipse::of(&moving);
    let short = if e.std[0] < e.std[1] { e.axes[0] } else { e.axes[1] };
    assert!(short[1].abs() > 0.9, "the spectrum's narrow axis {:?} should be y", short);
}

/// Two Phong spheres under a square light (above the camera side) seen through a thin lens focused
/// (5 units) on the right one; the left one is 2.5 units from the lens. At 160×120 the right sphere is
/// centred near (111, 60) with a radius of 15 pixels, the left one near (27, 60) with 31. `$aperture` is
/// the lens radius.
fn lens_scene() -> String {
    let camera = Camera::new(40, "0, 0.5, 5", "0, 0.5, 0", 160, 120).fov_x().lens("$aperture", 5).sampler("independent", 4);
    format!(
        r#"<scene version="3.0.0">
    <default name="aperture" value="0.01"/>
    <integrator type="path"><integer name="max_depth" value="3"/></integrator>
    {camera}
    <shape type="sphere">
        <point name="center" x="0.7" y="0.5" z="0"/><float name="radius" value="0.35"/>
        <bsdf type="phong"><float name="exponent" value="250"/><rgb name="specular_reflectance" value="0.45"/></bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="-0.6" y="0.5" z="2.5"/><float name="radius" value="0.35"/>
        <bsdf type="phong"><float name="exponent" value="250"/><rgb name="specular_reflectance" value="0.45"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="0.5"/><rotate x="1" angle="90"/><translate y="3" z="3.5"/></transform>
        <emitter type="area"><rgb name="radiance" value="20"/></emitter>
    </shape>
    <emitter type="constant"><rgb name="radiance" value="0.1"/></emitter>
</scene>"#
    )
}

fn lens_window(aperture: &str, centre: [u32; 2]) -> Mat2 {
    let scene = covtrace::scene::load_str(&lens_scene(), Path::new("lens.xml"), &[("aperture".into(), aperture.into())]).unwrap();
    mean_cov2(&window_of(scene, centre, 8, 32, 1))
}

/// Fig. 5.6: a larger lens lowers the image-space frequency out of focus and leaves it in focus. Lens
/// radii 0.01, 0.05, 0.1, 0.2: out of focus, every step up must lower the frequency (trace of the mean
/// `cov2`) and the largest must remove more than half of the smallest's; in focus, every radius must stay
/// within 10 % of the smallest's (the radii sample different rays through the lens, so the in-focus means
/// differ by their Monte Carlo spread, about 1 % at 64 pixels × 32 paths).
#[test]
fn fig5_6_larger_lens_lowers_frequency_out_of_focus_only() {
    let radii = ["0.01", "0.05", "0.1", "0.2"];
    let near: Vec<f64> = radii.iter().map(|r| tr(&lens_window(r, [27, 50]))).collect();
    let focus: Vec<f64> = radii.iter().map(|r| tr(&lens_window(r, [111, 55]))).collect();
    println!("lens radii {:?}\nout of focus {:?}\nin focus {:?}", radii, near, focus);
    for k in 0..3 {
        assert!(near[k + 1] < near[k], "out of focus, lens {} -> {} should lower the frequency: {:?}", radii[k], radii[k + 1], near);
    }
    assert!(near[3] < 0.5 * near[0], "out of focus, the largest lens should remove most frequency: {:?}", near);
    for k in 1..4 {
        assert!((focus[k] / focus[0] - 1.0).abs() < 0.1, "in focus, the lens size should not matter: {:?}", focus);
    }
}

/// Fig. 5.6 on the thesis's own scene (diffuse checkerboard, uniform sky). Its only frequency content
/// is the checkerboard texture, so this needs texture spectra in the tracer.
#[test]
fn fig5_6_checkerboard_larger_lens_blurs_out_of_focus_rows() {
    let res = [160, 120];
    // Rows near the camera (y = 105, out of focus) and at the focus distance (y = 60).
    let near = |ap: &str| mean_cov2(&window("fig5_6_dof_checkerboard.xml", res, &[("aperture", ap)], [80, 105], 8, 16, 1));
    let focus = |ap: &str| mean_cov2(&window("fig5_6_dof_checkerboard.xml", res, &[("aperture", ap)], [80, 60], 8, 16, 1));
    let (ns, nl, fs, fl) = (near("0.02"), near("0.15"), focus("0.02"), focus("0.15"));
    assert!(tr(&ns) > 0.0 && tr(&fs) > 0.0, "the checkerboard should carry frequency");
    assert!(tr(&nl) < 0.5 * tr(&ns), "near rows: {:?} -> {:?}", ns, nl);
    assert!((tr(&fl) / tr(&fs) - 1.0).abs() < 0.25, "focus rows: {:?} -> {:?}", fs, fl);
}

/// Fig. 5.7 on the thesis's own scene: the moving checkerboard's filters are stretched along y compared
/// with the static wall's. Needs texture spectra, as above.
#[test]
fn fig5_7_moving_checkerboard_filters_stretch_along_y() {
    let res = [128, 128];
    let board = mean_cov2(&window("fig5_7_moving_checkerboard.xml", res, &[], [64, 64], 8, 16, 1));
    let wall = mean_cov2(&window("fig5_7_moving_checkerboard.xml", res, &[], [10, 10], 8, 16, 1));
    assert!(tr(&board) > 0.0 && tr(&wall) > 0.0, "the checkerboards should carry frequency");
    assert!(board[1][1] / board[0][0] < 0.5 * wall[1][1] / wall[0][0], "board {:?}, wall {:?}", board, wall);
}

/// Fig. 5.14's shadow claim ("the filters are small in the high frequency regions (caustic and shadow)")
/// on the soft shadow of fig. 4.10 (`scenes/fig4_10_tilted_blocker.xml`, pixel (32, 32) is mid-penumbra):
/// with the normal occlusion grid (64 voxels), the penumbra's image-space frequency is more than 100× the
/// unshadowed floor's (pixel (32, 6)); without occlusion information the two are alike (within 3×), so the
/// contrast comes from the occluder. The caustic half is `tests/thesis_scenes.rs`,
/// `fig5_14_caustic_gives_high_frequency`.
#[test]
fn fig5_14_shadows_give_high_frequency() {
    use covtrace::frequency::grid::{build_occlusion_grid, GridKind};
    let load = || covtrace::scene::load_file(&scene_path("fig4_10_tilted_blocker.xml"), &[]).unwrap();
    let scene = load();
    let grid = build_occlusion_grid(&scene, GridKind::Normal, 64, 0).unwrap();
    let shadow = tr(&mean_cov2(&window_with(load(), &grid, [32, 32], 6, 16, 1)));
    let lit = tr(&mean_cov2(&window_with(load(), &grid, [32, 6], 6, 16, 1)));
    let shadow0 = tr(&mean_cov2(&window_with(load(), &NoOcclusion, [32, 32], 6, 16, 1)));
    let lit0 = tr(&mean_cov2(&window_with(load(), &NoOcclusion, [32, 6], 6, 16, 1)));
    println!("with grid: penumbra {} lit {}; without: penumbra {} lit {}", shadow, lit, shadow0, lit0);
    assert!(shadow > 100.0 * lit, "penumbra {} vs lit floor {}", shadow, lit);
    assert!(shadow0 < 3.0 * lit0 && lit0 < 3.0 * shadow0, "without occlusion: penumbra {} vs lit {}", shadow0, lit0);
}
