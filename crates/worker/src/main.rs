//! `worker`: join a coordinator and render its tasks (conventions.md, "Commands").

use clap::{Parser, Subcommand};
use std::process::ExitCode;
use sweep_worker::JoinArgs;

#[derive(Parser, Debug)]
#[command(name = "worker", version, about = "sweep render worker")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Register with a coordinator, render its tasks until the job is done.
    Join(JoinArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let Command::Join(args) = cli.command;
    match sweep_worker::join_main(args) {
        Ok(r) => {
            tracing::info!(rendered = r.tasks_rendered, committed = r.committed, duplicates = r.duplicates, refused = r.refused, "leaving");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
