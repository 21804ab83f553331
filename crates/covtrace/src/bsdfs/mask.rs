//! `mask`: a cut-out (Mitsuba 3): with probability `opacity` the nested BSDF scatters, else
//! light passes straight through unchanged. `eval` and `pdf` are `opacity` times the nested
//! ones (the pass-through is a delta lobe, `NULL | DELTA_TRANSMISSION`, returned only by
//! `sample`, with weight 1).
//!
//! Parameters: `opacity` (float or texture, first channel, clamped to [0, 1]; 0.5), one
//! nested `bsdf`.
use super::null::pass_through;
use super::{null::NULL_LOBE, Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::{Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use crate::textures::FloatParam;
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let opacity = loader.float_param(node, "opacity", Some(0.5))?.unwrap();
    let nested = single_nested_bsdf(node, loader)?;
    node.check_all_used(&["opacity", "bsdf (nested)"])?;
    Ok(Arc::new(Mask { opacity, nested }))
}

/// The one unnamed-or-named nested `bsdf` of a wrapper plugin.
pub(crate) fn single_nested_bsdf<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let children: Vec<_> = node.children_with_tag("bsdf").map(|c| c.node.clone()).collect();
    match children.as_slice() {
        [one] => loader.bsdf(one),
        _ => Err(Error::at(
            &node.loc,
            format!("{}: expected exactly one nested bsdf, found {}", node.plugin, children.len()),
        )),
    }
}

#[derive(Debug)]
pub struct Mask {
    pub opacity: FloatParam,
    pub nested: Arc<dyn Bsdf>,
}

impl Mask {
    #[inline]
    fn opacity(&self, si: &SurfaceInteraction) -> f32 {
        self.opacity.eval(si).clamp(0.0, 1.0)
    }
}

impl Bsdf for Mask {
    fn flags(&self) -> BsdfFlags {
        self.nested.flags().union(NULL_LOBE).union(BsdfFlags::TWO_SIDED)
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> Color {
        self.nested.eval(si, wi, wo, mode) * self.opacity(si)
    }
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> f32 {
        self.nested.pdf(si, wi, wo, mode) * self.opacity(si)
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        let a = self.opacity(si);
        if u1 >= a {
            return Some(pass_through(wi));
        }
        let mut s = self.nested.sample(si, wi, (u1 / a).min(1.0 - f32::EPSILON), u2, mode)?;
        // The weight f·a / (pdf·a) is the nested one; delta pdfs stay at the convention's 1.
        if !s.lobe.has(BsdfFlags::DELTA) {
            s.pdf *= a;
        }
        Some(s)
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        self.nested.albedo(si) * self.opacity(si)
    }
    /// The nested BSDF's; the pass-through (`NULL`) is `Specular`.
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        if sampled.has(BsdfFlags::NULL) {
            return LobeSpectrum::Specular;
        }
        self.nested.lobe_spectrum(si, sampled)
    }
    /// The opacity texture modulates both the nested lobes and the pass-through (property 6 with the
    /// nested BSDF's).
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        let o = self.opacity.spectrum(si);
        if sampled.has(BsdfFlags::NULL) {
            return o;
        }
        crate::textures::spectrum::product(o, self.nested.texture_spectrum(si, sampled))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsdfs::chi2::{chi2_test, assert_bsdf_sampling_consistent, test_directions, test_si, Chi2Config};
    use crate::bsdfs::diffuse::Diffuse;
    use crate::textures::ColorParam;

    // Chi-square tests in this module: 3 directions.
    const TESTS: usize = 3;

    fn mask(opacity: f32) -> Mask {
        Mask {
            opacity: FloatParam::Constant(opacity),
            nested: Arc::new(Diffuse { reflectance: ColorParam::Constant(Color::splat(0.6)) }),
        }
    }

    #[test]
    fn pass_through_fraction_and_weight() {
        let m = mask(0.3);
        let si = test_si();
        let wi = test_directions()[1];
        let n = 10_000;
        let mut through = 0;
        for k in 0..n {
            let u1 = (k as f32 + 0.5) / n as f32;
            let s = m.sample(&si, wi, u1, Vec2 { x: 0.37, y: 0.61 }, TransportMode::Radiance).unwrap();
            if s.lobe.has(BsdfFlags::NULL) {
                through += 1;
                assert_eq!(s.wo, -wi);
                assert_eq!(s.weight, Color::WHITE);
            } else {
                assert!((s.weight.r - 0.6).abs() < 1e-5, "nested weight unchanged");
            }
        }
        // Stratified u1: exactly the fraction 1 - opacity passes.
        assert!((through as f32 / n as f32 - 0.7).abs() < 2.0 / n as f32, "{through}");
        let wo = test_directions()[0];
        let e = m.eval(&si, wi, wo, TransportMode::Radiance).r;
        assert!((e - 0.3 * 0.6 * wo.z / std::f32::consts::PI).abs() < 1e-6);
        // Opacity outside [0, 1] is clamped.
        assert!(mask(1.5).sample(&si, wi, 0.999, Vec2 { x: 0.3, y: 0.3 }, TransportMode::Radiance).unwrap().lobe
            == BsdfFlags::DIFFUSE_REFLECTION);
        assert!(mask(-1.0).sample(&si, wi, 0.0, Vec2 { x: 0.3, y: 0.3 }, TransportMode::Radiance).unwrap().lobe.has(BsdfFlags::NULL));
    }

    #[test]
    fn smooth_part_matches_pdf() {
        let m = mask(0.4);
        for wi in test_directions() {
            let r = assert_bsdf_sampling_consistent(&m, &test_si(), wi, TransportMode::Radiance, TESTS);
            assert!((r.pdf_integral - 0.4).abs() < 1e-3, "{}", r.pdf_integral);
        }
        let r = chi2_test(&m, &test_si(), test_directions()[0], TransportMode::Radiance, &Chi2Config::default());
        assert!(r.delta_samples > 0);
    }
}
