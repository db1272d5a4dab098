//! L3: the world a path lives in, and the integrators that estimate the
//! image sweep. Synchronous and deterministic: a task's result is a pure
//! function of (world, settings, task key).

pub mod camera;
pub mod pt;
pub mod settings;
pub mod task;
pub mod world;

pub use camera::CameraModel;
pub use settings::{Integrator, RenderSettings};
pub use task::{TaskKey, TaskResult, TaskStats};
pub use world::World;
