//! One task's state, and the two tallies the table reports: tasks per
//! state ([`StateCounts`]) and scheduler events ([`EventCounts`]).

use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

use super::{LeaseId, WorkerId};

/// Where a task is in its life: waiting, leased to a worker, or committed.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskState {
    /// Waiting to be leased, not before `not_before` (ms; a requeue's backoff).
    Pending {
        /// Earliest time it may be leased, ms.
        not_before: u64,
    },
    /// Leased to `worker` under `lease` until `expires` (ms) unless renewed.
    Leased {
        /// The live lease.
        lease: LeaseId,
        /// Who holds it.
        worker: WorkerId,
        /// When it expires without a heartbeat, ms.
        expires: u64,
    },
    /// `lease` is None for a commit restored from an older journal without one.
    Committed {
        /// The lease the result came under.
        lease: Option<LeaseId>,
        /// SHA-256 of the committed result's bytes.
        digest: [u8; 32],
    },
}

/// One task of the table: its state and its history of attempts.
#[derive(Clone, Debug)]
pub struct Task {
    /// Where it is now.
    pub state: TaskState,
    /// Grants so far (informational: the result never depends on it).
    pub attempts: u32,
    /// Times it went back to the queue (failure or expiry).
    pub requeues: u32,
    /// Workers that reported a failure on it (too many put the job on hold).
    pub failed_on: BTreeSet<WorkerId>,
    /// Workers whose lease on it expired (too many put the job on hold).
    pub lost_on: BTreeSet<WorkerId>,
    /// The last failure a worker reported.
    pub last_error: Option<String>,
}

impl Task {
    pub(super) fn new() -> Task {
        Task {
            state: TaskState::Pending { not_before: 0 },
            attempts: 0,
            requeues: 0,
            failed_on: BTreeSet::new(),
            lost_on: BTreeSet::new(),
            last_error: None,
        }
    }
}

/// How often each scheduler event happened since this run started (shown
/// by `status`; never read back). Not the integrators' named sums
/// (`sweep_core::Counters`): those live in task results.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EventCounts {
    /// Leases granted.
    pub granted: u64,
    /// Tasks sent back to the queue.
    pub requeued: u64,
    /// Leases that expired (or results that came after their lease did).
    pub expired: u64,
    /// Submitted results refused by the ledger.
    pub refused: u64,
    /// Results for a key already committed under the same lease.
    pub duplicates: u64,
    /// Failures workers reported.
    pub failures: u64,
    /// Results committed.
    pub committed: u64,
}

/// How many of the job's tasks are in each state now.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StateCounts {
    /// Waiting to be leased.
    pub pending: u64,
    /// Leased to a worker.
    pub leased: u64,
    /// Committed.
    pub committed: u64,
    /// Tasks the job will have in all (None while a time budget may still cut it short
    /// and the iteration count is open-ended).
    pub total: Option<u64>,
}
