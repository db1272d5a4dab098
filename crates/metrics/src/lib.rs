//! Error metrics of a rendered animation against a reference
//! (algorithm.md §13): per-frame relMSE and the [Fan06] TVI-weighted error,
//! a bias check on block means, and the temporal flicker error TFE with the
//! flicker index F of §13.3.
//!
//! Every metric takes linear-RGB images (what the renderer's EXRs hold) and
//! computes in f64. Definitions, fixed here once:
//!
//! * **relMSE** = mean over pixels and the three channels of
//!   (I − R)² / (R² + ε), ε = [`RELMSE_EPS`] = 0.01 (the usual definition,
//!   e.g. Rousselle et al. 2011; ε keeps black pixels from dominating).
//! * **TVI error** [Fan06] = mean over pixels of
//!   ((Y_I − Y_R)·S / tvi(Y_R·S))², Y the Rec. 709 luminance and tvi the
//!   photopic threshold-versus-intensity of Ferwerda et al. 1996 in cd/m²,
//!   with the display scale S = [`DISPLAY_WHITE_NITS`] = 100 cd/m² per unit
//!   of linear radiance (scene value 1.0 is shown as a 100-nit white, a
//!   standard SDR display). The adaptation luminance is the reference
//!   pixel's own.
//! * **TFE** (temporal flicker error of frame differences) = mean over
//!   consecutive pairs (k, k+1), pixels and channels of
//!   ((I_{k+1} − I_k) − (R_{k+1} − R_k))² / w², with the relMSE weight
//!   w² = R̄² + ε on R̄ = (R_k + R_{k+1})/2, so TFE is in relMSE units; the
//!   TVI variant uses luminance and w = tvi(S·Ȳ_R)/S.
//! * **F** (flicker index) = Σ (Δe)²/w² / Σ (e_k² + e_{k+1}²)/w² over the
//!   same pairs, pixels and channels, e = I − R: the lag-1 quantity
//!   1 − ρ₁ of the error. F ≈ 1 for error that is independent frame to
//!   frame (white temporal noise), F → 0 for error that stays put (a
//!   constant bias has F = 0), F → 2 for error that alternates. It always
//!   goes with TFE or relMSE: a perfect image has no F (reported as 0).
//!
//! Real motion is never punished: TFE compares the test's frame-to-frame
//! change with the reference's, so an exact copy of a moving reference has
//! TFE 0 whatever moves.

use serde::Serialize;

pub mod ensemble;

/// ε of relMSE's (I − R)² / (R² + ε) and of TFE's weight.
pub const RELMSE_EPS: f64 = 1e-2;
/// Display luminance, cd/m², of a linear scene value of 1.0 for the TVI error.
pub const DISPLAY_WHITE_NITS: f64 = 100.0;
/// Rec. 709 / sRGB luminance weights (the renderer's `Rgb::luminance`).
pub const LUMA: [f64; 3] = [0.212_671, 0.715_160, 0.072_169];

/// A linear-RGB image, row-major, (0, 0) top-left.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub px: Vec<[f32; 3]>,
}

impl Image {
    /// Panics unless `px.len() == width·height`.
    pub fn new(width: u32, height: u32, px: Vec<[f32; 3]>) -> Image {
        assert_eq!(px.len(), width as usize * height as usize, "image of {width}x{height} with {} pixels", px.len());
        Image { width, height, px }
    }
    pub fn filled(width: u32, height: u32, v: [f32; 3]) -> Image {
        Image::new(width, height, vec![v; width as usize * height as usize])
    }
    pub fn len(&self) -> usize {
        self.px.len()
    }
    pub fn is_empty(&self) -> bool {
        self.px.is_empty()
    }
    pub fn luminance(&self, i: usize) -> f64 {
        luminance(self.px[i])
    }
}

pub fn luminance(p: [f32; 3]) -> f64 {
    LUMA[0] * p[0] as f64 + LUMA[1] * p[1] as f64 + LUMA[2] * p[2] as f64
}

fn same_size(a: &Image, b: &Image) {
    assert_eq!((a.width, a.height), (b.width, b.height), "comparing images of different sizes");
}

fn same_len(a: &[Image], b: &[Image]) {
    assert_eq!(a.len(), b.len(), "comparing animations of different lengths");
}

/// Non-finite test values count as the worst plausible error rather than
/// poisoning the mean: they are replaced by 0 (black) — the renderer drops
/// non-finite samples the same way.
#[inline]
fn fin(v: f32) -> f64 {
    if v.is_finite() { v as f64 } else { 0.0 }
}

// ---------------------------------------------------------------------------
// Per frame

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
fn tvi_scene(y: f64) -> f64 {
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

// ---------------------------------------------------------------------------
// Temporal

/// TFE and F, in the relMSE weighting and in the TVI weighting.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Temporal {
    /// Consecutive frame pairs used.
    pub pairs: usize,
    pub tfe: f64,
    pub flicker_index: f64,
    pub tfe_tvi: f64,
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

// ---------------------------------------------------------------------------
// Animation summary

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FrameErrors {
    pub relmse: f64,
    /// relMSE without the largest [`TRIM_FRACTION`] of pixel terms.
    pub relmse_trimmed: f64,
    pub tvi: f64,
    /// The reference's own share (its noise floor), when its standard error is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relmse_floor: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tvi_floor: Option<f64>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct AnimationErrors {
    /// Means over frames.
    pub relmse: f64,
    pub relmse_trimmed: f64,
    pub tvi: f64,
    pub relmse_floor: Option<f64>,
    pub tvi_floor: Option<f64>,
    /// The TFE the reference's own (independent per frame) noise explains:
    /// mean over pairs of the two frames' relMSE floors.
    pub tfe_floor: Option<f64>,
    pub temporal: Temporal,
    pub frames: Vec<FrameErrors>,
}

/// Everything per frame and over the animation. `ref_stderr` (one image per
/// frame) adds the reference-noise floors.
pub fn animation(test: &[Image], reference: &[Image], ref_stderr: Option<&[Image]>) -> AnimationErrors {
    same_len(test, reference);
    if let Some(se) = ref_stderr {
        same_len(se, reference);
    }
    let frames: Vec<FrameErrors> = (0..test.len())
        .map(|k| FrameErrors {
            relmse: relmse(&test[k], &reference[k]),
            relmse_trimmed: relmse_trimmed(&test[k], &reference[k], TRIM_FRACTION),
            tvi: tvi_error(&test[k], &reference[k]),
            relmse_floor: ref_stderr.map(|se| relmse_floor(&reference[k], &se[k])),
            tvi_floor: ref_stderr.map(|se| tvi_floor(&reference[k], &se[k])),
        })
        .collect();
    let n = frames.len().max(1) as f64;
    let mean = |f: &dyn Fn(&FrameErrors) -> f64| frames.iter().map(f).sum::<f64>() / n;
    let tfe_floor = ref_stderr.filter(|_| frames.len() >= 2).map(|_| {
        let pairs = frames.len() - 1;
        (0..pairs).map(|k| frames[k].relmse_floor.unwrap_or(0.0) + frames[k + 1].relmse_floor.unwrap_or(0.0)).sum::<f64>()
            / pairs as f64
    });
    AnimationErrors {
        relmse: mean(&|f| f.relmse),
        relmse_trimmed: mean(&|f| f.relmse_trimmed),
        tvi: mean(&|f| f.tvi),
        relmse_floor: ref_stderr.map(|_| mean(&|f| f.relmse_floor.unwrap_or(0.0))),
        tvi_floor: ref_stderr.map(|_| mean(&|f| f.tvi_floor.unwrap_or(0.0))),
        tfe_floor,
        temporal: temporal(test, reference),
        frames,
    }
}

// ---------------------------------------------------------------------------
// Bias on block means

/// The bias check: per frame, the image is cut into `block`×`block` pixel
/// blocks and each block's mean luminance difference d = mean(Y_I − Y_R) is
/// compared with its standard error. Pixel noise averages out over a block
/// (and over all blocks and frames for the global figure); a systematic
/// error does not.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BlockBias {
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
    pub frac_abs_z_over_3: f64,
    pub max_abs_z: f64,
    /// With the reference's standard error: z against the reference's own
    /// block standard error sqrt(Σσ²)/n only. Large values say the
    /// reference resolves the difference; values near 1 say the reference
    /// is too noisy to tell.
    pub rms_z_ref: Option<f64>,
    pub frac_abs_z_ref_over_3: Option<f64>,
    /// Median over blocks of the reference's share of the block-difference
    /// variance, se_ref² / se_b²: near 1 means the reference's noise
    /// dominates and it is too noisy to judge this image.
    pub ref_noise_share: Option<f64>,
}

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

// ---------------------------------------------------------------------------
// Per-pixel statistics of independent passes (for references)

/// Running Σx and Σx² of independent, equally weighted pass estimates per
/// pixel and channel: the mean and its standard error.
#[derive(Clone, Debug, PartialEq)]
pub struct PassStats {
    pub width: u32,
    pub height: u32,
    pub passes: u64,
    pub sum: Vec<[f64; 3]>,
    pub sum_sq: Vec<[f64; 3]>,
}

impl PassStats {
    pub fn new(width: u32, height: u32) -> PassStats {
        let n = width as usize * height as usize;
        PassStats { width, height, passes: 0, sum: vec![[0.0; 3]; n], sum_sq: vec![[0.0; 3]; n] }
    }
    /// Add one pass's per-pixel estimate.
    pub fn add(&mut self, pass: &[[f64; 3]]) {
        assert_eq!(pass.len(), self.sum.len(), "pass of the wrong size");
        for ((s, q), p) in self.sum.iter_mut().zip(self.sum_sq.iter_mut()).zip(pass) {
            for c in 0..3 {
                s[c] += p[c];
                q[c] += p[c] * p[c];
            }
        }
        self.passes += 1;
    }
    pub fn mean(&self) -> Image {
        let n = self.passes.max(1) as f64;
        Image::new(self.width, self.height, self.sum.iter().map(|s| s.map(|v| (v / n) as f32)).collect())
    }
    /// Standard error of the mean per pixel and channel, sqrt(s²/P) with s²
    /// the unbiased sample variance over the P passes (0 with fewer than 2).
    pub fn stderr(&self) -> Image {
        let p = self.passes as f64;
        let px = self
            .sum
            .iter()
            .zip(&self.sum_sq)
            .map(|(s, q)| {
                [0, 1, 2].map(|c| {
                    if self.passes < 2 {
                        return 0.0;
                    }
                    let m = s[c] / p;
                    let var = ((q[c] - p * m * m) / (p - 1.0)).max(0.0);
                    (var / p).sqrt() as f32
                })
            })
            .collect();
        Image::new(self.width, self.height, px)
    }
    /// Mean over pixels (channels averaged) of stderr / (mean + ε'), ε' = 0.1·√ε:
    /// the reference's typical relative standard error.
    pub fn mean_rel_stderr(&self) -> f64 {
        let (m, se) = (self.mean(), self.stderr());
        let eps = 0.1 * RELMSE_EPS.sqrt();
        let mut s = 0.0;
        for (a, e) in m.px.iter().zip(&se.px) {
            for c in 0..3 {
                s += e[c] as f64 / (a[c] as f64 + eps);
            }
        }
        s / (3 * m.len().max(1)) as f64
    }
}

#[cfg(test)]
mod tests;

// ---------------------------------------------------------------------------
// FLIP (optional)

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
