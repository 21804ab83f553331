//! covtrace: a physically based renderer built around frequency analysis of light transport
//! (L. Belcour, *Frequency Analysis of Light Transport*, 2012).
//!
//! Data flows scene file → `scene` (property tree, then plugins) → `geometry` (BVH) →
//! `integrators` (radiance per camera sample, via `sensors` and `samplers`) → `film`.
pub mod bsdfs;
pub mod emitters;
pub mod error;
pub mod film;
pub mod geometry;
pub mod frequency;
pub mod integrators;
pub mod math;
pub mod render;
pub mod samplers;
pub mod scene;
pub mod sensors;
pub mod shapes;
pub mod testing;
pub mod textures;

pub use error::{Error, Result};
