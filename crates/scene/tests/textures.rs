//! The loader's reading of textures: TEXCOORD sets, images (relative file,
//! data URI, buffer view; PNG and JPEG), samplers (wrap modes, filters),
//! `KHR_texture_transform` and the textured material parameters at a
//! known uv, from small glTF files written here. Every expected value is
//! derived by hand from the texels written and glTF's conventions.

use std::io::Cursor;
use std::path::Path;

use serde_json::{Value, json};
use sweep_math::Rgb;
use sweep_scene::{MaterialKind, Scene, SceneError, Wrap, load};

/// 2×2 RGBA8, row 0 (top, v < ½) first: red, green (alpha 128) / blue, grey 188.
const PNG_TEXELS: [[u8; 4]; 4] = [[255, 0, 0, 255], [0, 255, 0, 128], [0, 0, 255, 255], [188, 188, 188, 255]];
/// sRGB 188/255 decoded: ((188/255 + 0.055)/1.055)^2.4, by hand.
const GREY: f32 = 0.50289;

fn png(w: u32, h: u32, texels: &[[u8; 4]]) -> Vec<u8> {
    let img = image::RgbaImage::from_raw(w, h, texels.concat()).unwrap();
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// The unit quad (0,0,0) (1,0,0) (1,1,0) (0,1,0), triangles [0,1,2] and
/// [0,2,3]; TEXCOORD_0 = (x, y), TEXCOORD_1 = (1 − x, y); then `extra`
/// bytes (an embedded image) from byte 124.
fn bin(extra: &[u8]) -> Vec<u8> {
    let pos = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0];
    let uv0 = [0.0f32, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0];
    let uv1 = [1.0f32, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0];
    let mut b: Vec<u8> = [&pos[..], &uv0, &uv1].concat().iter().flat_map(|x| x.to_le_bytes()).collect();
    b.extend([0u16, 1, 2, 0, 2, 3].iter().flat_map(|x| x.to_le_bytes()));
    assert_eq!(b.len(), 124);
    b.extend_from_slice(extra);
    b
}

/// One textured quad with `material`, `textures`, `images`, `samplers`.
fn doc(material: Value, textures: Value, images: Value, samplers: Value, extra_len: usize, ext: &[&str]) -> Value {
    let mut views = vec![
        json!({"buffer": 0, "byteOffset": 0, "byteLength": 48}),
        json!({"buffer": 0, "byteOffset": 48, "byteLength": 32}),
        json!({"buffer": 0, "byteOffset": 80, "byteLength": 32}),
        json!({"buffer": 0, "byteOffset": 112, "byteLength": 12}),
    ];
    if extra_len > 0 {
        views.push(json!({"buffer": 0, "byteOffset": 124, "byteLength": extra_len}));
    }
    json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ext,
        "extensionsRequired": ext,
        "buffers": [{"uri": "quad.bin", "byteLength": 124 + extra_len}],
        "bufferViews": views,
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1, "TEXCOORD_1": 2}, "indices": 3, "material": 0}]}],
        "materials": [material],
        "textures": textures,
        "images": images,
        "samplers": samplers,
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.01}}],
        "nodes": [{"camera": 0, "translation": [0.5, 0.5, 3.0]}, {"mesh": 0}],
        "scenes": [{"nodes": [0, 1]}],
        "scene": 0
    })
}

fn write(dir: &Path, d: &Value, extra: &[u8]) -> std::path::PathBuf {
    std::fs::write(dir.join("quad.bin"), bin(extra)).unwrap();
    let p = dir.join("quad.gltf");
    std::fs::write(&p, serde_json::to_vec_pretty(d).unwrap()).unwrap();
    p
}

fn load_ok(p: &Path) -> Scene {
    load(p).unwrap_or_else(|e| panic!("{e}"))
}

/// (triangle, b1, b2) of TEXCOORD_0 = (u, v) on the quad: triangle 0 holds
/// u ≥ v (uv = b1·(1,0) + b2·(1,1)), triangle 1 u < v (b1·(1,1) + b2·(0,1)).
fn at(u: f32, v: f32) -> (u32, f32, f32) {
    if u >= v { (0, u - v, v) } else { (1, u, v - u) }
}

fn base_at(s: &Scene, u: f32, v: f32) -> Rgb {
    let (p, b1, b2) = at(u, v);
    match *s.material_at(0, p, b1, b2) {
        MaterialKind::Pbr(p) => p.base_color,
        MaterialKind::Diffuse { albedo } => albedo,
        ref k => panic!("{k:?}"),
    }
}

fn emission_at(s: &Scene, u: f32, v: f32) -> Rgb {
    let (p, b1, b2) = at(u, v);
    s.emission_at(0, p, b1, b2)
}

fn close(a: Rgb, b: Rgb, tol: f32) -> bool {
    (a.r - b.r).abs() <= tol && (a.g - b.g).abs() <= tol && (a.b - b.b).abs() <= tol
}

fn nearest() -> Value {
    json!([{"magFilter": 9728, "minFilter": 9728}])
}

#[test]
fn uv_sets_are_carried_per_vertex_and_interpolated() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("t.png"), png(2, 2, &PNG_TEXELS)).unwrap();
    let m = json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0}});
    let s = load_ok(&write(dir.path(), &doc(m, json!([{"source": 0, "sampler": 0}]), json!([{"uri": "t.png"}]), nearest(), 0, &[]), &[]));
    let mesh = &s.meshes[0];
    assert_eq!(mesh.uvs.len(), 2);
    // Triangle 1, b1 = 0.25, b2 = 0.5: (0.25, 0.75) in set 0, mirrored in u in set 1.
    assert_eq!(mesh.uv_at(0, 1, 0.25, 0.5), [0.25, 0.75]);
    assert_eq!(mesh.uv_at(1, 1, 0.25, 0.5), [0.75, 0.75]);
}

#[test]
fn base_color_texture_reads_the_texel_under_uv_srgb_decoded_times_the_factor() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("t.png"), png(2, 2, &PNG_TEXELS)).unwrap();
    let m = json!({"pbrMetallicRoughness": {"baseColorFactor": [0.5, 1.0, 1.0, 1.0], "baseColorTexture": {"index": 0}, "metallicFactor": 0.0}});
    let s = load_ok(&write(dir.path(), &doc(m, json!([{"source": 0, "sampler": 0}]), json!([{"uri": "t.png"}]), nearest(), 0, &[]), &[]));
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    // Origin top-left, v down: (0.75, 0.25) is the top-right texel (green).
    assert_eq!(base_at(&s, 0.25, 0.25), Rgb::new(0.5, 0.0, 0.0));
    assert_eq!(base_at(&s, 0.75, 0.25), Rgb::new(0.0, 1.0, 0.0));
    assert_eq!(base_at(&s, 0.25, 0.75), Rgb::new(0.0, 0.0, 1.0));
    assert!(close(base_at(&s, 0.75, 0.75), Rgb::new(0.5 * GREY, GREY, GREY), 2e-5), "{:?}", base_at(&s, 0.75, 0.75));
    // The alpha channel is kept, linear (not sRGB-decoded): 128/255.
    assert!((s.textures.images[0].texels[1][3] - 128.0 / 255.0).abs() < 1e-6);
    assert_eq!((s.textures.images[0].width, s.textures.images[0].height), (2, 2));
}

#[test]
fn texture_transform_offsets_and_overrides_the_uv_set() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("t.png"), png(2, 2, &PNG_TEXELS)).unwrap();
    let tt = json!({"KHR_texture_transform": {"offset": [0.5, 0.0]}});
    let m = json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0, "extensions": tt}, "metallicFactor": 0.0},
                   "emissiveFactor": [1.0, 1.0, 1.0],
                   "emissiveTexture": {"index": 0, "extensions": {"KHR_texture_transform": {"texCoord": 1}}}});
    let d = doc(m, json!([{"source": 0, "sampler": 0}]), json!([{"uri": "t.png"}]), nearest(), 0, &["KHR_texture_transform"]);
    let s = load_ok(&write(dir.path(), &d, &[]));
    assert!(s.warnings.is_empty(), "required KHR_texture_transform is understood: {:?}", s.warnings);
    // uv (0.25, 0.25) + (0.5, 0) = (0.75, 0.25): the green texel.
    assert_eq!(base_at(&s, 0.25, 0.25), Rgb::new(0.0, 1.0, 0.0));
    // Without the offset it would be red; with REPEAT (0.75+0.5) wraps to red.
    assert_eq!(base_at(&s, 0.75, 0.25), Rgb::new(1.0, 0.0, 0.0));
    // texCoord 1 (u mirrored): at set-0 uv (0.25, 0.25) set 1 reads (0.75, 0.25).
    assert_eq!(emission_at(&s, 0.25, 0.25), Rgb::new(0.0, 1.0, 0.0));
}

#[test]
fn sampler_wrap_modes_apply_per_axis() {
    // Scale 2 maps the quad to uv' ∈ [0, 2]²: at uv (0.6, 0.65) → (1.2, 1.3)
    // = texel coordinates (2.4, 2.6). wrapS CLAMP_TO_EDGE → x 1; wrapT
    // MIRRORED_REPEAT → y 1 (2 mirrors to 1): the grey texel. With the
    // offset (−1.5, 0): (−0.3, 1.3) → x −0.6 clamps to 0, y 1: blue.
    // (REPEAT would give red and green.)
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("t.png"), png(2, 2, &PNG_TEXELS)).unwrap();
    let scale = json!({"KHR_texture_transform": {"scale": [2.0, 2.0]}});
    let shifted = json!({"KHR_texture_transform": {"scale": [2.0, 2.0], "offset": [-1.5, 0.0]}});
    let m = json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0, "extensions": scale}, "metallicFactor": 0.0},
                   "emissiveFactor": [1.0, 1.0, 1.0], "emissiveTexture": {"index": 0, "extensions": shifted}});
    let samplers = json!([{"magFilter": 9728, "wrapS": 33071, "wrapT": 33648}]);
    let d = doc(m, json!([{"source": 0, "sampler": 0}]), json!([{"uri": "t.png"}]), samplers, 0, &["KHR_texture_transform"]);
    let s = load_ok(&write(dir.path(), &d, &[]));
    let t = s.textures.of(0).unwrap().base_color.unwrap();
    assert_eq!(t.wrap, [Wrap::ClampToEdge, Wrap::MirroredRepeat]);
    assert!(close(base_at(&s, 0.6, 0.65), Rgb::splat(GREY), 2e-5), "{:?}", base_at(&s, 0.6, 0.65));
    assert_eq!(emission_at(&s, 0.6, 0.65), Rgb::new(0.0, 0.0, 1.0));
}

#[test]
fn metallic_roughness_is_linear_data_and_emission_is_factor_strength_texel() {
    // metallicRoughness texel (0, 128, 64): roughness 0.8·128/255,
    // metallic 1·64/255, no sRGB decoding. Emissive: factor (1, ½, ¼) ×
    // strength 4 × the 1×1 sRGB texel 188 (GREY).
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("mr.png"), png(1, 1, &[[0, 128, 64, 255]])).unwrap();
    std::fs::write(dir.path().join("e.png"), png(1, 1, &[[188, 188, 188, 255]])).unwrap();
    let m = json!({"pbrMetallicRoughness": {"roughnessFactor": 0.8, "metallicRoughnessTexture": {"index": 0}},
                   "emissiveFactor": [1.0, 0.5, 0.25], "emissiveTexture": {"index": 1},
                   "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4.0}}});
    let d = doc(m, json!([{"source": 0}, {"source": 1}]), json!([{"uri": "mr.png"}, {"uri": "e.png"}]), json!([]), 0, &["KHR_materials_emissive_strength"]);
    let s = load_ok(&write(dir.path(), &d, &[]));
    let MaterialKind::Pbr(p) = *s.material_at(0, 0, 0.3, 0.2) else { panic!() };
    assert!((p.roughness - 0.8 * 128.0 / 255.0).abs() < 1e-6, "{}", p.roughness);
    assert!((p.metallic - 64.0 / 255.0).abs() < 1e-6, "{}", p.metallic);
    let e = emission_at(&s, 0.3, 0.2);
    assert!(close(e, Rgb::new(4.0 * GREY, 2.0 * GREY, GREY), 1e-4), "{e:?}");
    // An emissive-textured mesh is still an area light.
    assert!(s.has_emitter());
}

#[test]
fn images_load_from_buffer_views_data_uris_and_jpeg() {
    let dir = tempfile::tempdir().unwrap();
    // From a buffer view (as a GLB embeds them).
    let p = png(2, 2, &PNG_TEXELS);
    let m = json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0}});
    let d = doc(m.clone(), json!([{"source": 0, "sampler": 0}]), json!([{"bufferView": 4, "mimeType": "image/png"}]), nearest(), p.len(), &[]);
    let s = load_ok(&write(dir.path(), &d, &p));
    assert_eq!(base_at(&s, 0.75, 0.25), Rgb::new(0.0, 1.0, 0.0));
    // From a data URI.
    let uri = format!("data:image/png;base64,{}", base64(&p));
    let d = doc(m.clone(), json!([{"source": 0, "sampler": 0}]), json!([{"uri": uri}]), nearest(), 0, &[]);
    let s = load_ok(&write(dir.path(), &d, &[]));
    assert_eq!(base_at(&s, 0.25, 0.75), Rgb::new(0.0, 0.0, 1.0));
    // A JPEG of constant sRGB 128: JPEG is lossy, but a flat 8×8 block
    // decodes within a level or two: linear ((128/255 + 0.055)/1.055)^2.4
    // = 0.21586 ± 0.01.
    let mut jpg = Cursor::new(Vec::new());
    image::RgbImage::from_pixel(8, 8, image::Rgb([128, 128, 128])).write_to(&mut jpg, image::ImageFormat::Jpeg).unwrap();
    std::fs::write(dir.path().join("g.jpg"), jpg.into_inner()).unwrap();
    let d = doc(m.clone(), json!([{"source": 0}]), json!([{"uri": "g.jpg"}]), json!([]), 0, &[]);
    let s = load_ok(&write(dir.path(), &d, &[]));
    let c = base_at(&s, 0.5, 0.3);
    assert!(close(c, Rgb::splat(0.21586), 0.01), "{c:?}");
    // A missing file is an error naming the image.
    let d = doc(m, json!([{"source": 0}]), json!([{"uri": "missing.png"}]), json!([]), 0, &[]);
    let e = load(&write(dir.path(), &d, &[])).unwrap_err();
    assert!(matches!(e, SceneError::Image { index: 0, .. }), "{e}");
    assert!(e.to_string().contains("missing.png"), "{e}");
}

/// Standard base64 with padding (the test's own encoder).
fn base64(b: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in b.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

#[test]
fn alpha_mask_cuts_where_factor_times_texel_alpha_is_below_the_cutoff() {
    // Texel (1, 0) has alpha 128/255 ≈ 0.502, the others 1; factor 0.9:
    // 0.452 < cutoff 0.6 there only.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("t.png"), png(2, 2, &PNG_TEXELS)).unwrap();
    let m = json!({"pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 0.9], "baseColorTexture": {"index": 0}, "metallicFactor": 0.0},
                   "alphaMode": "MASK", "alphaCutoff": 0.6});
    let s = load_ok(&write(dir.path(), &doc(m, json!([{"source": 0, "sampler": 0}]), json!([{"uri": "t.png"}]), nearest(), 0, &[]), &[]));
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let present = |u: f32, v: f32| {
        let (p, b1, b2) = at(u, v);
        s.is_present(0, p, b1, b2)
    };
    assert!(!present(0.75, 0.25));
    assert!(present(0.25, 0.25) && present(0.25, 0.75) && present(0.75, 0.75));
}
