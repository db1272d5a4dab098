//! Warps from [0,1)² to the domains we sample, with their densities.

use glam::{Vec2, Vec3A};
use std::f32::consts::{FRAC_1_PI, FRAC_PI_2, FRAC_PI_4};

/// Shirley–Chiu concentric map: area-preserving square → unit disk.
pub fn concentric_disk(u: [f32; 2]) -> Vec2 {
    let a = 2.0 * u[0] - 1.0;
    let b = 2.0 * u[1] - 1.0;
    if a == 0.0 && b == 0.0 {
        return Vec2::ZERO;
    }
    let (r, phi) = if a.abs() > b.abs() {
        (a, FRAC_PI_4 * (b / a))
    } else {
        (b, FRAC_PI_2 - FRAC_PI_4 * (a / b))
    };
    Vec2::new(r * phi.cos(), r * phi.sin())
}

/// Cosine-weighted direction about +z (Malley's method); pdf = cos θ / π.
pub fn cosine_hemisphere(u: [f32; 2]) -> Vec3A {
    let d = concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    Vec3A::new(d.x, d.y, z)
}

/// Solid-angle density cos θ / π of [`cosine_hemisphere`] (0 below the horizon).
#[inline]
pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * FRAC_1_PI
}

/// Uniform point on a triangle as barycentrics (b0, b1), b2 = 1 − b0 − b1
/// (Heitz 2019's low-distortion map would also do; this is the classic
/// square-root parameterisation, pbrt-v3 §13.6.5).
pub fn uniform_triangle(u: [f32; 2]) -> (f32, f32) {
    let su = u[0].sqrt();
    (1.0 - su, u[1] * su)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Stream;

    #[test]
    fn cosine_pdf_integrates_to_one() {
        // ∫ pdf dω over the hemisphere by uniform-sphere Monte Carlo: E[pdf / (1/4π)].
        let mut s = Stream::from_keys(&[11]);
        let n = 200_000;
        let mut sum = 0.0f64;
        let mut sum2 = 0.0f64;
        for _ in 0..n {
            let z = 1.0 - 2.0 * s.next_f32();
            let v = cosine_hemisphere_pdf(z) as f64 * 4.0 * std::f64::consts::PI;
            sum += v;
            sum2 += v * v;
        }
        let mean = sum / n as f64;
        let se = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
        assert!((mean - 1.0).abs() < 4.0 * se, "mean {mean} ± {se}");
    }

    #[test]
    fn cosine_samples_are_unit_and_upper() {
        let mut s = Stream::from_keys(&[12]);
        for _ in 0..10_000 {
            let w = cosine_hemisphere(s.next_2d());
            assert!((w.length() - 1.0).abs() < 1e-4 && w.z >= 0.0);
        }
    }

    #[test]
    fn cosine_sampler_chi_square() {
        // Bin cos θ into 10 equal-probability bins for pdf cos θ/π: P(cos θ < c) = c².
        let mut s = Stream::from_keys(&[13]);
        let n = 100_000;
        let bins = 10;
        let mut counts = vec![0usize; bins];
        for _ in 0..n {
            let c = cosine_hemisphere(s.next_2d()).z;
            let b = ((c * c) * bins as f32) as usize;
            counts[b.min(bins - 1)] += 1;
        }
        let e = n as f64 / bins as f64;
        let chi2: f64 = counts.iter().map(|&c| (c as f64 - e).powi(2) / e).sum();
        // 9 dof: the 0.999 quantile is 27.88.
        assert!(chi2 < 27.88, "chi2 {chi2} counts {counts:?}");
    }

    #[test]
    fn triangle_barycentrics_are_uniform() {
        let mut s = Stream::from_keys(&[14]);
        let n = 40_000;
        let mut inside_small = 0;
        for _ in 0..n {
            let (b0, b1) = uniform_triangle(s.next_2d());
            assert!(b0 >= 0.0 && b1 >= 0.0 && b0 + b1 <= 1.0 + 1e-6);
            // The sub-triangle b0 > 1/2 has a quarter of the area.
            if b0 > 0.5 {
                inside_small += 1;
            }
        }
        let p = inside_small as f64 / n as f64;
        assert!(
            (p - 0.25).abs() < 4.0 * (0.25f64 * 0.75 / n as f64).sqrt(),
            "{p}"
        );
    }
}
