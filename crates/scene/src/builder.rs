//! Assemble a [`Scene`] in code: tests and the demo-scene program
//! (`sweep-scenegen`) use this instead of writing glTF by hand.
//!
//! ```
//! use sweep_scene::{builder::{look_at, translate_keys}, shapes, Material, SceneBuilder};
//! use sweep_math::{AnimatedTransform, Interpolation, Rgb, Vec3};
//!
//! let mut b = SceneBuilder::new();
//! let white = b.material(Material::diffuse("white", Rgb::splat(0.8)));
//! let floor = b.mesh(shapes::quad("floor", Vec3::new(-1.0, 0.0, 1.0), Vec3::X * 2.0, -Vec3::Z * 2.0, white));
//! b.instance("floor", floor, AnimatedTransform::identity());
//! let ball = b.mesh(shapes::uv_sphere("ball", Vec3::ZERO, 0.3, 24, 12, white));
//! let path = translate_keys(&[0.0, 2.0], &[Vec3::new(-0.5, 0.3, 0.0), Vec3::new(0.5, 0.3, 0.0)], Interpolation::Linear);
//! b.instance("ball", ball, AnimatedTransform::new(vec![path]));
//! b.camera_look_at(Vec3::new(0.0, 1.0, 4.0), Vec3::new(0.0, 0.5, 0.0), Vec3::Y, 0.7);
//! let scene = b.build();
//! assert_eq!(scene.animation_end, 2.0);
//! ```

use crate::model::{Camera, Instance, Material, Mesh, RenderHints, Scene};
use crate::punctual::PunctualLight;
use crate::texture::{Image, MaterialTextures, SceneTextures};
use std::path::PathBuf;
use sweep_math::{Affine3A, AnimatedTransform, Interpolation, Mat3A, NodeMotion, Quat, Track, Trs, Vec3};

/// Collects materials, meshes, instances and a camera, then [`build`]s a
/// [`Scene`] whose `source` is `"<builder>"`.
///
/// Indices returned by [`material`], [`mesh`] and [`instance`] are positions
/// in the scene's vectors, in insertion order.
///
/// [`build`]: SceneBuilder::build
/// [`material`]: SceneBuilder::material
/// [`mesh`]: SceneBuilder::mesh
/// [`instance`]: SceneBuilder::instance
#[derive(Clone, Debug, Default)]
pub struct SceneBuilder {
    materials: Vec<Material>,
    meshes: Vec<Mesh>,
    instances: Vec<Instance>,
    camera: Option<Camera>,
    hints: RenderHints,
    lights: Vec<PunctualLight>,
    textures: SceneTextures,
}

impl SceneBuilder {
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a punctual light; returns its index in `Scene::lights`.
    pub fn light(&mut self, l: PunctualLight) -> u32 {
        self.lights.push(l);
        self.lights.len() as u32 - 1
    }

    /// Add a decoded image; returns its index for [`crate::TextureRef::image`].
    pub fn image(&mut self, img: Image) -> u32 {
        self.textures.images.push(std::sync::Arc::new(img));
        self.textures.images.len() as u32 - 1
    }

    /// Give material `m` textures (over the factors it already has).
    pub fn textures(&mut self, m: u32, t: MaterialTextures) {
        self.textures.set(m, Some(t));
    }

    /// Add a material; returns its index for [`Mesh::material`].
    pub fn material(&mut self, m: Material) -> u32 {
        self.materials.push(m);
        self.materials.len() as u32 - 1
    }

    /// Add an object-space mesh; returns its index for [`instance`](Self::instance).
    pub fn mesh(&mut self, m: Mesh) -> u32 {
        self.meshes.push(m);
        self.meshes.len() as u32 - 1
    }

    /// Place mesh `mesh` in the world; returns the instance index.
    pub fn instance(&mut self, name: &str, mesh: u32, transform: AnimatedTransform) -> u32 {
        self.instances.push(Instance { name: name.into(), mesh, transform });
        self.instances.len() as u32 - 1
    }

    /// A fixed camera at `eye` looking at `target` (its −Z points there, its
    /// +Y is `up` made orthogonal), vertical field of view `yfov` radians.
    /// The node is written as TRS (see [`look_at_trs`]).
    pub fn camera_look_at(&mut self, eye: Vec3, target: Vec3, up: Vec3, yfov: f32) {
        let node = NodeMotion::from_trs(look_at_trs(eye, target, up));
        self.camera(Camera { name: "camera".into(), yfov, transform: AnimatedTransform::new(vec![node]) });
    }

    /// Set the camera (replaces any earlier one).
    pub fn camera(&mut self, c: Camera) {
        self.camera = Some(c);
    }

    /// Set the render hints (the file's root `extras`).
    pub fn hints(&mut self, h: RenderHints) {
        self.hints = h;
    }

    /// The scene. `animation_end` is the latest key time of any track in any
    /// instance's or the camera's chain (0 when nothing is animated).
    ///
    /// # Panics
    /// Only on builder misuse: no camera was set, an instance names a mesh
    /// that was never added, or a mesh names a material that was never added.
    pub fn build(self) -> Scene {
        let camera = self.camera.expect("SceneBuilder::build: no camera (call camera_look_at or camera first)");
        for i in &self.instances {
            assert!(
                (i.mesh as usize) < self.meshes.len(),
                "SceneBuilder::build: instance {:?} uses mesh {} but only {} meshes were added",
                i.name,
                i.mesh,
                self.meshes.len()
            );
        }
        for m in &self.meshes {
            assert!(
                (m.material as usize) < self.materials.len(),
                "SceneBuilder::build: mesh {:?} uses material {} but only {} materials were added",
                m.name,
                m.material,
                self.materials.len()
            );
        }
        let animation_end = self
            .instances
            .iter()
            .map(|i| &i.transform)
            .chain(std::iter::once(&camera.transform))
            .chain(self.lights.iter().map(|l| &l.transform))
            .flat_map(|t| t.chain.iter())
            .map(last_key)
            .fold(0.0f32, f32::max);
        Scene {
            source: PathBuf::from("<builder>"),
            meshes: self.meshes,
            materials: self.materials,
            instances: self.instances,
            camera,
            hints: self.hints,
            aspect_ratio: None,
            lights: self.lights,
            light_units: Default::default(),
            glass_mode: Default::default(),
            layering: Default::default(),
            multiscatter: false,
            glass: Vec::new(),
            animation_end,
            warnings: Vec::new(),
            textures: self.textures,
        }
    }
}

/// Latest key time of a node's tracks (0 when it has none).
fn last_key(n: &NodeMotion) -> f32 {
    let last = |t: Option<&[f32]>| t.and_then(|t| t.last().copied()).unwrap_or(0.0);
    last(n.translation.as_ref().map(|k| &k.times[..]))
        .max(last(n.rotation.as_ref().map(|k| &k.times[..])))
        .max(last(n.scale.as_ref().map(|k| &k.times[..])))
}

/// Camera-to-world (or object-to-world) matrix at `eye` whose −Z points at
/// `target` and whose +Y is `up` made orthogonal to the view direction.
///
/// Panics if `eye == target` or `up` is parallel to the view direction.
pub fn look_at(eye: Vec3, target: Vec3, up: Vec3) -> Affine3A {
    let r = look_at_rotation(eye, target, up);
    Affine3A::from_rotation_translation(r, eye)
}

/// [`look_at`] as a TRS (unit scale), for rest poses and rotation keys.
pub fn look_at_trs(eye: Vec3, target: Vec3, up: Vec3) -> Trs {
    Trs { translation: eye, rotation: look_at_rotation(eye, target, up), scale: Vec3::ONE }
}

/// The rotation of [`look_at`]: maps −Z to the view direction, +Y towards `up`.
pub fn look_at_rotation(eye: Vec3, target: Vec3, up: Vec3) -> Quat {
    let back = eye - target;
    assert!(back.length_squared() > 0.0, "look_at: eye and target coincide at {eye}");
    let z = back.normalize();
    let x = up.cross(z);
    assert!(x.length_squared() > 1e-12, "look_at: up {up} is parallel to the view direction");
    let x = x.normalize();
    let y = z.cross(x);
    Quat::from_mat3a(&Mat3A::from_cols(x.into(), y.into(), z.into())).normalize()
}

/// Expand per-key values into a track. For `Step`/`Linear`, `values` has one
/// entry per key. For `CubicSpline`, give either glTF's (in, value, out)
/// triples (3 per key) or one value per key, in which case Catmull-Rom
/// tangents are made (finite differences, zero at the ends).
///
/// Panics on builder misuse: wrong counts, key times not strictly increasing
/// or non-finite.
pub fn track<T: sweep_math::anim::Keyable + std::ops::Sub<Output = T> + std::ops::Mul<f32, Output = T>>(
    times: &[f32],
    values: &[T],
    interp: Interpolation,
) -> Track<T> {
    let values: Vec<T> = if interp == Interpolation::CubicSpline && values.len() == times.len() {
        let n = values.len();
        let mut v = Vec::with_capacity(3 * n);
        for i in 0..n {
            let tangent = if i == 0 || i + 1 == n {
                values[i] * 0.0
            } else {
                (values[i + 1] - values[i - 1]) * (1.0 / (times[i + 1] - times[i - 1]))
            };
            v.extend_from_slice(&[tangent, values[i], tangent]);
        }
        v
    } else {
        values.to_vec()
    };
    Track::new(times.to_vec(), values, interp).unwrap_or_else(|e| panic!("builder track: {e}"))
}

/// A node animated in translation only (rest = the first point, identity
/// rotation, unit scale). See [`track`] for the value layout and panics.
pub fn translate_keys(times: &[f32], points: &[Vec3], interp: Interpolation) -> NodeMotion {
    let t = track(times, points, interp);
    let rest = Trs { translation: t.eval(f32::NEG_INFINITY), ..Trs::default() };
    NodeMotion { translation: Some(t), ..NodeMotion::from_trs(rest) }
}

/// A node animated in rotation only (rest = the first rotation). Rotations
/// should be unit quaternions; `Linear` slerps along the shortest arc.
/// `CubicSpline` needs explicit (in, value, out) triples here.
pub fn rotate_keys(times: &[f32], rotations: &[Quat], interp: Interpolation) -> NodeMotion {
    let t = Track::new(times.to_vec(), rotations.to_vec(), interp).unwrap_or_else(|e| panic!("builder rotate_keys: {e}"));
    let rest = Trs { rotation: t.eval(f32::NEG_INFINITY), ..Trs::default() };
    NodeMotion { rotation: Some(t), ..NodeMotion::from_trs(rest) }
}

/// A node animated in scale only (rest = the first scale).
pub fn scale_keys(times: &[f32], scales: &[Vec3], interp: Interpolation) -> NodeMotion {
    let t = track(times, scales, interp);
    let rest = Trs { scale: t.eval(f32::NEG_INFINITY), ..Trs::default() };
    NodeMotion { scale: Some(t), ..NodeMotion::from_trs(rest) }
}

/// A static node from translation, rotation and scale.
pub fn trs(translation: Vec3, rotation: Quat, scale: Vec3) -> NodeMotion {
    NodeMotion::from_trs(Trs { translation, rotation, scale })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes;
    use sweep_math::Rgb;

    #[test]
    fn look_at_points_minus_z_at_target() {
        let (eye, target) = (Vec3::new(1.0, 2.0, 5.0), Vec3::new(0.0, 1.0, 0.0));
        for m in [look_at(eye, target, Vec3::Y), look_at_trs(eye, target, Vec3::Y).matrix()] {
            assert!((m.transform_point3(Vec3::ZERO) - eye).length() < 1e-6);
            let fwd = m.transform_vector3(-Vec3::Z);
            assert!((fwd - (target - eye).normalize()).length() < 1e-5, "{fwd}");
            let up = m.transform_vector3(Vec3::Y);
            assert!(up.y > 0.9 && up.dot(fwd).abs() < 1e-5);
            let right = m.transform_vector3(Vec3::X);
            assert!(right.x > 0.9, "looking towards −Z, +X is to the right: {right}");
        }
    }

    #[test]
    fn build_collects_and_finds_animation_end() {
        let mut b = SceneBuilder::new();
        let m = b.material(Material::diffuse("w", Rgb::splat(0.5)));
        let q = b.mesh(shapes::quad("q", Vec3::ZERO, Vec3::X, Vec3::Y, m));
        b.instance("a", q, AnimatedTransform::identity());
        let parent = rotate_keys(&[0.5, 3.5], &[Quat::IDENTITY, Quat::from_rotation_y(1.0)], Interpolation::Step);
        let child = translate_keys(&[0.0, 1.0, 2.0], &[Vec3::ZERO, Vec3::X, Vec3::Y], Interpolation::CubicSpline);
        b.instance("b", q, AnimatedTransform::new(vec![parent, child]));
        b.camera_look_at(Vec3::Z * 3.0, Vec3::ZERO, Vec3::Y, 0.6);
        let s = b.build();
        assert_eq!(s.source, PathBuf::from("<builder>"));
        assert_eq!(s.instances.len(), 2);
        assert_eq!(s.triangle_count(), 4);
        assert_eq!(s.animation_end, 3.5);
        assert!(s.camera.transform.as_fixed().is_some());
        let child = &s.instances[1].transform.chain[1];
        let tr = child.translation.as_ref().unwrap();
        assert_eq!(tr.values.len(), 9);
        assert_eq!(tr.eval(1.0), Vec3::X);
    }

    #[test]
    fn static_scene_ends_at_zero() {
        let mut b = SceneBuilder::new();
        b.camera_look_at(Vec3::Z, Vec3::ZERO, Vec3::Y, 0.6);
        assert_eq!(b.build().animation_end, 0.0);
    }

    #[test]
    #[should_panic(expected = "no camera")]
    fn build_without_camera_panics() {
        SceneBuilder::new().build();
    }
}
