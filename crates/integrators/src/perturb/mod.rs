//! Metropolis–Hastings perturbations of a path (Veach 1997 ch. 11;
//! algorithm.md §5–§7). One perturbation per file behind one trait.
//!
//! Each perturbation samples in its own measure (image plane for the lens
//! perturbation, solid angle at the light-side anchor for the caustic one)
//! in which its proposal is symmetric, and returns the acceptance
//! a = min(1, Φ(Y)/Φ(X)) with Φ = f expressed in that measure (Mitsuba's
//! Q convention, algorithm.md §7 "Φ-form"). Detailed balance then holds
//! with respect to f dμ for each component. A proposal also carries the
//! unclamped ratio, because the mixture of `pmcer` picks components with
//! state-dependent weights α_h (pmcer/alpha.rs) and must accept with
//! min(1, ratio · α_h(Y)/α_h(X)) (algorithm.md §5): clamping first and
//! multiplying after would break detailed balance.

pub mod caustic;
pub mod chain;
pub mod lens;
pub mod time;

use sweep_core::path::{Path, Vertex};
use sweep_core::world::FrameViews;
use serde::Serialize;

use sweep_core::task::PathCounters;
use sweep_sampling::Stream;

/// Why a proposal was rejected (counted per cause in `render.json`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, serde::Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Reject {
    /// The path is not of a shape the perturbation handles.
    NotApplicable,
    /// The moved image point (or camera connection) left the film.
    OffFilm,
    /// A re-traced ray hit nothing.
    Miss,
    /// The traced vertex has another type (D where S was, or the reverse).
    ConfigChange,
    /// The specular lobe could not be recreated (e.g. TIR appeared).
    LobeLost,
    /// A re-linked edge is blocked.
    Occluded,
    /// f(Y) = 0 or not finite.
    ZeroContribution,
    /// The reverse move could not produce X (bounds of the reverse density).
    Irreversible,
    /// The new time is outside the rendered frames or in a closed shutter.
    OutOfSweep,
    /// An object is scaled to nothing (or a transform is singular) at the new time.
    Degenerate,
    /// The path ends on a directional light, whose stand-in vertex this
    /// perturbation cannot move exactly: the chain stays at X (the deposit
    /// of a chain that never moves is still unbiased).
    DirectionalLight,
}

/// Whether the path ends on a directional light (`Reject::DirectionalLight`).
pub fn ends_on_directional(sv: &FrameViews<'_>, x: &Path) -> bool {
    x.v.last().is_some_and(|l| {
        l.kind == sweep_core::path::VertexKind::DeltaLight
            && sv.world.scene.lights.get(l.prim as usize).is_some_and(|d| !d.is_delta_position())
    })
}

/// The terms of f's geometric factor on the edge a → b, in the area
/// measure of the vertices that stay: (|n_s(a)·ω|, |n_g(b)·ω|, r²), the
/// factor being their |·||·|/r²; for a delta light b the middle term is 1
/// (its intensity I(ω) is in the colour; a point has no area measure and
/// no cosine). `None` when the vertices coincide.
pub fn edge_terms(a: &Vertex, b: &Vertex) -> Option<(f32, f32, f32)> {
    let d = b.p - a.p;
    let r2 = d.length_squared();
    if !(r2 > 0.0) {
        return None;
    }
    let w = d / r2.sqrt();
    let cos_b = if b.kind == sweep_core::path::VertexKind::DeltaLight { 1.0 } else { b.ng.dot(w).abs() };
    Some((a.ns.dot(w).abs(), cos_b, r2))
}

/// A proposed move: the candidate path and its acceptance.
pub struct Proposal {
    /// Y, the candidate.
    pub path: Path,
    /// min(1, Φ(Y)/Φ(X)).
    pub accept: f32,
    /// Φ(Y)/Φ(X) before clamping (+∞ when Φ(X) = 0: always move).
    pub ratio: f32,
}

impl Proposal {
    /// A proposal of `path` with unclamped ratio `ratio` (accept = min(1, ratio)).
    pub fn new(path: Path, ratio: f32) -> Self {
        Proposal { path, accept: ratio.min(1.0), ratio }
    }
}

/// A path-space Markov-chain kernel: which paths it moves and how.
pub trait Perturbation: Sync + Send {
    /// Its name in `render.json` and the α table.
    fn name(&self) -> String;
    /// Whether it can move `x` at all (a path of a shape it handles).
    fn applies(&self, x: &Path) -> bool;
    /// Propose Y from X; the rays it traces are counted in `c`.
    fn propose(&self, sv: &FrameViews<'_>, x: &Path, rng: &mut Stream, c: &mut PathCounters) -> Result<Proposal, Reject>;
}

/// Log-uniform radius on [r1, r2] (Veach 1997 p. 354; Mitsuba `mut_lens`):
/// many small steps, some large, symmetric in the sampled offset.
pub fn log_uniform(r1: f32, r2: f32, u: f32) -> f32 {
    r2 * (-(r2 / r1).ln() * u).exp()
}

/// Acceptance from the two Φ values, with the guards of algorithm.md §12:
/// zero, negative or non-finite ratios never accept.
pub fn acceptance(phi_x: f32, phi_y: f32) -> Result<f32, Reject> {
    acceptance_ratio(phi_x, phi_y).map(|r| r.min(1.0))
}

/// Φ(Y)/Φ(X) with the same guards, unclamped: +∞ means "always move".
pub fn acceptance_ratio(phi_x: f32, phi_y: f32) -> Result<f32, Reject> {
    if !(phi_y > 0.0) || !phi_y.is_finite() {
        return Err(Reject::ZeroContribution);
    }
    if !(phi_x > 0.0) || !phi_x.is_finite() {
        // The current state has no density under this measure: always move.
        return Ok(f32::INFINITY);
    }
    let a = phi_y / phi_x;
    Ok(if a.is_finite() { a } else { f32::INFINITY })
}
