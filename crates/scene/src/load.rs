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
//! * **Nearest kind.** A material that is not exactly one of the table's cases
//!   becomes glass when `transmissionFactor ≥ 0.5`, else a mirror when
//!   `metallicFactor ≥ 0.5`, else diffuse; one warning per material lists
//!   every value that was snapped (so a plain glTF material with only a
//!   `baseColorFactor`, metallic 1 roughness 1 by glTF's defaults, becomes a
//!   mirror with a warning). Colour factors outside [0,1], `alphaMode`
//!   MASK/BLEND, volume attenuation, an invalid `ior` (< 1: 1.5 is used) and
//!   a `KHR_materials_specular` that changes anything are listed in the same
//!   warning. Textures are not supported yet: one further warning per material
//!   lists the ignored textures (occlusion textures are ignored silently: they
//!   mean nothing to a path tracer).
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
//!   `_emissive_strength`, `_specular` and `KHR_mesh_quantization` are
//!   understood; texture-only extensions (`KHR_texture_transform`, …) are
//!   covered by the per-material texture warning; any other extension in
//!   `extensionsUsed` gives one warning. An extension in `extensionsRequired`
//!   that is neither understood nor texture-only is an error.
//! * **Render hints.** Keys of the root `extras` and then of the scene's
//!   `extras` (which win). `fps` must be a positive number, `frames`, `width`
//!   and `height` positive integers, `shutter` a non-negative number;
//!   anything else gives one warning per key and is ignored.
//! * **Cameras.** The first perspective camera in depth-first scene order
//!   (a node before its children) is used; its `yfov` must lie in (0, π).
//!   Orthographic cameras are ignored with a warning when a perspective one
//!   exists, and are an error otherwise. `aspectRatio`, `znear`, `zfar` are
//!   ignored (the image size decides the aspect).

use std::borrow::Cow;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use glam::{Affine3A, Mat4, Quat, Vec3};
use gltf::json;
use gltf::json::validation::{Checked, Validate};
use serde_json::Value;
use sweep_math::anim::TrackError;
use sweep_math::{AnimatedTransform, Interpolation, NodeMotion, Rgb, Track, Trs};

use crate::error::SceneError;
use crate::model::{Camera, Instance, Material, MaterialKind, Mesh, RenderHints, Scene};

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
];

/// Extensions that only affect textures, which are ignored as a whole (with a
/// per-material warning) until texture support lands.
const TEXTURE_EXTENSIONS: &[&str] = &[
    "KHR_texture_transform",
    "KHR_texture_basisu",
    "EXT_texture_webp",
    "EXT_texture_avif",
    "MSFT_texture_dds",
];

/// Upper bound on the number of components one accessor may produce without
/// backing data (a sparse accessor without `bufferView`), so a hostile
/// `count` cannot exhaust memory.
const MAX_UNBACKED_COMPONENTS: usize = 1 << 28;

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
        primitive_map: HashMap::new(),
        channels: HashMap::new(),
        motions: vec![None; root.nodes.len()],
        animation_end: 0.0,
        skipped: Vec::new(),
        morph_warned: HashSet::new(),
    };
    loader.run()
}

/// Run gltf-json's validation, tolerating what the loader handles itself:
/// `extensionsRequired` (checked against our own list) and a `POSITION`
/// accessor without `min`/`max` (bounds are computed from the data).
fn validate(root: &json::Root) -> Result<(), String> {
    // gltf-json's primitive hook indexes `accessors[POSITION]` unchecked.
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let pos = prim.attributes.get(&Checked::Valid(json::mesh::Semantic::Positions));
            if pos.is_some_and(|a| a.value() >= root.accessors.len()) {
                return Err(format!("meshes[{m}].primitives[{p}].attributes[\"POSITION\"]: Index out of bounds"));
            }
        }
    }
    let mut errors: Vec<String> = Vec::new();
    root.validate(root, json::Path::new, &mut |p: &dyn Fn() -> json::Path, e: json::validation::Error| {
        let p = p().0;
        let tolerated = p.starts_with("extensionsRequired")
            || p.ends_with("[\"POSITION\"].min")
            || p.ends_with("[\"POSITION\"].max");
        if !tolerated {
            errors.push(format!("{p}: {e}"));
        }
    });
    if errors.is_empty() {
        return Ok(());
    }
    let n = errors.len();
    let mut msg = errors.into_iter().take(5).collect::<Vec<_>>().join("; ");
    if n > 5 {
        msg.push_str(&format!("; and {} more", n - 5));
    }
    Err(msg)
}

/// Strip a UTF-8 byte-order mark and trailing padding (spaces, NULs) that
/// some writers leave after the JSON.
fn trim_json(b: &[u8]) -> &[u8] {
    let b = b.strip_prefix(&[0xEF, 0xBB, 0xBF]).unwrap_or(b);
    let end = b.iter().rposition(|&c| !matches!(c, 0 | b' ' | b'\t' | b'\n' | b'\r')).map_or(0, |i| i + 1);
    &b[..end]
}

/// Split a GLB container into its JSON chunk and optional BIN chunk.
fn split_glb(data: &[u8]) -> Result<(&[u8], Option<&[u8]>), String> {
    let u32_at = |at: usize| -> Option<u32> {
        let b: [u8; 4] = data.get(at..at.checked_add(4)?)?.try_into().ok()?;
        Some(u32::from_le_bytes(b))
    };
    let version = u32_at(4).ok_or("truncated header")?;
    if version != 2 {
        return Err(format!("version {version} is not supported (only glTF 2.0)"));
    }
    let length = u32_at(8).ok_or("truncated header")? as usize;
    if length > data.len() {
        return Err(format!("header gives a length of {length} bytes, but the file has only {}", data.len()));
    }
    if length < 12 {
        return Err(format!("header gives a length of {length} bytes, less than the header itself"));
    }
    let data = &data[..length];
    const JSON: u32 = 0x4E4F_534A;
    const BIN: u32 = 0x004E_4942;
    let (mut json, mut bin) = (None, None);
    let mut at = 12usize;
    while at + 8 <= data.len() {
        let (Some(len), Some(ty)) = (u32_at(at), u32_at(at + 4)) else { break };
        let start = at + 8;
        let chunk = start
            .checked_add(len as usize)
            .and_then(|end| data.get(start..end))
            .ok_or_else(|| format!("chunk at byte {at} ({len} bytes) runs past the end of the file"))?;
        match ty {
            JSON if json.is_none() => json = Some(chunk),
            BIN if bin.is_none() => bin = Some(chunk),
            _ => {} // unknown chunk types are to be ignored
        }
        at = (start + chunk.len() + 3) & !3;
    }
    let json = json.ok_or("no JSON chunk")?;
    Ok((json, bin))
}

/// Read every buffer: the GLB BIN chunk, an external file relative to the
/// scene file, or a base64 data URI; each must hold at least `byteLength` bytes.
fn load_buffers<'b>(
    path: &Path,
    root: &json::Root,
    blob: Option<&'b [u8]>,
) -> Result<Vec<Cow<'b, [u8]>>, SceneError> {
    let base = path.parent().unwrap_or_else(|| Path::new(""));
    let mut blob = blob;
    let mut out = Vec::with_capacity(root.buffers.len());
    for (index, buffer) in root.buffers.iter().enumerate() {
        let err = |location: &str, problem: String| SceneError::Buffer {
            path: path.to_path_buf(),
            index,
            location: location.to_string(),
            problem,
        };
        let (location, data): (String, Cow<'b, [u8]>) = match buffer.uri.as_deref() {
            None => {
                let location = "(GLB BIN chunk)".to_string();
                match blob.take() {
                    Some(b) => (location, Cow::Borrowed(b)),
                    None => return Err(err(&location, "is missing: the buffer has no uri and the file has no GLB BIN chunk left".into())),
                }
            }
            Some(uri) if uri.starts_with("data:") => {
                let location = "(data URI)".to_string();
                let rest = &uri[5..];
                let Some((_, payload)) = rest.split_once(";base64,") else {
                    return Err(err(&location, "is a data URI that is not base64-encoded, which is not supported".into()));
                };
                match decode_base64(payload) {
                    Some(d) => (location, Cow::Owned(d)),
                    None => return Err(err(&location, "has a data URI whose base64 payload is invalid".into())),
                }
            }
            Some(uri) => {
                let location = format!("('{uri}')");
                let file = if let Some(rest) = uri.strip_prefix("file://").or_else(|| uri.strip_prefix("file:")) {
                    PathBuf::from(percent_decode(rest))
                } else if uri.contains(':') {
                    return Err(err(&location, "uses a URI scheme that is not supported (only relative paths, file: and data:)".into()));
                } else {
                    base.join(percent_decode(uri))
                };
                match std::fs::read(&file) {
                    Ok(d) => (location, Cow::Owned(d)),
                    Err(e) => return Err(err(&location, format!("could not be read: {e}"))),
                }
            }
        };
        let need = buffer.byte_length.0;
        if (data.len() as u64) < need {
            return Err(err(&location, format!("is {} bytes long, but its byteLength is {need}", data.len())));
        }
        out.push(data);
    }
    Ok(out)
}

/// Standard (and URL-safe) base64, padding optional, whitespace ignored.
fn decode_base64(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() / 4 * 3 + 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            b'=' => break,
            b' ' | b'\n' | b'\r' | b'\t' => continue,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

/// Decode `%XX` escapes of a relative URI (malformed escapes are kept as
/// they are). Public so that whoever resolves a scene's files (the
/// coordinator's scene bundle) names exactly the files the loader reads.
pub fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = b.get(i + 1..i + 3).and_then(|h| std::str::from_utf8(h).ok());
            if let Some(v) = hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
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

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Prop {
    Translation,
    Rotation,
    Scale,
}

impl Prop {
    fn name(self) -> &'static str {
        match self {
            Prop::Translation => "translation",
            Prop::Rotation => "rotation",
            Prop::Scale => "scale",
        }
    }
}

/// One animation channel, by index.
#[derive(Clone, Copy, Debug)]
struct ChannelRef {
    animation: usize,
    channel: usize,
    sampler: usize,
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
    /// glTF material index (None = default material) → index in `materials`.
    material_map: HashMap<Option<usize>, u32>,
    /// (glTF mesh, primitive) → index in `meshes`, or None when skipped.
    primitive_map: HashMap<(usize, usize), Option<u32>>,
    /// The channel that wins for each (node, property).
    channels: HashMap<(usize, Prop), ChannelRef>,
    motions: Vec<Option<NodeMotion>>,
    animation_end: f32,
    /// Why primitives were skipped (for the no-geometry error).
    skipped: Vec<String>,
    morph_warned: HashSet<usize>,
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
            animation_end: self.animation_end,
            warnings: self.warnings,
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

    // ---------------------------------------------------------------- hints

    fn read_hints(&mut self, scene_index: usize) -> RenderHints {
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

    // ------------------------------------------------------------ animation

    /// Index every animation channel by (node, property); a later channel on
    /// the same pair replaces an earlier one.
    fn collect_channels(&mut self) -> Result<(), SceneError> {
        let root = self.root;
        let mut weights = 0usize;
        let mut unknown = 0usize;
        for (a, anim) in root.animations.iter().enumerate() {
            for (c, ch) in anim.channels.iter().enumerate() {
                let node = ch.target.node.value();
                if node >= root.nodes.len() {
                    return Err(self.malformed(format!(
                        "animations[{a}].channels[{c}].target.node: node {node} does not exist"
                    )));
                }
                let sampler = ch.sampler.value();
                if sampler >= anim.samplers.len() {
                    return Err(self.malformed(format!(
                        "animations[{a}].channels[{c}].sampler: sampler {sampler} does not exist"
                    )));
                }
                let prop = match ch.target.path {
                    Checked::Valid(json::animation::Property::Translation) => Prop::Translation,
                    Checked::Valid(json::animation::Property::Rotation) => Prop::Rotation,
                    Checked::Valid(json::animation::Property::Scale) => Prop::Scale,
                    Checked::Valid(json::animation::Property::MorphTargetWeights) => {
                        weights += 1;
                        continue;
                    }
                    Checked::Invalid => {
                        unknown += 1;
                        continue;
                    }
                };
                let new = ChannelRef { animation: a, channel: c, sampler };
                if let Some(old) = self.channels.insert((node, prop), new) {
                    let msg = format!(
                        "{} channel {c} replaces {} channel {} on {} {}",
                        label("animation", a, anim.name.as_deref()),
                        label("animation", old.animation, root.animations[old.animation].name.as_deref()),
                        old.channel,
                        self.node_label(node),
                        prop.name()
                    );
                    self.warn(msg);
                }
            }
        }
        if weights > 0 {
            self.warn(format!(
                "{} on morph target weights ignored (morph targets are not supported)",
                plural(weights, "animation channel")
            ));
        }
        if unknown > 0 {
            self.warn(format!("{} with an unknown target property ignored", plural(unknown, "animation channel")));
        }
        Ok(())
    }

    /// Key times, flat output components and interpolation of a channel's sampler.
    fn sampler_data(
        &self,
        cref: ChannelRef,
        want: json::accessor::Type,
        target: &str,
    ) -> Result<(Vec<f32>, Vec<f32>, Interpolation), SceneError> {
        let anim = &self.root.animations[cref.animation];
        let alabel = label("animation", cref.animation, anim.name.as_deref());
        let sampler = anim.samplers.get(cref.sampler).ok_or_else(|| {
            self.malformed(format!("{alabel} channel {}: sampler {} does not exist", cref.channel, cref.sampler))
        })?;
        let interpolation = match sampler.interpolation {
            Checked::Valid(json::animation::Interpolation::Linear) => Interpolation::Linear,
            Checked::Valid(json::animation::Interpolation::Step) => Interpolation::Step,
            Checked::Valid(json::animation::Interpolation::CubicSpline) => Interpolation::CubicSpline,
            Checked::Invalid => {
                return Err(self.malformed(format!("{alabel} sampler {}: unknown interpolation", cref.sampler)));
            }
        };
        let times = self.read_f32(
            sampler.input.value(),
            &format!("key times of {alabel} sampler {} for {target}", cref.sampler),
            json::accessor::Type::Scalar,
        )?;
        let values = self.read_f32(
            sampler.output.value(),
            &format!("key values of {alabel} sampler {} for {target}", cref.sampler),
            want,
        )?;
        Ok((times, values, interpolation))
    }

    fn animation_error(&self, cref: ChannelRef, target: &str, message: String) -> SceneError {
        let anim = &self.root.animations[cref.animation];
        SceneError::Animation {
            path: self.path.to_path_buf(),
            animation: label("animation", cref.animation, anim.name.as_deref()),
            channel: cref.channel,
            target: target.to_string(),
            message,
        }
    }

    fn vec3_track(&mut self, cref: ChannelRef, target: &str) -> Result<Track<Vec3>, SceneError> {
        let (times, flat, interp) = self.sampler_data(cref, json::accessor::Type::Vec3, target)?;
        let per_key = if interp == Interpolation::CubicSpline { 3 } else { 1 };
        let values: Vec<Vec3> = flat.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(self.animation_error(cref, target, TrackError::NonFinite { index: i / per_key }.to_string()));
        }
        let track = Track::new(times, values, interp).map_err(|e| self.animation_error(cref, target, e.to_string()))?;
        self.note_end(&track.times);
        Ok(track)
    }

    fn quat_track(&mut self, cref: ChannelRef, target: &str) -> Result<Track<Quat>, SceneError> {
        let (times, flat, interp) = self.sampler_data(cref, json::accessor::Type::Vec4, target)?;
        let cubic = interp == Interpolation::CubicSpline;
        let per_key = if cubic { 3 } else { 1 };
        let mut values: Vec<Quat> = flat.chunks_exact(4).map(|c| Quat::from_array([c[0], c[1], c[2], c[3]])).collect();
        for (i, q) in values.iter_mut().enumerate() {
            if !q.is_finite() {
                return Err(self.animation_error(cref, target, TrackError::NonFinite { index: i / per_key }.to_string()));
            }
            let is_value = !cubic || i % 3 == 1;
            if is_value {
                let len = q.length();
                if len.is_finite() && len > 1e-12 {
                    *q /= len;
                } else {
                    return Err(self.animation_error(
                        cref,
                        target,
                        format!("animation key {} is a zero quaternion, not a rotation", i / per_key),
                    ));
                }
            }
        }
        let track = Track::new(times, values, interp).map_err(|e| self.animation_error(cref, target, e.to_string()))?;
        self.note_end(&track.times);
        Ok(track)
    }

    fn note_end(&mut self, times: &[f32]) {
        if let Some(&t) = times.last() {
            self.animation_end = self.animation_end.max(t);
        }
    }

    // ---------------------------------------------------------------- nodes

    /// The node's rest transform plus its animation channels (cached).
    fn node_motion(&mut self, n: usize) -> Result<NodeMotion, SceneError> {
        if let Some(Some(m)) = self.motions.get(n) {
            return Ok(m.clone());
        }
        let root = self.root;
        let node = &root.nodes[n];
        let nlabel = self.node_label(n);
        let node_err = |problem: String| SceneError::Node { path: self.path.to_path_buf(), node: nlabel.clone(), problem };

        let tr = self.channels.get(&(n, Prop::Translation)).copied();
        let ro = self.channels.get(&(n, Prop::Rotation)).copied();
        let sc = self.channels.get(&(n, Prop::Scale)).copied();
        let animated = tr.is_some() || ro.is_some() || sc.is_some();

        let mut motion = if let Some(m) = node.matrix {
            if let Some(i) = m.iter().position(|x| !x.is_finite()) {
                return Err(node_err(format!("matrix element {i} is not finite")));
            }
            if m[3] != 0.0 || m[7] != 0.0 || m[11] != 0.0 || m[15] != 1.0 {
                let msg = format!("{nlabel}: matrix has a projective bottom row: treated as affine");
                self.warn(msg);
            }
            let affine = Affine3A::from_mat4(Mat4::from_cols_array(&m));
            let (s, r, t) = affine.to_scale_rotation_translation();
            let decomposed = s.is_finite() && r.is_finite() && t.is_finite();
            if animated && !decomposed {
                return Err(node_err(
                    "is animated, but its matrix cannot be decomposed into translation, rotation and scale".into(),
                ));
            }
            let rest = if decomposed { Trs { translation: t, rotation: r, scale: s } } else { Trs::default() };
            NodeMotion { rest_matrix: affine, rest, translation: None, rotation: None, scale: None }
        } else {
            let t = Vec3::from_array(node.translation.unwrap_or([0.0; 3]));
            let s = Vec3::from_array(node.scale.unwrap_or([1.0; 3]));
            let r = Quat::from_array(node.rotation.as_ref().map_or([0.0, 0.0, 0.0, 1.0], |q| q.0));
            if !t.is_finite() {
                return Err(node_err(format!("translation {:?} is not finite", t.to_array())));
            }
            if !s.is_finite() {
                return Err(node_err(format!("scale {:?} is not finite", s.to_array())));
            }
            if !r.is_finite() {
                return Err(node_err(format!("rotation {:?} is not finite", r.to_array())));
            }
            let len = r.length();
            if len.partial_cmp(&1e-12) != Some(std::cmp::Ordering::Greater) {
                return Err(node_err("rotation is a zero quaternion, not a rotation".into()));
            }
            NodeMotion::from_trs(Trs { translation: t, rotation: r / len, scale: s })
        };

        if let Some(c) = tr {
            motion.translation = Some(self.vec3_track(c, &format!("{nlabel} translation"))?);
        }
        if let Some(c) = ro {
            motion.rotation = Some(self.quat_track(c, &format!("{nlabel} rotation"))?);
        }
        if let Some(c) = sc {
            motion.scale = Some(self.vec3_track(c, &format!("{nlabel} scale"))?);
        }
        if node.skin.is_some() {
            self.warn(format!("{nlabel}: skin ignored (skinning is not supported): the mesh is drawn in its bind shape"));
        }
        self.motions[n] = Some(motion.clone());
        Ok(motion)
    }

    fn visit_camera(
        &mut self,
        n: usize,
        c: usize,
        chain: &[NodeMotion],
        camera: &mut Option<Camera>,
        orthographic: &mut Vec<String>,
    ) -> Result<(), SceneError> {
        let root = self.root;
        let cam = root.cameras.get(c).ok_or_else(|| self.malformed(format!("camera {c} does not exist")))?;
        let clabel = format!("{} on {}", label("camera", c, cam.name.as_deref()), self.node_label(n));
        let perspective = match (&cam.type_, &cam.perspective) {
            (Checked::Valid(json::camera::Type::Perspective), Some(p)) => p,
            (Checked::Valid(json::camera::Type::Orthographic), _) => {
                orthographic.push(self.node_label(n));
                return Ok(());
            }
            _ => return Err(self.malformed(format!("{clabel}: camera type and projection object do not match"))),
        };
        if camera.is_some() {
            return Ok(());
        }
        let yfov = perspective.yfov;
        if !(yfov.is_finite() && yfov > 0.0 && yfov < std::f32::consts::PI) {
            return Err(SceneError::Camera {
                path: self.path.to_path_buf(),
                camera: clabel,
                problem: format!("yfov {yfov} is not in (0, π) radians"),
            });
        }
        let name = cam
            .name
            .clone()
            .or_else(|| root.nodes[n].name.clone())
            .unwrap_or_else(|| format!("camera{c}"));
        *camera = Some(Camera { name, yfov, transform: AnimatedTransform::new(chain.to_vec()) });
        Ok(())
    }

    fn visit_mesh(&mut self, n: usize, m: usize, chain: &[NodeMotion]) -> Result<(), SceneError> {
        let root = self.root;
        let node = &root.nodes[n];
        let mesh = root.meshes.get(m).ok_or_else(|| self.malformed(format!("mesh {m} does not exist")))?;
        let has_targets = mesh.primitives.iter().any(|p| p.targets.as_ref().is_some_and(|t| !t.is_empty()));
        let weights = node.weights.as_ref().or(mesh.weights.as_ref());
        if has_targets && weights.is_some_and(|w| w.iter().any(|&x| x != 0.0)) && self.morph_warned.insert(m) {
            let msg = format!(
                "{}: morph targets ignored (not supported): the base shape is drawn",
                self.mesh_label(m)
            );
            self.warn(msg);
        }
        let several = mesh.primitives.len() > 1;
        let node_name = node.name.clone().unwrap_or_else(|| format!("node{n}"));
        for p in 0..mesh.primitives.len() {
            let index = match self.primitive_map.get(&(m, p)) {
                Some(x) => *x,
                None => {
                    let x = self.primitive(m, p)?;
                    self.primitive_map.insert((m, p), x);
                    x
                }
            };
            if let Some(mesh_index) = index {
                let name = if several { format!("{node_name}/{p}") } else { node_name.clone() };
                self.instances.push(Instance { name, mesh: mesh_index, transform: AnimatedTransform::new(chain.to_vec()) });
            }
        }
        Ok(())
    }

    // ------------------------------------------------------------- geometry

    /// Convert one primitive; `None` when it is skipped (with one warning).
    fn primitive(&mut self, m: usize, p: usize) -> Result<Option<u32>, SceneError> {
        use json::mesh::{Mode, Semantic};
        let root = self.root;
        let mesh = &root.meshes[m];
        let prim = &mesh.primitives[p];
        let plabel = format!("{} primitive {p}", self.mesh_label(m));

        let mode = match prim.mode {
            Checked::Valid(mode) => mode,
            Checked::Invalid => return Err(self.malformed(format!("{plabel}: unknown mode"))),
        };
        if mode != Mode::Triangles {
            let name = match mode {
                Mode::Points => "POINTS",
                Mode::Lines => "LINES",
                Mode::LineLoop => "LINE_LOOP",
                Mode::LineStrip => "LINE_STRIP",
                Mode::TriangleStrip => "TRIANGLE_STRIP",
                Mode::TriangleFan => "TRIANGLE_FAN",
                Mode::Triangles => "TRIANGLES",
            };
            return Ok(self.skip(format!("{plabel}: mode {name} is not supported (only TRIANGLES): skipped")));
        }

        let Some(pos_acc) = prim.attributes.get(&Checked::Valid(Semantic::Positions)) else {
            return Ok(self.skip(format!("{plabel}: has no POSITION attribute: skipped")));
        };
        let flat = self.read_f32(pos_acc.value(), &format!("POSITION of {plabel}"), json::accessor::Type::Vec3)?;
        let mut positions: Vec<Vec3> = flat.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        let vcount = positions.len();
        if u32::try_from(vcount).is_err() {
            return Ok(self.skip(format!("{plabel}: more than 2³² vertices: skipped")));
        }
        let mut normals: Option<Vec<Vec3>> = match prim.attributes.get(&Checked::Valid(Semantic::Normals)) {
            Some(acc) => {
                let flat = self.read_f32(acc.value(), &format!("NORMAL of {plabel}"), json::accessor::Type::Vec3)?;
                Some(flat.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect())
            }
            None => None,
        };
        let indices: Vec<u32> = match prim.indices {
            Some(acc) => self.read_indices(acc.value(), &format!("indices of {plabel}"))?,
            None => (0..vcount as u32).collect(),
        };

        let mut notes: Vec<String> = Vec::new();
        let (mut oor, mut nonfinite, mut degenerate) = (0usize, 0usize, 0usize);
        let finite: Vec<bool> = positions.iter().map(|v| v.is_finite()).collect();
        let mut triangles: Vec<[u32; 3]> = Vec::with_capacity(indices.len() / 3);
        for t in indices.chunks_exact(3) {
            let tri = [t[0], t[1], t[2]];
            if tri.iter().any(|&i| i as usize >= vcount) {
                oor += 1;
                continue;
            }
            if tri.iter().any(|&i| !finite[i as usize]) {
                nonfinite += 1;
                continue;
            }
            let [a, b, c] = tri.map(|i| positions[i as usize]);
            let cross = (b - a).cross(c - a);
            let area2 = cross.length_squared();
            if !(area2 > 0.0 && area2.is_finite()) {
                degenerate += 1;
                continue;
            }
            triangles.push(tri);
        }
        let mut dropped = Vec::new();
        if nonfinite > 0 {
            dropped.push(format!("{} with non-finite vertices", plural(nonfinite, "triangle")));
        }
        if degenerate > 0 {
            dropped.push(format!("{} with zero area", plural(degenerate, "triangle")));
        }
        if oor > 0 {
            dropped.push(format!("{} with out-of-range indices", plural(oor, "triangle")));
        }
        if !dropped.is_empty() {
            notes.push(format!("dropped {}", dropped.join(", ")));
        }
        let trailing = indices.len() % 3;
        if trailing > 0 {
            notes.push(format!("ignored {} that do not make a triangle", plural(trailing, "trailing index")));
        }

        // Remove non-finite vertices so no NaN survives anywhere in the mesh.
        if finite.iter().any(|f| !f) {
            let mut remap = vec![u32::MAX; vcount];
            let mut kept_pos = Vec::new();
            let mut kept_nrm = normals.as_ref().filter(|v| v.len() == vcount).map(|_| Vec::new());
            for tri in &mut triangles {
                for i in tri.iter_mut() {
                    let old = *i as usize;
                    if remap[old] == u32::MAX {
                        remap[old] = kept_pos.len() as u32;
                        kept_pos.push(positions[old]);
                        if let (Some(k), Some(nv)) = (kept_nrm.as_mut(), normals.as_ref()) {
                            k.push(nv[old]);
                        }
                    }
                    *i = remap[old];
                }
            }
            positions = kept_pos;
            if normals.is_some() {
                normals = kept_nrm.or(normals);
            }
        }

        if let Some(nv) = normals.take() {
            if nv.len() != positions.len() {
                notes.push(format!(
                    "ignored NORMAL ({} normals for {} vertices)",
                    nv.len(),
                    positions.len()
                ));
            } else {
                let mut used = vec![false; nv.len()];
                for t in &triangles {
                    for &i in t {
                        used[i as usize] = true;
                    }
                }
                let bad = nv
                    .iter()
                    .zip(&used)
                    .filter(|(v, u)| **u && !(v.is_finite() && v.length_squared() > 0.0 && v.length_squared().is_finite()))
                    .count();
                if bad > 0 {
                    notes.push(format!("ignored NORMAL ({} non-finite or zero)", plural(bad, "normal")));
                } else {
                    normals = Some(nv.into_iter().map(|v| v.normalize_or(Vec3::Z)).collect());
                }
            }
        }

        if triangles.is_empty() {
            notes.push("no triangles left: skipped".into());
            return Ok(self.skip(format!("{plabel}: {}", notes.join("; "))));
        }
        if !notes.is_empty() {
            self.warn(format!("{plabel}: {}", notes.join("; ")));
        }

        let material = self.material(prim.material.map(|i| i.value()))?;
        let mesh_name = mesh.name.clone().unwrap_or_else(|| format!("mesh{m}"));
        let name = if mesh.primitives.len() > 1 { format!("{mesh_name}/{p}") } else { mesh_name };
        self.meshes.push(Mesh { name, positions, normals, triangles, material });
        Ok(Some((self.meshes.len() - 1) as u32))
    }

    fn skip(&mut self, msg: String) -> Option<u32> {
        self.skipped.push(msg.clone());
        self.warn(msg);
        None
    }

    // ------------------------------------------------------------ accessors

    fn accessor_error(&self, index: usize, usage: &str, problem: String) -> SceneError {
        SceneError::Accessor { path: self.path.to_path_buf(), index, usage: usage.to_string(), problem }
    }

    /// The bytes of buffer view `v`, checked against its buffer.
    fn view_bytes(&self, v: usize, acc: usize, usage: &str) -> Result<(&[u8], Option<usize>), SceneError> {
        let view = self
            .root
            .buffer_views
            .get(v)
            .ok_or_else(|| self.accessor_error(acc, usage, format!("buffer view {v} does not exist")))?;
        let b = view.buffer.value();
        let buf = self
            .buffers
            .get(b)
            .ok_or_else(|| self.accessor_error(acc, usage, format!("buffer {b} of buffer view {v} does not exist")))?;
        let offset = view.byte_offset.map_or(0, |o| o.0);
        let length = view.byte_length.0;
        let range = offset
            .checked_add(length)
            .and_then(|end| Some(usize::try_from(offset).ok()?..usize::try_from(end).ok()?))
            .and_then(|r| buf.get(r));
        let bytes = range.ok_or_else(|| {
            self.accessor_error(
                acc,
                usage,
                format!(
                    "buffer view {v} (bytes {offset}..{}) extends past the end of buffer {b} ({} bytes)",
                    offset.saturating_add(length),
                    buf.len()
                ),
            )
        })?;
        Ok((bytes, view.byte_stride.map(|s| s.0).filter(|&s| s > 0)))
    }

    /// Read accessor `index` as `count × components(want)` numbers, each
    /// converted by `conv` after glTF normalisation (when `normalize`).
    fn read_accessor<T: Copy + Default>(
        &self,
        index: usize,
        usage: &str,
        want: json::accessor::Type,
        normalize: bool,
        conv: impl Fn(f64) -> T,
    ) -> Result<Vec<T>, SceneError> {
        use json::accessor::{ComponentType, Type};
        let err = |problem: String| self.accessor_error(index, usage, problem);
        let acc = self.root.accessors.get(index).ok_or_else(|| err("does not exist".into()))?;
        let ty = match acc.type_ {
            Checked::Valid(t) => t,
            Checked::Invalid => return Err(err("has an unknown type".into())),
        };
        let type_name = |t: Type| match t {
            Type::Scalar => "SCALAR",
            Type::Vec2 => "VEC2",
            Type::Vec3 => "VEC3",
            Type::Vec4 => "VEC4",
            Type::Mat2 => "MAT2",
            Type::Mat3 => "MAT3",
            Type::Mat4 => "MAT4",
        };
        if ty != want {
            return Err(err(format!("has type {}, expected {}", type_name(ty), type_name(want))));
        }
        let ncomp = match want {
            Type::Scalar => 1,
            Type::Vec2 => 2,
            Type::Vec3 => 3,
            Type::Vec4 => 4,
            _ => return Err(err("matrix accessors are not read".into())),
        };
        let ct = match acc.component_type {
            Checked::Valid(c) => c.0,
            Checked::Invalid => return Err(err("has an unknown componentType".into())),
        };
        let csize = match ct {
            ComponentType::I8 | ComponentType::U8 => 1,
            ComponentType::I16 | ComponentType::U16 => 2,
            ComponentType::U32 | ComponentType::F32 => 4,
        };
        let normalized = normalize && acc.normalized;
        let read = |b: &[u8], at: usize| -> Option<T> {
            let raw = match ct {
                ComponentType::I8 => f64::from(i8::from_le_bytes(b.get(at..at + 1)?.try_into().ok()?)),
                ComponentType::U8 => f64::from(u8::from_le_bytes(b.get(at..at + 1)?.try_into().ok()?)),
                ComponentType::I16 => f64::from(i16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?)),
                ComponentType::U16 => f64::from(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?)),
                ComponentType::U32 => f64::from(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?)),
                ComponentType::F32 => f64::from(f32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?)),
            };
            let v = if normalized {
                match ct {
                    ComponentType::I8 => (raw / 127.0).max(-1.0),
                    ComponentType::U8 => raw / 255.0,
                    ComponentType::I16 => (raw / 32767.0).max(-1.0),
                    ComponentType::U16 => raw / 65535.0,
                    ComponentType::U32 => raw / 4_294_967_295.0,
                    ComponentType::F32 => raw,
                }
            } else {
                raw
            };
            Some(conv(v))
        };
        let short = || err("data runs past the end of its buffer view".into());

        let count = usize::try_from(acc.count.0).map_err(|_| err(format!("count {} is too large", acc.count.0)))?;
        let elem = csize * ncomp;
        let total = count.checked_mul(ncomp).ok_or_else(|| err(format!("count {count} is too large")))?;

        let mut out: Vec<T>;
        if let Some(v) = acc.buffer_view {
            let (bytes, stride) = self.view_bytes(v.value(), index, usage)?;
            let stride = stride.unwrap_or(elem);
            if stride < elem {
                return Err(err(format!("byteStride {stride} is smaller than one element ({elem} bytes)")));
            }
            let offset = usize::try_from(acc.byte_offset.map_or(0, |o| o.0)).map_err(|_| short())?;
            if count > 0 {
                let end = stride
                    .checked_mul(count - 1)
                    .and_then(|x| x.checked_add(offset))
                    .and_then(|x| x.checked_add(elem))
                    .ok_or_else(short)?;
                if end > bytes.len() {
                    return Err(err(format!(
                        "{count} elements from byte {offset} need {end} bytes, but its buffer view has {}",
                        bytes.len()
                    )));
                }
            }
            out = Vec::with_capacity(total);
            for i in 0..count {
                let at = offset + i * stride;
                for k in 0..ncomp {
                    out.push(read(bytes, at + k * csize).ok_or_else(short)?);
                }
            }
        } else {
            if total > MAX_UNBACKED_COMPONENTS {
                return Err(err(format!("count {count} is too large for an accessor without a buffer view")));
            }
            out = vec![conv(0.0); total];
        }

        if let Some(sparse) = &acc.sparse {
            let n = usize::try_from(sparse.count.0).map_err(|_| err("sparse count is too large".into()))?;
            let isize_ = match sparse.indices.component_type {
                Checked::Valid(c) => match c.0 {
                    ComponentType::U8 => 1,
                    ComponentType::U16 => 2,
                    ComponentType::U32 => 4,
                    _ => return Err(err("sparse indices must be unsigned integers".into())),
                },
                Checked::Invalid => return Err(err("sparse indices have an unknown componentType".into())),
            };
            let (ibytes, _) = self.view_bytes(sparse.indices.buffer_view.value(), index, usage)?;
            let (vbytes, _) = self.view_bytes(sparse.values.buffer_view.value(), index, usage)?;
            let ioff = usize::try_from(sparse.indices.byte_offset.0).map_err(|_| short())?;
            let voff = usize::try_from(sparse.values.byte_offset.0).map_err(|_| short())?;
            let iend = n.checked_mul(isize_).and_then(|x| x.checked_add(ioff));
            let vend = n.checked_mul(elem).and_then(|x| x.checked_add(voff));
            if iend.is_none_or(|e| e > ibytes.len()) || vend.is_none_or(|e| e > vbytes.len()) {
                return Err(err("sparse data runs past the end of its buffer views".into()));
            }
            for s in 0..n {
                let at = ioff + s * isize_;
                let target = match isize_ {
                    1 => ibytes.get(at).map(|&b| usize::from(b)),
                    2 => ibytes.get(at..at + 2).and_then(|b| b.try_into().ok()).map(|b| usize::from(u16::from_le_bytes(b))),
                    _ => ibytes
                        .get(at..at + 4)
                        .and_then(|b| b.try_into().ok())
                        .and_then(|b| usize::try_from(u32::from_le_bytes(b)).ok()),
                }
                .ok_or_else(short)?;
                if target >= count {
                    return Err(err(format!("sparse index {target} is out of range (count {count})")));
                }
                for k in 0..ncomp {
                    out[target * ncomp + k] = read(vbytes, voff + s * elem + k * csize).ok_or_else(short)?;
                }
            }
        }
        Ok(out)
    }

    fn read_f32(&self, index: usize, usage: &str, want: json::accessor::Type) -> Result<Vec<f32>, SceneError> {
        self.read_accessor(index, usage, want, true, |v| v as f32)
    }

    fn read_indices(&self, index: usize, usage: &str) -> Result<Vec<u32>, SceneError> {
        use json::accessor::ComponentType;
        if let Some(acc) = self.root.accessors.get(index)
            && let Checked::Valid(c) = acc.component_type
            && !matches!(c.0, ComponentType::U8 | ComponentType::U16 | ComponentType::U32)
        {
            return Err(self.accessor_error(index, usage, "indices must be unsigned integers".into()));
        }
        self.read_accessor(index, usage, json::accessor::Type::Scalar, false, |v| v as u32)
    }

    // ------------------------------------------------------------ materials

    /// Index in `Scene::materials` of glTF material `m` (None: the default
    /// material), converting it on first use.
    fn material(&mut self, m: Option<usize>) -> Result<u32, SceneError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trip() {
        assert_eq!(decode_base64("aGVsbG8=").as_deref(), Some(&b"hello"[..]));
        assert_eq!(decode_base64("aGVsbG8").as_deref(), Some(&b"hello"[..]));
        assert_eq!(decode_base64("AAECAw==").as_deref(), Some(&[0u8, 1, 2, 3][..]));
        assert!(decode_base64("a*b").is_none());
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("my%20scene.bin"), "my scene.bin");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("%zz"), "%zz");
    }

    #[test]
    fn glb_framing_errors_do_not_panic() {
        assert!(split_glb(b"glTF").is_err());
        let mut h = b"glTF".to_vec();
        h.extend_from_slice(&2u32.to_le_bytes());
        h.extend_from_slice(&4u32.to_le_bytes());
        assert!(split_glb(&h).is_err(), "length shorter than the header");
        let mut h = b"glTF".to_vec();
        h.extend_from_slice(&2u32.to_le_bytes());
        h.extend_from_slice(&28u32.to_le_bytes());
        h.extend_from_slice(&100u32.to_le_bytes());
        h.extend_from_slice(&0x4E4F_534Au32.to_le_bytes());
        h.extend_from_slice(b"{}  ");
        assert!(split_glb(&h).is_err(), "chunk longer than the file");
    }

    #[test]
    fn json_trimming() {
        assert_eq!(trim_json(b"\xEF\xBB\xBF{}  \0\0"), b"{}");
    }
}
