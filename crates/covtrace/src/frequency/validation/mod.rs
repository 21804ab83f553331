//! Test support: numerically measured spectra (see validation/spectrum.rs) and the measured checks of
//! every operator (validation/measured.rs).
pub mod spectrum;
mod measured;
