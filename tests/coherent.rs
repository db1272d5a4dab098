//! Frame-coherent seeds (`RenderSettings::coherent_frames`, docs/method.md
//! "Frame-coherent seeds"): the j-th sample (seed position) of the frames
//! with the same ⌊(f + j)/B⌋ is drawn from the same random numbers.
//!
//! What is claimed, and checked here through the renderers themselves:
//! 1. the streams really are shared inside a block and nowhere else (on a
//!    static scene, shared numbers give byte-identical frames);
//! 2. each frame alone is unchanged in distribution: its mean agrees with
//!    an independent B = 1 render block by block, and its per-iteration
//!    variance is the same (the iterations of one frame stay independent);
//! 3. consecutive frames share their error: on a static scene the frame
//!    difference of K-iteration means has E[(Ī_f − Ī_{f+1})²] = 2σ²/K with
//!    independent frames and 2σ²/(K·B) with blocks of B (the pair is split
//!    in one iteration of every B, and a shared iteration differs by 0), so
//!    the ratio of the two measured mean squares is 1/B (per sample: a pair
//!    is split for one sample index in every B) — for `pt`, and for
//!    `pmcer-time`, whose seeds are keyed the same way (on this scene every
//!    path is direct lighting, which `separate` deposits as its seeds drew it).
//!    That is exact for `pt --sampler lhs`, whose shared strata cover only
//!    the pixel area. With padded Sobol (the default) the frames also share
//!    the strata of the first bounces' light and direction, the jitter
//!    inside them following the block: the split pairs of samples are
//!    correlated too, and the ratio is below 1/B (about 0.06 at B = 4 here).

use sweep_core::{IntegratorKind, RenderSettings, SamplerKind, TaskKey, World};
use sweep_film::FrameBuffer;
use sweep_tests::*;

const B: u32 = 4;

fn scene_world(integrator: IntegratorKind, b: u32, seed: u64) -> World {
    scene_world_spp(integrator, b, seed, 4)
}

/// `spp` samples (pt) or stratified seed positions (PMC-ER) per pixel per iteration.
fn scene_world_spp(integrator: IntegratorKind, b: u32, seed: u64, spp: u32) -> World {
    let mut s = RenderSettings {
        integrator,
        end_frame: 8,
        coherent_frames: b,
        ..settings(16, 16, spp, seed)
    };
    s.pmcer.n_uniform = spp;
    world(light_over_floor(0.5, 20.0, 0.3, 1.0), s)
}

fn task(w: &World, frame: u32, iteration: u32) -> FrameBuffer {
    sweep_integrators::run_task(w, TaskKey { iteration, frame }).buffer
}

#[test]
fn frames_in_one_block_share_their_numbers_and_no_others() {
    for integrator in [IntegratorKind::Pt, IntegratorKind::PmcerTime] {
        // One sample (position) per pixel per iteration: iteration k is
        // sample index k, so a pair of frames shares all or nothing.
        let w = scene_world_spp(integrator, B, 5, 1);
        for k in 0..B {
            // pt at every pair; pmcer-time's chains see the ends of the
            // frame range (a time move past frame 0 or 7 is rejected), so
            // its pairs are checked on the centre-frame direct deposits
            // only where no chain runs: this scene has none (all direct).
            for f in 0..7 {
                let same_block = (f + k) / B == (f + 1 + k) / B;
                let (a, b) = (task(&w, f, k), task(&w, f + 1, k));
                assert_eq!(a.px == b.px, same_block, "{}: frames {f}, {} at iteration {k}", integrator.name(), f + 1);
            }
        }
        // B = 1: every frame its own numbers.
        let w1 = scene_world_spp(integrator, 1, 5, 1);
        assert_ne!(task(&w1, 2, 0).px, task(&w1, 3, 0).px, "{}: B = 1 shares numbers", integrator.name());
    }
}

#[test]
fn each_frame_keeps_its_mean_and_its_variance() {
    const K: u32 = 48;
    let coherent = render_runs(&scene_world(IntegratorKind::Pt, B, 11), 3, K);
    let independent = render_runs(&scene_world(IntegratorKind::Pt, 1, 12), 3, K);
    coherent.assert_clean("coherent");
    let z = compare_blocks(&coherent, &independent, 4);
    assert!(z.ok(), "means differ: {z:?}");
    // Pooled per-iteration variance, Σ_p s²_p, with its standard error from
    // the pixels' fourth central moments (Var s² ≈ (μ4 − σ⁴)/K).
    let pooled = |r: &Runs| {
        let n = (r.width * r.height) as usize;
        let (mut v, mut vv) = (0.0, 0.0);
        for i in 0..n {
            let xs: Vec<f64> = r.iters.iter().map(|b| lum(b.px[i])).collect();
            let s = Stats::of(xs.iter().copied());
            let m4 = xs.iter().map(|x| (x - s.mean).powi(4)).sum::<f64>() / xs.len() as f64;
            v += s.var;
            vv += ((m4 - s.var * s.var) / xs.len() as f64).max(0.0);
        }
        (v, vv.sqrt())
    };
    let ((vc, sc), (vi, si)) = (pooled(&coherent), pooled(&independent));
    let zv = (vc - vi).abs() / (sc * sc + si * si).sqrt();
    eprintln!("variance per iteration: {vc:.4e} ± {sc:.1e} (B = {B}), {vi:.4e} ± {si:.1e} (B = 1), z {zv:.2}; blocks: worst z {:.2} of {:.2}", z.worst, z.crit);
    assert!(zv < z_crit(1), "variance per iteration {vc} ± {sc} (B = {B}) against {vi} ± {si} (B = 1): z = {zv}");
}

/// Mean over pixels of (Ī_f − Ī_{f+1})² (luminance of K-iteration means),
/// and its relative standard error (the pixels are independent).
fn frame_difference(w: &World, f: u32, k: u32) -> (f64, f64) {
    let (a, b) = (render_runs(w, f, k).mean(), render_runs(w, f + 1, k).mean());
    let d2: Vec<f64> = a.px.iter().zip(&b.px).map(|(x, y)| (lum(*x) - lum(*y)).powi(2)).collect();
    let s = Stats::of(d2.iter().copied());
    (s.mean, s.se() / s.mean)
}

#[test]
fn consecutive_frames_share_their_error() {
    // K a multiple of B, so the pair (2, 3) is split in exactly K/B iterations.
    const K: u32 = 32;
    let with = |w: World, sampler: SamplerKind| {
        let mut s = w.settings.clone();
        s.sampler = sampler;
        World::new(w.scene.clone(), s)
    };
    let cases = [
        ("pt --sampler lhs", with(scene_world(IntegratorKind::Pt, B, 21), SamplerKind::Lhs), with(scene_world(IntegratorKind::Pt, 1, 22), SamplerKind::Lhs), true),
        ("pt", scene_world(IntegratorKind::Pt, B, 21), scene_world(IntegratorKind::Pt, 1, 22), false),
        ("pmcer-time", scene_world(IntegratorKind::PmcerTime, B, 21), scene_world(IntegratorKind::PmcerTime, 1, 22), true),
    ];
    for (name, coherent, independent, exact) in cases {
        let (dc, rc) = frame_difference(&coherent, 2, K);
        let (di, ri) = frame_difference(&independent, 2, K);
        let ratio = dc / di;
        // Relative SE of a ratio of independent estimates.
        let rse = (rc * rc + ri * ri).sqrt();
        let want = 1.0 / B as f64;
        let z = (ratio / want - 1.0) / rse;
        eprintln!("{name}: frame-difference ratio {ratio:.3} ± {:.3} (1/B = {want}), z {z:.2}", ratio * rse);
        if !exact {
            // Shared strata make the frames share more, never less.
            assert!(z < z_crit(3), "{name}: frame-difference ratio {ratio:.3} (± {:.3}) above 1/B = {want}", ratio * rse);
            continue;
        }
        let z = z.abs();
        assert!(
            z < z_crit(3),
            "{name}: frame-difference mean square {dc:.3e} (B = {B}) / {di:.3e} (B = 1) = {ratio:.3} (± {:.3}), expected 1/B = {want}",
            ratio * rse
        );
    }
}
