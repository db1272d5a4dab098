//! The glTF loader against malformed, truncated and hostile files: every
//! one a clear `SceneError` (or a counted, skipped part), never a panic or
//! a NaN. Valid files are in `load.rs`; the helpers in `common/`.

mod common;

use common::*;
use glam::Vec3;
use serde_json::json;
use sweep_scene::{SceneError, load};

// -------------------------------------------------------------- bad input

#[test]
fn missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let msg = load_err(&dir.path().join("nowhere.gltf"));
    assert!(msg.contains("could not be read"), "{msg}");
    assert!(matches!(load(&dir.path().join("nowhere.gltf")), Err(SceneError::Read { .. })));
}

#[test]
fn malformed_json() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("broken.gltf");
    std::fs::write(&path, "{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [").unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("malformed glTF"), "{msg}");
    assert!(msg.contains("line 1"), "the parser's message is included: {msg}");

    // Valid JSON, invalid glTF (a dangling mesh index).
    let path = dir.path().join("dangling.gltf");
    let d = json!({"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 4}]});
    std::fs::write(&path, d.to_string()).unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("malformed glTF") && msg.contains("nodes[0].mesh"), "{msg}");
}

#[test]
fn missing_and_short_bin() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let parts = scene_parts(
        vec![json!({"mesh": 0})],
        json!({"meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}]}),
    );
    let path = write(dir.path(), "nobin", &bin, parts.clone());
    std::fs::remove_file(dir.path().join("nobin.bin")).unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("buffer 0 ('nobin.bin') could not be read"), "{msg}");

    let path = write(dir.path(), "short", &bin, parts);
    std::fs::write(dir.path().join("short.bin"), &bin.data[..20]).unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("buffer 0 ('short.bin') is 20 bytes long, but its byteLength is 36"), "{msg}");
}

#[test]
fn accessor_outside_its_buffer_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    bin.accessors[pos]["count"] = json!(30);
    let parts = scene_parts(
        vec![json!({"mesh": 0})],
        json!({"meshes": [{"name": "big", "primitives": [{"attributes": {"POSITION": pos}}]}]}),
    );
    let msg = load_err(&write(dir.path(), "overrun", &bin, parts));
    assert!(msg.contains("accessor 0 (POSITION of mesh 0 ('big') primitive 0)"), "{msg}");
    assert!(msg.contains("buffer view has 36"), "{msg}");
}

#[test]
fn non_triangle_primitive_is_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let lines = json!({"attributes": {"POSITION": pos}, "mode": 1});
    let tris = json!({"attributes": {"POSITION": pos}});

    let parts = scene_parts(
        vec![json!({"mesh": 0})],
        json!({"meshes": [{"name": "wire", "primitives": [lines.clone(), tris]}]}),
    );
    let s = load_ok(&write(dir.path(), "mixed", &bin, parts));
    assert_eq!(s.meshes.len(), 1);
    assert_eq!(s.meshes[0].name, "wire/1");
    assert_eq!(s.warnings, vec!["mesh 0 ('wire') primitive 0: mode LINES is not supported (only TRIANGLES): skipped"]);

    let parts = scene_parts(vec![json!({"mesh": 0})], json!({"meshes": [{"name": "wire", "primitives": [lines]}]}));
    let msg = load_err(&write(dir.path(), "onlylines", &bin, parts));
    assert!(msg.contains("nothing to render in scene 0"), "{msg}");
    assert!(msg.contains("mode LINES is not supported"), "{msg}");
}

#[test]
fn nan_vertex_drops_its_triangles_and_is_counted() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    // A fan of 4 triangles around vertex 0; vertex 2 is NaN (used by 2 triangles).
    let pos = bin.vec3(&[
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [f32::NAN, 1.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
    ]);
    let idx = bin.indices(&[0, 1, 2, 0, 2, 3, 0, 3, 4, 0, 4, 1, 0, 1, 1, 0, 1, 9]);
    let parts = scene_parts(
        vec![json!({"mesh": 0})],
        json!({"meshes": [{"name": "ball", "primitives": [{"attributes": {"POSITION": pos}, "indices": idx}]}]}),
    );
    let s = load_ok(&write(dir.path(), "nan", &bin, parts));
    assert_eq!(s.meshes[0].triangles.len(), 2);
    assert!(s.meshes[0].positions.iter().all(|p| p.is_finite()), "the NaN vertex is gone");
    assert!(s.meshes[0].triangles.iter().flatten().all(|&i| (i as usize) < s.meshes[0].positions.len()));
    assert_eq!(
        s.warnings,
        vec![
            "mesh 0 ('ball') primitive 0: dropped 2 triangles with non-finite vertices, 1 triangle with zero area, \
             1 triangle with out-of-range indices"
                .to_string()
        ]
    );
    // Re-indexing kept the surviving geometry intact.
    let tri = s.meshes[0].triangles[0].map(|i| s.meshes[0].positions[i as usize]);
    assert_eq!(tri, [Vec3::ZERO, Vec3::new(-1.0, 0.0, 0.0), Vec3::new(0.0, -1.0, 0.0)]);
}

#[test]
fn no_camera_and_orthographic_only() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let meshes = json!([{"primitives": [{"attributes": {"POSITION": pos}}]}]);
    let parts = json!({"scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}], "meshes": meshes});
    let msg = load_err(&write(dir.path(), "nocam", &bin, parts));
    assert!(msg.contains("no perspective camera in scene 0"), "{msg}");

    let parts = json!({
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0}, {"name": "top", "camera": 0}],
        "meshes": meshes,
        "cameras": [{"type": "orthographic", "orthographic": {"xmag": 1.0, "ymag": 1.0, "znear": 0.1, "zfar": 10.0}}],
    });
    let msg = load_err(&write(dir.path(), "ortho", &bin, parts));
    assert!(msg.contains("the camera on node 1 ('top') is orthographic, which is not supported"), "{msg}");
}

#[test]
fn no_mesh_at_all_is_the_no_geometry_error() {
    let dir = tempfile::tempdir().unwrap();
    let bin = Bin::default();
    let parts = scene_parts(vec![], json!({}));
    let mut d = doc(&bin, "empty.bin", parts);
    d["buffers"] = json!([]);
    let path = dir.path().join("empty.gltf");
    std::fs::write(&path, d.to_string()).unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("nothing to render in scene 0: no node in it has a mesh"), "{msg}");
}

/// Corrupt a valid GLB (with animation, indices, normals, materials) byte by
/// byte: every variant must load or fail with an error, never panic, and a
/// scene that loads must be free of NaN.
#[test]
fn corrupted_files_never_panic_or_yield_nan() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.vec3(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]);
    let nrm = bin.vec3(&[[0.0, 0.0, 1.0]; 4]);
    let idx = bin.indices(&[0, 1, 2, 0, 2, 3]);
    let t = bin.scalars(&[0.0, 1.0]);
    let tr = bin.vec3(&[[0.0; 3], [1.0, 2.0, 3.0]]);
    let ro = bin.vec4(&[[0.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 0.0]]);
    let parts = scene_parts(
        vec![json!({"mesh": 0, "children": [2]}), json!({"mesh": 0, "scale": [2.0, 2.0, 2.0]})],
        json!({
            "meshes": [{"primitives": [{"attributes": {"POSITION": pos, "NORMAL": nrm}, "indices": idx, "material": 0}]}],
            "materials": [{"pbrMetallicRoughness": {"metallicFactor": 0.0}, "emissiveFactor": [1.0, 1.0, 1.0]}],
            "animations": [{"samplers": [{"input": t, "output": tr}, {"input": t, "output": ro, "interpolation": "STEP"}],
                            "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}},
                                         {"sampler": 1, "target": {"node": 2, "path": "rotation"}}]}],
        }),
    );
    let mut d = doc(&bin, "unused", parts);
    d["buffers"] = json!([{"byteLength": bin.data.len()}]);
    let mut json_chunk = serde_json::to_vec(&d).unwrap();
    while !json_chunk.len().is_multiple_of(4) {
        json_chunk.push(b' ');
    }
    let total = 12 + 8 + json_chunk.len() + 8 + bin.data.len();
    let mut glb = Vec::new();
    glb.extend_from_slice(b"glTF");
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&(total as u32).to_le_bytes());
    glb.extend_from_slice(&(json_chunk.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&json_chunk);
    glb.extend_from_slice(&(bin.data.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"BIN\0");
    glb.extend_from_slice(&bin.data);
    let path = dir.path().join("fuzz.glb");
    std::fs::write(&path, &glb).unwrap();
    assert!(load(&path).is_ok(), "the uncorrupted file loads");

    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let bin_start = glb.len() - bin.data.len();
    let (mut ok, mut err) = (0, 0);
    for round in 0..600 {
        let mut f = glb.clone();
        match round % 4 {
            // A random byte anywhere.
            0 => {
                let i = (next() as usize) % f.len();
                f[i] = next() as u8;
            }
            // A digit of the JSON changed to another digit (keeps it parseable).
            1 => {
                let digits: Vec<usize> = (20..bin_start).filter(|&i| f[i].is_ascii_digit()).collect();
                let i = digits[(next() as usize) % digits.len()];
                f[i] = b'0' + (next() % 10) as u8;
            }
            // Binary payload bytes set to NaN / huge patterns.
            2 => {
                let i = bin_start + (next() as usize) % bin.data.len();
                f[i] = [0xFF, 0x7F, 0x80, 0x00][(next() % 4) as usize];
            }
            // Truncation.
            _ => f.truncate((next() as usize) % f.len()),
        }
        let p = dir.path().join("mutant.glb");
        std::fs::write(&p, &f).unwrap();
        let result = std::panic::catch_unwind(|| load(&p));
        let Ok(result) = result else { panic!("round {round}: the loader panicked") };
        match result {
            Err(e) => {
                err += 1;
                assert!(e.to_string().contains("mutant.glb"), "{e}");
            }
            Ok(s) => {
                ok += 1;
                for m in &s.meshes {
                    assert!(m.positions.iter().all(|v| v.is_finite()), "round {round}");
                    assert!(m.normals.iter().flatten().all(|v| v.is_finite()), "round {round}");
                    assert!(m.triangles.iter().flatten().all(|&i| (i as usize) < m.positions.len()));
                }
                for inst in &s.instances {
                    for t in [0.0, 0.3, 1.0, 2.0] {
                        let m = inst.transform.eval(t);
                        assert!(m.is_finite(), "round {round}: non-finite transform at t = {t}");
                    }
                }
                assert!(s.materials.iter().all(|m| m.emission.is_valid_radiance()));
            }
        }
    }
    assert!(ok > 0 && err > 0, "both outcomes occur: {ok} loaded, {err} refused");
}

#[test]
fn sparse_and_quantized_accessors() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    // Sparse: base triangle with vertex 2 replaced by (0, 3, 0).
    let pos = bin.triangle();
    let iv = bin.view(&2u32.to_le_bytes());
    let vv = bin.view(&[0.0f32, 3.0, 0.0].iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>());
    bin.accessors[pos]["sparse"] =
        json!({"count": 1, "indices": {"bufferView": iv, "componentType": 5125}, "values": {"bufferView": vv}});
    // KHR_mesh_quantization: normalised int16 positions (stride 8, padded).
    let q: Vec<u8> = [[0i16, 0, 0, 0], [32767, 0, 0, 0], [0, 0, -32767, 0]]
        .iter()
        .flatten()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let qv = bin.view(&q);
    bin.views[qv]["byteStride"] = json!(8);
    bin.accessors.push(json!({"bufferView": qv, "componentType": 5122, "normalized": true, "count": 3, "type": "VEC3"}));
    let qa = bin.accessors.len() - 1;
    let parts = scene_parts(
        vec![json!({"mesh": 0}), json!({"mesh": 1})],
        json!({
            "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]},
                       {"primitives": [{"attributes": {"POSITION": qa}}]}],
            "extensionsUsed": ["KHR_mesh_quantization"],
            "extensionsRequired": ["KHR_mesh_quantization"],
        }),
    );
    let s = load_ok(&write(dir.path(), "sparse", &bin, parts));
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.meshes[0].positions, vec![Vec3::ZERO, Vec3::X, Vec3::new(0.0, 3.0, 0.0)]);
    assert_eq!(s.meshes[1].positions, vec![Vec3::ZERO, Vec3::X, Vec3::new(0.0, 0.0, -1.0)]);
}

#[test]
fn unsupported_required_extension_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let parts = scene_parts(
        vec![json!({"mesh": 0})],
        json!({
            "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}],
            "extensionsUsed": ["KHR_draco_mesh_compression"],
            "extensionsRequired": ["KHR_draco_mesh_compression"],
        }),
    );
    let msg = load_err(&write(dir.path(), "draco", &bin, parts));
    assert!(msg.contains("requires extension 'KHR_draco_mesh_compression', which is not supported"), "{msg}");
}
