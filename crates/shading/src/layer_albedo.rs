//! The albedo of the plastic's specular layer seen from ωo, as Cycles'
//! Principled BSDF estimates it to weight the diffuse base (docs/method.md,
//! "Plastic"; [`sweep_scene::Layering::Cycles`]).
//!
//! Cycles does not use the single-scattering GGX albedo there: its
//! estimate is the Fresnel factor averaged over the normals visible from
//! ωo, as if the microfacet lobe itself lost no energy (the multiple-
//! scattering view; what masking and shadowing remove from a single-
//! scattering lobe is not given back to the base). With glTF's Schlick
//! Fresnel F(c) = F₀ + (1 − F₀)(1 − c)⁵ that is
//!
//!   Ê(μo) = F₀ + (1 − F₀)·S(μo, r),
//!   S(μo, r) = ∫ D_ωo(h) (1 − ωo·h)⁵ [ωi = reflect(ωo, h) above the surface] dh,
//!
//! D_ωo the visible-normal density (microfacet.rs), r the perceptual
//! roughness (α = r²), and a reflection below the horizon counting zero
//! (Cycles' table is made the same way: a sample whose reflection leaves
//! through the surface contributes nothing to the Fresnel interpolation
//! factor). S does not depend on F₀, so one table over (μo, r) serves every
//! material. At r = 0 the visible normal is n and S = (1 − μo)⁵, so Ê is
//! F(μo), the smooth layer's mirror weight.
//!
//! The table is computed here, once per process, by the midpoint rule over
//! the visible-normal sampler's unit square: S = ∫[0,1]² (1 − ωo·h(u))⁵ ·
//! [valid] du, since h(u) is distributed as D_ωo for uniform u (with the
//! radial coordinate substituted, [`visible_normal_average`]). Its nodes
//! are μ = j/(N − 1) (μ = 0 taken at 1e-4, the limit), r = i/(N − 1);
//! lookups are bilinear. `tests` bounds the table's error against a finer
//! quadrature and against Monte Carlo of the layer itself.

use crate::microfacet::{Ggx, reflect};
use std::sync::OnceLock;
use sweep_math::Vec3A;

/// Nodes per axis (μ and r).
const N: usize = 32;
/// Midpoint-rule points per axis of the sampler's unit square.
const K: usize = 64;

/// S(μ, r) by the midpoint rule with `k`×`k` points (see the module docs).
pub fn schlick_weight_average(mu: f32, roughness: f32, k: usize) -> f64 {
    if roughness.clamp(0.0, 1.0) == 0.0 {
        return f64::from(1.0 - mu.clamp(1e-4, 1.0)).powi(5);
    }
    visible_normal_average(mu, roughness, k, |_, wo, h, _| f64::from(1.0 - wo.dot(h).min(1.0)).powi(5))
}

/// ∫ g(ggx, ωo, h, ωi) D_ωo(h) dh over the normals h visible from ωo
/// (cos θo = μ, clamped to ≥ 1e-4) whose reflection ωi is above the
/// surface, by the midpoint rule with `k`×`k` points over the visible-
/// normal sampler's unit square (h(u) is distributed as D_ωo for uniform
/// u). The radial coordinate is substituted, u₀ = 1 − (1 − t)³ (Jacobian
/// 3(1 − t)²): near u₀ = 1 lie the far-tilted normals of GGX's tail, whose
/// reflections cross the horizon within a band far thinner than a uniform
/// cell, and the plain midpoint rule does not converge there (its K = 64
/// and K = 128 values differed by 7e-3 at μ = 0.93, r = 0.27; substituted,
/// K = 64 is within 1e-4 of K = 1024). Roughness must be > 0.
pub(crate) fn visible_normal_average(mu: f32, roughness: f32, k: usize, g: impl Fn(&Ggx, Vec3A, Vec3A, Vec3A) -> f64) -> f64 {
    let mu = mu.clamp(1e-4, 1.0);
    let r = roughness.clamp(0.0, 1.0);
    let ggx = Ggx { alpha: r * r };
    let wo = Vec3A::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
    let mut sum = 0.0f64;
    for a in 0..k {
        let t = (a as f64 + 0.5) / k as f64;
        let u0 = 1.0 - (1.0 - t).powi(3);
        let jac = 3.0 * (1.0 - t) * (1.0 - t);
        for b in 0..k {
            let h = ggx.sample_visible(wo, [u0 as f32, (b as f32 + 0.5) / k as f32]);
            let wi = reflect(wo, h);
            if wo.dot(h) > 0.0 && wi.z > 0.0 {
                sum += jac * g(&ggx, wo, h, wi);
            }
        }
    }
    sum / (k * k) as f64
}

/// The table of S at the nodes, row-major in r (index r·N + √μ): nodes
/// uniform in √μ put a quarter of them below μ = 0.06, where S changes
/// fastest (toward the horizon the visible normals, and so ωo·h, spread
/// quickly with r).
fn table() -> &'static [f32; N * N] {
    static T: OnceLock<[f32; N * N]> = OnceLock::new();
    T.get_or_init(|| {
        let mut t = [0.0f32; N * N];
        let step = 1.0 / (N - 1) as f32;
        for i in 0..N {
            for j in 0..N {
                let x = j as f32 * step;
                t[i * N + j] = schlick_weight_average(x * x, i as f32 * step, K) as f32;
            }
        }
        t
    })
}

/// S(μo, r) from the table, bilinear in (√μo, r) between its nodes.
pub fn schlick_weight(mu: f32, roughness: f32) -> f32 {
    let t = table();
    let scale = (N - 1) as f32;
    let x = if mu.is_finite() { mu.clamp(0.0, 1.0).sqrt() * scale } else { 0.0 };
    let y = if roughness.is_finite() { roughness.clamp(0.0, 1.0) * scale } else { scale };
    let (j, i) = ((x as usize).min(N - 2), (y as usize).min(N - 2));
    let (fx, fy) = (x - j as f32, y - i as f32);
    let at = |i: usize, j: usize| t[i * N + j];
    let lo = at(i, j) + (at(i, j + 1) - at(i, j)) * fx;
    let hi = at(i + 1, j) + (at(i + 1, j + 1) - at(i + 1, j)) * fx;
    lo + (hi - lo) * fy
}

/// Ê(μo) = F₀ + (1 − F₀)·S(μo, r) for a scalar F₀ (see the module docs).
pub fn layer_albedo(f0: f32, mu: f32, roughness: f32) -> f32 {
    f0 + (1.0 - f0) * schlick_weight(mu, roughness)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_sampling::Stream;

    /// The table's error, bilinear interpolation and the K = 64 midpoint
    /// rule together, against a 4× finer quadrature at points between the
    /// nodes: below 2e-3 absolute everywhere (the accuracy the base weight
    /// needs: 0.2% of a diffuse base, well under what the Cycles comparison
    /// resolves; measured at most 1.2e-3, against K = 512).
    #[test]
    fn table_is_accurate_between_its_nodes() {
        let mut worst = (0.0f64, 0.0f32, 0.0f32);
        for &r in &[0.03f32, 0.1, 0.27, 0.5, 0.74, 0.99] {
            for &mu in &[0.002f32, 0.02, 0.07, 0.2, 0.41, 0.66, 0.93] {
                let fine = schlick_weight_average(mu, r, 4 * K);
                let e = (f64::from(schlick_weight(mu, r)) - fine).abs();
                if e > worst.0 {
                    worst = (e, mu, r);
                }
            }
        }
        assert!(worst.0 < 2e-3, "table error {:.2e} at μ {}, r {}", worst.0, worst.1, worst.2);
    }

    /// S against Monte Carlo of the layer with cosine-distributed
    /// directions (an estimator independent of the visible-normal sampler
    /// the table is built on): with ωi of density p = cos θi/π and
    /// h = (ωo + ωi)/|ωo + ωi|, dh = dωi / (4 ωo·h), so
    /// S = E[(1 − ωo·h)⁵ · D_ωo(h) / (4 ωo·h) / p] (every such ωi is above
    /// the horizon). Tolerance: 4 standard errors plus the table's 2e-3.
    #[test]
    fn table_matches_monte_carlo_of_the_layer() {
        for (k, &(mu, r)) in [(0.9f32, 0.5f32), (0.3, 0.5), (0.12, 0.5), (0.5, 0.2), (0.25, 0.9)].iter().enumerate() {
            let ggx = Ggx { alpha: r * r };
            let wo = Vec3A::new((1.0 - mu * mu).sqrt(), 0.0, mu);
            let mut s = Stream::from_keys(&[61, k as u64]);
            let n = 400_000;
            let (mut sum, mut sum2) = (0.0f64, 0.0f64);
            for _ in 0..n {
                let wi = sweep_sampling::warp::cosine_hemisphere(s.next_2d());
                let h = (wo + wi).normalize();
                let c = wo.dot(h);
                let p = sweep_sampling::warp::cosine_hemisphere_pdf(wi.z);
                let v = if wi.z > 0.0 && c > 0.0 && p > 0.0 {
                    f64::from((1.0 - c).powi(5) * ggx.d_visible(wo, h) / (4.0 * c) / p)
                } else {
                    0.0
                };
                sum += v;
                sum2 += v * v;
            }
            let mean = sum / n as f64;
            let se = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
            let got = f64::from(schlick_weight(mu, r));
            assert!((got - mean).abs() < 4.0 * se + 2e-3, "μ {mu}, r {r}: table {got:.5}, Monte Carlo {mean:.5} ± {se:.5}");
        }
    }

    /// At r = 0 the layer is a mirror: S = (1 − μ)⁵ exactly (at the nodes).
    #[test]
    fn smooth_limit_is_schlick() {
        for mu in [0.0f32, 3.0, 15.0, 31.0].map(|j: f32| (j / 31.0) * (j / 31.0)) {
            let want = (1.0 - mu.max(1e-4)).powi(5);
            assert!((schlick_weight(mu, 0.0) - want).abs() < 1e-6);
        }
    }
}
