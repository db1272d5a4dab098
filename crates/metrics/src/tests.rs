use super::*;

/// SplitMix64 + Box–Muller: deterministic noise without a dependency.
struct Rng(u64);
impl Rng {
    fn u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        ((self.u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

const W: u32 = 48;
const H: u32 = 32;

/// A moving scene: a grey background with a bright square sliding right by
/// 3 pixels per frame and a smooth gradient.
fn moving_reference(frames: usize) -> Vec<Image> {
    (0..frames)
        .map(|k| {
            let px = (0..W * H)
                .map(|i| {
                    let (x, y) = (i % W, i / W);
                    let base = 0.2 + 0.3 * x as f32 / W as f32;
                    let inside = x >= 3 * k as u32 + 4 && x < 3 * k as u32 + 14 && (8..20).contains(&y);
                    let v = if inside { 2.5 } else { base };
                    [v, 0.8 * v, 0.6 * v]
                })
                .collect();
            Image::new(W, H, px)
        })
        .collect()
}

/// reference × (1 + σ·n) with independent n per pixel, channel and frame.
fn noisy(reference: &[Image], sigma: f64, rng: &mut Rng) -> Vec<Image> {
    reference
        .iter()
        .map(|r| {
            let px = r.px.iter().map(|p| p.map(|v| (v as f64 * (1.0 + sigma * rng.normal())) as f32)).collect();
            Image::new(r.width, r.height, px)
        })
        .collect()
}

#[test]
fn relmse_is_zero_for_the_reference_and_exact_for_a_constant_offset() {
    let r = Image::filled(4, 4, [0.5, 1.0, 2.0]);
    assert_eq!(relmse(&r, &r), 0.0);
    let i = Image::filled(4, 4, [0.6, 1.1, 2.1]);
    let expect = (0.01 / (0.25 + RELMSE_EPS) + 0.01 / (1.0 + RELMSE_EPS) + 0.01 / (4.0 + RELMSE_EPS)) / 3.0;
    assert!((relmse(&i, &r) - expect).abs() < 1e-6, "{} vs {expect}", relmse(&i, &r));
    // ε keeps a black reference pixel finite.
    let black = Image::filled(2, 2, [0.0; 3]);
    assert!((relmse(&Image::filled(2, 2, [0.1; 3]), &black) - 1.0).abs() < 1e-6);
    // Non-finite test pixels are read as black, never NaN.
    let mut bad = r.clone();
    bad.px[0] = [f32::NAN, f32::INFINITY, 0.5];
    assert!(relmse(&bad, &r).is_finite());
}

#[test]
fn relmse_of_relative_noise_matches_sigma_squared() {
    let mut rng = Rng(1);
    let r = moving_reference(1);
    let i = noisy(&r, 0.1, &mut rng);
    // Bright pixels dominate R² ≫ ε, so relMSE ≈ σ² (a bit less through ε).
    let e = relmse(&i[0], &r[0]);
    assert!(e > 0.7 * 0.01 && e < 1.05 * 0.01, "{e}");
    // The noise floor of a reference with known stderr.
    let se = Image::new(W, H, r[0].px.iter().map(|p| p.map(|v| 0.1 * v)).collect());
    let f = relmse_floor(&r[0], &se);
    assert!((f - e).abs() < 0.1 * e, "floor {f} vs measured {e}");
}

#[test]
fn tvi_is_continuous_and_weber_like_in_the_photopic_range() {
    // Breakpoints of the piecewise curve.
    for l in [-2.6f64, 1.9] {
        let (a, b) = (tvi(10f64.powf(l - 1e-9)), tvi(10f64.powf(l + 1e-9)));
        // Ferwerda's published fit has a 0.7% step at 10^1.9.
        assert!((a - b).abs() / a < 1e-2, "jump at 10^{l}: {a} vs {b}");
    }
    // Photopic: ΔL/L = 10^-1.255 ≈ 5.6%.
    assert!((tvi(100.0) / 100.0 - 0.0556).abs() < 1e-3, "{}", tvi(100.0));
    assert!((tvi(1000.0) / tvi(100.0) - 10.0).abs() < 1e-9);
    // Flat in the dark, increasing everywhere.
    assert_eq!(tvi(1e-4), tvi(1e-3));
    let mut prev = 0.0;
    for k in -30..40 {
        let t = tvi(10f64.powf(k as f64 / 10.0));
        assert!(t >= prev);
        prev = t;
    }
}

#[test]
fn tvi_error_is_zero_for_the_reference_and_weights_dark_errors_more() {
    let r = moving_reference(1);
    assert_eq!(tvi_error(&r[0], &r[0]), 0.0);
    // The same absolute error is more visible on a dark pixel than on a bright one.
    let dark = Image::filled(2, 2, [0.01; 3]);
    let bright = Image::filled(2, 2, [1.0; 3]);
    let e_dark = tvi_error(&Image::filled(2, 2, [0.02; 3]), &dark);
    let e_bright = tvi_error(&Image::filled(2, 2, [1.01; 3]), &bright);
    assert!(e_dark > 4.0 * e_bright, "{e_dark} vs {e_bright}");
    // At the display white a 5.56% luminance step is one threshold: Err ≈ 1.
    let e = tvi_error(&Image::filled(1, 1, [1.0556; 3]), &Image::filled(1, 1, [1.0; 3]));
    assert!((e - 1.0).abs() < 0.02, "{e}");
}

#[test]
fn temporal_flicker_is_zero_for_the_reference_and_for_a_moving_copy() {
    let r = moving_reference(6);
    let t = temporal(&r, &r);
    assert_eq!(t.pairs, 5);
    assert_eq!((t.tfe, t.tfe_tvi, t.flicker_index), (0.0, 0.0, 0.0));
    // Real motion: a reference-free frame difference is large, TFE is not.
    assert!(naive_frame_difference(&r, &r) > 0.1, "the test scene must really move");
    let copy: Vec<Image> = r.clone();
    assert_eq!(temporal(&copy, &r).tfe, 0.0);
}

#[test]
fn tfe_grows_with_independent_noise_and_f_is_about_one() {
    let r = moving_reference(8);
    let mut rng = Rng(7);
    let mut last = 0.0;
    for sigma in [0.02, 0.05, 0.1, 0.2] {
        let i = noisy(&r, sigma, &mut rng);
        let t = temporal(&i, &r);
        let a = animation(&i, &r, None);
        assert!(t.tfe > last * 2.0, "σ={sigma}: TFE {} not growing from {last}", t.tfe);
        last = t.tfe;
        // White temporal noise: TFE ≈ 2σ²-ish relMSE, F ≈ 1.
        assert!((t.tfe / (2.0 * a.relmse) - 1.0).abs() < 0.1, "σ={sigma}: TFE {} vs 2·relMSE {}", t.tfe, 2.0 * a.relmse);
        assert!((t.flicker_index - 1.0).abs() < 0.05, "F = {}", t.flicker_index);
        assert!((t.flicker_index_tvi - 1.0).abs() < 0.05, "F_tvi = {}", t.flicker_index_tvi);
    }
}

#[test]
fn a_constant_bias_has_no_flicker_and_coherent_error_little() {
    let r = moving_reference(8);
    let mut rng = Rng(3);
    // A fixed error pattern, the same in every frame (e.g. a blotch that stays put).
    let pattern: Vec<f64> = (0..W * H).map(|_| 0.05 * rng.normal()).collect();
    let biased: Vec<Image> = r
        .iter()
        .map(|f| Image::new(W, H, f.px.iter().zip(&pattern).map(|(p, e)| p.map(|v| v + *e as f32)).collect()))
        .collect();
    let t = temporal(&biased, &r);
    let a = animation(&biased, &r, None);
    assert!(a.relmse > 1e-3, "the bias is a real error: {}", a.relmse);
    assert!(t.tfe < 1e-10 && t.flicker_index < 1e-6, "{t:?}");
    // Additive AR(1) error with ρ = 0.8 over frames: F ≈ 1 − ρ = 0.2 (on
    // the moving scene too: F only sees how the error evolves).
    let rho: f64 = 0.8;
    let mut e: Vec<f64> = (0..3 * W * H).map(|_| rng.normal()).collect();
    let mut seq = Vec::new();
    for f in &r {
        let px = f.px.iter().enumerate().map(|(j, p)| [0, 1, 2].map(|c| (p[c] as f64 + 0.02 * e[3 * j + c]) as f32)).collect();
        seq.push(Image::new(W, H, px));
        for v in e.iter_mut() {
            *v = rho * *v + (1.0 - rho * rho).sqrt() * rng.normal();
        }
    }
    let f = temporal(&seq, &r).flicker_index;
    assert!((f - (1.0 - rho)).abs() < 0.04, "F = {f}");
}

#[test]
fn block_bias_finds_a_small_systematic_error_under_noise() {
    let r = moving_reference(4);
    let mut rng = Rng(11);
    let unbiased = noisy(&r, 0.3, &mut rng);
    let b = block_bias(&unbiased, &r, None, 8);
    assert_eq!(b.blocks, 4 * (W / 8 * H / 8) as usize);
    assert!((b.rms_z - 1.0).abs() < 0.25, "unbiased: rms z {}", b.rms_z);
    assert!(b.frac_abs_z_over_3 < 0.05 && b.global_z.abs() < 3.5, "{b:?}");
    // 3% too dark everywhere, under 30% per-pixel noise: invisible per pixel,
    // obvious globally.
    let dark: Vec<Image> = unbiased.iter().map(|f| Image::new(W, H, f.px.iter().map(|p| p.map(|v| 0.97 * v)).collect())).collect();
    let b = block_bias(&dark, &r, None, 8);
    assert!((b.global_rel_diff + 0.03).abs() < 0.01, "{}", b.global_rel_diff);
    assert!(b.global_z < -5.0, "z {}", b.global_z);
    // The reference's own stderr: a noisy reference cannot resolve the bias.
    let se_big: Vec<Image> = r.iter().map(|f| Image::new(W, H, f.px.iter().map(|p| p.map(|v| 0.5 * v)).collect())).collect();
    let b = block_bias(&dark, &r, Some(&se_big), 8);
    assert!(b.ref_noise_share.unwrap() > 0.5 && b.rms_z_ref.unwrap() < 2.0, "{b:?}");
    let se_small: Vec<Image> = r.iter().map(|f| Image::new(W, H, f.px.iter().map(|p| p.map(|v| 1e-3 * v)).collect())).collect();
    let b = block_bias(&dark, &r, Some(&se_small), 8);
    assert!(b.ref_noise_share.unwrap() < 0.01 && b.rms_z_ref.unwrap() > 3.0, "{b:?}");
}

#[test]
fn pass_stats_give_mean_and_standard_error() {
    let mut rng = Rng(5);
    let mut ps = PassStats::new(16, 16);
    for _ in 0..400 {
        let pass: Vec<[f64; 3]> = (0..256).map(|_| [1.0 + 0.2 * rng.normal(), 2.0, 0.0]).collect();
        ps.add(&pass);
    }
    let (m, se) = (ps.mean(), ps.stderr());
    let mean_se: f64 = se.px.iter().map(|p| p[0] as f64).sum::<f64>() / 256.0;
    assert!((mean_se - 0.2 / 20.0).abs() < 0.001, "{mean_se}");
    assert!(m.px.iter().all(|p| (p[0] - 1.0).abs() < 0.05 && p[1] == 2.0 && p[2] == 0.0));
    assert!(se.px.iter().all(|p| p[1] < 1e-6 && p[2] == 0.0));
    assert!(ps.mean_rel_stderr() > 0.0);
    let one = {
        let mut p = PassStats::new(1, 1);
        p.add(&[[1.0; 3]]);
        p
    };
    assert_eq!(one.stderr().px[0], [0.0; 3]);
}

#[test]
fn animation_floors_follow_the_reference_stderr() {
    let r = moving_reference(3);
    let se: Vec<Image> = r.iter().map(|f| Image::new(W, H, f.px.iter().map(|p| p.map(|v| 0.01 * v)).collect())).collect();
    let a = animation(&r, &r, Some(&se));
    assert_eq!(a.relmse, 0.0);
    let floor = a.relmse_floor.unwrap();
    assert!(floor > 0.0 && floor < 1e-4, "{floor}");
    // Frames differ (the square moves), so only about twice the mean floor.
    assert!((a.tfe_floor.unwrap() / (2.0 * floor) - 1.0).abs() < 0.2, "{:?} vs {floor}", a.tfe_floor);
    assert_eq!(a.frames.len(), 3);
}

#[test]
fn srgb8_matches_the_preview_encoding() {
    let img = Image::new(3, 1, vec![[0.0, 1.0, 0.2158], [2.0, f32::NAN, -1.0], [0.5; 3]]);
    let b = to_srgb8(&img);
    assert_eq!(&b[..6], &[0, 255, 128, 255, 0, 0]);
}

#[cfg(feature = "flip")]
#[test]
fn flip_is_zero_for_the_reference_and_grows_with_noise() {
    let r = moving_reference(1);
    assert!(flip_ldr(&r[0], &r[0]) < 1e-6);
    let mut rng = Rng(9);
    let a = flip_ldr(&noisy(&r, 0.05, &mut rng)[0], &r[0]);
    let b = flip_ldr(&noisy(&r, 0.3, &mut rng)[0], &r[0]);
    assert!(a > 0.0 && b > a && b < 1.0, "{a} {b}");
}

#[test]
fn trimmed_relmse_ignores_a_few_fireflies_only() {
    let r = moving_reference(1);
    let mut rng = Rng(21);
    let mut i = noisy(&r, 0.1, &mut rng).remove(0);
    let clean = relmse(&i, &r[0]);
    assert!((relmse_trimmed(&i, &r[0], 0.0) - clean).abs() < 1e-12);
    // One firefly of 1000× dominates the mean but not the trimmed mean.
    i.px[100] = [1000.0; 3];
    assert!(relmse(&i, &r[0]) > 100.0 * clean);
    let t = relmse_trimmed(&i, &r[0], TRIM_FRACTION);
    assert!(t < 1.01 * clean && t > 0.9 * clean, "{t} vs {clean}");
}
