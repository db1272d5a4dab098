//! `coordinator`: the user's entry point (conventions.md, "Commands").

use anyhow::Result;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::process::ExitCode;
use std::sync::Arc;
use sweep_coordinator::cli::{Cli, Command, RenderArgs, ServeArgs};
use sweep_coordinator::cluster::Outcome;
use sweep_coordinator::local::{LocalOptions, render_local};
use sweep_coordinator::error::{EXIT_BAD_INPUT, ServeError};

fn main() -> ExitCode {
    // Multi-call: installed (or linked) under the name `worker`, this binary is `worker`.
    if std::env::args_os().next().as_deref().and_then(|a| std::path::Path::new(a).file_stem().map(|s| s == "worker")) == Some(true) {
        return worker_main();
    }
    let cli = Cli::parse();
    // `render` runs the service and its workers in this process: their
    // per-task chatter is for farm logs; a render reports per iteration.
    let default_filter = match cli.command {
        Command::Render(_) => "info,sweep_worker=warn,sweep_coordinator::cluster=warn,sweep_coordinator::serve=warn",
        _ => "info",
    };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| default_filter.into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let result = match cli.command {
        Command::Render(args) => cmd_render(args),
        Command::Serve(args) => cmd_serve(args),
        Command::Status(args) => match sweep_coordinator::status::run(args) {
            Ok(0) => Ok(()),
            Ok(_) => return ExitCode::FAILURE,
            Err(e) => Err(Failure::Internal(e)),
        },
        Command::JoinWorker(args) => match sweep_worker::join_main(args) {
            Ok(_) => Ok(()),
            Err(e) => Err(Failure::BadInput(e)),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::BadInput(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
        Err(Failure::Internal(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// What one iteration traces per pixel, in the integrator's own terms.
fn per_pixel(s: &sweep_core::RenderSettings) -> String {
    sweep_integrators::for_settings(s).work_per_pixel(s)
}

enum Failure {
    BadInput(anyhow::Error),
    Internal(anyhow::Error),
}

/// The service's errors sort themselves (`ServeError::is_bad_input`).
impl From<ServeError> for Failure {
    fn from(e: ServeError) -> Self {
        if e.is_bad_input() { Failure::BadInput(e.into_anyhow()) } else { Failure::Internal(e.into_anyhow()) }
    }
}

/// The scene and the settings in force (flags, then the scene's hints,
/// then the defaults); the loader's warnings are logged once, here.
///
/// Before anything is written: the scene's files are checked by size (a
/// buffer file far larger than its declared byteLength is refused before the
/// loader reads it), and the job's memory estimate against the limit
/// (limits.rs), with `local_workers` in-process workers. Also returns the
/// accumulator budget in force (`--accumulator-memory`).
fn load_job(
    path: &std::path::Path,
    flags: &sweep_coordinator::cli::RenderFlags,
    local_workers: u32,
) -> Result<(sweep_scene::Scene, sweep_core::RenderSettings, u64), Failure> {
    use sweep_coordinator::limits;
    let bad = |m: String| Failure::BadInput(anyhow::anyhow!(m));
    let scene_bytes = limits::scene_files(path).map_err(bad)?;
    // The limit's own syntax first: a typo in --max-memory is not a scene problem.
    limits::memory_limit(flags.max_memory.as_deref()).map_err(bad)?;
    let acc_budget = limits::accumulator_memory(flags.accumulator_memory.as_deref()).map_err(bad)?;
    let scene = sweep_scene::load(path).map_err(|e| Failure::BadInput(e.into()))?;
    if !scene.has_emitter() {
        // conventions.md: never a silent black render.
        return Err(Failure::BadInput(anyhow::anyhow!(
            "{}: nothing emits light: no rendered mesh has an emissive material and there is no KHR_lights_punctual light (the frames would be black)",
            path.display()
        )));
    }
    let settings = sweep_coordinator::resolve_settings(&scene, flags).map_err(|e| Failure::BadInput(e.into()))?;
    for w in &scene.warnings {
        tracing::warn!("{}: {w}", path.display());
    }
    limits::check_memory(&settings, local_workers, scene_bytes, flags.max_memory.as_deref(), acc_budget).map_err(bad)?;
    if let Some(w) = sweep_coordinator::resolve::frames_past_the_end(&scene, &settings, flags) {
        tracing::warn!("{}: {w}", path.display());
    }
    Ok((scene, settings, acc_budget))
}

/// One line saying what the job is, before any work.
fn log_job(what: &str, path: &std::path::Path, settings: &sweep_core::RenderSettings) {
    tracing::info!(
        scene = %path.display(),
        integrator = settings.integrator.name(),
        frames = ?settings.frames(),
        resolution = format!("{}x{}", settings.width, settings.height),
        per_pixel = per_pixel(settings),
        iterations = settings.iterations,
        "{what}"
    );
}

fn cmd_render(args: RenderArgs) -> Result<(), Failure> {
    let (scene, settings, accumulator_memory) = load_job(&args.scene, &args.flags, args.workers.max(1))?;
    sweep_coordinator::output::prepare_out_dir(&args.out).map_err(Failure::BadInput)?;
    log_job("rendering", &args.scene, &settings);
    let bar = if std::io::stderr().is_terminal() {
        let b = ProgressBar::new(0);
        b.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} tasks {msg} (eta {eta})")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    if let Some(b) = &bar {
        // Until the first status arrives (after the integrator's preparation), a spinner.
        let integrator = sweep_integrators::for_settings(&settings);
        b.set_message(if integrator.needs_preparation() {
            format!("preprocess: preparing {} over {} frames", integrator.name(), settings.frames().len())
        } else {
            "starting".to_string()
        });
        b.enable_steady_tick(std::time::Duration::from_millis(120));
    }
    let last_logged = std::sync::atomic::AtomicU32::new(0);
    let progress = |st: &sweep_proto::pb::JobStatus| {
        if st.state == "preprocessing" {
            // The spinner's message says so; farmed out, with its parts.
            if let (Some(b), true) = (&bar, st.preprocess_parts > 0) {
                b.set_message(format!("preprocess: {}/{} frames", st.preprocess_parts_done, st.preprocess_parts));
            }
            return;
        }
        if let Some(b) = &bar {
            b.set_length(st.tasks_total);
            b.set_position(st.tasks_committed);
            b.set_message(format!("iteration {}/{} merged", st.iterations_merged, st.iterations_total));
        }
        // Without a terminal: one log line per merged iteration.
        let prev = last_logged.swap(st.iterations_merged, std::sync::atomic::Ordering::Relaxed);
        if bar.is_none() && st.iterations_merged > prev {
            tracing::info!(
                iterations = st.iterations_merged,
                tasks = st.tasks_committed,
                elapsed = format!("{:.1}s", st.elapsed_seconds),
                "iteration merged; frames updated"
            );
        }
    };
    let started = std::time::Instant::now();
    let preprocess_on_workers = args.flags.preprocess.as_deref() != Some("coordinator");
    let opts = LocalOptions { workers: args.workers, threads: None, accumulator_memory, preprocess_on_workers, progress: &progress };
    let outcome = render_local(&args.scene, Arc::new(scene), settings, &args.out, &opts);
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    match outcome {
        Ok(Outcome::Done) => {}
        Ok(Outcome::Cancelled) => return Err(Failure::Internal(anyhow::anyhow!("the render was cancelled"))),
        Ok(Outcome::Failed(m)) => return Err(Failure::Internal(anyhow::anyhow!(m))),
        Err(e) => return Err(e.into()),
    }
    let summary: serde_json::Value = std::fs::read(args.out.join("render.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_default();
    let pre = summary["preparation"]["seconds"].as_f64().map(|p| format!(", preprocess {p:.1} s")).unwrap_or_default();
    eprintln!(
        "rendered {} frame(s), {} iteration(s), {} samples in {:.1} s{pre} ({:.2} M rays/s, {} non-finite dropped) -> {}",
        summary["frames"].as_array().map_or(0, |f| f.len()),
        summary["iterations_completed"],
        summary["samples"],
        started.elapsed().as_secs_f64(),
        summary["rays_per_second"].as_f64().unwrap_or(0.0) / 1e6,
        summary["non_finite_samples_dropped"],
        args.out.display()
    );
    Ok(())
}

fn cmd_serve(args: ServeArgs) -> Result<(), Failure> {
    use sweep_coordinator::cluster::ServeConfig;
    use sweep_coordinator::serve::{ServeOptions, serve};
    let (scene, settings, accumulator_memory) = load_job(&args.scene, &args.flags, 0)?;
    let cfg = ServeConfig {
        heartbeat_ms: args.heartbeat_ms.max(1),
        lease_ms: args.lease_ms,
        backoff_base_ms: args.backoff_ms,
        backoff_cap_ms: (args.backoff_ms * 64).max(1000),
        token: args.token.clone().filter(|t| !t.is_empty()),
        operator_token: args.operator_token.clone().filter(|t| !t.is_empty()),
        max_connections: args.max_connections.max(1),
        max_workers: args.max_workers.max(1),
        linger_ms: args.linger_ms,
        accumulator_memory,
        preprocess_on_workers: args.flags.preprocess.as_deref() != Some("coordinator"),
        ..ServeConfig::default()
    };
    log_job("serving", &args.scene, &settings);
    let opts = ServeOptions {
        listen: args.listen.clone(),
        cfg,
        tls: args.tls_cert.clone().zip(args.tls_key.clone()),
        on_listening: None,
    };
    match serve(&args.scene, Arc::new(scene), settings, &args.out, opts) {
        Ok(Outcome::Done) => {
            eprintln!("every frame is final -> {}", args.out.display());
            Ok(())
        }
        Ok(Outcome::Cancelled) => Err(Failure::Internal(anyhow::anyhow!("the job was cancelled"))),
        Ok(Outcome::Failed(m)) => Err(Failure::Internal(anyhow::anyhow!(m))),
        Err(e) => Err(e.into()),
    }
}

/// `worker join …` when this binary runs under the name `worker` (the same
/// code as the `worker` program of crates/worker).
fn worker_main() -> ExitCode {
    #[derive(clap::Parser)]
    #[command(name = "worker", version, about = "sweep render worker")]
    struct WorkerCli {
        #[command(subcommand)]
        command: WorkerCommand,
    }
    #[derive(clap::Subcommand)]
    enum WorkerCommand {
        /// Register with a coordinator, render its tasks until the job is done.
        Join(sweep_worker::JoinArgs),
    }
    let WorkerCommand::Join(args) = WorkerCli::parse().command;
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    match sweep_worker::join_main(args) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}
