//! Glass without `KHR_materials_volume`: solid or thin-walled.
//!
//! The glTF specification reads a transmissive material without
//! `KHR_materials_volume` as thin-walled (the extension's "thicknessFactor
//! 0 … the material is thin-walled"). Blender's exporter never writes the
//! extension, yet Blender users and Cycles mean a solid: a glass sphere
//! refracts like a ball lens. So by default ([`GlassMode::Auto`]) the
//! loader reads such a material as a solid on a closed mesh
//! ([`crate::watertight`]) and thin-walled on an open one (a window pane
//! modelled as one quad has no inside to refract into); a material used by
//! both gets one variant per reading. [`GlassMode::Thin`] is the
//! specification's reading: every such material thin-walled.
//!
//! The loader always classifies (auto); the renderer applies the mode in
//! force with [`crate::Scene::set_glass_mode`] (as with light units, a
//! render is a function of scene and settings, so workers that load the
//! same file and get the same settings render the same bytes). Materials
//! with the extension are left alone in both modes.

use serde::{Deserialize, Serialize};

use crate::model::{MaterialKind, Scene};

/// How transmissive materials without `KHR_materials_volume` are read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GlassMode {
    /// Solid on a closed mesh, thin-walled on an open one (what Cycles renders).
    #[default]
    Auto,
    /// Thin-walled everywhere (the glTF specification's reading).
    Thin,
}

impl GlassMode {
    pub fn name(self) -> &'static str {
        match self {
            GlassMode::Auto => "auto",
            GlassMode::Thin => "thin",
        }
    }
    pub fn parse(s: &str) -> Option<GlassMode> {
        match s {
            "auto" => Some(GlassMode::Auto),
            "thin" => Some(GlassMode::Thin),
            _ => None,
        }
    }
}

/// One material variant whose thickness the file does not say: a
/// transmissive glTF material without `KHR_materials_volume`, on closed or
/// on open meshes.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct GlassDecision {
    /// Index in `Scene::materials`.
    pub material: u32,
    /// Its name (with " (solid)" or " (thin)" when the glTF material was
    /// split between closed and open meshes).
    pub name: String,
    /// The meshes using it are closed ([`crate::watertight`]).
    pub closed: bool,
    /// Closed, and each mesh's winding is consistent (informational: a
    /// closed mesh is read as a solid either way).
    pub consistently_oriented: bool,
    /// The meshes using this variant.
    pub meshes: Vec<String>,
}

impl GlassDecision {
    /// Thin-walled under `mode`.
    pub fn thin(&self, mode: GlassMode) -> bool {
        mode == GlassMode::Thin || !self.closed
    }
}

/// Set the thin-walled flag of a transmissive kind (Glass, or Pbr); other
/// kinds have none and are left alone.
pub fn set_thin(kind: &mut MaterialKind, thin: bool) {
    match kind {
        MaterialKind::Glass { thin: t, .. } => *t = thin,
        MaterialKind::Pbr(p) => p.thin = thin,
        MaterialKind::Diffuse { .. } | MaterialKind::Mirror { .. } => {}
    }
}

impl Scene {
    /// Read every undecided glass material as `mode` says (see the module
    /// docs); materials with `KHR_materials_volume` are not touched.
    pub fn set_glass_mode(&mut self, mode: GlassMode) {
        for d in &self.glass {
            if let Some(m) = self.materials.get_mut(d.material as usize) {
                set_thin(&mut m.kind, d.thin(mode));
            }
        }
        self.glass_mode = mode;
    }
}
