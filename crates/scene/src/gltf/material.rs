//! glTF materials → the renderer's materials: the glTF 2.0
//! metallic-roughness BRDF ([`MaterialKind::Pbr`]) with the factors of
//! `pbrMetallicRoughness`, `KHR_materials_ior`, `_specular`,
//! `_transmission`, `_volume` and `_emissive_strength`, or one of the three
//! older kinds where the glTF material is exactly that BSDF ([`exact_kind`]).

use ::gltf::json;
use ::gltf::json::validation::Checked;
use serde_json::Value;
use sweep_math::Rgb;

use super::{Loader, default_material, label};
use crate::error::SceneError;
use crate::glass::{GlassDecision, GlassMode, set_thin};
use crate::model::{Material, MaterialKind, Pbr};
use crate::texture::{AlphaMask, MaterialTextures};
use crate::watertight::Watertight;

impl Loader<'_> {
    /// Index in `Scene::materials` of glTF material `m` (None: the default
    /// material) for the primitive `mesh` whose shape `shape` classifies,
    /// converting it on first use. A transmissive material without
    /// `KHR_materials_volume` gets one variant for closed meshes (solid)
    /// and one for open ones (thin-walled), each recorded in `glass`
    /// (crate::glass); `shape` is only evaluated for those.
    pub(super) fn material(&mut self, m: Option<usize>, mesh: &str, shape: impl FnOnce() -> Watertight) -> Result<u32, SceneError> {
        if let Some(&i) = self.material_map.get(&(m, None)) {
            return Ok(i);
        }
        let base = match m {
            None => default_material(),
            Some(gi) => match self.undecided.get(&gi) {
                Some(base) => base.clone(),
                None => {
                    let (mat, undecided) = self.convert_material(gi)?;
                    if undecided {
                        self.undecided.insert(gi, mat.clone());
                        mat
                    } else {
                        self.materials.push(mat);
                        let i = (self.materials.len() - 1) as u32;
                        self.textures.set(i, self.mat_textures.get(&gi).cloned());
                        self.material_map.insert((m, None), i);
                        return Ok(i);
                    }
                }
            },
        };
        if m.is_none() {
            self.materials.push(base);
            let i = (self.materials.len() - 1) as u32;
            self.material_map.insert((m, None), i);
            return Ok(i);
        }
        let w = shape();
        if let Some(&i) = self.material_map.get(&(m, Some(w.closed))) {
            if let Some(d) = self.glass.iter_mut().find(|d| d.material == i) {
                d.meshes.push(mesh.to_string());
                d.consistently_oriented &= w.consistently_oriented;
            }
            return Ok(i);
        }
        let mut mat = base;
        let d = GlassDecision {
            material: self.materials.len() as u32,
            name: mat.name.clone(),
            closed: w.closed,
            consistently_oriented: w.consistently_oriented,
            meshes: vec![mesh.to_string()],
        };
        set_thin(&mut mat.kind, d.thin(GlassMode::Auto));
        let i = d.material;
        self.materials.push(mat);
        if let Some(gi) = m {
            self.textures.set(i, self.mat_textures.get(&gi).cloned());
        }
        self.glass.push(d);
        self.material_map.insert((m, Some(w.closed)), i);
        if let Some(&other) = self.material_map.get(&(m, Some(!w.closed))) {
            // Used by closed and open meshes: name the two variants apart.
            for (j, closed) in [(i, w.closed), (other, !w.closed)] {
                let suffix = if closed { " (solid)" } else { " (thin)" };
                self.materials[j as usize].name.push_str(suffix);
                if let Some(d) = self.glass.iter_mut().find(|d| d.material == j) {
                    d.name.push_str(suffix);
                }
            }
        }
        Ok(i)
    }

    /// Material `i` and whether its solidity is undecided: transmissive
    /// (transmission > 0 on a non-metal, so the thin flag matters) without
    /// `KHR_materials_volume`.
    fn convert_material(&mut self, i: usize) -> Result<(Material, bool), SceneError> {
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
        let [r, g, b, alpha] = pbr.base_color_factor.0;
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

        let mut ior = ext.and_then(|e| e.ior.as_ref()).map_or(1.5, |x| x.ior.0);
        // KHR_materials_ior: ior ≥ 1, or exactly 0 (F₀ = 1, the
        // specular-glossiness conversion).
        if !(ior.is_finite() && (ior >= 1.0 || ior == 0.0)) {
            notes.push(format!("ior {ior} is neither 0 nor ≥ 1: 1.5 used"));
            ior = 1.5;
        }
        let (specular, specular_color) = self.specular_ext(i, &mut notes);
        // KHR_materials_volume: present with thicknessFactor > 0 makes a
        // solid; absent, or thickness 0, is thin-walled (the extension's
        // own reading of thickness 0).
        // Without it the reading depends on the mesh (crate::glass): the
        // loader's `material` sets the flag per variant.
        let volume = ext.and_then(|e| e.volume.as_ref());
        let thin = volume.is_none_or(|v| !(v.thickness_factor.0 > 0.0));
        let undecided = volume.is_none() && transmission > 0.0 && metallic < 1.0;
        if let Some(v) = volume
            && v.attenuation_distance.0.is_finite()
            && v.attenuation_color.0 != [1.0, 1.0, 1.0]
        {
            notes.push("volume attenuation ignored".into());
        }
        let p = Pbr { base_color: base, metallic, roughness, ior, specular, specular_color, transmission, thin, layering: crate::Layering::Cycles, multiscatter: false };
        if transmission > 0.0 && metallic < 1.0 && (specular != 1.0 || specular_color != Rgb::WHITE) {
            // metallic_roughness.rs applies the specular layer's
            // parameters to the opaque part only.
            notes.push(format!("KHR_materials_specular on the transmissive part (specularFactor {specular}) ignored"));
        }
        if transmission > 0.0 && metallic < 1.0 && ior == 0.0 {
            notes.push("ior 0 on a transmissive material: 1.5 used for refraction".into());
        }
        let textures = self.material_textures(i, &mut notes)?;
        // A textured base colour or metalness breaks the white smooth metal's
        // exactness as a mirror (Schlick's F with F₀ < 1 varies with angle).
        let textured_metal = textures.base_color.is_some() || textures.metallic_roughness.is_some();
        let kind = exact_kind(&p)
            .filter(|k| !(textured_metal && p.metallic > 0.0 && matches!(k, MaterialKind::Mirror { .. })))
            .unwrap_or(MaterialKind::Pbr(p));

        match m.alpha_mode {
            Checked::Valid(AlphaMode::Blend) => notes.push("alphaMode BLEND ignored (opaque)".into()),
            _ => {}
        }
        let mut textures = textures;
        if let Checked::Valid(AlphaMode::Mask) = m.alpha_mode {
            let cutoff = m.alpha_cutoff.map_or(0.5, |c| c.0);
            let cutoff = if cutoff.is_finite() && cutoff >= 0.0 {
                cutoff
            } else {
                notes.push(format!("alphaCutoff {cutoff} is not a non-negative number: 0.5 used"));
                0.5
            };
            let factor = if alpha.is_finite() { alpha.clamp(0.0, 1.0) } else { 1.0 };
            textures.alpha_mask = Some(AlphaMask { factor, cutoff });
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

        if transmission_ext.is_some_and(|t| t.transmission_texture.is_some()) {
            self.warn(format!("{mlabel}: transmissionTexture is not supported: the factor alone is used"));
        }
        let mat = Material {
            name: m.name.clone().unwrap_or_else(|| format!("material{i}")),
            kind,
            emission,
            double_sided: m.double_sided,
        };
        if !textures.is_empty() {
            self.mat_textures.insert(i, textures);
        }
        Ok((mat, undecided))
    }

    /// The textures of glTF material `i` (glTF 2.0 §3.9.2–3.9.5):
    /// baseColor and emissive hold colour (sRGB), metallicRoughness and
    /// normal hold data; the normal map's `scale` is kept with it.
    /// Occlusion textures mean nothing to a path tracer and are not read.
    fn material_textures(&mut self, i: usize, notes: &mut Vec<String>) -> Result<MaterialTextures, SceneError> {
        let raw = self.raw;
        let m = raw.get("materials").and_then(|x| x.get(i));
        let pbr = m.and_then(|m| m.get("pbrMetallicRoughness"));
        let mut t = MaterialTextures {
            base_color: self.texture_info(pbr.and_then(|p| p.get("baseColorTexture")), true, notes)?,
            metallic_roughness: self.texture_info(pbr.and_then(|p| p.get("metallicRoughnessTexture")), false, notes)?,
            emissive: self.texture_info(m.and_then(|m| m.get("emissiveTexture")), true, notes)?,
            normal: None,
            alpha_mask: None,
        };
        let normal = m.and_then(|m| m.get("normalTexture"));
        if let Some(r) = self.texture_info(normal, false, notes)? {
            let scale = normal.and_then(|n| n.get("scale")).and_then(Value::as_f64).unwrap_or(1.0) as f32;
            let scale = if scale.is_finite() {
                scale
            } else {
                notes.push(format!("normalTexture scale {scale} is not finite: 1 used"));
                1.0
            };
            t.normal = Some((r, scale));
        }
        Ok(t)
    }
}

impl Loader<'_> {
    /// `KHR_materials_specular` of material `i` (read from the raw JSON:
    /// the `gltf` crate's typed extension is behind a feature we do not
    /// need): (specularFactor, specularColorFactor), the extension's
    /// defaults (1, white) when absent. The factor lies in [0, 1]; the
    /// colour factor is non-negative and may exceed 1 (the extension's
    /// schema).
    fn specular_ext(&self, i: usize, notes: &mut Vec<String>) -> (f32, Rgb) {
        let Some(spec) = self
            .raw
            .get("materials")
            .and_then(|x| x.get(i))
            .and_then(|x| x.get("extensions"))
            .and_then(|x| x.get("KHR_materials_specular"))
        else {
            return (1.0, Rgb::WHITE);
        };
        let f = spec.get("specularFactor").and_then(Value::as_f64).unwrap_or(1.0) as f32;
        let fc = if f.is_nan() { 1.0 } else { f.clamp(0.0, 1.0) };
        if fc != f {
            notes.push(format!("specularFactor {f} clamped to [0,1]"));
        }
        let col = match spec.get("specularColorFactor") {
            None => Rgb::WHITE,
            Some(v) => {
                let c: Vec<f32> = v.as_array().map(|a| a.iter().filter_map(Value::as_f64).map(|x| x as f32).collect()).unwrap_or_default();
                if c.len() == 3 && c.iter().all(|x| x.is_finite() && *x >= 0.0) {
                    Rgb::new(c[0], c[1], c[2])
                } else {
                    notes.push(format!("specularColorFactor {v} is not three finite non-negative numbers: white used"));
                    Rgb::WHITE
                }
            }
        };
        (fc, col)
    }
}

/// The older kind a glTF material is *exactly* (the same BSDF, by the glTF
/// specification's appendix B and its extensions), else None:
///
/// * **Diffuse**: metallic 0, transmission 0 and `specularFactor` 0 — the
///   specular layer's Fresnel factor is then 0 at every angle, so
///   fresnel_mix leaves the Lambertian base alone (roughness only shapes
///   the layer, so it does not matter). Without `KHR_materials_specular`
///   a dielectric keeps its 4% layer and is not Lambertian.
/// * **Mirror**, two ways: a smooth metal whose base colour is white
///   (Schlick's F with F₀ = 1 is 1 at every angle); or a smooth dielectric
///   with ior 0 (F₀ = 1: f0 = f90 = specularFactor s, a constant), white
///   specular colour, black base and no transmission — a mirror of
///   reflectance s, the one way glTF writes a grey mirror below 1 exactly
///   (sweep's scene writer uses it).
/// * **Glass**: metallic 0, transmission 1, smooth, ior ≥ 1 and the
///   specular extension's defaults: the smooth dielectric with the base
///   colour tinting transmission, thin when there is no volume.
///
/// "Smooth" is [`Pbr::is_smooth`] (α < `SMOOTH_ALPHA`), where the shading
/// renders the lobe as a delta lobe anyway, so the mapping changes nothing
/// the Pbr BSDF would render — it picks the cheaper code path that the
/// path-space kernels classify without evaluating a mixture.
pub fn exact_kind(p: &Pbr) -> Option<MaterialKind> {
    let white_spec = p.specular_color == Rgb::WHITE;
    if p.metallic == 0.0 && p.transmission == 0.0 && p.specular == 0.0 {
        return Some(MaterialKind::Diffuse { albedo: p.base_color });
    }
    if p.metallic == 1.0 && p.is_smooth() && p.base_color == Rgb::WHITE {
        return Some(MaterialKind::Mirror { reflectance: Rgb::WHITE });
    }
    if p.metallic == 0.0 && p.transmission == 0.0 && p.is_smooth() && p.ior == 0.0 && white_spec && p.base_color.is_black() {
        return Some(MaterialKind::Mirror { reflectance: Rgb::splat(p.specular) });
    }
    if p.metallic == 0.0 && p.transmission == 1.0 && p.is_smooth() && p.ior >= 1.0 && white_spec && p.specular == 1.0 {
        return Some(MaterialKind::Glass { ior: p.ior, tint: p.base_color, thin: p.thin });
    }
    None
}
