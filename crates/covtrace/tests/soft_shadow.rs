//! The image-space covariance of a soft shadow follows the penumbra's width (issue 6, session 15).
//!
//! A straight blocker edge at height h over a diffuse floor, under a square light of half-size a at height H
//! offset beside it: the floor's penumbra is a ramp of width W = 2a·h/(H − h) (similar triangles), centred
//! where the edge's shadow falls. The camera looks straight down at the penumbra's centre, so the centre
//! pixels lie in its middle whatever the blocker's height. Traced with the covariance adaptive's default
//! grid (cone, 64 voxels), the penumbra's image-space covariance across the edge must fall as 1/W² (the
//! geometric oracle: nothing but the distances changes) and stay across the edge (the window is rank one
//! along the edge normal); without occlusion there is no shadow term at all.
use covtrace::frequency::buffer::{trace_scene, CovarianceBuffer, SceneBufferOptions};
use covtrace::frequency::grid::{build_occlusion_grid, GridKind, NoOcclusion, OcclusionField};
use covtrace::integrators::NoProgress;
use covtrace::testing::xml::Camera;

const LIGHT_HEIGHT: f64 = 2.0;
const LIGHT_HALF: f64 = 0.3;
const LIGHT_X: f64 = -1.0;
/// Floor width covered by the image (128 px).
const VIEW: f64 = 0.8;
const RES: u32 = 128;

/// Where the edge's shadow falls (floor x) and the penumbra's width, both in scene units.
fn penumbra(h: f64) -> (f64, f64) {
    ((0.0 - LIGHT_X) * h / (LIGHT_HEIGHT - h), 2.0 * LIGHT_HALF * h / (LIGHT_HEIGHT - h))
}

/// Floor (y = 0, 4×4), light (facing down, centred at x = LIGHT_X), blocker (the half-plane x < 0 at height
/// `h`, 2 wide), camera at height 3 above the penumbra's centre, `RES`² pixels over `VIEW`.
fn scene(h: f64) -> covtrace::scene::Scene {
    let (xc, _) = penumbra(h);
    let fov = 2.0 * (0.5 * VIEW / 3.0f64).atan().to_degrees();
    let camera = Camera::new(fov, &format!("{xc}, 3, 0"), &format!("{xc}, 0, 0"), RES, RES).fov_x().up("0, 0, -1").sampler("independent", 16);
    let xml = format!(
        r#"<scene version="3.0.0">
    <integrator type="direct"/>
    {camera}
    <shape type="rectangle">
        <transform name="to_world"><scale value="2"/><rotate x="1" angle="-90"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale value="{LIGHT_HALF}"/><rotate x="1" angle="90"/><translate x="{LIGHT_X}" y="{LIGHT_HEIGHT}"/></transform>
        <emitter type="area"><rgb name="radiance" value="10"/></emitter>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><translate x="-1" y="{h}"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf>
    </shape>
</scene>"#
    );
    covtrace::scene::load_str(&xml, std::path::Path::new("soft_shadow.xml"), &[]).expect("scene loads")
}

/// Mean image-space covariance (cycles²/px²) of the `size`² pixels at the image centre, `paths` each.
fn centre_cov2(h: f64, occlusion: &dyn OcclusionField, size: u32, paths: u32, seed: u64) -> [[f64; 2]; 2] {
    let mut s = scene(h);
    s.film.set_crop_window([RES / 2 - size / 2, RES / 2 - size / 2], [size, size]).unwrap();
    let b: CovarianceBuffer = trace_scene(&s, occlusion, &SceneBufferOptions { paths, seed, threads: 0, ..Default::default() }, &NoProgress).unwrap();
    let lit: Vec<_> = b.pixels.iter().filter(|p| p.weight > 0.0).collect();
    assert!(lit.len() == b.pixels.len(), "every penumbra pixel sees part of the light");
    let mut m = [[0.0; 2]; 2];
    for p in &lit {
        for i in 0..2 {
            for j in 0..2 {
                m[i][j] += p.cov2[i][j] / lit.len() as f64;
            }
        }
    }
    m
}

/// Blocker heights 0.2 and 0.5: penumbrae 10.7 and 32 px wide (ratio 3), centre windows of 6 × 6 px (inside the
/// narrow one's middle 56 %), 64 paths a pixel, grid and tracer seeds 0–2. The across-edge covariance ratio must be
/// 9 within 15 % at every seed (measured 9.16, 9.47, 9.35: the per-path window 1/(4π²d²) is heavy-tailed in d, but
/// 2304 paths a window hold the seeds within 3 %), the along-edge part below a fifth of the across part (measured
/// 1/570 and 1/270), and without occlusion the centre carries no shadow frequency (below 1/100 of the traced).
#[test]
fn penumbra_covariance_falls_with_the_square_of_its_width() {
    let (narrow, wide) = (0.2, 0.5);
    let (wn, ww) = (penumbra(narrow).1, penumbra(wide).1);
    let px = VIEW / RES as f64;
    println!("penumbra widths {:.1} and {:.1} px", wn / px, ww / px);
    let expect = (ww / wn).powi(2);
    let mut ratios = Vec::new();
    for seed in 0..3u64 {
        let mut across = [0.0; 2];
        for (k, &h) in [narrow, wide].iter().enumerate() {
            let s = scene(h);
            let grid = build_occlusion_grid(&s, GridKind::Cone, 64, seed).unwrap();
            let m = centre_cov2(h, &grid, 6, 64, seed);
            // The edge runs along world z, the image's vertical: across it is the image's x.
            println!("seed {seed}, h {h}: cov2 xx {:.4e} xy {:.4e} yy {:.4e}", m[0][0], m[0][1], m[1][1]);
            assert!(m[1][1] < 0.2 * m[0][0], "h {h}: the shadow's frequency is not across the edge: {m:?}");
            across[k] = m[0][0];
            if seed == 0 {
                let none = centre_cov2(h, &NoOcclusion, 6, 64, seed);
                assert!(none[0][0] + none[1][1] < 0.01 * m[0][0], "h {h}: without occlusion {none:?} vs {m:?}");
            }
        }
        ratios.push(across[0] / across[1]);
    }
    println!("across-edge covariance narrow/wide per seed {ratios:?}, expected {expect:.2}");
    for r in &ratios {
        assert!((r / expect - 1.0).abs() < 0.15, "narrow/wide {r} vs {expect} (per seed {ratios:?})");
    }
}
