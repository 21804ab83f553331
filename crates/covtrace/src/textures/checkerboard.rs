//! `checkerboard`: two colors alternating on the unit squares of uv space. Parameters:
//! `color0` (0.4), `color1` (0.2), `to_uv` (transform of uv before the lookup). Read as a scalar
//! (`eval_1`) the squares swap, as in Mitsuba 3.
use super::{Texture, UvTransform};
use crate::geometry::SurfaceInteraction;
use crate::math::Color;

#[derive(Debug)]
pub struct Checkerboard {
    pub color0: Color,
    pub color1: Color,
    pub to_uv: UvTransform,
}

impl Texture for Checkerboard {
    fn eval(&self, si: &SurfaceInteraction) -> Color {
        let uv = self.to_uv.apply(si.uv);
        let mx = uv.x - uv.x.floor() > 0.5;
        let my = uv.y - uv.y.floor() > 0.5;
        if mx == my {
            self.color0
        } else {
            self.color1
        }
    }
    /// Mitsuba 3's scalar checkerboard has the opposite parity of its color one (its `eval_1`
    /// picks color0 where the two half-square tests differ): scalar uses, like a textured
    /// roughness, see color1 where a color use sees color0. Kept so that scenes render as there.
    fn eval_1(&self, si: &SurfaceInteraction) -> f32 {
        let uv = self.to_uv.apply(si.uv);
        let mx = uv.x - uv.x.floor() > 0.5;
        let my = uv.y - uv.y.floor() > 0.5;
        if mx != my {
            self.color0.luminance()
        } else {
            self.color1.luminance()
        }
    }
    fn mean(&self) -> Color {
        (self.color0 + self.color1) * 0.5
    }
}
