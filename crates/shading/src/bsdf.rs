//! The three BSDFs of conventions.md: Lambertian, perfect mirror, smooth
//! dielectric (solid or thin-walled). Directions are world-space unit
//! vectors pointing away from the surface (wo toward the viewer / previous
//! vertex, wi toward the next).

use crate::fresnel::fr_dielectric;
use sweep_math::{Frame, Rgb, Vec3A};
use sweep_sampling::warp;
use sweep_scene::MaterialKind;

/// Which transport quantity a path carries (Veach 1997 §5.2): the 1/η²
/// radiance scaling at refraction applies to radiance, not importance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Radiance,
    Importance,
}

/// The component chosen at a vertex. Re-tracing a specular chain must reuse
/// the same lobe (algorithm.md §7.1 step 5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Lobe {
    Diffuse,
    Reflect,
    Transmit,
}

#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    pub wi: Vec3A,
    /// f·|cos θ_i| / pdf (for delta lobes: the lobe weight / its selection probability).
    pub weight: Rgb,
    /// Solid-angle pdf; for delta lobes, the discrete lobe probability.
    pub pdf: f32,
    pub lobe: Lobe,
    pub delta: bool,
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Diffuse(Rgb),
    Mirror(Rgb),
    Glass { ior: f32, tint: Rgb, thin: bool },
}

#[derive(Clone, Copy, Debug)]
pub struct Bsdf {
    kind: Kind,
    /// Shading normal, on the front side of `ng`.
    ns: Vec3A,
    ng: Vec3A,
}

#[inline]
fn reflect(wo: Vec3A, n: Vec3A) -> Vec3A {
    n * (2.0 * wo.dot(n)) - wo
}

impl Bsdf {
    pub fn new(kind: &MaterialKind, ns: Vec3A, ng: Vec3A) -> Self {
        let kind = match *kind {
            MaterialKind::Diffuse { albedo } => Kind::Diffuse(albedo),
            MaterialKind::Mirror { reflectance } => Kind::Mirror(reflectance),
            MaterialKind::Glass { ior, tint, thin } => Kind::Glass { ior, tint, thin },
        };
        Bsdf { kind, ns, ng }
    }

    pub fn is_delta(&self) -> bool {
        !matches!(self.kind, Kind::Diffuse(_))
    }

    /// Shading normal flipped to the side of `w` (geometric side decides).
    #[inline]
    fn side_normal(&self, w: Vec3A) -> Vec3A {
        if w.dot(self.ng) >= 0.0 { self.ns } else { -self.ns }
    }

    /// f(wo, wi)·|cos θ_i| with the shading normal. Zero for delta BSDFs and
    /// for pairs the geometric normal says are on the wrong sides (no light
    /// leaks through shading normals).
    pub fn eval_cos(&self, wo: Vec3A, wi: Vec3A) -> Rgb {
        match self.kind {
            Kind::Diffuse(a) => {
                let (go, gi) = (wo.dot(self.ng), wi.dot(self.ng));
                if go * gi <= 0.0 {
                    return Rgb::BLACK;
                }
                let c = wi.dot(self.side_normal(wo));
                if c <= 0.0 { Rgb::BLACK } else { a * (c * std::f32::consts::FRAC_1_PI) }
            }
            _ => Rgb::BLACK,
        }
    }

    /// Solid-angle density of `sample` producing wi (0 for delta lobes).
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        match self.kind {
            Kind::Diffuse(_) => {
                if wo.dot(self.ng) * wi.dot(self.ng) <= 0.0 {
                    return 0.0;
                }
                warp::cosine_hemisphere_pdf(wi.dot(self.side_normal(wo)))
            }
            _ => 0.0,
        }
    }

    pub fn sample(&self, wo: Vec3A, u_lobe: f32, u: [f32; 2], mode: Mode) -> Option<BsdfSample> {
        let go = wo.dot(self.ng);
        if go == 0.0 {
            return None;
        }
        match self.kind {
            Kind::Diffuse(a) => {
                let n = self.side_normal(wo);
                let wi = Frame::from_z(n).to_world(warp::cosine_hemisphere(u));
                if wi.dot(self.ng) * go <= 0.0 {
                    return None;
                }
                let pdf = warp::cosine_hemisphere_pdf(wi.dot(n));
                if pdf <= 0.0 {
                    return None;
                }
                Some(BsdfSample { wi, weight: a, pdf, lobe: Lobe::Diffuse, delta: false })
            }
            Kind::Mirror(r) => {
                let wi = reflect(wo, self.side_normal(wo));
                if wi.dot(self.ng) * go <= 0.0 {
                    return None;
                }
                Some(BsdfSample { wi, weight: r, pdf: 1.0, lobe: Lobe::Reflect, delta: true })
            }
            Kind::Glass { ior, tint, thin } => {
                let n = self.side_normal(wo);
                let c = wo.dot(n).clamp(-1.0, 1.0);
                if c <= 0.0 {
                    return None;
                }
                let entering = go > 0.0;
                // Relative index across the interface in the direction of travel.
                let e = if thin || entering { ior } else { 1.0 / ior };
                let f = fr_dielectric(c, e);
                if u_lobe < f {
                    let wi = reflect(wo, n);
                    if wi.dot(self.ng) * go <= 0.0 {
                        return None;
                    }
                    return Some(BsdfSample { wi, weight: Rgb::WHITE, pdf: f, lobe: Lobe::Reflect, delta: true });
                }
                let (wi, scale) = if thin {
                    (-wo, 1.0)
                } else {
                    let sin2_t = (1.0 - c * c) / (e * e);
                    if sin2_t >= 1.0 {
                        return None; // unreachable: f == 1 under TIR
                    }
                    let cos_t = (1.0 - sin2_t).sqrt();
                    let wi = (-wo / e + n * (c / e - cos_t)).normalize();
                    // Radiance is compressed into the smaller solid angle of the
                    // denser side (Veach 1997 §5.2, eq. 5.7).
                    (wi, if mode == Mode::Radiance { 1.0 / (e * e) } else { 1.0 })
                };
                if wi.dot(self.ng) * go >= 0.0 {
                    return None;
                }
                Some(BsdfSample { wi, weight: tint * scale, pdf: 1.0 - f, lobe: Lobe::Transmit, delta: true })
            }
        }
    }

    /// Re-trace a delta lobe deterministically (for perturbations that keep
    /// the configuration): the direction and the lobe's weight ρ, or None
    /// when the lobe no longer exists (TIR appeared) or a leak would occur.
    pub fn follow(&self, wo: Vec3A, lobe: Lobe, mode: Mode) -> Option<(Vec3A, Rgb, f32)> {
        let go = wo.dot(self.ng);
        match (self.kind, lobe) {
            (Kind::Mirror(r), Lobe::Reflect) => {
                let wi = reflect(wo, self.side_normal(wo));
                (wi.dot(self.ng) * go > 0.0).then_some((wi, r, 1.0))
            }
            (Kind::Glass { .. }, Lobe::Reflect | Lobe::Transmit) => {
                // Sampling with u_lobe at the extremes selects the lobe when it exists.
                let u = if lobe == Lobe::Reflect { 0.0 } else { 1.0 - f32::EPSILON };
                let s = self.sample(wo, u, [0.5, 0.5], mode)?;
                if s.lobe != lobe {
                    return None;
                }
                // Weight of the lobe itself (its Fresnel factor), not divided by its selection probability.
                Some((s.wi, s.weight * s.pdf, s.pdf))
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_sampling::Stream;

    fn glass(ior: f32, thin: bool) -> Bsdf {
        Bsdf::new(&MaterialKind::Glass { ior, tint: Rgb::WHITE, thin }, Vec3A::Z, Vec3A::Z)
    }

    #[test]
    fn diffuse_sampler_chi_square_against_its_pdf() {
        // Bins in (cos θ, φ) of equal probability under cos θ/π.
        let b = Bsdf::new(&MaterialKind::Diffuse { albedo: Rgb::splat(0.5) }, Vec3A::Z, Vec3A::Z);
        let wo = Vec3A::new(0.3, 0.1, 0.9).normalize();
        let mut s = Stream::from_keys(&[21]);
        let (nt, np) = (8usize, 8usize);
        let mut counts = vec![0usize; nt * np];
        let n = 128_000;
        for _ in 0..n {
            let smp = b.sample(wo, s.next_f32(), s.next_2d(), Mode::Radiance).unwrap();
            assert!((smp.pdf - b.pdf(wo, smp.wi)).abs() < 1e-4);
            let c2 = smp.wi.z * smp.wi.z;
            let phi = smp.wi.y.atan2(smp.wi.x).rem_euclid(std::f32::consts::TAU) / std::f32::consts::TAU;
            let i = ((c2 * nt as f32) as usize).min(nt - 1) * np + ((phi * np as f32) as usize).min(np - 1);
            counts[i] += 1;
        }
        let e = n as f64 / (nt * np) as f64;
        let chi2: f64 = counts.iter().map(|&c| (c as f64 - e).powi(2) / e).sum();
        // 63 dof, 0.999 quantile ≈ 103.4.
        assert!(chi2 < 103.4, "chi2 {chi2}");
    }

    #[test]
    fn diffuse_weight_is_albedo_and_eval_matches() {
        let a = Rgb::new(0.2, 0.5, 0.8);
        let b = Bsdf::new(&MaterialKind::Diffuse { albedo: a }, Vec3A::Z, Vec3A::Z);
        let wo = Vec3A::Z;
        let s = b.sample(wo, 0.5, [0.3, 0.7], Mode::Radiance).unwrap();
        let via_eval = b.eval_cos(wo, s.wi) / s.pdf;
        assert!((via_eval.r - a.r).abs() < 1e-5 && (s.weight.g - a.g).abs() < 1e-6);
        // Below the geometric surface: nothing.
        assert!(b.eval_cos(wo, -Vec3A::Z).is_black());
    }

    #[test]
    fn glass_lobe_frequencies_match_fresnel() {
        for &(ior, thin) in &[(1.5f32, false), (1.5, true), (2.4, false)] {
            let b = glass(ior, thin);
            let wo = Vec3A::new(0.8, 0.0, 0.6).normalize();
            let fr = fr_dielectric(wo.z, ior);
            let mut s = Stream::from_keys(&[22]);
            let n = 50_000;
            let refl = (0..n)
                .filter(|_| b.sample(wo, s.next_f32(), [0.5, 0.5], Mode::Radiance).unwrap().lobe == Lobe::Reflect)
                .count();
            let p = refl as f64 / n as f64;
            let se = (fr as f64 * (1.0 - fr as f64) / n as f64).sqrt();
            assert!((p - fr as f64).abs() < 4.0 * se, "ior {ior}: {p} vs {fr}");
        }
    }

    #[test]
    fn refraction_obeys_snell_and_tir_reflects_everything() {
        let b = glass(1.5, false);
        let wo = Vec3A::new(0.6, 0.0, 0.8);
        let t = b.sample(wo, 0.999, [0.5; 2], Mode::Radiance).unwrap();
        assert_eq!(t.lobe, Lobe::Transmit);
        let sin_i = 0.6f32;
        let sin_t = (1.0 - t.wi.z * t.wi.z).sqrt();
        assert!((sin_i - 1.5 * sin_t).abs() < 1e-5);
        assert!((t.weight.r - 1.0 / 2.25).abs() < 1e-5, "radiance scales by 1/η²");
        // From inside at a grazing angle: TIR, always reflects.
        let wo_in = Vec3A::new(0.9, 0.0, -0.436).normalize();
        for u in [0.0, 0.5, 0.99999] {
            let s = b.sample(wo_in, u, [0.5; 2], Mode::Radiance).unwrap();
            assert_eq!(s.lobe, Lobe::Reflect);
            assert!(s.wi.z < 0.0);
        }
        assert!(b.follow(wo_in, Lobe::Transmit, Mode::Radiance).is_none());
    }

    #[test]
    fn grazing_directions_never_produce_nan() {
        let mut s = Stream::from_keys(&[23]);
        let kinds = [
            MaterialKind::Diffuse { albedo: Rgb::splat(0.7) },
            MaterialKind::Mirror { reflectance: Rgb::WHITE },
            MaterialKind::Glass { ior: 1.5, tint: Rgb::WHITE, thin: false },
        ];
        for k in &kinds {
            let ns = Vec3A::new(0.05, 0.0, 1.0).normalize();
            let b = Bsdf::new(k, ns, Vec3A::Z);
            for i in 0..2000 {
                let z = (i as f32 / 2000.0 - 0.5) * 1e-3;
                let wo = Vec3A::new(1.0, 0.0, z).normalize();
                if let Some(smp) = b.sample(wo, s.next_f32(), s.next_2d(), Mode::Radiance) {
                    assert!(smp.weight.is_valid_radiance() && smp.wi.is_finite() && smp.pdf.is_finite());
                }
            }
        }
    }
}
