//! glTF materials → the renderer's material kinds (the "nearest kind"
//! rule of the module docs).

use ::gltf::json;
use ::gltf::json::validation::Checked;
use serde_json::Value;
use sweep_math::Rgb;

use super::{Loader, default_material, label};
use crate::error::SceneError;
use crate::model::{Material, MaterialKind};

impl Loader<'_> {
    /// Index in `Scene::materials` of glTF material `m` (None: the default
    /// material), converting it on first use.
    pub(super) fn material(&mut self, m: Option<usize>) -> Result<u32, SceneError> {
        if let Some(&i) = self.material_map.get(&m) {
            return Ok(i);
        }
        let mat = match m {
            None => default_material(),
            Some(i) => self.convert_material(i)?,
        };
        self.materials.push(mat);
        let i = (self.materials.len() - 1) as u32;
        self.material_map.insert(m, i);
        Ok(i)
    }

    fn convert_material(&mut self, i: usize) -> Result<Material, SceneError> {
        use json::material::AlphaMode;
        let root = self.root;
        let m = root.materials.get(i).ok_or_else(|| self.malformed(format!("material {i} does not exist")))?;
        let mlabel = label("material", i, m.name.as_deref());
        let pbr = &m.pbr_metallic_roughness;
        let ext = m.extensions.as_ref();
        let mut notes: Vec<String> = Vec::new();

        fn factor(name: &str, x: f32, notes: &mut Vec<String>) -> f32 {
            let c = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
            if c != x || x.is_nan() {
                notes.push(format!("{name} {x} clamped to [0,1]"));
            }
            c
        }
        let [r, g, b, _alpha] = pbr.base_color_factor.0;
        let base = {
            let c = [r, g, b].map(|x| if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) });
            if c != [r, g, b] || [r, g, b].iter().any(|x| x.is_nan()) {
                notes.push(format!("baseColorFactor ({r}, {g}, {b}) clamped to [0,1]"));
            }
            Rgb::from_array(c)
        };
        let metallic = factor("metallicFactor", pbr.metallic_factor.0, &mut notes);
        let roughness = factor("roughnessFactor", pbr.roughness_factor.0, &mut notes);
        let transmission_ext = ext.and_then(|e| e.transmission.as_ref());
        let transmission = factor(
            "transmissionFactor",
            transmission_ext.map_or(0.0, |t| t.transmission_factor.0),
            &mut notes,
        );

        let kind = if transmission >= 0.5 {
            if transmission != 1.0 {
                notes.push(format!("transmissionFactor {transmission} treated as 1"));
            }
            if roughness != 0.0 {
                notes.push(format!("roughness {roughness} treated as 0 (rough transmission)"));
            }
            if metallic != 0.0 {
                notes.push(format!("metallic {metallic} treated as 0"));
            }
            let mut ior = ext.and_then(|e| e.ior.as_ref()).map_or(1.5, |x| x.ior.0);
            if !(ior.is_finite() && ior >= 1.0) {
                notes.push(format!("ior {ior} is not ≥ 1: 1.5 used"));
                ior = 1.5;
            }
            let volume = ext.and_then(|e| e.volume.as_ref());
            if let Some(v) = volume
                && v.attenuation_distance.0.is_finite()
                && v.attenuation_color.0 != [1.0, 1.0, 1.0]
            {
                notes.push("volume attenuation ignored".into());
            }
            MaterialKind::Glass { ior, tint: base, thin: volume.is_none() }
        } else if metallic >= 0.5 {
            if metallic != 1.0 {
                notes.push(format!("metallic {metallic} treated as 1"));
            }
            if roughness != 0.0 {
                notes.push(format!("roughness {roughness} treated as 0"));
            }
            if transmission != 0.0 {
                notes.push(format!("transmissionFactor {transmission} treated as 0"));
            }
            MaterialKind::Mirror { reflectance: base }
        } else {
            if metallic != 0.0 {
                notes.push(format!("metallic {metallic} treated as 0"));
            }
            if roughness != 1.0 {
                notes.push(format!("roughness {roughness} treated as 1"));
            }
            if transmission != 0.0 {
                notes.push(format!("transmissionFactor {transmission} treated as 0"));
            }
            MaterialKind::Diffuse { albedo: base }
        };

        // KHR_materials_specular: fine when it restates the kind (metals ignore
        // it; factor 0 on diffuse; the defaults anywhere).
        if let Some(spec) = self
            .raw
            .get("materials")
            .and_then(|x| x.get(i))
            .and_then(|x| x.get("extensions"))
            .and_then(|x| x.get("KHR_materials_specular"))
        {
            let f = spec.get("specularFactor").and_then(Value::as_f64).unwrap_or(1.0);
            let col: Vec<f64> = spec
                .get("specularColorFactor")
                .and_then(Value::as_array)
                .map(|a| a.iter().filter_map(Value::as_f64).collect())
                .unwrap_or_else(|| vec![1.0, 1.0, 1.0]);
            let defaults = f == 1.0 && col == [1.0, 1.0, 1.0];
            let restates = defaults
                || matches!(kind, MaterialKind::Mirror { .. })
                || (matches!(kind, MaterialKind::Diffuse { .. }) && f == 0.0);
            if !restates {
                notes.push(format!("KHR_materials_specular (specularFactor {f}) ignored"));
            }
        }

        match m.alpha_mode {
            Checked::Valid(AlphaMode::Mask) => notes.push("alphaMode MASK ignored (opaque)".into()),
            Checked::Valid(AlphaMode::Blend) => notes.push("alphaMode BLEND ignored (opaque)".into()),
            _ => {}
        }

        // Emission = emissiveFactor × emissiveStrength.
        let mut strength = ext.and_then(|e| e.emissive_strength.as_ref()).map_or(1.0, |s| s.emissive_strength.0);
        if !(strength.is_finite() && strength >= 0.0) {
            notes.push(format!("emissiveStrength {strength} is invalid: 1 used"));
            strength = 1.0;
        }
        let ef = m.emissive_factor.0;
        let efc = ef.map(|x| if x.is_finite() && x > 0.0 { x } else { 0.0 });
        if efc != ef {
            notes.push(format!("emissiveFactor ({}, {}, {}) clamped to be finite and non-negative", ef[0], ef[1], ef[2]));
        }
        let mut emission = Rgb::from_array(efc) * strength;
        if !emission.is_valid_radiance() {
            notes.push("emission overflows: black used".into());
            emission = Rgb::BLACK;
        }

        let kind_name = match kind {
            MaterialKind::Diffuse { .. } => "diffuse",
            MaterialKind::Mirror { .. } => "mirror",
            MaterialKind::Glass { .. } => "glass",
            MaterialKind::Pbr(_) => "metallic-roughness",
        };
        if !notes.is_empty() {
            self.warn(format!("{mlabel}: approximated as {kind_name}: {}", notes.join("; ")));
        }

        let mut textures = Vec::new();
        if pbr.base_color_texture.is_some() {
            textures.push("baseColorTexture");
        }
        if pbr.metallic_roughness_texture.is_some() {
            textures.push("metallicRoughnessTexture");
        }
        if m.normal_texture.is_some() {
            textures.push("normalTexture");
        }
        if m.emissive_texture.is_some() {
            textures.push("emissiveTexture");
        }
        if transmission_ext.is_some_and(|t| t.transmission_texture.is_some()) {
            textures.push("transmissionTexture");
        }
        if !textures.is_empty() {
            self.warn(format!(
                "{mlabel}: textures are not supported yet ({}): the factors alone are used",
                textures.join(", ")
            ));
        }

        Ok(Material {
            name: m.name.clone().unwrap_or_else(|| format!("material{i}")),
            kind,
            emission,
            double_sided: m.double_sided,
        })
    }
}
