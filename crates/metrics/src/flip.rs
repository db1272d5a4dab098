//! FLIP (optional, behind the `flip` feature) and the 8-bit sRGB encoding
//! it compares.

use crate::image::Image;
#[cfg(feature = "flip")]
use crate::image::same_size;

/// The 8-bit sRGB encoding of the renderer's PNG previews (values clamped
/// to [0, 1]): what LDR-FLIP compares.
pub fn to_srgb8(img: &Image) -> Vec<u8> {
    fn enc(v: f32) -> u8 {
        let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
        let s = if v <= 0.003_130_8 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
        (s * 255.0 + 0.5) as u8
    }
    img.px.iter().flat_map(|p| p.map(enc)).collect()
}

/// Mean LDR-FLIP error (NVIDIA, Andersson et al. 2020) of the sRGB previews
/// of `img` against `reference`, at FLIP's default 67 pixels per degree
/// (a 0.7 m view of a 24" 4K monitor). 0 = identical, 1 = maximal. The
/// `nv-flip` crate wraps the C++ library and exposes LDR only, so the HDR
/// values are clamped to [0, 1] first, like the PNG previews.
#[cfg(feature = "flip")]
pub fn flip_ldr(img: &Image, reference: &Image) -> f64 {
    same_size(img, reference);
    let r = nv_flip::FlipImageRgb8::with_data(reference.width, reference.height, &to_srgb8(reference));
    let t = nv_flip::FlipImageRgb8::with_data(img.width, img.height, &to_srgb8(img));
    let map = nv_flip::flip(r, t, nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let pool = nv_flip::FlipPool::from_image(&map);
    pool.mean() as f64
}

/// Whether this build has [`flip_ldr`].
pub const HAS_FLIP: bool = cfg!(feature = "flip");
