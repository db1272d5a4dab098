//! The commit of a complete upload: decode and validate, the result file
//! written and fsynced under a temporary name, then the group commit
//! (group_commit.rs: the ledger's verdict under the store lock, the rename,
//! the journal record fsynced with its batch's, the scheduler's commit),
//! then the merger is told. The crash argument is in group_commit.rs.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use sweep_core::TaskResult;
use sweep_job::journal::Record;
use sweep_job::TaskKey;
use sweep_proto::{ApiError, codec, pb};

use super::group_commit::{Staged, Verdict};
use super::{Job, MergeItem, MergeMsg, Outcome, lock};

/// Tells apart the staged files of concurrent commits (of the same key too).
static STAGED: AtomicU64 = AtomicU64::new(0);

impl Job {
    /// Verify a complete upload and commit it (blocking: file I/O + fsync).
    pub(super) fn commit_blocking(&self, h: &pb::ResultHeader, data: Vec<u8>, received: Instant) -> Result<pb::SubmitResultResponse, ApiError> {
        let key: TaskKey = sweep_proto::required(h.key, "header.key")?.into();
        let lease = sweep_proto::required(h.lease, "header.lease")?.into();
        let result: TaskResult = postcard::from_bytes(&data)
            .map_err(|e| ApiError::Invalid(format!("the result of {key} does not decode: {e}")))?;
        self.validate(key, &result)?;
        let digest = codec::sha256(&data);
        let stats = result.stats.clone();
        // Only the bytes are kept while the result waits for its batch.
        drop(result);
        let granted = self.verified_grant(key, lease, &h.lease_tag);
        // A write that fails (a full disk) commits nothing and acknowledges
        // nothing: the worker is told to retry later and keeps its result.
        let busy = ApiError::Busy { retry_after_ms: 1000 };
        // The result's file, fsynced under a name of its own, outside every
        // lock (group_commit.rs: the batch renames it into place).
        let (path, disk) = {
            let store = lock(&self.store);
            (store.result_path(key), store.disk.clone())
        };
        let tag = format!("c{}", STAGED.fetch_add(1, Ordering::Relaxed));
        let tmp = match disk.stage(&path, &data, &tag) {
            Ok(t) => t,
            Err(e) => {
                self.disk_trouble("result file", &anyhow::Error::new(e).context(format!("{}: cannot write", path.display())));
                return Err(busy);
            }
        };
        drop(data);
        let record = Record::Committed {
            key,
            lease,
            sha256: digest,
            worker: h.worker_id,
            samples: stats.samples,
            rays: stats.rays,
            non_finite: stats.non_finite,
            seconds: stats.seconds,
        };
        let staged = Staged { key, lease, worker: h.worker_id, granted, digest, tmp, record };
        match self.group.commit(&self.store, &self.sched, &|| self.now_ms(), staged) {
            Verdict::Committed => {}
            Verdict::Duplicate => return Ok(pb::SubmitResultResponse { committed: false, already_committed: true }),
            Verdict::Refused(r) => {
                self.changed();
                return Err(r.into());
            }
            Verdict::Disk { what, error } => {
                self.disk_trouble(what, &error);
                return Err(busy);
            }
            Verdict::Broken(why) => {
                let m = format!("the journal cannot be appended to ({why}); stopping: run the same command to resume");
                tracing::error!("{m}");
                self.finish(Outcome::Failed(m.clone()));
                return Err(ApiError::Unavailable(m));
            }
        }
        self.disk_ok();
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
