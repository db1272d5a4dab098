//! The path tracer as a primary-sample-space target: F_k(u, frame), the
//! contribution of one technique k of `pt::trace` run on the coordinates u
//! (algorithm.md §15.1).
//!
//! A technique is the depth and kind of a path tracer event: the emitter
//! hit by the ray leaving bounce d (`nee: false`) or next-event estimation
//! at bounce d (`nee: true`). Each sample has at most one event of each
//! technique and their contributions sum to the sample's estimate, so
//! Σ_k ∫ F_k(u) du = I: splitting a sample into its techniques' seeds (as
//! PMC-ER's seeds are split, pmcer/seeds.rs) keeps every seed's E = f_k(u).

use sweep_core::DirectMode;
use sweep_core::path::{Vertex, VertexKind};
use sweep_core::task::PathCounters;
use sweep_core::world::FrameViews;
use sweep_math::Rgb;
use sweep_sampling::{PathSampler, Stream};

use super::replay::Replay;
use super::{State, Target};
use crate::pt::{self, Recorder};

/// Depth (bounces before the event) and kind of a path tracer event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Technique {
    /// Bounces before the event.
    pub depth: u32,
    /// Next-event estimation (true) or a BSDF-sampled hit of an emitter.
    pub nee: bool,
}

/// Keeps the contribution of one technique and stops the trace after it.
pub struct TechniqueRecorder {
    want: Technique,
    /// Bounces so far.
    depth: u32,
    /// Whether the first bounce was a delta lobe (for the direct class).
    first_delta: Option<bool>,
    /// Whether any bounce so far took a delta lobe (for `non-specular`).
    any_delta: bool,
    /// Whether the second bounce was a delta lobe (for the caustic class).
    second_delta: Option<bool>,
    found: Option<(Rgb, SeedClass)>,
}

/// The classes of pmcer/direct.rs a technique's path belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SeedClass {
    /// [Eye, Light] or [Eye, Diffuse, area Light] (`direct::is_direct`).
    pub direct: bool,
    /// No specular vertex.
    pub non_specular: bool,
    /// The caustic class E D S+ (D|L)… (`Path::is_caustic`).
    pub caustic: bool,
}

impl SeedClass {
    /// The class of the path `prefix` ++ `tail` (`prefix_specular`: whether
    /// a vertex of `prefix` is specular, which the caller tracks): direct
    /// when it is [Eye, Light] or [Eye, Diffuse, Light] (an area light; a
    /// delta light's kind is not `Light`), non-specular when no vertex is.
    /// The one definition; `pmcer::direct` classifies whole paths by it.
    pub fn of(prefix: &[Vertex], tail: &[Vertex], prefix_specular: bool) -> SeedClass {
        let at = |i: usize| if i < prefix.len() { prefix.get(i) } else { tail.get(i - prefix.len()) };
        let kind = |i: usize| at(i).map(|v| v.kind);
        let direct = match prefix.len() + tail.len() {
            2 => kind(0) == Some(VertexKind::Eye) && kind(1) == Some(VertexKind::Light),
            3 => kind(0) == Some(VertexKind::Eye) && kind(1) == Some(VertexKind::Diffuse) && kind(2) == Some(VertexKind::Light),
            _ => false,
        };
        // E D S+ then a non-specular vertex: vertex 1 diffuse, vertex 2
        // specular, and some later vertex not specular.
        let n = prefix.len() + tail.len();
        let caustic = n >= 4
            && kind(1) == Some(VertexKind::Diffuse)
            && at(2).is_some_and(|v| v.is_specular())
            && (3..n).any(|i| at(i).is_some_and(|v| !v.is_specular()));
        SeedClass { direct, non_specular: !(prefix_specular || tail.iter().any(|v| v.is_specular())), caustic }
    }
    /// Indirect diffuse light: no specular vertex, and not [Eye, Light] or
    /// [Eye, Diffuse, Light] — what `non-specular` deposits directly and
    /// `separate` leaves to chains (the share `direct = auto` decides by).
    pub fn indirect_diffuse(self) -> bool {
        self.non_specular && !self.direct
    }
    /// Whether `mode` deposits such a path without chains (the one rule:
    /// `pmcer::direct::deposits_directly` classifies a recorded path and
    /// asks this).
    pub fn deposited_directly(self, mode: DirectMode) -> bool {
        match mode {
            DirectMode::Chains => false,
            // `auto` never reaches a task (Preprocess::direct_mode resolves
            // it); the preprocess's cost estimate reads it as `separate`,
            // the mode with more chains.
            DirectMode::Separate | DirectMode::Auto => self.direct,
            DirectMode::NonSpecular => self.non_specular,
            DirectMode::Caustics => !self.caustic,
        }
    }
}

impl TechniqueRecorder {
    /// A recorder that keeps only `want`'s contribution.
    pub fn new(want: Technique) -> Self {
        TechniqueRecorder { want, depth: 0, first_delta: None, any_delta: false, second_delta: None, found: None }
    }
    /// The event's contribution and the classes of pmcer/direct.rs its path
    /// belongs to.
    pub fn found(&self) -> Option<(Rgb, SeedClass)> {
        self.found
    }
}

impl TechniqueRecorder {
    /// The classes of the event's path (E, the bounces so far, the light):
    /// caustic when the first bounce is non-delta and the second delta (the
    /// light, or a later bounce, ends the specular run).
    fn class(&self, direct: bool) -> SeedClass {
        let caustic = self.first_delta == Some(false) && self.second_delta == Some(true);
        SeedClass { direct, non_specular: !self.any_delta, caustic }
    }
}

impl Recorder for TechniqueRecorder {
    fn emitter_hit(&mut self, _v: &Vertex, contrib: Rgb) {
        if !self.want.nee && self.depth == self.want.depth {
            let direct = match self.depth {
                0 => true,
                1 => self.first_delta == Some(false),
                _ => false,
            };
            self.found = Some((contrib, self.class(direct)));
        }
    }
    fn nee(&mut self, _v: &Vertex, light: &Vertex, contrib: Rgb) {
        if self.want.nee && self.depth == self.want.depth {
            let direct = self.depth == 0 && light.kind == VertexKind::Light;
            self.found = Some((contrib, self.class(direct)));
        }
    }
    fn scattered(&mut self, v: Vertex) {
        if self.depth == 0 {
            self.first_delta = Some(v.is_specular());
        } else if self.depth == 1 {
            self.second_delta = Some(v.is_specular());
        }
        self.any_delta |= v.is_specular();
        self.depth += 1;
    }
    fn done(&self) -> bool {
        self.found.is_some() || self.depth > self.want.depth
    }
    fn wants_nee(&self) -> bool {
        self.want.nee && self.depth == self.want.depth
    }
}

/// F_k of one technique through the world's frames.
pub struct PathTarget<'a> {
    /// The world's frames.
    pub sv: &'a FrameViews<'a>,
    /// Which event F_k is.
    pub technique: Technique,
    /// Zero on the class `pmcer.direct` deposits without chains (those
    /// paths are the path tracer's; the chains' target is f on the rest).
    pub direct: DirectMode,
}

impl Target for PathTarget<'_> {
    fn eval(&self, x: &mut State, fresh: &mut Stream, rc: &mut PathCounters) -> Option<Rgb> {
        let world = self.sv.world;
        let tl = world.settings.timeline();
        let mut r = Replay::new(&mut x.coords, 0, fresh);
        // coords[0] is the place in the shutter (read even at a zero
        // shutter, so the layout never depends on the settings).
        let ut = r.next_f32();
        let time = tl.sample_time(x.frame, || ut);
        let ray = world.camera.ray(x.film[0], x.film[1], time);
        let mut rec = TechniqueRecorder::new(self.technique);
        pt::trace(self.sv.frame(x.frame), ray, &mut r, rc, &mut rec);
        let (c, class) = rec.found()?;
        if class.deposited_directly(self.direct) {
            return None;
        }
        (c.luminance() > 0.0 && c.is_valid_radiance()).then_some(c)
    }
}
