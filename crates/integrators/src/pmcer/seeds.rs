//! Seed paths from the path tracer: each MIS-weighted path of a sample is a
//! seed X with energy E(X) = lum(w·f/p) (algorithm.md §2, §3.2 (a)).

use sweep_math::{Rgb, Vec3A};

use sweep_core::DirectMode;
use sweep_core::path::{Path, Vertex};
use crate::pss::target::{SeedClass, Technique};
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

/// A seed that its class deposits without chains
/// ([`SeedClass::deposited_directly`]): only what the deposit needs, so the
/// path tracer's estimate of that class costs no copy of the path.
#[derive(Clone, Copy, Debug)]
pub struct DirectSeed {
    /// w·f/p in RGB.
    pub contrib: Rgb,
    /// Its class (`direct` decides its pooled count, pmcer/mod.rs).
    pub class: SeedClass,
}

/// Records the paths a path-traced sample completes, as seeds.
pub struct SeedRecorder {
    prefix: Vec<Vertex>,
    pixel: [f32; 2],
    time: f32,
    frame: Option<u32>,
    /// Whether a prefix vertex is specular (the prefix only grows).
    prefix_specular: bool,
    /// With `Some(mode)`, seeds whose class `mode` deposits directly go to
    /// [`SeedRecorder::direct`] instead of [`SeedRecorder::seeds`].
    split: Option<DirectMode>,
    /// The seeds recorded so far (all of them without a split).
    pub seeds: Vec<Seed>,
    /// The seeds deposited without chains (with a split).
    pub direct: Vec<DirectSeed>,
}

impl SeedRecorder {
    /// A recorder for the sample through image point `pixel` at `time`, in
    /// rendered frame `frame` (the timeline's `frame_of(time)`).
    pub fn new(eye: Vec3A, pixel: [f32; 2], time: f32, frame: Option<u32>) -> Self {
        SeedRecorder { prefix: vec![Vertex::eye(eye)], pixel, time, frame, prefix_specular: false, split: None, seeds: Vec::new(), direct: Vec::new() }
    }
    /// Start the next sample (as [`SeedRecorder::new`], keeping the split
    /// and the capacity of every list: no allocation once warm).
    pub fn reset(&mut self, eye: Vec3A, pixel: [f32; 2], time: f32, frame: Option<u32>) {
        self.prefix.clear();
        self.prefix.push(Vertex::eye(eye));
        self.pixel = pixel;
        self.time = time;
        self.frame = frame;
        self.prefix_specular = false;
        self.seeds.clear();
        self.direct.clear();
    }
    /// The rendered frame of the sample (`None` between frames).
    pub fn frame(&self) -> Option<u32> {
        self.frame
    }
    /// Keep the seeds `mode` deposits without chains apart, as
    /// [`DirectSeed`]s (the path of such a seed is never needed).
    pub fn splitting(mut self, mode: DirectMode) -> Self {
        self.split = Some(mode);
        self
    }
    fn push(&mut self, tail: &[Vertex], contrib: Rgb, nee: bool) {
        if !(contrib.luminance() > 0.0) || !contrib.is_valid_radiance() {
            return;
        }
        if let Some(mode) = self.split {
            let class = SeedClass::of(&self.prefix, tail, self.prefix_specular);
            if class.deposited_directly(mode) {
                self.direct.push(DirectSeed { contrib, class });
                return;
            }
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
        self.prefix_specular |= v.is_specular();
        self.prefix.push(v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pmcer::direct::deposits_directly;
    use sweep_core::path::VertexKind;

    fn vertex(kind: VertexKind) -> Vertex {
        Vertex { kind, ..Vertex::eye(Vec3A::ZERO) }
    }

    /// Feed one sample's events (bounces of the given kinds, an NEE and an
    /// emitter hit after each) to a recorder.
    fn feed(rec: &mut SeedRecorder, bounces: &[VertexKind], light: VertexKind) {
        rec.emitter_hit(&vertex(VertexKind::Light), Rgb::new(1.0, 1.0, 1.0));
        for (i, &k) in bounces.iter().enumerate() {
            rec.scattered(vertex(k));
            let c = Rgb::new(0.5, 0.25 + i as f32, 1.0);
            rec.nee(&vertex(k), &vertex(light), c);
            rec.emitter_hit(&vertex(VertexKind::Light), c * 2.0);
        }
    }

    /// The split recorder sets apart exactly the seeds whose whole path
    /// `deposits_directly` names, with their contributions and the direct
    /// class as `is_direct` says; the rest are the unsplit recorder's other
    /// seeds, in order.
    #[test]
    fn the_split_keeps_apart_what_the_whole_path_rule_deposits() {
        use VertexKind::*;
        let glass = Specular(sweep_shading::Lobe::Transmit);
        let runs: [&[VertexKind]; 6] = [&[Diffuse, Diffuse, Diffuse], &[glass, Diffuse, Diffuse], &[Diffuse, glass, glass, Diffuse], &[Diffuse], &[glass, glass], &[Diffuse, glass]];
        for mode in [DirectMode::Chains, DirectMode::Separate, DirectMode::NonSpecular, DirectMode::Caustics] {
            for bounces in runs {
                for light in [Light, DeltaLight] {
                    let new = || SeedRecorder::new(Vec3A::ZERO, [0.5, 0.5], 0.0, Some(0));
                    let mut all = new();
                    feed(&mut all, bounces, light);
                    let mut split = new().splitting(mode);
                    feed(&mut split, bounces, light);
                    let (want_direct, want_rest): (Vec<&Seed>, Vec<&Seed>) = all.seeds.iter().partition(|sd| deposits_directly(mode, &sd.path));
                    assert_eq!(split.direct.len(), want_direct.len(), "{mode:?} {bounces:?}");
                    for (d, w) in split.direct.iter().zip(&want_direct) {
                        assert_eq!(d.contrib, w.contrib);
                        assert_eq!(d.class.direct, crate::pmcer::direct::is_direct(&w.path));
                    }
                    let got: Vec<(usize, Rgb)> = split.seeds.iter().map(|sd| (sd.path.v.len(), sd.contrib)).collect();
                    let want: Vec<(usize, Rgb)> = want_rest.iter().map(|sd| (sd.path.v.len(), sd.contrib)).collect();
                    assert_eq!(got, want, "{mode:?} {bounces:?}");
                }
            }
        }
    }
}
