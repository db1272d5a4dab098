//! The merger thread: committed results folded into each frame in
//! iteration order (accumulators in memory up to a bound, on disk beyond
//! it: accum.rs), frames and accumulators rewritten, result files deleted.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use sweep_core::TaskResult;
use sweep_film::FrameBuffer;
use sweep_job::TaskKey;
use sweep_job::journal::Record;

use super::{Job, Outcome, lock};
use crate::accum::{AccError, Accumulators};
use crate::embedded::{FrameReport, RenderReport};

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
    /// The accumulators: iterations already merged, some resident, the rest on disk.
    pub acc: Accumulators,
    pub reports: BTreeMap<u32, FrameReport>,
    /// Committed results not in the accumulators (resume).
    pub pending: Vec<TaskKey>,
}

/// Why merging an iteration stopped: a write to retry, or the end of the job.
enum Stop {
    Retry(anyhow::Error),
    Fatal(anyhow::Error),
}

impl From<AccError> for Stop {
    fn from(e: AccError) -> Stop {
        if e.is_retryable() { Stop::Retry(e.into()) } else { Stop::Fatal(e.into()) }
    }
}

/// The merger thread. Results of iteration m are summed, in frame order,
/// once every task of m is committed (float addition is not associative:
/// a fixed order makes the seed alone decide the bytes; a task of a
/// windowed integrator deposits into neighbouring frames too), into the
/// accumulators, some of which live on disk (accum.rs). Then every frame's
/// EXR/PNG and the accumulators' next generation are written, and m's result
/// files are deleted. A write that fails (a full disk) undoes the
/// iteration's merge, keeps its result files, and retries it later.
pub fn run_merger(job: Arc<Job>, rx: std::sync::mpsc::Receiver<MergeMsg>, init: MergerInit) {
    let MergerInit { mut acc, mut reports, pending } = init;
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
    let report = |reports: &BTreeMap<u32, FrameReport>, iterations: u32| {
        RenderReport::from_frames(iterations, job.started.elapsed().as_secs_f64(), reports)
    };
    // Merge iteration `it` and commit it (accum.rs: one transaction).
    let merge = |it: u32, acc: &mut Accumulators, reports: &mut BTreeMap<u32, FrameReport>| -> Result<(), Stop> {
        let mut reps = reports.clone();
        if it == 0 {
            // The preparation's own estimate first (as the direct loop
            // starts its sums), in the same transaction as iteration 0:
            // once committed it is in the accumulators, so a resume never
            // adds it again, and an aborted merge drops it with the rest.
            for &f in &frames {
                if let Some(p) = job.integrator.prior(&job.world, f) {
                    acc.add(f, |b| b.merge(&p))?;
                }
            }
        }
        for &f in &frames {
            let key = TaskKey { iteration: it, frame: f };
            let bytes = lock(&job.store).read_result(key).ok_or_else(|| Stop::Fatal(anyhow::anyhow!("result file of {key} vanished")))?;
            let r: TaskResult = postcard::from_bytes(&bytes).map_err(|e| Stop::Fatal(anyhow::anyhow!("the result file of {key} does not decode: {e}")))?;
            for (g, share) in r.shares() {
                acc.add(g, |b| share.merge_into(b))?;
            }
            if let Some(rep) = reps.get_mut(&f) {
                rep.iterations += 1;
                rep.stats.add(&r.stats);
                rep.task_seconds.push(r.stats.seconds);
                sweep_core::task::add_counters(&mut rep.counters, &r.counters);
            }
        }
        let shown = |buf: &FrameBuffer| sweep_core::integrator::shown(&*job.integrator, &job.world, buf, it + 1);
        acc.commit(&reps, |f, buf| crate::output::write_frame(&job.out, f, &shown(buf)))?;
        *reports = reps;
        Ok(())
    };
    // Once the accumulators hold iteration it: its result files go, the status follows.
    let merged_now = |merged: u32, reports: &BTreeMap<u32, FrameReport>| {
        {
            let store = lock(&job.store);
            for &f in &frames {
                store.remove_result(TaskKey { iteration: merged - 1, frame: f });
            }
        }
        for f in lock(&job.frames).values_mut() {
            f.merged = merged;
        }
        job.write_status_file();
        if let Err(e) = crate::output::write_render_json(&job.out, &job.scene, &job.world, &*job.integrator, &report(reports, merged)) {
            tracing::warn!("render.json: {e:#}");
        }
    };
    // Sum and commit every complete iteration. Ok(true): a write failed,
    // retry later; Err: the job cannot go on.
    let step = |acc: &mut Accumulators,
                reports: &mut BTreeMap<u32, FrameReport>,
                committed: &mut BTreeMap<u32, BTreeMap<u32, Instant>>|
     -> anyhow::Result<bool> {
        while committed.get(&acc.merged()).is_some_and(|c| c.len() >= frames.len()) {
            let it = acc.merged();
            let t0 = Instant::now();
            let (loads, spills) = (acc.loads, acc.spills);
            match merge(it, acc, reports) {
                Ok(()) => {}
                Err(Stop::Retry(e)) => {
                    acc.abort();
                    job.disk_trouble("accumulators and frames", &e);
                    return Ok(true);
                }
                Err(Stop::Fatal(e)) => return Err(e),
            }
            merged_now(it + 1, reports);
            let arrivals = committed.remove(&it).unwrap_or_default();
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
            job.disk_ok();
            tracing::info!(
                iteration = it,
                merge_ms = format!("{merge_ms:.1}"),
                loads = acc.loads - loads,
                spills = acc.spills - spills,
                "iteration complete; frames updated"
            );
        }
        Ok(false)
    };
    let check_done = |merged: u32, reports: &BTreeMap<u32, FrameReport>| -> bool {
        let fi = lock(&job.sched).final_iterations();
        if merged >= fi {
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
    let mut stalled = match step(&mut acc, &mut reports, &mut committed) {
        Ok(s) => s,
        Err(e) => {
            job.finish(Outcome::Failed(format!("merge: {e:#}")));
            return;
        }
    };
    if !stalled && check_done(acc.merged(), &reports) {
        return;
    }
    job.changed();
    loop {
        // A timeout retries a merge whose write failed (a full disk).
        match rx.recv_timeout(Duration::from_millis(500)) {
            Ok(MergeMsg::Item(item)) => {
                committed.entry(item.key.iteration).or_default().insert(item.key.frame, item.received);
            }
            Ok(MergeMsg::Check) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) if !stalled => continue,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
        }
        stalled = match step(&mut acc, &mut reports, &mut committed) {
            Ok(s) => s,
            Err(e) => {
                tracing::error!("merge: {e:#}");
                job.finish(Outcome::Failed(format!("merge: {e:#}")));
                return;
            }
        };
        job.changed();
        if !stalled && check_done(acc.merged(), &reports) {
            return;
        }
    }
}
