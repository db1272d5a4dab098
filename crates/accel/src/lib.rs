//! L1: ray casting against a scene whose instances move rigidly in time.
//!
//! Two levels, because obvhs has no working instancing (architecture.md,
//! "traps"): every instance that does not move inside the rendered window is
//! baked into one world-space BVH, so a static scene (or a frame rendered at
//! a single instant) pays nothing for animation; instances that move keep an
//! object-space BVH of their mesh under a top-level BVH over their world
//! bounds across the window, and a ray is carried into object space at its
//! own time. Hits are reported as (instance, triangle, barycentrics) so
//! callers can rebuild exact points at any time (time perturbation).

mod blas;
pub mod surface;

use blas::{Blas, Keep};
use obvhs::{BvhBuildParams, aabb::Aabb, bvh2::Bvh2, ray::RayHit};
use std::time::Duration;
use sweep_math::{Affine3A, Ray, Vec3A};
use sweep_scene::Scene;

pub use surface::{SurfaceFrame, SurfacePoint};

/// The closest intersection of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub instance: u32,
    /// Triangle index within the instance's mesh.
    pub prim: u32,
    /// Barycentric weights of vertices 1 and 2 (vertex 0 gets 1 − b1 − b2).
    pub b1: f32,
    pub b2: f32,
}

struct Moving {
    instance: u32,
    mesh: u32,
    transform: sweep_math::AnimatedTransform,
}

pub struct Accel {
    /// World-space BVH over every instance fixed in the window.
    fixed: Option<Blas>,
    /// For moving instances: one object-space BVH per mesh used.
    mesh_blas: Vec<Option<Blas>>,
    moving: Vec<Moving>,
    tlas: Option<Bvh2>,
    /// Per instance: its transform when fixed in the window (None if moving),
    /// with what hit shading derives from it.
    fixed_xf: Vec<Option<SurfaceFrame>>,
    /// Some material has an alpha mask: `intersect_in`/`occluded_in` test it.
    masked: bool,
}

impl Accel {
    /// Build for rays whose times lie in `window` = [t0, t1].
    pub fn build(scene: &Scene, window: (f32, f32)) -> Accel {
        let (t0, t1) = window;
        let mut fixed_tris = Vec::new();
        let mut fixed_ids = Vec::new();
        let mut fixed_xf = Vec::with_capacity(scene.instances.len());
        let mut moving = Vec::new();
        for (ii, inst) in scene.instances.iter().enumerate() {
            let mesh = &scene.meshes[inst.mesh as usize];
            if inst.transform.varies_in(t0, t1) {
                fixed_xf.push(None);
                moving.push(Moving { instance: ii as u32, mesh: inst.mesh, transform: inst.transform.clone() });
                continue;
            }
            let m = inst.transform.eval(t0);
            fixed_xf.push(Some(SurfaceFrame::new(m)));
            for (pi, tri) in mesh.triangles.iter().enumerate() {
                let v = tri.map(|i| m.transform_point3a(mesh.positions[i as usize].into()));
                fixed_tris.push(v);
                fixed_ids.push((ii as u32, pi as u32));
            }
        }
        let fixed = Blas::build(&fixed_tris, fixed_ids);
        let mut mesh_blas: Vec<Option<Blas>> = (0..scene.meshes.len()).map(|_| None).collect();
        for mv in &moving {
            let slot = &mut mesh_blas[mv.mesh as usize];
            if slot.is_none() {
                let mesh = &scene.meshes[mv.mesh as usize];
                let tris: Vec<[Vec3A; 3]> =
                    mesh.triangles.iter().map(|t| t.map(|i| mesh.positions[i as usize].into())).collect();
                let ids = (0..tris.len() as u32).map(|p| (mv.instance, p)).collect();
                *slot = Blas::build(&tris, ids);
            }
        }
        let bounds: Vec<Aabb> = moving
            .iter()
            .map(|mv| {
                let (lo, hi) = match &mesh_blas[mv.mesh as usize] {
                    Some(b) => b.bounds(),
                    None => (Vec3A::ZERO, Vec3A::ZERO),
                };
                let (bmin, bmax) = scene.instances[mv.instance as usize].transform.bounds_over(lo, hi, t0, t1);
                Aabb::new(bmin, bmax)
            })
            .collect();
        let tlas = if bounds.is_empty() {
            None
        } else {
            Some(obvhs::bvh2::builder::build_bvh2(&bounds, BvhBuildParams::fast_build(), &mut Duration::default()))
        };
        Accel { fixed, mesh_blas, moving, tlas, fixed_xf, masked: scene.textures.any_mask() }
    }

    /// Heap bytes held, approximately (what a cache of structures budgets).
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of_val;
        self.fixed.as_ref().map_or(0, Blas::heap_bytes)
            + self.mesh_blas.iter().flatten().map(Blas::heap_bytes).sum::<usize>()
            + self.tlas.as_ref().map_or(0, |t| size_of_val(&t.nodes[..]) + size_of_val(&t.primitive_indices[..]))
            + size_of_val(&self.fixed_xf[..])
            + self.moving.len() * std::mem::size_of::<Moving>()
    }

    /// True when nothing needs per-ray transforms.
    pub fn is_static(&self) -> bool {
        self.moving.is_empty()
    }
    /// The instance's transform if it is fixed over the window.
    pub fn fixed_transform(&self, instance: u32) -> Option<Affine3A> {
        self.fixed_xf[instance as usize].map(|f| f.m)
    }
    pub(crate) fn fixed_frame(&self, instance: u32) -> Option<&SurfaceFrame> {
        self.fixed_xf[instance as usize].as_ref()
    }

    /// Closest hit with t in (0, ray.tmax), every surface opaque.
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        self.intersect_with(ray, None)
    }

    /// Closest hit with t in (0, ray.tmax) where the surface of `scene` is
    /// present: alpha-masked texels (`Scene::is_present`) let the ray pass.
    pub fn intersect_in(&self, scene: &Scene, ray: &Ray) -> Option<Hit> {
        let keep = |i: u32, p: u32, b1: f32, b2: f32| scene.is_present(i, p, b1, b2);
        self.intersect_with(ray, self.masked.then_some(&keep as Keep<'_>))
    }

    /// Whether anything present in `scene` blocks the segment (see [`Accel::intersect_in`]).
    pub fn occluded_in(&self, scene: &Scene, ray: &Ray) -> bool {
        let keep = |i: u32, p: u32, b1: f32, b2: f32| scene.is_present(i, p, b1, b2);
        self.occluded_with(ray, self.masked.then_some(&keep as Keep<'_>))
    }

    fn intersect_with(&self, ray: &Ray, keep: Option<Keep<'_>>) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut tmax = ray.tmax;
        if let Some(b) = &self.fixed {
            if let Some(h) = b.closest(ray.o, ray.d, tmax, keep) {
                tmax = h.t;
                best = Some(h);
            }
        }
        if let Some(tlas) = &self.tlas {
            let oray = obvhs::ray::Ray::new(ray.o, ray.d, 0.0, tmax);
            tlas.ray_traverse(oray, &mut RayHit::none(), |r, id| {
                let mv = &self.moving[tlas.primitive_indices[id] as usize];
                let Some(blas) = &self.mesh_blas[mv.mesh as usize] else { return f32::INFINITY };
                let Some(inv) = object_from_world(&mv.transform, ray.time) else { return f32::INFINITY };
                // The direction is not renormalised, so t is shared by both spaces.
                let (lo, ld) = (inv.transform_point3a(ray.o), inv.transform_vector3a(ray.d));
                match blas.closest(lo, ld, r.tmax, keep) {
                    Some(h) => {
                        best = Some(h);
                        h.t
                    }
                    None => f32::INFINITY,
                }
            });
        }
        best
    }

    /// Whether anything blocks the segment o + t·d, t in (0, ray.tmax),
    /// every surface opaque.
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluded_with(ray, None)
    }

    fn occluded_with(&self, ray: &Ray, keep: Option<Keep<'_>>) -> bool {
        if let Some(b) = &self.fixed {
            if b.any(ray.o, ray.d, ray.tmax, keep) {
                return true;
            }
        }
        if let Some(tlas) = &self.tlas {
            let oray = obvhs::ray::Ray::new(ray.o, ray.d, 0.0, ray.tmax);
            return !tlas.ray_traverse_miss(oray, |r, id| {
                let mv = &self.moving[tlas.primitive_indices[id] as usize];
                let Some(blas) = &self.mesh_blas[mv.mesh as usize] else { return f32::INFINITY };
                let Some(inv) = object_from_world(&mv.transform, ray.time) else { return f32::INFINITY };
                let (lo, ld) = (inv.transform_point3a(ray.o), inv.transform_vector3a(ray.d));
                if blas.any(lo, ld, r.tmax, keep) { 0.5 * r.tmax } else { f32::INFINITY }
            });
        }
        false
    }

}

/// Inverse of M(t), or None where M(t) is singular (an object scaled to
/// nothing at that instant is simply absent, never a NaN ray).
fn object_from_world(m: &sweep_math::AnimatedTransform, time: f32) -> Option<Affine3A> {
    let m = m.eval(time);
    let det = m.matrix3.determinant();
    if det.abs() > f32::MIN_POSITIVE && det.is_finite() { Some(m.inverse()) } else { None }
}
