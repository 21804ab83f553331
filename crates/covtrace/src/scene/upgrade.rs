//! In-memory upgrade of old scene files (version < 2.0.0, i.e. Mitsuba 0.x) to the current
//! vocabulary, doing what Mitsuba 3's XML reader does for them:
//! - every `name` attribute except on `<default>` goes from camelCase to snake_case
//!   (`toWorld` → `to_world`, `intIOR` → `int_ior`, `maxDepth` → `max_depth`);
//! - `<lookAt>` → `<lookat>`;
//! - ids starting with `_` (reserved now) become `ID<old>__UPGR`, on definitions and refs alike;
//! - `diffuse_reflectance` of a `diffuse` BSDF → `reflectance`;
//! - `uoffset`/`voffset`/`uscale`/`vscale` floats → a `<transform name="to_uv">` holding a
//!   translate then a scale.
use super::xml::{XAttr, XElem};
use crate::error::{Error, Result, SourceLoc};

/// A scene format version `major.minor.patch`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Version(pub u32, pub u32, pub u32);

impl Version {
    pub fn parse(s: &str) -> Option<Version> {
        let parts: Vec<&str> = s.split(|c: char| c == '.' || c == ' ').filter(|p| !p.is_empty()).collect();
        if parts.len() != 3 {
            return None;
        }
        let n = |p: &str| p.parse::<u32>().ok();
        Some(Version(n(parts[0])?, n(parts[1])?, n(parts[2])?))
    }
}

/// camelCase → snake_case with Mitsuba 3's exact rule: at each lowercase letter followed by an
/// uppercase one, insert `_` and lowercase the whole uppercase run; the character right after
/// a run is not examined as the start of a new pair.
pub fn camel_to_snake(name: &str) -> String {
    let mut c: Vec<u8> = name.as_bytes().to_vec();
    if c.is_empty() || !name.is_ascii() {
        return name.to_string();
    }
    let mut i = 0;
    while i + 1 < c.len() {
        if c[i].is_ascii_lowercase() && c[i + 1].is_ascii_uppercase() {
            c.insert(i + 1, b'_');
            i += 2;
            while i < c.len() && c[i].is_ascii_uppercase() {
                c[i] = c[i].to_ascii_lowercase();
                i += 1;
            }
        }
        i += 1;
    }
    String::from_utf8(c).unwrap_or_else(|_| name.to_string())
}

/// Apply the upgrade for a file declared as `version` to the tree rooted at `root`.
pub(crate) fn upgrade_tree(root: &mut XElem, version: Version) -> Result<()> {
    if version >= Version(2, 0, 0) {
        return Ok(());
    }
    rename_all(root);
    move_uv_params(root, None)
}

fn rename_all(e: &mut XElem) {
    if e.name != "default" {
        if let Some(a) = e.attrs.iter_mut().find(|a| a.name == "name") {
            a.value = camel_to_snake(&a.value);
        }
    }
    if e.name == "lookAt" {
        e.name = "lookat".into();
    }
    if let Some(a) = e.attrs.iter_mut().find(|a| a.name == "id") {
        if a.value.starts_with('_') {
            a.value = format!("ID{}__UPGR", a.value);
        }
    }
    let diffuse = e.name == "bsdf" && e.attr_value("type") == Some("diffuse");
    for ch in e.children.iter_mut() {
        rename_all(ch);
        if diffuse {
            if let Some(a) = ch.attrs.iter_mut().find(|a| a.name == "name" && a.value == "diffuse_reflectance") {
                a.value = "reflectance".into();
            }
        }
    }
}

fn move_uv_params(e: &mut XElem, _parent: Option<&str>) -> Result<()> {
    for ch in e.children.iter_mut() {
        move_uv_params(ch, Some(&e.name))?;
    }
    const NAMES: [&str; 4] = ["uoffset", "voffset", "uscale", "vscale"];
    let is_uv = |c: &XElem| c.name == "float" && c.attr_value("name").map(|n| NAMES.contains(&n)).unwrap_or(false);
    if !e.children.iter().any(is_uv) {
        return Ok(());
    }
    let (mut offset, mut scale) = ([0.0f64; 2], [1.0f64; 2]);
    let mut loc: Option<SourceLoc> = None;
    let mut kept = Vec::with_capacity(e.children.len());
    for c in std::mem::take(&mut e.children) {
        if !is_uv(&c) {
            kept.push(c);
            continue;
        }
        let name = c.attr_value("name").unwrap_or_default().to_string();
        let raw = c.attr_value("value").unwrap_or_default();
        let v: f64 = raw
            .trim()
            .parse()
            .map_err(|_| Error::at(&c.loc, format!("value '{}' of <float name='{}'> is not a number", raw, name)))?;
        match name.as_str() {
            "uoffset" => offset[0] = v,
            "voffset" => offset[1] = v,
            "uscale" => scale[0] = v,
            _ => scale[1] = v,
        }
        loc.get_or_insert(c.loc.clone());
    }
    e.children = kept;
    let loc = loc.unwrap_or_else(|| e.loc.clone());
    let attr = |n: &str, v: f64| XAttr { name: n.into(), value: format!("{}", v), loc: loc.clone() };
    let mut trafo = XElem::new("transform", loc.clone());
    trafo.attrs.push(XAttr { name: "name".into(), value: "to_uv".into(), loc: loc.clone() });
    if offset != [0.0; 2] {
        let mut t = XElem::new("translate", loc.clone());
        t.attrs = vec![attr("x", offset[0]), attr("y", offset[1])];
        trafo.children.push(t);
    }
    if scale != [1.0; 2] {
        let mut s = XElem::new("scale", loc.clone());
        s.attrs = vec![attr("x", scale[0]), attr("y", scale[1])];
        trafo.children.push(s);
    }
    e.children.push(trafo);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camel_case_rule() {
        assert_eq!(camel_to_snake("toWorld"), "to_world");
        assert_eq!(camel_to_snake("intIOR"), "int_ior");
        assert_eq!(camel_to_snake("maxDepth"), "max_depth");
        assert_eq!(camel_to_snake("diffuseReflectance"), "diffuse_reflectance");
        assert_eq!(camel_to_snake("fovAxis"), "fov_axis");
        assert_eq!(camel_to_snake("already_snake"), "already_snake");
        assert_eq!(camel_to_snake("UPPER"), "UPPER");
        assert_eq!(camel_to_snake("x"), "x");
        assert_eq!(camel_to_snake(""), "");
        // The character right after an uppercase run is skipped as a pair start (Mitsuba's loop).
        assert_eq!(camel_to_snake("aBcD"), "a_bcD");
        assert_eq!(camel_to_snake("specularReflectanceTexture"), "specular_reflectance_texture");
    }

    #[test]
    fn version_parsing() {
        assert_eq!(Version::parse("0.5.0"), Some(Version(0, 5, 0)));
        assert_eq!(Version::parse("3.0.0"), Some(Version(3, 0, 0)));
        assert_eq!(Version::parse("3.0"), None);
        assert_eq!(Version::parse("a.b.c"), None);
        assert!(Version(0, 6, 0) < Version(2, 0, 0));
    }
}
