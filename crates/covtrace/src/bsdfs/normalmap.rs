//! `normalmap`: replaces the shading normal by one read from a tangent-space normal map, as
//! Mitsuba 3: n = 2 rgb - 1 in the shading frame's (s, t, n) coordinates, so (0.5, 0.5, 1) is the
//! unperturbed normal. The nested BSDF is then seen in the perturbed frame (see
//! [`Perturbed`]: flipping of normals facing away from wi, bump-terminator shadowing).
//!
//! Parameters: `normalmap` (texture, linear values: use a `raw` bitmap), `flip_invalid_normals`
//! (true), `use_shadowing_function` (true), one nested `bsdf`.
use super::bumpmap::{Perturbation, Perturbed};
use super::mask::single_nested_bsdf;
use super::Bsdf;
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::{vec3, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::Texture;
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let normals = match node.child_named("normalmap") {
        Some(c) if c.node.tag == "texture" => {
            let n = c.node.clone();
            loader.texture(&n)?
        }
        Some(c) => return Err(Error::at(&c.loc, format!("normalmap: 'normalmap' must be a texture, found {}", c.node.describe()))),
        None => return Err(Error::at(&node.loc, "normalmap: missing the nested texture named 'normalmap'")),
    };
    let nested = single_nested_bsdf(node, loader)?;
    let b = Perturbed::load(node, NormalMap { normals }, nested)?;
    node.check_all_used(&["normalmap (texture)", "flip_invalid_normals", "use_shadowing_function", "bsdf (nested)"])?;
    Ok(Arc::new(b))
}

#[derive(Debug)]
pub struct NormalMap {
    pub normals: Arc<dyn Texture>,
}

impl Perturbation for NormalMap {
    fn normal(&self, si: &SurfaceInteraction) -> Vec3 {
        let c = self.normals.eval(si);
        vec3(2.0 * c.r - 1.0, 2.0 * c.g - 1.0, 2.0 * c.b - 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsdfs::chi2::{assert_bsdf_sampling_consistent, test_directions, test_si};
    use crate::bsdfs::diffuse::Diffuse;
    use crate::bsdfs::{Bsdf, TransportMode};
    use crate::math::{rgb, vec2, Color, Vec3};
    use crate::textures::ColorParam;

    #[derive(Debug)]
    struct Constant(Color);
    impl Texture for Constant {
        fn eval(&self, _: &SurfaceInteraction) -> Color {
            self.0
        }
        fn mean(&self) -> Color {
            self.0
        }
    }

    fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
        (a - b).length() < tol
    }

    #[test]
    fn half_half_one_is_the_identity() {
        let nm = Perturbed::new(NormalMap { normals: Arc::new(Constant(rgb(0.5, 0.5, 1.0))) }, white());
        for n in [Vec3::Z, vec3(0.3, -0.4, 0.866).normalize(), vec3(-0.9, 0.1, -0.2).normalize()] {
            let si = SurfaceInteraction::at_point(Vec3::ZERO, n, vec2(0.3, 0.3), 0.0, 0);
            let f = nm.local_frame(&si, vec3(0.2, 0.1, 0.9).normalize());
            assert!(close(f.n, Vec3::Z, 1e-6) && close(f.s, Vec3::X, 1e-6) && close(f.t, Vec3::Y, 1e-6));
        }
    }

    fn white() -> Arc<dyn Bsdf> {
        Arc::new(Diffuse { reflectance: ColorParam::Constant(Color::splat(1.0)) })
    }

    #[test]
    fn matches_mitsuba_values() {
        // Mitsuba 3.9.1's normalmap (rawconstant (0.8, 0.5, 0.8), i.e. n ∝ (0.6, 0, 0.6)) over a
        // white diffuse BSDF on the plane: eval for incident directions above the perturbed
        // surface, and below it (−0.8, 0, 0.6), where the normal is mirrored to (−0.6, 0, 0.6).
        let b = Perturbed::new(NormalMap { normals: Arc::new(Constant(rgb(0.8, 0.5, 0.8))) }, white());
        let si = test_si();
        let above = [(vec3(0.0, 0.0, 1.0), 0.22507906), (vec3(0.6, 0.0, 0.8), 0.30975818), (vec3(-0.6, 0.0, 0.8), 0.04425117), (vec3(0.0, 0.6, 0.8), 0.17700468)];
        let below = [(vec3(0.0, 0.0, 1.0), 0.22507906), (vec3(0.6, 0.0, 0.8), 0.04425117), (vec3(-0.6, 0.0, 0.8), 0.30975818), (vec3(0.0, 0.6, 0.8), 0.17700468)];
        for (wis, cases) in [([Vec3::Z, vec3(0.5, 0.0, 0.866).normalize()], above), ([vec3(-0.8, 0.0, 0.6), vec3(-0.95, 0.0, 0.312).normalize()], below)] {
            for wi in wis {
                for (wo, want) in cases {
                    let e = b.eval(&si, wi, wo, TransportMode::Radiance).r;
                    assert!((e - want).abs() < 2e-5, "wi {wi:?} wo {wo:?}: {e} vs Mitsuba {want}");
                }
            }
        }
        // Without flipping, the incident direction below the perturbed surface sees black.
        let plain = Perturbed { flip_invalid_normals: false, ..Perturbed::new(NormalMap { normals: Arc::new(Constant(rgb(0.8, 0.5, 0.8))) }, white()) };
        assert!(plain.eval(&si, vec3(-0.8, 0.0, 0.6), Vec3::Z, TransportMode::Radiance).is_black());
    }

    #[test]
    fn tangent_space_normal_is_expressed_in_the_shading_frame() {
        // rgb (0.75, 0.5, 0.9) → (0.5, 0, 0.8) in (s, t, n).
        let b = Perturbed::new(NormalMap { normals: Arc::new(Constant(rgb(0.75, 0.5, 0.9))) }, Arc::new(Diffuse { reflectance: ColorParam::Constant(Color::splat(0.5)) }));
        let si = SurfaceInteraction::at_point(Vec3::ZERO, vec3(0.0, 1.0, 0.0), vec2(0.3, 0.3), 0.0, 0);
        let f = b.local_frame(&si, Vec3::Z);
        let world = si.sh_frame.to_world(f.n);
        let expect = (si.sh_frame.s * 0.5 + si.sh_frame.n * 0.8).normalize();
        assert!(close(world, expect, 1e-6), "{:?} vs {:?}", world, expect);
        // Chi-square tests here: 3 directions; the grazing one, toward -s, lies below the
        // perturbed surface and samples the mirrored normal's lobe.
        for wi in test_directions() {
            assert_bsdf_sampling_consistent(&b, &test_si(), wi, TransportMode::Radiance, 3);
        }
        assert!(b.flags() == crate::bsdfs::BsdfFlags::DIFFUSE_REFLECTION);
    }
}
