//! The names the scheduler gives: a task's key, a lease, a worker.

use serde::{Deserialize, Serialize};

/// THE identity of a task: its random streams derive from (seed, key) only.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TaskKey {
    pub iteration: u32,
    pub frame: u32,
}

impl std::fmt::Display for TaskKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "(iteration {}, frame {})", self.iteration, self.frame)
    }
}

pub type WorkerId = u64;

/// A lease is named by the coordinator's run (epoch, bumped at every start,
/// so a lease from before a restart is never mistaken for a live one) and a
/// sequence number within the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct LeaseId {
    pub epoch: u32,
    pub seq: u64,
}
