//! Direct-lighting seeds deposited without chains (algorithm.md §15.2,
//! `pmcer.direct = separate`).
//!
//! The split is by path class, fixed before any sample is drawn: a seed is
//! *direct* when its vertex configuration is [Eye, Light] (an emitter seen
//! from the camera) or [Eye, Diffuse, Light] (NEE or the MIS-weighted
//! emission hit at the first, non-specular, vertex). Every other
//! configuration is *rest*. Then I = I_direct + I_rest, the two integrals
//! over disjoint path classes. I_direct is estimated by the path tracer's
//! own seeds: each deposits R·E·c = R·w f/p at its pixel and frame, which is
//! the plain (unbiased) Monte Carlo estimate of that class. I_rest keeps
//! energy redistribution, with seeds of the rest class only.
//!
//! That the chains of rest seeds stay unbiased needs the rest class to be
//! closed under every perturbation (the chains' stationary density is then
//! f restricted to the class, which is what the seeds of that class are
//! distributed by). Checked in the code of each kernel:
//! - lens (perturb/lens.rs, `perturb_to`): the eye's specular run is
//!   re-traced with the same instances and lobes (`chain::retrace` rejects
//!   any other hit with `ConfigChange`), the new first connectable vertex
//!   must again be non-specular (and emissive where it was a light vertex),
//!   and the vertices after it are kept: length and kinds are unchanged;
//! - caustic (perturb/caustic.rs): applies to E D S+ X only (never to a
//!   direct path) and re-traces with the same lobes, rejecting a specular
//!   landing point with `ConfigChange`: kinds unchanged;
//! - time (perturb/time.rs, `perturb_to`): every vertex keeps its kind
//!   (`Vertex::on_surface(xi.kind, …)`), re-traced specular runs must hit a
//!   vertex of the same kind or are rejected with `ConfigChange`; a static
//!   scene clones the vertices.
//!
//! So no chain moves a path between the two classes, and the direct class
//! needs no chains at all: a chain started there would only redistribute
//! energy that next-event estimation already places well.

use sweep_core::DirectMode;
use sweep_core::path::{Path, Vertex};
use sweep_math::Rgb;

use sweep_core::task::{PathCounters, TaskKey, TaskStats};
use sweep_core::world::{WindowView, World};
use sweep_sampling::Stream;

use super::seeds::{Seed, SeedRecorder};
use crate::pss::target::SeedClass;
use super::{ChainStats, TAG_DIRECT};
use crate::pt::{self, Recorder};

/// Whether `mode` deposits the seed path `p` without chains: the direct
/// class ([`is_direct`]) with `separate`; every path with no specular vertex
/// with `non-specular`. Both classes are defined by the vertex kinds alone,
/// which every path-space kernel keeps (module docs), so both are closed
/// under the chains.
pub fn deposits_directly(mode: DirectMode, p: &Path) -> bool {
    class(p).deposited_directly(mode)
}

/// The classes of the whole recorded path `p` ([`SeedClass::of`]).
pub fn class(p: &Path) -> SeedClass {
    SeedClass::of(&p.v, &[], p.v.iter().any(|v| v.is_specular()))
}

/// [Eye, Light] or [Eye, Diffuse, Light] ([`SeedClass::of`]).
pub fn is_direct(p: &Path) -> bool {
    SeedClass::of(&p.v, &[], false).direct
}

/// Records a sample's seeds up to its first bounce — every direct-class
/// path, [Eye, Light] and [Eye, Diffuse, Light], ends there — and stops the
/// trace (a direct-only position costs the camera ray, one shadow ray and
/// the first bounce's ray).
pub struct DirectRecorder {
    inner: SeedRecorder,
    bounces: u32,
}

impl DirectRecorder {
    /// Record into `inner`, stopping the trace where the direct class ends.
    pub fn new(inner: SeedRecorder) -> Self {
        DirectRecorder { inner, bounces: 0 }
    }
    /// The seeds recorded.
    pub fn into_seeds(self) -> Vec<Seed> {
        self.inner.seeds
    }
}

impl Recorder for DirectRecorder {
    fn emitter_hit(&mut self, v: &Vertex, contrib: Rgb) {
        self.inner.emitter_hit(v, contrib);
    }
    fn nee(&mut self, v: &Vertex, light: &Vertex, contrib: Rgb) {
        self.inner.nee(v, light, contrib);
    }
    fn scattered(&mut self, v: Vertex) {
        self.bounces += 1;
        self.inner.scattered(v);
    }
    fn wants_nee(&self) -> bool {
        self.bounces == 0
    }
    fn done(&self) -> bool {
        // Checked after the emitter test of the ray leaving the first
        // bounce: nothing later is direct.
        self.bounces >= 1
    }
}

/// The d_kj direct-only positions of every pixel in `rows`: each is traced
/// to its first bounce only ([`DirectRecorder`]) and its
/// direct-class paths are deposited with R = 1/(n_kj + d_kj), pooled with
/// the direct seeds of the n_kj ordinary positions (the same distribution:
/// uniform in the pixel and the shutter), exactly as the caustic pool
/// pools its extra positions (§8.3 (a)).
#[allow(clippy::too_many_arguments)]
pub(super) fn direct_only_positions(
    world: &World,
    view: &WindowView<'_>,
    key: TaskKey,
    rows: std::ops::Range<u32>,
    vcounts: &[u32],
    dk: u32,
    ts: &mut TaskStats,
    st: &mut ChainStats,
    out: &mut Vec<(Option<u32>, usize, Rgb)>,
) {
    let s = &world.settings;
    let timeline = s.timeline();
    for y in rows {
        for x in 0..s.width {
            let pi = y * s.width + x;
            let n = s.pmcer.n_uniform + vcounts[pi as usize];
            let r = 1.0 / (n + dk) as f64;
            for j in 0..dk {
                let sf = s.stream_frame(key.frame, key.iteration as u64 + j as u64);
                let mut rng = Stream::from_keys(&[s.seed, TAG_DIRECT, sf, key.iteration as u64, pi as u64, j as u64]);
                let u = [x as f32 + (j as f32 + rng.next_f32()) / dk as f32, y as f32 + rng.next_f32()];
                let time = timeline.sample_time(key.frame, || rng.next_f32());
                let ray = world.camera.ray(u[0], u[1], time);
                let mut rec = DirectRecorder::new(SeedRecorder::new(ray.o, u, time, timeline.frame_of(time)));
                let mut pc = PathCounters::default();
                let l = pt::trace(view, ray, &mut rng, &mut pc, &mut rec);
                ts.rays += pc.rays;
                st.direct_positions += 1;
                if !l.is_valid_radiance() {
                    ts.non_finite += 1;
                    continue;
                }
                for sd in rec.into_seeds() {
                    if !is_direct(&sd.path) {
                        continue;
                    }
                    let e = sd.contrib.luminance() as f64;
                    st.seeds += 1;
                    st.direct_seeds += 1;
                    st.seed_energy += r * e;
                    st.direct_energy += r * e;
                    out.push((sd.path.frame, pi as usize, sd.contrib * r as f32));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_core::path::{Vertex, VertexKind};
    use sweep_math::Vec3A;

    fn path(kinds: &[VertexKind]) -> Path {
        let v = kinds
            .iter()
            .map(|&k| Vertex {
                kind: k,
                ..Vertex::eye(Vec3A::ZERO)
            })
            .collect();
        Path {
            v,
            pixel: [0.0; 2],
            time: 0.0,
            frame: Some(0),
        }
    }

    #[test]
    fn only_eye_light_and_eye_diffuse_light_are_direct() {
        use VertexKind::*;
        assert!(is_direct(&path(&[Eye, Light])));
        assert!(is_direct(&path(&[Eye, Diffuse, Light])));
        assert!(!is_direct(&path(&[Eye, Diffuse, Diffuse, Light])));
        assert!(!is_direct(&path(&[Eye, Diffuse])));
    }

    #[test]
    fn each_mode_deposits_its_class() {
        use VertexKind::*;
        let glass = Specular(sweep_shading::Lobe::Transmit);
        let cases: [(&[VertexKind], [bool; 4]); 9] = [
            (&[Eye, Light], [false, true, true, true]),
            (&[Eye, Diffuse, Light], [false, true, true, true]),
            (&[Eye, Diffuse, DeltaLight], [false, false, true, true]),
            (&[Eye, Diffuse, Diffuse, Light], [false, false, true, true]),
            (&[Eye, Diffuse, glass, glass, Light], [false, false, false, false]),
            (&[Eye, Diffuse, glass, Diffuse, Diffuse, DeltaLight], [false, false, false, false]),
            (&[Eye, glass, Diffuse, Light], [false, false, false, true]),
            (&[Eye, glass, Diffuse, glass, Light], [false, false, false, true]),
            (&[Eye, Diffuse, Diffuse, glass, Light], [false, false, false, true]),
        ];
        for (kinds, want) in cases {
            let p = path(kinds);
            let got = [DirectMode::Chains, DirectMode::Separate, DirectMode::NonSpecular, DirectMode::Caustics].map(|m| deposits_directly(m, &p));
            assert_eq!(got, want, "{kinds:?}");
            // The class's own definition of a caustic is the path's.
            assert_eq!(!got[3], p.is_caustic(), "{kinds:?}");
        }
    }
}
