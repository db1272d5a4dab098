//! The image the metrics compare (linear RGB, as the EXRs hold it), its
//! luminance, and the checks and clean-up every metric shares.

use crate::LUMA;

/// A linear-RGB image, row-major, (0, 0) top-left.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Linear RGB, row-major.
    pub px: Vec<[f32; 3]>,
}

impl Image {
    /// Panics unless `px.len() == width·height`.
    pub fn new(width: u32, height: u32, px: Vec<[f32; 3]>) -> Image {
        assert_eq!(px.len(), width as usize * height as usize, "image of {width}x{height} with {} pixels", px.len());
        Image { width, height, px }
    }
    /// An image of one colour.
    pub fn filled(width: u32, height: u32, v: [f32; 3]) -> Image {
        Image::new(width, height, vec![v; width as usize * height as usize])
    }
    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.px.len()
    }
    /// Whether it has no pixels.
    pub fn is_empty(&self) -> bool {
        self.px.is_empty()
    }
    /// Rec. 709 luminance of pixel `i`.
    pub fn luminance(&self, i: usize) -> f64 {
        luminance(self.px[i])
    }
}

/// Rec. 709 luminance of a linear RGB value (weights [`crate::LUMA`]).
pub fn luminance(p: [f32; 3]) -> f64 {
    LUMA[0] * p[0] as f64 + LUMA[1] * p[1] as f64 + LUMA[2] * p[2] as f64
}

pub(crate) fn same_size(a: &Image, b: &Image) {
    assert_eq!((a.width, a.height), (b.width, b.height), "comparing images of different sizes");
}

pub(crate) fn same_len(a: &[Image], b: &[Image]) {
    assert_eq!(a.len(), b.len(), "comparing animations of different lengths");
}

/// Non-finite test values count as the worst plausible error rather than
/// poisoning the mean: they are replaced by 0 (black) — the renderer drops
/// non-finite samples the same way.
#[inline]
pub(crate) fn fin(v: f32) -> f64 {
    if v.is_finite() { v as f64 } else { 0.0 }
}
