//! Settings in force = command-line flags, else the file's render hints,
//! else the defaults of conventions.md.

use crate::cli::RenderFlags;
use sweep_core::{IntegratorKind, RenderSettings};
use sweep_scene::Scene;

#[derive(Debug, thiserror::Error)]
pub enum ResolveError {
    #[error("--integrator '{0}': expected pt, pmcer or pmcer-time")]
    Integrator(String),
    #[error("--frames '{0}': expected A..B (half-open) or a single frame K")]
    Frames(String),
    #[error("--frames {0}: the range is empty")]
    EmptyFrames(String),
    #[error("--resolution '{0}': expected WxH with 1 <= W, H <= 16384")]
    Resolution(String),
    #[error("--alpha '{0}': expected adaptive or uniform")]
    Alpha(String),
    #[error("--direct '{0}': expected auto, chains, separate, non-specular or caustics")]
    Direct(String),
    #[error("--radii '{0}': expected pixels or diagonal")]
    Radii(String),
    #[error("--kernels '{0}': expected path or pss")]
    Kernels(String),
    #[error("--light-units '{0}': expected blender or literal")]
    LightUnits(String),
    #[error("--glass '{0}': expected auto or thin")]
    Glass(String),
    #[error("--layering '{0}': expected cycles or reciprocal")]
    Layering(String),
    #[error("--sampler '{0}': expected sobol or lhs")]
    Sampler(String),
    #[error("{flag} {value}: {why}")]
    Value { flag: &'static str, value: String, why: &'static str },
    /// Frame timing sweep cannot render consistently (overlapping shutters).
    #[error("--shutter / --fps: {0}")]
    Timeline(#[from] sweep_core::timeline::TimelineError),
}

/// Longest side we accept: beyond this a frame buffer (f64 RGB) alone is > 6 GiB.
pub const MAX_SIDE: u32 = 16384;

fn parse_frames(s: &str) -> Result<(u32, u32), ResolveError> {
    let bad = || ResolveError::Frames(s.to_string());
    let r = if let Some((a, b)) = s.split_once("..") {
        let a: u32 = a.trim().parse().map_err(|_| bad())?;
        let b: u32 = b.trim().parse().map_err(|_| bad())?;
        (a, b)
    } else {
        let k: u32 = s.trim().parse().map_err(|_| bad())?;
        (k, k.checked_add(1).ok_or_else(bad)?)
    };
    if r.1 <= r.0 {
        return Err(ResolveError::EmptyFrames(s.to_string()));
    }
    Ok(r)
}

fn parse_resolution(s: &str) -> Result<(u32, u32), ResolveError> {
    let bad = || ResolveError::Resolution(s.to_string());
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        return Err(bad());
    }
    Ok((w, h))
}

/// The frames an animation covers at `fps` (one for a static scene), as
/// the default `--frames` is computed.
fn animation_frames(scene: &Scene, fps: f32) -> u32 {
    scene.hints.frames.unwrap_or_else(|| (scene.animation_end * fps).floor() as u32 + 1).max(1)
}

/// One warning line when `--frames` asks for frames past the end of an
/// animated scene (they all show its last pose); None otherwise.
pub fn frames_past_the_end(scene: &Scene, s: &RenderSettings, f: &RenderFlags) -> Option<String> {
    f.frames.as_ref()?;
    if !(scene.animation_end > 0.0) && scene.hints.frames.is_none() {
        return None;
    }
    let n = animation_frames(scene, s.fps);
    (s.end_frame > n).then(|| {
        let past = if s.first_frame >= n { "all of them are".to_string() } else { format!("frames {}..{} are", n.max(s.first_frame), s.end_frame) };
        format!(
            "--frames {}..{}: the animation has {n} frames (0..{n} at {} fps); {past} past its end and show its last pose",
            s.first_frame, s.end_frame, s.fps
        )
    })
}

pub fn resolve_settings(scene: &Scene, f: &RenderFlags) -> Result<RenderSettings, ResolveError> {
    let d = RenderSettings::default();
    let h = &scene.hints;
    let integrator = match f.integrator.as_deref() {
        Some("pt") => IntegratorKind::Pt,
        Some("pmcer") => IntegratorKind::Pmcer,
        None | Some("pmcer-time") => IntegratorKind::PmcerTime,
        Some(other) => return Err(ResolveError::Integrator(other.to_string())),
    };
    let fps = f.fps.or(h.fps).unwrap_or(d.fps);
    if !(fps.is_finite() && fps > 0.0 && fps <= 10_000.0) {
        return Err(ResolveError::Value { flag: "--fps", value: fps.to_string(), why: "must be in (0, 10000]" });
    }
    let shutter = f.shutter.or(h.shutter).unwrap_or(d.shutter);
    if !(shutter.is_finite() && shutter >= 0.0 && shutter <= 3600.0) {
        return Err(ResolveError::Value { flag: "--shutter", value: shutter.to_string(), why: "must be in [0, 3600] seconds" });
    }
    let (width, height) = match &f.resolution {
        Some(r) => parse_resolution(r)?,
        None => {
            let (w, h) = hinted_size(h.width, h.height, scene.aspect_ratio, (d.width, d.height));
            parse_resolution(&format!("{w}x{h}"))?
        }
    };
    // Default: every frame the animation covers, one for a static scene.
    let default_frames = animation_frames(scene, fps);
    let (first_frame, end_frame) = match &f.frames {
        Some(s) => parse_frames(s)?,
        None => (0, default_frames),
    };
    if end_frame - first_frame > crate::limits::MAX_FRAMES {
        return Err(ResolveError::Value {
            flag: "--frames",
            value: format!("{first_frame}..{end_frame}"),
            why: "a job renders at most 100000 frames (limits.rs: the status lists every frame and must stay below the 4 MiB message limit); split the range into several jobs",
        });
    }
    let spp = f.spp.unwrap_or(d.spp);
    if spp == 0 || spp > 1 << 20 {
        return Err(ResolveError::Value { flag: "--spp", value: spp.to_string(), why: "must be in [1, 1048576]" });
    }
    if let Some(b) = f.time_budget {
        if !(b.is_finite() && b > 0.0) {
            return Err(ResolveError::Value { flag: "--time-budget", value: b.to_string(), why: "must be a positive number of seconds" });
        }
    }
    let iterations = match (f.iterations, f.time_budget) {
        (Some(0), _) => {
            return Err(ResolveError::Value { flag: "--iterations", value: "0".into(), why: "must be at least 1" });
        }
        (Some(n), _) => n,
        (None, Some(_)) => u32::MAX,
        (None, None) => d.iterations,
    };
    let max_depth = f.max_depth.unwrap_or(d.max_depth);
    if max_depth == 0 || max_depth > 10_000 {
        return Err(ResolveError::Value { flag: "--max-depth", value: max_depth.to_string(), why: "must be in [1, 10000]" });
    }
    let rr_depth = f.rr_depth.unwrap_or(d.rr_depth);
    if rr_depth == 0 {
        return Err(ResolveError::Value {
            flag: "--rr-depth",
            value: "0".into(),
            why: "must be at least 1 (1: roulette from the first bounce)",
        });
    }
    let coherent_frames = f.coherent_frames.unwrap_or(crate::cli::DEFAULT_COHERENT_FRAMES);
    if coherent_frames == 0 || coherent_frames > 100_000 {
        return Err(ResolveError::Value {
            flag: "--coherent-frames",
            value: coherent_frames.to_string(),
            why: "must be in [1, 100000] (1: every frame its own random numbers)",
        });
    }
    let mut pmcer = d.pmcer;
    if let Some(sc) = f.s_caustics {
        // A pool of S·n_kj positions per pixel: 1000 is already a thousand
        // times the pixel pool; beyond that it is a typo, not a setting.
        if !(sc.is_finite() && (0.0..=1000.0).contains(&sc)) {
            return Err(ResolveError::Value { flag: "--s-caustics", value: sc.to_string(), why: "must be a finite number in [0, 1000]" });
        }
        pmcer.s_caustics = sc;
    }
    if let Some(l) = f.light_caustics {
        // Light paths per pixel position: 64 is already far past where
        // they stop paying; beyond that it is a typo, not a setting.
        if !(l.is_finite() && (0.0..=64.0).contains(&l)) {
            return Err(ResolveError::Value { flag: "--light-caustics", value: l.to_string(), why: "must be a finite number in [0, 64]" });
        }
        pmcer.light_caustics = l;
    }
    pmcer.alpha = match f.alpha.as_deref() {
        None => pmcer.alpha,
        Some("adaptive") => sweep_core::AlphaMode::Adaptive,
        Some("uniform") => sweep_core::AlphaMode::Uniform,
        Some(other) => return Err(ResolveError::Alpha(other.to_string())),
    };
    pmcer.direct = match f.direct.as_deref() {
        None => pmcer.direct,
        Some(name) => sweep_core::DirectMode::from_name(name).ok_or_else(|| ResolveError::Direct(name.to_string()))?,
    };
    if let Some(c) = f.max_chains {
        pmcer.max_chains = c;
    }
    if let Some(n) = f.n_equal {
        if !(1..=10_000).contains(&n) {
            return Err(ResolveError::Value { flag: "--n-equal", value: n.to_string(), why: "must be in [1, 10000]" });
        }
        pmcer.n_equal = n;
    }
    if let Some(k) = f.chain_energy {
        if !(k.is_finite() && (0.01..=1000.0).contains(&k)) {
            return Err(ResolveError::Value { flag: "--chain-energy", value: k.to_string(), why: "must be in [0.01, 1000]" });
        }
        pmcer.chain_energy = k;
    }
    if let Some(n) = f.preprocess_spp {
        if !(2..=1024).contains(&n) {
            return Err(ResolveError::Value { flag: "--preprocess-spp", value: n.to_string(), why: "must be in [2, 1024] (a variance needs two samples)" });
        }
        pmcer.preprocess_spp = n;
    }
    pmcer.radii_unit = match f.radii.as_deref() {
        None => pmcer.radii_unit,
        Some("pixels") => sweep_core::RadiiUnit::Pixels,
        Some("diagonal") => sweep_core::RadiiUnit::Diagonal,
        Some(other) => return Err(ResolveError::Radii(other.to_string())),
    };
    pmcer.kernels = match f.kernels.as_deref() {
        None => pmcer.kernels,
        Some("path") => sweep_core::KernelSpace::Path,
        Some("pss") => sweep_core::KernelSpace::Pss,
        Some(other) => return Err(ResolveError::Kernels(other.to_string())),
    };
    if let Some(d) = f.direct_samples {
        // Each is a traced position per pixel per task: beyond 1024 a typo.
        if d > 1024 {
            return Err(ResolveError::Value { flag: "--direct-samples", value: d.to_string(), why: "must be at most 1024" });
        }
        pmcer.direct_samples = d;
    }
    if let Some(b) = f.preprocess_in_image {
        pmcer.preprocess_in_image = b;
    }
    let light_units = match f.light_units.as_deref() {
        None => scene.light_units,
        Some(s) => sweep_scene::LightUnits::parse(s).ok_or_else(|| ResolveError::LightUnits(s.to_string()))?,
    };
    let glass = match f.glass.as_deref() {
        None => scene.glass_mode,
        Some(s) => sweep_scene::GlassMode::parse(s).ok_or_else(|| ResolveError::Glass(s.to_string()))?,
    };
    let layering = match f.layering.as_deref() {
        None => scene.layering,
        Some(s) => sweep_scene::Layering::parse(s).ok_or_else(|| ResolveError::Layering(s.to_string()))?,
    };
    let sampler = match f.sampler.as_deref() {
        None => d.sampler,
        Some(s) => sweep_core::SamplerKind::parse(s).ok_or_else(|| ResolveError::Sampler(s.to_string()))?,
    };
    let settings = RenderSettings {
        integrator,
        width,
        height,
        fps,
        shutter,
        start: 0.0,
        first_frame,
        end_frame,
        spp,
        iterations,
        time_budget: f.time_budget,
        seed: f.seed.unwrap_or(d.seed),
        max_depth,
        rr_depth,
        pmcer,
        light_units,
        glass,
        layering,
        multiscatter: f.multiscatter || scene.multiscatter,
        coherent_frames,
        sampler,
    };
    // One frame's shutter never overlaps the next (timeline.rs).
    settings.timeline().check()?;
    Ok(settings)
}

/// Image size without `--resolution` (conventions.md, "Render hints"): the
/// file's width and height hints where both are given; otherwise the
/// camera's `aspectRatio` (width / height) shapes the image around the
/// side that is given, or around the default width: height =
/// round(width / aspect), or width = round(height · aspect) when only the
/// height is hinted (each at least 1). Without an aspect ratio, the hints
/// or the defaults as they are.
fn hinted_size(w: Option<u32>, h: Option<u32>, aspect: Option<f32>, default: (u32, u32)) -> (u32, u32) {
    let side = |x: f64| x.round().clamp(1.0, u32::MAX as f64) as u32;
    match (w, h, aspect) {
        (Some(w), Some(h), _) => (w, h),
        (None, Some(h), Some(a)) => (side(h as f64 * a as f64), h),
        (w, None, Some(a)) => {
            let w = w.unwrap_or(default.0);
            (w, side(w as f64 / a as f64))
        }
        (w, h, None) => (w.unwrap_or(default.0), h.unwrap_or(default.1)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges() {
        assert_eq!(parse_frames("3").unwrap(), (3, 4));
        assert_eq!(parse_frames("0..60").unwrap(), (0, 60));
        assert!(parse_frames("5..5").is_err());
        assert!(parse_frames("a..b").is_err());
        assert!(parse_frames("-1").is_err());
    }

    #[test]
    fn aspect_ratio_shapes_the_default_image() {
        let d = (256, 256);
        // A 4:3 camera at the default width: 256 × 192.
        assert_eq!(hinted_size(None, None, Some(4.0 / 3.0), d), (256, 192));
        // Blender's 16:9 at a hinted width of 1920: 1080.
        assert_eq!(hinted_size(Some(1920), None, Some(16.0 / 9.0), d), (1920, 1080));
        // Only the height hinted: the width follows (rounded: 100·1.5 = 150).
        assert_eq!(hinted_size(None, Some(100), Some(1.5), d), (150, 100));
        // Both hinted: the hints win; no aspect: hints or defaults as they are.
        assert_eq!(hinted_size(Some(64), Some(64), Some(2.0), d), (64, 64));
        assert_eq!(hinted_size(None, None, None, d), (256, 256));
        assert_eq!(hinted_size(Some(300), None, None, d), (300, 256));
        // An extreme aspect never gives a zero side.
        assert_eq!(hinted_size(Some(10), None, Some(1000.0), d), (10, 1));
        // Through resolve_settings, and --resolution still wins.
        let mut sc = scene();
        sc.aspect_ratio = Some(2.0);
        let s = resolve_settings(&sc, &RenderFlags::default()).unwrap();
        assert_eq!((s.width, s.height), (256, 128));
        let s = resolve_settings(&sc, &RenderFlags { resolution: Some("40x30".into()), ..Default::default() }).unwrap();
        assert_eq!((s.width, s.height), (40, 30));
    }

    #[test]
    fn light_units_flag() {
        use sweep_scene::LightUnits;
        let mut sc = scene();
        let get = |sc: &Scene, v: Option<&str>| {
            resolve_settings(sc, &RenderFlags { light_units: v.map(str::to_string), ..Default::default() })
        };
        assert_eq!(get(&sc, None).unwrap().light_units, LightUnits::Blender);
        assert_eq!(get(&sc, Some("literal")).unwrap().light_units, LightUnits::Literal);
        // The file's hint is the default; the flag wins over it.
        sc.light_units = LightUnits::Literal;
        assert_eq!(get(&sc, None).unwrap().light_units, LightUnits::Literal);
        assert_eq!(get(&sc, Some("blender")).unwrap().light_units, LightUnits::Blender);
        assert!(get(&sc, Some("photometric")).unwrap_err().to_string().contains("--light-units"));
    }

    #[test]
    fn glass_flag() {
        use sweep_scene::GlassMode;
        let sc = scene();
        let get = |v: Option<&str>| resolve_settings(&sc, &RenderFlags { glass: v.map(str::to_string), ..Default::default() });
        assert_eq!(get(None).unwrap().glass, GlassMode::Auto);
        assert_eq!(get(Some("thin")).unwrap().glass, GlassMode::Thin);
        assert_eq!(get(Some("auto")).unwrap().glass, GlassMode::Auto);
        assert!(get(Some("solid")).unwrap_err().to_string().contains("--glass"));
    }

    #[test]
    fn sampler_flag() {
        let sc = scene();
        let get = |v: Option<&str>| resolve_settings(&sc, &RenderFlags { sampler: v.map(str::to_string), ..Default::default() });
        assert_eq!(get(None).unwrap().sampler, sweep_core::SamplerKind::Sobol);
        assert_eq!(get(Some("lhs")).unwrap().sampler, sweep_core::SamplerKind::Lhs);
        assert_eq!(get(Some("sobol")).unwrap().sampler, sweep_core::SamplerKind::Sobol);
        assert!(matches!(get(Some("halton")), Err(ResolveError::Sampler(_))));
    }

    #[test]
    fn layering_flag() {
        let sc = scene();
        let get = |v: Option<&str>| resolve_settings(&sc, &RenderFlags { layering: v.map(str::to_string), ..Default::default() });
        assert_eq!(get(None).unwrap().layering, sweep_scene::Layering::Cycles);
        assert_eq!(get(Some("reciprocal")).unwrap().layering, sweep_scene::Layering::Reciprocal);
        assert_eq!(get(Some("cycles")).unwrap().layering, sweep_scene::Layering::Cycles);
        assert!(get(Some("kelemen")).unwrap_err().to_string().contains("--layering"));
    }

    #[test]
    fn multiscatter_flag() {
        let sc = scene();
        let get = |on: bool| resolve_settings(&sc, &RenderFlags { multiscatter: on, ..Default::default() }).unwrap().multiscatter;
        assert_eq!((get(false), get(true)), (false, true));
    }

    #[test]
    fn resolutions() {
        assert_eq!(parse_resolution("320x240").unwrap(), (320, 240));
        assert!(parse_resolution("0x10").is_err());
        assert!(parse_resolution("100000x100000").unwrap_err().to_string().contains("16384"));
        assert!(parse_resolution("12").is_err());
    }

    fn scene() -> Scene {
        let mut b = sweep_scene::SceneBuilder::new();
        b.camera_look_at(sweep_math::Vec3::new(0.0, 0.0, 3.0), sweep_math::Vec3::ZERO, sweep_math::Vec3::Y, 0.7);
        b.build()
    }

    #[test]
    fn light_caustics_flag() {
        let sc = scene();
        let ok = |v: f32| resolve_settings(&sc, &RenderFlags { light_caustics: Some(v), ..Default::default() });
        assert_eq!(ok(2.0).unwrap().pmcer.light_caustics, 2.0);
        assert_eq!(ok(0.0).unwrap().pmcer.light_caustics, 0.0);
        for bad in [-1.0, f32::NAN, f32::INFINITY, 65.0] {
            let e = ok(bad).unwrap_err().to_string();
            assert!(e.contains("--light-caustics"), "{e}");
        }
    }

    #[test]
    fn s_caustics_flag() {
        let sc = scene();
        let ok = |v: f32| resolve_settings(&sc, &RenderFlags { s_caustics: Some(v), ..Default::default() });
        assert_eq!(ok(1.25).unwrap().pmcer.s_caustics, 1.25);
        assert_eq!(ok(0.0).unwrap().pmcer.s_caustics, 0.0);
        assert_eq!(resolve_settings(&sc, &RenderFlags::default()).unwrap().pmcer.s_caustics, 0.0);
        for bad in [-0.5, f32::NAN, f32::INFINITY, 1e6] {
            let e = ok(bad).unwrap_err().to_string();
            assert!(e.contains("--s-caustics"), "{e}");
        }
    }

    #[test]
    fn shutters_longer_than_a_frame_are_refused() {
        let sc = scene();
        let with = |fps: f32, shutter: f32| resolve_settings(&sc, &RenderFlags { fps: Some(fps), shutter: Some(shutter), ..Default::default() });
        assert!(with(30.0, 1.0 / 30.0).is_ok());
        assert!(with(24.0, 0.02).is_ok());
        let e = with(30.0, 0.05).unwrap_err().to_string();
        assert!(e.contains("--shutter") && e.contains("overlap"), "{e}");
        assert!(with(30.0, 3600.0).is_err());
    }

    #[test]
    fn coherent_frames_flag() {
        let sc = scene();
        let get = |v: Option<u32>| resolve_settings(&sc, &RenderFlags { coherent_frames: v, ..Default::default() });
        assert_eq!(get(None).unwrap().coherent_frames, crate::cli::DEFAULT_COHERENT_FRAMES);
        assert_eq!(get(Some(1)).unwrap().coherent_frames, 1);
        assert_eq!(get(Some(16)).unwrap().coherent_frames, 16);
        assert!(get(Some(0)).is_err());
        assert!(get(Some(100_001)).is_err());
    }

    #[test]
    fn rr_depth_flag() {
        let sc = scene();
        let get = |v: Option<u32>| resolve_settings(&sc, &RenderFlags { rr_depth: v, ..Default::default() });
        assert_eq!(get(None).unwrap().rr_depth, RenderSettings::default().rr_depth);
        assert_eq!(get(Some(1)).unwrap().rr_depth, 1);
        assert_eq!(get(Some(u32::MAX)).unwrap().rr_depth, u32::MAX);
        assert!(get(Some(0)).unwrap_err().to_string().contains("--rr-depth"));
    }

    #[test]
    fn alpha_flag() {
        let sc = scene();
        let get = |v: Option<&str>| resolve_settings(&sc, &RenderFlags { alpha: v.map(str::to_string), ..Default::default() });
        assert_eq!(get(None).unwrap().pmcer.alpha, sweep_core::AlphaMode::Adaptive);
        assert_eq!(get(Some("adaptive")).unwrap().pmcer.alpha, sweep_core::AlphaMode::Adaptive);
        assert_eq!(get(Some("uniform")).unwrap().pmcer.alpha, sweep_core::AlphaMode::Uniform);
        assert!(get(Some("Uniform")).unwrap_err().to_string().contains("--alpha"));
    }

    #[test]
    fn direct_flag() {
        let sc = scene();
        let get = |v: Option<&str>| resolve_settings(&sc, &RenderFlags { direct: v.map(str::to_string), ..Default::default() });
        assert_eq!(get(None).unwrap().pmcer.direct, sweep_core::PmcerSettings::default().direct);
        assert_eq!(get(Some("chains")).unwrap().pmcer.direct, sweep_core::DirectMode::Chains);
        assert_eq!(get(Some("separate")).unwrap().pmcer.direct, sweep_core::DirectMode::Separate);
        assert!(get(Some("nee")).unwrap_err().to_string().contains("--direct"));
    }

    #[test]
    fn max_chains_flag() {
        let sc = scene();
        let get = |v: Option<u32>| resolve_settings(&sc, &RenderFlags { max_chains: v, ..Default::default() }).unwrap().pmcer.max_chains;
        assert_eq!(get(None), sweep_core::PmcerSettings::default().max_chains);
        assert_eq!(get(Some(32)), 32);
    }

    #[test]
    fn chain_energy_flag() {
        let sc = scene();
        let get = |v: Option<f32>| resolve_settings(&sc, &RenderFlags { chain_energy: v, ..Default::default() });
        assert_eq!(get(None).unwrap().pmcer.chain_energy, sweep_core::PmcerSettings::default().chain_energy);
        assert_eq!(get(Some(1.0)).unwrap().pmcer.chain_energy, 1.0);
        for bad in [0.0, -1.0, f32::NAN, f32::INFINITY, 1e4] {
            assert!(get(Some(bad)).unwrap_err().to_string().contains("--chain-energy"), "{bad}");
        }
    }

    #[test]
    fn n_equal_flag() {
        let sc = scene();
        let get = |v: Option<u32>| resolve_settings(&sc, &RenderFlags { n_equal: v, ..Default::default() });
        assert_eq!(get(None).unwrap().pmcer.n_equal, sweep_core::PmcerSettings::default().n_equal);
        assert_eq!(get(Some(1)).unwrap().pmcer.n_equal, 1);
        assert_eq!(get(Some(20)).unwrap().pmcer.n_equal, 20);
        assert!(get(Some(0)).unwrap_err().to_string().contains("--n-equal"));
        assert!(get(Some(10_001)).unwrap_err().to_string().contains("--n-equal"));
    }

    #[test]
    fn preprocess_spp_flag() {
        let sc = scene();
        let get = |v: Option<u32>| resolve_settings(&sc, &RenderFlags { preprocess_spp: v, ..Default::default() });
        assert_eq!(get(None).unwrap().pmcer.preprocess_spp, sweep_core::PmcerSettings::default().preprocess_spp);
        assert_eq!(get(Some(2)).unwrap().pmcer.preprocess_spp, 2);
        assert_eq!(get(Some(16)).unwrap().pmcer.preprocess_spp, 16);
        assert!(get(Some(1)).unwrap_err().to_string().contains("--preprocess-spp"));
        assert!(get(Some(1025)).unwrap_err().to_string().contains("--preprocess-spp"));
    }

    #[test]
    fn radii_flag() {
        let sc = scene();
        let get = |v: &str| resolve_settings(&sc, &RenderFlags { radii: Some(v.into()), ..Default::default() });
        assert_eq!(get("diagonal").unwrap().pmcer.radii_unit, sweep_core::RadiiUnit::Diagonal);
        assert_eq!(get("pixels").unwrap().pmcer.radii_unit, sweep_core::RadiiUnit::Pixels);
        assert!(get("px").unwrap_err().to_string().contains("--radii"));
    }

    #[test]
    fn kernels_flag() {
        let sc = scene();
        let get = |v: Option<&str>| resolve_settings(&sc, &RenderFlags { kernels: v.map(Into::into), ..Default::default() });
        assert_eq!(get(None).unwrap().pmcer.kernels, sweep_core::KernelSpace::Path);
        assert_eq!(get(Some("pss")).unwrap().pmcer.kernels, sweep_core::KernelSpace::Pss);
        assert_eq!(get(Some("path")).unwrap().pmcer.kernels, sweep_core::KernelSpace::Path);
        assert!(get(Some("kelemen")).unwrap_err().to_string().contains("--kernels"));
    }
}
