//! Linear RGB radiance / reflectance (the rgb variant of Mitsuba).
use std::ops::{Add, AddAssign, Div, Index, Mul, MulAssign, Sub};

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Color {
    pub r: f32,
    pub g: f32,
    pub b: f32,
}

#[inline]
pub const fn rgb(r: f32, g: f32, b: f32) -> Color {
    Color { r, g, b }
}

/// Rec. 709 luminance weights of R, G, B.
pub const LUMINANCE: [f32; 3] = [0.212671, 0.715160, 0.072169];

impl Color {
    pub const BLACK: Color = rgb(0.0, 0.0, 0.0);
    pub const WHITE: Color = rgb(1.0, 1.0, 1.0);
    #[inline]
    pub const fn splat(v: f32) -> Color {
        rgb(v, v, v)
    }
    #[inline]
    pub fn is_black(&self) -> bool {
        self.r == 0.0 && self.g == 0.0 && self.b == 0.0
    }
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.r.is_finite() && self.g.is_finite() && self.b.is_finite()
    }
    #[inline]
    pub fn max_component(&self) -> f32 {
        self.r.max(self.g).max(self.b)
    }
    #[inline]
    pub fn mean(&self) -> f32 {
        (self.r + self.g + self.b) / 3.0
    }
    /// Rec. 709 luminance ([`LUMINANCE`] weights).
    #[inline]
    pub fn luminance(&self) -> f32 {
        LUMINANCE[0] * self.r + LUMINANCE[1] * self.g + LUMINANCE[2] * self.b
    }
    pub fn to_array(self) -> [f32; 3] {
        [self.r, self.g, self.b]
    }
    pub fn from_array(a: [f32; 3]) -> Color {
        rgb(a[0], a[1], a[2])
    }
}

impl Index<usize> for Color {
    type Output = f32;
    fn index(&self, i: usize) -> &f32 {
        match i {
            0 => &self.r,
            1 => &self.g,
            _ => &self.b,
        }
    }
}
impl Add for Color {
    type Output = Color;
    #[inline]
    fn add(self, o: Color) -> Color {
        rgb(self.r + o.r, self.g + o.g, self.b + o.b)
    }
}
impl Sub for Color {
    type Output = Color;
    #[inline]
    fn sub(self, o: Color) -> Color {
        rgb(self.r - o.r, self.g - o.g, self.b - o.b)
    }
}
impl AddAssign for Color {
    #[inline]
    fn add_assign(&mut self, o: Color) {
        *self = *self + o;
    }
}
impl Mul for Color {
    type Output = Color;
    #[inline]
    fn mul(self, o: Color) -> Color {
        rgb(self.r * o.r, self.g * o.g, self.b * o.b)
    }
}
impl MulAssign for Color {
    #[inline]
    fn mul_assign(&mut self, o: Color) {
        *self = *self * o;
    }
}
impl Mul<f32> for Color {
    type Output = Color;
    #[inline]
    fn mul(self, s: f32) -> Color {
        rgb(self.r * s, self.g * s, self.b * s)
    }
}
impl MulAssign<f32> for Color {
    #[inline]
    fn mul_assign(&mut self, s: f32) {
        *self = *self * s;
    }
}
impl Mul<Color> for f32 {
    type Output = Color;
    #[inline]
    fn mul(self, c: Color) -> Color {
        c * self
    }
}
impl Div<f32> for Color {
    type Output = Color;
    #[inline]
    fn div(self, s: f32) -> Color {
        self * (1.0 / s)
    }
}

/// sRGB transfer function (linear to display).
pub fn linear_to_srgb(v: f32) -> f32 {
    if v <= 0.0031308 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 }
}

/// sRGB transfer function inverse (display to linear).
pub fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) }
}
