//! Textures: spatially varying colors looked up at a surface point. One file per type.
pub mod bitmap;
pub mod checkerboard;
pub mod mesh_attribute;
pub mod rawconstant;
pub mod spectrum;

use crate::error::{Error, Result};
use crate::frequency::linalg::Mat2;
use crate::geometry::SurfaceInteraction;
use crate::math::{rgb, Color, Transform, Vec2};
use crate::scene::loader::PluginLoader;
use crate::scene::props::Node;
use std::sync::Arc;

pub trait Texture: Send + Sync + std::fmt::Debug {
    fn eval(&self, si: &SurfaceInteraction) -> Color;
    /// The texture read as a scalar (roughness, heights, ...): the luminance of `eval`, as
    /// Mitsuba 3's `eval_1` on RGB data (a grey texture gives its value).
    fn eval_1(&self, si: &SurfaceInteraction) -> f32 {
        scalar(self.eval(si))
    }
    /// `(∂/∂u, ∂/∂v)` of `eval_1` at `si.uv` (bump mapping). By default central differences
    /// with step 2⁻¹², exact for textures linear in uv; bitmaps give their interpolant's slope.
    fn eval_1_grad(&self, si: &SurfaceInteraction) -> Vec2 {
        const STEP: f32 = 1.0 / 4096.0;
        let mut s = *si;
        let mut h = |du: f32, dv: f32| {
            s.uv = Vec2 { x: si.uv.x + du, y: si.uv.y + dv };
            self.eval_1(&s)
        };
        let gu = (h(STEP, 0.0) - h(-STEP, 0.0)) / (2.0 * STEP);
        let gv = (h(0.0, STEP) - h(0.0, -STEP)) / (2.0 * STEP);
        Vec2 { x: gu, y: gv }
    }
    /// Mean value over the texture's domain (for emitter power, albedo estimates).
    fn mean(&self) -> Color;
    /// Called by the scene builder once the geometry exists, for textures that read mesh data
    /// (`mesh_attribute`); others ignore it.
    fn bind_geometry(&self, _geometry: &crate::geometry::Geometry) -> Result<()> {
        Ok(())
    }
    /// Resolution in texels ([1, 1] for procedural textures, as Mitsuba), e.g. for the
    /// aspect ratio of a projector.
    fn resolution(&self) -> [u32; 2] {
        [1, 1]
    }
    /// Local spectrum around `si.uv` (thesis 3.48–3.49; cycles² per uv unit² of `si.uv`, of the channel
    /// average) and contrast; None: constant, or not analysed (`mesh_attribute`).
    fn local_spectrum(&self, _si: &SurfaceInteraction) -> Option<spectrum::LocalSpectrum> {
        None
    }
    /// Covariance of the local amplitude spectrum around `si.uv`, cycles² per uv unit² (3.48–3.49); None:
    /// constant (or not analysed). Map it to the shading frame with [`spectrum::uv_to_shading`].
    fn spectrum(&self, si: &SurfaceInteraction) -> Option<Mat2> {
        self.local_spectrum(si).map(|l| l.cov)
    }
}

/// A color read as a scalar: its luminance, exactly its value when grey.
#[inline]
pub fn scalar(c: Color) -> f32 {
    if c.r == c.g && c.g == c.b { c.r } else { c.luminance() }
}

/// A color parameter: a constant or a texture (constants skip the virtual call).
#[derive(Clone, Debug)]
pub enum ColorParam {
    Constant(Color),
    Texture(Arc<dyn Texture>),
}

impl ColorParam {
    #[inline]
    pub fn eval(&self, si: &SurfaceInteraction) -> Color {
        match self {
            ColorParam::Constant(c) => *c,
            ColorParam::Texture(t) => t.eval(si),
        }
    }
    pub fn mean(&self) -> Color {
        match self {
            ColorParam::Constant(c) => *c,
            ColorParam::Texture(t) => t.mean(),
        }
    }
    pub fn is_constant(&self) -> bool {
        matches!(self, ColorParam::Constant(_))
    }
    /// The texture's local spectrum mapped to the shading frame (cycles² per scene unit²); None if constant.
    pub fn spectrum(&self, si: &SurfaceInteraction) -> Option<Mat2> {
        match self {
            ColorParam::Constant(_) => None,
            ColorParam::Texture(t) => t.spectrum(si).and_then(|c| spectrum::uv_to_shading(si, &c)),
        }
    }
}

/// A scalar parameter: a constant or a texture read by `Texture::eval_1`.
#[derive(Clone, Debug)]
pub enum FloatParam {
    Constant(f32),
    Texture(Arc<dyn Texture>),
}

impl FloatParam {
    #[inline]
    pub fn eval(&self, si: &SurfaceInteraction) -> f32 {
        match self {
            FloatParam::Constant(c) => *c,
            FloatParam::Texture(t) => t.eval_1(si),
        }
    }
    pub fn mean(&self) -> f32 {
        match self {
            FloatParam::Constant(c) => *c,
            FloatParam::Texture(t) => scalar(t.mean()),
        }
    }
    /// The texture's local spectrum mapped to the shading frame (cycles² per scene unit²) and its relative
    /// contrast; None if constant.
    pub fn local_spectrum(&self, si: &SurfaceInteraction) -> Option<spectrum::LocalSpectrum> {
        match self {
            FloatParam::Constant(_) => None,
            FloatParam::Texture(t) => {
                let l = t.local_spectrum(si)?;
                Some(spectrum::LocalSpectrum { cov: spectrum::uv_to_shading(si, &l.cov)?, contrast: l.contrast })
            }
        }
    }
    /// The texture's local spectrum mapped to the shading frame (cycles² per scene unit²); None if constant.
    pub fn spectrum(&self, si: &SurfaceInteraction) -> Option<Mat2> {
        self.local_spectrum(si).map(|l| l.cov)
    }
}

/// The 2D affine part of a `to_uv` transform (Mitsuba takes rows and columns 0, 1 and 3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UvTransform(pub [[f32; 3]; 2]);

impl UvTransform {
    pub const IDENTITY: UvTransform = UvTransform([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    pub fn from_transform(t: &Transform) -> UvTransform {
        let m = &t.m;
        UvTransform([[m[0][0] as f32, m[0][1] as f32, m[0][3] as f32], [m[1][0] as f32, m[1][1] as f32, m[1][3] as f32]])
    }
    /// The linear part `∂uv'/∂uv`, for spectra (`Σ_uv = Mᵀ Σ_uv' M`).
    pub fn linear(&self) -> Mat2 {
        let m = &self.0;
        [[m[0][0] as f64, m[0][1] as f64], [m[1][0] as f64, m[1][1] as f64]]
    }
    #[inline]
    pub fn apply(&self, uv: Vec2) -> Vec2 {
        let m = &self.0;
        Vec2 { x: m[0][0] * uv.x + m[0][1] * uv.y + m[0][2], y: m[1][0] * uv.x + m[1][1] * uv.y + m[1][2] }
    }
    pub fn load(node: &Node) -> Result<UvTransform> {
        Ok(node.transform_opt("to_uv")?.map(|t| UvTransform::from_transform(&t)).unwrap_or(UvTransform::IDENTITY))
    }
}

/// Supported texture plugin types, for messages.
pub const SUPPORTED: &[&str] = &["bitmap", "checkerboard", "mesh_attribute", "rawconstant"];

fn color(c: [f64; 3]) -> Color {
    rgb(c[0] as f32, c[1] as f32, c[2] as f32)
}

/// Build a texture plugin node (tag "texture").
pub fn load<L: PluginLoader + ?Sized>(node: &Node, _loader: &mut L) -> Result<Arc<dyn Texture>> {
    match node.plugin.as_str() {
        "checkerboard" => {
            let color0 = color(node.color_opt("color0")?.unwrap_or([0.4; 3]));
            let color1 = color(node.color_opt("color1")?.unwrap_or([0.2; 3]));
            let to_uv = UvTransform::load(node)?;
            node.check_all_used(&["color0", "color1", "to_uv"])?;
            Ok(Arc::new(checkerboard::Checkerboard { color0, color1, to_uv }))
        }
        "bitmap" => {
            let filename = node.string_req("filename")?;
            let path = node.resolve_path(&filename, "filename")?;
            let raw = node.boolean("raw", false)?;
            let filter = match node.string("filter_type", "bilinear")?.as_str() {
                "bilinear" => bitmap::FilterType::Bilinear,
                "nearest" => bitmap::FilterType::Nearest,
                other => {
                    return Err(Error::at(&node.loc, format!("bitmap: filter_type '{}' unknown; expected bilinear or nearest", other)))
                }
            };
            let wrap = match node.string("wrap_mode", "repeat")?.as_str() {
                "repeat" => bitmap::WrapMode::Repeat,
                "mirror" => bitmap::WrapMode::Mirror,
                "clamp" => bitmap::WrapMode::Clamp,
                other => {
                    return Err(Error::at(&node.loc, format!("bitmap: wrap_mode '{}' unknown; expected repeat, mirror or clamp", other)))
                }
            };
            let to_uv = UvTransform::load(node)?;
            // Mitsuba 3's storage format: "variant" (float) or "fixed" (kept at the file's
            // precision); texels here are always f32, which holds either exactly.
            match node.string("format", "variant")?.as_str() {
                "variant" | "fixed" => {}
                other => return Err(Error::at(&node.loc, format!("bitmap: format '{}' unknown; expected variant or fixed", other))),
            }
            node.check_all_used(&["filename", "raw", "filter_type", "wrap_mode", "to_uv", "format"])?;
            let mut img = crate::film::read_image(&path).map_err(|e| e.with_loc(&node.loc))?;
            let quantisation = image_quantisation(&img, raw);
            if !raw {
                img.linearize_srgb();
            }
            let texels = image_texels(&img);
            Ok(Arc::new(bitmap::Bitmap::new(img.width, img.height, texels, filter, wrap, to_uv).with_quantisation(quantisation)))
        }
        "mesh_attribute" => mesh_attribute::load(node),
        "rawconstant" => Ok(Arc::new(rawconstant::load(node)?)),
        _ => Err(crate::scene::unsupported(node, SUPPORTED)),
    }
}

/// RGB texels of an image: R, G, B channels, or a single channel broadcast to grey.
/// The integer storage of a decoded (not yet linearised) image's colour channels, for the bitmap's
/// spectrum: 8/16-bit data is recognised by its values; `srgb` when the texture decodes it.
pub fn image_quantisation(img: &crate::film::Image, raw: bool) -> Option<bitmap::Quantisation> {
    let n = img.num_channels();
    let colour: Vec<usize> = ["R", "G", "B", "Y"].iter().filter_map(|c| img.channel_index(c)).collect();
    let colour = if colour.is_empty() { vec![0] } else { colour };
    let values = img.data.chunks_exact(n.max(1)).flat_map(|p| colour.iter().map(move |&c| p[c]));
    bitmap::Quantisation::detect(values).map(|bits| bitmap::Quantisation { bits, srgb: img.srgb && !raw })
}

fn image_texels(img: &crate::film::Image) -> Vec<Color> {
    let idx = |n: &str| img.channel_index(n);
    let n = img.num_channels();
    let (r, g, b) = match (idx("R"), idx("G"), idx("B")) {
        (Some(r), Some(g), Some(b)) => (r, g, b),
        _ => {
            let y = idx("Y").unwrap_or(0);
            (y, y, y)
        }
    };
    img.data.chunks_exact(n).map(|p| rgb(p[r], p[g], p[b])).collect()
}
