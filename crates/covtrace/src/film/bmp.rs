//! Windows bitmap (BMP) decoding: core, info and V4/V5 headers; 1, 4 and 8-bit palettes,
//! 16, 24 and 32-bit pixels, uncompressed or with bit-field masks. RLE compression is refused.
use super::Image;

type R<T> = std::result::Result<T, String>;

fn u16_at(b: &[u8], o: usize) -> R<u16> {
    b.get(o..o + 2).map(|s| u16::from_le_bytes([s[0], s[1]])).ok_or_else(|| "truncated BMP header".to_string())
}
fn u32_at(b: &[u8], o: usize) -> R<u32> {
    b.get(o..o + 4)
        .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
        .ok_or_else(|| "truncated BMP header".to_string())
}

/// A channel stored under a bit mask: shift and maximum value.
#[derive(Clone, Copy)]
struct Mask {
    mask: u32,
    shift: u32,
    max: f32,
}

impl Mask {
    fn new(mask: u32) -> Mask {
        if mask == 0 {
            return Mask { mask, shift: 0, max: 1.0 };
        }
        let shift = mask.trailing_zeros();
        Mask { mask, shift, max: (mask >> shift) as f32 }
    }
    #[inline]
    fn get(&self, v: u32) -> f32 {
        ((v & self.mask) >> self.shift) as f32 / self.max
    }
}

pub fn decode(b: &[u8]) -> R<Image> {
    if b.len() < 26 || &b[..2] != b"BM" {
        return Err("not a BMP file".into());
    }
    let data_offset = u32_at(b, 10)? as usize;
    let dib = u32_at(b, 14)? as usize;
    let (width, height, bpp, compression, colours_used, palette_entry) = match dib {
        12 => (u16_at(b, 18)? as i64, u16_at(b, 20)? as i16 as i64, u16_at(b, 24)?, 0, 0, 3usize),
        40 | 52 | 56 | 64 | 108 | 124 => (
            u32_at(b, 18)? as i32 as i64,
            u32_at(b, 22)? as i32 as i64,
            u16_at(b, 28)?,
            u32_at(b, 30)?,
            u32_at(b, 46)?,
            4,
        ),
        n => return Err(format!("unsupported BMP header size {}", n)),
    };
    if width <= 0 || height == 0 || width > 1 << 16 || height.abs() > 1 << 16 {
        return Err(format!("unsupported BMP size {}x{}", width, height));
    }
    let (w, h) = (width as usize, height.unsigned_abs() as usize);
    let top_down = height < 0;
    // Masks: inside the header for V2+ headers, after a 40-byte header for BI_BITFIELDS.
    let masks = match compression {
        0 => None,
        3 | 6 if matches!(bpp, 16 | 32) => {
            let at = 14 + 40;
            let n = if compression == 6 || dib >= 56 { 4 } else { 3 };
            let mut m = [0u32; 4];
            for (i, v) in m.iter_mut().enumerate().take(n) {
                *v = u32_at(b, at + 4 * i)?;
            }
            Some(m)
        }
        1 | 2 => return Err("RLE-compressed BMP images are not supported".into()),
        c => return Err(format!("unsupported BMP compression {} for {} bits per pixel", c, bpp)),
    };
    let palette_at = 14
        + dib
        + if dib == 40 && compression == 3 {
            12
        } else if dib == 40 && compression == 6 {
            16
        } else {
            0
        };
    let palette: Vec<[f32; 3]> = if bpp <= 8 {
        if !matches!(bpp, 1 | 4 | 8) {
            return Err(format!("unsupported BMP bit depth {}", bpp));
        }
        let n = if colours_used == 0 || colours_used > 1 << bpp { 1usize << bpp } else { colours_used as usize };
        let mut p = Vec::with_capacity(n);
        for i in 0..n {
            let o = palette_at + i * palette_entry;
            let e = b.get(o..o + 3).ok_or("truncated BMP palette")?;
            p.push([e[2] as f32 / 255.0, e[1] as f32 / 255.0, e[0] as f32 / 255.0]);
        }
        p
    } else {
        Vec::new()
    };
    let (mr, mg, mb, ma) = match (bpp, masks) {
        (16, None) => (Mask::new(0x7c00), Mask::new(0x03e0), Mask::new(0x001f), Mask::new(0)),
        (32, None) => (Mask::new(0xff0000), Mask::new(0xff00), Mask::new(0xff), Mask::new(0)),
        (_, Some(m)) => (Mask::new(m[0]), Mask::new(m[1]), Mask::new(m[2]), Mask::new(m[3])),
        _ => (Mask::new(0), Mask::new(0), Mask::new(0), Mask::new(0)),
    };
    if !matches!(bpp, 1 | 4 | 8 | 16 | 24 | 32) {
        return Err(format!("unsupported BMP bit depth {}", bpp));
    }
    let alpha = ma.mask != 0;
    let nc = if alpha { 4 } else { 3 };
    let stride = (bpp as usize * w).div_ceil(32) * 4;
    let end = data_offset.checked_add(stride * h).ok_or("invalid BMP data offset")?;
    if data_offset < 14 + dib || end > b.len() {
        return Err(format!("truncated BMP pixel data ({} bytes, need {})", b.len(), end));
    }
    let mut data = vec![0.0f32; w * h * nc];
    for y in 0..h {
        let src_row = if top_down { y } else { h - 1 - y };
        let row = &b[data_offset + src_row * stride..data_offset + (src_row + 1) * stride];
        for x in 0..w {
            let d = &mut data[(y * w + x) * nc..(y * w + x + 1) * nc];
            match bpp {
                24 => {
                    let p = &row[3 * x..3 * x + 3];
                    d[..3].copy_from_slice(&[p[2] as f32 / 255.0, p[1] as f32 / 255.0, p[0] as f32 / 255.0]);
                }
                16 | 32 => {
                    let v = if bpp == 16 {
                        u16::from_le_bytes([row[2 * x], row[2 * x + 1]]) as u32
                    } else {
                        u32::from_le_bytes([row[4 * x], row[4 * x + 1], row[4 * x + 2], row[4 * x + 3]])
                    };
                    d[0] = mr.get(v);
                    d[1] = mg.get(v);
                    d[2] = mb.get(v);
                    if alpha {
                        d[3] = ma.get(v);
                    }
                }
                _ => {
                    let per_byte = 8 / bpp as usize;
                    let byte = row[x / per_byte];
                    let shift = 8 - bpp as usize * (x % per_byte + 1);
                    let i = ((byte >> shift) & ((1u16 << bpp) - 1) as u8) as usize;
                    let c = palette.get(i).ok_or_else(|| format!("BMP palette index {} out of range", i))?;
                    d[..3].copy_from_slice(c);
                }
            }
        }
    }
    let channels = ["R", "G", "B", "A"][..nc].iter().map(|s| s.to_string()).collect();
    Ok(Image { width: w as u32, height: h as u32, channels, data, srgb: true })
}
