//! Leases: granting the lowest pending key, renewing on heartbeats,
//! expiring, requeueing with backoff (and the hold after failures or lost
//! leases on too many different workers), a worker's departure.

use super::{LeaseId, Refusal, Scheduler, TaskKey, TaskState, WorkerId};

/// A task leased to a worker.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LeaseGrant {
    /// Which task.
    pub key: TaskKey,
    /// Under which lease (its result must name it).
    pub lease: LeaseId,
    /// When the lease expires without a heartbeat, ms.
    pub expires: u64,
}

/// The answer to a worker asking for a task.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Grant {
    /// Render this task.
    Task(LeaseGrant),
    /// Nothing to lease now; ask again after this long.
    Wait {
        /// How long to wait before asking again, ms.
        retry_after_ms: u64,
    },
    /// Every task is committed (or the job was cancelled): workers may leave.
    Done,
    /// The job is on hold, for this reason.
    Held(String),
}

impl Scheduler {
    pub(super) fn backoff(&self, attempt: u32) -> u64 {
        let shift = attempt.saturating_sub(1).min(30);
        self.cfg.backoff_base_ms.saturating_mul(1u64 << shift).min(self.cfg.backoff_cap_ms)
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
        self.events.granted += 1;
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

    /// Leases of `worker` still live.
    pub fn leases_of(&self, worker: WorkerId) -> Vec<(TaskKey, LeaseId)> {
        let mut v: Vec<_> = self.leases.iter().filter(|(_, (_, w))| *w == worker).map(|(l, (k, _))| (*k, *l)).collect();
        v.sort();
        v
    }

    pub(super) fn requeue(&mut self, key: TaskKey, now: u64, lost_by: Option<WorkerId>, failed_by: Option<(WorkerId, String)>) {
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
        self.events.requeued += 1;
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
            self.events.expired += 1;
        }
        expired
    }


    /// A worker reports that it could not run a task.
    pub fn fail(&mut self, worker: WorkerId, key: TaskKey, lease: LeaseId, error: &str, now: u64) -> Result<(), Refusal> {
        match self.leases.get(&lease) {
            Some(&(k, w)) if k == key && w == worker => {
                self.events.failures += 1;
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
}
