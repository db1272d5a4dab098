//! The merger thread: committed results folded into each frame in
//! iteration order, frames and the snapshot rewritten, result files deleted.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use sweep_core::TaskResult;
use sweep_film::FrameBuffer;
use sweep_job::TaskKey;
use sweep_job::journal::Record;

use super::{Job, Outcome, lock};
use crate::embedded::{FrameReport, RenderReport};
use crate::journal;

/// A committed result, durable in `results/`: the merger reads it back
/// when its whole iteration is committed.
pub struct MergeItem {
    pub key: TaskKey,
    pub received: Instant,
}

pub enum MergeMsg {
    Item(MergeItem),
    /// Re-check whether the job is complete (after a time budget stopped it).
    Check,
}

/// What the merger starts from (a fresh job, or a resume).
pub struct MergerInit {
    /// Iterations already summed into `acc` (from the snapshot).
    pub merged: u32,
    pub acc: BTreeMap<u32, FrameBuffer>,
    pub reports: BTreeMap<u32, FrameReport>,
    /// Committed results not in the snapshot (resume).
    pub pending: Vec<TaskKey>,
}

/// The merger thread. Results of iteration m are summed, in frame order,
/// once every task of m is committed (float addition is not associative:
/// a fixed order makes the seed alone decide the bytes; a task of a
/// windowed integrator deposits into neighbouring frames too). Then every
/// frame's EXR/PNG and the snapshot are rewritten, and m's result files
/// are deleted.
pub fn run_merger(job: Arc<Job>, rx: std::sync::mpsc::Receiver<MergeMsg>, init: MergerInit) {
    let MergerInit { mut merged, mut acc, mut reports, pending } = init;
    let frames: Vec<u32> = job.settings.frames().collect();
    let mut committed: BTreeMap<u32, BTreeMap<u32, Instant>> = BTreeMap::new();
    for k in pending {
        committed.entry(k.iteration).or_default().insert(k.frame, Instant::now());
    }
    // Nothing is summed before the preparation is done: iteration 0 starts
    // from its prior and every frame is shown over n + c (a resume may hold
    // committed results of iteration 0 while the preprocess runs again).
    while job.integrator.needs_preparation() && !*job.ready.borrow() {
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(MergeMsg::Item(item)) => {
                committed.entry(item.key.iteration).or_default().insert(item.key.frame, item.received);
            }
            Ok(MergeMsg::Check) | Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
        }
    }
    let state_dir = job.state_dir.clone();
    let report = |reports: &BTreeMap<u32, FrameReport>, iterations: u32| {
        RenderReport::from_frames(iterations, job.started.elapsed().as_secs_f64(), reports)
    };
    let disk = lock(&job.store).disk.clone();
    // Iterations whose frames and snapshot are on disk (≤ merged): what is
    // summed in memory but not yet written waits there, with its result
    // files kept, until a write succeeds (a full disk pauses, never loses).
    let mut flushed = merged;
    let flush = |merged: u32, flushed: &mut u32, acc: &BTreeMap<u32, FrameBuffer>, reports: &BTreeMap<u32, FrameReport>| -> anyhow::Result<()> {
        if *flushed == merged {
            return Ok(());
        }
        for (&f, buf) in acc.iter() {
            crate::output::write_frame(&job.out, f, &sweep_core::integrator::shown(&*job.integrator, &job.world, buf, merged))?;
        }
        journal::write_snapshot(&disk, &state_dir, merged, acc, reports)?;
        {
            let store = lock(&job.store);
            for it in *flushed..merged {
                for &f in &frames {
                    store.remove_result(TaskKey { iteration: it, frame: f });
                }
            }
        }
        *flushed = merged;
        for f in lock(&job.frames).values_mut() {
            f.merged = merged;
        }
        job.write_status_file();
        if let Err(e) = crate::output::write_render_json(&job.out, &job.scene, &job.world, &*job.integrator, &report(reports, merged)) {
            tracing::warn!("render.json: {e:#}");
        }
        Ok(())
    };
    // Sum every complete iteration (and write it); Err on a fatal error.
    let step = |merged: &mut u32,
                    flushed: &mut u32,
                    acc: &mut BTreeMap<u32, FrameBuffer>,
                    reports: &mut BTreeMap<u32, FrameReport>,
                    committed: &mut BTreeMap<u32, BTreeMap<u32, Instant>>|
     -> anyhow::Result<()> {
        if let Err(e) = flush(*merged, flushed, acc, reports) {
            job.disk_trouble("frames and snapshot", &e);
            return Ok(());
        }
        while committed.get(merged).is_some_and(|c| c.len() >= frames.len()) {
            let it = *merged;
            let t0 = Instant::now();
            let arrivals = committed.remove(&it).unwrap_or_default();
            if it == 0 {
                // The preparation's own estimate first (as the direct loop
                // starts its sums), once: a snapshot taken after iteration
                // 0 holds it, so a resume never adds it again.
                for &f in &frames {
                    if let (Some(p), Some(a)) = (job.integrator.prior(&job.world, f), acc.get_mut(&f)) {
                        a.merge(&p);
                    }
                }
            }
            for &f in &frames {
                let key = TaskKey { iteration: it, frame: f };
                let bytes = lock(&job.store).read_result(key).ok_or_else(|| anyhow::anyhow!("result file of {key} vanished"))?;
                let r: TaskResult = postcard::from_bytes(&bytes)?;
                r.merge_into(acc);
                if let Some(rep) = reports.get_mut(&f) {
                    rep.iterations += 1;
                    rep.stats.add(&r.stats);
                    rep.task_seconds.push(r.stats.seconds);
                    sweep_core::task::add_counters(&mut rep.counters, &r.counters);
                }
            }
            *merged = it + 1;
            let written = flush(*merged, flushed, acc, reports);
            let now = Instant::now();
            let merge_ms = now.duration_since(t0).as_secs_f64() * 1e3;
            let mut m = lock(&job.metrics);
            m.iterations_merged += 1;
            m.iteration_merge_ms_sum += merge_ms;
            for (_, at) in arrivals {
                let ms = now.duration_since(at).as_secs_f64() * 1e3;
                m.merges += 1;
                m.merge_ms_sum += ms;
                m.merge_ms_max = m.merge_ms_max.max(ms);
            }
            drop(m);
            if let Err(e) = written {
                job.disk_trouble("frames and snapshot", &e);
                return Ok(());
            }
            job.disk_ok();
            tracing::info!(iteration = it, merge_ms = format!("{merge_ms:.1}"), "iteration complete; frames updated");
        }
        Ok(())
    };
    let check_done = |merged: u32, flushed: u32, reports: &BTreeMap<u32, FrameReport>| -> bool {
        let fi = lock(&job.sched).final_iterations();
        if merged >= fi && flushed == merged {
            if let Err(e) = crate::output::write_render_json(&job.out, &job.scene, &job.world, &*job.integrator, &report(reports, merged)) {
                job.finish(Outcome::Failed(format!("{e:#}")));
                return true;
            }
            job.journal(Record::Finished);
            tracing::info!(iterations = merged, "every frame is final");
            job.finish(Outcome::Done);
            job.write_status_file();
            return true;
        }
        false
    };
    if let Err(e) = step(&mut merged, &mut flushed, &mut acc, &mut reports, &mut committed) {
        job.finish(Outcome::Failed(format!("merge: {e:#}")));
        return;
    }
    if check_done(merged, flushed, &reports) {
        return;
    }
    job.changed();
    loop {
        // A timeout retries a write that failed (a full disk).
        match rx.recv_timeout(Duration::from_millis(500)) {
            Ok(MergeMsg::Item(item)) => {
                committed.entry(item.key.iteration).or_default().insert(item.key.frame, item.received);
            }
            Ok(MergeMsg::Check) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) if flushed == merged => continue,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
        }
        if let Err(e) = step(&mut merged, &mut flushed, &mut acc, &mut reports, &mut committed) {
            tracing::error!("merge: {e:#}");
            job.finish(Outcome::Failed(format!("merge: {e:#}")));
            return;
        }
        job.changed();
        if check_done(merged, flushed, &reports) {
            return;
        }
    }
}
