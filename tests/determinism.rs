//! "The whole render is a deterministic function of the scene, the settings
//! and the seed" (conventions.md, `--seed`): the EXR files are bit-identical
//! whatever the number of threads and in-process workers, and change with
//! the seed.

use std::path::Path;
use std::sync::Arc;
use sweep_coordinator::embedded::{Options, Progress};
use sweep_render::{Integrator, PmcerSettings, RenderSettings};

fn settings(seed: u64) -> RenderSettings {
    RenderSettings {
        integrator: Integrator::Pt,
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
        integrator: Integrator::PmcerTime,
        pmcer: PmcerSettings { population: 200, n_equal: 4, preprocess_spp: 2, n_uniform: 1, ..PmcerSettings::default() },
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
