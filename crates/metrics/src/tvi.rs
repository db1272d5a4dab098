//! The [Fan06] perceptual error: luminance differences in units of the
//! Ferwerda et al. 1996 threshold versus intensity at the display scale
//! [`crate::DISPLAY_WHITE_NITS`].

use crate::image::{Image, fin, luminance, same_size};
use crate::{DISPLAY_WHITE_NITS, LUMA};

/// Ferwerda et al. 1996 photopic threshold-versus-intensity: the just
/// noticeable luminance difference (cd/m²) at adaptation luminance `la`
/// (cd/m²). Values below 1e-6 cd/m² are clamped there (the curve is flat
/// below 10^-2.6 anyway).
pub fn tvi(la: f64) -> f64 {
    let l = la.max(1e-6).log10();
    let log_t = if l <= -2.6 {
        -0.72
    } else if l >= 1.9 {
        l - 1.255
    } else {
        (0.249 * l + 0.65).powf(2.7) - 0.72
    };
    10f64.powf(log_t)
}

/// The threshold in linear scene units at scene luminance `y`.
#[inline]
pub(crate) fn tvi_scene(y: f64) -> f64 {
    tvi(y.max(0.0) * DISPLAY_WHITE_NITS) / DISPLAY_WHITE_NITS
}

/// [Fan06] perceptually weighted error of one frame: mean over pixels of
/// ((Y_I − Y_R) / tvi_scene(Y_R))², see the crate docs for the scale.
pub fn tvi_error(img: &Image, reference: &Image) -> f64 {
    same_size(img, reference);
    let mut s = 0.0;
    for (a, r) in img.px.iter().zip(&reference.px) {
        let ya = LUMA[0] * fin(a[0]) + LUMA[1] * fin(a[1]) + LUMA[2] * fin(a[2]);
        let yr = luminance(*r);
        let d = (ya - yr) / tvi_scene(yr);
        s += d * d;
    }
    s / img.len().max(1) as f64
}

/// The TVI error the reference's own noise explains (luminance standard
/// error taken as Σ w_c σ_c, the fully-correlated upper bound).
pub fn tvi_floor(reference: &Image, ref_stderr: &Image) -> f64 {
    same_size(reference, ref_stderr);
    let mut s = 0.0;
    for (r, e) in reference.px.iter().zip(&ref_stderr.px) {
        let d = luminance(*e) / tvi_scene(luminance(*r));
        s += d * d;
    }
    s / reference.len().max(1) as f64
}
