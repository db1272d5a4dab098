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
    prepared: OnceLock<Preprocess>,
}

impl Pmcer {
    /// A PMC-ER integrator of `kind` (`Pmcer` or `PmcerTime`) with no preprocess yet.
    pub fn new(kind: IntegratorKind) -> Self {
        Pmcer { kind, prepared: OnceLock::new() }
    }

    /// A PMC-ER integrator with a given preprocess (e.g. a hand-made α
    /// table in a test).
    pub fn with_preprocess(kind: IntegratorKind, p: Preprocess) -> Self {
        Pmcer { kind, prepared: OnceLock::from(p) }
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
        let p = preprocess::assemble(world, &mut decoded)?;
        let wire = p.to_wire();
        // A second preparation keeps the first: both are the same pure function.
        let _ = self.prepared.set(p);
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
        Some(("pmcer", report::section(world, self.preprocess(world), totals)))
    }
    fn sweep_window(&self, settings: &RenderSettings) -> Option<u32> {
        // pmcer-time deposits over the whole sweep; pmcer frame by frame.
        (self.kind == IntegratorKind::PmcerTime).then_some(settings.pmcer.window)
    }
    fn prior(&self, world: &World, frame: u32) -> Option<sweep_film::FrameBuffer> {
        // Only a preprocess computed here has its image (the wire has none).
        self.prepared.get()?.prior(frame, world.settings.width, world.settings.height)
    }
    fn prior_worth(&self, _world: &World) -> f64 {
        self.prepared.get().map_or(0.0, |p| p.worth)
    }
    fn prepared_summary(&self) -> Option<PreparedSummary> {
        self.prepared.get().map(|p| PreparedSummary {
            seconds: p.seconds,
            detail: format!("16-spp preprocess: E~ = {:.6}, {} samples", p.e_tilde, p.samples),
        })
    }
}
