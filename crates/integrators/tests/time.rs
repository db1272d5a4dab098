//! The time perturbation and the image sweep: reversibility (its stationary
//! distribution over frames: tests/chains.rs), static scenes,
//! per-frame unbiasedness against path tracing (first and last frames
//! included), off-center records, hard cases.

mod common;

use common::agree::{lum_blocks, render_frames};
use common::close;
use std::collections::BTreeMap;
use std::sync::Arc;
use sweep_math::{AnimatedTransform, Interpolation, Quat, Rgb, Vec3};
use sweep_core::path::Path;
use sweep_integrators::perturb::time::TimeShift;
use sweep_integrators::perturb::{Perturbation, Reject};
use sweep_core::world::FrameViews;
use sweep_core::{IntegratorKind as Integrator, RenderSettings, World};
use sweep_core::task::PathCounters;
use sweep_sampling::Stream;
use sweep_scene::builder::{rotate_keys, translate_keys};
use sweep_scene::{Material, MaterialKind, Scene, SceneBuilder, shapes};

fn glass() -> Material {
    Material {
        name: "glass".into(),
        kind: MaterialKind::Glass { ior: 1.5, tint: Rgb::WHITE, thin: false },
        emission: Rgb::BLACK,
        double_sided: false,
    }
}

/// A box with a moving diffuse block, a moving glass ball and a rotating
/// mirror: every vertex kind moves somewhere. `camera_moves` animates the camera.
fn animated_box(camera_moves: bool, ball_interp: Interpolation) -> Scene {
    animated_box_with(camera_moves, ball_interp, Vec3::new(-0.1, 1.05, 3.3))
}

/// `eye1`: where the camera is at 0.2 s (a large move makes a wrong
/// density visible).
fn animated_box_with(camera_moves: bool, ball_interp: Interpolation, eye1: Vec3) -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.7)));
    let red = b.material(Material::diffuse("red", Rgb::new(0.7, 0.1, 0.1)));
    let light = b.material(Material::emitter("light", Rgb::splat(15.0)));
    let g = b.material(glass());
    let mirror = b.material(Material {
        name: "mirror".into(),
        kind: MaterialKind::Mirror { reflectance: Rgb::splat(0.9) },
        emission: Rgb::BLACK,
        double_sided: false,
    });
    let id = AnimatedTransform::identity;
    for (name, m) in [
        ("floor", shapes::quad("floor", Vec3::new(-1.0, 0.0, 1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -2.0), white)),
        ("back", shapes::quad("back", Vec3::new(-1.0, 0.0, -1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 2.0, 0.0), white)),
        ("left", shapes::quad("left", Vec3::new(-1.0, 0.0, 1.0), Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.0, 2.0, 0.0), red)),
        ("ceil", shapes::quad("ceil", Vec3::new(-1.0, 2.0, -1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 2.0), white)),
        ("light", shapes::quad("light", Vec3::new(-0.4, 1.98, -0.4), Vec3::new(0.8, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.8), light)),
    ] {
        let mesh = b.mesh(m);
        b.instance(name, mesh, id());
    }
    let blk = b.mesh(shapes::cuboid("block", Vec3::new(-0.2, 0.0, -0.2), Vec3::new(0.2, 0.5, 0.2), white));
    b.instance("block", blk, AnimatedTransform::new(vec![translate_keys(&[0.0, 0.2], &[Vec3::new(0.5, 0.0, -0.4), Vec3::new(0.3, 0.0, -0.3)], Interpolation::Linear)]));
    let ball = b.mesh(shapes::uv_sphere("ball", Vec3::ZERO, 0.3, 32, 16, g));
    b.instance("ball", ball, AnimatedTransform::new(vec![translate_keys(&[0.0, 0.2], &[Vec3::new(-0.4, 0.3, 0.2), Vec3::new(-0.1, 0.3, 0.3)], ball_interp)]));
    let mir = b.mesh(shapes::quad("mirror", Vec3::new(-0.3, 0.0, 0.0), Vec3::new(0.6, 0.0, 0.0), Vec3::new(0.0, 0.6, 0.0), mirror));
    b.instance("mirror", mir, AnimatedTransform::new(vec![
        translate_keys(&[0.0], &[Vec3::new(0.0, 0.6, -0.95)], Interpolation::Linear),
        rotate_keys(&[0.0, 0.2], &[Quat::from_rotation_y(0.3), Quat::from_rotation_y(-0.3)], Interpolation::Linear),
    ]));
    if camera_moves {
        let eye = [Vec3::new(0.1, 1.0, 3.4), eye1];
        let rot = eye.map(|e| sweep_scene::builder::look_at_rotation(e, Vec3::new(0.0, 0.8, 0.0), Vec3::Y));
        b.camera(sweep_scene::Camera {
            name: "cam".into(),
            yfov: 0.75,
            transform: AnimatedTransform::new(vec![sweep_math::NodeMotion {
                translation: Some(sweep_math::Track::new(vec![0.0, 0.2], eye.to_vec(), Interpolation::Linear).unwrap()),
                rotation: Some(sweep_math::Track::new(vec![0.0, 0.2], rot.to_vec(), Interpolation::Linear).unwrap()),
                ..sweep_math::NodeMotion::from_trs(sweep_math::Trs::default())
            }]),
        });
    } else {
        b.camera_look_at(Vec3::new(0.0, 1.0, 3.4), Vec3::new(0.0, 0.8, 0.0), Vec3::Y, 0.75);
    }
    b.build()
}

fn settings(integrator: Integrator, w: u32, frames: u32, seed: u64) -> RenderSettings {
    RenderSettings { integrator, width: w, height: w, seed, spp: 16, end_frame: frames, ..RenderSettings::default() }
}

fn seeds_at(world: &World, frame: u32, n: usize) -> Vec<Path> {
    let sv = FrameViews::new(world);
    common::trace_seed_paths(world, sv.frame(frame), world.settings.frame_time(frame), n, 100_000, &[91, frame as u64], 92)
}

#[test]
fn time_perturbation_is_reversible_for_every_path_class() {
    for camera_moves in [false, true] {
        let world = World::new(Arc::new(animated_box(camera_moves, Interpolation::Linear)), settings(Integrator::PmcerTime, 48, 6, 0));
        let sv = FrameViews::new(&world);
        let ts = TimeShift::new(0.1);
        let t0 = world.settings.frame_time(2);
        let mut by_class: BTreeMap<String, (u32, u32)> = BTreeMap::new();
        for x in seeds_at(&world, 2, 4000) {
            for dk in [-2i32, 1, 3] {
                let t1 = world.settings.frame_time((2 + dk) as u32);
                let e = by_class.entry(x.signature()).or_default();
                e.0 += 1;
                let Ok((y, jac)) = ts.perturb_to(&sv, &x, t1, &mut PathCounters::default()) else { continue };
                assert_eq!(jac, 1.0, "rigid motion has a unit Jacobian");
                assert_eq!(y.signature(), x.signature());
                let (back, _) = ts.perturb_to(&sv, &y, t0, &mut PathCounters::default()).expect("the reverse move must exist");
                assert!(close(&back, &x, 2e-4), "{}: {:?} vs {:?}", x.signature(), back.v.iter().map(|v| v.p).collect::<Vec<_>>(), x.v.iter().map(|v| v.p).collect::<Vec<_>>());
                assert!((back.pixel[0] - x.pixel[0]).abs() < 1e-2 && (back.pixel[1] - x.pixel[1]).abs() < 1e-2);
                // Φ is a function of the state: the round trip gives Φ(X)
                // back (the stationary distribution: tests/chains.rs).
                let (px, pb) = (TimeShift::phi(&sv, &x), TimeShift::phi(&sv, &back));
                assert!((pb - px).abs() <= 1e-3 * px.max(1e-30), "Φ is a function of the state");
                e.1 += 1;
            }
        }
        // Diffuse paths, eye-side specular runs (E S..) and caustic runs
        // (E D S.. L) must all have been exercised.
        let moved = |pred: &dyn Fn(&str) -> bool| by_class.iter().filter(|(k, _)| pred(k)).map(|(_, v)| v.1).sum::<u32>();
        assert!(moved(&|k| !k.contains('S') && !k.contains('T')) > 100, "{by_class:?}");
        assert!(moved(&|k| k.starts_with("ES") || k.starts_with("ET")) > 10, "{by_class:?}");
        assert!(moved(&|k| k.starts_with("ED") && (k.contains('S') || k.contains('T'))) > 10, "{by_class:?}");
    }
}

#[test]
fn static_scene_time_moves_keep_f_and_pixel_and_always_accept() {
    let scene = sweep_scenegen::demos::cornell();
    let s = RenderSettings { end_frame: 10, ..settings(Integrator::PmcerTime, 32, 10, 0) };
    let world = World::new(Arc::new(scene), s);
    let sv = FrameViews::new(&world);
    let ts = TimeShift::new(0.165);
    let mut rng = Stream::from_keys(&[3]);
    let mut n = 0;
    for x in seeds_at(&world, 5, 500) {
        match ts.propose(&sv, &x, &mut rng, &mut PathCounters::default()) {
            Ok(p) => {
                assert_eq!(p.accept, 1.0);
                assert_eq!(p.path.pixel, x.pixel);
                assert!(p.path.v.iter().zip(&x.v).all(|(a, b)| a.p == b.p));
                assert_eq!(p.path.color(&world.scene), x.color(&world.scene));
                assert_ne!(p.path.time, x.time);
                n += 1;
            }
            Err(r) => assert_eq!(r, Reject::OutOfSweep),
        }
    }
    assert!(n > 300);
}

#[test]
fn records_carry_every_deposit_outside_the_window() {
    let scene = Arc::new(animated_box(true, Interpolation::Linear));
    let mut s = settings(Integrator::PmcerTime, 16, 7, 5);
    s.pmcer.window = 1;
    // Every deposit is a chain's (`chains`), so the total is `deposited`.
    s.pmcer.direct = sweep_core::DirectMode::Chains;
    let world = World::new(scene, s);
    let (acc, deposited, records) = render_frames(&world);
    assert!(records > 0, "chains must reach beyond ±1 frame");
    // Energy in = energy out: the luminance of everything merged equals the
    // energy deposited (deposits carry R·e_d·c with lum(c) = 1).
    let total: f64 = acc.values().map(|b| *lum_blocks(b, 16).last().unwrap() * 256.0).sum();
    assert!((total - deposited).abs() <= 1e-4 * deposited, "{total} vs {deposited}");
}

#[test]
fn pmcer_time_is_unbiased_in_every_frame() {
    // A fast dolly and pan: the camera term and every edge change between
    // frames, so a wrong Φ would bias the frames.
    assert_unbiased_in_every_frame(|_| {});
}

/// The same with the primary-sample-space chains (pss/): frame moves that
/// re-trace the seed's random numbers through the moved camera and ball,
/// with direct lighting separate and pooled with direct-only positions.
#[test]
fn pss_time_is_unbiased_in_every_frame() {
    assert_unbiased_in_every_frame(|s| {
        s.pmcer.kernels = sweep_core::KernelSpace::Pss;
        s.pmcer.direct = sweep_core::DirectMode::Separate;
        s.pmcer.direct_samples = 2;
    });
}

/// Light-traced caustic seeds (pmcer/light_caustics.rs) in the image
/// sweep: the light paths of each frame through the moving glass ball and
/// off the turning mirror, their chains moving in time, seen by the moving
/// camera.
#[test]
fn light_traced_caustics_pmcer_time_is_unbiased_in_every_frame() {
    assert_unbiased_in_every_frame(|s| s.pmcer.light_caustics = 1.0);
}

fn assert_unbiased_in_every_frame(tweak: impl Fn(&mut RenderSettings)) {
    let scene = Arc::new(animated_box_with(true, Interpolation::Linear, Vec3::new(-0.9, 1.4, 1.6)));
    // 5 frames × 5 blocks = 25 tests: Bonferroni at family-wise 1e-3 ⇒ |z| < 5.2.
    assert_frames_agree(&scene, 5, (500, 900), 5.2, tweak);
}

/// pmcer-time (n_equal 100, window 2, then `tweak`) against pt over 16
/// replicas each (seeds `seeds.0 + rep` and `seeds.1 + rep`): every frame's
/// 4 quadrant blocks and whole image agree within |z| < `crit`.
fn assert_frames_agree(scene: &Arc<Scene>, frames: u32, seeds: (u64, u64), crit: f64, tweak: impl Fn(&mut RenderSettings)) {
    let reps = 16;
    let mut pt_r: Vec<Vec<Vec<f64>>> = Vec::new();
    let mut pm_r: Vec<Vec<Vec<f64>>> = Vec::new();
    for rep in 0..reps {
        let w = World::new(scene.clone(), settings(Integrator::Pt, 16, frames, seeds.0 + rep));
        pt_r.push(render_frames(&w).0.values().map(|b| lum_blocks(b, 8)).collect());
        let mut s = settings(Integrator::PmcerTime, 16, frames, seeds.1 + rep);
        s.pmcer.n_equal = 100;
        s.pmcer.window = 2;
        tweak(&mut s);
        let w = World::new(scene.clone(), s);
        pm_r.push(render_frames(&w).0.values().map(|b| lum_blocks(b, 8)).collect());
    }
    let mut bad = Vec::new();
    for k in 0..frames as usize {
        for blk in 0..5 {
            let ms = |r: &Vec<Vec<Vec<f64>>>| {
                let v: Vec<f64> = r.iter().map(|x| x[k][blk]).collect();
                let m = v.iter().sum::<f64>() / v.len() as f64;
                let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
                (m, (var / v.len() as f64).sqrt())
            };
            let (a, b) = (ms(&pm_r), ms(&pt_r));
            let z = (a.0 - b.0) / (a.1 * a.1 + b.1 * b.1).sqrt().max(1e-12);
            if z.abs() >= crit {
                bad.push(format!("frame {k} block {blk}: {:.4}±{:.4} vs {:.4}±{:.4} z={z:.2}", a.0, a.1, b.0, b.1));
            }
            assert!(b.0 > 0.0);
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("; "));
}

#[test]
fn hard_cases_step_keys_vanishing_objects_and_times_outside() {
    // A STEP key inside the perturbation radius: positions jump; the move is
    // still a rigid bijection per Δ and must stay reversible.
    let world = World::new(Arc::new(animated_box(false, Interpolation::Step)), settings(Integrator::PmcerTime, 32, 7, 1));
    let sv = FrameViews::new(&world);
    let ts = TimeShift::new(0.2);
    let t0 = world.settings.frame_time(1);
    let t1 = world.settings.frame_time(6); // past the ball's STEP key at 0.2 s
    let mut moved = 0;
    for x in seeds_at(&world, 1, 2000) {
        if let Ok((y, _)) = ts.perturb_to(&sv, &x, t1, &mut PathCounters::default()) {
            let (back, _) = ts.perturb_to(&sv, &y, t0, &mut PathCounters::default()).expect("reverse");
            assert!(close(&back, &x, 2e-4));
            moved += 1;
        }
        // Outside the rendered frames: rejected, never clamped.
        assert_eq!(ts.perturb_to(&sv, &x, world.settings.frame_time(7), &mut PathCounters::default()).unwrap_err(), Reject::OutOfSweep);
        assert_eq!(ts.perturb_to(&sv, &x, -1.0 / 30.0, &mut PathCounters::default()).unwrap_err(), Reject::OutOfSweep);
    }
    assert!(moved > 1000);

    // An object that shrinks to nothing: not rigid. Its vertices get the
    // area Jacobian; at zero scale the move is refused, never a wrong density.
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.7)));
    let light = b.material(Material::emitter("light", Rgb::splat(5.0)));
    let floor = b.mesh(shapes::quad("floor", Vec3::new(-2.0, 0.0, 2.0), Vec3::new(4.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -4.0), white));
    b.instance("floor", floor, AnimatedTransform::new(vec![sweep_scene::builder::scale_keys(&[0.0, 0.1], &[Vec3::ONE, Vec3::ZERO], Interpolation::Linear)]));
    let l = b.mesh(shapes::quad("light", Vec3::new(-0.5, 2.0, -0.5), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 1.0), light));
    b.instance("light", l, AnimatedTransform::identity());
    b.camera_look_at(Vec3::new(0.0, 1.5, 3.0), Vec3::ZERO, Vec3::Y, 0.6);
    let world = World::new(Arc::new(b.build()), settings(Integrator::PmcerTime, 16, 4, 1));
    assert!(world.effects.nonrigid_scale.enabled);
    let sv = FrameViews::new(&world);
    let (mut jac_seen, mut refused) = (false, 0);
    for x in seeds_at(&world, 0, 300) {
        if let Ok((_, j)) = ts.perturb_to(&sv, &x, world.settings.frame_time(1), &mut PathCounters::default()) {
            assert!(j.is_finite() && j > 0.0 && j < 1.0, "shrinking: area ratio in (0,1), got {j}");
            jac_seen = true;
        }
        match ts.perturb_to(&sv, &x, world.settings.frame_time(3), &mut PathCounters::default()) {
            Err(Reject::Degenerate) | Err(Reject::Miss) | Err(Reject::Occluded) | Err(Reject::OffFilm) => refused += 1,
            other => panic!("a vanished floor cannot hold a vertex: {:?}", other.map(|p| p.0.signature())),
        }
    }
    assert!(jac_seen && refused > 100);
    // And the render stays finite.
    let (acc, _, _) = render_frames(&world);
    assert!(acc.values().all(|b| b.non_finite_count() == 0));
}

#[test]
fn motion_blur_pmcer_time_matches_path_tracing() {
    // Shutter 1/60 s at 30 fps: paths live at continuous times inside open
    // shutters; time moves that land in a closed gap are rejected.
    let scene = Arc::new(animated_box_with(true, Interpolation::Linear, Vec3::new(-0.9, 1.4, 1.6)));
    let frames = 3;
    let reps = 16;
    let mut pt_r = Vec::new();
    let mut pm_r = Vec::new();
    for rep in 0..reps {
        let mut s = settings(Integrator::Pt, 16, frames, 700 + rep);
        s.shutter = 1.0 / 60.0;
        let w = World::new(scene.clone(), s.clone());
        assert!(w.effects.motion_blur.enabled);
        pt_r.push(render_frames(&w).0.values().map(|b| lum_blocks(b, 8)).collect::<Vec<_>>());
        s.integrator = Integrator::PmcerTime;
        s.seed = 1700 + rep;
        s.pmcer.n_equal = 100;
        let w = World::new(scene.clone(), s);
        pm_r.push(render_frames(&w).0.values().map(|b| lum_blocks(b, 8)).collect::<Vec<_>>());
    }
    // 3 frames × 5 blocks = 15 tests ⇒ |z| < 5.0 (family-wise 1e-3).
    for k in 0..frames as usize {
        for blk in 0..5 {
            let ms = |r: &Vec<Vec<Vec<f64>>>| {
                let v: Vec<f64> = r.iter().map(|x| x[k][blk]).collect();
                let m = v.iter().sum::<f64>() / v.len() as f64;
                let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
                (m, (var / v.len() as f64).sqrt())
            };
            let (a, b) = (ms(&pm_r), ms(&pt_r));
            let z = (a.0 - b.0) / (a.1 * a.1 + b.1 * b.1).sqrt().max(1e-12);
            assert!(z.abs() < 5.0, "frame {k} block {blk}: {:.4}±{:.4} vs {:.4}±{:.4} z={z:.2}", a.0, a.1, b.0, b.1);
        }
    }
}

// ------------------------------------------------------------ delta lights

/// A still room lit only by a point light that moves across it and a spot
/// that turns: nothing but the lights moves, so the time perturbation must
/// re-evaluate f through the lights alone.
fn lamp_lit_room() -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.7)));
    let red = b.material(Material::diffuse("red", Rgb::new(0.7, 0.1, 0.1)));
    let id = AnimatedTransform::identity;
    for (name, m) in [
        ("floor", shapes::quad("floor", Vec3::new(-1.0, 0.0, 1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -2.0), white)),
        ("back", shapes::quad("back", Vec3::new(-1.0, 0.0, -1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 2.0, 0.0), white)),
        ("left", shapes::quad("left", Vec3::new(-1.0, 0.0, 1.0), Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.0, 2.0, 0.0), red)),
        ("box", shapes::cuboid("box", Vec3::new(-0.2, 0.0, -0.4), Vec3::new(0.4, 0.8, 0.2), white)),
    ] {
        let mesh = b.mesh(m);
        b.instance(name, mesh, id());
    }
    let lamp = |kind, motion| sweep_scene::PunctualLight {
        name: "lamp".into(),
        kind,
        intensity: Rgb::splat(683.0 * 2.0),
        range: None,
        transform: AnimatedTransform::new(motion),
    };
    b.light(lamp(
        sweep_scene::LightKind::Point,
        vec![translate_keys(&[0.0, 0.2], &[Vec3::new(-0.6, 1.6, 0.3), Vec3::new(0.7, 1.3, 0.5)], Interpolation::Linear)],
    ));
    b.light(lamp(
        sweep_scene::LightKind::Spot { inner: 0.2, outer: 0.5 },
        vec![
            translate_keys(&[0.0], &[Vec3::new(0.6, 1.8, 0.9)], Interpolation::Linear),
            rotate_keys(
                &[0.0, 0.2],
                &[Quat::from_rotation_x(-1.0) * Quat::from_rotation_y(0.3), Quat::from_rotation_x(-0.8) * Quat::from_rotation_y(-0.4)],
                Interpolation::Linear,
            ),
        ],
    ));
    b.camera_look_at(Vec3::new(0.0, 1.0, 3.4), Vec3::new(0.0, 0.8, 0.0), Vec3::Y, 0.75);
    b.build()
}

#[test]
fn time_perturbation_carries_delta_lights_with_their_nodes() {
    let world = World::new(Arc::new(lamp_lit_room()), settings(Integrator::PmcerTime, 32, 6, 0));
    assert!(world.effects.light_motion.enabled && !world.effects.object_motion.enabled, "{:?}", world.effects);
    let sv = FrameViews::new(&world);
    let ts = TimeShift::new(0.1);
    let t0 = world.settings.frame_time(2);
    let mut moved = 0;
    for x in seeds_at(&world, 2, 1500) {
        let l = *x.v.last().unwrap();
        assert_eq!(l.kind, sweep_core::path::VertexKind::DeltaLight);
        let t1 = world.settings.frame_time(4);
        let Ok((y, jac)) = ts.perturb_to(&sv, &x, t1, &mut PathCounters::default()) else { continue };
        assert_eq!(jac, 1.0);
        // The light vertex is where its node is at t1.
        let want = world.scene.lights[l.prim as usize].frame(t1).0;
        assert!((y.v.last().unwrap().p - want).length() < 1e-5);
        let (back, _) = ts.perturb_to(&sv, &y, t0, &mut PathCounters::default()).expect("the reverse move must exist");
        assert!(close(&back, &x, 2e-4));
        let (px, py, pb) = (TimeShift::phi(&sv, &x), TimeShift::phi(&sv, &y), TimeShift::phi(&sv, &back));
        assert!((pb - px).abs() <= 1e-3 * px.max(1e-30));
        if px > 0.0 && py > 0.0 {
            let (l, r) = (px as f64 * (py / px).min(1.0) as f64, py as f64 * (pb / py).min(1.0) as f64);
            assert!((l - r).abs() <= 2e-3 * l.max(r));
        }
        moved += 1;
    }
    assert!(moved > 300, "moved {moved}");
    // A spot that turns in place: its paths keep every vertex, yet f
    // changes, so the acceptance ratio must be Φ(Y)/Φ(X), not 1.
    let mut rng = Stream::from_keys(&[8]);
    let mut turned = 0;
    for x in seeds_at(&world, 2, 8000).into_iter().filter(|x| x.v.last().unwrap().prim == 1) {
        let Ok(p) = ts.propose(&sv, &x, &mut rng, &mut PathCounters::default()) else { continue };
        let (px, py) = (TimeShift::phi(&sv, &x), TimeShift::phi(&sv, &p.path));
        if !(px > 0.0) {
            continue;
        }
        let want = py / px;
        assert!((p.ratio - want).abs() <= 1e-3 * want.max(1e-30), "ratio {} vs Φ(Y)/Φ(X) = {want}", p.ratio);
        if (want - 1.0).abs() > 0.01 {
            turned += 1;
        }
    }
    assert!(turned >= 15, "only {turned} spot paths changed f");
}

#[test]
fn pmcer_time_is_unbiased_with_a_moving_point_light_and_a_turning_spot() {
    // 3 frames × 5 blocks = 15 tests ⇒ |z| < 5.0 (family-wise 1e-3).
    assert_frames_agree(&Arc::new(lamp_lit_room()), 3, (300, 600), 5.0, |_| {});
}

/// The time perturbation's offset sampler through the one χ² harness: with
/// a shutter, Δ uniform on [−r, r] (density 1/2r, `IntervalDomain`); at a
/// zero shutter, whole frames ±1..n with n = round(r·fps), each of the 2n
/// offsets with probability 1/2n (`chi2_discrete`). A symmetric proposal is
/// what `TimeShift`'s acceptance assumes (algorithm.md §7.4, step 0).
#[test]
fn time_offsets_follow_their_density() {
    use sweep_sampling::chi2::{Chi2Test, Draw, IntervalDomain, chi2_discrete};
    let ts = TimeShift::new(0.165);
    let r = ts.radius_s as f64;
    let mut s = settings(Integrator::PmcerTime, 8, 12, 3);
    s.shutter = 0.01;
    let world = World::new(Arc::new(animated_box(false, Interpolation::Linear)), s);
    let sv = FrameViews::new(&world);
    // One row of cells: an interval has no second coordinate.
    Chi2Test::new("time offset, shutter 0.01 s", IntervalDomain { lo: -r, hi: r })
        .res(40, 1)
        .seed(17)
        .tests(2)
        .assert(|rng: &mut Stream| Some(Draw::new(ts.sample_offset(&sv, rng) as f64, 1.0 / (2.0 * r))), |_| 1.0 / (2.0 * r));

    let world = World::new(Arc::new(animated_box(false, Interpolation::Linear)), settings(Integrator::PmcerTime, 8, 12, 3));
    let sv = FrameViews::new(&world);
    let tl = world.settings.timeline();
    let n = tl.frames_within(ts.radius_s) as i64;
    assert_eq!(n, 5, "0.165 s at 30 fps");
    // Cells: offsets −n..=n without 0, in frames.
    let pmf: Vec<f64> = (-n..=n).map(|k| if k == 0 { 0.0 } else { 1.0 / (2 * n) as f64 }).collect();
    let fps = world.settings.fps as f64;
    let r = chi2_discrete("time offset, zero shutter", &pmf, 20_000, 18, 2, |rng| {
        let k = (ts.sample_offset(&sv, rng) as f64 * fps).round() as i64;
        (-n..=n).contains(&k).then(|| (k + n) as usize)
    });
    if let Err(e) = r {
        panic!("{e}");
    }
}
