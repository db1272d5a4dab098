//! `coordinator render`: the service's own scheduler, merger and worker
//! loop in one process. The coordinator listens on an ephemeral loopback
//! port with a one-time token, and `--workers N` in-process workers join it
//! exactly as `worker join` would (register, fetch the scene and the
//! preprocess, lease, render, stream results, heartbeat). So the README's
//! first command runs the code path a farm runs, the output folder is a
//! resumable job folder (an interrupted render continues when the same
//! command runs again), and the bytes equal `serve` + any number of workers.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, anyhow};
use sweep_proto::pb;
use sweep_core::RenderSettings;
use sweep_scene::Scene;

use crate::cluster::{Outcome, ServeConfig};
use crate::error::ServeError;
use crate::serve::{ServeOptions, serve};

pub struct LocalOptions<'a> {
    /// In-process workers (each a full `worker join` loop).
    pub workers: u32,
    /// Render threads in all (None: every core), split between the workers.
    pub threads: Option<usize>,
    /// Bytes of frame accumulators kept in memory (`--accumulator-memory`).
    pub accumulator_memory: u64,
    /// Farm the preprocess out to the in-process workers (`--preprocess workers`).
    pub preprocess_on_workers: bool,
    /// Called a few times a second with the job's status (the dashboard's feed).
    pub progress: &'a (dyn Fn(&pb::JobStatus) + Sync),
}

/// A token nobody else on the machine can guess: other local users may
/// reach a loopback port, they must not be able to join the job.
fn one_time_token() -> String {
    use std::hash::{BuildHasher, Hasher};
    let mut parts = Vec::new();
    for i in 0..2u64 {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u64(i);
        h.write_u128(std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos()));
        h.write_u32(std::process::id());
        parts.push(format!("{:016x}", h.finish()));
    }
    parts.concat()
}

pub fn render_local(
    scene_path: &Path,
    scene: Arc<Scene>,
    settings: RenderSettings,
    out: &Path,
    opts: &LocalOptions<'_>,
) -> Result<Outcome, ServeError> {
    let token = one_time_token();
    let cfg = ServeConfig { token: Some(token.clone()), linger_ms: 500, accumulator_memory: opts.accumulator_memory, preprocess_on_workers: opts.preprocess_on_workers, ..ServeConfig::default() };
    let (addr_tx, addr_rx) = std::sync::mpsc::channel::<SocketAddr>();
    let serve_opts = ServeOptions {
        listen: "127.0.0.1:0".into(),
        cfg,
        tls: None,
        on_listening: Some(Box::new(move |a| {
            let _ = addr_tx.send(a);
        })),
    };
    let (sp, o) = (scene_path.to_path_buf(), out.to_path_buf());
    // When the service ends (done, or stopped by Ctrl-C: SIGINT reaches this
    // process, and serve's handler journals and stops), the local workers
    // are told to leave at once instead of retrying a coordinator that is gone.
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let server = std::thread::Builder::new()
        .name("coordinator".into())
        .spawn(move || {
            let r = serve(&sp, scene, settings, &o, serve_opts);
            let _ = stop_tx.send(true);
            r
        })
        .context("cannot start the coordinator")
        .map_err(ServeError::Internal)?;
    let join_server = |server: std::thread::JoinHandle<Result<Outcome, ServeError>>| {
        server.join().unwrap_or_else(|_| Err(ServeError::Internal(anyhow!("the coordinator thread panicked"))))
    };
    // If preparing the job fails, the sender is dropped unsent and the
    // server's own error is the answer. (The preprocess runs after the
    // server listens; Register holds the workers until it is done.)
    let Ok(addr) = addr_rx.recv() else { return join_server(server) };
    let host = format!("http://{addr}");
    let workers = opts.workers.max(1) as usize;
    let total = opts.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let per_worker = (total / workers).max(1);
    let cache = out.join(crate::journal::STATE_DIR).join("worker-cache");
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .thread_name("local-worker")
        .build()
        .context("cannot start the runtime")
        .map_err(ServeError::Internal)?;
    let worker_result: anyhow::Result<()> = rt.block_on(async {
        let mut hs = Vec::new();
        for i in 0..workers {
            let mut a = sweep_worker::JoinArgs::new(host.clone());
            a.threads = Some(per_worker);
            a.token = Some(token.clone());
            a.cache = Some(cache.clone());
            a.name = Some(format!("local-{i}"));
            // The coordinator is this process: if it is gone, so is the job.
            a.give_up_after = 3;
            let w = sweep_worker::Worker::new(a, stop_rx.clone())?;
            hs.push(tokio::spawn(async move {
                let mut w = w;
                w.run().await
            }));
        }
        let watcher = async {
            // Without a status feed the render still runs: only the progress is lost.
            let Ok(ch) = sweep_worker::connect(&host, Some(&token), None, None).await else {
                return std::future::pending::<()>().await;
            };
            let mut c = sweep_worker::control_client(ch);
            loop {
                if let Ok(st) = c.get_status(pb::GetStatusRequest {}).await {
                    (opts.progress)(&st.into_inner());
                }
                tokio::time::sleep(Duration::from_millis(250)).await;
            }
        };
        let all = async {
            let mut first_err = None;
            for h in hs {
                match h.await {
                    Ok(Ok(_)) => {}
                    Ok(Err(e)) => {
                        first_err.get_or_insert(e);
                    }
                    Err(e) => {
                        first_err.get_or_insert(anyhow!("a worker panicked: {e}"));
                    }
                }
            }
            first_err
        };
        tokio::select! {
            e = all => e.map_or(Ok(()), Err),
            _ = watcher => Ok(()),
        }
    });
    rt.shutdown_timeout(Duration::from_secs(2));
    if let Err(e) = &worker_result {
        // Every local worker is gone; a job that is not finished would wait
        // for workers forever. What is committed is in the journal: say so
        // and leave (the process exit ends the service thread).
        let t = std::time::Instant::now();
        while !server.is_finished() && t.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(50));
        }
        if !server.is_finished() {
            return Err(ServeError::Internal(anyhow!(
                "{e:#}: the local workers stopped before the job was done; what was committed is kept, run the same command to resume"
            )));
        }
    }
    let outcome = join_server(server)?;
    match (outcome, worker_result) {
        // The job's own verdict first: a worker that gave up after the job
        // failed is a symptom, not the cause.
        (Outcome::Done, Err(e)) => Err(ServeError::Internal(e.context("a local worker failed"))),
        (o, _) => Ok(o),
    }
}
