//! The integrators on glTF metallic-roughness materials (rough metal,
//! rough plastic, rough thin glass): `pt` against a deterministic
//! quadrature of the single-bounce integral, and PMC-ER / PMC-ER-time
//! against `pt` on glossy rooms (block z-tests over independent seeds).

mod common;

use common::agree::*;
use std::sync::Arc;
use sweep_core::{IntegratorKind as Integrator, TaskKey, World};
use sweep_math::{AnimatedTransform, Interpolation, Rgb, Vec3, Vec3A};
use sweep_sampling::chi2::quadrature::{Quadrature, integrate};
use sweep_scene::{Material, MaterialKind, Pbr, Scene, SceneBuilder, shapes};
use sweep_shading::Bsdf;

fn pbr(name: &str, p: Pbr) -> Material {
    Material { name: name.into(), kind: MaterialKind::Pbr(p), emission: Rgb::BLACK, double_sided: false }
}

fn rough_gold() -> Pbr {
    Pbr { base_color: Rgb::new(1.0, 0.78, 0.34), metallic: 1.0, roughness: 0.35, ..Pbr::default() }
}
fn rough_plastic() -> Pbr {
    Pbr { base_color: Rgb::new(0.2, 0.4, 0.7), metallic: 0.0, roughness: 0.3, ..Pbr::default() }
}
fn frosted_sheet() -> Pbr {
    Pbr { base_color: Rgb::new(0.9, 1.0, 0.8), metallic: 0.0, roughness: 0.4, transmission: 1.0, thin: true, ..Pbr::default() }
}

// ---------------------------------------------------------------- one bounce

/// Light quad of the single-bounce scenes: corner, edges, its normal (the
/// side it emits to) and radiance.
struct Lamp {
    corner: Vec3A,
    e1: Vec3A,
    e2: Vec3A,
    n: Vec3A,
    le: f32,
}

/// A large plane y = 0 of `surface` (normal +Y), a square lamp of radiance
/// `lamp.le` at y = ±1 facing it (above for reflection, below for
/// transmission through a thin sheet), the camera above the plane looking
/// down at it from the lamp's other side, so it never sees the lamp and
/// every pixel sees the plane: every path has exactly one scattering
/// vertex, on the plane.
fn one_bounce(surface: Pbr, below: bool) -> (Scene, Lamp) {
    let mut b = SceneBuilder::new();
    let m = b.material(pbr("surface", surface));
    let light = b.material(Material::emitter("lamp", Rgb::splat(5.0)));
    let plane = b.mesh(shapes::quad("plane", Vec3::new(-5.0, 0.0, 5.0), Vec3::new(10.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -10.0), m));
    b.instance("plane", plane, AnimatedTransform::identity());
    let (y, e1, e2) = if below {
        // Facing up: edges whose cross product is +Y.
        (-1.0, Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 0.0))
    } else {
        (1.0, Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 1.0))
    };
    let corner = Vec3::new(-1.5, y, -0.5);
    let q = b.mesh(shapes::quad("lamp", corner, e1, e2, light));
    b.instance("lamp", q, AnimatedTransform::identity());
    b.camera_look_at(Vec3::new(1.2, 0.8, 0.0), Vec3::new(0.0, 0.0, 0.0), Vec3::Y, 0.6);
    let n = Vec3A::from(e1.cross(e2)).normalize();
    (b.build(), Lamp { corner: corner.into(), e1: e1.into(), e2: e2.into(), n, le: 5.0 })
}

/// Radiance toward `wo` from the plane point `p`: ∫ f_s·|cos θ_i| L_e
/// cos θ_l / r² dA over the lamp, by adaptive Gauss–Legendre quadrature
/// (to 1e-4 of its value, never stopped at its depth limit).
fn reflected(bsdf: &Bsdf, p: Vec3A, wo: Vec3A, lamp: &Lamp) -> Rgb {
    let area = lamp.e1.cross(lamp.e2).length() as f64;
    let mut chan = [0.0f64; 3];
    for (c, out) in chan.iter_mut().enumerate() {
        let mut f = |u: [f64; 2]| {
            let q = lamp.corner + lamp.e1 * u[0] as f32 + lamp.e2 * u[1] as f32;
            let d = q - p;
            let r2 = d.length_squared();
            let wi = d / r2.sqrt();
            let cos_l = lamp.n.dot(-wi);
            if cos_l <= 0.0 {
                return 0.0;
            }
            let f = bsdf.eval_cos(wo, wi).to_array()[c] as f64;
            f * lamp.le as f64 * cos_l as f64 / r2 as f64 * area
        };
        // The tolerance is absolute (`integrate` hands each sub-rectangle
        // its share): 1e-4 of a first midpoint estimate of the whole.
        let scale: f64 = (0..256).map(|k| f([(k % 16) as f64 / 16.0 + 1.0 / 32.0, (k / 16) as f64 / 16.0 + 1.0 / 32.0]) / 256.0).sum();
        let tol = 1e-4 * scale.abs().max(1e-9);
        let (v, unconverged) = integrate(&mut f, [0.0; 2], [1.0; 2], Quadrature { min_depth: 2, max_depth: 9 }, &|_| tol);
        assert_eq!(unconverged, 0, "the lamp integral must converge");
        *out = v;
    }
    Rgb::new(chan[0] as f32, chan[1] as f32, chan[2] as f32)
}

/// 4-point Gauss–Legendre on [0, 1].
const GL4: [(f64, f64); 4] = [
    (0.069_431_844_202_973_7, 0.173_927_422_568_726_9),
    (0.330_009_478_207_571_9, 0.326_072_577_431_273_1),
    (0.669_990_521_792_428_1, 0.326_072_577_431_273_1),
    (0.930_568_155_797_026_3, 0.173_927_422_568_726_9),
];

/// Expected luminance block means (b×b blocks, then the whole image as the
/// last entry, as `replicas` reports them) and their quadrature error:
/// each pixel is its area average by 4×4 Gauss–Legendre, and the error of
/// a pixel is estimated as the difference to the same rule on its four
/// quarters (the finer value is used).
fn expected_blocks(world: &World, lamp: &Lamp, b: u32) -> Vec<(f64, f64)> {
    let w = world.settings.width;
    let mat = &world.scene.materials[world.scene.meshes[0].material as usize];
    let bsdf = Bsdf::new(&mat.kind, Vec3A::Y, Vec3A::Y);
    let pixel_rule = |x0: f64, y0: f64, s: f64| -> f64 {
        let mut acc = 0.0;
        for &(u, wu) in &GL4 {
            for &(v, wv) in &GL4 {
                let ray = world.camera.ray((x0 + s * u) as f32, (y0 + s * v) as f32, 0.0);
                assert!(ray.d.y < 0.0, "every pixel sees the plane");
                let t = -ray.o.y / ray.d.y;
                let p = ray.o + ray.d * t;
                acc += wu * wv * reflected(&bsdf, p, -ray.d, lamp).luminance() as f64;
            }
        }
        acc
    };
    let nb = w / b;
    let mut blocks = vec![(0.0f64, 0.0f64); (nb * nb) as usize + 1];
    for y in 0..w {
        for x in 0..w {
            let coarse = pixel_rule(x as f64, y as f64, 1.0);
            let mut fine = 0.0;
            for (dx, dy) in [(0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (0.5, 0.5)] {
                fine += 0.25 * pixel_rule(x as f64 + dx, y as f64 + dy, 0.5);
            }
            let k = ((y / b) * nb + x / b) as usize;
            let wb = 1.0 / (b * b) as f64;
            blocks[k].0 += fine * wb;
            blocks[k].1 += (fine - coarse).abs() * wb;
            let last = blocks.len() - 1;
            blocks[last].0 += fine / (w * w) as f64;
            blocks[last].1 += (fine - coarse).abs() / (w * w) as f64;
        }
    }
    blocks
}

#[test]
fn pt_matches_the_single_bounce_quadrature_on_rough_metal_plastic_and_glass() {
    // 3 scenes × 17 tests = 51 z-tests; at a family-wise 1e-3 each has
    // two-sided level 2e-5, |z| < 4.3 for a normal and 5.2 for a t with 23
    // dof (24 replicas), which the replica standard error follows; the
    // quadrature error (bounded above by |fine − coarse|) is added to the
    // variance as if it were a standard error, which can only widen.
    let (w, b, reps) = (16u32, 4u32, 24u64);
    for (name, surface, below) in [("rough gold", rough_gold(), false), ("rough plastic", rough_plastic(), false), ("frosted sheet", frosted_sheet(), true)] {
        let (scene, lamp) = one_bounce(surface, below);
        let scene = Arc::new(scene);
        let pt = replicas(&scene, Integrator::Pt, w, reps, b, |s| s.spp = 32);
        let world = World::new(scene.clone(), settings(Integrator::Pt, w, 0));
        let want = expected_blocks(&world, &lamp, b);
        let mut bad = Vec::new();
        for (i, ((m, se), (q, qe))) in pt.iter().zip(&want).enumerate() {
            let z = (m - q) / (se * se + qe * qe).sqrt().max(1e-12);
            if z.abs() >= 5.2 {
                bad.push(format!("block {i}: pt {m:.5} ± {se:.5} vs quadrature {q:.5} ± {qe:.1e} (z = {z:.2})"));
            }
        }
        if std::env::var("SWEEP_TEST_VERBOSE").is_ok() {
            let zmax = pt.iter().zip(&want).map(|(a, q)| ((a.0 - q.0) / (a.1 * a.1 + q.1 * q.1).sqrt()).abs()).fold(0.0, f64::max);
            let (m, q) = (pt.last().unwrap(), want.last().unwrap());
            eprintln!("{name}: whole image pt {:.5} ± {:.5} vs {:.5} ± {:.1e}; max |z| {zmax:.2}", m.0, m.1, q.0, q.1);
        }
        assert!(want.iter().all(|x| x.0 > 0.0), "{name}: every block lit");
        assert!(bad.is_empty(), "{name}: {}", bad.join("; "));
    }
}

// ------------------------------------------------------------- glossy rooms

/// The diffuse room of the other tests with a rough-plastic floor, a rough
/// gold block (moving when `block_keys` is given) and a frosted sheet,
/// under the ceiling light.
fn glossy_room(block_keys: Option<[Vec3; 2]>) -> Scene {
    room_with(block_keys, None)
}

/// The glossy room with every metallic-roughness material at roughness
/// `r` when given (0: delta lobes of the mixture — a smooth plastic floor
/// with a mirror layer over its base, a smooth gold block whose Schlick F
/// varies with angle, a smooth thin sheet).
fn room_with(block_keys: Option<[Vec3; 2]>, r: Option<f32>) -> Scene {
    let rough = |p: Pbr| Pbr { roughness: r.unwrap_or(p.roughness), ..p };
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.7)));
    let red = b.material(Material::diffuse("red", Rgb::new(0.7, 0.1, 0.1)));
    let floor = b.material(pbr("floor", rough(rough_plastic())));
    let gold = b.material(pbr("gold", rough(Pbr { roughness: 0.25, ..rough_gold() })));
    let sheet = b.material(pbr("sheet", rough(frosted_sheet())));
    let light = b.material(Material::emitter("light", Rgb::splat(12.0)));
    let id = AnimatedTransform::identity;
    for (name, m) in [
        ("floor", shapes::quad("floor", Vec3::new(-1.0, 0.0, 1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -2.0), floor)),
        ("back", shapes::quad("back", Vec3::new(-1.0, 0.0, -1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 2.0, 0.0), white)),
        ("left", shapes::quad("left", Vec3::new(-1.0, 0.0, 1.0), Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.0, 2.0, 0.0), red)),
        ("ceil", shapes::quad("ceil", Vec3::new(-1.0, 2.0, -1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 2.0), white)),
        ("sheet", shapes::quad("sheet", Vec3::new(-0.8, 0.0, 0.3), Vec3::new(0.6, 0.0, -0.3), Vec3::new(0.0, 1.2, 0.0), sheet)),
        ("light", shapes::quad("light", Vec3::new(-0.3, 1.98, -0.3), Vec3::new(0.6, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.6), light)),
    ] {
        let mesh = b.mesh(m);
        b.instance(name, mesh, id());
    }
    let blk = b.mesh(shapes::cuboid("block", Vec3::new(-0.25, 0.0, -0.25), Vec3::new(0.25, 0.7, 0.25), gold));
    let t = match block_keys {
        Some(k) => AnimatedTransform::new(vec![sweep_scene::builder::translate_keys(&[0.0, 0.2], &k, Interpolation::Linear)]),
        None => AnimatedTransform::fixed(sweep_math::Affine3A::from_translation(Vec3::new(0.35, 0.0, -0.3))),
    };
    b.instance("block", blk, t);
    b.camera_look_at(Vec3::new(0.0, 1.0, 3.5), Vec3::new(0.0, 0.8, 0.0), Vec3::Y, 0.7);
    b.build()
}

#[test]
fn glossy_room_is_glossy_and_not_specular() {
    let world = World::new(Arc::new(glossy_room(None)), settings(Integrator::Pmcer, 16, 0));
    let fx = &world.effects;
    assert!(fx.glossy.enabled, "{:?}", fx.glossy);
    assert!(fx.glossy.reason.contains("gold (roughness 0.25)"), "{}", fx.glossy.reason);
    assert!(!fx.specular.enabled, "no delta lobe: no caustic machinery: {:?}", fx.specular);
    assert!(fx.transmission.enabled && fx.transmission.reason.contains("sheet"), "{:?}", fx.transmission);
    let names: Vec<String> = sweep_integrators::pmcer::kernels(&world).iter().map(|k| k.name()).collect();
    assert!(names.iter().all(|n| !n.starts_with("caustic")), "{names:?}");
}

#[test]
fn pmcer_is_unbiased_on_a_glossy_room() {
    let scene = Arc::new(glossy_room(None));
    // 17 tests, 16 replicas: the critical value of the other agreement
    // tests (5.0, Bonferroni at a family-wise 1e-3).
    let pt = replicas(&scene, Integrator::Pt, 16, 16, 4, |s| s.spp = 32);
    let pm = replicas(&scene, Integrator::Pmcer, 16, 16, 4, |s| s.pmcer.n_equal = 200);
    assert_agree("glossy room", &pm, &pt, 5.0);
}

#[test]
fn pmcer_and_pmcer_time_are_unbiased_with_delta_lobes_of_the_mixture() {
    // Roughness 0: S vertices on Pbr materials (ρ from Bsdf::follow, the
    // plastic's mirror layer next to its diffuse base, re-traced by the
    // lens, caustic and time kernels), and the caustic machinery is on.
    let still = Arc::new(room_with(None, Some(0.0)));
    let world = World::new(still.clone(), settings(Integrator::Pmcer, 16, 0));
    assert!(world.effects.specular.enabled && !world.effects.glossy.enabled, "{:?}", world.effects);
    let pt = replicas(&still, Integrator::Pt, 16, 16, 4, |s| s.spp = 32);
    let pm = replicas(&still, Integrator::Pmcer, 16, 16, 4, |s| s.pmcer.n_equal = 200);
    assert_agree("smooth room", &pm, &pt, 5.0);
    // Not trivially: caustic moves through the Pbr delta lobes (E D S+ X
    // with S on the gold or the floor's mirror layer) are accepted, which
    // a ρ of 0 or a re-trace refusing a plastic's mirror layer would stop.
    // Three tasks (one task's count is a few dozen, and depends on which
    // seeds carry energy in that realisation).
    let mut caustic_accepted = 0u64;
    for seed in 7..10 {
        let mut s = settings(Integrator::Pmcer, 16, seed);
        s.pmcer.n_equal = 50;
        let (_, st) = task_with_stats(&World::new(still.clone(), s), TaskKey { iteration: 0, frame: 0 });
        caustic_accepted += st.accepted.iter().filter(|(k, _)| k.starts_with("caustic")).map(|(_, &n)| n).sum::<u64>();
    }
    assert!(caustic_accepted > 100, "{caustic_accepted} caustic moves accepted in three tasks");

    let moving = Arc::new(room_with(Some([Vec3::new(0.45, 0.0, -0.4), Vec3::new(0.1, 0.0, -0.2)]), Some(0.0)));
    // 3 frames × 5 blocks = 15 tests: Bonferroni at family-wise 1e-3 ⇒ 5.0.
    assert_time_agrees("smooth room", &moving, 3, 5.0);
}

/// pmcer-time against pt in every frame of `frames` (16 replicas each,
/// 8×8-pixel blocks of a 16² image and the whole image), at |z| < `crit`.
fn assert_time_agrees(name: &str, scene: &Arc<Scene>, frames: u32, crit: f64) {
    let run = |integ: Integrator, seed: u64| -> Vec<Vec<f64>> {
        let mut s = settings(integ, 16, seed);
        s.end_frame = frames;
        s.pmcer.n_equal = 100;
        s.pmcer.window = 2;
        let world = World::new(scene.clone(), s);
        render_frames(&world).0.values().map(|b| lum_blocks(b, 8)).collect()
    };
    let pt: Vec<_> = (0..16).map(|r| run(Integrator::Pt, 500 + r)).collect();
    let pm: Vec<_> = (0..16).map(|r| run(Integrator::PmcerTime, 900 + r)).collect();
    for k in 0..frames as usize {
        let per = |r: &Vec<Vec<Vec<f64>>>| mean_se(&r.iter().map(|x| x[k].clone()).collect::<Vec<_>>());
        assert_agree(&format!("{name}, frame {k}"), &per(&pm), &per(&pt), crit);
    }
}

#[test]
fn chains_through_glossy_vertices_move() {
    // Every path of the one-bounce scene is E G L with G on rough gold.
    // With a colour of 0 at a glossy vertex every proposal would be refused
    // (ZeroContribution) and the agreement tests would hold trivially (a
    // chain that never moves is unbiased); the full f gives a smooth Φ on
    // this plane, so small lens moves are mostly accepted.
    let (scene, _) = one_bounce(rough_gold(), false);
    let mut s = settings(Integrator::Pmcer, 16, 7);
    s.pmcer.n_equal = 50;
    // E G L is direct lighting, which the default (`separate`) deposits
    // without chains: run chains on it.
    s.pmcer.direct = sweep_core::DirectMode::Chains;
    let world = World::new(Arc::new(scene), s);
    let (_, st) = task_with_stats(&world, TaskKey { iteration: 0, frame: 0 });
    let proposed: u64 = st.proposed.values().sum();
    let accepted: u64 = st.accepted.values().sum();
    assert!(proposed > 1000, "{st:?}");
    assert!(accepted as f64 > 0.3 * proposed as f64, "{accepted} of {proposed} accepted: {st:?}");
}

#[test]
fn pmcer_time_is_unbiased_on_a_glossy_room_with_a_moving_gold_block() {
    let scene = Arc::new(glossy_room(Some([Vec3::new(0.45, 0.0, -0.4), Vec3::new(0.1, 0.0, -0.2)])));
    // 4 frames × 5 blocks = 20 tests: Bonferroni at family-wise 1e-3 ⇒ 5.1.
    assert_time_agrees("glossy room", &scene, 4, 5.1);
}

#[test]
fn a_connectable_vertex_colour_is_pi_f_and_is_the_albedo_for_lambert() {
    // specularFactor 0 removes the plastic's layer: its base is Lambertian
    // (docs/method.md, "Plastic"), so π·f must be the albedo at every pair
    // of directions on the front side, and 0 across the surface.
    let base = Rgb::new(0.3, 0.5, 0.7);
    let mut b = SceneBuilder::new();
    let m = b.material(pbr("matte", Pbr { base_color: base, metallic: 0.0, roughness: 0.6, specular: 0.0, ..Pbr::default() }));
    let q = b.mesh(shapes::quad("q", Vec3::new(-1.0, 0.0, 1.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -2.0), m));
    b.instance("q", q, AnimatedTransform::identity());
    b.camera_look_at(Vec3::new(0.0, 1.0, 2.0), Vec3::ZERO, Vec3::Y, 0.7);
    let scene = b.build();
    let v = sweep_core::path::Vertex {
        kind: sweep_core::path::VertexKind::Diffuse,
        p: Vec3A::ZERO,
        p_err: Vec3A::ZERO,
        ng: Vec3A::Y,
        ns: Vec3A::Y,
        instance: 0,
        prim: 0,
        b1: 0.3,
        b2: 0.3,
    };
    let mut rng = sweep_sampling::Stream::from_keys(&[77]);
    for _ in 0..200 {
        let dir = |rng: &mut sweep_sampling::Stream| {
            let w = sweep_sampling::warp::cosine_hemisphere(rng.next_2d());
            Vec3A::new(w.x, w.z, w.y)
        };
        let (e, l) = (dir(&mut rng), dir(&mut rng));
        let c = sweep_core::path::vertex_color(&scene, &v, e, l);
        for (got, want) in c.to_array().iter().zip(base.to_array()) {
            assert!((got - want).abs() <= 1e-5 * want, "{c:?} vs {base:?} at {e} {l}");
        }
        assert!(sweep_core::path::vertex_color(&scene, &v, e, -l).is_black());
    }
}
