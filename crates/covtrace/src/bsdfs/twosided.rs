//! `twosided`: makes reflection-only BSDFs two-sided, as Mitsuba 3. With one nested BSDF both
//! sides use it (seen mirrored from below); with two, the second one is the back side.
//! Directions on the back are mirrored through the surface (z → -z) before the nested call.
//!
//! Parameters: one or two nested `bsdf`s (reflection only).
use super::{Bsdf, BsdfFlags, BsdfSample, LobeSpectrum, TransportMode};
use crate::error::{Error, Result};
use crate::geometry::SurfaceInteraction;
use crate::math::{vec3, Color, Vec2, Vec3};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use std::sync::Arc;

pub fn load<L: PluginLoader + ?Sized>(node: &Node, loader: &mut L) -> Result<Arc<dyn Bsdf>> {
    let children: Vec<_> = node.children_with_tag("bsdf").map(|c| c.node.clone()).collect();
    node.check_all_used(&["bsdf (one or two nested)"])?;
    let (front, back) = match children.as_slice() {
        [one] => {
            let b = loader.bsdf(one)?;
            (b.clone(), b)
        }
        [f, b] => (loader.bsdf(f)?, loader.bsdf(b)?),
        _ => {
            return Err(Error::at(
                &node.loc,
                format!("twosided: expected one or two nested bsdfs, found {}", children.len()),
            ))
        }
    };
    let transmissive = BsdfFlags(BsdfFlags::DIFFUSE_TRANSMISSION.0 | BsdfFlags::GLOSSY_TRANSMISSION.0 | BsdfFlags::DELTA_TRANSMISSION.0);
    for (b, child) in [(&front, &children[0]), (&back, children.last().unwrap_or(&children[0]))] {
        if b.flags().has(transmissive) {
            return Err(Error::at(&child.loc, "twosided: only BSDFs without transmission can be nested"));
        }
    }
    Ok(Arc::new(TwoSided { front, back }))
}

#[derive(Debug)]
pub struct TwoSided {
    pub front: Arc<dyn Bsdf>,
    pub back: Arc<dyn Bsdf>,
}

#[inline]
fn mirror(w: Vec3) -> Vec3 {
    vec3(w.x, w.y, -w.z)
}

impl Bsdf for TwoSided {
    fn flags(&self) -> BsdfFlags {
        self.front.flags().union(self.back.flags()).union(BsdfFlags::TWO_SIDED)
    }
    fn eval(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> Color {
        if wi.z > 0.0 {
            self.front.eval(si, wi, wo, mode)
        } else if wi.z < 0.0 {
            self.back.eval(si, mirror(wi), mirror(wo), mode)
        } else {
            Color::BLACK
        }
    }
    fn pdf(&self, si: &SurfaceInteraction, wi: Vec3, wo: Vec3, mode: TransportMode) -> f32 {
        if wi.z > 0.0 {
            self.front.pdf(si, wi, wo, mode)
        } else if wi.z < 0.0 {
            self.back.pdf(si, mirror(wi), mirror(wo), mode)
        } else {
            0.0
        }
    }
    fn sample(&self, si: &SurfaceInteraction, wi: Vec3, u1: f32, u2: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        if wi.z > 0.0 {
            self.front.sample(si, wi, u1, u2, mode)
        } else if wi.z < 0.0 {
            let mut s = self.back.sample(si, mirror(wi), u1, u2, mode)?;
            s.wo = mirror(s.wo);
            Some(s)
        } else {
            None
        }
    }
    fn albedo(&self, si: &SurfaceInteraction) -> Color {
        // Seen from the side the path arrives on.
        if si.wi_world.dot(si.sh_frame.n) < 0.0 { self.back.albedo(si) } else { self.front.albedo(si) }
    }
    fn lobe_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> LobeSpectrum {
        if si.wi_world.dot(si.sh_frame.n) < 0.0 {
            self.back.lobe_spectrum(si, sampled)
        } else {
            self.front.lobe_spectrum(si, sampled)
        }
    }
    fn texture_spectrum(&self, si: &SurfaceInteraction, sampled: BsdfFlags) -> Option<crate::frequency::linalg::Mat2> {
        if si.wi_world.dot(si.sh_frame.n) < 0.0 {
            self.back.texture_spectrum(si, sampled)
        } else {
            self.front.texture_spectrum(si, sampled)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsdfs::chi2::{assert_bsdf_sampling_consistent, test_directions, test_si};
    use crate::bsdfs::diffuse::Diffuse;
    use crate::bsdfs::phong::Phong;
    use crate::textures::{ColorParam, FloatParam};

    // Chi-square tests in this module: 3 directions × 2 sides.
    const TESTS: usize = 6;

    fn diffuse(r: f32) -> Arc<dyn Bsdf> {
        Arc::new(Diffuse { reflectance: ColorParam::Constant(Color::splat(r)) })
    }

    #[test]
    fn back_face_uses_the_second_bsdf_mirrored() {
        let b = TwoSided { front: diffuse(0.2), back: diffuse(0.8) };
        let si = test_si();
        let (wi, wo) = (vec3(0.3, 0.1, 0.9).normalize(), vec3(-0.2, 0.4, 0.8).normalize());
        let pi = std::f32::consts::PI;
        let front = b.eval(&si, wi, wo, TransportMode::Radiance);
        assert!((front.r - 0.2 / pi * wo.z).abs() < 1e-6);
        let back = b.eval(&si, mirror(wi), mirror(wo), TransportMode::Radiance);
        assert!((back.r - 0.8 / pi * wo.z).abs() < 1e-6);
        // Transmission through the sheet is zero on both sides.
        assert!(b.eval(&si, wi, mirror(wo), TransportMode::Radiance).is_black());
        assert!(b.eval(&si, mirror(wi), wo, TransportMode::Radiance).is_black());
        assert_eq!(b.pdf(&si, mirror(wi), wo, TransportMode::Radiance), 0.0);
        for k in 0..64 {
            let u = Vec2 { x: (k as f32 + 0.5) / 64.0, y: ((k * 37 % 64) as f32 + 0.5) / 64.0 };
            let s = b.sample(&si, mirror(wi), 0.5, u, TransportMode::Radiance).unwrap();
            assert!(s.wo.z < 0.0, "back-side samples stay below");
            assert!((s.weight.r - 0.8).abs() < 1e-5);
        }
        // One nested BSDF serves both sides.
        let one = TwoSided { front: diffuse(0.5), back: diffuse(0.5) };
        let e1 = one.eval(&si, wi, wo, TransportMode::Radiance);
        let e2 = one.eval(&si, mirror(wi), mirror(wo), TransportMode::Radiance);
        assert!((e1.r - e2.r).abs() < 1e-7 && e1.r > 0.0);
    }

    #[test]
    fn sampling_matches_pdf_on_both_sides() {
        let phong = Arc::new(Phong::new(
            FloatParam::Constant(20.0),
            ColorParam::Constant(Color::splat(0.4)),
            ColorParam::Constant(Color::splat(0.3)),
        ));
        let b = TwoSided { front: diffuse(0.5), back: phong };
        for wi in test_directions() {
            assert_bsdf_sampling_consistent(&b, &test_si(), wi, TransportMode::Radiance, TESTS);
            assert_bsdf_sampling_consistent(&b, &test_si(), mirror(wi), TransportMode::Radiance, TESTS);
        }
    }
}
