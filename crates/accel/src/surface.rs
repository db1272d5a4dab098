//! The geometry of a hit: point with its rounding-error bound, geometric and
//! shading normals, all in world space at the ray's time.

use crate::{Accel, Hit};
use sweep_math::{Affine3A, Vec3A, float};
use sweep_scene::Scene;

#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    pub p: Vec3A,
    /// Conservative absolute error bound of `p` (pbrt-v4 §6.8.5).
    pub p_err: Vec3A,
    /// Unit geometric normal on the front (counter-clockwise) side.
    pub ng: Vec3A,
    /// Unit shading normal (interpolated `NORMAL`), same hemisphere as `ng`.
    pub ns: Vec3A,
    pub instance: u32,
    pub prim: u32,
    pub b1: f32,
    pub b2: f32,
    pub time: f32,
    /// World area of the triangle at this time (for area-measure pdfs).
    pub tri_area: f32,
}

impl SurfacePoint {
    /// Origin for a ray leaving this point in direction `w`.
    pub fn spawn_origin(&self, w: Vec3A) -> Vec3A {
        float::offset_ray_origin(self.p, self.p_err, self.ng, w)
    }
}

impl Accel {
    /// Object-to-world transform of an instance at `time` (cached when fixed).
    pub fn world_from_object(&self, scene: &Scene, instance: u32, time: f32) -> Affine3A {
        match self.fixed_transform(instance) {
            Some(m) => m,
            None => scene.instances[instance as usize].transform.eval(time),
        }
    }

    pub fn surface(&self, scene: &Scene, hit: &Hit, time: f32) -> SurfacePoint {
        let m = self.world_from_object(scene, hit.instance, time);
        surface_at(scene, &m, hit.instance, hit.prim, hit.b1, hit.b2, time)
    }
}

/// Rebuild the surface point at barycentrics (b1, b2) of a triangle under
/// transform `m`: exact for any instant, which is what makes re-evaluating a
/// stored path (or moving it rigidly in time) possible.
pub fn surface_at(scene: &Scene, m: &Affine3A, instance: u32, prim: u32, b1: f32, b2: f32, time: f32) -> SurfacePoint {
    let inst = &scene.instances[instance as usize];
    let mesh = &scene.meshes[inst.mesh as usize];
    let tri = mesh.triangles[prim as usize];
    let [v0, v1, v2] = tri.map(|i| Vec3A::from(mesh.positions[i as usize]));
    let b0 = 1.0 - b1 - b2;
    let po = v0 * b0 + v1 * b1 + v2 * b2;
    // Barycentric interpolation error (pbrt-v4 Triangle::InteractionFromIntersection).
    let err_o = ((v0 * b0).abs() + (v1 * b1).abs() + (v2 * b2).abs()) * float::gamma(7);
    let p = m.transform_point3a(po);
    let p_err = float::transformed_point_error(m, po, err_o);
    let (w0, w1, w2) = (m.transform_point3a(v0), m.transform_point3a(v1), m.transform_point3a(v2));
    let cross = (w1 - w0).cross(w2 - w0);
    let det = m.matrix3.determinant();
    // cross(M·e1, M·e2) = det(M)·M⁻ᵀ·(e1 × e2): flip by sign(det) so a
    // mirrored node keeps glTF's "front = counter-clockwise in object space".
    let area2 = cross.length();
    let ng = if area2 > 0.0 { cross / area2 * det.signum() } else { Vec3A::Y };
    let ns = match &mesh.normals {
        Some(n) => {
            let [n0, n1, n2] = tri.map(|i| Vec3A::from(n[i as usize]));
            let no = n0 * b0 + n1 * b1 + n2 * b2;
            let nt = m.matrix3.inverse().transpose() * no;
            let l = nt.length();
            if l > 0.0 && l.is_finite() {
                let ns = nt / l;
                if ns.dot(ng) < 0.0 { -ns } else { ns }
            } else {
                ng
            }
        }
        None => ng,
    };
    SurfacePoint { p, p_err, ng, ns, instance, prim, b1, b2, time, tri_area: 0.5 * area2 }
}
