//! The coordinator: resolves settings, schedules per-frame tasks, merges
//! results into frames and writes what a render leaves behind.
//!
//! `render` (the embedded default) runs the scheduler and in-process workers
//! in one process; `serve`/`worker join` will run the same task loop over
//! gRPC (issue "Coordinator and workers over gRPC").

pub mod cli;
pub mod embedded;
pub mod output;
pub mod resolve;

pub use embedded::{RenderReport, render};
pub use resolve::{ResolveError, resolve_settings};
