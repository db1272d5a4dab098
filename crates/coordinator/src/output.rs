//! What a render leaves in its output folder (conventions.md, "Frames out").

use anyhow::{Context, Result, bail};
use serde_json::json;
use std::path::Path;
use sweep_film::FrameBuffer;
use sweep_core::{Counters, Integrator, World, task::add_counters};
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

pub fn write_render_json(out: &Path, scene: &Scene, world: &World, integrator: &dyn Integrator, r: &RenderReport) -> Result<()> {
    let s = &world.settings;
    let rays_per_second = if r.totals.seconds > 0.0 { r.totals.rays as f64 / r.seconds } else { 0.0 };
    let v = json!({
        "sweep_version": env!("CARGO_PKG_VERSION"),
        "scene": {
            "path": scene.source.display().to_string(),
            "triangles": scene.triangle_count(),
            "instances": scene.instances.len(),
            "emissive_triangles": world.lights.len(),
            "punctual_lights": scene.lights.iter().map(|l| json!({
                "name": l.name,
                "type": match l.kind {
                    sweep_scene::LightKind::Point => "point",
                    sweep_scene::LightKind::Spot { .. } => "spot",
                    sweep_scene::LightKind::Directional => "directional",
                },
                "range": l.range,
            })).collect::<Vec<_>>(),
            "light_units": {
                "in_force": s.light_units.name(),
                "scale": s.light_units.scale(),
                "meaning": match s.light_units {
                    sweep_scene::LightUnits::Blender => "W/sr = cd/683 and W/m² = lx/683 (Blender's exporter writes cd = 683·P/(4π) and lx = 683·S; Cycles renders I = P/(4π) W/sr, E = S W/m²)",
                    sweep_scene::LightUnits::Literal => "W/sr = cd and W/m² = lx (the numbers taken as they are)",
                },
            },
            // The reading in force of each glass material the file leaves
            // open (no KHR_materials_volume): world.scene has it applied.
            "glass": {
                "in_force": s.glass.name(),
                "meaning": match s.glass {
                    sweep_scene::GlassMode::Auto => "transmissive materials without KHR_materials_volume: solid on a closed mesh (after welding equal positions, every edge shared by two triangles), thin-walled on an open one",
                    sweep_scene::GlassMode::Thin => "transmissive materials without KHR_materials_volume: thin-walled (the glTF specification's reading)",
                },
                "materials": world.scene.glass.iter().map(|d| json!({
                    "material": d.name,
                    "closed": d.closed,
                    "consistently_oriented": d.consistently_oriented,
                    "reading": if d.thin(s.glass) { "thin" } else { "solid" },
                    "meshes": d.meshes,
                })).collect::<Vec<_>>(),
            },
            // The weighting of glTF dielectrics' diffuse base in force.
            "layering": {
                "in_force": s.layering.name(),
                "meaning": match s.layering {
                    sweep_scene::Layering::Cycles => "glTF dielectric base weighted by 1 − s·Ê(cos θo), Ê the specular layer's albedo seen from the eye (as Cycles' Principled BSDF; not reciprocal)",
                    sweep_scene::Layering::Reciprocal => "glTF dielectric base weighted by (1 − s·F(cos θo))(1 − s·F(cos θi))/(1 − s·F_avg) (reciprocal; darker than Cycles under grazing light)",
                },
            },
            // Multiple-scattering compensation of glTF metals in force.
            "multiscatter": {
                "in_force": s.multiscatter,
                "meaning": if s.multiscatter {
                    "glTF metals' and dielectric layers' GGX lobes × (1 + F_ms·(1 − E(cos θo))/E(cos θo)) (Kulla–Conty as Cycles' Multiscatter GGX; a white metal reflects 1; rough glass not compensated)"
                } else {
                    "single-scattering GGX (the glTF specification's BRDF; a rough metal loses the inter-reflections between microfacets)"
                },
            },
            // The images the materials' textures decoded (once per job;
            // one entry per image and colour space).
            "textures": {
                "images": scene.textures.images.iter().map(|i| json!({
                    "name": i.name,
                    "width": i.width,
                    "height": i.height,
                })).collect::<Vec<_>>(),
                "count": scene.textures.images.len(),
                "texels": scene.textures.images.iter().map(|i| i.texels.len()).sum::<usize>(),
                "textured_materials": scene.textures.materials.iter().filter(|t| t.is_some()).count(),
                "filtering": "per sampler magFilter: nearest or bilinear; no mipmaps",
            },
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
    let mut totals = Counters::new();
    for f in &r.frames {
        add_counters(&mut totals, &f.counters);
    }
    if let Some(p) = integrator.prepared_summary() {
        v["preparation"] = json!(p);
    }
    if let Some((key, section)) = integrator.report(world, &totals) {
        v[key] = section;
    }
    sweep_film::write_json(&out.join("render.json"), &v)?;
    Ok(())
}
