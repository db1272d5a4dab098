//! relMSE per frame (crate docs for the definition), its trimmed variant
//! and the share of it the reference's own noise explains.

use crate::RELMSE_EPS;
use crate::image::{Image, fin, same_size};

/// relMSE with ε = [`RELMSE_EPS`].
pub fn relmse(img: &Image, reference: &Image) -> f64 {
    relmse_eps(img, reference, RELMSE_EPS)
}

/// Mean over pixels and channels of (I − R)² / (R² + eps).
pub fn relmse_eps(img: &Image, reference: &Image, eps: f64) -> f64 {
    same_size(img, reference);
    let mut s = 0.0;
    for (a, r) in img.px.iter().zip(&reference.px) {
        for c in 0..3 {
            let (a, r) = (fin(a[c]), r[c] as f64);
            s += (a - r) * (a - r) / (r * r + eps);
        }
    }
    s / (3 * img.len().max(1)) as f64
}

/// Fraction of pixels [`relmse_trimmed`] leaves out (the largest errors).
pub const TRIM_FRACTION: f64 = 1e-3;

/// relMSE without the `frac` largest per-pixel terms (channels averaged
/// per pixel first): the typical noise, robust to the rare fireflies and
/// blotches that dominate the plain mean in caustic scenes. The plain
/// relMSE stays the headline (those outliers are visible); this one says
/// whether the rest of the image converges.
pub fn relmse_trimmed(img: &Image, reference: &Image, frac: f64) -> f64 {
    same_size(img, reference);
    let mut t: Vec<f64> = img
        .px
        .iter()
        .zip(&reference.px)
        .map(|(a, r)| {
            (0..3)
                .map(|c| {
                    let (a, r) = (fin(a[c]), r[c] as f64);
                    (a - r) * (a - r) / (r * r + RELMSE_EPS)
                })
                .sum::<f64>()
                / 3.0
        })
        .collect();
    t.sort_by(f64::total_cmp);
    let drop = ((frac.clamp(0.0, 1.0) * t.len() as f64).ceil() as usize).min(t.len().saturating_sub(1));
    let kept = &t[..t.len() - drop];
    kept.iter().sum::<f64>() / kept.len().max(1) as f64
}

/// The part of a measured relMSE that the reference's own noise explains:
/// mean of σ_R² / (R² + ε) with σ_R the reference's per-pixel standard
/// error. A measured relMSE not well above this floor cannot be judged with
/// this reference. (E[(I − R)²] = Var I + Var R + bias², so the floor adds.)
pub fn relmse_floor(reference: &Image, ref_stderr: &Image) -> f64 {
    same_size(reference, ref_stderr);
    let mut s = 0.0;
    for (r, e) in reference.px.iter().zip(&ref_stderr.px) {
        for c in 0..3 {
            let (r, e) = (r[c] as f64, e[c] as f64);
            s += e * e / (r * r + RELMSE_EPS);
        }
    }
    s / (3 * reference.len().max(1)) as f64
}
