//! Converged references: independent path-traced passes per frame,
//! accumulated as Σx and Σx² so every reference knows its own per-pixel
//! standard error. Cached outside git (default `refs/`), keyed by the scene's
//! bytes and every setting the picture depends on, one file per frame, so a
//! run can stop at any pass and the next one resumes there.
//!
//! Layout: `REFS/<scene>-<key>/` holds `meta.json` (what the key covers),
//! and per frame `frame_KKKK.acc` (the accumulators, binary), `frame_KKKK.exr`
//! (the mean), `frame_KKKK.stderr.exr` (standard error of the mean per pixel
//! and channel), `frame_KKKK.png` (preview), and `reference.json` (passes,
//! samples per pixel, mean relative standard error and seconds per frame).
//!
//! References use their own seed ([`REF_SEED`]) so they never share samples
//! with the runs they judge (those use seed 0 by default: a reference made
//! from the same streams would be correlated with them and flatter them).

use anyhow::{Context, Result, bail};
use serde_json::json;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;
use sweep_metrics::{Image, PassStats};
use sweep_core::{IntegratorKind, RenderSettings, TaskKey, World};
use sweep_scene::Scene;

/// Seed of every reference ("REFERENCE").
pub const REF_SEED: u64 = 0x5245_4645_5245_4e43;
const MAGIC: &[u8; 8] = b"SWREFAC1";

#[derive(Clone, Debug)]
pub struct RefOptions {
    pub refs: PathBuf,
    /// Samples per pixel of one pass (one independent estimate).
    pub spp_per_pass: u32,
    /// Total samples per pixel wanted per frame (rounded up to whole passes).
    pub target_spp: u64,
    /// Stop this invocation after this many seconds (whole passes); resumable.
    pub max_seconds: Option<f64>,
    pub verbose: bool,
}

pub struct Reference {
    pub dir: PathBuf,
    pub frames: Vec<u32>,
    pub mean: Vec<Image>,
    pub stderr: Vec<Image>,
    pub passes: Vec<u64>,
    pub spp_per_pass: u32,
}

impl Reference {
    pub fn min_spp(&self) -> u64 {
        self.passes.iter().copied().min().unwrap_or(0) * self.spp_per_pass as u64
    }
    /// Mean over frames of the mean relative standard error.
    pub fn mean_rel_stderr(&self) -> f64 {
        let eps = 0.1 * sweep_metrics::RELMSE_EPS.sqrt();
        let mut s = 0.0;
        let mut n = 0usize;
        for (m, e) in self.mean.iter().zip(&self.stderr) {
            for (a, b) in m.px.iter().zip(&e.px) {
                for c in 0..3 {
                    s += b[c] as f64 / (a[c] as f64 + eps);
                    n += 1;
                }
            }
        }
        s / n.max(1) as f64
    }
}

/// The settings a reference depends on (integrator pt, the reference seed).
pub fn reference_settings(base: &RenderSettings, spp_per_pass: u32) -> RenderSettings {
    RenderSettings {
        integrator: IntegratorKind::Pt,
        spp: spp_per_pass.max(1),
        iterations: 1,
        time_budget: None,
        seed: REF_SEED,
        // Independent frames: a reference's frames need not share noise,
        // and its cache key (below) predates frame-coherent seeds.
        coherent_frames: 1,
        ..base.clone()
    }
}

/// Cache folder of a reference: scene bytes (the file and its sibling
/// `.bin`) and every setting that changes the picture.
pub fn cache_dir(scene_path: &Path, s: &RenderSettings, refs: &Path) -> Result<PathBuf> {
    let mut h = Sha256::new();
    let bytes = std::fs::read(scene_path).with_context(|| format!("reading {}", scene_path.display()))?;
    h.update(&bytes);
    let bin = scene_path.with_extension("bin");
    if let Ok(b) = std::fs::read(&bin) {
        h.update(&b);
    }
    let key = json!({
        "width": s.width, "height": s.height, "fps": s.fps, "shutter": s.shutter, "start": s.start,
        "max_depth": s.max_depth, "rr_depth": s.rr_depth, "spp_per_pass": s.spp, "seed": s.seed,
    });
    h.update(key.to_string().as_bytes());
    let d = h.finalize();
    let hex: String = d.iter().take(6).map(|b| format!("{b:02x}")).collect();
    Ok(refs.join(format!("{}-{}x{}-{hex}", crate::common::scene_name(scene_path), s.width, s.height)))
}

fn acc_path(dir: &Path, frame: u32) -> PathBuf {
    dir.join(format!("frame_{frame:04}.acc"))
}

fn save_acc(path: &Path, ps: &PassStats, seconds: f64) -> Result<()> {
    let mut b = Vec::with_capacity(40 + ps.sum.len() * 48);
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&ps.width.to_le_bytes());
    b.extend_from_slice(&ps.height.to_le_bytes());
    b.extend_from_slice(&ps.passes.to_le_bytes());
    b.extend_from_slice(&seconds.to_le_bytes());
    for v in ps.sum.iter().chain(&ps.sum_sq) {
        for c in v {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    sweep_film::io::write_bytes(path, &b)?;
    Ok(())
}

fn load_acc(path: &Path, w: u32, h: u32) -> Result<Option<(PassStats, f64)>> {
    let Ok(b) = std::fs::read(path) else { return Ok(None) };
    let n = w as usize * h as usize;
    if b.len() != 32 + n * 48 || &b[..8] != MAGIC {
        bail!("{}: not a reference accumulator for {w}x{h} (delete it to start over)", path.display());
    }
    let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    let f64_at = |o: usize| f64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    if (u32_at(8), u32_at(12)) != (w, h) {
        bail!("{}: accumulator is {}x{}, expected {w}x{h}", path.display(), u32_at(8), u32_at(12));
    }
    let mut ps = PassStats::new(w, h);
    ps.passes = u64_at(16);
    let seconds = f64_at(24);
    let mut o = 32;
    for v in ps.sum.iter_mut() {
        for c in v.iter_mut() {
            *c = f64_at(o);
            o += 8;
        }
    }
    for v in ps.sum_sq.iter_mut() {
        for c in v.iter_mut() {
            *c = f64_at(o);
            o += 8;
        }
    }
    Ok(Some((ps, seconds)))
}

fn write_outputs(dir: &Path, frame: u32, ps: &PassStats) -> Result<()> {
    let (m, e) = (ps.mean(), ps.stderr());
    sweep_film::write_exr(&dir.join(format!("frame_{frame:04}.exr")), m.width, m.height, &m.px)?;
    sweep_film::write_exr(&dir.join(format!("frame_{frame:04}.stderr.exr")), e.width, e.height, &e.px)?;
    sweep_film::write_png(&dir.join(format!("frame_{frame:04}.png")), m.width, m.height, &m.px)?;
    Ok(())
}

/// Render (or resume) the reference for `base`'s frames until every frame
/// has `target_spp` samples per pixel or `max_seconds` have passed, then
/// load it. Passes go round-robin over the frames so all of them converge
/// together; each frame's accumulator is saved after each of its passes.
pub fn ensure(scene_path: &Path, scene: &Arc<Scene>, base: &RenderSettings, o: &RefOptions) -> Result<Reference> {
    let s = reference_settings(base, o.spp_per_pass);
    let dir = cache_dir(scene_path, &s, &o.refs)?;
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create reference folder", dir.display()))?;
    let meta = json!({
        "scene": scene_path.display().to_string(),
        "integrator": "pt",
        "settings": s,
        "note": "per frame: frame_KKKK.acc = passes, seconds, Σx, Σx² (f64 LE); .exr mean; .stderr.exr standard error of the mean",
    });
    sweep_film::write_json(&dir.join("meta.json"), &meta)?;
    let frames: Vec<u32> = s.frames().collect();
    let want_passes = o.target_spp.div_ceil(s.spp as u64).max(2);
    let mut stats: Vec<(PassStats, f64)> = frames
        .iter()
        .map(|&f| Ok(load_acc(&acc_path(&dir, f), s.width, s.height)?.unwrap_or_else(|| (PassStats::new(s.width, s.height), 0.0))))
        .collect::<Result<_>>()?;
    let started = Instant::now();
    let world = World::new(scene.clone(), s.clone());
    let integrator = sweep_integrators::for_settings(&s);
    let mut rendered_any = false;
    'outer: loop {
        let mut progressed = false;
        for (i, &f) in frames.iter().enumerate() {
            let (ps, secs) = &mut stats[i];
            if ps.passes >= want_passes {
                continue;
            }
            if o.max_seconds.is_some_and(|m| started.elapsed().as_secs_f64() >= m) {
                break 'outer;
            }
            let t = Instant::now();
            let pass = ps.passes as u32;
            let r = integrator.run_task(&world, TaskKey { iteration: pass, frame: f });
            ps.add(&r.buffer.px);
            *secs += t.elapsed().as_secs_f64();
            save_acc(&acc_path(&dir, f), ps, *secs)?;
            progressed = true;
            rendered_any = true;
            if o.verbose && (ps.passes.is_power_of_two() || ps.passes == want_passes) {
                eprintln!(
                    "reference {}: frame {f} pass {}/{want_passes} ({} spp, rel. stderr {:.4}, {:.1} s)",
                    dir.display(),
                    ps.passes,
                    ps.passes * s.spp as u64,
                    ps.mean_rel_stderr(),
                    *secs
                );
            }
        }
        if !progressed {
            break;
        }
    }
    let mut summary = Vec::new();
    for (i, &f) in frames.iter().enumerate() {
        let (ps, secs) = &stats[i];
        if ps.passes == 0 {
            bail!("reference frame {f} has no pass yet (time limit too short?)");
        }
        if rendered_any || !dir.join(format!("frame_{f:04}.stderr.exr")).exists() {
            write_outputs(&dir, f, ps)?;
        }
        summary.push(json!({
            "frame": f, "passes": ps.passes, "spp": ps.passes * s.spp as u64,
            "mean_rel_stderr": ps.mean_rel_stderr(), "seconds": secs,
        }));
    }
    sweep_film::write_json(&dir.join("reference.json"), &json!({ "spp_per_pass": s.spp, "seed": s.seed, "frames": summary }))?;
    Ok(Reference {
        dir,
        frames: frames.clone(),
        mean: stats.iter().map(|(p, _)| p.mean()).collect(),
        stderr: stats.iter().map(|(p, _)| p.stderr()).collect(),
        passes: stats.iter().map(|(p, _)| p.passes).collect(),
        spp_per_pass: s.spp,
    })
}
