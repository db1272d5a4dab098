//! The glTF metal BRDF (spec appendix B, "metal_brdf"): a GGX conductor
//! with F₀ = base colour and Schlick's Fresnel,
//! f = F(ωo·h)·D(h)·G₂(ωo, ωi) / (4 cos θo cos θi), sampled by visible
//! normals (the weight is then F·G₂/G₁(ωo), Heitz 2018 §3).
//!
//! Energy: single scattering unless `multiscatter` (docs/method.md,
//! "Materials"): a rough white conductor loses the energy of
//! inter-reflections between microfacets (measured by the furnace test;
//! ~1% at roughness 0.3, ~15–40% at roughness 1 depending on the angle).
//! With `multiscatter` the lobe is scaled per channel by ggx_energy.rs's
//! factor of ωo, as Cycles' Multiscatter GGX does, and a white conductor
//! reflects 1. α < SMOOTH_ALPHA is a perfect mirror weighted by F(cos θo)
//! either way.
//!
//! Local frame: z = shading normal on the side of ωo (ωo.z > 0).

use crate::bsdf::Lobe;
use crate::ggx_energy::compensation;
use crate::local::LocalSample;
use crate::microfacet::{Ggx, reflect, schlick};
use sweep_math::{Rgb, Vec3A};

#[derive(Clone, Copy, Debug)]
pub struct Conductor {
    pub f0: Rgb,
    pub ggx: Ggx,
    /// Multiple-scattering compensation (module docs).
    pub multiscatter: bool,
}

impl Conductor {
    /// The per-channel compensation factor for this ωo (1 without it).
    fn energy(&self, wo: Vec3A) -> Rgb {
        if !self.multiscatter {
            return Rgb::WHITE;
        }
        let r = self.ggx.alpha.sqrt();
        Rgb::new(compensation(self.f0.r, wo.z, r), compensation(self.f0.g, wo.z, r), compensation(self.f0.b, wo.z, r))
    }

    /// f·cos θi (zero for the delta mirror and below the surface).
    pub fn eval(&self, wo: Vec3A, wi: Vec3A) -> Rgb {
        if self.ggx.is_smooth() || wo.z <= 0.0 || wi.z <= 0.0 {
            return Rgb::BLACK;
        }
        let h = (wo + wi).normalize();
        schlick(self.f0, wo.dot(h)) * self.energy(wo) * (self.ggx.d(h) * self.ggx.g2(wo, wi) / (4.0 * wo.z))
    }

    /// Solid-angle pdf of [`Self::sample`]: D_ωo(h)/(4 ωo·h).
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        if self.ggx.is_smooth() || wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        let h = (wo + wi).normalize();
        self.ggx.d_visible(wo, h) / (4.0 * wo.dot(h))
    }

    pub fn sample(&self, wo: Vec3A, u: [f32; 2]) -> Option<LocalSample> {
        if wo.z <= 0.0 {
            return None;
        }
        if self.ggx.is_smooth() {
            let wi = Vec3A::new(-wo.x, -wo.y, wo.z);
            return Some(LocalSample {
                wi,
                weight: schlick(self.f0, wo.z),
                pdf: 1.0,
                lobe: Lobe::Reflect,
                delta: true,
            });
        }
        let m = self.ggx.sample_visible(wo, u);
        let wi = reflect(wo, m);
        let c = wo.dot(m);
        if wi.z <= 0.0 || c <= 0.0 {
            return None;
        }
        let pdf = self.ggx.d_visible(wo, m) / (4.0 * c);
        if !(pdf > 0.0 && pdf.is_finite()) {
            return None;
        }
        let weight = schlick(self.f0, c) * self.energy(wo) * (self.ggx.g2(wo, wi) / self.ggx.g1(wo));
        Some(LocalSample {
            wi,
            weight,
            pdf,
            lobe: Lobe::Reflect,
            delta: false,
        })
    }

    /// The delta mirror's direction, weight ρ = F(cos θo) and probability 1.
    pub fn delta(&self, wo: Vec3A, lobe: Lobe) -> Option<(Vec3A, Rgb, f32)> {
        (self.ggx.is_smooth() && lobe == Lobe::Reflect && wo.z > 0.0)
            .then(|| (Vec3A::new(-wo.x, -wo.y, wo.z), schlick(self.f0, wo.z), 1.0))
    }
}
