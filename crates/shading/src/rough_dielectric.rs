//! Rough dielectric interface (glTF `KHR_materials_transmission` with
//! `KHR_materials_ior`, `_volume`): GGX reflection and transmission after
//! Walter et al. 2007, "Microfacet models for refraction through rough
//! surfaces" — reflection f_r = F·D·G₂/(4|cos θo cos θi|) (eq. 20) and
//! transmission through the generalised half vector h ∝ −(ωo + η ωi) (eq. 16),
//!
//!   f_t = |ωi·h||ωo·h|·(1 − F)·D(h)·G₂ / (|cos θi||cos θo|·(ωo·h + η ωi·h)²)
//!
//! (eq. 21 for radiance arriving from ωi with η = η_i/η_o, the relative index
//! of ωi's side over ωo's). F is the exact unpolarised dielectric Fresnel
//! factor (`fresnel.rs`), not glTF's Schlick: from inside a solid, Schlick
//! has no total internal reflection. The transmission is tinted by the base
//! colour (the glTF spec's specular_btdf × baseColor).
//!
//! Sampling picks a visible normal m (Heitz 2018), then reflection with
//! probability F(ωo·m), else refraction about m; pdf_r = F·D_ωo(h)/(4 ωo·h),
//! pdf_t = (1 − F)·D_ωo(h)·η²|ωi·h|/(ωo·h + η ωi·h)² (Walter eq. 17). The
//! weight is then G₂/G₁(ωo) (× 1/η² for radiance), as for the smooth glass
//! of `bsdf.rs`. Generalised reciprocity: f(ωi, ωo) = η²·f(ωo, ωi).
//!
//! Thin-walled (no volume): a sheet whose two faces are parallel, so the
//! transmitted lobe is the reflected lobe mirrored through the surface
//! plane, weighted (1 − F)·tint, no bending, no η² — the roughness-0 limit is
//! the existing thin glass (ωi = −ωo).
//!
//! Limits: α < SMOOTH_ALPHA → the delta lobes of smooth glass; η = 1 (index
//! matched, |η − 1| < 1e-4) → the identity transmission ωi = −ωo for any
//! roughness (there is no interface to scatter), so no 0/0 in h.
//! No multiple-scattering compensation (see conductor.rs).

use crate::bsdf::{Lobe, Mode};
use crate::fresnel::fr_dielectric;
use crate::local::LocalSample;
use crate::microfacet::{Ggx, reflect};
use sweep_math::{Rgb, Vec3A};

#[derive(Clone, Copy, Debug)]
pub struct RoughDielectric {
    pub ior: f32,
    pub tint: Rgb,
    pub thin: bool,
    pub ggx: Ggx,
}

impl RoughDielectric {
    /// Relative index across the interface for ωo on the outside (entering)
    /// or the inside; thin sheets are entered from either side.
    pub fn eta(&self, entering: bool) -> f32 {
        if self.thin || entering {
            self.ior
        } else {
            1.0 / self.ior
        }
    }

    /// Index matched: no interface at all.
    pub fn is_identity(&self) -> bool {
        (self.ior - 1.0).abs() < 1e-4
    }

    pub fn is_delta(&self) -> bool {
        self.ggx.is_smooth() || self.is_identity()
    }

    fn scale(e: f32, mode: Mode) -> f32 {
        if mode == Mode::Radiance {
            1.0 / (e * e)
        } else {
            1.0
        }
    }

    /// The generalised half vector of a transmission pair on the side of
    /// +z, with ωo·h and ωi·h; None unless ωo·h > 0 > ωi·h.
    fn half_t(wo: Vec3A, wi: Vec3A, e: f32) -> Option<(Vec3A, f32, f32)> {
        let mut h = -(wo + wi * e);
        if h.z < 0.0 {
            h = -h;
        }
        let h = h.try_normalize()?;
        let (co, ci) = (wo.dot(h), wi.dot(h));
        (h.z > 0.0 && co > 0.0 && ci < 0.0).then_some((h, co, ci))
    }

    /// f·|cos θi| of the non-delta lobes (ωo.z > 0).
    pub fn eval(&self, wo: Vec3A, wi: Vec3A, entering: bool, mode: Mode) -> Rgb {
        if self.is_delta() || wo.z <= 0.0 || wi.z == 0.0 {
            return Rgb::BLACK;
        }
        let e = self.eta(entering);
        let g = &self.ggx;
        if wi.z > 0.0 {
            let h = (wo + wi).normalize();
            let f = fr_dielectric(wo.dot(h), e);
            return Rgb::splat(f * g.d(h) * g.g2(wo, wi) / (4.0 * wo.z));
        }
        if self.thin {
            let wr = Vec3A::new(wi.x, wi.y, -wi.z);
            let h = (wo + wr).normalize();
            let f = fr_dielectric(wo.dot(h), e);
            return self.tint * ((1.0 - f) * g.d(h) * g.g2(wo, wr) / (4.0 * wo.z));
        }
        let Some((h, co, ci)) = Self::half_t(wo, wi, e) else {
            return Rgb::BLACK;
        };
        let f = fr_dielectric(co, e);
        let den = co + e * ci;
        let v = (1.0 - f) * g.d(h) * g.g2(wo, wi) * co * (-ci) / (wo.z * den * den);
        // Walter's f_t is for radiance (η_o² = 1 on ωo's side); importance
        // is the adjoint f(ωi, ωo) = η²·f(ωo, ωi).
        self.tint * (v * e * e * Self::scale(e, mode))
    }

    /// Solid-angle pdf of [`Self::sample`] for its non-delta lobes.
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A, entering: bool) -> f32 {
        if self.is_delta() || wo.z <= 0.0 || wi.z == 0.0 {
            return 0.0;
        }
        let e = self.eta(entering);
        let g = &self.ggx;
        if wi.z > 0.0 || self.thin {
            let wr = Vec3A::new(wi.x, wi.y, wi.z.abs());
            let h = (wo + wr).normalize();
            let c = wo.dot(h);
            let f = fr_dielectric(c, e);
            let p = if wi.z > 0.0 { f } else { 1.0 - f };
            return p * g.d_visible(wo, h) / (4.0 * c);
        }
        let Some((h, co, ci)) = Self::half_t(wo, wi, e) else {
            return 0.0;
        };
        let f = fr_dielectric(co, e);
        let den = co + e * ci;
        (1.0 - f) * g.d_visible(wo, h) * e * e * (-ci) / (den * den)
    }

    pub fn sample(
        &self,
        wo: Vec3A,
        u_lobe: f32,
        u: [f32; 2],
        entering: bool,
        mode: Mode,
    ) -> Option<LocalSample> {
        if wo.z <= 0.0 {
            return None;
        }
        if self.is_identity() {
            return Some(LocalSample {
                wi: -wo,
                weight: self.tint,
                pdf: 1.0,
                lobe: Lobe::Transmit,
                delta: true,
            });
        }
        let e = self.eta(entering);
        let delta = self.ggx.is_smooth();
        let m = if delta {
            Vec3A::Z
        } else {
            self.ggx.sample_visible(wo, u)
        };
        let c = wo.dot(m);
        if c <= 0.0 {
            return None;
        }
        let f = fr_dielectric(c, e);
        let g = &self.ggx;
        if u_lobe < f {
            let wi = reflect(wo, m);
            if wi.z <= 0.0 {
                return None;
            }
            if delta {
                return Some(LocalSample {
                    wi,
                    weight: Rgb::WHITE,
                    pdf: f,
                    lobe: Lobe::Reflect,
                    delta: true,
                });
            }
            let pdf = f * g.d_visible(wo, m) / (4.0 * c);
            let weight = Rgb::splat(g.g2(wo, wi) / g.g1(wo));
            return (pdf > 0.0 && pdf.is_finite()).then_some(LocalSample {
                wi,
                weight,
                pdf,
                lobe: Lobe::Reflect,
                delta: false,
            });
        }
        if self.thin {
            let wr = reflect(wo, m);
            if wr.z <= 0.0 {
                return None;
            }
            let wi = Vec3A::new(wr.x, wr.y, -wr.z);
            if delta {
                return Some(LocalSample {
                    wi,
                    weight: self.tint,
                    pdf: 1.0 - f,
                    lobe: Lobe::Transmit,
                    delta: true,
                });
            }
            let pdf = (1.0 - f) * g.d_visible(wo, m) / (4.0 * c);
            let weight = self.tint * (g.g2(wo, wr) / g.g1(wo));
            return (pdf > 0.0 && pdf.is_finite()).then_some(LocalSample {
                wi,
                weight,
                pdf,
                lobe: Lobe::Transmit,
                delta: false,
            });
        }
        // Snell about m; f < 1 here, so no total internal reflection.
        let sin2_t = (1.0 - c * c) / (e * e);
        if sin2_t >= 1.0 {
            return None;
        }
        let cos_t = (1.0 - sin2_t).sqrt();
        let wi = (-wo / e + m * (c / e - cos_t)).normalize();
        if wi.z >= 0.0 {
            return None;
        }
        let weight_scale = Self::scale(e, mode);
        if delta {
            return Some(LocalSample {
                wi,
                weight: self.tint * weight_scale,
                pdf: 1.0 - f,
                lobe: Lobe::Transmit,
                delta: true,
            });
        }
        let ci = wi.dot(m);
        let den = c + e * ci;
        let pdf = (1.0 - f) * g.d_visible(wo, m) * e * e * (-ci) / (den * den);
        let weight = self.tint * (g.g2(wo, wi) / g.g1(wo) * weight_scale);
        (pdf > 0.0 && pdf.is_finite() && ci < 0.0).then_some(LocalSample {
            wi,
            weight,
            pdf,
            lobe: Lobe::Transmit,
            delta: false,
        })
    }

    /// A delta lobe re-traced: direction, ρ (the lobe's own weight) and its
    /// selection probability.
    pub fn delta(
        &self,
        wo: Vec3A,
        lobe: Lobe,
        entering: bool,
        mode: Mode,
    ) -> Option<(Vec3A, Rgb, f32)> {
        if !self.is_delta() || wo.z <= 0.0 {
            return None;
        }
        if self.is_identity() {
            return (lobe == Lobe::Transmit).then_some((-wo, self.tint, 1.0));
        }
        let u = if lobe == Lobe::Reflect {
            0.0
        } else {
            1.0 - f32::EPSILON
        };
        let s = self.sample(wo, u, [0.5, 0.5], entering, mode)?;
        (s.lobe == lobe).then(|| (s.wi, s.weight * s.pdf, s.pdf))
    }
}
