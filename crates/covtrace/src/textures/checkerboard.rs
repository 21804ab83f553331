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
            super::scalar(self.color0)
        } else {
            super::scalar(self.color1)
        }
    }
    fn mean(&self) -> Color {
        (self.color0 + self.color1) * 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{vec2, Vec3};

    /// Mitsuba 3.9.1, color0 = 0.1, color1 = 0.9: at uv (0.25, 0.25) eval gives 0.1 and eval_1
    /// 0.9; at (0.75, 0.25) eval gives 0.9 and eval_1 0.1.
    #[test]
    fn scalar_reads_swap_the_squares_as_mitsuba() {
        let c = Checkerboard { color0: Color::splat(0.1), color1: Color::splat(0.9), to_uv: UvTransform::IDENTITY };
        let at = |u: f32, v: f32| SurfaceInteraction::at_point(Vec3::ZERO, Vec3::Z, vec2(u, v), 0.0, 0);
        assert_eq!((c.eval(&at(0.25, 0.25)).r, c.eval_1(&at(0.25, 0.25))), (0.1, 0.9));
        assert_eq!((c.eval(&at(0.75, 0.25)).r, c.eval_1(&at(0.75, 0.25))), (0.9, 0.1));
    }
}
