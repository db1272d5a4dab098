//! The container: JSON or GLB framing, gltf-json validation, and the
//! buffers (GLB BIN chunk, external files, base64 data URIs).

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use ::gltf::json;
use ::gltf::json::validation::{Checked, Validate};

use crate::error::SceneError;

/// Run gltf-json's validation, tolerating what the loader handles itself:
/// `extensionsRequired` (checked against our own list) and a `POSITION`
/// accessor without `min`/`max` (bounds are computed from the data).
pub(super) fn validate(root: &json::Root) -> Result<(), String> {
    // gltf-json's primitive hook indexes `accessors[POSITION]` unchecked.
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let pos = prim.attributes.get(&Checked::Valid(json::mesh::Semantic::Positions));
            if pos.is_some_and(|a| a.value() >= root.accessors.len()) {
                return Err(format!("meshes[{m}].primitives[{p}].attributes[\"POSITION\"]: Index out of bounds"));
            }
        }
    }
    let mut errors: Vec<String> = Vec::new();
    root.validate(root, json::Path::new, &mut |p: &dyn Fn() -> json::Path, e: json::validation::Error| {
        let p = p().0;
        let tolerated = p.starts_with("extensionsRequired")
            || p.ends_with("[\"POSITION\"].min")
            || p.ends_with("[\"POSITION\"].max");
        if !tolerated {
            errors.push(format!("{p}: {e}"));
        }
    });
    if errors.is_empty() {
        return Ok(());
    }
    let n = errors.len();
    let mut msg = errors.into_iter().take(5).collect::<Vec<_>>().join("; ");
    if n > 5 {
        msg.push_str(&format!("; and {} more", n - 5));
    }
    Err(msg)
}

/// Strip a UTF-8 byte-order mark and trailing padding (spaces, NULs) that
/// some writers leave after the JSON.
pub(super) fn trim_json(b: &[u8]) -> &[u8] {
    let b = b.strip_prefix(&[0xEF, 0xBB, 0xBF]).unwrap_or(b);
    let end = b.iter().rposition(|&c| !matches!(c, 0 | b' ' | b'\t' | b'\n' | b'\r')).map_or(0, |i| i + 1);
    &b[..end]
}

/// Split a GLB container into its JSON chunk and optional BIN chunk.
pub(super) fn split_glb(data: &[u8]) -> Result<(&[u8], Option<&[u8]>), String> {
    let u32_at = |at: usize| -> Option<u32> {
        let b: [u8; 4] = data.get(at..at.checked_add(4)?)?.try_into().ok()?;
        Some(u32::from_le_bytes(b))
    };
    let version = u32_at(4).ok_or("truncated header")?;
    if version != 2 {
        return Err(format!("version {version} is not supported (only glTF 2.0)"));
    }
    let length = u32_at(8).ok_or("truncated header")? as usize;
    if length > data.len() {
        return Err(format!("header gives a length of {length} bytes, but the file has only {}", data.len()));
    }
    if length < 12 {
        return Err(format!("header gives a length of {length} bytes, less than the header itself"));
    }
    let data = &data[..length];
    const JSON: u32 = 0x4E4F_534A;
    const BIN: u32 = 0x004E_4942;
    let (mut json, mut bin) = (None, None);
    let mut at = 12usize;
    while at + 8 <= data.len() {
        let (Some(len), Some(ty)) = (u32_at(at), u32_at(at + 4)) else { break };
        let start = at + 8;
        let chunk = start
            .checked_add(len as usize)
            .and_then(|end| data.get(start..end))
            .ok_or_else(|| format!("chunk at byte {at} ({len} bytes) runs past the end of the file"))?;
        match ty {
            JSON if json.is_none() => json = Some(chunk),
            BIN if bin.is_none() => bin = Some(chunk),
            _ => {} // unknown chunk types are to be ignored
        }
        at = (start + chunk.len() + 3) & !3;
    }
    let json = json.ok_or("no JSON chunk")?;
    Ok((json, bin))
}

/// Read every buffer: the GLB BIN chunk, an external file relative to the
/// scene file, or a base64 data URI; each must hold at least `byteLength` bytes.
pub(super) fn load_buffers<'b>(
    path: &Path,
    root: &json::Root,
    blob: Option<&'b [u8]>,
) -> Result<Vec<Cow<'b, [u8]>>, SceneError> {
    let base = path.parent().unwrap_or_else(|| Path::new(""));
    let mut blob = blob;
    let mut out = Vec::with_capacity(root.buffers.len());
    for (index, buffer) in root.buffers.iter().enumerate() {
        let err = |location: &str, problem: String| SceneError::Buffer {
            path: path.to_path_buf(),
            index,
            location: location.to_string(),
            problem,
        };
        let (location, data): (String, Cow<'b, [u8]>) = match buffer.uri.as_deref() {
            None => {
                let location = "(GLB BIN chunk)".to_string();
                match blob.take() {
                    Some(b) => (location, Cow::Borrowed(b)),
                    None => return Err(err(&location, "is missing: the buffer has no uri and the file has no GLB BIN chunk left".into())),
                }
            }
            Some(uri) if uri.starts_with("data:") => {
                let location = "(data URI)".to_string();
                let rest = &uri[5..];
                let Some((_, payload)) = rest.split_once(";base64,") else {
                    return Err(err(&location, "is a data URI that is not base64-encoded, which is not supported".into()));
                };
                match decode_base64(payload) {
                    Some(d) => (location, Cow::Owned(d)),
                    None => return Err(err(&location, "has a data URI whose base64 payload is invalid".into())),
                }
            }
            Some(uri) => {
                let location = format!("('{uri}')");
                let file = match resolve_uri(base, uri) {
                    Ok((file, _)) => file,
                    Err(problem) => return Err(err(&location, problem.into())),
                };
                match std::fs::read(&file) {
                    Ok(d) => (location, Cow::Owned(d)),
                    Err(e) => return Err(err(&location, format!("could not be read: {e}"))),
                }
            }
        };
        let need = buffer.byte_length.0;
        if (data.len() as u64) < need {
            return Err(err(&location, format!("is {} bytes long, but its byteLength is {need}", data.len())));
        }
        out.push(data);
    }
    Ok(out)
}

/// Where the file of a non-`data:` URI lives: `file:` URIs as they say,
/// anything else relative to the scene's folder `base`, percent-decoded;
/// also the decoded name (relative to `base` unless `file:`).
pub(super) fn resolve_uri(base: &Path, uri: &str) -> Result<(PathBuf, String), &'static str> {
    if let Some(rest) = uri.strip_prefix("file://").or_else(|| uri.strip_prefix("file:")) {
        let decoded = percent_decode(rest);
        Ok((PathBuf::from(&decoded), decoded))
    } else if uri.contains(':') {
        Err("uses a URI scheme that is not supported (only relative paths, file: and data:)")
    } else {
        let decoded = percent_decode(uri);
        Ok((base.join(&decoded), decoded))
    }
}

/// One file a scene is read from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneFile {
    /// The name the scene gives it, percent-decoded: relative to the scene's
    /// folder (an absolute path for a `file:` URI); the scene file's own name
    /// for the scene file.
    pub name: String,
    /// Where the loader reads it.
    pub path: PathBuf,
    /// The URI as written in the file (`None` for the scene file itself).
    pub uri: Option<String>,
}

/// The files a scene depends on: the `.gltf`/`.glb` itself first, then
/// every external buffer and image in the order the file lists them (each
/// name once; `data:` URIs and the GLB BIN chunk live inside the scene
/// file). Names are resolved exactly as [`super::load`] resolves them, so
/// whoever ships a scene (the coordinator's scene bundle) ships what the
/// loader will read. Only the JSON is parsed, not validated.
pub fn scene_files(path: &Path) -> Result<Vec<SceneFile>, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Read { path: path.to_path_buf(), source })?;
    let malformed = |message: String| SceneError::Malformed { path: path.to_path_buf(), message };
    let json_bytes = if bytes.starts_with(b"glTF") {
        split_glb(&bytes).map_err(|m| malformed(format!("GLB container: {m}")))?.0
    } else {
        &bytes[..]
    };
    let raw: serde_json::Value = serde_json::from_slice(trim_json(json_bytes)).map_err(|e| malformed(e.to_string()))?;
    let base = path.parent().unwrap_or_else(|| Path::new(""));
    let own = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
    let mut out = vec![SceneFile { name: own, path: path.to_path_buf(), uri: None }];
    for list in ["buffers", "images"] {
        let items = raw.get(list).and_then(serde_json::Value::as_array).map_or(&[][..], Vec::as_slice);
        for (index, item) in items.iter().enumerate() {
            let Some(uri) = item.get("uri").and_then(serde_json::Value::as_str) else { continue };
            if uri.starts_with("data:") {
                continue;
            }
            let (file, name) = resolve_uri(base, uri).map_err(|problem| {
                let location = format!("('{uri}')");
                if list == "buffers" {
                    SceneError::Buffer { path: path.to_path_buf(), index, location, problem: problem.into() }
                } else {
                    malformed(format!("image {index} {location} {problem}"))
                }
            })?;
            if out.iter().all(|f| f.name != name) {
                out.push(SceneFile { name, path: file, uri: Some(uri.to_string()) });
            }
        }
    }
    Ok(out)
}

/// Standard (and URL-safe) base64, padding optional, whitespace ignored.
pub(super) fn decode_base64(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() / 4 * 3 + 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            b'=' => break,
            b' ' | b'\n' | b'\r' | b'\t' => continue,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

/// Decode `%XX` escapes of a relative URI (malformed escapes are kept as
/// they are). Public so that whoever resolves a scene's files (the
/// coordinator's scene bundle) names exactly the files the loader reads.
pub fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = b.get(i + 1..i + 3).and_then(|h| std::str::from_utf8(h).ok());
            if let Some(v) = hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trip() {
        assert_eq!(decode_base64("aGVsbG8=").as_deref(), Some(&b"hello"[..]));
        assert_eq!(decode_base64("aGVsbG8").as_deref(), Some(&b"hello"[..]));
        assert_eq!(decode_base64("AAECAw==").as_deref(), Some(&[0u8, 1, 2, 3][..]));
        assert!(decode_base64("a*b").is_none());
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("my%20scene.bin"), "my scene.bin");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("%zz"), "%zz");
    }

    #[test]
    fn glb_framing_errors_do_not_panic() {
        assert!(split_glb(b"glTF").is_err());
        let mut h = b"glTF".to_vec();
        h.extend_from_slice(&2u32.to_le_bytes());
        h.extend_from_slice(&4u32.to_le_bytes());
        assert!(split_glb(&h).is_err(), "length shorter than the header");
        let mut h = b"glTF".to_vec();
        h.extend_from_slice(&2u32.to_le_bytes());
        h.extend_from_slice(&28u32.to_le_bytes());
        h.extend_from_slice(&100u32.to_le_bytes());
        h.extend_from_slice(&0x4E4F_534Au32.to_le_bytes());
        h.extend_from_slice(b"{}  ");
        assert!(split_glb(&h).is_err(), "chunk longer than the file");
    }

    #[test]
    fn json_trimming() {
        assert_eq!(trim_json(b"\xEF\xBB\xBF{}  \0\0"), b"{}");
    }
}
