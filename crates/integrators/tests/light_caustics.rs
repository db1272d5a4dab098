//! Light-traced caustics (pmcer/light_caustics.rs) against the path
//! tracer's own estimate of the same class, E D S+ L through mirrors and
//! smooth glass: two independent techniques for one integral, compared
//! block by block over independent replicas (Welch z, Bonferroni-chosen
//! critical value). A wrong η², shading-normal ratio, camera density or π
//! in the light tracer's contribution would show here: the glass ball is
//! smooth-shaded (interpolated normals), and the glass box has a mirror.
//! The whole estimator with these seeds and their chains: tests/pmcer.rs.

mod common;

use common::agree::{assert_agree, glass_ball_over_floor, mean_se, settings};
use std::sync::Arc;
use sweep_core::task::PathCounters;
use sweep_core::{IntegratorKind as Integrator, World};
use sweep_integrators::pmcer::light_caustics;
use sweep_integrators::pmcer::seeds::SeedRecorder;
use sweep_integrators::pt;
use sweep_math::Vec3;
use sweep_sampling::Stream;
use sweep_scene::Scene;

/// The floor under a smooth-shaded glass ball, seen from low enough that
/// the ball's caustic and its shadow fill the frame.
fn under_the_ball() -> Scene {
    glass_ball_over_floor(32, 16, Vec3::new(0.0, 0.3, 1.8), Vec3::new(0.0, 0.0, 0.0), 0.45)
}

/// Luminance block means (b × b pixels) of an image, and the whole image last.
fn blocks(img: &[f64], w: u32, b: u32) -> Vec<f64> {
    let nb = w / b;
    let mut m = vec![0.0; (nb * nb) as usize];
    for y in 0..nb * b {
        for x in 0..nb * b {
            m[((y / b) * nb + x / b) as usize] += img[(y * w + x) as usize] / (b * b) as f64;
        }
    }
    m.push(m.iter().sum::<f64>() / m.len() as f64);
    m
}

/// The light tracer's image of the class: (1/N) Σ lum(C) at each path's pixel.
fn light_traced(world: &World, n_paths: u64, rep: u64) -> (Vec<f64>, u64) {
    let s = &world.settings;
    let view = world.view((0.0, 0.0));
    let mut img = vec![0.0f64; (s.width * s.height) as usize];
    let mut found = 0;
    for i in 0..n_paths {
        let mut rng = Stream::from_keys(&[91, rep, i]);
        let Some((path, c)) = light_caustics::trace(&view, 0.0, Some(0), &mut rng, &mut PathCounters::default()) else { continue };
        assert!(light_caustics::in_class(world, &path), "a light-traced path outside its class: {}", path.signature());
        let k = path.pixel_index(s.width, s.height).expect("linked paths land on the film");
        img[k] += c.luminance() as f64 / n_paths as f64;
        found += 1;
    }
    (img, found)
}

/// The path tracer's image of the same class: its seeds in the class,
/// spp stratified samples per pixel.
fn path_traced(world: &World, spp: u32, rep: u64) -> (Vec<f64>, u64) {
    let s = &world.settings;
    let view = world.view((0.0, 0.0));
    let mut img = vec![0.0f64; (s.width * s.height) as usize];
    let mut found = 0;
    let mut rec = SeedRecorder::new(sweep_math::Vec3A::ZERO, [0.0; 2], 0.0, Some(0));
    for y in 0..s.height {
        for x in 0..s.width {
            let k = (y * s.width + x) as usize;
            for i in 0..spp {
                let mut rng = Stream::from_keys(&[92, rep, k as u64, i as u64]);
                let u = [x as f32 + (i as f32 + rng.next_f32()) / spp as f32, y as f32 + rng.next_f32()];
                let ray = world.camera.ray(u[0], u[1], 0.0);
                rec.reset(ray.o, u, 0.0, Some(0));
                pt::trace(&view, ray, &mut rng, &mut PathCounters::default(), &mut rec);
                for sd in rec.seeds.iter().filter(|sd| light_caustics::in_class(world, &sd.path)) {
                    img[k] += sd.contrib.luminance() as f64 / spp as f64;
                    found += 1;
                }
            }
        }
    }
    (img, found)
}

/// Both estimates over `reps` replicas, as (mean, standard error) per block.
fn compare(name: &str, scene: Scene, w: u32, b: u32, n_paths: u64, spp: u32, reps: u64) {
    let world = World::new(Arc::new(scene), settings(Integrator::Pmcer, w, 0));
    assert!(light_caustics::applies(&world));
    let (mut lt, mut pt) = (Vec::new(), Vec::new());
    let (mut lt_found, mut pt_found) = (0, 0);
    for r in 0..reps {
        let (img, f) = light_traced(&world, n_paths, r);
        lt.push(blocks(&img, w, b));
        lt_found += f;
        let (img, f) = path_traced(&world, spp, r);
        pt.push(blocks(&img, w, b));
        pt_found += f;
    }
    // Enough of the class on both sides that the test has power.
    assert!(lt_found > 1000 && pt_found > 200, "{name}: {lt_found} light-traced, {pt_found} path-traced class paths");
    let (lt, pt) = (mean_se(&lt), mean_se(&pt));
    // 17 tests (16 blocks and the whole image): Bonferroni at a
    // family-wise 1e-3 with 15 degrees of freedom ⇒ about 5.
    assert_agree(name, &lt, &pt, 5.0);
    // And the light tracer is the better estimator of the class: its
    // standard error of the whole image is below the path tracer's.
    let (l, p) = (lt.last().unwrap(), pt.last().unwrap());
    assert!(l.1 < p.1, "{name}: light tracing {:.5} ± {:.5}, path tracing {:.5} ± {:.5}", l.0, l.1, p.0, p.1);
}

#[test]
fn light_traced_caustics_match_the_path_tracer_under_smooth_glass() {
    compare("under the ball", under_the_ball(), 32, 8, 200_000, 256, 16);
}

#[test]
fn light_traced_caustics_match_the_path_tracer_with_a_mirror_and_glass() {
    compare("glass box", sweep_scenegen::demos::cornell_caustics(), 32, 8, 400_000, 512, 16);
}
