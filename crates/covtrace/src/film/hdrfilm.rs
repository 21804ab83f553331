//! `hdrfilm`: the film that accumulates filtered radiance (and extra channels) over the crop
//! window and develops it into a floating point image.
//!
//! XML parameters: `width` (integer, 768), `height` (integer, 576), `crop_offset_x`,
//! `crop_offset_y` (integer, 0), `crop_width`, `crop_height` (integer, the full size),
//! `file_format` (string, "openexr"; also "exr"), `pixel_format` (string, "rgba"; also "rgb",
//! "luminance", "luminance_alpha", "xyz", "xyza"), `component_format` (string, "float16";
//! also "float32"), `sample_border` (boolean, false), and a nested `<rfilter>` (default
//! gaussian).
use super::{Image, ImageBlock, RFilter};
use crate::error::{Error, Result};
use crate::scene::props::Node;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelFormat {
    Rgb,
    Rgba,
    Luminance,
    LuminanceAlpha,
    Xyz,
    Xyza,
}

impl PixelFormat {
    pub const NAMES: &'static [&'static str] = &["rgb", "rgba", "luminance", "luminance_alpha", "xyz", "xyza"];

    pub fn parse(s: &str) -> Option<PixelFormat> {
        Some(match s {
            "rgb" => PixelFormat::Rgb,
            "rgba" => PixelFormat::Rgba,
            "luminance" => PixelFormat::Luminance,
            "luminance_alpha" => PixelFormat::LuminanceAlpha,
            "xyz" => PixelFormat::Xyz,
            "xyza" => PixelFormat::Xyza,
            _ => return None,
        })
    }

    /// Names of the developed colour channels.
    pub fn channels(&self) -> &'static [&'static str] {
        match self {
            PixelFormat::Rgb => &["R", "G", "B"],
            PixelFormat::Rgba => &["R", "G", "B", "A"],
            PixelFormat::Luminance => &["Y"],
            PixelFormat::LuminanceAlpha => &["Y", "A"],
            PixelFormat::Xyz => &["X", "Y", "Z"],
            PixelFormat::Xyza => &["X", "Y", "Z", "A"],
        }
    }
}

/// Sample type of written EXR files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ComponentFormat {
    Float16,
    Float32,
}

pub struct Film {
    pub width: u32,
    pub height: u32,
    pub crop_offset: [u32; 2],
    pub crop_size: [u32; 2],
    pub filter: RFilter,
    pub pixel_format: PixelFormat,
    pub component_format: ComponentFormat,
    /// "openexr" (the only output format; ".exr").
    pub file_format: String,
    /// Also sample pixel centres in the filter border outside the crop window, so the edge
    /// pixels receive the same filter support as interior ones (see `ImageBlock::sample_offset`).
    pub sample_border: bool,
    extra: Vec<String>,
    /// Crop-sized accumulation buffer in `ImageBlock`'s per-pixel layout, in f64 so that the
    /// sum of the (f32) blocks overlapping a pixel does not depend on the order blocks arrive
    /// in once rounded back to f32 (same image whatever the thread count), and so long
    /// progressive renders do not lose precision.
    storage: Mutex<Vec<f64>>,
    rejected: AtomicU64,
}

const MAX_SIZE: i64 = 1 << 16;

impl Film {
    pub fn new(width: u32, height: u32, filter: RFilter) -> Film {
        let mut f = Film::unallocated(width, height, filter);
        f.reallocate();
        f
    }

    /// `new` before its storage is allocated.
    fn unallocated(width: u32, height: u32, filter: RFilter) -> Film {
        Film {
            width,
            height,
            crop_offset: [0, 0],
            crop_size: [width, height],
            filter,
            pixel_format: PixelFormat::Rgb,
            component_format: ComponentFormat::Float32,
            file_format: "openexr".into(),
            sample_border: false,
            extra: Vec::new(),
            storage: Mutex::new(Vec::new()),
            rejected: AtomicU64::new(0),
        }
    }

    pub fn from_node(node: &Node) -> Result<Film> {
        if node.tag != "film" {
            return Err(Error::at(&node.loc, format!("expected a <film>, found <{}>", node.tag)));
        }
        if node.plugin != "hdrfilm" {
            return Err(Error::at(&node.loc, format!("unsupported film type '{}'; supported: hdrfilm", node.plugin)));
        }
        let ploc = |name: &str| node.get(name).map(|p| p.loc.clone()).unwrap_or_else(|| node.loc.clone());
        let bad = |name: &str, msg: String| Error::at(&ploc(name), format!("{}: {}", node.describe(), msg));
        let width = node.integer("width", 768)?;
        let height = node.integer("height", 576)?;
        for (name, v) in [("width", width), ("height", height)] {
            if !(1..MAX_SIZE).contains(&v) {
                return Err(bad(name, format!("'{}' must be in [1, {}), got {}", name, MAX_SIZE, v)));
            }
        }
        let ox = node.integer("crop_offset_x", 0)?;
        let oy = node.integer("crop_offset_y", 0)?;
        let cw = node.integer("crop_width", width)?;
        let ch = node.integer("crop_height", height)?;
        for (name, v, lo, full) in [
            ("crop_offset_x", ox, 0, width),
            ("crop_offset_y", oy, 0, height),
            ("crop_width", cw, 1, width),
            ("crop_height", ch, 1, height),
        ] {
            if v < lo || v > full {
                return Err(bad(name, format!("'{}' = {} is outside [{}, {}]", name, v, lo, full)));
            }
        }
        if ox + cw > width {
            return Err(bad(
                "crop_width",
                format!("crop_offset_x + crop_width = {} + {} exceeds width {}", ox, cw, width),
            ));
        }
        if oy + ch > height {
            return Err(bad(
                "crop_height",
                format!("crop_offset_y + crop_height = {} + {} exceeds height {}", oy, ch, height),
            ));
        }
        let file_format = node.string("file_format", "openexr")?;
        if file_format != "openexr" && file_format != "exr" {
            return Err(bad(
                "file_format",
                format!("unsupported file_format '{}'; supported: openexr, exr", file_format),
            ));
        }
        let pf = node.string("pixel_format", "rgba")?;
        let pixel_format = PixelFormat::parse(&pf).ok_or_else(|| {
            bad(
                "pixel_format",
                format!("unsupported pixel_format '{}'; supported: {}", pf, PixelFormat::NAMES.join(", ")),
            )
        })?;
        let cf = node.string("component_format", "float16")?;
        let component_format = match cf.as_str() {
            "float16" => ComponentFormat::Float16,
            "float32" => ComponentFormat::Float32,
            _ => {
                return Err(bad(
                    "component_format",
                    format!("unsupported component_format '{}'; supported: float16, float32", cf),
                ))
            }
        };
        let sample_border = node.boolean("sample_border", false)?;
        // Mitsuba 0.x drew a logo banner into the image; there is nothing to draw here.
        let _ = node.boolean("banner", false)?;
        let mut filters = node.children_with_tag("rfilter");
        let filter = match filters.next() {
            None => RFilter::default(),
            Some(c) => {
                if let Some(extra) = filters.next() {
                    return Err(Error::at(&extra.loc, format!("{}: more than one <rfilter>", node.describe())));
                }
                RFilter::from_node(&c.node)?
            }
        };
        node.check_all_used(&[
            "width",
            "height",
            "crop_offset_x",
            "crop_offset_y",
            "crop_width",
            "crop_height",
            "file_format",
            "pixel_format",
            "component_format",
            "sample_border",
            "rfilter (nested)",
        ])?;
        let mut f = Film::unallocated(width as u32, height as u32, filter);
        f.crop_offset = [ox as u32, oy as u32];
        f.crop_size = [cw as u32, ch as u32];
        f.pixel_format = pixel_format;
        f.component_format = component_format;
        f.file_format = file_format;
        f.sample_border = sample_border;
        // An absurd size is an error here rather than an abort when the storage cannot be had.
        if Vec::<f64>::new().try_reserve_exact(f.storage_len()).is_err() {
            let gib = (f.storage_len() * std::mem::size_of::<f64>()) as f64 / (1u64 << 30) as f64;
            return Err(bad("width", format!("a {}x{} film needs {:.1} GiB of pixel storage, more than can be allocated", cw, ch, gib)));
        }
        f.reallocate();
        Ok(f)
    }

    fn stride(&self) -> usize {
        5 + self.extra.len()
    }

    fn storage_len(&self) -> usize {
        self.crop_size[0] as usize * self.crop_size[1] as usize * self.stride()
    }

    fn reallocate(&mut self) {
        let n = self.storage_len();
        *self.storage.get_mut().unwrap_or_else(|e| e.into_inner()) = vec![0.0; n];
        self.rejected.store(0, Ordering::Relaxed);
    }

    /// Set the crop window (full-film coordinates); clears the film.
    pub fn set_crop_window(&mut self, offset: [u32; 2], size: [u32; 2]) -> Result<()> {
        let fits = |a: usize| size[a] >= 1 && offset[a] as u64 + size[a] as u64 <= [self.width, self.height][a] as u64;
        if !(fits(0) && fits(1)) {
            return Err(Error::new(format!(
                "crop window offset {:?} size {:?} does not fit in the {}x{} film",
                offset, size, self.width, self.height
            )));
        }
        self.crop_offset = offset;
        self.crop_size = size;
        self.reallocate();
        Ok(())
    }

    /// An empty film with the same settings and these extra channels.
    pub fn fresh(&self, extra: Vec<String>) -> Film {
        let mut f = Film {
            width: self.width,
            height: self.height,
            crop_offset: self.crop_offset,
            crop_size: self.crop_size,
            filter: self.filter,
            pixel_format: self.pixel_format,
            component_format: self.component_format,
            file_format: self.file_format.clone(),
            sample_border: self.sample_border,
            extra,
            storage: Mutex::new(Vec::new()),
            rejected: AtomicU64::new(0),
        };
        f.reallocate();
        f
    }

    /// Names of the extra channels (AOVs) developed after the colour channels; clears the film.
    pub fn set_extra_channels(&mut self, names: Vec<String>) {
        self.extra = names;
        self.reallocate();
    }

    pub fn extra_channels(&self) -> &[String] {
        &self.extra
    }

    /// A fresh block for the tile at `offset` (relative to the crop window) of `size` pixels,
    /// clamped to the crop window.
    pub fn block(&self, offset: [u32; 2], size: [u32; 2]) -> ImageBlock {
        let size = [
            size[0].min(self.crop_size[0].saturating_sub(offset[0])).max(1),
            size[1].min(self.crop_size[1].saturating_sub(offset[1])).max(1),
        ];
        let abs = [self.crop_offset[0] + offset[0], self.crop_offset[1] + offset[1]];
        let mut b = ImageBlock::new(abs, size, self.filter, self.extra.len());
        if self.sample_border {
            let e = b.border as i64;
            let mut lo = [abs[0] as i64, abs[1] as i64];
            let mut hi = [lo[0] + size[0] as i64, lo[1] + size[1] as i64];
            for a in 0..2 {
                if offset[a] == 0 {
                    lo[a] -= e;
                }
                if offset[a] + size[a] >= self.crop_size[a] {
                    hi[a] += e;
                }
            }
            b.sample_offset = lo;
            b.sample_size = [(hi[0] - lo[0]) as u32, (hi[1] - lo[1]) as u32];
        }
        b
    }

    /// Tiles covering the crop window in scanline order: (offset within the crop, size).
    pub fn tiles(&self, tile: u32) -> Vec<([u32; 2], [u32; 2])> {
        let tile = tile.max(1);
        let mut v = Vec::new();
        for y in (0..self.crop_size[1]).step_by(tile as usize) {
            for x in (0..self.crop_size[0]).step_by(tile as usize) {
                v.push(([x, y], [tile.min(self.crop_size[0] - x), tile.min(self.crop_size[1] - y)]));
            }
        }
        v
    }

    /// Add a block into the film (one lock per block); contributions outside the crop window
    /// are dropped.
    pub fn put_block(&self, b: &ImageBlock) {
        assert_eq!(b.extra_channels(), self.extra.len(), "Film::put_block: block has a different channel layout");
        let stride = self.stride();
        let ox = b.offset[0] as i64 - b.border as i64 - self.crop_offset[0] as i64;
        let oy = b.offset[1] as i64 - b.border as i64 - self.crop_offset[1] as i64;
        let x0 = ox.max(0);
        let x1 = (ox + b.stored[0] as i64).min(self.crop_size[0] as i64);
        let y0 = oy.max(0);
        let y1 = (oy + b.stored[1] as i64).min(self.crop_size[1] as i64);
        let mut data = self.storage.lock().unwrap_or_else(|e| e.into_inner());
        if x0 < x1 {
            for y in y0..y1 {
                let src = (((y - oy) * b.stored[0] as i64 + (x0 - ox)) as usize) * stride;
                let dst = ((y * self.crop_size[0] as i64 + x0) as usize) * stride;
                let n = (x1 - x0) as usize * stride;
                for (d, s) in data[dst..dst + n].iter_mut().zip(&b.data[src..src + n]) {
                    *d += *s as f64;
                }
            }
        }
        drop(data);
        self.rejected.fetch_add(b.rejected(), Ordering::Relaxed);
    }

    /// Samples rejected (NaN/Inf) in all blocks put so far.
    pub fn rejected_samples(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
    }

    pub fn clear(&self) {
        self.storage.lock().unwrap_or_else(|e| e.into_inner()).fill(0.0);
        self.rejected.store(0, Ordering::Relaxed);
    }

    /// Channel names of the developed image.
    pub fn channel_names(&self) -> Vec<String> {
        self.pixel_format.channels().iter().map(|s| s.to_string()).chain(self.extra.iter().cloned()).collect()
    }

    /// The crop-sized image: accumulated values divided by accumulated filter weight (zero
    /// where no weight arrived), converted to the pixel format, then the extra channels.
    pub fn develop(&self) -> Image {
        let names = self.channel_names();
        let mut img = Image::new(self.crop_size[0], self.crop_size[1], names);
        let stride = self.stride();
        let nc = img.channels.len();
        let data = self.storage.lock().unwrap_or_else(|e| e.into_inner());
        for (src, dst) in data.chunks_exact(stride).zip(img.data.chunks_exact_mut(nc)) {
            let w = src[stride - 1];
            let inv = if w != 0.0 { 1.0 / w } else { 0.0 };
            let (r, g, b, a) =
                ((src[0] * inv) as f32, (src[1] * inv) as f32, (src[2] * inv) as f32, (src[3] * inv) as f32);
            let colour = self.write_colour(dst, r, g, b, a);
            for (d, s) in dst[colour..].iter_mut().zip(&src[4..stride - 1]) {
                *d = (s * inv) as f32;
            }
        }
        img
    }

    /// An image in this film's pixel format from per-pixel linear RGB and alpha (crop-window pixels,
    /// row-major) and one value per pixel for each extra channel, for integrators that reconstruct
    /// the image themselves.
    pub fn image_from(&self, rgba: &[[f32; 4]], extra: &[Vec<f32>]) -> Image {
        assert_eq!(extra.len(), self.extra.len(), "Film::image_from: extra channel count");
        let mut img = Image::new(self.crop_size[0], self.crop_size[1], self.channel_names());
        let nc = img.channels.len();
        for (i, dst) in img.data.chunks_exact_mut(nc).enumerate() {
            let [r, g, b, a] = rgba[i];
            let colour = self.write_colour(dst, r, g, b, a);
            for (k, d) in dst[colour..].iter_mut().enumerate() {
                *d = extra[k][i];
            }
        }
        img
    }

    /// Writes the colour (and alpha) channels of one pixel in the pixel format; returns how many.
    fn write_colour(&self, dst: &mut [f32], r: f32, g: f32, b: f32, a: f32) -> usize {
        let colour = match self.pixel_format {
            PixelFormat::Rgb | PixelFormat::Rgba => {
                dst[..3].copy_from_slice(&[r, g, b]);
                3
            }
            PixelFormat::Luminance | PixelFormat::LuminanceAlpha => {
                dst[0] = crate::math::rgb(r, g, b).luminance();
                1
            }
            PixelFormat::Xyz | PixelFormat::Xyza => {
                dst[..3].copy_from_slice(&linear_srgb_to_xyz([r, g, b]));
                3
            }
        };
        if matches!(self.pixel_format, PixelFormat::Rgba | PixelFormat::LuminanceAlpha | PixelFormat::Xyza) {
            dst[colour] = a;
            colour + 1
        } else {
            colour
        }
    }
}

/// Linear Rec. 709 / sRGB primaries (D65) to CIE XYZ.
pub fn linear_srgb_to_xyz(c: [f32; 3]) -> [f32; 3] {
    [
        0.412453 * c[0] + 0.357580 * c[1] + 0.180423 * c[2],
        0.212671 * c[0] + 0.715160 * c[1] + 0.072169 * c[2],
        0.019334 * c[0] + 0.119193 * c[1] + 0.950227 * c[2],
    ]
}

impl std::fmt::Debug for Film {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Film")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("crop_offset", &self.crop_offset)
            .field("crop_size", &self.crop_size)
            .field("filter", &self.filter)
            .field("pixel_format", &self.pixel_format)
            .field("component_format", &self.component_format)
            .field("sample_border", &self.sample_border)
            .field("extra", &self.extra)
            .finish()
    }
}
