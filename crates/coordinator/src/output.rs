//! What a render leaves in its output folder (conventions.md, "Frames out").

use anyhow::{Context, Result, bail};
use serde_json::json;
use std::path::Path;
use sweep_film::FrameBuffer;
use sweep_render::World;
use sweep_scene::Scene;

use crate::embedded::RenderReport;

/// Create the folder if needed and prove it is writable before any work
/// starts, so a bad `--out` fails in a second, not after an hour.
pub fn prepare_out_dir(out: &Path) -> Result<()> {
    if out.exists() && !out.is_dir() {
        bail!("{}: output path exists and is not a folder", out.display());
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create output folder", out.display()))?;
    let probe = out.join(format!(".write-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").with_context(|| format!("{}: output folder is not writable", out.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

pub fn frame_name(frame: u32, ext: &str) -> String {
    format!("frame_{frame:04}.{ext}")
}

pub fn write_frame(out: &Path, frame: u32, buf: &FrameBuffer) -> Result<()> {
    let px = buf.to_f32();
    sweep_film::write_exr(&out.join(frame_name(frame, "exr")), buf.width, buf.height, &px)?;
    sweep_film::write_png(&out.join(frame_name(frame, "png")), buf.width, buf.height, &px)?;
    Ok(())
}

/// Peak resident memory of this process (Linux VmHWM), if known.
fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

pub fn write_render_json(out: &Path, scene: &Scene, world: &World, r: &RenderReport) -> Result<()> {
    let s = &world.settings;
    let rays_per_second = if r.totals.seconds > 0.0 { r.totals.rays as f64 / r.seconds } else { 0.0 };
    let v = json!({
        "sweep_version": env!("CARGO_PKG_VERSION"),
        "scene": {
            "path": scene.source.display().to_string(),
            "triangles": scene.triangle_count(),
            "instances": scene.instances.len(),
            "emissive_triangles": world.lights.len(),
            "animation_end_seconds": scene.animation_end,
            "warnings": scene.warnings,
        },
        "settings": s,
        "effects": world.effects,
        "threads": rayon::current_num_threads(),
        "iterations_completed": r.iterations_completed,
        "seconds": r.seconds,
        "samples": r.totals.samples,
        "rays": r.totals.rays,
        "rays_per_second": rays_per_second,
        "samples_per_second": if r.seconds > 0.0 { r.totals.samples as f64 / r.seconds } else { 0.0 },
        "non_finite_samples_dropped": r.totals.non_finite,
        "peak_memory_bytes": peak_rss_bytes(),
        "frames": r.frames,
    });
    let mut v = v;
    if s.integrator != sweep_render::Integrator::Pt {
        v["pmcer"] = pmcer_section(world, r);
    }
    sweep_film::write_json(&out.join("render.json"), &v)?;
    Ok(())
}

/// What PMC-ER did: the preprocess estimates, the kernels the scene called
/// for and why, acceptance rates per perturbation and radius, rejections by
/// cause, population statistics.
fn pmcer_section(world: &World, r: &RenderReport) -> serde_json::Value {
    let pre = world.preprocess();
    let mut all = sweep_render::pmcer::ChainStats::default();
    for f in &r.frames {
        if let Some(c) = &f.chains {
            all.add(c);
        }
    }
    let acceptance: serde_json::Map<String, serde_json::Value> = all
        .proposed
        .iter()
        .map(|(k, &n)| (k.clone(), json!(all.acceptance_sum.get(k).copied().unwrap_or(0.0) / n.max(1) as f64)))
        .collect();
    let kernels: Vec<String> = sweep_render::pmcer::kernels(world).iter().map(|k| k.name()).collect();
    let caustic_reason = if !world.settings.pmcer.caustic {
        "disabled in the settings".to_string()
    } else if world.effects.specular.enabled {
        format!("used: {}", world.effects.specular.reason)
    } else {
        format!("not used: {}", world.effects.specular.reason)
    };
    let fx = &world.effects;
    let time_branch = if world.settings.integrator != sweep_render::Integrator::PmcerTime {
        "not used: frame-by-frame integrator".to_string()
    } else if world.settings.frames().len() < 2 {
        "not used: a single frame is rendered, so pmcer-time is exactly pmcer".to_string()
    } else if !fx.object_motion.enabled && !fx.camera_motion.enabled {
        "shift only: nothing moves, so a time move re-deposits the same path in another frame (a = 1) with no transforms or re-tracing".to_string()
    } else {
        format!(
            "full: rigid transforms and backward re-tracing of specular runs ({}; {}){}",
            fx.object_motion.reason,
            fx.camera_motion.reason,
            if fx.nonrigid_scale.enabled { "; animated scale: area Jacobians applied" } else { "" }
        )
    };
    let p = &world.settings.pmcer;
    let mixture = match p.alpha {
        sweep_render::AlphaMode::Adaptive => "adaptive: α_h per (frame, 32-px tile, kernel), learned in the preprocess from pilot proposals and frozen for the render; the acceptance includes α_h(Y')/α_h(Y) (algorithm.md §5, §6 strict)",
        sweep_render::AlphaMode::Uniform => "uniform over the perturbations that apply to the path's class (state-independent within a class, which every perturbation preserves)",
    };
    let frames_with_caustics = pre.frames.iter().filter(|f| f.r_c2g > 0.0).count();
    let caustic_pool = if !(p.s_caustics > 0.0) {
        "not used: --s-caustics is 0".to_string()
    } else if !world.effects.specular.enabled {
        format!("not used: {}", world.effects.specular.reason)
    } else if frames_with_caustics == 0 {
        "not used: the preprocess found no caustic paths (R_C2G = 0 in every frame)".to_string()
    } else {
        format!(
            "used in {frames_with_caustics} of {} frames (R_C2G > 0): round({} n) extra positions per pixel, caustic paths kept",
            pre.frames.len(),
            p.s_caustics
        )
    };
    json!({
        "caustic_pool": caustic_pool,
        "time_perturbation": time_branch,
        "window_frames_each_side": world.settings.pmcer.window,
        "preprocess": {
            "e_tilde": pre.e_tilde,
            "e_d": pre.e_tilde / world.settings.pmcer.n_equal.max(1) as f64,
            "samples": pre.samples,
            "seconds": pre.seconds,
            "frames": pre.frames,
            "alpha": pre.alpha_summary(),
        },
        "kernels": kernels,
        "caustic_perturbation": caustic_reason,
        "mixture": mixture,
        "acceptance_rate": acceptance,
        "totals": all,
    })
}
