//! `worker join --host URL`: registers with a coordinator, fetches and
//! caches the scene by digest, pulls tasks, renders each with all its
//! threads (the same `sweep_integrators::run_task` as the embedded render),
//! streams the result in chunks, and keeps it until the coordinator has
//! answered. Reconnects with backoff when the coordinator restarts; exits 0
//! when told the job is done, or on SIGTERM after its current task.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use sweep_proto::pb::{self, coordinator_client::CoordinatorClient, lease_task_response::Outcome};
use sweep_proto::{ApiError, MAX_CHUNK_BYTES, MAX_MESSAGE_BYTES, PROTOCOL_VERSION, codec, meta::ClientMeta};
use sweep_core::{Integrator, RenderSettings, World};
use tokio::sync::watch;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};

/// The result codec (defined with the wire, in `sweep_proto::codec`).
pub use sweep_proto::codec::CODEC_TASK_RESULT;

pub type Chan = InterceptedService<Channel, ClientMeta>;
pub type Client = CoordinatorClient<Chan>;
pub type ControlClient = pb::control_client::ControlClient<Chan>;

#[derive(clap::Args, Clone, Debug)]
pub struct JoinArgs {
    /// The coordinator, e.g. http://127.0.0.1:7878 (https://… with TLS).
    #[arg(long)]
    pub host: String,
    /// Render threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Shared token, if the coordinator requires one (prefer the environment variable).
    #[arg(long, env = "SWEEP_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Scene cache (default: $SWEEP_CACHE, else $XDG_CACHE_HOME/sweep, else ~/.cache/sweep).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// PEM CA certificate to verify an https:// coordinator with.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// Name to expect in the coordinator's certificate (default: the host's).
    #[arg(long)]
    pub tls_domain: Option<String>,
    /// Give up after this many seconds without reaching the coordinator (0: never).
    #[arg(long, default_value_t = 0)]
    pub give_up_after: u64,
    /// Bytes per uploaded chunk (at most 1 MiB).
    #[arg(long, default_value_t = MAX_CHUNK_BYTES, hide = true)]
    pub chunk_bytes: usize,
    /// Name shown on the dashboard (default: the host name).
    #[arg(long)]
    pub name: Option<String>,
}

impl JoinArgs {
    pub fn new(host: impl Into<String>) -> Self {
        JoinArgs {
            host: host.into(),
            threads: None,
            token: None,
            cache: None,
            tls_ca: None,
            tls_domain: None,
            give_up_after: 0,
            chunk_bytes: MAX_CHUNK_BYTES,
            name: None,
        }
    }
}

/// Test hooks, from `SWEEP_FAULT` (comma-separated): `delay_submit_ms=N`
/// waits before each upload; `exit_after_chunks=N` exits the process (as a
/// crash would) after sending N data chunks of an upload.
#[derive(Clone, Debug, Default)]
pub struct Fault {
    pub delay_submit_ms: u64,
    pub exit_after_chunks: Option<usize>,
}

impl Fault {
    pub fn from_env() -> Fault {
        let mut f = Fault::default();
        for part in std::env::var("SWEEP_FAULT").unwrap_or_default().split(',') {
            match part.split_once('=') {
                Some(("delay_submit_ms", v)) => f.delay_submit_ms = v.parse().unwrap_or(0),
                Some(("exit_after_chunks", v)) => f.exit_after_chunks = v.parse().ok(),
                _ => {}
            }
        }
        f
    }
}

pub fn default_cache() -> PathBuf {
    if let Some(p) = std::env::var_os("SWEEP_CACHE") {
        return PathBuf::from(p);
    }
    if let Some(p) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(p).join("sweep");
    }
    if let Some(h) = std::env::var_os("HOME") {
        return PathBuf::from(h).join(".cache").join("sweep");
    }
    std::env::temp_dir().join("sweep-cache")
}

/// A channel to the coordinator, with the token/version interceptor.
pub async fn connect(host: &str, token: Option<&str>, tls_ca: Option<&PathBuf>, tls_domain: Option<&str>) -> Result<Chan> {
    let mut ep = Endpoint::from_shared(host.to_string())
        .map_err(|e| anyhow!("--host '{host}': {e}"))?
        .connect_timeout(Duration::from_secs(5))
        .http2_keep_alive_interval(Duration::from_secs(30))
        .keep_alive_timeout(Duration::from_secs(10))
        .keep_alive_while_idle(true)
        .tcp_nodelay(true);
    if host.starts_with("https://") || tls_ca.is_some() {
        let mut tls = ClientTlsConfig::new();
        if let Some(ca) = tls_ca {
            let pem = std::fs::read(ca).with_context(|| format!("{}: cannot read the CA certificate", ca.display()))?;
            tls = tls.ca_certificate(Certificate::from_pem(pem));
        }
        if let Some(d) = tls_domain {
            tls = tls.domain_name(d.to_string());
        }
        ep = ep.tls_config(tls).context("TLS configuration")?;
    }
    let ch = ep.connect().await.with_context(|| format!("cannot reach the coordinator at {host}"))?;
    let meta = ClientMeta::new(token).map_err(|e| anyhow!("{e}"))?;
    Ok(InterceptedService::new(ch, meta))
}

pub fn coordinator_client(ch: Chan) -> Client {
    CoordinatorClient::new(ch).max_decoding_message_size(MAX_MESSAGE_BYTES).max_encoding_message_size(MAX_MESSAGE_BYTES)
}
pub fn control_client(ch: Chan) -> ControlClient {
    pb::control_client::ControlClient::new(ch)
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES)
}

struct Backoff {
    next: Duration,
    cap: Duration,
}
impl Backoff {
    fn new() -> Self {
        Backoff { next: Duration::from_millis(100), cap: Duration::from_secs(5) }
    }
    fn step(&mut self) -> Duration {
        let d = self.next;
        self.next = (self.next * 2).min(self.cap);
        // A little jitter so that a restarted coordinator is not hit by every worker at once.
        let j = (std::process::id() as u64 * 7919 + Instant::now().elapsed().subsec_nanos() as u64) % 100;
        d + Duration::from_millis(j)
    }
    fn reset(&mut self) {
        self.next = Duration::from_millis(100);
    }
}

/// A finished result waiting for the coordinator's answer.
struct Outbox {
    key: pb::TaskKey,
    lease: pb::Lease,
    job_digest: Vec<u8>,
    /// The grant's tag: lets the result count after a coordinator restart.
    lease_tag: Vec<u8>,
    stats: pb::TaskStats,
    data: Arc<Vec<u8>>,
    width: u32,
    height: u32,
}

enum SessionEnd {
    /// The job is done, or we were asked to stop: leave.
    Leave,
    /// Lost the coordinator (or it forgot us): register again.
    Reconnect,
}

struct Loaded {
    job_digest: Vec<u8>,
    world: Arc<World>,
    integrator: Arc<dyn Integrator>,
}

/// What a run did (for the embedded mode and tests).
#[derive(Clone, Debug, Default)]
pub struct JoinReport {
    pub tasks_rendered: u64,
    pub committed: u64,
    pub duplicates: u64,
    pub refused: u64,
}

pub struct Worker {
    args: JoinArgs,
    fault: Fault,
    pool: Arc<rayon::ThreadPool>,
    threads: usize,
    loaded: Option<Loaded>,
    outbox: Option<Outbox>,
    stop: watch::Receiver<bool>,
    pub report: JoinReport,
}

fn stopping(stop: &watch::Receiver<bool>) -> bool {
    *stop.borrow()
}

impl Worker {
    pub fn new(args: JoinArgs, stop: watch::Receiver<bool>) -> Result<Worker> {
        let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("render-{i}"))
            .build()
            .context("cannot start render threads")?;
        Ok(Worker { args, fault: Fault::from_env(), pool: Arc::new(pool), threads, loaded: None, outbox: None, stop, report: JoinReport::default() })
    }

    /// Work until the job is done (Ok) or a fatal error (wrong token, other
    /// protocol version, no coordinator within --give-up-after).
    pub async fn run(&mut self) -> Result<JoinReport> {
        let mut backoff = Backoff::new();
        let mut unreachable_since: Option<Instant> = None;
        loop {
            if stopping(&self.stop) && self.outbox.is_none() {
                return Ok(self.report.clone());
            }
            let ch = match connect(&self.args.host, self.args.token.as_deref(), self.args.tls_ca.as_ref(), self.args.tls_domain.as_deref()).await {
                Ok(c) => c,
                Err(e) => {
                    let since = *unreachable_since.get_or_insert_with(Instant::now);
                    if self.args.give_up_after > 0 && since.elapsed() > Duration::from_secs(self.args.give_up_after) {
                        bail!("{e:#} (gave up after {} s)", self.args.give_up_after);
                    }
                    tracing::warn!("{e:#}; retrying");
                    self.sleep(backoff.step()).await;
                    continue;
                }
            };
            let mut client = coordinator_client(ch);
            let host = self.args.name.clone().unwrap_or_else(hostname);
            let reg = client
                .register(pb::RegisterRequest {
                    protocol_version: PROTOCOL_VERSION,
                    worker_version: env!("CARGO_PKG_VERSION").into(),
                    hostname: host,
                    threads: self.threads as u32,
                })
                .await;
            let reg = match reg {
                Ok(r) => r.into_inner(),
                Err(s) => {
                    let e = ApiError::from(&s);
                    if matches!(e, ApiError::Unauthenticated(_) | ApiError::Version { .. }) {
                        bail!("the coordinator refused this worker: {} ({:?})", s.message(), s.code());
                    }
                    if matches!(e, ApiError::Preparing(_)) {
                        // Every PMC-ER job starts this way: not a warning.
                        tracing::info!("register: {}; waiting", s.message());
                    } else {
                        tracing::warn!("register: {}; retrying", s.message());
                    }
                    self.sleep(backoff.step()).await;
                    continue;
                }
            };
            unreachable_since = None;
            backoff.reset();
            let job = reg.job.ok_or_else(|| anyhow!("the coordinator sent no job"))?;
            tracing::info!(worker = reg.worker_id, "joined {}", self.args.host);
            if let Err(e) = self.load(&mut client, &job).await {
                tracing::error!("cannot prepare the scene: {e:#}");
                self.sleep(backoff.step()).await;
                continue;
            }
            match self.session(client, reg.worker_id, &job).await? {
                SessionEnd::Leave => return Ok(self.report.clone()),
                SessionEnd::Reconnect => {
                    self.sleep(backoff.step()).await;
                }
            }
        }
    }

    async fn sleep(&mut self, d: Duration) {
        let mut stop = self.stop.clone();
        tokio::select! {
            _ = tokio::time::sleep(d) => {},
            _ = stop.changed() => {},
        }
    }

    /// Fetch (or find in the cache) the scene and the preprocess, and build the world.
    async fn load(&mut self, client: &mut Client, job: &pb::JobInfo) -> Result<()> {
        if self.loaded.as_ref().is_some_and(|l| l.job_digest == job.job_digest) {
            return Ok(());
        }
        let settings: RenderSettings = serde_json::from_str(&job.settings_json).context("the coordinator sent unreadable settings")?;
        let digest = codec_hex(&job.scene_digest);
        let cache = self.args.cache.clone().unwrap_or_else(default_cache);
        let dir = cache.join("scenes").join(&digest);
        let marker = dir.join(".complete");
        if !marker.exists() {
            let t = Instant::now();
            let bytes = fetch_blob(client, &job.scene_digest, "scene").await?;
            let bundle = sweep_proto::bundle::Bundle::decode(&bytes)?;
            let tmp = cache.join("scenes").join(format!(".{digest}.{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&tmp);
            bundle.unpack(&tmp)?;
            std::fs::write(tmp.join(".complete"), b"")?;
            if std::fs::rename(&tmp, &dir).is_err() {
                // Another worker sharing the cache got there first.
                let _ = std::fs::remove_dir_all(&tmp);
            }
            tracing::info!(bytes = bytes.len(), ms = t.elapsed().as_millis() as u64, "scene fetched into {}", dir.display());
        }
        let scene_path = dir.join(sweep_proto::bundle::safe_relative(&job.scene_name).ok_or_else(|| anyhow!("bad scene name"))?);
        let jd = job.job_digest.clone();
        // The coordinator ran the preprocess once for the job; fetch it (or
        // find it in the cache) instead of running it again on every worker.
        let pre_bytes = if job.preprocess_digest.is_empty() {
            None
        } else {
            let pdir = cache.join("preprocess");
            let file = pdir.join(format!("{}.bin", codec_hex(&job.preprocess_digest)));
            match std::fs::read(&file) {
                Ok(b) if codec::sha256(&b)[..] == job.preprocess_digest[..] => Some(b),
                _ => {
                    let t = Instant::now();
                    let b = fetch_blob(client, &job.preprocess_digest, "preprocess").await?;
                    std::fs::create_dir_all(&pdir)?;
                    sweep_film::io::write_bytes(&file, &b)?;
                    tracing::info!(bytes = b.len(), ms = t.elapsed().as_millis() as u64, "preprocess fetched");
                    Some(b)
                }
            }
        };
        let (world, integrator) = tokio::task::spawn_blocking(move || -> Result<(World, Arc<dyn Integrator>)> {
            let scene = sweep_scene::load(&scene_path)?;
            let world = World::new(Arc::new(scene), settings);
            let integrator = sweep_integrators::for_settings(&world.settings);
            if let Some(b) = pre_bytes {
                integrator
                    .install_prepared(&world, &b)
                    .map_err(|e| anyhow!("the coordinator's preprocess does not fit its job: {e}"))?;
            }
            Ok((world, integrator))
        })
        .await??;
        self.loaded = Some(Loaded { job_digest: jd, world: Arc::new(world), integrator });
        Ok(())
    }

    async fn session(&mut self, mut client: Client, id: u64, job: &pb::JobInfo) -> Result<SessionEnd> {
        let held: Arc<Mutex<Vec<pb::HeldLease>>> = Arc::new(Mutex::new(Vec::new()));
        let done = Arc::new(AtomicBool::new(false));
        let lost = Arc::new(AtomicBool::new(false));
        let hb = {
            let (mut c, held, done, lost) = (client.clone(), held.clone(), done.clone(), lost.clone());
            let every = Duration::from_millis(job.heartbeat_ms.max(10) as u64);
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(every).await;
                    let leases = held.lock().map(|h| h.clone()).unwrap_or_default();
                    match c.heartbeat(pb::HeartbeatRequest { worker_id: id, leases }).await {
                        Ok(r) => {
                            let r = r.into_inner();
                            for rv in r.revoked {
                                tracing::warn!(key = ?rv.key, "lease revoked by the coordinator");
                            }
                            if r.done {
                                done.store(true, Ordering::SeqCst);
                            }
                        }
                        Err(s) if matches!(ApiError::from(&s), ApiError::UnknownWorker(_)) => lost.store(true, Ordering::SeqCst),
                        Err(_) => {}
                    }
                }
            })
        };
        let r = self.session_loop(&mut client, id, job, &held, &done, &lost).await;
        hb.abort();
        r
    }

    async fn session_loop(
        &mut self,
        client: &mut Client,
        id: u64,
        job: &pb::JobInfo,
        held: &Arc<Mutex<Vec<pb::HeldLease>>>,
        done: &Arc<AtomicBool>,
        lost: &Arc<AtomicBool>,
    ) -> Result<SessionEnd> {
        let chunk = self.args.chunk_bytes.clamp(1, (job.max_chunk_bytes as usize).clamp(1, MAX_CHUNK_BYTES));
        loop {
            if let Some(ob) = &self.outbox {
                match self.submit(client, id, ob, chunk).await {
                    Ok(r) => {
                        if r.committed {
                            self.report.committed += 1;
                        } else {
                            self.report.duplicates += 1;
                        }
                        let lease = ob.lease;
                        if let Ok(mut h) = held.lock() {
                            h.retain(|l| l.lease != Some(lease));
                        }
                        self.outbox = None;
                    }
                    Err(e) => match e {
                        ApiError::StaleLease(_) | ApiError::Invalid(_) | ApiError::DataLoss(_) | ApiError::NotFound(_) => {
                            tracing::warn!("result refused: {e}; dropping it");
                            self.report.refused += 1;
                            let lease = ob.lease;
                            if let Ok(mut h) = held.lock() {
                                h.retain(|l| l.lease != Some(lease));
                            }
                            self.outbox = None;
                        }
                        ApiError::UnknownWorker(_) => return Ok(SessionEnd::Reconnect),
                        ApiError::Busy { retry_after_ms } => {
                            self.sleep(Duration::from_millis(retry_after_ms as u64)).await;
                            continue;
                        }
                        ApiError::Unauthenticated(m) => bail!("the coordinator refused this worker: {m}"),
                        other => {
                            tracing::warn!("submit: {other}; will retry");
                            return Ok(SessionEnd::Reconnect);
                        }
                    },
                }
            }
            if stopping(&self.stop) || done.load(Ordering::SeqCst) {
                let _ = client.deregister(pb::DeregisterRequest { worker_id: id }).await;
                return Ok(SessionEnd::Leave);
            }
            if lost.load(Ordering::SeqCst) {
                return Ok(SessionEnd::Reconnect);
            }
            let mut stop = self.stop.clone();
            let resp = tokio::select! {
                r = client.lease_task(pb::LeaseTaskRequest { worker_id: id, wait_ms: 10_000 }) => r,
                _ = stop.changed() => continue,
            };
            let resp = match resp {
                Ok(r) => r.into_inner(),
                Err(s) => {
                    let e = ApiError::from(&s);
                    if let ApiError::Unauthenticated(m) = e {
                        bail!("the coordinator refused this worker: {m}");
                    }
                    tracing::warn!("lease: {}; reconnecting", s.message());
                    return Ok(SessionEnd::Reconnect);
                }
            };
            match resp.outcome {
                Some(Outcome::Task(g)) => {
                    if g.job_digest != job.job_digest {
                        return Ok(SessionEnd::Reconnect);
                    }
                    let (Some(key), Some(lease)) = (g.key, g.lease) else { continue };
                    if let Ok(mut h) = held.lock() {
                        h.push(pb::HeldLease { key: Some(key), lease: Some(lease) });
                    }
                    let loaded = self.loaded.as_ref().expect("loaded before the session");
                    let (world, integrator) = (loaded.world.clone(), loaded.integrator.clone());
                    let pool = self.pool.clone();
                    let k = sweep_core::TaskKey { iteration: key.iteration, frame: key.frame };
                    tracing::debug!(iteration = k.iteration, frame = k.frame, "rendering");
                    let render = tokio::task::spawn_blocking(move || pool.install(|| integrator.run_task(&world, k)));
                    let mut render = render;
                    let r = loop {
                        tokio::select! {
                            r = &mut render => break r,
                            _ = tokio::time::sleep(Duration::from_millis(50)) => {
                                if done.load(Ordering::SeqCst) {
                                    // The job finished without us: no point in finishing this task.
                                    let _ = client.deregister(pb::DeregisterRequest { worker_id: id }).await;
                                    return Ok(SessionEnd::Leave);
                                }
                            }
                        }
                    };
                    let r = match r {
                        Ok(r) => r,
                        Err(e) => {
                            let msg = format!("task panicked: {e}");
                            tracing::error!(iteration = k.iteration, frame = k.frame, "{msg}");
                            let _ = client.report_failure(pb::ReportFailureRequest { worker_id: id, key: Some(key), lease: Some(lease), error: msg }).await;
                            if let Ok(mut h) = held.lock() {
                                h.retain(|l| l.lease != Some(lease));
                            }
                            continue;
                        }
                    };
                    self.report.tasks_rendered += 1;
                    self.outbox = Some(Outbox {
                        key,
                        lease,
                        job_digest: g.job_digest.clone(),
                        lease_tag: g.lease_tag.clone(),
                        stats: pb::TaskStats { samples: r.stats.samples, rays: r.stats.rays, non_finite: r.stats.non_finite, seconds: r.stats.seconds },
                        data: Arc::new(postcard::to_stdvec(&r).context("cannot encode a result")?),
                        width: r.buffer.width,
                        height: r.buffer.height,
                    });
                    if self.fault.delay_submit_ms > 0 {
                        tokio::time::sleep(Duration::from_millis(self.fault.delay_submit_ms)).await;
                    }
                }
                Some(Outcome::RetryAfterMs(ms)) => self.sleep(Duration::from_millis((ms as u64).clamp(10, 2000))).await,
                Some(Outcome::Done(_)) => {
                    let _ = client.deregister(pb::DeregisterRequest { worker_id: id }).await;
                    tracing::info!("the job is done");
                    return Ok(SessionEnd::Leave);
                }
                Some(Outcome::Held(reason)) => {
                    tracing::warn!("job on hold: {reason}");
                    self.sleep(Duration::from_millis(job.heartbeat_ms.max(100) as u64)).await;
                }
                None => {}
            }
        }
    }

    async fn submit(&self, client: &mut Client, id: u64, ob: &Outbox, chunk: usize) -> Result<pb::SubmitResultResponse, ApiError> {
        let header = pb::ResultHeader {
            worker_id: id,
            key: Some(ob.key),
            lease: Some(ob.lease),
            job_digest: ob.job_digest.clone(),
            width: ob.width,
            height: ob.height,
            codec: CODEC_TASK_RESULT.into(),
            total_bytes: ob.data.len() as u64,
            stats: Some(ob.stats),
            lease_tag: ob.lease_tag.clone(),
        };
        let msgs = codec::result_messages(header, &ob.data, chunk);
        let r = if let Some(n) = self.fault.exit_after_chunks {
            let (tx, rx) = tokio::sync::mpsc::channel(4);
            tokio::spawn(async move {
                for (i, m) in msgs.into_iter().enumerate() {
                    if i > n {
                        tokio::time::sleep(Duration::from_millis(300)).await;
                        eprintln!("SWEEP_FAULT: exiting mid-upload after {n} chunk(s)");
                        std::process::exit(3);
                    }
                    if tx.send(m).await.is_err() {
                        return;
                    }
                }
            });
            client.submit_result(tokio_stream::wrappers::ReceiverStream::new(rx)).await
        } else {
            client.submit_result(tokio_stream::iter(msgs)).await
        };
        r.map(|r| r.into_inner()).map_err(|s| ApiError::from(&s))
    }
}

fn codec_hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

pub fn hostname() -> String {
    std::env::var("HOSTNAME")
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| std::fs::read_to_string("/etc/hostname").ok().map(|s| s.trim().to_string()))
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "worker".into())
}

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

/// A content-addressed download: chunks in order, checked against the digest.
async fn fetch_blob(client: &mut Client, digest: &[u8], what: &str) -> Result<Vec<u8>> {
    let mut s = client.fetch_blob(pb::FetchBlobRequest { digest: digest.to_vec() }).await?.into_inner();
    let mut bytes = Vec::new();
    while let Some(c) = s.message().await? {
        if c.offset != bytes.len() as u64 {
            bail!("{what} download out of order");
        }
        bytes.extend_from_slice(&c.data);
    }
    if codec::sha256(&bytes)[..] != digest[..] {
        bail!("{what} download does not match its digest");
    }
    Ok(bytes)
}
