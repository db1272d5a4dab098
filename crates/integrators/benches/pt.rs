//! Path-tracing throughput: one frame (frame 0, iteration 0) of each demo
//! scene at 64×64 and 4 spp, through `World::new` + `pt::run_task` on the
//! global rayon pool (every core), as `coordinator render` runs a task.
//!
//! The settings are the coordinator's defaults for the scene (its hints:
//! 30 fps, all of its frames, shutter 0, max depth 64, roulette from bounce 5)
//! with the resolution and spp overridden, so a moving scene builds its
//! acceleration structure for the frame's window inside each task, exactly
//! as a real animation render does.
//!
//! Throughput is samples per second; the rays per sample of the (deterministic)
//! task are printed once, so rays/s = samples/s × rays per sample.
//!
//! Run: `cargo bench -p sweep-integrators --bench pt -- --warm-up-time 1 --measurement-time 3`
//!
//! On a machine shared with other builds, `SWEEP_BENCH_CLOCK=cpu` runs each
//! task on a one-thread rayon pool timed by the process's CPU clock (group
//! `cpu/pt`): samples per CPU-second of one core, which a neighbour's load
//! hardly moves. The default group `pt` is wall-clock on every core.

use criterion::measurement::Measurement;
use sweep_bench_clock::{CpuTime, cpu_clock_requested};
use criterion::{Criterion, Throughput};
use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;
use sweep_core::{RenderSettings, TaskKey, World};
use sweep_integrators::pt;

const SIZE: u32 = 64;
const SPP: u32 = 4;

fn settings_for(scene: &sweep_scene::Scene) -> RenderSettings {
    let d = RenderSettings::default();
    let fps = scene.hints.fps.unwrap_or(d.fps);
    let frames = scene.hints.frames.unwrap_or_else(|| (scene.animation_end * fps).floor() as u32 + 1).max(1);
    RenderSettings { width: SIZE, height: SIZE, spp: SPP, fps, first_frame: 0, end_frame: frames, ..d }
}

fn benches<M: Measurement + 'static>(c: &mut Criterion<M>, group: &str, pool: Option<&rayon::ThreadPool>) {
    let mut g = c.benchmark_group(group);
    g.throughput(Throughput::Elements((SIZE * SIZE * SPP) as u64));
    g.sample_size(10);
    let run = |world: &World, key: TaskKey| match pool {
        Some(p) => p.install(|| pt::run_task(world, key)),
        None => pt::run_task(world, key),
    };
    for name in ["cornell", "cornell-caustics", "cornell-camera"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenes/{name}/{name}.gltf"));
        let scene = Arc::new(sweep_scene::load(&path).unwrap_or_else(|e| panic!("loading {}: {e}", path.display())));
        let tris = scene.triangle_count();
        let settings = settings_for(&scene);
        let world = World::new(scene, settings);
        let key = TaskKey { iteration: 0, frame: 0 };
        let r = run(&world, key);
        eprintln!(
            "{name}: {tris} triangles, frames 0..{}, object motion {}; one task: {} samples, {} rays ({:.3} rays/sample), {} non-finite, {:.1} ms",
            world.settings.end_frame,
            world.effects.object_motion.enabled,
            r.stats.samples,
            r.stats.rays,
            r.stats.rays as f64 / r.stats.samples as f64,
            r.stats.non_finite,
            r.stats.seconds * 1e3
        );
        g.bench_function(name, |b| b.iter(|| black_box(run(black_box(&world), key))));
    }
    g.finish();
}


fn main() {
    if cpu_clock_requested() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("one-thread pool");
        let mut c = Criterion::default().with_measurement(CpuTime).configure_from_args();
        benches(&mut c, "cpu/pt", Some(&pool));
        c.final_summary();
    } else {
        let mut c = Criterion::default().configure_from_args();
        benches(&mut c, "pt", None);
        c.final_summary();
    }
}
