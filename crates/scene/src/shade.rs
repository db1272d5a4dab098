//! The material at a surface point: the one place where textures meet the
//! factors. Every integrator builds its BSDF from [`Scene::material_at`]
//! and reads emitted radiance from [`Scene::emission_at`], given a hit's
//! object-space identity (instance, triangle, barycentrics), so a path
//! re-evaluated later (or moved in time) sees the same texels.
//!
//! An untextured material is returned as stored (borrowed, no arithmetic),
//! so untextured scenes render exactly as before.

use std::borrow::Cow;
use sweep_math::Rgb;

use crate::model::{MaterialKind, Mesh, SMOOTH_ALPHA, Scene};
use crate::texture::{MaterialTextures, SceneTextures};

/// The least roughness a metallicRoughness texel leaves a glossy
/// material: just above √SMOOTH_ALPHA ≈ 0.0316, below which a lobe is a
/// delta lobe. Whether a material has delta lobes thus stays a property of
/// the material, which the effect analysis and the path-space kernels rely
/// on; a darker texel renders a highlight this sharp instead of a mirror.
pub const MIN_GLOSSY_ROUGHNESS: f32 = 0.0317;
const _: () = assert!(MIN_GLOSSY_ROUGHNESS * MIN_GLOSSY_ROUGHNESS >= SMOOTH_ALPHA);

impl Mesh {
    /// Texture coordinates of set `set` at barycentrics (b1, b2) of
    /// triangle `prim` (vertex 0 gets 1 − b1 − b2); (0, 0) when the mesh
    /// has no such set.
    #[inline]
    pub fn uv_at(&self, set: u32, prim: u32, b1: f32, b2: f32) -> [f32; 2] {
        let (Some(uv), Some(t)) = (self.uvs.get(set as usize), self.triangles.get(prim as usize)) else { return [0.0, 0.0] };
        let [a, b, c] = t.map(|i| uv.get(i as usize).copied().unwrap_or([0.0, 0.0]));
        let b0 = 1.0 - b1 - b2;
        [a[0] * b0 + b[0] * b1 + c[0] * b2, a[1] * b0 + b[1] * b1 + c[1] * b2]
    }
}

impl Scene {
    /// The textures of the material of `instance`, with its mesh.
    #[inline]
    fn textured(&self, instance: u32) -> (&Mesh, u32, Option<&MaterialTextures>) {
        let mesh = &self.meshes[self.instances[instance as usize].mesh as usize];
        (mesh, mesh.material, self.textures.of(mesh.material))
    }

    /// The BSDF parameters at barycentrics (b1, b2) of triangle `prim` of
    /// `instance`: the material's factors × its textures there.
    #[inline]
    pub fn material_at(&self, instance: u32, prim: u32, b1: f32, b2: f32) -> Cow<'_, MaterialKind> {
        let (mesh, m, tex) = self.textured(instance);
        let kind = &self.materials[m as usize].kind;
        match tex {
            Some(t) if t.shapes_bsdf() => Cow::Owned(textured_kind(kind, t, &self.textures, |set| mesh.uv_at(set, prim, b1, b2))),
            _ => Cow::Borrowed(kind),
        }
    }

    /// Whether the surface exists at barycentrics (b1, b2) of triangle
    /// `prim` of `instance`: false where an `alphaMode` MASK cuts it away
    /// (alpha = baseColorFactor.a × baseColorTexture.a < alphaCutoff), so
    /// that every ray passes through there.
    #[inline]
    pub fn is_present(&self, instance: u32, prim: u32, b1: f32, b2: f32) -> bool {
        let (mesh, _, tex) = self.textured(instance);
        let Some(t) = tex else { return true };
        let Some(mask) = t.alpha_mask else { return true };
        let a = match &t.base_color {
            Some(r) => self.textures.sample(r, mesh.uv_at(r.tex_coord, prim, b1, b2))[3],
            None => 1.0,
        };
        mask.factor * a >= mask.cutoff
    }

    /// Emitted radiance at barycentrics (b1, b2) of triangle `prim` of
    /// `instance` toward its emitting side (emissiveFactor ×
    /// emissiveStrength × emissiveTexture).
    #[inline]
    pub fn emission_at(&self, instance: u32, prim: u32, b1: f32, b2: f32) -> Rgb {
        let (mesh, m, tex) = self.textured(instance);
        let e = self.materials[m as usize].emission;
        if tex.is_some_and(|t| t.alpha_mask.is_some()) && !self.is_present(instance, prim, b1, b2) {
            // A light sample on a masked-away texel: nothing is there.
            return Rgb::BLACK;
        }
        match tex.and_then(|t| t.emissive.as_ref()) {
            Some(r) if !e.is_black() => {
                let c = self.textures.sample(r, mesh.uv_at(r.tex_coord, prim, b1, b2));
                e * rgb(c)
            }
            _ => e,
        }
    }
}

#[inline]
fn rgb(c: [f32; 4]) -> Rgb {
    let f = |x: f32| if x.is_finite() { x.clamp(0.0, 1.0) } else { 0.0 };
    Rgb::new(f(c[0]), f(c[1]), f(c[2]))
}

/// `kind` with its textured parameters looked up at `uv(set)`:
/// base colour × baseColorTexture.rgb (the diffuse albedo, the metal's F₀
/// and the glass tint), roughness × G and metallic × B of the
/// metallicRoughnessTexture (glTF 2.0 §3.9.2). A mirror keeps its
/// reflectance: the loader only makes a textured material a mirror when
/// its base colour does not enter the BSDF (ior 0, black base).
fn textured_kind(kind: &MaterialKind, t: &MaterialTextures, tex: &SceneTextures, uv: impl Fn(u32) -> [f32; 2]) -> MaterialKind {
    let base = t.base_color.as_ref().map(|r| rgb(tex.sample(r, uv(r.tex_coord))));
    match *kind {
        MaterialKind::Diffuse { albedo } => MaterialKind::Diffuse { albedo: base.map_or(albedo, |c| albedo * c) },
        MaterialKind::Glass { ior, tint, thin } => MaterialKind::Glass { ior, tint: base.map_or(tint, |c| tint * c), thin },
        MaterialKind::Mirror { reflectance } => MaterialKind::Mirror { reflectance },
        MaterialKind::Pbr(mut p) => {
            if let Some(c) = base {
                p.base_color = p.base_color * c;
            }
            if let Some(r) = &t.metallic_roughness {
                let c = rgb(tex.sample(r, uv(r.tex_coord)));
                let glossy = !p.is_smooth();
                p.roughness *= c.g;
                if glossy {
                    p.roughness = p.roughness.max(MIN_GLOSSY_ROUGHNESS);
                }
                p.metallic *= c.b;
            }
            MaterialKind::Pbr(p)
        }
    }
}
