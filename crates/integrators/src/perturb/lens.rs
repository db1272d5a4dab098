//! The lens perturbation (Veach 1997 §11.4.2; Mitsuba 0.6 `mut_lens.cpp`;
//! algorithm.md §7.1).
//!
//! Applies to paths E S* D X … (X connectable: D or L) and E S* L. The image
//! point moves by a symmetric offset (log-uniform radius in [r1, r2] px,
//! uniform angle); the eye's specular chain is re-traced with the same lobes
//! to a new first connectable vertex, which is linked to the unchanged X.
//!
//! Measure: image plane × area of the untouched vertices. In it the proposal
//! is symmetric and f is the path tracer's own integrand,
//! Φ = lum(colour) · |n_s·ω| |n_g'·ω| / r² over the re-linked edge
//! (all other factors are unchanged, or constant, like 1/π). When the edge
//! ends on a point or spot light, that light is a fixed point with no area
//! measure: Φ = lum(colour) · |n_s·ω| / r², the colour holding I(ω). Paths
//! ending on a directional light are rejected (`Reject::DirectionalLight`).

use sweep_core::task::PathCounters;
use super::{Perturbation, Proposal, Reject, acceptance_ratio, chain, log_uniform};
use sweep_core::path::{Path, Vertex, VertexKind};
use sweep_core::world::{FrameViews, WindowView};
use sweep_sampling::Stream;

/// The lens perturbation with its radius range on the image plane.
pub struct Lens {
    /// Largest image-plane offset, pixels.
    pub r2: f32,
    /// Smallest, pixels.
    pub r1: f32,
}

impl Lens {
    /// Offsets up to `radius_px` pixels (the smallest is 0.1 px, or half the largest).
    pub fn new(radius_px: f32) -> Self {
        Lens { r2: radius_px, r1: 0.1f32.min(radius_px * 0.5) }
    }

    /// The index of the first connectable vertex, if the path is of a shape
    /// this perturbation handles.
    fn anchor(x: &Path) -> Option<usize> {
        let c = x.first_connectable()?;
        match x.v[c].kind {
            VertexKind::Light => Some(c),
            VertexKind::Diffuse => {
                let next = x.v.get(c + 1)?;
                (!next.is_specular()).then_some(c)
            }
            _ => None,
        }
    }

    /// Φ of a path whose anchor is `c`.
    pub fn phi(view: &WindowView<'_>, z: &Path, c: usize) -> f32 {
        let lum = z.color(&view.world.scene).luminance();
        if z.v[c].kind == VertexKind::Light {
            return lum;
        }
        let Some((cos_a, cos_b, r2)) = super::edge_terms(&z.v[c], &z.v[c + 1]) else { return 0.0 };
        lum * cos_a * cos_b / r2
    }

    /// The deterministic part of the move: re-trace X through image point `u`.
    pub fn perturb_to(&self, view: &WindowView<'_>, x: &Path, u: [f32; 2], rc: &mut PathCounters) -> Result<Path, Reject> {
        let c = Self::anchor(x).ok_or(Reject::NotApplicable)?;
        let cam = &view.world.camera;
        if !(u[0] >= 0.0 && u[1] >= 0.0 && u[0] < cam.width as f32 && u[1] < cam.height as f32) {
            return Err(Reject::OffFilm);
        }
        let ray = cam.ray(u[0], u[1], x.time);
        let eye = Vertex::eye(ray.o);
        let (spec, sp, _) = chain::retrace(view, &eye, ray.d, x.time, &x.v[1..c], rc)?;
        let scene = &*view.world.scene;
        let mat = scene.material_of(sp.instance);
        let kind = x.v[c].kind;
        if scene.material_at(sp.instance, sp.prim, sp.b1, sp.b2).is_specular() || (kind == VertexKind::Light && !mat.is_emissive()) {
            return Err(Reject::ConfigChange);
        }
        let yc = Vertex::on_surface(kind, &sp);
        let mut v = Vec::with_capacity(x.v.len());
        v.push(eye);
        v.extend(spec);
        v.push(yc);
        if kind == VertexKind::Diffuse {
            if !chain::visible(view, &yc, &x.v[c + 1], x.time, rc) {
                return Err(Reject::Occluded);
            }
            v.extend_from_slice(&x.v[c + 1..]);
        }
        Ok(Path { v, pixel: u, time: x.time, frame: x.frame })
    }
}

impl Perturbation for Lens {
    fn name(&self) -> String {
        format!("lens_{}px", self.r2)
    }
    fn applies(&self, x: &Path) -> bool {
        Self::anchor(x).is_some()
    }
    fn propose(&self, sv: &FrameViews<'_>, x: &Path, rng: &mut Stream, rc: &mut PathCounters) -> Result<Proposal, Reject> {
        let view = sv.at(x.time);
        let c = Self::anchor(x).ok_or(Reject::NotApplicable)?;
        if super::ends_on_directional(sv, x) {
            return Err(Reject::DirectionalLight);
        }
        let r = log_uniform(self.r1, self.r2, rng.next_f32());
        let phi = std::f32::consts::TAU * rng.next_f32();
        let u = [x.pixel[0] + r * phi.cos(), x.pixel[1] + r * phi.sin()];
        let y = self.perturb_to(view, x, u, rc)?;
        let r = acceptance_ratio(Self::phi(view, x, c), Self::phi(view, &y, c))?;
        Ok(Proposal::new(y, r))
    }
}
