//! Command-line flags shared by `render` and `serve` (conventions.md, "Commands").

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(name = "coordinator", version, about = "sweep: temporally coherent animation rendering")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a scene on this machine with in-process workers (the embedded default).
    Render(RenderArgs),
}

#[derive(Args, Debug, Clone, Default)]
pub struct RenderArgs {
    /// The scene: a .gltf (with its .bin) or .glb file.
    pub scene: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub flags: RenderFlags,
    /// In-process workers (1 uses every core).
    #[arg(long, default_value_t = 1)]
    pub workers: u32,
}

#[derive(Args, Debug, Clone, Default)]
pub struct RenderFlags {
    /// pt | pmcer | pmcer-time
    #[arg(long)]
    pub integrator: Option<String>,
    /// Half-open range A..B of frame indices, or a single frame K.
    #[arg(long)]
    pub frames: Option<String>,
    /// Path-tracing samples per pixel (per iteration).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Iterations (host passes) per frame.
    #[arg(long)]
    pub iterations: Option<u32>,
    /// Stop after the first iteration that ends past this many seconds.
    #[arg(long)]
    pub time_budget: Option<f64>,
    /// Image size WxH.
    #[arg(long)]
    pub resolution: Option<String>,
    #[arg(long)]
    pub fps: Option<f32>,
    /// Shutter length in seconds (0: the instant T_k, no motion blur).
    #[arg(long)]
    pub shutter: Option<f32>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Longest path, in bounces.
    #[arg(long)]
    pub max_depth: Option<u32>,
}
