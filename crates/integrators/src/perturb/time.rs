//! The time perturbation (the paper's §3.2; algorithm.md §7.4).
//!
//! Moves a path X at time t0 to Y at t1 = t0 + Δ. Every vertex that is not
//! the landing point of a specular bounce follows its object rigidly,
//! y = M(t1)·M(t0)⁻¹·x — computed exactly from the vertex's object-space
//! identity (triangle and barycentrics) — the eye follows the camera, and
//! light vertices their emitter. Each specular run is rebuilt *backward*,
//! from its eye-side anchor: the anchor and the run's first specular vertex
//! move rigidly, the link between them gives the first ray, and the rest of
//! the run is re-traced with the same lobes; the vertex it lands on (D or L)
//! is whatever the ray hits. Every linked edge is re-tested for visibility.
//!
//! Deviation from the paper, on purpose: the paper rebuilds a run between
//! two diffuse vertices forward or backward with probability ½ and uses the
//! density ½T_f + ½T_b, which is right only when both directions reproduce
//! Y (algorithm.md §7.4, "Case 3"). Rebuilding every run backward is a valid
//! kernel with one density, and it traces in the path tracer's own
//! orientation (eye to light), so no Jacobian of a reversed specular chain
//! is needed. Runs that end on the light (L S+ D, the paper's case 2) are
//! rebuilt backward too: the traced ray lands anywhere on an emitter.
//!
//! The move is a deterministic bijection for a given Δ with Δ symmetric, so
//! a = min(1, Φ(Y)/Φ(X) · |∂A(y)/∂A(x)|), where Φ is f in the area measure of
//! the rigid vertices — the path tracer's integrand with each specular
//! factor f_s·G to a traced vertex collapsed to its lobe weight ρ — and the
//! Jacobian is 1 for rigid motion, the product of triangle area ratios where
//! an animated scale makes it non-rigid (a zero area is a rejection).
//!
//! A point or spot light at the end of the path moves with its node,
//! y = M(t1)·0; it has no area measure, so it adds no Jacobian, and its
//! edge's factor is |n_s·ω| / r² with I(ω) in the colour (no cosine at the
//! light). Paths ending on a directional light are rejected
//! (`Reject::DirectionalLight`).

use sweep_core::task::PathCounters;
use super::{Perturbation, Proposal, Reject, acceptance_ratio, chain};
use sweep_core::path::{Path, Vertex, VertexKind};
use sweep_core::world::FrameViews;
use sweep_accel::surface::surface_at;
use sweep_math::Ray;
use sweep_sampling::Stream;
use sweep_shading::{Bsdf, bsdf::Mode};

/// The time perturbation with its largest offset.
pub struct TimeShift {
    /// Largest offset, seconds (0.066 and 0.165 in the paper).
    pub radius_s: f32,
}

impl TimeShift {
    /// Offsets up to `radius_s` seconds.
    pub fn new(radius_s: f32) -> Self {
        TimeShift { radius_s }
    }

    /// Φ of a path: lum(colour) · W(z₁) · Π over diffuse vertices of
    /// |n_s·ω| |n_g'·ω| / r² on the edge toward the light.
    pub fn phi(sv: &FrameViews<'_>, z: &Path) -> f32 {
        let world = sv.world;
        let lum = z.color(&world.scene).luminance();
        if !(lum > 0.0) {
            return 0.0;
        }
        let Some(pr) = world.camera.project(z.v[1].p, z.time) else { return 0.0 };
        let mut phi = lum * world.camera.importance_area(&pr, z.v[1].ng);
        for i in 1..z.v.len() - 1 {
            if z.v[i].kind != VertexKind::Diffuse {
                continue;
            }
            let Some((cos_a, cos_b, r2)) = super::edge_terms(&z.v[i], &z.v[i + 1]) else { return 0.0 };
            phi *= cos_a * cos_b / r2;
        }
        phi
    }

    /// Rebuild X at time `t1`; also returns the area Jacobian of the move.
    pub fn perturb_to(&self, sv: &FrameViews<'_>, x: &Path, t1: f32, rc: &mut PathCounters) -> Result<(Path, f32), Reject> {
        let frame = Some(sv.frame_at(t1).ok_or(Reject::OutOfSweep)?);
        let world = sv.world;
        let fx = &world.effects;
        if !fx.object_motion.enabled && !fx.camera_motion.enabled && !fx.light_motion.enabled {
            // Nothing moves: Y is X at another instant, f(Y) = f(X), a = 1.
            // No transforms, no re-tracing (effects decided from the scene).
            return Ok((Path { v: x.v.clone(), pixel: x.pixel, time: t1, frame }, 1.0));
        }
        let scene = &*world.scene;
        let view = sv.at(t1);
        let view0 = sv.at(x.time);
        let nonrigid = fx.nonrigid_scale.enabled;
        let cam = world.camera.camera.transform.eval(t1);
        let mut y: Vec<Vertex> = Vec::with_capacity(x.v.len());
        y.push(Vertex::eye(cam.translation));
        let mut jac = 1.0f32;
        for i in 1..x.v.len() {
            let xi = &x.v[i];
            let prev = y[i - 1];
            let traced = x.v[i - 1].is_specular();
            let yi = if xi.kind == VertexKind::DeltaLight {
                // A point or spot light follows its node: M(t1)·origin.
                let light = scene.lights.get(xi.prim as usize).ok_or(Reject::ConfigChange)?;
                let yi = Vertex::delta_light(xi.prim, light.frame(t1).0);
                if !chain::visible(view, &prev, &yi, t1, rc) {
                    return Err(Reject::Occluded);
                }
                yi
            } else if !traced {
                let m1 = view.accel.world_from_object(scene, xi.instance, t1);
                if !(m1.matrix3.determinant().abs() > f32::MIN_POSITIVE) {
                    return Err(Reject::Degenerate);
                }
                let sp = surface_at(scene, &m1, xi.instance, xi.prim, xi.b1, xi.b2, t1);
                if nonrigid {
                    let m0 = view0.accel.world_from_object(scene, xi.instance, x.time);
                    let a0 = surface_at(scene, &m0, xi.instance, xi.prim, xi.b1, xi.b2, x.time).tri_area;
                    if !(sp.tri_area > 0.0 && a0 > 0.0) {
                        return Err(Reject::Degenerate);
                    }
                    jac *= sp.tri_area / a0;
                }
                let yi = Vertex::on_surface(xi.kind, &sp);
                if !chain::visible(view, &prev, &yi, t1, rc) {
                    return Err(Reject::Occluded);
                }
                yi
            } else {
                // Re-trace from the specular vertex y[i-1] with its lobe.
                let VertexKind::Specular(lobe) = x.v[i - 1].kind else { unreachable!() };
                let s = &y[i - 1];
                let wo = (y[i - 2].p - s.p).normalize_or_zero();
                let bsdf = Bsdf::new(&scene.material_at(s.instance, s.prim, s.b1, s.b2), s.ns, s.ng);
                let (wi, _, _) = bsdf.follow(wo, lobe, Mode::Radiance).ok_or(Reject::LobeLost)?;
                let ray = Ray::new(s.spawn(wi), wi, t1);
                rc.rays += 1;
                let (hit, sp) = view.intersect(&ray).ok_or(Reject::Miss)?;
                let m = scene.material_of(hit.instance);
                let ok = match xi.kind {
                    // S needs a delta lobe, D a non-delta one (a smooth
                    // plastic has both; a glossy surface is D).
                    VertexKind::Specular(_) => m.kind.has_delta_lobe() && hit.instance == xi.instance,
                    VertexKind::Diffuse => !scene.material_at(sp.instance, sp.prim, sp.b1, sp.b2).is_specular(),
                    VertexKind::Light => m.is_emissive(),
                    VertexKind::Eye | VertexKind::DeltaLight => false,
                };
                if !ok {
                    return Err(Reject::ConfigChange);
                }
                Vertex::on_surface(xi.kind, &sp)
            };
            y.push(yi);
        }
        let pr = world.camera.project(y[1].p, t1).ok_or(Reject::OffFilm)?;
        Ok((Path { v: y, pixel: pr.pixel, time: t1, frame }, jac))
    }

    /// A symmetric offset: whole frames at a zero shutter (a continuous Δ
    /// would almost never land on a frame instant), uniform in
    /// [−radius, radius] otherwise (algorithm.md §7.4, step 0).
    pub fn sample_offset(&self, sv: &FrameViews<'_>, rng: &mut Stream) -> f32 {
        let tl = sv.world.settings.timeline();
        if tl.has_shutter() {
            (2.0 * rng.next_f32() - 1.0) * self.radius_s
        } else {
            let nh = tl.frames_within(self.radius_s);
            let n = 1 + rng.next_below(nh) as i32;
            let sign = if rng.next_f32() < 0.5 { -1 } else { 1 };
            tl.frames_to_seconds(sign * n)
        }
    }
}

impl Perturbation for TimeShift {
    fn name(&self) -> String {
        format!("time_{}s", self.radius_s)
    }
    fn applies(&self, x: &Path) -> bool {
        x.v.len() >= 2
    }
    fn propose(&self, sv: &FrameViews<'_>, x: &Path, rng: &mut Stream, rc: &mut PathCounters) -> Result<Proposal, Reject> {
        let dt = self.sample_offset(sv, rng);
        if super::ends_on_directional(sv, x) {
            return Err(Reject::DirectionalLight);
        }
        let t1 = x.time + dt;
        // Snap to the frame instant so times never drift by rounding.
        let t1 = sv.world.settings.timeline().snap(t1);
        let (y, jac) = self.perturb_to(sv, x, t1, rc)?;
        // Same points, same f — unless the path ends on a light that turns
        // in place (a spot's cone moves without its position changing).
        let turning = x.v.last().is_some_and(|l| l.kind == VertexKind::DeltaLight) && sv.world.effects.light_motion.enabled;
        if !turning && jac == 1.0 && y.v.iter().zip(&x.v).all(|(a, b)| a.p == b.p) && y.pixel == x.pixel {
            return Ok(Proposal::new(y, 1.0));
        }
        let r = acceptance_ratio(Self::phi(sv, x), Self::phi(sv, &y) * jac)?;
        Ok(Proposal::new(y, r))
    }
}
