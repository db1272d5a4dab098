//! The single-render bias check on block means (the ensemble version,
//! for correlated estimators, is [`crate::ensemble`]).

use serde::Serialize;

use crate::LUMA;
use crate::image::{Image, fin, luminance, same_len, same_size};

/// The bias check: per frame, the image is cut into `block`×`block` pixel
/// blocks and each block's mean luminance difference d = mean(Y_I − Y_R) is
/// compared with its standard error. Pixel noise averages out over a block
/// (and over all blocks and frames for the global figure); a systematic
/// error does not.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BlockBias {
    /// Block side, pixels.
    pub block: u32,
    /// Blocks used (over all frames; blocks with fewer than 4 pixels skipped).
    pub blocks: usize,
    /// Σ_b |d_b| / Σ_b mean(Y_R)_b: mean absolute block difference, relative.
    pub rel_mean_abs_diff: f64,
    /// Σ (Y_I − Y_R) / Σ Y_R over every pixel of every frame: the relative
    /// global bias (energy lost or gained).
    pub global_rel_diff: f64,
    /// Its z-score against the pooled block standard errors.
    pub global_z: f64,
    /// z_b = d_b / se_b with se_b = s_b/√n from the spread s_b of Y_I − Y_R
    /// inside the block: that spread holds both images' pixel noise (and any
    /// bias varying inside the block, which makes the test conservative).
    /// It assumes independent pixel errors; chains that spread one path's
    /// energy over many pixels correlate them and inflate z.
    /// Unbiased: rms z ≈ 1 and about 0.3% of blocks above 3.
    pub rms_z: f64,
    /// Fraction of blocks with |z| > 3.
    pub frac_abs_z_over_3: f64,
    /// Largest |z| over the blocks.
    pub max_abs_z: f64,
    /// With the reference's standard error: z against the reference's own
    /// block standard error sqrt(Σσ²)/n only. Large values say the
    /// reference resolves the difference; values near 1 say the reference
    /// is too noisy to tell.
    pub rms_z_ref: Option<f64>,
    /// Fraction of blocks with |z_ref| > 3.
    pub frac_abs_z_ref_over_3: Option<f64>,
    /// Median over blocks of the reference's share of the block-difference
    /// variance, se_ref² / se_b²: near 1 means the reference's noise
    /// dominates and it is too noisy to judge this image.
    pub ref_noise_share: Option<f64>,
}

/// The block-mean bias check of `test` against `reference` with
/// `block`×`block` blocks (see [`BlockBias`]); `ref_stderr` adds the
/// reference-noise figures.
pub fn block_bias(test: &[Image], reference: &[Image], ref_stderr: Option<&[Image]>, block: u32) -> BlockBias {
    same_len(test, reference);
    let block = block.max(1);
    let mut out = BlockBias { block, ..Default::default() };
    let (mut sum_abs, mut sum_ref, mut sum_e, mut sum_r, mut var_global) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut z2, mut over3, mut zmax) = (0.0, 0usize, 0.0f64);
    let (mut zr2, mut over3r, mut shares) = (0.0, 0usize, Vec::new());
    for k in 0..test.len() {
        let (img, r) = (&test[k], &reference[k]);
        same_size(img, r);
        let se = ref_stderr.map(|s| &s[k]);
        if let Some(se) = se {
            same_size(se, r);
        }
        for by in (0..r.height).step_by(block as usize) {
            for bx in (0..r.width).step_by(block as usize) {
                let (mut n, mut se_sum, mut se_sq, mut yr_sum, mut ref_var) = (0usize, 0.0, 0.0, 0.0, 0.0);
                for y in by..(by + block).min(r.height) {
                    for x in bx..(bx + block).min(r.width) {
                        let i = (y * r.width + x) as usize;
                        let p = img.px[i];
                        let ya = LUMA[0] * fin(p[0]) + LUMA[1] * fin(p[1]) + LUMA[2] * fin(p[2]);
                        let yr = luminance(r.px[i]);
                        let e = ya - yr;
                        n += 1;
                        se_sum += e;
                        se_sq += e * e;
                        yr_sum += yr;
                        if let Some(s) = se {
                            let sy = luminance(s.px[i]);
                            ref_var += sy * sy;
                        }
                    }
                }
                if n < 4 {
                    continue;
                }
                let nf = n as f64;
                let d = se_sum / nf;
                let s2 = ((se_sq - nf * d * d) / (nf - 1.0)).max(0.0);
                let var_b = s2 / nf;
                out.blocks += 1;
                sum_abs += d.abs();
                sum_ref += yr_sum / nf;
                sum_e += se_sum;
                sum_r += yr_sum;
                var_global += var_b * nf * nf;
                let z = if var_b > 0.0 { d / var_b.sqrt() } else if d == 0.0 { 0.0 } else { f64::INFINITY };
                z2 += z * z;
                if z.abs() > 3.0 {
                    over3 += 1;
                }
                zmax = zmax.max(z.abs());
                if se.is_some() {
                    let vr = ref_var / (nf * nf);
                    let zr = if vr > 0.0 { d / vr.sqrt() } else if d == 0.0 { 0.0 } else { f64::INFINITY };
                    zr2 += zr * zr;
                    if zr.abs() > 3.0 {
                        over3r += 1;
                    }
                    if var_b > 0.0 {
                        shares.push((vr / var_b).min(1.0));
                    }
                }
            }
        }
    }
    if out.blocks == 0 {
        return out;
    }
    let nb = out.blocks as f64;
    out.rel_mean_abs_diff = if sum_ref > 0.0 { sum_abs / sum_ref } else { 0.0 };
    out.global_rel_diff = if sum_r > 0.0 { sum_e / sum_r } else { 0.0 };
    out.global_z = if var_global > 0.0 { sum_e / var_global.sqrt() } else { 0.0 };
    out.rms_z = (z2 / nb).sqrt();
    out.frac_abs_z_over_3 = over3 as f64 / nb;
    out.max_abs_z = zmax;
    if ref_stderr.is_some() {
        out.rms_z_ref = Some((zr2 / nb).sqrt());
        out.frac_abs_z_ref_over_3 = Some(over3r as f64 / nb);
        shares.sort_by(f64::total_cmp);
        out.ref_noise_share = shares.get(shares.len() / 2).copied();
    }
    out
}
