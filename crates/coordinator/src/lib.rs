//! The coordinator: resolves settings, schedules per-frame tasks, merges
//! results into frames and writes what a render leaves behind.
//!
//! `serve` ([`serve`], [`cluster`], [`journal`]) runs the job behind gRPC
//! for `worker join`, and `status` watches it (docs/distributed.md).
//! `coordinator render` ([`local`]) runs that same service on loopback with
//! in-process workers. [`embedded::render`] is the library's direct loop
//! for in-memory scenes (tests, benchmarks): the same tasks and merge
//! order, so all three give the same bytes for the same flags.

pub mod accum;
pub mod cli;
pub mod cluster;
pub mod compat;
pub mod conn;
pub mod diskio;
pub mod embedded;
pub mod error;
pub mod journal;
pub mod leasetag;
pub mod limits;
pub mod local;
pub mod lock;
pub mod output;
pub mod resolve;
pub mod serve;
pub mod status;
pub mod validate;

pub use embedded::{RenderReport, render};
pub use resolve::{ResolveError, resolve_settings};
