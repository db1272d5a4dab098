//! "Simulate only the effects a scene calls for": decided once from the
//! loaded scene and the render settings, reported in `render.json`, and
//! obeyed by the integrators (no per-ray interpolation for a static scene,
//! no caustic machinery without specular surfaces, no motion blur at a zero
//! shutter).

use crate::model::{MaterialKind, Scene};
use serde::Serialize;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Decision {
    pub enabled: bool,
    pub reason: String,
}

impl Decision {
    fn yes(reason: impl Into<String>) -> Self {
        Decision { enabled: true, reason: reason.into() }
    }
    fn no(reason: impl Into<String>) -> Self {
        Decision { enabled: false, reason: reason.into() }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Effects {
    /// Some object moves inside the rendered time window.
    pub object_motion: Decision,
    /// The camera moves inside the rendered time window.
    pub camera_motion: Decision,
    /// A punctual light moves (or turns) inside the rendered time window:
    /// paths that end on it change with time even if nothing else moves.
    pub light_motion: Decision,
    /// Motion blur: shutter > 0 and something (object or camera) moves.
    pub motion_blur: Decision,
    /// A delta lobe anywhere (mirror, smooth glass, a metallic-roughness
    /// material with roughness < 0.032): specular chains, caustics — the
    /// caustic kernel and pool run only then.
    pub specular: Decision,
    /// A glossy lobe anywhere (a rough metal, plastic or glass): reported;
    /// such vertices are connectable and need no kernel of their own.
    pub glossy: Decision,
    /// Glass or a transmissive material anywhere: refraction and total
    /// internal reflection.
    pub transmission: Decision,
    /// Some moving object's scale changes: not rigid, area is not preserved.
    pub nonrigid_scale: Decision,
}

/// `window` is [first shutter open, last shutter close] of the frames rendered.
pub fn analyze(scene: &Scene, window: (f32, f32), shutter: f32) -> Effects {
    let (t0, t1) = window;
    let moving: Vec<&str> = scene
        .instances
        .iter()
        .filter(|i| i.transform.varies_in(t0, t1))
        .map(|i| i.name.as_str())
        .collect();
    let object_motion = if moving.is_empty() {
        Decision::no(format!("no instance's transform changes in [{t0}, {t1}] s"))
    } else {
        Decision::yes(format!("{} instance(s) move in [{t0}, {t1}] s: {}", moving.len(), list(&moving)))
    };
    let camera_motion = if scene.camera.transform.varies_in(t0, t1) {
        Decision::yes(format!("camera '{}' is animated in [{t0}, {t1}] s", scene.camera.name))
    } else {
        Decision::no("the camera does not move in the window")
    };
    let moving_lights: Vec<&str> =
        scene.lights.iter().filter(|l| l.transform.varies_in(t0, t1)).map(|l| l.name.as_str()).collect();
    let light_motion = if moving_lights.is_empty() {
        Decision::no(format!("no punctual light moves in [{t0}, {t1}] s"))
    } else {
        Decision::yes(format!("{} light(s) move in [{t0}, {t1}] s: {}", moving_lights.len(), list(&moving_lights)))
    };
    let any_motion = object_motion.enabled || camera_motion.enabled || light_motion.enabled;
    let motion_blur = match (shutter > 0.0, any_motion) {
        (true, true) => Decision::yes(format!("shutter {shutter} s and motion in the window")),
        (true, false) => Decision::no(format!("shutter {shutter} s but nothing moves: blur would be invisible")),
        (false, _) => Decision::no("shutter 0: each frame is the instant T_k"),
    };
    let used: Vec<&crate::model::Material> = {
        let mut seen = vec![false; scene.materials.len()];
        for i in &scene.instances {
            seen[scene.meshes[i.mesh as usize].material as usize] = true;
        }
        scene.materials.iter().zip(seen).filter(|(_, s)| *s).map(|(m, _)| m).collect()
    };
    // Specular = some lobe is a delta lobe (α < SMOOTH_ALPHA, roughness
    // < 0.032, or a mirror / smooth glass): a path can take an S vertex
    // there, so the caustic class E D S+ (D|L) exists and the caustic
    // kernel and pool have something to do. That is the one roughness
    // threshold: a glossy lobe above it is connectable (a D vertex), lit by
    // next-event estimation with MIS and moved by the lens and time
    // kernels with the full BSDF in their Φ; no glossy-only path is in the
    // caustic class, so the caustic machinery would add nothing there.
    let spec: Vec<&str> = used.iter().filter(|m| m.kind.has_delta_lobe()).map(|m| m.name.as_str()).collect();
    let specular = if spec.is_empty() {
        Decision::no("no material in use has a delta lobe (mirror, smooth glass, or roughness < 0.032)")
    } else {
        Decision::yes(format!("material(s) with a delta lobe: {}", list(&spec)))
    };
    let gloss: Vec<String> = used
        .iter()
        .filter_map(|m| match &m.kind {
            MaterialKind::Pbr(p) if m.kind.is_glossy() => Some(format!("{} (roughness {})", name_or_unnamed(&m.name), p.roughness)),
            _ => None,
        })
        .collect();
    let gloss_ref: Vec<&str> = gloss.iter().map(String::as_str).collect();
    let glossy = if gloss.is_empty() {
        Decision::no("no glossy lobe in use (every non-delta lobe is Lambertian)")
    } else {
        Decision::yes(format!(
            "glossy material(s), connectable vertices evaluated with the full BSDF (caustic kernels only where a delta lobe is): {}",
            list(&gloss_ref)
        ))
    };
    let glass: Vec<&str> = used
        .iter()
        .filter(|m| match &m.kind {
            MaterialKind::Glass { .. } => true,
            MaterialKind::Pbr(p) => p.transmission > 0.0 && p.metallic < 1.0,
            _ => false,
        })
        .map(|m| m.name.as_str())
        .collect();
    let transmission = if glass.is_empty() {
        Decision::no("no transmissive material in use")
    } else {
        Decision::yes(format!("transmissive material(s): {}", list(&glass)))
    };
    let scaling: Vec<&str> = scene
        .instances
        .iter()
        .filter(|i| i.transform.scale_varies_in(t0, t1))
        .map(|i| i.name.as_str())
        .collect();
    let nonrigid_scale = if scaling.is_empty() {
        Decision::no("all motion is rigid (no animated scale in the window)")
    } else {
        Decision::yes(format!("animated scale on: {}", list(&scaling)))
    };
    Effects { object_motion, camera_motion, light_motion, motion_blur, specular, glossy, transmission, nonrigid_scale }
}

fn name_or_unnamed(n: &str) -> &str {
    if n.is_empty() { "(unnamed)" } else { n }
}

fn list(names: &[&str]) -> String {
    const MAX: usize = 6;
    let mut s = names.iter().take(MAX).map(|n| name_or_unnamed(n)).collect::<Vec<_>>().join(", ");
    if names.len() > MAX {
        s.push_str(&format!(" and {} more", names.len() - MAX));
    }
    s
}
