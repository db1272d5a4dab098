//! The job's shared state (everything the handlers share) and its
//! bookkeeping: disk trouble, lease tags, the preprocess, the journal, the
//! periodic lease check (`Job::tick`).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::AtomicU64;
use std::sync::mpsc::SyncSender;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use sweep_core::{Integrator, RenderSettings, TaskResult, World};
use sweep_job::journal::Record;
use sweep_job::{Scheduler, TaskKey};
use sweep_proto::pb;
use sweep_proto::{ApiError, MAX_CHUNK_BYTES, codec};
use sweep_scene::Scene;
use tokio::sync::{Notify, Semaphore, watch};

use super::{MergeMsg, ServeConfig, lock};
use crate::journal::Store;

/// A blob the coordinator serves by digest: in memory, or a file of the
/// job folder (the assembled preprocess: 8 bytes a pixel and frame, which
/// at production sizes the coordinator should not hold in memory).
#[derive(Clone, Debug)]
pub enum Blob {
    Memory(Arc<Vec<u8>>),
    File { path: PathBuf, len: u64 },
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
    pub preprocess: std::sync::OnceLock<(Blob, [u8; 32])>,
    /// True once render tasks may be leased: the preprocess is done (or
    /// not needed). Workers join before it when it is farmed out.
    pub ready: watch::Sender<bool>,
    /// The preprocess's parts, when workers run them (prep.rs).
    pub prep: Option<super::prep::Prep>,
    pub scene_name: String,
    pub job_digest: [u8; 32],
    pub cfg: ServeConfig,
    pub epoch: u32,
    pub sched: Mutex<Scheduler>,
    pub workers: Mutex<BTreeMap<u64, WorkerRec>>,
    pub(super) next_worker: AtomicU64,
    pub wake: Notify,
    pub seq: watch::Sender<u64>,
    pub store: Mutex<Store>,
    /// Commits waiting for their batch's journal fsync (group_commit.rs).
    pub(super) group: super::group_commit::GroupCommit,
    pub merge_tx: Mutex<Option<SyncSender<MergeMsg>>>,
    pub frames: Mutex<BTreeMap<u32, FrameState>>,
    pub metrics: Mutex<Metrics>,
    pub started: Instant,
    pub finished: watch::Sender<Option<Outcome>>,
    pub(super) uploads: Semaphore,
    /// Set while the job folder refuses writes (a full disk): LeaseTask
    /// answers "held" with it, results get RESOURCE_EXHAUSTED (workers keep
    /// them and retry), the status shows it. Cleared by the next write that
    /// succeeds (a commit, the merger, or the periodic check's probe).
    pub disk_error: Mutex<Option<String>>,
    /// Signs every grant (leasetag.rs), so a result survives a restart.
    pub lease_key: crate::leasetag::LeaseKey,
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
        let prep = if cfg.preprocess_on_workers && integrator.needs_preparation() {
            integrator
                .preparation_parts(&settings)
                .and_then(|parts| super::prep::Prep::new(sched.config().clone(), parts, epoch, store.dir(), &job_digest))
        } else {
            None
        };
        Job {
            prep,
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
            group: Default::default(),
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

    /// While writes fail, the periodic check tries a small one (so the job resumes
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

    /// The integrator's job-wide preparation (PMC-ER: its path-traced preprocess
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
        let _ = self.preprocess.set((Blob::Memory(Arc::new(bytes)), d));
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

    pub(super) fn journal(&self, r: Record) {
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

    pub(super) fn touch(&self, worker: u64) -> Result<(), ApiError> {
        let mut ws = lock(&self.workers);
        match ws.get_mut(&worker) {
            Some(w) if !w.left => {
                w.last_seen = Instant::now();
                Ok(())
            }
            _ => Err(ApiError::UnknownWorker(worker)),
        }
    }

    /// The periodic check: expire leases, notice the time budget. Runs
    /// every lease/4.
    pub fn tick(&self) {
        self.probe_disk();
        let now = self.now_ms();
        if let Some(p) = &self.prep {
            let expired = lock(&p.sched).expire(now);
            for (k, w) in &expired {
                tracing::warn!(frame = k.frame, worker = w, "preprocess part lease expired: part requeued");
            }
            if !expired.is_empty() {
                self.changed();
            }
        }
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


    pub(super) fn job_info(&self) -> pb::JobInfo {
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

}
