//! The BSDF a surface point scatters with: the three of conventions.md
//! (Lambertian, perfect mirror, smooth dielectric, solid or thin-walled) and
//! the glTF metallic-roughness material (`metallic_roughness.rs`: GGX
//! conductor, plastic and rough dielectric). Directions are world-space
//! unit vectors pointing away from the surface (wo toward the viewer /
//! previous vertex, wi toward the next).
//!
//! A glossy lobe is not a delta lobe: its samples have `delta: false`, it is
//! evaluated by `eval_cos`/`pdf` (so light sampling and MIS apply), and its
//! lobe (Reflect/Transmit) only names the side. A material may have both
//! (a smooth plastic: a delta mirror over a diffuse base): `is_delta` is
//! true only when every lobe is delta.

use crate::fresnel::fr_dielectric;
use crate::metallic_roughness::MetallicRoughness;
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
    /// Relative index of refraction η whose 1/η² radiance scaling `weight`
    /// carries (Veach 1997 eq. 5.7); 1 for every other event. A path's
    /// product of η² undoes that scaling, so Russian roulette can judge a
    /// path by what it carries, not by the medium it is in (pbrt-v4's
    /// `etaScale`).
    pub eta: f32,
}

#[derive(Clone, Copy, Debug)]
enum Kind {
    Diffuse(Rgb),
    Mirror(Rgb),
    Glass { ior: f32, tint: Rgb, thin: bool },
    Pbr(MetallicRoughness),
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
            MaterialKind::Pbr(ref p) => Kind::Pbr(MetallicRoughness::new(p)),
        };
        Bsdf { kind, ns, ng }
    }

    /// Every lobe is a delta lobe (no light sampling, no connection).
    pub fn is_delta(&self) -> bool {
        match &self.kind {
            Kind::Diffuse(_) => false,
            Kind::Mirror(_) | Kind::Glass { .. } => true,
            Kind::Pbr(p) => p.is_delta(),
        }
    }

    /// The local frame of a glTF BSDF (z = shading normal on the side of
    /// wo), wo in it, and whether wo is outside (front of ng). None when wo
    /// lies in the geometric plane or below the shading normal.
    fn local(&self, wo: Vec3A) -> Option<(Frame, Vec3A, bool)> {
        let go = wo.dot(self.ng);
        if go == 0.0 {
            return None;
        }
        let f = Frame::from_z(self.side_normal(wo));
        let lo = f.to_local(wo);
        (lo.z > 0.0).then_some((f, lo, go > 0.0))
    }

    /// wi in the local frame, if the shading and the geometric normal agree
    /// on its side (reflection: the side of wo; transmission: the other) —
    /// no light leaks through shading normals.
    fn local_wi(&self, f: &Frame, wo: Vec3A, wi: Vec3A) -> Option<Vec3A> {
        let li = f.to_local(wi);
        let same_geo = wi.dot(self.ng) * wo.dot(self.ng) > 0.0;
        (li.z != 0.0 && (li.z > 0.0) == same_geo && wi.dot(self.ng) != 0.0).then_some(li)
    }

    /// f(wo, wi)·|cos θ_i| for the given transport mode (see `eval_cos`).
    pub fn eval_cos_mode(&self, wo: Vec3A, wi: Vec3A, mode: Mode) -> Rgb {
        if let Kind::Pbr(p) = &self.kind {
            let Some((f, lo, entering)) = self.local(wo) else { return Rgb::BLACK };
            let Some(li) = self.local_wi(&f, wo, wi) else { return Rgb::BLACK };
            return p.eval(lo, li, entering, mode);
        }
        self.eval_cos(wo, wi)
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
            Kind::Pbr(_) => self.eval_cos_mode(wo, wi, Mode::Radiance),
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
            Kind::Pbr(p) => {
                let Some((f, lo, entering)) = self.local(wo) else { return 0.0 };
                let Some(li) = self.local_wi(&f, wo, wi) else { return 0.0 };
                p.pdf(lo, li, entering)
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
            Kind::Pbr(p) => {
                let (f, lo, entering) = self.local(wo)?;
                let s = p.sample(lo, u_lobe, u, entering, mode)?;
                let wi = f.to_world(s.wi);
                // The shading frame's choice of side must agree with the
                // geometric one (else the sample would leak).
                self.local_wi(&f, wo, wi)?;
                if !(s.weight.is_valid_radiance() && s.pdf > 0.0 && s.pdf.is_finite()) {
                    return None;
                }
                // Only the dielectric component transmits; its radiance
                // scaling is 1/η² unless it is a thin sheet.
                let eta = if s.lobe == Lobe::Transmit && mode == Mode::Radiance { p.transmission_eta(entering) } else { 1.0 };
                Some(BsdfSample { wi, weight: s.weight, pdf: s.pdf, lobe: s.lobe, delta: s.delta, eta })
            }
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
                Some(BsdfSample { wi, weight: a, pdf, lobe: Lobe::Diffuse, delta: false, eta: 1.0 })
            }
            Kind::Mirror(r) => {
                let wi = reflect(wo, self.side_normal(wo));
                if wi.dot(self.ng) * go <= 0.0 {
                    return None;
                }
                Some(BsdfSample { wi, weight: r, pdf: 1.0, lobe: Lobe::Reflect, delta: true, eta: 1.0 })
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
                    return Some(BsdfSample { wi, weight: Rgb::WHITE, pdf: f, lobe: Lobe::Reflect, delta: true, eta: 1.0 });
                }
                let (wi, eta) = if thin {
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
                    (wi, if mode == Mode::Radiance { e } else { 1.0 })
                };
                if wi.dot(self.ng) * go >= 0.0 {
                    return None;
                }
                let scale = 1.0 / (eta * eta);
                Some(BsdfSample { wi, weight: tint * scale, pdf: 1.0 - f, lobe: Lobe::Transmit, delta: true, eta })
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
            (Kind::Pbr(p), _) => {
                let (f, lo, entering) = self.local(wo)?;
                let (li, rho, prob) = p.delta(lo, lobe, entering, mode)?;
                let wi = f.to_world(li);
                self.local_wi(&f, wo, wi)?;
                Some((wi, rho, prob))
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
        // The shared harness: (cos θ, φ) grid about the normal, expected
        // counts by quadrature of pdf(), weight = eval_cos/pdf per sample;
        // also with a tilted shading normal (the lobe then crosses the
        // geometric horizon, where samples are refused and pdf() is 0).
        use sweep_sampling::chi2::{Chi2Test, Draw, SphereDomain};
        let rgb = |c: Rgb| [c.r as f64, c.g as f64, c.b as f64];
        for (i, ns) in [Vec3A::Z, Vec3A::new(0.4, 0.0, 0.9).normalize()].into_iter().enumerate() {
            let b = Bsdf::new(&MaterialKind::Diffuse { albedo: Rgb::new(0.5, 0.6, 0.7) }, ns, Vec3A::Z);
            let wo = Vec3A::new(0.3, 0.1, 0.9).normalize();
            Chi2Test::new(format!("lambert ns {ns}"), SphereDomain::uniform()).seed(21 + i as u64).tests(2).assert(
                |s: &mut Stream| {
                    let smp = b.sample(wo, s.next_f32(), s.next_2d(), Mode::Radiance)?;
                    Some(Draw::new(smp.wi, smp.pdf as f64).with_weight(rgb(smp.weight), rgb(b.eval_cos(wo, smp.wi))))
                },
                |wi: &Vec3A| b.pdf(wo, *wi) as f64,
            );
        }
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
        // Delta lobes have no density to histogram: their choice is a
        // discrete distribution, tested against the Fresnel factor.
        use sweep_sampling::chi2::chi2_discrete;
        let cases = [(1.5f32, false, true), (1.5, true, true), (2.4, false, true), (1.5, false, false)];
        for (k, &(ior, thin, outside)) in cases.iter().enumerate() {
            let b = glass(ior, thin);
            let wo = Vec3A::new(0.8, 0.0, if outside { 0.6 } else { -0.6 }).normalize();
            let e = if thin || outside { ior } else { 1.0 / ior };
            let fr = fr_dielectric(wo.z.abs(), e) as f64;
            chi2_discrete(&format!("glass lobes ior {ior} thin {thin}"), &[fr, 1.0 - fr], 50_000, k as u64, cases.len(), |s| {
                let smp = b.sample(wo, s.next_f32(), [0.5, 0.5], Mode::Radiance)?;
                Some(if smp.lobe == Lobe::Reflect { 0 } else { 1 })
            })
            .unwrap_or_else(|e| panic!("{e}"));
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
        assert_eq!(t.eta, 1.5, "the scaling's η is reported, so roulette can undo it");
        let out = b.sample(t.wi, 0.999, [0.5; 2], Mode::Radiance).unwrap();
        assert_eq!((out.lobe, out.eta), (Lobe::Transmit, 1.0 / 1.5), "leaving the glass: η = 1/1.5");
        assert!((out.weight.r * t.weight.r - 1.0).abs() < 1e-5, "in and out: the scalings cancel");
        assert_eq!(b.sample(t.wi, 0.999, [0.5; 2], Mode::Importance).unwrap().eta, 1.0, "importance is not scaled");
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
