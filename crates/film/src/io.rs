//! Atomic writers: every file goes to a temporary name in the same folder
//! and is renamed into place, so a reader never sees half a frame and a
//! crash never leaves a corrupt one (conventions.md, "Frames out").

use std::fs;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum FilmError {
    #[error("{path}: cannot write: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: cannot encode EXR: {message}")]
    Exr { path: PathBuf, message: String },
    #[error("{path}: cannot encode PNG: {message}")]
    Png { path: PathBuf, message: String },
    #[error("{path}: cannot read EXR: {message}")]
    ReadExr { path: PathBuf, message: String },
    #[error("{path}: {width}x{height} image but {len} pixels given")]
    Size { path: PathBuf, width: u32, height: u32, len: usize },
}

fn temp_sibling(path: &Path, ext: &str) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let pid = std::process::id();
    path.with_file_name(format!(".{name}.{pid}.tmp.{ext}"))
}

fn commit(tmp: &Path, path: &Path) -> Result<(), FilmError> {
    fs::rename(tmp, path).map_err(|source| {
        let _ = fs::remove_file(tmp);
        FilmError::Io { path: path.to_path_buf(), source }
    })
}

/// Write bytes atomically.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), FilmError> {
    let tmp = temp_sibling(path, "part");
    fs::write(&tmp, bytes).map_err(|source| FilmError::Io { path: path.to_path_buf(), source })?;
    commit(&tmp, path)
}

fn check(path: &Path, width: u32, height: u32, len: usize) -> Result<(), FilmError> {
    if width as usize * height as usize != len {
        return Err(FilmError::Size { path: path.to_path_buf(), width, height, len });
    }
    Ok(())
}

/// Linear RGB, 32-bit float channels R, G, B, RLE-compressed scan lines
/// written in increasing order. (The `exr` crate's default order is
/// "unspecified": its parallel compressor then writes chunks as they finish,
/// so an image of many chunks got different bytes, the same pixels, from
/// run to run; with the order fixed the bytes are a function of the pixels.)
pub fn write_exr(path: &Path, width: u32, height: u32, px: &[[f32; 3]]) -> Result<(), FilmError> {
    use exr::prelude::*;
    check(path, width, height, px.len())?;
    let tmp = temp_sibling(path, "exr");
    let w = width as usize;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let p = px[y * w + x];
        (p[0], p[1], p[2])
    });
    let encoding = Encoding { line_order: LineOrder::Increasing, ..Encoding::FAST_LOSSLESS };
    Image::from_encoded_channels((w, height as usize), encoding, channels)
        .write()
        .to_file(&tmp)
    .map_err(|e| {
        let _ = fs::remove_file(&tmp);
        match e {
            exr::error::Error::Io(source) => FilmError::Io { path: path.to_path_buf(), source },
            other => FilmError::Exr { path: path.to_path_buf(), message: other.to_string() },
        }
    })?;
    commit(&tmp, path)
}

/// Read an RGB(A) EXR back (tests, resume, references).
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>), FilmError> {
    use exr::prelude::*;
    let img = read_first_rgba_layer_from_file(
        path,
        |res, _| (res.width(), vec![[0.0f32; 3]; res.width() * res.height()]),
        |(w, px), pos, (r, g, b, _a): (f32, f32, f32, f32)| px[pos.y() * *w + pos.x()] = [r, g, b],
    )
    .map_err(|e| FilmError::ReadExr { path: path.to_path_buf(), message: e.to_string() })?;
    let size = img.layer_data.size;
    let (_, px) = img.layer_data.channel_data.pixels;
    Ok((size.width() as u32, size.height() as u32, px))
}

/// sRGB transfer function (IEC 61966-2-1).
fn srgb_encode(v: f32) -> u8 {
    let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
    let s = if v <= 0.003_130_8 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0 + 0.5) as u8
}

/// 8-bit sRGB preview (linear values clamped to [0, 1]).
pub fn write_png(path: &Path, width: u32, height: u32, px: &[[f32; 3]]) -> Result<(), FilmError> {
    check(path, width, height, px.len())?;
    let bytes: Vec<u8> = px.iter().flat_map(|p| p.map(srgb_encode)).collect();
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(&bytes, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| FilmError::Png { path: path.to_path_buf(), message: e.to_string() })?;
    write_bytes(path, &out)
}

use image::ImageEncoder;

/// Pretty JSON, atomically.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), FilmError> {
    let mut s = serde_json::to_string_pretty(value).unwrap_or_else(|_| "{}".into());
    s.push('\n');
    write_bytes(path, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_round_trip_is_exact_and_leaves_no_temp_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("frame_0003.exr");
        let px: Vec<[f32; 3]> = (0..12).map(|i| [i as f32, 0.5 * i as f32, 1e-7 * i as f32]).collect();
        write_exr(&p, 4, 3, &px).unwrap();
        let (w, h, back) = read_exr(&p).unwrap();
        assert_eq!((w, h), (4, 3));
        assert_eq!(back, px);
        write_png(&dir.path().join("frame_0003.png"), 4, 3, &px).unwrap();
        let names: Vec<String> =
            fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        assert_eq!(names.len(), 2, "{names:?}");
    }

    /// An image of many chunks (512 scan lines, noisy so that they compress
    /// unevenly) written four times gives the same bytes each time, and reads
    /// back exactly. (With the crate's default "unspecified" line order the
    /// parallel compressor wrote chunks as they finished: checked, this test
    /// then fails.)
    #[test]
    fn an_exr_of_many_chunks_has_the_same_bytes_every_time() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (256u32, 512u32);
        let mut state = 1u64;
        let px: Vec<[f32; 3]> = (0..w * h)
            .map(|i| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let noise = if (i / w) % 3 == 0 { (state >> 40) as f32 } else { 0.0 };
                [noise, (i % w) as f32, 0.25]
            })
            .collect();
        let mut files = Vec::new();
        for k in 0..4 {
            let p = dir.path().join(format!("f{k}.exr"));
            write_exr(&p, w, h, &px).unwrap();
            files.push(fs::read(&p).unwrap());
        }
        assert!(files.iter().all(|f| *f == files[0]), "the bytes differ between writes");
        assert_eq!(read_exr(&dir.path().join("f0.exr")).unwrap().2, px);
    }

    #[test]
    fn size_mismatch_and_unwritable_folder_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let e = write_exr(&dir.path().join("a.exr"), 2, 2, &[[0.0; 3]; 3]).unwrap_err();
        assert!(e.to_string().contains("2x2"));
        let e = write_png(Path::new("/nonexistent-dir/x.png"), 1, 1, &[[0.0; 3]]).unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir/x.png"), "{e}");
    }

    #[test]
    fn srgb_endpoints() {
        assert_eq!(srgb_encode(0.0), 0);
        assert_eq!(srgb_encode(1.0), 255);
        assert_eq!(srgb_encode(f32::NAN), 0);
        assert_eq!(srgb_encode(0.2158), 128);
    }
}
