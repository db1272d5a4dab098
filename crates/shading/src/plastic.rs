//! The glTF dielectric BRDF (spec appendix B, "dielectric_brdf", with
//! `KHR_materials_specular`): a GGX specular layer over a Lambertian base.
//! The layer is the spec's, s·F(ωo·h)·D(h)G₂/(4 cos θo cos θi) with
//! F(x) = F₀ + (1 − F₀)(1 − x)⁵, F₀ = min(((1 − ior)/(1 + ior))²·specularColor, 1)
//! and s = specularFactor (KHR_materials_specular, "Implementation").
//!
//! The base is where we depart from the letter of the spec. Its
//! fresnel_mix weights the base by 1 − s·max F(ωo·h), which is not energy
//! conserving: at roughness 0 a white plastic seen at 60° reflects 2.5%
//! more than it receives (the mirror takes F(cos θo), the base loses only
//! F(ωo·h) ≤ F(cos θo); measured by the furnace test). Two couplings are
//! offered ([`Layering`], `--layering`; F̂ = max over channels, Schlick
//! being monotone in F₀ so F̂ is Schlick of max F₀):
//!
//! - **Cycles** (the default), as Blender's Principled BSDF weights its
//!   base: one minus the layer's albedo seen from ωo, whatever ωi,
//!
//!     f_base = c/π · (1 − s·Ê(cos θo)),   Ê = F̂₀ + (1 − F̂₀)·S(cos θo, r)
//!
//!   (layer_albedo.rs: S is the Schlick weight averaged over the normals
//!   visible from ωo; Ê = F̂(cos θo) for a smooth layer). Not reciprocal:
//!   f(ωo, ωi) ≠ f(ωi, ωo). Every integrator here evaluates f with ωo
//!   toward the eye (pt's NEE and MIS, and PMC-ER's path contribution
//!   `sweep_core::path::vertex_color`, which the perturbations re-evaluate),
//!   so that is the BRDF rendered. A white base under a smooth layer has
//!   albedo s·F(θo) + (1 − s·F(θo)) = 1; under a rough one less (the
//!   layer's masking loss is not given to the base, as in Cycles with its
//!   single-scattering GGX).
//! - **Reciprocal**, Kelemen & Szirmay-Kalos 2001 (and Ashikhmin & Shirley
//!   2000) with the macro-surface cosines,
//!
//!     f_base = c/π · (1 − s·F̂(cos θo))(1 − s·F̂(cos θi)) / (1 − s·F̂_avg),
//!
//!   F̂_avg = 2∫F̂(μ)μ dμ = F̂₀ + (1 − F̂₀)/21 (∫(1−μ)⁵μ dμ = 1/42).
//!   Symmetric; a white base under a smooth layer again has albedo exactly
//!   1. Light arriving at a grazing angle reaches the base less than in
//!   Cycles (12–17% darker per block on the Blender comparison's box).
//!
//! With `multiscatter` (`--multiscatter`, off by default) the layer's lobe
//! is compensated as Cycles' Multiscatter GGX does it (ggx_energy.rs):
//! × k(μo) = 1 + F_ms(1 − E)/E, and Cycles then scales the layer's closure
//! weight by d = E·k (its "darkening"; the lobe keeps the net factor k),
//! which also scales the albedo estimate its base is weighted by, so the
//! `cycles` base becomes c/π·(1 − s·d(μo)·Ê(μo)) — a little brighter
//! (d < 1 for a dielectric's small F). The `reciprocal` base is left as
//! it is. The smooth layer's mirror is not compensated (E = 1).
//!
//! Sampling is one-sample MIS of the two lobes: the specular lobe by visible
//! normals with probability P_s ∝ s·max F(cos θo) against the diffuse
//! lobe's (1 − s·max F(cos θo))·max(c), the cosine lobe otherwise; the pdf
//! is the mixture, so every sample's weight is f·cos/pdf of the whole BRDF
//! (whichever base weighting). With α < SMOOTH_ALPHA the specular layer is
//! a delta mirror of weight s·F(cos θo) beside the diffuse lobe (a material
//! with both an "S" and a "D" lobe).

use crate::bsdf::Lobe;
use crate::ggx_energy::{self, compensation};
use crate::layer_albedo::layer_albedo;
use crate::local::LocalSample;
use crate::microfacet::{Ggx, reflect, schlick};
use std::f32::consts::FRAC_1_PI;
use sweep_math::{Rgb, Vec3A};
use sweep_sampling::warp;
use sweep_scene::Layering;

#[derive(Clone, Copy, Debug)]
pub struct Plastic {
    pub base: Rgb,
    /// Clamped F₀ (before the specular factor).
    pub f0: Rgb,
    /// specularFactor s.
    pub specular: f32,
    pub ggx: Ggx,
    /// How the base is weighted under the layer (module docs).
    pub layering: Layering,
    /// Cycles' Multiscatter GGX on the layer (module docs, ggx_energy.rs).
    pub multiscatter: bool,
}

impl Plastic {
    pub fn new(base: Rgb, ior: f32, specular: f32, specular_color: Rgb, ggx: Ggx, layering: Layering) -> Self {
        let r = (1.0 - ior) / (1.0 + ior);
        let r0 = if r.is_finite() { r * r } else { 1.0 };
        let f0 = Rgb::new(
            (r0 * specular_color.r).clamp(0.0, 1.0),
            (r0 * specular_color.g).clamp(0.0, 1.0),
            (r0 * specular_color.b).clamp(0.0, 1.0),
        );
        Plastic {
            base,
            f0,
            specular: specular.clamp(0.0, 1.0),
            ggx,
            layering,
            multiscatter: false,
        }
    }

    /// Probability of sampling the specular lobe for this ωo.
    fn spec_prob(&self, wo: Vec3A) -> f32 {
        let s = self.specular * schlick(self.f0, wo.z).max_component();
        let d = (1.0 - s) * self.base.max_component();
        if d <= 0.0 {
            if s > 0.0 { 1.0 } else { 0.0 }
        } else if s <= 0.0 {
            0.0
        } else {
            (s / (s + d)).clamp(0.05, 0.95)
        }
    }

    /// Diffuse term · cos θi (the coupled base of the header).
    fn diffuse(&self, wo: Vec3A, wi: Vec3A) -> Rgb {
        let f0 = self.f0.max_component();
        let w = match self.layering {
            Layering::Cycles => (1.0 - self.specular * self.darkening(f0, wo.z) * self.layer_albedo(f0, wo.z)).max(0.0),
            Layering::Reciprocal => {
                let sf = |c: f32| self.specular * (f0 + (1.0 - f0) * (1.0 - c.min(1.0)).powi(5));
                let norm = 1.0 - self.specular * (f0 + (1.0 - f0) / 21.0);
                if norm <= 0.0 {
                    return Rgb::BLACK;
                }
                (1.0 - sf(wo.z)).max(0.0) * (1.0 - sf(wi.z)).max(0.0) / norm
            }
        };
        self.base * (w * wi.z * FRAC_1_PI)
    }

    /// Ê(cos θo) for a scalar F₀: the smooth layer's mirror weight F(cos θo),
    /// else the table of layer_albedo.rs at r = √α.
    fn layer_albedo(&self, f0: f32, mu: f32) -> f32 {
        if self.ggx.is_smooth() {
            f0 + (1.0 - f0) * (1.0 - mu.clamp(0.0, 1.0)).powi(5)
        } else {
            layer_albedo(f0, mu, self.ggx.alpha.sqrt())
        }
    }

    /// Multiscatter GGX's factor of the layer's lobe for ωo, per channel
    /// (1 without it or for a smooth layer).
    fn energy(&self, wo: Vec3A) -> Rgb {
        if !self.multiscatter || self.ggx.is_smooth() {
            return Rgb::WHITE;
        }
        let r = self.ggx.alpha.sqrt();
        let k = |f0: f32| compensation(f0, wo.z, r);
        Rgb::new(k(self.f0.r), k(self.f0.g), k(self.f0.b))
    }

    /// The weight d = E·k = E + F_ms(1 − E) by which Cycles' Multiscatter
    /// GGX scales the layer's closure weight, and so the albedo estimate the
    /// base is weighted by (1 without it).
    fn darkening(&self, f0: f32, mu: f32) -> f32 {
        if !self.multiscatter || self.ggx.is_smooth() {
            return 1.0;
        }
        let r = self.ggx.alpha.sqrt();
        ggx_energy::albedo(mu, r) * compensation(f0, mu, r)
    }

    /// f·cos θi of the non-delta lobes.
    pub fn eval(&self, wo: Vec3A, wi: Vec3A) -> Rgb {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return Rgb::BLACK;
        }
        let mut v = self.diffuse(wo, wi);
        if !self.ggx.is_smooth() {
            let h = (wo + wi).normalize();
            v += schlick(self.f0, wo.dot(h)) * self.energy(wo)
                * (self.specular * self.ggx.d(h) * self.ggx.g2(wo, wi) / (4.0 * wo.z));
        }
        v
    }

    /// Solid-angle pdf of the non-delta part of [`Self::sample`].
    pub fn pdf(&self, wo: Vec3A, wi: Vec3A) -> f32 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        let ps = self.spec_prob(wo);
        let mut p = (1.0 - ps) * warp::cosine_hemisphere_pdf(wi.z);
        if !self.ggx.is_smooth() && ps > 0.0 {
            let h = (wo + wi).normalize();
            p += ps * self.ggx.d_visible(wo, h) / (4.0 * wo.dot(h));
        }
        p
    }

    pub fn sample(&self, wo: Vec3A, u_lobe: f32, u: [f32; 2]) -> Option<LocalSample> {
        if wo.z <= 0.0 {
            return None;
        }
        let ps = self.spec_prob(wo);
        let (wi, lobe) = if u_lobe < ps {
            if self.ggx.is_smooth() {
                let wi = Vec3A::new(-wo.x, -wo.y, wo.z);
                let rho = schlick(self.f0, wo.z) * self.specular;
                return Some(LocalSample {
                    wi,
                    weight: rho / ps,
                    pdf: ps,
                    lobe: Lobe::Reflect,
                    delta: true,
                });
            }
            (reflect(wo, self.ggx.sample_visible(wo, u)), Lobe::Reflect)
        } else {
            (warp::cosine_hemisphere(u), Lobe::Diffuse)
        };
        if wi.z <= 0.0 {
            return None;
        }
        let pdf = self.pdf(wo, wi);
        if !(pdf > 0.0 && pdf.is_finite()) {
            return None;
        }
        Some(LocalSample {
            wi,
            weight: self.eval(wo, wi) / pdf,
            pdf,
            lobe,
            delta: false,
        })
    }

    /// The smooth layer's mirror: direction, ρ = s·F(cos θo), probability.
    pub fn delta(&self, wo: Vec3A, lobe: Lobe) -> Option<(Vec3A, Rgb, f32)> {
        (self.ggx.is_smooth() && lobe == Lobe::Reflect && wo.z > 0.0).then(|| {
            (
                Vec3A::new(-wo.x, -wo.y, wo.z),
                schlick(self.f0, wo.z) * self.specular,
                self.spec_prob(wo),
            )
        })
    }
}
