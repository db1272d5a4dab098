//! Re-tracing a specular chain with the same lobes (Mitsuba 0.6
//! `propagatePerturbation` with the source vertex's component type).

use super::Reject;
use sweep_core::path::{Vertex, VertexKind};
use sweep_core::task::PathCounters;
use sweep_core::world::WindowView;
use sweep_accel::SurfacePoint;
use sweep_math::{Ray, Vec3A};
use sweep_shading::{Bsdf, bsdf::Mode};

/// Trace from `from` along `dir` through one specular vertex per entry of
/// `template` (same instance, same lobe), and return the new specular
/// vertices, the surface hit after the chain and the direction that reached it.
pub fn retrace(
    view: &WindowView<'_>,
    from: &Vertex,
    dir: Vec3A,
    time: f32,
    template: &[Vertex],
    c: &mut PathCounters,
) -> Result<(Vec<Vertex>, SurfacePoint, Vec3A), Reject> {
    let scene = &*view.world.scene;
    let mut out = Vec::with_capacity(template.len());
    let mut ray = Ray::new(from.spawn(dir), dir, time);
    for t in template {
        c.rays += 1;
        let Some((hit, sp)) = view.intersect(&ray) else { return Err(Reject::Miss) };
        let mat = scene.material_of(hit.instance);
        // The template vertex took a delta lobe: the surface must still
        // have one (a smooth plastic has one beside its diffuse base).
        if !mat.kind.has_delta_lobe() || hit.instance != t.instance {
            return Err(Reject::ConfigChange);
        }
        let VertexKind::Specular(lobe) = t.kind else { return Err(Reject::ConfigChange) };
        let bsdf = Bsdf::new(&scene.material_at(sp.instance, sp.prim, sp.b1, sp.b2), sp.ns, sp.ng);
        let Some((wi, _, _)) = bsdf.follow(-ray.d, lobe, Mode::Radiance) else { return Err(Reject::LobeLost) };
        let v = Vertex::on_surface(t.kind, &sp);
        ray = Ray::new(v.spawn(wi), wi, time);
        out.push(v);
    }
    c.rays += 1;
    let Some((hit, sp)) = view.intersect(&ray) else { return Err(Reject::Miss) };
    let _ = hit;
    Ok((out, sp, ray.d))
}

/// Whether the segment between two vertices is unoccluded.
pub fn visible(view: &WindowView<'_>, a: &Vertex, b: &Vertex, time: f32, c: &mut PathCounters) -> bool {
    let o = a.spawn(b.p - a.p);
    let target = b.spawn(o - b.p);
    let ray = Ray::segment(o, target - o, 1.0 - 1e-4, time);
    c.rays += 1;
    !view.occluded(&ray)
}
