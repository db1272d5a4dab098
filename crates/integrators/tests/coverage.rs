//! Coverage of the chains by path class (issue 10): on cornell-caustics,
//! cb1 and chess, which share of each class's chain steps is frozen (no
//! kernel of the mixture applies, so the chain stays at its seed) and which
//! share of its chains never moves in N_equal steps.
//!
//! The seeds are the path tracer's, as PMC-ER draws them (4 stratified
//! positions per pixel, every MIS-weighted path of a sample a seed of
//! energy E). A seed runs E/Ẽ chains in expectation (the population spends
//! every seed's energy, pmcer/population.rs), all of N_equal steps, so a
//! class's expected share of frozen steps is the E-weighted share of its
//! chain-running seeds that no kernel applies to; seeds the `direct` mode
//! deposits without chains (`deposits_directly`: the direct class with
//! `separate`, the default) have no step. The
//! "stuck" share runs one chain per seed through the real step functions
//! (`pmcer::step::step`, `pss::step`, with uniform α) and weights it by E.
//!
//! Asserted: with `kernels = pss` no class that carries more than 1% of the
//! image's energy has 1% or more frozen steps. With the path-space kernels
//! the E S+ D S+ classes (the room or a caustic seen through glass or in a
//! mirror) have no kernel: their shares are printed (SWEEP_TEST_VERBOSE=1)
//! and recorded in docs/benchmarks.md §8, not asserted; what is asserted
//! there is that the classes the kernels are meant for (E D S+ caustics
//! and the E D D… rest) stay below 1%.

mod common;

use std::collections::BTreeMap;
use std::sync::Arc;

use sweep_core::path::Path;
use sweep_core::task::PathCounters;
use sweep_core::world::FrameViews;
use sweep_core::{IntegratorKind, KernelSpace, RenderSettings, World};
use sweep_integrators::pmcer::alpha::AlphaTable;
use sweep_integrators::pmcer::direct::{deposits_directly, is_direct};
use sweep_integrators::pmcer::step::{Step, step};
use sweep_integrators::pmcer::{self};
use sweep_integrators::pss::{self, target::PathTarget};
use sweep_sampling::Stream;
use sweep_scene::Scene;

const RES: u32 = 48;
/// Positions per pixel (4× N_uniform's default, for steadier shares of
/// the small classes).
const PER_PIXEL: u32 = 16;

/// The path classes of issue 10.
fn class(p: &Path) -> &'static str {
    let n = p.v.len();
    if is_direct(p) {
        "direct"
    } else if p.is_caustic() {
        "E D S+ (caustic)"
    } else if n >= 3 && p.v[1].is_specular() {
        match p.first_connectable() {
            Some(c) if c + 1 < n && p.v[c + 1].is_specular() => "E S+ D S+",
            Some(c) if c + 1 < n => "E S+ D (D|L)",
            _ => "E S+ L",
        }
    } else {
        "other (E D D…, E L)"
    }
}

#[derive(Default, Debug)]
struct Row {
    /// Σ E of the class's seeds (all of them).
    energy: f64,
    /// Σ E of its chain-running seeds.
    chained: f64,
    /// Σ E of those no kernel applies to.
    frozen: f64,
    /// Σ E of those whose one test chain never moved.
    stuck: f64,
}

fn coverage(scene: &Arc<Scene>, space: KernelSpace) -> BTreeMap<&'static str, Row> {
    let mut s = RenderSettings { integrator: IntegratorKind::Pmcer, width: RES, height: RES, seed: 7, ..RenderSettings::default() };
    s.pmcer.kernels = space;
    let world = World::new(scene.clone(), s);
    let sv = FrameViews::new(&world);
    let view = sv.frame(0);
    let kernels = pmcer::kernels(&world);
    let pks = pmcer::pss_kernels(&world);
    let pspace = pss::Space { width: RES as f32, height: RES as f32, frames: world.settings.frames() };
    let mode = world.settings.pmcer.direct;
    let n_equal = world.settings.pmcer.n_equal;
    let table = AlphaTable::default();
    let mut rows: BTreeMap<&'static str, Row> = BTreeMap::new();
    for pi in 0..RES * RES {
        for i in 0..PER_PIXEL {
            let mut rng = Stream::from_keys(&[0xc0, pi as u64, i as u64]);
            let film = [(pi % RES) as f32 + (i as f32 + rng.next_f32()) / PER_PIXEL as f32, (pi / RES) as f32 + rng.next_f32()];
            // The numbers recorded, as pss seeds' are (mod.rs).
            let (seeds, coords) = common::recorded_sample(&world, view, film, &mut rng, Stream::from_keys(&[0xc1, pi as u64, i as u64]));
            for (si, sd) in seeds.into_iter().enumerate() {
                let e = sd.contrib.luminance() as f64;
                let row = rows.entry(class(&sd.path)).or_default();
                row.energy += e;
                if deposits_directly(mode, &sd.path) {
                    continue;
                }
                row.chained += e;
                let mut crng = Stream::from_keys(&[0xc2, pi as u64, i as u64, si as u64]);
                let mut rc = PathCounters::default();
                let moved = if space == KernelSpace::Pss {
                    if pks.is_empty() {
                        row.frozen += e;
                        false
                    } else {
                        let target = PathTarget { sv: &sv, technique: sd.technique, direct: mode };
                        let mut x = pss::Current { state: pss::State { film, frame: 0, coords: coords.clone() }, f: sd.contrib.luminance(), color: sd.contrib / sd.contrib.luminance() };
                        (0..n_equal).any(|_| matches!(pss::step(&pks, &pspace, &target, &mut x, &mut crng, &mut rc), pss::Step::Proposed { moved: true, .. }))
                    }
                } else {
                    let set: Vec<usize> = (0..kernels.len()).filter(|&k| kernels[k].applies(&sd.path)).collect();
                    if set.is_empty() {
                        row.frozen += e;
                    }
                    let (mut y, mut c) = (sd.path.clone(), sd.contrib / sd.contrib.luminance());
                    (0..n_equal).any(|_| matches!(step(&sv, &kernels, &table, &set, &mut y, &mut c, &mut crng, &mut rc), Step::Proposed { moved: true, .. }))
                };
                if !moved {
                    row.stuck += e;
                }
            }
        }
    }
    rows
}

/// Prints the table and returns the classes above 1% of the energy whose
/// frozen share is 1% or more.
fn report(name: &str, space: KernelSpace, rows: &BTreeMap<&'static str, Row>) -> Vec<String> {
    let total: f64 = rows.values().map(|r| r.energy).sum();
    let verbose = std::env::var("SWEEP_TEST_VERBOSE").is_ok();
    let mut over = Vec::new();
    for (c, r) in rows {
        let share = r.energy / total;
        let (frozen, stuck) = if r.chained > 0.0 { (r.frozen / r.chained, r.stuck / r.chained) } else { (0.0, 0.0) };
        if verbose {
            eprintln!("coverage {name} {space:?}: {c:<22} energy {:>6.2}%  frozen {:>6.2}%  stuck {:>6.2}%{}", 100.0 * share, 100.0 * frozen, 100.0 * stuck, if r.chained > 0.0 { "" } else { "  (no chains)" });
        }
        if share > 0.01 && frozen >= 0.01 {
            over.push(format!("{c}: {:.1}% of the energy, {:.1}% frozen", 100.0 * share, 100.0 * frozen));
        }
    }
    over
}

fn scenes() -> Vec<(&'static str, Arc<Scene>)> {
    vec![
        ("cornell-caustics", Arc::new(sweep_scenegen::demos::cornell_caustics())),
        ("cb1", Arc::new(sweep_scenegen::paper::cb1())),
        ("chess", Arc::new(sweep_scenegen::paper::chess())),
    ]
}

#[test]
fn pss_chains_freeze_no_path_class() {
    for (name, scene) in scenes() {
        let rows = coverage(&scene, KernelSpace::Pss);
        let over = report(name, KernelSpace::Pss, &rows);
        assert!(over.is_empty(), "{name}, pss kernels: {}", over.join("; "));
        // Power: the scene has chain-running classes at all.
        assert!(rows.values().any(|r| r.chained > 0.0), "{name}: no chains");
    }
}

/// The path-space kernels: the classes they are built for stay below 1%
/// frozen; E S+ D S+ (no kernel applies) is measured and printed (issue 10
/// §Why 1).
#[test]
fn path_kernels_freeze_only_the_eye_specular_classes() {
    for (name, scene) in scenes() {
        let rows = coverage(&scene, KernelSpace::Path);
        let over = report(name, KernelSpace::Path, &rows);
        if std::env::var("SWEEP_TEST_VERBOSE").is_ok() {
            // The integrator's own counter on one task, for comparison with
            // the expected share above (all classes together).
            let world = World::new(scene.clone(), RenderSettings { integrator: IntegratorKind::Pmcer, width: RES, height: RES, seed: 7, ..RenderSettings::default() });
            let pre = pmcer::preprocess::run(&world);
            let (_, st) = pmcer::run_task_with_stats(&world, &pre, sweep_core::TaskKey { iteration: 0, frame: 0 });
            let (f, c) = rows.values().fold((0.0, 0.0), |a, r| (a.0 + r.frozen, a.1 + r.chained));
            eprintln!("coverage {name} Path: frozen steps {:.2}% expected from the seeds, {:.2}% in a task ({} of {} steps)", 100.0 * f / c, 100.0 * st.frozen_steps as f64 / st.steps as f64, st.frozen_steps, st.steps);
        }
        let unexpected: Vec<&String> = over.iter().filter(|o| !o.starts_with("E S+ D S+")).collect();
        assert!(unexpected.is_empty(), "{name}, path kernels: {unexpected:?}");
    }
}
