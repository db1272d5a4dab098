//! The scene bundle a worker fetches by digest (workers need no shared
//! file system): the scene file and every file it references, by relative
//! name. Format: magic `SWBNDL1\n`, u32 LE file count, then per file u32 LE
//! name length, UTF-8 name, u64 LE data length, data. The first file is the
//! scene. The digest is the SHA-256 of the encoded bundle.

use std::path::{Component, Path, PathBuf};

/// The first eight bytes of every bundle.
pub const MAGIC: &[u8; 8] = b"SWBNDL1\n";

/// A scene and the files it references, as one blob.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Bundle {
    /// (relative name, bytes), the scene file first.
    pub files: Vec<(String, Vec<u8>)>,
}

/// Why a bundle cannot be decoded or unpacked.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    /// Truncated, bad magic, or lengths that do not add up.
    #[error("scene bundle is malformed: {0}")]
    Malformed(&'static str),
    /// A name that would land outside the folder it is unpacked into.
    #[error("scene bundle names an unsafe path '{0}'")]
    UnsafePath(String),
    /// Writing a file while unpacking failed.
    #[error("{path}: {source}")]
    Io {
        /// The file being written.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// A relative path that stays inside the folder it is unpacked into.
pub fn safe_relative(name: &str) -> Option<PathBuf> {
    let p = Path::new(name);
    if name.is_empty() || p.is_absolute() {
        return None;
    }
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::Normal(s) => out.push(s),
            Component::CurDir => {}
            _ => return None,
        }
    }
    (!out.as_os_str().is_empty()).then_some(out)
}

impl Bundle {
    /// The scene file's name (the first file).
    pub fn scene_name(&self) -> Option<&str> {
        self.files.first().map(|(n, _)| n.as_str())
    }

    /// The bundle in its wire form (module docs); its SHA-256 is its digest.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend_from_slice(&(self.files.len() as u32).to_le_bytes());
        for (name, data) in &self.files {
            out.extend_from_slice(&(name.len() as u32).to_le_bytes());
            out.extend_from_slice(name.as_bytes());
            out.extend_from_slice(&(data.len() as u64).to_le_bytes());
            out.extend_from_slice(data);
        }
        out
    }

    /// Read a bundle back, refusing malformed input and unsafe names.
    pub fn decode(mut b: &[u8]) -> Result<Bundle, BundleError> {
        fn take<'a>(b: &mut &'a [u8], n: usize) -> Result<&'a [u8], BundleError> {
            if b.len() < n {
                return Err(BundleError::Malformed("truncated"));
            }
            let (h, t) = b.split_at(n);
            *b = t;
            Ok(h)
        }
        if take(&mut b, 8)? != MAGIC {
            return Err(BundleError::Malformed("bad magic"));
        }
        let n = u32::from_le_bytes(take(&mut b, 4)?.try_into().unwrap()) as usize;
        let mut files = Vec::with_capacity(n.min(1024));
        for _ in 0..n {
            let l = u32::from_le_bytes(take(&mut b, 4)?.try_into().unwrap()) as usize;
            let name = std::str::from_utf8(take(&mut b, l)?).map_err(|_| BundleError::Malformed("name not UTF-8"))?;
            if safe_relative(name).is_none() {
                return Err(BundleError::UnsafePath(name.to_string()));
            }
            let dl = u64::from_le_bytes(take(&mut b, 8)?.try_into().unwrap()) as usize;
            files.push((name.to_string(), take(&mut b, dl)?.to_vec()));
        }
        if !b.is_empty() {
            return Err(BundleError::Malformed("trailing bytes"));
        }
        if files.is_empty() {
            return Err(BundleError::Malformed("no scene file"));
        }
        Ok(Bundle { files })
    }

    /// Write every file under `dir`; returns the scene file's path.
    pub fn unpack(&self, dir: &Path) -> Result<PathBuf, BundleError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| BundleError::Io { path, source }
        };
        let mut scene = None;
        for (name, data) in &self.files {
            let rel = safe_relative(name).ok_or_else(|| BundleError::UnsafePath(name.clone()))?;
            let p = dir.join(rel);
            if let Some(parent) = p.parent() {
                std::fs::create_dir_all(parent).map_err(io(parent))?;
            }
            let tmp = p.with_extension(format!("part{}", std::process::id()));
            std::fs::write(&tmp, data).map_err(io(&tmp))?;
            std::fs::rename(&tmp, &p).map_err(io(&p))?;
            scene.get_or_insert(p);
        }
        scene.ok_or(BundleError::Malformed("no scene file"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_unsafe_names() {
        let b = Bundle { files: vec![("a.gltf".into(), b"{}".to_vec()), ("sub/a.bin".into(), vec![1, 2, 3])] };
        assert_eq!(Bundle::decode(&b.encode()).unwrap(), b);
        assert!(safe_relative("../x").is_none());
        assert!(safe_relative("/etc/passwd").is_none());
        assert_eq!(safe_relative("./a/b.bin").unwrap(), PathBuf::from("a/b.bin"));
        let evil = Bundle { files: vec![("../evil".into(), vec![])] };
        assert!(matches!(Bundle::decode(&evil.encode()), Err(BundleError::UnsafePath(_))));
        let dir = std::env::temp_dir().join(format!("sweep-bundle-test-{}", std::process::id()));
        let scene = b.unpack(&dir).unwrap();
        assert_eq!(std::fs::read(dir.join("sub/a.bin")).unwrap(), vec![1, 2, 3]);
        assert_eq!(scene, dir.join("a.gltf"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
