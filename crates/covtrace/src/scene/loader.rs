//! What plugins need from the scene builder while they load: shared textures and nested
//! BSDFs (cached by node, so a `<ref>`erenced plugin is built once), and color parameters
//! that may be constants or textures.
use super::props::Node;
use crate::bsdfs::{self, Bsdf};
use crate::error::{Error, Result};
use crate::math::{rgb, Color};
use crate::textures::{self, ColorParam, FloatParam, Texture};
use std::collections::HashMap;
use std::sync::Arc;

/// Plugins built so far, keyed by their node.
#[derive(Default)]
pub struct LoaderCache {
    textures: HashMap<*const Node, Arc<dyn Texture>>,
    bsdfs: HashMap<*const Node, Arc<dyn Bsdf>>,
}

impl LoaderCache {
    /// Every texture built so far (to bind those that read mesh data to the geometry).
    pub fn textures(&self) -> impl Iterator<Item = &Arc<dyn Texture>> {
        self.textures.values()
    }
}

pub fn color(c: [f64; 3]) -> Color {
    rgb(c[0] as f32, c[1] as f32, c[2] as f32)
}

pub trait PluginLoader {
    fn cache(&mut self) -> &mut LoaderCache;

    /// The texture plugin of this node (built once).
    fn texture(&mut self, node: &Node) -> Result<Arc<dyn Texture>> {
        let key = node as *const Node;
        if let Some(t) = self.cache().textures.get(&key) {
            return Ok(t.clone());
        }
        let t = textures::load(node, self)?;
        self.cache().textures.insert(key, t.clone());
        Ok(t)
    }

    /// The BSDF plugin of this node (built once).
    fn bsdf(&mut self, node: &Node) -> Result<Arc<dyn Bsdf>> {
        let key = node as *const Node;
        if let Some(b) = self.cache().bsdfs.get(&key) {
            return Ok(b.clone());
        }
        let b = bsdfs::load(node, self)?;
        self.cache().bsdfs.insert(key, b.clone());
        Ok(b)
    }

    /// A color parameter: rgb/spectrum/float, or a nested or referenced texture of that name.
    fn color_param(&mut self, node: &Node, name: &str, default: Option<Color>) -> Result<Option<ColorParam>> {
        if let Some(c) = node.color_opt(name)? {
            return Ok(Some(ColorParam::Constant(color(c))));
        }
        if let Some(child) = node.child_named(name) {
            if child.node.tag != "texture" {
                return Err(Error::at(
                    &child.loc,
                    format!("{}: '{}' must be a texture, found {}", node.describe(), name, child.node.describe()),
                ));
            }
            let n = child.node.clone();
            return Ok(Some(ColorParam::Texture(self.texture(&n)?)));
        }
        Ok(default.map(ColorParam::Constant))
    }

    /// A scalar parameter (roughness, weights): a float, or a texture of that name whose
    /// first channel is used.
    fn float_param(&mut self, node: &Node, name: &str, default: Option<f32>) -> Result<Option<FloatParam>> {
        if let Some(v) = node.float_opt(name)? {
            return Ok(Some(FloatParam::Constant(v as f32)));
        }
        match self.color_param(node, name, None)? {
            Some(ColorParam::Texture(t)) => Ok(Some(FloatParam::Texture(t))),
            Some(ColorParam::Constant(c)) => Ok(Some(FloatParam::Constant(c.r))),
            None => Ok(default.map(FloatParam::Constant)),
        }
    }

    /// [`Self::color_param`] with a constant default.
    fn color_or(&mut self, node: &Node, name: &str, default: Color) -> Result<ColorParam> {
        Ok(self.color_param(node, name, None)?.unwrap_or(ColorParam::Constant(default)))
    }

    /// [`Self::float_param`] with a constant default.
    fn float_or(&mut self, node: &Node, name: &str, default: f32) -> Result<FloatParam> {
        Ok(self.float_param(node, name, None)?.unwrap_or(FloatParam::Constant(default)))
    }
}
