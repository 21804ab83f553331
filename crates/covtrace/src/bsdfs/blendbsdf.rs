//! `blendbsdf`: the linear blend (1 - w) f₀ + w f₁ of two nested BSDFs (Mitsuba 3).
//! Sampling picks BSDF 1 with probability w. Unlike Mitsuba 3, a smooth sample reports the
//! blended pdf (1 - w) p₀ + w p₁ and the weight blend(f) / blend(p), so `sample` agrees with
//! `pdf` for MIS; a delta sample keeps the nested weight.
//!
//! Parameters: `weight` (float or texture, first channel, clamped to [0, 1]; 0.5), two
//! nested `bsdf`s (the first at weight 0, the second at weight 1).
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::{Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::FloatParam;
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let weight = loader.float_param(node, "weight", Some(0.5))?.unwrap();
    let children: Vec<_> = node.children_with_tag("bsdf").map(|c| c.node.clone()).collect();
    node.check_all_used(&["weight", "bsdf (two nested)"])?;
    match children.as_slice() {
        [a, b] => {
            let (a, b) = (loader.bsdf(a)?, loader.bsdf(b)?);
            Ok(Arc::new(BlendBsdf { weight, bsdfs: [a, b] }))
        }
        _ => Err(Error::at(&node.loc, format!("blendbsdf: expected two nested bsdfs, found {}", children.len()))),
    }
}

#[derive(Debug)]
pub struct BlendBsdf {
    pub weight: FloatParam,
    pub bsdfs: [Arc<dyn Bsdf>; 2],
}

impl BlendBsdf {
    #[inline]
    fn weight(&self, si: &SurfaceInteraction) -> f32 {
        self.weight.eval(si).clamp(0.0, 1.0)
    }
}

impl BlendBsdf {
    /// The component that can have produced the lobe `sampled`; when both can, the one more likely
    /// sampled (weight w picks BSDF 1, ties go to BSDF 0).
    fn component(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> usize {
        let lobes = super::lobes_in(sampled, self.flags());
        let has = |k: usize| self.bsdfs[k].flags().has(lobes);
        match (has(0), has(1)) {
            (true, false) => 0,
            (false, true) => 1,
            _ => (self.weight(si) > 0.5) as usize,
        }
    }
}

impl Bsdf for BlendBsdf {
    fn flags(&self) -> BsdfFlags {
        self.bsdfs[0].flags().union(self.bsdfs[1].flags())
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> Color {
        let w = self.weight(si);
        self.bsdfs[0].eval(si, wi, wo, mode) * (1.0 - w) + self.bsdfs[1].eval(si, wi, wo, mode) * w
    }
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> f32 {
        let w = self.weight(si);
        self.bsdfs[0].pdf(si, wi, wo, mode) * (1.0 - w) + self.bsdfs[1].pdf(si, wi, wo, mode) * w
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        let w = self.weight(si);
        let (pick, u1) = if u1 < w { (1, u1 / w) } else { (0, (u1 - w) / (1.0 - w)) };
        let mut s = self.bsdfs[pick].sample(si, wi, u1.min(1.0 - f32::EPSILON), u2, mode)?;
        if s.lobe.has(BsdfFlags::DELTA) {
            return Some(s);
        }
        let pdf = self.pdf(si, wi, s.wo, mode);
        if !(pdf > 0.0) {
            return None;
        }
        s.weight = self.eval(si, wi, s.wo, mode) / pdf;
        s.pdf = pdf;
        Some(s)
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        let w = self.weight(si);
        self.bsdfs[0].albedo(si) * (1.0 - w) + self.bsdfs[1].albedo(si) * w
    }
    /// The component that can have produced the sampled lobe (the only one whose flags contain it);
    /// when both can, the one more likely sampled (weight w picks BSDF 1, ties go to BSDF 0). For a
    /// connection (`flags()`), the weight-dominant component's answer for the lobes it has.
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        self.bsdfs[self.component(si, sampled)].lobe_spectrum(si, sampled)
    }
    /// The weight texture (property 6) with the component's (chosen as in `lobe_spectrum`).
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        let c = self.bsdfs[self.component(si, sampled)].texture_spectrum(si, sampled);
        crate::textures::spectrum::product(self.weight.spectrum(si), c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsdfs::chi2::{assert_bsdf_sampling_consistent, test_directions, test_si};
    use crate::bsdfs::diffuse::Diffuse;
    use crate::bsdfs::phong::Phong;
    use crate::math::vec3;
    use crate::textures::ColorParam;

    // Chi-square tests in this module: 3 directions × 2 weights.
    const TESTS: usize = 6;

    fn parts() -> [Arc<dyn Bsdf>; 2] {
        [
            Arc::new(Diffuse { reflectance: ColorParam::Constant(Color::splat(0.7)) }),
            Arc::new(Phong::new(FloatParam::Constant(40.0), ColorParam::Constant(Color::splat(0.5)), ColorParam::Constant(Color::BLACK))),
        ]
    }

    #[test]
    fn eval_is_the_lerp_of_evals() {
        let si = test_si();
        let [a, b] = parts();
        let (wi, wo) = (vec3(0.4, 0.1, 0.9).normalize(), vec3(-0.35, -0.1, 0.93).normalize());
        let (fa, fb) = (a.eval(&si, wi, wo, TransportMode::Radiance), b.eval(&si, wi, wo, TransportMode::Radiance));
        let (pa, pb) = (a.pdf(&si, wi, wo, TransportMode::Radiance), b.pdf(&si, wi, wo, TransportMode::Radiance));
        for w in [0.0, 0.25, 0.5, 0.9, 1.0] {
            let blend = BlendBsdf { weight: FloatParam::Constant(w), bsdfs: parts() };
            let f = blend.eval(&si, wi, wo, TransportMode::Radiance);
            let expect = fa.r * (1.0 - w) + fb.r * w;
            assert!((f.r - expect).abs() <= 1e-6 * expect.max(1.0), "w={w}: {} vs {expect}", f.r);
            let p = blend.pdf(&si, wi, wo, TransportMode::Radiance);
            assert!((p - (pa * (1.0 - w) + pb * w)).abs() < 1e-5);
        }
    }

    #[test]
    fn sampling_matches_pdf() {
        for w in [0.3, 0.8] {
            let blend = BlendBsdf { weight: FloatParam::Constant(w), bsdfs: parts() };
            for wi in test_directions() {
                assert_bsdf_sampling_consistent(&blend, &test_si(), wi, TransportMode::Radiance, TESTS);
            }
        }
    }
}
