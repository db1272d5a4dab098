//! "The whole render is a deterministic function of the scene, the settings
//! and the seed" (conventions.md, `--seed`): the EXR files are bit-identical
//! whatever the number of threads and in-process workers, and change with
//! the seed.

use std::path::Path;
use std::sync::Arc;
use sweep_coordinator::embedded::{Options, Progress};
use sweep_core::{DirectMode, IntegratorKind, PmcerSettings, RenderSettings, SamplerKind};

fn settings(seed: u64) -> RenderSettings {
    RenderSettings {
        integrator: IntegratorKind::Pt,
        width: 32,
        height: 32,
        spp: 4,
        // Two iterations, so the merge of iteration results is covered too.
        iterations: 2,
        first_frame: 0,
        end_frame: 3,
        seed,
        ..RenderSettings::default()
    }
}

/// Render the moving-glass-ball demo (diffuse, mirror and glass; the ball
/// moves between the frames) and return the bytes of each frame's EXR.
fn render(out: &Path, seed: u64, workers: u32, threads: usize) -> Vec<Vec<u8>> {
    render_with(out, settings(seed), workers, threads)
}

fn render_with(out: &Path, settings: RenderSettings, workers: u32, threads: usize) -> Vec<Vec<u8>> {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let progress = |_: Progress| {};
    let opts = Options { workers, threads: Some(threads), progress: &progress };
    let report = sweep_coordinator::render(scene, settings, out, &opts).unwrap();
    assert_eq!(report.iterations_completed, 2);
    assert_eq!(report.totals.non_finite, 0);
    (0..3)
        .map(|f| {
            let p = out.join(format!("frame_{f:04}.exr"));
            let (w, h, px) = sweep_film::read_exr(&p).unwrap();
            assert_eq!((w, h), (32, 32));
            assert!(px.iter().flatten().all(|v| v.is_finite() && *v >= 0.0));
            assert!(px.iter().flatten().any(|v| *v > 0.0), "frame {f} is black");
            std::fs::read(&p).unwrap()
        })
        .collect()
}

#[test]
fn same_seed_same_bytes_for_any_thread_and_worker_count() {
    let dir = tempfile::tempdir().unwrap();
    let one = render(&dir.path().join("w1t1"), 7, 1, 1);
    let two = render(&dir.path().join("w1t2"), 7, 1, 2);
    let workers = render(&dir.path().join("w2t2"), 7, 2, 2);
    for f in 0..3 {
        assert!(one[f] == two[f], "frame {f}: 1 thread and 2 threads give different EXR bytes");
        assert!(one[f] == workers[f], "frame {f}: 1 worker and 2 workers give different EXR bytes");
    }
    // The ball moves: consecutive frames differ.
    assert!(one[0] != one[1] && one[1] != one[2]);
}

#[test]
fn a_different_seed_gives_different_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let a = render(&dir.path().join("seed7"), 7, 1, 2);
    let b = render(&dir.path().join("seed8"), 8, 1, 2);
    for f in 0..3 {
        assert!(a[f] != b[f], "frame {f}: seeds 7 and 8 give the same bytes");
    }
    // And re-rendering into a folder that already holds a render replaces it
    // with the same bytes (no state carried over).
    let again = render(&dir.path().join("seed7"), 7, 1, 2);
    assert!(a == again);
}

/// The command line's default integrator (PMC-ER-E with time perturbation,
/// which moves paths between frames) under the same contract, at a small
/// population so the test stays quick.
fn pmcer_time(seed: u64) -> RenderSettings {
    RenderSettings {
        integrator: IntegratorKind::PmcerTime,
        // `chains`, the default when these digests were recorded (the
        // default is `separate` now: its own case below).
        pmcer: PmcerSettings { population: 200, n_equal: 4, preprocess_spp: 2, n_uniform: 1, direct: DirectMode::Chains, ..PmcerSettings::default() },
        ..settings(seed)
    }
}

#[test]
fn default_integrator_same_seed_same_bytes_for_any_thread_and_worker_count() {
    let dir = tempfile::tempdir().unwrap();
    let t = std::time::Instant::now();
    let one = render_with(&dir.path().join("w1t1"), pmcer_time(9), 1, 1);
    eprintln!("pmcer-time 32x32x3 frames: {:.2} s", t.elapsed().as_secs_f64());
    let two = render_with(&dir.path().join("w1t2"), pmcer_time(9), 1, 2);
    let workers = render_with(&dir.path().join("w2t2"), pmcer_time(9), 2, 2);
    for f in 0..3 {
        assert!(one[f] == two[f], "pmcer-time frame {f}: 1 thread and 2 threads give different EXR bytes");
        assert!(one[f] == workers[f], "pmcer-time frame {f}: 1 worker and 2 workers give different EXR bytes");
    }
    let other = render_with(&dir.path().join("seed10"), pmcer_time(10), 1, 2);
    assert!((0..3).all(|f| one[f] != other[f]), "pmcer-time: seeds 9 and 10 give the same bytes");
}

/// The new defaults (direct lighting separate, with direct-only positions)
/// and the primary-sample-space chains: the same bytes for 1 thread and 1
/// worker as for 2 threads and 2 workers.
#[test]
fn separate_and_pss_same_bytes_for_any_thread_and_worker_count() {
    let dir = tempfile::tempdir().unwrap();
    for (name, k) in [("separate", sweep_core::KernelSpace::Path), ("pss", sweep_core::KernelSpace::Pss)] {
        let s = RenderSettings { pmcer: PmcerSettings { direct: DirectMode::Separate, direct_samples: 1, kernels: k, ..pmcer_time(9).pmcer }, ..pmcer_time(9) };
        let one = render_with(&dir.path().join(format!("{name}-w1t1")), s.clone(), 1, 1);
        let many = render_with(&dir.path().join(format!("{name}-w2t2")), s, 2, 2);
        for f in 0..3 {
            assert!(one[f] == many[f], "{name} frame {f}: 1 worker × 1 thread and 2 workers × 2 threads give different EXR bytes");
        }
    }
}

/// Digests of small renders of every integrator, recorded on commit `0988b59`
/// (before the rendering core and the integrators became separate crates)
/// and re-recorded by the commit "pt: Russian roulette on β·η², rolled only
/// below 1, from Mitsuba's rr_depth 5" (issue 11: a new estimator rule for pt
/// and PMC-ER's seeds); the `separate` and `pss` cases added when `separate`
/// became the default (the older cases pin `chains`); re-recorded by the
/// commit "determinism: digests re-recorded for EXR files in increasing
/// line order" (issue 14: `write_exr` now fixes the EXR line order, which
/// changes each file's lineOrder attribute and may change its chunk order,
/// not one pixel: built with the old order, that branch still gave the old
/// digests); the PMC-ER cases re-recorded by the commit "PMC-ER: a
/// member's chains are a function of the member" (session 6: each chain
/// draws from its own stream (member, chain index), and the chain count is
/// decided when the member joins, so the population schedule no longer
/// changes the numbers); the `pt-sobol` cases added by the commit "pt: padded
/// Sobol sampling" (issue 11: a new default sampler; `pt` and `pt-shutter`
/// now pin `--sampler lhs`, whose bytes that commit left unchanged); the
/// PMC-ER cases re-recorded by the commit "pmcer: chains carry twice the
/// mean sample energy" (issue 10, session 15: the default `chain_energy` 2
/// halves the chains; `pt`'s bytes unchanged): a
/// change of structure must leave every byte of every
/// frame unchanged. A change that is meant to alter the bytes (a new
/// estimator rule) records new digests here and names its commit.
#[test]
fn every_integrator_renders_the_recorded_bytes() {
    use sha2::{Digest, Sha256};
    let cases: Vec<(&str, RenderSettings)> = vec![
        ("pt", RenderSettings { sampler: SamplerKind::Lhs, ..settings(3) }),
        ("pt-shutter", RenderSettings { shutter: 0.01, sampler: SamplerKind::Lhs, ..settings(3) }),
        ("pt-sobol", RenderSettings { sampler: SamplerKind::Sobol, ..settings(3) }),
        ("pt-sobol-shutter", RenderSettings { shutter: 0.01, sampler: SamplerKind::Sobol, ..settings(3) }),
        ("pmcer", RenderSettings { integrator: IntegratorKind::Pmcer, ..pmcer_time(4) }),
        (
            "pmcer-uniform-caustics",
            RenderSettings {
                integrator: IntegratorKind::Pmcer,
                pmcer: PmcerSettings { s_caustics: 1.0, alpha: sweep_core::AlphaMode::Uniform, ..pmcer_time(4).pmcer },
                ..pmcer_time(4)
            },
        ),
        ("pmcer-time", pmcer_time(5)),
        ("pmcer-time-shutter", RenderSettings { shutter: 0.01, ..pmcer_time(5) }),
        ("pmcer-time-separate", RenderSettings { pmcer: PmcerSettings { direct: DirectMode::Separate, direct_samples: 1, ..pmcer_time(5).pmcer }, ..pmcer_time(5) }),
        ("pmcer-time-pss", RenderSettings { pmcer: PmcerSettings { kernels: sweep_core::KernelSpace::Pss, ..pmcer_time(5).pmcer }, ..pmcer_time(5) }),
    ];
    let dir = tempfile::tempdir().unwrap();
    let mut got = Vec::new();
    for (name, s) in cases {
        let frames = render_with(&dir.path().join(name), s, 1, 2);
        let mut h = Sha256::new();
        for f in &frames {
            h.update(f);
        }
        let hex: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
        eprintln!("(\"{name}\", \"{hex}\"),"); // the line to record, should the bytes be meant to change
        got.push((name, hex));
    }
    let want: &[(&str, &str)] = &[
        ("pt", "805958e083e6877a226d18c03628267f02b9d41171cb9e6b314f0b98e70b61ab"),
        ("pt-shutter", "e50b274b779dd0cf444d8702c50eb73357c3cc25626e81a9ef017e75fb0d838d"),
        ("pt-sobol", "4fb6ea62ffac859d44d7d2c892d7e1cd185bbc4cfde734480d65b67479d2302c"),
        ("pt-sobol-shutter", "f8ce23ef0ea1d219feb45fbc9db7d0c997d983bf51af45b5f0b651d32fba9013"),
        ("pmcer", "d6421720be4e53d077135dcc852ccc72aced2fe6819260266a699f09039f4c86"),
        ("pmcer-uniform-caustics", "69dbfdf256daf869f622ad2af6e5e96c327f4d0a5d970fa608c6d0f51b9ff88d"),
        ("pmcer-time", "d61c8df9dcd2ef3d780230e6dce716cda8979ad6ee8040fcb90d89a46bc8a484"),
        ("pmcer-time-shutter", "eb122da6830841449adea9b790002206c883b4589e1a58c380ddf82a39c17259"),
        ("pmcer-time-separate", "8b94f3f287277d9d916646786693e69204aa5caefbfe256d891bc8e467fcda03"),
        ("pmcer-time-pss", "3d2c3dda45b67f48227b2cf5d318a15d4c891efcac693134e8d2e6dcd1d39145"),
    ];
    for ((name, hex), (wname, whex)) in got.iter().zip(want) {
        assert_eq!(name, wname);
        assert_eq!(hex, whex, "{name}: the frames' bytes changed");
    }
    assert_eq!(got.len(), want.len(), "recorded digests missing");
}
