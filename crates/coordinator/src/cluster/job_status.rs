//! The job's `JobStatus`: the snapshot `status`, `Watch` and `status.json` show.

use std::time::Instant;

use sweep_proto::pb;

use super::{Job, Outcome, lock};

impl Job {
    pub fn status(&self) -> pb::JobStatus {
        let s = lock(&self.sched);
        let counts = s.counts();
        let c = s.events.clone();
        let fi = s.final_iterations();
        let mut hold = s.hold_reason().unwrap_or("").to_string();
        // The preprocess's parts: their count, how many are in, a hold of
        // theirs, and who holds one of them.
        let (parts, parts_done, part_leases) = match &self.prep {
            Some(p) => {
                let ps = lock(&p.sched);
                if let (true, Some(r)) = (hold.is_empty(), ps.hold_reason()) {
                    hold = format!("the preprocess: {r}");
                }
                let leased: std::collections::BTreeSet<u64> = lock(&self.workers).keys().copied().filter(|&id| !ps.leases_of(id).is_empty()).collect();
                (p.parts.len() as u32, ps.counts().committed as u32, leased)
            }
            None => (0, 0, Default::default()),
        };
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
                let busy = !all.is_empty() || part_leases.contains(&id);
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
            preprocess_parts: parts,
            preprocess_parts_done: parts_done,
        }
    }

    /// `OUT/.sweep/status.json`: the last status, for scripts once the server is gone.
    pub fn write_status_file(&self) {
        let mut v = crate::status::status_json(&self.status());
        {
            // The group commit's effect (group_commit.rs): records per journal fsync.
            let st = lock(&self.store);
            v["journal"] = serde_json::json!({ "fsyncs": st.journal_syncs, "records": st.journal_records });
        }
        if let Err(e) = sweep_film::write_json(&self.state_dir.join("status.json"), &v) {
            tracing::warn!("status.json: {e}");
        }
    }
}
