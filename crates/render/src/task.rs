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
    /// Markov-chain statistics (PMC-ER integrators only).
    #[serde(default)]
    pub chains: Option<crate::pmcer::ChainStats>,
}
