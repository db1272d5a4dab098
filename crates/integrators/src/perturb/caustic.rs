//! The caustic perturbation (Veach 1997 §11.4.3; Mitsuba 0.6
//! `mut_caustic.cpp`; algorithm.md §7.2).
//!
//! Applies to paths E D S+ X … with X connectable (D or L): a diffuse point
//! seen directly, lit through a specular chain. The direction leaving X
//! toward the chain turns by θ (log-uniform in [θ1, θ2], uniform azimuth);
//! the chain is re-traced from X with the same lobes to a new diffuse point,
//! which is linked to the eye (the pixel moves).
//!
//! The angle range scales with the path so that the image moves by about
//! r pixels: θ2 = r · (rad per pixel) · |eye edge| / |chain length|, and
//! θ1 = θ2 · r1/r2. Because the range depends on the state, the reverse
//! density uses the proposal's own range; with a fixed ratio r1/r2 the two
//! log-uniform normalisations are equal and only the support test remains
//! (algorithm.md §7.2 "Density").
//!
//! Measure: solid angle at X × area of the untouched vertices. In it
//! Φ = lum(colour) · |n_g(X)·ω| · (|n_s·ω₁₂| / |n_g·ω₁₂|)(y₁) · W(y₁),
//! with W the camera's pixel-area density per unit area at y₁: each traced
//! specular factor f_s·G collapses to its lobe weight ρ (in the colour),
//! and the camera term is no longer absorbed by the image-plane measure.

use sweep_core::task::PathCounters;
use super::{Perturbation, Proposal, Reject, acceptance_ratio, chain, log_uniform};
use sweep_core::path::{Path, Vertex, VertexKind};
use sweep_core::world::{FrameViews, WindowView};
use sweep_math::{Frame, Vec3A};
use sweep_sampling::Stream;

/// The caustic perturbation, its range given as the image motion it aims at.
pub struct Caustic {
    /// Largest image motion, pixels (sets θ2).
    pub r2: f32,
    /// Smallest, pixels (θ1 = θ2 · r1/r2).
    pub r1: f32,
}

impl Caustic {
    /// Image motion up to about `radius_px` pixels (the smallest 0.1 px, or half).
    pub fn new(radius_px: f32) -> Self {
        Caustic { r2: radius_px, r1: 0.1f32.min(radius_px * 0.5) }
    }

    /// Index j of the light-side anchor X, for E D S+ X paths.
    pub fn anchor(x: &Path) -> Option<usize> {
        if x.v.len() < 4 || x.v[1].kind != VertexKind::Diffuse || !x.v[2].is_specular() {
            return None;
        }
        (3..x.v.len()).find(|&i| !x.v[i].is_specular())
    }

    fn theta_bounds(&self, view: &WindowView<'_>, z: &Path, j: usize) -> (f32, f32) {
        let eye_edge = (z.v[1].p - z.v[0].p).length();
        let chain: f32 = (1..j).map(|i| (z.v[i + 1].p - z.v[i].p).length()).sum();
        let factor = eye_edge / chain.max(f32::MIN_POSITIVE);
        let t2 = (view.world.camera.rad_per_pixel() * self.r2 * factor).min(std::f32::consts::FRAC_PI_2);
        (t2 * self.r1 / self.r2, t2)
    }

    /// Φ of a path with anchor `j`: the path tracer's integrand in this
    /// perturbation's measure (module docs).
    pub fn phi(view: &WindowView<'_>, z: &Path, j: usize) -> f32 {
        z.color(&view.world.scene).luminance() * Self::geometry(view, z, j)
    }

    /// The scalar factor of [`Caustic::phi`]: Φ = lum(colour) · geometry.
    /// With the colour's albedo π·f_s at y₁ (path.rs `vertex_color`), the
    /// path tracer's integrand in this measure is colour · geometry / π —
    /// what a light-traced seed divides by its density
    /// (pmcer/light_caustics.rs).
    pub fn geometry(view: &WindowView<'_>, z: &Path, j: usize) -> f32 {
        let xj = &z.v[j];
        let w = (z.v[j - 1].p - xj.p).normalize_or_zero();
        let cos_j = xj.ng.dot(w).abs();
        let y1 = &z.v[1];
        let w12 = (z.v[2].p - y1.p).normalize_or_zero();
        let ng12 = y1.ng.dot(w12).abs();
        if !(ng12 > 0.0) {
            return 0.0;
        }
        let shading = y1.ns.dot(w12).abs() / ng12;
        let Some(pr) = view.world.camera.project(y1.p, z.time) else { return 0.0 };
        cos_j * shading * specular_jacobian(z, j) * view.world.camera.importance_area(&pr, y1.ng)
    }

    /// The deterministic part: re-trace from X along `dir`.
    pub fn perturb_to(&self, view: &WindowView<'_>, x: &Path, dir: Vec3A, rc: &mut PathCounters) -> Result<Path, Reject> {
        let j = Self::anchor(x).ok_or(Reject::NotApplicable)?;
        let xj = x.v[j];
        let template: Vec<Vertex> = x.v[2..j].iter().rev().copied().collect();
        let (spec, sp, _) = chain::retrace(view, &xj, dir, x.time, &template, rc)?;
        if view.world.scene.material_at(sp.instance, sp.prim, sp.b1, sp.b2).is_specular() {
            return Err(Reject::ConfigChange);
        }
        let y1 = Vertex::on_surface(VertexKind::Diffuse, &sp);
        let pr = view.world.camera.project(y1.p, x.time).ok_or(Reject::OffFilm)?;
        let eye = Vertex::eye(pr.eye);
        if !chain::visible(view, &y1, &eye, x.time, rc) {
            return Err(Reject::Occluded);
        }
        let mut v = Vec::with_capacity(x.v.len());
        v.push(eye);
        v.push(y1);
        v.extend(spec.into_iter().rev());
        v.extend_from_slice(&x.v[j..]);
        Ok(Path { v, pixel: pr.pixel, time: x.time, frame: x.frame })
    }
}

/// The chain is traced from the light side, against the orientation of the
/// path tracer's delta BSDFs (eye to light). Integrating each delta the other
/// way round leaves, per specular vertex, the Jacobian of its deflection
/// (η_eye²|n_s·ω_eye|... over the light side: Snell's η²cos dω invariance)
/// times the area-to-solid-angle ratios of its two edges. The η² parts are
/// the same for X and Y (same lobes through the same instances) and cancel;
/// what remains is this ratio of geometric to shading cosines, which is 1
/// for flat facets and matters on smooth-normal meshes.
fn specular_jacobian(z: &Path, j: usize) -> f32 {
    let mut s = 1.0f32;
    for i in 2..j {
        let v = &z.v[i];
        let (we, wl) = z.dirs(i);
        let (ge, se) = (v.ng.dot(we).abs(), v.ns.dot(we).abs());
        let (gl, sl) = (v.ng.dot(wl).abs(), v.ns.dot(wl).abs());
        if !(se > 0.0 && gl > 0.0) {
            return 0.0;
        }
        s *= (ge / se) * (sl / gl);
    }
    s
}

impl Perturbation for Caustic {
    fn name(&self) -> String {
        format!("caustic_{}px", self.r2)
    }
    fn applies(&self, x: &Path) -> bool {
        Self::anchor(x).is_some()
    }
    fn propose(&self, sv: &FrameViews<'_>, x: &Path, rng: &mut Stream, rc: &mut PathCounters) -> Result<Proposal, Reject> {
        let view = sv.at(x.time);
        let j = Self::anchor(x).ok_or(Reject::NotApplicable)?;
        let (t1, t2) = self.theta_bounds(view, x, j);
        let w = (x.v[j - 1].p - x.v[j].p).normalize_or_zero();
        let theta = log_uniform(t1, t2, rng.next_f32());
        let phi = std::f32::consts::TAU * rng.next_f32();
        let (st, ct) = theta.sin_cos();
        let dir = Frame::from_z(w).to_world(Vec3A::new(st * phi.cos(), st * phi.sin(), ct)).normalize();
        let y = self.perturb_to(view, x, dir, rc)?;
        // The reverse move samples θ from Y's own range: it must contain θ.
        let wy = (y.v[j - 1].p - y.v[j].p).normalize_or_zero();
        let realised = w.dot(wy).clamp(-1.0, 1.0).acos();
        let (y1, y2) = self.theta_bounds(view, &y, j);
        if !(realised >= y1 && realised <= y2) {
            return Err(Reject::Irreversible);
        }
        let r = acceptance_ratio(Self::phi(view, x, j), Self::phi(view, &y, j))?;
        Ok(Proposal::new(y, r))
    }
}
