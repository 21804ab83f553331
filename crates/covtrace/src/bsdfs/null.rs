//! `null`: an invisible surface; light passes straight through unchanged (Mitsuba 3). A
//! single delta transmission lobe with flags `NULL | DELTA_TRANSMISSION`: `eval` and `pdf`
//! are zero, `sample` returns wo = -wi with weight 1 (pdf 1 by the delta convention).
//!
//! Parameters: none.
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::Result;
use crate::geometry::SurfaceInteraction;
use crate::math::{Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, _loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    node.check_all_used(&[])?;
    Ok(Arc::new(Null))
}

/// The lobe a null-like pass-through sample reports.
pub const NULL_LOBE: BsdfFlags = BsdfFlags(BsdfFlags::NULL.0 | BsdfFlags::DELTA_TRANSMISSION.0);

/// A sample continuing straight through the surface.
#[inline]
pub fn pass_through(wi: Vec3) -> BsdfSample {
    BsdfSample { wo: -wi, pdf: 1.0, weight: Color::WHITE, lobe: NULL_LOBE, eta: 1.0 }
}

#[derive(Debug)]
pub struct Null;

impl Bsdf for Null {
    fn flags(&self) -> BsdfFlags {
        NULL_LOBE.union(BsdfFlags::TWO_SIDED)
    }
    fn eval(&self, _: &SurfaceInteraction, _: Vec3, _: Vec3, _: TransportMode) -> Color {
        Color::BLACK
    }
    fn pdf(&self, _: &SurfaceInteraction, _: Vec3, _: Vec3, _: TransportMode) -> f32 {
        0.0
    }
    fn sample(&self, _: &SurfaceInteraction, wi: Vec3, _: f32, _: Vec2, _: TransportMode) -> Option<BsdfSample> {
        Some(pass_through(wi))
    }
    fn albedo(&self, _: &SurfaceInteraction) -> Color {
        Color::BLACK
    }
    fn lobe_spectrum(&self, _: &SurfaceInteraction, _: BsdfFlags) -> LobeSpectrum {
        LobeSpectrum::Specular
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsdfs::chi2::{test_directions, test_si};
    use crate::math::vec3;

    #[test]
    fn passes_straight_through_with_unit_weight() {
        let si = test_si();
        for wi in test_directions().into_iter().chain([vec3(0.2, -0.3, -0.9).normalize()]) {
            let s = Null.sample(&si, wi, 0.3, Vec2 { x: 0.7, y: 0.1 }, TransportMode::Importance).unwrap();
            assert_eq!(s.wo, -wi);
            assert_eq!(s.weight, Color::WHITE);
            assert!(s.lobe.has(BsdfFlags::NULL) && s.lobe.has(BsdfFlags::DELTA_TRANSMISSION));
            assert_eq!(s.eta, 1.0);
            assert!(Null.eval(&si, wi, -wi, TransportMode::Radiance).is_black());
            assert_eq!(Null.pdf(&si, wi, -wi, TransportMode::Radiance), 0.0);
        }
        assert!(!Null.flags().has(BsdfFlags::SMOOTH));
    }
}
