//! PMC-ER-E against independent estimates: unbiasedness (z-tests on block
//! means over independent seeds), energy bookkeeping, reversibility of the
//! perturbations, zero-energy populations (their stationary distributions:
//! tests/chains.rs).

mod common;

use common::agree::*;
use common::close;
use std::sync::Arc;
use sweep_math::{Rgb, Vec3};
use sweep_core::path::Path;
use sweep_integrators::perturb::{Perturbation, caustic::Caustic, lens::Lens};
use sweep_integrators::pmcer::{self, alpha::AlphaTable};
use sweep_core::{IntegratorKind as Integrator, TaskKey, World};
use sweep_core::task::PathCounters;
use sweep_sampling::Stream;
use sweep_scene::{Material, Scene, SceneBuilder, shapes};

#[test]
fn pmcer_is_unbiased_on_a_diffuse_box() {
    let scene = Arc::new(diffuse_box());
    // Long chains (200 steps) so that a wrong stationary density would show
    // at the 4-pixel block scale; 17 tests ⇒ Bonferroni critical value 5.0
    // at a family-wise 1e-3 (t with 15 dof ≈ normal tail at this level × 1.3).
    let pt = replicas(&scene, Integrator::Pt, 16, 16, 4, |_| {});
    let pm = replicas(&scene, Integrator::Pmcer, 16, 16, 4, |s| s.pmcer.n_equal = 200);
    assert_agree("diffuse box", &pm, &pt, 5.0);
}

#[test]
fn pmcer_is_unbiased_with_glass_and_caustics() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let pt = replicas(&scene, Integrator::Pt, 16, 20, 4, |s| s.spp = 32);
    let pm = replicas(&scene, Integrator::Pmcer, 16, 20, 4, |s| s.pmcer.n_equal = 200);
    assert_agree("glass box", &pm, &pt, 5.0);
}

/// Almost all the light reaching the viewed floor comes through a glass
/// ball: a caustic spot inside the ball's shadow (the focus of a ball of
/// radius R and index 1.5 is 1.5R from its centre, near the floor).
fn caustic_spot() -> Scene {
    glass_ball_over_floor(48, 24, Vec3::new(0.0, 1.2, 2.2), Vec3::new(0.0, 0.0, 0.3), 0.5)
}

#[test]
fn pmcer_is_unbiased_where_almost_all_energy_is_one_caustic() {
    let scene = Arc::new(caustic_spot());
    // Caustics make path tracing heavy-tailed: the reference needs enough
    // samples that its replica variance is a fair error estimate (at 64 spp
    // it under-reports its own error by ~10% in the spot).
    let pt = replicas(&scene, Integrator::Pt, 16, 20, 4, |s| s.spp = 1024);
    let pm = replicas(&scene, Integrator::Pmcer, 16, 20, 4, |s| s.pmcer.n_equal = 200);
    assert_agree("caustic spot", &pm, &pt, 5.0);
}

#[test]
fn zero_energy_population_gives_a_black_frame() {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.7)));
    let m = b.mesh(shapes::cuboid("room", Vec3::splat(-1.0), Vec3::splat(1.0), white));
    b.instance("room", m, sweep_math::AnimatedTransform::identity());
    b.camera_look_at(Vec3::ZERO, Vec3::new(0.0, 0.0, -1.0), Vec3::Y, 0.8);
    let world = World::new(Arc::new(b.build()), settings(Integrator::Pmcer, 8, 1));
    let (r, st) = task_with_stats(&world, TaskKey { iteration: 0, frame: 0 });
    assert_eq!(pmcer::preprocess::run(&world).e_tilde, 0.0);
    assert!(r.buffer.px.iter().all(|p| *p == [0.0; 3]));
    assert_eq!(st.chains, 0);
}

#[test]
fn deposited_energy_equals_seed_energy() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    // The paper's Ẽ (chain energy 1): enough chains at 16² for the
    // bookkeeping to be tested on them (levers.rs tests the default's).
    let mut s = settings(Integrator::Pmcer, 16, 3);
    s.pmcer.chain_energy = 1.0;
    let world = World::new(scene, s);
    let (_, st) = task_with_stats(&world, TaskKey { iteration: 0, frame: 0 });
    assert!(st.seeds > 100 && st.chains > 100, "{st:?}");
    assert_deposits_match_seed_energy(&world, &st);
}

/// The caustic regeneration pool (S_caustics, algorithm.md §8.3 (a)) keeps
/// the estimate unbiased where almost all energy is one caustic: the same
/// reference, the same 17 tests and critical value as
/// `pmcer_is_unbiased_where_almost_all_energy_is_one_caustic`.
#[test]
fn caustic_pool_is_unbiased_on_the_caustic_spot() {
    let scene = Arc::new(caustic_spot());
    let pt = replicas(&scene, Integrator::Pt, 16, 20, 4, |s| s.spp = 1024);
    let pm = replicas(&scene, Integrator::Pmcer, 16, 20, 4, |s| {
        s.pmcer.n_equal = 200;
        s.pmcer.s_caustics = 1.25;
    });
    assert_agree("caustic spot, S_caustics = 1.25", &pm, &pt, 5.0);
}

/// With the pool, deposits still equal Σ R·E over all seeds kept, and the
/// pool traced exactly Σ_j round(S·n_kj) extra positions.
#[test]
fn caustic_pool_keeps_the_energy_bookkeeping() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let mut s = settings(Integrator::Pmcer, 16, 3);
    s.pmcer.s_caustics = 1.25;
    let world = World::new(scene, s);
    let (_, st) = task_with_stats(&world, TaskKey { iteration: 0, frame: 0 });
    assert!(pmcer::preprocess::run(&world).frames[0].r_c2g > 0.0);
    // n_kj = N_uniform = 4 (no variance positions): s_kj = round(1.25·4) = 5.
    assert_eq!(st.caustic_pool_positions, 16 * 16 * 5);
    assert!(st.caustic_pool_seeds > 20, "{st:?}");
    assert_deposits_match_seed_energy(&world, &st);
}

/// "Simulate only the effects a scene calls for": a diffuse-only scene has
/// no caustics, so S_caustics > 0 traces nothing extra and the task is the
/// S_caustics = 0 task byte for byte.
#[test]
fn caustic_pool_is_skipped_without_specular_surfaces() {
    let scene = Arc::new(diffuse_box());
    let key = TaskKey { iteration: 0, frame: 0 };
    let mut s = settings(Integrator::Pmcer, 16, 4);
    s.pmcer.chain_energy = 1.0; // enough chains (over 100) to compare
    let (r0, st0) = task_with_stats(&World::new(scene.clone(), s.clone()), key);
    s.pmcer.s_caustics = 1.0;
    let w1 = World::new(scene, s);
    assert!(!w1.effects.specular.enabled);
    let (r1, st1) = task_with_stats(&w1, key);
    assert_eq!(st1.caustic_pool_positions, 0);
    assert_eq!(st1.caustic_pool_seeds, 0);
    assert!(st0.chains > 100);
    assert_eq!(st0, st1);
    assert_eq!(r0.buffer.px, r1.buffer.px);
}

/// Seed paths of a frame, for perturbation tests.
fn seed_paths(world: &World, n: usize) -> Vec<Path> {
    let view = world.view((0.0, 0.0));
    common::trace_seed_paths(world, &view, 0.0, n, 200_000, &[77], 78)
}

/// The lens move is an involution of its own map: re-tracing Y through X's
/// image point gives X back, with the same configuration. Its stationary
/// distribution is tested through the chain step in tests/chains.rs.
#[test]
fn lens_perturbation_is_reversible() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let world = World::new(scene, settings(Integrator::Pmcer, 64, 0));
    let view = world.view((0.0, 0.0));
    let lens = Lens::new(10.0);
    let mut rng = Stream::from_keys(&[5]);
    let (mut tried, mut moved) = (0, 0);
    for x in seed_paths(&world, 3000).iter().filter(|p| lens.applies(p)) {
        tried += 1;
        let d = [rng.next_f32() * 6.0 - 3.0, rng.next_f32() * 6.0 - 3.0];
        let Ok(y) = lens.perturb_to(&view, x, [x.pixel[0] + d[0], x.pixel[1] + d[1]], &mut PathCounters::default()) else { continue };
        moved += 1;
        assert_eq!(y.signature(), x.signature(), "configuration must be preserved");
        let back = lens.perturb_to(&view, &y, x.pixel, &mut PathCounters::default()).expect("the reverse move must exist");
        assert!(close(&back, x, 1e-4), "{} -> {} -> {}", x.signature(), y.signature(), back.signature());
    }
    assert!(tried > 500 && moved > tried / 2, "tried {tried} moved {moved}");
}

/// A caustic proposal's reverse direction re-traces Y back to X (the
/// stationary distribution: tests/chains.rs).
#[test]
fn caustic_perturbation_is_reversible() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let world = World::new(scene, settings(Integrator::Pmcer, 64, 0));
    let view = world.view((0.0, 0.0));
    let sv = sweep_core::world::FrameViews::new(&world);
    let ca = Caustic::new(10.0);
    let mut rng = Stream::from_keys(&[6]);
    let caustics: Vec<Path> = seed_paths(&world, 40_000).into_iter().filter(|p| ca.applies(p)).take(400).collect();
    assert!(caustics.len() > 50, "only {} caustic seeds", caustics.len());
    let mut moved = 0;
    for x in &caustics {
        let j = Caustic::anchor(x).unwrap();
        let w = (x.v[j - 1].p - x.v[j].p).normalize();
        let Ok(y) = ca.propose(&sv, x, &mut rng, &mut PathCounters::default()) else { continue };
        moved += 1;
        assert_eq!(y.path.signature(), x.signature());
        let back = ca.perturb_to(&view, &y.path, w, &mut PathCounters::default()).expect("the reverse move must exist");
        assert!(close(&back, x, 2e-3), "{:?} vs {:?}", back.v[1].p, x.v[1].p);
    }
    assert!(moved > caustics.len() / 4, "moved {moved} of {}", caustics.len());
}

/// An independent check of the caustic perturbation's density: Φ must be
/// f in the measure dA(X)·dω(X) — the path tracer's own f (in its measure
/// du·dω₁₂: lum(colour)·|n_s·ω₁₂|/π) times the Jacobian |∂(u, ω₁₂)/∂(A, ω)|
/// of the map from the light-side anchor to the image, computed here by
/// finite differences of real ray casts. Their ratio must be one constant
/// (the η² factors of the lobe sequence) for every path of a signature.
#[test]
fn caustic_phi_equals_path_tracer_f_times_numerical_jacobian() {
    use sweep_math::{Frame, Vec3A};
    use sweep_core::path::Vertex;
    use sweep_integrators::perturb::chain;
    let scene = Arc::new(caustic_spot());
    let world = World::new(scene, settings(Integrator::Pmcer, 64, 0));
    let view = world.view((0.0, 0.0));
    let paths: Vec<Path> = seed_paths(&world, 60_000).into_iter().filter(|p| p.signature() == "EDTTL").take(40).collect();
    assert!(paths.len() >= 20, "only {} EDTTL paths", paths.len());
    let mut ratios = Vec::new();
    for z in &paths {
        let j = Caustic::anchor(z).unwrap();
        let xj = z.v[j];
        let w0 = (z.v[j - 1].p - xj.p).normalize();
        let fl = Frame::from_z(xj.ng);
        let fw = Frame::from_z(w0);
        let w12_0 = (z.v[2].p - z.v[1].p).normalize();
        let f12 = Frame::from_z(w12_0);
        let template: Vec<Vertex> = z.v[2..j].iter().rev().copied().collect();
        // (u, ω₁₂ in the tangent plane of the base ω₁₂) for anchor offset a and direction offset d.
        let eval = |a: [f32; 2], d: [f32; 2]| -> Option<[f64; 4]> {
            let mut from = xj;
            from.p = xj.p + fl.x * a[0] + fl.y * a[1];
            let dir = (w0 + fw.x * d[0] + fw.y * d[1]).normalize();
            let (spec, sp, _) = chain::retrace(&view, &from, dir, 0.0, &template, &mut PathCounters::default()).ok()?;
            let pr = world.camera.project(sp.p, 0.0)?;
            let w12 = (spec.last()?.p - sp.p).normalize();
            Some([pr.pixel[0] as f64, pr.pixel[1] as f64, w12.dot(f12.x) as f64, w12.dot(f12.y) as f64])
        };
        let h = 2e-4f32;
        let mut jac = [[0.0f64; 4]; 4];
        let mut ok = true;
        for c in 0..4 {
            let mut a = [[0.0f32; 2]; 2];
            let mut d = [[0.0f32; 2]; 2];
            if c < 2 {
                a[0][c] = h;
                a[1][c] = -h;
            } else {
                d[0][c - 2] = h;
                d[1][c - 2] = -h;
            }
            match (eval(a[0], d[0]), eval(a[1], d[1])) {
                (Some(p), Some(m)) => {
                    for r in 0..4 {
                        jac[r][c] = (p[r] - m[r]) / (2.0 * h as f64);
                    }
                }
                _ => ok = false,
            }
        }
        if !ok {
            continue;
        }
        let det = det4(jac).abs();
        let y1 = &z.v[1];
        let f_pt = z.color(&world.scene).luminance() as f64 * y1.ns.dot(w12_0).abs() as f64;
        let phi = Caustic::phi(&view, z, j) as f64;
        ratios.push(phi / (f_pt * det));
        let _ = Vec3A::ZERO;
    }
    assert!(ratios.len() >= 15, "only {} finite-difference Jacobians", ratios.len());
    ratios.sort_by(f64::total_cmp);
    let med = ratios[ratios.len() / 2];
    let spread: Vec<f64> = ratios.iter().map(|r| r / med).collect();
    // Finite differences in f32 at h = 2e-4 are good to about a percent; a
    // missing cosine or camera term would spread the ratios by tens of percent.
    let bad: Vec<&f64> = spread.iter().filter(|r| (**r - 1.0).abs() > 0.05).collect();
    assert!(bad.len() * 10 <= spread.len(), "Φ/(f·|J|) not constant: {spread:?}");
}

fn det4(m: [[f64; 4]; 4]) -> f64 {
    let mut a = m;
    let mut det = 1.0;
    for c in 0..4 {
        let p = (c..4).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs())).unwrap();
        if a[p][c] == 0.0 {
            return 0.0;
        }
        if p != c {
            a.swap(p, c);
            det = -det;
        }
        det *= a[c][c];
        for r in c + 1..4 {
            let f = a[r][c] / a[c][c];
            for k in c..4 {
                a[r][k] -= f * a[c][k];
            }
        }
    }
    det
}

/// A hand-made, deliberately skewed α table: tiles of `tile` px in a
/// checkerboard; on "even" tiles kernel `h` gets weight `hi`, elsewhere
/// `lo`, every other kernel 1 − that weight shared equally.
fn skewed_table(world: &World, tile: u32, h: usize, hi: f32, lo: f32) -> AlphaTable {
    let names: Vec<String> = pmcer::kernels(world).iter().map(|k| k.name()).collect();
    let k = names.len();
    let s = &world.settings;
    let (tx, ty) = (s.width.div_ceil(tile), s.height.div_ceil(tile));
    let mut w = Vec::new();
    for t in 0..tx * ty {
        let even = ((t % tx) + (t / tx)) % 2 == 0;
        let main = if even { hi } else { lo };
        for i in 0..k {
            w.push(if i == h { main } else { (1.0 - main) / (k - 1) as f32 });
        }
    }
    AlphaTable {
        names,
        tile,
        tiles_x: tx,
        tiles_y: ty,
        first_frame: s.first_frame,
        weights: vec![w; s.frames().len()],
        pilot_n: vec![0; k],
        pilot_sum: vec![0.0; k],
        omit_ratio: false,
    }
}

// The mixture's stationary distribution with a state-dependent α (and the
// literal acceptance's failure) is tested through the chain step in
// tests/chains.rs (`adaptive_mixture_keeps_the_distribution_only_with_the_alpha_ratio`).

/// Unbiasedness with a state-dependent α (algorithm.md §3.4 (ii), §6
/// "strict"): a checkerboard of 4-px tiles where lens_50px has weight 0.9
/// or 0.1, so chains constantly cross tiles of very different α. With the
/// MH correction α_h(Y')/α_h(Y), pmcer agrees with pt on every block (the
/// diffuse box test's 17 tests and critical value). The literal variant
/// without the correction is biased, and the test checks that it fails.
#[test]
fn skewed_alpha_table_is_unbiased_and_the_literal_variant_is_not() {
    let scene = Arc::new(diffuse_box());
    let install = |omit: bool| {
        move |w: &World| {
            let mut p = pmcer::preprocess::run(w);
            let h = pmcer::kernels(w).iter().position(|k| k.name() == "lens_50px").unwrap();
            p.alpha = skewed_table(w, 4, h, 0.9, 0.1);
            p.alpha.omit_ratio = omit;
            Arc::new(pmcer::Pmcer::with_preprocess(w.settings.integrator, p)) as Arc<dyn sweep_core::Integrator>
        }
    };
    let pt = replicas(&scene, Integrator::Pt, 16, 16, 4, |_| {});
    // `chains`: with direct lighting separate the skewed chains carry only
    // the indirect fifth of the energy, and the literal variant's bias
    // falls below what 16 replicas can see.
    let tweak = |s: &mut sweep_core::RenderSettings| {
        s.pmcer.n_equal = 200;
        s.pmcer.direct = sweep_core::DirectMode::Chains;
    };
    let pm = replicas_with(&scene, Integrator::Pmcer, 16, 16, 4, tweak, install(false));
    assert_agree("skewed α", &pm, &pt, 5.0);
    let lit = replicas_with(&scene, Integrator::Pmcer, 16, 16, 4, tweak, install(true));
    let z = z_values(&lit, &pt);
    if std::env::var("SWEEP_TEST_VERBOSE").is_ok() {
        eprintln!("literal variant z: {z:.2?}");
    }
    let worst = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(worst >= 5.0, "the literal variant should be visibly biased, max |z| = {worst:.2}");
}

/// The adaptive table learned in the preprocess: on a scene where the
/// kernels' acceptances differ it is not uniform, and it is finite and
/// positive everywhere; on a black scene it is uniform and NaN-free.
#[test]
fn adaptive_alpha_table_is_learned_finite_and_positive() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let world = World::new(scene, settings(Integrator::Pmcer, 32, 0));
    let pre = pmcer::preprocess::run(&world);
    let t = &pre.alpha;
    assert!(!t.is_uniform());
    assert!(t.weights.iter().flatten().all(|w| w.is_finite() && *w > 0.0));
    let sum = pre.alpha_summary();
    let acc = &sum.pilot_acceptance;
    let (a5, a50) = (acc["lens_5px"], acc["lens_50px"]);
    // ~ 4096 pilots share 6 kernels: SE of a mean acceptance < 0.02.
    assert!(a5 - a50 > 0.1, "lens acceptances 5px {a5} vs 50px {a50}");
    let ma = &sum.mean_alpha;
    assert!(ma["lens_5px"] > ma["lens_50px"], "{ma:?}");
    assert!((ma.values().sum::<f64>() - 1.0).abs() < 1e-4, "{ma:?}");
    // A 32-px image is one tile and one frame: each weight is ε + the
    // kernel's mean pilot acceptance (§6), so the table is as skewed as the
    // kernels' acceptances are (here lens_5px/lens_50px ≈ 1.35).
    assert_eq!(t.weights.len(), 1);
    assert_eq!(t.weights[0].len(), t.names.len());
    for (h, name) in t.names.iter().enumerate() {
        let want = (pmcer::alpha::EPSILON + acc[name]) as f32;
        assert!((t.weights[0][h] - want).abs() <= 1e-6, "{name}: {} vs {want}", t.weights[0][h]);
    }
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.7)));
    let m = b.mesh(shapes::cuboid("room", Vec3::splat(-1.0), Vec3::splat(1.0), white));
    b.instance("room", m, sweep_math::AnimatedTransform::identity());
    b.camera_look_at(Vec3::ZERO, Vec3::new(0.0, 0.0, -1.0), Vec3::Y, 0.8);
    let black = World::new(Arc::new(b.build()), settings(Integrator::Pmcer, 8, 1));
    let pre = pmcer::preprocess::run(&black);
    let t = &pre.alpha;
    assert!(t.is_uniform());
    let sum = pre.alpha_summary();
    assert!(!sum.adaptive);
    assert!(sum.mean_alpha.values().chain(sum.pilot_acceptance.values()).all(|v| v.is_finite()), "{sum:?}");
}

/// TaskStats::rays counts the perturbations' rays too: the same task with
/// every perturbation off traces the same seeds (same pool, same streams)
/// and so only the path tracer's rays; with them on, each proposal that got
/// past the off-film test traced at least one more ray.
#[test]
fn task_rays_include_perturbation_rays() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let key = TaskKey { iteration: 0, frame: 0 };
    let mut s = settings(Integrator::Pmcer, 16, 2);
    let (r1, st1) = task_with_stats(&World::new(scene.clone(), s.clone()), key);
    s.pmcer.lens = false;
    s.pmcer.caustic = false;
    let (r0, st0) = task_with_stats(&World::new(scene, s), key);
    assert_eq!(st0.proposed.values().sum::<u64>(), 0);
    assert_eq!(r0.stats.samples, r1.stats.samples);
    let proposed: u64 = st1.proposed.values().sum();
    let off = st1.rejected.get(&sweep_integrators::perturb::Reject::OffFilm).copied().unwrap_or(0);
    assert!(proposed > 1000);
    assert!(r1.stats.rays >= r0.stats.rays + proposed - off, "rays {} vs {} + {proposed} − {off}", r1.stats.rays, r0.stats.rays);
}

// ------------------------------------------------------------ delta lights

fn punctual(kind: sweep_scene::LightKind, watts_per_sr: f32, at: Vec3, rotation: sweep_math::Quat) -> sweep_scene::PunctualLight {
    sweep_scene::PunctualLight {
        name: "lamp".into(),
        kind,
        // Blender's units: 683 cd per W/sr.
        intensity: Rgb::splat(683.0 * watts_per_sr),
        range: None,
        transform: sweep_math::AnimatedTransform::new(vec![sweep_scene::builder::trs(at, rotation, Vec3::ONE)]),
    }
}

/// The diffuse box lit by a point light under the ceiling and a spot aimed
/// at the box from the front left (no area light): every seed path ends on
/// a delta light, so the lens perturbation runs with Φ = lum·|n_s·ω|/r².
fn point_lit_box() -> Scene {
    let mut b = common::agree::room();
    b.light(punctual(sweep_scene::LightKind::Point, 1.5, Vec3::new(0.1, 1.7, 0.2), sweep_math::Quat::IDENTITY));
    let aim = sweep_scene::builder::look_at_rotation(Vec3::new(-0.7, 1.2, 0.8), Vec3::new(0.1, 0.3, -0.1), Vec3::Y);
    b.light(punctual(sweep_scene::LightKind::Spot { inner: 0.25, outer: 0.45 }, 3.0, Vec3::new(-0.7, 1.2, 0.8), aim));
    b.camera_look_at(Vec3::new(0.0, 1.0, 3.5), Vec3::new(0.0, 1.0, 0.0), Vec3::Y, 0.7);
    b.build()
}

#[test]
fn pmcer_is_unbiased_with_point_and_spot_lights() {
    let scene = Arc::new(point_lit_box());
    // As for the diffuse box: 200-step chains, 17 tests ⇒ |z| < 5.0.
    let pt = replicas(&scene, Integrator::Pt, 16, 16, 4, |_| {});
    let pm = replicas(&scene, Integrator::Pmcer, 16, 16, 4, |s| s.pmcer.n_equal = 200);
    assert_agree("point-lit box", &pm, &pt, 5.0);
}

/// Lens moves of paths that end on a point or spot light: reversible, the
/// light stays, and Φ is the path tracer's integrand (an independent
/// formula; the chain's stationary distribution with a point light is in
/// tests/chains.rs).
#[test]
fn lens_perturbation_is_reversible_on_delta_light_paths_and_phi_is_the_integrand() {
    let world = World::new(Arc::new(point_lit_box()), settings(Integrator::Pmcer, 64, 0));
    let view = world.view((0.0, 0.0));
    let lens = Lens::new(10.0);
    let mut rng = Stream::from_keys(&[6]);
    let (mut tried, mut moved) = (0, 0);
    for x in seed_paths(&world, 3000).iter().filter(|p| lens.applies(p)) {
        assert_eq!(x.v.last().unwrap().kind, sweep_core::path::VertexKind::DeltaLight);
        tried += 1;
        let d = [rng.next_f32() * 6.0 - 3.0, rng.next_f32() * 6.0 - 3.0];
        let Ok(y) = lens.perturb_to(&view, x, [x.pixel[0] + d[0], x.pixel[1] + d[1]], &mut PathCounters::default()) else { continue };
        moved += 1;
        assert_eq!(y.signature(), x.signature());
        // The light vertex does not move.
        assert_eq!(y.v.last().unwrap().p, x.v.last().unwrap().p);
        let back = lens.perturb_to(&view, &y, x.pixel, &mut PathCounters::default()).expect("the reverse move must exist");
        assert!(close(&back, x, 1e-4));
        let c = x.first_connectable().unwrap();
        let (px, py) = (Lens::phi(&view, x, c), Lens::phi(&view, &y, c));
        // Φ is the path tracer's integrand in the image-plane measure:
        // lum(ρ/π ⊙ I(ω)) · |n·ω| / r² for a one-bounce path.
        if c == 1 && x.len() == 3 {
            let (a, l) = (&x.v[1], &x.v[2]);
            let w = (l.p - a.p).normalize();
            let i_w = sweep_shading::lights::punctual_toward(&world.scene, l.prim, x.time, a.p).0;
            let albedo = match &world.scene.material_of(a.instance).kind {
                sweep_scene::MaterialKind::Diffuse { albedo } => *albedo,
                _ => unreachable!(),
            };
            let want = (albedo * i_w).luminance() * a.ns.dot(w).abs() / (l.p - a.p).length_squared();
            assert!((px - want).abs() <= 1e-4 * want.max(1e-30), "{px} vs {want}");
        }
        assert!(py >= 0.0 && py.is_finite());
    }
    assert!(tried > 500 && moved > tried / 2, "tried {tried} moved {moved}");
}

/// An open floor with a block under a sun: every seed path ends on the
/// directional light, which the lens perturbation rejects (the chains stay
/// at their seeds): still unbiased, and the rejections are counted.
#[test]
fn pmcer_is_unbiased_under_a_directional_light_by_rejection() {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.7)));
    let red = b.material(Material::diffuse("red", Rgb::new(0.7, 0.1, 0.1)));
    let id = sweep_math::AnimatedTransform::identity;
    let f = b.mesh(shapes::quad("floor", Vec3::new(-3.0, 0.0, 3.0), Vec3::new(6.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -6.0), white));
    b.instance("floor", f, id());
    let c = b.mesh(shapes::cuboid("block", Vec3::new(-0.4, 0.0, -0.4), Vec3::new(0.4, 0.7, 0.4), red));
    b.instance("block", c, id());
    let sun = sweep_math::Quat::from_rotation_z(0.5) * sweep_math::Quat::from_rotation_x(-1.2);
    b.light(punctual(sweep_scene::LightKind::Directional, 2.0, Vec3::new(0.0, 5.0, 0.0), sun));
    b.camera_look_at(Vec3::new(0.0, 2.0, 3.0), Vec3::new(0.0, 0.3, 0.0), Vec3::Y, 0.8);
    let scene = Arc::new(b.build());
    let world = World::new(scene.clone(), settings(Integrator::Pmcer, 16, 1));
    let (_, st) = task_with_stats(&world, TaskKey { iteration: 0, frame: 0 });
    let rejected = st.rejected.get(&sweep_integrators::perturb::Reject::DirectionalLight).copied().unwrap_or(0);
    assert!(rejected > 0 && st.accepted.values().sum::<u64>() == 0, "{st:?}");
    let pt = replicas(&scene, Integrator::Pt, 16, 16, 4, |_| {});
    let pm = replicas(&scene, Integrator::Pmcer, 16, 16, 4, |s| s.pmcer.n_equal = 50);
    assert_agree("sunlit block", &pm, &pt, 5.0);
}

/// Light-traced caustics (pmcer/light_caustics.rs) in the whole estimator:
/// their seeds and chains in place of the path tracer's caustic seeds stay
/// unbiased where almost all the energy is one caustic — the reference,
/// the 17 tests and the critical value of
/// `pmcer_is_unbiased_where_almost_all_energy_is_one_caustic`. The class
/// itself against the path tracer: tests/light_caustics.rs.
#[test]
fn light_traced_caustics_are_unbiased_on_the_caustic_spot() {
    let scene = Arc::new(caustic_spot());
    let pt = replicas(&scene, Integrator::Pt, 16, 20, 4, |s| s.spp = 1024);
    let pm = replicas(&scene, Integrator::Pmcer, 16, 20, 4, |s| {
        s.pmcer.n_equal = 200;
        s.pmcer.light_caustics = 1.0;
    });
    assert_agree("caustic spot, light-traced caustics", &pm, &pt, 5.0);
}

/// With light-traced caustics the deposits still equal Σ R·E over all
/// seeds, the task traced exactly round(λ·N_uniform·W·H) light paths, and
/// they found far more of the class than the path tracer's seeds they
/// replaced (what makes them worth their rays).
#[test]
fn light_traced_caustics_keep_the_energy_bookkeeping() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let mut s = settings(Integrator::Pmcer, 16, 3);
    s.pmcer.light_caustics = 1.0;
    let world = World::new(scene, s);
    let (_, st) = task_with_stats(&world, TaskKey { iteration: 0, frame: 0 });
    assert_eq!(st.light_paths, 16 * 16 * 4);
    assert!(st.light_seeds > 10 * st.light_replaced.max(1), "{st:?}");
    assert_deposits_match_seed_energy(&world, &st);
}

/// "Simulate only the effects a scene calls for": with nothing specular
/// there is no class to trace, so λ > 0 traces no light path and the task
/// is the λ = 0 task byte for byte.
#[test]
fn light_traced_caustics_are_skipped_without_specular_surfaces() {
    let scene = Arc::new(diffuse_box());
    let key = TaskKey { iteration: 0, frame: 0 };
    let mut s = settings(Integrator::Pmcer, 16, 4);
    let (r0, st0) = task_with_stats(&World::new(scene.clone(), s.clone()), key);
    s.pmcer.light_caustics = 1.0;
    let (r1, st1) = task_with_stats(&World::new(scene, s), key);
    assert_eq!(st1.light_paths, 0);
    assert_eq!(st0, st1);
    assert_eq!(r0.buffer.px, r1.buffer.px);
}
