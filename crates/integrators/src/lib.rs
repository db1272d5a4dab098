//! L3′: the integrators of the image sweep, behind `sweep-core`'s
//! [`Integrator`] interface (prepare once per job, run a task, describe its
//! statistics). Synchronous and deterministic: a task's result is a pure
//! function of (world, prepared state, task key).
//!
//! * [`pt`]: unidirectional path tracing (also PMC-ER's seed sampler);
//! * [`pmcer`]: PMC-ER-E frame by frame and over the image sweep, with its
//!   own prepared state (the path-traced preprocess and its wire form);
//! * [`perturb`]: the path-space Markov-chain perturbations, one per file;
//! * [`pss`]: the primary-sample-space kernels (`pmcer.kernels = pss`).
//!
//! Integrators never import each other except `pmcer` using `pt` (seed
//! paths) and `perturb`.
#![warn(missing_docs)]

pub mod perturb;
pub mod pmcer;
pub mod pss;
pub mod pt;

use std::sync::Arc;

use sweep_core::{Integrator, IntegratorKind, RenderSettings, TaskKey, TaskResult, World};

/// The integrator the settings name, fresh for one job (its prepared state,
/// if any, is computed or installed on it).
pub fn for_settings(settings: &RenderSettings) -> Arc<dyn Integrator> {
    match settings.integrator {
        IntegratorKind::Pt => Arc::new(pt::PathTracer),
        IntegratorKind::Pmcer | IntegratorKind::PmcerTime => Arc::new(pmcer::Pmcer::new(settings.integrator)),
    }
}

/// One task with a fresh integrator for `world`'s settings (preparing it
/// first if it needs that): for tests and tools that run a single task.
pub fn run_task(world: &World, key: TaskKey) -> TaskResult {
    for_settings(&world.settings).run_task(world, key)
}
