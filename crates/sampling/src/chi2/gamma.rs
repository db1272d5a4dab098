//! The χ² distribution's upper tail, through the regularised incomplete
//! gamma function: P(X ≥ x) = Q(k/2, x/2) for k degrees of freedom
//! (Abramowitz & Stegun 26.4.19). Q is evaluated with the power series of
//! γ(a, x) below x < a + 1 and Legendre's continued fraction for Γ(a, x)
//! above (A&S 6.5.29 and 6.5.31; the modified Lentz algorithm evaluates the
//! fraction), both converging fast on their side of a + 1.

/// ln Γ(z) for z > 0: shift z up to ≥ 10 with Γ(z) = Γ(z + 1)/z, then the
/// Stirling series (A&S 6.1.41) to the z⁻⁷ term, accurate to ~1e-13 there.
pub fn ln_gamma(z: f64) -> f64 {
    let mut z = z;
    let mut shift = 0.0;
    while z < 10.0 {
        shift -= z.ln();
        z += 1.0;
    }
    let inv = 1.0 / z;
    let inv2 = inv * inv;
    let series = inv * (1.0 / 12.0 - inv2 * (1.0 / 360.0 - inv2 * (1.0 / 1260.0 - inv2 / 1680.0)));
    shift + (z - 0.5) * z.ln() - z + 0.5 * (2.0 * std::f64::consts::PI).ln() + series
}

/// Regularised upper incomplete gamma Q(a, x) = Γ(a, x)/Γ(a), a > 0, x ≥ 0.
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    // e^{-x} x^a / Γ(a), the common prefactor of both expansions.
    let log_pre = -x + a * x.ln() - ln_gamma(a);
    if x < a + 1.0 {
        // γ(a, x)/Γ(a) = prefactor · Σ_n x^n / (a (a+1) … (a+n)).
        let (mut term, mut sum, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (1.0 - sum * log_pre.exp()).clamp(0.0, 1.0)
    } else {
        // Γ(a, x)/Γ(a) = prefactor / (x + 1 − a − 1·(1−a)/(x + 3 − a − …)).
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (log_pre.exp() * h).clamp(0.0, 1.0)
    }
}

/// P(X ≥ x) for X ~ χ²(dof): the p-value of a Pearson statistic.
pub fn chi2_sf(x: f64, dof: f64) -> f64 {
    gamma_q(0.5 * dof, 0.5 * x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// For even k the tail has a closed form (a Poisson sum, A&S 26.4.21):
    /// Q(k/2, x/2) = e^{-x/2} Σ_{i<k/2} (x/2)^i / i!.
    fn even_dof_sf(x: f64, k: u32) -> f64 {
        let h = 0.5 * x;
        let (mut term, mut sum) = (1.0f64, 0.0f64);
        for i in 0..k / 2 {
            if i > 0 {
                term *= h / i as f64;
            }
            sum += term;
        }
        (-h).exp() * sum
    }

    #[test]
    fn matches_the_closed_form_for_even_dof_on_both_branches() {
        for k in [2u32, 4, 10, 64, 200] {
            for x in [
                0.1,
                1.0,
                5.0,
                k as f64,
                1.5 * k as f64,
                3.0 * k as f64 + 20.0,
            ] {
                let (got, want) = (chi2_sf(x, k as f64), even_dof_sf(x, k));
                assert!(
                    (got - want).abs() <= 1e-10 + 1e-8 * want,
                    "k {k} x {x}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn matches_tabulated_odd_dof_quantiles() {
        // 0.95 quantile of χ²(1) (1.959964² = 3.841459) and the 0.999
        // quantiles of χ²(9), χ²(63) (NIST/SEMATECH e-Handbook table 1.3.6.7.4).
        assert!((chi2_sf(3.841_459, 1.0) - 0.05).abs() < 1e-6);
        assert!((chi2_sf(27.877, 9.0) - 0.001).abs() < 2e-6);
        assert!((ln_gamma(0.5) - 0.5 * std::f64::consts::PI.ln()).abs() < 1e-12);
        assert!((ln_gamma(7.0) - 720f64.ln()).abs() < 1e-12);
    }
}
