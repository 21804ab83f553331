//! Mitsuba XML scene files → the located property tree ([`Node`]).
//!
//! Follows Mitsuba 3's reader: `<scene version="...">` (files older than 2.0.0 are upgraded in
//! memory, see `upgrade.rs`), `<default name value>` with `$name` substitution in attribute
//! values (the `defines` given by the caller win over defaults), `<include filename>`,
//! `<path value>`, `id`/`<ref id>`/`<alias id as>`, nested plugins, the property elements
//! `integer float boolean string point vector rgb spectrum transform`, and the transform
//! operations `translate rotate scale lookat matrix` composed so that each one applies after the
//! previous ones. covtrace extension: `<animation name="to_world">` holding two or more
//! `<transform time="t">` keyframes (Mitsuba 0.5 syntax) gives [`Value::Animation`].
//!
//! Differences from Mitsuba, deliberate: a `$` followed by a name character that names no
//! parameter is an error even when no parameter is defined at all (Mitsuba then leaves the text
//! alone); includes are looked up next to the including file first, then in the search paths;
//! `<spectrum type="...">` (a spectrum plugin, a texture in Mitsuba 3) becomes a node with tag
//! `texture`; wavelength lists must be strictly increasing.
use super::props::{Child, Node, Prop, Value};
use super::spectrum;
use super::upgrade::{upgrade_tree, Version};
use crate::error::{Error, Result, SourceLoc};
use crate::math::transform::{Mat4, IDENTITY4};
use crate::math::Transform;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Read a scene file. `defines` are `-D name=value` overrides of `<default>` parameters.
pub fn parse_file(path: &Path, defines: &[(String, String)]) -> Result<Arc<Node>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
    parse_str(&text, path, defines)
}

/// Read a scene from a string as if it were the file `virtual_path` (used for relative paths
/// and messages).
pub fn parse_str(xml: &str, virtual_path: &Path, defines: &[(String, String)]) -> Result<Arc<Node>> {
    let file = Arc::new(virtual_path.to_path_buf());
    let mut root = load_tree(xml, &file)?;
    if root.name != "scene" {
        return Err(Error::at(&root.loc, format!("the root element must be <scene>, found <{}>", root.name)));
    }
    let mut p = Parser::new(virtual_path, defines);
    p.substitute(&mut root)?;
    check_attrs(&root, &["version"], &["version"])?;
    let version = parse_version(&root)?;
    upgrade_tree(&mut root, version)?;
    let ctx = FileCtx { dir: parent_dir(virtual_path) };
    p.include_stack.push(canonical(virtual_path));
    let sp = p.search_paths(&ctx.dir);
    p.nodes.push(PNode::new("scene", "", root.loc.clone(), sp));
    for ch in root.children.iter_mut() {
        p.element(ch, 0, &ctx, 1, Within::default())?;
    }
    p.finish()
}

// ---------------------------------------------------------------------------------------------
// Owned XML tree (so that the version upgrade and `$` substitution can rewrite it).

#[derive(Clone, Debug)]
pub(crate) struct XAttr {
    pub name: String,
    pub value: String,
    pub loc: SourceLoc,
}

#[derive(Clone, Debug)]
pub(crate) struct XElem {
    pub name: String,
    pub attrs: Vec<XAttr>,
    pub children: Vec<XElem>,
    pub loc: SourceLoc,
}

impl XElem {
    pub fn new(name: &str, loc: SourceLoc) -> XElem {
        XElem { name: name.to_string(), attrs: Vec::new(), children: Vec::new(), loc }
    }
    pub fn attr(&self, name: &str) -> Option<&XAttr> {
        self.attrs.iter().find(|a| a.name == name)
    }
    pub fn attr_value(&self, name: &str) -> Option<&str> {
        self.attr(name).map(|a| a.value.as_str())
    }
}

fn loc_at(doc: &roxmltree::Document, file: &Arc<PathBuf>, pos: usize) -> SourceLoc {
    let p = doc.text_pos_at(pos);
    SourceLoc { file: file.clone(), line: p.row, col: p.col }
}

/// 1-based line and column just after the last character.
fn end_position(text: &str) -> (u32, u32) {
    let line = 1 + text.matches('\n').count() as u32;
    let col = 1 + text.rsplit('\n').next().map(|l| l.chars().count()).unwrap_or(0) as u32;
    (line, col)
}

/// Parse XML text into an owned element tree; malformed XML is reported at the parser's position.
fn load_tree(xml: &str, file: &Arc<PathBuf>) -> Result<XElem> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| {
        let pos = e.pos();
        let (line, col) = match e {
            // Truncated input: point at its end rather than at the unclosed root.
            roxmltree::Error::UnexpectedEndOfStream | roxmltree::Error::UnclosedRootNode => end_position(xml),
            _ => (pos.row, pos.col),
        };
        let loc = SourceLoc { file: file.clone(), line, col };
        Error::at(&loc, format!("malformed XML: {}", e))
    })?;
    fn convert(doc: &roxmltree::Document, file: &Arc<PathBuf>, n: roxmltree::Node) -> Result<XElem> {
        let mut e = XElem::new(n.tag_name().name(), loc_at(doc, file, n.range().start));
        for a in n.attributes() {
            e.attrs.push(XAttr {
                name: a.name().to_string(),
                value: a.value().to_string(),
                loc: loc_at(doc, file, a.range().start),
            });
        }
        for c in n.children() {
            if c.is_element() {
                e.children.push(convert(doc, file, c)?);
            } else if c.is_text() {
                let t = c.text().unwrap_or("");
                if !t.trim().is_empty() {
                    return Err(Error::at(
                        &loc_at(doc, file, c.range().start),
                        format!("unexpected text '{}' inside <{}>", t.trim(), e.name),
                    ));
                }
            }
        }
        Ok(e)
    }
    convert(&doc, file, doc.root_element())
}

// ---------------------------------------------------------------------------------------------
// Parsed-but-unlinked nodes: refs are resolved once the whole file is read (Mitsuba allows
// references to objects defined later).

enum Target {
    Inline(usize),
    Ref(String),
}

struct PChild {
    name: Option<String>,
    target: Target,
    loc: SourceLoc,
}

struct PNode {
    tag: String,
    plugin: String,
    id: Option<String>,
    loc: SourceLoc,
    props: Vec<Prop>,
    children: Vec<PChild>,
    search_paths: Arc<Vec<PathBuf>>,
}

impl PNode {
    fn new(tag: &str, plugin: &str, loc: SourceLoc, search_paths: Arc<Vec<PathBuf>>) -> PNode {
        PNode {
            tag: tag.into(),
            plugin: plugin.into(),
            id: None,
            loc,
            props: Vec::new(),
            children: Vec::new(),
            search_paths,
        }
    }
}

/// Element names that create plugin nodes (as Mitsuba 3's object tags).
const OBJECT_TAGS: [&str; 12] = [
    "shape",
    "bsdf",
    "emitter",
    "sensor",
    "film",
    "sampler",
    "rfilter",
    "integrator",
    "texture",
    "medium",
    "phase",
    "volume",
];
const PROPERTY_TAGS: [&str; 10] =
    ["integer", "float", "boolean", "string", "point", "vector", "rgb", "spectrum", "transform", "animation"];
const TRANSFORM_OPS: [&str; 5] = ["translate", "rotate", "scale", "lookat", "matrix"];
const INCLUDE_MAX_DEPTH: usize = 15;

struct FileCtx {
    dir: PathBuf,
}

/// What encloses a property element, for Mitsuba's spectrum rules.
#[derive(Clone, Copy, Default)]
struct Within {
    emitter: bool,
    spectrum: bool,
}

struct Parser {
    nodes: Vec<PNode>,
    ids: HashMap<String, (usize, SourceLoc)>,
    /// `$name` parameters: the caller's defines first, then `<default>`s in reading order.
    params: Vec<(String, String)>,
    /// `<path>` folders, in the order given (the newest is searched first).
    resource_paths: Vec<PathBuf>,
    root_dir: PathBuf,
    include_stack: Vec<PathBuf>,
    sp_cache: Option<(PathBuf, usize, Arc<Vec<PathBuf>>)>,
}

fn parent_dir(p: &Path) -> PathBuf {
    p.parent().map(|d| d.to_path_buf()).unwrap_or_default()
}

fn canonical(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Mitsuba's tokenizer: spaces and commas separate (XML turns tabs and newlines in attribute values into spaces).
fn tokens(s: &str) -> Vec<&str> {
    s.split(|c: char| c.is_whitespace() || c == ',').filter(|t| !t.is_empty()).collect()
}

fn parse_version(e: &XElem) -> Result<Version> {
    let a = e.attr("version").ok_or_else(|| Error::at(&e.loc, format!("<{}> needs a version attribute", e.name)))?;
    Version::parse(&a.value).ok_or_else(|| {
        Error::at(&a.loc, format!("could not parse version '{}' (expected major.minor.patch, e.g. 3.0.0)", a.value))
    })
}

/// Reject attributes outside `allowed` and require those in `required`.
fn check_attrs(e: &XElem, allowed: &[&str], required: &[&str]) -> Result<()> {
    if let Some(a) = e.attrs.iter().find(|a| !allowed.contains(&a.name.as_str())) {
        return Err(Error::at(
            &a.loc,
            format!("unexpected attribute '{}' in <{}> (allowed: {})", a.name, e.name, allowed.join(", ")),
        ));
    }
    if let Some(r) = required.iter().find(|r| e.attr(r).is_none()) {
        return Err(Error::at(&e.loc, format!("<{}> is missing its '{}' attribute", e.name, r)));
    }
    Ok(())
}

/// `<tag name='n'>` for messages.
fn describe(e: &XElem) -> String {
    match e.attr_value("name") {
        Some(n) => format!("<{} name='{}'>", e.name, n),
        None => format!("<{}>", e.name),
    }
}

fn req<'a>(e: &'a XElem, name: &str) -> Result<&'a XAttr> {
    e.attr(name).ok_or_else(|| Error::at(&e.loc, format!("{} is missing its '{}' attribute", describe(e), name)))
}

fn parse_f64(e: &XElem, a: &XAttr, s: &str) -> Result<f64> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(Error::at(&a.loc, format!("value '{}' of {} is not a finite number", s, describe(e)))),
        Err(_) => Err(Error::at(&a.loc, format!("value '{}' of {} is not a number", s, describe(e)))),
    }
}

/// A float attribute.
fn float_attr(e: &XElem, name: &str) -> Result<f64> {
    let a = req(e, name)?;
    parse_f64(e, a, &a.value)
}

/// Three numbers from one attribute (`origin="1, 2, 3"`).
fn vec3_attr(e: &XElem, a: &XAttr) -> Result<[f64; 3]> {
    let t = tokens(&a.value);
    if t.len() != 3 {
        return Err(Error::at(
            &a.loc,
            format!("'{}' of {} must have 3 numbers, found '{}'", a.name, describe(e), a.value),
        ));
    }
    Ok([parse_f64(e, a, t[0])?, parse_f64(e, a, t[1])?, parse_f64(e, a, t[2])?])
}

/// x/y/z attributes or a `value` with one (splat) or three numbers; absent components get `default`.
/// With `all`, the three components are required when given separately.
fn xyz(e: &XElem, default: f64, all: bool) -> Result<[f64; 3]> {
    let comps = ["x", "y", "z"];
    if let Some(v) = e.attr("value") {
        if let Some(c) = comps.iter().find(|c| e.attr(c).is_some()) {
            return Err(Error::at(&v.loc, format!("{}: 'value' and '{}' cannot be mixed", describe(e), c)));
        }
        let t = tokens(&v.value);
        return match t.len() {
            1 => {
                let x = parse_f64(e, v, t[0])?;
                Ok([x; 3])
            }
            3 => Ok([parse_f64(e, v, t[0])?, parse_f64(e, v, t[1])?, parse_f64(e, v, t[2])?]),
            _ => Err(Error::at(
                &v.loc,
                format!("'value' of {} must have 1 or 3 numbers, found '{}'", describe(e), v.value),
            )),
        };
    }
    let mut r = [default; 3];
    let mut any = false;
    for (k, c) in comps.iter().enumerate() {
        match e.attr(c) {
            Some(a) => {
                r[k] = parse_f64(e, a, &a.value)?;
                any = true;
            }
            None if all => {
                return Err(Error::at(
                    &e.loc,
                    format!("{} needs x, y and z (or value) attributes; '{}' is missing", describe(e), c),
                ))
            }
            None => {}
        }
    }
    if !any {
        return Err(Error::at(&e.loc, format!("{} needs x, y, z or value attributes", describe(e))));
    }
    Ok(r)
}

/// A unit vector orthogonal to `n` (the first of Duff et al.'s 2017 orthonormal basis).
fn any_orthogonal(n: [f64; 3]) -> [f64; 3] {
    let sign = if n[2] >= 0.0 { 1.0 } else { -1.0 }; // Dr.Jit's sign(): +1 for ±0
    let a = -1.0 / (sign + n[2]);
    let b = n[0] * n[1] * a;
    [1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]]
}

impl Parser {
    fn new(main: &Path, defines: &[(String, String)]) -> Parser {
        Parser {
            nodes: Vec::new(),
            ids: HashMap::new(),
            params: defines.to_vec(),
            resource_paths: Vec::new(),
            root_dir: parent_dir(main),
            include_stack: Vec::new(),
            sp_cache: None,
        }
    }

    /// Search folders for a node written in a file of folder `dir`: that folder, the `<path>`
    /// folders (newest first), then the main file's folder.
    fn search_paths(&mut self, dir: &Path) -> Arc<Vec<PathBuf>> {
        if let Some((d, n, sp)) = &self.sp_cache {
            if d == dir && *n == self.resource_paths.len() {
                return sp.clone();
            }
        }
        let mut v = vec![dir.to_path_buf()];
        for p in self.resource_paths.iter().rev().chain(std::iter::once(&self.root_dir)) {
            if !v.contains(p) {
                v.push(p.clone());
            }
        }
        let sp = Arc::new(v);
        self.sp_cache = Some((dir.to_path_buf(), self.resource_paths.len(), sp.clone()));
        sp
    }

    /// Replace `$name` in every attribute value of `e` (not its children: they are substituted
    /// when visited, so that `<default>`s apply to what follows them).
    fn substitute(&self, e: &mut XElem) -> Result<()> {
        for a in e.attrs.iter_mut() {
            if !a.value.contains('$') {
                continue;
            }
            let mut out = String::with_capacity(a.value.len());
            let mut rest = a.value.as_str();
            while let Some(i) = rest.find('$') {
                out.push_str(&rest[..i]);
                let after = &rest[i + 1..];
                // The longest parameter name that the text continues with, as Mitsuba does.
                let best = self
                    .params
                    .iter()
                    .filter(|(k, _)| !k.is_empty() && after.starts_with(k.as_str()))
                    .max_by_key(|(k, _)| k.len());
                match best {
                    Some((k, v)) => {
                        out.push_str(v);
                        rest = &after[k.len()..];
                    }
                    None => {
                        let word: String = after.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                        if word.is_empty() {
                            out.push('$');
                            rest = after;
                        } else {
                            let known: Vec<&str> = self.params.iter().map(|(k, _)| k.as_str()).collect();
                            return Err(Error::at(
                                &a.loc,
                                format!(
                                    "unknown parameter '${}' in attribute '{}' of <{}> (defined: {}); add <default name=\"{}\" value=\"...\"/> or pass -D {}=...",
                                    word,
                                    a.name,
                                    e.name,
                                    if known.is_empty() { "none".to_string() } else { known.join(", ") },
                                    word,
                                    word
                                ),
                            ));
                        }
                    }
                }
            }
            out.push_str(rest);
            a.value = out;
        }
        Ok(())
    }

    fn substitute_deep(&self, e: &mut XElem) -> Result<()> {
        self.substitute(e)?;
        for c in e.children.iter_mut() {
            self.substitute_deep(c)?;
        }
        Ok(())
    }

    fn register_id(&mut self, id: &str, idx: usize, loc: &SourceLoc, what: &str) -> Result<()> {
        if id.starts_with('_') {
            return Err(Error::at(loc, format!("invalid id '{}' in {}: leading underscores are reserved", id, what)));
        }
        if let Some((_, prev)) = self.ids.get(id) {
            return Err(Error::at(loc, format!("{} has duplicate id '{}' (first defined at {})", what, id, prev)));
        }
        self.ids.insert(id.to_string(), (idx, loc.clone()));
        Ok(())
    }

    /// A parameter name may occur once per plugin, among properties and named nested plugins
    /// (Mitsuba 3: "Property ... was specified multiple times").
    fn check_unique(&self, parent: usize, name: &str, loc: &SourceLoc) -> Result<()> {
        let n = &self.nodes[parent];
        let prev = n.props.iter().find(|p| p.name == name).map(|p| &p.loc);
        let prev = prev.or_else(|| n.children.iter().find(|c| c.name.as_deref() == Some(name)).map(|c| &c.loc));
        match prev {
            Some(first) => Err(Error::at(
                loc,
                format!("parameter '{}' of {} '{}' is given twice (first at {})", name, n.tag, n.plugin, first),
            )),
            None => Ok(()),
        }
    }

    fn add_prop(&mut self, parent: usize, name: String, value: Value, loc: SourceLoc) -> Result<()> {
        self.check_unique(parent, &name, &loc)?;
        self.nodes[parent].props.push(Prop::new(name, value, loc));
        Ok(())
    }

    fn add_child(&mut self, parent: usize, child: PChild) -> Result<()> {
        if let Some(n) = &child.name {
            self.check_unique(parent, n, &child.loc)?;
        }
        self.nodes[parent].children.push(child);
        Ok(())
    }

    /// Visit one element whose parent node is `parent` (`depth` 1 = child of the root scene).
    fn element(&mut self, e: &mut XElem, parent: usize, ctx: &FileCtx, depth: usize, within: Within) -> Result<()> {
        self.substitute(e)?;
        let name = e.name.clone();
        let n = name.as_str();
        let is_object = OBJECT_TAGS.contains(&n) || (n == "spectrum" && e.attr("type").is_some());
        if is_object {
            return self.object(e, parent, ctx, depth);
        }
        if PROPERTY_TAGS.contains(&n) {
            return self.property(e, parent, ctx, within);
        }
        match n {
            "ref" => {
                check_attrs(e, &["id", "name"], &["id"])?;
                let pname = e.attr_value("name").map(|s| s.to_string());
                check_name(e, pname.as_deref())?;
                let id = e.attr_value("id").unwrap_or_default().to_string();
                self.add_child(parent, PChild { name: pname, target: Target::Ref(id), loc: e.loc.clone() })
            }
            "alias" => {
                check_attrs(e, &["id", "as"], &["id", "as"])?;
                let (src, dst) = (e.attr_value("id").unwrap_or_default(), e.attr_value("as").unwrap_or_default());
                let idx = match self.ids.get(src) {
                    Some((i, _)) => *i,
                    None => return Err(Error::at(&e.loc, format!("<alias>: referenced id '{}' not found (define it before the alias)", src))),
                };
                let dst = dst.to_string();
                self.register_id(&dst, idx, &e.loc, "<alias>")
            }
            "default" => {
                check_attrs(e, &["name", "value"], &["name", "value"])?;
                let k = e.attr_value("name").unwrap_or_default();
                if k.is_empty() {
                    return Err(Error::at(&e.loc, "<default>: the name must not be empty"));
                }
                if !self.params.iter().any(|(p, _)| p == k) {
                    self.params.push((k.to_string(), e.attr_value("value").unwrap_or_default().to_string()));
                }
                Ok(())
            }
            "path" => {
                check_attrs(e, &["value"], &["value"])?;
                if depth != 1 {
                    return Err(Error::at(&e.loc, "<path> can only be a child of the root <scene>"));
                }
                let v = e.attr_value("value").unwrap_or_default();
                let p = Path::new(v);
                let mut found = None;
                if p.is_absolute() {
                    if p.is_dir() {
                        found = Some(p.to_path_buf());
                    }
                } else {
                    let cands = std::iter::once(ctx.dir.clone()).chain(self.resource_paths.iter().rev().cloned()).chain(std::iter::once(self.root_dir.clone()));
                    found = cands.map(|d| d.join(p)).find(|c| c.is_dir());
                }
                match found {
                    Some(f) => {
                        self.resource_paths.push(f);
                        Ok(())
                    }
                    None => Err(Error::at(&e.loc, format!("<path>: folder '{}' not found (relative to {})", v, ctx.dir.display()))),
                }
            }
            "include" => self.include(e, parent, ctx, depth),
            "scene" => Err(Error::at(&e.loc, "<scene> can only be the root element of a file")),
            op if TRANSFORM_OPS.contains(&op) => {
                Err(Error::at(&e.loc, format!("<{}> can only occur inside <transform>", op)))
            }
            other => Err(Error::at(
                &e.loc,
                format!(
                    "unknown element <{}>; expected a plugin ({}), a property ({}), or ref, include, default, path, alias",
                    other,
                    OBJECT_TAGS.join(", "),
                    PROPERTY_TAGS.join(", ")
                ),
            )),
        }
    }

    fn object(&mut self, e: &mut XElem, parent: usize, ctx: &FileCtx, depth: usize) -> Result<()> {
        check_attrs(e, &["type", "id", "name"], &[])?;
        let plugin = match e.attr_value("type") {
            Some(t) if !t.is_empty() => t.to_string(),
            _ => {
                return Err(Error::at(&e.loc, format!("<{}> needs a type=\"...\" attribute naming its plugin", e.name)))
            }
        };
        // A spectrum plugin is a texture in Mitsuba 3.
        let tag = if e.name == "spectrum" { "texture".to_string() } else { e.name.clone() };
        let name = e.attr_value("name").map(|s| s.to_string());
        check_name(e, name.as_deref())?;
        let sp = self.search_paths(&ctx.dir);
        let idx = self.nodes.len();
        self.nodes.push(PNode::new(&tag, &plugin, e.loc.clone(), sp));
        if let Some(id) = e.attr_value("id").map(|s| s.to_string()) {
            self.register_id(&id, idx, &e.loc, &format!("<{}>", e.name))?;
            self.nodes[idx].id = Some(id);
        }
        let within = Within { emitter: e.name == "emitter", spectrum: e.name == "spectrum" };
        for ch in e.children.iter_mut() {
            self.element(ch, idx, ctx, depth + 1, within)?;
        }
        self.add_child(parent, PChild { name, target: Target::Inline(idx), loc: e.loc.clone() })
    }

    fn include(&mut self, e: &mut XElem, parent: usize, ctx: &FileCtx, depth: usize) -> Result<()> {
        check_attrs(e, &["filename"], &["filename"])?;
        let fname = e.attr_value("filename").unwrap_or_default().to_string();
        let p = Path::new(&fname);
        let found = if p.is_absolute() {
            Some(p.to_path_buf()).filter(|c| c.is_file())
        } else {
            let cands: Vec<PathBuf> = std::iter::once(ctx.dir.clone())
                .chain(self.resource_paths.iter().rev().cloned())
                .chain(std::iter::once(self.root_dir.clone()))
                .collect();
            cands.iter().map(|d| d.join(p)).find(|c| c.is_file())
        };
        let path = found.ok_or_else(|| {
            Error::at(
                &e.loc,
                format!(
                    "included file '{}' not found (searched {} and the scene's search paths)",
                    fname,
                    ctx.dir.display()
                ),
            )
        })?;
        let canon = canonical(&path);
        if let Some(i) = self.include_stack.iter().position(|f| *f == canon) {
            let chain: Vec<String> = self.include_stack[i..]
                .iter()
                .chain(std::iter::once(&canon))
                .map(|f| f.display().to_string())
                .collect();
            return Err(Error::at(&e.loc, format!("include cycle: {}", chain.join(" -> "))));
        }
        if self.include_stack.len() > INCLUDE_MAX_DEPTH {
            return Err(Error::at(&e.loc, format!("includes nested deeper than {} levels", INCLUDE_MAX_DEPTH)));
        }
        let text = std::fs::read_to_string(&path).map_err(|err| Error::io(&path, &err).with_loc(&e.loc))?;
        let file = Arc::new(path.clone());
        let from = e.loc.clone();
        let context = |err: Error| Error { msg: format!("{} (in a file included at {})", err.msg, from), ..err };
        let mut root = load_tree(&text, &file).map_err(context)?;
        let inner = FileCtx { dir: parent_dir(&path) };
        self.include_stack.push(canon);
        let result = (|| -> Result<()> {
            self.substitute(&mut root)?;
            if root.name == "scene" {
                check_attrs(&root, &["version"], &[])?;
                if root.attr("version").is_some() {
                    let v = parse_version(&root)?;
                    upgrade_tree(&mut root, v)?;
                }
                for ch in root.children.iter_mut() {
                    self.element(ch, parent, &inner, depth, Within::default())?;
                }
                Ok(())
            } else {
                // A single plugin as the included file's root.
                let v = parse_version(&root)?;
                root.attrs.retain(|a| a.name != "version");
                upgrade_tree(&mut root, v)?;
                self.element(&mut root, parent, &inner, depth, Within::default())
            }
        })();
        self.include_stack.pop();
        result.map_err(context)
    }

    fn property(&mut self, e: &mut XElem, parent: usize, ctx: &FileCtx, within: Within) -> Result<()> {
        let kind = e.name.clone();
        if kind != "transform" && kind != "animation" {
            if let Some(c) = e.children.first() {
                return Err(Error::at(
                    &c.loc,
                    format!("<{}> cannot occur inside the property {}", c.name, describe(e)),
                ));
            }
        }
        if kind == "transform" || kind == "animation" {
            for c in e.children.iter_mut() {
                self.substitute_deep(c)?;
            }
        }
        let loc = e.loc.clone();
        let name_of = |e: &XElem| -> Result<String> {
            let n = e.attr_value("name").unwrap_or_default().to_string();
            check_name(e, Some(&n))?;
            Ok(n)
        };
        match kind.as_str() {
            "integer" | "float" | "boolean" | "string" => {
                check_attrs(e, &["name", "value"], &["name", "value"])?;
                let name = name_of(e)?;
                let a = req(e, "value")?;
                let raw = a.value.clone();
                let value = match kind.as_str() {
                    "integer" => Value::Integer(raw.trim().parse::<i64>().map_err(|_| {
                        Error::at(&a.loc, format!("value '{}' of <integer name='{}'> is not an integer", raw, name))
                    })?),
                    "float" => Value::Float(parse_f64(e, a, &raw)?),
                    "boolean" => match raw.trim().to_ascii_lowercase().as_str() {
                        "true" => Value::Boolean(true),
                        "false" => Value::Boolean(false),
                        _ => {
                            return Err(Error::at(
                                &a.loc,
                                format!("value '{}' of <boolean name='{}'> must be true or false", raw, name),
                            ))
                        }
                    },
                    _ => Value::String(raw),
                };
                self.add_prop(parent, name, value, loc)?;
            }
            "point" | "vector" => {
                check_attrs(e, &["name", "value", "x", "y", "z"], &["name"])?;
                let name = name_of(e)?;
                let v = xyz(e, 0.0, true)?;
                let value = if kind == "point" { Value::Point(v) } else { Value::Vector(v) };
                self.add_prop(parent, name, value, loc)?;
            }
            "rgb" => {
                check_attrs(e, &["name", "value"], &["name", "value"])?;
                let name = name_of(e)?;
                let a = req(e, "value")?;
                let t = tokens(&a.value);
                let c = match t.len() {
                    1 => [parse_f64(e, a, t[0])?; 3],
                    3 => [parse_f64(e, a, t[0])?, parse_f64(e, a, t[1])?, parse_f64(e, a, t[2])?],
                    _ => {
                        return Err(Error::at(
                            &a.loc,
                            format!("value '{}' of <rgb name='{}'> must have 1 or 3 numbers", a.value, name),
                        ))
                    }
                };
                // Inside a spectrum plugin Mitsuba passes the colour as its 'color' parameter.
                let name = if within.spectrum { "color".to_string() } else { name };
                self.add_prop(parent, name, Value::Color(c), loc)?;
            }
            "spectrum" => {
                check_attrs(e, &["name", "value", "filename"], &["name"])?;
                let name = name_of(e)?;
                let value = self.spectrum(e, &name, ctx, within)?;
                self.add_prop(parent, name, value, loc)?;
            }
            "transform" => {
                check_attrs(e, &["name"], &["name"])?;
                let name = name_of(e)?;
                let t = transform_ops(e)?;
                self.add_prop(parent, name, Value::Transform(t), loc)?;
            }
            _ => {
                check_attrs(e, &["name"], &["name"])?;
                let name = name_of(e)?;
                let keys = animation(e)?;
                self.add_prop(parent, name, Value::Animation(keys), loc)?;
            }
        }
        Ok(())
    }

    /// `<spectrum value="0.5">` (uniform: stored as a float, or inside an emitter as the RGB of a
    /// uniform spectral emitter), `value="400:0.1, 500:0.3"` or `filename="x.spd"` (converted to
    /// linear sRGB by Mitsuba's rgb-variant rule, see `spectrum.rs`).
    fn spectrum(&mut self, e: &XElem, name: &str, ctx: &FileCtx, within: Within) -> Result<Value> {
        let (wl, vals) = match (e.attr("value"), e.attr("filename")) {
            (Some(_), Some(_)) | (None, None) => {
                return Err(Error::at(&e.loc, format!("{} needs exactly one of 'value' or 'filename'", describe(e))))
            }
            (Some(a), None) => {
                let t = tokens(&a.value);
                if t.len() == 1 && !t[0].contains(':') {
                    let v = parse_f64(e, a, t[0])?;
                    return Ok(if within.emitter {
                        Value::Color(spectrum::uniform_emitter_rgb(v))
                    } else {
                        Value::Float(v)
                    });
                }
                let (mut wl, mut vals) = (Vec::new(), Vec::new());
                for tok in &t {
                    let pair: Vec<&str> = tok.split(':').collect();
                    if pair.len() != 2 {
                        return Err(Error::at(
                            &a.loc,
                            format!("{}: '{}' is not a wavelength:value pair", describe(e), tok),
                        ));
                    }
                    wl.push(parse_f64(e, a, pair[0])?);
                    vals.push(parse_f64(e, a, pair[1])?);
                }
                spectrum::check_list(&wl, &vals).map_err(|m| Error::at(&a.loc, format!("{}: {}", describe(e), m)))?;
                (wl, vals)
            }
            (None, Some(a)) => {
                let sp = self.search_paths(&ctx.dir);
                let mut probe = Node::new("spectrum", "", e.loc.clone());
                probe.search_paths = sp;
                let path = probe.resolve_path(&a.value, "filename").map_err(|err| Error::at(&a.loc, err.msg))?;
                spectrum::read_spd(&path).map_err(|err| Error::at(&a.loc, err.msg))?
            }
        };
        Ok(Value::Color(spectrum::list_to_rgb(&wl, &vals, name, within.emitter)))
    }

    /// Link refs and build the immutable tree.
    fn finish(self) -> Result<Arc<Node>> {
        let mut built: Vec<Option<Arc<Node>>> = (0..self.nodes.len()).map(|_| None).collect();
        let mut state = vec![0u8; self.nodes.len()]; // 0 new, 1 in progress, 2 done
        let mut slots: Vec<Option<PNode>> = self.nodes.into_iter().map(Some).collect();
        fn build(
            i: usize,
            slots: &mut Vec<Option<PNode>>,
            built: &mut Vec<Option<Arc<Node>>>,
            state: &mut Vec<u8>,
            ids: &HashMap<String, (usize, SourceLoc)>,
            via: &SourceLoc,
        ) -> Result<Arc<Node>> {
            match state[i] {
                2 => return Ok(built[i].clone().expect("built node")),
                1 => return Err(Error::at(via, "reference cycle: this object (indirectly) contains itself")),
                _ => {}
            }
            state[i] = 1;
            let p = slots[i].take().expect("node visited once");
            let mut children = Vec::with_capacity(p.children.len());
            for c in p.children {
                let j = match &c.target {
                    Target::Inline(j) => *j,
                    Target::Ref(id) => match ids.get(id) {
                        Some((j, _)) => *j,
                        None => {
                            let mut known: Vec<&str> = ids.keys().map(|k| k.as_str()).collect();
                            known.sort();
                            return Err(Error::at(
                                &c.loc,
                                format!(
                                    "<ref id='{}'>: no object has this id (ids defined: {})",
                                    id,
                                    if known.is_empty() { "none".to_string() } else { known.join(", ") }
                                ),
                            ));
                        }
                    },
                };
                let node = build(j, slots, built, state, ids, &c.loc)?;
                children.push(Child::new(c.name, node, c.loc));
            }
            let mut n = Node::new(p.tag, p.plugin, p.loc);
            n.id = p.id;
            n.props = p.props;
            n.children = children;
            n.search_paths = p.search_paths;
            let n = Arc::new(n);
            built[i] = Some(n.clone());
            state[i] = 2;
            Ok(n)
        }
        let root_loc = slots[0].as_ref().map(|n| n.loc.clone()).expect("root node");
        let root = build(0, &mut slots, &mut built, &mut state, &self.ids, &root_loc)?;
        Ok(root)
    }
}

/// Names starting with `_` are reserved (Mitsuba).
fn check_name(e: &XElem, name: Option<&str>) -> Result<()> {
    match name {
        Some(n) if n.starts_with('_') => Err(Error::at(
            &e.loc,
            format!("invalid parameter name '{}' in <{}>: leading underscores are reserved", n, e.name),
        )),
        Some("") => Err(Error::at(&e.loc, format!("<{}> has an empty name", e.name))),
        _ => Ok(()),
    }
}

/// Compose the operations of a `<transform>`: each one is applied after the previous ones.
fn transform_ops(e: &XElem) -> Result<Transform> {
    let mut acc = Transform::IDENTITY;
    for op in &e.children {
        let t = match op.name.as_str() {
            "translate" => {
                check_attrs(op, &["x", "y", "z", "value"], &[])?;
                Transform::translate(xyz(op, 0.0, false)?)
            }
            "scale" => {
                check_attrs(op, &["x", "y", "z", "value"], &[])?;
                let s = xyz(op, 1.0, false)?;
                Transform::scale(s)
                    .ok_or_else(|| Error::at(&op.loc, format!("<scale> by {:?} is singular (a zero factor)", s)))?
            }
            "rotate" => {
                check_attrs(op, &["x", "y", "z", "value", "angle"], &["angle"])?;
                let axis = xyz(op, 0.0, false)?;
                let angle = float_attr(op, "angle")?;
                Transform::rotate(axis, angle)
                    .ok_or_else(|| Error::at(&op.loc, format!("<rotate> axis {:?} has zero length", axis)))?
            }
            "lookat" => {
                check_attrs(op, &["origin", "target", "up"], &["origin", "target"])?;
                let origin = vec3_attr(op, req(op, "origin")?)?;
                let target = vec3_attr(op, req(op, "target")?)?;
                let mut up = match op.attr("up") {
                    Some(a) => vec3_attr(op, a)?,
                    None => [0.0; 3],
                };
                let d = [target[0] - origin[0], target[1] - origin[1], target[2] - origin[2]];
                let dl = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if up == [0.0; 3] && dl > 0.0 {
                    up = any_orthogonal([d[0] / dl, d[1] / dl, d[2] / dl]);
                }
                Transform::look_at(origin, target, up).ok_or_else(|| {
                    Error::at(
                        &op.loc,
                        "invalid <lookat>: origin equals target, or up is parallel to the view direction",
                    )
                })?
            }
            "matrix" => {
                check_attrs(op, &["value"], &["value"])?;
                let a = req(op, "value")?;
                let t = tokens(&a.value);
                let mut m: Mat4 = IDENTITY4;
                match t.len() {
                    16 => {
                        for i in 0..16 {
                            m[i / 4][i % 4] = parse_f64(op, a, t[i])?;
                        }
                    }
                    9 => {
                        for i in 0..9 {
                            m[i / 3][i % 3] = parse_f64(op, a, t[i])?;
                        }
                    }
                    n => return Err(Error::at(&a.loc, format!("<matrix> needs 16 (or 9) numbers, found {}", n))),
                }
                Transform::from_matrix(m).ok_or_else(|| Error::at(&op.loc, "<matrix> is singular (not invertible)"))?
            }
            other => {
                return Err(Error::at(
                    &op.loc,
                    format!(
                        "<{}> cannot occur inside <transform>; expected translate, rotate, scale, lookat or matrix",
                        other
                    ),
                ))
            }
        };
        acc = t.compose(&acc);
    }
    Ok(acc)
}

/// `<animation>` keyframes: `<transform time="t">` children, at least two, strictly increasing.
fn animation(e: &XElem) -> Result<Vec<(f64, Transform)>> {
    let mut keys: Vec<(f64, Transform)> = Vec::new();
    for k in &e.children {
        if k.name != "transform" {
            return Err(Error::at(
                &k.loc,
                format!("<{}> cannot occur inside <animation>; expected <transform time=\"...\">", k.name),
            ));
        }
        check_attrs(k, &["time"], &["time"])?;
        let time = float_attr(k, "time")?;
        if let Some((prev, _)) = keys.last() {
            if !(time > *prev) {
                return Err(Error::at(
                    &k.loc,
                    format!("animation keyframe times must increase: {} after {}", time, prev),
                ));
            }
        }
        keys.push((time, transform_ops(k)?));
    }
    if keys.len() < 2 {
        return Err(Error::at(
            &e.loc,
            format!("{} needs at least two <transform time=...> keyframes, found {}", describe(e), keys.len()),
        ));
    }
    Ok(keys)
}

/// A readable outline of a parsed tree (one line per node and property), for debugging and
/// `covtrace --dump`-style tools. Nodes reached again through a reference are shown once.
pub fn dump_tree(root: &Node) -> String {
    fn fmt_value(v: &Value) -> String {
        match v {
            Value::Integer(i) => i.to_string(),
            Value::Float(f) => f.to_string(),
            Value::Boolean(b) => b.to_string(),
            Value::String(s) => format!("{:?}", s),
            Value::Point(p) | Value::Vector(p) | Value::Color(p) => format!("{:?}", p),
            Value::Transform(t) => format!("{:?}", t.m),
            Value::Animation(k) => format!("{} keys at {:?}", k.len(), k.iter().map(|(t, _)| *t).collect::<Vec<_>>()),
        }
    }
    fn walk(n: &Node, name: Option<&str>, depth: usize, seen: &mut Vec<*const Node>, out: &mut String) {
        let pad = "  ".repeat(depth);
        let label = name.map(|s| format!(" name={}", s)).unwrap_or_default();
        let id = n.id.as_ref().map(|s| format!(" id={}", s)).unwrap_or_default();
        if seen.contains(&(n as *const Node)) {
            out.push_str(&format!("{}{} '{}'{}{} (shared, shown above)\n", pad, n.tag, n.plugin, id, label));
            return;
        }
        seen.push(n as *const Node);
        out.push_str(&format!("{}{} '{}'{}{}  [{}]\n", pad, n.tag, n.plugin, id, label, n.loc));
        for p in &n.props {
            out.push_str(&format!("{}  {} {} = {}\n", pad, p.value.type_name(), p.name, fmt_value(&p.value)));
        }
        for c in &n.children {
            walk(&c.node, c.name.as_deref(), depth + 1, seen, out);
        }
    }
    let mut out = String::new();
    walk(root, None, 0, &mut Vec::new(), &mut out);
    out
}
