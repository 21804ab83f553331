//! Math: vectors, frames, rays, bounds, transforms, colors and sample warps.
pub mod bbox;
pub mod color;
pub mod distribution;
pub mod frame;
pub mod ray;
pub mod transform;
pub mod vector;
pub mod warp;

pub use bbox::Bbox3;
pub use color::{rgb, Color};
pub use frame::Frame;
pub use ray::{offset_ray_origin, Ray};
pub use transform::{AnimatedTransform, Transform};
pub use vector::{vec2, vec3, Vec2, Vec3};
