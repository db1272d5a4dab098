//! `sweep-bench`: what accuracy costs in time (issue 6).
//!
//! ```text
//! sweep-bench reference --scene S [--frames A..B] [--resolution WxH] [--spp N] [--max-seconds S]
//! sweep-bench accuracy  --scene S --out DIR [--frames A..B] [--integrators pt,pmcer] [--budgets 2,4,8] [--quick]
//! sweep-bench table1    --scene S --out DIR [--frames A..B] [--resolution WxH] [--iterations N]
//! ```
//!
//! See docs/accuracy.md for what each column means and the figures.

mod accuracy;
mod common;
mod ensemble;
mod plot;
mod reference;
mod table1;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(name = "sweep-bench", about = "Error and flicker against render time; converged references; the paper's Table 1")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render (or resume) a converged path-traced reference with its per-pixel standard error.
    Reference(RefArgs),
    /// Error and flicker against measured wall time for each integrator and time budget.
    Accuracy(AccuracyArgs),
    /// The paper's Table 1 columns (Clt, Dt, Dk, Mk, Err) for frame-by-frame and time perturbation.
    Table1(Table1Args),
    /// Bias test over K independent seeds at fixed work, error bars from the spread over seeds.
    Ensemble(EnsembleArgs),
}

#[derive(Args, Debug)]
struct EnsembleArgs {
    #[arg(long)]
    scene: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Frames (default 0..4).
    #[arg(long)]
    frames: Option<String>,
    /// Image size (default 32x32).
    #[arg(long)]
    resolution: Option<String>,
    #[arg(long, default_value = "pt,pmcer,pmcer-time")]
    integrators: String,
    /// Independent runs per integrator.
    #[arg(long, default_value_t = 16)]
    seeds: u32,
    /// Iterations per run (fixed work).
    #[arg(long, default_value_t = 1)]
    iterations: u32,
    /// Samples per pixel of one pt iteration.
    #[arg(long, default_value_t = 4)]
    pt_spp: u32,
    /// Block side in pixels.
    #[arg(long, default_value_t = 8)]
    block: u32,
    #[command(flatten)]
    r: RefFlags,
}

#[derive(Args, Debug, Clone)]
struct RefFlags {
    /// Reference cache folder (outside git).
    #[arg(long, default_value = "refs")]
    refs: PathBuf,
    /// Reference samples per pixel per frame (default 2048).
    #[arg(long)]
    ref_spp: Option<u64>,
    /// Samples per pixel of one independent reference pass.
    #[arg(long, default_value_t = 16)]
    ref_pass_spp: u32,
    /// Stop the reference after this many seconds in this run (it resumes next time).
    #[arg(long)]
    ref_max_seconds: Option<f64>,
}

#[derive(Args, Debug)]
struct RefArgs {
    #[arg(long)]
    scene: PathBuf,
    /// Half-open range A..B of frame indices, or a single frame K.
    #[arg(long)]
    frames: Option<String>,
    /// Image size WxH (default: the scene's hint).
    #[arg(long)]
    resolution: Option<String>,
    #[command(flatten)]
    r: RefFlags,
}

#[derive(Args, Debug)]
struct AccuracyArgs {
    #[arg(long)]
    scene: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Frames (default 0..8; --quick 0..4).
    #[arg(long)]
    frames: Option<String>,
    /// Image size (default 128x128; --quick 64x64).
    #[arg(long)]
    resolution: Option<String>,
    /// Comma-separated: pt, pmcer, pmcer-time (those this build cannot render are reported and skipped).
    #[arg(long, default_value = "pt,pmcer,pmcer-time")]
    integrators: String,
    /// Time budgets in seconds (default 4,8,16,32,64; --quick 1,2,4,8).
    #[arg(long)]
    budgets: Option<String>,
    /// CI-sized run: 64x64, 4 frames, budgets 1,2,4,8 s, a 2048-spp reference.
    #[arg(long)]
    quick: bool,
    /// Samples per pixel of one pt iteration.
    #[arg(long, default_value_t = 2)]
    pt_spp: u32,
    /// PMC-ER stratified positions per pixel per iteration (N_uniform; default 2, pt's --pt-spp default,
    /// so both pay the same per-iteration cost per sample; the paper's 4 makes iterations coarser).
    #[arg(long, default_value_t = 2)]
    pmcer_uniform: u32,
    /// PMC-ER preprocess samples per pixel (default: the settings' 4; the paper's 16).
    #[arg(long)]
    pmcer_preprocess_spp: Option<u32>,
    /// PMC-ER caustic regeneration pool S_caustics (default: the scene's hint, else 0).
    #[arg(long)]
    pmcer_s_caustics: Option<f32>,
    /// PMC-ER light-traced caustics λ, light paths per pixel position (default: the settings' default).
    #[arg(long)]
    pmcer_light_caustics: Option<f32>,
    /// PMC-ER direct-lighting seeds: chains | separate (default: the settings' default).
    #[arg(long)]
    pmcer_direct: Option<String>,
    /// PMC-ER chain cap C per seed (0 = none; default: the settings' default).
    #[arg(long)]
    pmcer_max_chains: Option<u32>,
    /// PMC-ER chain energy Ẽ as a multiple κ of the mean sample energy (default: the settings' 2).
    #[arg(long)]
    pmcer_chain_energy: Option<f32>,
    /// PMC-ER chain state space: path | pss (default: the settings' default).
    #[arg(long)]
    pmcer_kernels: Option<String>,
    /// PMC-ER direct-only positions per pixel per iteration (with --pmcer-direct separate).
    #[arg(long)]
    pmcer_direct_samples: Option<u32>,
    /// PMC-ER radii: pixels | diagonal (default: the settings' default).
    #[arg(long)]
    pmcer_radii: Option<String>,
    /// PMC-ER time-perturbation radii in seconds, comma-separated (default: the settings' 0.066,0.165).
    #[arg(long, value_delimiter = ',')]
    pmcer_time_radii: Option<Vec<f32>>,
    /// PMC-ER steps per chain N_equal (default: the settings' 20).
    #[arg(long)]
    pmcer_n_equal: Option<u32>,
    /// Frame-coherent seeds B for every integrator of the run (default: the command line's, 4; 1 = independent frames).
    #[arg(long)]
    coherent_frames: Option<u32>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Block side in pixels of the bias check.
    #[arg(long, default_value_t = 8)]
    block: u32,
    /// Also report relMSE inside X0,Y0,X1,Y1 (fractions of the image, e.g. where a caustic moves).
    #[arg(long, value_parser = parse_region)]
    region: Option<[f64; 4]>,
    /// Run the integrators side by side, each on its share of the cores,
    /// so that a slow phase of the machine hits them alike (compare its
    /// figures within the run).
    #[arg(long)]
    concurrent: bool,
    #[command(flatten)]
    r: RefFlags,
}

fn parse_region(s: &str) -> Result<[f64; 4], String> {
    let v: Vec<f64> = s.split(',').map(|x| x.trim().parse::<f64>().map_err(|_| format!("'{x}' is not a number"))).collect::<Result<_, _>>()?;
    match v[..] {
        [x0, y0, x1, y1] if (0.0..=1.0).contains(&x0) && (0.0..=1.0).contains(&y0) && x0 < x1 && y0 < y1 && x1 <= 1.0 && y1 <= 1.0 => {
            Ok([x0, y0, x1, y1])
        }
        _ => Err("expected X0,Y0,X1,Y1 with 0 <= X0 < X1 <= 1 and 0 <= Y0 < Y1 <= 1".into()),
    }
}

#[derive(Args, Debug)]
struct Table1Args {
    #[arg(long)]
    scene: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Frames (default 0..8).
    #[arg(long)]
    frames: Option<String>,
    /// Image size (default 128x128).
    #[arg(long)]
    resolution: Option<String>,
    /// Host iterations of the animation whose error is reported.
    #[arg(long, default_value_t = 1)]
    iterations: u32,
    /// N_variance (variance-driven positions over the whole animation; default 0).
    #[arg(long)]
    n_variance: Option<u64>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Only the first task's Clt, Dt, Dk, Mk: no reference, no animation Err.
    #[arg(long)]
    first_task_only: bool,
    #[command(flatten)]
    r: RefFlags,
}

fn ref_options(r: &RefFlags, default_spp: u64) -> reference::RefOptions {
    reference::RefOptions {
        refs: r.refs.clone(),
        spp_per_pass: r.ref_pass_spp.max(1),
        target_spp: r.ref_spp.unwrap_or(default_spp),
        max_seconds: r.ref_max_seconds,
        verbose: true,
    }
}

fn command_line() -> String {
    std::env::args().map(|a| if a.contains(' ') { format!("'{a}'") } else { a }).collect::<Vec<_>>().join(" ")
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Reference(a) => {
            let scene = common::load_scene(&a.scene)?;
            let base = common::base_settings(&scene, a.frames.as_deref(), a.resolution.as_deref())?;
            let r = reference::ensure(&a.scene, &scene, &base, &ref_options(&a.r, 2048))?;
            println!(
                "{}: {} frame(s), {} spp per frame at least, mean relative standard error {:.4}",
                r.dir.display(),
                r.frames.len(),
                r.min_spp(),
                r.mean_rel_stderr()
            );
        }
        Command::Accuracy(a) => {
            let (res, frames, budgets, spp) = if a.quick { ("64x64", "0..4", "1,2,4,8", 2048) } else { ("128x128", "0..8", "4,8,16,32,64", 2048) };
            let integrators = common::parse_list::<String>(&a.integrators, "--integrators")?
                .iter()
                .map(|s| common::parse_integrator(s))
                .collect::<Result<Vec<_>>>()?;
            let budgets = common::parse_list::<f64>(a.budgets.as_deref().unwrap_or(budgets), "--budgets")?;
            anyhow::ensure!(budgets.iter().all(|b| b.is_finite() && *b > 0.0), "--budgets: every budget must be a positive number of seconds");
            let o = accuracy::AccuracyOptions {
                scene: a.scene,
                out: a.out,
                frames: Some(a.frames.unwrap_or_else(|| frames.into())),
                resolution: Some(a.resolution.unwrap_or_else(|| res.into())),
                integrators,
                budgets,
                pt_spp: a.pt_spp,
                pmcer_uniform: a.pmcer_uniform,
                pmcer_preprocess_spp: a.pmcer_preprocess_spp,
                pmcer_s_caustics: a.pmcer_s_caustics,
                pmcer_light_caustics: a.pmcer_light_caustics,
                pmcer_direct: match a.pmcer_direct.as_deref() {
                    None => None,
                    Some(name) => Some(
                        sweep_core::DirectMode::from_name(name)
                            .ok_or_else(|| anyhow::anyhow!("--pmcer-direct '{name}': expected auto, chains, separate, non-specular or caustics"))?,
                    ),
                },
                pmcer_max_chains: a.pmcer_max_chains,
                pmcer_chain_energy: match a.pmcer_chain_energy {
                    Some(k) if !(k.is_finite() && k > 0.0) => anyhow::bail!("--pmcer-chain-energy: expected a positive multiple, e.g. 2"),
                    k => k,
                },
                coherent_frames: a.coherent_frames,
                pmcer_direct_samples: a.pmcer_direct_samples,
                pmcer_time_radii: match a.pmcer_time_radii {
                    Some(r) if r.is_empty() || r.iter().any(|x| !(x.is_finite() && *x > 0.0)) => {
                        anyhow::bail!("--pmcer-time-radii: expected positive seconds, e.g. 0.066,0.165")
                    }
                    r => r,
                },
                pmcer_n_equal: a.pmcer_n_equal,
                pmcer_kernels: match a.pmcer_kernels.as_deref() {
                    None => None,
                    Some("path") => Some(sweep_core::KernelSpace::Path),
                    Some("pss") => Some(sweep_core::KernelSpace::Pss),
                    Some(other) => anyhow::bail!("--pmcer-kernels '{other}': expected path or pss"),
                },
                pmcer_radii: match a.pmcer_radii.as_deref() {
                    None => None,
                    Some("pixels") => Some(sweep_core::RadiiUnit::Pixels),
                    Some("diagonal") => Some(sweep_core::RadiiUnit::Diagonal),
                    Some(other) => anyhow::bail!("--pmcer-radii '{other}': expected pixels or diagonal"),
                },
                seed: a.seed,
                reference: ref_options(&a.r, spp),
                block: a.block,
                region: a.region,
                concurrent: a.concurrent,
                command_line: command_line(),
            };
            let rep = accuracy::run(&o)?;
            for (i, why) in &rep.skipped {
                println!("{i}: {why}");
            }
            println!("wrote {} rows to {}", rep.rows.len(), o.out.join("accuracy.csv").display());
        }
        Command::Ensemble(a) => {
            let integrators = a.integrators.split(',').map(common::parse_integrator).collect::<Result<Vec<_>>>()?;
            let o = ensemble::EnsembleOptions {
                scene: a.scene,
                out: a.out,
                frames: Some(a.frames.unwrap_or_else(|| "0..4".into())),
                resolution: Some(a.resolution.unwrap_or_else(|| "32x32".into())),
                integrators,
                seeds: a.seeds,
                iterations: a.iterations,
                pt_spp: a.pt_spp,
                block: a.block,
                reference: ref_options(&a.r, 4096),
                command_line: command_line(),
            };
            ensemble::run(&o)?;
        }
        Command::Table1(a) => {
            let o = table1::Table1Options {
                scene: a.scene,
                out: a.out,
                frames: Some(a.frames.unwrap_or_else(|| "0..8".into())),
                resolution: Some(a.resolution.unwrap_or_else(|| "128x128".into())),
                iterations: a.iterations,
                n_variance: a.n_variance,
                seed: a.seed,
                reference: ref_options(&a.r, 2048),
                first_task_only: a.first_task_only,
                command_line: command_line(),
            };
            table1::run(&o)?;
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
