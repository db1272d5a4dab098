//! Render hints from the root and scene `extras` (conventions.md, "Render hints").

use serde_json::Value;

use super::Loader;
use crate::model::RenderHints;
use crate::punctual::LightUnits;

impl Loader<'_> {
    /// The `light_units` hint (root extras, then the scene's, which win);
    /// Blender's convention when absent or invalid (with a warning).
    pub(super) fn read_light_units(&mut self, scene_index: usize) -> LightUnits {
        let raw = self.raw;
        let mut units = LightUnits::default();
        let sources = [
            ("root extras".to_string(), raw.get("extras")),
            (
                format!("scene {scene_index} extras"),
                raw.get("scenes").and_then(|s| s.get(scene_index)).and_then(|s| s.get("extras")),
            ),
        ];
        for (origin, extras) in sources {
            let Some(v) = extras.and_then(|x| x.get("light_units")) else { continue };
            match v.as_str().and_then(LightUnits::parse) {
                Some(u) => units = u,
                None => self.warn(format!("{origin}: render hint 'light_units' must be \"blender\" or \"literal\", got {v}: ignored")),
            }
        }
        units
    }

    pub(super) fn read_hints(&mut self, scene_index: usize) -> RenderHints {
        let mut hints = RenderHints::default();
        let raw = self.raw;
        if let Some(x) = raw.get("extras") {
            self.apply_hints(x, "root extras", &mut hints);
        }
        if let Some(x) = raw.get("scenes").and_then(|s| s.get(scene_index)).and_then(|s| s.get("extras")) {
            self.apply_hints(x, &format!("scene {scene_index} extras"), &mut hints);
        }
        hints
    }

    fn apply_hints(&mut self, v: &Value, origin: &str, h: &mut RenderHints) {
        let Some(obj) = v.as_object() else {
            if !v.is_null() {
                self.warn(format!("{origin} is not a JSON object: no render hints read from it"));
            }
            return;
        };
        fn positive_f32(v: &Value) -> Option<f32> {
            v.as_f64().map(|x| x as f32).filter(|x| x.is_finite() && *x > 0.0)
        }
        fn nonneg_f32(v: &Value) -> Option<f32> {
            v.as_f64().map(|x| x as f32).filter(|x| x.is_finite() && *x >= 0.0)
        }
        fn positive_u32(v: &Value) -> Option<u32> {
            let n = v.as_u64().or_else(|| v.as_f64().filter(|x| x.fract() == 0.0 && *x >= 0.0).map(|x| x as u64))?;
            u32::try_from(n).ok().filter(|&n| n > 0)
        }
        for (key, val) in obj {
            let ok = match key.as_str() {
                "fps" => positive_f32(val).map(|x| h.fps = Some(x)).ok_or("a positive number"),
                "frames" => positive_u32(val).map(|x| h.frames = Some(x)).ok_or("a positive integer"),
                "width" => positive_u32(val).map(|x| h.width = Some(x)).ok_or("a positive integer"),
                "height" => positive_u32(val).map(|x| h.height = Some(x)).ok_or("a positive integer"),
                "shutter" => nonneg_f32(val).map(|x| h.shutter = Some(x)).ok_or("a non-negative number"),
                _ => Ok(()),
            };
            if let Err(expected) = ok {
                let mut got = val.to_string();
                if got.len() > 40 {
                    got = format!("{}…", got.chars().take(40).collect::<String>());
                }
                self.warn(format!("{origin}: render hint '{key}' must be {expected}, got {got}: ignored"));
            }
        }
    }
}
