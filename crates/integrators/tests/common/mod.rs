//! What the perturbation tests share: path-traced seed paths to perturb,
//! and comparing two paths vertex by vertex.
#![allow(dead_code)] // each test crate uses its own subset

pub mod agree;

use sweep_core::World;
use sweep_core::path::Path;
use sweep_integrators::pmcer::seeds::{Seed, SeedRecorder};
use sweep_integrators::pss::replay::Recording;
use sweep_integrators::pt::{self, PathCounters};
use sweep_core::world::WindowView;
use sweep_sampling::{PathSampler, Stream};

/// Up to `n` seed paths (every MIS-weighted path of a sample) from camera
/// rays uniform over the film at time `t`: film positions from the stream
/// `film_keys`, sample `i` traced with the stream (`trace_tag`, i); at most
/// `tries` samples.
pub fn trace_seed_paths(world: &World, view: &WindowView<'_>, t: f32, n: usize, tries: u64, film_keys: &[u64], trace_tag: u64) -> Vec<Path> {
    let (w, h) = (world.settings.width as f32, world.settings.height as f32);
    let mut rng = Stream::from_keys(film_keys);
    let mut out = Vec::new();
    for i in 0..tries {
        let u = [rng.next_f32() * w, rng.next_f32() * h];
        let ray = world.camera.ray(u[0], u[1], t);
        let mut rec = SeedRecorder::new(ray.o, u, t, world.settings.timeline().frame_of(t));
        pt::trace(view, ray, &mut Stream::from_keys(&[trace_tag, i]), &mut PathCounters::default(), &mut rec);
        out.extend(rec.seeds.into_iter().map(|s| s.path));
        if out.len() >= n {
            break;
        }
    }
    out
}

/// Same vertex kinds, and every vertex within `tol` (relative to its distance from the origin).
pub fn close(a: &Path, b: &Path, tol: f32) -> bool {
    a.v.len() == b.v.len()
        && a.v.iter().zip(&b.v).all(|(x, y)| x.kind == y.kind && (x.p - y.p).length() <= tol * (1.0 + x.p.length()))
}

/// One path-traced sample of frame 0 through image point `film`, its random
/// numbers drawn from `rng` and recorded as PMC-ER records a pss seed's
/// state (pmcer/mod.rs: coords[0] the shutter, then pt's draws; `fill` for
/// what the path did not read): its seeds and the recorded coordinates.
pub fn recorded_sample(world: &World, view: &WindowView<'_>, film: [f32; 2], rng: &mut Stream, fill: Stream) -> (Vec<Seed>, Vec<f32>) {
    let tl = world.settings.timeline();
    let mut rs = Recording::new(rng, fill);
    let time = tl.sample_time(0, || rs.next_f32());
    if !tl.has_shutter() {
        rs.skip(1);
    }
    let ray = world.camera.ray(film[0], film[1], time);
    let mut rec = SeedRecorder::new(ray.o, film, time, tl.frame_of(time));
    pt::trace(view, ray, &mut rs, &mut PathCounters::default(), &mut rec);
    (rec.seeds, rs.coords)
}
