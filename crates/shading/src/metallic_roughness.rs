//! The glTF 2.0 metallic-roughness material as a mixture of the three
//! BSDFs of this crate (spec appendix B, "material = mix(dielectric_brdf,
//! metal_brdf, metallic)", and KHR_materials_transmission's mix of the
//! diffuse base with the transmission):
//!
//!   f = m·conductor + (1 − m)(1 − t)·plastic + (1 − m)·t·rough_dielectric.
//!
//! The last two share the specular reflection layer, so this equals the
//! spec's fresnel_mix(layer = GGX BRDF, base = mix(diffuse, BTDF, t)) up to
//! the Fresnel factor: the transmissive part uses the exact dielectric
//! Fresnel (needed for total internal reflection inside a solid), the
//! opaque part glTF's Schlick. `KHR_materials_specular` applies to the
//! opaque part only.
//!
//! Sampling picks a component with probability equal to its weight, so
//! the mixture pdf is Σ wₖ pdfₖ and a non-delta sample's weight is
//! f·cos/pdf of the whole mixture (one-sample MIS over the components); a
//! delta sample keeps its component's ρ/P (the components' delta lobes are
//! summed by [`MetallicRoughness::delta`]).

use crate::bsdf::{Lobe, Mode};
use crate::conductor::Conductor;
use crate::local::LocalSample;
use crate::microfacet::Ggx;
use crate::plastic::Plastic;
use crate::rough_dielectric::RoughDielectric;
use sweep_math::{Rgb, Vec3A};
use sweep_scene::Pbr;

#[derive(Clone, Copy, Debug)]
pub struct MetallicRoughness {
    conductor: Conductor,
    plastic: Plastic,
    dielectric: RoughDielectric,
    /// Component weights (conductor, plastic, dielectric), summing to 1.
    w: [f32; 3],
}

fn unit(x: f32) -> f32 {
    if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

impl MetallicRoughness {
    /// The relative index η whose 1/η² radiance scaling a transmission
    /// sample carries (1 for a thin sheet, which does not scale).
    pub fn transmission_eta(&self, entering: bool) -> f32 {
        if self.dielectric.thin { 1.0 } else { self.dielectric.eta(entering) }
    }

    pub fn new(p: &Pbr) -> Self {
        let ggx = Ggx::from_roughness(p.roughness);
        let (m, t) = (unit(p.metallic), unit(p.transmission));
        // KHR_materials_ior allows ior = 0 (F₀ = 1: the specular-glossiness
        // conversion) for the reflective layer; an interface that refracts
        // needs ior > 0.
        let layer_ior = if p.ior.is_finite() && p.ior >= 0.0 {
            p.ior
        } else {
            1.5
        };
        let ior = if p.ior.is_finite() && p.ior > 0.0 {
            p.ior
        } else {
            1.5
        };
        let mut plastic = Plastic::new(p.base_color, layer_ior, unit(p.specular), p.specular_color, ggx, p.layering);
        plastic.multiscatter = p.multiscatter;
        MetallicRoughness {
            conductor: Conductor {
                f0: p.base_color,
                ggx,
                multiscatter: p.multiscatter,
            },
            plastic,
            dielectric: RoughDielectric {
                ior,
                tint: p.base_color,
                thin: p.thin,
                ggx,
            },
            w: [m, (1.0 - m) * (1.0 - t), (1.0 - m) * t],
        }
    }

    /// Every lobe with weight is a delta lobe.
    pub fn is_delta(&self) -> bool {
        let smooth = self.conductor.ggx.is_smooth();
        (self.w[0] == 0.0 || smooth)
            && self.w[1] == 0.0
            && (self.w[2] == 0.0 || self.dielectric.is_delta())
    }

    pub fn eval(&self, wo: Vec3A, wi: Vec3A, entering: bool, mode: Mode) -> Rgb {
        let mut v = Rgb::BLACK;
        if self.w[0] > 0.0 {
            v += self.conductor.eval(wo, wi) * self.w[0];
        }
        if self.w[1] > 0.0 {
            v += self.plastic.eval(wo, wi) * self.w[1];
        }
        if self.w[2] > 0.0 {
            v += self.dielectric.eval(wo, wi, entering, mode) * self.w[2];
        }
        v
    }

    pub fn pdf(&self, wo: Vec3A, wi: Vec3A, entering: bool) -> f32 {
        let mut p = 0.0;
        if self.w[0] > 0.0 {
            p += self.w[0] * self.conductor.pdf(wo, wi);
        }
        if self.w[1] > 0.0 {
            p += self.w[1] * self.plastic.pdf(wo, wi);
        }
        if self.w[2] > 0.0 {
            p += self.w[2] * self.dielectric.pdf(wo, wi, entering);
        }
        p
    }

    pub fn sample(
        &self,
        wo: Vec3A,
        u_lobe: f32,
        u: [f32; 2],
        entering: bool,
        mode: Mode,
    ) -> Option<LocalSample> {
        // Pick a component and rescale u_lobe to [0,1) within it, so the
        // component can reuse it for its own lobe choice.
        let (mut k, mut lo) = (2usize, self.w[0] + self.w[1]);
        if u_lobe < self.w[0] {
            (k, lo) = (0, 0.0);
        } else if u_lobe < self.w[0] + self.w[1] {
            (k, lo) = (1, self.w[0]);
        }
        if self.w[k] <= 0.0 {
            return None;
        }
        let ul = ((u_lobe - lo) / self.w[k]).clamp(0.0, 1.0 - f32::EPSILON);
        let s = match k {
            0 => self.conductor.sample(wo, u),
            1 => self.plastic.sample(wo, ul, u),
            _ => self.dielectric.sample(wo, ul, u, entering, mode),
        }?;
        if s.delta {
            return Some(LocalSample {
                pdf: s.pdf * self.w[k],
                ..s
            });
        }
        if self.w[k] == 1.0 {
            return Some(s);
        }
        let pdf = self.pdf(wo, s.wi, entering);
        if !(pdf > 0.0 && pdf.is_finite()) {
            return None;
        }
        Some(LocalSample {
            weight: self.eval(wo, s.wi, entering, mode) / pdf,
            pdf,
            ..s
        })
    }

    /// The mixture's delta lobe `lobe` re-traced: direction, ρ = Σ wₖρₖ and
    /// its total selection probability Σ wₖPₖ (the mirror directions of the
    /// components coincide).
    pub fn delta(
        &self,
        wo: Vec3A,
        lobe: Lobe,
        entering: bool,
        mode: Mode,
    ) -> Option<(Vec3A, Rgb, f32)> {
        let parts = [
            (self.w[0] > 0.0)
                .then(|| self.conductor.delta(wo, lobe))
                .flatten(),
            (self.w[1] > 0.0)
                .then(|| self.plastic.delta(wo, lobe))
                .flatten(),
            (self.w[2] > 0.0)
                .then(|| self.dielectric.delta(wo, lobe, entering, mode))
                .flatten(),
        ];
        let mut out: Option<(Vec3A, Rgb, f32)> = None;
        for (k, part) in parts.into_iter().enumerate() {
            if let Some((wi, rho, p)) = part {
                let (_, r0, p0) = out.unwrap_or((wi, Rgb::BLACK, 0.0));
                out = Some((wi, r0 + rho * self.w[k], p0 + p * self.w[k]));
            }
        }
        out.filter(|o| o.2 > 0.0)
    }
}
