//! Multiple-scattering energy compensation of the glTF metal's and the
//! dielectric layer's GGX lobes
//! (sweep_shading::ggx_energy; docs/method.md, "Materials"): off by
//! default (single-scattering GGX, the glTF specification's BRDF), on to
//! match Cycles' *Multiscatter GGX*, Blender's default distribution. Not a
//! glTF parameter: the renderer's setting, applied to the scene by
//! [`crate::Scene::set_multiscatter`] as the glass mode and the layering
//! are.

use crate::model::{MaterialKind, Scene};

impl Scene {
    /// Compensate (or not) every glTF material's metal lobe.
    pub fn set_multiscatter(&mut self, on: bool) {
        for m in &mut self.materials {
            if let MaterialKind::Pbr(p) = &mut m.kind {
                p.multiscatter = on;
            }
        }
        self.multiscatter = on;
    }
}
