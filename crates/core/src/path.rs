//! Light paths as the Markov chains see them (algorithm.md §2).
//!
//! Stored eye first: `v[0]` is the pinhole, `v[n-1]` the emitting vertex.
//! Each surface vertex keeps its object-space identity (instance, triangle,
//! barycentrics) next to its world position at the path's time, so a path can
//! be re-evaluated exactly, and moved rigidly in time.
//!
//! The target function f is the luminance of the path's RGB contribution.
//! Every factor of f is either a colour (albedo, Fresnel-weighted specular
//! weight ρ, emitted radiance) or a scalar geometric factor. The colour
//! product [`Path::color`] is evaluated over the whole path; each
//! perturbation multiplies it by the geometric factors of the measure it
//! samples in (see `perturb/`), since unchanged factors cancel in the
//! Metropolis–Hastings ratio and scalars cancel in the deposit colour
//! c = f_RGB / f (eq. 2 of the paper, algorithm.md §3.2).

use sweep_accel::SurfacePoint;
use sweep_math::{Rgb, Vec3A};
use sweep_scene::{MaterialKind, Scene};
use sweep_shading::{Bsdf, Lobe, bsdf::Mode, fresnel::fr_dielectric};

/// What a vertex does in its path (Heckbert notation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VertexKind {
    /// The pinhole.
    Eye,
    /// Connectable scattering vertex, "D": the path took a non-delta lobe
    /// (Lambertian or glossy) here, so the vertex can be linked to any
    /// other and its colour is the full BSDF (`vertex_color`).
    Diffuse,
    /// The path took a delta lobe here (a mirror, smooth glass, or the
    /// delta lobe of a material that also has others, such as a smooth
    /// plastic's mirror layer), with that lobe: "S".
    Specular(Lobe),
    /// The emitting end of the path: "L".
    Light,
    /// The end of a path on a delta light (`Scene::lights[prim]`), reached
    /// only by next-event estimation: its position is fixed given the time
    /// (a point or spot light's, or for a directional light a stand-in far
    /// along the light's direction), no area measure, no normal ("L").
    DeltaLight,
}

/// One vertex of a path: its world position at the path time and its object-space identity.
#[derive(Clone, Copy, Debug)]
pub struct Vertex {
    /// What the vertex does.
    pub kind: VertexKind,
    /// World position at the path time.
    pub p: Vec3A,
    /// Bound on the rounding error of `p` (for offset ray origins).
    pub p_err: Vec3A,
    /// Geometric normal.
    pub ng: Vec3A,
    /// Shading normal.
    pub ns: Vec3A,
    /// Instance hit (`u32::MAX` for the eye).
    pub instance: u32,
    /// Triangle of the instance.
    pub prim: u32,
    /// Barycentric coordinate b1 on the triangle.
    pub b1: f32,
    /// Barycentric coordinate b2 on the triangle.
    pub b2: f32,
}

impl Vertex {
    /// The eye vertex at `p`.
    pub fn eye(p: Vec3A) -> Self {
        Vertex {
            kind: VertexKind::Eye,
            p,
            p_err: Vec3A::ZERO,
            ng: Vec3A::ZERO,
            ns: Vec3A::ZERO,
            instance: u32::MAX,
            prim: u32::MAX,
            b1: 0.0,
            b2: 0.0,
        }
    }
    /// A vertex of `kind` on the surface point `sp`.
    pub fn on_surface(kind: VertexKind, sp: &SurfacePoint) -> Self {
        Vertex {
            kind,
            p: sp.p,
            p_err: sp.p_err,
            ng: sp.ng,
            ns: sp.ns,
            instance: sp.instance,
            prim: sp.prim,
            b1: sp.b1,
            b2: sp.b2,
        }
    }
    /// The vertex of an area light at the point `ls` sampled on it.
    pub fn area_light(ls: &sweep_shading::lights::LightSample) -> Self {
        Vertex {
            kind: VertexKind::Light,
            p: ls.p,
            p_err: ls.p_err,
            ng: ls.n,
            ns: ls.n,
            instance: ls.instance,
            prim: ls.prim,
            b1: ls.b1,
            b2: ls.b2,
        }
    }
    /// The vertex of delta light `light` at `p`.
    pub fn delta_light(light: u32, p: Vec3A) -> Self {
        Vertex {
            kind: VertexKind::DeltaLight,
            p,
            p_err: Vec3A::ZERO,
            ng: Vec3A::ZERO,
            ns: Vec3A::ZERO,
            instance: u32::MAX,
            prim: light,
            b1: 0.0,
            b2: 0.0,
        }
    }
    /// Whether the vertex is an ideal specular one.
    pub fn is_specular(&self) -> bool {
        matches!(self.kind, VertexKind::Specular(_))
    }
    /// Spawn origin for a ray toward `w`, off this surface.
    pub fn spawn(&self, w: Vec3A) -> Vec3A {
        if self.kind == VertexKind::Eye {
            self.p
        } else {
            sweep_math::float::offset_ray_origin(self.p, self.p_err, self.ng, w)
        }
    }
}

/// A light path at one time, stored eye first.
#[derive(Clone, Debug)]
pub struct Path {
    /// The vertices, eye first.
    pub v: Vec<Vertex>,
    /// Continuous image position in pixels, (0,0) top-left.
    pub pixel: [f32; 2],
    /// The time of the light-transport event, seconds.
    pub time: f32,
    /// The rendered frame whose shutter contains `time`
    /// ([`crate::Timeline::frame_of`]), found once when the time is set;
    /// `None` if the time is in no rendered frame's shutter.
    pub frame: Option<u32>,
}

/// Path classes by Heckbert's notation read from the eye (algorithm.md §5).
impl Path {
    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.v.len()
    }
    /// Whether the path has no vertex.
    pub fn is_empty(&self) -> bool {
        self.v.is_empty()
    }
    /// The index of the pixel the path passes through, if on the film.
    pub fn pixel_index(&self, width: u32, height: u32) -> Option<usize> {
        let (x, y) = (self.pixel[0].floor(), self.pixel[1].floor());
        if x < 0.0 || y < 0.0 || x >= width as f32 || y >= height as f32 {
            return None;
        }
        Some(y as usize * width as usize + x as usize)
    }
    /// Index of the first non-specular vertex after the eye.
    pub fn first_connectable(&self) -> Option<usize> {
        (1..self.v.len()).find(|&i| !self.v[i].is_specular())
    }
    /// "E D S+ (D|L)": the eye sees a diffuse point lit through a specular chain
    /// — the caustic class (R_C2G counts these).
    pub fn is_caustic(&self) -> bool {
        let n = self.v.len();
        n >= 4
            && self.v[1].kind == VertexKind::Diffuse
            && self.v[2].is_specular()
            && (2..n).find(|&i| !self.v[i].is_specular()).is_some_and(|j| j >= 3)
    }
    /// Textual signature (for tests and logs): e.g. "EDSSL".
    pub fn signature(&self) -> String {
        self.v
            .iter()
            .map(|v| match v.kind {
                VertexKind::Eye => 'E',
                VertexKind::Diffuse => 'D',
                VertexKind::Specular(Lobe::Transmit) => 'T',
                VertexKind::Specular(_) => 'S',
                VertexKind::Light | VertexKind::DeltaLight => 'L',
            })
            .collect()
    }

    /// The colour product of f (everything but scalar geometry): emitted
    /// radiance ⊙ albedos ⊙ specular lobe weights ρ. For a delta light the
    /// emitted factor is its intensity toward the previous vertex, I(ω) with
    /// the spot falloff and the range (W/sr; E in W/m² for a directional
    /// light): the 1/r² is geometry, and there is no cosine at the light.
    pub fn color(&self, scene: &Scene) -> Rgb {
        let n = self.v.len();
        if n < 2 {
            return Rgb::BLACK;
        }
        let last = &self.v[n - 1];
        let mut c = match last.kind {
            VertexKind::Light => {
                let mat = scene.material_of(last.instance);
                let w_out = (self.v[n - 2].p - last.p).normalize_or_zero();
                let le = scene.emission_at(last.instance, last.prim, last.b1, last.b2);
                sweep_shading::lights::emitted(le, mat.double_sided, last.ng, w_out)
            }
            VertexKind::DeltaLight => {
                if last.prim as usize >= scene.lights.len() {
                    return Rgb::BLACK;
                }
                sweep_shading::lights::punctual_toward(scene, last.prim, self.time, self.v[n - 2].p).0
            }
            _ => return Rgb::BLACK,
        };
        for i in 1..n - 1 {
            let (to_eye, to_light) = self.dirs(i);
            c *= vertex_color(scene, &self.v[i], to_eye, to_light);
        }
        c
    }

    /// Unit directions from vertex i toward the eye side and the light side.
    pub fn dirs(&self, i: usize) -> (Vec3A, Vec3A) {
        let p = self.v[i].p;
        ((self.v[i - 1].p - p).normalize_or_zero(), (self.v[i + 1].p - p).normalize_or_zero())
    }
}

/// Colour factor of one scattering vertex for light arriving from
/// `to_light` and leaving toward `to_eye`: π·f_s of a connectable vertex —
/// the albedo of a Lambertian one (its 1/π is a scalar), the full BSDF of a
/// glossy one (a rough metal, plastic or glass: f depends on both
/// directions, so every perturbation that turns an edge at the vertex sees
/// its change here; the π is the same constant per connectable vertex as
/// for Lambert, so it cancels in every ratio and in the deposit colour) —
/// and ρ of a specular one. Zero where the geometric normal says the pair
/// is impossible (no leaks through shading normals).
pub fn vertex_color(scene: &Scene, v: &Vertex, to_eye: Vec3A, to_light: Vec3A) -> Rgb {
    let kind = scene.material_at(v.instance, v.prim, v.b1, v.b2);
    let (ge, gl) = (to_eye.dot(v.ng), to_light.dot(v.ng));
    match (&*kind, v.kind) {
        (MaterialKind::Diffuse { albedo }, VertexKind::Diffuse) => {
            if ge * gl > 0.0 { *albedo } else { Rgb::BLACK }
        }
        (MaterialKind::Pbr(_), VertexKind::Diffuse) => glossy_f(&kind, v.ns, v.ng, to_eye, to_light) * std::f32::consts::PI,
        (_, VertexKind::Specular(lobe)) => specular_rho(&kind, lobe, v.ns, v.ng, to_eye, to_light),
        _ => Rgb::BLACK,
    }
}

/// f_s(to_eye, to_light) of the non-delta lobes of `kind` (radiance
/// transport), without the cosine: the BSDF's f·|n_s·ω_i| divided by
/// |n_s·ω_i|, the cosine the perturbations' edge terms carry (`edge_terms`).
pub fn glossy_f(kind: &MaterialKind, ns: Vec3A, ng: Vec3A, to_eye: Vec3A, to_light: Vec3A) -> Rgb {
    let cos = ns.dot(to_light).abs();
    if !(cos > 0.0) {
        return Rgb::BLACK;
    }
    let f = Bsdf::new(kind, ns, ng).eval_cos_mode(to_eye, to_light, Mode::Radiance) / cos;
    if f.is_valid_radiance() { f } else { Rgb::BLACK }
}

/// Weight ρ of a delta lobe, as the radiance-transport BSDF (Veach 1997
/// §5.2): light from `to_light` leaving toward `to_eye`. Symmetric in the
/// sense that any tracing direction evaluates the same physical factor.
pub fn specular_rho(kind: &MaterialKind, lobe: Lobe, ns: Vec3A, ng: Vec3A, to_eye: Vec3A, to_light: Vec3A) -> Rgb {
    let (ge, gl) = (to_eye.dot(ng), to_light.dot(ng));
    match (kind, lobe) {
        (MaterialKind::Mirror { reflectance }, Lobe::Reflect) => {
            if ge * gl > 0.0 { *reflectance } else { Rgb::BLACK }
        }
        (MaterialKind::Glass { ior, tint, thin }, Lobe::Reflect) => {
            if ge * gl <= 0.0 {
                return Rgb::BLACK;
            }
            let n = if ge >= 0.0 { ns } else { -ns };
            let c = to_eye.dot(n).max(0.0);
            let e = if *thin || ge > 0.0 { *ior } else { 1.0 / ior };
            let _ = tint;
            Rgb::splat(fr_dielectric(c, e))
        }
        (MaterialKind::Glass { ior, tint, thin }, Lobe::Transmit) => {
            if ge * gl >= 0.0 {
                return Rgb::BLACK;
            }
            let n = if ge >= 0.0 { ns } else { -ns };
            let c = to_eye.dot(n).max(0.0);
            // Relative index seen from the eye side looking in.
            let e = if *thin || ge > 0.0 { *ior } else { 1.0 / ior };
            let f = fr_dielectric(c, e);
            let scale = if *thin { 1.0 } else { 1.0 / (e * e) };
            *tint * ((1.0 - f) * scale)
        }
        (MaterialKind::Pbr(_), Lobe::Reflect | Lobe::Transmit) => {
            // The metallic-roughness mixture's delta lobe (a smooth metal,
            // the mirror layer of a smooth plastic, smooth glass): its ρ as
            // the BSDF re-traces it (the sum over the components sharing
            // the direction), on the side the lobe names.
            let reflect = lobe == Lobe::Reflect;
            if (ge * gl > 0.0) != reflect || ge * gl == 0.0 {
                return Rgb::BLACK;
            }
            Bsdf::new(kind, ns, ng).follow(to_eye, lobe, Mode::Radiance).map_or(Rgb::BLACK, |(_, rho, _)| rho)
        }
        _ => Rgb::BLACK,
    }
}
