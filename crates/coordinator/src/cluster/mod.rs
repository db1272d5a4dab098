//! The coordinator's service: the job's shared state, the gRPC handlers
//! (worker-facing `Coordinator`, operator-facing `Control`), the lease
//! periodic check (`Job::tick`) and the merger thread.
//!
//! The commit path of a result: stream checks (header, chunk order, CRC-32
//! per chunk, size, SHA-256 of the whole, dimensions, finite values) →
//! result file written and fsynced under a temporary name → the group
//! commit ([`group_commit`]): the ledger's verdict under the store lock →
//! result file renamed into place → the `Committed` records of every result
//! waiting appended to the journal with one fsync → the scheduler commits
//! → reply. The merger thread then folds results into each frame strictly
//! in iteration order and rewrites that frame's EXR/PNG and snapshot.
//!
//! One concept per file: [`config`] (the service's tunables), [`job`] (the
//! shared state and its bookkeeping: disk trouble, the preprocess, the
//! periodic check), [`job_status`] (the `JobStatus` snapshot), [`upload`] (the
//! result stream's checks), [`commit`] (one result's commit), [`group_commit`]
//! (the batch: verdicts, renames, one journal fsync, scheduler), [`prep`]
//! (the preprocess farmed out to workers, part by part), [`worker_api`] and
//! [`control_api`] (the two gRPC services)
//! and [`merger`] (the merger thread).

use std::sync::Mutex;

pub mod commit;
pub mod config;
pub mod control_api;
pub mod group_commit;
pub mod job;
pub mod job_status;
pub mod merger;
pub mod prep;
pub mod upload;
pub mod worker_api;

pub use config::ServeConfig;
pub use job::{FrameState, Job, Metrics, Outcome, WorkerRec};
pub use merger::{MergeItem, MergeMsg, MergerInit, run_merger};
pub use upload::{CODEC_TASK_RESULT, MAX_RESULT_BYTES};
pub use worker_api::Svc;


pub(crate) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}
