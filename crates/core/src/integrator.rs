//! The integrator interface: the only thing the worker, the coordinator and
//! the embedded render loop know of an integrator.
//!
//! An integrator is created per job from the settings (`sweep-integrators`'
//! `for_settings`). It may need job-wide state computed once before any task
//! (PMC-ER's path-traced preprocess); that state is a pure function of (scene,
//! settings, seed), has a wire form, and is computed by the coordinator and
//! served to workers by digest, so every worker renders with the same bytes.
//! Tasks are synchronous and deterministic: a result is a pure function of
//! (world, prepared state, key).

use crate::settings::RenderSettings;
use crate::task::{Counters, TaskKey, TaskResult};

/// A prepared state in brief.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PreparedSummary {
    /// Seconds the preparation took.
    pub seconds: f64,
    /// One line in the integrator's terms (e.g. "E~ = 0.1234").
    pub detail: String,
}
use crate::world::World;

/// Why a prepared state could not be installed (a wire form from another
/// job, another version or a corrupt transfer).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PrepareError {
    /// The bytes do not decode as this integrator's prepared state.
    #[error("undecodable prepared state: {0}")]
    Undecodable(String),
    /// The bytes decode but belong to other settings or another scene.
    #[error("prepared state does not match this job: {0}")]
    Mismatch(String),
}

/// One integrator of the image sweep, behind the interface every scheduler uses.
pub trait Integrator: Send + Sync {
    /// The name the command line and `render.json` use (`pt`, `pmcer`, `pmcer-time`).
    fn name(&self) -> &'static str;

    /// What one task traces per pixel, in the integrator's own terms, for
    /// the job's log line (e.g. "16 spp").
    fn work_per_pixel(&self, settings: &RenderSettings) -> String;

    /// Whether this integrator computes job-wide state before its first task.
    fn needs_preparation(&self) -> bool {
        false
    }

    /// Compute the job-wide state (if any) and keep it; return its wire form.
    /// Idempotent: a second call returns the same bytes without recomputing.
    fn prepare(&self, _world: &World) -> Vec<u8> {
        Vec::new()
    }

    /// The parts the preparation splits into, so that workers can run it
    /// part by part (PMC-ER: one per frame, named by the frame), or `None`
    /// when it runs in one piece or not at all. The coordinator farms the
    /// parts out and assembles them ([`Integrator::prepare_from_parts`]);
    /// the prepared state is the same function as [`Integrator::prepare`]'s.
    fn preparation_parts(&self, _settings: &RenderSettings) -> Option<Vec<u32>> {
        None
    }

    /// Compute part `part` of the preparation: its wire form, a pure
    /// function of (world, part).
    fn prepare_part(&self, _world: &World, part: u32) -> Result<Vec<u8>, PrepareError> {
        Err(PrepareError::Mismatch(format!("{} has no preparation part {part}", self.name())))
    }

    /// Check a part's wire form from a worker: it decodes and fits this
    /// job (so the assembly cannot fail or panic on it).
    fn check_part(&self, _world: &World, part: u32, _wire: &[u8]) -> Result<(), PrepareError> {
        Err(PrepareError::Mismatch(format!("{} has no preparation part {part}", self.name())))
    }

    /// Assemble the preparation from all its parts, which `parts` yields
    /// in the order [`Integrator::preparation_parts`] names them, and
    /// return its wire form (the bytes [`Integrator::prepare`] returns).
    /// Keep what [`Integrator::prior`], [`Integrator::report`] and
    /// [`Integrator::prepared_summary`] need; the assembling process serves
    /// the wire form and need not keep what only rendering uses.
    fn prepare_from_parts(&self, _world: &World, _parts: &mut dyn Iterator<Item = Result<Vec<u8>, PrepareError>>) -> Result<Vec<u8>, PrepareError> {
        Err(PrepareError::Mismatch(format!("{} is not prepared in parts", self.name())))
    }

    /// Install a prepared state computed elsewhere (the coordinator's, served
    /// to a worker), after checking it against this job's settings.
    fn install_prepared(&self, _world: &World, _wire: &[u8]) -> Result<(), PrepareError> {
        Ok(())
    }

    /// Render one task. Prepares first if needed and nothing was installed.
    fn run_task(&self, world: &World, key: TaskKey) -> TaskResult;

    /// The integrator's section of `render.json` (its key and value) from the
    /// sum of its tasks' counters (`TaskResult::counters`), or `None` when it
    /// has nothing to say.
    fn report(&self, _world: &World, _totals: &Counters) -> Option<(&'static str, serde_json::Value)> {
        None
    }

    /// The prepared state in brief, once it exists (for the log and the
    /// summary line).
    fn prepared_summary(&self) -> Option<PreparedSummary> {
        None
    }

    /// Whether a task's result reaches beyond its centre frame (the image
    /// sweep), and how far: `Some(w)` when it may carry the frames within ±w
    /// of its centre (`TaskResult::others`) and off-center records beyond;
    /// `None` when it holds its centre frame only. The coordinator sizes
    /// and validates results by this, knowing no integrator.
    fn sweep_window(&self, _settings: &RenderSettings) -> Option<u32> {
        None
    }

    /// What the preparation itself estimated of frame `frame`, as a sum
    /// worth [`Integrator::prior_worth`] iterations (c × its estimate), or
    /// `None`. Whoever merges adds it to the frame's sum once, before the
    /// first iteration's results, and shows [`shown`]. Only the process
    /// that ran [`Integrator::prepare`] or [`Integrator::prepare_from_parts`]
    /// has it (it is not in the wire form).
    fn prior(&self, _world: &World, _frame: u32) -> Option<sweep_film::FrameBuffer> {
        None
    }

    /// c: what the prior is worth in iterations (0 without one).
    fn prior_worth(&self, _world: &World) -> f64 {
        0.0
    }
}

/// The frame an animation shows from `sum` (its prior, if any, plus the
/// results of `iterations` iterations): sum / (iterations + c).
pub fn shown(integrator: &dyn Integrator, world: &World, sum: &sweep_film::FrameBuffer, iterations: u32) -> sweep_film::FrameBuffer {
    sum.scaled(1.0 / (iterations as f64 + integrator.prior_worth(world)))
}
