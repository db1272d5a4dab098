//! The farmed preprocess (issue 14 item 3): the coordinator still owns the
//! job's preparation (PMC-ER's path-traced preprocess), but its parts — one per
//! frame — are leased to workers like render tasks, and the coordinator
//! assembles them and serves the result by digest as before.
//!
//! Why it is safe to farm out: a part is a pure function of (scene,
//! settings, seed, frame) (sweep-integrators' `preprocess_frame`), and the
//! assembly adds the parts' sums in frame order, so the preprocess — and
//! every frame rendered with it — is the same bytes whichever worker ran
//! which part, and the same as the coordinator running it alone
//! (`--preprocess coordinator`; `tests/distributed.rs` compares them).
//!
//! The parts get the render tasks' machinery through a second task table
//! ([`sweep_job::Scheduler`] over the frames × one iteration): leases,
//! heartbeats, expiry and requeue, failures that hold the job. They are
//! told apart on the wire by `preparation` flags (TaskGrant, ResultHeader,
//! HeldLease, ReportFailureRequest), and their lease tags are MACs under a
//! digest of their own, so a part's grant can never pass for the render
//! task of the same (iteration 0, frame) key.
//!
//! Durability: a part is checked (it decodes and fits the job, so the
//! assembly cannot fail on it), written atomically as
//! `.sweep/preprocess/frame-K.part`, then acknowledged. A restarted
//! coordinator keeps every part on disk that still checks and leases only
//! the rest; a part file is never trusted without that check. There is no
//! journal record: the file is the record, and a part is a pure function,
//! so losing one unacknowledged costs only its recomputation.
//!
//! Render tasks are not granted before the preprocess is assembled; their
//! grants then carry its digest, which a worker fetches once.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use sweep_job::{Grant, LeaseGrant, LeaseId, Scheduler, Submit, TaskKey};
use sweep_proto::{ApiError, codec, pb};

use super::{Job, Outcome, lock};

/// The preprocess's parts as a task table, and where they are kept.
pub struct Prep {
    /// Parts are keys (iteration 0, frame k) of this table.
    pub sched: Mutex<Scheduler>,
    /// The parts, in the order the assembly takes them.
    pub parts: Vec<u32>,
    dir: PathBuf,
    /// What the parts' lease tags are MACs over (not the job digest).
    pub tag_digest: [u8; 32],
    assembling: AtomicBool,
    started: Instant,
}

impl Prep {
    /// The parts `parts` of a job, kept under `state_dir/preprocess`.
    pub fn new(cfg: sweep_job::Config, parts: Vec<u32>, epoch: u32, state_dir: &std::path::Path, job_digest: &[u8; 32]) -> Option<Prep> {
        let lo = *parts.first()?;
        let hi = *parts.last()? + 1;
        // The parts must be the frames in order: the table's keys are frames.
        if !parts.iter().copied().eq(lo..hi) {
            return None;
        }
        let mut td = job_digest.to_vec();
        td.extend_from_slice(b"sweep preprocess part");
        Some(Prep {
            sched: Mutex::new(Scheduler::new(cfg, lo..hi, 1, epoch)),
            parts,
            dir: state_dir.join("preprocess"),
            tag_digest: codec::sha256(&td),
            assembling: AtomicBool::new(false),
            started: Instant::now(),
        })
    }

    fn path(&self, k: u32) -> PathBuf {
        self.dir.join(format!("frame-{k:06}.part"))
    }

    /// Parts committed so far.
    pub fn done(&self) -> u32 {
        lock(&self.sched).counts().committed as u32
    }
}

fn part_key(k: u32) -> TaskKey {
    TaskKey { iteration: 0, frame: k }
}

impl Job {
    /// Start the job's preparation: run it here (`--preprocess
    /// coordinator`), or keep the parts a previous run left on disk and
    /// assemble at once if none is missing; otherwise workers run the rest.
    pub fn start_preprocess(&self) {
        let Some(p) = &self.prep else {
            return self.run_preprocess();
        };
        if *self.ready.borrow() {
            return;
        }
        let mut kept = 0;
        for &k in &p.parts {
            let Ok(bytes) = std::fs::read(p.path(k)) else { continue };
            match self.integrator.check_part(&self.world, k, &bytes) {
                Ok(()) => {
                    lock(&p.sched).commit(part_key(k), None, codec::sha256(&bytes));
                    kept += 1;
                }
                Err(e) => {
                    tracing::warn!(frame = k, "a preprocess part on disk does not fit the job ({e}); it runs again");
                    let _ = std::fs::remove_file(p.path(k));
                }
            }
        }
        tracing::info!(
            target: "sweep::preprocess",
            parts = p.parts.len(),
            kept,
            integrator = self.integrator.name(),
            "preprocess: farmed out to the workers, one part per frame"
        );
        self.changed();
        self.assemble_if_complete();
    }

    /// LeaseTask while the preprocess is not assembled: a part if one is
    /// pending, else wait (all leased, or all in and the assembly
    /// running), or the hold. `None` when it is not farmed out.
    pub(super) fn grant_part(&self, worker: u64) -> Option<Grant> {
        let g = lock(&self.prep.as_ref()?.sched).grant(worker, self.now_ms());
        Some(if g == Grant::Done { Grant::Wait { retry_after_ms: 200 } } else { g })
    }

    /// The grant a worker receives: a render task's names the preprocess to
    /// render with; a part's is tagged under the parts' own digest.
    pub(super) fn grant_message(&self, g: &LeaseGrant, preparation: bool) -> pb::TaskGrant {
        let (lease_tag, preprocess_digest) = match (&self.prep, preparation) {
            (Some(p), true) => (self.lease_key.tag(&p.tag_digest, g.key, g.lease), Vec::new()),
            _ => (self.lease_tag(g.key, g.lease), self.preprocess.get().map(|p| p.1.to_vec()).unwrap_or_default()),
        };
        pb::TaskGrant {
            key: Some(g.key.into()),
            lease: Some(g.lease.into()),
            job_digest: self.job_digest.to_vec(),
            lease_ms: self.cfg.lease_ms as u32,
            lease_tag,
            preparation,
            preprocess_digest,
        }
    }

    /// Check and keep a part a worker uploaded (blocking: file I/O), then
    /// assemble the preprocess if it was the last one.
    pub(super) fn commit_part_blocking(&self, h: &pb::ResultHeader, data: Vec<u8>) -> Result<pb::SubmitResultResponse, ApiError> {
        let p = self.prep.as_ref().ok_or_else(|| ApiError::Invalid("this job's preprocess is not farmed out".into()))?;
        let key: TaskKey = sweep_proto::required(h.key, "header.key")?.into();
        let lease: LeaseId = sweep_proto::required(h.lease, "header.lease")?.into();
        self.integrator
            .check_part(&self.world, key.frame, &data)
            .map_err(|e| ApiError::Invalid(format!("the preprocess part of frame {} does not fit the job: {e}", key.frame)))?;
        let granted = self.lease_key.verify(&p.tag_digest, key, lease, &h.lease_tag) && lease.epoch <= self.epoch;
        match lock(&p.sched).check_submit_from(h.worker_id, key, lease, self.now_ms(), granted) {
            Err(r) => return Err(r.into()),
            Ok(Submit::Duplicate) => return Ok(pb::SubmitResultResponse { committed: false, already_committed: true }),
            Ok(Submit::Accept) => {}
        }
        let disk = lock(&self.store).disk.clone();
        let written = std::fs::create_dir_all(&p.dir).and_then(|()| disk.write_file(&p.path(key.frame), &data));
        if let Err(e) = written {
            self.disk_trouble("preprocess part", &anyhow::Error::new(e));
            return Err(ApiError::Busy { retry_after_ms: 1000 });
        }
        self.disk_ok();
        if lock(&p.sched).commit(key, Some(lease), codec::sha256(&data)) == Submit::Duplicate {
            return Ok(pb::SubmitResultResponse { committed: false, already_committed: true });
        }
        tracing::debug!(frame = key.frame, worker = h.worker_id, "preprocess part committed");
        self.changed();
        self.assemble_if_complete();
        Ok(pb::SubmitResultResponse { committed: true, already_committed: false })
    }

    /// Once every part is in: assemble them in frame order (read back from
    /// the job folder one at a time), keep and serve the result, let the
    /// render tasks go. Runs once.
    fn assemble_if_complete(&self) {
        let Some(p) = &self.prep else { return };
        if p.done() < p.parts.len() as u32 || p.assembling.swap(true, Ordering::SeqCst) {
            return;
        }
        let t = Instant::now();
        let mut parts = p.parts.iter().map(|&k| {
            std::fs::read(p.path(k)).map_err(|e| sweep_core::PrepareError::Undecodable(format!("preprocess part of frame {k}: {e}")))
        });
        match self.integrator.prepare_from_parts(&self.world, &mut parts) {
            Ok(bytes) => {
                let d = codec::sha256(&bytes);
                // Served from the job folder, so the coordinator does not hold
                // it (in memory only if it cannot be written: a full disk).
                let path = p.dir.join("assembled.bin");
                let disk = lock(&self.store).disk.clone();
                let blob = match disk.write_file(&path, &bytes) {
                    Ok(()) => super::job::Blob::File { path, len: bytes.len() as u64 },
                    Err(e) => {
                        tracing::warn!("cannot keep the assembled preprocess in {}: {e}; serving it from memory", path.display());
                        super::job::Blob::Memory(std::sync::Arc::new(bytes))
                    }
                };
                let _ = self.preprocess.set((blob, d));
                tracing::info!(
                    target: "sweep::preprocess",
                    seconds = format!("{:.1}", p.started.elapsed().as_secs_f64()),
                    assembly_ms = t.elapsed().as_millis() as u64,
                    summary = self.integrator.prepared_summary().map(|s| s.detail).unwrap_or_default(),
                    "preprocess assembled from its parts"
                );
                self.ready.send_replace(true);
                self.changed();
            }
            Err(e) => {
                // Each part was checked when it came in: this is the job folder
                // changing under us, not a worker's fault.
                let m = format!("cannot assemble the preprocess from its parts: {e}");
                tracing::error!("{m}");
                self.finish(Outcome::Failed(m));
            }
        }
    }
}
