//! One bottom-level BVH (obvhs CWBVH) over triangles, in BVH order.

use obvhs::{BvhBuildParams, cwbvh::CwBvh, ray::RayHit, rt_triangle::RtTriangle, triangle::Triangle};
use std::time::Duration;
use sweep_math::Vec3A;

use crate::Hit;

pub(crate) struct Blas {
    bvh: CwBvh,
    /// Triangles reordered by `bvh.primitive_indices` so the traversal
    /// closure indexes them directly.
    tris: Vec<RtTriangle>,
    /// (instance, triangle-in-mesh) per BVH-ordered triangle.
    ids: Vec<(u32, u32)>,
    lo: Vec3A,
    hi: Vec3A,
}

impl Blas {
    pub(crate) fn build(tris: &[[Vec3A; 3]], ids: Vec<(u32, u32)>) -> Option<Blas> {
        if tris.is_empty() {
            return None;
        }
        let src: Vec<Triangle> = tris.iter().map(|v| Triangle { v0: v[0], v1: v[1], v2: v[2] }).collect();
        let bvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(&src, BvhBuildParams::medium_build(), &mut Duration::default());
        let order = &bvh.primitive_indices;
        let tris_o = order.iter().map(|&i| RtTriangle::from(&src[i as usize])).collect();
        let ids_o = order.iter().map(|&i| ids[i as usize]).collect();
        let mut lo = Vec3A::splat(f32::INFINITY);
        let mut hi = Vec3A::splat(f32::NEG_INFINITY);
        for v in tris.iter().flatten() {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        Some(Blas { bvh, tris: tris_o, ids: ids_o, lo, hi })
    }

    /// Heap bytes held (nodes, primitive order, triangles, ids).
    pub(crate) fn heap_bytes(&self) -> usize {
        use std::mem::size_of_val;
        size_of_val(&self.bvh.nodes[..])
            + size_of_val(&self.bvh.primitive_indices[..])
            + self.bvh.exact_node_aabbs.as_ref().map_or(0, |a| size_of_val(&a[..]))
            + size_of_val(&self.tris[..])
            + size_of_val(&self.ids[..])
    }

    pub(crate) fn bounds(&self) -> (Vec3A, Vec3A) {
        (self.lo, self.hi)
    }

    /// t in (0, tmax). Barycentrics from the same Möller–Trumbore terms as
    /// the hit test (RtTriangle: e1 = v0 − v1, e2 = v2 − v0, so its (u, v)
    /// weight v1 and v2).
    /// `keep` (alpha masks): a hit it refuses is no hit, and the ray goes on.
    pub(crate) fn closest(&self, o: Vec3A, d: Vec3A, tmax: f32, keep: Option<Keep<'_>>) -> Option<Hit> {
        let ray = obvhs::ray::Ray::new(o, d, 0.0, tmax);
        let mut hit = RayHit::none();
        if self.bvh.ray_traverse(ray, &mut hit, |r, id| self.test(r, id, keep)) {
            let k = hit.primitive_id as usize;
            let uv = self.tris[k].compute_barycentric(&ray);
            let (instance, prim) = self.ids[k];
            Some(Hit { t: hit.t, instance, prim, b1: uv.x, b2: uv.y })
        } else {
            None
        }
    }

    pub(crate) fn any(&self, o: Vec3A, d: Vec3A, tmax: f32, keep: Option<Keep<'_>>) -> bool {
        let ray = obvhs::ray::Ray::new(o, d, 0.0, tmax);
        !self.bvh.ray_traverse_miss(ray, |r, id| self.test(r, id, keep))
    }

    /// Hit distance of triangle `id` (∞: none), refused by `keep` where
    /// its barycentrics say the surface is not there.
    #[inline(always)]
    fn test(&self, r: &obvhs::ray::Ray, id: usize, keep: Option<Keep<'_>>) -> f32 {
        let t = positive(self.tris[id].intersect(r));
        match keep {
            Some(k) if t.is_finite() => {
                let (instance, prim) = self.ids[id];
                let uv = self.tris[id].compute_barycentric(r);
                if k(instance, prim, uv.x, uv.y) { t } else { f32::INFINITY }
            }
            _ => t,
        }
    }
}

/// Whether the surface exists at (instance, triangle, b1, b2).
pub(crate) type Keep<'a> = &'a dyn Fn(u32, u32, f32, f32) -> bool;

/// tmin = 0 admits t == 0 hits; a spawned ray's origin is already offset
/// off its surface, so a hit at exactly 0 is the surface itself.
#[inline(always)]
fn positive(t: f32) -> f32 {
    if t > 0.0 { t } else { f32::INFINITY }
}
