//! Film: reconstruction filters, per-tile image blocks, the `hdrfilm` accumulation buffer
//! and image file input/output.
mod bmp;
pub mod hdrfilm;
pub mod image_io;
pub mod imageblock;
pub mod rfilters;

pub use hdrfilm::{ComponentFormat, Film, PixelFormat};
pub use image_io::{read_image, write_image, write_image_as};
pub use imageblock::ImageBlock;
pub use rfilters::RFilter;

use crate::math::color::srgb_to_linear;

/// A developed or loaded image: `channels.len()` interleaved f32 values per pixel, rows top
/// to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    /// Channel names: "R", "G", "B" (, "A"), then extra channels such as "depth" or "nn.X";
    /// "Y" (, "A") for single-channel images.
    pub channels: Vec<String>,
    pub data: Vec<f32>,
    /// True when `data` holds display-encoded (sRGB) values scaled to [0, 1], as read from
    /// 8/16-bit formats (PNG, JPEG, BMP); false for linear data (EXR, rendered images).
    /// Textures decide whether to call `linearize_srgb` (Mitsuba's `raw` flag).
    pub srgb: bool,
}

impl Image {
    /// A black image.
    pub fn new(width: u32, height: u32, channels: Vec<String>) -> Image {
        let n = width as usize * height as usize * channels.len();
        Image { width, height, channels, data: vec![0.0; n], srgb: false }
    }

    pub fn num_channels(&self) -> usize {
        self.channels.len()
    }

    pub fn channel_index(&self, name: &str) -> Option<usize> {
        self.channels.iter().position(|c| c == name)
    }

    #[inline]
    pub fn pixel(&self, x: u32, y: u32) -> &[f32] {
        let n = self.channels.len();
        let i = (y as usize * self.width as usize + x as usize) * n;
        &self.data[i..i + n]
    }

    #[inline]
    pub fn pixel_mut(&mut self, x: u32, y: u32) -> &mut [f32] {
        let n = self.channels.len();
        let i = (y as usize * self.width as usize + x as usize) * n;
        &mut self.data[i..i + n]
    }

    /// Decode sRGB-encoded colour channels to linear (alpha and other channels untouched).
    /// Does nothing if the data is already linear.
    pub fn linearize_srgb(&mut self) {
        if !self.srgb {
            return;
        }
        let colour: Vec<bool> = self.channels.iter().map(|c| matches!(c.as_str(), "R" | "G" | "B" | "Y")).collect();
        let n = colour.len();
        if n > 0 {
            for (i, v) in self.data.iter_mut().enumerate() {
                if colour[i % n] {
                    *v = srgb_to_linear(*v);
                }
            }
        }
        self.srgb = false;
    }
}

#[cfg(test)]
mod tests;
