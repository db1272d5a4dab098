//! Ray-casting throughput of [`Accel`] (rays per second).
//!
//! Scenes: the bundled `cornell-caustics` (4 428 triangles, one moving glass
//! ball) and a synthetic field of 100 finely tessellated spheres (~96 k
//! triangles, a quarter of them bobbing up and down).
//!
//! Builds: `static` = window [0, 0] (everything baked into one world-space
//! BVH) and `moving` = window covering the whole animation (moving instances
//! go through the top-level BVH and a per-ray transform). Both are queried
//! with the *same* rays, all at time 0, so their answers agree and the
//! difference is the cost of the two-level path alone.
//!
//! Ray sets (2^16 rays each, precomputed so only traversal is timed):
//! - `primary`: one jittered camera ray per pixel of a 256×256 image, in
//!   scanline order (coherent);
//! - `bounce`: origins uniform by area on all surfaces, cosine-distributed
//!   directions about the geometric normal (incoherent), closest hit;
//! - `shadow`: from those surface points to uniform points on the emitters,
//!   kept where both sides face each other, `occluded` on the segment.
//!
//! Each is timed on one thread (`1t`) and split over two scoped threads
//! (`2t`, the machine's core count).
//!
//! Run: `cargo bench -p sweep-accel --bench raycast -- --warm-up-time 1 --measurement-time 3`
//!
//! On a machine shared with other builds, wall-clock figures swing with the
//! load. `SWEEP_BENCH_CLOCK=cpu` times with the process's CPU clock instead
//! (groups prefixed `cpu/`, one thread only): rays per CPU-second, which a
//! neighbour's compile hardly moves (it still pollutes caches a little).

use criterion::measurement::Measurement;
use sweep_bench_clock::{CpuTime, cpu_clock_requested};
use criterion::{BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;
use sweep_accel::{Accel, surface::surface_at};
use sweep_math::{AnimatedTransform, Frame, Interpolation, Ray, Vec3, Vec3A, float};
use sweep_sampling::{Distribution1D, Stream, warp};
use sweep_scene::builder::{translate_keys, trs};
use sweep_scene::{Material, Scene, SceneBuilder, shapes};

const N_RAYS: usize = 1 << 16;
const IMAGE: u32 = 256;
const SHADOW_EPS: f32 = 1e-4;

fn caustics() -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cornell-caustics/cornell-caustics.gltf");
    sweep_scene::load(&path).unwrap_or_else(|e| panic!("loading {}: {e}", path.display()))
}

/// 10 × 10 spheres (960 triangles each) on a floor under a square light;
/// every fourth sphere bobs up and down over [0, 2] s.
fn sphere_field() -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", sweep_math::Rgb::splat(0.7)));
    let light = b.material(Material::emitter("light", sweep_math::Rgb::splat(10.0)));
    let floor = b.mesh(shapes::quad("floor", Vec3::new(-6.0, 0.0, 6.0), Vec3::X * 12.0, -Vec3::Z * 12.0, white));
    b.instance("floor", floor, AnimatedTransform::identity());
    // Facing down (X × Z = −Y).
    let lq = b.mesh(shapes::quad("light", Vec3::new(-2.0, 6.0, -2.0), Vec3::X * 4.0, Vec3::Z * 4.0, light));
    b.instance("light", lq, AnimatedTransform::identity());
    let ball = b.mesh(shapes::uv_sphere("ball", Vec3::ZERO, 0.4, 40, 13, white));
    for i in 0..10 {
        for j in 0..10 {
            let c = Vec3::new(-4.5 + i as f32, 0.4, -4.5 + j as f32);
            let node = if (i + j) % 4 == 0 {
                translate_keys(&[0.0, 1.0, 2.0], &[c, c + Vec3::Y * 0.8, c], Interpolation::Linear)
            } else {
                trs(c, sweep_math::Quat::IDENTITY, Vec3::ONE)
            };
            b.instance(&format!("ball {i} {j}"), ball, AnimatedTransform::new(vec![node]));
        }
    }
    b.camera_look_at(Vec3::new(0.0, 4.5, 9.0), Vec3::new(0.0, 0.0, 0.0), Vec3::Y, 50f32.to_radians());
    b.build()
}

struct Rays {
    primary: Vec<Ray>,
    bounce: Vec<Ray>,
    shadow: Vec<Ray>,
}

/// World-space area of every (instance, triangle) at time 0, optionally only emitters.
fn triangle_table(scene: &Scene, emitters_only: bool) -> (Vec<(u32, u32)>, Distribution1D) {
    let mut ids = Vec::new();
    let mut w = Vec::new();
    for (ii, inst) in scene.instances.iter().enumerate() {
        if emitters_only && !scene.material_of(ii as u32).is_emissive() {
            continue;
        }
        let m = inst.transform.eval(0.0);
        let mesh = &scene.meshes[inst.mesh as usize];
        for (pi, t) in mesh.triangles.iter().enumerate() {
            let [a, b, c] = t.map(|i| m.transform_point3a(mesh.positions[i as usize].into()));
            ids.push((ii as u32, pi as u32));
            w.push(0.5 * (b - a).cross(c - a).length() as f64);
        }
    }
    (ids, Distribution1D::new(&w))
}

fn sample_surface(
    scene: &Scene,
    table: &(Vec<(u32, u32)>, Distribution1D),
    rng: &mut Stream,
) -> sweep_accel::SurfacePoint {
    let (k, _) = table.1.sample(rng.next_f32()).expect("scene has area");
    let (inst, prim) = table.0[k];
    let (b1, b2) = warp::uniform_triangle(rng.next_2d());
    let m = scene.instances[inst as usize].transform.eval(0.0);
    surface_at(scene, &m, inst, prim, b1, b2, 0.0)
}

fn make_rays(scene: &Scene) -> Rays {
    // Primary: pinhole camera at t = 0, as crates/core/src/camera.rs.
    let cam = scene.camera.transform.eval(0.0);
    let tan = (scene.camera.yfov * 0.5).tan();
    let mut rng = Stream::from_keys(&[0xbe7c, 1]);
    let mut primary = Vec::with_capacity(N_RAYS);
    for y in 0..IMAGE {
        for x in 0..IMAGE {
            let [jx, jy] = rng.next_2d();
            let sx = (2.0 * (x as f32 + jx) / IMAGE as f32 - 1.0) * tan;
            let sy = (1.0 - 2.0 * (y as f32 + jy) / IMAGE as f32) * tan;
            let d = cam.transform_vector3a(Vec3A::new(sx, sy, -1.0)).normalize();
            primary.push(Ray::new(cam.translation, d, 0.0));
        }
    }
    let surfaces = triangle_table(scene, false);
    let lights = triangle_table(scene, true);
    let mut rng = Stream::from_keys(&[0xbe7c, 2]);
    let mut bounce = Vec::with_capacity(N_RAYS);
    while bounce.len() < N_RAYS {
        let sp = sample_surface(scene, &surfaces, &mut rng);
        let w = Frame::from_z(sp.ng).to_world(warp::cosine_hemisphere(rng.next_2d()));
        bounce.push(Ray::new(sp.spawn_origin(w), w, 0.0));
    }
    let mut rng = Stream::from_keys(&[0xbe7c, 3]);
    let mut shadow = Vec::with_capacity(N_RAYS);
    while shadow.len() < N_RAYS {
        let sp = sample_surface(scene, &surfaces, &mut rng);
        let lp = sample_surface(scene, &lights, &mut rng);
        let to = lp.p - sp.p;
        let d2 = to.length_squared();
        if d2 <= 0.0 {
            continue;
        }
        let wi = to / d2.sqrt();
        if sp.ng.dot(wi) <= 0.0 || lp.ng.dot(-wi) <= 0.0 {
            continue;
        }
        let o = sp.spawn_origin(wi);
        let target = float::offset_ray_origin(lp.p, lp.p_err, lp.ng, o - lp.p);
        shadow.push(Ray::segment(o, target - o, 1.0 - SHADOW_EPS, 0.0));
    }
    Rays { primary, bounce, shadow }
}

fn count_hits(accel: &Accel, rays: &[Ray]) -> u64 {
    let mut n = 0u64;
    for r in rays {
        if let Some(h) = accel.intersect(r) {
            black_box(&h);
            n += 1;
        }
    }
    n
}

fn count_occluded(accel: &Accel, rays: &[Ray]) -> u64 {
    rays.iter().filter(|r| accel.occluded(r)).count() as u64
}

/// `f` over `rays` on `threads` scoped threads (contiguous halves).
fn run(threads: usize, rays: &[Ray], f: &(dyn Fn(&[Ray]) -> u64 + Sync)) -> u64 {
    if threads == 1 {
        return f(rays);
    }
    let chunk = rays.len().div_ceil(threads);
    std::thread::scope(|s| {
        let hs: Vec<_> = rays.chunks(chunk).map(|c| s.spawn(move || f(c))).collect();
        hs.into_iter().map(|h| h.join().unwrap()).sum()
    })
}

fn bench_scene<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str, threads_list: &[usize], name: &str, scene: &Scene) {
    let t = Instant::now();
    let rays = make_rays(scene);
    let end = scene.animation_end.max(0.0);
    let builds = [("static", (0.0, 0.0)), ("moving", (0.0, end))];
    let accels: Vec<(&str, Accel)> = builds.iter().map(|&(b, w)| (b, Accel::build(scene, w))).collect();
    eprintln!(
        "{name}: {} triangles, {} instances, animation end {end} s; rays made in {:.2} s",
        scene.triangle_count(),
        scene.instances.len(),
        t.elapsed().as_secs_f64()
    );
    for (b, a) in &accels {
        let hit = |rs: &[Ray]| rs.iter().filter(|r| a.intersect(r).is_some()).count() as f64 / rs.len() as f64;
        eprintln!(
            "  {b:6} (static: {}): primary hit {:.3}, bounce hit {:.3}, shadow occluded {:.3}",
            a.is_static(),
            hit(&rays.primary),
            hit(&rays.bounce),
            count_occluded(a, &rays.shadow) as f64 / rays.shadow.len() as f64
        );
    }

    let mut g = c.benchmark_group(format!("{prefix}build/{name}"));
    g.sample_size(10);
    for &(b, w) in &builds {
        g.bench_function(b, |bn| bn.iter(|| Accel::build(black_box(scene), w)));
    }
    g.finish();

    let mut g = c.benchmark_group(format!("{prefix}raycast/{name}"));
    g.throughput(Throughput::Elements(N_RAYS as u64));
    g.sample_size(10);
    for (b, a) in &accels {
        for &threads in threads_list {
            let closest = |rs: &[Ray]| count_hits(a, rs);
            let any = |rs: &[Ray]| count_occluded(a, rs);
            for (kind, set, f) in [
                ("primary", &rays.primary, &closest as &(dyn Fn(&[Ray]) -> u64 + Sync)),
                ("bounce", &rays.bounce, &closest),
                ("shadow", &rays.shadow, &any),
            ] {
                let id = BenchmarkId::new(format!("{b}/{kind}"), format!("{threads}t"));
                g.bench_with_input(id, set, |bn, set| bn.iter(|| black_box(run(threads, set, f))));
            }
        }
    }
    g.finish();
}


fn run_all<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str, threads: &[usize]) {
    bench_scene(c, prefix, threads, "cornell-caustics", &caustics());
    bench_scene(c, prefix, threads, "sphere-field", &sphere_field());
}

fn main() {
    if cpu_clock_requested() {
        let mut c = Criterion::default().with_measurement(CpuTime).configure_from_args();
        run_all(&mut c, "cpu/", &[1]);
        c.final_summary();
    } else {
        let mut c = Criterion::default().configure_from_args();
        run_all(&mut c, "", &[1, 2]);
        c.final_summary();
    }
}
