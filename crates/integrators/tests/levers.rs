//! The levers of algorithm.md §15 that make the chains pay, each against an
//! independent estimate (the path tracer) with the z-test helpers and
//! critical values of tests/pmcer.rs, plus their energy bookkeeping.

#[allow(dead_code)] // the perturbation helpers are not used here
mod common;

use common::agree::*;
use std::sync::Arc;
use sweep_core::{DirectMode, IntegratorKind as Integrator, RadiiUnit, RenderSettings, TaskKey, World};
use sweep_integrators::pmcer;
use sweep_math::Rgb;

/// §15.2 on a scene where direct lighting is most of the image: the same
/// 17 tests (16 blocks + the whole image) and Bonferroni critical value as
/// `pmcer_is_unbiased_on_a_diffuse_box`.
#[test]
fn direct_separate_is_unbiased_on_a_diffuse_box() {
    let scene = Arc::new(diffuse_box());
    let pt = replicas(&scene, Integrator::Pt, 16, 16, 4, |_| {});
    let pm = replicas(&scene, Integrator::Pmcer, 16, 16, 4, |s| {
        s.pmcer.n_equal = 200;
        s.pmcer.direct = DirectMode::Separate;
    });
    assert_agree("diffuse box, direct separate", &pm, &pt, 5.0);
}

/// §15.2 with glass and caustics: the rest class (through glass, caustics,
/// indirect) keeps its chains; as `pmcer_is_unbiased_with_glass_and_caustics`.
#[test]
fn direct_separate_is_unbiased_with_glass_and_caustics() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let pt = replicas(&scene, Integrator::Pt, 16, 20, 4, |s| s.spp = 32);
    let pm = replicas(&scene, Integrator::Pmcer, 16, 20, 4, |s| {
        s.pmcer.n_equal = 200;
        s.pmcer.direct = DirectMode::Separate;
    });
    assert_agree("glass box, direct separate", &pm, &pt, 5.0);
}

/// `non-specular` (§15.2 with the larger class: every path without a
/// specular vertex deposits its own estimate): the chains keep only
/// caustics and what the glass shows, and the estimate still agrees with
/// the path tracer on the glass box, for path-space and pss chains.
#[test]
fn direct_non_specular_is_unbiased_with_glass_and_caustics() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let pt = replicas(&scene, Integrator::Pt, 16, 20, 4, |s| s.spp = 32);
    for kernels in [sweep_core::KernelSpace::Path, sweep_core::KernelSpace::Pss] {
        let pm = replicas(&scene, Integrator::Pmcer, 16, 20, 4, |s| {
            s.pmcer.n_equal = 200;
            s.pmcer.direct = DirectMode::NonSpecular;
            s.pmcer.kernels = kernels;
        });
        assert_agree(&format!("glass box, direct non-specular, {} kernels", kernels.name()), &pm, &pt, 5.0);
    }
}

/// On a scene with nothing specular, `non-specular` runs no chain at all
/// (every seed is its own estimate: the path tracer), and the image still
/// holds every seed's energy; on the glass box it runs fewer chains than
/// `separate`, all of them on paths with a specular vertex.
#[test]
fn direct_non_specular_runs_chains_only_where_something_is_specular() {
    let key = TaskKey { iteration: 0, frame: 0 };
    let mut s = settings(Integrator::Pmcer, 16, 3);
    s.pmcer.direct = DirectMode::NonSpecular;
    let world = World::new(Arc::new(diffuse_box()), s.clone());
    let (_, st) = task_with_stats(&world, key);
    assert_eq!(st.chains, 0, "{st:?}");
    assert!(st.direct_seeds == st.seeds && st.seeds > 100, "{st:?}");
    assert_deposits_match_seed_energy(&world, &st);
    // No chain can run, so the preprocess spends nothing on α pilots; with
    // `separate` on the same box it does (its E D D+ L seeds run chains).
    let pilots = |w: &World| sweep_integrators::pmcer::preprocess::run(w).alpha_summary().pilot_proposals.values().sum::<u64>();
    assert_eq!(pilots(&world), 0);
    let separate = World::new(Arc::new(diffuse_box()), RenderSettings { pmcer: sweep_core::PmcerSettings { direct: DirectMode::Separate, ..s.pmcer.clone() }, ..s.clone() });
    assert!(pilots(&separate) > 100);

    let glass = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let (_, ns) = task_with_stats(&World::new(glass.clone(), s.clone()), key);
    s.pmcer.direct = DirectMode::Separate;
    let (_, sep) = task_with_stats(&World::new(glass, s), key);
    assert_eq!(ns.seeds, sep.seeds, "the same positions give the same seeds");
    assert!(ns.chains > 0 && ns.chains < sep.chains, "{} chains, {} with separate", ns.chains, sep.chains);
    assert!(ns.direct_seeds > sep.direct_seeds);
}

/// With `separate`, the image holds the chains' deposits plus the direct
/// seeds' own estimates, and together they equal Σ R·E over all seeds:
/// within 4 standard errors of the fractional-remainder chains (each seed
/// resolves at most two Bernoulli chains of energy R·Ẽ, variance ≤ (R·Ẽ)²/4,
/// R ≤ 1/N_uniform; direct seeds have none). Direct seeds run no chains:
/// the task runs fewer chains than with `chains`, and `chains` has no
/// direct seeds.
#[test]
fn direct_separate_keeps_the_energy_bookkeeping() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let key = TaskKey {
        iteration: 0,
        frame: 0,
    };
    let mut s = settings(Integrator::Pmcer, 16, 3);
    // The paper's Ẽ (κ = 1), so that the task runs enough chains (over a
    // hundred at 16²) for the bookkeeping to be tested on them.
    s.pmcer.chain_energy = 1.0;
    s.pmcer.direct = DirectMode::Chains;
    let (_, st_chains) = task_with_stats(&World::new(scene.clone(), s.clone()), key);
    s.pmcer.direct = DirectMode::Separate;
    let world = World::new(scene, s);
    let (r, st) = task_with_stats(&world, key);
    assert_eq!(st_chains.direct_seeds, 0);
    assert_eq!(
        st.seeds, st_chains.seeds,
        "the same positions give the same seeds"
    );
    assert!(
        st.direct_seeds > 100 && st.direct_energy > 0.1 * st.seed_energy,
        "{st:?}"
    );
    assert!(
        st.chains < st_chains.chains && st.chains > 100,
        "{} chains, {} with chains",
        st.chains,
        st_chains.chains
    );
    assert_deposits_match_seed_energy(&world, &st);
    let total = st.deposited + st.direct_energy;
    // Every deposit landed in the frame: Σ lum(pixel) = deposited + direct
    // (each deposit is e·c with lum c = 1; f64 accumulation).
    let image: f64 = r
        .buffer
        .px
        .iter()
        .map(|p| Rgb::new(p[0] as f32, p[1] as f32, p[2] as f32).luminance() as f64)
        .sum();
    assert!(
        (image - total).abs() < 1e-4 * total,
        "image {image} vs deposits {total}"
    );
}

/// §15.3 where seeds have E ≫ Ẽ: the diffuse box lit by a light of 1/9
/// the area and 9× the radiance, seen by the camera at a grazing angle (at
/// 16² it covers about 0.4 of a pixel: the [Eye, Light] seeds that land on
/// it carry E of hundreds of Ẽ). With C = 8 the estimate agrees with the path tracer (the same 17
/// tests and critical value as `pmcer_is_unbiased_on_a_diffuse_box`), and
/// no seed runs more than C chains, so none more than C·N_equal steps.
#[test]
fn capped_chains_are_unbiased_with_a_tiny_bright_light() {
    let scene = Arc::new(box_with_light(0.1, 12.0 * 9.0));
    let pt = replicas(&scene, Integrator::Pt, 16, 16, 4, |_| {});
    // `chains`: the seeds of E ≫ Ẽ here are the light seen directly, which
    // `separate` (the default) deposits without chains.
    let pm = replicas(&scene, Integrator::Pmcer, 16, 16, 4, |s| {
        s.pmcer.n_equal = 200;
        s.pmcer.max_chains = 8;
        s.pmcer.direct = DirectMode::Chains;
    });
    assert_agree("tiny bright light, C = 8", &pm, &pt, 5.0);

    let key = TaskKey { iteration: 0, frame: 0 };
    let mut s = settings(Integrator::Pmcer, 16, 5);
    // 16 positions per pixel, so that several land on the light.
    s.pmcer.n_uniform = 16;
    s.pmcer.direct = DirectMode::Chains;
    let (_, free) = task_with_stats(&World::new(scene.clone(), s.clone()), key);
    s.pmcer.max_chains = 8;
    let world = World::new(scene, s);
    let (_, st) = task_with_stats(&world, key);
    assert!(st.capped_seeds > 0, "no seed above C·Ẽ: the test would be vacuous ({st:?})");
    assert_eq!(st.chains_over_cap, 0, "a seed ran more than C = 8 chains");
    assert!(st.steps <= st.chains * world.settings.pmcer.n_equal as u64);
    assert!(st.chains < free.chains, "capped {} chains, uncapped {}", st.chains, free.chains);
    assert_eq!(free.capped_seeds, 0);
    // The capped seeds' energy is still spent in full (within the
    // fractional-remainder SE of `direct_separate_keeps_the_energy_bookkeeping`).
    assert_deposits_match_seed_energy(&world, &st);
}

/// §15.4: radii as fractions of the diagonal are the paper's 5/10/50 px at
/// 640×480, and at 16² (0.14, 0.28, 1.4 px) the chains still converge to
/// the path tracer (the same 17 tests and critical value as
/// `pmcer_is_unbiased_with_glass_and_caustics`, lens and caustic kernels).
#[test]
fn diagonal_radii_are_unbiased_with_glass_and_caustics() {
    let mut p = sweep_core::PmcerSettings { radii_unit: RadiiUnit::Diagonal, ..Default::default() };
    let at_paper = p.radii_in_pixels(640, 480);
    assert!(at_paper.iter().zip([5.0f32, 10.0, 50.0]).all(|(a, b)| (a - b).abs() < 1e-4), "{at_paper:?}");
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let world = World::new(scene.clone(), RenderSettings { pmcer: p.clone(), ..settings(Integrator::Pmcer, 16, 1) });
    let names: Vec<String> = pmcer::kernels(&world).iter().map(|k| k.name()).collect();
    let lens: Vec<f32> = names.iter().filter_map(|n| n.strip_prefix("lens_")?.strip_suffix("px")?.parse().ok()).collect();
    let want = [0.00625f32, 0.0125, 0.0625].map(|f| f * 512f32.sqrt());
    assert!(names.iter().filter(|n| n.starts_with("caustic_")).count() == 3, "{names:?}");
    assert!(lens.len() == 3 && lens.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-4), "{names:?}");
    p.radii_unit = RadiiUnit::Pixels;
    assert_eq!(p.radii_in_pixels(16, 16), vec![5.0, 10.0, 50.0], "the pixel unit keeps the old radii");
    let pt = replicas(&scene, Integrator::Pt, 16, 20, 4, |s| s.spp = 32);
    let pm = replicas(&scene, Integrator::Pmcer, 16, 20, 4, |s| {
        s.pmcer.n_equal = 200;
        s.pmcer.radii_unit = RadiiUnit::Diagonal;
    });
    assert_agree("glass box, diagonal radii", &pm, &pt, 5.0);
}

/// `separate` in the image sweep (pmcer-time, 3 frames of the still diffuse
/// box): the direct deposits go to the seed's own frame, every deposit of
/// the task lands in its centre frame, the window or the records, and
/// chains + direct still spend the seed energy (the SE of
/// `direct_separate_keeps_the_energy_bookkeeping`).
#[test]
fn direct_separate_keeps_the_bookkeeping_in_the_image_sweep() {
    let scene = Arc::new(diffuse_box());
    let mut s = settings(Integrator::PmcerTime, 16, 2);
    s.end_frame = 3;
    s.pmcer.direct = DirectMode::Separate;
    let world = World::new(scene, s);
    let (r, st) = task_with_stats(&world, TaskKey { iteration: 0, frame: 1 });
    assert!(st.direct_seeds > 100 && st.chains > 10, "{st:?}");
    let lum = |p: &[f64; 3]| Rgb::new(p[0] as f32, p[1] as f32, p[2] as f32).luminance() as f64;
    let mut image: f64 = r.buffer.px.iter().map(lum).sum();
    image += r.others.iter().flat_map(|o| o.rgb.iter()).map(lum).sum::<f64>();
    image += r.records.iter().map(|o| lum(&o.rgb.map(|v| v as f64))).sum::<f64>();
    let total = st.deposited + st.direct_energy;
    assert!((image - total).abs() < 1e-4 * total, "image {image} vs deposits {total}");
    assert_deposits_match_seed_energy(&world, &st);
}

/// `direct = auto` (the default) is decided from the scene: `non-specular`
/// where no material has a delta lobe (`World::new`; no chain runs, the
/// seeds are the path tracer's); with something specular by the
/// preprocess's share of light on indirect diffuse paths
/// (`Preprocess::direct_mode`): cornell-caustics (≈ 0.14 at 64²) chains only
/// what passes through glass or a mirror, the basement, lit only by bounced
/// light (≈ 0.6), chains its indirect diffuse light too (`separate`). The
/// task's own bookkeeping shows which split it ran: `non-specular` deposits
/// ≈ 90% of the energy without chains here, `separate` ≈ 40% in the basement.
#[test]
fn direct_auto_follows_the_scene_and_its_share_of_indirect_light() {
    let key = TaskKey { iteration: 0, frame: 0 };
    let s = RenderSettings { pmcer: sweep_core::PmcerSettings::default(), ..settings(Integrator::Pmcer, 32, 3) };
    assert_eq!(s.pmcer.direct, DirectMode::Auto, "the default");
    let diffuse = World::new(Arc::new(diffuse_box()), s.clone());
    assert_eq!(diffuse.settings.pmcer.direct, DirectMode::NonSpecular);
    let (_, st) = task_with_stats(&diffuse, key);
    assert_eq!(st.chains, 0, "{st:?}");
    for (name, scene, separate) in [
        ("cornell-caustics", sweep_scenegen::demos::cornell_caustics(), false),
        ("basement", sweep_scenegen::paper::basement(), true),
    ] {
        let world = World::new(Arc::new(scene), s.clone());
        assert_eq!(world.settings.pmcer.direct, DirectMode::Auto, "{name}: left to the preprocess");
        let pre = pmcer::preprocess::run(&world);
        let share = pre.indirect_share;
        let want = if separate { DirectMode::Separate } else { DirectMode::NonSpecular };
        assert_eq!(pre.direct_mode(DirectMode::Auto), want, "{name}: indirect share {share}");
        // Far from the threshold (0.45) both ways, so the choice is robust.
        if separate {
            assert!(share > 0.52, "{name}: indirect share {share}");
        } else {
            assert!(share < 0.3, "{name}: indirect share {share}");
        }
        let (_, st) = pmcer::run_task_with_stats(&world, &pre, key);
        let direct = st.direct_energy / st.seed_energy;
        assert!(st.chains > 0, "{name}: {st:?}");
        if separate {
            assert!(direct < 0.6, "{name}: {direct} of the energy deposited without chains");
        } else {
            assert!(direct > 0.8, "{name}: {direct} of the energy deposited without chains");
        }
    }
}

/// `chain_energy` κ: Ẽ = κ × the mean sample energy. With κ = 8 (a
/// quarter of the chains of the default 2, each depositing four times as
/// much) the estimate still agrees with the path tracer on the glass box
/// (the same 17 tests and critical value as
/// `pmcer_is_unbiased_with_glass_and_caustics`); the chains a task runs
/// scale as 1/κ (E/Ẽ per seed in expectation, same seeds), and the
/// deposits still add up to the seeds' energy.
#[test]
fn chain_energy_is_unbiased_and_scales_the_chains() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let pt = replicas(&scene, Integrator::Pt, 16, 20, 4, |s| s.spp = 32);
    let pm = replicas(&scene, Integrator::Pmcer, 16, 20, 4, |s| {
        s.pmcer.n_equal = 200;
        s.pmcer.chain_energy = 8.0;
    });
    assert_agree("glass box, chain energy 8", &pm, &pt, 5.0);

    let key = TaskKey { iteration: 0, frame: 0 };
    let mut s = settings(Integrator::Pmcer, 16, 7);
    s.pmcer.n_uniform = 16;
    let stats = |k: f32| {
        let mut s = s.clone();
        s.pmcer.chain_energy = k;
        let world = World::new(scene.clone(), s);
        let (_, st) = task_with_stats(&world, key);
        assert_deposits_match_seed_energy(&world, &st);
        (st, pmcer::preprocess::run(&world).e_tilde)
    };
    let (one, e1) = stats(1.0);
    let (four, e4) = stats(4.0);
    assert!((e4 / e1 - 4.0).abs() < 1e-9, "Ẽ {e4} at κ = 4 against {e1} at κ = 1");
    assert_eq!(one.seeds, four.seeds, "the same seeds either way");
    assert!(one.chains > 400, "too few chains to compare: {}", one.chains);
    // Chains per seed: ⌊E/Ẽ⌋ plus a coin for the remainder (the same coin
    // at both κ), so four.chains − one.chains/4 is a sum over the m
    // chain-running seeds of δ − ε/4, δ and ε the two roundings, each of
    // mean 0 and variance at most (1/2 + 1/8)²; 5 standard deviations of
    // that sum bound the test.
    let m = (one.seeds - one.direct_seeds) as f64;
    let sd = (m * 0.625f64.powi(2)).sqrt();
    let want = one.chains as f64 / 4.0;
    assert!((four.chains as f64 - want).abs() < 5.0 * sd, "κ = 4 ran {} chains, κ = 1 ran {} (sd {sd})", four.chains, one.chains);
    assert!(four.chains < one.chains / 2, "κ = 4 ran {} chains against {} at κ = 1", four.chains, one.chains);
}
