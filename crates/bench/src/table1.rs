//! `sweep-bench table1`: the paper's Table 1 columns for one scene, for
//! PMC-ER frame by frame (`pmcer`) and with time perturbation
//! (`pmcer-time`, reported as "not implemented" until this build renders it).
//!
//! * **Clt**: wall time of the first frame's task of the first iteration,
//!   on a fresh world (so it includes PMC-ER's preprocess, which the first
//!   task computes; the preprocess's own time is given too).
//! * **Dt**: time to load that task's result from disk, merge it into the
//!   accumulators of every frame it touches (its centre frame, the window
//!   frames and the off-center records of time perturbation) and write
//!   those frames (EXR + PNG), as the embedded coordinator does.
//! * **Dk**: bytes of that task's result data on disk: the `TaskResult`
//!   serialised with postcard (the compact serde form), which is what a
//!   worker uploads; beside it the same with its pixel sections unpacked
//!   (`sweep_core::packed`: as results were before they were deflated),
//!   and the bytes of one frame's EXR for comparison.
//! * **Mk**: peak memory of that task, measured: the process's resident
//!   high-water mark (VmHWM) is reset just before the task (Linux
//!   `/proc/self/clear_refs` = 5) and read after it, minus the resident set
//!   before. An estimate from buffer sizes is reported beside it.
//! * **Err**: the whole animation rendered with the same settings
//!   (`--iterations`), against the path-traced reference: [Fan06] TVI error,
//!   relMSE, TFE and F.

use anyhow::Result;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use sweep_coordinator::embedded::Options;
use sweep_film::FrameBuffer;
use sweep_core::{IntegratorKind, RenderSettings, TaskKey, World};

use crate::common::{self, sci};
use crate::reference::{self, RefOptions};

/// The two methods of the paper's table, in its order.
pub const METHODS: [(IntegratorKind, &str); 2] = [(IntegratorKind::Pmcer, "frame-by-frame"), (IntegratorKind::PmcerTime, "time perturbation")];

#[derive(Clone, Debug)]
pub struct Table1Options {
    pub scene: PathBuf,
    pub out: PathBuf,
    pub frames: Option<String>,
    pub resolution: Option<String>,
    pub iterations: u32,
    pub n_variance: Option<u64>,
    pub seed: u64,
    pub reference: RefOptions,
    /// Measure the first task only (Clt, Dt, Dk, Mk): no reference and no
    /// whole-animation Err, for sizes where a converged reference would
    /// take hours (e.g. 256×256 over 45 frames).
    pub first_task_only: bool,
    pub command_line: String,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct Table1Row {
    pub method: String,
    pub integrator: String,
    pub implemented: bool,
    pub iterations: u32,
    pub n_uniform: u32,
    pub n_variance: u64,
    pub clt_s: f64,
    pub preprocess_s: f64,
    pub dt_s: f64,
    pub dk_bytes: u64,
    /// Dk with the dense buffer and sparse frames unpacked (the length
    /// varints that differ are not counted).
    pub dk_unpacked_bytes: u64,
    /// Frames the first task deposited into (1 frame by frame).
    pub frames_touched: u32,
    /// Off-center records of the first task.
    pub records: u64,
    pub frame_exr_bytes: u64,
    pub mk_bytes: Option<u64>,
    pub mk_estimate_bytes: u64,
    pub animation_s: f64,
    pub tvi_err: f64,
    pub relmse: f64,
    pub relmse_trimmed: f64,
    pub tfe: f64,
    pub flicker_index: f64,
}

fn status_kb(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Reset the resident high-water mark to the current resident set.
fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

fn first_task(world: &World, s: &RenderSettings, scratch: &Path) -> Result<Table1Row> {
    let key = TaskKey { iteration: 0, frame: s.first_frame };
    let rss0 = status_kb("VmRSS:");
    let can_reset = reset_peak();
    let t = Instant::now();
    let integrator = sweep_integrators::for_settings(s);
    let r = integrator.run_task(world, key);
    let clt = t.elapsed().as_secs_f64();
    let hwm = status_kb("VmHWM:");
    let mk = match (can_reset, rss0, hwm) {
        (true, Some(a), Some(b)) => Some(b.saturating_sub(a) * 1024),
        _ => None,
    };
    let preprocess = integrator.prepared_summary().map_or(0.0, |p| p.seconds);
    // Dk: the result as data on disk (postcard, the compact serde form).
    let data = postcard::to_allocvec(&r)?;
    let dk = data.len() as u64;
    let dk_unpacked = sweep_core::packed::unpacked_len(dk, &r);
    let file = scratch.join("task_0000.postcard");
    sweep_film::io::write_bytes(&file, &data)?;
    drop(data);
    // Dt: load that result, merge it into the accumulators of every frame it
    // touches (centre, window frames, off-center records) and write them.
    let t = Instant::now();
    let loaded: sweep_core::TaskResult = postcard::from_bytes(&std::fs::read(&file)?)?;
    let mut touched: Vec<u32> = std::iter::once(loaded.key.frame)
        .chain(loaded.others.iter().map(|o| o.frame))
        .chain(loaded.records.iter().map(|rec| rec.frame))
        .collect();
    touched.sort_unstable();
    touched.dedup();
    let mut acc: BTreeMap<u32, FrameBuffer> = touched.iter().map(|&k| (k, FrameBuffer::new(s.width, s.height))).collect();
    loaded.merge_into(&mut acc);
    for (k, b) in &acc {
        sweep_coordinator::output::write_frame(scratch, *k, b)?;
    }
    let dt = t.elapsed().as_secs_f64();
    let exr = std::fs::metadata(scratch.join(sweep_coordinator::output::frame_name(key.frame, "exr"))).map(|m| m.len()).unwrap_or(0);
    let px = (s.width * s.height) as u64;
    let positions = px * s.pmcer.n_uniform as u64 + s.pmcer.n_variance / s.frames().len().max(1) as u64;
    let steps = sweep_integrators::pmcer::ChainStats::from_counters(&r.counters).steps;
    // Buffers only: frame-by-frame keeps one full-size accumulator per row
    // block plus the result; time perturbation keeps its deposit lists
    // (frame, pixel, rgb: 20 B per step), its centre frame and the sparse
    // window frames (28 B per pixel that received deposits).
    let sparse_px: u64 = r.others.iter().map(|o| o.len() as u64).sum();
    let estimate = match s.integrator {
        IntegratorKind::PmcerTime => px * 24 + sparse_px * 28 + steps * 20 + positions * 12,
        _ => (1 + sweep_integrators::pmcer::BLOCKS as u64) * px * 24 + positions * 12,
    };
    // SWEEP_TABLE1_KEEP_RESULT=1 keeps the result file, for studying its bytes.
    if std::env::var_os("SWEEP_TABLE1_KEEP_RESULT").is_none() {
        let _ = std::fs::remove_file(&file);
    }
    let frames_touched = touched.len() as u32;
    let records = r.records.len() as u64;
    Ok(Table1Row { clt_s: clt, preprocess_s: preprocess, dt_s: dt, dk_bytes: dk, dk_unpacked_bytes: dk_unpacked, frame_exr_bytes: exr, mk_bytes: mk, mk_estimate_bytes: estimate, frames_touched, records, ..Default::default() })
}

pub fn run(o: &Table1Options) -> Result<Vec<Table1Row>> {
    let mut machine = common::machine_start();
    let scene = common::load_scene(&o.scene)?;
    let base = common::base_settings(&scene, o.frames.as_deref(), o.resolution.as_deref())?;
    common::ensure_dir(&o.out)?;
    let name = common::scene_name(&o.scene);
    let reference = if o.first_task_only { None } else { Some(reference::ensure(&o.scene, &scene, &base, &o.reference)?) };
    let mut rows = Vec::new();
    for (i, method) in METHODS {
        let mut s = base.clone();
        s.integrator = i;
        s.seed = o.seed;
        s.iterations = o.iterations.max(1);
        s.time_budget = None;
        if let Some(v) = o.n_variance {
            s.pmcer.n_variance = v;
        }
        let implemented = common::implemented(&scene, i);
        let mut row = Table1Row { method: method.into(), integrator: i.name().into(), implemented, iterations: s.iterations, n_uniform: s.pmcer.n_uniform, n_variance: s.pmcer.n_variance, ..Default::default() };
        if !implemented {
            eprintln!("table1: {} ({}) is not implemented in this build", method, i.name());
            rows.push(row);
            continue;
        }
        let scratch = common::ensure_dir(&o.out.join(format!("{}-first-task", i.name())))?;
        let world = World::new(scene.clone(), s.clone());
        let t = first_task(&world, &s, &scratch)?;
        drop(world);
        row = Table1Row { method: row.method, integrator: row.integrator, implemented, iterations: row.iterations, n_uniform: row.n_uniform, n_variance: row.n_variance, ..t };
        let Some(reference) = &reference else {
            eprintln!(
                "table1 {name} {method}: Clt {:.2} s (preprocess {:.2} s), Dt {:.3} s, Dk {} B, Mk {:?} B (first task only)",
                row.clt_s, row.preprocess_s, row.dt_s, row.dk_bytes, row.mk_bytes
            );
            rows.push(row);
            continue;
        };
        let dir = o.out.join(format!("{}-animation", i.name()));
        let opts = Options { workers: 1, threads: None, progress: &common::quiet };
        let t0 = Instant::now();
        sweep_coordinator::render(scene.clone(), s.clone(), &dir, &opts)?;
        row.animation_s = t0.elapsed().as_secs_f64();
        let test = common::read_frames(&dir, s.frames())?;
        let a = sweep_metrics::animation(&test, &reference.mean, Some(&reference.stderr));
        row.tvi_err = a.tvi;
        row.relmse = a.relmse;
        row.relmse_trimmed = a.relmse_trimmed;
        row.tfe = a.temporal.tfe;
        row.flicker_index = a.temporal.flicker_index;
        eprintln!(
            "table1 {name} {method}: Clt {:.2} s (preprocess {:.2} s), Dt {:.3} s, Dk {} B, Mk {:?} B, Err {} (animation {:.1} s)",
            row.clt_s, row.preprocess_s, row.dt_s, row.dk_bytes, row.mk_bytes, sci(row.tvi_err), row.animation_s
        );
        rows.push(row);
    }
    // Issue 14's measure of a windowed task's cost on the wire: its result's
    // bytes over a frame-by-frame task's (target ≤ 5× at 256² × 45 frames).
    if let [a, b] = &rows[..] {
        if a.dk_bytes > 0 && b.dk_bytes > 0 {
            eprintln!(
                "table1 {name}: Dk {} / {} = {:.2}× ({} / {} B; unpacked {} / {} B = {:.2}×; {} frames touched, {} records)",
                b.method,
                a.method,
                b.dk_bytes as f64 / a.dk_bytes as f64,
                b.dk_bytes,
                a.dk_bytes,
                b.dk_unpacked_bytes,
                a.dk_unpacked_bytes,
                b.dk_unpacked_bytes as f64 / a.dk_unpacked_bytes.max(1) as f64,
                b.frames_touched,
                b.records
            );
        }
    }
    machine.load_end = common::load_average();
    let mut md = String::new();
    writeln!(md, "# Table 1 for `{name}`\n")?;
    writeln!(md, "Command: `{}`\n", o.command_line)?;
    writeln!(
        md,
        "{}x{}, frames {}..{}, {} iteration(s), PMC-ER defaults (population {}, N_equal {}, radii {:?} px, {} spp preprocess). \
         Reference: {} spp path tracing (mean rel. stderr {:.4}). Machine: {} cores ({}), load {} → {}.\n",
        base.width,
        base.height,
        base.first_frame,
        base.end_frame,
        o.iterations,
        base.pmcer.population,
        base.pmcer.n_equal,
        base.pmcer.radii_px,
        base.pmcer.preprocess_spp,
        reference.as_ref().map_or("no".to_string(), |r| r.min_spp().to_string()),
        reference.as_ref().map_or(f64::NAN, |r| r.mean_rel_stderr()),
        machine.cores,
        machine.cpu,
        machine.load_start,
        machine.load_end
    )?;
    writeln!(md, "| method | N_uniform | N_variance | Clt s (preprocess) | Dt s | frames touched (records) | Dk (result, postcard; unpacked) | frame EXR | Mk measured (VmHWM Δ) | Mk estimate (buffers) | animation s | Err [Fan06] | relMSE (trimmed) | TFE | F |")?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")?;
    for r in &rows {
        if !r.implemented {
            writeln!(md, "| {} (`{}`) | – | – | not implemented | not implemented | – | not implemented | – | not implemented | – | – | not implemented | – | – | – |", r.method, r.integrator)?;
            continue;
        }
        writeln!(
            md,
            "| {} (`{}`) | {} | {} | {:.2} ({:.2}) | {:.3} | {} ({}) | {:.2} MB ({:.2} MB) | {:.2} MB | {} | {:.1} MB | {:.1} | {} | {} ({}) | {} | {:.3} |",
            r.method,
            r.integrator,
            r.n_uniform,
            r.n_variance,
            r.clt_s,
            r.preprocess_s,
            r.dt_s,
            r.frames_touched,
            r.records,
            r.dk_bytes as f64 / 1e6,
            r.dk_unpacked_bytes as f64 / 1e6,
            r.frame_exr_bytes as f64 / 1e6,
            r.mk_bytes.map_or("unavailable".to_string(), |b| format!("{:.1} MB", b as f64 / 1e6)),
            r.mk_estimate_bytes as f64 / 1e6,
            r.animation_s,
            sci(r.tvi_err),
            sci(r.relmse),
            sci(r.relmse_trimmed),
            sci(r.tfe),
            r.flicker_index
        )?;
    }
    sweep_film::io::write_bytes(&o.out.join("table1.md"), md.as_bytes())?;
    sweep_film::write_json(&o.out.join("table1.json"), &serde_json::json!({ "machine": machine, "command": o.command_line, "rows": rows }))?;
    println!("{md}");
    Ok(rows)
}
