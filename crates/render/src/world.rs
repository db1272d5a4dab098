//! Scene + acceleration + lights + camera: what an integrator queries.

use std::sync::{Arc, OnceLock};
use sweep_accel::{Accel, Hit, SurfacePoint};
use sweep_math::Ray;
use sweep_scene::{Effects, Scene, effects};
use sweep_shading::LightSet;

use crate::{CameraModel, RenderSettings};

pub struct World {
    pub scene: Arc<Scene>,
    pub settings: RenderSettings,
    pub effects: Effects,
    pub lights: LightSet,
    pub camera: CameraModel,
    /// Shared acceleration structure when nothing moves in the whole render
    /// window; otherwise each task builds one for its own window.
    shared: Option<Arc<Accel>>,
    /// PMC-ER's preprocess, computed on first use: a pure function of
    /// scene, settings and seed, so every worker that needs it gets the same.
    preprocess: OnceLock<crate::pmcer::Preprocess>,
}

/// A world restricted to one time window: the acceleration structure valid
/// for rays in it.
pub struct WindowView<'w> {
    pub world: &'w World,
    pub accel: Arc<Accel>,
}

impl World {
    pub fn new(scene: Arc<Scene>, settings: RenderSettings) -> World {
        let window = settings.render_window();
        let effects = effects::analyze(&scene, window, settings.shutter);
        let lights = LightSet::new(&scene, window.0);
        let camera = CameraModel::new(scene.camera.clone(), settings.width, settings.height);
        let shared = (!effects.object_motion.enabled).then(|| Arc::new(Accel::build(&scene, window)));
        World { scene, settings, effects, lights, camera, shared, preprocess: OnceLock::new() }
    }

    pub fn preprocess(&self) -> &crate::pmcer::Preprocess {
        self.preprocess.get_or_init(|| crate::pmcer::preprocess::run(self))
    }

    /// Install a preprocess computed elsewhere (the coordinator's, served to
    /// workers). Returns false if one is already there (it is then kept: both
    /// are the same pure function of scene, settings and seed).
    pub fn set_preprocess(&self, p: crate::pmcer::Preprocess) -> bool {
        self.preprocess.set(p).is_ok()
    }

    /// Whether the integrator needs the PMC-ER preprocess at all.
    pub fn needs_preprocess(&self) -> bool {
        self.settings.integrator != crate::Integrator::Pt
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
}

impl WindowView<'_> {
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<(Hit, SurfacePoint)> {
        let h = self.accel.intersect(ray)?;
        Some((h, self.accel.surface(&self.world.scene, &h, ray.time)))
    }
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.accel.occluded(ray)
    }
}

/// Views for every frame of the render, built on first use: a path at time
/// t is traced in the structure of the frame whose shutter contains t, so
/// at a zero shutter everything is baked at that instant (no per-ray
/// interpolation) even though chains move between frames.
pub struct SweepView<'w> {
    pub world: &'w World,
    views: Vec<OnceLock<WindowView<'w>>>,
}

impl<'w> SweepView<'w> {
    pub fn new(world: &'w World) -> Self {
        let n = world.settings.frames().len();
        SweepView { world, views: (0..n).map(|_| OnceLock::new()).collect() }
    }

    /// The frame whose shutter contains `time`, if any (None: outside the
    /// rendered range or in a closed-shutter gap).
    pub fn frame_at(&self, time: f32) -> Option<u32> {
        let s = &self.world.settings;
        let x = (time - s.start) * s.fps;
        let k = if s.shutter > 0.0 { x.floor() } else { x.round() };
        if !k.is_finite() || k < s.first_frame as f32 || k >= s.end_frame as f32 {
            return None;
        }
        let k = k as u32;
        let (t0, t1) = s.frame_window(k);
        let inside = if s.shutter > 0.0 { time >= t0 && time <= t1 } else { (time - t0).abs() <= 1e-4 / s.fps };
        inside.then_some(k)
    }

    pub fn frame(&self, k: u32) -> &WindowView<'w> {
        let s = &self.world.settings;
        let i = (k.clamp(s.first_frame, s.end_frame - 1) - s.first_frame) as usize;
        self.views[i].get_or_init(|| self.world.view(s.frame_window(s.first_frame + i as u32)))
    }

    /// The view for rays at `time` (that of the nearest frame if `time` is
    /// in no frame's shutter: callers reject such times first).
    pub fn at(&self, time: f32) -> &WindowView<'w> {
        let s = &self.world.settings;
        let k = self.frame_at(time).unwrap_or_else(|| {
            let x = ((time - s.start) * s.fps).floor().max(0.0) as u32;
            x.clamp(s.first_frame, s.end_frame - 1)
        });
        self.frame(k)
    }
}
