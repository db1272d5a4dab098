//! Command-line flags shared by `render` and `serve` (conventions.md, "Commands").

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// Frame-coherent seeds on the command line unless `--coherent-frames` says
/// otherwise: an animation renderer should not flicker by default, and each
/// frame's estimator is the same as with independent frames (docs/method.md,
/// "Frame-coherent seeds"; docs/benchmarks.md §10: pt's flicker TFE halves at
/// B = 4, relMSE unchanged). `RenderSettings::default()` keeps B = 1, the
/// paper's estimator, which the library's tests and recorded digests use.
pub const DEFAULT_COHERENT_FRAMES: u32 = 4;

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
    /// Serve a render to workers over gRPC (`worker join --host URL`); exits 0 once every frame is final.
    Serve(ServeArgs),
    /// Progress of a serving coordinator: a live dashboard, or one JSON snapshot with --once.
    Status(StatusArgs),
    /// `worker join`, built into this binary (the same code as the `worker` program).
    #[command(hide = true)]
    JoinWorker(sweep_worker::JoinArgs),
}

#[derive(Args, Debug, Clone)]
pub struct ServeArgs {
    /// The scene: a .gltf (with its .bin) or .glb file.
    pub scene: PathBuf,
    /// Output folder (created if missing). A folder holding a stopped render of the same
    /// scene and settings is resumed; one of another render is refused.
    #[arg(long)]
    pub out: PathBuf,
    /// Address to listen on (port 0 picks a free one; the bound address is written to OUT/.sweep/addr).
    #[arg(long, default_value = "127.0.0.1:7878")]
    pub listen: String,
    #[command(flatten)]
    pub flags: RenderFlags,
    /// Worker token: required from workers, and enough to read the status (prefer the
    /// environment variable). On a non-loopback address it must be at least 16 characters
    /// and not a known placeholder such as "change-me".
    #[arg(long, env = "SWEEP_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Operator token: required to hold, release or cancel the job (`status --action`).
    /// Without one, those actions are refused whenever a worker token is set, so a
    /// worker's credential can never stop a job (docs/distributed.md, "Security").
    #[arg(long, env = "SWEEP_OPERATOR_TOKEN", hide_env_values = true)]
    pub operator_token: Option<String>,
    /// Open connections at most; further ones wait in the listen backlog.
    #[arg(long, default_value_t = crate::limits::MAX_CONNECTIONS)]
    pub max_connections: usize,
    /// Worker records kept for the status at most; past it, departed workers
    /// are pruned and then a new registration is told to retry later.
    #[arg(long, default_value_t = crate::limits::MAX_WORKERS)]
    pub max_workers: usize,
    /// Heartbeat period asked of workers, in milliseconds.
    #[arg(long, default_value_t = 1000)]
    pub heartbeat_ms: u64,
    /// Lease lifetime without a heartbeat, in milliseconds (at least 3 heartbeats).
    #[arg(long, default_value_t = 5000)]
    pub lease_ms: u64,
    /// First retry backoff of a lost or failed task, in milliseconds (doubles per retry).
    #[arg(long, default_value_t = 500)]
    pub backoff_ms: u64,
    /// PEM certificate for TLS (with --tls-key).
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// PEM private key for TLS (with --tls-cert).
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// How long to wait after the last frame for workers to hear that the job is done (ms).
    #[arg(long, default_value_t = 3000)]
    pub linger_ms: u64,
}

#[derive(Args, Debug, Clone)]
pub struct StatusArgs {
    /// The coordinator, e.g. http://127.0.0.1:7878.
    #[arg(long)]
    pub host: String,
    /// Print one JSON snapshot and exit (for scripts).
    #[arg(long)]
    pub once: bool,
    #[arg(long, env = "SWEEP_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Operator token (needed for --action; also reads the status).
    #[arg(long, env = "SWEEP_OPERATOR_TOKEN", hide_env_values = true)]
    pub operator_token: Option<String>,
    /// PEM CA certificate for an https:// coordinator.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// Hold the job (with a reason), release it, or cancel it, then print the state.
    #[arg(long, value_parser = ["hold", "release", "cancel"])]
    pub action: Option<String>,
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
    #[arg(long, allow_negative_numbers = true)]
    pub time_budget: Option<f64>,
    /// Image size WxH.
    #[arg(long)]
    pub resolution: Option<String>,
    /// Frames per second (a negative value parses, and is refused as invalid).
    #[arg(long, allow_negative_numbers = true)]
    pub fps: Option<f32>,
    /// Shutter length in seconds (0: the instant T_k, no motion blur).
    #[arg(long, allow_negative_numbers = true)]
    pub shutter: Option<f32>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Longest path, in bounces.
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Bounces before Russian roulette may end a path (Mitsuba's rr_depth:
    /// 1 = from the first bounce on; default 5).
    #[arg(long)]
    pub rr_depth: Option<u32>,
    /// Frame-coherent seeds: B consecutive frames share each sample's
    /// random numbers (blocks shifted by one frame from sample to sample), so
    /// their noise is shared, not redrawn; every frame stays unbiased with the
    /// same variance (docs/method.md). 1 = independent frames; default 4.
    #[arg(long)]
    pub coherent_frames: Option<u32>,
    /// PMC-ER caustic regeneration pool S_caustics (>= 0; 0 = off): extra
    /// path-traced positions per pixel, round(S·n) of them, keeping only
    /// their caustic paths (algorithm.md §8.3).
    #[arg(long, allow_negative_numbers = true)]
    pub s_caustics: Option<f32>,
    /// PMC-ER light-traced caustics λ (>= 0; 0 = off): light paths per
    /// pixel position per task, whose E D S+ L connections to the eye
    /// (through mirrors and smooth glass) replace the path tracer's seeds
    /// of that class (algorithm.md §8.3 (b); docs/method.md)
    #[arg(long, allow_negative_numbers = true)]
    pub light_caustics: Option<f32>,
    /// PMC-ER mixture weights: adaptive (a frozen per-tile table learned in
    /// the preprocess, with the MH correction; default) or uniform.
    #[arg(long)]
    pub alpha: Option<String>,
    /// Memory the job may need at most, e.g. 16G or 512M (default: this machine's
    /// memory). The estimate is checked before anything is written (docs/distributed.md, "Limits").
    #[arg(long, env = "SWEEP_MAX_MEMORY")]
    pub max_memory: Option<String>,
    /// Memory for the frames' accumulators, e.g. 4G or 512M (default 1G): as many
    /// frames as fit stay in memory, the others wait on disk in OUT/.sweep/accum
    /// and are read back to be merged. Any value gives the same frames, bit for bit
    /// (docs/distributed.md, "Accumulators on disk").
    #[arg(long, env = "SWEEP_ACCUMULATOR_MEMORY")]
    pub accumulator_memory: Option<String>,
    /// Where PMC-ER's path-traced preprocess runs: workers (the default: the
    /// coordinator leases it to the workers one frame at a time and
    /// assembles the parts) or coordinator (on the coordinator's own cores
    /// while the workers wait). Both give the same bytes (docs/distributed.md,
    /// "The preprocess").
    #[arg(long, value_parser = ["workers", "coordinator"])]
    pub preprocess: Option<String>,
    /// PMC-ER seeds deposited without chains (algorithm.md §15.2): chains
    /// (none: every seed redistributes), separate (direct lighting, [E,L]
    /// and [E,D,L], deposits its path-traced estimate at its pixel) or
    /// non-specular (every path with no specular vertex does; chains only
    /// for caustics and what mirrors and glass show), caustics (every
    /// path but the caustic class E D S+ (D|L) does; chains only for
    /// caustics) or auto (the default: non-specular when no material has
    /// a delta lobe; otherwise separate when the preprocess finds at least
    /// 45% of the light on indirect diffuse paths, non-specular below;
    /// docs/benchmarks.md §12).
    #[arg(long)]
    pub direct: Option<String>,
    /// PMC-ER chain cap C per seed (0 = none): a seed with E > C·Ẽ runs C
    /// chains with a raised deposit (algorithm.md §15.3).
    #[arg(long)]
    pub max_chains: Option<u32>,
    /// PMC-ER chain energy Ẽ as a multiple κ of the preprocess's mean
    /// sample energy (default 2; the paper's 1): fewer chains, each
    /// depositing more; unbiased for any κ > 0 (docs/benchmarks.md §17).
    #[arg(long)]
    pub chain_energy: Option<f32>,
    /// PMC-ER steps per Markov chain, N_equal (default 10; the paper's 20
    /// costs more per seed than it gains, docs/benchmarks.md §12).
    #[arg(long)]
    pub n_equal: Option<u32>,
    /// PMC-ER preprocess samples per pixel (2 to 1024; default 4, the
    /// paper's 16 buys nothing the defaults use, docs/benchmarks.md §16;
    /// more only sharpens γ for N_variance).
    #[arg(long)]
    pub preprocess_spp: Option<u32>,
    /// PMC-ER lens/caustic radii: pixels (5, 10, 50 px at any resolution)
    /// or diagonal (0.625%, 1.25%, 6.25% of the image diagonal; algorithm.md §15.4).
    #[arg(long)]
    pub radii: Option<String>,
    /// PMC-ER chain state space: path (lens, caustic and time perturbations of
    /// the path's vertices; default) or pss (perturbations of the seed path
    /// tracer's random numbers, image point and frame; algorithm.md §15.1).
    #[arg(long)]
    pub kernels: Option<String>,
    /// PMC-ER direct-only positions per pixel per task (with --direct separate):
    /// direct lighting pooled from them and the ordinary positions (algorithm.md §15.2).
    #[arg(long)]
    pub direct_samples: Option<u32>,
    /// PMC-ER: count the preprocess's path-traced samples in the image
    /// (true, the default: each frame is (Σ iterations + c·P)/(n + c),
    /// docs/method.md) or use them for the estimates only (false).
    #[arg(long)]
    pub preprocess_in_image: Option<bool>,
    /// Units of KHR_lights_punctual lights: blender (W/sr = cd/683, W/m² = lx/683,
    /// as Blender's exporter and Cycles mean them; the default unless the scene's
    /// `light_units` hint says otherwise) or literal (1 cd renders as 1 W/sr).
    #[arg(long)]
    pub light_units: Option<String>,
    /// Glass without KHR_materials_volume (every Blender glass): auto (solid
    /// on a closed mesh, thin-walled on an open one, as Cycles renders; the
    /// default) or thin (the glTF specification's reading: thin-walled everywhere).
    #[arg(long)]
    pub glass: Option<String>,
    /// How a glTF dielectric's diffuse base is weighted under its specular
    /// layer: cycles (one minus the layer's albedo seen from the eye, as
    /// Cycles' Principled BSDF does; the default) or reciprocal (by the
    /// Fresnel transmission of both directions; darker under grazing light).
    #[arg(long)]
    pub layering: Option<String>,
    /// How `pt` draws each pixel's samples: sobol (Owen-scrambled
    /// (0,2)-sequences for the pixel, the shutter and the first three
    /// bounces, padded by random permutations, as pbrt-v4's padded Sobol
    /// sampler; the default) or lhs (Latin-hypercube strata over the pixel
    /// and the shutter only, every other number independent; earlier
    /// versions' sampler). Both are unbiased.
    #[arg(long)]
    pub sampler: Option<String>,
    /// Compensate glTF metals' and dielectric layers' GGX lobes for multiple
    /// scattering, as Cycles' Multiscatter GGX (Blender's default
    /// distribution) does: a white rough metal then reflects everything.
    /// Off: single-scattering GGX (the glTF specification's BRDF; rough
    /// metals darker). Rough glass is not compensated.
    #[arg(long)]
    pub multiscatter: bool,
}
