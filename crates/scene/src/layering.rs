//! How the glTF dielectric's diffuse base is weighted under its specular
//! layer (docs/method.md, "Plastic"; the BRDF is sweep_shading::plastic).
//!
//! The glTF specification's `fresnel_mix` is not energy conserving, so
//! every renderer chooses a coupling. Two are offered:
//!
//! - [`Layering::Cycles`] (the default): the base is scaled by one minus
//!   the layer's directional albedo in the viewing direction only, as
//!   Blender's Cycles does for its Principled BSDF. A Blender user's default
//!   material then renders as in Cycles at every light angle. The BRDF is
//!   not reciprocal, which no integrator here relies on: every one
//!   evaluates f with ωo toward the eye.
//! - [`Layering::Reciprocal`]: Kelemen & Szirmay-Kalos' symmetric coupling
//!   by the Fresnel transmission of both directions (sweep's model before
//!   this setting existed). Under light at a grazing angle the base is
//!   darker than Cycles' (12–17% per block on the comparison scene).
//!
//! As with the glass mode and light units, the loader's reading is the
//! default and the renderer applies the setting in force with
//! [`crate::Scene::set_layering`], so a render is a function of scene and
//! settings.

use serde::{Deserialize, Serialize};

use crate::model::{MaterialKind, Scene};

/// The weighting of a glTF dielectric's diffuse base under its specular layer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layering {
    /// f_base = c/π · (1 − s·Ê(cos θo)), Ê the layer's albedo seen from ωo (Cycles').
    #[default]
    Cycles,
    /// f_base = c/π · (1 − s·F̂(cos θo))(1 − s·F̂(cos θi))/(1 − s·F̂_avg) (reciprocal).
    Reciprocal,
}

impl Layering {
    /// The name the command line and `render.json` use.
    pub fn name(self) -> &'static str {
        match self {
            Layering::Cycles => "cycles",
            Layering::Reciprocal => "reciprocal",
        }
    }
    /// The inverse of [`Layering::name`].
    pub fn parse(s: &str) -> Option<Layering> {
        match s {
            "cycles" => Some(Layering::Cycles),
            "reciprocal" => Some(Layering::Reciprocal),
            _ => None,
        }
    }
}

impl Scene {
    /// Weight every glTF material's diffuse base as `mode` says.
    pub fn set_layering(&mut self, mode: Layering) {
        for m in &mut self.materials {
            if let MaterialKind::Pbr(p) = &mut m.kind {
                p.layering = mode;
            }
        }
        self.layering = mode;
    }
}
