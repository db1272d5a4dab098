//! Helpers of the loader tests (`load.rs`, `load_errors.rs`): small glTF
//! files written by hand into a temporary directory.
#![allow(dead_code)] // each test binary uses its own subset

use std::path::{Path, PathBuf};

use glam::Vec3;
use serde_json::{Value, json};
use sweep_scene::{Scene, load};

/// A binary buffer under construction, with its views and accessors.
#[derive(Default)]
pub struct Bin {
    pub data: Vec<u8>,
    pub views: Vec<Value>,
    pub accessors: Vec<Value>,
}

impl Bin {
    pub fn view(&mut self, bytes: &[u8]) -> usize {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        let offset = self.data.len();
        self.data.extend_from_slice(bytes);
        self.views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len()}));
        self.views.len() - 1
    }
    pub fn floats(&mut self, v: &[f32], ty: &str, count: usize) -> usize {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&bytes);
        self.accessors.push(json!({"bufferView": view, "componentType": 5126, "count": count, "type": ty}));
        self.accessors.len() - 1
    }
    pub fn vec3(&mut self, v: &[[f32; 3]]) -> usize {
        self.floats(&v.concat(), "VEC3", v.len())
    }
    pub fn vec4(&mut self, v: &[[f32; 4]]) -> usize {
        self.floats(&v.concat(), "VEC4", v.len())
    }
    pub fn scalars(&mut self, v: &[f32]) -> usize {
        self.floats(v, "SCALAR", v.len())
    }
    pub fn indices(&mut self, v: &[u16]) -> usize {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&bytes);
        self.accessors.push(json!({"bufferView": view, "componentType": 5123, "count": v.len(), "type": "SCALAR"}));
        self.accessors.len() - 1
    }
    /// A triangle in the z = 0 plane, counter-clockwise seen from +Z.
    pub fn triangle(&mut self) -> usize {
        self.vec3(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    }
}

/// A complete glTF document: buffer 0 is `<bin_uri>`; `parts` supplies
/// scenes, nodes, meshes, cameras, materials, animations, …
pub fn doc(bin: &Bin, bin_uri: &str, parts: Value) -> Value {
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
pub fn write(dir: &Path, name: &str, bin: &Bin, parts: Value) -> PathBuf {
    let bin_name = format!("{name}.bin");
    std::fs::write(dir.join(&bin_name), &bin.data).unwrap();
    let path = dir.join(format!("{name}.gltf"));
    std::fs::write(&path, serde_json::to_vec_pretty(&doc(bin, &bin_name, parts)).unwrap()).unwrap();
    path
}

pub fn camera_parts() -> (Value, Value) {
    (
        json!({"name": "cam", "camera": 0, "translation": [0.0, 0.0, 5.0]}),
        json!([{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}}]),
    )
}

/// One scene: a camera node plus `nodes` (indices shift by one: the camera is node 0).
pub fn scene_parts(nodes: Vec<Value>, extra: Value) -> Value {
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

pub fn load_ok(path: &Path) -> Scene {
    match load(path) {
        Ok(s) => s,
        Err(e) => panic!("load failed: {e}"),
    }
}

pub fn load_err(path: &Path) -> String {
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

pub fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).length() < 1e-5
}

pub fn instance_pos(scene: &Scene, name: &str, t: f32) -> Vec3 {
    let inst = scene.instances.iter().find(|i| i.name == name).unwrap_or_else(|| panic!("no instance {name}"));
    inst.transform.eval(t).transform_point3(Vec3::ZERO)
}

pub fn base64(data: &[u8]) -> String {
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
