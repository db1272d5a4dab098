//! One task's state, and the counts the table reports.

use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

use super::{LeaseId, WorkerId};

#[derive(Clone, Debug, PartialEq)]
pub enum TaskState {
    Pending { not_before: u64 },
    Leased { lease: LeaseId, worker: WorkerId, expires: u64 },
    /// `lease` is None for a commit restored from an older journal without one.
    Committed { lease: Option<LeaseId>, digest: [u8; 32] },
}

#[derive(Clone, Debug)]
pub struct Task {
    pub state: TaskState,
    /// Grants so far (informational: the result never depends on it).
    pub attempts: u32,
    pub requeues: u32,
    pub failed_on: BTreeSet<WorkerId>,
    pub lost_on: BTreeSet<WorkerId>,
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

#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    pub granted: u64,
    pub requeued: u64,
    pub expired: u64,
    pub refused: u64,
    pub duplicates: u64,
    pub failures: u64,
    pub committed: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub pending: u64,
    pub leased: u64,
    pub committed: u64,
    /// Tasks the job will have in all (None while a time budget may still cut it short
    /// and the iteration count is open-ended).
    pub total: Option<u64>,
}
