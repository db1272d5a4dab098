//! The writer produces valid glTF: every demo scene parses, its accessors fit
//! its buffer, the `gltf` crate imports it, and what it reads back is what
//! the scene said.

use serde_json::Value;
use std::path::Path;
use sweep_math::{Affine3A, AnimatedTransform, Interpolation, Mat3A, NodeMotion, Quat, Rgb, Vec3, Vec3A};
use sweep_scene::builder::{rotate_keys, scale_keys, track, translate_keys};
use sweep_scene::{Camera, Material, MaterialKind, Pbr, RenderHints, Scene, SceneBuilder, shapes};
use sweep_scenegen::{demos, write_gltf};

fn write(scene: &Scene, dir: &Path, name: &str) -> (Value, Vec<u8>) {
    let path = dir.join(format!("{name}.gltf"));
    write_gltf(scene, &path).unwrap();
    let doc: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let bin = std::fs::read(dir.join(format!("{name}.bin"))).unwrap();
    (doc, bin)
}

fn type_size(ty: &str) -> u64 {
    match ty {
        "SCALAR" => 1,
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" => 4,
        "MAT4" => 16,
        other => panic!("accessor type {other}"),
    }
}

/// Buffers, views and accessors line up with the .bin; primitives and
/// samplers reference sensible accessors.
fn check_layout(doc: &Value, bin: &[u8]) {
    assert_eq!(doc["asset"]["version"], "2.0");
    let buffers = doc["buffers"].as_array().unwrap();
    assert_eq!(buffers.len(), 1);
    assert_eq!(buffers[0]["byteLength"].as_u64().unwrap(), bin.len() as u64);
    let views = doc["bufferViews"].as_array().unwrap();
    for v in views {
        let off = v["byteOffset"].as_u64().unwrap();
        let len = v["byteLength"].as_u64().unwrap();
        assert_eq!(off % 4, 0);
        assert!(off + len <= bin.len() as u64);
    }
    let accessors = doc["accessors"].as_array().unwrap();
    for a in accessors {
        let view = &views[a["bufferView"].as_u64().unwrap() as usize];
        let count = a["count"].as_u64().unwrap();
        assert!(count > 0);
        let comp = match a["componentType"].as_u64().unwrap() {
            5126 | 5125 => 4,
            c => panic!("component type {c}"),
        };
        let need = a.get("byteOffset").and_then(Value::as_u64).unwrap_or(0) + count * comp * type_size(a["type"].as_str().unwrap());
        assert_eq!(need, view["byteLength"].as_u64().unwrap(), "tightly packed, one accessor per view");
    }
    let float_at = |off: usize| f32::from_le_bytes(bin[off..off + 4].try_into().unwrap());
    let u32_at = |off: usize| u32::from_le_bytes(bin[off..off + 4].try_into().unwrap());
    for m in doc["meshes"].as_array().unwrap() {
        for p in m["primitives"].as_array().unwrap() {
            let pos = &accessors[p["attributes"]["POSITION"].as_u64().unwrap() as usize];
            let (min, max) = (pos["min"].as_array().unwrap(), pos["max"].as_array().unwrap());
            assert_eq!((min.len(), max.len()), (3, 3));
            let n = pos["count"].as_u64().unwrap() as usize;
            let base = views[pos["bufferView"].as_u64().unwrap() as usize]["byteOffset"].as_u64().unwrap() as usize;
            for i in 0..n {
                for c in 0..3 {
                    // JSON numbers are the shortest decimals that read back as the f32.
                    let x = float_at(base + 4 * (3 * i + c));
                    assert!(x >= min[c].as_f64().unwrap() as f32 && x <= max[c].as_f64().unwrap() as f32);
                }
            }
            if let Some(nrm) = p["attributes"].get("NORMAL") {
                assert_eq!(accessors[nrm.as_u64().unwrap() as usize]["count"].as_u64().unwrap() as usize, n);
            }
            let idx = &accessors[p["indices"].as_u64().unwrap() as usize];
            assert_eq!(idx["componentType"], 5125);
            let ic = idx["count"].as_u64().unwrap() as usize;
            assert_eq!(ic % 3, 0);
            let ibase = views[idx["bufferView"].as_u64().unwrap() as usize]["byteOffset"].as_u64().unwrap() as usize;
            for i in 0..ic {
                assert!((u32_at(ibase + 4 * i) as usize) < n);
            }
            assert!((p["material"].as_u64().unwrap() as usize) < doc["materials"].as_array().unwrap().len());
        }
    }
    for anim in doc.get("animations").and_then(Value::as_array).into_iter().flatten() {
        for s in anim["samplers"].as_array().unwrap() {
            let input = &accessors[s["input"].as_u64().unwrap() as usize];
            assert!(input.get("min").is_some() && input.get("max").is_some(), "sampler inputs need min/max");
            let output = &accessors[s["output"].as_u64().unwrap() as usize];
            let per_key = if s["interpolation"] == "CUBICSPLINE" { 3 } else { 1 };
            assert_eq!(output["count"].as_u64().unwrap(), per_key * input["count"].as_u64().unwrap());
        }
    }
}

fn chain_nodes(s: &Scene) -> usize {
    s.instances.iter().map(|i| i.transform.chain.len().max(1)).sum::<usize>() + s.camera.transform.chain.len().max(1)
}
fn track_count(s: &Scene) -> usize {
    s.instances
        .iter()
        .map(|i| &i.transform)
        .chain(std::iter::once(&s.camera.transform))
        .flat_map(|t| &t.chain)
        .map(|n| n.translation.is_some() as usize + n.rotation.is_some() as usize + n.scale.is_some() as usize)
        .sum()
}

/// World matrix of the first node carrying `key` ("mesh" / "camera") named
/// `name`, from the gltf crate's view of the file, evaluating channels at `t`
/// with our own Track (the file's keys, read back by gltf).
fn gltf_world(doc: &gltf::Document, buffers: &[gltf::buffer::Data], name: &str, camera: bool, t: f32) -> Affine3A {
    // Parent links.
    let mut parent = vec![None; doc.nodes().len()];
    for n in doc.nodes() {
        for c in n.children() {
            parent[c.index()] = Some(n.index());
        }
    }
    let node = doc
        .nodes()
        .find(|n| n.name() == Some(name) && (if camera { n.camera().is_some() } else { n.mesh().is_some() }))
        .unwrap_or_else(|| panic!("no node {name}"));
    let local = |n: gltf::Node| -> Affine3A {
        let mut motion = match n.transform() {
            gltf::scene::Transform::Matrix { matrix } => NodeMotion::fixed(Affine3A::from_mat4(glam::Mat4::from_cols_array_2d(&matrix))),
            gltf::scene::Transform::Decomposed { translation, rotation, scale } => NodeMotion::from_trs(sweep_math::Trs {
                translation: translation.into(),
                rotation: Quat::from_array(rotation),
                scale: scale.into(),
            }),
        };
        for anim in doc.animations() {
            for ch in anim.channels() {
                if ch.target().node().index() != n.index() {
                    continue;
                }
                let r = ch.reader(|b| Some(&buffers[b.index()]));
                let times: Vec<f32> = r.read_inputs().unwrap().collect();
                let interp = match ch.sampler().interpolation() {
                    gltf::animation::Interpolation::Linear => Interpolation::Linear,
                    gltf::animation::Interpolation::Step => Interpolation::Step,
                    gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
                };
                use gltf::animation::util::ReadOutputs;
                match r.read_outputs().unwrap() {
                    ReadOutputs::Translations(v) => {
                        motion.translation = Some(sweep_math::Track::new(times, v.map(Vec3::from).collect(), interp).unwrap())
                    }
                    ReadOutputs::Scales(v) => {
                        motion.scale = Some(sweep_math::Track::new(times, v.map(Vec3::from).collect(), interp).unwrap())
                    }
                    ReadOutputs::Rotations(v) => {
                        motion.rotation =
                            Some(sweep_math::Track::new(times, v.into_f32().map(Quat::from_array).collect(), interp).unwrap())
                    }
                    ReadOutputs::MorphTargetWeights(_) => panic!("morph weights"),
                }
            }
        }
        motion.local(t)
    };
    let mut m = Affine3A::IDENTITY;
    let mut cur = Some(node.index());
    while let Some(i) = cur {
        m = local(doc.nodes().nth(i).unwrap()) * m;
        cur = parent[i];
    }
    m
}

fn close(a: Affine3A, b: Affine3A, tol: f32) -> bool {
    a.abs_diff_eq(b, tol)
}

/// A scene exercising what the demos do not: nesting, STEP, CUBICSPLINE,
/// scale, a sheared static matrix, thin glass, a double-sided bright
/// emitter, an emitter below 1.
fn kitchen_sink() -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::new(0.8, 0.7, 0.6)));
    let lamp = b.material(Material { double_sided: true, ..Material::emitter("lamp", Rgb::new(30.0, 12.0, 3.0)) });
    let dim = b.material(Material::emitter("dim", Rgb::new(0.5, 0.25, 0.0)));
    let pane = b.material(Material {
        name: "pane".into(),
        kind: MaterialKind::Glass { ior: 1.33, tint: Rgb::new(0.9, 1.0, 0.95), thin: true },
        emission: Rgb::BLACK,
        double_sided: false,
    });
    // The metallic-roughness BRDF with every extension the writer knows:
    // round-trips as it is (scenes_round_trip_through_the_loader).
    let gold = b.material(Material {
        name: "gold".into(),
        kind: MaterialKind::Pbr(Pbr {
            base_color: Rgb::new(1.0, 0.78, 0.34),
            metallic: 0.8,
            roughness: 0.3,
            ior: 1.45,
            specular: 0.6,
            specular_color: Rgb::new(1.0, 0.9, 1.5),
            ..Pbr::default()
        }),
        emission: Rgb::BLACK,
        double_sided: false,
    });
    let frost = b.material(Material {
        name: "frost".into(),
        kind: MaterialKind::Pbr(Pbr { metallic: 0.0, roughness: 0.2, ior: 1.33, transmission: 0.9, thin: false, ..Pbr::default() }),
        emission: Rgb::BLACK,
        double_sided: false,
    });
    let g = b.mesh(shapes::quad("gold", Vec3::ZERO, Vec3::X, Vec3::Y, gold));
    b.instance("gold", g, AnimatedTransform::identity());
    let fr = b.mesh(shapes::cuboid("frost", Vec3::splat(-0.2), Vec3::splat(0.2), frost));
    b.instance("frost", fr, AnimatedTransform::identity());
    let cube = b.mesh(shapes::cuboid("cube", Vec3::splat(-0.5), Vec3::splat(0.5), white));
    let q = b.mesh(shapes::quad("lamp", Vec3::ZERO, Vec3::X, Vec3::Z, lamp));
    let d = b.mesh(shapes::quad("dim", Vec3::ZERO, Vec3::Z, Vec3::X, dim));
    let p = b.mesh(shapes::quad("pane", Vec3::ZERO, Vec3::X, Vec3::Y, pane));
    let parent = rotate_keys(
        &[0.0, 1.0, 2.5],
        &[Quat::IDENTITY, Quat::from_rotation_y(2.0), Quat::from_rotation_z(-1.0)],
        Interpolation::Linear,
    );
    let mid = scale_keys(&[0.5, 1.5], &[Vec3::ONE, Vec3::new(2.0, 1.0, 0.5)], Interpolation::Step);
    let child = translate_keys(
        &[0.0, 1.0, 2.0, 3.0],
        &[Vec3::ZERO, Vec3::X, Vec3::new(1.0, 2.0, 0.0), Vec3::new(0.0, 0.0, -1.0)],
        Interpolation::CubicSpline,
    );
    b.instance("spinner", cube, AnimatedTransform::new(vec![parent, mid, child]));
    let shear = Affine3A::from_mat3_translation(
        Mat3A::from_cols(Vec3A::new(1.0, 0.0, 0.0), Vec3A::new(0.5, 1.0, 0.0), Vec3A::new(0.0, 0.0, 1.0)).into(),
        Vec3::new(0.0, 3.0, 0.0),
    );
    b.instance("sheared", cube, AnimatedTransform::fixed(shear));
    b.instance("lamp", q, AnimatedTransform::fixed(Affine3A::from_translation(Vec3::new(0.0, 4.0, 0.0))));
    b.instance("dim", d, AnimatedTransform::identity());
    b.instance("pane", p, AnimatedTransform::new(vec![]));
    let cam = NodeMotion {
        rotation: Some(
            track(&[0.0, 4.0], &[Quat::IDENTITY, Quat::from_rotation_y(0.3)], Interpolation::Linear),
        ),
        ..NodeMotion::from_trs(sweep_math::Trs { translation: Vec3::new(0.0, 1.0, 5.0), ..Default::default() })
    };
    b.camera(Camera { name: "cam".into(), yfov: 0.8, transform: AnimatedTransform::new(vec![cam]) });
    b.hints(RenderHints { fps: Some(24.0), frames: Some(10), width: Some(320), height: Some(240), shutter: Some(0.01) });
    b.build()
}

#[test]
fn demo_scenes_are_valid_gltf() {
    let dir = tempfile::tempdir().unwrap();
    for (name, scene) in demos::all() {
        let (doc, bin) = write(&scene, dir.path(), name);
        check_layout(&doc, &bin);
        let path = dir.path().join(format!("{name}.gltf"));
        let (gdoc, buffers, _) = gltf::import(&path).unwrap_or_else(|e| panic!("{name}: gltf::import: {e}"));
        assert_eq!(gdoc.nodes().len(), chain_nodes(&scene), "{name}");
        assert_eq!(gdoc.meshes().len(), scene.meshes.len());
        assert_eq!(gdoc.materials().len(), scene.materials.len());
        let channels: usize = gdoc.animations().map(|a| a.channels().count()).sum();
        assert_eq!(channels, track_count(&scene), "{name}");
        assert_eq!(gdoc.cameras().len(), 1);
        let tris: usize = gdoc
            .meshes()
            .flat_map(|m| m.primitives().collect::<Vec<_>>())
            .map(|p| p.reader(|b| Some(&buffers[b.index()])).read_indices().unwrap().into_u32().count() / 3)
            .sum();
        assert_eq!(tris, scene.meshes.iter().map(|m| m.triangles.len()).sum::<usize>());
        assert_eq!(doc["extras"]["width"], 256);
        assert_eq!(doc["extras"]["fps"], 30.0);
        // Transforms read back through gltf equal ours, between keys too.
        for t in [0.0, 0.37, 1.0, 1.5, 2.0, 3.0] {
            for inst in &scene.instances {
                let got = gltf_world(&gdoc, &buffers, &inst.name, false, t);
                assert!(close(got, inst.transform.eval(t), 1e-5), "{name}/{} at {t}", inst.name);
            }
            let got = gltf_world(&gdoc, &buffers, &scene.camera.name, true, t);
            assert!(close(got, scene.camera.transform.eval(t), 1e-5), "{name} camera at {t}");
        }
    }
}

#[test]
fn caustics_materials_follow_the_conventions() {
    let dir = tempfile::tempdir().unwrap();
    let (doc, _) = write(&demos::cornell_caustics(), dir.path(), "c");
    let mats = doc["materials"].as_array().unwrap();
    let by_name = |n: &str| mats.iter().find(|m| m["name"] == n).unwrap();
    let glass = by_name("glass");
    assert_eq!(glass["pbrMetallicRoughness"]["metallicFactor"], 0.0);
    assert_eq!(glass["pbrMetallicRoughness"]["roughnessFactor"], 0.0);
    assert_eq!(glass["extensions"]["KHR_materials_transmission"]["transmissionFactor"], 1.0);
    assert_eq!(glass["extensions"]["KHR_materials_ior"]["ior"], 1.5);
    assert!(glass["extensions"]["KHR_materials_volume"]["thicknessFactor"].as_f64().unwrap() > 0.0);
    let mirror = by_name("mirror");
    // A constant 0.9 mirror: a smooth dielectric with ior 0 (F₀ = f90 =
    // specularFactor) over a black base, not a metal (whose Schlick F
    // would rise to 1 at grazing angles).
    assert_eq!(mirror["pbrMetallicRoughness"]["metallicFactor"], 0.0);
    assert_eq!(mirror["pbrMetallicRoughness"]["roughnessFactor"], 0.0);
    assert_eq!(mirror["pbrMetallicRoughness"]["baseColorFactor"], serde_json::json!([0.0, 0.0, 0.0, 1.0]));
    assert_eq!(mirror["extensions"]["KHR_materials_ior"]["ior"], 0.0);
    assert_eq!(mirror["extensions"]["KHR_materials_specular"]["specularFactor"], 0.9);
    let white = by_name("white");
    assert_eq!(white["pbrMetallicRoughness"]["metallicFactor"], 0.0);
    assert_eq!(white["pbrMetallicRoughness"]["roughnessFactor"], 1.0);
    // Lambertian: no specular layer.
    assert_eq!(white["extensions"]["KHR_materials_specular"]["specularFactor"], 0.0);
    let light = by_name("light");
    assert_eq!(light["emissiveFactor"], serde_json::json!([1.0, 1.0, 1.0]));
    assert_eq!(light["extensions"]["KHR_materials_emissive_strength"]["emissiveStrength"], 20.0);
    let used: Vec<&str> = doc["extensionsUsed"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    for e in ["KHR_materials_emissive_strength", "KHR_materials_ior", "KHR_materials_specular", "KHR_materials_transmission", "KHR_materials_volume"] {
        assert!(used.contains(&e), "{e} missing from {used:?}");
    }
    assert!(doc.get("extensionsRequired").is_none());
    let cams = doc["cameras"].as_array().unwrap();
    assert_eq!(cams[0]["perspective"]["aspectRatio"], 1.0);
    assert_eq!(cams[0]["perspective"]["znear"], 0.01);
    let anim = &doc["animations"][0];
    assert_eq!(anim["samplers"].as_array().unwrap().len(), 1);
    assert_eq!(anim["samplers"][0]["interpolation"], "LINEAR");
    assert_eq!(anim["channels"][0]["target"]["path"], "translation");
}

#[test]
fn kitchen_sink_round_trips_through_the_gltf_crate() {
    let scene = kitchen_sink();
    let dir = tempfile::tempdir().unwrap();
    let (doc, bin) = write(&scene, dir.path(), "sink");
    check_layout(&doc, &bin);
    let (gdoc, buffers, _) = gltf::import(dir.path().join("sink.gltf")).unwrap();
    assert_eq!(gdoc.nodes().len(), chain_nodes(&scene));
    assert_eq!(gdoc.animations().map(|a| a.channels().count()).sum::<usize>(), track_count(&scene));
    let interps: Vec<String> =
        doc["animations"][0]["samplers"].as_array().unwrap().iter().map(|s| s["interpolation"].as_str().unwrap().to_string()).collect();
    for i in ["LINEAR", "STEP", "CUBICSPLINE"] {
        assert!(interps.iter().any(|s| s == i), "{i} missing");
    }
    // The sheared static node is a matrix; animated nodes never are.
    let sheared = doc["nodes"].as_array().unwrap().iter().find(|n| n["name"] == "sheared").unwrap();
    assert!(sheared.get("matrix").is_some());
    let animated: Vec<u64> = doc["animations"][0]["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["target"]["node"].as_u64().unwrap())
        .collect();
    for n in animated {
        assert!(doc["nodes"][n as usize].get("matrix").is_none());
    }
    for k in 0..=40 {
        let t = -0.5 + k as f32 * 0.1;
        for inst in &scene.instances {
            let got = gltf_world(&gdoc, &buffers, &inst.name, false, t);
            assert!(close(got, inst.transform.eval(t), 1e-5), "{} at {t}: {got:?} vs {:?}", inst.name, inst.transform.eval(t));
        }
        let got = gltf_world(&gdoc, &buffers, "cam", true, t);
        assert!(close(got, scene.camera.transform.eval(t), 1e-5));
    }
    // Materials as the gltf crate sees them.
    let lamp = gdoc.materials().find(|m| m.name() == Some("lamp")).unwrap();
    let f = lamp.emissive_factor();
    let s = lamp.emissive_strength().unwrap_or(1.0);
    assert!(f.iter().all(|&c| c <= 1.0));
    for (c, e) in f.iter().zip([30.0, 12.0, 3.0]) {
        assert!((c * s - e).abs() < 1e-4 * e, "{f:?} × {s}");
    }
    assert!(lamp.double_sided());
    let dim = gdoc.materials().find(|m| m.name() == Some("dim")).unwrap();
    assert_eq!(dim.emissive_factor(), [0.5, 0.25, 0.0]);
    assert!(dim.emissive_strength().is_none(), "no strength extension when the factor suffices");
    let pane = gdoc.materials().find(|m| m.name() == Some("pane")).unwrap();
    assert_eq!(pane.transmission().unwrap().transmission_factor(), 1.0);
    assert_eq!(pane.ior(), Some(1.33));
    // Thin said explicitly: without the extension a closed mesh would load solid.
    assert_eq!(pane.volume().map(|v| v.thickness_factor()), Some(0.0), "thin glass has thickness 0");
    assert_eq!(pane.pbr_metallic_roughness().base_color_factor(), [0.9, 1.0, 0.95, 1.0]);
    let cam = gdoc.cameras().next().unwrap();
    match cam.projection() {
        gltf::camera::Projection::Perspective(p) => {
            assert_eq!(p.yfov(), 0.8);
            assert!((p.aspect_ratio().unwrap() - 320.0 / 240.0).abs() < 1e-6);
        }
        _ => panic!("orthographic"),
    }
    let hints: RenderHints = serde_json::from_value(doc["extras"].clone()).unwrap();
    assert_eq!(hints, scene.hints);
}

#[test]
fn output_is_deterministic() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    for (name, scene) in demos::all().into_iter().chain([("sink", kitchen_sink())]) {
        for d in [&a, &b] {
            write_gltf(&scene, &d.path().join(format!("{name}.gltf"))).unwrap();
        }
        for ext in ["gltf", "bin"] {
            let f = format!("{name}.{ext}");
            assert_eq!(std::fs::read(a.path().join(&f)).unwrap(), std::fs::read(b.path().join(&f)).unwrap(), "{f}");
        }
    }
    // Only the two files, no temporaries left behind.
    let mut names: Vec<_> = std::fs::read_dir(a.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    names.sort();
    assert_eq!(names.len(), 2 * 4, "{names:?}");
}

#[test]
fn bad_data_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = kitchen_sink();
    s.meshes[0].positions[0].x = f32::NAN;
    assert!(write_gltf(&s, &dir.path().join("nan.gltf")).is_err());
    let mut s = kitchen_sink();
    s.meshes[1].triangles.push([0, 1, 99]);
    assert!(write_gltf(&s, &dir.path().join("idx.gltf")).is_err());
    let mut s = kitchen_sink();
    s.meshes[2].triangles.clear();
    let e = write_gltf(&s, &dir.path().join("empty.gltf")).unwrap_err();
    assert!(format!("{e:#}").contains("no triangles"), "{e:#}");
}

/// builder scene → write_gltf → sweep_scene::load gives the same scene.
#[test]
fn scenes_round_trip_through_the_loader() {
    let dir = tempfile::tempdir().unwrap();
    for (name, scene) in demos::all().into_iter().chain([("sink", kitchen_sink())]) {
        let path = dir.path().join(format!("{name}.gltf"));
        write_gltf(&scene, &path).unwrap();
        let back = sweep_scene::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(back.warnings.is_empty(), "{name}: {:?}", back.warnings);
        assert_eq!(back.triangle_count(), scene.triangle_count(), "{name}");
        assert_eq!(back.instances.len(), scene.instances.len(), "{name}");
        assert_eq!(back.hints, scene.hints, "{name}");
        assert_eq!(back.animation_end, scene.animation_end, "{name}");
        assert_eq!(back.camera.yfov, scene.camera.yfov);
        assert_eq!(back.camera.name, scene.camera.name);
        for m in &scene.materials {
            let b = back.materials.iter().find(|b| b.name == m.name).unwrap_or_else(|| panic!("{name}: material {}", m.name));
            assert_eq!(b.kind, m.kind, "{name}: {}", m.name);
            assert_eq!(b.double_sided, m.double_sided, "{name}: {}", m.name);
            let (e, f) = (b.emission.to_array(), m.emission.to_array());
            for c in 0..3 {
                assert!((e[c] - f[c]).abs() <= 1e-6 * f[c].max(1.0), "{name}: {} emission {e:?} vs {f:?}", m.name);
            }
        }
        for (i, inst) in scene.instances.iter().enumerate() {
            let b = back.instances.iter().find(|b| b.name == inst.name).unwrap_or_else(|| panic!("{name}: {}", inst.name));
            let (mb, mi) = (&back.meshes[b.mesh as usize], &scene.meshes[inst.mesh as usize]);
            assert_eq!(mb.triangles, mi.triangles, "{name}: {}", inst.name);
            assert_eq!(mb.positions, mi.positions, "{name}: {}", inst.name);
            assert_eq!(back.material_of(i as u32).name, scene.material_of(i as u32).name);
            assert_eq!(b.transform.as_fixed().is_some(), inst.transform.as_fixed().is_some());
            for k in 0..=32 {
                let t = -0.25 + k as f32 * 0.125;
                let (x, y) = (b.transform.eval(t), inst.transform.eval(t));
                assert!(close(x, y, 1e-5), "{name}: {} at {t}: {x:?} vs {y:?}", inst.name);
            }
        }
        for k in 0..=32 {
            let t = -0.25 + k as f32 * 0.125;
            assert!(close(back.camera.transform.eval(t), scene.camera.transform.eval(t), 1e-5), "{name}: camera at {t}");
        }
    }
}
