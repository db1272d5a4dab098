//! The ensemble bias test (algorithm.md §13.3 (7)): K renders of the same
//! animation with independent seeds, compared block by block with the
//! reference, with the error bar taken from the spread *over the seeds*.
//!
//! The single-render block test ([`crate::block_bias`]) estimates a block
//! mean's variance from the spread of its pixels, which assumes independent
//! pixel errors. Path tracing satisfies that; PMC-ER does not (one chain
//! spreads one path's energy over up to 50 px, and time moves spread it over
//! frames), so its single-render z-scores are overconfident. Over K
//! independent seeds the block means are i.i.d. whatever the correlation
//! inside one render, so their sample variance is the right one: an unbiased
//! integrator gives z ~ t_{K−1}, a biased one drifts with √K.

use serde::Serialize;

use crate::{Image, luminance};

/// The ensemble test's verdict over K runs.
#[derive(Clone, Debug, Default, Serialize)]
pub struct EnsembleBias {
    /// K, the independent runs compared.
    pub runs: usize,
    /// Block side, pixels.
    pub block: u32,
    /// Blocks tested (all frames).
    pub blocks: usize,
    /// RMS of the block z-scores (≈ 1, a little above for a t with few dof).
    pub rms_z: f64,
    /// Largest |z| over the blocks.
    pub max_abs_z: f64,
    /// Bonferroni critical |z| for a family-wise 1e-3 over `blocks` tests
    /// (normal quantile; with K ≥ 16 the t tail adds ≲ 15%).
    pub critical_z: f64,
    /// Blocks beyond `critical_z`.
    pub over_critical: usize,
    /// Σ(Y_I − Y_R)/ΣY_R over every pixel and frame, mean over runs.
    pub global_rel: f64,
    /// Its z: the spread of the runs' global means plus the reference's error.
    pub global_z: f64,
}

/// Upper-tail normal quantile: z with P(Z > z) = p. Abramowitz & Stegun
/// 26.2.23 as the first guess, then Newton steps on Q(z) = p (accurate to
/// the erfc below, ~1e-7 relative).
pub fn normal_upper_quantile(p: f64) -> f64 {
    let p = p.clamp(1e-300, 0.5);
    // Initial guess from the tail asymptotics, then Newton on Q(z) = p.
    let t = (-2.0 * p.ln()).sqrt();
    let mut z = t - (2.515_517 + 0.802_853 * t + 0.010_328 * t * t) / (1.0 + 1.432_788 * t + 0.189_269 * t * t + 0.001_308 * t * t * t);
    for _ in 0..3 {
        let q = 0.5 * erfc(z / std::f64::consts::SQRT_2);
        let dens = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
        if dens > 0.0 {
            z += (q - p) / dens;
        }
    }
    z
}

/// Complementary error function (Numerical Recipes' erfcc, |rel. error| < 1.2e-7).
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07 + t * (-1.135_203_98 + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// `runs[r][k]`: frame k of run r. `ref_stderr`: the reference's per-pixel
/// standard error (its own noise enters every z).
pub fn ensemble_bias(runs: &[Vec<Image>], reference: &[Image], ref_stderr: Option<&[Image]>, block: u32) -> EnsembleBias {
    let k_runs = runs.len();
    let block = block.max(1);
    let mut out = EnsembleBias { runs: k_runs, block, ..Default::default() };
    if k_runs < 2 || reference.is_empty() {
        return out;
    }
    for r in runs {
        assert_eq!(r.len(), reference.len(), "comparing animations of different lengths");
    }
    let kf = k_runs as f64;
    let mut zs = Vec::new();
    // Per run: Σ Y over everything (for the global test).
    let mut run_sum = vec![0.0f64; k_runs];
    let (mut ref_sum, mut ref_var_sum) = (0.0f64, 0.0f64);
    for (f, r) in reference.iter().enumerate() {
        for by in (0..r.height).step_by(block as usize) {
            for bx in (0..r.width).step_by(block as usize) {
                let mut means = vec![0.0f64; k_runs];
                let (mut n, mut yr, mut vr) = (0usize, 0.0f64, 0.0f64);
                for y in by..(by + block).min(r.height) {
                    for x in bx..(bx + block).min(r.width) {
                        let i = (y * r.width + x) as usize;
                        n += 1;
                        yr += luminance(r.px[i]);
                        if let Some(se) = ref_stderr {
                            let s = luminance(se[f].px[i]);
                            vr += s * s;
                        }
                        for (m, run) in means.iter_mut().zip(runs) {
                            let p = run[f].px[i];
                            let v = luminance([fin(p[0]), fin(p[1]), fin(p[2])]);
                            *m += v;
                        }
                    }
                }
                let nf = n as f64;
                for (s, m) in run_sum.iter_mut().zip(&means) {
                    *s += m;
                }
                ref_sum += yr;
                ref_var_sum += vr;
                let m: Vec<f64> = means.iter().map(|v| v / nf).collect();
                let mean = m.iter().sum::<f64>() / kf;
                let var = m.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (kf - 1.0);
                let se2 = var / kf + vr / (nf * nf);
                let d = mean - yr / nf;
                let z = if se2 > 0.0 { d / se2.sqrt() } else if d == 0.0 { 0.0 } else { f64::INFINITY };
                zs.push(z);
            }
        }
    }
    out.blocks = zs.len();
    out.rms_z = (zs.iter().map(|z| z * z).sum::<f64>() / zs.len().max(1) as f64).sqrt();
    out.max_abs_z = zs.iter().fold(0.0, |a: f64, z| a.max(z.abs()));
    out.critical_z = normal_upper_quantile(1e-3 / (2.0 * zs.len().max(1) as f64));
    out.over_critical = zs.iter().filter(|z| z.abs() > out.critical_z).count();
    let g_mean = run_sum.iter().sum::<f64>() / kf;
    let g_var = run_sum.iter().map(|v| (v - g_mean).powi(2)).sum::<f64>() / (kf - 1.0);
    if ref_sum > 0.0 {
        out.global_rel = (g_mean - ref_sum) / ref_sum;
        let se = (g_var / kf + ref_var_sum).sqrt();
        out.global_z = if se > 0.0 { (g_mean - ref_sum) / se } else { 0.0 };
    }
    out
}

fn fin(v: f32) -> f32 {
    if v.is_finite() { v } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (tests must not flake).
    struct Lcg(u64);
    impl Lcg {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        /// Normal by Box–Muller.
        fn normal(&mut self) -> f64 {
            let (a, b) = (self.uniform(), self.uniform());
            (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
        }
    }

    fn reference() -> Vec<Image> {
        (0..3).map(|f| Image::new(16, 16, (0..256).map(|i| [0.2 + 0.001 * (i + f) as f32; 3]).collect())).collect()
    }

    /// Runs whose error is correlated inside a run (one shared offset per
    /// 8×8 block, as a chain's blotch would be) and independent across runs.
    fn runs(k: usize, bias: f64, rng: &mut Lcg) -> Vec<Vec<Image>> {
        let r = reference();
        (0..k)
            .map(|_| {
                r.iter()
                    .map(|im| {
                        let offs: Vec<f64> = (0..4).map(|_| 0.05 * rng.normal()).collect();
                        let px = (0..256usize)
                            .map(|i| {
                                let b = (i / 16 / 8) * 2 + (i % 16) / 8;
                                let v = im.px[i][0] as f64 * (1.0 + bias) + offs[b] + 0.01 * rng.normal();
                                [v as f32; 3]
                            })
                            .collect();
                        Image::new(16, 16, px)
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn quantile_matches_known_values() {
        for (p, z) in [(0.025, 1.959_964), (1e-3, 3.090_232), (1e-6, 4.753_424), (0.5, 0.0)] {
            assert!((normal_upper_quantile(p) - z).abs() < 1e-5, "{p}: {}", normal_upper_quantile(p));
        }
    }

    /// Unbiased runs pass with block-correlated error — which the
    /// single-render pixel-spread test would call biased — and a 30% bias
    /// fails, both decided by the spread over seeds.
    #[test]
    fn ensemble_separates_correlated_noise_from_bias() {
        let mut rng = Lcg(7);
        let r = reference();
        let ok = ensemble_bias(&runs(24, 0.0, &mut rng), &r, None, 8);
        assert_eq!(ok.blocks, 12);
        assert_eq!(ok.over_critical, 0, "{ok:?}");
        assert!(ok.rms_z > 0.5 && ok.rms_z < 1.6, "{ok:?}");
        assert!(ok.global_z.abs() < 3.5, "{ok:?}");
        // The same noise judged by one render's pixel spread: overconfident.
        let single = crate::block_bias(&runs(1, 0.0, &mut rng)[0], &r, None, 8);
        assert!(single.rms_z > 3.0, "the single-render test should be fooled: {single:?}");
        let bad = ensemble_bias(&runs(24, 0.3, &mut rng), &r, None, 8);
        assert!(bad.global_z > 5.0 && bad.global_rel > 0.25, "{bad:?}");
        assert!(bad.over_critical > 0, "{bad:?}");
    }
}
