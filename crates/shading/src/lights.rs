//! Area lights: every triangle of every instance whose material emits.
//! Selected in proportion to power (luminance × area at the window start,
//! a fixed distribution, so it is the same for every sample), then a point
//! uniformly on the triangle at the sample's own time.

use sweep_math::{AnimatedTransform, Rgb, Vec3A, float};
use sweep_sampling::{Distribution1D, warp};
use sweep_scene::Scene;

#[derive(Clone, Debug)]
struct LightTri {
    instance: u32,
    prim: u32,
    v: [Vec3A; 3],
}

#[derive(Clone, Debug)]
pub struct LightSample {
    pub p: Vec3A,
    pub p_err: Vec3A,
    /// Front-face unit normal (the emitting side unless double-sided).
    pub n: Vec3A,
    pub emission: Rgb,
    pub double_sided: bool,
    /// Area-measure density of this point (selection pmf / triangle area).
    pub pdf_area: f32,
    pub instance: u32,
    pub prim: u32,
    pub b1: f32,
    pub b2: f32,
}

impl LightSample {
    /// Radiance leaving toward direction `w` (unit, away from the light).
    pub fn radiance_toward(&self, w: Vec3A) -> Rgb {
        emitted(self.emission, self.double_sided, self.n, w)
    }
}

/// One-sided emission on the front face (conventions.md, "Materials").
#[inline]
pub fn emitted(emission: Rgb, double_sided: bool, n_front: Vec3A, w: Vec3A) -> Rgb {
    if double_sided || n_front.dot(w) > 0.0 { emission } else { Rgb::BLACK }
}

pub struct LightSet {
    /// One entry per distinct emitting triangle (exact duplicates within an
    /// instance share one entry: a ray sees the surface once, so light
    /// sampling must count it once too).
    tris: Vec<LightTri>,
    dist: Distribution1D,
    /// Per light triangle of each emitting instance (in mesh order): its entry in `tris`.
    entry: Vec<u32>,
    /// Per instance: index of its first light triangle, if it emits.
    base: Vec<Option<u32>>,
    transforms: Vec<AnimatedTransform>,
    emission: Vec<(Rgb, bool)>,
}

impl LightSet {
    pub fn new(scene: &Scene, t0: f32) -> Self {
        let mut tris = Vec::new();
        let mut weights = Vec::new();
        let mut entry = Vec::new();
        let mut base = vec![None; scene.instances.len()];
        let mut emission = Vec::new();
        for (ii, inst) in scene.instances.iter().enumerate() {
            let mesh = &scene.meshes[inst.mesh as usize];
            let mat = &scene.materials[mesh.material as usize];
            if !mat.is_emissive() {
                emission.push((Rgb::BLACK, false));
                continue;
            }
            emission.push((mat.emission, mat.double_sided));
            base[ii] = Some(entry.len() as u32);
            let m = inst.transform.eval(t0);
            let sides = if mat.double_sided { 2.0 } else { 1.0 };
            let mut seen: std::collections::HashMap<[u32; 9], u32> = std::collections::HashMap::new();
            for (pi, t) in mesh.triangles.iter().enumerate() {
                let v = t.map(|i| Vec3A::from(mesh.positions[i as usize]));
                // Same three points in any order: the same surface.
                let mut pts = v.map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]);
                pts.sort();
                let key: [u32; 9] = [pts[0], pts[1], pts[2]].concat().try_into().unwrap_or([0; 9]);
                if let Some(&e) = seen.get(&key) {
                    entry.push(e);
                    continue;
                }
                let w = v.map(|p| m.transform_point3a(p));
                let area = 0.5 * (w[1] - w[0]).cross(w[2] - w[0]).length();
                weights.push(mat.emission.luminance() as f64 * area as f64 * sides);
                seen.insert(key, tris.len() as u32);
                entry.push(tris.len() as u32);
                tris.push(LightTri { instance: ii as u32, prim: pi as u32, v });
            }
        }
        let transforms = scene.instances.iter().map(|i| i.transform.clone()).collect();
        LightSet { tris, dist: Distribution1D::new(&weights), entry, base, transforms, emission }
    }

    pub fn is_empty(&self) -> bool {
        self.dist.is_empty()
    }
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// Selection probability of a triangle (0 if it does not emit).
    pub fn pmf(&self, instance: u32, prim: u32) -> f32 {
        match self.base.get(instance as usize).copied().flatten() {
            Some(b) => self.entry.get((b + prim) as usize).map_or(0.0, |&e| self.dist.pmf(e as usize)),
            None => 0.0,
        }
    }

    pub fn emission_of(&self, instance: u32) -> (Rgb, bool) {
        self.emission[instance as usize]
    }

    pub fn sample(&self, u_sel: f32, u: [f32; 2], time: f32) -> Option<LightSample> {
        let (i, pmf) = self.dist.sample(u_sel)?;
        let lt = &self.tris[i];
        let m = self.transforms[lt.instance as usize].eval(time);
        let (b1, b2) = {
            let (b0, b1) = warp::uniform_triangle(u);
            (b1, 1.0 - b0 - b1)
        };
        let b0 = 1.0 - b1 - b2;
        let po = lt.v[0] * b0 + lt.v[1] * b1 + lt.v[2] * b2;
        let err_o = ((lt.v[0] * b0).abs() + (lt.v[1] * b1).abs() + (lt.v[2] * b2).abs()) * float::gamma(7);
        let w = lt.v.map(|p| m.transform_point3a(p));
        let cross = (w[1] - w[0]).cross(w[2] - w[0]);
        let a2 = cross.length();
        if !(a2 > 0.0) || !a2.is_finite() {
            return None;
        }
        let n = cross / a2 * m.matrix3.determinant().signum();
        let (emission, double_sided) = self.emission[lt.instance as usize];
        Some(LightSample {
            p: m.transform_point3a(po),
            p_err: float::transformed_point_error(&m, po, err_o),
            n,
            emission,
            double_sided,
            pdf_area: pmf / (0.5 * a2),
            instance: lt.instance,
            prim: lt.prim,
            b1,
            b2,
        })
    }
}
