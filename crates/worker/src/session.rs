//! The worker's life with one coordinator: register, load the job, then
//! the session loop (lease a task and render it with every thread; while
//! it renders, upload what the outbox holds and lease and start a second
//! render task; keep each result in the outbox) beside a heartbeat
//! that renews the leases it holds; reconnect with backoff when the
//! coordinator is lost, leave when the job is done or on a stop signal.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use sweep_proto::pb::{self, lease_task_response::Outcome};
use sweep_proto::{ApiError, MAX_CHUNK_BYTES, PROTOCOL_VERSION};
use tokio::sync::watch;

use crate::args::{JoinArgs, default_cache, hostname};
use crate::cache::{self, Loaded};
use crate::connect::{Backoff, Client, connect, coordinator_client};
use crate::fault::Fault;
use crate::upload::Outbox;

/// What a grant made: a render task's result, or a preprocess part's
/// wire form and the seconds it took.
enum Work {
    Task(Box<sweep_core::TaskResult>),
    Part(Vec<u8>, f64),
}

enum SessionEnd {
    /// The job is done, or we were asked to stop: leave.
    Leave,
    /// Lost the coordinator (or it forgot us): register again.
    Reconnect,
}

/// What a run did (for the embedded mode and tests).
#[derive(Clone, Debug, Default)]
pub struct JoinReport {
    /// Tasks this worker rendered.
    pub tasks_rendered: u64,
    /// Results the coordinator committed.
    pub committed: u64,
    /// Results it acknowledged as already committed.
    pub duplicates: u64,
    /// Results it refused (late lease, invalid).
    pub refused: u64,
}

/// A worker: its flags, render threads, the job it has loaded, the result
/// it has not yet delivered, and what it has done so far.
pub struct Worker {
    args: JoinArgs,
    fault: Fault,
    pool: Arc<rayon::ThreadPool>,
    threads: usize,
    loaded: Option<Loaded>,
    /// Results not yet answered, oldest first (two at most: one waits
    /// while the next renders).
    outbox: std::collections::VecDeque<Outbox>,
    stop: watch::Receiver<bool>,
    /// What it has done so far.
    pub report: JoinReport,
}

fn stopping(stop: &watch::Receiver<bool>) -> bool {
    *stop.borrow()
}

impl Worker {
    /// A worker with `args`, its render threads started; it stops (after
    /// the tasks it is rendering) once `stop` turns true.
    pub fn new(args: JoinArgs, stop: watch::Receiver<bool>) -> Result<Worker> {
        let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("render-{i}"))
            .build()
            .context("cannot start render threads")?;
        Ok(Worker { args, fault: Fault::from_env(), pool: Arc::new(pool), threads, loaded: None, outbox: Default::default(), stop, report: JoinReport::default() })
    }

    /// Work until the job is done (Ok) or a fatal error (wrong token, other
    /// protocol version, no coordinator within --give-up-after).
    pub async fn run(&mut self) -> Result<JoinReport> {
        let mut backoff = Backoff::new();
        let mut unreachable_since: Option<Instant> = None;
        loop {
            if stopping(&self.stop) && self.outbox.is_empty() {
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

    /// Fetch the job's scene and prepared state unless this job's are loaded.
    async fn load(&mut self, client: &mut Client, job: &pb::JobInfo) -> Result<()> {
        if self.loaded.as_ref().is_some_and(|l| l.job_digest == job.job_digest) {
            return Ok(());
        }
        let cache = self.args.cache.clone().unwrap_or_else(default_cache);
        self.loaded = Some(cache::load(client, job, &cache).await?);
        Ok(())
    }

    async fn sleep(&mut self, d: Duration) {
        let mut stop = self.stop.clone();
        tokio::select! {
            _ = tokio::time::sleep(d) => {},
            _ = stop.changed() => {},
        }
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
        held: &Held,
        done: &Arc<AtomicBool>,
        lost: &Arc<AtomicBool>,
    ) -> Result<SessionEnd> {
        let chunk = self.args.chunk_bytes.clamp(1, (job.max_chunk_bytes as usize).clamp(1, MAX_CHUNK_BYTES));
        // Pipelining: up to two render tasks at once on the one thread
        // pool, and while they do, finished results upload and the next
        // task is leased (without waiting). So the render threads neither
        // idle through encode, upload and lease, nor through the tail of a
        // task where one thread still works on its last rows; measured in
        // docs/benchmarks.md §13.
        let mut running: std::collections::VecDeque<Running> = Default::default();
        loop {
            if running.is_empty() {
                // Nothing renders: deliver what is waiting, then lease (waiting for work).
                match self.flush(client, id, chunk, held).await? {
                    Flushed::All => {}
                    Flushed::Busy(ms) => {
                        self.sleep(Duration::from_millis(ms)).await;
                        continue;
                    }
                    Flushed::Reconnect => return Ok(SessionEnd::Reconnect),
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
                        if let ApiError::Unauthenticated(m) = ApiError::from(&s) {
                            bail!("the coordinator refused this worker: {m}");
                        }
                        tracing::warn!("lease: {}; reconnecting", s.message());
                        return Ok(SessionEnd::Reconnect);
                    }
                };
                let l = match resp.outcome {
                    Some(Outcome::Task(g)) => match Leased::new(g, job, held) {
                        Granted::Task(l) => l,
                        Granted::OtherJob => return Ok(SessionEnd::Reconnect),
                        Granted::NoTask => continue,
                    },
                    Some(Outcome::RetryAfterMs(ms)) => {
                        self.sleep(Duration::from_millis((ms as u64).clamp(10, 2000))).await;
                        continue;
                    }
                    Some(Outcome::Done(_)) => {
                        let _ = client.deregister(pb::DeregisterRequest { worker_id: id }).await;
                        tracing::info!("the job is done");
                        return Ok(SessionEnd::Leave);
                    }
                    Some(Outcome::Held(reason)) => {
                        tracing::warn!("job on hold: {reason}");
                        self.sleep(Duration::from_millis(job.heartbeat_ms.max(100) as u64)).await;
                        continue;
                    }
                    None => continue,
                };
                match self.start(client, l).await {
                    Some(r) => running.push_back(r),
                    None => return Ok(SessionEnd::Reconnect),
                }
            }
            // Tasks render: upload what waits and start a second one meanwhile.
            let mut reconnect = false;
            match self.flush(client, id, chunk, held).await? {
                // Busy: the results wait for the next turn; the renders go on.
                Flushed::All | Flushed::Busy(_) => {}
                Flushed::Reconnect => reconnect = true,
            }
            // Preprocess parts run one at a time: each reports its own wall
            // seconds, and the preprocess's time is their sum (preprocess.rs),
            // which two overlapping parts would overstate.
            let alone = running.iter().any(|r| r.l.prep);
            if !reconnect && !alone && running.len() < 2 && !stopping(&self.stop) && !done.load(Ordering::SeqCst) && !lost.load(Ordering::SeqCst) {
                // Never wait here: a lease that blocks could outlive the
                // render, and the result that would unblock it would wait.
                if let Ok(r) = client.lease_task(pb::LeaseTaskRequest { worker_id: id, wait_ms: 0 }).await {
                    match r.into_inner().outcome {
                        Some(Outcome::Task(g)) => match Leased::new(g, job, held) {
                            Granted::Task(l) => match self.start(client, l).await {
                                Some(r) => running.push_back(r),
                                None => reconnect = true,
                            },
                            Granted::OtherJob => reconnect = true,
                            Granted::NoTask => {}
                        },
                        Some(Outcome::Done(_)) => done.store(true, Ordering::SeqCst),
                        _ => {}
                    }
                }
            }
            let Some(Running { l, mut render }) = running.pop_front() else { continue };
            let r = loop {
                tokio::select! {
                    r = &mut render => break r,
                    _ = tokio::time::sleep(Duration::from_millis(50)) => {
                        if done.load(Ordering::SeqCst) {
                            // The job finished without us: no point in finishing these tasks.
                            let _ = client.deregister(pb::DeregisterRequest { worker_id: id }).await;
                            return Ok(SessionEnd::Leave);
                        }
                    }
                }
            };
            let k: sweep_core::TaskKey = l.key.into();
            let r = r.unwrap_or_else(|e| Err(format!("{} panicked: {e}", if l.prep { "preprocess part" } else { "task" })));
            match r {
                Ok(w) => {
                    self.report.tasks_rendered += 1;
                    let ob = self.encode(&l, w).await?;
                    self.outbox.push_back(ob);
                    if self.fault.delay_submit_ms > 0 {
                        tokio::time::sleep(Duration::from_millis(self.fault.delay_submit_ms)).await;
                    }
                }
                Err(msg) => {
                    tracing::error!(iteration = k.iteration, frame = k.frame, "{msg}");
                    let failed = pb::ReportFailureRequest { worker_id: id, key: Some(l.key), lease: Some(l.lease), error: msg, preparation: l.prep };
                    let _ = client.report_failure(failed).await;
                    release(held, l.lease);
                }
            }
            if reconnect {
                // Keep what the other render makes: its result uploads after
                // the reconnect, under its lease's tag (as the outbox does).
                while let Some(r) = running.pop_front() {
                    self.finish_orphan(r).await?;
                }
                return Ok(SessionEnd::Reconnect);
            }
        }
    }

    /// Upload the waiting results in order, until one is not answered.
    async fn flush(&mut self, client: &mut Client, id: u64, chunk: usize, held: &Held) -> Result<Flushed> {
        while let Some(ob) = self.outbox.front() {
            let lease = ob.lease;
            match ob.submit(client, id, chunk, &self.fault).await {
                Ok(r) => {
                    if r.committed {
                        self.report.committed += 1;
                    } else {
                        self.report.duplicates += 1;
                    }
                    release(held, lease);
                    self.outbox.pop_front();
                }
                Err(e) => match e {
                    ApiError::StaleLease(_) | ApiError::Invalid(_) | ApiError::DataLoss(_) | ApiError::NotFound(_) => {
                        tracing::warn!("result refused: {e}; dropping it");
                        self.report.refused += 1;
                        release(held, ob.lease);
                        self.outbox.pop_front();
                    }
                    ApiError::UnknownWorker(_) => return Ok(Flushed::Reconnect),
                    ApiError::Busy { retry_after_ms } => return Ok(Flushed::Busy(retry_after_ms as u64)),
                    ApiError::Unauthenticated(m) => bail!("the coordinator refused this worker: {m}"),
                    other => {
                        tracing::warn!("submit: {other}; will retry");
                        return Ok(Flushed::Reconnect);
                    }
                },
            }
        }
        Ok(Flushed::All)
    }

    /// Start rendering `l` on the render threads (installing the job's
    /// preprocess first if a render task needs it); `None`: reconnect.
    async fn start(&mut self, client: &mut Client, l: Leased) -> Option<Running> {
        let loaded = self.loaded.as_mut().expect("loaded before the session");
        if !l.prep {
            // A render task names the assembled preprocess (farmed
            // out, it did not exist when this worker joined).
            if let Err(e) = loaded.ensure_prepared(client, &l.g.preprocess_digest).await {
                tracing::warn!("cannot install the job's preprocess: {e:#}; reconnecting");
                return None;
            }
        }
        let (world, integrator) = (loaded.world.clone(), loaded.integrator.clone());
        let pool = self.pool.clone();
        let k: sweep_core::TaskKey = l.key.into();
        let prep = l.prep;
        if prep {
            tracing::debug!(frame = k.frame, "running a preprocess part");
        } else {
            tracing::debug!(iteration = k.iteration, frame = k.frame, "rendering");
        }
        let render = tokio::task::spawn_blocking(move || {
            pool.install(|| {
                let t = Instant::now();
                if prep {
                    integrator
                        .prepare_part(&world, k.frame)
                        .map(|b| Work::Part(b, t.elapsed().as_secs_f64()))
                        .map_err(|e| format!("preprocess part failed: {e}"))
                } else {
                    Ok(Work::Task(Box::new(integrator.run_task(&world, k))))
                }
            })
        });
        Some(Running { l, render })
    }

    /// Wait for a render begun before a reconnect and keep its result.
    async fn finish_orphan(&mut self, r: Running) -> Result<()> {
        if let Ok(Ok(w)) = r.render.await {
            self.report.tasks_rendered += 1;
            let ob = self.encode(&r.l, w).await?;
            self.outbox.push_back(ob);
        }
        Ok(())
    }

    /// The result `w` of `l` encoded for upload (off the async threads).
    async fn encode(&self, l: &Leased, w: Work) -> Result<Outbox> {
        let (width, height) = self.loaded.as_ref().map_or((0, 0), |x| (x.world.settings.width, x.world.settings.height));
        let g = l.g.clone();
        let (key, lease) = (l.key, l.lease);
        tokio::task::spawn_blocking(move || match w {
            Work::Task(r) => Outbox::new(key, lease, &g, &r),
            Work::Part(bytes, seconds) => Ok(Outbox::part(key, lease, &g, bytes, seconds, width, height)),
        })
        .await
        .map_err(|e| anyhow!("encoding a result panicked: {e}"))?
    }
}

type Held = Arc<Mutex<Vec<pb::HeldLease>>>;

/// What the session's upload loop ended with.
enum Flushed {
    /// Every waiting result is answered.
    All,
    /// The coordinator asked to wait this long, ms.
    Busy(u64),
    /// The coordinator is lost or forgot us.
    Reconnect,
}

/// A task leased (its grant), renewed by the heartbeat until its result is answered.
struct Leased {
    g: pb::TaskGrant,
    key: pb::TaskKey,
    lease: pb::Lease,
    prep: bool,
}

/// What a task grant is to this session.
enum Granted {
    /// A task of this job, now renewed by the heartbeat.
    Task(Leased),
    /// Another job's: the coordinator changed jobs (reconnect).
    OtherJob,
    /// A grant naming no task (ignored).
    NoTask,
}

impl Leased {
    /// The grant `g` as a lease the heartbeat renews, if it is one of this job's.
    fn new(g: pb::TaskGrant, job: &pb::JobInfo, held: &Held) -> Granted {
        if g.job_digest != job.job_digest {
            return Granted::OtherJob;
        }
        let (Some(key), Some(lease)) = (g.key, g.lease) else { return Granted::NoTask };
        let prep = g.preparation;
        if let Ok(mut h) = held.lock() {
            h.push(pb::HeldLease { key: Some(key), lease: Some(lease), preparation: prep });
        }
        Granted::Task(Leased { g, key, lease, prep })
    }
}

/// A task on the render threads.
struct Running {
    l: Leased,
    render: tokio::task::JoinHandle<std::result::Result<Work, String>>,
}

/// Stop renewing `lease` (its result is answered, or it failed).
fn release(held: &Held, lease: pb::Lease) {
    if let Ok(mut h) = held.lock() {
        h.retain(|l| l.lease != Some(lease));
    }
}
