//! The commit ledger: the verdict on a submitted result (live lease, right
//! key and worker, duplicate, earlier run) and the commit itself (first
//! verified result per key wins).

use super::{LeaseId, Scheduler, TaskKey, TaskState, WorkerId};

/// A submission that passed the ledger.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Submit {
    /// First verified result for the key: commit it.
    Accept,
    /// The key was already committed under this very lease: acknowledge, drop.
    Duplicate,
}

/// Why the ledger refuses a submitted result (or a failure report).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// The lease ran out (or was revoked) first; the task was requeued.
    #[error("lease {}:{} expired (or was revoked) before its result arrived", .0.epoch, .0.seq)]
    Expired(LeaseId),
    /// This run never granted that lease.
    #[error("lease {}:{} was never granted", .0.epoch, .0.seq)]
    NeverGranted(LeaseId),
    /// A lease of an earlier coordinator run without a valid tag.
    #[error("lease {}:{} belongs to another run of the coordinator", .0.epoch, .0.seq)]
    StaleEpoch(LeaseId),
    /// The lease was granted for another task.
    #[error("lease {}:{} was granted for {granted}, not {key}", .lease.epoch, .lease.seq)]
    WrongKey {
        /// The lease named.
        lease: LeaseId,
        /// The task it was granted for.
        granted: TaskKey,
        /// The task the submission named.
        key: TaskKey,
    },
    /// Another worker holds the lease.
    #[error("lease {}:{} is held by another worker", .0.epoch, .0.seq)]
    WrongWorker(LeaseId),
    /// The key is outside the job's frames and iterations.
    #[error("task {0} is not part of this job")]
    NoSuchTask(TaskKey),
}

impl Scheduler {
    /// Whether `key` was committed under `lease`: a heartbeat that races the
    /// acknowledgement of its own submission names a lease just used up,
    /// which is not a revocation.
    pub fn committed_under(&self, key: TaskKey, lease: LeaseId) -> bool {
        matches!(self.tasks.get(&key).map(|t| &t.state), Some(TaskState::Committed { lease: Some(l), .. }) if *l == lease)
    }

    /// The ledger's verdict on a result for `key` under `lease` from `worker`.
    pub fn check_submit(&mut self, worker: WorkerId, key: TaskKey, lease: LeaseId, now: u64) -> Result<Submit, Refusal> {
        self.check_submit_from(worker, key, lease, now, false)
    }

    /// Whether `key` is a task of this job at all (opened yet or not).
    pub fn in_job(&self, key: TaskKey) -> bool {
        self.frames.contains(&key.frame) && key.iteration < self.final_iterations()
    }

    /// [`Scheduler::check_submit`] for a lease whose grant the caller has
    /// verified (`granted`: coordinator/src/leasetag.rs, a MAC only the
    /// grantee received). Then a lease of an earlier run of the coordinator
    /// is accepted while its key is not committed (results are a function of
    /// (seed, key) alone, so the first verified one is THE result, whichever
    /// run leased it), and a live lease may come from the grantee under a new
    /// worker id (it registered again after a transient error).
    pub fn check_submit_from(&mut self, worker: WorkerId, key: TaskKey, lease: LeaseId, now: u64, granted: bool) -> Result<Submit, Refusal> {
        let r = if granted && lease.epoch < self.epoch {
            self.check_earlier_run(key, lease)
        } else {
            self.check_inner(worker, key, lease, now, granted)
        };
        match &r {
            Ok(Submit::Duplicate) => self.events.duplicates += 1,
            Err(_) => self.events.refused += 1,
            Ok(Submit::Accept) => {}
        }
        r
    }

    fn check_earlier_run(&self, key: TaskKey, lease: LeaseId) -> Result<Submit, Refusal> {
        if !self.in_job(key) {
            return Err(Refusal::NoSuchTask(key));
        }
        match self.tasks.get(&key).map(|t| &t.state) {
            Some(TaskState::Committed { lease: Some(l), .. }) if *l == lease => Ok(Submit::Duplicate),
            Some(TaskState::Committed { .. }) => Err(Refusal::StaleEpoch(lease)),
            _ => Ok(Submit::Accept),
        }
    }

    fn check_inner(&mut self, worker: WorkerId, key: TaskKey, lease: LeaseId, now: u64, verified: bool) -> Result<Submit, Refusal> {
        if !self.in_job(key) {
            return Err(Refusal::NoSuchTask(key));
        }
        // A key of the job whose iteration is not open (yet, in this run):
        // no live lease can name it.
        let Some(t) = self.tasks.get(&key) else {
            return Err(if lease.epoch != self.epoch { Refusal::StaleEpoch(lease) } else { Refusal::NeverGranted(lease) });
        };
        if let TaskState::Committed { lease: Some(l), .. } = t.state {
            if l == lease {
                return Ok(Submit::Duplicate);
            }
        }
        if lease.epoch != self.epoch {
            return Err(Refusal::StaleEpoch(lease));
        }
        let Some(&(granted, w)) = self.leases.get(&lease) else {
            return Err(if lease.seq < self.next_seq { Refusal::Expired(lease) } else { Refusal::NeverGranted(lease) });
        };
        if granted != key {
            return Err(Refusal::WrongKey { lease, granted, key });
        }
        if w != worker && !verified {
            return Err(Refusal::WrongWorker(lease));
        }
        if let TaskState::Leased { expires, .. } = t.state {
            if expires <= now {
                self.requeue(key, now, Some(w), None);
                self.events.expired += 1;
                return Err(Refusal::Expired(lease));
            }
        }
        Ok(Submit::Accept)
    }

    /// Commit a verified result (after `check_submit` said Accept and the
    /// result is durable). The first commit of a key wins; a later call for
    /// the same key changes nothing and says Duplicate. Any other lease on
    /// the key is revoked.
    pub fn commit(&mut self, key: TaskKey, lease: Option<LeaseId>, digest: [u8; 32]) -> Submit {
        if !self.tasks.contains_key(&key) {
            if key.iteration >= self.iterations || !self.frames.contains(&key.frame) {
                return Submit::Duplicate;
            }
            while self.opened <= key.iteration {
                self.open_next();
            }
        }
        let t = self.tasks.get_mut(&key).expect("opened above");
        match t.state {
            TaskState::Committed { .. } => return Submit::Duplicate,
            TaskState::Leased { lease: l, .. } => {
                self.leases.remove(&l);
            }
            TaskState::Pending { .. } => {}
        }
        t.state = TaskState::Committed { lease, digest };
        *self.committed_per_iteration.entry(key.iteration).or_default() += 1;
        self.events.committed += 1;
        self.advance_oldest();
        Submit::Accept
    }

}
