//! Temporal error: TFE and the flicker index F (crate docs), and the naive
//! frame-difference energy they are contrasted with.

use serde::Serialize;

use crate::image::{Image, fin, luminance, same_len, same_size};
use crate::tvi::tvi_scene;
use crate::{LUMA, RELMSE_EPS};

/// TFE and F, in the relMSE weighting and in the TVI weighting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Temporal {
    /// Consecutive frame pairs used.
    pub pairs: usize,
    /// TFE in relMSE units.
    pub tfe: f64,
    /// F in the relMSE weighting.
    pub flicker_index: f64,
    /// TFE on luminance in TVI units.
    pub tfe_tvi: f64,
    /// F in the TVI weighting.
    pub flicker_index_tvi: f64,
}

/// TFE and F over consecutive frames (see the crate docs). Fewer than two
/// frames give zeros.
#[allow(clippy::needless_range_loop)]
pub fn temporal(test: &[Image], reference: &[Image]) -> Temporal {
    same_len(test, reference);
    let mut t = Temporal::default();
    if test.len() < 2 {
        return t;
    }
    let (mut num, mut den, mut num_v, mut den_v) = (0.0, 0.0, 0.0, 0.0);
    let mut n = 0usize;
    for k in 0..test.len() - 1 {
        let (i0, i1, r0, r1) = (&test[k], &test[k + 1], &reference[k], &reference[k + 1]);
        same_size(i0, r0);
        same_size(i1, r1);
        same_size(r0, r1);
        for j in 0..r0.len() {
            let (mut y0, mut y1) = (0.0, 0.0);
            for c in 0..3 {
                let (a0, a1, b0, b1) = (fin(i0.px[j][c]), fin(i1.px[j][c]), r0.px[j][c] as f64, r1.px[j][c] as f64);
                let (e0, e1) = (a0 - b0, a1 - b1);
                let rbar = 0.5 * (b0 + b1);
                let w2 = rbar * rbar + RELMSE_EPS;
                num += (e1 - e0) * (e1 - e0) / w2;
                den += (e0 * e0 + e1 * e1) / w2;
                y0 += LUMA[c] * e0;
                y1 += LUMA[c] * e1;
            }
            let w = tvi_scene(0.5 * (luminance(r0.px[j]) + luminance(r1.px[j])));
            let w2 = w * w;
            num_v += (y1 - y0) * (y1 - y0) / w2;
            den_v += (y0 * y0 + y1 * y1) / w2;
            n += 1;
        }
    }
    t.pairs = test.len() - 1;
    t.tfe = num / (3 * n.max(1)) as f64;
    t.tfe_tvi = num_v / n.max(1) as f64;
    t.flicker_index = if den > 0.0 { num / den } else { 0.0 };
    t.flicker_index_tvi = if den_v > 0.0 { num_v / den_v } else { 0.0 };
    t
}

/// Mean over pairs of the plain frame-difference energy
/// mean (I_{k+1} − I_k)² / (R̄² + ε): what a reference-free flicker measure
/// would report. Only for contrast in tests and reports: it punishes real
/// motion, which TFE does not.
pub fn naive_frame_difference(test: &[Image], reference: &[Image]) -> f64 {
    same_len(test, reference);
    if test.len() < 2 {
        return 0.0;
    }
    let (mut s, mut n) = (0.0, 0usize);
    for k in 0..test.len() - 1 {
        for j in 0..test[k].len() {
            for c in 0..3 {
                let d = fin(test[k + 1].px[j][c]) - fin(test[k].px[j][c]);
                let rbar = 0.5 * (reference[k].px[j][c] as f64 + reference[k + 1].px[j][c] as f64);
                s += d * d / (rbar * rbar + RELMSE_EPS);
                n += 1;
            }
        }
    }
    s / n.max(1) as f64
}
