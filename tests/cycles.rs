//! End-to-end comparison with Cycles (issue 12): a scene built from nothing
//! in Blender 5.0 and written by Blender's own glTF exporter
//! (`data/blender/lamps.glb`: a point and a spot lamp, an emissive panel, a
//! rough gold sphere, a Lambertian box, a moving solid glass sphere, a
//! moving camera) loads with no warning, and `pt` and
//! `pmcer-time` render its Blender frames 1–3 as Cycles does
//! (`data/blender/lamps/frame_000f.exr`, 8192 spp over 4 seeds, with the
//! per-pixel standard error of that mean in `frame_000f.stderr.exr`).
//! `bench/blender/cycles_reference.py` made both; this test needs no
//! Blender. A second export, `checker.glb`, adds a checker-textured floor;
//! a third, `principled.glb`, is the room with only a box at Principled's
//! defaults lit from the side by the point lamp (the base weighting of
//! `--layering cycles`, sweep_scene::layering); a fourth, `metal.glb`, one
//! rough gold sphere rendered by Cycles with Multiscatter GGX (sweep's
//! `--multiscatter`).
//! docs/blender.md ("Matching Cycles") says which Cycles settings
//! make it compute sweep's estimator and what was measured.
//!
//! The statistics are the ensemble bias test of sweep-metrics
//! ([`sweep_metrics::ensemble::ensemble_bias`]): K renders with independent
//! seeds, 8×8 luminance blocks, each block's error bar from the spread of
//! its K means (right for PMC-ER, whose chains correlate pixels) plus the
//! reference's own block error from its per-pixel standard errors. A block
//! z is then Student-t with at least K − 1 degrees of freedom, so every
//! block is held to [`t_crit`]`(blocks, K − 1)` (Bonferroni at the crate's
//! family-wise 1e-4), and the global relative difference both within 1%
//! and within `t_crit(1, K − 1)` of its own error (and that error small
//! enough for the 1% to mean something).
//!
//! `SWEEP_CYCLES_DUMP=DIR` writes each integrator's mean frames there as
//! EXR, to look at a disagreement.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use sweep_core::{IntegratorKind, RenderSettings, TaskKey, World};
use sweep_film::FrameBuffer;
use sweep_metrics::Image;
use sweep_metrics::ensemble::{EnsembleBias, ensemble_bias};
use sweep_scene::Scene;
use sweep_tests::{FAMILY_ALPHA, t_crit, t_quantile_two_sided, two_sided_p, two_sided_t_p};

const FPS: f32 = 24.0;
/// Blender frames 1, 2, 3 (sweep frame k is Blender frame k at the same fps).
const FRAMES: std::ops::Range<u32> = 1..4;

/// The frames a variant's references cover (`principled`: Blender frame 1).
fn frames(variant: &str) -> std::ops::Range<u32> {
    if variant.starts_with("principled") || variant == "metal" { 1..2 } else { FRAMES }
}
const RES: u32 = 64;
const BLOCK: u32 = 8;

fn data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/blender")
}

/// The export a variant's references render (`principled_multiscatter`:
/// `principled.glb` rendered by Cycles with Multiscatter GGX).
fn glb(variant: &str) -> &str {
    variant.strip_suffix("_multiscatter").unwrap_or(variant)
}

fn scene(variant: &str) -> Arc<Scene> {
    let path = data().join(format!("{}.glb", glb(variant)));
    let scene = sweep_scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(scene.warnings.is_empty(), "a Blender export of lamps, rough metal and glass must load as it is: {:?}", scene.warnings);
    let lamps = if variant.starts_with("principled") || variant == "metal" { 1 } else { 2 };
    assert_eq!(scene.lights.len(), lamps, "the point lamp (and the spot lamp)");
    Arc::new(scene)
}

fn image(px: impl Iterator<Item = [f32; 3]>) -> Image {
    Image::new(RES, RES, px.collect())
}

/// The Cycles means and their standard errors, one image per frame.
fn reference(variant: &str) -> (Vec<Image>, Vec<Image>) {
    let read = |name: String| {
        let p = data().join(variant).join(name);
        let (w, h, px) = sweep_film::io::read_exr(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((w, h), (RES, RES), "{}", p.display());
        image(px.into_iter())
    };
    frames(variant).map(|f| (read(format!("frame_{f:04}.exr")), read(format!("frame_{f:04}.stderr.exr")))).unzip()
}

fn settings(variant: &str, integrator: IntegratorKind, seed: u64) -> RenderSettings {
    RenderSettings {
        integrator,
        width: RES,
        height: RES,
        fps: FPS,
        first_frame: frames(variant).start,
        end_frame: frames(variant).end,
        seed,
        ..RenderSettings::default()
    }
}

/// One iteration over every frame, merged as the coordinator merges tasks
/// (a task's deposits on other frames land there).
fn render(world: &World) -> Vec<Image> {
    let s = &world.settings;
    let integrator = sweep_integrators::for_settings(s);
    let mut acc: BTreeMap<u32, FrameBuffer> = s.frames().map(|k| (k, FrameBuffer::new(s.width, s.height))).collect();
    for k in s.frames() {
        let r = integrator.run_task(world, TaskKey { iteration: 0, frame: k });
        assert_eq!(r.stats.non_finite, 0, "non-finite samples in frame {k}");
        r.merge_into(&mut acc);
    }
    acc.values().map(|b| image(b.px.iter().map(|p| p.map(|v| v as f32)))).collect()
}

/// The ensemble statistics of `runs` against the variant's Cycles
/// reference, with the block and global critical values of the module docs.
fn against_cycles(variant: &str, name: &str, runs: &[Vec<Image>]) -> (EnsembleBias, f64, f64) {
    let (mean, se) = reference(variant);
    let lit = mean.iter().flat_map(|im| &im.px).filter(|p| sweep_metrics::luminance(**p) > 0.0).count();
    assert!(lit * 10 > 9 * mean.len() * (RES * RES) as usize, "reference mostly black: the test would be vacuous");
    let eb = ensemble_bias(runs, &mean, Some(&se), BLOCK);
    if let Some(dir) = std::env::var_os("SWEEP_CYCLES_DUMP") {
        // The mean over the runs, per frame, for looking at the difference.
        for (k, f) in frames(variant).enumerate() {
            let px: Vec<[f32; 3]> = (0..(RES * RES) as usize)
                .map(|i| [0, 1, 2].map(|c| runs.iter().map(|r| r[k].px[i][c]).sum::<f32>() / runs.len() as f32))
                .collect();
            let p = Path::new(&dir).join(format!("{variant}_{name}_{f:04}.exr"));
            sweep_film::write_exr(&p, RES, RES, &px).unwrap_or_else(|e| panic!("{e}"));
        }
    }
    let dof = runs.len() as u32 - 1;
    let (crit, gcrit) = (t_crit(eb.blocks, dof), t_crit(1, dof));
    eprintln!(
        "{name} vs Cycles: {} runs, {} blocks: global {:+.3}% (z {:+.2}), rms z {:.2}, worst |z| {:.2} (critical {crit:.2}), \
         blocks over the normal's {:.2}: {}",
        eb.runs,
        eb.blocks,
        100.0 * eb.global_rel,
        eb.global_z,
        eb.rms_z,
        eb.max_abs_z,
        eb.critical_z,
        eb.over_critical
    );
    (eb, crit, gcrit)
}

fn compare(variant: &str, name: &str, runs: &[Vec<Image>]) -> EnsembleBias {
    let (eb, crit, gcrit) = against_cycles(variant, name, runs);
    assert!(eb.max_abs_z < crit, "{name}: a block differs from Cycles beyond |t| = {crit:.2}: {eb:?}");
    assert!(eb.global_z.abs() < gcrit, "{name}: global difference beyond |t| = {gcrit:.2}: {eb:?}");
    assert!(eb.global_rel.abs() <= 0.01, "{name}: global bias {:.3}% over 1%: {eb:?}", 100.0 * eb.global_rel);
    // The 1% bound must be a real one: the global error bar well inside it.
    let rel_se = if eb.global_z != 0.0 { (eb.global_rel / eb.global_z).abs() } else { 0.0 };
    assert!(rel_se * gcrit < 0.01, "{name}: too noisy to resolve 1% (global relative se {rel_se:.4})");
    eb
}

fn runs(variant: &str, integrator: IntegratorKind, k: u64, tweak: impl Fn(&mut RenderSettings)) -> Vec<Vec<Image>> {
    let scene = scene(variant);
    (0..k)
        .map(|r| {
            let mut s = settings(variant, integrator, 7100 + r);
            tweak(&mut s);
            render(&World::new(scene.clone(), s))
        })
        .collect()
}

#[test]
fn blender_export_loads_without_warnings() {
    let s = scene("lamps");
    // The closed glass sphere is read as the solid Cycles renders.
    assert_eq!(s.glass.len(), 1, "one undecided glass material: {:?}", s.glass);
    let g = &s.glass[0];
    assert!(g.closed && g.meshes.len() == 1, "{g:?}");
    assert!(
        matches!(s.materials[g.material as usize].kind, sweep_scene::MaterialKind::Glass { thin: false, .. }),
        "{:?}",
        s.materials[g.material as usize]
    );
}

#[test]
fn pt_matches_cycles() {
    compare("lamps", "pt", &runs("lamps", IntegratorKind::Pt, 32, |s| s.spp = 8));
}

#[test]
fn pmcer_time_matches_cycles() {
    // 48 runs: at the default chain energy (κ = 2, half the chains) 32 runs
    // left the global error bar at 0.25 %, too wide to resolve the 1 %.
    compare("lamps", "pmcer-time", &runs("lamps", IntegratorKind::PmcerTime, 48, |s| s.pmcer.preprocess_spp = 4));
}

/// The same room with a checker-textured floor (`checker.glb`: an 8×8
/// checker image of linear 0.7 and 0.2 through an Image Texture node with
/// *Closest* interpolation, which the exporter writes as nearest
/// filtering; Cycles reference 4 seeds × 1024 spp): the texture path
/// (sRGB decoding, UV orientation, sampler) against Cycles.
///
/// Run with `--sampler lhs`. With padded Sobol at these 8 spp the block
/// test fails (4 of 192 blocks beyond the normal's 4.56, worst |z| 6.38
/// against the critical 6.30, rms z 1.73) although nothing systematic is
/// there: with 64 spp per run the worst block is 4.53 and the rms z 1.33,
/// the same as Latin hypercube's 4.76 and 1.27 (measured once each). At
/// 8 spp a stratified render's block means are rare fireflies over a small
/// remainder, whose 32-run variance understates their spread, and the
/// t-test's tails no longer hold. The samplers agree block by block
/// (`checker_floor_pt_samplers_agree`). Both resolve, at 64 spp, a global
/// difference from Cycles of −0.15 % to −0.21 % (z −3.0 to −4.7) that
/// is well inside the 1 % this test allows; its cause is not known
/// (docs/benchmarks.md §14).
#[test]
fn checker_floor_pt_matches_cycles() {
    compare(
        "checker",
        "pt",
        &runs("checker", IntegratorKind::Pt, 32, |s| {
            s.spp = 8;
            s.sampler = sweep_core::SamplerKind::Lhs;
        }),
    );
}

/// The textured floor through PMC-ER with time perturbation: seeds, chains
/// and their deposits all read the texel through `Scene::material_at`.
#[test]
fn checker_floor_pmcer_time_matches_cycles() {
    // 48 runs, as `pmcer_time_matches_cycles`.
    compare("checker", "pmcer-time", &runs("checker", IntegratorKind::PmcerTime, 48, |s| s.pmcer.preprocess_spp = 4));
}

/// A box at Principled's defaults (roughness 0.5, IOR 1.5, Specular IOR
/// Level 0.5: the GGX layer over a diffuse base) in the room lit by the
/// point lamp alone, which reaches the box's front faces at 70–80° from
/// their normals (`principled.glb`; Cycles reference 16 seeds × 2048 spp of
/// Blender frame 1). With Cycles' base weighting (the default
/// `--layering cycles`) sweep matches; the guard below shows the
/// comparison resolves the reciprocal coupling's difference.
#[test]
fn principled_default_box_pt_matches_cycles() {
    compare("principled", "pt", &runs("principled", IntegratorKind::Pt, 32, |s| s.spp = 16));
}

#[test]
fn principled_default_box_pmcer_time_matches_cycles() {
    compare("principled", "pmcer-time", &runs("principled", IntegratorKind::PmcerTime, 32, |s| s.pmcer.preprocess_spp = 4));
}

/// The same render with the reciprocal coupling (`--layering
/// reciprocal`, sweep's model before) is far outside the critical value
/// on the box's blocks: the comparison above would catch it.
#[test]
fn principled_reciprocal_layering_is_caught_by_the_comparison() {
    let runs = runs("principled", IntegratorKind::Pt, 16, |s| {
        s.spp = 16;
        s.layering = sweep_scene::Layering::Reciprocal;
    });
    let (eb, crit, _) = against_cycles("principled", "pt, reciprocal", &runs);
    assert!(eb.max_abs_z > 2.0 * crit, "the reciprocal base should differ from Cycles by far more than the noise: {eb:?}");
}

/// One rough gold sphere (metallic 1, roughness 0.5) in the room lit by the
/// point lamp, rendered by Cycles with Blender's default *Multiscatter
/// GGX* (`metal.glb`; 16 seeds × 2048 spp of Blender frame 1): sweep with
/// `--multiscatter` (sweep_shading::ggx_energy) matches it.
#[test]
fn metal_multiscatter_pt_matches_cycles() {
    compare("metal", "pt --multiscatter", &runs("metal", IntegratorKind::Pt, 32, |s| {
        s.spp = 16;
        s.multiscatter = true;
    }));
}

#[test]
fn metal_multiscatter_pmcer_time_matches_cycles() {
    compare("metal", "pmcer-time --multiscatter", &runs("metal", IntegratorKind::PmcerTime, 32, |s| {
        s.pmcer.preprocess_spp = 4;
        s.multiscatter = true;
    }));
}

/// Without the compensation (single-scattering GGX, the default) the
/// sphere's blocks are darker than Cycles' Multiscatter GGX beyond the
/// critical value: the comparison above resolves what the setting changes.
#[test]
fn metal_single_scattering_is_caught_by_the_comparison() {
    let runs = runs("metal", IntegratorKind::Pt, 16, |s| s.spp = 16);
    let (eb, crit, _) = against_cycles("metal", "pt, single scattering", &runs);
    assert!(eb.max_abs_z > crit, "single-scattering GGX should differ from Cycles' Multiscatter GGX beyond the noise: {eb:?}");
}

/// The default-Principled box against Cycles' default distribution,
/// Multiscatter GGX (`principled_multiscatter/`: `principled.glb` rendered
/// with it, 16 seeds × 2048 spp): with `--multiscatter` the layer's lobe
/// and the base's weight follow Cycles' (plastic.rs) and agree. On this
/// scene the distribution's effect is below the comparison's resolution
/// (single scattering against the same reference: global −0.08%, worst
/// |z| 2.63), so this checks consistency only; the furnace tests of
/// crates/shading/tests/gltf_bsdf.rs carry the compensation itself.
#[test]
fn principled_multiscatter_pt_matches_cycles() {
    compare("principled_multiscatter", "pt --multiscatter", &runs("principled_multiscatter", IntegratorKind::Pt, 32, |s| {
        s.spp = 16;
        s.multiscatter = true;
    }));
}

/// The t tails [`t_crit`] relies on, against tabulated quantiles
/// (Abramowitz & Stegun table 26.10) and the normal limit.
#[test]
fn student_t_tails_match_the_tables() {
    for (t, dof, p) in [(12.706_2, 1, 0.05), (4.302_7, 2, 0.05), (2.228_1, 10, 0.05), (4.032_1, 5, 0.01), (3.646_0, 30, 0.001)] {
        let got = t_quantile_two_sided(p, dof);
        assert!((got - t).abs() < 1e-3 * t, "dof {dof}, p {p}: {got} vs the table's {t}");
    }
    // Cauchy: P(|T| > t) = 1 − (2/π) atan t exactly.
    for t in [0.3, 1.0, 7.0] {
        assert!((two_sided_t_p(t, 1) - (1.0 - 2.0 / std::f64::consts::PI * f64::atan(t))).abs() < 1e-12);
    }
    // Many degrees of freedom: the normal's tail.
    for z in [1.0, 3.0, 4.5] {
        let (t, n) = (two_sided_t_p(z, 20_000), two_sided_p(z));
        assert!((t - n).abs() < 0.01 * n, "z {z}: {t} vs {n}");
    }
    assert!((two_sided_t_p(t_crit(200, 15), 15) - FAMILY_ALPHA / 200.0).abs() < 1e-9);
}

/// The path tracer's two samplers against each other on the textured room,
/// block by block (the ensemble test with one sampler's 32 runs as the
/// other's reference, each pixel's standard error from its runs): padded
/// Sobol changes the correlations between a pixel's samples, not their
/// mean. Where the Cycles comparisons above lean on a reference of another
/// renderer, this one sees only the sampler.
#[test]
fn checker_floor_pt_samplers_agree() {
    use sweep_core::SamplerKind;
    let lhs = runs("checker", IntegratorKind::Pt, 32, |s| {
        s.spp = 8;
        s.sampler = SamplerKind::Lhs;
    });
    let sobol = runs("checker", IntegratorKind::Pt, 32, |s| {
        s.spp = 8;
        s.seed += 1000;
    });
    let k = lhs.len() as f32;
    let frames = lhs[0].len();
    let (mut mean, mut se) = (Vec::new(), Vec::new());
    for f in 0..frames {
        let n = lhs[0][f].px.len();
        let m: Vec<[f32; 3]> = (0..n).map(|i| [0, 1, 2].map(|c| lhs.iter().map(|r| r[f].px[i][c]).sum::<f32>() / k)).collect();
        let s: Vec<[f32; 3]> = (0..n)
            .map(|i| [0, 1, 2].map(|c| (lhs.iter().map(|r| (r[f].px[i][c] - m[i][c]).powi(2)).sum::<f32>() / (k - 1.0) / k).sqrt()))
            .collect();
        mean.push(image(m.into_iter()));
        se.push(image(s.into_iter()));
    }
    let eb = ensemble_bias(&sobol, &mean, Some(&se), BLOCK);
    let dof = sobol.len() as u32 - 1;
    let crit = t_crit(eb.blocks, dof);
    eprintln!("sobol vs lhs: {eb:?}, critical {crit:.2}");
    assert!(eb.max_abs_z < crit, "padded Sobol against Latin hypercube beyond |t| = {crit:.2}: {eb:?}");
    assert!(eb.global_z.abs() < t_crit(1, dof), "{eb:?}");
}
