//! Seed paths from the path tracer: each MIS-weighted path of a sample is a
//! seed X with energy E(X) = lum(w·f/p) (algorithm.md §2, §3.2 (a)).

use sweep_math::{Rgb, Vec3A};

use sweep_core::path::{Path, Vertex};
use crate::pss::target::Technique;
use crate::pt::Recorder;

/// A seed path for chains, as the path tracer found it.
pub struct Seed {
    /// The path.
    pub path: Path,
    /// w·f/p in RGB (a 1-spp pixel estimate's share).
    pub contrib: Rgb,
    /// The path tracer event it is (for primary-sample-space chains).
    pub technique: Technique,
}

/// Records the paths a path-traced sample completes, as seeds.
pub struct SeedRecorder {
    prefix: Vec<Vertex>,
    pixel: [f32; 2],
    time: f32,
    frame: Option<u32>,
    /// The seeds recorded so far.
    pub seeds: Vec<Seed>,
}

impl SeedRecorder {
    /// A recorder for the sample through image point `pixel` at `time`, in
    /// rendered frame `frame` (the timeline's `frame_of(time)`).
    pub fn new(eye: Vec3A, pixel: [f32; 2], time: f32, frame: Option<u32>) -> Self {
        SeedRecorder { prefix: vec![Vertex::eye(eye)], pixel, time, frame, seeds: Vec::new() }
    }
    fn push(&mut self, tail: &[Vertex], contrib: Rgb, nee: bool) {
        if !(contrib.luminance() > 0.0) || !contrib.is_valid_radiance() {
            return;
        }
        let mut v = self.prefix.clone();
        v.extend_from_slice(tail);
        let technique = Technique { depth: self.prefix.len() as u32 - 1, nee };
        self.seeds.push(Seed { path: Path { v, pixel: self.pixel, time: self.time, frame: self.frame }, contrib, technique });
    }
}

impl Recorder for SeedRecorder {
    fn emitter_hit(&mut self, v: &Vertex, contrib: Rgb) {
        self.push(&[*v], contrib, false);
    }
    fn nee(&mut self, v: &Vertex, light: &Vertex, contrib: Rgb) {
        self.push(&[*v, *light], contrib, true);
    }
    fn scattered(&mut self, v: Vertex) {
        self.prefix.push(v);
    }
}
