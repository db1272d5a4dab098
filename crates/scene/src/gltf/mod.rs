//! glTF 2.0 loader: one `.gltf` (with external `.bin` files and/or base64
//! data URIs) or one `.glb` file → [`Scene`] (conventions.md, "Scenes: glTF 2.0").
//!
//! The `gltf` crate parses and validates the JSON; everything that touches
//! binary data (GLB framing, buffers, accessors) is read here with explicit
//! bounds checks, so a damaged file gives a [`SceneError`] or a warning,
//! never a panic and never a NaN in the scene.
//!
//! Choices where the conventions are silent:
//!
//! * **Default material.** A primitive without a material gets
//!   [`default_material`]: Lambertian, albedo 0.8 grey, no emission, and no
//!   warning (glTF's own default, a rough white metal, is "in between").
//! * **Materials.** Every glTF material becomes the glTF 2.0
//!   metallic-roughness BRDF ([`crate::Pbr`]: base colour, metallic,
//!   roughness, `KHR_materials_ior`, `_specular`, `_transmission`, thin
//!   when `KHR_materials_volume` gives thickness 0, solid when positive,
//!   and without it solid on a closed mesh and thin on an open one
//!   ([`crate::glass`]; one variant per reading), or Lambert,
//!   mirror or smooth glass where it is exactly that BSDF
//!   (`material::exact_kind`: e.g. Lambert needs `specularFactor` 0, since a
//!   plain dielectric keeps its 4% specular layer). What is still
//!   approximated gets one warning per material listing every value
//!   changed: factors outside their range (clamped), `alphaMode` BLEND
//!   (opaque; MASK is honoured: `Scene::is_present`), volume attenuation, an invalid `ior` (neither 0 nor ≥ 1:
//!   1.5 is used), `KHR_materials_specular` on the transmissive part.
//! * **Textures** ([`images`], `crate::texture`, `crate::shade`):
//!   `baseColorTexture`, `metallicRoughnessTexture`, `emissiveTexture` and
//!   `normalTexture` multiply their factors, each through its sampler (wrap
//!   modes, nearest or bilinear, no mipmaps), its `texCoord` and
//!   `KHR_texture_transform`; images come from buffer views, data URIs or
//!   files relative to the scene, PNG or JPEG, decoded once (an image that
//!   cannot be read is an error). Normal maps use `TANGENT`, else
//!   MikkTSpace tangents (`crate::tangents`). `transmissionTexture` is
//!   ignored with a warning; occlusion textures are ignored silently (they
//!   mean nothing to a path tracer); a texture whose only source is an
//!   image-format extension (WebP, KTX2, …) is ignored with a note.
//! * **Materials list.** `Scene::materials` holds only the materials used by
//!   renderable primitives, in first-use order (plus the default material if
//!   needed), so unused materials produce no warnings.
//! * **Names.** A mesh is named after its glTF mesh (`mesh<i>` if unnamed),
//!   with `/<primitive>` appended when the glTF mesh has several primitives;
//!   an instance likewise after its node. The camera is named after the glTF
//!   camera, else its node.
//! * **Animation.** Only channels that target nodes of the rendered scene are
//!   read and validated; `animation_end` is the latest key time among them (0
//!   if none). Rotation keys are renormalised (a zero quaternion is an error);
//!   cubic-spline tangents are left alone. Channels on morph-target weights and
//!   on unknown properties are ignored with one warning each kind.
//! * **Hierarchy.** A cycle is an error; a node reached a second time (glTF
//!   nodes have one parent) is used at its first occurrence only, with a warning.
//! * **Geometry.** `POSITION` accessors without `min`/`max` are accepted.
//!   Quantised (integer) positions and normals are dequantised per
//!   `KHR_mesh_quantization`. Vertices with non-finite positions are removed
//!   (the remaining ones are re-indexed). A `NORMAL` attribute with a
//!   non-finite or zero normal on a used vertex, or with the wrong count, is
//!   dropped for that primitive (geometric normals are used) and noted in the
//!   primitive's warning. Trailing indices that do not make a triangle are
//!   ignored and noted there too. Skins and morph targets are ignored with a
//!   warning (the mesh is drawn in its bind/base shape).
//! * **Extensions.** `KHR_materials_transmission`, `_ior`, `_volume`,
//!   `_emissive_strength`, `_specular`, `KHR_mesh_quantization` and
//!   `KHR_lights_punctual` (see [`lights`]) and `KHR_texture_transform` are
//!   understood; image-format extensions (`EXT_texture_webp`, …) are
//!   accepted (their textures ignored with a note); any other extension in
//!   `extensionsUsed` gives one warning. An extension in `extensionsRequired`
//!   that is neither understood nor texture-only is an error.
//! * **Render hints.** Keys of the root `extras` and then of the scene's
//!   `extras` (which win). `fps` must be a positive number, `frames`, `width`
//!   and `height` positive integers, `shutter` a non-negative number,
//!   `light_units` `"blender"` or `"literal"` ([`crate::LightUnits`]);
//!   anything else gives one warning per key and is ignored.
//! * **Cameras.** The first perspective camera in depth-first scene order
//!   (a node before its children) is used; its `yfov` must lie in (0, π).
//!   Orthographic cameras are ignored with a warning when a perspective one
//!   exists, and are an error otherwise. A positive finite `aspectRatio`
//!   is kept in `Scene::aspect_ratio` (the image's shape when no resolution
//!   is asked for; an invalid one is ignored with a warning); `znear` and
//!   `zfar` are ignored (a path tracer clips nothing).
//!
//! The loader is split along the file's structure: [`container`] (JSON/GLB
//! framing, buffers, the files a scene depends on), [`hints`], [`animation`]
//! (channels and node motion), [`camera`], [`lights`], [`mesh`],
//! [`accessor`] (typed reads of binary data) and [`material`].

mod accessor;
mod animation;
mod camera;
mod container;
mod hints;
mod images;
mod lights;
mod material;
mod mesh;

use std::borrow::Cow;
use std::collections::{HashMap, HashSet};
use std::path::Path;

use ::gltf::json;
use serde_json::Value;
use sweep_math::{NodeMotion, Rgb};

use crate::error::SceneError;
use crate::glass::{GlassDecision, GlassMode};
use crate::model::{Camera, Instance, Material, Mesh, Scene};
use crate::punctual::PunctualLight;
use crate::texture::{MaterialTextures, SceneTextures};

pub use container::{SceneFile, percent_decode, scene_files};
use animation::{ChannelRef, Prop};
use container::{load_buffers, split_glb, trim_json, validate};

/// Albedo of [`default_material`].
pub const DEFAULT_ALBEDO: f32 = 0.8;

/// What a primitive without a material renders with: Lambertian, albedo
/// [`DEFAULT_ALBEDO`] grey, not emissive, one-sided.
pub fn default_material() -> Material {
    Material::diffuse("default", Rgb::splat(DEFAULT_ALBEDO))
}

/// Extensions whose content the loader understands fully (or approximates
/// with a per-material warning).
const UNDERSTOOD_EXTENSIONS: &[&str] = &[
    "KHR_materials_transmission",
    "KHR_materials_ior",
    "KHR_materials_volume",
    "KHR_materials_emissive_strength",
    "KHR_materials_specular",
    "KHR_mesh_quantization",
    "KHR_lights_punctual",
    "KHR_texture_transform",
];

/// Image-format extensions: a texture whose only source is one of them is
/// ignored with a per-material warning (its factors alone are used).
const TEXTURE_EXTENSIONS: &[&str] = &[
    "KHR_texture_basisu",
    "EXT_texture_webp",
    "EXT_texture_avif",
    "MSFT_texture_dds",
];

/// Load a glTF 2.0 scene (`.gltf` or `.glb`).
///
/// The default scene (or scene 0) is walked depth-first; every mesh primitive
/// becomes a [`Mesh`] (stored once however many nodes use it) and every
/// (node, primitive) pair an [`Instance`] whose transform chains the
/// [`NodeMotion`]s of the node's ancestors, root first. See the module docs
/// for what is approximated; each approximation adds one line to
/// [`Scene::warnings`] (the binary prints them once, after a successful load).
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Read { path: path.to_path_buf(), source })?;
    let malformed = |message: String| SceneError::Malformed { path: path.to_path_buf(), message };

    let (json_bytes, blob) = if bytes.starts_with(b"glTF") {
        let (j, b) = split_glb(&bytes).map_err(|m| malformed(format!("GLB container: {m}")))?;
        (j, b)
    } else {
        (&bytes[..], None)
    };
    let json_bytes = trim_json(json_bytes);

    let raw: Value = serde_json::from_slice(json_bytes).map_err(|e| malformed(e.to_string()))?;
    let root: json::Root = json::deserialize::from_slice(json_bytes).map_err(|e| malformed(e.to_string()))?;
    validate(&root).map_err(malformed)?;

    for ext in &root.extensions_required {
        if !UNDERSTOOD_EXTENSIONS.contains(&ext.as_str()) && !TEXTURE_EXTENSIONS.contains(&ext.as_str()) {
            return Err(SceneError::UnsupportedExtension { path: path.to_path_buf(), extension: ext.clone() });
        }
    }

    let buffers = load_buffers(path, &root, blob)?;

    let loader = Loader {
        path,
        root: &root,
        raw: &raw,
        buffers,
        warnings: Vec::new(),
        meshes: Vec::new(),
        materials: Vec::new(),
        instances: Vec::new(),
        material_map: HashMap::new(),
        undecided: HashMap::new(),
        glass: Vec::new(),
        primitive_map: HashMap::new(),
        channels: HashMap::new(),
        motions: vec![None; root.nodes.len()],
        animation_end: 0.0,
        skipped: Vec::new(),
        morph_warned: HashSet::new(),
        light_defs: Vec::new(),
        lights: Vec::new(),
        aspect_ratio: None,
        textures: SceneTextures::default(),
        image_cache: HashMap::new(),
        mat_textures: HashMap::new(),
    };
    loader.run()
}

/// `kind index ('name')`, or `kind index` when unnamed.
fn label(kind: &str, index: usize, name: Option<&str>) -> String {
    match name {
        Some(n) if !n.is_empty() => format!("{kind} {index} ('{n}')"),
        _ => format!("{kind} {index}"),
    }
}

fn plural(n: usize, word: &str) -> String {
    if n == 1 { format!("{n} {word}") } else { format!("{n} {word}s") }
}

struct Loader<'a> {
    path: &'a Path,
    root: &'a json::Root,
    raw: &'a Value,
    buffers: Vec<Cow<'a, [u8]>>,
    warnings: Vec<String>,
    meshes: Vec<Mesh>,
    materials: Vec<Material>,
    instances: Vec<Instance>,
    /// (glTF material index (None = default material), closed mesh for an
    /// undecided glass variant, else None) → index in `materials`.
    material_map: HashMap<(Option<usize>, Option<bool>), u32>,
    /// Undecided glass materials as converted, before the thin flag is set
    /// per variant (material.rs).
    undecided: HashMap<usize, Material>,
    /// One entry per undecided glass variant (crate::glass).
    glass: Vec<GlassDecision>,
    /// (glTF mesh, primitive) → index in `meshes`, or None when skipped.
    primitive_map: HashMap<(usize, usize), Option<u32>>,
    /// The channel that wins for each (node, property).
    channels: HashMap<(usize, Prop), ChannelRef>,
    motions: Vec<Option<NodeMotion>>,
    animation_end: f32,
    /// Why primitives were skipped (for the no-geometry error).
    skipped: Vec<String>,
    morph_warned: HashSet<usize>,
    /// The file's light definitions (None: dropped with a warning).
    light_defs: Vec<Option<lights::LightDef>>,
    lights: Vec<PunctualLight>,
    /// The chosen camera's valid `aspectRatio`.
    aspect_ratio: Option<f32>,
    /// Decoded images and the textures of `materials` (same indices).
    textures: SceneTextures,
    /// (glTF image, decoded as sRGB colour) → index in `textures.images`.
    image_cache: HashMap<(usize, bool), u32>,
    /// The textures of each converted glTF material that has some.
    mat_textures: HashMap<usize, MaterialTextures>,
}

impl<'a> Loader<'a> {
    fn warn(&mut self, msg: String) {
        self.warnings.push(msg);
    }

    fn malformed(&self, message: String) -> SceneError {
        SceneError::Malformed { path: self.path.to_path_buf(), message }
    }

    fn node_label(&self, n: usize) -> String {
        label("node", n, self.root.nodes.get(n).and_then(|x| x.name.as_deref()))
    }

    fn mesh_label(&self, m: usize) -> String {
        label("mesh", m, self.root.meshes.get(m).and_then(|x| x.name.as_deref()))
    }

    fn run(mut self) -> Result<Scene, SceneError> {
        let root = self.root;
        self.warn_extensions();

        let scene_index = match root.scene {
            Some(s) => s.value(),
            None if !root.scenes.is_empty() => 0,
            None => return Err(SceneError::NoScene { path: self.path.to_path_buf() }),
        };
        let scene = root.scenes.get(scene_index).ok_or_else(|| self.malformed(format!("scene {scene_index} does not exist")))?;
        let scene_label = label("scene", scene_index, scene.name.as_deref());

        let hints = self.read_hints(scene_index);
        let light_units = self.read_light_units(scene_index);
        self.read_light_defs();
        self.collect_channels()?;

        // Depth-first, pre-order walk with an explicit stack (no recursion
        // limit on deep hierarchies).
        let mut stack: Vec<(usize, usize)> = scene.nodes.iter().rev().map(|n| (n.value(), 0)).collect();
        let mut path_nodes: Vec<usize> = Vec::new();
        let mut chain: Vec<NodeMotion> = Vec::new();
        let mut on_path = vec![false; root.nodes.len()];
        let mut visited = vec![false; root.nodes.len()];
        let mut camera: Option<Camera> = None;
        let mut orthographic: Vec<String> = Vec::new();

        while let Some((n, depth)) = stack.pop() {
            while path_nodes.len() > depth {
                if let Some(p) = path_nodes.pop() {
                    on_path[p] = false;
                }
                chain.pop();
            }
            let node = root.nodes.get(n).ok_or_else(|| self.malformed(format!("node {n} does not exist")))?;
            if on_path[n] {
                return Err(SceneError::Node {
                    path: self.path.to_path_buf(),
                    node: self.node_label(n),
                    problem: "is its own ancestor (cycle in the node hierarchy)".into(),
                });
            }
            if visited[n] {
                let msg = format!(
                    "{} is reached more than once in the node hierarchy (glTF nodes have one parent): only its first occurrence is used",
                    self.node_label(n)
                );
                self.warn(msg);
                continue;
            }
            visited[n] = true;
            let motion = self.node_motion(n)?;
            path_nodes.push(n);
            on_path[n] = true;
            chain.push(motion);

            if let Some(c) = node.camera {
                self.visit_camera(n, c.value(), &chain, &mut camera, &mut orthographic)?;
            }
            self.visit_light(n, &chain)?;
            if let Some(m) = node.mesh {
                self.visit_mesh(n, m.value(), &chain)?;
            }
            if let Some(children) = &node.children {
                for c in children.iter().rev() {
                    stack.push((c.value(), depth + 1));
                }
            }
        }

        if self.instances.is_empty() {
            let detail = match self.skipped.first() {
                None => "no node in it has a mesh".to_string(),
                Some(first) => format!(
                    "every primitive was skipped ({}); the first: {first}",
                    plural(self.skipped.len(), "primitive")
                ),
            };
            return Err(SceneError::NoGeometry { path: self.path.to_path_buf(), scene: scene_label, detail });
        }
        let camera = match camera {
            Some(c) => {
                for o in std::mem::take(&mut orthographic) {
                    self.warn(format!("the camera on {o} is orthographic, which is not supported: ignored"));
                }
                c
            }
            None => {
                return Err(match orthographic.into_iter().next() {
                    Some(node) => SceneError::OrthographicCamera { path: self.path.to_path_buf(), node, scene: scene_label },
                    None => SceneError::NoCamera { path: self.path.to_path_buf(), scene: scene_label },
                });
            }
        };

        Ok(Scene {
            source: self.path.to_path_buf(),
            meshes: self.meshes,
            materials: self.materials,
            instances: self.instances,
            camera,
            hints,
            aspect_ratio: self.aspect_ratio,
            lights: self.lights,
            light_units,
            glass_mode: GlassMode::Auto,
            layering: crate::Layering::Cycles,
            multiscatter: false,
            glass: self.glass,
            animation_end: self.animation_end,
            warnings: self.warnings,
            textures: self.textures,
        })
    }

    fn warn_extensions(&mut self) {
        let root = self.root;
        for ext in &root.extensions_used {
            if UNDERSTOOD_EXTENSIONS.contains(&ext.as_str()) || TEXTURE_EXTENSIONS.contains(&ext.as_str()) {
                continue;
            }
            self.warn(format!("extension '{ext}' is not supported: ignored"));
        }
    }
}
