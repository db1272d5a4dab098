//! The in-memory scene: what the loader produces and everything above reads.
//!
//! Meshes are stored once in object space; instances place them in the world
//! through an [`AnimatedTransform`] that is exact at any time (conventions.md,
//! "Animation"). Area lights are not a separate list: an emissive material
//! makes every triangle of every instance that uses it an area light. Delta
//! lights (`KHR_lights_punctual`) are [`crate::PunctualLight`]s on nodes.

use std::path::PathBuf;
use sweep_math::{AnimatedTransform, Rgb, Vec3};

use crate::glass::{GlassDecision, GlassMode};
use crate::layering::Layering;
use crate::punctual::{LightUnits, PunctualLight};
use crate::texture::SceneTextures;

/// What a surface does to light. The four kinds of conventions.md,
/// "Materials" (emission is orthogonal and lives on [`Material`]).
#[derive(Clone, Debug, PartialEq)]
pub enum MaterialKind {
    /// Lambertian, albedo in [0,1]³.
    Diffuse { albedo: Rgb },
    /// Perfect mirror.
    Mirror { reflectance: Rgb },
    /// Smooth dielectric. `thin` = glTF thin-walled (no `KHR_materials_volume`):
    /// Fresnel reflection, transmission straight through without bending.
    Glass { ior: f32, tint: Rgb, thin: bool },
    /// The glTF 2.0 metallic-roughness BRDF with the extensions Blender
    /// writes (see [`Pbr`]).
    Pbr(Pbr),
}

/// Below this GGX α (= roughness²) a lobe is a delta lobe: roughness
/// < ~0.032 is rendered as a perfect mirror or smooth glass (shading and the
/// integrators read it from here, so they agree on what is specular).
pub const SMOOTH_ALPHA: f32 = 1e-3;

/// glTF 2.0 metallic-roughness parameters (spec §3.9.2 and appendix B;
/// `KHR_materials_ior`, `_specular`, `_transmission`, `_volume`), after the
/// loader has applied factors (texels multiply them per point, `Scene::material_at`):
/// material = mix(dielectric, metal, metallic) with
/// metal = conductor GGX, F₀ = base_color (Schlick);
/// dielectric = mix(fresnel_mix(diffuse, GGX), rough transmission, transmission).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pbr {
    /// Linear RGB `baseColorFactor` (× texture): diffuse albedo, metal F₀
    /// and transmission tint.
    pub base_color: Rgb,
    /// `metallicFactor` in [0, 1].
    pub metallic: f32,
    /// `roughnessFactor` in [0, 1] (perceptual; α = roughness²).
    pub roughness: f32,
    /// `KHR_materials_ior` (default 1.5).
    pub ior: f32,
    /// `KHR_materials_specular` `specularFactor` (default 1).
    pub specular: f32,
    /// `KHR_materials_specular` `specularColorFactor` (default white; may exceed 1).
    pub specular_color: Rgb,
    /// `KHR_materials_transmission` `transmissionFactor` (default 0).
    pub transmission: f32,
    /// No `KHR_materials_volume` (or thickness 0): thin-walled transmission.
    pub thin: bool,
    /// How the diffuse base is weighted under the specular layer (not a
    /// glTF parameter: the renderer's setting, applied by
    /// [`Scene::set_layering`]).
    pub layering: Layering,
    /// Multiple-scattering energy compensation of the metal's and the layer's GGX lobes
    /// (the renderer's setting, applied by [`Scene::set_multiscatter`]).
    pub multiscatter: bool,
}

impl Default for Pbr {
    /// The glTF defaults (a white metal, roughness 1, as the spec's
    /// pbrMetallicRoughness defaults say).
    fn default() -> Self {
        Pbr {
            base_color: Rgb::WHITE,
            metallic: 1.0,
            roughness: 1.0,
            ior: 1.5,
            specular: 1.0,
            specular_color: Rgb::WHITE,
            transmission: 0.0,
            thin: true,
            layering: Layering::default(),
            multiscatter: false,
        }
    }
}

impl Pbr {
    /// GGX α = roughness² (spec appendix B).
    pub fn alpha(&self) -> f32 {
        let r = self.roughness.clamp(0.0, 1.0);
        r * r
    }
    pub fn is_smooth(&self) -> bool {
        self.alpha() < SMOOTH_ALPHA
    }
    /// Weight of the diffuse base: (1 − metallic)(1 − transmission).
    pub fn diffuse_weight(&self) -> f32 {
        (1.0 - self.metallic.clamp(0.0, 1.0)) * (1.0 - self.transmission.clamp(0.0, 1.0))
    }
}

impl MaterialKind {
    /// Every lobe is a delta distribution (an "S" vertex in Heckbert's
    /// notation): no light sampling, no connection.
    pub fn is_specular(&self) -> bool {
        match self {
            MaterialKind::Diffuse { .. } => false,
            MaterialKind::Mirror { .. } | MaterialKind::Glass { .. } => true,
            MaterialKind::Pbr(p) => p.is_smooth() && p.diffuse_weight() == 0.0,
        }
    }
    /// Some lobe is a delta distribution (a smooth metal, glass or the
    /// specular layer of a smooth plastic): a path may take an "S" vertex
    /// here even when the material also has a diffuse lobe.
    pub fn has_delta_lobe(&self) -> bool {
        match self {
            MaterialKind::Diffuse { .. } => false,
            MaterialKind::Mirror { .. } | MaterialKind::Glass { .. } => true,
            MaterialKind::Pbr(p) => p.is_smooth(),
        }
    }
    /// Some lobe is glossy: a non-delta lobe that is not Lambertian, whose
    /// value depends on both directions (a rough metal, plastic or glass).
    pub fn is_glossy(&self) -> bool {
        matches!(self, MaterialKind::Pbr(p) if !p.is_smooth())
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub kind: MaterialKind,
    /// Emitted radiance (emissiveFactor × emissiveStrength); black if none.
    pub emission: Rgb,
    /// Emit on both faces (`doubleSided: true`); otherwise only on the side
    /// the geometric normal (counter-clockwise winding) faces.
    pub double_sided: bool,
}

impl Material {
    pub fn is_emissive(&self) -> bool {
        !self.emission.is_black()
    }
    pub fn diffuse(name: &str, albedo: Rgb) -> Self {
        Material { name: name.into(), kind: MaterialKind::Diffuse { albedo }, emission: Rgb::BLACK, double_sided: false }
    }
    pub fn emitter(name: &str, radiance: Rgb) -> Self {
        Material {
            name: name.into(),
            kind: MaterialKind::Diffuse { albedo: Rgb::BLACK },
            emission: radiance,
            double_sided: false,
        }
    }
}

/// A triangle mesh in object space with one material (one glTF primitive).
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub name: String,
    pub positions: Vec<Vec3>,
    /// Per-vertex shading normals, if the file gave them.
    pub normals: Option<Vec<Vec3>>,
    pub triangles: Vec<[u32; 3]>,
    pub material: u32,
    /// Per-vertex texture coordinates, `uvs[n]` = `TEXCOORD_n` (glTF's
    /// convention: (0, 0) the image's top-left, v down). Empty for an
    /// untextured mesh.
    pub uvs: Vec<Vec<[f32; 2]>>,
    /// Tangent frames per triangle corner (xyz: object-space tangent, w:
    /// ±1, bitangent = w · normal × tangent, glTF's `TANGENT`), from the
    /// file or MikkTSpace; only for meshes whose material has a normal map.
    pub tangents: Option<Vec<[[f32; 4]; 3]>>,
}

/// A mesh placed in the world.
#[derive(Clone, Debug)]
pub struct Instance {
    pub name: String,
    pub mesh: u32,
    pub transform: AnimatedTransform,
}

/// Pinhole perspective camera looking down its node's −Z with +Y up.
#[derive(Clone, Debug)]
pub struct Camera {
    pub name: String,
    /// Vertical field of view, radians.
    pub yfov: f32,
    pub transform: AnimatedTransform,
}

/// The optional root `extras` of the file (conventions.md, "Render hints").
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RenderHints {
    pub fps: Option<f32>,
    pub frames: Option<u32>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub shutter: Option<f32>,
}

#[derive(Clone, Debug)]
pub struct Scene {
    /// Where it came from (for messages and `render.json`).
    pub source: PathBuf,
    pub meshes: Vec<Mesh>,
    pub materials: Vec<Material>,
    pub instances: Vec<Instance>,
    pub camera: Camera,
    pub hints: RenderHints,
    /// The chosen camera's `aspectRatio` (width / height), if the file gives
    /// a valid one: the image's shape when no resolution is asked for.
    pub aspect_ratio: Option<f32>,
    /// Punctual lights placed by the rendered scene's nodes.
    pub lights: Vec<PunctualLight>,
    /// How the lights' photometric numbers become radiometric ones: the
    /// file's `light_units` hint, else Blender's convention; the renderer
    /// replaces it with the setting in force (`RenderSettings::light_units`).
    pub light_units: LightUnits,
    /// How glass without `KHR_materials_volume` is read in `materials`
    /// (the loader's reading is [`GlassMode::Auto`]); the renderer applies
    /// the setting in force (`RenderSettings::glass`) with
    /// [`Scene::set_glass_mode`].
    pub glass_mode: GlassMode,
    /// The base weighting of `materials`' glTF dielectrics (the loader's is
    /// [`Layering::Cycles`]); the renderer applies the setting in force
    /// (`RenderSettings::layering`) with [`Scene::set_layering`].
    pub layering: Layering,
    /// Whether `materials`' metals and dielectric layers are compensated for multiple scattering
    /// (the loader's: no); the renderer applies `RenderSettings::multiscatter`.
    pub multiscatter: bool,
    /// The materials whose solidity the file leaves open, with the
    /// loader's finding for each ([`crate::glass`]).
    pub glass: Vec<GlassDecision>,
    /// Latest key time of any animation channel (0 for a static scene); the
    /// default frame count covers [0, end].
    pub animation_end: f32,
    /// One line per thing approximated or skipped (the loader's warnings).
    pub warnings: Vec<String>,
    /// Decoded images and each material's textures (crate::texture);
    /// empty when nothing is textured.
    pub textures: SceneTextures,
}

impl Scene {
    pub fn material_of(&self, instance: u32) -> &Material {
        let mesh = &self.meshes[self.instances[instance as usize].mesh as usize];
        &self.materials[mesh.material as usize]
    }
    /// Whether anything emits: an emissive material on a rendered mesh or a
    /// punctual light that is not black. A scene without is refused (it
    /// would render black).
    pub fn has_emitter(&self) -> bool {
        (0..self.instances.len()).any(|i| self.material_of(i as u32).is_emissive())
            || self.lights.iter().any(|l| !l.intensity.is_black())
    }
    pub fn triangle_count(&self) -> usize {
        self.instances.iter().map(|i| self.meshes[i.mesh as usize].triangles.len()).sum()
    }
}
