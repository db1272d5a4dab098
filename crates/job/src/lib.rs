//! L2: the scheduling domain of a distributed render, without I/O.
//!
//! - [`Scheduler`]: the task table of one job: keys (iteration, frame),
//!   leases with expiry, the commit ledger (first verified result per key
//!   wins, duplicates are acknowledged and dropped, results for expired or
//!   never-granted leases are refused), retries with backoff, and the hold
//!   after failures on three different workers.
//! - [`InOrder`]: per-frame reduction in iteration order, so committed
//!   results are summed in a fixed order whatever order they arrive in.
//! - [`journal`]: the append-only, checksummed records a coordinator writes
//!   so that it can resume.
//!
//! Time is a plain millisecond counter passed in by the caller, so every
//! behaviour here is a pure function of the calls made (property-tested).
//!
//! A task's key is [`TaskKey`], owned by `sweep-task-key` and shared with
//! the rendering core, so this crate depends on no rendering crate.
#![warn(missing_docs)]

pub mod inorder;
pub mod journal;
pub mod sched;

pub use inorder::InOrder;
pub use sched::{Config, EventCounts, Grant, LeaseGrant, LeaseId, Refusal, Scheduler, StateCounts, Submit, TaskKey, TaskState, WorkerId};
