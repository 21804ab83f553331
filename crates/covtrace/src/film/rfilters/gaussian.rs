//! `gaussian`: windowed Gaussian exp(-x^2 / (2 stddev^2)), shifted down by its value at the
//! radius (4 standard deviations) so it reaches zero there. Mitsuba's default filter.
//!
//! XML parameters: `stddev` (float, 0.5).
use super::RFilter;
use crate::error::{Error, Result};
use crate::scene::props::Node;

pub fn new(stddev: f32) -> RFilter {
    RFilter::Gaussian { stddev, radius: 4.0 * stddev }
}

pub fn from_node(node: &Node) -> Result<RFilter> {
    let stddev = node.float("stddev", 0.5)?;
    if !(stddev > 0.0 && stddev <= 4.0) {
        let loc = node.get("stddev").map(|p| p.loc.clone()).unwrap_or_else(|| node.loc.clone());
        return Err(Error::at(&loc, format!("{}: 'stddev' must be in (0, 4] pixels, got {}", node.describe(), stddev)));
    }
    node.check_all_used(&["stddev"])?;
    Ok(new(stddev as f32))
}

#[inline]
pub fn eval(x: f32, stddev: f32, radius: f32) -> f32 {
    let (alpha, offset) = constants(stddev, radius);
    eval_with(x, alpha, offset)
}

/// The exponent factor and the value at the radius that `eval` subtracts: per-filter constants,
/// computed once by callers that evaluate many taps.
#[inline]
pub fn constants(stddev: f32, radius: f32) -> (f32, f32) {
    let alpha = -0.5 / (stddev * stddev);
    (alpha, (alpha * radius * radius).exp())
}

/// `eval` given its `constants` (bit-identical).
#[inline]
pub fn eval_with(x: f32, alpha: f32, offset: f32) -> f32 {
    ((alpha * x * x).exp() - offset).max(0.0)
}
