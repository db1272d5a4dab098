//! The isotropic GGX (Trowbridge–Reitz) microfacet distribution in a local
//! frame with z = the shading normal: the normal distribution D (Walter et
//! al. 2007, eq. 33), Smith's masking with the height-correlated G₂ (Heitz
//! 2014, "Understanding the masking-shadowing function", eq. 99 — the form
//! the glTF spec's V_GGX uses), and sampling of the visible normals
//! D_ωo(m) = G₁(ωo)·max(0, ωo·m)·D(m)/cos θo (Heitz 2018, "Sampling the GGX
//! distribution of visible normals", JCGT 7(4)).
//!
//! glTF maps its perceptual roughness r to α = r² (spec appendix B). Below
//! [`sweep_scene::SMOOTH_ALPHA`] the lobes are treated as delta lobes by the
//! BSDFs (no D is ever evaluated with α = 0, so no 0/0).

use sweep_math::Vec3A;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ggx {
    pub alpha: f32,
}

impl Ggx {
    pub fn from_roughness(roughness: f32) -> Self {
        let r = if roughness.is_finite() {
            roughness.clamp(0.0, 1.0)
        } else {
            1.0
        };
        Ggx { alpha: r * r }
    }

    /// Treated as a delta lobe.
    pub fn is_smooth(&self) -> bool {
        self.alpha < sweep_scene::SMOOTH_ALPHA
    }

    /// D(m) for a unit m. With cos² + sin² = 1 the usual denominator
    /// cos⁴θ(α² + tan²θ)² is written (sin²θ + α²cos²θ)², which keeps its
    /// precision near the pole for tiny α.
    pub fn d(&self, m: Vec3A) -> f32 {
        if m.z <= 0.0 {
            return 0.0;
        }
        let a2 = self.alpha * self.alpha;
        let t = (m.x * m.x + m.y * m.y) + a2 * m.z * m.z;
        if !(t > 0.0) {
            return 0.0;
        }
        a2 / (std::f32::consts::PI * t * t)
    }

    /// Smith Λ(w) = (√(1 + α² tan²θ) − 1)/2, written t/(2(1 + √(1+t)))
    /// with t = α² tan²θ (no cancellation for small t).
    pub fn lambda(&self, w: Vec3A) -> f32 {
        let z2 = w.z * w.z;
        if z2 == 0.0 {
            return f32::INFINITY;
        }
        let t = self.alpha * self.alpha * (w.x * w.x + w.y * w.y) / z2;
        if !t.is_finite() {
            return f32::INFINITY;
        }
        t / (2.0 * (1.0 + (1.0 + t).sqrt()))
    }

    pub fn g1(&self, w: Vec3A) -> f32 {
        1.0 / (1.0 + self.lambda(w))
    }

    /// Height-correlated masking-shadowing G₂ = 1/(1 + Λ(ωo) + Λ(ωi)).
    pub fn g2(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        1.0 / (1.0 + self.lambda(wo) + self.lambda(wi))
    }

    /// Density of the visible normal m seen from w (w.z > 0), per solid
    /// angle of m.
    pub fn d_visible(&self, w: Vec3A, m: Vec3A) -> f32 {
        if w.z <= 0.0 {
            return 0.0;
        }
        let c = w.dot(m);
        if c <= 0.0 {
            return 0.0;
        }
        self.g1(w) * c * self.d(m) / w.z
    }

    /// A visible normal for w (w.z > 0), distributed as [`Self::d_visible`]:
    /// stretch w to the α = 1 configuration, sample the projected
    /// hemisphere seen from it (a disk whose far half is squeezed by
    /// (1 + cos θ)/2), lift to the hemisphere and unstretch (Heitz 2018, §4).
    pub fn sample_visible(&self, w: Vec3A, u: [f32; 2]) -> Vec3A {
        let a = self.alpha;
        let vh = Vec3A::new(a * w.x, a * w.y, w.z).normalize();
        let len2 = vh.x * vh.x + vh.y * vh.y;
        let t1 = if len2 > 0.0 {
            Vec3A::new(-vh.y, vh.x, 0.0) / len2.sqrt()
        } else {
            Vec3A::X
        };
        let t2 = vh.cross(t1);
        let r = u[0].sqrt();
        let (sp, cp) = (std::f32::consts::TAU * u[1]).sin_cos();
        let p1 = r * cp;
        let s = 0.5 * (1.0 + vh.z);
        let p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * (r * sp);
        let nh = t1 * p1 + t2 * p2 + vh * (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
        Vec3A::new(a * nh.x, a * nh.y, nh.z.max(0.0)).normalize()
    }
}

/// Schlick's approximation F = F₀ + (1 − F₀)(1 − c)⁵ for a colour F₀ (glTF
/// spec appendix B, "conductor_fresnel"), c = |ωo·m|.
pub fn schlick(f0: sweep_math::Rgb, c: f32) -> sweep_math::Rgb {
    let k = (1.0 - c.abs().min(1.0)).powi(5);
    sweep_math::Rgb::new(
        f0.r + (1.0 - f0.r) * k,
        f0.g + (1.0 - f0.g) * k,
        f0.b + (1.0 - f0.b) * k,
    )
}

/// Mirror w about m.
#[inline]
pub fn reflect(w: Vec3A, m: Vec3A) -> Vec3A {
    m * (2.0 * w.dot(m)) - w
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_sampling::Stream;

    /// ∫ D(m) cos θm dωm = 1 (the projected microfacet area is the
    /// macro-surface's), by Monte Carlo with uniform hemisphere directions
    /// and a tolerance from the sample variance.
    #[test]
    fn projected_area_of_the_microfacets_is_one() {
        for alpha in [0.05f32, 0.3, 1.0] {
            let g = Ggx { alpha };
            let mut s = Stream::from_keys(&[31, alpha.to_bits() as u64]);
            let n = 400_000;
            let (mut sum, mut sum2) = (0.0f64, 0.0f64);
            for _ in 0..n {
                // Cos-weighted sampling concentrates near the pole, where D is.
                let m = sweep_sampling::warp::cosine_hemisphere(s.next_2d());
                let v = if m.z > 0.0 {
                    (g.d(m) * m.z) as f64 / (m.z as f64 / std::f64::consts::PI)
                } else {
                    0.0
                };
                sum += v;
                sum2 += v * v;
            }
            let mean = sum / n as f64;
            let se = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
            assert!(
                (mean - 1.0).abs() < 4.0 * se + 1e-3,
                "α {alpha}: {mean} ± {se}"
            );
        }
    }

    /// The visible normals sampled integrate the masking function:
    /// ∫ D_ωo(m) dm = 1 ⇔ G₁(ωo) = cos θo / ∫ max(0, ωo·m) D(m) dm, i.e.
    /// E_m∼D·cos[max(0, ωo·m)/cos θm] = cos θo / G₁(ωo) (Heitz 2014 eq. 18).
    #[test]
    fn smith_g1_normalises_the_visible_normals() {
        for alpha in [0.1f32, 0.5, 1.0] {
            let g = Ggx { alpha };
            for theta in [0.0f32, 1.0, 1.45] {
                let wo = Vec3A::new(theta.sin(), 0.0, theta.cos());
                // Sample m ∝ D cos θm exactly: tan²θm = α² u/(1−u).
                let mut s =
                    Stream::from_keys(&[32, alpha.to_bits() as u64, theta.to_bits() as u64]);
                let n = 200_000;
                let (mut sum, mut sum2) = (0.0f64, 0.0f64);
                for _ in 0..n {
                    let [u, v] = s.next_2d();
                    let t2 = alpha * alpha * u / (1.0 - u).max(1e-12);
                    let c = 1.0 / (1.0 + t2).sqrt();
                    let sn = (1.0 - c * c).max(0.0).sqrt();
                    let phi = std::f32::consts::TAU * v;
                    let m = Vec3A::new(sn * phi.cos(), sn * phi.sin(), c);
                    let x = (wo.dot(m).max(0.0) / c) as f64;
                    sum += x;
                    sum2 += x * x;
                }
                let mean = sum / n as f64;
                let se = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
                let want = wo.z as f64 / g.g1(wo) as f64;
                assert!(
                    (mean - want).abs() < 4.0 * se + 1e-4,
                    "α {alpha} θ {theta}: {mean} vs {want} ± {se}"
                );
            }
        }
    }
}
