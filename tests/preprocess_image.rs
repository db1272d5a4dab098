//! The preprocess in the image (`pmcer.preprocess_in_image`, docs/method.md
//! "The preprocess in the image"): a frame is shown as (Σ iterations +
//! c·P)/(n + c), P the preprocess's own path-traced estimate of the frame
//! from its samples after the first, c its worth in iterations (by cost,
//! from the first samples only, so c is independent of P and of the
//! iterations and the combination is unbiased for any c).
//!
//! Checked through the same calls the direct loop and the service's merger
//! make (`Integrator::prior`, `sweep_core::integrator::shown`):
//! 1. one iteration with the prior agrees with a long path-traced render
//!    block by block (unbiased);
//! 2. with the same seeds, the prior lowers the variance of a frame: here,
//!    with one position per pixel and 16 preprocess samples, c ≈ 15 and
//!    Var(with)/Var(without) is about 1/(1 + c), far below 1/2;
//! 3. a scene with specular surfaces gets no prior (c = 0).

use std::sync::Arc;
use sweep_core::{IntegratorKind, RenderSettings, TaskKey, World};
use sweep_film::FrameBuffer;
use sweep_tests::*;

fn pmcer_settings(seed: u64, in_image: bool) -> RenderSettings {
    let mut s = RenderSettings { integrator: IntegratorKind::PmcerTime, end_frame: 2, ..settings(16, 16, 1, seed) };
    s.pmcer.n_uniform = 1;
    // The paper's 16 (the default is 4): c ≈ 15 makes the variance cut
    // large and its expected size, 1/(1 + c), plain.
    s.pmcer.preprocess_spp = 16;
    s.pmcer.preprocess_in_image = in_image;
    s
}

/// Frame 0 as shown after one iteration, and the prior's worth c.
fn one_iteration(scene: &Arc<sweep_scene::Scene>, s: RenderSettings) -> (FrameBuffer, f64) {
    let world = World::new(scene.clone(), s.clone());
    let integ = sweep_integrators::for_settings(&s);
    integ.prepare(&world);
    let mut acc = std::collections::BTreeMap::from([(0u32, integ.prior(&world, 0).unwrap_or_else(|| FrameBuffer::new(s.width, s.height)))]);
    for f in s.frames() {
        integ.run_task(&world, TaskKey { iteration: 0, frame: f }).merge_into(&mut acc);
    }
    let sum = &acc[&0];
    (sweep_core::integrator::shown(&*integ, &world, sum, 1), integ.prior_worth(&world))
}

#[test]
fn the_prior_is_unbiased_and_worth_what_it_says() {
    let scene = Arc::new(light_over_floor(0.5, 20.0, 0.3, 1.0));
    const K: u64 = 24;
    let (mut with, mut without) = (Vec::new(), Vec::new());
    for seed in 0..K {
        let (a, c) = one_iteration(&scene, pmcer_settings(seed, true));
        assert!(c > 4.0 && c < 40.0, "c = {c}: 15 preprocess samples against one position per pixel");
        with.push(a);
        without.push(one_iteration(&scene, pmcer_settings(seed, false)).0);
    }
    let runs = |iters: Vec<FrameBuffer>| Runs { width: 16, height: 16, iters, stats: Default::default() };
    let (with, without) = (runs(with), runs(without));
    with.assert_clean("with the prior");
    // 1. Against pt (64 runs of 16 spp), 4×4 blocks.
    let pt = render_runs(&World::new(scene.clone(), RenderSettings { end_frame: 2, ..settings(16, 16, 16, 99) }), 0, 64);
    let z = compare_blocks(&with, &pt, 4);
    eprintln!("with the prior against pt: {z:?}");
    assert!(z.ok(), "the prior biases the frame: {z:?}");
    // 2. Pooled per-pixel variance across seeds, with and without (the
    //    same seeds: the iterations are the same, only the prior differs).
    let pooled = |r: &Runs| r.pixel_mean_var(lum).iter().map(|(_, v)| v).sum::<f64>();
    let ratio = pooled(&with) / pooled(&without);
    eprintln!("variance with / without the prior: {ratio:.3}");
    assert!(ratio < 0.5, "the prior should cut the variance several-fold here, ratio {ratio}");
    assert!(ratio > 0.0);
}

#[test]
fn a_scene_with_specular_surfaces_gets_no_prior() {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let s = RenderSettings { width: 8, height: 8, ..pmcer_settings(1, true) };
    let world = World::new(scene, s.clone());
    let integ = sweep_integrators::for_settings(&s);
    integ.prepare(&world);
    assert_eq!(integ.prior_worth(&world), 0.0);
    assert!(integ.prior(&world, 0).is_none());
}
