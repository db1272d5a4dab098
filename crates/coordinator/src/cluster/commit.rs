//! The commit of a complete upload: decode and validate, the ledger's
//! verdict under the store lock, the result file, the journal record
//! (fsynced), the scheduler's commit, then the merger is told.

use std::time::Instant;

use sweep_core::TaskResult;
use sweep_job::journal::Record;
use sweep_job::{Submit, TaskKey};
use sweep_proto::{ApiError, codec, pb};

use super::{Job, MergeItem, MergeMsg, Outcome, lock};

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
