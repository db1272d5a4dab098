//! PMC-ER behind the integrator interface. Its prepared state is the
//! preprocess (Ẽ, e_d, R_C2G^k, γ_k, the frozen α table): computed once per
//! job — by the coordinator, which serves its wire form to the workers by
//! digest — and shared by every task, so every worker renders with the same
//! bytes (a pure function of scene, settings and seed).

use std::sync::OnceLock;

use sweep_core::{Counters, Integrator, IntegratorKind, PrepareError, PreparedSummary, RenderSettings, TaskKey, TaskResult, World};

use super::preprocess_frame::{self, FramePart};
use super::{Preprocess, preprocess, report};

/// PMC-ER-E, frame by frame or over the image sweep (`settings.integrator`
/// says which), with its preprocess once computed or installed.
pub struct Pmcer {
    kind: IntegratorKind,
    /// The preprocess tasks render with (computed here or installed).
    prepared: OnceLock<Preprocess>,
    /// A preprocess assembled from parts here, for the merger and the
    /// report only (no per-pixel arrays: the assembling process serves the
    /// wire form and does not render; a task here would compute `prepared`).
    assembled: OnceLock<Preprocess>,
}

impl Pmcer {
    /// A PMC-ER integrator of `kind` (`Pmcer` or `PmcerTime`) with no preprocess yet.
    pub fn new(kind: IntegratorKind) -> Self {
        Pmcer { kind, prepared: OnceLock::new(), assembled: OnceLock::new() }
    }

    /// A PMC-ER integrator with a given preprocess (e.g. a hand-made α
    /// table in a test).
    pub fn with_preprocess(kind: IntegratorKind, p: Preprocess) -> Self {
        Pmcer { kind, prepared: OnceLock::from(p), assembled: OnceLock::new() }
    }

    /// The preprocess as far as the merger and the report need it: the one
    /// tasks render with, or the one assembled here from parts.
    fn known(&self) -> Option<&Preprocess> {
        self.prepared.get().or_else(|| self.assembled.get())
    }

    /// The preprocess, computed on first use.
    pub fn preprocess(&self, world: &World) -> &Preprocess {
        self.prepared.get_or_init(|| preprocess::run(world))
    }
}

impl Integrator for Pmcer {
    fn name(&self) -> &'static str {
        self.kind.name()
    }
    fn work_per_pixel(&self, settings: &RenderSettings) -> String {
        format!("{} stratified seed positions (N_uniform)", settings.pmcer.n_uniform)
    }
    fn needs_preparation(&self) -> bool {
        true
    }
    fn prepare(&self, world: &World) -> Vec<u8> {
        self.preprocess(world).to_wire()
    }
    fn preparation_parts(&self, settings: &RenderSettings) -> Option<Vec<u32>> {
        Some(settings.frames().collect())
    }
    fn prepare_part(&self, world: &World, part: u32) -> Result<Vec<u8>, PrepareError> {
        if !world.settings.frames().contains(&part) {
            return Err(PrepareError::Mismatch(format!("frame {part} is outside the job's frames {:?}", world.settings.frames())));
        }
        Ok(preprocess_frame::run_frame(world, part).to_wire())
    }
    fn check_part(&self, world: &World, part: u32, wire: &[u8]) -> Result<(), PrepareError> {
        FramePart::from_wire(wire, world, part).map(|_| ())
    }
    fn prepare_from_parts(&self, world: &World, parts: &mut dyn Iterator<Item = Result<Vec<u8>, PrepareError>>) -> Result<Vec<u8>, PrepareError> {
        let frames: Vec<u32> = world.settings.frames().collect();
        let mut decoded = parts.zip(frames).map(|(b, k)| b.and_then(|b| FramePart::from_wire(&b, world, k)));
        let p = preprocess::assemble(world, &mut decoded, false)?;
        let wire = p.to_wire();
        // A second assembly keeps the first: both are the same pure function.
        let _ = self.assembled.set(p.without_pixels());
        Ok(wire)
    }
    fn install_prepared(&self, world: &World, wire: &[u8]) -> Result<(), PrepareError> {
        let p = Preprocess::from_wire(wire, &world.settings)?;
        // A second install keeps the first: both are the same pure function.
        let _ = self.prepared.set(p);
        Ok(())
    }
    fn run_task(&self, world: &World, key: TaskKey) -> TaskResult {
        super::run_task(world, self.preprocess(world), key)
    }
    fn report(&self, world: &World, totals: &Counters) -> Option<(&'static str, serde_json::Value)> {
        Some(("pmcer", report::section(world, self.known().unwrap_or_else(|| self.preprocess(world)), totals)))
    }
    fn sweep_window(&self, settings: &RenderSettings) -> Option<u32> {
        // pmcer-time deposits over the whole sweep; pmcer frame by frame.
        (self.kind == IntegratorKind::PmcerTime).then_some(settings.pmcer.window)
    }
    fn prior(&self, world: &World, frame: u32) -> Option<sweep_film::FrameBuffer> {
        // Only a preprocess computed here has its image (the wire has none).
        self.known()?.prior(frame, world.settings.width, world.settings.height)
    }
    fn prior_worth(&self, _world: &World) -> f64 {
        self.known().map_or(0.0, |p| p.worth)
    }
    fn prepared_summary(&self) -> Option<PreparedSummary> {
        self.known().map(|p| PreparedSummary {
            seconds: p.seconds,
            detail: format!("preprocess: E~ = {:.6}, {} samples", p.e_tilde, p.samples),
        })
    }
}
