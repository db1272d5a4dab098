//! Multiple-scattering energy compensation of the GGX conductor (and of
//! the plastic's specular layer, plastic.rs), as Cycles
//! applies it for *Multiscatter GGX* (Blender's default Principled
//! distribution; `RenderSettings::multiscatter`, `--multiscatter`): the
//! single-scattering lobe scaled by a factor of the viewing direction
//! alone (Kulla & Conty 2017, "Revisiting Physically Based Shading at
//! Imageworks", with one Fresnel factor folded into the single-scattering
//! lobe):
//!
//!   f = f_ss · (1 + F_ms·(1 − E(μo))/E(μo)),
//!   F_ms = F_avg·E_avg / (1 − F_avg·(1 − E_avg)),
//!
//! E(μo, r) the single-scattering albedo of the lobe with F ≡ 1, E_avg(r) =
//! 2∫E(μ)μ dμ its cosine-weighted average, F_avg = F₀ + (1 − F₀)/21 the
//! hemispherical average of Schlick's F. A white conductor (F ≡ 1,
//! F_ms = 1) then reflects exactly E·(1/E) = 1 at every angle and
//! roughness; a coloured one gains less, since each extra bounce is
//! tinted by F again (F_ms < F_avg < 1). Like Cycles' weighting of the
//! plastic's base the factor depends on ωo alone, so the BRDF is not
//! reciprocal; every integrator evaluates f with ωo toward the eye
//! (docs/method.md, "Plastic"). The sampling pdf is unchanged (the factor
//! is constant in ωi), so sample weights scale by the same factor.
//!
//! E is tabulated like layer_albedo.rs's S — 32×32 nodes in (√μ, √r), the
//! substituted midpoint rule over the visible-normal square
//! ([`visible_normal_average`]), E = ∫ G₂(ωo, ωi)/G₁(ωo) D_ωo(h) dh with
//! reflections below the horizon counting zero (the weight of a visible-
//! normal sample of the lobe, conductor.rs) — and E_avg by the trapezoid
//! rule over each row (μ = x²: E_avg = ∫₀¹ 4 E(x²) x³ dx).

use crate::layer_albedo::visible_normal_average;
use std::sync::OnceLock;

const N: usize = 32;
const K: usize = 64;

/// E(μ, r) by the midpoint rule with `k`×`k` points (module docs).
pub fn single_scatter_albedo(mu: f32, roughness: f32, k: usize) -> f64 {
    if roughness.clamp(0.0, 1.0) == 0.0 {
        return 1.0;
    }
    visible_normal_average(mu, roughness, k, |ggx, wo, _, wi| f64::from(ggx.g2(wo, wi) / ggx.g1(wo)))
}

struct Tables {
    /// E at the nodes, index √r·N + √μ (nodes uniform in √r: at grazing
    /// angles E falls fastest with r near 0).
    e: [f32; N * N],
    /// E_avg per roughness node.
    e_avg: [f32; N],
}

fn tables() -> &'static Tables {
    static T: OnceLock<Tables> = OnceLock::new();
    T.get_or_init(|| {
        let step = 1.0 / (N - 1) as f32;
        let mut e = [0.0f32; N * N];
        let mut e_avg = [0.0f32; N];
        for i in 0..N {
            let y = i as f32 * step;
            let mut acc = 0.0f64;
            for j in 0..N {
                let x = j as f32 * step;
                let v = single_scatter_albedo(x * x, y * y, K);
                e[i * N + j] = v as f32;
                let w = if j == 0 || j == N - 1 { 0.5 } else { 1.0 };
                acc += w * 4.0 * v * f64::from(x).powi(3);
            }
            e_avg[i] = (acc * f64::from(step)) as f32;
        }
        Tables { e, e_avg }
    })
}

fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

/// (index, fraction) of `v` ∈ [0, 1] on the node grid.
fn cell(v: f32) -> (usize, f32) {
    let x = if v.is_finite() { v.clamp(0.0, 1.0) * (N - 1) as f32 } else { 0.0 };
    let i = (x as usize).min(N - 2);
    (i, x - i as f32)
}

/// E(μo, r), bilinear in (√μo, √r).
pub fn albedo(mu: f32, roughness: f32) -> f32 {
    let t = &tables().e;
    let ((j, fx), (i, fy)) = (cell(mu.max(0.0).sqrt()), cell(roughness.max(0.0).sqrt()));
    let at = |i: usize, j: usize| t[i * N + j];
    lerp(lerp(at(i, j), at(i, j + 1), fx), lerp(at(i + 1, j), at(i + 1, j + 1), fx), fy)
}

/// E_avg(r), linear in √r.
pub fn average_albedo(roughness: f32) -> f32 {
    let t = &tables().e_avg;
    let (i, f) = cell(roughness.max(0.0).sqrt());
    lerp(t[i], t[i + 1], f)
}

/// The compensation factor 1 + F_ms·(1 − E(μo))/E(μo) for Schlick's F with
/// this F₀ (one channel).
pub fn compensation(f0: f32, mu: f32, roughness: f32) -> f32 {
    let e = albedo(mu, roughness).max(1e-3);
    let e_avg = average_albedo(roughness);
    let f_avg = f0 + (1.0 - f0) / 21.0;
    let f_ms = f_avg * e_avg / (1.0 - f_avg * (1.0 - e_avg)).max(1e-6);
    1.0 + f_ms * (1.0 - e) / e
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table against a 4× finer quadrature between its nodes: within
    /// 2.5e-3 absolute (measured worst 2.2e-3, at the grazing, nearly
    /// smooth corner μ 0.01, r 0.05), a relative error of the compensation
    /// below 0.3%; and E_avg against a 200-point
    /// trapezoid of the quadrature (2e-3).
    #[test]
    fn tables_are_accurate() {
        let mut worst = (0.0f64, 0.0f32, 0.0f32);
        for &r in &[0.05f32, 0.27, 0.5, 0.74, 0.99] {
            for &mu in &[0.01f32, 0.07, 0.2, 0.41, 0.66, 0.93] {
                let fine = single_scatter_albedo(mu, r, 4 * K);
                let e = (f64::from(albedo(mu, r)) - fine).abs();
                if e > worst.0 {
                    worst = (e, mu, r);
                }
            }
        }
        eprintln!("E table: worst error {:.2e} at μ {}, r {}", worst.0, worst.1, worst.2);
        assert!(worst.0 < 2.5e-3, "E table error {:.2e} at μ {}, r {}", worst.0, worst.1, worst.2);
        for &r in &[0.3f32, 0.8] {
            let n = 200;
            let mut acc = 0.0;
            for j in 0..=n {
                let x = j as f32 / n as f32;
                let w = if j == 0 || j == n { 0.5 } else { 1.0 };
                acc += w * 4.0 * single_scatter_albedo(x * x, r, K) * f64::from(x).powi(3);
            }
            let want = acc / n as f64;
            assert!((f64::from(average_albedo(r)) - want).abs() < 2e-3, "E_avg(r {r}): {} vs {want}", average_albedo(r));
        }
    }

    /// At α = 1, normal incidence: E = 1 − ln 2 exactly (D = 1/π, Λ(ωo) = 0,
    /// G₂ = 2μ/(1 + μ), E = ∫₀¹ μ/(1 + μ) dμ), and a white conductor's
    /// factor is then 1/E.
    #[test]
    fn alpha_one_normal_incidence_is_one_minus_ln_2() {
        let want = 1.0 - std::f64::consts::LN_2;
        assert!((f64::from(albedo(1.0, 1.0)) - want).abs() < 2e-3, "{} vs {want}", albedo(1.0, 1.0));
        assert!((compensation(1.0, 1.0, 1.0) * albedo(1.0, 1.0) - 1.0).abs() < 1e-5);
    }
}
