//! The scene's lights for next-event estimation: area lights (every
//! triangle of every instance whose material emits) and delta lights
//! (`KHR_lights_punctual` point, spot and directional lights).
//!
//! One fixed distribution, proportional to power at the window start (so it
//! is the same for every sample), picks a light among all of them; an area
//! light then gives a point uniformly on its triangle at the sample's own
//! time, a delta light its one direction and distance from the receiver.
//! Weights are power/π: π·L·A (×2 double-sided) / π for a triangle, I·Ω/π
//! for a point or spot light (Ω = ∫ falloff dω, 4π for a point), and
//! E·πR²/π for a directional light (R: the radius of the scene's bounding
//! sphere, the disc of its light that can reach the scene).
//!
//! A delta light has no MIS partner (BSDF sampling never hits it): its
//! next-event estimate has weight 1, and an emitter hit never finds one.

use sweep_math::{AnimatedTransform, Rgb, Vec3A, float};
use sweep_sampling::{Distribution1D, warp};
use sweep_scene::{LightKind, Scene};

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

/// A delta light seen from a receiving point.
#[derive(Clone, Debug)]
pub struct DeltaSample {
    /// Index in `Scene::lights`.
    pub light: u32,
    /// Unit direction from the receiver toward the light.
    pub wi: Vec3A,
    /// Distance to the light (∞ for a directional light).
    pub dist: f32,
    /// The light's position (point and spot lights).
    pub p: Vec3A,
    /// What arrives at the receiver per unit area perpendicular to `wi`:
    /// I(−wi)/d² (W/m²) for point and spot lights, E for a directional one;
    /// zero beyond the light's range or outside a spot's cone.
    pub li: Rgb,
    /// Selection probability of this light.
    pub pmf: f32,
}

/// What [`LightSet::sample`] picked.
#[derive(Clone, Debug)]
pub enum Sampled {
    Area(LightSample),
    Delta(DeltaSample),
}

/// Radiant intensity (W/sr; W/m² for a directional light) of light `i`
/// toward the point `x` at time `t`, in the scene's light units, with the
/// spot falloff and the range cutoff applied; also the unit direction
/// from `x` to the light and the distance (∞ for a directional light).
/// Zero intensity when `x` is at the light's position.
pub fn punctual_toward(scene: &Scene, i: u32, t: f32, x: Vec3A) -> (Rgb, Vec3A, f32) {
    let light = &scene.lights[i as usize];
    let (p, axis) = light.frame(t);
    let scale = scene.light_units.scale();
    if let LightKind::Directional = light.kind {
        return (light.intensity * scale, -axis, f32::INFINITY);
    }
    let to = p - x;
    let d = to.length();
    if !(d > 0.0 && d.is_finite()) || !light.reaches(d) {
        return (Rgb::BLACK, Vec3A::Z, d);
    }
    let wi = to / d;
    let a = light.angular(axis.dot(-wi));
    (light.intensity * (scale * a), wi, d)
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
    /// Per instance: its material has an emissiveTexture (the radiance at a
    /// sampled point is looked up there).
    textured: Vec<bool>,
    /// Entries of the distribution after the triangles: `Scene::lights` in order.
    n_delta: usize,
    /// Radius of the scene's bounding sphere at the window start: where a
    /// directional light's stand-in vertex is put (far beyond it).
    radius: f32,
    centre: Vec3A,
}

impl LightSet {
    pub fn new(scene: &Scene, t0: f32) -> Self {
        let mut tris = Vec::new();
        let mut weights = Vec::new();
        let mut entry = Vec::new();
        let mut base = vec![None; scene.instances.len()];
        let mut emission = Vec::new();
        let mut textured = vec![false; scene.instances.len()];
        for (ii, inst) in scene.instances.iter().enumerate() {
            let mesh = &scene.meshes[inst.mesh as usize];
            let mat = &scene.materials[mesh.material as usize];
            if !mat.is_emissive() {
                emission.push((Rgb::BLACK, false));
                continue;
            }
            emission.push((mat.emission, mat.double_sided));
            textured[ii] = scene.textures.of(mesh.material).is_some_and(|t| t.emissive.is_some());
            base[ii] = Some(entry.len() as u32);
            let m = inst.transform.eval(t0);
            let sides = if mat.double_sided { 2.0 } else { 1.0 };
            // The selection weight's radiance: the emissive factor, times
            // the emissive image's mean when textured (a guess at the
            // triangle's mean; positive wherever a texel emits).
            let le = match scene.textures.of(mesh.material).and_then(|t| t.emissive.as_ref()) {
                Some(r) => {
                    let m = scene.textures.images.get(r.image as usize).map_or([1.0; 4], |i| i.mean());
                    mat.emission * Rgb::new(m[0], m[1], m[2])
                }
                None => mat.emission,
            };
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
                weights.push(le.luminance() as f64 * area as f64 * sides);
                seen.insert(key, tris.len() as u32);
                entry.push(tris.len() as u32);
                tris.push(LightTri { instance: ii as u32, prim: pi as u32, v });
            }
        }
        let (centre, radius) = bounding_sphere(scene, t0);
        let scale = scene.light_units.scale() as f64;
        for l in &scene.lights {
            let lum = l.intensity.luminance() as f64 * scale;
            weights.push(match l.kind {
                LightKind::Directional => lum * (radius as f64).powi(2),
                _ => lum * l.solid_angle() as f64 / std::f64::consts::PI,
            });
        }
        let transforms = scene.instances.iter().map(|i| i.transform.clone()).collect();
        LightSet {
            tris,
            dist: Distribution1D::new(&weights),
            entry,
            base,
            transforms,
            emission,
            textured,
            n_delta: scene.lights.len(),
            radius,
            centre,
        }
    }

    /// Number of delta lights.
    pub fn delta_count(&self) -> usize {
        self.n_delta
    }

    /// Where a path vertex stands for directional light seen along `wi`
    /// from `x`: far beyond the scene, so that every edge toward it is
    /// parallel to `wi` to within f32 precision.
    pub fn far_point(&self, x: Vec3A, wi: Vec3A) -> Vec3A {
        x + wi * (1.0e3 * (self.radius + (x - self.centre).length() + 1.0))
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

    /// Pick a light for the receiver at `x` (its position matters only to
    /// delta lights): an area light gives a point on it, a delta light its
    /// direction and arriving intensity (`None` when the pick is degenerate).
    pub fn sample(&self, scene: &Scene, u_sel: f32, u: [f32; 2], time: f32, x: Vec3A) -> Option<Sampled> {
        let (i, pmf) = self.dist.sample(u_sel)?;
        if i >= self.tris.len() {
            let light = (i - self.tris.len()) as u32;
            let (intensity, wi, dist) = punctual_toward(scene, light, time, x);
            let li = if dist.is_finite() { intensity / (dist * dist) } else { intensity };
            let p = if dist.is_finite() { x + wi * dist } else { self.far_point(x, wi) };
            return Some(Sampled::Delta(DeltaSample { light, wi, dist, p, li, pmf }));
        }
        let mut ls = self.sample_area(i, pmf, u, time)?;
        // The radiance at the sampled point, texels included (the power
        // the selection is proportional to uses the emissive factor, an
        // upper bound of it: any pmf that is positive wherever light is
        // emitted keeps the estimate unbiased).
        if self.textured[ls.instance as usize] {
            ls.emission = scene.emission_at(ls.instance, ls.prim, ls.b1, ls.b2);
        }
        Some(Sampled::Area(ls))
    }

    fn sample_area(&self, i: usize, pmf: f32, u: [f32; 2], time: f32) -> Option<LightSample> {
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

/// Centre and radius of a sphere around every instance's vertices at `t`
/// (the box's circumsphere; a heuristic for directional lights' weight).
fn bounding_sphere(scene: &Scene, t: f32) -> (Vec3A, f32) {
    let (mut lo, mut hi) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
    for inst in &scene.instances {
        let m = inst.transform.eval(t);
        for p in &scene.meshes[inst.mesh as usize].positions {
            let w = m.transform_point3a(Vec3A::from(*p));
            if w.is_finite() {
                lo = lo.min(w);
                hi = hi.max(w);
            }
        }
    }
    if !(lo.cmple(hi).all()) {
        return (Vec3A::ZERO, 1.0);
    }
    let c = (lo + hi) * 0.5;
    (c, ((hi - lo).length() * 0.5).max(1e-3))
}
