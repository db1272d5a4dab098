//! Primary-sample-space chains (`pmcer.kernels = pss`, algorithm.md §15.1)
//! through the integrator: against the path tracer (independent estimate,
//! the z-tests and critical values of tests/pmcer.rs), a seed's state
//! against the seed itself, and the energy bookkeeping.

#[allow(dead_code)] // the perturbation helpers are not used here
mod common;

use common::agree::*;
use std::sync::Arc;
use sweep_core::world::FrameViews;
use sweep_core::{DirectMode, IntegratorKind as Integrator, KernelSpace, TaskKey, World};
use sweep_core::task::PathCounters;
use sweep_integrators::pss::target::PathTarget;
use sweep_integrators::pss::{State, Target};
use sweep_sampling::Stream;

fn pss(s: &mut sweep_core::RenderSettings) {
    s.pmcer.kernels = KernelSpace::Pss;
    s.pmcer.n_equal = 200;
}

/// 17 tests (16 blocks + the image), Bonferroni at family-wise 1e-3 as in
/// `pmcer_is_unbiased_on_a_diffuse_box`: |z| < 5.
#[test]
fn pss_chains_are_unbiased_on_a_diffuse_box() {
    let scene = Arc::new(diffuse_box());
    let pt = replicas(&scene, Integrator::Pt, 16, 16, 4, |_| {});
    let pm = replicas(&scene, Integrator::Pmcer, 16, 16, 4, pss);
    assert_agree("diffuse box, pss chains", &pm, &pt, 5.0);
}

/// Glass, a mirror and their caustics: the classes the path-space kernels
/// cannot move (E S+ D S+) now run chains too; with direct lighting
/// separate and pooled with direct-only positions.
#[test]
fn pss_chains_are_unbiased_with_glass_and_caustics() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let pt = replicas(&scene, Integrator::Pt, 16, 20, 4, |s| s.spp = 32);
    let pm = replicas(&scene, Integrator::Pmcer, 16, 20, 4, |s| {
        pss(s);
        s.pmcer.direct = DirectMode::Separate;
        s.pmcer.direct_samples = 3;
    });
    assert_agree("glass box, pss chains, direct separate + 3 direct-only positions", &pm, &pt, 5.0);
}

/// Direct-only positions alone (path-space chains): the direct class pooled
/// from n_kj + d_kj positions is still the path tracer's.
#[test]
fn direct_only_positions_are_unbiased_with_glass_and_caustics() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let pt = replicas(&scene, Integrator::Pt, 16, 20, 4, |s| s.spp = 32);
    let pm = replicas(&scene, Integrator::Pmcer, 16, 20, 4, |s| {
        s.pmcer.n_equal = 200;
        s.pmcer.direct = DirectMode::Separate;
        s.pmcer.direct_samples = 4;
    });
    assert_agree("glass box, direct separate + 4 direct-only positions", &pm, &pt, 5.0);
}

/// A chain starts at its seed: the path tracer run on the recorded numbers,
/// evaluated for the seed's technique, gives the seed's contribution to the
/// bit — for every seed of 400 samples, through glass and mirror (so the
/// skipped light samples at delta vertices keep the layout).
#[test]
fn a_seeds_recorded_state_reproduces_the_seed() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let mut s = settings(Integrator::Pmcer, 32, 3);
    s.pmcer.kernels = KernelSpace::Pss;
    let world = World::new(scene, s);
    let sv = FrameViews::new(&world);
    let view = sv.frame(0);
    let (mut seeds, mut specular) = (0, 0);
    for i in 0..400u64 {
        let mut rng = Stream::from_keys(&[41, i]);
        let film = [rng.next_f32() * 32.0, rng.next_f32() * 32.0];
        let (sample, coords) = common::recorded_sample(&world, view, film, &mut rng, Stream::from_keys(&[42, i]));
        for sd in sample {
            let target = PathTarget { sv: &sv, technique: sd.technique, direct: DirectMode::Chains };
            let mut x = State { film, frame: 0, coords: coords.clone() };
            let mut fresh = Stream::from_keys(&[43, i]);
            let c = target.eval(&mut x, &mut fresh, &mut PathCounters::default()).expect("the seed's own state has f > 0");
            assert_eq!(c, sd.contrib, "sample {i}, {} {:?}", sd.path.signature(), sd.technique);
            assert!(x.coords.len() <= coords.len(), "the seed's technique read past its recorded numbers");
            seeds += 1;
            specular += sd.path.v.iter().any(|v| v.is_specular()) as u32;
        }
    }
    assert!(seeds > 400 && specular > 20, "{seeds} seeds, {specular} through glass or mirror");
}

/// Deposits equal Σ R·E over the seeds within 4 standard errors of the
/// fractional-remainder chains, as `direct_separate_keeps_the_energy_bookkeeping`.
#[test]
fn pss_chains_keep_the_energy_bookkeeping() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let mut s = settings(Integrator::Pmcer, 16, 3);
    s.pmcer.kernels = KernelSpace::Pss;
    let world = World::new(scene, s);
    let (r, st) = task_with_stats(&world, TaskKey { iteration: 0, frame: 0 });
    assert_eq!(st.frozen_steps, 0, "every pss kernel applies to every path");
    assert!(st.chains > 50 && st.proposed.keys().all(|k| k.starts_with("pss_")), "{st:?}");
    let accepted: u64 = st.accepted.values().sum();
    assert!(accepted * 4 > st.steps, "chains hardly move: {accepted} of {} steps", st.steps);
    // The image is the chains' deposits plus the direct seeds' own
    // estimates (`separate`, the default), and together they spend the seed
    // energy up to the fractional remainders of the chains' seeds.
    let image: f64 = r.buffer.px.iter().map(|p| sweep_math::Rgb::new(p[0] as f32, p[1] as f32, p[2] as f32).luminance() as f64).sum();
    let total = st.deposited + st.direct_energy;
    assert!(st.direct_seeds > 0 && st.deposited > 0.0, "{st:?}");
    assert!((image - total).abs() < 1e-4 * total, "image {image} vs deposited {total}");
    assert_deposits_match_seed_energy(&world, &st);
}
