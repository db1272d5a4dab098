//! What every subcommand shares: loading a scene, the settings in force,
//! which integrators this build can run, reading frames back, the machine.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use sweep_coordinator::cli::RenderFlags;
use sweep_metrics::Image;
use sweep_core::{IntegratorKind, RenderSettings};
use sweep_scene::Scene;

/// Every integrator the report knows, in report order. A new integrator is
/// one entry here (and in `parse_integrator`); whether this build can run
/// it is asked of the coordinator's own settings resolution.
pub const ALL_INTEGRATORS: [IntegratorKind; 3] = [IntegratorKind::Pt, IntegratorKind::Pmcer, IntegratorKind::PmcerTime];

pub fn parse_integrator(s: &str) -> Result<IntegratorKind> {
    ALL_INTEGRATORS
        .into_iter()
        .find(|i| i.name() == s.trim())
        .with_context(|| format!("integrator '{s}': expected one of pt, pmcer, pmcer-time"))
}

/// Whether this build renders with `i`: the coordinator's `--integrator`
/// check is the single source of truth (it refuses what has no task runner).
pub fn implemented(scene: &Scene, i: IntegratorKind) -> bool {
    let flags = RenderFlags { integrator: Some(i.name().to_string()), ..Default::default() };
    sweep_coordinator::resolve_settings(scene, &flags).is_ok()
}

pub fn load_scene(path: &Path) -> Result<Arc<Scene>> {
    let scene = sweep_scene::load(path).with_context(|| format!("loading {}", path.display()))?;
    Ok(Arc::new(scene))
}

/// The settings the coordinator would use for `--frames`/`--resolution`
/// (flags, then the file's hints, then the defaults), path tracing.
pub fn base_settings(scene: &Scene, frames: Option<&str>, resolution: Option<&str>) -> Result<RenderSettings> {
    let flags = RenderFlags { frames: frames.map(str::to_string), resolution: resolution.map(str::to_string), ..Default::default() };
    let s = sweep_coordinator::resolve_settings(scene, &flags).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(s)
}

/// A scene's short name: its file stem.
pub fn scene_name(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into())
}

pub fn read_frame(dir: &Path, frame: u32) -> Result<Image> {
    let p = dir.join(sweep_coordinator::output::frame_name(frame, "exr"));
    let (w, h, px) = sweep_film::read_exr(&p)?;
    Ok(Image::new(w, h, px))
}

pub fn read_frames(dir: &Path, frames: std::ops::Range<u32>) -> Result<Vec<Image>> {
    frames.map(|f| read_frame(dir, f)).collect()
}

/// Parse "2,4,8" into numbers.
pub fn parse_list<T: std::str::FromStr>(s: &str, what: &str) -> Result<Vec<T>> {
    let v: Result<Vec<T>, _> = s.split(',').filter(|x| !x.trim().is_empty()).map(|x| x.trim().parse::<T>()).collect();
    match v {
        Ok(v) if !v.is_empty() => Ok(v),
        _ => bail!("{what} '{s}': expected a comma-separated list"),
    }
}

/// The machine, for the reports: cores, CPU model, load when measured.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Machine {
    pub cores: usize,
    pub cpu: String,
    /// 1-, 5- and 15-minute load averages at the start and at the end.
    pub load_start: String,
    pub load_end: String,
}

pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

pub fn machine_start() -> Machine {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| "unknown".into());
    Machine {
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        cpu,
        load_start: load_average(),
        load_end: String::new(),
    }
}

/// A quiet progress callback for `sweep_coordinator::render`.
pub fn quiet(_: sweep_coordinator::embedded::Progress) {}

pub fn ensure_dir(p: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(p).with_context(|| format!("{}: cannot create folder", p.display()))?;
    Ok(p.to_path_buf())
}

/// Format a float compactly for tables.
pub fn sci(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    if (1e-2..1e4).contains(&v.abs()) { format!("{v:.4}") } else { format!("{v:.3e}") }
}
