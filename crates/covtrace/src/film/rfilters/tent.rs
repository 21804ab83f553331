//! `tent`: triangle filter 1 - |x| / radius.
//!
//! XML parameters: `radius` (float, 1).
use super::{radius_param, RFilter};
use crate::error::Result;
use crate::scene::props::Node;

pub fn from_node(node: &Node) -> Result<RFilter> {
    let radius = radius_param(node, "radius", 1.0)?;
    node.check_all_used(&["radius"])?;
    Ok(RFilter::Tent { radius })
}

#[inline]
pub fn eval(x: f32, radius: f32) -> f32 {
    (1.0 - x.abs() / radius).max(0.0)
}
