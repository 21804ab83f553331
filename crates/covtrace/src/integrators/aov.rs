//! `aov`: arbitrary output variables at the first hit, as Mitsuba's `aov`. Parameters:
//! `aovs` ("name:type,..." with types albedo, depth, position, uv, geo_normal, sh_normal,
//! dp_du, dp_dv, prim_index, shape_index) and an optional nested integrator whose radiance
//! fills R, G, B.
use super::{RayStats, SamplingIntegrator};
use crate::error::{Error, Result};
use crate::math::Color;
use crate::samplers::Sampler;
use crate::scene::props::Node;
use crate::scene::Scene;
use crate::sensors::SensorRay;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AovKind {
    Albedo,
    Depth,
    Position,
    Uv,
    GeoNormal,
    ShNormal,
    DpDu,
    DpDv,
    PrimIndex,
    ShapeIndex,
}

impl AovKind {
    fn parse(s: &str) -> Option<AovKind> {
        Some(match s {
            "albedo" => AovKind::Albedo,
            "depth" => AovKind::Depth,
            "position" => AovKind::Position,
            "uv" => AovKind::Uv,
            "geo_normal" => AovKind::GeoNormal,
            "sh_normal" => AovKind::ShNormal,
            "dp_du" => AovKind::DpDu,
            "dp_dv" => AovKind::DpDv,
            "prim_index" => AovKind::PrimIndex,
            "shape_index" => AovKind::ShapeIndex,
            _ => return None,
        })
    }
    fn suffixes(self) -> &'static [&'static str] {
        match self {
            AovKind::Depth | AovKind::PrimIndex | AovKind::ShapeIndex => &[""],
            AovKind::Uv => &["U", "V"],
            AovKind::Albedo => &["R", "G", "B"],
            _ => &["X", "Y", "Z"],
        }
    }
}

#[derive(Debug)]
pub struct Aov {
    pub aovs: Vec<(String, AovKind)>,
    pub inner: Option<Box<dyn SamplingIntegrator>>,
}

const KINDS: &str = "albedo, depth, position, uv, geo_normal, sh_normal, dp_du, dp_dv, prim_index, shape_index";

/// Parse the `aovs` string "name:type,name:type".
pub fn parse_aovs(node: &Node) -> Result<Vec<(String, AovKind)>> {
    let spec = node.string_req("aovs")?;
    let mut out = Vec::new();
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let Some((name, kind)) = item.split_once(':') else {
            return Err(Error::at(&node.loc, format!("aov: entry '{}' is not name:type", item)));
        };
        let kind = AovKind::parse(kind.trim())
            .ok_or_else(|| Error::at(&node.loc, format!("aov: unknown type '{}' in '{}'; expected one of {}", kind, item, KINDS)))?;
        out.push((name.trim().to_string(), kind));
    }
    if out.is_empty() {
        return Err(Error::at(&node.loc, "aov: 'aovs' lists no outputs"));
    }
    Ok(out)
}

impl SamplingIntegrator for Aov {
    fn aov_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        for (name, kind) in &self.aovs {
            for s in kind.suffixes() {
                names.push(if s.is_empty() { name.clone() } else { format!("{}.{}", name, s) });
            }
        }
        if let Some(inner) = &self.inner {
            names.extend(inner.aov_names());
        }
        names
    }
    fn li(&self, scene: &Scene, sray: &SensorRay, sampler: &mut Sampler, stats: &mut RayStats, aovs: &mut [f32]) -> Color {
        let n_own: usize = self.aovs.iter().map(|(_, k)| k.suffixes().len()).sum();
        let (own, rest) = aovs.split_at_mut(n_own);
        own.fill(0.0);
        if let Some(si) = scene.intersect(&sray.ray, sray.t_min, stats) {
            let mut i = 0;
            for (_, kind) in &self.aovs {
                let vals: [f32; 3] = match kind {
                    AovKind::Albedo => scene.bsdf(&si).map(|b| b.albedo(&si).to_array()).unwrap_or([0.0; 3]),
                    AovKind::Depth => [si.t, 0.0, 0.0],
                    AovKind::Position => si.p.to_array(),
                    AovKind::Uv => [si.uv.x, si.uv.y, 0.0],
                    AovKind::GeoNormal => si.ng.to_array(),
                    AovKind::ShNormal => si.sh_frame.n.to_array(),
                    AovKind::DpDu => si.dp_du.to_array(),
                    AovKind::DpDv => si.dp_dv.to_array(),
                    AovKind::PrimIndex => [si.prim as f32, 0.0, 0.0],
                    AovKind::ShapeIndex => [si.shape as f32, 0.0, 0.0],
                };
                let n = kind.suffixes().len();
                own[i..i + n].copy_from_slice(&vals[..n]);
                i += n;
            }
        }
        match &self.inner {
            Some(inner) => inner.li(scene, sray, sampler, stats, rest),
            None => Color::BLACK,
        }
    }
}
