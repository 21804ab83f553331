//! covtrace: a physically based renderer built around frequency analysis of light transport
//! (L. Belcour, *Frequency Analysis of Light Transport*, 2012).
pub mod error;
pub mod frequency;
pub mod math;
pub mod scene;

pub use error::{Error, Result};
