//! `bumpmap`: perturbs the shading frame by a height field, as Mitsuba 3: with h the nested
//! texture's first channel times `scale`, the tangents become
//! dp/du' = dp/du + n (∂h/∂u - n·dp/du) (likewise v), the normal their normalised cross
//! product (flipped to the geometric normal's side) and s the tangent dp/du made orthogonal.
//! The nested BSDF is evaluated in that frame; directions on different sides of the original
//! and the perturbed surface give zero. ∂h/∂u, ∂h/∂v are central differences in uv (step
//! 1/4096, below a texel of textures up to 4096 wide, so bilinear textures give their exact
//! per-texel slope away from texel edges).
//!
//! Parameters: one nested `texture` (any name: heights, usually a raw bitmap), `scale` (1),
//! one nested `bsdf`.
use super::mask::single_nested_bsdf;
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::{vec2, Color, Frame, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::Texture;
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let textures: Vec<_> = node.children_with_tag("texture").map(|c| c.node.clone()).collect();
    let height = match textures.as_slice() {
        [one] => loader.texture(one)?,
        _ => return Err(Error::at(&node.loc, format!("bumpmap: expected exactly one nested texture, found {}", textures.len()))),
    };
    let scale = node.float("scale", 1.0)? as f32;
    let nested = single_nested_bsdf(node, loader)?;
    node.check_all_used(&["scale", "texture (heights)", "bsdf (nested)"])?;
    Ok(Arc::new(Perturbed { perturbation: Bump { height, scale }, nested }))
}

/// How a wrapper BSDF tilts the shading frame at a point.
pub trait Perturbation: Send + Sync + std::fmt::Debug {
    /// The perturbed shading frame, in world space.
    fn frame(&self, si: &SurfaceInteraction) -> Frame;
}

#[derive(Debug)]
pub struct Bump {
    pub height: Arc<dyn Texture>,
    pub scale: f32,
}

const FD_STEP: f32 = 1.0 / 4096.0;

impl Bump {
    /// scale · (∂h/∂u, ∂h/∂v).
    pub fn gradient(&self, si: &SurfaceInteraction) -> Vec2 {
        let mut s = *si;
        let mut h = |du: f32, dv: f32| {
            s.uv = vec2(si.uv.x + du, si.uv.y + dv);
            self.height.eval(&s).r
        };
        let gu = (h(FD_STEP, 0.0) - h(-FD_STEP, 0.0)) / (2.0 * FD_STEP);
        let gv = (h(0.0, FD_STEP) - h(0.0, -FD_STEP)) / (2.0 * FD_STEP);
        vec2(gu * self.scale, gv * self.scale)
    }
}

impl Perturbation for Bump {
    fn frame(&self, si: &SurfaceInteraction) -> Frame {
        let g = self.gradient(si);
        let n = si.sh_frame.n;
        let dp_du = si.dp_du + n * (g.x - n.dot(si.dp_du));
        let dp_dv = si.dp_dv + n * (g.y - n.dot(si.dp_dv));
        let c = dp_du.cross(dp_dv);
        let l = c.length();
        if !(l > 0.0) || !l.is_finite() {
            return si.sh_frame;
        }
        let mut np = c / l;
        if np.dot(si.ng) < 0.0 {
            np = -np;
        }
        Frame::from_normal_tangent(np, si.dp_du)
    }
}

/// A nested BSDF seen in a perturbed shading frame (bumpmap, normalmap).
#[derive(Debug)]
pub struct Perturbed<P: Perturbation> {
    pub perturbation: P,
    pub nested: Arc<dyn Bsdf>,
}

impl<P: Perturbation> Perturbed<P> {
    /// The interaction handed to the nested BSDF and the map from local to perturbed-local.
    #[inline]
    fn setup(&self, si: &SurfaceInteraction) -> SurfaceInteraction {
        let mut p = *si;
        p.sh_frame = self.perturbation.frame(si);
        p
    }
    #[inline]
    fn to_perturbed(si: &SurfaceInteraction, p: &SurfaceInteraction, w: Vec3) -> Vec3 {
        p.sh_frame.to_local(si.sh_frame.to_world(w))
    }
}

impl<P: Perturbation> Bsdf for Perturbed<P> {
    fn flags(&self) -> BsdfFlags {
        self.nested.flags()
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> Color {
        let p = self.setup(si);
        let (pwi, pwo) = (Self::to_perturbed(si, &p, wi), Self::to_perturbed(si, &p, wo));
        if !(wo.z * pwo.z > 0.0) {
            return Color::BLACK;
        }
        self.nested.eval(&p, pwi, pwo, mode)
    }
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> f32 {
        let p = self.setup(si);
        let (pwi, pwo) = (Self::to_perturbed(si, &p, wi), Self::to_perturbed(si, &p, wo));
        if !(wo.z * pwo.z > 0.0) {
            return 0.0;
        }
        self.nested.pdf(&p, pwi, pwo, mode)
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        let p = self.setup(si);
        let mut s = self.nested.sample(&p, Self::to_perturbed(si, &p, wi), u1, u2, mode)?;
        let wo = si.sh_frame.to_local(p.sh_frame.to_world(s.wo));
        if !(wo.z * s.wo.z > 0.0) {
            return None;
        }
        s.wo = wo;
        Some(s)
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.nested.albedo(si)
    }
    /// The nested BSDF's, at the perturbed shading point.
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        self.nested.lobe_spectrum(&self.setup(si), sampled)
    }
    /// The nested BSDF's (the perturbation's own spectrum, an angular modulation, is not analysed).
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        self.nested.texture_spectrum(&self.setup(si), sampled)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::bsdfs::chi2::{assert_bsdf_sampling_consistent, test_directions, test_si};
    use crate::bsdfs::diffuse::Diffuse;
    use crate::math::vec3;
    use crate::textures::ColorParam;

    /// a + b·u + c·v in every channel.
    #[derive(Debug)]
    pub(crate) struct Linear(pub f32, pub f32, pub f32);
    impl Texture for Linear {
        fn eval(&self, si: &SurfaceInteraction) -> Color {
            Color::splat(self.0 + self.1 * si.uv.x + self.2 * si.uv.y)
        }
        fn mean(&self) -> Color {
            Color::splat(self.0 + 0.5 * (self.1 + self.2))
        }
    }

    fn diffuse() -> Arc<dyn Bsdf> {
        Arc::new(Diffuse { reflectance: ColorParam::Constant(Color::splat(0.5)) })
    }

    fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
        (a - b).length() < tol
    }

    #[test]
    fn constant_height_keeps_the_frame() {
        let si = test_si();
        let b = Bump { height: Arc::new(Linear(0.7, 0.0, 0.0)), scale: 3.0 };
        let f = b.frame(&si);
        assert!(close(f.n, si.sh_frame.n, 1e-6) && close(f.s, si.sh_frame.s, 1e-6) && close(f.t, si.sh_frame.t, 1e-6));
        // Also on a tilted point whose dp/du is not unit length.
        let n = vec3(0.3, -0.4, 0.866).normalize();
        let mut si2 = crate::geometry::SurfaceInteraction::at_point(Vec3::ZERO, n, vec2(0.2, 0.9), 0.0, 0);
        si2.dp_du = si2.sh_frame.s * 2.5;
        si2.dp_dv = si2.sh_frame.t * 0.5;
        let f = b.frame(&si2);
        assert!(close(f.n, si2.sh_frame.n, 1e-5) && close(f.s, si2.sh_frame.s, 1e-5));
        // And the BSDF then equals the nested one.
        let pb = Perturbed { perturbation: b, nested: diffuse() };
        let (wi, wo) = (test_directions()[1], test_directions()[0]);
        let (e, d) = (pb.eval(&si, wi, wo, TransportMode::Radiance), diffuse().eval(&si, wi, wo, TransportMode::Radiance));
        assert!((e.r - d.r).abs() < 1e-6);
    }

    #[test]
    fn linear_height_tilts_the_normal() {
        // h = 0.3 u - 0.2 v, scale 2, on the plane z = 0 with dp/du = x, dp/dv = y:
        // n ∝ (-∂h/∂u, -∂h/∂v, 1) = (-0.6, 0.4, 1).
        let si = test_si();
        assert!(close(si.dp_du, Vec3::X, 1e-6) && close(si.dp_dv, Vec3::Y, 1e-6));
        let b = Bump { height: Arc::new(Linear(0.1, 0.3, -0.2)), scale: 2.0 };
        let f = b.frame(&si);
        assert!(close(f.n, vec3(-0.6, 0.4, 1.0).normalize(), 1e-3), "{:?}", f.n);
        assert!(f.s.dot(f.n).abs() < 1e-5 && (f.s.cross(f.t) - f.n).length() < 1e-5);
    }

    #[test]
    fn sampling_matches_pdf_in_a_tilted_frame() {
        // Chi-square tests here: 3 directions.
        let b = Perturbed { perturbation: Bump { height: Arc::new(Linear(0.0, 0.5, 0.25)), scale: 1.0 }, nested: diffuse() };
        for wi in test_directions() {
            assert_bsdf_sampling_consistent(&b, &test_si(), wi, TransportMode::Radiance, 3);
        }
    }
}
