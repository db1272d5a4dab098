//! Glass without `KHR_materials_volume` (crate::glass): solid on a closed
//! mesh, thin-walled on an open one, thin everywhere under
//! `GlassMode::Thin`; small files written here, as Blender's exporter
//! writes them (split vertices at every face seam, no volume extension).

use std::path::Path;

use serde_json::{Value, json};
use sweep_scene::{GlassMode, MaterialKind, Scene, load};

/// The unit cube with 24 vertices (four per face, as an exporter writes
/// split normals) and outward winding; `faces` says which of the six
/// faces (−x, +x, −y, +y, −z, +z) to keep.
fn cube(faces: [bool; 6]) -> (Vec<[f32; 3]>, Vec<u32>) {
    let (mut pos, mut idx) = (Vec::new(), Vec::new());
    for axis in 0..3 {
        for (s, side) in [0.0f32, 1.0].into_iter().enumerate() {
            let base = pos.len() as u32;
            for (u, v) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
                let mut c = [0.0f32; 3];
                c[axis] = side;
                c[(axis + 1) % 3] = u;
                c[(axis + 2) % 3] = v;
                pos.push(c);
            }
            if !faces[2 * axis + s] {
                continue;
            }
            // Counter-clockwise in (u, v) faces +axis (u × v = axis).
            let q = if side == 1.0 { [0, 1, 2, 0, 2, 3] } else { [0, 2, 1, 0, 3, 2] };
            idx.extend(q.map(|k| base + k));
        }
    }
    (pos, idx)
}

/// One open quad in z = 0 (four vertices, two triangles).
fn quad() -> (Vec<[f32; 3]>, Vec<u32>) {
    (vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]], vec![0, 1, 2, 0, 2, 3])
}

/// A file with a camera and one node per mesh; mesh i uses material
/// `uses[i]`. Geometry goes into one external buffer.
fn write(dir: &Path, name: &str, meshes: &[(Vec<[f32; 3]>, Vec<u32>)], uses: &[usize], materials: Value) -> Scene {
    let (mut bin, mut views, mut accessors, mut gmeshes) = (Vec::<u8>::new(), Vec::new(), Vec::new(), Vec::new());
    for (i, (pos, idx)) in meshes.iter().enumerate() {
        let (lo, hi) = pos.iter().fold(([f32::MAX; 3], [f32::MIN; 3]), |(mut lo, mut hi), p| {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
            (lo, hi)
        });
        let off = bin.len();
        bin.extend(pos.iter().flatten().flat_map(|x| x.to_le_bytes()));
        views.push(json!({"buffer": 0, "byteOffset": off, "byteLength": bin.len() - off}));
        accessors.push(json!({"bufferView": views.len() - 1, "componentType": 5126, "count": pos.len(), "type": "VEC3", "min": lo, "max": hi}));
        let off = bin.len();
        bin.extend(idx.iter().flat_map(|x| x.to_le_bytes()));
        views.push(json!({"buffer": 0, "byteOffset": off, "byteLength": bin.len() - off}));
        accessors.push(json!({"bufferView": views.len() - 1, "componentType": 5125, "count": idx.len(), "type": "SCALAR"}));
        gmeshes.push(json!({"name": format!("m{i}"), "primitives": [{"attributes": {"POSITION": 2 * i}, "indices": 2 * i + 1, "material": uses[i]}]}));
    }
    let mut nodes = vec![json!({"camera": 0, "translation": [0.5, 0.5, 5.0]})];
    nodes.extend((0..meshes.len()).map(|i| json!({"mesh": i, "translation": [2.0 * i as f32, 0.0, 0.0]})));
    let d = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_materials_transmission", "KHR_materials_ior", "KHR_materials_volume"],
        "buffers": [{"uri": format!("{name}.bin"), "byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": accessors,
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.01}}],
        "nodes": nodes,
        "scenes": [{"nodes": (0..=meshes.len()).collect::<Vec<_>>()}],
        "meshes": gmeshes,
        "materials": materials,
    });
    std::fs::write(dir.join(format!("{name}.bin")), bin).unwrap();
    let path = dir.join(format!("{name}.gltf"));
    std::fs::write(&path, serde_json::to_vec_pretty(&d).unwrap()).unwrap();
    load(&path).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Blender's glass: Principled with transmission 1, IOR 1.45, no volume.
fn blender_glass(roughness: f32) -> Value {
    json!({"name": "Glass", "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": roughness},
           "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}, "KHR_materials_ior": {"ior": 1.45}}})
}

/// The thin flag of the material mesh `mesh` renders with.
fn thin_of(s: &Scene, mesh: usize) -> bool {
    match &s.materials[s.meshes[mesh].material as usize].kind {
        MaterialKind::Glass { thin, .. } => *thin,
        MaterialKind::Pbr(p) => p.thin,
        k => panic!("mesh {mesh}: not transmissive: {k:?}"),
    }
}

#[test]
fn one_material_on_a_closed_cube_and_an_open_quad_gets_two_readings() {
    let dir = tempfile::tempdir().unwrap();
    // Smooth (the Glass kind) and rough (the Pbr kind): both carry the flag.
    for roughness in [0.0, 0.4] {
        let mut s = write(dir.path(), "pair", &[cube([true; 6]), quad()], &[0, 0], json!([blender_glass(roughness)]));
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        assert_eq!(s.glass_mode, GlassMode::Auto);
        assert_eq!(s.materials.len(), 2, "one variant per reading");
        assert!(!thin_of(&s, 0), "closed cube: solid");
        assert!(thin_of(&s, 1), "open quad: thin-walled");
        let names: Vec<&str> = s.materials.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["Glass (solid)", "Glass (thin)"]);
        assert_eq!(s.glass.len(), 2);
        let d = &s.glass[0];
        assert!(d.closed && d.consistently_oriented && d.meshes == ["m0"] && d.material == s.meshes[0].material);
        assert!(!s.glass[1].closed && s.glass[1].meshes == ["m1"]);
        // Apart from the flag the variants are the same material.
        let mut a = s.materials[0].kind.clone();
        sweep_scene::glass::set_thin(&mut a, true);
        assert_eq!(a, s.materials[1].kind);

        // The glTF-spec reading: both thin; and back.
        s.set_glass_mode(GlassMode::Thin);
        assert!(thin_of(&s, 0) && thin_of(&s, 1));
        assert_eq!(s.glass_mode, GlassMode::Thin);
        s.set_glass_mode(GlassMode::Auto);
        assert!(!thin_of(&s, 0) && thin_of(&s, 1));
    }
}

#[test]
fn a_cube_with_a_face_missing_is_open() {
    let dir = tempfile::tempdir().unwrap();
    let mut faces = [true; 6];
    faces[3] = false;
    let s = write(dir.path(), "box", &[cube(faces)], &[0], json!([blender_glass(0.0)]));
    assert!(thin_of(&s, 0));
    assert_eq!(s.materials[0].name, "Glass", "one reading only: no suffix");
    assert!(!s.glass[0].closed);
}

#[test]
fn split_vertices_at_seams_weld_and_two_closed_meshes_share_one_variant() {
    let dir = tempfile::tempdir().unwrap();
    let c = cube([true; 6]);
    assert_eq!(c.0.len(), 24, "every corner three times, as exporters write split normals");
    let s = write(dir.path(), "two", &[c.clone(), c], &[0, 0], json!([blender_glass(0.0)]));
    assert_eq!(s.materials.len(), 1);
    assert!(!thin_of(&s, 0) && !thin_of(&s, 1));
    assert_eq!(s.glass[0].meshes, ["m0", "m1"]);
}

#[test]
fn explicit_volume_and_opaque_materials_are_not_decided() {
    let dir = tempfile::tempdir().unwrap();
    let mut explicit_thin = blender_glass(0.0);
    explicit_thin["extensions"]["KHR_materials_volume"] = json!({"thicknessFactor": 0.0});
    let mut explicit_solid = blender_glass(0.0);
    explicit_solid["extensions"]["KHR_materials_volume"] = json!({"thicknessFactor": 0.5});
    let opaque = json!({"pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.5}});
    let mut s = write(
        dir.path(),
        "explicit",
        &[cube([true; 6]), quad(), cube([true; 6])],
        &[0, 1, 2],
        json!([explicit_thin, explicit_solid, opaque]),
    );
    assert!(s.glass.is_empty(), "{:?}", s.glass);
    assert!(thin_of(&s, 0), "thickness 0 on a closed cube stays thin (the file says so)");
    assert!(!thin_of(&s, 1), "a positive thickness on an open quad stays solid");
    let before = s.materials.clone();
    s.set_glass_mode(GlassMode::Thin);
    assert_eq!(s.materials, before);
}
