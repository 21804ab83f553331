//! `covariance_adaptive` (thesis §5.1): image-space adaptive sampling and anisotropic reconstruction
//! driven by the covariance buffer. `allocation`: per-pixel sample counts from the predicted density
//! (eq. 5.6); `gather`: reconstruction with each pixel's Gaussian filter (eqs. 5.7–5.8).
pub mod allocation;
pub mod gather;
pub mod sampling;
