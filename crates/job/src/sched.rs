//! The task table of one job: leases, the commit ledger, retries, holds.
//!
//! States of a task: `Pending{not_before}` → `Leased{lease, worker,
//! expires}` → `Committed{lease, digest}`; a lost or failed lease goes back
//! to `Pending` with a backoff. The job as a whole can be `held` (a task
//! failed on too many different workers) or cancelled.

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap};

/// THE identity of a task: its random streams derive from (seed, key) only.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TaskKey {
    pub iteration: u32,
    pub frame: u32,
}

impl std::fmt::Display for TaskKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "(iteration {}, frame {})", self.iteration, self.frame)
    }
}

pub type WorkerId = u64;

/// A lease is named by the coordinator's run (epoch, bumped at every start,
/// so a lease from before a restart is never mistaken for a live one) and a
/// sequence number within the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct LeaseId {
    pub epoch: u32,
    pub seq: u64,
}

#[derive(Clone, Debug)]
pub struct Config {
    /// How long a lease lives without a renewal (heartbeat).
    pub lease_ms: u64,
    /// Backoff before a requeued task may be leased again: base · 2^(attempt-1), capped.
    pub backoff_base_ms: u64,
    pub backoff_cap_ms: u64,
    /// Reported failures on this many different workers put the job on hold.
    pub max_failed_workers: usize,
    /// Lost (expired) leases on this many different workers put the job on hold.
    pub max_lost_workers: usize,
    /// Iterations that may be open beyond the oldest unfinished one.
    pub max_ahead: u32,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            lease_ms: 30_000,
            backoff_base_ms: 1_000,
            backoff_cap_ms: 60_000,
            max_failed_workers: 3,
            max_lost_workers: 5,
            max_ahead: 4,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum TaskState {
    Pending { not_before: u64 },
    Leased { lease: LeaseId, worker: WorkerId, expires: u64 },
    /// `lease` is None for a commit restored from an older journal without one.
    Committed { lease: Option<LeaseId>, digest: [u8; 32] },
}

#[derive(Clone, Debug)]
pub struct Task {
    pub state: TaskState,
    /// Grants so far (informational: the result never depends on it).
    pub attempts: u32,
    pub requeues: u32,
    pub failed_on: BTreeSet<WorkerId>,
    pub lost_on: BTreeSet<WorkerId>,
    pub last_error: Option<String>,
}

impl Task {
    fn new() -> Task {
        Task {
            state: TaskState::Pending { not_before: 0 },
            attempts: 0,
            requeues: 0,
            failed_on: BTreeSet::new(),
            lost_on: BTreeSet::new(),
            last_error: None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LeaseGrant {
    pub key: TaskKey,
    pub lease: LeaseId,
    pub expires: u64,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Grant {
    Task(LeaseGrant),
    /// Nothing to lease now; ask again after this long.
    Wait { retry_after_ms: u64 },
    /// Every task is committed (or the job was cancelled): workers may leave.
    Done,
    Held(String),
}

/// A submission that passed the ledger.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Submit {
    /// First verified result for the key: commit it.
    Accept,
    /// The key was already committed under this very lease: acknowledge, drop.
    Duplicate,
}

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error("lease {}:{} expired (or was revoked) before its result arrived", .0.epoch, .0.seq)]
    Expired(LeaseId),
    #[error("lease {}:{} was never granted", .0.epoch, .0.seq)]
    NeverGranted(LeaseId),
    #[error("lease {}:{} belongs to another run of the coordinator", .0.epoch, .0.seq)]
    StaleEpoch(LeaseId),
    #[error("lease {}:{} was granted for {granted}, not {key}", .lease.epoch, .lease.seq)]
    WrongKey { lease: LeaseId, granted: TaskKey, key: TaskKey },
    #[error("lease {}:{} is held by another worker", .0.epoch, .0.seq)]
    WrongWorker(LeaseId),
    #[error("task {0} is not part of this job")]
    NoSuchTask(TaskKey),
}

#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    pub granted: u64,
    pub requeued: u64,
    pub expired: u64,
    pub refused: u64,
    pub duplicates: u64,
    pub failures: u64,
    pub committed: u64,
}

#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub pending: u64,
    pub leased: u64,
    pub committed: u64,
    /// Tasks the job will have in all (None while a time budget may still cut it short
    /// and the iteration count is open-ended).
    pub total: Option<u64>,
}

pub struct Scheduler {
    cfg: Config,
    frames: std::ops::Range<u32>,
    iterations: u32,
    opened: u32,
    stop_opening: bool,
    tasks: BTreeMap<TaskKey, Task>,
    leases: HashMap<LeaseId, (TaskKey, WorkerId)>,
    epoch: u32,
    next_seq: u64,
    held: Option<String>,
    cancelled: bool,
    committed_per_iteration: BTreeMap<u32, u32>,
    /// Lowest iteration with a task not yet committed.
    oldest_open: u32,
    pub counters: Counters,
}

impl Scheduler {
    /// A job over `frames` × `iterations` (iterations may be u32::MAX with a
    /// time budget: tasks are created one iteration at a time, as needed).
    pub fn new(cfg: Config, frames: std::ops::Range<u32>, iterations: u32, epoch: u32) -> Scheduler {
        assert!(!frames.is_empty(), "a job needs at least one frame");
        Scheduler {
            cfg,
            frames,
            iterations: iterations.max(1),
            opened: 0,
            stop_opening: false,
            tasks: BTreeMap::new(),
            leases: HashMap::new(),
            epoch,
            next_seq: 0,
            held: None,
            cancelled: false,
            committed_per_iteration: BTreeMap::new(),
            oldest_open: 0,
            counters: Counters::default(),
        }
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }
    pub fn epoch(&self) -> u32 {
        self.epoch
    }
    pub fn frames(&self) -> std::ops::Range<u32> {
        self.frames.clone()
    }
    fn nframes(&self) -> u32 {
        self.frames.end - self.frames.start
    }
    /// Iterations whose tasks exist.
    pub fn opened(&self) -> u32 {
        self.opened
    }
    /// The number of iterations the job will end with (so far as known).
    pub fn final_iterations(&self) -> u32 {
        if self.stop_opening { self.opened.max(1) } else { self.iterations }
    }
    pub fn hold_reason(&self) -> Option<&str> {
        self.held.as_deref()
    }
    pub fn is_cancelled(&self) -> bool {
        self.cancelled
    }
    pub fn task(&self, key: &TaskKey) -> Option<&Task> {
        self.tasks.get(key)
    }
    pub fn tasks(&self) -> impl Iterator<Item = (&TaskKey, &Task)> {
        self.tasks.iter()
    }

    fn backoff(&self, attempt: u32) -> u64 {
        let shift = attempt.saturating_sub(1).min(30);
        self.cfg.backoff_base_ms.saturating_mul(1u64 << shift).min(self.cfg.backoff_cap_ms)
    }

    /// No new iterations after the ones open now (a time budget ran out).
    pub fn stop_opening(&mut self) {
        if !self.stop_opening {
            self.stop_opening = true;
            if self.opened == 0 {
                self.open_next();
            }
        }
    }
    /// Restore a stop recorded in the journal: the job ends with `opened` iterations.
    pub fn restore_stop(&mut self, opened: u32) {
        while self.opened < opened.min(self.iterations) {
            self.open_next();
        }
        self.stop_opening = true;
    }
    pub fn is_stopped(&self) -> bool {
        self.stop_opening
    }

    fn open_next(&mut self) {
        let it = self.opened;
        for frame in self.frames.clone() {
            self.tasks.insert(TaskKey { iteration: it, frame }, Task::new());
        }
        self.opened += 1;
    }

    fn iteration_done(&self, it: u32) -> bool {
        self.committed_per_iteration.get(&it).copied().unwrap_or(0) >= self.nframes()
    }

    fn advance_oldest(&mut self) {
        while self.oldest_open < self.opened && self.iteration_done(self.oldest_open) {
            self.oldest_open += 1;
        }
    }

    fn any_pending_open(&self) -> bool {
        self.tasks
            .range(TaskKey { iteration: self.oldest_open, frame: 0 }..)
            .any(|(_, t)| matches!(t.state, TaskState::Pending { .. }))
    }

    /// Open iterations while every open task is taken and the window allows.
    fn maybe_open(&mut self) {
        while !self.stop_opening
            && !self.cancelled
            && self.opened < self.iterations
            && self.opened < self.oldest_open.saturating_add(self.cfg.max_ahead.max(1))
            && !self.any_pending_open()
        {
            self.open_next();
        }
    }

    pub fn is_done(&self) -> bool {
        self.cancelled || (self.opened >= self.final_iterations() && self.oldest_open >= self.opened)
    }

    /// Lease the lowest pending key to `worker`.
    pub fn grant(&mut self, worker: WorkerId, now: u64) -> Grant {
        if self.is_done() {
            return Grant::Done;
        }
        if let Some(r) = &self.held {
            return Grant::Held(r.clone());
        }
        self.maybe_open();
        let mut found = None;
        let mut wait: Option<u64> = None;
        for (k, t) in self.tasks.range(TaskKey { iteration: self.oldest_open, frame: 0 }..) {
            if let TaskState::Pending { not_before } = t.state {
                if not_before <= now {
                    found = Some(*k);
                    break;
                }
                let w = not_before - now;
                wait = Some(wait.map_or(w, |x| x.min(w)));
            }
        }
        let Some(key) = found else {
            return Grant::Wait { retry_after_ms: wait.unwrap_or((self.cfg.lease_ms / 3).max(1)).max(1) };
        };
        let lease = LeaseId { epoch: self.epoch, seq: self.next_seq };
        self.next_seq += 1;
        let expires = now + self.cfg.lease_ms;
        let t = self.tasks.get_mut(&key).expect("found above");
        t.state = TaskState::Leased { lease, worker, expires };
        t.attempts += 1;
        self.leases.insert(lease, (key, worker));
        self.counters.granted += 1;
        Grant::Task(LeaseGrant { key, lease, expires })
    }

    /// Heartbeat: extend a live lease. False means it is revoked: drop it.
    pub fn renew(&mut self, worker: WorkerId, lease: LeaseId, now: u64) -> bool {
        let Some(&(key, w)) = self.leases.get(&lease) else { return false };
        if w != worker {
            return false;
        }
        let lease_ms = self.cfg.lease_ms;
        match self.tasks.get_mut(&key).map(|t| &mut t.state) {
            Some(TaskState::Leased { lease: l, expires, .. }) if *l == lease && *expires > now => {
                *expires = now + lease_ms;
                true
            }
            _ => false,
        }
    }

    /// Whether `key` was committed under `lease`: a heartbeat that races the
    /// acknowledgement of its own submission names a lease just used up,
    /// which is not a revocation.
    pub fn committed_under(&self, key: TaskKey, lease: LeaseId) -> bool {
        matches!(self.tasks.get(&key).map(|t| &t.state), Some(TaskState::Committed { lease: Some(l), .. }) if *l == lease)
    }

    /// Leases of `worker` still live.
    pub fn leases_of(&self, worker: WorkerId) -> Vec<(TaskKey, LeaseId)> {
        let mut v: Vec<_> = self.leases.iter().filter(|(_, (_, w))| *w == worker).map(|(l, (k, _))| (*k, *l)).collect();
        v.sort();
        v
    }

    fn requeue(&mut self, key: TaskKey, now: u64, lost_by: Option<WorkerId>, failed_by: Option<(WorkerId, String)>) {
        let Some(t) = self.tasks.get_mut(&key) else { return };
        if let TaskState::Leased { lease, .. } = t.state {
            self.leases.remove(&lease);
        }
        t.requeues += 1;
        if let Some(w) = lost_by {
            t.lost_on.insert(w);
        }
        if let Some((w, e)) = failed_by {
            t.failed_on.insert(w);
            t.last_error = Some(e);
        }
        let n = t.requeues;
        let (lost, failed) = (t.lost_on.len(), t.failed_on.len());
        let last = t.last_error.clone();
        let not_before = now + self.backoff(n);
        if let Some(t) = self.tasks.get_mut(&key) {
            t.state = TaskState::Pending { not_before };
        }
        self.counters.requeued += 1;
        if self.held.is_none() {
            if failed >= self.cfg.max_failed_workers {
                self.held = Some(format!(
                    "task {key} failed on {failed} different workers; last error: {}",
                    last.unwrap_or_default()
                ));
            } else if lost >= self.cfg.max_lost_workers {
                self.held = Some(format!("task {key} lost its lease on {lost} different workers (does it kill them?)"));
            }
        }
    }

    /// Requeue every lease whose time is up. Returns the keys requeued.
    pub fn expire(&mut self, now: u64) -> Vec<(TaskKey, WorkerId)> {
        let expired: Vec<(TaskKey, WorkerId)> = self
            .tasks
            .range(TaskKey { iteration: self.oldest_open, frame: 0 }..)
            .filter_map(|(k, t)| match t.state {
                TaskState::Leased { worker, expires, .. } if expires <= now => Some((*k, worker)),
                _ => None,
            })
            .collect();
        for &(k, w) in &expired {
            self.requeue(k, now, Some(w), None);
            self.counters.expired += 1;
        }
        expired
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
            Ok(Submit::Duplicate) => self.counters.duplicates += 1,
            Err(_) => self.counters.refused += 1,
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
                self.counters.expired += 1;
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
        self.counters.committed += 1;
        self.advance_oldest();
        Submit::Accept
    }

    /// A worker reports that it could not run a task.
    pub fn fail(&mut self, worker: WorkerId, key: TaskKey, lease: LeaseId, error: &str, now: u64) -> Result<(), Refusal> {
        match self.leases.get(&lease) {
            Some(&(k, w)) if k == key && w == worker => {
                self.counters.failures += 1;
                self.requeue(key, now, None, Some((worker, error.to_string())));
                Ok(())
            }
            Some(_) => Err(Refusal::WrongKey { lease, granted: key, key }),
            None => Err(Refusal::Expired(lease)),
        }
    }

    /// A worker leaves (or is declared dead): its leases go back to the
    /// queue at once, with no failure counted.
    pub fn release_worker(&mut self, worker: WorkerId) -> Vec<TaskKey> {
        let mine: Vec<(TaskKey, LeaseId)> = self.leases_of(worker);
        for (k, l) in &mine {
            self.leases.remove(l);
            if let Some(t) = self.tasks.get_mut(k) {
                t.state = TaskState::Pending { not_before: 0 };
            }
        }
        mine.into_iter().map(|(k, _)| k).collect()
    }

    pub fn hold(&mut self, reason: String) {
        self.held.get_or_insert(reason);
    }
    /// Release a hold (like condor_release): failure counts start afresh.
    pub fn release(&mut self) {
        self.held = None;
        for t in self.tasks.values_mut() {
            t.failed_on.clear();
            t.lost_on.clear();
        }
    }
    pub fn cancel(&mut self) {
        self.cancelled = true;
        self.leases.clear();
    }

    pub fn counts(&self) -> Counts {
        let mut c = Counts::default();
        for t in self.tasks.values() {
            match t.state {
                TaskState::Pending { .. } => c.pending += 1,
                TaskState::Leased { .. } => c.leased += 1,
                TaskState::Committed { .. } => c.committed += 1,
            }
        }
        let fi = self.final_iterations();
        c.total = (fi != u32::MAX).then(|| fi as u64 * self.nframes() as u64);
        c
    }

    /// Committed iterations of each frame (not necessarily contiguous).
    pub fn committed_of_frame(&self, frame: u32) -> u32 {
        self.tasks
            .iter()
            .filter(|(k, t)| k.frame == frame && matches!(t.state, TaskState::Committed { .. }))
            .count() as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cfg() -> Config {
        Config { lease_ms: 100, backoff_base_ms: 10, backoff_cap_ms: 80, max_ahead: 2, ..Config::default() }
    }

    fn lease_of(g: Grant) -> LeaseGrant {
        match g {
            Grant::Task(l) => l,
            other => panic!("expected a task, got {other:?}"),
        }
    }

    #[test]
    fn lowest_key_first_and_done_at_the_end() {
        let mut s = Scheduler::new(cfg(), 0..2, 2, 1);
        let a = lease_of(s.grant(1, 0));
        let b = lease_of(s.grant(1, 0));
        assert_eq!((a.key, b.key), (TaskKey { iteration: 0, frame: 0 }, TaskKey { iteration: 0, frame: 1 }));
        for g in [a, b] {
            assert_eq!(s.check_submit(1, g.key, g.lease, 1), Ok(Submit::Accept));
            assert_eq!(s.commit(g.key, Some(g.lease), [0; 32]), Submit::Accept);
        }
        let c = lease_of(s.grant(2, 2));
        assert_eq!(c.key.iteration, 1);
        let d = lease_of(s.grant(2, 2));
        s.commit(c.key, Some(c.lease), [0; 32]);
        assert!(!s.is_done());
        s.commit(d.key, Some(d.lease), [0; 32]);
        assert!(s.is_done());
        assert_eq!(s.grant(3, 3), Grant::Done);
    }

    #[test]
    fn duplicate_is_acknowledged_and_changes_nothing() {
        let mut s = Scheduler::new(cfg(), 0..1, 1, 1);
        let g = lease_of(s.grant(1, 0));
        assert_eq!(s.check_submit(1, g.key, g.lease, 1), Ok(Submit::Accept));
        s.commit(g.key, Some(g.lease), [1; 32]);
        assert_eq!(s.check_submit(1, g.key, g.lease, 2), Ok(Submit::Duplicate));
        assert_eq!(s.commit(g.key, Some(g.lease), [1; 32]), Submit::Duplicate);
        assert_eq!(s.counters.committed, 1);
        // A heartbeat naming the used-up lease: not renewable, not revoked.
        assert!(!s.renew(1, g.lease, 3));
        assert!(s.committed_under(g.key, g.lease));
        assert!(!s.committed_under(g.key, LeaseId { epoch: 1, seq: 99 }));
    }

    /// After a restart (epoch 2), a result under an epoch-1 lease whose
    /// grant the caller verified is accepted while its key is uncommitted,
    /// even in an iteration this run has not opened; its retry is a
    /// duplicate; another old lease for the committed key is refused. A key
    /// of the job that is merely not open yet is a stale or never-granted
    /// lease (retryable in spirit: FAILED_PRECONDITION), not "not part of
    /// this job".
    #[test]
    fn a_verified_lease_of_an_earlier_run_commits_once() {
        let mut s = Scheduler::new(cfg(), 0..2, 10, 2);
        let key = TaskKey { iteration: 3, frame: 1 };
        let old = LeaseId { epoch: 1, seq: 17 };
        assert_eq!(s.check_submit(5, key, old, 0), Err(Refusal::StaleEpoch(old)));
        assert_eq!(s.check_submit(5, key, LeaseId { epoch: 2, seq: 0 }, 0), Err(Refusal::NeverGranted(LeaseId { epoch: 2, seq: 0 })));
        assert_eq!(s.check_submit_from(5, key, old, 0, true), Ok(Submit::Accept));
        assert_eq!(s.commit(key, Some(old), [4; 32]), Submit::Accept);
        assert_eq!(s.check_submit_from(6, key, old, 0, true), Ok(Submit::Duplicate));
        // A live lease of this run, from its grantee under a new worker id.
        let live = lease_of(s.grant(7, 0));
        assert_eq!(s.check_submit(8, live.key, live.lease, 1), Err(Refusal::WrongWorker(live.lease)));
        assert_eq!(s.check_submit_from(8, live.key, live.lease, 1, true), Ok(Submit::Accept));
        let other = LeaseId { epoch: 1, seq: 18 };
        assert_eq!(s.check_submit_from(6, key, other, 0, true), Err(Refusal::StaleEpoch(other)));
        let outside = TaskKey { iteration: 10, frame: 0 };
        assert_eq!(s.check_submit_from(6, outside, other, 0, true), Err(Refusal::NoSuchTask(outside)));
        assert_eq!(s.check_submit(6, TaskKey { iteration: 0, frame: 2 }, other, 0), Err(Refusal::NoSuchTask(TaskKey { iteration: 0, frame: 2 })));
    }

    #[test]
    fn expired_and_never_granted_are_refused() {
        let mut s = Scheduler::new(cfg(), 0..1, 1, 7);
        let g = lease_of(s.grant(1, 0));
        assert_eq!(s.expire(100).len(), 1);
        assert_eq!(s.check_submit(1, g.key, g.lease, 101), Err(Refusal::Expired(g.lease)));
        let never = LeaseId { epoch: 7, seq: 99 };
        assert_eq!(s.check_submit(1, g.key, never, 101), Err(Refusal::NeverGranted(never)));
        let old = LeaseId { epoch: 6, seq: 0 };
        assert_eq!(s.check_submit(1, g.key, old, 101), Err(Refusal::StaleEpoch(old)));
        // Backoff: not before 100 + 10.
        assert!(matches!(s.grant(2, 105), Grant::Wait { retry_after_ms: 5 }));
        let h = lease_of(s.grant(2, 110));
        assert_eq!(h.key, g.key);
        // A lease past its time is refused even before the sweeper ran.
        assert_eq!(s.check_submit(2, h.key, h.lease, 210), Err(Refusal::Expired(h.lease)));
    }

    #[test]
    fn heartbeats_keep_a_lease_alive() {
        let mut s = Scheduler::new(cfg(), 0..1, 1, 1);
        let g = lease_of(s.grant(1, 0));
        for t in (50..1000).step_by(50) {
            assert!(s.renew(1, g.lease, t));
            assert!(s.expire(t).is_empty());
        }
        assert!(!s.renew(2, g.lease, 1000), "only the holder renews");
        assert_eq!(s.check_submit(1, g.key, g.lease, 1000), Ok(Submit::Accept));
    }

    #[test]
    fn three_different_workers_failing_puts_the_job_on_hold() {
        let mut s = Scheduler::new(cfg(), 0..1, 1, 1);
        let mut now = 0;
        for w in [1, 1, 2] {
            let g = lease_of(s.grant(w, now));
            s.fail(w, g.key, g.lease, "boom", now).unwrap();
            now += 1000;
        }
        assert!(s.hold_reason().is_none(), "two distinct workers so far");
        let g = lease_of(s.grant(3, now));
        s.fail(3, g.key, g.lease, "boom", now).unwrap();
        let r = s.hold_reason().unwrap().to_string();
        assert!(r.contains("3 different workers") && r.contains("boom"), "{r}");
        assert!(matches!(s.grant(4, now + 1000), Grant::Held(_)));
        s.release();
        assert!(matches!(s.grant(4, now + 1000), Grant::Task(_)));
    }

    #[test]
    fn time_budget_stops_opening_iterations() {
        let mut s = Scheduler::new(cfg(), 0..2, u32::MAX, 1);
        let a = lease_of(s.grant(1, 0));
        s.stop_opening();
        let b = lease_of(s.grant(1, 0));
        assert_eq!(s.grant(1, 0), Grant::Wait { retry_after_ms: 33 });
        s.commit(a.key, Some(a.lease), [0; 32]);
        s.commit(b.key, Some(b.lease), [0; 32]);
        assert!(s.is_done());
        assert_eq!(s.final_iterations(), 1);
    }

    #[derive(Clone, Debug)]
    enum Op {
        Grant(u64),
        Renew(u64),
        Advance(u64),
        Submit { worker: u64, pick: usize, forge: u8 },
        Fail { worker: u64, pick: usize },
        Leave(u64),
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            4 => (0u64..4).prop_map(Op::Grant),
            2 => (0u64..4).prop_map(Op::Renew),
            2 => (1u64..80).prop_map(Op::Advance),
            4 => (0u64..4, 0usize..64, 0u8..4).prop_map(|(worker, pick, forge)| Op::Submit { worker, pick, forge }),
            1 => (0u64..4, 0usize..64).prop_map(|(worker, pick)| Op::Fail { worker, pick }),
            1 => (0u64..4).prop_map(Op::Leave),
        ]
    }

    proptest! {
        /// Whatever happens, a key is committed at most once, only results
        /// under a lease that was live when they arrived are accepted, at
        /// most one live lease exists per key, and a well-behaved worker then
        /// finishes the job with every key committed exactly once.
        #[test]
        fn exactly_once_commit(ops in proptest::collection::vec(op(), 0..200)) {
            let mut s = Scheduler::new(Config { max_failed_workers: 99, max_lost_workers: 99, ..cfg() }, 0..3, 3, 5);
            let mut now = 0u64;
            let mut granted: Vec<(LeaseGrant, u64)> = Vec::new();
            let mut commits: BTreeMap<TaskKey, u32> = BTreeMap::new();
            for o in ops {
                match o {
                    Op::Grant(w) => if let Grant::Task(g) = s.grant(w, now) { granted.push((g, w)); },
                    Op::Renew(w) => for (_, l) in s.leases_of(w) { s.renew(w, l, now); },
                    Op::Advance(dt) => { now += dt; s.expire(now); },
                    Op::Submit { worker, pick, forge } => {
                        if granted.is_empty() { continue; }
                        let (g, holder) = granted[pick % granted.len()];
                        let (key, lease) = match forge {
                            0 => (g.key, LeaseId { epoch: 5, seq: g.lease.seq + 1000 }),
                            1 => (TaskKey { iteration: g.key.iteration, frame: (g.key.frame + 1) % 3 }, g.lease),
                            _ => (g.key, g.lease),
                        };
                        let live_before = s.leases_of(worker).contains(&(key, lease));
                        let live_unexpired = live_before && matches!(s.task(&key).map(|t| &t.state),
                            Some(TaskState::Leased { expires, .. }) if *expires > now);
                        match s.check_submit(worker, key, lease, now) {
                            Ok(Submit::Accept) => {
                                prop_assert!(live_unexpired && worker == holder);
                                prop_assert_eq!(s.commit(key, Some(lease), [0; 32]), Submit::Accept);
                                *commits.entry(key).or_default() += 1;
                            }
                            Ok(Submit::Duplicate) => prop_assert!(commits.contains_key(&key)),
                            Err(_) => prop_assert!(!live_unexpired || worker != holder),
                        }
                    }
                    Op::Fail { worker, pick } => {
                        if granted.is_empty() { continue; }
                        let (g, _) = granted[pick % granted.len()];
                        let _ = s.fail(worker, g.key, g.lease, "x", now);
                    }
                    Op::Leave(w) => { s.release_worker(w); }
                }
                // At most one live lease per key.
                let mut seen = BTreeSet::new();
                for w in 0..4 { for (k, _) in s.leases_of(w) { prop_assert!(seen.insert(k)); } }
            }
            prop_assert!(commits.values().all(|&n| n == 1));
            // Drain with one honest worker.
            let mut guard = 0;
            loop {
                guard += 1;
                prop_assert!(guard < 10_000);
                match s.grant(9, now) {
                    Grant::Task(g) => {
                        prop_assert_eq!(s.check_submit(9, g.key, g.lease, now), Ok(Submit::Accept));
                        s.commit(g.key, Some(g.lease), [0; 32]);
                        *commits.entry(g.key).or_default() += 1;
                    }
                    Grant::Wait { retry_after_ms } => { now += retry_after_ms; s.expire(now); }
                    Grant::Done => break,
                    Grant::Held(r) => prop_assert!(false, "held: {}", r),
                }
            }
            prop_assert_eq!(commits.len(), 9);
            prop_assert!(commits.values().all(|&n| n == 1));
            prop_assert_eq!(s.counters.committed, 9);
        }
    }
}
