//! The glTF loader against small hand-built files (JSON + .bin written into a
//! temporary directory).

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use serde_json::{Value, json};
use sweep_scene::{MaterialKind, Scene, SceneError, load};

// ------------------------------------------------------------------ helpers

/// A binary buffer under construction, with its views and accessors.
#[derive(Default)]
struct Bin {
    data: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Bin {
    fn view(&mut self, bytes: &[u8]) -> usize {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        let offset = self.data.len();
        self.data.extend_from_slice(bytes);
        self.views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len()}));
        self.views.len() - 1
    }
    fn floats(&mut self, v: &[f32], ty: &str, count: usize) -> usize {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&bytes);
        self.accessors.push(json!({"bufferView": view, "componentType": 5126, "count": count, "type": ty}));
        self.accessors.len() - 1
    }
    fn vec3(&mut self, v: &[[f32; 3]]) -> usize {
        self.floats(&v.concat(), "VEC3", v.len())
    }
    fn vec4(&mut self, v: &[[f32; 4]]) -> usize {
        self.floats(&v.concat(), "VEC4", v.len())
    }
    fn scalars(&mut self, v: &[f32]) -> usize {
        self.floats(v, "SCALAR", v.len())
    }
    fn indices(&mut self, v: &[u16]) -> usize {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&bytes);
        self.accessors.push(json!({"bufferView": view, "componentType": 5123, "count": v.len(), "type": "SCALAR"}));
        self.accessors.len() - 1
    }
    /// A triangle in the z = 0 plane, counter-clockwise seen from +Z.
    fn triangle(&mut self) -> usize {
        self.vec3(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    }
}

/// A complete glTF document: buffer 0 is `<bin_uri>`; `parts` supplies
/// scenes, nodes, meshes, cameras, materials, animations, …
fn doc(bin: &Bin, bin_uri: &str, parts: Value) -> Value {
    let mut d = json!({
        "asset": {"version": "2.0"},
        "buffers": [{"uri": bin_uri, "byteLength": bin.data.len()}],
        "bufferViews": bin.views,
        "accessors": bin.accessors,
    });
    if let (Some(d), Some(p)) = (d.as_object_mut(), parts.as_object()) {
        for (k, v) in p {
            d.insert(k.clone(), v.clone());
        }
    }
    d
}

/// Write `<name>.gltf` and `<name>.bin` into `dir`.
fn write(dir: &Path, name: &str, bin: &Bin, parts: Value) -> PathBuf {
    let bin_name = format!("{name}.bin");
    std::fs::write(dir.join(&bin_name), &bin.data).unwrap();
    let path = dir.join(format!("{name}.gltf"));
    std::fs::write(&path, serde_json::to_vec_pretty(&doc(bin, &bin_name, parts)).unwrap()).unwrap();
    path
}

fn camera_parts() -> (Value, Value) {
    (
        json!({"name": "cam", "camera": 0, "translation": [0.0, 0.0, 5.0]}),
        json!([{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}}]),
    )
}

/// One scene: a camera node plus `nodes` (indices shift by one: the camera is node 0).
fn scene_parts(nodes: Vec<Value>, extra: Value) -> Value {
    let (cam, cameras) = camera_parts();
    let mut all = vec![cam];
    all.extend(nodes);
    let roots: Vec<usize> = (0..all.len()).collect();
    let mut p = json!({
        "scene": 0,
        "scenes": [{"nodes": roots}],
        "nodes": all,
        "cameras": cameras,
    });
    if let (Some(p), Some(e)) = (p.as_object_mut(), extra.as_object()) {
        for (k, v) in e {
            p.insert(k.clone(), v.clone());
        }
    }
    p
}

fn load_ok(path: &Path) -> Scene {
    match load(path) {
        Ok(s) => s,
        Err(e) => panic!("load failed: {e}"),
    }
}

fn load_err(path: &Path) -> String {
    match load(path) {
        Ok(_) => panic!("{} loaded but should not have", path.display()),
        Err(e) => {
            let msg = e.to_string();
            eprintln!("error: {msg}");
            assert!(!msg.contains('\n'), "error is not one line: {msg}");
            assert!(
                msg.contains(&*path.file_name().unwrap().to_string_lossy()),
                "error does not name the file: {msg}"
            );
            msg
        }
    }
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).length() < 1e-5
}

fn instance_pos(scene: &Scene, name: &str, t: f32) -> Vec3 {
    let inst = scene.instances.iter().find(|i| i.name == name).unwrap_or_else(|| panic!("no instance {name}"));
    inst.transform.eval(t).transform_point3(Vec3::ZERO)
}

fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (u32::from(c[0]) << 16) | (u32::from(*c.get(1).unwrap_or(&0)) << 8) | u32::from(*c.get(2).unwrap_or(&0));
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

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
