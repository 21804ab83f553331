//! Occlusion estimation for covariance tracing (thesis §4.3): what a path segment's occluders look like,
//! as the non-planar wedge occluder of 3.30 (`Covariance::occlude_wedge`) needs it.
pub mod dda;

use crate::frequency::covariance::Vec3d;

/// The occluders near one segment (the "occlusion window" of §4.3.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OcclusionWindow {
    /// Distances along the segment, from its origin, of the nearest and farthest occluders.
    pub t_min: f64,
    pub t_max: f64,
    /// Distance from the ray to the nearest occluder (scene units): the window half-width `d` of 3.30.
    pub distance: f64,
    /// Unit vector orthogonal to the segment, in world space, pointing from the occluders toward the
    /// ray (the edge normal `e` of 3.30 before it is expressed in the local frame).
    pub edge_normal: Vec3d,
}

/// Answers occlusion queries for segments `origin + s·dir`, `0 < s < length` (`dir` unit) at scene time
/// `time`. Surfaces at the segment's two ends (the surfaces the path bounces on) are not occluders.
pub trait OcclusionField: Send + Sync + std::fmt::Debug {
    fn occlusion(&self, origin: Vec3d, dir: Vec3d, length: f64, time: f64) -> Option<OcclusionWindow>;
}

/// No occlusion information: every segment is unoccluded (covariance tracing without a grid).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoOcclusion;

impl OcclusionField for NoOcclusion {
    fn occlusion(&self, _: Vec3d, _: Vec3d, _: f64, _: f64) -> Option<OcclusionWindow> {
        None
    }
}
