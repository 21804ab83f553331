//! Image files: EXR and PNG output (atomic: written to a temporary file in the same folder,
//! then renamed), and EXR, PNG, JPEG and BMP input as f32 data.
use super::{ComponentFormat, Image};
use crate::error::{Error, Result};
use crate::math::color::linear_to_srgb;
use std::fs::File;
use std::io::{BufWriter, Cursor};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Write `img` by extension: `.exr` (float32, every channel under its own name) or `.png`
/// (8-bit sRGB from R, G, B, or grey from Y; clamped to [0, 1]).
pub fn write_image(path: &Path, img: &Image) -> Result<()> {
    write_image_as(path, img, ComponentFormat::Float32)
}

/// As `write_image`, choosing the EXR sample type (ignored for PNG).
pub fn write_image_as(path: &Path, img: &Image, format: ComponentFormat) -> Result<()> {
    check_layout(img).map_err(|m| Error::new(format!("{}: cannot write image: {}", path.display(), m)))?;
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    let encode: fn(&mut BufWriter<File>, &Image, ComponentFormat) -> std::result::Result<(), String> =
        match ext.as_str() {
            "exr" => encode_exr,
            "png" => encode_png,
            _ => {
                return Err(Error::new(format!(
                    "{}: unsupported output image extension '{}'; supported: exr, png",
                    path.display(),
                    ext
                )))
            }
        };
    let tmp = temp_path(path);
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| e.to_string())?;
        let mut w = BufWriter::new(file);
        encode(&mut w, img, format)?;
        let file = w.into_inner().map_err(|e| e.error().to_string())?;
        file.sync_all().map_err(|e| e.to_string())?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| e.to_string())
    })();
    if let Err(m) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::new(format!("{}: cannot write image: {}", path.display(), m)));
    }
    Ok(())
}

/// Fail early (before rendering) if `path` cannot take an image: unknown extension, or not writable
/// ([`check_writable`]).
pub fn check_output_path(path: &Path) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    if !matches!(ext.as_str(), "exr" | "png") {
        return Err(Error::new(format!("{}: unsupported output image extension '{}'; supported: exr, png", path.display(), ext)));
    }
    check_writable(path)
}

/// Fail early (before a long computation) if [`write_atomic`] could not write `path`: its folder is
/// missing, it is a folder, or the folder takes no new file (the temporary file is created and removed).
pub fn check_writable(path: &Path) -> Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(Error::new(format!("{}: output folder {} does not exist", path.display(), dir.display())));
    }
    if path.is_dir() {
        return Err(Error::new(format!("{}: is a folder, not a file name", path.display())));
    }
    let tmp = temp_path(path);
    File::create(&tmp).map_err(|e| Error::new(format!("{}: cannot write in {}: {}", path.display(), dir.display(), e)))?;
    let _ = std::fs::remove_file(&tmp);
    Ok(())
}

/// Write bytes to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temp_path(path);
    let result = std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::new(format!("{}: cannot write: {}", path.display(), e)));
    }
    Ok(())
}

fn check_layout(img: &Image) -> std::result::Result<(), String> {
    if img.width == 0 || img.height == 0 || img.channels.is_empty() {
        return Err(format!("empty image ({}x{}, {} channels)", img.width, img.height, img.channels.len()));
    }
    let n = img.width as usize * img.height as usize * img.channels.len();
    if img.data.len() != n {
        return Err(format!("data has {} values, expected {}", img.data.len(), n));
    }
    Ok(())
}

/// A hidden temporary name beside `path`, unique within this process.
fn temp_path(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let k = COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{}.{}-{}.tmp", name, std::process::id(), k))
}

fn encode_exr(w: &mut BufWriter<File>, img: &Image, format: ComponentFormat) -> std::result::Result<(), String> {
    use exr::prelude::*;
    let (wd, ht, nc) = (img.width as usize, img.height as usize, img.channels.len());
    let mut seen = std::collections::HashSet::new();
    let mut list: SmallVec<[AnyChannel<FlatSamples>; 4]> = SmallVec::new();
    for (c, name) in img.channels.iter().enumerate() {
        if name.is_empty() || !seen.insert(name.as_str()) {
            return Err(format!("channel names must be unique and non-empty: {:?}", img.channels));
        }
        let values = img.data.iter().skip(c).step_by(nc).copied();
        let samples = match format {
            ComponentFormat::Float32 => FlatSamples::F32(values.collect()),
            ComponentFormat::Float16 => FlatSamples::F16(values.map(f16::from_f32).collect()),
        };
        let text = Text::new_or_none(name.as_str()).ok_or_else(|| format!("invalid EXR channel name '{}'", name))?;
        list.push(AnyChannel::new(text, samples));
    }
    let layer = Layer::new((wd, ht), LayerAttributes::default(), Encoding::FAST_LOSSLESS, AnyChannels::sort(list));
    exr::prelude::Image::from_layer(layer).write().to_buffered(w).map_err(|e| e.to_string())
}

fn encode_png(w: &mut BufWriter<File>, img: &Image, _: ComponentFormat) -> std::result::Result<(), String> {
    let idx = |n: &str| img.channel_index(n);
    let (src, colour): (Vec<usize>, png::ColorType) = match (idx("R"), idx("G"), idx("B"), idx("Y")) {
        (Some(r), Some(g), Some(b), _) => (vec![r, g, b], png::ColorType::Rgb),
        (_, _, _, Some(y)) => (vec![y], png::ColorType::Grayscale),
        _ => return Err(format!("PNG output needs R, G, B or Y channels, image has {:?}", img.channels)),
    };
    let nc = img.channels.len();
    let mut bytes = Vec::with_capacity(img.width as usize * img.height as usize * src.len());
    for px in img.data.chunks_exact(nc) {
        for &c in &src {
            bytes.push(encode_srgb8(px[c]));
        }
    }
    let mut enc = png::Encoder::new(w, img.width, img.height);
    enc.set_color(colour);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    let mut wr = enc.write_header().map_err(|e| e.to_string())?;
    wr.write_image_data(&bytes).map_err(|e| e.to_string())?;
    wr.finish().map_err(|e| e.to_string())
}

/// Linear value to an 8-bit sRGB code (clamped; NaN becomes 0).
pub fn encode_srgb8(v: f32) -> u8 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    (linear_to_srgb(v) * 255.0 + 0.5).floor().min(255.0) as u8
}

/// Read an image, recognising the format by its content: OpenEXR (any channels, float16/32 or
/// uint32), PNG (1-16 bit, grey/RGB/alpha/palette), JPEG (grey or RGB), BMP (1/4/8-bit
/// palette, 16/24/32-bit, uncompressed or bit fields). 8/16-bit formats return encoded values
/// scaled to [0, 1] with `srgb` set.
pub fn read_image(path: &Path) -> Result<Image> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, &e))?;
    let fail = |m: String| Error::new(format!("{}: {}", path.display(), m));
    // Third-party decoders should report errors, but a panic on a corrupt file must not take
    // the renderer down.
    let decoded = std::panic::catch_unwind(|| -> std::result::Result<Image, String> {
        if bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
            decode_exr(&bytes)
        } else if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
            decode_png(&bytes)
        } else if bytes.starts_with(&[0xff, 0xd8]) {
            decode_jpeg(&bytes)
        } else if bytes.starts_with(b"BM") {
            super::bmp::decode(&bytes)
        } else {
            Err("unrecognised image format (expected OpenEXR, PNG, JPEG or BMP)".into())
        }
    });
    let img = match decoded {
        Ok(r) => r.map_err(fail)?,
        Err(_) => return Err(fail("corrupt image (decoder failure)".into())),
    };
    check_layout(&img).map_err(|m| fail(format!("decoded image is inconsistent: {}", m)))?;
    Ok(img)
}

fn decode_exr(bytes: &[u8]) -> std::result::Result<super::Image, String> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| format!("invalid OpenEXR file: {}", e))?;
    let layer = image.layer_data;
    let (w, h) = (layer.size.width(), layer.size.height());
    if w == 0 || h == 0 || w > 1 << 16 || h > 1 << 16 {
        return Err(format!("unsupported OpenEXR size {}x{}", w, h));
    }
    let chans = &layer.channel_data.list;
    let names: Vec<String> = chans.iter().map(|c| c.name.to_string()).collect();
    for (n, c) in names.iter().zip(chans) {
        if c.sample_data.len() != w * h {
            return Err(format!("channel '{}' is subsampled, which is not supported", n));
        }
    }
    // Colour channels first, in R, G, B, A order; the rest as stored (sorted by name).
    let mut order: Vec<usize> = ["R", "G", "B", "A"].iter().filter_map(|k| names.iter().position(|n| n == k)).collect();
    for i in 0..names.len() {
        if !order.contains(&i) {
            order.push(i);
        }
    }
    let nc = order.len();
    let mut data = vec![0.0f32; w * h * nc];
    for (slot, &c) in order.iter().enumerate() {
        for (i, v) in chans[c].sample_data.values_as_f32().enumerate() {
            data[i * nc + slot] = v;
        }
    }
    let channels = order.iter().map(|&c| names[c].clone()).collect();
    Ok(super::Image { width: w as u32, height: h as u32, channels, data, srgb: false })
}

fn decode_png(bytes: &[u8]) -> std::result::Result<Image, String> {
    let mut dec = png::Decoder::new(Cursor::new(bytes));
    dec.set_transformations(png::Transformations::EXPAND);
    let mut reader = dec.read_info().map_err(|e| format!("invalid PNG file: {}", e))?;
    let (w, h) = reader.info().size();
    if w > 1 << 16 || h > 1 << 16 {
        return Err(format!("unsupported PNG size {}x{}", w, h));
    }
    // A gAMA chunk of 1.0 (stored as 100000) marks linear data.
    let linear = reader.info().source_gamma.map(|g| (g.into_scaled() as i64 - 100000).abs() < 1000).unwrap_or(false)
        && reader.info().srgb.is_none();
    let (colour, depth) = reader.output_color_type();
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut buf).map_err(|e| format!("invalid PNG file: {}", e))?;
    let channels: &[&str] = match colour {
        png::ColorType::Grayscale => &["Y"],
        png::ColorType::GrayscaleAlpha => &["Y", "A"],
        png::ColorType::Rgb => &["R", "G", "B"],
        png::ColorType::Rgba => &["R", "G", "B", "A"],
        png::ColorType::Indexed => return Err("palette PNG was not expanded".into()),
    };
    let n = w as usize * h as usize * channels.len();
    let data: Vec<f32> = match depth {
        png::BitDepth::Eight => buf[..frame.buffer_size()].iter().take(n).map(|&b| b as f32 / 255.0).collect(),
        png::BitDepth::Sixteen => buf[..frame.buffer_size()]
            .chunks_exact(2)
            .take(n)
            .map(|b| u16::from_be_bytes([b[0], b[1]]) as f32 / 65535.0)
            .collect(),
        d => return Err(format!("unexpected PNG bit depth {:?} after expansion", d)),
    };
    if data.len() != n {
        return Err("truncated PNG image data".into());
    }
    Ok(Image { width: w, height: h, channels: channels.iter().map(|s| s.to_string()).collect(), data, srgb: !linear })
}

fn decode_jpeg(bytes: &[u8]) -> std::result::Result<Image, String> {
    let mut dec = jpeg_decoder::Decoder::new(Cursor::new(bytes));
    let pixels = dec.decode().map_err(|e| format!("invalid JPEG file: {}", e))?;
    let info = dec.info().ok_or("invalid JPEG file: no image information")?;
    let (w, h) = (info.width as u32, info.height as u32);
    let (channels, data): (&[&str], Vec<f32>) = match info.pixel_format {
        jpeg_decoder::PixelFormat::L8 => (&["Y"], pixels.iter().map(|&b| b as f32 / 255.0).collect()),
        jpeg_decoder::PixelFormat::L16 => {
            (&["Y"], pixels.chunks_exact(2).map(|b| u16::from_ne_bytes([b[0], b[1]]) as f32 / 65535.0).collect())
        }
        jpeg_decoder::PixelFormat::RGB24 => (&["R", "G", "B"], pixels.iter().map(|&b| b as f32 / 255.0).collect()),
        jpeg_decoder::PixelFormat::CMYK32 => return Err("CMYK JPEG images are not supported".into()),
    };
    if data.len() != w as usize * h as usize * channels.len() {
        return Err("truncated JPEG image data".into());
    }
    Ok(Image { width: w, height: h, channels: channels.iter().map(|s| s.to_string()).collect(), data, srgb: true })
}
