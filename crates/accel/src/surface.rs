//! The geometry of a hit: point with its rounding-error bound, geometric and
//! shading normals, all in world space at the ray's time.

use crate::{Accel, Hit};
use sweep_math::{Affine3A, Mat3A, Vec3A, float};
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
        match self.fixed_frame(hit.instance) {
            // A fixed instance's det M and M⁻ᵀ were derived once at build.
            Some(f) => surface_with(scene, &f.m, f.det, || f.normal, hit.instance, hit.prim, hit.b1, hit.b2, time),
            None => {
                let m = scene.instances[hit.instance as usize].transform.eval(time);
                surface_at(scene, &m, hit.instance, hit.prim, hit.b1, hit.b2, time)
            }
        }
    }
}

/// A transform with what [`surface_at`] derives from it: det M (its sign
/// keeps the front side under mirroring) and the normal matrix M⁻ᵀ.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceFrame {
    pub m: Affine3A,
    pub det: f32,
    pub normal: Mat3A,
}

impl SurfaceFrame {
    pub fn new(m: Affine3A) -> Self {
        SurfaceFrame { m, det: m.matrix3.determinant(), normal: normal_matrix(&m) }
    }
}

/// M⁻ᵀ, which carries normals (pbrt-v4 §3.10.3).
#[inline]
fn normal_matrix(m: &Affine3A) -> Mat3A {
    m.matrix3.inverse().transpose()
}

/// Rebuild the surface point at barycentrics (b1, b2) of a triangle under
/// transform `m`: exact for any instant, which is what makes re-evaluating a
/// stored path (or moving it rigidly in time) possible.
pub fn surface_at(scene: &Scene, m: &Affine3A, instance: u32, prim: u32, b1: f32, b2: f32, time: f32) -> SurfacePoint {
    surface_with(scene, m, m.matrix3.determinant(), || normal_matrix(m), instance, prim, b1, b2, time)
}

/// [`surface_at`] with det M given and M⁻ᵀ on demand (only meshes with
/// shading normals need it): the same arithmetic, so the same bits.
#[allow(clippy::too_many_arguments)]
#[inline]
fn surface_with(
    scene: &Scene,
    m: &Affine3A,
    det: f32,
    normal: impl Fn() -> Mat3A,
    instance: u32,
    prim: u32,
    b1: f32,
    b2: f32,
    time: f32,
) -> SurfacePoint {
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
    // cross(M·e1, M·e2) = det(M)·M⁻ᵀ·(e1 × e2): flip by sign(det) so a
    // mirrored node keeps glTF's "front = counter-clockwise in object space".
    let area2 = cross.length();
    let ng = if area2 > 0.0 { cross / area2 * det.signum() } else { Vec3A::Y };
    let ns = match &mesh.normals {
        Some(n) => {
            let [n0, n1, n2] = tri.map(|i| Vec3A::from(n[i as usize]));
            let no = n0 * b0 + n1 * b1 + n2 * b2;
            let nt = normal() * no;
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
    let ns = match scene.textures.of(mesh.material).and_then(|t| t.normal.as_ref()) {
        Some((r, scale)) => normal_mapped(scene, mesh, r, *scale, prim, b1, b2, normal(), ng).unwrap_or(ns),
        None => ns,
    };
    SurfacePoint { p, p_err, ng, ns, instance, prim, b1, b2, time, tri_area: 0.5 * area2 }
}

/// The shading normal a tangent-space normal map gives at (b1, b2) of
/// triangle `prim` (glTF 2.0 §3.9.3): n = normalize(x·T + y·B + z·N) in
/// object space with the texel (x, y, z) = (2·rgb − 1)·(scale, scale, 1),
/// N the interpolated vertex normal (the face normal without NORMAL), T
/// the interpolated tangent made orthogonal to N and B = w·N × T; carried
/// to the world by M⁻ᵀ (`normal`) like any normal, and put on the front
/// side of `ng`. None when the mesh has no tangents or the frame
/// degenerates (the unmapped normal is used).
#[allow(clippy::too_many_arguments)]
fn normal_mapped(
    scene: &Scene,
    mesh: &sweep_scene::Mesh,
    r: &sweep_scene::TextureRef,
    scale: f32,
    prim: u32,
    b1: f32,
    b2: f32,
    normal: Mat3A,
    ng: Vec3A,
) -> Option<Vec3A> {
    let c = mesh.tangents.as_ref()?.get(prim as usize)?;
    let tri = mesh.triangles[prim as usize];
    let b0 = 1.0 - b1 - b2;
    let v3 = |t: [f32; 4]| Vec3A::new(t[0], t[1], t[2]);
    let t = v3(c[0]) * b0 + v3(c[1]) * b1 + v3(c[2]) * b2;
    let n = match &mesh.normals {
        Some(nv) => {
            let [n0, n1, n2] = tri.map(|i| Vec3A::from(nv[i as usize]));
            n0 * b0 + n1 * b1 + n2 * b2
        }
        None => {
            let [v0, v1, v2] = tri.map(|i| Vec3A::from(mesh.positions[i as usize]));
            (v1 - v0).cross(v2 - v0)
        }
    }
    .normalize_or_zero();
    let t = (t - n * n.dot(t)).normalize_or_zero();
    if t == Vec3A::ZERO || n == Vec3A::ZERO {
        return None;
    }
    let b = n.cross(t) * c[0][3];
    let x = scene.textures.sample(r, mesh.uv_at(r.tex_coord, prim, b1, b2));
    let m = [(2.0 * x[0] - 1.0) * scale, (2.0 * x[1] - 1.0) * scale, 2.0 * x[2] - 1.0];
    let w = (normal * (t * m[0] + b * m[1] + n * m[2])).normalize_or_zero();
    if w == Vec3A::ZERO || !w.is_finite() {
        return None;
    }
    Some(if w.dot(ng) < 0.0 { -w } else { w })
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_math::{AnimatedTransform, Quat, Rgb, Vec3};
    use sweep_scene::{Material, SceneBuilder, builder::trs, shapes};

    /// A fixed instance's hits are shaded with the det M and M⁻ᵀ cached at
    /// build; they must be exactly (bit for bit) what `surface_at` derives
    /// from M on the spot, including under a mirroring, non-uniform scale.
    #[test]
    fn cached_frame_shades_fixed_instances_exactly_as_surface_at() {
        let mut b = SceneBuilder::new();
        let m = b.material(Material::diffuse("d", Rgb::splat(0.5)));
        let sphere = b.mesh(shapes::uv_sphere("s", Vec3::ZERO, 1.0, 12, 8, m));
        let r = Quat::from_rotation_y(0.7) * Quat::from_rotation_x(-0.4);
        b.instance("a", sphere, AnimatedTransform::new(vec![trs(Vec3::new(0.3, -0.2, 1.0), r, Vec3::new(1.5, 0.4, 2.0))]));
        b.instance("b", sphere, AnimatedTransform::new(vec![trs(Vec3::new(-2.0, 0.5, 0.0), r, Vec3::new(-1.0, 0.7, 0.9))]));
        b.camera_look_at(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, 0.7);
        let scene = b.build();
        let accel = Accel::build(&scene, (0.0, 0.0));
        let mut n = 0;
        for inst in 0..2u32 {
            assert!(accel.fixed_frame(inst).is_some(), "instance {inst} should be baked");
            let m = scene.instances[inst as usize].transform.eval(0.0);
            for prim in (0..scene.meshes[0].triangles.len() as u32).step_by(7) {
                let hit = Hit { t: 1.0, instance: inst, prim, b1: 0.3, b2: 0.25 };
                let a = accel.surface(&scene, &hit, 0.0);
                let e = surface_at(&scene, &m, inst, prim, 0.3, 0.25, 0.0);
                assert_eq!(
                    (a.p, a.p_err, a.ng, a.ns, a.tri_area),
                    (e.p, e.p_err, e.ng, e.ns, e.tri_area),
                    "instance {inst}, triangle {prim}"
                );
                n += 1;
            }
        }
        assert!(n > 20);
    }
}
