//! L0 of sweep: the vocabulary every other crate speaks.
//!
//! Nothing here knows about scenes, files or integrators. Geometry is `f32`
//! (glam's SIMD `Vec3A`); accumulation happens in `f64` at the film layer.

pub mod anim;
pub mod color;
pub mod float;
pub mod frame;
pub mod ray;

pub use anim::{AnimatedTransform, Interpolation, NodeMotion, Track, Trs};
pub use color::Rgb;
pub use frame::Frame;
pub use glam::{Affine3A, Mat3A, Quat, Vec2, Vec3, Vec3A};
pub use ray::Ray;
