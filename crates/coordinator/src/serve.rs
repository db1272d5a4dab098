//! `coordinator serve SCENE --out DIR --listen ADDR`: the job's scheduler
//! behind gRPC. Builds (or resumes) the task table, leases tasks to workers
//! that join, merges what they return, and exits once every frame is final.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use sweep_job::journal::Record;
use sweep_job::{Config, Scheduler, TaskKey};
use sweep_proto::bundle::Bundle;
use sweep_proto::pb::{control_server::ControlServer, coordinator_server::CoordinatorServer};
use sweep_proto::{MAX_MESSAGE_BYTES, codec, meta::ServerCheck};
use sweep_core::{RenderSettings, World};
use sweep_scene::Scene;
use tonic::service::interceptor::InterceptedService;

use crate::cluster::{FrameState, Job, MergerInit, Outcome, ServeConfig, Svc, run_merger};
use crate::accum::Accumulators;
use crate::error::ServeError;
use crate::journal::{Manifest, Store, hex};

pub struct ServeOptions {
    pub listen: String,
    pub cfg: ServeConfig,
    /// PEM certificate and key: serve TLS (rustls) instead of plain HTTP/2.
    pub tls: Option<(PathBuf, PathBuf)>,
    /// Called once with the bound address (tests, the embedded mode).
    pub on_listening: Option<Box<dyn FnOnce(SocketAddr) + Send>>,
}

/// The scene file and every file it references (buffers, images), so that
/// workers need no shared file system. The list is the loader's own
/// ([`sweep_scene::scene_files`]), so the bundle holds what workers will read.
pub fn scene_bundle(path: &Path) -> Result<Bundle> {
    let deps = sweep_scene::scene_files(path)?;
    let mut files: Vec<(String, Vec<u8>)> = Vec::with_capacity(deps.len());
    for (i, dep) in deps.iter().enumerate() {
        if i > 0 && sweep_proto::bundle::safe_relative(&dep.name).is_none() {
            let uri = dep.uri.as_deref().unwrap_or(&dep.name);
            bail!("{}: references '{uri}', outside the scene's folder: workers could not fetch it", path.display());
        }
        let data = std::fs::read(&dep.path).with_context(|| format!("{}: cannot read {}", path.display(), dep.path.display()))?;
        files.push((dep.name.clone(), data));
    }
    Ok(Bundle { files })
}

struct Prepared {
    job: Arc<Job>,
    init: MergerInit,
    resumed_commits: usize,
}

fn prepare(
    scene_path: &Path,
    scene: Arc<Scene>,
    settings: RenderSettings,
    out: &Path,
    cfg: &ServeConfig,
) -> Result<Prepared, ServeError> {
    if cfg.lease_ms < 3 * cfg.heartbeat_ms {
        return Err(ServeError::BadInput(anyhow!(
            "--lease-ms {} must be at least 3 heartbeats (--heartbeat-ms {})",
            cfg.lease_ms,
            cfg.heartbeat_ms
        )));
    }
    crate::output::prepare_out_dir(out).map_err(ServeError::BadInput)?;
    let bundle = scene_bundle(scene_path).map_err(ServeError::BadInput)?;
    let state_dir = out.join(crate::journal::STATE_DIR);
    // A job folder this call creates is removed again if the job never starts.
    let fresh = !state_dir.exists();
    let r = prepare_locked(scene_path, scene, settings, out, cfg, bundle);
    if r.is_err() && fresh {
        let _ = std::fs::remove_dir_all(&state_dir);
    }
    r
}

fn prepare_locked(
    scene_path: &Path,
    scene: Arc<Scene>,
    settings: RenderSettings,
    out: &Path,
    cfg: &ServeConfig,
    bundle: Bundle,
) -> Result<Prepared, ServeError> {
    let state_dir = out.join(crate::journal::STATE_DIR);
    let lock = crate::lock::lock_job(out, &state_dir)?;
    // We hold the lock: any temporary file here is a killed run's debris.
    let dirs = [out.to_path_buf(), state_dir.clone(), state_dir.join("results"), state_dir.join("accum"), state_dir.join("preprocess")];
    let removed = crate::diskio::remove_orphan_temps(&dirs);
    if removed > 0 {
        tracing::info!(files = removed, "removed temporary files left by an earlier run");
    }
    let encoded = bundle.encode();
    let digest = codec::sha256(&encoded);
    let manifest = Manifest {
        format: crate::journal::MANIFEST_FORMAT,
        scene: scene_path.display().to_string(),
        scene_sha256: hex(&digest),
        settings: settings.clone(),
        codec: Some(codec::CODEC_TASK_RESULT.to_string()),
    };
    let (mut store, replay) = Store::open_with(out, &manifest, crate::diskio::Disk::from_env(), Some(lock))?;
    if let Some(found) = &replay.found {
        if found.codec != manifest.codec || found.format != manifest.format {
            // Before anything in the folder changes (the accumulators'
            // conversion included): an earlier version can still finish it.
            crate::compat::check_codec(out, &store, &replay, found, &settings)?;
            store.write_manifest(&manifest).map_err(ServeError::Internal)?;
        }
    }
    let lease_key = crate::leasetag::LeaseKey::load_or_create(store.dir(), &store.disk)?;
    let sched_cfg = Config {
        lease_ms: cfg.lease_ms,
        backoff_base_ms: cfg.backoff_base_ms,
        backoff_cap_ms: cfg.backoff_cap_ms,
        ..Config::default()
    };
    let mut sched = Scheduler::new(sched_cfg, settings.frames(), settings.iterations, replay.epoch);
    let (w, h) = (settings.width, settings.height);
    let (acc, reports) =
        Accumulators::open(store.dir(), store.disk.clone(), settings.frames(), w, h, cfg.accumulator_memory).map_err(ServeError::Internal)?;
    let merged = acc.merged();
    let n = settings.frames().len();
    if acc.capacity() < n {
        tracing::info!(
            resident = acc.capacity(),
            frames = n,
            budget = crate::limits::human(cfg.accumulator_memory),
            "accumulators: {} of {n} frames in memory (--accumulator-memory), the others on disk in {}",
            acc.capacity(),
            store.dir().join("accum").display()
        );
        let reach = sweep_integrators::for_settings(&settings).sweep_window(&settings).map_or(1, |w| 1 + 2 * w as usize);
        if acc.capacity() < reach.min(n) {
            tracing::warn!(
                "accumulators: a task's result reaches {} frames but only {} fit in --accumulator-memory: each merge reads and writes some of them several times (raise it to at least {})",
                reach.min(n),
                acc.capacity(),
                crate::limits::human(reach.min(n) as u64 * crate::accum::frame_bytes(w, h))
            );
        }
    }
    let mut pending = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    let mut held = None;
    let mut resumed_commits = 0;
    for r in &replay.records {
        match r {
            Record::StopOpening { opened } => sched.restore_stop(*opened),
            Record::Held { reason } => held = Some(reason.clone()),
            Record::Released => held = None,
            _ => {}
        }
    }
    for r in &replay.records {
        let Record::Committed { key, lease, sha256, .. } = r else { continue };
        // The first record per key whose file verifies wins (a key whose
        // file was lost and that was rendered again has a later record).
        if seen.contains(key) || !settings.frames().contains(&key.frame) || key.iteration >= settings.iterations {
            continue;
        }
        if key.iteration < merged {
            seen.insert(*key);
            sched.commit(*key, Some(*lease), *sha256);
            resumed_commits += 1;
            // Merged before a crash that came before its deletion.
            store.remove_result(*key);
            continue;
        }
        match store.read_result(*key) {
            Some(b) if codec::sha256(&b) == *sha256 => {
                seen.insert(*key);
                sched.commit(*key, Some(*lease), *sha256);
                pending.push(*key);
                resumed_commits += 1;
            }
            _ => tracing::warn!(%key, "committed result is missing or corrupt on disk: the task will be rendered again"),
        }
    }
    // A result file no verified record names: renamed into place by a group
    // commit whose journal fsync a crash (or a full disk) prevented, or left
    // by a lost record. Never read; removed (space), so only journaled
    // results sit in results/ (cluster/group_commit.rs).
    let strays = store.remove_results_except(&seen);
    if strays > 0 {
        tracing::info!(files = strays, "removed result files that no journal record names (never acknowledged)");
    }
    if let Some(r) = held {
        sched.hold(r);
    }
    let mut frames: BTreeMap<u32, FrameState> = BTreeMap::new();
    for f in settings.frames() {
        frames.insert(f, FrameState { merged, committed: sched.committed_of_frame(f) });
    }
    let manifest_sha = codec::sha256(serde_json::to_string(&manifest).unwrap_or_default().as_bytes());
    store.append(&Record::Started { epoch: replay.epoch, manifest_sha256: manifest_sha }).map_err(ServeError::Internal)?;
    if replay.resumed {
        tracing::info!(
            epoch = replay.epoch,
            committed = resumed_commits,
            torn_bytes = replay.torn_bytes,
            "resuming the render in {}",
            out.display()
        );
    }
    let world = Arc::new(World::new(scene.clone(), settings.clone()));
    let scene_name = bundle.scene_name().unwrap_or("scene.gltf").to_string();
    let job = Arc::new(Job::new(
        settings,
        world,
        scene,
        out.to_path_buf(),
        scene_path.display().to_string(),
        encoded,
        scene_name,
        cfg.clone(),
        sched,
        store,
        frames,
        lease_key,
    ));
    Ok(Prepared { job, init: MergerInit { acc, reports, pending }, resumed_commits })
}

fn is_loopback(addr: &SocketAddr) -> bool {
    addr.ip().is_loopback()
}

/// Tokens that guard a public address must not be guessable (limits.rs),
/// and the two roles need two different tokens.
fn check_tokens(addr: &SocketAddr, cfg: &ServeConfig) -> Result<()> {
    if let (Some(w), Some(o)) = (&cfg.token, &cfg.operator_token) {
        if sweep_proto::meta::ct_eq(w.as_bytes(), o.as_bytes()) {
            bail!("--operator-token is the same as --token: a worker's credential could then hold or cancel the job; choose another");
        }
    }
    if is_loopback(addr) {
        return Ok(());
    }
    for (flag, t) in [("--token (SWEEP_TOKEN)", &cfg.token), ("--operator-token (SWEEP_OPERATOR_TOKEN)", &cfg.operator_token)] {
        if let Some(why) = t.as_deref().and_then(crate::limits::weak_token) {
            bail!(
                "{flag} is too weak to guard {addr} ({why}): use a random one of at least {} characters, e.g. $(openssl rand -hex 16)",
                crate::limits::MIN_TOKEN_CHARS
            );
        }
    }
    Ok(())
}

/// Run `serve` to the end (blocking; builds its own tokio runtime).
pub fn serve(
    scene_path: &Path,
    scene: Arc<Scene>,
    settings: RenderSettings,
    out: &Path,
    opts: ServeOptions,
) -> Result<Outcome, ServeError> {
    let addr: SocketAddr = opts
        .listen
        .parse()
        .map_err(|_| ServeError::BadInput(anyhow!("--listen '{}': expected HOST:PORT, e.g. 127.0.0.1:7878", opts.listen)))?;
    if !is_loopback(&addr) && opts.cfg.token.is_none() {
        return Err(ServeError::BadInput(anyhow!(
            "--listen {addr} is not a loopback address: set a token (--token or SWEEP_TOKEN) so that only your workers can join"
        )));
    }
    check_tokens(&addr, &opts.cfg).map_err(ServeError::BadInput)?;
    let tls = match &opts.tls {
        Some((c, k)) => Some((
            std::fs::read(c).with_context(|| format!("{}: cannot read the certificate", c.display())).map_err(ServeError::BadInput)?,
            std::fs::read(k).with_context(|| format!("{}: cannot read the key", k.display())).map_err(ServeError::BadInput)?,
        )),
        None => None,
    };
    let p = prepare(scene_path, scene, settings, out, &opts.cfg)?;
    let _ = p.resumed_commits;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .thread_name("serve")
        .build()
        .context("cannot start the runtime")?;
    let job = p.job.clone();
    // Room for every result that can be committed while the merger is busy
    // writing an iteration (all open tasks), so a commit never blocks on this
    // channel: it would hold its upload slot and stall the commits behind it.
    let ahead = job.sched.lock().unwrap_or_else(|e| e.into_inner()).config().max_ahead as usize;
    let open = job.settings.frames().len() * (ahead + 1);
    let (tx, rx) = std::sync::mpsc::sync_channel(open + 256);
    *job.merge_tx.lock().unwrap_or_else(|e| e.into_inner()) = Some(tx);
    let mj = job.clone();
    let init = p.init;
    let merger = std::thread::Builder::new()
        .name("merger".into())
        .spawn(move || run_merger(mj, rx, init))
        .context("cannot start the merger")?;
    // The preprocess starts beside the server: run here (the server answers
    // status and holds workers in Register meanwhile), or farmed out to the
    // workers, with the parts a previous run left kept (prep.rs).
    let pj = job.clone();
    let pre = std::thread::Builder::new()
        .name("preprocess".into())
        .spawn(move || pj.start_preprocess())
        .context("cannot start the preprocess")?;
    let r = rt.block_on(run_server(job.clone(), addr, tls, opts.cfg.clone(), opts.on_listening));
    if !pre.is_finished() {
        tracing::warn!("stopping during the preprocess");
    }
    // Stop the merger: drop the sender and wait for it.
    job.merge_tx.lock().unwrap_or_else(|e| e.into_inner()).take();
    let _ = merger.join();
    rt.shutdown_timeout(Duration::from_secs(2));
    r.map_err(ServeError::Internal)?;
    let outcome = job.finished.borrow().clone().unwrap_or(Outcome::Failed("the server stopped early".into()));
    Ok(outcome)
}

async fn run_server(
    job: Arc<Job>,
    addr: SocketAddr,
    tls: Option<(Vec<u8>, Vec<u8>)>,
    cfg: ServeConfig,
    on_listening: Option<Box<dyn FnOnce(SocketAddr) + Send>>,
) -> Result<()> {
    let svc = Svc { job: job.clone() };
    let check = ServerCheck::with_roles(cfg.token.clone(), cfg.operator_token.clone());
    let coord = InterceptedService::new(
        CoordinatorServer::new(svc.clone())
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES),
        check.clone(),
    );
    let control = InterceptedService::new(
        ControlServer::new(svc).max_decoding_message_size(MAX_MESSAGE_BYTES).max_encoding_message_size(MAX_MESSAGE_BYTES),
        check,
    );
    let (reporter, health) = tonic_health::server::health_reporter();
    reporter.set_serving::<CoordinatorServer<Svc>>().await;
    let listener = tokio::net::TcpListener::bind(addr).await.with_context(|| format!("cannot listen on {addr}"))?;
    let bound = listener.local_addr()?;
    sweep_film::io::write_bytes(&job.state_dir.join("addr"), format!("{bound}\n").as_bytes())?;
    tracing::info!(
        "listening on {}://{bound} (token {}, operator token {}); join with: worker join --host {}://{bound}",
        if tls.is_some() { "https" } else { "http" },
        if cfg.token.is_some() { "required" } else { "not required" },
        if cfg.operator_token.is_some() { "set" } else if cfg.token.is_some() { "not set: hold/release/cancel refused" } else { "not required" },
        if tls.is_some() { "https" } else { "http" },
    );
    if let Some(f) = on_listening {
        f(bound);
    }
    let mut builder = tonic::transport::Server::builder()
        .http2_keepalive_interval(Some(Duration::from_secs(30)))
        .http2_keepalive_timeout(Some(Duration::from_secs(10)));
    if let Some((cert, key)) = tls {
        builder = builder
            .tls_config(tonic::transport::ServerTlsConfig::new().identity(tonic::transport::Identity::from_pem(cert, key)))
            .context("bad TLS certificate or key")?;
    }
    // The periodic check (Job::tick): leases, time budget, disk probe.
    let sj = job.clone();
    let period = Duration::from_millis((cfg.lease_ms / 4).max(10));
    tokio::spawn(async move {
        let mut fin = sj.finished.subscribe();
        loop {
            tokio::select! {
                _ = tokio::time::sleep(period) => sj.tick(),
                _ = fin.changed() => break,
            }
        }
    });
    // SIGTERM/SIGINT: a finished job exits 0 at once; an unfinished one stops
    // (exit 1) and resumes when the same command runs again.
    let tj = job.clone();
    tokio::spawn(async move {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{SignalKind, signal};
            if let (Ok(mut term), Ok(mut int)) = (signal(SignalKind::terminate()), signal(SignalKind::interrupt())) {
                tokio::select! { _ = term.recv() => {}, _ = int.recv() => {} }
            } else {
                return;
            }
        }
        #[cfg(not(unix))]
        let _ = tokio::signal::ctrl_c().await;
        tracing::warn!("signal received: stopping (run the same command to resume)");
        tj.finish(Outcome::Failed("interrupted by a signal; run the same command to resume".into()));
        if let Ok(mut w) = tj.workers.lock() {
            w.clear();
        }
    });
    // Accepted sockets: bounded, TCP_NODELAY and keepalive, deadlines (conn.rs).
    let limits = crate::conn::ConnLimits {
        max: cfg.max_connections,
        handshake: Duration::from_millis(cfg.handshake_ms.max(1)),
        idle: Duration::from_millis(cfg.conn_idle_ms.max(1)),
    };
    let (incoming, _slots) = crate::conn::incoming(listener, limits);
    let mut fin = job.finished.subscribe();
    let lj = job.clone();
    let linger = Duration::from_millis(cfg.linger_ms);
    let shutdown = async move {
        while fin.borrow().is_none() {
            if fin.changed().await.is_err() {
                break;
            }
        }
        // Let workers hear "done" (their next LeaseTask or heartbeat) and leave.
        // A job that was complete before any worker registered (a finished
        // folder rendered again) still waits the linger out, so that workers
        // already connecting hear "done" rather than a closed socket.
        let t = Instant::now();
        while t.elapsed() < linger {
            let (live, seen) = lj
                .workers
                .lock()
                .map(|w| (w.values().filter(|w| !w.left && w.last_seen.elapsed() < linger).count(), !w.is_empty()))
                .unwrap_or((0, true));
            if live == 0 && seen {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        reporter.set_not_serving::<CoordinatorServer<Svc>>().await;
    };
    let server = builder
        .add_service(health)
        .add_service(coord)
        .add_service(control)
        .serve_with_incoming_shutdown(incoming, shutdown);
    let mut fin2 = job.finished.subscribe();
    tokio::pin!(server);
    // Bound the drain: open streams must not keep the process alive.
    tokio::select! {
        r = &mut server => r.context("server error")?,
        _ = async {
            while fin2.borrow().is_none() { if fin2.changed().await.is_err() { break; } }
            tokio::time::sleep(linger + Duration::from_secs(10)).await;
        } => tracing::warn!("shutdown drain deadline reached"),
    }
    let _ = std::fs::remove_file(job.state_dir.join("addr"));
    Ok(())
}

/// Used by tests and the embedded mode: the key of every committed record in a journal.
pub fn journal_commits(out: &Path) -> Result<Vec<TaskKey>> {
    let bytes = std::fs::read(out.join(crate::journal::STATE_DIR).join("journal.log"))?;
    let d = sweep_job::journal::decode(&bytes).map_err(|e| anyhow!("{e}"))?;
    Ok(d.records
        .into_iter()
        .filter_map(|r| match r {
            Record::Committed { key, .. } => Some(key),
            _ => None,
        })
        .collect())
}
