//! covtrace: a physically based renderer built around frequency analysis of light transport
//! (L. Belcour, *Frequency Analysis of Light Transport*, 2012).
pub mod error;
pub mod geometry;
pub mod math;
pub mod scene;
pub mod shapes;

pub use error::{Error, Result};
