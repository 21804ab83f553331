//! `mitchell`: the Mitchell-Netravali cubic (B, C family), negative lobes included. Its
//! canonical support [-2, 2] is scaled to [-radius, radius] (Mitsuba fixes radius = 2).
//!
//! XML parameters: `B` (float, 1/3), `C` (float, 1/3), `radius` (float, 2).
use super::{radius_param, RFilter};
use crate::error::Result;
use crate::scene::props::Node;

pub fn from_node(node: &Node) -> Result<RFilter> {
    let b = node.float("B", 1.0 / 3.0)? as f32;
    let c = node.float("C", 1.0 / 3.0)? as f32;
    let radius = radius_param(node, "radius", 2.0)?;
    node.check_all_used(&["B", "C", "radius"])?;
    Ok(RFilter::Mitchell { b, c, radius })
}

#[inline]
pub fn eval(x: f32, b: f32, c: f32, radius: f32) -> f32 {
    let x = (2.0 * x / radius).abs();
    let (x2, x3) = (x * x, x * x * x);
    let v = if x < 1.0 {
        (12.0 - 9.0 * b - 6.0 * c) * x3 + (-18.0 + 12.0 * b + 6.0 * c) * x2 + (6.0 - 2.0 * b)
    } else if x < 2.0 {
        (-b - 6.0 * c) * x3 + (6.0 * b + 30.0 * c) * x2 + (-12.0 * b - 48.0 * c) * x + (8.0 * b + 24.0 * c)
    } else {
        0.0
    };
    v * (1.0 / 6.0)
}
