//! Frequency analysis of light transport (Belcour 2012, chapters 3–5.1): the covariance of the local
//! light-field spectrum, its operators and image-space use. The algebra (`covariance`, `linalg`,
//! `operators`, `image_space`) is independent of the renderer (std only); `grid` (occlusion) connects it
//! to scenes.
//! Conventions (frames, units, matrix sides, 0 and ∞): `docs/frequency-conventions.md`.
pub mod buffer;
pub mod covariance;
pub mod grid;
pub mod image_space;
pub mod linalg;
pub mod operators;
pub mod pictures;
pub mod tracing;

#[cfg(test)]
mod validation;

pub use covariance::{Covariance, CovarianceAccumulator, Ellipse, LocalFrame, MAX_VARIANCE, T, U, V, X, Y};
