//! `sweep-bench accuracy`: error and flicker against measured wall time.
//!
//! For each integrator and each time budget, the same frames are rendered
//! through the coordinator's own embedded render loop with
//! `time_budget = Some(b)` and unbounded iterations: it stops after the
//! first iteration that ends past its budget, so a run overshoots by at
//! most one iteration. To make equal budgets take equal time whatever an
//! integrator's iteration size, each integrator is first timed over two
//! iterations (a calibration run, not counted) and its runs are aimed at
//! b − T_it/2, which centres the expected end on b. The measured times are
//! what the CSV, the plots and the table report.
//!
//! With `concurrent`, the integrators' runs of one budget (and their
//! calibrations) run at the same time, each with cores / n threads. A
//! shared machine has slow phases of minutes (docs/benchmarks.md §17: one
//! `pt` run a fifth slower than the one before, with nothing else running);
//! one after another, a slow phase lands on one integrator and not the
//! other, and their ratio moves with it. Side by side, both see the same
//! machine for the same wall time, so the ratio is the estimators' own.
//! The figures are of a smaller share of the machine each (one core of
//! two), so compare them within a run, not with a sequential run's.

use anyhow::{Context, Result};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use sweep_coordinator::embedded::{Options, Progress};
use sweep_metrics::{AnimationErrors, BlockBias};
use sweep_core::{IntegratorKind, RenderSettings};
use sweep_scene::Scene;

use crate::common::{self, Machine, sci};
use crate::reference::{self, RefOptions, Reference};

#[derive(Clone, Debug)]
pub struct AccuracyOptions {
    pub scene: PathBuf,
    pub out: PathBuf,
    pub frames: Option<String>,
    pub resolution: Option<String>,
    pub integrators: Vec<IntegratorKind>,
    pub budgets: Vec<f64>,
    /// Samples per pixel of one `pt` iteration.
    pub pt_spp: u32,
    /// PMC-ER stratified positions per pixel per iteration (N_uniform).
    pub pmcer_uniform: u32,
    pub pmcer_preprocess_spp: Option<u32>,
    /// PMC-ER caustic regeneration pool S_caustics (None: the scene's/default 0).
    pub pmcer_s_caustics: Option<f32>,
    /// PMC-ER light-traced caustics λ (None: the default).
    pub pmcer_light_caustics: Option<f32>,
    /// PMC-ER direct-lighting seeds: chains or separate (None: the default).
    pub pmcer_direct: Option<sweep_core::DirectMode>,
    /// PMC-ER chain cap C (None: the default; 0 = none).
    pub pmcer_max_chains: Option<u32>,
    /// PMC-ER chain energy κ (None: the default).
    pub pmcer_chain_energy: Option<f32>,
    /// PMC-ER radii unit (None: the default).
    pub pmcer_radii: Option<sweep_core::RadiiUnit>,
    /// PMC-ER chain state space (None: the default).
    pub pmcer_kernels: Option<sweep_core::KernelSpace>,
    /// PMC-ER direct-only positions per pixel per iteration (None: the default).
    pub pmcer_direct_samples: Option<u32>,
    /// PMC-ER time-perturbation radii, seconds (None: the default).
    pub pmcer_time_radii: Option<Vec<f32>>,
    /// PMC-ER chain length N_equal (None: the default).
    pub pmcer_n_equal: Option<u32>,
    /// Frame-coherent seeds B, every integrator (None: the default, 1).
    pub coherent_frames: Option<u32>,
    pub seed: u64,
    pub reference: RefOptions,
    /// Bias-check block side, pixels.
    pub block: u32,
    /// A region of interest (x0, y0, x1, y1 as fractions of the image), for
    /// an extra relMSE column: e.g. where a caustic moves.
    pub region: Option<[f64; 4]>,
    /// Run the integrators at the same time, each on its share of the
    /// cores, instead of one after another (below, `run`).
    pub concurrent: bool,
    pub command_line: String,
}

/// Crop every frame to `r` (fractions of the image; at least one pixel).
pub fn crop(frames: &[sweep_metrics::Image], r: [f64; 4]) -> Vec<sweep_metrics::Image> {
    frames
        .iter()
        .map(|im| {
            let (w, h) = (im.width as f64, im.height as f64);
            let x0 = ((r[0] * w).floor() as u32).min(im.width - 1);
            let y0 = ((r[1] * h).floor() as u32).min(im.height - 1);
            let x1 = ((r[2] * w).ceil() as u32).clamp(x0 + 1, im.width);
            let y1 = ((r[3] * h).ceil() as u32).clamp(y0 + 1, im.height);
            let mut px = Vec::with_capacity(((x1 - x0) * (y1 - y0)) as usize);
            for y in y0..y1 {
                for x in x0..x1 {
                    px.push(im.px[(y * im.width + x) as usize]);
                }
            }
            sweep_metrics::Image::new(x1 - x0, y1 - y0, px)
        })
        .collect()
}

/// One row of `accuracy.csv`.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub scene: String,
    pub integrator: String,
    pub budget_s: f64,
    /// Wall time of the whole render call (setup, preprocess, iterations, frame writes).
    pub seconds: f64,
    pub iterations: u32,
    /// Calibrated time of one iteration over all frames.
    pub iteration_s: f64,
    pub frames: u32,
    pub width: u32,
    pub height: u32,
    /// Path-traced samples per pixel per frame (pt: iterations × spp; PMC-ER: its seed samples).
    pub samples_per_pixel: f64,
    pub relmse: f64,
    /// relMSE without the 0.1% largest pixel terms per frame.
    pub relmse_trimmed: f64,
    pub relmse_floor: f64,
    /// relMSE inside `--region` (mean over frames), if one was given.
    pub relmse_region: Option<f64>,
    /// The reference-noise floor of `relmse_region`.
    pub relmse_region_floor: Option<f64>,
    pub tvi_err: f64,
    pub tvi_floor: f64,
    pub tfe: f64,
    pub tfe_floor: f64,
    pub flicker_index: f64,
    pub tfe_tvi: f64,
    pub flicker_index_tvi: f64,
    pub bias_global_rel: f64,
    pub bias_global_z: f64,
    pub bias_rms_z: f64,
    pub bias_ref_noise_share: f64,
    pub non_finite: u64,
    /// Mean LDR-FLIP over frames (only in builds with the `flip` feature).
    pub flip: Option<f64>,
    /// Rays traced per path-traced sample (PMC-ER: per seed position,
    /// with the chains' rays).
    pub rays_per_sample: f64,
    /// PMC-ER: share of chain steps on seeds no perturbation applies to
    /// (`render.json` pmcer.totals).
    pub frozen_share: Option<f64>,
    /// PMC-ER: share of the seed energy deposited without chains
    /// (`--pmcer-direct separate`).
    pub direct_share: Option<f64>,
}

/// (frozen steps / steps, direct energy / seed energy) from a run's
/// `render.json`, for PMC-ER runs.
fn chain_shares(dir: &Path) -> (Option<f64>, Option<f64>) {
    let Ok(text) = std::fs::read_to_string(dir.join("render.json")) else { return (None, None) };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else { return (None, None) };
    let t = &v["pmcer"]["totals"];
    let f = |k: &str| t[k].as_f64();
    let frozen = match (f("frozen_steps"), f("steps")) {
        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
        _ => None,
    };
    let direct = match (f("direct_energy"), f("seed_energy")) {
        (Some(a), Some(b)) if b > 0.0 => Some(a / b),
        _ => None,
    };
    (frozen, direct)
}

pub struct Report {
    pub rows: Vec<Row>,
    pub skipped: Vec<(String, String)>,
}

fn render_once(
    scene: &Arc<Scene>,
    s: RenderSettings,
    out: &Path,
    threads: Option<usize>,
) -> Result<(sweep_coordinator::RenderReport, f64, Vec<f64>)> {
    let ends = Mutex::new(Vec::new());
    let progress = |p: Progress| {
        if let Progress::IterationDone { elapsed, .. } = p {
            ends.lock().unwrap().push(elapsed);
        }
    };
    let opts = Options { workers: 1, threads, progress: &progress };
    let t = Instant::now();
    let rep = sweep_coordinator::render(scene.clone(), s, out, &opts)?;
    let wall = t.elapsed().as_secs_f64();
    Ok((rep, wall, ends.into_inner().unwrap()))
}

pub fn settings_for(base: &RenderSettings, i: IntegratorKind, o: &AccuracyOptions) -> RenderSettings {
    let mut s = base.clone();
    s.integrator = i;
    s.seed = o.seed;
    s.spp = o.pt_spp.max(1);
    s.pmcer.n_uniform = o.pmcer_uniform.max(1);
    if let Some(p) = o.pmcer_preprocess_spp {
        s.pmcer.preprocess_spp = p.max(2);
    }
    if let Some(c) = o.pmcer_s_caustics {
        s.pmcer.s_caustics = c.max(0.0);
    }
    if let Some(l) = o.pmcer_light_caustics {
        s.pmcer.light_caustics = l.max(0.0);
    }
    if let Some(d) = o.pmcer_direct {
        s.pmcer.direct = d;
    }
    if let Some(c) = o.pmcer_max_chains {
        s.pmcer.max_chains = c;
    }
    if let Some(k) = o.pmcer_chain_energy {
        s.pmcer.chain_energy = k;
    }
    if let Some(d) = o.pmcer_direct_samples {
        s.pmcer.direct_samples = d;
    }
    if let Some(k) = o.pmcer_kernels {
        s.pmcer.kernels = k;
    }
    if let Some(r) = &o.pmcer_time_radii {
        s.pmcer.time_radii_s = r.clone();
    }
    if let Some(n) = o.pmcer_n_equal {
        s.pmcer.n_equal = n.max(1);
    }
    if let Some(r) = o.pmcer_radii {
        s.pmcer.radii_unit = r;
    }
    if let Some(b) = o.coherent_frames {
        s.coherent_frames = b.max(1);
    }
    s
}

pub fn run(o: &AccuracyOptions) -> Result<Report> {
    let mut machine: Machine = common::machine_start();
    let scene = common::load_scene(&o.scene)?;
    let base = common::base_settings(&scene, o.frames.as_deref(), o.resolution.as_deref())?;
    common::ensure_dir(&o.out)?;
    let name = common::scene_name(&o.scene);
    eprintln!(
        "accuracy: {name}, {}x{}, frames {:?}, budgets {:?} s, integrators {:?}",
        base.width,
        base.height,
        base.frames(),
        o.budgets,
        o.integrators.iter().map(|i| i.name()).collect::<Vec<_>>()
    );
    let t_ref = Instant::now();
    let reference = reference::ensure(&o.scene, &scene, &base, &o.reference)?;
    eprintln!(
        "reference: {} ({} spp per frame at least, mean rel. stderr {:.4}, {:.1} s this run)",
        reference.dir.display(),
        reference.min_spp(),
        reference.mean_rel_stderr(),
        t_ref.elapsed().as_secs_f64()
    );
    let runs = common::ensure_dir(&o.out.join("runs"))?;
    let mut rows = Vec::new();
    let mut skipped = Vec::new();
    let mut todo = Vec::new();
    for &i in &o.integrators {
        if common::implemented(&scene, i) {
            todo.push(i);
        } else {
            eprintln!("{}: not implemented in this build, skipped", i.name());
            skipped.push((i.name().to_string(), "not implemented in this build".to_string()));
        }
    }
    // Which runs go together: one at a time (each integrator's calibration,
    // then its budgets), or with `concurrent` every integrator's
    // calibration, then every integrator's run of each budget.
    let threads = o.concurrent.then(|| (std::thread::available_parallelism().map_or(1, |n| n.get()) / todo.len().max(1)).max(1));
    let mut rounds: Vec<Vec<(IntegratorKind, Option<f64>)>> = Vec::new();
    if o.concurrent {
        rounds.push(todo.iter().map(|&i| (i, None)).collect());
        rounds.extend(o.budgets.iter().map(|&b| todo.iter().map(|&i| (i, Some(b))).collect()));
    } else {
        for &i in &todo {
            rounds.push(vec![(i, None)]);
            rounds.extend(o.budgets.iter().map(|&b| vec![(i, Some(b))]));
        }
    }
    // One budget run's row: its frames against the reference.
    let measure = |i: IntegratorKind, b: f64, t_it: f64, rep: &sweep_coordinator::RenderReport, wall: f64, dir: &Path| -> Result<Row> {
        let test = common::read_frames(dir, base.frames())?;
        let a = sweep_metrics::animation(&test, &reference.mean, Some(&reference.stderr));
        let bb = sweep_metrics::block_bias(&test, &reference.mean, Some(&reference.stderr), o.block);
        let px = (base.width * base.height) as f64 * base.frames().len() as f64;
        let mut row = make_row(&name, i, b, wall, rep.iterations_completed, t_it, &base, rep.totals.samples as f64 / px, &a, &bb, rep.totals.non_finite);
        row.flip = flip_mean(&test, &reference.mean);
        row.rays_per_sample = rep.totals.rays as f64 / rep.totals.samples.max(1) as f64;
        (row.frozen_share, row.direct_share) = chain_shares(dir);
        if let Some(r) = o.region {
            let (t, m) = (crop(&test, r), crop(&reference.mean, r));
            row.relmse_region = Some(t.iter().zip(&m).map(|(a, b)| sweep_metrics::relmse(a, b)).sum::<f64>() / t.len().max(1) as f64);
            let se = crop(&reference.stderr, r);
            row.relmse_region_floor =
                Some(m.iter().zip(&se).map(|(a, e)| sweep_metrics::relmse_floor(a, e)).sum::<f64>() / m.len().max(1) as f64);
        }
        eprintln!(
            "{:>10} budget {:>6.1} s: {:>7.2} s, {:>5} iterations, relMSE {} (trimmed {}), TVI {}, TFE {}, F {:.3}, rays/sample {:.1}, frozen {}, direct {}",
            i.name(),
            b,
            wall,
            rep.iterations_completed,
            sci(row.relmse),
            sci(row.relmse_trimmed),
            sci(row.tvi_err),
            sci(row.tfe),
            row.flicker_index,
            row.rays_per_sample,
            row.frozen_share.map_or("–".to_string(), |x| format!("{:.1}%", 100.0 * x)),
            row.direct_share.map_or("–".to_string(), |x| format!("{:.1}%", 100.0 * x))
        );
        Ok(row)
    };
    let mut t_its: Vec<(IntegratorKind, f64)> = Vec::new();
    for round in rounds {
        // Calibration: two iterations, not counted; a budget's run is aimed
        // at b − T_it/2 (the module header).
        let job = |(i, b): (IntegratorKind, Option<f64>)| -> Result<(sweep_coordinator::RenderReport, f64, Vec<f64>, PathBuf)> {
            let mut s = settings_for(&base, i, o);
            let dir = match b {
                None => {
                    s.iterations = 2;
                    s.time_budget = None;
                    runs.join(format!("{}-calibration", i.name()))
                }
                Some(b) => {
                    let t_it = t_its.iter().find(|(k, _)| *k == i).map_or(0.0, |x| x.1);
                    s.iterations = u32::MAX;
                    s.time_budget = Some((b - 0.5 * t_it).max(1e-3));
                    runs.join(format!("{}-{}s", i.name(), b))
                }
            };
            let (rep, wall, ends) = render_once(&scene, s, &dir, threads)?;
            Ok((rep, wall, ends, dir))
        };
        let results: Vec<Result<_>> = if round.len() == 1 {
            vec![job(round[0])]
        } else {
            std::thread::scope(|sc| {
                let hs: Vec<_> = round.iter().map(|&r| sc.spawn(move || job(r))).collect();
                hs.into_iter().map(|h| h.join().unwrap_or_else(|_| Err(anyhow::anyhow!("a concurrent run panicked")))).collect()
            })
        };
        for (&(i, b), r) in round.iter().zip(results) {
            let (rep, wall, ends, dir) = r?;
            match b {
                None => {
                    let t_it = if ends.len() >= 2 { (ends[1] - ends[0]).max(0.0) } else { ends.first().copied().unwrap_or(0.0) };
                    eprintln!("{}: one iteration over {} frames takes {:.3} s (first, with setup: {:.3} s)", i.name(), base.frames().len(), t_it, ends.first().copied().unwrap_or(0.0));
                    let _ = std::fs::remove_dir_all(&dir);
                    t_its.push((i, t_it));
                }
                Some(b) => {
                    // Measured as soon as its round ends, so a long bench
                    // prints each run's figures as it goes.
                    let t_it = t_its.iter().find(|(k, _)| *k == i).map_or(0.0, |x| x.1);
                    rows.push(measure(i, b, t_it, &rep, wall, &dir)?);
                }
            }
        }
    }
    // Rows in the order of `--integrators`, then of `--budgets`, either way.
    rows.sort_by_key(|r: &Row| (todo.iter().position(|i| i.name() == r.integrator), o.budgets.iter().position(|&b| b == r.budget_s)));
    machine.load_end = common::load_average();
    write_csv(&o.out.join("accuracy.csv"), &rows)?;
    crate::plot::plots(&o.out, &name, &rows)?;
    write_markdown(&o.out.join("accuracy.md"), o, &base, &reference, &machine, &rows, &skipped)?;
    let mut ratios = String::new();
    write_ratios(&mut ratios, &rows)?;
    eprint!("{ratios}");
    sweep_film::write_json(
        &o.out.join("accuracy.json"),
        &serde_json::json!({ "machine": machine, "command": o.command_line, "reference": reference.dir.display().to_string(), "rows": rows, "skipped": skipped }),
    )?;
    Ok(Report { rows, skipped })
}

#[allow(clippy::too_many_arguments)]
fn make_row(
    scene: &str,
    i: IntegratorKind,
    budget: f64,
    wall: f64,
    iterations: u32,
    t_it: f64,
    base: &RenderSettings,
    spp: f64,
    a: &AnimationErrors,
    b: &BlockBias,
    non_finite: u64,
) -> Row {
    Row {
        scene: scene.to_string(),
        integrator: i.name().to_string(),
        budget_s: budget,
        seconds: wall,
        iterations,
        iteration_s: t_it,
        frames: base.frames().len() as u32,
        width: base.width,
        height: base.height,
        samples_per_pixel: spp,
        relmse: a.relmse,
        relmse_trimmed: a.relmse_trimmed,
        relmse_floor: a.relmse_floor.unwrap_or(0.0),
        relmse_region: None,
        relmse_region_floor: None,
        tvi_err: a.tvi,
        tvi_floor: a.tvi_floor.unwrap_or(0.0),
        tfe: a.temporal.tfe,
        tfe_floor: a.tfe_floor.unwrap_or(0.0),
        flicker_index: a.temporal.flicker_index,
        tfe_tvi: a.temporal.tfe_tvi,
        flicker_index_tvi: a.temporal.flicker_index_tvi,
        bias_global_rel: b.global_rel_diff,
        bias_global_z: b.global_z,
        bias_rms_z: b.rms_z,
        bias_ref_noise_share: b.ref_noise_share.unwrap_or(0.0),
        non_finite,
        flip: None,
        rays_per_sample: 0.0,
        frozen_share: None,
        direct_share: None,
    }
}

#[cfg(feature = "flip")]
fn flip_mean(test: &[sweep_metrics::Image], reference: &[sweep_metrics::Image]) -> Option<f64> {
    let n = test.len().max(1) as f64;
    Some(test.iter().zip(reference).map(|(a, r)| sweep_metrics::flip_ldr(a, r)).sum::<f64>() / n)
}

#[cfg(not(feature = "flip"))]
fn flip_mean(_: &[sweep_metrics::Image], _: &[sweep_metrics::Image]) -> Option<f64> {
    None
}

pub fn write_csv(path: &Path, rows: &[Row]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    if rows.is_empty() {
        w.write_record(["scene"])?;
    }
    let bytes = w.into_inner().context("writing CSV")?;
    sweep_film::io::write_bytes(path, &bytes)?;
    Ok(())
}

fn write_markdown(
    path: &Path,
    o: &AccuracyOptions,
    base: &RenderSettings,
    r: &Reference,
    m: &Machine,
    rows: &[Row],
    skipped: &[(String, String)],
) -> Result<()> {
    let mut s = String::new();
    let name = common::scene_name(&o.scene);
    writeln!(s, "# Accuracy against time: `{name}`\n")?;
    writeln!(s, "Command: `{}`\n", o.command_line)?;
    writeln!(
        s,
        "{}x{}, frames {}..{} ({} frames), pt iterations of {} spp, PMC-ER N_uniform {} per iteration, S_caustics {}, light-traced caustics λ = {}, direct seeds {}, chain cap {}, chain energy κ = {}, radii in {}, time radii {:?} s, N_equal {}, frame-coherent seeds B = {}, seed {}.",
        base.width,
        base.height,
        base.first_frame,
        base.end_frame,
        base.frames().len(),
        o.pt_spp,
        o.pmcer_uniform,
        o.pmcer_s_caustics.unwrap_or(base.pmcer.s_caustics),
        o.pmcer_light_caustics.unwrap_or(base.pmcer.light_caustics),
        o.pmcer_direct.unwrap_or(base.pmcer.direct).name(),
        o.pmcer_max_chains.unwrap_or(base.pmcer.max_chains),
        o.pmcer_chain_energy.unwrap_or(base.pmcer.chain_energy),
        o.pmcer_radii.unwrap_or(base.pmcer.radii_unit).name(),
        o.pmcer_time_radii.as_ref().unwrap_or(&base.pmcer.time_radii_s),
        o.pmcer_n_equal.unwrap_or(base.pmcer.n_equal),
        o.coherent_frames.unwrap_or(base.coherent_frames),
        o.seed
    )?;
    writeln!(
        s,
        "Reference: path tracing, {} spp per frame at least ({} passes of {} spp, seed {:#x}), mean relative standard error {:.4}; `{}`.",
        r.min_spp(),
        r.passes.iter().min().unwrap_or(&0),
        r.spp_per_pass,
        reference::REF_SEED,
        r.mean_rel_stderr(),
        r.dir.display()
    )?;
    writeln!(s, "Machine: {} cores ({}); load average {} at the start, {} at the end.\n", m.cores, m.cpu, m.load_start, m.load_end)?;
    for (i, why) in skipped {
        writeln!(s, "- `{i}`: {why}.")?;
    }
    if !skipped.is_empty() {
        writeln!(s)?;
    }
    if let Some(r) = o.region {
        writeln!(s, "Region (relMSE region column): x {:.3}..{:.3}, y {:.3}..{:.3} of the image.\n", r[0], r[2], r[1], r[3])?;
    }
    writeln!(s, "| integrator | budget s | measured s | iterations | spp-equiv | relMSE | relMSE trimmed | relMSE region | ref floor | TVI err | TFE | F | F (TVI) | global bias | bias z | rms block z | FLIP |")?;
    writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")?;
    for r in rows {
        writeln!(
            s,
            "| {} | {} | {:.2} | {} | {:.1} | {} | {} | {} | {} | {} | {} | {:.3} | {:.3} | {:+.4} | {:+.1} | {:.2} | {} |",
            r.integrator,
            r.budget_s,
            r.seconds,
            r.iterations,
            r.samples_per_pixel,
            sci(r.relmse),
            sci(r.relmse_trimmed),
            r.relmse_region.map_or("–".to_string(), sci),
            sci(r.relmse_floor),
            sci(r.tvi_err),
            sci(r.tfe),
            r.flicker_index,
            r.flicker_index_tvi,
            r.bias_global_rel,
            r.bias_global_z,
            r.bias_rms_z,
            r.flip.map_or("–".to_string(), |f| format!("{f:.4}"))
        )?;
    }
    write_ratios(&mut s, rows)?;
    writeln!(s, "\n## Equal time\n")?;
    writeln!(s, "| budget s | measured s per integrator | spread |")?;
    writeln!(s, "|---|---|---|")?;
    for &b in &o.budgets {
        let ts: Vec<&Row> = rows.iter().filter(|r| r.budget_s == b).collect();
        if ts.is_empty() {
            continue;
        }
        let (lo, hi) = ts.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), r| (lo.min(r.seconds), hi.max(r.seconds)));
        let list: Vec<String> = ts.iter().map(|r| format!("{} {:.2}", r.integrator, r.seconds)).collect();
        let spread = (hi - lo) / hi.max(1e-9);
        writeln!(s, "| {b} | {} | {:.1}%{} |", list.join(", "), 100.0 * spread, if spread > 0.1 { " (over 10%)" } else { "" })?;
    }
    writeln!(
        s,
        "\nColumns: relMSE = mean (I−R)²/(R²+0.01) over pixels, channels and frames; relMSE trimmed = the same without the 0.1% largest pixel terms \
         of each frame (robust to fireflies); ref floor = the part of it the reference's own noise explains \
         (judge only errors well above it); TVI err = [Fan06] (ΔY/tvi(Y_R))² at 1.0 = 100 cd/m²; TFE = temporal flicker error of frame differences \
         in relMSE units; F = flicker index (1 = independent from frame to frame, 0 = error that stays put); global bias = Σ(Y_I−Y_R)/ΣY_R over \
         all pixels and frames with its z; rms block z = RMS of {0}×{0}-block z-scores (≈1 when unbiased and pixel errors are independent); FLIP = mean LDR-FLIP of the sRGB previews \
         (67 px/degree; only in builds with `--features flip`).",
        o.block
    )?;
    writeln!(s, "\nPlots: `relmse.svg`/`.png` (relMSE and TVI error against measured seconds), `flicker.svg`/`.png` (TFE and F).")?;
    sweep_film::io::write_bytes(path, s.as_bytes())?;
    Ok(())
}

/// Each integrator's relMSE, region relMSE and TFE over the first
/// integrator's at the same budget, raw and above the reference's floor.
/// The floor (Var R, what the reference's own noise adds to every measured
/// figure: E[(I − R)²] = Var I + Var R + bias²) is the same for all rows,
/// so raw ratios are pulled toward 1; the above-floor ratio
/// (m − floor)/(m_first − floor) is the ratio of the integrators' own
/// errors, as far as the floor's plug-in estimate (from the reference's
/// per-pixel standard error) is right. It is an estimate: trust it only
/// where both errors are well above the floor.
fn write_ratios(s: &mut String, rows: &[Row]) -> std::fmt::Result {
    let Some(first) = rows.first() else { return Ok(()) };
    let base = &first.integrator;
    if rows.iter().all(|r| &r.integrator == base) {
        return Ok(());
    }
    writeln!(s, "\n## Ratios to `{base}` at the same budget\n")?;
    writeln!(s, "| integrator | budget s | relMSE | relMSE above floor | relMSE region | region above floor | TFE | TFE above floor |")?;
    writeln!(s, "|---|---|---|---|---|---|---|---|")?;
    for r in rows.iter().filter(|r| &r.integrator != base) {
        let Some(b) = rows.iter().find(|q| &q.integrator == base && q.budget_s == r.budget_s) else { continue };
        let above = |m: f64, mb: f64, f: f64| if mb > f && m > f { format!("{:.3}", (m - f) / (mb - f)) } else { "–".to_string() };
        let region = match (r.relmse_region, b.relmse_region) {
            (Some(x), Some(y)) if y > 0.0 => format!("{:.3}", x / y),
            _ => "–".to_string(),
        };
        let region_above = match (r.relmse_region, b.relmse_region, r.relmse_region_floor) {
            (Some(x), Some(y), Some(f)) => above(x, y, f),
            _ => "–".to_string(),
        };
        writeln!(
            s,
            "| {} | {} | {:.3} | {} | {} | {} | {:.3} | {} |",
            r.integrator,
            r.budget_s,
            r.relmse / b.relmse.max(1e-300),
            above(r.relmse, b.relmse, r.relmse_floor),
            region,
            region_above,
            r.tfe / b.tfe.max(1e-300),
            above(r.tfe, b.tfe, r.tfe_floor)
        )?;
    }
    Ok(())
}
