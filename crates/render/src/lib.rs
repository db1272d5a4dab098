//! L3: the world a path lives in, and the integrators that estimate the
//! image sweep. Synchronous and deterministic: a task's result is a pure
//! function of (world, settings, task key).

pub mod camera;
pub mod path;
pub mod perturb;
pub mod pmcer;
pub mod pt;
pub mod settings;
pub mod task;
pub mod world;

pub use camera::CameraModel;
pub use settings::{AlphaMode, Integrator, PmcerSettings, RenderSettings};
pub use task::{TaskKey, TaskResult, TaskStats};
pub use world::World;

/// Run one task with the integrator the settings name. The one entry point
/// every scheduler (embedded or distributed) calls.
pub fn run_task(world: &World, key: TaskKey) -> TaskResult {
    match world.settings.integrator {
        Integrator::Pt => pt::run_task(world, key),
        Integrator::Pmcer | Integrator::PmcerTime => pmcer::run_task(world, key),
    }
}
