//! Russian roulette against no roulette, sample by sample.
//!
//! Roulette is unbiased whatever its survival probability q, but each roll
//! adds (1/q − 1)·E[Y²] of variance for the future contribution Y it gambles
//! on. A good rule rolls only on paths that carry little. What a path
//! carries is its throughput β with the 1/η² radiance scaling of each
//! refraction undone (Veach 1997 eq. 5.7; pbrt-v4's `etaScale`, Mitsuba 3's
//! `throughput·η²`): through lossless glass that product is exactly 1 —
//! Fresnel's lobe choice cancels against the lobe's weight, refraction's
//! 1/η² against η² — so on such paths a correct rule never rolls, and the
//! per-sample variance must equal that without roulette. A rule on β alone
//! kills 1 − 1/η² of the paths inside glass at every bounce and sends the
//! survivors out η² times too heavy; a rule capped below 1 kills a share of
//! paths that carry everything. Both show up here as a variance ratio far
//! above 1: the rule before issue 11 (survival max(β) capped at 0.95, from
//! bounce 4) gave 2.153 ± 0.009 on this scene (mean unchanged, z 0.16).
//!
//! Tolerances are derived from the samples: the variance estimates' own
//! standard errors (from the fourth central moments, delta method), the
//! mean difference's from the two variances; fixed seeds, z from `z_crit`.

use rayon::prelude::*;
use sweep_math::Vec3;
use sweep_core::World;
use sweep_integrators::pt::{self, PathCounters};
use sweep_sampling::Stream;
use sweep_scene::{Material, SceneBuilder, shapes};
use sweep_tests::{add, glass, settings, world, z_crit};

/// A glass light guide seen end-on: a 6.5 m bar (ior 1.5, 20 cm square
/// section), the camera just outside its near end, looking down it. Rays
/// refract in, are totally reflected by the sides many times per pass, are
/// partly reflected at the ends, and leave; beyond the far end a one-sided
/// emitter covers half of the exit directions (x > 0), the rest is black.
/// Only glass and the emitter: every path's η-corrected throughput is 1.
fn light_guide(rr_depth: u32) -> World {
    let mut b = SceneBuilder::new();
    let g = b.material(glass("glass", 1.5));
    let li = b.material(Material::emitter("light", sweep_math::Rgb::splat(1.0)));
    let (half_w, z_far, z_near) = (0.1f32, -6.0f32, 0.5f32);
    add(&mut b, shapes::cuboid("bar", Vec3::new(-half_w, -half_w, z_far), Vec3::new(half_w, half_w, z_near), g));
    // X × Y = +Z: the lit side faces the bar.
    add(&mut b, shapes::quad("light", Vec3::new(0.0, -4.0, z_far - 1.0), Vec3::X * 4.0, Vec3::Y * 8.0, li));
    // 0.3 m from the end face at a 0.2 rad field of view: every pixel looks into the bar.
    b.camera_look_at(Vec3::new(0.0, 0.0, z_near + 0.3), Vec3::new(0.0, 0.0, z_far), Vec3::Y, 0.2);
    let mut s = settings(16, 16, 1, 41);
    s.rr_depth = rr_depth;
    world(b.build(), s)
}

/// One estimate per sample of the image mean (pixel position uniform over
/// the image, one path each), sample i on its own stream; and the rays cast.
fn samples(w: &World, n: u64) -> (Vec<f64>, u64) {
    let view = w.view(w.settings.frame_window(0));
    let (width, height) = (w.settings.width as f32, w.settings.height as f32);
    let out: Vec<(f64, u64)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut rng = Stream::from_keys(&[w.settings.seed, 0x7272, i]);
            let (x, y) = (rng.next_f32() * width, rng.next_f32() * height);
            let ray = w.camera.ray(x, y, 0.0);
            let mut c = PathCounters::default();
            let l = pt::radiance(&view, ray, &mut rng, &mut c);
            assert!(l.is_valid_radiance(), "sample {i}: {l:?}");
            (l.r as f64, c.rays)
        })
        .collect();
    (out.iter().map(|v| v.0).collect(), out.iter().map(|v| v.1).sum())
}

/// Mean, unbiased variance and the standard error of that variance
/// (Var s² ≈ (μ₄ − σ⁴)/n).
struct Moments {
    n: f64,
    mean: f64,
    var: f64,
    var_se: f64,
}

fn moments(x: &[f64]) -> Moments {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let m2 = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let m4 = x.iter().map(|v| (v - mean).powi(4)).sum::<f64>() / n;
    Moments { n, mean, var: m2 * n / (n - 1.0), var_se: ((m4 - m2 * m2).max(0.0) / n).sqrt() }
}

#[test]
fn roulette_leaves_the_variance_of_lossless_glass_paths_alone() {
    let n = 200_000;
    let (off, rays_off) = samples(&light_guide(u32::MAX), n);
    let (on, rays_on) = samples(&light_guide(sweep_core::RenderSettings::default().rr_depth), n);
    let (a, b) = (moments(&off), moments(&on));
    assert!(a.var > 0.0 && a.mean > 0.05, "the scene must be lit and noisy without roulette: mean {}, var {}", a.mean, a.var);
    let crit = z_crit(2);
    // The mean: roulette is unbiased whatever the rule.
    let se_mean = (a.var / a.n + b.var / b.n).sqrt();
    let z_mean = (b.mean - a.mean).abs() / se_mean;
    // The variance: the ratio may exceed 1 only by its noise (delta method
    // on the ratio of two variance estimates, taken as independent — the
    // shared streams correlate them positively, so this is conservative).
    let ratio = b.var / a.var;
    let ratio_se = ratio * ((a.var_se / a.var).powi(2) + (b.var_se / b.var).powi(2)).sqrt();
    eprintln!(
        "light guide, {n} samples: mean {:.5} (no roulette {:.5}, z {z_mean:.2}); variance per sample {:.5} vs {:.5}, \
         ratio {ratio:.4} ± {ratio_se:.4}; rays per sample {:.2} vs {:.2}",
        b.mean,
        a.mean,
        b.var,
        a.var,
        rays_on as f64 / n as f64,
        rays_off as f64 / n as f64
    );
    assert!(z_mean < crit, "roulette moved the mean: {} vs {} is {z_mean:.2} SE (limit {crit:.2})", b.mean, a.mean);
    assert!(
        ratio - 1.0 < crit * ratio_se,
        "roulette raised the variance per sample of lossless glass paths {ratio:.4}-fold (± {ratio_se:.4}, limit 1 + {crit:.2} SE)"
    );
}
