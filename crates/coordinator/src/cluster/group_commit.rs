//! Group commit: the `Committed` records of every result waiting at one
//! moment are made durable by one journal fsync, and acknowledged together.
//!
//! A commit ([`super::commit`]) first writes its result, outside every
//! lock, to a temporary file of its own in `results/` and fsyncs it
//! ([`crate::diskio::Disk::stage`]); those fsyncs run in parallel. It then
//! queues a [`Staged`] entry here and waits. Whichever waiting thread finds
//! no batch in progress becomes the leader: it takes every queued entry
//! (the batch) and, holding the store lock throughout,
//!
//! 1. asks the ledger for each entry's verdict (duplicates, stale, expired,
//!    never-granted or wrong-worker leases, verified grants of an earlier
//!    run: exactly the check the serial commit made, at the same point:
//!    under the store lock, after every earlier acknowledged commit reached
//!    the scheduler). A second entry for a key already accepted in this
//!    batch is put back for the next batch, where it meets the first one's
//!    outcome as it would have serially;
//! 2. renames each accepted entry's file to its key's name
//!    (`results/<iteration>_<frame>.bin`) and removes the others';
//! 3. fsyncs `results/` (the renames are durable), then appends all the
//!    accepted entries' records with one write and one fsync
//!    ([`Store::append_all`]);
//! 4. commits them in the scheduler; then every entry of the batch gets its
//!    verdict and the waiters are woken. While a batch is being written the
//!    next one queues up, so under load a batch holds whatever arrived
//!    during one journal fsync.
//!
//! Why nothing acknowledged is lost, and nothing is merged that should not be
//! (kill -9 at any instant; a power cut too, on a filesystem that honours
//! fsync):
//!
//! - **Acknowledged ⇒ journaled.** A waiter returns `Committed` only after
//!   step 3 returned Ok, i.e. after the journal's fsync covering its record.
//!   Its file's data were fsynced before the rename, and the rename before
//!   the record (the directory fsync), so on any restart the record's file
//!   exists with the record's SHA-256, and resume (serve.rs) commits it.
//! - **All or nothing per batch.** The records are one `write` followed by
//!   one fsync. A crash before the fsync can leave any prefix of them (the
//!   journal decoder keeps whole, CRC-valid records and truncates a torn
//!   tail); none of those was acknowledged, and each one that survives names
//!   a whole, durable file, so resume may commit it: a result that was
//!   never acknowledged being committed is harmless (the worker retries and
//!   is told "already committed", or the task simply is not rendered again).
//!   A write that fails (a full disk) is cut back to the length before the
//!   batch, its renamed files are removed, and every entry is told to retry
//!   (RESOURCE_EXHAUSTED): nothing is acknowledged, the workers keep their
//!   results, and the job resumes when a write succeeds again.
//! - **A file without a record is never read.** A result is read back only
//!   through a `Committed` record naming its key (resume, the merger), so a
//!   staged temporary (`.<i>_<f>.bin.<pid>.tmp.c<n>`) is removed at the next
//!   start as debris, and a renamed file whose record never became durable
//!   is removed at resume (serve.rs) or replaced when its key is committed.
//!   A key's file is renamed only after the ledger accepted a result for it,
//!   that is while no record for the key is in the journal, so a file that
//!   a durable record names is never overwritten.
//! - **The verdict is as strict as before** (step 1 above): the same call,
//!   under the same lock, in arrival order within a batch, and a batch's
//!   commits reach the scheduler before the next batch is judged.
//! - **The bytes are unchanged.** The merger (merger.rs) sums an iteration
//!   only when all its results are committed, in frame order, reading the
//!   files back; the order in which commits are acknowledged is invisible
//!   to it.

use std::collections::{BTreeSet, VecDeque};
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex};

use sweep_job::journal::Record;
use sweep_job::{LeaseId, Refusal, Scheduler, Submit, TaskKey};

use super::lock;
use crate::journal::Store;

/// A result whose file is written and fsynced under a temporary name, waiting for its batch.
#[derive(Debug)]
pub struct Staged {
    pub key: TaskKey,
    pub lease: LeaseId,
    pub worker: u64,
    /// The lease's tag verifies (leasetag.rs).
    pub granted: bool,
    pub digest: [u8; 32],
    /// The fsynced temporary file in `results/` (renamed or removed by the batch).
    pub tmp: PathBuf,
    /// Its `Committed` record.
    pub record: Record,
}

/// What became of a staged result.
#[derive(Debug)]
pub enum Verdict {
    /// Journaled (fsynced) and committed in the scheduler: acknowledge.
    Committed,
    /// Already committed under this lease: acknowledge, nothing written.
    Duplicate,
    /// The ledger refused it (nothing written).
    Refused(Refusal),
    /// A write failed (a full disk): nothing committed, the worker retries.
    Disk { what: &'static str, error: Arc<anyhow::Error> },
    /// The journal cannot be appended to any more (a failed cut-back).
    Broken(String),
}

#[derive(Default)]
struct Queue {
    next: u64,
    waiting: VecDeque<(u64, Staged)>,
    /// A leader is writing a batch.
    leading: bool,
    in_batch: usize,
    done: std::collections::HashMap<u64, Verdict>,
}

/// The queue of staged results and its leader/follower hand-off.
#[derive(Default)]
pub struct GroupCommit {
    q: Mutex<Queue>,
    cv: Condvar,
}

impl GroupCommit {
    /// Commit `s` in the next batch (this thread may write it, or wait for
    /// another that does) and return its verdict. Blocking.
    pub fn commit(&self, store: &Mutex<Store>, sched: &Mutex<Scheduler>, now_ms: &dyn Fn() -> u64, s: Staged) -> Verdict {
        let mut q = lock(&self.q);
        let me = q.next;
        q.next += 1;
        q.waiting.push_back((me, s));
        loop {
            if let Some(v) = q.done.remove(&me) {
                return v;
            }
            if q.leading {
                q = self.cv.wait(q).unwrap_or_else(|e| e.into_inner());
                continue;
            }
            q.leading = true;
            let batch: Vec<(u64, Staged)> = q.waiting.drain(..).collect();
            let tickets: Vec<u64> = batch.iter().map(|(t, _)| *t).collect();
            q.in_batch = batch.len();
            drop(q);
            let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_batch(store, sched, now_ms, batch)));
            q = lock(&self.q);
            match ran {
                Ok((verdicts, deferred)) => {
                    q.done.extend(verdicts);
                    for e in deferred.into_iter().rev() {
                        q.waiting.push_front(e);
                    }
                }
                // Never leave a waiter hanging: a panic answers the whole batch.
                Err(_) => {
                    for t in tickets {
                        q.done.insert(t, Verdict::Broken("the group commit panicked".into()));
                    }
                }
            }
            q.leading = false;
            q.in_batch = 0;
            self.cv.notify_all();
        }
    }

    /// Results queued or in the batch being written.
    pub fn in_flight(&self) -> usize {
        let q = lock(&self.q);
        q.waiting.len() + q.in_batch
    }

    /// Results queued for the next batch (not in the one being written).
    pub fn queued(&self) -> usize {
        lock(&self.q).waiting.len()
    }
}

type Batch = (Vec<(u64, Verdict)>, Vec<(u64, Staged)>);

/// One batch (steps 1–4 of the header): the verdicts, and the entries put
/// back for the next batch (a second result for a key accepted in this one).
fn run_batch(store: &Mutex<Store>, sched: &Mutex<Scheduler>, now_ms: &dyn Fn() -> u64, batch: Vec<(u64, Staged)>) -> Batch {
    let mut store = lock(store);
    let mut out = Vec::with_capacity(batch.len());
    let mut deferred = Vec::new();
    if let Some(why) = store.broken() {
        let why = why.to_string();
        for (t, e) in batch {
            let _ = std::fs::remove_file(&e.tmp);
            out.push((t, Verdict::Broken(why.clone())));
        }
        return (out, deferred);
    }
    // 1. The ledger's verdicts.
    let mut accepted = Vec::new();
    {
        let mut s = lock(sched);
        let now = now_ms();
        let mut keys = BTreeSet::new();
        for (t, e) in batch {
            if keys.contains(&e.key) {
                deferred.push((t, e));
                continue;
            }
            match s.check_submit_from(e.worker, e.key, e.lease, now, e.granted) {
                Ok(Submit::Accept) => {
                    keys.insert(e.key);
                    accepted.push((t, e));
                }
                Ok(Submit::Duplicate) => {
                    let _ = std::fs::remove_file(&e.tmp);
                    out.push((t, Verdict::Duplicate));
                }
                Err(r) => {
                    tracing::warn!(worker = e.worker, key = %e.key, "result refused: {r}");
                    let _ = std::fs::remove_file(&e.tmp);
                    out.push((t, Verdict::Refused(r)));
                }
            }
        }
    }
    if accepted.is_empty() {
        return (out, deferred);
    }
    // 2. Each accepted file under its key's name.
    let mut placed = Vec::with_capacity(accepted.len());
    for (t, e) in accepted {
        let dst = store.result_path(e.key);
        match std::fs::rename(&e.tmp, &dst) {
            Ok(()) => placed.push((t, e)),
            Err(err) => {
                let _ = std::fs::remove_file(&e.tmp);
                let error = anyhow::Error::new(err).context(format!("{}: cannot rename into place", dst.display()));
                out.push((t, Verdict::Disk { what: "result file", error: Arc::new(error) }));
            }
        }
    }
    if placed.is_empty() {
        return (out, deferred);
    }
    // 3. The renames durable, then the records with one fsync.
    let dir = store.results_dir();
    let records: Vec<Record> = placed.iter().map(|(_, e)| e.record.clone()).collect();
    let written = crate::diskio::sync_dir(&dir)
        .map_err(|e| (anyhow::Error::new(e).context(format!("{}: cannot sync", dir.display())), "result directory"))
        .and_then(|()| store.append_all(&records).map_err(|e| (e, "journal")));
    if let Err((error, what)) = written {
        // Not journaled, so not committed: the files go too (space).
        let error = Arc::new(error);
        for (t, e) in placed {
            store.remove_result(e.key);
            out.push((t, Verdict::Disk { what, error: error.clone() }));
        }
        return (out, deferred);
    }
    // 4. The scheduler follows the journal.
    let mut s = lock(sched);
    for (t, e) in placed {
        let v = match s.commit(e.key, Some(e.lease), e.digest) {
            Submit::Accept => Verdict::Committed,
            Submit::Duplicate => Verdict::Duplicate,
        };
        out.push((t, v));
    }
    (out, deferred)
}

#[cfg(test)]
#[path = "group_commit_tests.rs"]
mod tests;
