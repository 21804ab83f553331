//! `bumpmap`: perturbs the shading frame by a height field, as Mitsuba 3: with h the nested
//! texture read as a scalar (`eval_1`) times `scale`, the tangents become
//! dp/du' = dp/du + n (∂h/∂u - n·dp/du) (likewise v) and the normal their normalised cross
//! product, flipped to the geometric normal's side. The nested BSDF is then seen in the
//! perturbed frame (see [`Perturbed`]). ∂h/∂u, ∂h/∂v come from `Texture::eval_1_grad` (a
//! bitmap's exact bilinear slope).
//!
//! Parameters: one nested `texture` (any name: heights, usually a raw bitmap), `scale` (1),
//! `flip_invalid_normals` (true), `use_shadowing_function` (true), one nested `bsdf`.
use super::mask::single_nested_bsdf;
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::{vec3, Color, Frame, Vec2, Vec3};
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
    let b = Perturbed::load(node, Bump { height, scale }, nested)?;
    node.check_all_used(&["scale", "flip_invalid_normals", "use_shadowing_function", "texture (heights)", "bsdf (nested)"])?;
    Ok(Arc::new(b))
}

/// How a wrapper BSDF tilts the shading normal at a point.
pub trait Perturbation: Send + Sync + std::fmt::Debug {
    /// The perturbed normal in the coordinates of `si.sh_frame`, not necessarily unit length.
    fn normal(&self, si: &SurfaceInteraction) -> Vec3;
}

#[derive(Debug)]
pub struct Bump {
    pub height: Arc<dyn Texture>,
    pub scale: f32,
}

impl Bump {
    /// scale · (∂h/∂u, ∂h/∂v).
    pub fn gradient(&self, si: &SurfaceInteraction) -> Vec2 {
        let g = self.height.eval_1_grad(si);
        Vec2 { x: g.x * self.scale, y: g.y * self.scale }
    }
}

impl Perturbation for Bump {
    fn normal(&self, si: &SurfaceInteraction) -> Vec3 {
        let g = self.gradient(si);
        let n = si.sh_frame.n;
        let dp_du = si.dp_du + n * (g.x - n.dot(si.dp_du));
        let dp_dv = si.dp_dv + n * (g.y - n.dot(si.dp_dv));
        let c = dp_du.cross(dp_dv);
        let l = c.length();
        if !(l > 0.0) || !l.is_finite() {
            return Vec3::Z;
        }
        let np = if c.dot(si.ng) < 0.0 { -c / l } else { c / l };
        si.sh_frame.to_local(np)
    }
}

/// A nested BSDF seen in a perturbed shading frame (bumpmap, normalmap), as Mitsuba 3.9:
/// - `flip_invalid_normals`: where the incident direction lies below the perturbed surface
///   (`cos θi · (wi·n) ≤ 0`), the normal's tangential part is mirrored (Schüssler et al. 2017),
///   so such points stay lit instead of going black;
/// - the perturbed frame is (s, t, n) with s the shading frame's s made orthogonal to n;
/// - directions on different sides of the original and the perturbed surface give zero;
/// - `use_shadowing_function`: the response is scaled by Estevez et al.'s bump-terminator
///   shadowing (Ray Tracing Gems, 2019) `2 / (1 + √(1 + α² tan²θo))`, α² = min(tan²θn / 8, 1),
///   θ measured from the unperturbed normal.
#[derive(Debug)]
pub struct Perturbed<P: Perturbation> {
    pub perturbation: P,
    pub nested: Arc<dyn Bsdf>,
    pub flip_invalid_normals: bool,
    pub use_shadowing_function: bool,
}

/// tan²θ of a local direction.
#[inline]
fn tan2(w: Vec3) -> f32 {
    let c2 = w.z * w.z;
    (1.0 - c2).max(0.0) / c2
}

/// Estevez et al.'s shadowing of a perturbed normal `n` toward `wo` (both local).
#[inline]
pub fn shadow_terminator(n: Vec3, wo: Vec3) -> f32 {
    let a2 = (0.125 * tan2(n)).min(1.0);
    2.0 / (1.0 + (1.0 + a2 * tan2(wo)).sqrt())
}

impl<P: Perturbation> Perturbed<P> {
    pub fn new(perturbation: P, nested: Arc<dyn Bsdf>) -> Perturbed<P> {
        Perturbed { perturbation, nested, flip_invalid_normals: true, use_shadowing_function: true }
    }
    /// With the `flip_invalid_normals` and `use_shadowing_function` flags of `node`.
    pub fn load(node: &Node, perturbation: P, nested: Arc<dyn Bsdf>) -> Result<Perturbed<P>> {
        Ok(Perturbed {
            perturbation,
            nested,
            flip_invalid_normals: node.boolean("flip_invalid_normals", true)?,
            use_shadowing_function: node.boolean("use_shadowing_function", true)?,
        })
    }
    /// The perturbed frame relative to `si.sh_frame`, for the local incident direction `wi`.
    pub fn local_frame(&self, si: &SurfaceInteraction, wi: Vec3) -> Frame {
        let mut n = self.perturbation.normal(si);
        if self.flip_invalid_normals && wi.z * wi.dot(n) <= 0.0 {
            n = vec3(-n.x, -n.y, n.z);
        }
        let l = n.length();
        let n = if l > 0.0 && l.is_finite() { n / l } else { Vec3::Z };
        let s = Vec3::X - n * n.x;
        let ls = s.length();
        let s = if ls > 0.0 && ls.is_finite() { s / ls } else { Vec3::Y };
        Frame { s, t: n.cross(s), n }
    }
    /// The interaction handed to the nested BSDF and the perturbed frame relative to `si`'s.
    #[inline]
    fn setup(&self, si: &SurfaceInteraction, wi: Vec3) -> (SurfaceInteraction, Frame) {
        let local = self.local_frame(si, wi);
        let mut p = *si;
        let b = &si.sh_frame;
        p.sh_frame = Frame { s: b.to_world(local.s), t: b.to_world(local.t), n: b.to_world(local.n) };
        (p, local)
    }
    #[inline]
    fn shadowing(&self, local: &Frame, wo: Vec3) -> f32 {
        if self.use_shadowing_function { shadow_terminator(local.n, wo) } else { 1.0 }
    }
}

impl<P: Perturbation> Bsdf for Perturbed<P> {
    fn flags(&self) -> BsdfFlags {
        self.nested.flags()
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> Color {
        let (p, local) = self.setup(si, wi);
        let pwo = local.to_local(wo);
        if !(wo.z * pwo.z > 0.0) {
            return Color::BLACK;
        }
        self.nested.eval(&p, local.to_local(wi), pwo, mode) * self.shadowing(&local, wo)
    }
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> f32 {
        let (p, local) = self.setup(si, wi);
        let pwo = local.to_local(wo);
        if !(wo.z * pwo.z > 0.0) {
            return 0.0;
        }
        self.nested.pdf(&p, local.to_local(wi), pwo, mode)
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        let (p, local) = self.setup(si, wi);
        let mut s = self.nested.sample(&p, local.to_local(wi), u1, u2, mode)?;
        let wo = local.to_world(s.wo);
        if !(wo.z * s.wo.z > 0.0) {
            return None;
        }
        s.wo = wo;
        s.weight = s.weight * self.shadowing(&local, wo);
        Some(s)
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.nested.albedo(si)
    }
    /// The nested BSDF's, at the perturbed shading point (perturbed for the incident direction
    /// `si.wi_world`).
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        self.nested.lobe_spectrum(&self.setup(si, si.sh_frame.to_local(si.wi_world)).0, sampled)
    }
    /// The nested BSDF's (the perturbation's own spectrum, an angular modulation, is not analysed).
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        self.nested.texture_spectrum(&self.setup(si, si.sh_frame.to_local(si.wi_world)).0, sampled)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::bsdfs::chi2::{assert_bsdf_sampling_consistent, test_directions, test_si};
    use crate::bsdfs::diffuse::Diffuse;
    use crate::math::vec2;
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
        assert!(close(b.normal(&si), Vec3::Z, 1e-6));
        // Also on a tilted point whose dp/du is not unit length.
        let n = vec3(0.3, -0.4, 0.866).normalize();
        let mut si2 = crate::geometry::SurfaceInteraction::at_point(Vec3::ZERO, n, vec2(0.2, 0.9), 0.0, 0);
        si2.dp_du = si2.sh_frame.s * 2.5;
        si2.dp_dv = si2.sh_frame.t * 0.5;
        assert!(close(b.normal(&si2), Vec3::Z, 1e-5));
        // And the BSDF then equals the nested one (no tilt: no shadowing either).
        let pb = Perturbed::new(b, diffuse());
        let f = pb.local_frame(&si2, test_directions()[1]);
        assert!(close(f.s, Vec3::X, 1e-5) && close(f.t, Vec3::Y, 1e-5) && close(f.n, Vec3::Z, 1e-5));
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
        let b = Perturbed::new(Bump { height: Arc::new(Linear(0.1, 0.3, -0.2)), scale: 2.0 }, diffuse());
        let f = b.local_frame(&si, Vec3::Z);
        assert!(close(f.n, vec3(-0.6, 0.4, 1.0).normalize(), 1e-3), "{:?}", f.n);
        assert!(f.s.dot(f.n).abs() < 1e-5 && (f.s.cross(f.t) - f.n).length() < 1e-5);
    }

    #[test]
    fn matches_mitsuba_values() {
        // Mitsuba 3.9.1's bumpmap over a white diffuse BSDF, heights with gradient (0.32, 0.16)
        // on the plane (dp/du = x, dp/dv = y), wi = z: eval for four directions wo (shadowing and
        // flipping at their defaults).
        let white: Arc<dyn Bsdf> = Arc::new(Diffuse { reflectance: ColorParam::Constant(Color::splat(1.0)) });
        let b = Perturbed::new(Bump { height: Arc::new(Linear(0.1, 0.32, 0.16)), scale: 1.0 }, white);
        let si = test_si();
        for (wo, want) in [
            (vec3(0.0, 0.0, 1.0), 0.29971),
            (vec3(0.6, 0.0, 0.8), 0.18181),
            (vec3(-0.6, 0.0, 0.8), 0.29664),
            (vec3(0.0, 0.6, 0.8), 0.21052),
        ] {
            for wi in [Vec3::Z, vec3(0.9, 0.0, 0.3).normalize(), vec3(-0.9, 0.0, 0.3).normalize()] {
                let e = b.eval(&si, wi, wo, TransportMode::Radiance).r;
                assert!((e - want).abs() < 2e-5, "wi {wi:?} wo {wo:?}: {e} vs Mitsuba {want}");
            }
        }
    }

    #[test]
    fn sampling_matches_pdf_in_a_tilted_frame() {
        // Chi-square tests here: 3 directions.
        let b = Perturbed::new(Bump { height: Arc::new(Linear(0.0, 0.5, 0.25)), scale: 1.0 }, diffuse());
        for wi in test_directions() {
            assert_bsdf_sampling_consistent(&b, &test_si(), wi, TransportMode::Radiance, 3);
        }
    }
}
