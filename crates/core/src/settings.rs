//! Everything a render depends on besides the scene. Serialised verbatim
//! into `render.json`, and (later) into task specs on the wire.

use serde::{Deserialize, Serialize};

/// Which integrator renders the job.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntegratorKind {
    /// Frame-by-frame path tracing.
    Pt,
    /// PMC-ER-E frame by frame.
    Pmcer,
    /// PMC-ER-E with time perturbation over the image sweep.
    PmcerTime,
}

impl IntegratorKind {
    /// The name the command line and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            IntegratorKind::Pt => "pt",
            IntegratorKind::Pmcer => "pmcer",
            IntegratorKind::PmcerTime => "pmcer-time",
        }
    }
}

/// How the path tracer draws a pixel's samples (sweep_sampling::padded_sobol).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SamplerKind {
    /// Latin-hypercube strata over the pixel area and the shutter, every
    /// other number independent (every version before `sobol` existed).
    Lhs,
    /// Owen-scrambled (0,2)-sequences padded by random permutations for the
    /// camera and the first three bounces, then independent numbers (pbrt-v4's
    /// `PaddedSobolSampler`); the default.
    Sobol,
}

impl SamplerKind {
    /// The name the command line and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Lhs => "lhs",
            SamplerKind::Sobol => "sobol",
        }
    }
    /// The kind named `s` (`lhs` or `sobol`).
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "lhs" => Some(SamplerKind::Lhs),
            "sobol" => Some(SamplerKind::Sobol),
            _ => None,
        }
    }
}

/// Everything a render depends on besides the scene and the seed-independent defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderSettings {
    /// The integrator.
    pub integrator: IntegratorKind,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Frames per second.
    pub fps: f32,
    /// Shutter length in seconds (0 = the instant T_k).
    pub shutter: f32,
    /// Time of frame 0 (T_0).
    pub start: f32,
    /// Half-open frame range [first, end).
    pub first_frame: u32,
    /// One past the last frame rendered.
    pub end_frame: u32,
    /// Path-tracing samples per pixel per iteration.
    pub spp: u32,
    /// Iterations (host passes); with a time budget, the most allowed.
    pub iterations: u32,
    /// Stop after the first iteration that ends past this many seconds.
    pub time_budget: Option<f64>,
    /// The seed every random stream derives from.
    pub seed: u64,
    /// Longest path, in bounces.
    pub max_depth: u32,
    /// Bounces before Russian roulette may end a path: roulette is rolled
    /// after sampling bounce number `rr_depth` and every later one (Mitsuba
    /// 3's `rr_depth` exactly; its default, 5).
    pub rr_depth: u32,
    /// PMC-ER-E parameters (the paper's Table 1 values by default).
    #[serde(default)]
    pub pmcer: PmcerSettings,
    /// How `KHR_lights_punctual` candela and lux become W/sr and W/m²
    /// (conventions.md, "Materials and lights"): ÷683 as Blender does by
    /// default, or literally. Applied to the scene by [`crate::World::new`].
    #[serde(default)]
    pub light_units: sweep_scene::LightUnits,
    /// How glass without `KHR_materials_volume` is read (sweep_scene::glass):
    /// solid on closed meshes (auto, the default) or thin everywhere (the
    /// glTF specification). Applied to the scene by [`crate::World::new`].
    /// Not serialised when auto, so settings written before it existed
    /// (journals, job files) read and re-serialise unchanged.
    #[serde(default, skip_serializing_if = "is_auto_glass")]
    pub glass: sweep_scene::GlassMode,
    /// How a glTF dielectric's diffuse base is weighted under its specular
    /// layer (sweep_scene::layering, docs/method.md "Plastic"): as Cycles
    /// does (the default) or reciprocally. Applied to the scene by
    /// [`crate::World::new`]. Settings written before it existed rendered
    /// reciprocally, so they read as `Reciprocal` (a resumed job keeps its
    /// bytes) and re-serialise unchanged: the field is written only when it
    /// is not `Reciprocal`.
    #[serde(default = "reciprocal", skip_serializing_if = "is_reciprocal")]
    pub layering: sweep_scene::Layering,
    /// Multiple-scattering energy compensation of glTF metals' and
    /// dielectric layers' GGX lobes (sweep_shading::ggx_energy; not rough
    /// glass), as Cycles' *Multiscatter GGX*; off by
    /// default (the glTF specification's single-scattering BRDF). Applied
    /// to the scene by [`crate::World::new`]; written only when on.
    #[serde(default, skip_serializing_if = "is_false")]
    pub multiscatter: bool,
    /// Frame-coherent seeds, B (docs/method.md, "Frame-coherent seeds"): the
    /// j-th sample (pt) or seed position (PMC-ER) of the frames f with the
    /// same ⌊(f + j)/B⌋ is drawn from the same random numbers
    /// ([`RenderSettings::stream_frame`]), so consecutive frames share B − 1
    /// of every B samples' numbers and their errors are shared rather than
    /// redrawn. Each frame alone is
    /// unchanged in distribution (unbiased, the same variance); 1 = every
    /// frame its own numbers. Not serialised when 1, so settings written
    /// before it existed read and re-serialise unchanged.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub coherent_frames: u32,
    /// How `pt` draws a pixel's samples ([`SamplerKind`]). Settings written
    /// before it existed rendered with Latin-hypercube strata, so they read
    /// as `Lhs` (a resumed job keeps its bytes) and re-serialise unchanged:
    /// the field is written only when it is not `Lhs`.
    #[serde(default = "lhs", skip_serializing_if = "is_lhs")]
    pub sampler: SamplerKind,
}

fn lhs() -> SamplerKind {
    SamplerKind::Lhs
}

fn is_lhs(k: &SamplerKind) -> bool {
    *k == SamplerKind::Lhs
}

fn one() -> u32 {
    1
}

fn is_one(b: &u32) -> bool {
    *b == 1
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn reciprocal() -> sweep_scene::Layering {
    sweep_scene::Layering::Reciprocal
}

fn is_reciprocal(l: &sweep_scene::Layering) -> bool {
    *l == sweep_scene::Layering::Reciprocal
}

fn is_auto_glass(g: &sweep_scene::GlassMode) -> bool {
    *g == sweep_scene::GlassMode::Auto
}

/// Parameters of PMC-ER-E (seed Fig. 2, Table 1; algorithm.md §4, §8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PmcerSettings {
    /// Population size per task.
    pub population: u32,
    /// Perturbations per chain (N_equal = N_MCMC). 10 by default, not the
    /// paper's 20: at equal time shorter chains give lower flicker on every
    /// scene measured and lower or equal error (docs/benchmarks.md §12);
    /// any value is unbiased (each step deposits Ẽ/N_equal).
    pub n_equal: u32,
    /// Fraction of the population eliminated per inner iteration.
    pub elimination: f32,
    /// Stratified pixel positions per pixel per task (N_uniform).
    pub n_uniform: u32,
    /// Variance-driven positions over the whole animation (N_variance),
    /// shared among frames by their total variance.
    pub n_variance: u64,
    /// Image-plane radii of the lens and caustic perturbations, pixels.
    pub radii_px: Vec<f32>,
    /// Samples per pixel of the path-traced preprocess. 4 by default, not
    /// the paper's 16: everything the preprocess estimates by default is a
    /// sum over a frame's pixels or over the whole job (Ẽ, R_C2G, the α
    /// pilot's cells of 32 × 32 pixels, the worth c, the indirect share
    /// `direct = auto` reads), which 4 samples per pixel already pin down,
    /// while the 12 more cost a quarter of a one-minute render at 128² × 30
    /// frames and over a third at 256² × 12 (docs/benchmarks.md §16). γ_k, a per-pixel variance,
    /// is the one estimate that wants more, and only N_variance > 0 uses
    /// it. Any value is unbiased (the constants are fixed before a task).
    pub preprocess_spp: u32,
    /// Use the lens perturbation.
    pub lens: bool,
    /// Use the caustic perturbation (only where the scene has specular surfaces).
    pub caustic: bool,
    /// Radii of the time perturbation, seconds (pmcer-time).
    pub time_radii_s: Vec<f32>,
    /// Frames kept in memory either side of a task's centre frame; deposits
    /// beyond become off-center records.
    pub window: u32,
    /// Caustic regeneration pool S_caustics (algorithm.md §8.3, generator
    /// (a) "PT with rejection"): extra positions per pixel per task,
    /// s_kj = round(S_caustics · n_kj), of which only caustic-class seed
    /// paths are kept. 0 (the paper's CB1) turns the pool off; Table 1 uses
    /// 1 and 1.25 for the other scenes.
    #[serde(default)]
    pub s_caustics: f32,
    /// Mixture weights α of the perturbations (algorithm.md §5–§6).
    #[serde(default)]
    pub alpha: AlphaMode,
    /// What becomes of direct-lighting seeds, [Eye, Light] and
    /// [Eye, Diffuse, Light] (algorithm.md §15.2). `auto` (the default)
    /// is decided from the scene and its preprocess (`World::new`,
    /// `Preprocess::direct_mode`); a job folder written
    /// before the field existed reads `separate`.
    #[serde(default = "separate")]
    pub direct: DirectMode,
    /// Most chains a seed may run, C (algorithm.md §15.3; 0 = no cap): a
    /// seed with E > C·Ẽ runs C chains, each depositing E/(C·N_equal) per
    /// step, so its expected total stays E and its cost is at most
    /// C·N_equal steps.
    #[serde(default = "default_max_chains")]
    pub max_chains: u32,
    /// The energy a chain carries, Ẽ, as a multiple κ of the preprocess's
    /// mean sample energy (the paper's Ẽ is κ = 1: about one chain per
    /// sample of average energy). A seed of energy E runs E/Ẽ chains in
    /// expectation and each step deposits Ẽ/N_equal, so any κ > 0 is
    /// unbiased (Ẽ is a constant fixed before a task); a larger κ runs
    /// fewer chains, each depositing more, and buys more iterations in the
    /// same time. 2 by default: at equal time on cornell-caustics it gave
    /// lower relMSE and TFE than 1 at 128² and 256² over two seeds
    /// (docs/benchmarks.md §17). A job folder written before the field
    /// existed reads 1, the Ẽ it rendered with.
    #[serde(default = "unit_energy")]
    pub chain_energy: f32,
    /// Whether the lens and caustic radii are `radii_px` (absolute pixels)
    /// or `radii_diagonal` × the image diagonal (algorithm.md §15.4).
    #[serde(default)]
    pub radii_unit: RadiiUnit,
    /// Lens and caustic radii as fractions of the image diagonal: the
    /// paper's 5/10/50 px at 640×480 (diagonal 800 px).
    #[serde(default = "default_radii_diagonal")]
    pub radii_diagonal: Vec<f32>,
    /// The state space the chains move in: path space (lens, caustic and
    /// time perturbations) or primary sample space (algorithm.md §15.1).
    #[serde(default)]
    pub kernels: KernelSpace,
    /// Direct-only positions per pixel per task, d_kj (with `direct =
    /// separate`; algorithm.md §15.2): traced to the first bounce, their
    /// direct-class paths pooled with the direct seeds, so direct lighting
    /// gets path-tracer-like sample counts at a fraction of a position's cost.
    #[serde(default)]
    pub direct_samples: u32,
    /// Light paths per pixel position for the caustic class, λ
    /// (pmcer/light_caustics.rs; algorithm.md §8.3 (b)): each task traces
    /// round(λ · N_uniform · W · H) paths from the area lights, whose
    /// E D S+ L connections to the eye become the seeds of that class in
    /// place of the path tracer's. 0 = off (the class is path traced);
    /// a job folder written before the field existed reads 0.
    #[serde(default)]
    pub light_caustics: f32,
    /// Whether the preprocess's path-traced samples count in the image
    /// (docs/method.md "The preprocess in the image"): the frame shown is
    /// (Σ of the iterations + c·P)/(n + c), P the preprocess's own
    /// estimate of the frame and c its worth in iterations. Absent in a
    /// job folder written before it existed, hence `false` there.
    #[serde(default)]
    pub preprocess_in_image: bool,
}

/// Where PMC-ER's Markov chains move (algorithm.md §15.1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KernelSpace {
    /// Veach's lens and caustic perturbations and the paper's time
    /// perturbation, on the path's vertices (perturb/).
    #[default]
    Path,
    /// Perturbations of the seed path tracer's random numbers, the image
    /// point and the frame (pss/): every path class can move.
    Pss,
}

impl KernelSpace {
    /// The name the command line and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            KernelSpace::Path => "path",
            KernelSpace::Pss => "pss",
        }
    }
}

fn default_radii_diagonal() -> Vec<f32> {
    PmcerSettings::default().radii_diagonal
}

/// The unit of the image-plane perturbation radii.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RadiiUnit {
    /// `radii_px`, whatever the resolution (the paper's reading).
    #[default]
    Pixels,
    /// `radii_diagonal` × √(w² + h²): a scene's chains behave the same at
    /// every `--resolution`.
    Diagonal,
}

impl RadiiUnit {
    /// The name the command line and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            RadiiUnit::Pixels => "pixels",
            RadiiUnit::Diagonal => "diagonal",
        }
    }
}

impl PmcerSettings {
    /// The lens and caustic radii in pixels for a `width`×`height` image.
    pub fn radii_in_pixels(&self, width: u32, height: u32) -> Vec<f32> {
        match self.radii_unit {
            RadiiUnit::Pixels => self.radii_px.clone(),
            RadiiUnit::Diagonal => {
                let d = ((width as f64).powi(2) + (height as f64).powi(2)).sqrt();
                self.radii_diagonal.iter().map(|&f| (f as f64 * d) as f32).collect()
            }
        }
    }
}

fn default_max_chains() -> u32 {
    PmcerSettings::default().max_chains
}

fn unit_energy() -> f32 {
    1.0
}

/// Direct-lighting seeds — paths [Eye, Light] and [Eye, Diffuse, Light],
/// no specular vertex — run chains like every other seed, or deposit their
/// own path-traced estimate R·E·c at their pixel and frame (algorithm.md
/// §15.2: the estimator split by path class; every perturbation keeps a
/// path's vertex configuration, so the class is closed under the chains
/// and both parts stay unbiased).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DirectMode {
    /// Direct seeds run chains like every other seed (the paper's reading).
    Chains,
    /// Direct seeds deposit their own estimate at their pixel, no chains
    /// (it halves a seed position's rays at equal or better error,
    /// docs/benchmarks.md §6, §8): what `auto` chooses on a scene with
    /// something specular, and what a job folder from before `auto` reads.
    #[default]
    Separate,
    /// Every path with no specular vertex ([E,L], E D+ L, and the same
    /// ending on a delta light) deposits its own estimate, no chains; chains
    /// run only on paths with a specular vertex (caustics, what is seen in a
    /// mirror or through glass). The same split as `Separate` by a larger
    /// class, closed under every kernel for the same reason (algorithm.md
    /// §15.2): a scene with nothing specular runs no chain at all. What
    /// `auto` chooses unless most light is indirect: at equal time it has
    /// 0.59–0.65× pt's relMSE and 0.70–0.78× its flicker on
    /// cornell-caustics and cb1, against `separate`'s 0.83–0.93× and
    /// 0.95–1.05× (docs/benchmarks.md §12).
    NonSpecular,
    /// Every path outside the caustic class E D S+ (D|L)… deposits its own
    /// estimate; chains run only on caustics, the one class the path
    /// tracer finds by chance (light reaching a diffuse point through a
    /// specular chain) and the caustic perturbation was made for. What the
    /// eye sees in a mirror or through glass (E S+ D…), which no kernel
    /// but the lens moves and which freezes most chains (issue 10), is
    /// the path tracer's. The same split by a vertex-kind class, closed
    /// under every kernel (algorithm.md §15.2).
    Caustics,
    /// Decided from the scene (the default): `non-specular` when no
    /// material has a delta lobe (`World::new`; nothing specular, so no
    /// chain runs and PMC-ER is its seed path tracer, which on such scenes
    /// path tracing already does well, docs/benchmarks.md §11); with
    /// something specular, by the preprocess (`Preprocess::direct_mode`):
    /// `separate` when at least 45% of the light travels on indirect
    /// diffuse paths (a room lit by bounced light), `non-specular`
    /// otherwise (docs/benchmarks.md §12). Sessions 6–7 read it as
    /// `separate` on every scene with something specular.
    Auto,
}

fn separate() -> DirectMode {
    DirectMode::Separate
}

impl DirectMode {
    /// The name the command line and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            DirectMode::Chains => "chains",
            DirectMode::Separate => "separate",
            DirectMode::NonSpecular => "non-specular",
            DirectMode::Caustics => "caustics",
            DirectMode::Auto => "auto",
        }
    }
    /// The mode a command-line name means, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        [DirectMode::Chains, DirectMode::Separate, DirectMode::NonSpecular, DirectMode::Caustics, DirectMode::Auto].into_iter().find(|m| m.name() == name)
    }
}

/// How a chain picks among the perturbations that apply to its state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlphaMode {
    /// α per (frame, 32-px tile, kernel), learned in the preprocess from
    /// pilot proposals and frozen for the render, with the state-dependent
    /// MH correction α_h(Y')/α_h(Y) (algorithm.md §6 "strict", §3.4 (ii)).
    #[default]
    Adaptive,
    /// Uniform over the applicable perturbations (state-independent).
    Uniform,
}

impl AlphaMode {
    /// The name the command line and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            AlphaMode::Adaptive => "adaptive",
            AlphaMode::Uniform => "uniform",
        }
    }
}

impl Default for PmcerSettings {
    fn default() -> Self {
        PmcerSettings {
            population: 5000,
            n_equal: 10,
            elimination: 0.4,
            n_uniform: 4,
            n_variance: 0,
            radii_px: vec![5.0, 10.0, 50.0],
            preprocess_spp: 4,
            preprocess_in_image: true,
            lens: true,
            caustic: true,
            time_radii_s: vec![0.066, 0.165],
            window: 20,
            s_caustics: 0.0,
            alpha: AlphaMode::Adaptive,
            direct: DirectMode::Auto,
            max_chains: 0,
            chain_energy: 2.0,
            radii_unit: RadiiUnit::Pixels,
            radii_diagonal: vec![0.00625, 0.0125, 0.0625],
            kernels: KernelSpace::Path,
            direct_samples: 0,
            light_caustics: 0.0,
        }
    }
}

impl RenderSettings {
    /// The render's frame timing: the one owner of frame ↔ time and of the shutter.
    #[inline]
    pub fn timeline(&self) -> crate::Timeline {
        crate::Timeline { fps: self.fps, shutter: self.shutter, start: self.start, first: self.first_frame, end: self.end_frame }
    }
    /// `T_k` (shorthand for [`crate::Timeline::frame_time`]).
    #[inline]
    pub fn frame_time(&self, frame: u32) -> f32 {
        self.timeline().frame_time(frame)
    }
    /// [shutter open, shutter close] of a frame (shorthand for [`crate::Timeline::shutter_window`]).
    #[inline]
    pub fn frame_window(&self, frame: u32) -> (f32, f32) {
        self.timeline().shutter_window(frame)
    }
    /// The time window covered by all frames rendered (shorthand for [`crate::Timeline::window`]).
    #[inline]
    pub fn render_window(&self) -> (f32, f32) {
        self.timeline().window()
    }
    /// The rendered frames.
    #[inline]
    pub fn frames(&self) -> std::ops::Range<u32> {
        self.first_frame..self.end_frame
    }
    /// The frame number that keys the random stream of sample `index` of
    /// `frame` (its place in the frame's sequence of samples or seed
    /// positions; the stream's key carries the index too): the frame itself,
    /// or with `coherent_frames = B > 1` the block ⌊(frame + index)/B⌋ shared
    /// by B consecutive frames. The blocks shift by one frame from one index
    /// to the next, so a pair of neighbours is split for one index in every
    /// B — inside one iteration already when it has B samples per pixel.
    #[inline]
    pub fn stream_frame(&self, frame: u32, index: u64) -> u64 {
        if self.coherent_frames <= 1 {
            frame as u64
        } else {
            (frame as u64 + index) / self.coherent_frames as u64
        }
    }
    /// The frame number that keys a task's per-pixel or per-task streams
    /// that are not one sample's (strata permutations, the order of a
    /// population): the frame, or with frame-coherent seeds one value for
    /// every frame, so that frames sharing a sample's numbers also give it
    /// the same stratum and the same place in the population.
    #[inline]
    pub fn task_stream_frame(&self, frame: u32) -> u64 {
        if self.coherent_frames <= 1 { frame as u64 } else { u64::MAX }
    }
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            integrator: IntegratorKind::Pt,
            width: 256,
            height: 256,
            fps: 30.0,
            shutter: 0.0,
            start: 0.0,
            first_frame: 0,
            end_frame: 1,
            spp: 16,
            iterations: 1,
            time_budget: None,
            seed: 0,
            max_depth: 64,
            rr_depth: 5,
            pmcer: PmcerSettings::default(),
            light_units: sweep_scene::LightUnits::Blender,
            glass: sweep_scene::GlassMode::Auto,
            layering: sweep_scene::Layering::Cycles,
            multiscatter: false,
            coherent_frames: 1,
            sampler: SamplerKind::Sobol,
        }
    }
}
