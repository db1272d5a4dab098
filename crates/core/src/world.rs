//! Scene + acceleration + lights + camera: what an integrator queries.

use std::sync::{Arc, OnceLock};
use sweep_accel::{Accel, Hit, SurfacePoint};
use sweep_math::Ray;
use sweep_scene::{Effects, Scene, effects};
use sweep_shading::LightSet;

use crate::frame_cache::{DEFAULT_FRAME_CACHE_BYTES, FrameCache};
use crate::{CameraModel, RenderSettings};

/// Scene + acceleration + lights + camera for one job: what an integrator queries.
pub struct World {
    /// The scene.
    pub scene: Arc<Scene>,
    /// The render settings.
    pub settings: RenderSettings,
    /// The effects the scene calls for (effect analysis).
    pub effects: Effects,
    /// The emitters and how to sample them.
    pub lights: LightSet,
    /// The camera for the image size.
    pub camera: CameraModel,
    /// Shared acceleration structure when nothing moves in the whole render
    /// window; otherwise one per frame, kept across tasks in `frames`.
    shared: Option<Arc<Accel>>,
    /// The per-frame structures of a moving scene, kept across tasks
    /// (frame_cache.rs).
    frames: FrameCache,
}

/// A world restricted to one time window: the acceleration structure valid
/// for rays in it.
pub struct WindowView<'w> {
    /// The world the view is of.
    pub world: &'w World,
    /// The acceleration structure valid for the window.
    pub accel: Arc<Accel>,
}

impl World {
    /// The world of `scene` under `settings` (analyses effects, builds lights and, for a static scene, the one shared acceleration structure).
    pub fn new(scene: Arc<Scene>, mut settings: RenderSettings) -> World {
        // The light units in force are the settings' (a render is a
        // function of scene and settings); the scene's are only its default.
        let mut scene = scene;
        if scene.light_units != settings.light_units {
            Arc::make_mut(&mut scene).light_units = settings.light_units;
        }
        // Likewise the reading of glass without KHR_materials_volume.
        if scene.glass_mode != settings.glass {
            Arc::make_mut(&mut scene).set_glass_mode(settings.glass);
        }
        // And the weighting of a glTF dielectric's base under its layer.
        if scene.layering != settings.layering {
            Arc::make_mut(&mut scene).set_layering(settings.layering);
        }
        if scene.multiscatter != settings.multiscatter {
            Arc::make_mut(&mut scene).set_multiscatter(settings.multiscatter);
        }
        let window = settings.render_window();
        let effects = effects::analyze(&scene, window, settings.shutter);
        // PMC-ER's `direct = auto` on a scene with nothing specular: no
        // chain can run on anything but direct deposits, so `non-specular`.
        // With something specular it stays `auto` here, and the preprocess
        // decides (`Preprocess::direct_mode`: by the share of the light on
        // indirect diffuse paths).
        if settings.pmcer.direct == crate::settings::DirectMode::Auto && !effects.specular.enabled {
            settings.pmcer.direct = crate::settings::DirectMode::NonSpecular;
        }
        let lights = LightSet::new(&scene, window.0);
        let camera = CameraModel::new(scene.camera.clone(), settings.width, settings.height);
        let shared = (!effects.object_motion.enabled).then(|| Arc::new(Accel::build(&scene, window)));
        World { scene, settings, effects, lights, camera, shared, frames: FrameCache::new(DEFAULT_FRAME_CACHE_BYTES) }
    }

    /// The view for rays with times in `window`. A static scene shares one
    /// structure; a moving one gets a structure in which everything that is
    /// still during `window` (all of it, at a zero shutter) is baked in world
    /// space, so rays only pay for transforms where motion is real.
    pub fn view(&self, window: (f32, f32)) -> WindowView<'_> {
        let accel = match &self.shared {
            Some(a) => a.clone(),
            None => Arc::new(Accel::build(&self.scene, window)),
        };
        WindowView { world: self, accel }
    }

    /// The view of frame `k` (rays within its shutter): the shared
    /// structure of a static scene, else the frame's, built once and kept
    /// across tasks while it fits the cache's budget (frame_cache.rs).
    pub fn frame_view(&self, k: u32) -> WindowView<'_> {
        let accel = match &self.shared {
            Some(a) => a.clone(),
            None => self.frames.get_or_build(k, || Accel::build(&self.scene, self.settings.frame_window(k))),
        };
        WindowView { world: self, accel }
    }

    /// The per-frame structures kept (for tests and reports).
    pub fn frame_cache(&self) -> &FrameCache {
        &self.frames
    }
}

impl WindowView<'_> {
    /// The nearest surface along `ray`, with its surface point at the ray time.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<(Hit, SurfacePoint)> {
        let h = self.accel.intersect_in(&self.world.scene, ray)?;
        Some((h, self.accel.surface(&self.world.scene, &h, ray.time)))
    }
    /// Whether anything blocks `ray` within its extent.
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.accel.occluded_in(&self.world.scene, ray)
    }
}

/// Views for every frame of the render (the whole image sweep), built on
/// first use: a path at time t is traced in the structure of the frame whose
/// shutter contains t, so at a zero shutter everything is baked at that
/// instant (no per-ray interpolation) even though chains move between frames.
pub struct FrameViews<'w> {
    /// The world the views are of.
    pub world: &'w World,
    views: Vec<OnceLock<WindowView<'w>>>,
}

impl<'w> FrameViews<'w> {
    /// Views of every rendered frame of `world`, none built yet.
    pub fn new(world: &'w World) -> Self {
        let n = world.settings.frames().len();
        FrameViews { world, views: (0..n).map(|_| OnceLock::new()).collect() }
    }

    /// The frame whose shutter contains `time`, if any (None: outside the
    /// rendered range or in a closed-shutter gap); see [`crate::Timeline::frame_of`].
    #[inline]
    pub fn frame_at(&self, time: f32) -> Option<u32> {
        self.world.settings.timeline().frame_of(time)
    }

    /// The view of frame `k` (clamped to the rendered range).
    pub fn frame(&self, k: u32) -> &WindowView<'w> {
        let s = &self.world.settings;
        let i = (k.clamp(s.first_frame, s.end_frame - 1) - s.first_frame) as usize;
        self.views[i].get_or_init(|| self.world.frame_view(s.first_frame + i as u32))
    }

    /// The view for rays at `time` (that of the nearest frame if `time` is
    /// in no frame's shutter: callers reject such times first).
    pub fn at(&self, time: f32) -> &WindowView<'w> {
        self.frame(self.world.settings.timeline().frame_or_nearest(time))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_math::{Rgb, Vec3};
    use sweep_scene::{GlassDecision, GlassMode, Material, MaterialKind, SceneBuilder, shapes};

    /// A solid-read glass cube (as the loader leaves a closed mesh without
    /// KHR_materials_volume) under a light panel.
    fn scene() -> Scene {
        let mut b = SceneBuilder::new();
        let glass = b.material(Material {
            name: "Glass".into(),
            kind: MaterialKind::Glass { ior: 1.45, tint: Rgb::WHITE, thin: false },
            emission: Rgb::BLACK,
            double_sided: false,
        });
        let em = b.material(Material::emitter("light", Rgb::WHITE));
        let cube = b.mesh(shapes::cuboid("cube", Vec3::ZERO, Vec3::ONE, glass));
        let panel = b.mesh(shapes::quad("panel", Vec3::new(0.0, 3.0, 0.0), Vec3::X, Vec3::Z, em));
        b.instance("cube", cube, sweep_math::AnimatedTransform::identity());
        b.instance("panel", panel, sweep_math::AnimatedTransform::identity());
        b.camera_look_at(Vec3::new(0.5, 0.5, 5.0), Vec3::splat(0.5), Vec3::Y, 0.8);
        let mut s = b.build();
        s.glass.push(GlassDecision { material: glass, name: "Glass".into(), closed: true, consistently_oriented: true, meshes: vec!["cube".into()] });
        s
    }

    fn thin(w: &World) -> bool {
        matches!(w.scene.materials[0].kind, MaterialKind::Glass { thin: true, .. })
    }

    #[test]
    fn the_glass_setting_in_force_is_applied_to_the_scene() {
        let s = Arc::new(scene());
        let auto = World::new(s.clone(), RenderSettings::default());
        assert!(!thin(&auto), "auto keeps the loader's solid reading");
        let forced = World::new(s.clone(), RenderSettings { glass: GlassMode::Thin, ..RenderSettings::default() });
        assert!(thin(&forced), "thin forces the glTF reading");
        assert_eq!(forced.scene.glass_mode, GlassMode::Thin);
        assert!(!matches!(s.materials[0].kind, MaterialKind::Glass { thin: true, .. }), "the shared scene is not changed");
    }

    #[test]
    fn the_layering_in_force_is_applied_to_the_scene() {
        use sweep_scene::{Layering, Pbr};
        let mut s = scene();
        s.materials[0].kind = MaterialKind::Pbr(Pbr { metallic: 0.0, roughness: 0.5, ..Pbr::default() });
        let s = Arc::new(s);
        let layering = |w: &World| match &w.scene.materials[0].kind {
            MaterialKind::Pbr(p) => p.layering,
            k => panic!("{k:?}"),
        };
        assert_eq!(layering(&World::new(s.clone(), RenderSettings::default())), Layering::Cycles);
        let r = World::new(s.clone(), RenderSettings { layering: Layering::Reciprocal, ..RenderSettings::default() });
        assert_eq!((layering(&r), r.scene.layering), (Layering::Reciprocal, Layering::Reciprocal));
    }

    /// Settings serialised before the layering existed (no field) rendered
    /// reciprocally and read so; `Cycles` is written out and read back.
    #[test]
    fn settings_without_a_layering_read_as_reciprocal() {
        use sweep_scene::Layering;
        let cycles = serde_json::to_string(&RenderSettings::default()).unwrap();
        assert!(cycles.contains("\"layering\":\"cycles\""), "{cycles}");
        let back: RenderSettings = serde_json::from_str(&cycles).unwrap();
        assert_eq!(back.layering, Layering::Cycles);
        let old = serde_json::to_string(&RenderSettings { layering: Layering::Reciprocal, ..RenderSettings::default() }).unwrap();
        assert!(!old.contains("layering"), "{old}");
        let back: RenderSettings = serde_json::from_str(&old).unwrap();
        assert_eq!(back.layering, Layering::Reciprocal);
        assert_eq!(serde_json::to_string(&back).unwrap(), old, "re-serialises unchanged");
    }

    /// A job folder written before `chain_energy` existed rendered with the
    /// paper's Ẽ: its settings read κ = 1, not today's default.
    #[test]
    fn settings_without_a_chain_energy_read_as_one() {
        let now = serde_json::to_value(RenderSettings::default()).unwrap();
        assert_eq!(now["pmcer"]["chain_energy"], serde_json::json!(2.0));
        let mut old = now.clone();
        old["pmcer"].as_object_mut().unwrap().remove("chain_energy");
        let back: RenderSettings = serde_json::from_value(old).unwrap();
        assert_eq!(back.pmcer.chain_energy, 1.0);
        assert_eq!(RenderSettings { pmcer: crate::PmcerSettings { chain_energy: 2.0, ..back.pmcer.clone() }, ..back }, RenderSettings::default());
    }

    /// A moving scene's frame structures are built once per frame and
    /// kept across tasks (frame_cache.rs): a second task's views of the
    /// same frames are the very structures, and they answer rays exactly
    /// as a structure built afresh for the frame's window does.
    #[test]
    fn frame_structures_are_built_once_and_answer_as_a_fresh_build() {
        use sweep_math::{AnimatedTransform, Interpolation, Ray, Vec3A};
        let mut b = SceneBuilder::new();
        let m = b.material(Material::emitter("light", Rgb::WHITE));
        let q = b.mesh(shapes::quad("q", Vec3::new(-0.5, 0.0, -0.5), Vec3::X, Vec3::Z, m));
        let times = [0.0, 0.1];
        let pts = [Vec3::ZERO, Vec3::new(0.3, 0.0, 0.0)];
        b.instance("q", q, AnimatedTransform::new(vec![sweep_scene::builder::translate_keys(&times, &pts, Interpolation::Linear)]));
        b.camera_look_at(Vec3::new(0.0, 1.0, 5.0), Vec3::ZERO, Vec3::Y, 0.8);
        let w = World::new(Arc::new(b.build()), RenderSettings { end_frame: 3, ..RenderSettings::default() });
        for _task in 0..2 {
            let v = FrameViews::new(&w);
            for k in 0..3 {
                v.frame(k);
            }
        }
        assert_eq!(w.frame_cache().builds(), 3, "one build per frame over two tasks");
        assert!(Arc::ptr_eq(&w.frame_view(2).accel, &FrameViews::new(&w).frame(2).accel));
        // Straight down at x = 0.55: on the quad at frames 1 and 2 (moved
        // right by 0.1 and 0.2), past its edge at frame 0.
        for k in 0..3u32 {
            let fresh = w.view(w.settings.frame_window(k));
            let t = w.settings.frame_window(k).0;
            let ray = Ray::new(Vec3A::new(0.55, 1.0, 0.0), Vec3A::new(0.0, -1.0, 0.0), t);
            let kept = w.frame_view(k).intersect(&ray).map(|(h, _)| h.t);
            assert_eq!(kept, fresh.intersect(&ray).map(|(h, _)| h.t), "frame {k}");
            assert_eq!(kept.is_some(), k > 0, "frame {k}");
        }
    }
}
