//! `sweep-bench ensemble`: is an integrator unbiased on a real scene?
//! K renders with independent seeds and a fixed amount of work (iterations,
//! not time: a time budget would make the work depend on the machine's
//! load), judged block by block against the path-traced reference with the
//! spread over seeds as the error bar (`sweep_metrics::ensemble`,
//! algorithm.md §13.3 (7)). This is the sound bias check for PMC-ER, whose
//! single-render block z-scores are overconfident (docs/accuracy.md, "Bias").

use anyhow::Result;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;
use sweep_coordinator::embedded::Options;
use sweep_core::IntegratorKind;

use crate::common::{self, sci};
use crate::reference::{self, RefOptions};

#[derive(Clone, Debug)]
pub struct EnsembleOptions {
    pub scene: PathBuf,
    pub out: PathBuf,
    pub frames: Option<String>,
    pub resolution: Option<String>,
    pub integrators: Vec<IntegratorKind>,
    pub seeds: u32,
    pub iterations: u32,
    /// Samples per pixel of one `pt` iteration.
    pub pt_spp: u32,
    pub block: u32,
    pub reference: RefOptions,
    pub command_line: String,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct EnsembleRow {
    pub integrator: String,
    pub seeds: u32,
    pub iterations: u32,
    pub seconds_per_run: f64,
    pub result: sweep_metrics::ensemble::EnsembleBias,
}

pub fn run(o: &EnsembleOptions) -> Result<Vec<EnsembleRow>> {
    let mut machine = common::machine_start();
    let scene = common::load_scene(&o.scene)?;
    let base = common::base_settings(&scene, o.frames.as_deref(), o.resolution.as_deref())?;
    common::ensure_dir(&o.out)?;
    let name = common::scene_name(&o.scene);
    let reference = reference::ensure(&o.scene, &scene, &base, &o.reference)?;
    let scratch = common::ensure_dir(&o.out.join("runs"))?;
    let mut rows = Vec::new();
    for &i in &o.integrators {
        let mut runs = Vec::new();
        let t = Instant::now();
        for k in 0..o.seeds.max(2) {
            let mut s = base.clone();
            s.integrator = i;
            // Seeds far from the runs of `accuracy` (seed 0) and the reference's.
            s.seed = 0x454e_5345_0000 + k as u64;
            s.spp = o.pt_spp.max(1);
            s.iterations = o.iterations.max(1);
            s.time_budget = None;
            let dir = scratch.join(format!("{}-{k}", i.name()));
            let opts = Options { workers: 1, threads: None, progress: &common::quiet };
            sweep_coordinator::render(scene.clone(), s, &dir, &opts)?;
            runs.push(common::read_frames(&dir, base.frames())?);
            let _ = std::fs::remove_dir_all(&dir);
        }
        let per_run = t.elapsed().as_secs_f64() / runs.len() as f64;
        let r = sweep_metrics::ensemble::ensemble_bias(&runs, &reference.mean, Some(&reference.stderr), o.block);
        eprintln!(
            "ensemble {name} {}: {} seeds x {} iterations ({per_run:.1} s each): {} blocks, rms z {:.2}, max |z| {:.2} (critical {:.2}, {} beyond), global {:+.4} (z {:+.2})",
            i.name(),
            r.runs,
            o.iterations,
            r.blocks,
            r.rms_z,
            r.max_abs_z,
            r.critical_z,
            r.over_critical,
            r.global_rel,
            r.global_z
        );
        rows.push(EnsembleRow { integrator: i.name().into(), seeds: r.runs as u32, iterations: o.iterations, seconds_per_run: per_run, result: r });
    }
    machine.load_end = common::load_average();
    let mut md = String::new();
    writeln!(md, "# Ensemble bias test for `{name}`\n")?;
    writeln!(md, "Command: `{}`\n", o.command_line)?;
    writeln!(
        md,
        "{}x{}, frames {}..{}; each run: seed 0x454e53450000 + k, {} iteration(s) (pt: {} spp each); {}×{} px blocks. \
         Reference: {} spp path tracing (mean rel. stderr {:.4}). Machine: {} cores ({}), load {} → {}.\n",
        base.width,
        base.height,
        base.first_frame,
        base.end_frame,
        o.iterations,
        o.pt_spp,
        o.block,
        o.block,
        reference.min_spp(),
        reference.mean_rel_stderr(),
        machine.cores,
        machine.cpu,
        machine.load_start,
        machine.load_end
    )?;
    writeln!(md, "| integrator | seeds | s per run | blocks | rms z | max \\|z\\| | critical \\|z\\| (FWER 1e-3) | beyond | global bias | global z |")?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|")?;
    for r in &rows {
        let e = &r.result;
        writeln!(
            md,
            "| {} | {} | {:.1} | {} | {:.2} | {:.2} | {:.2} | {} | {} | {:+.2} |",
            r.integrator,
            r.seeds,
            r.seconds_per_run,
            e.blocks,
            e.rms_z,
            e.max_abs_z,
            e.critical_z,
            e.over_critical,
            sci(e.global_rel),
            e.global_z
        )?;
    }
    writeln!(
        md,
        "\nz = (mean over seeds − reference) / √(s²/K + se_ref²) per block of luminance; unbiased ⇒ z ~ t with K−1 dof, so rms z ≈ 1 \
         (≈ 1.04 at K = 24) and no block beyond the Bonferroni critical value. The reference's own error is included."
    )?;
    sweep_film::io::write_bytes(&o.out.join("ensemble.md"), md.as_bytes())?;
    sweep_film::write_json(&o.out.join("ensemble.json"), &serde_json::json!({ "machine": machine, "command": o.command_line, "rows": rows }))?;
    Ok(rows)
}
