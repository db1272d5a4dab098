//! The bundled demo, `scenes/cornell-caustics/cornell-caustics.gltf`,
//! rendered through the library exactly as `coordinator render` does
//! (load, resolve settings, embedded render), small: 64×64, 4 spp, path
//! tracing, all 60 frames.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use sweep_coordinator::cli::RenderFlags;
use sweep_coordinator::embedded::{Options, Progress};
use sweep_math::Vec3;
use sweep_core::CameraModel;
use sweep_scenegen::demos;
use sweep_tests::lum;

fn demo_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-caustics/cornell-caustics.gltf")
}

const W: u32 = 64;

/// Per pixel: does the camera ray through the pixel centre reach the
/// floor (y = 0, inside the box) without passing within `margin` of
/// either ball at time `t`? If so, where.
fn floor_hit(cam: &CameraModel, x: u32, y: u32, t: f32, margin: f32) -> Option<Vec3> {
    let r = cam.ray(x as f32 + 0.5, y as f32 + 0.5, t);
    let (o, d) = (Vec3::from(r.o), Vec3::from(r.d));
    if d.y >= 0.0 {
        return None;
    }
    let s = -o.y / d.y;
    let p = o + d * s;
    if p.x.abs() > 0.95 || p.z.abs() > 0.95 {
        return None;
    }
    for c in [ball_center(t), demos::MIRROR_CENTER] {
        // Distance from the segment o..p to the ball's centre.
        let u = ((c - o).dot(d)).clamp(0.0, s);
        if (o + d * u - c).length() < demos::BALL_RADIUS + margin {
            return None;
        }
    }
    Some(p)
}

/// The glass ball's centre at time t (LINEAR keys of the demo).
fn ball_center(t: f32) -> Vec3 {
    let (k, p) = (demos::BALL_TIMES, demos::BALL_PATH);
    let t = t.clamp(k[0], k[2]);
    let i = if t < k[1] { 0 } else { 1 };
    let s = (t - k[i]) / (k[i + 1] - k[i]);
    p[i].lerp(p[i + 1], s)
}

/// Where the caustic of the ball centres on the floor: the line from the
/// light's centre through the ball's centre (a ball lens focuses behind its
/// centre along that line).
fn caustic_center(t: f32) -> Vec3 {
    let l = Vec3::new(0.0, demos::LIGHT_Y, 0.0);
    let c = ball_center(t);
    l + (c - l) * (l.y / (l.y - c.y))
}

#[test]
fn demo_renders_and_its_caustic_moves() {
    let scene = sweep_scene::load(&demo_path()).unwrap_or_else(|e| panic!("{e}"));
    assert!(scene.warnings.is_empty(), "the demo loads without warnings: {:?}", scene.warnings);
    let flags = RenderFlags { integrator: Some("pt".into()), resolution: Some(format!("{W}x{W}")), spp: Some(4), ..RenderFlags::default() };
    let settings = sweep_coordinator::resolve_settings(&scene, &flags).unwrap();
    assert_eq!(settings.frames(), 0..60, "the file's hints ask for 60 frames");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let progress = |_: Progress| {};
    let scene = Arc::new(scene);
    let report =
        sweep_coordinator::render(scene.clone(), settings.clone(), &out, &Options { workers: 1, threads: None, progress: &progress })
            .unwrap();
    assert_eq!(report.totals.non_finite, 0);

    // render.json: the documented keys.
    let json: Value = serde_json::from_slice(&std::fs::read(out.join("render.json")).unwrap()).unwrap();
    let st = &json["settings"];
    assert_eq!(st["width"], 64);
    assert_eq!(st["height"], 64);
    assert_eq!(st["spp"], 4);
    assert_eq!(st["integrator"], "pt");
    assert_eq!(st["first_frame"], 0);
    assert_eq!(st["end_frame"], 60);
    assert!(st["seed"].is_u64() && st["max_depth"].is_u64() && st["fps"].is_number() && st["shutter"].is_number(), "{st}");
    let fx = &json["effects"];
    for k in ["object_motion", "camera_motion", "motion_blur", "specular", "transmission", "nonrigid_scale"] {
        assert!(fx[k]["enabled"].is_boolean(), "effects.{k}: {}", fx[k]);
        assert!(fx[k]["reason"].as_str().is_some_and(|r| !r.trim().is_empty()), "effects.{k} needs a reason: {}", fx[k]);
    }
    assert_eq!(fx["object_motion"]["enabled"], true, "{}", fx["object_motion"]);
    assert!(fx["object_motion"]["reason"].as_str().unwrap().contains("glass ball"), "{}", fx["object_motion"]);
    assert_eq!(fx["specular"]["enabled"], true);
    assert_eq!(fx["transmission"]["enabled"], true);
    assert_eq!(fx["motion_blur"]["enabled"], false);
    assert_eq!(fx["camera_motion"]["enabled"], false);
    assert_eq!(fx["nonrigid_scale"]["enabled"], false);
    assert_eq!(json["non_finite_samples_dropped"], 0);
    let frames = json["frames"].as_array().expect("frames array");
    assert_eq!(frames.len(), 60);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f["frame"], i as u64);
        assert_eq!(f["stats"]["non_finite"], 0);
        assert_eq!(f["stats"]["samples"], (W * W * 4) as u64);
    }
    assert!(json["scene"]["path"].as_str().unwrap().ends_with("cornell-caustics.gltf"));

    // Frames 0 and 59: finite, not black.
    let read = |f: u32| {
        let (w, h, px) = sweep_film::read_exr(&out.join(format!("frame_{f:04}.exr"))).unwrap();
        assert_eq!((w, h), (W, W));
        assert!(px.iter().flatten().all(|v| v.is_finite() && *v >= 0.0), "frame {f}");
        let mean = px.iter().map(|p| lum(p.map(f64::from))).sum::<f64>() / px.len() as f64;
        assert!(mean > 0.05, "frame {f} is (nearly) black: mean {mean}");
        assert!(out.join(format!("frame_{f:04}.png")).is_file());
    };
    read(0);
    read(59);

    // Every other frame is finite too.
    for f in 1..59 {
        let (_, _, px) = sweep_film::read_exr(&out.join(format!("frame_{f:04}.exr"))).unwrap();
        assert!(px.iter().flatten().all(|v| v.is_finite() && *v >= 0.0), "frame {f}");
    }

    // The caustic moves with the ball. At 4 spp a caustic pixel is one whose
    // few samples found the light through the ball, so it is brighter than
    // the ordinary floor by an order of magnitude: call a floor pixel
    // "bright" when it exceeds the floor's median by 10 robust standard
    // deviations (1.4826·MAD) — a threshold from the frame's own noise.
    // Bright pixels away from the predicted caustic (fireflies, secondary
    // caustics) give the background rate p. The region around where the
    // caustic should be (the light–ball line met with the floor, at each
    // frame's own time) must hold far more bright pixels than p explains,
    // pooled over the first five frames and over the last five (binomial
    // tail below the family's false-alarm rate), and in frames 0 and 59
    // themselves the bright pixels must sit in that frame's region rather
    // than in the other end's.
    let cam = CameraModel::new(scene.camera.clone(), W, W);
    let radius = 0.15;
    let count = |frame: u32| -> Census {
        let t = settings.frame_time(frame);
        let (_, _, px) = sweep_film::read_exr(&out.join(format!("frame_{frame:04}.exr"))).unwrap();
        let floor: Vec<(Vec3, f64)> =
            (0..W * W).filter_map(|i| Some((floor_hit(&cam, i % W, i / W, t, 0.02)?, lum(px[i as usize].map(f64::from))))).collect();
        assert!(floor.len() > 300, "frame {frame}: only {} floor pixels", floor.len());
        let mut v: Vec<f64> = floor.iter().map(|x| x.1).collect();
        v.sort_by(f64::total_cmp);
        let median = v[v.len() / 2];
        let mut dev: Vec<f64> = v.iter().map(|x| (x - median).abs()).collect();
        dev.sort_by(f64::total_cmp);
        let tau = median + 10.0 * 1.4826 * dev[dev.len() / 2];
        // Own region: this frame's caustic; other: the mirror-image position
        // at the other end of the animation.
        let own = caustic_center(t);
        let other = caustic_center(settings.frame_time(59 - frame));
        let mut c = Census::default();
        for &(p, l) in &floor {
            let b = (l > tau) as usize;
            if (p - own).length() < radius {
                c.n_own += 1;
                c.k_own += b;
            } else if (p - other).length() < radius {
                c.k_other += b;
            } else {
                c.n_bg += 1;
                c.k_bg += b;
            }
        }
        c
    };
    let f0c = count(0);
    let f59c = count(59);
    eprintln!("frame 0: {f0c:?}\nframe 59: {f59c:?}");
    assert!(f0c.k_own > f0c.k_other && f59c.k_own > f59c.k_other, "the caustic did not move with the ball: {f0c:?} {f59c:?}");
    for (name, frames) in [("first", 0..5), ("last", 55..60)] {
        let mut total = Census::default();
        for f in frames {
            let c = count(f);
            total.n_own += c.n_own;
            total.k_own += c.k_own;
            total.k_other += c.k_other;
            total.n_bg += c.n_bg;
            total.k_bg += c.k_bg;
        }
        // Background rate, with one bright pixel added (conservative when none is seen).
        let p_bg = (total.k_bg + 1) as f64 / total.n_bg as f64;
        let tail = binomial_tail(total.n_own, total.k_own, p_bg);
        eprintln!("{name} five frames: {total:?}, background rate {p_bg:.4}, tail {tail:e}");
        assert!(
            tail < sweep_tests::FAMILY_ALPHA / 2.0,
            "{name} five frames: {} of {} pixels bright where the caustic should be, background rate {p_bg:.4}: tail {tail:e}",
            total.k_own,
            total.n_own
        );
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Census {
    /// Floor pixels in this frame's caustic region, and how many are bright.
    n_own: usize,
    k_own: usize,
    /// Bright pixels in the other end's caustic region.
    k_other: usize,
    /// Floor pixels elsewhere, and how many are bright.
    n_bg: usize,
    k_bg: usize,
}

/// P(X ≥ k) for X ~ Binomial(n, p).
fn binomial_tail(n: usize, k: usize, p: f64) -> f64 {
    let mut total = 0.0;
    for i in k..=n {
        let ln_c: f64 = (0..i).map(|j| ((n - j) as f64 / (i - j) as f64).ln()).sum();
        total += (ln_c + i as f64 * p.ln() + (n - i) as f64 * (1.0 - p).ln()).exp();
    }
    total.min(1.0)
}
