//! A unit of work: one frame of one iteration. The scheduler hands these
//! out; their results merge by addition.

use serde::{Deserialize, Serialize};
use sweep_film::FrameBuffer;

use crate::sparse::SparseFrame;

/// A task: one frame of one iteration. Owned by `sweep-task-key`, which
/// the scheduler shares, so a key needs no conversion between them.
pub use sweep_task_key::TaskKey;

/// Rays traced, counted by whoever traces them and passed down explicitly
/// (no hidden per-thread state: a count is right whatever thread runs it).
#[derive(Default, Clone, Copy, Debug, PartialEq)]
pub struct PathCounters {
    /// Rays cast (intersection and visibility).
    pub rays: u64,
}

/// What a task did, summed over tasks for `render.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TaskStats {
    /// Samples traced (path-traced samples or seed positions).
    pub samples: u64,
    /// Rays cast, perturbation rays included.
    pub rays: u64,
    /// Samples whose estimate was NaN, ±Inf or negative: caught and dropped.
    /// The goal is zero; anything else is a bug report.
    pub non_finite: u64,
    /// The task's wall time, seconds.
    pub seconds: f64,
}

impl TaskStats {
    /// Add `o` into these statistics.
    pub fn add(&mut self, o: &TaskStats) {
        self.samples += o.samples;
        self.rays += o.rays;
        self.non_finite += o.non_finite;
        self.seconds += o.seconds;
    }
}

/// A task's result: what it deposited and what it did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskResult {
    /// Which task.
    pub key: TaskKey,
    /// Sum of this task's estimates per pixel, already normalised so that
    /// the frame is the mean over iterations of these buffers.
    pub buffer: FrameBuffer,
    /// Samples, rays, non-finite samples, time.
    pub stats: TaskStats,
    /// Other frames of the task's window that received deposits, ascending
    /// by frame, each as only the pixels that received energy (integrators
    /// that move paths between frames only; sparse.rs says why this form and
    /// why merging it gives the bits dense buffers gave).
    #[serde(default)]
    pub others: Vec<SparseFrame>,
    /// Deposits outside the window (integrators that move paths between
    /// frames only). Nothing deposited is dropped.
    #[serde(default)]
    pub records: Vec<OffCenterRecord>,
    /// The integrator's own statistics (named sums, merged by addition;
    /// `Integrator::report` reads their totals). Empty for `pt`.
    #[serde(default)]
    pub counters: Counters,
}

/// Named sums an integrator reports per task (e.g. proposals and
/// acceptances per perturbation): merged by addition, so any number of
/// tasks in any order gives the same totals. (The scheduler's tallies of
/// its own events are `sweep_job::EventCounts`, another concept.)
pub type Counters = std::collections::BTreeMap<String, f64>;

/// Add `o` into `acc`, key by key.
pub fn add_counters(acc: &mut Counters, o: &Counters) {
    for (k, v) in o {
        *acc.entry(k.clone()).or_default() += v;
    }
}

/// A deposit outside a task's in-memory window: frame, pixel index, radiance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OffCenterRecord {
    /// Frame the deposit belongs to.
    pub frame: u32,
    /// Pixel index (row-major).
    pub pixel: u32,
    /// Deposited radiance.
    pub rgb: [f32; 3],
}

impl TaskResult {
    /// Add this result into per-frame accumulators (the merge is addition,
    /// so any fixed order of results gives fixed bytes).
    pub fn merge_into(&self, acc: &mut std::collections::BTreeMap<u32, FrameBuffer>) {
        if let Some(a) = acc.get_mut(&self.key.frame) {
            a.merge(&self.buffer);
        }
        for o in &self.others {
            if let Some(a) = acc.get_mut(&o.frame) {
                o.merge_into(a);
            }
        }
        for r in &self.records {
            if let Some(a) = acc.get_mut(&r.frame) {
                a.add_f64(r.pixel as usize, [r.rgb[0] as f64, r.rgb[1] as f64, r.rgb[2] as f64]);
            }
        }
    }
}
