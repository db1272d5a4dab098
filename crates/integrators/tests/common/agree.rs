//! What the estimator tests share: replicas of a render over independent
//! seeds reduced to block means, Welch z-tests between two estimators, and
//! the small diffuse box most of them render.
#![allow(dead_code)] // each test crate uses its own subset

use std::collections::BTreeMap;
use std::sync::Arc;
use sweep_film::FrameBuffer;
use sweep_core::{IntegratorKind as Integrator, RenderSettings, TaskKey, TaskResult, World};
use sweep_integrators::pmcer;
use sweep_math::{Rgb, Vec3};
use sweep_scene::{Material, Scene, SceneBuilder, shapes};

/// `direct = separate`, not the default `auto`: these suites test the
/// chains, and `auto` runs none on their diffuse scenes.
pub fn settings(integrator: Integrator, w: u32, seed: u64) -> RenderSettings {
    let mut s = RenderSettings { integrator, width: w, height: w, seed, spp: 16, ..RenderSettings::default() };
    s.pmcer.direct = sweep_core::DirectMode::Separate;
    s
}

/// Luminance block means (b×b blocks) of one frame.
pub fn block_means(world: &World, integrator: &dyn sweep_core::Integrator, key: TaskKey, b: u32) -> Vec<f64> {
    let r = integrator.run_task(world, key);
    assert_eq!(r.buffer.non_finite_count(), 0);
    assert_eq!(r.stats.non_finite, 0);
    let w = r.buffer.width;
    let nb = w / b;
    let mut m = vec![0.0; (nb * nb) as usize];
    for y in 0..nb * b {
        for x in 0..nb * b {
            let p = r.buffer.px[(y * w + x) as usize];
            let l = Rgb::new(p[0] as f32, p[1] as f32, p[2] as f32).luminance() as f64;
            m[((y / b) * nb + x / b) as usize] += l / (b * b) as f64;
        }
    }
    m
}

/// One PMC-ER task with a fresh preprocess of `world`, and its chain statistics.
pub fn task_with_stats(world: &World, key: TaskKey) -> (TaskResult, pmcer::ChainStats) {
    let pre = pmcer::preprocess::run(world);
    pmcer::run_task_with_stats(world, &pre, key)
}

/// Mean and standard error over replicas, per block.
pub fn mean_se(reps: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let n = reps.len() as f64;
    (0..reps[0].len())
        .map(|i| {
            let m = reps.iter().map(|r| r[i]).sum::<f64>() / n;
            let v = reps.iter().map(|r| (r[i] - m).powi(2)).sum::<f64>() / (n - 1.0);
            (m, (v / n).sqrt())
        })
        .collect()
}

/// Welch z of every block.
pub fn z_values(a: &[(f64, f64)], b: &[(f64, f64)]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| (x.0 - y.0) / (x.1 * x.1 + y.1 * y.1).sqrt().max(1e-12)).collect()
}

/// Welch z-test of every block; `crit` is chosen from the number of tests
/// (Bonferroni at a family-wise 1e-3 for a t with ≥ 15 dof ⇒ about 4.6 for
/// 5 tests) — not tuned to the data.
pub fn assert_agree(name: &str, a: &[(f64, f64)], b: &[(f64, f64)], crit: f64) {
    let lit = b.iter().filter(|x| x.0 > 0.0).count();
    assert!(lit * 2 > b.len(), "{name}: reference mostly black ({lit} of {} blocks lit): the test would be vacuous", b.len());
    let mut bad = Vec::new();
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let se = (x.1 * x.1 + y.1 * y.1).sqrt();
        let z = (x.0 - y.0) / se.max(1e-12);
        if std::env::var("SWEEP_TEST_VERBOSE").is_ok() {
            eprintln!("{name} block {i}: {:.5} ± {:.5} vs {:.5} ± {:.5} z={z:.2}", x.0, x.1, y.0, y.1);
        }
        if z.abs() >= crit {
            bad.push(format!("block {i}: {:.5} ± {:.5} vs {:.5} ± {:.5} (z = {z:.2})", x.0, x.1, y.0, y.1));
        }
    }
    assert!(bad.is_empty(), "{name}: {} of {} blocks disagree beyond |z| = {crit}: {}", bad.len(), a.len(), bad.join("; "));
}

pub fn replicas(scene: &Arc<Scene>, integ: Integrator, w: u32, n: u64, b: u32, tweak: impl Fn(&mut RenderSettings)) -> Vec<(f64, f64)> {
    replicas_with(scene, integ, w, n, b, tweak, |w| sweep_integrators::for_settings(&w.settings))
}

/// `replicas`, with the integrator of each world made by `make` (e.g. with
/// a hand-made preprocess).
pub fn replicas_with(
    scene: &Arc<Scene>,
    integ: Integrator,
    w: u32,
    n: u64,
    b: u32,
    tweak: impl Fn(&mut RenderSettings),
    make: impl Fn(&World) -> Arc<dyn sweep_core::Integrator>,
) -> Vec<(f64, f64)> {
    let reps: Vec<Vec<f64>> = (0..n)
        .map(|seed| {
            let mut s = settings(integ, w, 1000 + seed);
            tweak(&mut s);
            let world = World::new(scene.clone(), s);
            let integrator = make(&world);
            let mut m = block_means(&world, &*integrator, TaskKey { iteration: 0, frame: 0 }, b);
            // Whole image as a last "block".
            m.push(m.iter().sum::<f64>() / m.len() as f64);
            m
        })
        .collect();
    mean_se(&reps)
}

pub fn diffuse_box() -> Scene {
    box_with_light(0.3, 12.0)
}

/// The diffuse box with a square ceiling light of half-side `half` and
/// radiance `radiance`.
pub fn box_with_light(half: f32, radiance: f32) -> Scene {
    let mut b = room();
    let light = b.material(Material::emitter("light", Rgb::splat(radiance)));
    let m = b.mesh(shapes::quad("light", Vec3::new(-half, 1.98, -half), Vec3::new(2.0 * half, 0.0, 0.0), Vec3::new(0.0, 0.0, 2.0 * half), light));
    b.instance("light", m, sweep_math::AnimatedTransform::identity());
    b.camera_look_at(Vec3::new(0.0, 1.0, 3.5), Vec3::new(0.0, 1.0, 0.0), Vec3::Y, 0.7);
    b.build()
}

/// The unlit room of [`box_with_light`]: white floor, back wall and ceiling,
/// a red left wall and a white box, seen from the front (no camera yet).
pub fn room() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.7)));
    let red = b.material(Material::diffuse("red", Rgb::new(0.7, 0.1, 0.1)));
    let id = sweep_math::AnimatedTransform::identity;
    for (name, m) in [
        ("floor", shapes::quad("floor", Vec3::new(-1.0, 0.0, 1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -2.0), white)),
        ("back", shapes::quad("back", Vec3::new(-1.0, 0.0, -1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 2.0, 0.0), white)),
        ("left", shapes::quad("left", Vec3::new(-1.0, 0.0, 1.0), Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.0, 2.0, 0.0), red)),
        ("ceil", shapes::quad("ceil", Vec3::new(-1.0, 2.0, -1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 2.0), white)),
        ("box", shapes::cuboid("box", Vec3::new(-0.2, 0.0, -0.4), Vec3::new(0.4, 0.8, 0.2), white)),
    ] {
        let mesh = b.mesh(m);
        b.instance(name, mesh, id());
    }
    b
}

/// Render every frame of one iteration, merging tasks as the coordinator does.
pub fn render_frames(world: &World) -> (BTreeMap<u32, FrameBuffer>, f64, usize) {
    let s = &world.settings;
    let mut acc: BTreeMap<u32, FrameBuffer> = s.frames().map(|k| (k, FrameBuffer::new(s.width, s.height))).collect();
    let (mut deposited, mut records) = (0.0, 0);
    let integrator = sweep_integrators::for_settings(&world.settings);
    for k in s.frames() {
        let r = integrator.run_task(world, TaskKey { iteration: 0, frame: k });
        assert_eq!(r.stats.non_finite, 0);
        deposited += r.counters.get("deposited").copied().unwrap_or(0.0);
        records += r.records.len();
        for rec in &r.records {
            assert!((rec.frame as i64 - k as i64).abs() > s.pmcer.window as i64, "a record inside the window");
        }
        r.merge_into(&mut acc);
    }
    (acc, deposited, records)
}

pub fn lum_blocks(b: &FrameBuffer, bs: u32) -> Vec<f64> {
    let nb = b.width / bs;
    let mut m = vec![0.0; (nb * nb) as usize + 1];
    for y in 0..nb * bs {
        for x in 0..nb * bs {
            let p = b.px[(y * b.width + x) as usize];
            let l = 0.212_671 * p[0] + 0.715_160 * p[1] + 0.072_169 * p[2];
            m[((y / bs) * nb + x / bs) as usize] += l / (bs * bs) as f64;
            *m.last_mut().unwrap() += l / (b.width * b.height) as f64;
        }
    }
    m
}

/// Σ deposits = Σ R·E over the task's seeds, within 4 standard errors.
/// Each seed resolves at most two fractional remainders, each a Bernoulli
/// chain of energy R·Ẽ: variance ≤ (R·Ẽ)²/4 per event, R ≤ 1/N_uniform.
#[track_caller]
pub fn assert_deposits_match_seed_energy(world: &World, st: &pmcer::ChainStats) {
    let e_t = pmcer::preprocess::run(world).e_tilde;
    let r_max = 1.0 / world.settings.pmcer.n_uniform as f64;
    // Direct seeds (`separate`, the default) deposit exactly R·E, no
    // chains: only the other seeds' fractional remainders are random.
    let se = (2.0 * (st.seeds - st.direct_seeds) as f64).sqrt() * r_max * e_t / 2.0;
    let total = st.deposited + st.direct_energy;
    // With no chain at all (se = 0) the sums must agree to f64 rounding.
    assert!(
        (total - st.seed_energy).abs() <= 4.0 * se + 1e-12 * st.seed_energy,
        "deposited {} + direct {} vs seed energy {} (se {se})",
        st.deposited,
        st.direct_energy,
        st.seed_energy
    );
}

/// A floor under a smooth-shaded glass ball (radius 0.5, index 1.5, its
/// centre 0.75 up: the focus lands near the floor) and a small bright
/// square light 3 up; `segments` × `rings` facets, seen from `eye`
/// toward `at` with vertical field of view `yfov`.
pub fn glass_ball_over_floor(segments: u32, rings: u32, eye: Vec3, at: Vec3, yfov: f32) -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("floor", Rgb::splat(0.8)));
    let glass = b.material(Material {
        name: "glass".into(),
        kind: sweep_scene::MaterialKind::Glass { ior: 1.5, tint: Rgb::WHITE, thin: false },
        emission: Rgb::BLACK,
        double_sided: false,
    });
    let light = b.material(Material::emitter("light", Rgb::splat(40.0)));
    let id = sweep_math::AnimatedTransform::identity;
    let floor = b.mesh(shapes::quad("floor", Vec3::new(-1.5, 0.0, 1.5), Vec3::new(3.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -3.0), white));
    b.instance("floor", floor, id());
    let ball = b.mesh(shapes::uv_sphere("ball", Vec3::new(0.0, 0.75, 0.0), 0.5, segments, rings, glass));
    b.instance("ball", ball, id());
    let l = b.mesh(shapes::quad("light", Vec3::new(-0.3, 3.0, -0.3), Vec3::new(0.6, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.6), light));
    b.instance("light", l, id());
    b.camera_look_at(eye, at, Vec3::Y, yfov);
    b.build()
}
