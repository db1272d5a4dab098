//! `KHR_lights_punctual`: the file's light definitions (root
//! `extensions.KHR_lights_punctual.lights`) and the nodes that place them
//! (`node.extensions.KHR_lights_punctual.light`).
//!
//! Read from the raw JSON (the `gltf` crate's typed support is not
//! needed for five fields). Values outside the specification's ranges are
//! repaired with one warning per light, never an error: a negative or
//! non-finite intensity or colour component drops the light; an invalid
//! `range` is ignored (infinite); spot angles are clamped to
//! 0 ≤ inner ≤ outer ≤ π/2, with an outer angle of 0 dropping the light.

use serde_json::Value;
use sweep_math::{AnimatedTransform, NodeMotion, Rgb};

use super::{Loader, label};
use crate::error::SceneError;
use crate::punctual::{LightKind, PunctualLight};

/// One light definition, before a node places it.
#[derive(Clone, Debug)]
pub(super) struct LightDef {
    name: Option<String>,
    kind: LightKind,
    intensity: Rgb,
    range: Option<f32>,
}

impl Loader<'_> {
    /// Parse every light definition once (None: dropped, with a warning).
    pub(super) fn read_light_defs(&mut self) {
        let defs = self
            .raw
            .get("extensions")
            .and_then(|e| e.get("KHR_lights_punctual"))
            .and_then(|e| e.get("lights"))
            .and_then(Value::as_array)
            .cloned()
            .unwrap_or_default();
        self.light_defs = defs.iter().enumerate().map(|(i, v)| self.light_def(i, v)).collect();
    }

    fn light_def(&mut self, i: usize, v: &Value) -> Option<LightDef> {
        let name = v.get("name").and_then(Value::as_str).map(str::to_string);
        let llabel = label("KHR_lights_punctual light", i, name.as_deref());
        let mut notes: Vec<String> = Vec::new();
        let drop = |this: &mut Self, why: String| {
            this.warn(format!("{llabel}: {why}: the light is ignored"));
            None
        };
        let kind = match v.get("type").and_then(Value::as_str) {
            Some("point") => LightKind::Point,
            Some("directional") => LightKind::Directional,
            Some("spot") => {
                let spot = v.get("spot");
                let num = |key: &str, default: f64| spot.and_then(|s| s.get(key)).map_or(Some(default), Value::as_f64);
                let (Some(inner), Some(outer)) = (num("innerConeAngle", 0.0), num("outerConeAngle", std::f64::consts::FRAC_PI_4)) else {
                    return drop(self, "spot cone angles are not numbers".into());
                };
                let (mut inner, mut outer) = (inner as f32, outer as f32);
                if !(inner.is_finite() && outer.is_finite()) {
                    return drop(self, "spot cone angles are not finite".into());
                }
                let half_pi = std::f32::consts::FRAC_PI_2;
                if !(outer > 0.0 && outer <= half_pi) {
                    let c = outer.clamp(0.0, half_pi);
                    if c == 0.0 {
                        return drop(self, format!("outerConeAngle {outer} leaves no cone"));
                    }
                    notes.push(format!("outerConeAngle {outer} clamped to {c}"));
                    outer = c;
                }
                if !(inner >= 0.0 && inner <= outer) {
                    let c = inner.clamp(0.0, outer);
                    notes.push(format!("innerConeAngle {inner} clamped to {c}"));
                    inner = c;
                }
                LightKind::Spot { inner, outer }
            }
            Some(other) => return drop(self, format!("type '{other}' is not point, spot or directional")),
            None => return drop(self, "has no type".into()),
        };
        let color = match v.get("color") {
            None => [1.0f32; 3],
            Some(c) => {
                let parts: Vec<f32> = c.as_array().map(|a| a.iter().filter_map(Value::as_f64).map(|x| x as f32).collect()).unwrap_or_default();
                match parts[..] {
                    [r, g, b] if [r, g, b].iter().all(|x| x.is_finite() && *x >= 0.0) => [r, g, b],
                    _ => return drop(self, format!("color {c} is not three finite non-negative numbers")),
                }
            }
        };
        let intensity = match v.get("intensity") {
            None => 1.0f32,
            Some(x) => match x.as_f64().map(|x| x as f32) {
                Some(x) if x.is_finite() && x >= 0.0 => x,
                _ => return drop(self, format!("intensity {x} is not a finite non-negative number")),
            },
        };
        let range = match v.get("range") {
            None => None,
            Some(x) => match x.as_f64().map(|x| x as f32) {
                Some(r) if r.is_finite() && r > 0.0 => Some(r),
                _ => {
                    notes.push(format!("range {x} is not a positive number: ignored (infinite)"));
                    None
                }
            },
        };
        let range = if matches!(kind, LightKind::Directional) { None } else { range };
        let intensity = Rgb::from_array(color) * intensity;
        if !intensity.is_valid_radiance() {
            return drop(self, "color × intensity overflows".into());
        }
        if !notes.is_empty() {
            self.warn(format!("{llabel}: {}", notes.join("; ")));
        }
        Some(LightDef { name, kind, intensity, range })
    }

    /// Place the light that node `n` refers to, if any, with the node's motion.
    pub(super) fn visit_light(&mut self, n: usize, chain: &[NodeMotion]) -> Result<(), SceneError> {
        let Some(r) = self
            .raw
            .get("nodes")
            .and_then(|x| x.get(n))
            .and_then(|x| x.get("extensions"))
            .and_then(|x| x.get("KHR_lights_punctual"))
        else {
            return Ok(());
        };
        let index = r.get("light").and_then(Value::as_u64).and_then(|i| usize::try_from(i).ok());
        let Some(i) = index.filter(|&i| i < self.light_defs.len()) else {
            return Err(self.malformed(format!(
                "{}: extensions.KHR_lights_punctual.light {} does not name one of the file's {} lights",
                self.node_label(n),
                r.get("light").map_or("(missing)".to_string(), Value::to_string),
                self.light_defs.len()
            )));
        };
        let Some(def) = self.light_defs[i].clone() else { return Ok(()) };
        let node_name = self.root.nodes.get(n).and_then(|x| x.name.clone());
        let name = def.name.or(node_name).unwrap_or_else(|| format!("light{i}"));
        self.lights.push(PunctualLight {
            name,
            kind: def.kind,
            intensity: def.intensity,
            range: def.range,
            transform: AnimatedTransform::new(chain.to_vec()),
        });
        Ok(())
    }
}
