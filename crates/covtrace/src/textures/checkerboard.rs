//! `checkerboard`: two colors alternating on the unit squares of uv space. Parameters:
//! `color0` (0.4), `color1` (0.2), `to_uv` (transform of uv before the lookup).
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
    fn mean(&self) -> Color {
        (self.color0 + self.color1) * 0.5
    }
}
