//! The in-memory scene: what the loader produces and everything above reads.
//!
//! Meshes are stored once in object space; instances place them in the world
//! through an [`AnimatedTransform`] that is exact at any time (conventions.md,
//! "Animation"). Lights are not a separate list: an emissive material makes
//! every triangle of every instance that uses it an area light.

use std::path::PathBuf;
use sweep_math::{AnimatedTransform, Rgb, Vec3};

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
}

impl MaterialKind {
    /// Delta-distribution BSDF (an "S" vertex in Heckbert's notation).
    pub fn is_specular(&self) -> bool {
        !matches!(self, MaterialKind::Diffuse { .. })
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
    /// Latest key time of any animation channel (0 for a static scene); the
    /// default frame count covers [0, end].
    pub animation_end: f32,
    /// One line per thing approximated or skipped (the loader's warnings).
    pub warnings: Vec<String>,
}

impl Scene {
    pub fn material_of(&self, instance: u32) -> &Material {
        let mesh = &self.meshes[self.instances[instance as usize].mesh as usize];
        &self.materials[mesh.material as usize]
    }
    pub fn triangle_count(&self) -> usize {
        self.instances.iter().map(|i| self.meshes[i.mesh as usize].triangles.len()).sum()
    }
}
