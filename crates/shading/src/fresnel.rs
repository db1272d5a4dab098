//! Fresnel reflectance of a smooth dielectric interface.

/// Unpolarised Fresnel reflectance for light arriving at cos θ_i (signed:
/// negative means from inside) on an interface of relative index `eta`
/// (inside over outside). Returns 1 under total internal reflection.
pub fn fr_dielectric(cos_i: f32, eta: f32) -> f32 {
    let (mut cos_i, mut eta) = (cos_i.clamp(-1.0, 1.0), eta);
    if cos_i < 0.0 {
        eta = 1.0 / eta;
        cos_i = -cos_i;
    }
    let sin2_i = (1.0 - cos_i * cos_i).max(0.0);
    let sin2_t = sin2_i / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
    let r_parl = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    0.5 * (r_parl * r_parl + r_perp * r_perp)
}

/// Cosine of the refracted angle, or None under total internal reflection.
/// `cos_i` > 0 on the side the normal points to; `eta` as above.
pub fn refracted_cos(cos_i: f32, eta: f32) -> Option<f32> {
    let e = if cos_i >= 0.0 { eta } else { 1.0 / eta };
    let sin2_t = (1.0 - cos_i * cos_i).max(0.0) / (e * e);
    if sin2_t >= 1.0 { None } else { Some((1.0 - sin2_t).sqrt()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Transmittance from the Fresnel amplitude coefficients, derived
    /// independently of the reflectance formula above (Hecht, Optics §4.6):
    /// T = (n₂ cos θ_t)/(n₁ cos θ_i) · (t_s² + t_p²)/2.
    fn transmittance(cos_i: f32, n1: f32, n2: f32) -> f32 {
        let sin_t = n1 / n2 * (1.0 - cos_i * cos_i).sqrt();
        if sin_t >= 1.0 {
            return 0.0;
        }
        let cos_t = (1.0 - sin_t * sin_t).sqrt();
        let ts = 2.0 * n1 * cos_i / (n1 * cos_i + n2 * cos_t);
        let tp = 2.0 * n1 * cos_i / (n2 * cos_i + n1 * cos_t);
        (n2 * cos_t) / (n1 * cos_i) * 0.5 * (ts * ts + tp * tp)
    }

    #[test]
    fn reflectance_plus_transmittance_is_one() {
        for &eta in &[1.01f32, 1.33, 1.5, 2.4] {
            for i in 1..=100 {
                let c = i as f32 / 100.0;
                // entering: outside (n=1) to inside (n=eta)
                let r = fr_dielectric(c, eta);
                let t = transmittance(c, 1.0, eta);
                assert!((r + t - 1.0).abs() < 1e-4, "enter eta {eta} cos {c}: R {r} T {t}");
                // leaving: from inside
                let r = fr_dielectric(-c, eta);
                let t = transmittance(c, eta, 1.0);
                assert!((r + t - 1.0).abs() < 1e-4, "leave eta {eta} cos {c}: R {r} T {t}");
            }
        }
    }

    #[test]
    fn total_internal_reflection_past_the_critical_angle() {
        let eta = 1.5f32;
        let crit = (1.0 / eta).asin();
        let just_past = (crit + 1e-3).cos();
        let just_before = (crit - 1e-3).cos();
        assert_eq!(fr_dielectric(-just_past, eta), 1.0);
        assert!(refracted_cos(-just_past, eta).is_none());
        assert!(fr_dielectric(-just_before, eta) < 1.0);
        assert!(refracted_cos(-just_before, eta).is_some());
        // Normal incidence: ((n−1)/(n+1))² = 0.04.
        assert!((fr_dielectric(1.0, 1.5) - 0.04).abs() < 1e-6);
        // Grazing: R → 1, never NaN.
        assert!(fr_dielectric(0.0, 1.5) > 0.999);
        assert!(fr_dielectric(1e-12, 1.5).is_finite());
    }
}
