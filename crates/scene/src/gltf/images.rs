//! Textures of materials: `textureInfo` → [`TextureRef`] (texture, sampler,
//! `texCoord`, `KHR_texture_transform`), and images decoded once each
//! (per colour space) from a GLB buffer view, a base64 data URI or a file
//! relative to the scene (glTF 2.0 §3.8). Read from the raw JSON, like
//! the other extensions whose typed form the `gltf` crate keeps behind
//! features.

use std::path::Path;
use std::sync::Arc;

use serde_json::Value;

use super::Loader;
use super::container::{decode_base64, resolve_uri};
use crate::error::SceneError;
use crate::texture::{Filter, Image, TextureRef, UvTransform, Wrap, srgb_to_linear};

/// glTF sampler enums (OpenGL constants, glTF 2.0 §5.26).
const NEAREST: u64 = 9728;
const CLAMP_TO_EDGE: u64 = 33071;
const MIRRORED_REPEAT: u64 = 33648;

impl Loader<'_> {
    /// The texture a material's `textureInfo` `info` names (None when
    /// absent, or unusable with a note in `notes`). `srgb`: the image holds
    /// colour (baseColor, emissive) and is decoded from sRGB to linear.
    pub(super) fn texture_info(&mut self, info: Option<&Value>, srgb: bool, notes: &mut Vec<String>) -> Result<Option<TextureRef>, SceneError> {
        let Some(info) = info else { return Ok(None) };
        let uint = |v: Option<&Value>| v.and_then(Value::as_u64).and_then(|x| u32::try_from(x).ok());
        let Some(index) = uint(info.get("index")) else {
            return Err(self.malformed("a textureInfo has no valid \"index\"".into()));
        };
        let texture = self
            .raw
            .get("textures")
            .and_then(|t| t.get(index as usize))
            .ok_or_else(|| self.malformed(format!("texture {index} does not exist")))?;
        let Some(source) = uint(texture.get("source")) else {
            // EXT_texture_webp and friends put the image in an extension.
            notes.push(format!("texture {index} has no PNG/JPEG source (an image-format extension?): ignored"));
            return Ok(None);
        };
        let mut tex_coord = uint(info.get("texCoord")).unwrap_or(0);
        let transform = match info.get("extensions").and_then(|e| e.get("KHR_texture_transform")) {
            None => None,
            Some(x) => {
                let mut pair = |k: &str, d: [f32; 2]| -> [f32; 2] {
                    match x.get(k).and_then(Value::as_array).map(|a| a.iter().filter_map(Value::as_f64).collect::<Vec<_>>()) {
                        Some(v) if v.len() == 2 && v.iter().all(|c| c.is_finite()) => [v[0] as f32, v[1] as f32],
                        Some(_) => {
                            notes.push(format!("KHR_texture_transform {k} is not two finite numbers: the default used"));
                            d
                        }
                        None => d,
                    }
                };
                let rotation = x.get("rotation").and_then(Value::as_f64).filter(|r| r.is_finite()).unwrap_or(0.0) as f32;
                if let Some(t) = uint(x.get("texCoord")) {
                    tex_coord = t;
                }
                Some(UvTransform { offset: pair("offset", [0.0, 0.0]), rotation, scale: pair("scale", [1.0, 1.0]) })
            }
        };
        let sampler = uint(texture.get("sampler")).and_then(|s| self.raw.get("samplers").and_then(|x| x.get(s as usize)));
        let wrap = |k: &str| match sampler.and_then(|s| s.get(k)).and_then(Value::as_u64) {
            Some(CLAMP_TO_EDGE) => Wrap::ClampToEdge,
            Some(MIRRORED_REPEAT) => Wrap::MirroredRepeat,
            _ => Wrap::Repeat,
        };
        let filter = match sampler.and_then(|s| s.get("magFilter")).and_then(Value::as_u64) {
            Some(NEAREST) => Filter::Nearest,
            _ => Filter::Linear,
        };
        let image = self.image(source as usize, srgb)?;
        Ok(Some(TextureRef { image, tex_coord, wrap: [wrap("wrapS"), wrap("wrapT")], filter, transform }))
    }

    /// Index in `SceneTextures::images` of glTF image `i` decoded for
    /// colour (`srgb`) or data, decoding it on first use.
    fn image(&mut self, i: usize, srgb: bool) -> Result<u32, SceneError> {
        if let Some(&k) = self.image_cache.get(&(i, srgb)) {
            return Ok(k);
        }
        let img = self.raw.get("images").and_then(|x| x.get(i)).ok_or_else(|| self.malformed(format!("image {i} does not exist")))?;
        let name = img.get("name").and_then(Value::as_str).map(str::to_string);
        let err = |location: String, problem: String| SceneError::Image { path: self.path.to_path_buf(), index: i, location, problem };
        let (location, bytes): (String, Vec<u8>) = match (img.get("uri").and_then(Value::as_str), img.get("bufferView").and_then(Value::as_u64)) {
            (Some(uri), _) if uri.starts_with("data:") => {
                let location = "(data URI)".to_string();
                let payload = uri.split_once(";base64,").map(|(_, p)| p);
                match payload.and_then(decode_base64) {
                    Some(b) => (location, b),
                    None => return Err(err(location, "is a data URI that is not valid base64".into())),
                }
            }
            (Some(uri), _) => {
                let location = format!("('{uri}')");
                let base = self.path.parent().unwrap_or_else(|| Path::new(""));
                let file = resolve_uri(base, uri).map_err(|p| err(location.clone(), p.into()))?.0;
                match std::fs::read(&file) {
                    Ok(b) => (location, b),
                    Err(e) => return Err(err(location, format!("could not be read: {e}"))),
                }
            }
            (None, Some(v)) => {
                let location = format!("(buffer view {v})");
                match self.buffer_view(v as usize) {
                    Some(b) => (location, b.to_vec()),
                    None => return Err(err(location, "lies outside its buffer or does not exist".into())),
                }
            }
            (None, None) => return Err(err(String::new(), "has neither a uri nor a bufferView".into())),
        };
        let decoded = image::load_from_memory(&bytes).map_err(|e| err(location.clone(), format!("could not be decoded: {e}")))?;
        let (width, height) = (decoded.width(), decoded.height());
        // to_rgba32f scales each format's integers to [0, 1] (÷255, ÷65535).
        let mut texels: Vec<[f32; 4]> = decoded.to_rgba32f().pixels().map(|p| p.0).collect();
        if srgb {
            for t in &mut texels {
                for c in &mut t[..3] {
                    *c = srgb_to_linear(*c);
                }
            }
        }
        let name = name.unwrap_or_else(|| format!("image{i}"));
        self.textures.images.push(Arc::new(Image { name, width, height, texels }));
        let k = self.textures.images.len() as u32 - 1;
        self.image_cache.insert((i, srgb), k);
        Ok(k)
    }

    /// The bytes of buffer view `v`, if it lies inside its buffer.
    fn buffer_view(&self, v: usize) -> Option<&[u8]> {
        let view = self.root.buffer_views.get(v)?;
        let buf = self.buffers.get(view.buffer.value())?;
        let start = usize::try_from(view.byte_offset.map_or(0, |o| o.0)).ok()?;
        let end = start.checked_add(usize::try_from(view.byte_length.0).ok()?)?;
        buf.get(start..end)
    }
}
