//! Named indices of refraction, as Mitsuba 3 accepts them: dielectric `int_ior`/`ext_ior`
//! presets (Hecht's table, ~589 nm) and conductor `material` presets (complex eta + i·k).
use crate::error::{Error, Result};
use crate::math::{rgb, Color};
use crate::scene::props::{Node, Value};

/// Dielectric presets (Mitsuba's `ior_data`), matched case-insensitively.
pub const DIELECTRIC_IORS: &[(&str, f32)] = &[
    ("vacuum", 1.0),
    ("helium", 1.000036),
    ("hydrogen", 1.000132),
    ("air", 1.000277),
    ("carbon dioxide", 1.00045),
    ("water", 1.3330),
    ("acetone", 1.36),
    ("ethanol", 1.361),
    ("carbon tetrachloride", 1.461),
    ("glycerol", 1.4729),
    ("benzene", 1.501),
    ("silicone oil", 1.52045),
    ("bromine", 1.661),
    ("water ice", 1.31),
    ("fused quartz", 1.458),
    ("pyrex", 1.470),
    ("acrylic glass", 1.49),
    ("polypropylene", 1.49),
    ("bk7", 1.5046),
    ("sodium chloride", 1.544),
    ("amber", 1.55),
    ("pet", 1.5750),
    ("diamond", 2.419),
];

pub fn lookup_ior(name: &str) -> Option<f32> {
    let lower = name.to_lowercase();
    DIELECTRIC_IORS.iter().find(|(n, _)| *n == lower).map(|&(_, v)| v)
}

/// An IOR parameter given as a float or a preset name (`default` is a preset name).
pub fn ior_param(node: &Node, name: &str, default: &str) -> Result<f32> {
    let names = || DIELECTRIC_IORS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ");
    let v = match node.get(name) {
        None => lookup_ior(default).ok_or_else(|| Error::new(format!("unknown default IOR '{}'", default)))?,
        Some(p) => match &p.value {
            Value::Float(v) => *v as f32,
            Value::Integer(v) => *v as f32,
            Value::String(s) => lookup_ior(s).ok_or_else(|| {
                Error::at(
                    &p.loc,
                    format!("{}: no IOR value is known for '{}' ({}); valid choices: {}", node.describe(), s, name, names()),
                )
            })?,
            other => {
                return Err(Error::at(
                    &p.loc,
                    format!("{}: '{}' has type {}, expected a float or a material name", node.describe(), name, other.type_name()),
                ))
            }
        },
    };
    if !(v > 0.0) || !v.is_finite() {
        let loc = node.get(name).map(|p| p.loc.clone()).unwrap_or_else(|| node.loc.clone());
        return Err(Error::at(&loc, format!("{}: '{}' must be a positive index of refraction, got {}", node.describe(), name, v)));
    }
    Ok(v)
}

/// Conductor presets: (name, eta, k) in linear sRGB.
///
/// Derived from Mitsuba's measured spectra `data/ior/<name>.eta.spd` / `.k.spd` (luxpop.com
/// data, as shipped with Mitsuba 0.6 and Mitsuba 3) exactly as Mitsuba 3's rgb variants reduce
/// them: `crate::scene::spectrum::list_to_rgb(wavelengths, values, "eta" | "k", false)` (CIE
/// 1931 integration with Mitsuba's luminance normalisation, unbounded: only negatives clamped).
/// The numbers were printed by running that function on the files; they are not refitted.
pub const CONDUCTOR_PRESETS: &[(&str, [f32; 3], [f32; 3])] = &[
    ("Cu", [0.20100547, 0.9237495, 1.1022154], [3.9132621, 2.4530451, 2.1420898]),
    ("Au", [0.14303598, 0.37530708, 1.4420453], [3.982997, 2.3855565, 1.6033592]),
    ("Ag", [0.1552762, 0.116727956, 0.13838764], [4.8283544, 3.1222224, 2.1469011]),
    ("Al", [1.6575009, 0.8804047, 0.52124447], [9.223811, 6.269502, 4.837004]),
    ("Cr", [4.3696675, 2.9165053, 1.6549046], [5.206547, 4.231306, 3.7546988]),
    // amorphous carbon
    ("a-C", [2.9440458, 2.2271364, 1.9681617], [0.8874649, 0.7992985, 0.81529]),
];

/// A conductor preset by Mitsuba's (case-sensitive) material name; "none" is the ideal mirror
/// (eta 0, k 1).
pub fn conductor_preset(name: &str) -> Option<(Color, Color)> {
    if name == "none" {
        return Some((Color::splat(0.0), Color::splat(1.0)));
    }
    let c = |a: [f32; 3]| rgb(a[0], a[1], a[2]);
    CONDUCTOR_PRESETS.iter().find(|(n, _, _)| *n == name).map(|&(_, e, k)| (c(e), c(k)))
}

pub fn conductor_preset_names() -> String {
    let mut v: Vec<&str> = CONDUCTOR_PRESETS.iter().map(|(n, _, _)| *n).collect();
    v.push("none");
    v.join(", ")
}
