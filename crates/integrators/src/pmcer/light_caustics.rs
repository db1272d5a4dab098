//! Light-traced caustic seeds (algorithm.md §8.3 (b), §15.3 "bounded
//! energy"): the caustic class is estimated by tracing from the lights,
//! and the path tracer's paths of that class are dropped.
//!
//! **The class** ([`in_class`]): E D S+ L with L on an area light the
//! light set samples, every S a mirror or a smooth (solid or thin) glass,
//! and the glass entered as often as left (the product of η² over the
//! refractions is 1: the diffuse point and the light are in the same
//! medium). This is the floor under a glass ball, the wall lit through a
//! mirror: what the path tracer reaches only by a BSDF sample that happens
//! to leave the chain toward the light (there is no next-event estimation
//! through a delta chain), so a small bright light gives it a heavy tail —
//! issue 10's caustic region, where `pmcer-time` was 1.2–1.6× `pt`'s
//! error. The glTF material's delta lobes (a smooth metal, a smooth
//! plastic's coat) stay with the path tracer: their ρ and η live in
//! metallic_roughness.rs and the class is kept to what this file can
//! evaluate exactly.
//!
//! **The split.** The pixel value is I = I_C + I_rest with C the class
//! above, disjoint by path. The path tracer's seeds keep I_rest (a pt seed
//! in C is discarded, `mod.rs`), the light tracer estimates I_C. Each part
//! is unbiased, so the sum is. This is §8.3's convex combination with the
//! weights (0, 1) instead of (1/(1+S), S/(1+S)): light tracing reaches the
//! class with a density that does not depend on hitting a small light by
//! chance, so all the weight goes to it. The preprocess (Ẽ, γ, R_C2G, its
//! image) still path traces everything; that is a separate unbiased
//! estimate, and its constants are constants.
//!
//! **One light path.** A point on an area light (the light set's power
//! pmf, uniform on the triangle: `pdf_area`), a cosine-distributed
//! direction on its emitting side (both sides, each with probability ½,
//! when double-sided), then one mirror or glass lobe per specular hit,
//! chosen as the BSDF samples it (importance transport: the lobe
//! probabilities F and 1 − F, the same Fresnel factor from either side),
//! until the first surface that is neither. If that surface has a
//! non-delta lobe and at least one specular vertex came before, it is
//! linked to the pinhole; otherwise the light path gives nothing (its one
//! ray is the cost of E D L, which next-event estimation already does).
//! Aiming the emission at the mirror and glass instances (uniform in the
//! cones of their bounding spheres, ∝ solid angle) was tried: on
//! cornell-caustics it found 18× more class paths per light path and cost
//! 2.5× the task time for no measurable change in error (those paths,
//! bouncing inside a ball of 4 000 triangles, are the expensive rays), so
//! the emission stays cosine (docs/benchmarks.md §15).
//!
//! **Its estimate.** The path's density, in the caustic perturbation's
//! measure (area at the light × solid angle there, caustic.rs), is
//! p = pdf_area · pdf_ω · Π P(lobe); the path tracer's integrand in that
//! measure is colour · G / π (`Caustic::geometry`: the emission cosine,
//! the shading-normal ratios at y₁ and along the chain, and the camera's
//! pixel-area density W at y₁; the π undoes the albedo = π·f_s of the
//! colour). So C = colour · G / (π p) is the light path's contribution to
//! the pixel it lands in, in the pixel-area measure of `pt`: with N light
//! paths per frame, I_C(j) ≈ (1/N) Σ C_i [pixel(i) = j]. As a seed it
//! carries E = lum(C)/(W·H) — the scale of one path-traced sample, so that
//! Ẽ and the chain counts mean what they mean for pt seeds — and the
//! deposit ratio R = W·H/N, so that R·E = lum(C)/N.
//!
//! Why Π η² = 1: `Caustic::geometry` leaves out the η² factors of the
//! specular Jacobians, which cancel in a perturbation's ratio (same lobes
//! through the same instances) but not in an absolute weight; they
//! telescope to η(y₁)²/η(light)², so they are 1 exactly on the class.
//!
//! Tested against the path tracer's own estimate of the class, block by
//! block (tests/light_caustics.rs: smooth-shaded glass; a mirror ball and
//! a glass ball), and through the whole estimator (tests/pmcer.rs,
//! tests/time.rs, `light_traced_caustics_*`). Off by default: measured,
//! it does not pay on the scenes we have (docs/benchmarks.md §15).

use sweep_core::path::{Path, Vertex, VertexKind};
use sweep_core::task::PathCounters;
use sweep_core::world::{WindowView, World};
use sweep_math::{Frame, Ray, Rgb, Vec3A};
use sweep_sampling::{Stream, warp};
use sweep_scene::MaterialKind;
use sweep_shading::lights::Sampled;
use sweep_shading::{Bsdf, Lobe, bsdf::Mode};

use crate::perturb::{caustic::Caustic, chain};
use sweep_core::{KernelSpace, TaskKey};

/// Streams of the light paths.
const TAG_LIGHT: u64 = 0x4c49_4754;

/// Light paths per task for the frame: round(λ · N_uniform · W · H), 0
/// when off, when the scene has nothing they could find ([`applies`]), or
/// with primary-sample-space chains (whose states are the path tracer's
/// numbers).
pub fn path_count(world: &World) -> u64 {
    let s = &world.settings;
    let p = &s.pmcer;
    if !(p.light_caustics > 0.0) || p.kernels == KernelSpace::Pss || !applies(world) {
        return 0;
    }
    (p.light_caustics as f64 * p.n_uniform as f64 * (s.width * s.height) as f64).round() as u64
}

/// A light path's seed for the population: its path, its colour
/// contribution E·c = C/(W·H), its deposit ratio R = W·H/N_L and the key
/// of its chains.
pub(crate) struct LightSeed {
    /// The seed path, eye first.
    pub path: Path,
    /// C/(W·H): its energy E = lum of this, its colour this / E.
    pub contrib: Rgb,
    /// Deposit ratio R = W·H/N_L.
    pub r: f64,
    /// Key of the member's streams (chains and coin).
    pub key: u64,
}

/// Light path `index` of `n` for task `key` (module docs): traced at the
/// frame's time, keyed like an image position (with frame-coherent seeds
/// the block of frames sharing its numbers shifts with its index), and
/// at most one seed.
pub(crate) fn seed(world: &World, view: &WindowView<'_>, key: TaskKey, index: u32, n: u64, rc: &mut PathCounters) -> Option<LightSeed> {
    let s = &world.settings;
    let timeline = s.timeline();
    let sf = s.stream_frame(key.frame, key.iteration as u64 + index as u64);
    let keys = [s.seed, TAG_LIGHT, sf, key.iteration as u64, index as u64];
    let mut rng = Stream::from_keys(&keys);
    let time = timeline.sample_time(key.frame, || rng.next_f32());
    let (path, c) = trace(view, time, timeline.frame_of(time), &mut rng, rc)?;
    let npx = (s.width * s.height) as f64;
    let contrib = c * (1.0 / npx) as f32;
    let e = contrib.luminance() as f64;
    if !(e > 0.0 && e.is_finite()) {
        return None;
    }
    let mut ck = keys.to_vec();
    ck.push(super::TAG_CHAIN);
    Some(LightSeed { path, contrib, r: npx / n as f64, key: sweep_sampling::rng::hash_keys(&ck) })
}

/// The specular surfaces a light path follows (and the class's S
/// vertices may lie on): a mirror, or a smooth solid or thin glass.
fn followed(kind: &MaterialKind) -> bool {
    matches!(kind, MaterialKind::Mirror { .. } | MaterialKind::Glass { .. })
}

/// Whether the path tracer's path `x` belongs to the class the light
/// tracer estimates (module docs): E D S+ L on a sampled area light, every
/// S on a mirror or a smooth glass, as many refractions in as out.
pub fn in_class(world: &World, x: &Path) -> bool {
    let n = x.v.len();
    if n < 4 || x.v[1].kind != VertexKind::Diffuse || x.v[n - 1].kind != VertexKind::Light {
        return false;
    }
    let scene = &*world.scene;
    // Σ ln η² over the refractions, η as path.rs `specular_rho` reads it
    // (the relative index seen from the eye side): 0 when balanced.
    let mut log_eta2 = 0.0f32;
    for i in 2..n - 1 {
        let v = &x.v[i];
        let VertexKind::Specular(lobe) = v.kind else { return false };
        match &*scene.material_at(v.instance, v.prim, v.b1, v.b2) {
            MaterialKind::Mirror { .. } => {}
            MaterialKind::Glass { ior, thin, .. } => {
                if lobe == Lobe::Transmit && !thin {
                    let (to_eye, _) = x.dirs(i);
                    let e = if to_eye.dot(v.ng) > 0.0 { *ior } else { 1.0 / ior };
                    log_eta2 += 2.0 * e.ln();
                }
            }
            _ => return false,
        }
    }
    let last = &x.v[n - 1];
    log_eta2.abs() < 1e-4 && world.lights.pmf(last.instance, last.prim) > 0.0
}

/// Whether light tracing can find anything here: a mirror or a smooth
/// glass, and an area light (the class is empty otherwise, and the light
/// paths would be wasted).
pub fn applies(world: &World) -> bool {
    let scene = &*world.scene;
    let specular = scene.materials.iter().any(|m| followed(&m.kind));
    specular && world.lights.len() > 0
}

/// Trace one light path at `time` (module docs) and link it to the eye:
/// the seed path (eye first, in the class of [`in_class`]) and its
/// contribution C in `pt`'s pixel-area measure, or None.
pub fn trace(view: &WindowView<'_>, time: f32, frame: Option<u32>, rng: &mut Stream, rc: &mut PathCounters) -> Option<(Path, Rgb)> {
    let world = view.world;
    let scene = &*world.scene;
    let max_depth = world.settings.max_depth as usize;
    let u_sel = rng.next_f32();
    let u_pos = rng.next_2d();
    let Some(Sampled::Area(ls)) = world.lights.sample(scene, u_sel, u_pos, time, Vec3A::ZERO) else { return None };
    let (side, side_prob) = if ls.double_sided {
        if rng.next_f32() < 0.5 { (-ls.n, 0.5) } else { (ls.n, 0.5) }
    } else {
        (ls.n, 1.0)
    };
    let local = warp::cosine_hemisphere(rng.next_2d());
    let pdf_w = side_prob * local.z * std::f32::consts::FRAC_1_PI;
    if !(pdf_w > 0.0 && ls.pdf_area > 0.0) {
        return None;
    }
    let w = Frame::from_z(side).to_world(local).normalize();
    let light = Vertex::area_light(&ls);
    let mut pdf = ls.pdf_area * pdf_w;
    // Specular vertices, light side first.
    let mut spec: Vec<Vertex> = Vec::new();
    let mut ray = Ray::new(light.spawn(w), w, time);
    loop {
        rc.rays += 1;
        let (_, sp) = view.intersect(&ray)?;
        let kind = scene.material_at(sp.instance, sp.prim, sp.b1, sp.b2);
        if !followed(&kind) {
            if spec.is_empty() || Bsdf::new(&kind, sp.ns, sp.ng).is_delta() {
                return None;
            }
            let y1 = Vertex::on_surface(VertexKind::Diffuse, &sp);
            let pr = world.camera.project(y1.p, time)?;
            let eye = Vertex::eye(pr.eye);
            if !chain::visible(view, &y1, &eye, time, rc) {
                return None;
            }
            let mut v = Vec::with_capacity(spec.len() + 3);
            v.push(eye);
            v.push(y1);
            v.extend(spec.into_iter().rev());
            v.push(light);
            let path = Path { v, pixel: pr.pixel, time, frame };
            let g = Caustic::geometry(view, &path, path.v.len() - 1);
            let c = path.color(scene) * (g * std::f32::consts::FRAC_1_PI / pdf);
            return (c.is_valid_radiance() && c.luminance() > 0.0).then_some((path, c));
        }
        // The path tracer's paths have at most max_depth scattering
        // vertices: this one and the diffuse end must fit.
        if spec.len() + 2 > max_depth {
            return None;
        }
        let bsdf = Bsdf::new(&kind, sp.ns, sp.ng);
        let bs = bsdf.sample(-ray.d, rng.next_f32(), rng.next_2d(), Mode::Importance)?;
        if !bs.delta || !(bs.pdf > 0.0) {
            return None;
        }
        pdf *= bs.pdf;
        let v = Vertex::on_surface(VertexKind::Specular(bs.lobe), &sp);
        ray = Ray::new(v.spawn(bs.wi), bs.wi, time);
        spec.push(v);
    }
}
