//! The glTF loader against small hand-built files (JSON + .bin written into a
//! temporary directory): what a valid file becomes. Malformed and hostile
//! files are in `load_errors.rs`; the helpers in `common/`.

mod common;

use common::*;
use glam::{Quat, Vec3};
use serde_json::json;
use sweep_scene::MaterialKind;

// -------------------------------------------------------------- happy path

#[test]
fn minimal_triangle_and_camera() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let parts = scene_parts(
        vec![json!({"name": "tri", "mesh": 0})],
        json!({"meshes": [{"name": "tri", "primitives": [{"attributes": {"POSITION": pos}}]}]}),
    );
    let path = write(dir.path(), "minimal", &bin, parts);
    let s = load_ok(&path);

    assert_eq!(s.source, path);
    assert_eq!(s.meshes.len(), 1);
    assert_eq!(s.meshes[0].name, "tri");
    assert_eq!(s.meshes[0].triangles, vec![[0, 1, 2]], "implicit indices 0..n");
    assert_eq!(s.meshes[0].positions[1], Vec3::X);
    assert!(s.meshes[0].normals.is_none());
    assert_eq!(s.instances.len(), 1);
    assert_eq!(s.triangle_count(), 1);
    assert_eq!(s.camera.name, "cam");
    assert!((s.camera.yfov - 0.8).abs() < 1e-6);
    assert!(close(s.camera.transform.eval(0.0).transform_point3(Vec3::ZERO), Vec3::new(0.0, 0.0, 5.0)));
    // No material: the documented default, silently.
    assert_eq!(s.materials.len(), 1);
    assert_eq!(s.material_of(0).kind, MaterialKind::Diffuse { albedo: sweep_math::Rgb::splat(0.8) });
    assert_eq!(s.animation_end, 0.0);
    assert!(s.warnings.is_empty(), "unexpected warnings: {:?}", s.warnings);
    assert_eq!(s.hints, sweep_scene::RenderHints::default());
}

#[test]
fn indexed_mesh_with_normals() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.vec3(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]);
    let nrm = bin.vec3(&[[0.0, 0.0, 2.0]; 4]);
    let idx = bin.indices(&[0, 1, 2, 0, 2, 3]);
    let parts = scene_parts(
        vec![json!({"mesh": 0})],
        json!({"meshes": [{"primitives": [{"attributes": {"POSITION": pos, "NORMAL": nrm}, "indices": idx}]}]}),
    );
    let s = load_ok(&write(dir.path(), "quad", &bin, parts));
    assert_eq!(s.meshes[0].triangles, vec![[0, 1, 2], [0, 2, 3]]);
    let n = s.meshes[0].normals.as_ref().expect("normals");
    assert!(n.iter().all(|v| close(*v, Vec3::Z)), "normals are normalised: {n:?}");
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
}

#[test]
fn hierarchy_composes_parent_translation_and_child_rotation() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.vec3(&[[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 0.0, 1.0]]);
    let q = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2).to_array();
    // node 1 = parent (translation), node 2 = child (rotation + mesh),
    // node 3 = a second user of the same mesh.
    let (cam, cameras) = camera_parts();
    let parts = json!({
        "scenes": [{"nodes": [0, 1, 3]}],
        "nodes": [
            cam,
            {"name": "parent", "translation": [0.0, 0.0, -5.0], "children": [2]},
            {"name": "child", "rotation": q, "mesh": 0},
            {"name": "other", "translation": [10.0, 0.0, 0.0], "mesh": 0},
        ],
        "cameras": cameras,
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}],
    });
    let s = load_ok(&write(dir.path(), "hierarchy", &bin, parts));

    assert_eq!(s.meshes.len(), 1, "a mesh used by two nodes is stored once");
    assert_eq!(s.instances.len(), 2);
    let child = s.instances.iter().find(|i| i.name == "child").unwrap();
    assert_eq!(child.transform.chain.len(), 2, "parent then child");
    let m = child.transform.eval(0.0);
    // +90° about Y maps +X to -Z; then the parent moves it to z = -5.
    let p = m.transform_point3(s.meshes[0].positions[0]);
    assert!(close(p, Vec3::new(0.0, 0.0, -6.0)), "{p:?}");
    let p = m.transform_point3(s.meshes[0].positions[2]);
    assert!(close(p, Vec3::new(1.0, 0.0, -6.0)), "{p:?}");
    let other = s.instances.iter().find(|i| i.name == "other").unwrap();
    assert_eq!(other.mesh, child.mesh);
    assert!(close(other.transform.eval(0.0).transform_point3(Vec3::X), Vec3::new(11.0, 0.0, 0.0)));
}

#[test]
fn node_matrix_is_used_as_is() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    // Column-major: uniform scale 2, translation (1, 2, 3).
    let m = [2.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 1.0, 2.0, 3.0, 1.0];
    let parts = scene_parts(
        vec![json!({"name": "m", "matrix": m, "mesh": 0})],
        json!({"meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}]}),
    );
    let s = load_ok(&write(dir.path(), "matrix", &bin, parts));
    let p = s.instances[0].transform.eval(0.0).transform_point3(Vec3::X);
    assert!(close(p, Vec3::new(3.0, 2.0, 3.0)), "{p:?}");
    assert!(s.instances[0].transform.as_fixed().is_some());
}

// -------------------------------------------------------------- animation

#[test]
fn linear_step_and_cubic_spline_channels() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let t02 = bin.scalars(&[0.0, 2.0]);
    let t01 = bin.scalars(&[0.0, 1.0]);
    let lin = bin.vec3(&[[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]]);
    let step = bin.vec3(&[[0.0, 1.0, 0.0], [0.0, 2.0, 0.0]]);
    // CUBICSPLINE: (in, value, out) per key; zero tangents give smoothstep.
    let z = [0.0; 3];
    let cubic = bin.vec3(&[z, z, z, z, [0.0, 0.0, 1.0], z]);
    let half_turn = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2).to_array();
    let rot = bin.vec4(&[[0.0, 0.0, 0.0, 1.0], half_turn]);
    let mesh = json!({"mesh": 0});
    let named = |n: &str| {
        let mut m = mesh.clone();
        m["name"] = json!(n);
        m
    };
    let parts = scene_parts(
        vec![named("lin"), named("step"), named("cubic"), named("rot")],
        json!({
            "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}],
            "animations": [{
                "name": "move",
                "samplers": [
                    {"input": t02, "output": lin, "interpolation": "LINEAR"},
                    {"input": t01, "output": step, "interpolation": "STEP"},
                    {"input": t02, "output": cubic, "interpolation": "CUBICSPLINE"},
                    {"input": t01, "output": rot},
                ],
                "channels": [
                    {"sampler": 0, "target": {"node": 1, "path": "translation"}},
                    {"sampler": 1, "target": {"node": 2, "path": "translation"}},
                    {"sampler": 2, "target": {"node": 3, "path": "translation"}},
                    {"sampler": 3, "target": {"node": 4, "path": "rotation"}},
                ],
            }],
        }),
    );
    let s = load_ok(&write(dir.path(), "anim", &bin, parts));
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.animation_end, 2.0);

    // LINEAR: at keys, between, and clamped after the last.
    assert!(close(instance_pos(&s, "lin", 0.0), Vec3::ZERO));
    assert!(close(instance_pos(&s, "lin", 0.5), Vec3::new(1.0, 0.0, 0.0)));
    assert!(close(instance_pos(&s, "lin", 2.0), Vec3::new(4.0, 0.0, 0.0)));
    assert!(close(instance_pos(&s, "lin", 9.0), Vec3::new(4.0, 0.0, 0.0)));
    // STEP holds until the next key.
    assert!(close(instance_pos(&s, "step", 0.0), Vec3::Y));
    assert!(close(instance_pos(&s, "step", 0.99), Vec3::Y));
    assert!(close(instance_pos(&s, "step", 1.0), Vec3::new(0.0, 2.0, 0.0)));
    // CUBICSPLINE with zero tangents: smoothstep 3s² − 2s³.
    assert!(close(instance_pos(&s, "cubic", 0.0), Vec3::ZERO));
    assert!(close(instance_pos(&s, "cubic", 1.0), Vec3::new(0.0, 0.0, 0.5)));
    assert!(close(instance_pos(&s, "cubic", 0.5), Vec3::new(0.0, 0.0, 0.15625)));
    assert!(close(instance_pos(&s, "cubic", 2.0), Vec3::new(0.0, 0.0, 1.0)));
    // LINEAR rotation (default interpolation): slerp, 45° at t = 0.5.
    let rot = s.instances.iter().find(|i| i.name == "rot").unwrap();
    assert!(rot.transform.as_fixed().is_none());
    let p = rot.transform.eval(0.5).transform_point3(Vec3::X);
    let a = std::f32::consts::FRAC_PI_4;
    assert!(close(p, Vec3::new(a.cos(), 0.0, -a.sin())), "{p:?}");
    let p = rot.transform.eval(1.0).transform_point3(Vec3::X);
    assert!(close(p, Vec3::new(0.0, 0.0, -1.0)), "{p:?}");
}

#[test]
fn later_channel_replaces_earlier_with_warning_and_weights_are_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let t = bin.scalars(&[0.0, 1.0]);
    let a = bin.vec3(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]);
    let b = bin.vec3(&[[0.0, 0.0, 0.0], [0.0, 3.0, 0.0]]);
    let w = bin.scalars(&[0.0, 1.0]);
    let t3 = bin.scalars(&[0.0, 3.0]);
    let parts = scene_parts(
        vec![json!({"name": "box", "mesh": 0})],
        json!({
            "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}],
            "animations": [
                {"name": "first", "samplers": [{"input": t, "output": a}],
                 "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}]},
                {"name": "second", "samplers": [{"input": t, "output": b}, {"input": t3, "output": w}],
                 "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}},
                              {"sampler": 1, "target": {"node": 1, "path": "weights"}}]},
            ],
        }),
    );
    let s = load_ok(&write(dir.path(), "replace", &bin, parts));
    assert!(close(instance_pos(&s, "box", 1.0), Vec3::new(0.0, 3.0, 0.0)), "the later channel wins");
    assert_eq!(s.warnings.len(), 2, "{:?}", s.warnings);
    assert!(s.warnings.iter().any(|w| w.contains("animation 1 ('second') channel 0 replaces animation 0 ('first')")
        && w.contains("'box'")), "{:?}", s.warnings);
    assert!(s.warnings.iter().any(|w| w.contains("morph target weights ignored")), "{:?}", s.warnings);
    assert_eq!(s.animation_end, 1.0, "ignored weight channels do not extend the animation");
}

#[test]
fn bad_animation_is_an_error_naming_the_channel() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let t = bin.scalars(&[1.0, 0.5]);
    let v = bin.vec3(&[[0.0; 3], [1.0, 0.0, 0.0]]);
    let parts = scene_parts(
        vec![json!({"name": "box", "mesh": 0})],
        json!({
            "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}],
            "animations": [{"name": "walk", "samplers": [{"input": t, "output": v}],
                            "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}]}],
        }),
    );
    let msg = load_err(&write(dir.path(), "badanim", &bin, parts));
    assert!(msg.contains("animation 0 ('walk') channel 0"), "{msg}");
    assert!(msg.contains("node 1 ('box') translation"), "{msg}");
    assert!(msg.contains("is not greater than the previous one"), "{msg}");
}

#[test]
fn non_finite_node_transform_is_an_error_naming_the_node() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let parts = scene_parts(vec![], json!({"meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}]}));
    // 1e39 overflows f32 to infinity.
    let mut text = serde_json::to_string(&doc(&bin, "inf.bin", parts)).unwrap();
    text = text.replace(r#""nodes":[{"#, r#""nodes":[{"name":"far","mesh":0,"translation":[1e39,0,0]},{"#);
    let text = text.replace(r#""scenes":[{"nodes":[0]}]"#, r#""scenes":[{"nodes":[0,1]}]"#);
    std::fs::write(dir.path().join("inf.bin"), &bin.data).unwrap();
    let path = dir.path().join("inf.gltf");
    std::fs::write(&path, text).unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("node 0 ('far')"), "{msg}");
    assert!(msg.contains("translation") && msg.contains("not finite"), "{msg}");
}

// Materials: tests/materials.rs.

// ------------------------------------------------------------------ hints

#[test]
fn render_hints_from_root_and_scene_extras() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let mut parts = scene_parts(
        vec![json!({"mesh": 0})],
        json!({
            "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}],
            "extras": {"fps": 24, "frames": 10, "width": 320, "height": 200, "shutter": 0.5, "author": "x"},
        }),
    );
    parts["scenes"][0]["extras"] = json!({"fps": 12.5, "width": "wide", "frames": 2.0});
    let s = load_ok(&write(dir.path(), "hints", &bin, parts));
    assert_eq!(s.hints.fps, Some(12.5), "the scene's keys win");
    assert_eq!(s.hints.frames, Some(2));
    assert_eq!(s.hints.width, Some(320), "a badly typed scene key is ignored, the root's stays");
    assert_eq!(s.hints.height, Some(200));
    assert_eq!(s.hints.shutter, Some(0.5));
    assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
    assert!(s.warnings[0].contains("scene 0 extras: render hint 'width' must be a positive integer"), "{:?}", s.warnings);
}

// ---------------------------------------------------------- other formats

#[test]
fn glb_and_data_uri_load_the_same_scene() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let pos = bin.triangle();
    let idx = bin.indices(&[0, 2, 1]);
    let parts = scene_parts(
        vec![json!({"mesh": 0})],
        json!({"meshes": [{"primitives": [{"attributes": {"POSITION": pos}, "indices": idx}]}]}),
    );

    // Data URI.
    let uri = format!("data:application/octet-stream;base64,{}", base64(&bin.data));
    let path = dir.path().join("embedded.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc(&bin, &uri, parts.clone())).unwrap()).unwrap();
    let s = load_ok(&path);
    assert_eq!(s.meshes[0].triangles, vec![[0, 2, 1]]);
    assert_eq!(s.meshes[0].positions[2], Vec3::Y);

    // GLB: buffer 0 without uri is the BIN chunk.
    let mut d = doc(&bin, "unused", parts);
    d["buffers"] = json!([{"byteLength": bin.data.len()}]);
    let mut json_chunk = serde_json::to_vec(&d).unwrap();
    while !json_chunk.len().is_multiple_of(4) {
        json_chunk.push(b' ');
    }
    let mut bin_chunk = bin.data.clone();
    while !bin_chunk.len().is_multiple_of(4) {
        bin_chunk.push(0);
    }
    let total = 12 + 8 + json_chunk.len() + 8 + bin_chunk.len();
    let mut glb = Vec::new();
    glb.extend_from_slice(b"glTF");
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&(total as u32).to_le_bytes());
    glb.extend_from_slice(&(json_chunk.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&json_chunk);
    glb.extend_from_slice(&(bin_chunk.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"BIN\0");
    glb.extend_from_slice(&bin_chunk);
    let path = dir.path().join("binary.glb");
    std::fs::write(&path, &glb).unwrap();
    let g = load_ok(&path);
    assert_eq!(g.meshes[0].triangles, s.meshes[0].triangles);
    assert_eq!(g.meshes[0].positions, s.meshes[0].positions);

    // A truncated GLB is an error, not a panic.
    let path = dir.path().join("truncated.glb");
    std::fs::write(&path, &glb[..glb.len() - 8]).unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("malformed glTF: GLB container"), "{msg}");
}
