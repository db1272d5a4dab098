//! The coordinator: resolves settings, schedules per-frame tasks, merges
//! results into frames and writes what a render leaves behind.
//!
//! `render` (the embedded default) runs the scheduler and in-process workers
//! in one process; `serve` ([`serve`], [`cluster`], [`journal`]) runs the
//! job behind gRPC for `worker join`, and `status` watches it
//! (docs/distributed.md). Both give the same bytes for the same flags.

pub mod cli;
pub mod cluster;
pub mod embedded;
pub mod journal;
pub mod output;
pub mod resolve;
pub mod serve;
pub mod status;

pub use embedded::{RenderReport, render};
pub use resolve::{ResolveError, resolve_settings};
