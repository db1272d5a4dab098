//! The direct render loop: per-frame tasks keyed by (iteration, frame) run
//! on in-process thread pools, and results merge by addition into
//! per-frame accumulators in iteration order, so the bytes depend only on
//! scene, settings and seed.
//!
//! `coordinator render` does not use it: it runs the real service on
//! loopback with in-process workers (local.rs), so there is one code path
//! to trust. This loop stays for what the service cannot take: scenes built
//! in memory (`SceneBuilder`, the analytic and hard-case tests, the
//! benches), which have no file to bundle and serve to workers. The test
//! `render_runs_the_service_and_equals_the_direct_loop` holds the two
//! byte-identical.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex, mpsc};
use std::time::Instant;

use anyhow::{Context, Result};
use sweep_film::FrameBuffer;
use sweep_core::{Counters, Integrator, RenderSettings, TaskKey, TaskResult, TaskStats, World, task::add_counters};
use sweep_scene::Scene;

use crate::output;

#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct FrameReport {
    pub frame: u32,
    pub iterations: u32,
    pub stats: TaskStats,
    /// Wall time of each iteration's task for this frame.
    pub task_seconds: Vec<f64>,
    /// The integrator's counters summed over iterations (empty for `pt`).
    #[serde(skip_serializing_if = "Counters::is_empty")]
    pub counters: Counters,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct RenderReport {
    pub iterations_completed: u32,
    pub seconds: f64,
    pub frames: Vec<FrameReport>,
    pub totals: TaskStats,
}

/// What the progress display is told.
pub enum Progress {
    Start { tasks_per_iteration: u64, iterations: u32 },
    TaskDone { key: TaskKey, seconds: f64 },
    IterationDone { iteration: u32, elapsed: f64 },
}

pub struct Options<'a> {
    pub workers: u32,
    /// Total threads (None: every core).
    pub threads: Option<usize>,
    pub progress: &'a (dyn Fn(Progress) + Sync),
}

pub fn render(scene: Arc<Scene>, settings: RenderSettings, out: &Path, opts: &Options<'_>) -> Result<RenderReport> {
    let started = Instant::now();
    output::prepare_out_dir(out)?;
    let world = Arc::new(World::new(scene.clone(), settings.clone()));
    let integrator: Arc<dyn Integrator> = sweep_integrators::for_settings(&settings);
    let frames: Vec<u32> = settings.frames().collect();
    let workers = opts.workers.max(1) as usize;
    let total_threads = opts.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if integrator.needs_preparation() {
        // Once, on all of this render's threads, before any task (as
        // `serve` does): in a pool of `total_threads`, so that a render
        // given a share of the machine (`sweep-bench accuracy
        // --concurrent`) keeps to it in its preprocess too. The
        // preprocess's result does not depend on its thread count.
        let pool = rayon::ThreadPoolBuilder::new().num_threads(total_threads).build().context("cannot start the preprocess threads")?;
        pool.install(|| integrator.prepare(&world));
    }
    let per_worker = (total_threads / workers).max(1);
    let pools: Vec<rayon::ThreadPool> = (0..workers)
        .map(|i| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(per_worker)
                .thread_name(move |t| format!("worker{i}-{t}"))
                .build()
                .context("cannot start worker threads")
        })
        .collect::<Result<_>>()?;

    // Each frame's sum starts at the preparation's own estimate, if it has
    // one (PMC-ER's preprocess samples, worth c iterations), as the
    // service's merger starts it.
    let mut acc: BTreeMap<u32, FrameBuffer> = frames
        .iter()
        .map(|&f| (f, integrator.prior(&world, f).unwrap_or_else(|| FrameBuffer::new(settings.width, settings.height))))
        .collect();
    let mut reports: BTreeMap<u32, FrameReport> =
        frames.iter().map(|&f| (f, FrameReport { frame: f, ..Default::default() })).collect();
    (opts.progress)(Progress::Start { tasks_per_iteration: frames.len() as u64, iterations: settings.iterations });

    let mut done_iterations = 0u32;
    for iteration in 0..settings.iterations {
        let _span = tracing::info_span!("iteration", iteration).entered();
        let queue = Mutex::new(frames.iter().map(|&frame| TaskKey { iteration, frame }).collect::<Vec<_>>());
        let (tx, rx) = mpsc::channel::<TaskResult>();
        std::thread::scope(|s| {
            for pool in &pools {
                let (tx, queue, world, integrator) = (tx.clone(), &queue, world.clone(), integrator.clone());
                s.spawn(move || {
                    loop {
                        // Tasks are taken lowest frame first; which worker runs one never matters.
                        let key = match queue.lock() {
                            Ok(mut q) if !q.is_empty() => q.remove(0),
                            _ => break,
                        };
                        let _t = tracing::debug_span!("task", iteration = key.iteration, frame = key.frame).entered();
                        let r = pool.install(|| integrator.run_task(&world, key));
                        if tx.send(r).is_err() {
                            break;
                        }
                    }
                });
            }
            drop(tx);
            let mut results: Vec<TaskResult> = Vec::with_capacity(frames.len());
            for r in rx {
                (opts.progress)(Progress::TaskDone { key: r.key, seconds: r.stats.seconds });
                results.push(r);
            }
            // Fixed merge order: by frame (one task per frame per iteration).
            results.sort_by_key(|r| r.key);
            for r in results {
                r.merge_into(&mut acc);
                if let Some(rep) = reports.get_mut(&r.key.frame) {
                    rep.iterations += 1;
                    rep.stats.add(&r.stats);
                    rep.task_seconds.push(r.stats.seconds);
                    add_counters(&mut rep.counters, &r.counters);
                }
            }
        });
        done_iterations = iteration + 1;
        // The intermediate animation: every frame rewritten after each complete iteration.
        for (&f, buf) in &acc {
            output::write_frame(out, f, &sweep_core::integrator::shown(&*integrator, &world, buf, done_iterations))?;
        }
        let elapsed = started.elapsed().as_secs_f64();
        (opts.progress)(Progress::IterationDone { iteration, elapsed });
        let report = RenderReport::from_frames(done_iterations, elapsed, &reports);
        output::write_render_json(out, &scene, &world, &*integrator, &report)?;
        if settings.time_budget.is_some_and(|b| elapsed >= b) {
            break;
        }
    }
    let report = RenderReport::from_frames(done_iterations, started.elapsed().as_secs_f64(), &reports);
    output::write_render_json(out, &scene, &world, &*integrator, &report)?;
    Ok(report)
}

impl RenderReport {
    /// The report of a render after `iterations` whole iterations and
    /// `seconds`, from its per-frame reports (the one builder for the direct
    /// loop and the service).
    pub fn from_frames(iterations: u32, seconds: f64, reports: &BTreeMap<u32, FrameReport>) -> RenderReport {
        let mut totals = TaskStats::default();
        for r in reports.values() {
            totals.add(&r.stats);
        }
        RenderReport { iterations_completed: iterations, seconds, frames: reports.values().cloned().collect(), totals }
    }
}
