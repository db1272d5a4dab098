//! The names the scheduler uses: a task's key (owned by `sweep-task-key`),
//! a lease, a worker.

use serde::{Deserialize, Serialize};

/// THE identity of a task (its random streams derive from (seed, key)
/// only). Owned by `sweep-task-key`, shared with the rendering core.
pub use sweep_task_key::TaskKey;

/// A worker's number, given by the coordinator at registration.
pub type WorkerId = u64;

/// A lease is named by the coordinator's run (epoch, bumped at every start,
/// so a lease from before a restart is never mistaken for a live one) and a
/// sequence number within the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct LeaseId {
    /// The coordinator run that granted it.
    pub epoch: u32,
    /// Its place in that run's sequence of grants.
    pub seq: u64,
}
