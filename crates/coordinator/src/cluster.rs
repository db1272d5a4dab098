//! The coordinator's service: the job's shared state, the gRPC handlers
//! (worker-facing `Coordinator`, operator-facing `Control`), the lease
//! sweeper and the merger thread.
//!
//! The commit path of a result: stream checks (header, chunk order, CRC-32
//! per chunk, size, SHA-256 of the whole, dimensions, finite values) → the
//! ledger's verdict under the store lock → result file renamed into place →
//! `Committed` appended to the journal and fsynced → the scheduler commits
//! → reply. The merger thread then folds results into each frame strictly
//! in iteration order and rewrites that frame's EXR/PNG and snapshot.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::SyncSender;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use sweep_film::FrameBuffer;
use sweep_job::journal::Record;
use sweep_job::{Grant, Scheduler, Submit, TaskKey};
use sweep_proto::pb::{self, result_chunk::Part};
use sweep_proto::{ApiError, MAX_CHUNK_BYTES, PROTOCOL_VERSION, codec};
use sweep_core::{Integrator, RenderSettings, TaskResult, World};
use sweep_scene::Scene;
use tokio::sync::{Notify, Semaphore, watch};
use tokio_stream::Stream;
use tonic::{Request, Response, Status, Streaming};

use crate::embedded::{FrameReport, RenderReport};
use crate::journal::{self, Store};

#[derive(Clone, Debug)]
pub struct ServeConfig {
    pub heartbeat_ms: u64,
    pub lease_ms: u64,
    pub backoff_base_ms: u64,
    pub backoff_cap_ms: u64,
    /// The worker token (None: no token, loopback only).
    pub token: Option<String>,
    /// The operator token: Cancel (cancel, hold, release). Without one, and
    /// with a worker token, those actions are refused.
    pub operator_token: Option<String>,
    /// Concurrent uploads receiving data; past this a SubmitResult gets RESOURCE_EXHAUSTED.
    pub max_uploads: usize,
    /// Open connections at most (conn.rs).
    pub max_connections: usize,
    /// A connection's first bytes within this; then a byte at least this often (conn.rs).
    pub handshake_ms: u64,
    pub conn_idle_ms: u64,
    /// A result stream's next message within this, the whole stream within the total.
    pub upload_idle_ms: u64,
    pub upload_total_ms: u64,
    /// Worker records kept for the status (departed ones pruned first).
    pub max_workers: usize,
    /// How long `serve` waits after the last frame for workers to hear "done".
    pub linger_ms: u64,
}

impl Default for ServeConfig {
    fn default() -> Self {
        ServeConfig {
            heartbeat_ms: 1000,
            lease_ms: 3000,
            backoff_base_ms: 500,
            backoff_cap_ms: 30_000,
            token: None,
            operator_token: None,
            max_uploads: 64,
            max_connections: crate::limits::MAX_CONNECTIONS,
            handshake_ms: crate::limits::HANDSHAKE_MS,
            conn_idle_ms: crate::limits::CONNECTION_IDLE_MS,
            upload_idle_ms: crate::limits::UPLOAD_IDLE_MS,
            upload_total_ms: crate::limits::UPLOAD_TOTAL_MS,
            max_workers: crate::limits::MAX_WORKERS,
            linger_ms: 3000,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Done,
    Cancelled,
    Failed(String),
}

#[derive(Clone, Debug)]
pub struct WorkerRec {
    pub hostname: String,
    pub threads: u32,
    pub last_seen: Instant,
    pub left: bool,
    pub busy: bool,
    pub tasks_committed: u64,
    pub samples: u64,
    pub task_seconds: f64,
}

#[derive(Clone, Copy, Debug, Default)]
pub struct FrameState {
    pub merged: u32,
    pub committed: u32,
}

#[derive(Clone, Debug, Default)]
pub struct Metrics {
    pub iterations_merged: u64,
    pub iteration_merge_ms_sum: f64,
    /// Per result: from its arrival to its iteration's frames being written.
    pub merges: u64,
    pub merge_ms_sum: f64,
    pub merge_ms_max: f64,
    pub result_bytes: u64,
    pub results_received: u64,
}

/// A committed result, durable in `results/`: the merger reads it back
/// when its whole iteration is committed.
pub struct MergeItem {
    pub key: TaskKey,
    pub received: Instant,
}

pub enum MergeMsg {
    Item(MergeItem),
    /// Re-check whether the job is complete (after a time budget stopped it).
    Check,
}

/// Everything the handlers share.
pub struct Job {
    pub settings: RenderSettings,
    pub world: Arc<World>,
    /// The job's integrator (its prepared state is computed here and served).
    pub integrator: Arc<dyn Integrator>,
    pub scene: Arc<Scene>,
    pub out: PathBuf,
    pub state_dir: PathBuf,
    pub scene_label: String,
    pub bundle: Arc<Vec<u8>>,
    pub bundle_digest: [u8; 32],
    /// The integrator's prepared state (wire form) and its digest, served to
    /// workers by FetchBlob. Set once by [`Job::run_preprocess`] while the
    /// service already answers; integrators that need none leave it empty.
    pub preprocess: std::sync::OnceLock<(Arc<Vec<u8>>, [u8; 32])>,
    /// True once workers may join: the preprocess is done (or not needed).
    pub ready: watch::Sender<bool>,
    pub scene_name: String,
    pub job_digest: [u8; 32],
    pub cfg: ServeConfig,
    pub epoch: u32,
    pub sched: Mutex<Scheduler>,
    pub workers: Mutex<BTreeMap<u64, WorkerRec>>,
    next_worker: AtomicU64,
    pub wake: Notify,
    pub seq: watch::Sender<u64>,
    pub store: Mutex<Store>,
    pub merge_tx: Mutex<Option<SyncSender<MergeMsg>>>,
    pub frames: Mutex<BTreeMap<u32, FrameState>>,
    pub metrics: Mutex<Metrics>,
    pub started: Instant,
    pub finished: watch::Sender<Option<Outcome>>,
    uploads: Semaphore,
    /// Set while the job folder refuses writes (a full disk): LeaseTask
    /// answers "held" with it, results get RESOURCE_EXHAUSTED (workers keep
    /// them and retry), the status shows it. Cleared by the next write that
    /// succeeds (a commit, the merger, or the sweeper's probe).
    pub disk_error: Mutex<Option<String>>,
    /// Signs every grant (leasetag.rs), so a result survives a restart.
    pub lease_key: crate::leasetag::LeaseKey,
}

/// Results travel as the postcard encoding of `sweep_core::TaskResult`
/// (f64 buffers bit for bit: the coordinator sums exactly what the worker computed).
pub const CODEC_TASK_RESULT: &str = sweep_worker::CODEC_TASK_RESULT;
/// Largest result accepted (the centre frame ±20 frames at 1024² is ~1 GiB; refuse beyond 2 GiB).
pub const MAX_RESULT_BYTES: u64 = 2 << 30;

pub(crate) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Job {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        settings: RenderSettings,
        world: Arc<World>,
        scene: Arc<Scene>,
        out: PathBuf,
        scene_label: String,
        bundle: Vec<u8>,
        scene_name: String,
        cfg: ServeConfig,
        sched: Scheduler,
        store: Store,
        frames: BTreeMap<u32, FrameState>,
        lease_key: crate::leasetag::LeaseKey,
    ) -> Job {
        let bundle_digest = codec::sha256(&bundle);
        let settings_json = serde_json::to_string(&settings).unwrap_or_default();
        let mut jd = bundle_digest.to_vec();
        jd.extend_from_slice(settings_json.as_bytes());
        let job_digest = codec::sha256(&jd);
        let epoch = sched.epoch();
        let integrator = sweep_integrators::for_settings(&settings);
        let ready = watch::channel(!integrator.needs_preparation()).0;
        Job {
            preprocess: std::sync::OnceLock::new(),
            ready,
            state_dir: store.dir().to_path_buf(),
            settings,
            world,
            integrator,
            scene,
            out,
            scene_label,
            bundle: Arc::new(bundle),
            bundle_digest,
            scene_name,
            job_digest,
            uploads: Semaphore::new(cfg.max_uploads.max(1)),
            cfg,
            epoch,
            sched: Mutex::new(sched),
            workers: Mutex::new(BTreeMap::new()),
            next_worker: AtomicU64::new(1),
            wake: Notify::new(),
            seq: watch::channel(0).0,
            store: Mutex::new(store),
            merge_tx: Mutex::new(None),
            frames: Mutex::new(frames),
            metrics: Mutex::new(Metrics::default()),
            started: Instant::now(),
            finished: watch::channel(None).0,
            disk_error: Mutex::new(None),
            lease_key,
        }
    }

    /// A write into the job folder failed: pause commits (not the job's
    /// state: nothing is lost, workers keep their results), say so once.
    pub fn disk_trouble(&self, what: &str, e: &anyhow::Error) {
        let msg = if crate::diskio::chain_is_disk_full(e) {
            format!("disk full: {what}: {e:#}")
        } else {
            format!("cannot write the job folder: {what}: {e:#}")
        };
        let first = {
            let mut d = lock(&self.disk_error);
            let first = d.is_none();
            *d = Some(msg.clone());
            first
        };
        if first {
            tracing::error!("{msg}; commits are paused until a write succeeds (workers keep their results and retry)");
        }
        self.changed();
    }

    /// A write succeeded: commits resume.
    pub fn disk_ok(&self) {
        if lock(&self.disk_error).take().is_some() {
            tracing::info!("the job folder takes writes again: commits resume");
            self.changed();
        }
    }

    /// While writes fail, the sweeper tries a small one (so the job resumes
    /// by itself once space is freed, even when no worker holds a result).
    fn probe_disk(&self) {
        if lock(&self.disk_error).is_none() {
            return;
        }
        let disk = lock(&self.store).disk.clone();
        let p = self.state_dir.join("probe");
        if disk.write_file(&p, &[0u8; 64 << 10]).is_ok() {
            let _ = std::fs::remove_file(&p);
            self.disk_ok();
        }
    }

    /// The tag of a grant (leasetag.rs).
    pub fn lease_tag(&self, key: TaskKey, lease: sweep_job::LeaseId) -> Vec<u8> {
        self.lease_key.tag(&self.job_digest, key, lease)
    }

    /// Whether a result's lease carries this job's valid tag for its key
    /// (then an earlier run's lease counts, and a new worker id of the grantee).
    pub fn verified_grant(&self, key: TaskKey, lease: sweep_job::LeaseId, tag: &[u8]) -> bool {
        lease.epoch <= self.epoch && self.lease_key.verify(&self.job_digest, key, lease, tag)
    }

    /// The integrator's job-wide preparation (PMC-ER: its 16-spp preprocess
    /// of Ẽ, γ_k, R_C2G^k, α), once for the whole job, on the calling thread
    /// (it uses every core through rayon). The service listens meanwhile:
    /// `status` shows "preprocessing" and Register holds workers back until
    /// it is done, so they fetch and build the scene in parallel with it and
    /// start the moment it is ready.
    pub fn run_preprocess(&self) {
        if !self.integrator.needs_preparation() || *self.ready.borrow() {
            return;
        }
        let t = Instant::now();
        tracing::info!(
            target: "sweep::preprocess",
            frames = self.settings.frames().len(),
            integrator = self.integrator.name(),
            "preprocess: preparing the integrator before the first task"
        );
        let bytes = self.integrator.prepare(&self.world);
        let d = codec::sha256(&bytes);
        let _ = self.preprocess.set((Arc::new(bytes), d));
        tracing::info!(
            target: "sweep::preprocess",
            seconds = format!("{:.1}", t.elapsed().as_secs_f64()),
            summary = self.integrator.prepared_summary().map(|p| p.detail).unwrap_or_default(),
            "preprocess done"
        );
        self.ready.send_replace(true);
        self.changed();
    }

    pub fn now_ms(&self) -> u64 {
        self.started.elapsed().as_millis() as u64
    }

    /// Something changed: wake long-polls and dashboards.
    pub fn changed(&self) {
        self.wake.notify_waiters();
        self.seq.send_modify(|s| *s += 1);
    }

    pub fn finish(&self, o: Outcome) {
        self.finished.send_if_modified(|f| {
            if f.is_none() {
                *f = Some(o);
                true
            } else {
                false
            }
        });
        self.changed();
    }

    fn journal(&self, r: Record) {
        let res = lock(&self.store).append(&r);
        match res {
            Ok(()) => {}
            // A full disk loses this bookkeeping record (a hold, a stop, the
            // end): a restart re-derives each of them. Commits are never lost
            // this way: theirs are acknowledged only once appended.
            Err(e) if crate::diskio::chain_is_disk_full(&e) => self.disk_trouble("journal", &e),
            Err(e) => {
                tracing::error!("journal: {e:#}");
                self.finish(Outcome::Failed(format!("cannot write the journal: {e:#}")));
            }
        }
    }

    fn touch(&self, worker: u64) -> Result<(), ApiError> {
        let mut ws = lock(&self.workers);
        match ws.get_mut(&worker) {
            Some(w) if !w.left => {
                w.last_seen = Instant::now();
                Ok(())
            }
            _ => Err(ApiError::UnknownWorker(worker)),
        }
    }

    /// The sweeper: expire leases, notice the time budget. Runs every lease/4.
    pub fn sweep(&self) {
        self.probe_disk();
        let now = self.now_ms();
        let (expired, held_now, stop) = {
            let mut s = lock(&self.sched);
            let had_hold = s.hold_reason().is_some();
            let expired = s.expire(now);
            let held_now = (!had_hold).then(|| s.hold_reason().map(str::to_string)).flatten();
            let mut stop = None;
            if let Some(b) = self.settings.time_budget {
                if !s.is_stopped() && self.started.elapsed().as_secs_f64() >= b {
                    s.stop_opening();
                    stop = Some(s.opened());
                }
            }
            (expired, held_now, stop)
        };
        for (k, w) in &expired {
            tracing::warn!(iteration = k.iteration, frame = k.frame, worker = w, "lease expired: task requeued");
        }
        if let Some(r) = held_now {
            tracing::error!("job on hold: {r}");
            self.journal(Record::Held { reason: r });
        }
        if let Some(opened) = stop {
            tracing::info!(opened, "time budget reached: no new iterations");
            self.journal(Record::StopOpening { opened });
            if let Some(tx) = lock(&self.merge_tx).as_ref() {
                let _ = tx.send(MergeMsg::Check);
            }
        }
        if !expired.is_empty() || stop.is_some() {
            self.changed();
        }
    }

    pub fn status(&self) -> pb::JobStatus {
        let s = lock(&self.sched);
        let counts = s.counts();
        let c = s.counters.clone();
        let fi = s.final_iterations();
        let hold = s.hold_reason().unwrap_or("").to_string();
        let opened = s.opened();
        let frames: Vec<pb::FrameStatus> = lock(&self.frames)
            .iter()
            .map(|(&f, st)| pb::FrameStatus { frame: f, merged_iterations: st.merged, committed_iterations: st.committed })
            .collect();
        let now = Instant::now();
        let workers: Vec<pb::WorkerStatus> = lock(&self.workers)
            .iter()
            .map(|(&id, w)| {
                let all = s.leases_of(id);
                let busy = !all.is_empty();
                // Bounded per worker, so the status stays below the message limit.
                let leases: Vec<pb::TaskKey> = all.into_iter().take(crate::limits::MAX_LISTED_LEASES).map(|(k, _)| k.into()).collect();
                let ago = now.duration_since(w.last_seen).as_millis() as u64;
                let state = if w.left {
                    "left"
                } else if ago > self.cfg.lease_ms {
                    "lost"
                } else if busy {
                    "busy"
                } else {
                    "idle"
                };
                pb::WorkerStatus {
                    id,
                    hostname: w.hostname.clone(),
                    threads: w.threads,
                    state: state.into(),
                    tasks_committed: w.tasks_committed,
                    samples_per_second: if w.task_seconds > 0.0 { w.samples as f64 / w.task_seconds } else { 0.0 },
                    leases,
                    last_seen_ms_ago: ago,
                }
            })
            .collect();
        drop(s);
        let finished = self.finished.borrow().clone();
        let disk = lock(&self.disk_error).clone();
        let hold = match (&disk, finished.is_none()) {
            (Some(d), true) => d.clone(),
            _ => hold,
        };
        let state = match finished {
            Some(Outcome::Done) => "done",
            Some(Outcome::Cancelled) => "cancelled",
            Some(Outcome::Failed(_)) => "failed",
            None if !hold.is_empty() => "held",
            None if !*self.ready.borrow() => "preprocessing",
            None => "running",
        };
        let m = lock(&self.metrics).clone();
        let frames_merged = frames.iter().map(|f| f.merged_iterations).min().unwrap_or(0);
        let elapsed = self.started.elapsed().as_secs_f64();
        let total = counts.total.unwrap_or(0);
        let done_here = c.committed;
        let left = total.saturating_sub(counts.committed);
        let eta = if total > 0 && done_here > 0 { elapsed * left as f64 / done_here as f64 } else { -1.0 };
        pb::JobStatus {
            state: state.into(),
            hold_reason: hold,
            scene: self.scene_label.clone(),
            iterations_total: if fi == u32::MAX { 0 } else { fi },
            iterations_opened: opened,
            frames,
            workers,
            tasks_total: total,
            tasks_pending: counts.pending,
            tasks_leased: counts.leased,
            tasks_committed: counts.committed,
            requeued: c.requeued,
            expired: c.expired,
            refused: c.refused,
            duplicates: c.duplicates,
            failures: c.failures,
            elapsed_seconds: elapsed,
            eta_seconds: eta,
            merge_ms_mean: if m.merges > 0 { m.merge_ms_sum / m.merges as f64 } else { 0.0 },
            merge_ms_max: m.merge_ms_max,
            result_bytes_received: m.result_bytes,
            epoch: self.epoch,
            seq: *self.seq.borrow(),
            iteration_merge_ms_mean: if m.iterations_merged > 0 { m.iteration_merge_ms_sum / m.iterations_merged as f64 } else { 0.0 },
            iterations_merged: frames_merged,
        }
    }

    /// `OUT/.sweep/status.json`: the last status, for scripts once the server is gone.
    pub fn write_status_file(&self) {
        let v = crate::status::status_json(&self.status());
        if let Err(e) = sweep_film::write_json(&self.state_dir.join("status.json"), &v) {
            tracing::warn!("status.json: {e}");
        }
    }

    fn job_info(&self) -> pb::JobInfo {
        pb::JobInfo {
            scene_digest: self.bundle_digest.to_vec(),
            scene_name: self.scene_name.clone(),
            settings_json: serde_json::to_string(&self.settings).unwrap_or_default(),
            job_digest: self.job_digest.to_vec(),
            heartbeat_ms: self.cfg.heartbeat_ms as u32,
            lease_ms: self.cfg.lease_ms as u32,
            max_chunk_bytes: MAX_CHUNK_BYTES as u32,
            preprocess_digest: self.preprocess.get().map(|p| p.1.to_vec()).unwrap_or_default(),
        }
    }

    /// Every field of a decoded result, checked before it can touch a frame (validate.rs).
    pub fn validate(&self, key: TaskKey, r: &TaskResult) -> Result<(), ApiError> {
        crate::validate::result(&self.settings, key, r)
    }

    /// Verify a complete upload and commit it (blocking: file I/O + fsync).
    fn commit_blocking(&self, h: &pb::ResultHeader, data: Vec<u8>, received: Instant) -> Result<pb::SubmitResultResponse, ApiError> {
        let key: TaskKey = sweep_proto::required(h.key, "header.key")?.into();
        let lease = sweep_proto::required(h.lease, "header.lease")?.into();
        let result: TaskResult = postcard::from_bytes(&data)
            .map_err(|e| ApiError::Invalid(format!("the result of {key} does not decode: {e}")))?;
        self.validate(key, &result)?;
        let digest = codec::sha256(&data);
        let stats = result.stats.clone();
        let granted = self.verified_grant(key, lease, &h.lease_tag);
        let mut store = lock(&self.store);
        if let Some(why) = store.broken() {
            let m = format!("the journal cannot be appended to ({why}); stopping: run the same command to resume");
            drop(store);
            tracing::error!("{m}");
            self.finish(Outcome::Failed(m.clone()));
            return Err(ApiError::Unavailable(m));
        }
        let verdict = lock(&self.sched).check_submit_from(h.worker_id, key, lease, self.now_ms(), granted);
        match verdict {
            Err(r) => {
                tracing::warn!(worker = h.worker_id, %key, "result refused: {r}");
                drop(store);
                self.changed();
                return Err(r.into());
            }
            Ok(Submit::Duplicate) => return Ok(pb::SubmitResultResponse { committed: false, already_committed: true }),
            Ok(Submit::Accept) => {}
        }
        // A write that fails (a full disk) commits nothing and acknowledges
        // nothing: the worker is told to retry later and keeps its result.
        let busy = ApiError::Busy { retry_after_ms: 1000 };
        if let Err(e) = store.write_result(key, &data) {
            drop(store);
            self.disk_trouble("result file", &e);
            return Err(busy);
        }
        let appended = store
            .append(&Record::Committed {
                key,
                lease,
                sha256: digest,
                worker: h.worker_id,
                samples: stats.samples,
                rays: stats.rays,
                non_finite: stats.non_finite,
                seconds: stats.seconds,
            });
        if let Err(e) = appended {
            // Not journaled, so not committed: the file goes too (space).
            store.remove_result(key);
            drop(store);
            self.disk_trouble("journal", &e);
            return Err(busy);
        }
        let outcome = lock(&self.sched).commit(key, Some(lease), digest);
        drop(store);
        self.disk_ok();
        if outcome == Submit::Duplicate {
            return Ok(pb::SubmitResultResponse { committed: false, already_committed: true });
        }
        if let Some(w) = lock(&self.workers).get_mut(&h.worker_id) {
            w.tasks_committed += 1;
            w.samples += stats.samples;
            w.task_seconds += stats.seconds;
        }
        if let Some(f) = lock(&self.frames).get_mut(&key.frame) {
            f.committed += 1;
        }
        let tx = lock(&self.merge_tx).clone();
        if let Some(tx) = tx {
            let _ = tx.send(MergeMsg::Item(MergeItem { key, received }));
        }
        self.changed();
        Ok(pb::SubmitResultResponse { committed: true, already_committed: false })
    }
}

#[derive(Clone)]
pub struct Svc {
    pub job: Arc<Job>,
}

type BoxStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

fn blob_stream(bytes: Arc<Vec<u8>>) -> BoxStream<pb::BlobChunk> {
    let total = bytes.len() as u64;
    let n = bytes.len().div_ceil(MAX_CHUNK_BYTES).max(1);
    Box::pin(tokio_stream::iter((0..n).map(move |i| {
        let a = i * MAX_CHUNK_BYTES;
        let b = (a + MAX_CHUNK_BYTES).min(bytes.len());
        Ok(pb::BlobChunk { total_bytes: total, offset: a as u64, data: bytes[a..b].to_vec() })
    })))
}

/// The next message of a result stream, within `idle` and before `end`;
/// past either the stream is closed as UNAVAILABLE (the worker keeps its
/// result and retries).
async fn next_part(stream: &mut Streaming<pb::ResultChunk>, idle: Duration, end: Instant) -> Result<Option<pb::ResultChunk>, Status> {
    let left = end.saturating_duration_since(Instant::now());
    match tokio::time::timeout(left.min(idle), stream.message()).await {
        Ok(r) => r,
        Err(_) => Err(ApiError::Unavailable(format!(
            "the upload sent nothing for {} ms, or ran past its total deadline: closed; retry",
            left.min(idle).as_millis()
        ))
        .into()),
    }
}

#[tonic::async_trait]
impl pb::coordinator_server::Coordinator for Svc {
    async fn register(&self, req: Request<pb::RegisterRequest>) -> Result<Response<pb::RegisterResponse>, Status> {
        let r = req.into_inner();
        if r.protocol_version != PROTOCOL_VERSION {
            return Err(ApiError::Version { got: r.protocol_version, want: PROTOCOL_VERSION }.into());
        }
        use crate::limits::{MAX_HOSTNAME, MAX_VERSION, bounded};
        bounded("hostname", &r.hostname, MAX_HOSTNAME).map_err(ApiError::Invalid)?;
        bounded("worker_version", &r.worker_version, MAX_VERSION).map_err(ApiError::Invalid)?;
        if r.threads > 1 << 16 {
            return Err(ApiError::Invalid(format!("threads {} is not a thread count", r.threads)).into());
        }
        let j = &self.job;
        // Hold a worker back (long-poll, then "retry") until the preprocess
        // is done: its JobInfo must name the preprocess it will fetch.
        let mut ready = j.ready.subscribe();
        if !*ready.borrow() {
            let wait = tokio::time::timeout(Duration::from_secs(20), ready.wait_for(|r| *r)).await;
            if !matches!(wait, Ok(Ok(_))) {
                return Err(Status::unavailable("the coordinator is running the preprocess; retry"));
            }
        }
        let id = ((j.epoch as u64) << 32) | j.next_worker.fetch_add(1, Ordering::Relaxed);
        let mut ws = lock(&j.workers);
        if ws.len() >= j.cfg.max_workers {
            // Prune the departed: those that left, then those lost for three
            // leases that hold nothing (their leases were requeued long ago).
            let s = lock(&j.sched);
            let gone = |w: &WorkerRec, id: u64| {
                w.left || (w.last_seen.elapsed() > Duration::from_millis(3 * j.cfg.lease_ms) && s.leases_of(id).is_empty())
            };
            let before = ws.len();
            ws.retain(|&id, w| !gone(w, id));
            drop(s);
            tracing::info!(pruned = before - ws.len(), "worker table full: departed workers pruned");
            if ws.len() >= j.cfg.max_workers {
                drop(ws);
                return Err(ApiError::Busy { retry_after_ms: 5000 }.into());
            }
        }
        ws.insert(
            id,
            WorkerRec {
                hostname: r.hostname.clone(),
                threads: r.threads,
                last_seen: Instant::now(),
                left: false,
                busy: false,
                tasks_committed: 0,
                samples: 0,
                task_seconds: 0.0,
            },
        );
        drop(ws);
        tracing::info!(worker = id, host = %r.hostname, threads = r.threads, version = %r.worker_version, "worker joined");
        j.changed();
        Ok(Response::new(pb::RegisterResponse { worker_id: id, job: Some(j.job_info()) }))
    }

    async fn heartbeat(&self, req: Request<pb::HeartbeatRequest>) -> Result<Response<pb::HeartbeatResponse>, Status> {
        let r = req.into_inner();
        let j = &self.job;
        j.touch(r.worker_id)?;
        let now = j.now_ms();
        let mut revoked = Vec::new();
        let done = {
            let mut s = lock(&j.sched);
            for l in r.leases {
                let (Some(k), Some(lease)) = (l.key, l.lease) else { continue };
                if !s.renew(r.worker_id, lease.into(), now) && !s.committed_under(k.into(), lease.into()) {
                    revoked.push(pb::HeldLease { key: Some(k), lease: Some(lease) });
                }
            }
            s.is_done()
        };
        Ok(Response::new(pb::HeartbeatResponse { revoked, done, next_ms: j.cfg.heartbeat_ms as u32 }))
    }

    async fn lease_task(&self, req: Request<pb::LeaseTaskRequest>) -> Result<Response<pb::LeaseTaskResponse>, Status> {
        use pb::lease_task_response::Outcome as O;
        let r = req.into_inner();
        let j = &self.job;
        let deadline = Instant::now() + Duration::from_millis(r.wait_ms.min(20_000) as u64);
        loop {
            j.touch(r.worker_id)?;
            let notified = j.wake.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            if j.finished.borrow().is_some() {
                return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::Done(true)) }));
            }
            // A full disk: no new work until writes succeed (the worker backs off, stays registered).
            if let Some(d) = lock(&j.disk_error).clone() {
                return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::Held(d)) }));
            }
            let g = lock(&j.sched).grant(r.worker_id, j.now_ms());
            let wait = match g {
                Grant::Task(g) => {
                    if let Some(w) = lock(&j.workers).get_mut(&r.worker_id) {
                        w.busy = true;
                    }
                    tracing::debug!(worker = r.worker_id, key = %g.key, "leased");
                    j.changed();
                    return Ok(Response::new(pb::LeaseTaskResponse {
                        outcome: Some(O::Task(pb::TaskGrant {
                            key: Some(g.key.into()),
                            lease: Some(g.lease.into()),
                            job_digest: j.job_digest.to_vec(),
                            lease_ms: j.cfg.lease_ms as u32,
                            lease_tag: j.lease_tag(g.key, g.lease),
                        })),
                    }));
                }
                Grant::Done => return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::Done(true)) })),
                Grant::Held(reason) => return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::Held(reason)) })),
                Grant::Wait { retry_after_ms } => retry_after_ms,
            };
            let now = Instant::now();
            if now >= deadline {
                return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::RetryAfterMs(wait.min(5000) as u32)) }));
            }
            let sleep = Duration::from_millis(wait).min(deadline - now);
            let _ = tokio::time::timeout(sleep, notified).await;
        }
    }

    type FetchBlobStream = BoxStream<pb::BlobChunk>;

    async fn fetch_blob(&self, req: Request<pb::FetchBlobRequest>) -> Result<Response<Self::FetchBlobStream>, Status> {
        let r = req.into_inner();
        if r.digest == self.job.bundle_digest {
            return Ok(Response::new(blob_stream(self.job.bundle.clone())));
        }
        match self.job.preprocess.get() {
            Some((bytes, d)) if r.digest == d[..] => Ok(Response::new(blob_stream(bytes.clone()))),
            _ => Err(ApiError::NotFound(format!("no blob with digest {}", journal::hex(&r.digest))).into()),
        }
    }

    async fn submit_result(&self, req: Request<Streaming<pb::ResultChunk>>) -> Result<Response<pb::SubmitResultResponse>, Status> {
        let j = self.job.clone();
        let mut stream = req.into_inner();
        // Deadlines: the next message within upload_idle_ms, the whole
        // stream within upload_total_ms; an upload slot only once a valid
        // header is in (an idle stream holds nothing).
        let idle = Duration::from_millis(j.cfg.upload_idle_ms.max(1));
        let end = Instant::now() + Duration::from_millis(j.cfg.upload_total_ms.max(1));
        let first = next_part(&mut stream, idle, end).await?.ok_or_else(|| ApiError::Invalid("empty result stream".into()))?;
        let Some(Part::Header(h)) = first.part else {
            return Err(ApiError::Invalid("a result stream must start with its header".into()).into());
        };
        j.touch(h.worker_id)?;
        let key: TaskKey = sweep_proto::required(h.key, "header.key")?.into();
        let lease: sweep_job::LeaseId = sweep_proto::required(h.lease, "header.lease")?.into();
        let s = &j.settings;
        if h.job_digest != j.job_digest {
            return Err(ApiError::StaleLease("the result is for another job (scene or settings changed)".into()).into());
        }
        if h.codec != CODEC_TASK_RESULT {
            let c: String = h.codec.chars().take(crate::limits::MAX_CODEC).collect();
            return Err(ApiError::Invalid(format!("codec '{c}' is not supported (expected {CODEC_TASK_RESULT})")).into());
        }
        if (h.width, h.height) != (s.width, s.height) {
            return Err(ApiError::Invalid(format!(
                "result is {}x{}, the job renders {}x{}",
                h.width, h.height, s.width, s.height
            ))
            .into());
        }
        if !lock(&j.sched).in_job(key) {
            return Err(ApiError::Invalid(format!("{key} is outside the job (frames {:?}, {} iterations)", s.frames(), s.iterations)).into());
        }
        let expect = h.total_bytes;
        let most = crate::validate::max_payload_bytes(s);
        if expect == 0 || expect > most {
            return Err(ApiError::Invalid(format!("total_bytes {expect} is outside (0, {most}], what a task of this job can produce")).into());
        }
        // A lease of an earlier run counts only with this job's tag for it.
        let granted = j.verified_grant(key, lease, &h.lease_tag);
        let earlier = granted && lease.epoch < j.epoch;
        // Refuse a dead lease before receiving the data; acknowledge a duplicate at once.
        match lock(&j.sched).check_submit_from(h.worker_id, key, lease, j.now_ms(), granted) {
            Err(r) => {
                tracing::warn!(worker = h.worker_id, %key, "result refused: {r}");
                j.changed();
                return Err(ApiError::from(r).into());
            }
            Ok(Submit::Duplicate) => {
                tracing::info!(worker = h.worker_id, %key, "duplicate result acknowledged and dropped");
                j.changed();
                return Ok(Response::new(pb::SubmitResultResponse { committed: false, already_committed: true }));
            }
            Ok(Submit::Accept) => {}
        }
        if earlier {
            tracing::info!(worker = h.worker_id, %key, "a result leased before the restart: accepted (its lease tag verifies)");
        }
        let Ok(_permit) = j.uploads.try_acquire() else {
            return Err(ApiError::Busy { retry_after_ms: 200 }.into());
        };
        let mut data: Vec<u8> = Vec::with_capacity(expect.min(64 << 20) as usize);
        let mut trailer = None;
        while let Some(m) = next_part(&mut stream, idle, end).await? {
            match m.part {
                Some(Part::Data(c)) => {
                    if trailer.is_some() {
                        return Err(ApiError::Invalid("data after the trailer".into()).into());
                    }
                    if c.offset != data.len() as u64 {
                        return Err(ApiError::Invalid(format!("chunk at offset {} but {} bytes received", c.offset, data.len())).into());
                    }
                    if c.data.len() > MAX_CHUNK_BYTES || data.len() as u64 + c.data.len() as u64 > expect {
                        return Err(ApiError::Invalid("chunk too large or past the announced size".into()).into());
                    }
                    if codec::crc32(&c.data) != c.crc32 {
                        return Err(ApiError::DataLoss(format!("corrupt chunk at offset {} (CRC-32 mismatch)", c.offset)).into());
                    }
                    data.extend_from_slice(&c.data);
                    // An upload in progress is proof of life: keep the lease.
                    lock(&j.sched).renew(h.worker_id, lease, j.now_ms());
                }
                Some(Part::Trailer(t)) => trailer = Some(t),
                Some(Part::Header(_)) => return Err(ApiError::Invalid("a second header".into()).into()),
                None => return Err(ApiError::Invalid("an empty message".into()).into()),
            }
        }
        let received = Instant::now();
        let t = trailer.ok_or_else(|| ApiError::Invalid("stream ended before the trailer".into()))?;
        if data.len() as u64 != expect {
            return Err(ApiError::Invalid(format!("{} bytes received, {expect} announced", data.len())).into());
        }
        if t.sha256 != codec::sha256(&data) {
            return Err(ApiError::DataLoss(format!("SHA-256 of the result of {key} does not match its trailer")).into());
        }
        {
            let mut m = lock(&j.metrics);
            m.result_bytes += data.len() as u64;
            m.results_received += 1;
        }
        let jj = j.clone();
        let resp = tokio::task::spawn_blocking(move || jj.commit_blocking(&h, data, received))
            .await
            .map_err(|e| ApiError::Internal(e.to_string()))??;
        if resp.committed {
            tracing::debug!(%key, "committed");
        }
        Ok(Response::new(resp))
    }

    async fn report_failure(&self, req: Request<pb::ReportFailureRequest>) -> Result<Response<pb::ReportFailureResponse>, Status> {
        let mut r = req.into_inner();
        let j = &self.job;
        j.touch(r.worker_id)?;
        let key: TaskKey = sweep_proto::required(r.key, "key")?.into();
        let lease = sweep_proto::required(r.lease, "lease")?.into();
        // A diagnostic: kept, but bounded (it goes into the hold reason and the status).
        if r.error.len() > crate::limits::MAX_ERROR {
            let cut = (0..=crate::limits::MAX_ERROR).rev().find(|&i| r.error.is_char_boundary(i)).unwrap_or(0);
            r.error.truncate(cut);
            r.error.push('…');
        }
        tracing::warn!(worker = r.worker_id, %key, error = %r.error, "task failed on a worker");
        let held = {
            let mut s = lock(&j.sched);
            let before = s.hold_reason().is_some();
            s.fail(r.worker_id, key, lease, &r.error, j.now_ms()).map_err(ApiError::from)?;
            (!before).then(|| s.hold_reason().map(str::to_string)).flatten()
        };
        if let Some(reason) = held {
            tracing::error!("job on hold: {reason}");
            j.journal(Record::Held { reason });
        }
        j.changed();
        Ok(Response::new(pb::ReportFailureResponse {}))
    }

    async fn deregister(&self, req: Request<pb::DeregisterRequest>) -> Result<Response<pb::DeregisterResponse>, Status> {
        let r = req.into_inner();
        let j = &self.job;
        let keys = lock(&j.sched).release_worker(r.worker_id);
        if let Some(w) = lock(&j.workers).get_mut(&r.worker_id) {
            w.left = true;
        }
        tracing::info!(worker = r.worker_id, requeued = keys.len(), "worker left");
        j.changed();
        Ok(Response::new(pb::DeregisterResponse {}))
    }
}

#[tonic::async_trait]
impl pb::control_server::Control for Svc {
    async fn get_status(&self, _req: Request<pb::GetStatusRequest>) -> Result<Response<pb::JobStatus>, Status> {
        Ok(Response::new(self.job.status()))
    }

    type WatchStream = BoxStream<pb::WatchEvent>;

    async fn watch(&self, req: Request<pb::WatchRequest>) -> Result<Response<Self::WatchStream>, Status> {
        let interval = Duration::from_millis(req.into_inner().interval_ms.clamp(50, 60_000) as u64);
        let j = self.job.clone();
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        let mut seq = j.seq.subscribe();
        let mut fin = j.finished.subscribe();
        tokio::spawn(async move {
            let mut sent: Option<pb::JobStatus> = None;
            loop {
                let st = j.status();
                let last = !matches!(st.state.as_str(), "running" | "held" | "preprocessing");
                // A snapshot first, then deltas against what this stream sent.
                let event = match &sent {
                    None => pb::watch_event::Event::Snapshot(st.clone()),
                    Some(prev) => pb::watch_event::Event::Delta(sweep_proto::watch::delta(prev, &st)),
                };
                sent = Some(st);
                // A slow reader blocks only this task; events are never queued up.
                if tx.send(Ok(pb::WatchEvent { event: Some(event) })).await.is_err() || last {
                    break;
                }
                tokio::time::sleep(interval).await;
                tokio::select! {
                    r = seq.changed() => if r.is_err() { break },
                    _ = fin.changed() => {},
                    _ = tokio::time::sleep(Duration::from_secs(5)) => {},
                }
            }
        });
        Ok(Response::new(Box::pin(tokio_stream::wrappers::ReceiverStream::new(rx))))
    }

    async fn cancel(&self, req: Request<pb::CancelRequest>) -> Result<Response<pb::CancelResponse>, Status> {
        use pb::cancel_request::Action;
        if !sweep_proto::meta::role_of(&req).may_operate() {
            let why = if self.job.cfg.operator_token.is_some() {
                "hold, release and cancel need the operator token (--operator-token or SWEEP_OPERATOR_TOKEN), not the worker token"
            } else {
                "hold, release and cancel need an operator token, and this coordinator was started without one (--operator-token or SWEEP_OPERATOR_TOKEN); stop it with SIGINT/SIGTERM"
            };
            return Err(ApiError::Forbidden(why.into()).into());
        }
        let r = req.into_inner();
        let j = &self.job;
        crate::limits::bounded("reason", &r.reason, crate::limits::MAX_REASON).map_err(ApiError::Invalid)?;
        let action = Action::try_from(r.action)
            .map_err(|_| ApiError::Invalid(format!("action {} is not one of CANCEL (0), HOLD (1), RELEASE (2)", r.action)))?;
        match action {
            Action::Cancel => {
                lock(&j.sched).cancel();
                j.journal(Record::Cancelled);
                tracing::warn!("job cancelled by an operator");
                j.finish(Outcome::Cancelled);
            }
            Action::Hold => {
                let reason = if r.reason.is_empty() { "held by an operator".to_string() } else { r.reason };
                lock(&j.sched).hold(reason.clone());
                j.journal(Record::Held { reason });
            }
            Action::Release => {
                lock(&j.sched).release();
                j.journal(Record::Released);
            }
        }
        j.changed();
        Ok(Response::new(pb::CancelResponse { state: j.status().state }))
    }

    type GetPreviewStream = BoxStream<pb::BlobChunk>;

    async fn get_preview(&self, req: Request<pb::GetPreviewRequest>) -> Result<Response<Self::GetPreviewStream>, Status> {
        let f = req.into_inner().frame;
        let p = self.job.out.join(crate::output::frame_name(f, "png"));
        let bytes = tokio::fs::read(&p).await.map_err(|_| ApiError::NotFound(format!("no preview of frame {f} yet")))?;
        Ok(Response::new(blob_stream(Arc::new(bytes))))
    }
}

/// What the merger starts from (a fresh job, or a resume).
pub struct MergerInit {
    /// Iterations already summed into `acc` (from the snapshot).
    pub merged: u32,
    pub acc: BTreeMap<u32, FrameBuffer>,
    pub reports: BTreeMap<u32, FrameReport>,
    /// Committed results not in the snapshot (resume).
    pub pending: Vec<TaskKey>,
}

/// The merger thread. Results of iteration m are summed, in frame order,
/// once every task of m is committed (float addition is not associative:
/// a fixed order makes the seed alone decide the bytes; a task of a
/// windowed integrator deposits into neighbouring frames too). Then every
/// frame's EXR/PNG and the snapshot are rewritten, and m's result files
/// are deleted.
pub fn run_merger(job: Arc<Job>, rx: std::sync::mpsc::Receiver<MergeMsg>, init: MergerInit) {
    let MergerInit { mut merged, mut acc, mut reports, pending } = init;
    let frames: Vec<u32> = job.settings.frames().collect();
    let mut committed: BTreeMap<u32, BTreeMap<u32, Instant>> = BTreeMap::new();
    for k in pending {
        committed.entry(k.iteration).or_default().insert(k.frame, Instant::now());
    }
    let state_dir = job.state_dir.clone();
    let report = |reports: &BTreeMap<u32, FrameReport>, iterations: u32| {
        RenderReport::from_frames(iterations, job.started.elapsed().as_secs_f64(), reports)
    };
    let disk = lock(&job.store).disk.clone();
    // Iterations whose frames and snapshot are on disk (≤ merged): what is
    // summed in memory but not yet written waits there, with its result
    // files kept, until a write succeeds (a full disk pauses, never loses).
    let mut flushed = merged;
    let flush = |merged: u32, flushed: &mut u32, acc: &BTreeMap<u32, FrameBuffer>, reports: &BTreeMap<u32, FrameReport>| -> anyhow::Result<()> {
        if *flushed == merged {
            return Ok(());
        }
        let n = merged as f64;
        for (&f, buf) in acc.iter() {
            crate::output::write_frame(&job.out, f, &buf.scaled(1.0 / n))?;
        }
        journal::write_snapshot(&disk, &state_dir, merged, acc, reports)?;
        {
            let store = lock(&job.store);
            for it in *flushed..merged {
                for &f in &frames {
                    store.remove_result(TaskKey { iteration: it, frame: f });
                }
            }
        }
        *flushed = merged;
        for f in lock(&job.frames).values_mut() {
            f.merged = merged;
        }
        job.write_status_file();
        if let Err(e) = crate::output::write_render_json(&job.out, &job.scene, &job.world, &*job.integrator, &report(reports, merged)) {
            tracing::warn!("render.json: {e:#}");
        }
        Ok(())
    };
    // Sum every complete iteration (and write it); Err on a fatal error.
    let step = |merged: &mut u32,
                    flushed: &mut u32,
                    acc: &mut BTreeMap<u32, FrameBuffer>,
                    reports: &mut BTreeMap<u32, FrameReport>,
                    committed: &mut BTreeMap<u32, BTreeMap<u32, Instant>>|
     -> anyhow::Result<()> {
        if let Err(e) = flush(*merged, flushed, acc, reports) {
            job.disk_trouble("frames and snapshot", &e);
            return Ok(());
        }
        while committed.get(merged).is_some_and(|c| c.len() >= frames.len()) {
            let it = *merged;
            let t0 = Instant::now();
            let arrivals = committed.remove(&it).unwrap_or_default();
            for &f in &frames {
                let key = TaskKey { iteration: it, frame: f };
                let bytes = lock(&job.store).read_result(key).ok_or_else(|| anyhow::anyhow!("result file of {key} vanished"))?;
                let r: TaskResult = postcard::from_bytes(&bytes)?;
                r.merge_into(acc);
                if let Some(rep) = reports.get_mut(&f) {
                    rep.iterations += 1;
                    rep.stats.add(&r.stats);
                    rep.task_seconds.push(r.stats.seconds);
                    sweep_core::task::add_counters(&mut rep.counters, &r.counters);
                }
            }
            *merged = it + 1;
            let written = flush(*merged, flushed, acc, reports);
            let now = Instant::now();
            let merge_ms = now.duration_since(t0).as_secs_f64() * 1e3;
            let mut m = lock(&job.metrics);
            m.iterations_merged += 1;
            m.iteration_merge_ms_sum += merge_ms;
            for (_, at) in arrivals {
                let ms = now.duration_since(at).as_secs_f64() * 1e3;
                m.merges += 1;
                m.merge_ms_sum += ms;
                m.merge_ms_max = m.merge_ms_max.max(ms);
            }
            drop(m);
            if let Err(e) = written {
                job.disk_trouble("frames and snapshot", &e);
                return Ok(());
            }
            job.disk_ok();
            tracing::info!(iteration = it, merge_ms = format!("{merge_ms:.1}"), "iteration complete; frames updated");
        }
        Ok(())
    };
    let check_done = |merged: u32, flushed: u32, reports: &BTreeMap<u32, FrameReport>| -> bool {
        let fi = lock(&job.sched).final_iterations();
        if merged >= fi && flushed == merged {
            if let Err(e) = crate::output::write_render_json(&job.out, &job.scene, &job.world, &*job.integrator, &report(reports, merged)) {
                job.finish(Outcome::Failed(format!("{e:#}")));
                return true;
            }
            job.journal(Record::Finished);
            tracing::info!(iterations = merged, "every frame is final");
            job.finish(Outcome::Done);
            job.write_status_file();
            return true;
        }
        false
    };
    if let Err(e) = step(&mut merged, &mut flushed, &mut acc, &mut reports, &mut committed) {
        job.finish(Outcome::Failed(format!("merge: {e:#}")));
        return;
    }
    if check_done(merged, flushed, &reports) {
        return;
    }
    job.changed();
    loop {
        // A timeout retries a write that failed (a full disk).
        match rx.recv_timeout(Duration::from_millis(500)) {
            Ok(MergeMsg::Item(item)) => {
                committed.entry(item.key.iteration).or_default().insert(item.key.frame, item.received);
            }
            Ok(MergeMsg::Check) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) if flushed == merged => continue,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
        }
        if let Err(e) = step(&mut merged, &mut flushed, &mut acc, &mut reports, &mut committed) {
            tracing::error!("merge: {e:#}");
            job.finish(Outcome::Failed(format!("merge: {e:#}")));
            return;
        }
        job.changed();
        if check_done(merged, flushed, &reports) {
            return;
        }
    }
}
