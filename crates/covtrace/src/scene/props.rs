//! The parsed scene description: a tree of plugin nodes with typed, located properties.
//! The XML reader (`xml.rs`) produces it; the builder (`builder.rs`) consumes it, querying
//! each property by name and type. Properties never queried are reported as errors, so a
//! misspelt or unsupported parameter is never silently ignored.
use crate::error::{Error, Result, SourceLoc};
use crate::math::{AnimatedTransform, Transform};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Clone, Debug)]
pub enum Value {
    Integer(i64),
    Float(f64),
    Boolean(bool),
    String(String),
    Point([f64; 3]),
    Vector([f64; 3]),
    /// Linear RGB, from `<rgb>` or from `<spectrum>` converted as Mitsuba's rgb variants do.
    Color([f64; 3]),
    Transform(Transform),
    /// `<animation>` keyframes (time, transform), sorted by time.
    Animation(Vec<(f64, Transform)>),
}

impl Value {
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Integer(_) => "integer",
            Value::Float(_) => "float",
            Value::Boolean(_) => "boolean",
            Value::String(_) => "string",
            Value::Point(_) => "point",
            Value::Vector(_) => "vector",
            Value::Color(_) => "rgb/spectrum",
            Value::Transform(_) => "transform",
            Value::Animation(_) => "animation",
        }
    }
}

#[derive(Debug)]
pub struct Prop {
    pub name: String,
    pub value: Value,
    pub loc: SourceLoc,
    used: AtomicBool,
}

impl Prop {
    pub fn new(name: impl Into<String>, value: Value, loc: SourceLoc) -> Prop {
        Prop { name: name.into(), value, loc, used: AtomicBool::new(false) }
    }
}

/// A nested or referenced plugin. `name` is the `name` attribute (e.g. "reflectance",
/// "interior") if one was given.
#[derive(Debug)]
pub struct Child {
    pub name: Option<String>,
    pub node: Arc<Node>,
    pub loc: SourceLoc,
    used: AtomicBool,
}

impl Child {
    pub fn new(name: Option<String>, node: Arc<Node>, loc: SourceLoc) -> Child {
        Child { name, node, loc, used: AtomicBool::new(false) }
    }
    pub fn mark_used(&self) {
        self.used.store(true, Ordering::Relaxed);
    }
}

/// One plugin instance: `<shape type="obj" id="x"> ... </shape>`; the root has tag "scene".
#[derive(Debug)]
pub struct Node {
    /// Element name: scene, shape, bsdf, emitter, sensor, film, sampler, rfilter, integrator,
    /// texture, medium, phase, volume.
    pub tag: String,
    /// The `type` attribute (empty for the root).
    pub plugin: String,
    pub id: Option<String>,
    pub loc: SourceLoc,
    pub props: Vec<Prop>,
    pub children: Vec<Child>,
    /// Folders that relative file names resolve against, first match wins: the folder of the
    /// XML file this node was written in, then `<path>` entries in effect.
    pub search_paths: Arc<Vec<std::path::PathBuf>>,
}

impl Node {
    pub fn new(tag: impl Into<String>, plugin: impl Into<String>, loc: SourceLoc) -> Node {
        let dir = loc.file.parent().map(|d| d.to_path_buf()).unwrap_or_default();
        Node {
            tag: tag.into(),
            plugin: plugin.into(),
            id: None,
            loc,
            props: Vec::new(),
            children: Vec::new(),
            search_paths: Arc::new(vec![dir]),
        }
    }

    /// Resolve a file name written in this node against its search paths.
    pub fn resolve_path(&self, name: &str, param: &str) -> Result<std::path::PathBuf> {
        let p = std::path::Path::new(name);
        let loc = self.get(param).map(|p| p.loc.clone()).unwrap_or_else(|| self.loc.clone());
        if p.is_absolute() {
            if p.exists() {
                return Ok(p.to_path_buf());
            }
        } else {
            for dir in self.search_paths.iter() {
                let c = dir.join(p);
                if c.exists() {
                    return Ok(c);
                }
            }
        }
        Err(Error::at(
            &loc,
            format!(
                "{}: file '{}' not found (searched: {})",
                self.describe(),
                name,
                self.search_paths.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
            ),
        ))
    }

    /// "shape 'obj'" for messages.
    pub fn describe(&self) -> String {
        format!("{} '{}'", self.tag, self.plugin)
    }

    pub fn has(&self, name: &str) -> bool {
        self.props.iter().any(|p| p.name == name)
    }

    /// The raw property, marking it as used.
    pub fn get(&self, name: &str) -> Option<&Prop> {
        let p = self.props.iter().rev().find(|p| p.name == name)?;
        p.used.store(true, Ordering::Relaxed);
        Some(p)
    }

    fn wrong_type(&self, p: &Prop, expected: &str) -> Error {
        Error::at(
            &p.loc,
            format!("{}: parameter '{}' has type {}, expected {}", self.describe(), p.name, p.value.type_name(), expected),
        )
    }

    pub fn float_opt(&self, name: &str) -> Result<Option<f64>> {
        match self.get(name) {
            None => Ok(None),
            Some(p) => match p.value {
                Value::Float(v) => Ok(Some(v)),
                Value::Integer(v) => Ok(Some(v as f64)),
                _ => Err(self.wrong_type(p, "float")),
            },
        }
    }
    pub fn float(&self, name: &str, default: f64) -> Result<f64> {
        Ok(self.float_opt(name)?.unwrap_or(default))
    }
    pub fn float_req(&self, name: &str) -> Result<f64> {
        self.float_opt(name)?.ok_or_else(|| self.missing(name, "float"))
    }
    pub fn integer_opt(&self, name: &str) -> Result<Option<i64>> {
        match self.get(name) {
            None => Ok(None),
            Some(p) => match p.value {
                Value::Integer(v) => Ok(Some(v)),
                _ => Err(self.wrong_type(p, "integer")),
            },
        }
    }
    pub fn integer(&self, name: &str, default: i64) -> Result<i64> {
        Ok(self.integer_opt(name)?.unwrap_or(default))
    }
    pub fn boolean(&self, name: &str, default: bool) -> Result<bool> {
        match self.get(name) {
            None => Ok(default),
            Some(p) => match p.value {
                Value::Boolean(v) => Ok(v),
                _ => Err(self.wrong_type(p, "boolean")),
            },
        }
    }
    pub fn string_opt(&self, name: &str) -> Result<Option<&str>> {
        match self.get(name) {
            None => Ok(None),
            Some(p) => match &p.value {
                Value::String(v) => Ok(Some(v.as_str())),
                _ => Err(self.wrong_type(p, "string")),
            },
        }
    }
    pub fn string(&self, name: &str, default: &str) -> Result<String> {
        Ok(self.string_opt(name)?.unwrap_or(default).to_string())
    }
    pub fn string_req(&self, name: &str) -> Result<String> {
        self.string_opt(name)?.map(|s| s.to_string()).ok_or_else(|| self.missing(name, "string"))
    }
    /// A point or vector property.
    pub fn vector3_opt(&self, name: &str) -> Result<Option<[f64; 3]>> {
        match self.get(name) {
            None => Ok(None),
            Some(p) => match p.value {
                Value::Point(v) | Value::Vector(v) => Ok(Some(v)),
                _ => Err(self.wrong_type(p, "point or vector")),
            },
        }
    }
    /// A color property given as rgb/spectrum or as a plain float (grey).
    pub fn color_opt(&self, name: &str) -> Result<Option<[f64; 3]>> {
        match self.get(name) {
            None => Ok(None),
            Some(p) => match p.value {
                Value::Color(v) => Ok(Some(v)),
                Value::Float(v) => Ok(Some([v; 3])),
                Value::Integer(v) => Ok(Some([v as f64; 3])),
                _ => Err(self.wrong_type(p, "rgb or spectrum")),
            },
        }
    }
    pub fn transform_opt(&self, name: &str) -> Result<Option<Transform>> {
        match self.get(name) {
            None => Ok(None),
            Some(p) => match &p.value {
                Value::Transform(t) => Ok(Some(*t)),
                Value::Animation(k) => Err(Error::at(
                    &p.loc,
                    format!(
                        "{}: '{}' is animated ({} keys) but this plugin takes a fixed transform",
                        self.describe(),
                        name,
                        k.len()
                    ),
                )),
                _ => Err(self.wrong_type(p, "transform")),
            },
        }
    }
    /// A fixed or animated transform (identity if absent).
    pub fn animated_transform(&self, name: &str) -> Result<AnimatedTransform> {
        match self.get(name) {
            None => Ok(AnimatedTransform::fixed(Transform::IDENTITY)),
            Some(p) => match &p.value {
                Value::Transform(t) => Ok(AnimatedTransform::fixed(*t)),
                Value::Animation(k) => Ok(AnimatedTransform::new(k.iter().map(|(t, m)| (*t as f32, *m)).collect())),
                _ => Err(self.wrong_type(p, "transform or animation")),
            },
        }
    }

    fn missing(&self, name: &str, ty: &str) -> Error {
        Error::at(&self.loc, format!("{}: missing required {} parameter '{}'", self.describe(), ty, name))
    }

    /// Nested plugins with this tag (marks them used).
    pub fn children_with_tag<'a>(&'a self, tag: &'a str) -> impl Iterator<Item = &'a Child> + 'a {
        self.children.iter().filter(move |c| c.node.tag == tag).inspect(|c| c.mark_used())
    }
    /// The nested plugin given with `name="..."` (marks it used).
    pub fn child_named(&self, name: &str) -> Option<&Child> {
        let c = self.children.iter().find(|c| c.name.as_deref() == Some(name))?;
        c.mark_used();
        Some(c)
    }

    /// Error on the first property or child that no query used: a misspelt or unsupported
    /// parameter. `supported` lists the parameters this plugin understands, for the message.
    pub fn check_all_used(&self, supported: &[&str]) -> Result<()> {
        if let Some(p) = self.props.iter().find(|p| !p.used.load(Ordering::Relaxed)) {
            return Err(Error::at(
                &p.loc,
                format!(
                    "{}: unsupported parameter '{}' ({}); supported: {}",
                    self.describe(),
                    p.name,
                    p.value.type_name(),
                    if supported.is_empty() { "none".to_string() } else { supported.join(", ") }
                ),
            ));
        }
        if let Some(c) = self.children.iter().find(|c| !c.used.load(Ordering::Relaxed)) {
            return Err(Error::at(
                &c.loc,
                format!(
                    "{}: unexpected nested {}{}",
                    self.describe(),
                    c.node.describe(),
                    c.name.as_ref().map(|n| format!(" named '{}'", n)).unwrap_or_default()
                ),
            ));
        }
        Ok(())
    }
}
