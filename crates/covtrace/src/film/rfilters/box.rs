//! `box`: constant weight over [-radius, radius]. With the default radius of half a pixel each
//! sample lands in exactly one pixel (the one containing it).
//!
//! XML parameters: `radius` (float, 0.5).
use super::{radius_param, RFilter};
use crate::error::Result;
use crate::scene::props::Node;

pub fn from_node(node: &Node) -> Result<RFilter> {
    let radius = radius_param(node, "radius", 0.5)?;
    node.check_all_used(&["radius"])?;
    Ok(RFilter::Box { radius })
}

#[inline]
pub fn eval(x: f32, radius: f32) -> f32 {
    if x.abs() <= radius {
        1.0
    } else {
        0.0
    }
}
