//! The loader's reading of `KHR_lights_punctual`, the light-units hint, the
//! camera's `aspectRatio`, and the list of files a scene depends on, from
//! small glTF files written here.

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3, Vec3A};
use serde_json::{Value, json};
use sweep_scene::{LightKind, LightUnits, Scene, load, scene_files};

/// One triangle (positions at byte 0, 36 bytes) plus, from byte 36, key
/// times [0, 1] and two VEC3 translations (24 bytes) for an animation.
fn bin() -> Vec<u8> {
    let tri = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let times = [0.0, 1.0];
    let translations = [0.0, 1.0, 0.0, 2.0, 0.0, 4.0];
    let floats: Vec<f32> = [&tri[..], &times, &translations].concat();
    floats.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A document with a camera (node 0), a triangle (node 1) and `lights`
/// on nodes 2.. (`light_nodes`); `extra` keys are merged into the root.
fn doc(bin_uri: &str, lights: Value, light_nodes: Vec<Value>, extra: Value) -> Value {
    let mut nodes = vec![
        json!({"name": "cam", "camera": 0, "translation": [0.0, 0.0, 5.0]}),
        json!({"name": "tri", "mesh": 0}),
    ];
    nodes.extend(light_nodes);
    let roots: Vec<usize> = (0..nodes.len()).collect();
    let mut d = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensionsRequired": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": lights}},
        "buffers": [{"uri": bin_uri, "byteLength": 68}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 8},
            {"buffer": 0, "byteOffset": 44, "byteLength": 24}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0.0], "max": [1.0]},
            {"bufferView": 2, "componentType": 5126, "count": 2, "type": "VEC3"}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1, "aspectRatio": 1.5}}],
        "nodes": nodes,
        "scenes": [{"nodes": roots}],
        "scene": 0
    });
    if let (Some(d), Some(e)) = (d.as_object_mut(), extra.as_object()) {
        for (k, v) in e {
            d.insert(k.clone(), v.clone());
        }
    }
    d
}

fn write(dir: &Path, name: &str, bin_name: &str, d: &Value) -> PathBuf {
    std::fs::write(dir.join(bin_name), bin()).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_vec_pretty(d).unwrap()).unwrap();
    p
}

fn three_lights() -> (Value, Vec<Value>) {
    let lights = json!([
        {"name": "bulb", "type": "point", "color": [1.0, 0.5, 0.25], "intensity": 683.0, "range": 3.0},
        {"name": "cone", "type": "spot", "intensity": 100.0, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.6}},
        {"name": "sun", "type": "directional", "intensity": 2.0, "range": 7.0}
    ]);
    // The sun's node is rotated 90° about +X: its −Z points to −Y (down).
    let q = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    let nodes = vec![
        json!({"name": "bulb_node", "translation": [0.0, 2.0, 0.0], "extensions": {"KHR_lights_punctual": {"light": 0}}}),
        json!({"name": "cone_node", "extensions": {"KHR_lights_punctual": {"light": 1}}}),
        json!({"name": "sun_node", "rotation": q.to_array(), "extensions": {"KHR_lights_punctual": {"light": 2}}}),
    ];
    (lights, nodes)
}

fn load_ok(p: &Path) -> Scene {
    load(p).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn point_spot_and_directional_lights_load_with_their_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let (lights, nodes) = three_lights();
    let p = write(dir.path(), "lamps.gltf", "lamps.bin", &doc("lamps.bin", lights, nodes, json!({})));
    let s = load_ok(&p);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.lights.len(), 3);
    let (bulb, cone, sun) = (&s.lights[0], &s.lights[1], &s.lights[2]);

    assert_eq!(bulb.name, "bulb");
    assert_eq!(bulb.kind, LightKind::Point);
    // color × intensity, in the file's candela.
    assert_eq!(bulb.intensity.to_array(), [683.0, 341.5, 170.75]);
    assert_eq!(bulb.range, Some(3.0));
    let (p0, _) = bulb.frame(0.0);
    assert_eq!(Vec3::from(p0), Vec3::new(0.0, 2.0, 0.0));
    assert!(bulb.reaches(2.999) && !bulb.reaches(3.0));

    assert_eq!(cone.kind, LightKind::Spot { inner: 0.2, outer: 0.6 });
    assert_eq!(cone.intensity.to_array(), [100.0; 3]);
    assert_eq!(cone.range, None);
    // An unrotated node emits along −Z.
    let (_, axis) = cone.frame(0.0);
    assert!((axis - Vec3A::new(0.0, 0.0, -1.0)).length() < 1e-6, "{axis:?}");

    assert_eq!(sun.kind, LightKind::Directional);
    // `range` means nothing to a directional light.
    assert_eq!(sun.range, None);
    let (_, down) = sun.frame(0.0);
    assert!((down - Vec3A::new(0.0, -1.0, 0.0)).length() < 1e-6, "{down:?}");

    // Blender's convention by default; the camera's aspect ratio is kept.
    assert_eq!(s.light_units, LightUnits::Blender);
    assert_eq!(s.aspect_ratio, Some(1.5));
    assert!(s.has_emitter());
}

#[test]
fn spot_defaults_follow_the_specification() {
    let dir = tempfile::tempdir().unwrap();
    let lights = json!([{"type": "spot"}]);
    let nodes = vec![json!({"extensions": {"KHR_lights_punctual": {"light": 0}}})];
    let s = load_ok(&write(dir.path(), "s.gltf", "s.bin", &doc("s.bin", lights, nodes, json!({}))));
    // innerConeAngle 0, outerConeAngle π/4, colour white, intensity 1.
    assert_eq!(s.lights[0].kind, LightKind::Spot { inner: 0.0, outer: std::f32::consts::FRAC_PI_4 });
    assert_eq!(s.lights[0].intensity.to_array(), [1.0; 3]);
    assert_eq!(s.lights[0].name, "light0");
}

#[test]
fn an_animated_light_node_follows_its_channel() {
    let dir = tempfile::tempdir().unwrap();
    let lights = json!([{"type": "point", "intensity": 10.0}]);
    // Node 2 (the light) translates from (0,1,0) to (2,0,4) over [0, 1] s, under a parent offset.
    let nodes = vec![
        json!({"name": "rig", "translation": [0.0, 0.0, -1.0], "children": [3]}),
        json!({"name": "lamp", "extensions": {"KHR_lights_punctual": {"light": 0}}}),
    ];
    let mut d = doc("a.bin", lights, nodes, json!({
        "animations": [{"channels": [{"sampler": 0, "target": {"node": 3, "path": "translation"}}],
                        "samplers": [{"input": 1, "output": 2, "interpolation": "LINEAR"}]}]
    }));
    // Node 3 is a child of node 2, not a root.
    d["scenes"][0]["nodes"] = json!([0, 1, 2]);
    let s = load_ok(&write(dir.path(), "a.gltf", "a.bin", &d));
    assert_eq!(s.lights.len(), 1);
    assert_eq!(s.lights[0].name, "lamp");
    assert_eq!(s.animation_end, 1.0);
    let at = |t: f32| Vec3::from(s.lights[0].frame(t).0);
    assert!((at(0.0) - Vec3::new(0.0, 1.0, -1.0)).length() < 1e-6);
    assert!((at(0.5) - Vec3::new(1.0, 0.5, 1.0)).length() < 1e-6, "{:?}", at(0.5));
    assert!((at(2.0) - Vec3::new(2.0, 0.0, 3.0)).length() < 1e-6);
    assert!(s.lights[0].transform.varies_in(0.0, 1.0));
}

#[test]
fn light_units_hint_and_invalid_values() {
    let dir = tempfile::tempdir().unwrap();
    let lights = json!([
        {"type": "point", "intensity": -1.0},
        {"type": "spot", "spot": {"innerConeAngle": 1.0, "outerConeAngle": 0.5}, "range": -2.0},
        {"type": "area"}
    ]);
    let nodes = (0..3).map(|i| json!({"extensions": {"KHR_lights_punctual": {"light": i}}})).collect();
    let p = write(dir.path(), "u.gltf", "u.bin", &doc("u.bin", lights, nodes, json!({"extras": {"light_units": "literal"}})));
    let s = load_ok(&p);
    assert_eq!(s.light_units, LightUnits::Literal);
    // The negative intensity and the unknown type drop their lights; the
    // spot is repaired (inner clamped to outer, range ignored).
    assert_eq!(s.lights.len(), 1, "{:?}", s.lights);
    assert_eq!(s.lights[0].kind, LightKind::Spot { inner: 0.5, outer: 0.5 });
    assert_eq!(s.lights[0].range, None);
    let w = s.warnings.join("\n");
    assert!(w.contains("light 0") && w.contains("intensity -1"), "{w}");
    assert!(w.contains("light 1") && w.contains("innerConeAngle 1 clamped to 0.5") && w.contains("range -2"), "{w}");
    assert!(w.contains("light 2") && w.contains("type 'area'"), "{w}");

    // A bad hint is a warning and the default stands.
    let (lights, nodes) = three_lights();
    let p = write(dir.path(), "h.gltf", "h.bin", &doc("h.bin", lights, nodes, json!({"extras": {"light_units": "lumens"}})));
    let s = load_ok(&p);
    assert_eq!(s.light_units, LightUnits::Blender);
    assert!(s.warnings.iter().any(|w| w.contains("light_units")), "{:?}", s.warnings);
}

#[test]
fn a_node_naming_a_missing_light_is_malformed() {
    let dir = tempfile::tempdir().unwrap();
    let nodes = vec![json!({"name": "lost", "extensions": {"KHR_lights_punctual": {"light": 4}}})];
    let p = write(dir.path(), "m.gltf", "m.bin", &doc("m.bin", json!([]), nodes, json!({})));
    let e = load(&p).unwrap_err().to_string();
    assert!(e.contains("m.gltf") && e.contains("node 2 ('lost')") && e.contains("light 4"), "{e}");
}

#[test]
fn a_scene_without_lights_or_emission_has_no_emitter() {
    let dir = tempfile::tempdir().unwrap();
    let mut d = doc("n.bin", json!([]), vec![], json!({}));
    d.as_object_mut().unwrap().remove("extensionsRequired");
    let s = load_ok(&write(dir.path(), "n.gltf", "n.bin", &d));
    assert!(!s.has_emitter());
    // A black light is no emitter either.
    let d = doc("b.bin", json!([{"type": "point", "intensity": 0.0}]), vec![json!({"extensions": {"KHR_lights_punctual": {"light": 0}}})], json!({}));
    let s = load_ok(&write(dir.path(), "b.gltf", "b.bin", &d));
    assert_eq!(s.lights.len(), 1);
    assert!(!s.has_emitter());
}

#[test]
fn invalid_aspect_ratio_is_ignored_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let mut d = doc("r.bin", json!([{"type": "point"}]), vec![json!({"extensions": {"KHR_lights_punctual": {"light": 0}}})], json!({}));
    d["cameras"][0]["perspective"]["aspectRatio"] = json!(-2.0);
    let s = load_ok(&write(dir.path(), "r.gltf", "r.bin", &d));
    assert_eq!(s.aspect_ratio, None);
    assert!(s.warnings.iter().any(|w| w.contains("aspectRatio -2")), "{:?}", s.warnings);
}

#[test]
fn scene_files_lists_the_scene_its_buffers_and_images_decoded() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("tex")).unwrap();
    let mut d = doc("my%20scene.bin", json!([{"type": "point"}]), vec![json!({"extensions": {"KHR_lights_punctual": {"light": 0}}})], json!({}));
    d["images"] = json!([
        {"uri": "tex/wood%231.png"},
        {"uri": "data:image/png;base64,AAAA"},
        {"uri": "tex/wood%231.png"},
        {"bufferView": 0, "mimeType": "image/png"}
    ]);
    let p = write(dir.path(), "my scene.gltf", "my scene.bin", &d);
    let files = scene_files(&p).unwrap();
    let names: Vec<&str> = files.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["my scene.gltf", "my scene.bin", "tex/wood#1.png"]);
    assert_eq!(files[1].path, dir.path().join("my scene.bin"));
    assert_eq!(files[1].uri.as_deref(), Some("my%20scene.bin"));
    assert_eq!(files[2].path, dir.path().join("tex/wood#1.png"));
    // The loader reads the same buffer file (the scene loads).
    load_ok(&p);

    // A GLB: the BIN chunk is inside, so only the file itself.
    let mut g = doc("x.bin", json!([]), vec![], json!({}));
    g["buffers"] = json!([{"byteLength": 68}]);
    let json_bytes = {
        let mut j = serde_json::to_vec(&g).unwrap();
        while j.len() % 4 != 0 {
            j.push(b' ');
        }
        j
    };
    let b = bin();
    let mut glb = Vec::new();
    glb.extend_from_slice(b"glTF");
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&((12 + 8 + json_bytes.len() + 8 + b.len()) as u32).to_le_bytes());
    glb.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&json_bytes);
    glb.extend_from_slice(&(b.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"BIN\0");
    glb.extend_from_slice(&b);
    let gp = dir.path().join("packed.glb");
    std::fs::write(&gp, glb).unwrap();
    let files = scene_files(&gp).unwrap();
    assert_eq!(files.len(), 1);
    assert_eq!(files[0].name, "packed.glb");
    load_ok(&gp);

    // An unsupported scheme is the loader's error too.
    let mut h = doc("http://example.com/x.bin", json!([]), vec![], json!({}));
    h.as_object_mut().unwrap().remove("extensionsRequired");
    let hp = dir.path().join("remote.gltf");
    std::fs::write(&hp, serde_json::to_vec(&h).unwrap()).unwrap();
    let e = scene_files(&hp).unwrap_err().to_string();
    assert!(e.contains("URI scheme"), "{e}");
}
