//! The task table of one job: leases, the commit ledger, retries, holds.
//!
//! States of a task: `Pending{not_before}` → `Leased{lease, worker,
//! expires}` → `Committed{lease, digest}`; a lost or failed lease goes back
//! to `Pending` with a backoff. The job as a whole can be `held` (a task
//! failed on too many different workers) or cancelled.
//!
//! One concept per file: [`ids`] (the names of tasks, leases, workers),
//! [`config`], [`task`] (a task's state and the table's counts), this file
//! (the table itself: the window of open iterations, holds, counts),
//! [`lease`] (granting, renewing, expiring and requeueing leases) and
//! [`ledger`] (the verdict on a submitted result and the commit).

use std::collections::{BTreeMap, HashMap};

pub mod config;
pub mod ids;
pub mod lease;
pub mod ledger;
pub mod task;
#[cfg(test)]
mod tests;

pub use config::Config;
pub use ids::{LeaseId, TaskKey, WorkerId};
pub use lease::{Grant, LeaseGrant};
pub use ledger::{Refusal, Submit};
pub use task::{EventCounts, StateCounts, Task, TaskState};

/// The task table of one job and everything decided about its tasks:
/// which are open, leased, committed, held or cancelled.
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
    /// How often each scheduler event happened this run (status, logs).
    pub events: EventCounts,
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
            events: EventCounts::default(),
        }
    }

    /// The tunables this table runs with.
    pub fn config(&self) -> &Config {
        &self.cfg
    }
    /// This coordinator run's number (every lease it grants carries it).
    pub fn epoch(&self) -> u32 {
        self.epoch
    }
    /// The job's frames.
    pub fn frames(&self) -> std::ops::Range<u32> {
        self.frames.clone()
    }
    pub(super) fn nframes(&self) -> u32 {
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
    /// Why the job is on hold, if it is.
    pub fn hold_reason(&self) -> Option<&str> {
        self.held.as_deref()
    }
    /// Whether an operator cancelled the job.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled
    }
    /// The task of `key`, if its iteration is open.
    pub fn task(&self, key: &TaskKey) -> Option<&Task> {
        self.tasks.get(key)
    }
    /// Every task of the open iterations, in key order.
    pub fn tasks(&self) -> impl Iterator<Item = (&TaskKey, &Task)> {
        self.tasks.iter()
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
    /// Whether no new iterations will open (a time budget ran out).
    pub fn is_stopped(&self) -> bool {
        self.stop_opening
    }

    pub(super) fn open_next(&mut self) {
        let it = self.opened;
        for frame in self.frames.clone() {
            self.tasks.insert(TaskKey { iteration: it, frame }, Task::new());
        }
        self.opened += 1;
    }

    pub(super) fn iteration_done(&self, it: u32) -> bool {
        self.committed_per_iteration.get(&it).copied().unwrap_or(0) >= self.nframes()
    }

    pub(super) fn advance_oldest(&mut self) {
        while self.oldest_open < self.opened && self.iteration_done(self.oldest_open) {
            self.oldest_open += 1;
        }
    }

    pub(super) fn any_pending_open(&self) -> bool {
        self.tasks
            .range(TaskKey { iteration: self.oldest_open, frame: 0 }..)
            .any(|(_, t)| matches!(t.state, TaskState::Pending { .. }))
    }

    /// Open iterations while every open task is taken and the window allows.
    pub(super) fn maybe_open(&mut self) {
        while !self.stop_opening
            && !self.cancelled
            && self.opened < self.iterations
            && self.opened < self.oldest_open.saturating_add(self.cfg.max_ahead.max(1))
            && !self.any_pending_open()
        {
            self.open_next();
        }
    }

    /// Whether the job is over: every task of its final iterations is
    /// committed, or it was cancelled.
    pub fn is_done(&self) -> bool {
        self.cancelled || (self.opened >= self.final_iterations() && self.oldest_open >= self.opened)
    }


    /// Put the job on hold: no task is leased until [`Scheduler::release`]
    /// (the first reason given is kept).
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
    /// Cancel the job: every lease is dropped and the job is done.
    pub fn cancel(&mut self) {
        self.cancelled = true;
        self.leases.clear();
    }

    /// How many tasks are in each state now.
    pub fn counts(&self) -> StateCounts {
        let mut c = StateCounts::default();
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
