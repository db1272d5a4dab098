//! The loader's mapping of glTF materials to the metallic-roughness BRDF
//! (`MaterialKind::Pbr`) and, where exact, to the three older kinds: one
//! small file per case, written here, each asserting the values read.

use std::path::Path;

use serde_json::{Value, json};
use sweep_math::Rgb;
use sweep_scene::{Material, MaterialKind, Pbr, Scene, load};

/// A document with a camera and one triangle per entry of `materials`
/// (primitive i uses material i); `extensions_used` lists the extensions.
fn doc(materials: Value, extensions_used: &[&str]) -> Value {
    let n = materials.as_array().map_or(0, |m| m.len());
    let mut nodes = vec![json!({"name": "cam", "camera": 0, "translation": [0.0, 0.0, 5.0]})];
    nodes.extend((0..n).map(|i| json!({"mesh": i})));
    let meshes: Vec<Value> = (0..n).map(|i| json!({"primitives": [{"attributes": {"POSITION": 0}, "material": i}]})).collect();
    json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": extensions_used,
        "buffers": [{"uri": "tri.bin", "byteLength": 36}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                       "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.01}}],
        "nodes": nodes,
        "scenes": [{"nodes": (0..=n).collect::<Vec<_>>()}],
        "meshes": meshes,
        "materials": materials,
    })
}

fn load_doc(dir: &Path, name: &str, d: &Value) -> Scene {
    let tri: Vec<u8> = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0].iter().flat_map(|x| x.to_le_bytes()).collect();
    std::fs::write(dir.join("tri.bin"), tri).unwrap();
    let path = dir.join(format!("{name}.gltf"));
    std::fs::write(&path, serde_json::to_vec_pretty(d).unwrap()).unwrap();
    load(&path).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Load one material (as primitive 0) and return it with the warnings.
fn one(name: &str, m: Value, ext: &[&str]) -> (Material, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    let s = load_doc(dir.path(), name, &doc(json!([m]), ext));
    (s.materials[0].clone(), s.warnings)
}

fn pbr_of(m: &Material) -> Pbr {
    match m.kind {
        MaterialKind::Pbr(p) => p,
        ref k => panic!("{}: expected Pbr, got {k:?}", m.name),
    }
}

fn factors(base: [f32; 3], metallic: f32, roughness: f32) -> Value {
    json!({"baseColorFactor": [base[0], base[1], base[2], 1.0], "metallicFactor": metallic, "roughnessFactor": roughness})
}

#[test]
fn core_factors_map_to_the_metallic_roughness_brdf() {
    // Principled's defaults as Blender writes them: a dielectric at
    // roughness 0.5 keeps its specular layer (F₀ = 0.04 from ior 1.5).
    let (m, w) = one("box", json!({"name": "box", "pbrMetallicRoughness": factors([0.8, 0.7, 0.6], 0.0, 0.5)}), &[]);
    assert!(w.is_empty(), "{w:?}");
    let want = Pbr { base_color: Rgb::new(0.8, 0.7, 0.6), metallic: 0.0, roughness: 0.5, ..Pbr::default() };
    assert_eq!(pbr_of(&m), want);
    assert!(pbr_of(&m).thin && pbr_of(&m).ior == 1.5 && pbr_of(&m).specular == 1.0 && pbr_of(&m).transmission == 0.0);

    // Rough gold: a conductor, F₀ = base colour.
    let (m, w) = one("gold", json!({"pbrMetallicRoughness": factors([1.0, 0.78, 0.34], 1.0, 0.3)}), &[]);
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(pbr_of(&m), Pbr { base_color: Rgb::new(1.0, 0.78, 0.34), metallic: 1.0, roughness: 0.3, ..Pbr::default() });

    // glTF's defaults (only a base colour): metallic 1, roughness 1.
    let (m, w) = one("defaults", json!({"pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.4, 0.6, 1.0]}}), &[]);
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(pbr_of(&m), Pbr { base_color: Rgb::new(0.2, 0.4, 0.6), ..Pbr::default() });
    assert_eq!(m.name, "material0");

    // A metal in between, with no warning.
    let (m, w) = one("brushed", json!({"pbrMetallicRoughness": factors([0.8, 0.8, 0.8], 0.7, 0.2)}), &[]);
    assert!(w.is_empty(), "{w:?}");
    assert_eq!((pbr_of(&m).metallic, pbr_of(&m).roughness), (0.7, 0.2));
}

#[test]
fn ior_specular_transmission_and_volume_are_read() {
    let ext = ["KHR_materials_ior", "KHR_materials_specular", "KHR_materials_transmission", "KHR_materials_volume"];
    // KHR_materials_ior and KHR_materials_specular on an opaque dielectric.
    let (m, w) = one(
        "coated",
        json!({"pbrMetallicRoughness": factors([0.1, 0.2, 0.3], 0.0, 0.4),
               "extensions": {"KHR_materials_ior": {"ior": 1.45},
                              "KHR_materials_specular": {"specularFactor": 0.5, "specularColorFactor": [1.0, 0.8, 2.0]}}}),
        &ext,
    );
    assert!(w.is_empty(), "{w:?}");
    let p = pbr_of(&m);
    assert_eq!((p.ior, p.specular, p.specular_color), (1.45, 0.5, Rgb::new(1.0, 0.8, 2.0)));

    // Rough, partly transmissive glass: no volume → thin-walled.
    let (m, w) = one(
        "frosted",
        json!({"pbrMetallicRoughness": factors([1.0, 1.0, 1.0], 0.0, 0.3),
               "extensions": {"KHR_materials_transmission": {"transmissionFactor": 0.8}}}),
        &ext,
    );
    assert!(w.is_empty(), "{w:?}");
    let p = pbr_of(&m);
    assert_eq!((p.transmission, p.roughness, p.thin, p.ior), (0.8, 0.3, true, 1.5));

    // A positive thickness makes a solid; thickness 0 is thin-walled.
    for (thickness, thin) in [(0.25, false), (0.0, true)] {
        let (m, w) = one(
            "rough glass",
            json!({"pbrMetallicRoughness": factors([0.9, 1.0, 0.9], 0.0, 0.2),
                   "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0},
                                  "KHR_materials_ior": {"ior": 1.33},
                                  "KHR_materials_volume": {"thicknessFactor": thickness}}}),
            &ext,
        );
        assert!(w.is_empty(), "{w:?}");
        let p = pbr_of(&m);
        assert_eq!((p.transmission, p.ior, p.thin, p.base_color), (1.0, 1.33, thin, Rgb::new(0.9, 1.0, 0.9)), "thickness {thickness}");
    }
}

#[test]
fn exact_older_kinds_are_kept_and_nothing_else_is_snapped() {
    let ext = ["KHR_materials_ior", "KHR_materials_specular", "KHR_materials_transmission", "KHR_materials_volume"];
    let cases: Vec<(Value, MaterialKind)> = vec![
        // specularFactor 0: no layer, the Lambertian base alone.
        (
            json!({"pbrMetallicRoughness": factors([0.5, 0.6, 0.7], 0.0, 0.5),
                   "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}}),
            MaterialKind::Diffuse { albedo: Rgb::new(0.5, 0.6, 0.7) },
        ),
        // A smooth white metal: Schlick with F₀ = 1 is 1.
        (json!({"pbrMetallicRoughness": factors([1.0, 1.0, 1.0], 1.0, 0.0)}), MaterialKind::Mirror { reflectance: Rgb::WHITE }),
        // ior 0 and specularFactor 0.7 over black: a constant 0.7 mirror.
        (
            json!({"pbrMetallicRoughness": factors([0.0, 0.0, 0.0], 0.0, 0.0),
                   "extensions": {"KHR_materials_ior": {"ior": 0.0}, "KHR_materials_specular": {"specularFactor": 0.7}}}),
            MaterialKind::Mirror { reflectance: Rgb::splat(0.7) },
        ),
        // Smooth solid and thin glass.
        (
            json!({"pbrMetallicRoughness": factors([1.0, 1.0, 1.0], 0.0, 0.0),
                   "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0},
                                  "KHR_materials_ior": {"ior": 1.33}, "KHR_materials_volume": {"thicknessFactor": 1.0}}}),
            MaterialKind::Glass { ior: 1.33, tint: Rgb::WHITE, thin: false },
        ),
        (
            json!({"pbrMetallicRoughness": factors([0.9, 1.0, 0.9], 0.0, 0.0),
                   "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}}}),
            MaterialKind::Glass { ior: 1.5, tint: Rgb::new(0.9, 1.0, 0.9), thin: true },
        ),
    ];
    for (i, (m, want)) in cases.into_iter().enumerate() {
        let (got, w) = one(&format!("exact{i}"), m, &ext);
        assert!(w.is_empty(), "case {i}: {w:?}");
        assert_eq!(got.kind, want, "case {i}");
    }
    // Near misses stay Pbr, exactly as written: a dielectric at roughness 1
    // without the specular extension (its 4% layer), a smooth non-white
    // metal (Schlick rises at grazing angles), glass at roughness 0.1.
    let near: Vec<Value> = vec![
        json!({"pbrMetallicRoughness": factors([0.5, 0.6, 0.7], 0.0, 1.0)}),
        json!({"pbrMetallicRoughness": factors([0.9, 0.9, 0.8], 1.0, 0.0)}),
        json!({"pbrMetallicRoughness": factors([1.0, 1.0, 1.0], 0.0, 0.1),
               "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}}}),
    ];
    for (i, m) in near.into_iter().enumerate() {
        let (got, w) = one(&format!("near{i}"), m, &ext);
        assert!(w.is_empty(), "near {i}: {w:?}");
        assert!(matches!(got.kind, MaterialKind::Pbr(_)), "near {i}: {:?}", got.kind);
    }
}

#[test]
fn emission_is_factor_times_strength() {
    let (m, w) = one(
        "lamp",
        json!({"pbrMetallicRoughness": factors([0.0, 0.0, 0.0], 0.0, 1.0), "emissiveFactor": [1.0, 0.5, 0.0],
               "doubleSided": true, "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4.0}}}),
        &["KHR_materials_emissive_strength"],
    );
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(m.emission, Rgb::new(4.0, 2.0, 0.0));
    assert!(m.double_sided && m.is_emissive());
    let (m, _) = one("glow", json!({"emissiveFactor": [0.25, 0.25, 0.25]}), &[]);
    assert_eq!(m.emission, Rgb::splat(0.25), "strength 1 when the extension is absent");
    assert!(!m.double_sided);
}

#[test]
fn what_is_still_approximated_is_one_warning_per_material() {
    let ext = ["KHR_materials_ior", "KHR_materials_specular", "KHR_materials_transmission", "KHR_materials_volume"];
    let warned = |m: Value, needle: &str| {
        let (got, w) = one("w", m, &ext);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].contains(needle) && w[0].starts_with("material 0: approximated as"), "{needle}: {w:?}");
        got
    };
    let hot = warned(json!({"pbrMetallicRoughness": factors([1.5, 0.5, 0.5], 0.0, 1.0)}), "baseColorFactor (1.5, 0.5, 0.5) clamped to [0,1]");
    assert_eq!(pbr_of(&hot).base_color, Rgb::new(1.0, 0.5, 0.5));
    let bad_ior = warned(
        json!({"pbrMetallicRoughness": factors([0.5, 0.5, 0.5], 0.0, 0.5), "extensions": {"KHR_materials_ior": {"ior": 0.5}}}),
        "ior 0.5 is neither 0 nor ≥ 1: 1.5 used",
    );
    assert_eq!(pbr_of(&bad_ior).ior, 1.5);
    let spec = warned(
        json!({"pbrMetallicRoughness": factors([0.5, 0.5, 0.5], 0.0, 0.5),
               "extensions": {"KHR_materials_specular": {"specularFactor": 1.5}}}),
        "specularFactor 1.5 clamped to [0,1]",
    );
    assert_eq!(pbr_of(&spec).specular, 1.0);
    warned(
        json!({"pbrMetallicRoughness": factors([1.0, 1.0, 1.0], 0.0, 0.5),
               "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0},
                              "KHR_materials_specular": {"specularFactor": 0.5}}}),
        "KHR_materials_specular on the transmissive part (specularFactor 0.5) ignored",
    );
    warned(
        json!({"pbrMetallicRoughness": factors([1.0, 1.0, 1.0], 0.0, 0.0),
               "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0},
                              "KHR_materials_volume": {"thicknessFactor": 1.0, "attenuationDistance": 0.5,
                                                       "attenuationColor": [1.0, 0.5, 0.5]}}}),
        "volume attenuation ignored",
    );
    warned(json!({"pbrMetallicRoughness": factors([0.5, 0.5, 0.5], 0.0, 0.5), "alphaMode": "BLEND"}), "alphaMode BLEND ignored");
}

