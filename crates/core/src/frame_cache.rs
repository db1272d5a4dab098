//! The acceleration structures of recently used frames, kept across tasks.
//!
//! A moving scene gets one structure per frame (`World::view`: everything
//! still during the frame's shutter is baked in world space, so rays pay
//! for transforms only where motion is real). Building one is not free: on
//! the chess scene at 64² × 4 frames, 29% of a `pmcer-time` task's time
//! was BVH builds (PLOC, reinsertion, CWBVH conversion; `perf`, session 9),
//! because every task rebuilt the structure of each frame its chains
//! visited, and `pt` rebuilt its frame's once per task. A structure is a
//! function of the scene and the frame's window alone, so a world keeps
//! the ones built, up to a byte budget, least recently used out first, and
//! a task builds only what no earlier task of the process did. The image
//! cannot change: a kept structure is the one the task would have built.

use std::sync::{Arc, Mutex};

use sweep_accel::Accel;

/// What a world keeps of frame structures by default: 1 GiB. The bundled
/// scenes have at most 4 428 triangles, so a frame's structure is well
/// under 1 MiB (about 90 bytes a triangle: CWBVH nodes, the reordered
/// triangles, their ids) and every frame of a shot stays; a frame bigger
/// than the budget is built per task, as without the cache.
pub const DEFAULT_FRAME_CACHE_BYTES: usize = 1 << 30;

/// Frame structures kept up to a byte budget (least recently used out first).
pub struct FrameCache {
    budget: usize,
    inner: Mutex<Inner>,
}

#[derive(Default)]
struct Inner {
    entries: Vec<Entry>,
    bytes: usize,
    tick: u64,
    builds: u64,
}

struct Entry {
    frame: u32,
    accel: Arc<Accel>,
    bytes: usize,
    used: u64,
}

impl FrameCache {
    /// An empty cache holding at most `budget` bytes of structures.
    pub fn new(budget: usize) -> FrameCache {
        FrameCache { budget, inner: Mutex::new(Inner::default()) }
    }

    /// Frame `frame`'s structure: the kept one, else `build()`'s (kept if
    /// it fits the budget). Two threads missing the same frame at once
    /// both build it (the lock is not held while building); the first one
    /// in is kept and both get that one.
    pub fn get_or_build(&self, frame: u32, build: impl FnOnce() -> Accel) -> Arc<Accel> {
        if let Some(a) = self.lookup(frame) {
            return a;
        }
        let a = Arc::new(build());
        let bytes = a.heap_bytes().max(1);
        let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        g.builds += 1;
        if let Some(e) = g.entries.iter().find(|e| e.frame == frame) {
            return e.accel.clone();
        }
        if bytes > self.budget {
            return a;
        }
        while g.bytes + bytes > self.budget {
            let Some(oldest) = g.entries.iter().enumerate().min_by_key(|(_, e)| e.used).map(|(i, _)| i) else { break };
            let e = g.entries.swap_remove(oldest);
            g.bytes -= e.bytes;
        }
        g.tick += 1;
        let used = g.tick;
        g.bytes += bytes;
        g.entries.push(Entry { frame, accel: a.clone(), bytes, used });
        a
    }

    fn lookup(&self, frame: u32) -> Option<Arc<Accel>> {
        let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        g.tick += 1;
        let tick = g.tick;
        let e = g.entries.iter_mut().find(|e| e.frame == frame)?;
        e.used = tick;
        Some(e.accel.clone())
    }

    /// Frames kept now, in no order.
    pub fn frames(&self) -> Vec<u32> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner()).entries.iter().map(|e| e.frame).collect()
    }

    /// Structures built through this cache so far (misses).
    pub fn builds(&self) -> u64 {
        self.inner.lock().unwrap_or_else(|e| e.into_inner()).builds
    }

    /// Bytes kept now.
    pub fn bytes(&self) -> usize {
        self.inner.lock().unwrap_or_else(|e| e.into_inner()).bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_math::{AnimatedTransform, Vec3};
    use sweep_scene::{Material, SceneBuilder, shapes};

    fn scene() -> sweep_scene::Scene {
        let mut b = SceneBuilder::new();
        let m = b.material(Material::emitter("light", sweep_math::Rgb::WHITE));
        let q = b.mesh(shapes::quad("q", Vec3::ZERO, Vec3::X, Vec3::Z, m));
        b.instance("q", q, AnimatedTransform::identity());
        b.camera_look_at(Vec3::new(0.0, 1.0, 5.0), Vec3::ZERO, Vec3::Y, 0.8);
        b.build()
    }

    #[test]
    fn a_kept_frame_is_not_built_again_and_the_least_recently_used_goes_first() {
        let sc = scene();
        let one = Accel::build(&sc, (0.0, 0.0)).heap_bytes();
        // Room for two frames' structures.
        let c = FrameCache::new(2 * one + one / 2);
        let build = || Accel::build(&sc, (0.0, 0.0));
        let a0 = c.get_or_build(0, build);
        let again = c.get_or_build(0, || panic!("frame 0 is kept"));
        assert!(Arc::ptr_eq(&a0, &again));
        c.get_or_build(1, build);
        // Touch 0, so 1 is the least recently used when 2 comes in.
        c.get_or_build(0, || panic!("frame 0 is kept"));
        c.get_or_build(2, build);
        let mut f = c.frames();
        f.sort();
        assert_eq!(f, vec![0, 2]);
        assert_eq!(c.builds(), 3);
        assert!(c.bytes() <= 2 * one + one / 2);
    }

    #[test]
    fn a_structure_over_the_budget_is_returned_but_not_kept() {
        let sc = scene();
        let c = FrameCache::new(1);
        let a = c.get_or_build(7, || Accel::build(&sc, (0.0, 0.0)));
        assert!(a.heap_bytes() > 1);
        assert!(c.frames().is_empty());
        assert_eq!(c.bytes(), 0);
        c.get_or_build(7, || Accel::build(&sc, (0.0, 0.0)));
        assert_eq!(c.builds(), 2);
    }
}
