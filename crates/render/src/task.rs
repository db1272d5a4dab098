//! A unit of work: one frame of one iteration. The scheduler hands these
//! out; their results merge by addition.

use serde::{Deserialize, Serialize};
use sweep_film::FrameBuffer;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TaskKey {
    pub iteration: u32,
    pub frame: u32,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TaskStats {
    pub samples: u64,
    pub rays: u64,
    /// Samples whose estimate was NaN, ±Inf or negative: caught and dropped.
    /// The goal is zero; anything else is a bug report.
    pub non_finite: u64,
    pub seconds: f64,
}

impl TaskStats {
    pub fn add(&mut self, o: &TaskStats) {
        self.samples += o.samples;
        self.rays += o.rays;
        self.non_finite += o.non_finite;
        self.seconds += o.seconds;
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskResult {
    pub key: TaskKey,
    /// Sum of this task's estimates per pixel, already normalised so that
    /// the frame is the mean over iterations of these buffers.
    pub buffer: FrameBuffer,
    pub stats: TaskStats,
    /// Other frames of the task's window (centre ± `pmcer.window`) that
    /// received deposits, in frame order (pmcer-time only).
    #[serde(default)]
    pub others: Vec<(u32, FrameBuffer)>,
    /// Deposits outside the window (pmcer-time only). Nothing deposited is dropped.
    #[serde(default)]
    pub records: Vec<OffCenterRecord>,
    /// Markov-chain statistics (PMC-ER integrators only).
    #[serde(default)]
    pub chains: Option<crate::pmcer::ChainStats>,
}

/// A deposit outside a task's in-memory window: frame, pixel index, radiance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OffCenterRecord {
    pub frame: u32,
    pub pixel: u32,
    pub rgb: [f32; 3],
}

impl TaskResult {
    /// Add this result into per-frame accumulators (the merge is addition,
    /// so any fixed order of results gives fixed bytes).
    pub fn merge_into(&self, acc: &mut std::collections::BTreeMap<u32, FrameBuffer>) {
        if let Some(a) = acc.get_mut(&self.key.frame) {
            a.merge(&self.buffer);
        }
        for (k, b) in &self.others {
            if let Some(a) = acc.get_mut(k) {
                a.merge(b);
            }
        }
        for r in &self.records {
            if let Some(a) = acc.get_mut(&r.frame) {
                a.add_f64(r.pixel as usize, [r.rgb[0] as f64, r.rgb[1] as f64, r.rgb[2] as f64]);
            }
        }
    }
}
