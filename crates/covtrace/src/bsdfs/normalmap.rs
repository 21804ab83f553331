//! `normalmap`: replaces the shading normal by one read from a tangent-space normal map, as
//! Mitsuba 3: n = normalize(sh_frame.to_world(2 rgb - 1)), s = dp/du made orthogonal to n.
//! (0.5, 0.5, 1) is the unperturbed normal. The nested BSDF is evaluated in that frame, and
//! directions on different sides of the original and the perturbed surface give zero.
//!
//! Parameters: `normalmap` (texture, linear values: use a `raw` bitmap), one nested `bsdf`.
use super::bumpmap::{Perturbation, Perturbed};
use super::mask::single_nested_bsdf;
use super::Bsdf;
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::{vec3, Frame};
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
    node.check_all_used(&["normalmap (texture)", "bsdf (nested)"])?;
    Ok(Arc::new(Perturbed { perturbation: NormalMap { normals }, nested }))
}

#[derive(Debug)]
pub struct NormalMap {
    pub normals: Arc<dyn Texture>,
}

impl Perturbation for NormalMap {
    fn frame(&self, si: &SurfaceInteraction) -> Frame {
        let c = self.normals.eval(si);
        let local = vec3(2.0 * c.r - 1.0, 2.0 * c.g - 1.0, 2.0 * c.b - 1.0);
        let n = si.sh_frame.to_world(local);
        let l = n.length();
        if !(l > 0.0) || !l.is_finite() {
            return si.sh_frame;
        }
        Frame::from_normal_tangent(n / l, si.dp_du)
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
        let nm = NormalMap { normals: Arc::new(Constant(rgb(0.5, 0.5, 1.0))) };
        for n in [Vec3::Z, vec3(0.3, -0.4, 0.866).normalize(), vec3(-0.9, 0.1, -0.2).normalize()] {
            let si = SurfaceInteraction::at_point(Vec3::ZERO, n, vec2(0.3, 0.3), 0.0, 0);
            let f = nm.frame(&si);
            assert!(close(f.n, si.sh_frame.n, 1e-6) && close(f.s, si.sh_frame.s, 1e-6) && close(f.t, si.sh_frame.t, 1e-6));
        }
    }

    #[test]
    fn tangent_space_normal_is_expressed_in_the_shading_frame() {
        // rgb (0.75, 0.5, 0.9) → (0.5, 0, 0.8) in (s, t, n).
        let nm = NormalMap { normals: Arc::new(Constant(rgb(0.75, 0.5, 0.9))) };
        let si = SurfaceInteraction::at_point(Vec3::ZERO, vec3(0.0, 1.0, 0.0), vec2(0.3, 0.3), 0.0, 0);
        let f = nm.frame(&si);
        let expect = (si.sh_frame.s * 0.5 + si.sh_frame.n * 0.8).normalize();
        assert!(close(f.n, expect, 1e-6), "{:?} vs {:?}", f.n, expect);
        let b = Perturbed { perturbation: nm, nested: Arc::new(Diffuse { reflectance: ColorParam::Constant(Color::splat(0.5)) }) };
        // Chi-square tests here: 2 directions. The third, grazing toward -s, lies below the
        // perturbed surface: the nested diffuse BSDF is black there (no flipping of invalid
        // normals, as Mitsuba 3's released normalmap).
        let [a, c, grazing] = test_directions();
        for wi in [a, c] {
            assert_bsdf_sampling_consistent(&b, &test_si(), wi, TransportMode::Radiance, 2);
        }
        assert!(b.sample(&test_si(), grazing, 0.5, vec2(0.5, 0.5), TransportMode::Radiance).is_none());
        assert!(b.flags() == crate::bsdfs::BsdfFlags::DIFFUSE_REFLECTION);
    }
}
