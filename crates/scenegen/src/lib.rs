//! Writes [`Scene`]s as glTF 2.0 (`.gltf` JSON + sibling `.bin`) following
//! the scene contract of `conventions.md`, and builds the bundled demo
//! scenes ([`demos`]).
//!
//! The output is deterministic: the same scene gives the same bytes on
//! every run.

pub mod demos;
pub mod paper;

use anyhow::{Context, Result, bail, ensure};
use serde_json::{Map, Value, json};
use std::path::Path;
use sweep_math::{Affine3A, Interpolation, NodeMotion, Quat, Rgb, Track, Vec3};
use sweep_scene::{MaterialKind, Mesh, Pbr, RenderHints, Scene};

const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

const EXT_TRANSMISSION: &str = "KHR_materials_transmission";
const EXT_IOR: &str = "KHR_materials_ior";
const EXT_VOLUME: &str = "KHR_materials_volume";
const EXT_EMISSIVE_STRENGTH: &str = "KHR_materials_emissive_strength";
const EXT_SPECULAR: &str = "KHR_materials_specular";

/// Write `scene` to `path` (a `.gltf` file) and its binary data to the
/// sibling `<stem>.bin`, each through a temporary file renamed into place
/// (the `.bin` first, so the `.gltf` never names a missing buffer). The
/// directory must exist.
///
/// Fails on data glTF cannot carry: a non-finite number, an empty mesh, an
/// index or material out of range, a colour factor outside [0, 1].
pub fn write_gltf(scene: &Scene, path: &Path) -> Result<()> {
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .with_context(|| format!("{}: output path needs a UTF-8 file name", path.display()))?;
    let bin_name = format!("{stem}.bin");
    let bin_path = path.with_file_name(&bin_name);
    let (doc, bin) = encode(scene, &percent_encode(&bin_name))?;
    let mut text = serde_json::to_string_pretty(&doc)?;
    text.push('\n');
    write_atomic(&bin_path, &bin)?;
    write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// The glTF JSON document and its binary buffer (`bin_uri` is what the
/// buffer's `uri` says).
pub fn encode(scene: &Scene, bin_uri: &str) -> Result<(Value, Vec<u8>)> {
    let mut w = Writer::default();
    let mut ext_used: Vec<&'static str> = Vec::new();

    // Materials.
    let mut materials = Vec::new();
    for (i, m) in scene.materials.iter().enumerate() {
        let ctx = || format!("material {i} ({:?})", m.name);
        // Each kind as the glTF material that is exactly it (the loader's
        // `exact_kind` reads the same kind back; a Pbr is written as it is).
        let p = match &m.kind {
            MaterialKind::Diffuse { albedo } => {
                // specularFactor 0 removes the dielectric's specular layer.
                Pbr { base_color: *albedo, metallic: 0.0, roughness: 1.0, specular: 0.0, ..Pbr::default() }
            }
            MaterialKind::Mirror { reflectance: r } => {
                if *r == Rgb::WHITE {
                    Pbr { metallic: 1.0, roughness: 0.0, ..Pbr::default() }
                } else {
                    // A metal's Schlick F rises to 1 at grazing angles; a
                    // constant reflectance is a dielectric with ior 0
                    // (F₀ = f90 = specularFactor) over a black base.
                    ensure!(r.r == r.g && r.g == r.b, "{}: a coloured mirror {r:?} has no exact glTF encoding", ctx());
                    Pbr { base_color: Rgb::BLACK, metallic: 0.0, roughness: 0.0, ior: 0.0, specular: r.r, ..Pbr::default() }
                }
            }
            MaterialKind::Glass { ior, tint, thin } => {
                ensure!(ior.is_finite() && *ior >= 1.0, "{}: ior {ior} is not a finite number >= 1", ctx());
                Pbr { base_color: *tint, metallic: 0.0, roughness: 0.0, ior: *ior, transmission: 1.0, thin: *thin, ..Pbr::default() }
            }
            MaterialKind::Pbr(p) => *p,
        };
        let base = p.base_color;
        let base_arr = base.to_array();
        ensure!(base_arr.iter().all(|c| (0.0..=1.0).contains(c)), "{}: colour {base_arr:?} outside [0, 1]", ctx());
        ensure!(
            [p.metallic, p.roughness, p.specular, p.transmission].iter().all(|c| (0.0..=1.0).contains(c)),
            "{}: metallic, roughness, specular or transmission outside [0, 1]",
            ctx()
        );
        ensure!(p.ior.is_finite() && (p.ior == 0.0 || p.ior >= 1.0), "{}: ior {} is neither 0 nor >= 1", ctx(), p.ior);
        let sc = p.specular_color.to_array();
        ensure!(sc.iter().all(|c| c.is_finite() && *c >= 0.0), "{}: specular colour {sc:?} is not finite and non-negative", ctx());
        let mut mat = Map::new();
        mat.insert("name".into(), m.name.clone().into());
        mat.insert(
            "pbrMetallicRoughness".into(),
            json!({
                "baseColorFactor": nums(&[base.r, base.g, base.b, 1.0]).with_context(ctx)?,
                "metallicFactor": num(p.metallic)?,
                "roughnessFactor": num(p.roughness)?,
            }),
        );
        let mut ext = Map::new();
        if p.transmission > 0.0 {
            ext.insert(EXT_TRANSMISSION.into(), json!({ "transmissionFactor": num(p.transmission)? }));
        }
        if p.transmission > 0.0 || p.ior != 1.5 {
            ext.insert(EXT_IOR.into(), json!({ "ior": num(p.ior)? }));
        }
        if p.specular != 1.0 || p.specular_color != Rgb::WHITE {
            let mut e = Map::new();
            e.insert("specularFactor".into(), num(p.specular)?);
            if p.specular_color != Rgb::WHITE {
                e.insert("specularColorFactor".into(), nums(&sc)?);
            }
            ext.insert(EXT_SPECULAR.into(), Value::Object(e));
        }
        if !p.thin {
            // glTF reads thicknessFactor 0 as thin-walled, so a solid
            // needs a positive one: the largest object-space extent of
            // the meshes using it (only rasterisers' attenuation uses it).
            let thickness = scene
                .meshes
                .iter()
                .filter(|mesh| mesh.material as usize == i)
                .map(|mesh| {
                    let (lo, hi) = bounds(&mesh.positions);
                    (hi - lo).max_element()
                })
                .filter(|e| e.is_finite() && *e > 0.0)
                .fold(None, |a: Option<f32>, e| Some(a.map_or(e, |a| a.max(e))))
                .unwrap_or(1.0);
            ext.insert(EXT_VOLUME.into(), json!({ "thicknessFactor": num(thickness)? }));
        } else if p.transmission > 0.0 && p.metallic < 1.0 {
            // Thin-walled, said explicitly (thicknessFactor 0): without the
            // extension the loader reads glass on a closed mesh as a solid
            // (sweep_scene::glass), so a thin sphere would not round-trip.
            ext.insert(EXT_VOLUME.into(), json!({ "thicknessFactor": 0.0 }));
        }
        if m.is_emissive() {
            let e = m.emission;
            ensure!(e.is_valid_radiance(), "{}: emission {e:?} is not finite and non-negative", ctx());
            let (factor, strength) = split_emission(e);
            mat.insert("emissiveFactor".into(), nums(&factor)?);
            if strength > 1.0 {
                ext.insert(EXT_EMISSIVE_STRENGTH.into(), json!({ "emissiveStrength": num(strength)? }));
            }
        }
        if m.double_sided {
            mat.insert("doubleSided".into(), true.into());
        }
        for k in ext.keys() {
            if let Some(&name) = [EXT_TRANSMISSION, EXT_IOR, EXT_VOLUME, EXT_EMISSIVE_STRENGTH, EXT_SPECULAR].iter().find(|n| *n == k)
                && !ext_used.contains(&name)
            {
                ext_used.push(name);
            }
        }
        if !ext.is_empty() {
            mat.insert("extensions".into(), Value::Object(ext));
        }
        materials.push(Value::Object(mat));
    }

    // Meshes: one primitive each.
    let mut meshes = Vec::new();
    for (i, m) in scene.meshes.iter().enumerate() {
        meshes.push(w.mesh(m, scene.materials.len()).with_context(|| format!("mesh {i} ({:?})", m.name))?);
    }

    // Nodes, one per chain element; animation channels as we go.
    let mut nodes: Vec<Value> = Vec::new();
    let mut roots = Vec::new();
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for (i, inst) in scene.instances.iter().enumerate() {
        ensure!(
            (inst.mesh as usize) < scene.meshes.len(),
            "instance {i} ({:?}) uses mesh {} of {}",
            inst.name,
            inst.mesh,
            scene.meshes.len()
        );
        let root = w
            .chain(&mut nodes, &mut samplers, &mut channels, &inst.transform.chain, &inst.name, ("mesh", inst.mesh))
            .with_context(|| format!("instance {i} ({:?})", inst.name))?;
        roots.push(root);
    }
    let cam = &scene.camera;
    ensure!(cam.yfov.is_finite() && cam.yfov > 0.0 && cam.yfov < std::f32::consts::PI, "camera yfov {} out of (0, π)", cam.yfov);
    let cam_root = w
        .chain(&mut nodes, &mut samplers, &mut channels, &cam.transform.chain, &cam.name, ("camera", 0))
        .context("camera")?;
    roots.push(cam_root);
    let mut perspective = Map::new();
    perspective.insert("yfov".into(), num(cam.yfov)?);
    perspective.insert("znear".into(), json!(0.01));
    if let (Some(wd), Some(ht)) = (scene.hints.width, scene.hints.height)
        && wd > 0
        && ht > 0
    {
        perspective.insert("aspectRatio".into(), num(wd as f32 / ht as f32)?);
    }

    let mut doc = Map::new();
    doc.insert("asset".into(), json!({ "version": "2.0", "generator": "sweep-scenegen" }));
    if !ext_used.is_empty() {
        ext_used.sort_unstable();
        doc.insert("extensionsUsed".into(), json!(ext_used));
    }
    doc.insert("scene".into(), json!(0));
    doc.insert("scenes".into(), json!([{ "name": "scene", "nodes": roots }]));
    doc.insert("nodes".into(), Value::Array(nodes));
    doc.insert("cameras".into(), json!([{ "name": cam.name, "type": "perspective", "perspective": perspective }]));
    if !meshes.is_empty() {
        doc.insert("meshes".into(), Value::Array(meshes));
    }
    if !materials.is_empty() {
        doc.insert("materials".into(), Value::Array(materials));
    }
    if !samplers.is_empty() {
        doc.insert("animations".into(), json!([{ "name": "animation", "samplers": samplers, "channels": channels }]));
    }
    if !w.bin.is_empty() {
        doc.insert("buffers".into(), json!([{ "byteLength": w.bin.len(), "uri": bin_uri }]));
        doc.insert("bufferViews".into(), Value::Array(std::mem::take(&mut w.views)));
        doc.insert("accessors".into(), Value::Array(std::mem::take(&mut w.accessors)));
    }
    let extras = hints_json(&scene.hints)?;
    if !extras.is_empty() {
        doc.insert("extras".into(), Value::Object(extras));
    }
    Ok((Value::Object(doc), w.bin))
}

/// The render hints that are set, as the root `extras` object.
fn hints_json(h: &RenderHints) -> Result<Map<String, Value>> {
    let mut m = Map::new();
    if let Some(fps) = h.fps {
        m.insert("fps".into(), num(fps).context("hint fps")?);
    }
    if let Some(f) = h.frames {
        m.insert("frames".into(), f.into());
    }
    if let Some(wd) = h.width {
        m.insert("width".into(), wd.into());
    }
    if let Some(ht) = h.height {
        m.insert("height".into(), ht.into());
    }
    if let Some(s) = h.shutter {
        m.insert("shutter".into(), num(s).context("hint shutter")?);
    }
    Ok(m)
}

#[derive(Default)]
struct Writer {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Writer {
    /// Append `bytes` as a new bufferView (4-byte aligned); returns its index.
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = Map::new();
        v.insert("buffer".into(), json!(0));
        v.insert("byteOffset".into(), json!(self.bin.len()));
        v.insert("byteLength".into(), json!(bytes.len()));
        if let Some(t) = target {
            v.insert("target".into(), json!(t));
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(Value::Object(v));
        self.views.len() - 1
    }

    /// A float accessor of `comps`-component elements (`ty` = "SCALAR",
    /// "VEC3", "VEC4"); with min/max when `minmax`.
    fn floats(&mut self, data: &[f32], comps: usize, ty: &str, target: Option<u32>, minmax: bool) -> Result<usize> {
        ensure!(!data.is_empty() && data.len().is_multiple_of(comps), "accessor needs a positive multiple of {comps} floats");
        if let Some(k) = data.iter().position(|x| !x.is_finite()) {
            bail!("non-finite value {} at element {}", data[k], k / comps);
        }
        let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&bytes, target);
        let mut a = Map::new();
        a.insert("bufferView".into(), json!(view));
        a.insert("componentType".into(), json!(FLOAT));
        a.insert("count".into(), json!(data.len() / comps));
        a.insert("type".into(), json!(ty));
        if minmax {
            let mut lo = vec![f32::INFINITY; comps];
            let mut hi = vec![f32::NEG_INFINITY; comps];
            for e in data.chunks_exact(comps) {
                for c in 0..comps {
                    lo[c] = lo[c].min(e[c]);
                    hi[c] = hi[c].max(e[c]);
                }
            }
            a.insert("min".into(), nums(&lo)?);
            a.insert("max".into(), nums(&hi)?);
        }
        self.accessors.push(Value::Object(a));
        Ok(self.accessors.len() - 1)
    }

    fn indices(&mut self, data: &[u32]) -> usize {
        let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(ELEMENT_ARRAY_BUFFER));
        self.accessors.push(json!({
            "bufferView": view,
            "componentType": UNSIGNED_INT,
            "count": data.len(),
            "type": "SCALAR",
        }));
        self.accessors.len() - 1
    }

    fn mesh(&mut self, m: &Mesh, material_count: usize) -> Result<Value> {
        ensure!(!m.positions.is_empty() && !m.triangles.is_empty(), "mesh has no triangles");
        ensure!((m.material as usize) < material_count, "material {} of {material_count}", m.material);
        let n = m.positions.len() as u32;
        if let Some(t) = m.triangles.iter().find(|t| t.iter().any(|&i| i >= n)) {
            bail!("triangle {t:?} indexes past the {n} vertices");
        }
        let pos: Vec<f32> = m.positions.iter().flat_map(|p| p.to_array()).collect();
        let mut attrs = Map::new();
        attrs.insert("POSITION".into(), json!(self.floats(&pos, 3, "VEC3", Some(ARRAY_BUFFER), true).context("POSITION")?));
        if let Some(normals) = &m.normals {
            ensure!(normals.len() == m.positions.len(), "{} normals for {} vertices", normals.len(), m.positions.len());
            // glTF NORMALs are unit vectors.
            let nrm: Vec<f32> = normals.iter().flat_map(|v| v.normalize_or_zero().to_array()).collect();
            attrs.insert("NORMAL".into(), json!(self.floats(&nrm, 3, "VEC3", Some(ARRAY_BUFFER), false).context("NORMAL")?));
        }
        let idx: Vec<u32> = m.triangles.iter().flatten().copied().collect();
        let indices = self.indices(&idx);
        Ok(json!({
            "name": m.name,
            "primitives": [{
                "attributes": attrs,
                "indices": indices,
                "material": m.material,
                "mode": 4,
            }],
        }))
    }

    /// Nodes for `chain` (root first), nested; the last one carries
    /// `leaf` ("mesh" or "camera", index) and is named `name`. Returns the
    /// root's node index.
    fn chain(
        &mut self,
        nodes: &mut Vec<Value>,
        samplers: &mut Vec<Value>,
        channels: &mut Vec<Value>,
        chain: &[NodeMotion],
        name: &str,
        leaf: (&str, u32),
    ) -> Result<usize> {
        let identity = NodeMotion::fixed(Affine3A::IDENTITY);
        let chain: &[NodeMotion] = if chain.is_empty() { std::slice::from_ref(&identity) } else { chain };
        let first = nodes.len();
        for (k, nm) in chain.iter().enumerate() {
            let idx = nodes.len();
            let last = k + 1 == chain.len();
            let mut node = Map::new();
            node.insert("name".into(), if last { name.to_string() } else { format!("{name}/{k}") }.into());
            self.rest(&mut node, nm).with_context(|| format!("node {k} of the chain"))?;
            if last {
                node.insert(leaf.0.into(), json!(leaf.1));
            } else {
                node.insert("children".into(), json!([idx + 1]));
            }
            nodes.push(Value::Object(node));
            if let Some(t) = &nm.translation {
                let out: Vec<f32> = t.values.iter().flat_map(|v| v.to_array()).collect();
                self.channel(samplers, channels, idx, "translation", t, &out, 3, "VEC3")?;
            }
            if let Some(t) = &nm.rotation {
                let out: Vec<f32> = t.values.iter().flat_map(|q| q.to_array()).collect();
                self.channel(samplers, channels, idx, "rotation", t, &out, 4, "VEC4")?;
            }
            if let Some(t) = &nm.scale {
                let out: Vec<f32> = t.values.iter().flat_map(|v| v.to_array()).collect();
                self.channel(samplers, channels, idx, "scale", t, &out, 3, "VEC3")?;
            }
        }
        Ok(first)
    }

    /// The node's rest transform: TRS when it is animated (glTF forbids
    /// `matrix` on an animation target) or when `rest_matrix` is exactly
    /// `rest` composed; otherwise `matrix`. Defaults are left out.
    fn rest(&mut self, node: &mut Map<String, Value>, nm: &NodeMotion) -> Result<()> {
        if !nm.is_animated() && nm.rest_matrix == Affine3A::IDENTITY {
            return Ok(());
        }
        if nm.is_animated() || nm.rest.matrix() == nm.rest_matrix {
            let r = nm.rest;
            if r.translation != Vec3::ZERO {
                node.insert("translation".into(), nums(&r.translation.to_array())?);
            }
            let q = r.rotation.normalize();
            ensure!(q.is_finite(), "rest rotation {:?} is not a rotation", r.rotation);
            if q != Quat::IDENTITY {
                node.insert("rotation".into(), nums(&q.to_array())?);
            }
            if r.scale != Vec3::ONE {
                node.insert("scale".into(), nums(&r.scale.to_array())?);
            }
        } else {
            // Column-major, as glTF stores it.
            let m = glam::Mat4::from(nm.rest_matrix);
            node.insert("matrix".into(), nums(&m.to_cols_array())?);
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn channel<T>(
        &mut self,
        samplers: &mut Vec<Value>,
        channels: &mut Vec<Value>,
        node: usize,
        path: &str,
        track: &Track<T>,
        out: &[f32],
        comps: usize,
        ty: &str,
    ) -> Result<()> {
        let per_key = if track.interpolation == Interpolation::CubicSpline { 3 } else { 1 };
        ensure!(
            !track.times.is_empty() && out.len() == track.times.len() * per_key * comps,
            "{path} track: {} keys but {} values",
            track.times.len(),
            out.len() / comps
        );
        ensure!(track.times.windows(2).all(|w| w[0] < w[1]), "{path} track: key times not strictly increasing");
        let input = self.floats(&track.times, 1, "SCALAR", None, true).with_context(|| format!("{path} key times"))?;
        let output = self.floats(out, comps, ty, None, false).with_context(|| format!("{path} key values"))?;
        let interpolation = match track.interpolation {
            Interpolation::Step => "STEP",
            Interpolation::Linear => "LINEAR",
            Interpolation::CubicSpline => "CUBICSPLINE",
        };
        samplers.push(json!({ "input": input, "output": output, "interpolation": interpolation }));
        channels.push(json!({ "sampler": samplers.len() - 1, "target": { "node": node, "path": path } }));
        Ok(())
    }
}

/// An f32 as the JSON number that reads back as the same f32 (its shortest
/// decimal form, not the widened f64's).
fn num(x: f32) -> Result<Value> {
    ensure!(x.is_finite(), "non-finite number {x}");
    let shortest: f64 = x.to_string().parse().context("formatting a float")?;
    serde_json::Number::from_f64(shortest).map(Value::Number).context("non-finite number")
}

fn nums(xs: &[f32]) -> Result<Value> {
    Ok(Value::Array(xs.iter().map(|&x| num(x)).collect::<Result<_>>()?))
}

fn bounds(ps: &[Vec3]) -> (Vec3, Vec3) {
    ps.iter().fold((Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)), |(lo, hi), p| (lo.min(*p), hi.max(*p)))
}

/// glTF URIs are URI references: escape everything but unreserved characters.
fn percent_encode(s: &str) -> String {
    let mut out = String::new();
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

/// Write to a temporary sibling and rename it over `path`.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let name = path.file_name().and_then(|n| n.to_str()).with_context(|| format!("{}: no file name", path.display()))?;
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| {
        let _ = std::fs::remove_file(&tmp);
        format!("renaming {} to {}", tmp.display(), path.display())
    })?;
    Ok(())
}

/// Split emitted radiance into glTF's `emissiveFactor` (each component at
/// most 1) and `emissiveStrength` (the largest component when it exceeds 1,
/// else 1): `emission = factor × strength`.
pub fn split_emission(e: Rgb) -> ([f32; 3], f32) {
    let max = e.max_component();
    if max > 1.0 { ((e * (1.0 / max)).to_array().map(|c| c.min(1.0)), max) } else { (e.to_array(), 1.0) }
}
