//! `worker join --host URL`: registers with a coordinator, fetches and
//! caches the scene by digest, pulls tasks, renders each with all its
//! threads (the same `sweep_integrators::run_task` as the embedded render),
//! streams the result in chunks, and keeps it until the coordinator has
//! answered. Reconnects with backoff when the coordinator restarts; exits 0
//! when told the job is done, or on SIGTERM after its current task.
//!
//! One concept per file: [`args`] (flags and their defaults), [`fault`]
//! (test hooks), [`connect`] (channel, TLS, clients, backoff), `cache`
//! (scene and prepared state by digest, the world built from them),
//! [`session`] (register, the session loop, the heartbeat), `upload` (the
//! outbox and its chunked upload); this file runs it as a program.
#![warn(missing_docs)]

use std::time::Duration;

use anyhow::Result;
use tokio::sync::watch;

pub mod args;
mod cache;
pub mod connect;
pub mod fault;
pub mod session;
mod upload;

pub use args::{JoinArgs, default_cache, hostname};
pub use connect::{Chan, Client, ControlClient, connect, control_client, coordinator_client};
pub use fault::Fault;
pub use session::{JoinReport, Worker};
/// The result codec (defined with the wire, in `sweep_proto::codec`).
pub use sweep_proto::codec::CODEC_TASK_RESULT;

/// `worker join` as a program: a runtime, signal handling, the loop.
pub fn join_main(args: JoinArgs) -> Result<JoinReport> {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let r = rt.block_on(async move {
        let (tx, rx) = watch::channel(false);
        tokio::spawn(async move {
            #[cfg(unix)]
            {
                use tokio::signal::unix::{SignalKind, signal};
                if let (Ok(mut term), Ok(mut int)) = (signal(SignalKind::terminate()), signal(SignalKind::interrupt())) {
                    tokio::select! { _ = term.recv() => {}, _ = int.recv() => {} }
                    tracing::info!("stopping after the current task");
                    let _ = tx.send(true);
                }
            }
            #[cfg(not(unix))]
            {
                let _ = tokio::signal::ctrl_c().await;
                let _ = tx.send(true);
            }
        });
        let mut w = Worker::new(args, rx)?;
        w.run().await
    });
    // A task abandoned because the job finished may still be rendering: do not wait for it.
    rt.shutdown_timeout(Duration::from_millis(100));
    r
}
