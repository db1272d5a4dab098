//! `coordinator`: the user's entry point (conventions.md, "Commands").

use anyhow::Result;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::process::ExitCode;
use std::sync::Arc;
use sweep_coordinator::cli::{Cli, Command, RenderArgs, ServeArgs};
use sweep_coordinator::embedded::{Options, Progress};

/// Exit status for bad input (scene, flags, output folder): conventions.md.
const EXIT_BAD_INPUT: u8 = 2;

fn main() -> ExitCode {
    // Multi-call: installed (or linked) under the name `worker`, this binary is `worker`.
    if std::env::args_os().next().as_deref().and_then(|a| std::path::Path::new(a).file_stem().map(|s| s == "worker")) == Some(true) {
        return worker_main();
    }
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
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

enum Failure {
    BadInput(anyhow::Error),
    Internal(anyhow::Error),
}

fn cmd_render(args: RenderArgs) -> Result<(), Failure> {
    let scene = sweep_scene::load(&args.scene).map_err(|e| Failure::BadInput(e.into()))?;
    let settings = sweep_coordinator::resolve_settings(&scene, &args.flags).map_err(|e| Failure::BadInput(e.into()))?;
    for w in &scene.warnings {
        tracing::warn!("{}: {w}", args.scene.display());
    }
    sweep_coordinator::output::prepare_out_dir(&args.out).map_err(Failure::BadInput)?;
    tracing::info!(
        scene = %args.scene.display(),
        integrator = settings.integrator.name(),
        frames = ?settings.frames(),
        resolution = format!("{}x{}", settings.width, settings.height),
        spp = settings.spp,
        "rendering"
    );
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
    let progress = |p: Progress| match (&bar, p) {
        (Some(b), Progress::Start { tasks_per_iteration, iterations }) => {
            b.set_length(tasks_per_iteration * iterations.min(1_000_000) as u64)
        }
        (Some(b), Progress::TaskDone { key, .. }) => {
            b.inc(1);
            b.set_message(format!("iteration {} frame {}", key.iteration, key.frame));
        }
        (None, Progress::TaskDone { key, seconds }) => {
            tracing::info!(iteration = key.iteration, frame = key.frame, seconds = format!("{seconds:.2}"), "task done")
        }
        (_, Progress::IterationDone { iteration, elapsed }) => {
            tracing::info!(iteration, elapsed = format!("{elapsed:.1}s"), "iteration complete; frames updated")
        }
        _ => {}
    };
    let opts = Options { workers: args.workers, threads: None, progress: &progress };
    let report =
        sweep_coordinator::render(Arc::new(scene), settings, &args.out, &opts).map_err(Failure::Internal)?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    eprintln!(
        "rendered {} frame(s), {} iteration(s), {} samples in {:.1} s ({:.2} M rays/s, {} non-finite dropped) -> {}",
        report.frames.len(),
        report.iterations_completed,
        report.totals.samples,
        report.seconds,
        report.totals.rays as f64 / report.seconds.max(1e-9) / 1e6,
        report.totals.non_finite,
        args.out.display()
    );
    Ok(())
}

fn cmd_serve(args: ServeArgs) -> Result<(), Failure> {
    use sweep_coordinator::cluster::{Outcome, ServeConfig};
    use sweep_coordinator::serve::{ServeError, ServeOptions, serve};
    let scene = sweep_scene::load(&args.scene).map_err(|e| Failure::BadInput(e.into()))?;
    let settings = sweep_coordinator::resolve_settings(&scene, &args.flags).map_err(|e| Failure::BadInput(e.into()))?;
    for w in &scene.warnings {
        tracing::warn!("{}: {w}", args.scene.display());
    }
    let cfg = ServeConfig {
        heartbeat_ms: args.heartbeat_ms.max(1),
        lease_ms: args.lease_ms,
        backoff_base_ms: args.backoff_ms,
        backoff_cap_ms: (args.backoff_ms * 64).max(1000),
        token: args.token.clone().filter(|t| !t.is_empty()),
        linger_ms: args.linger_ms,
        ..ServeConfig::default()
    };
    tracing::info!(
        scene = %args.scene.display(),
        integrator = settings.integrator.name(),
        frames = ?settings.frames(),
        resolution = format!("{}x{}", settings.width, settings.height),
        spp = settings.spp,
        iterations = settings.iterations,
        "serving"
    );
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
        Err(ServeError::BadInput(e)) => Err(Failure::BadInput(e)),
        Err(ServeError::Internal(e)) => Err(Failure::Internal(e)),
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
