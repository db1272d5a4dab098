//! The path-space chains against their stationary distributions (issue 10,
//! "tests through the chain, not its algebra").
//!
//! Each test runs the very step PMC-ER runs (`pmcer::step::step`: kernel
//! choice by α, the kernel's proposal, the mixture acceptance, the colour
//! update) on a small scene whose target is known in closed form. If the
//! step leaves f invariant, chains started at exact draws of f are
//! distributed as f after any number of steps, and chains of different
//! draws are independent: their end states are iid draws of f, so a χ² of
//! the end states' cells against f's own cell masses (chi2_discrete, the
//! shared harness: Šidák level 0.01 over the tests of a call, fixed seed)
//! checks the whole step. A wrong Φ, a dropped Jacobian or cosine, a
//! missing α(Y′)/α(Y) — anything that makes the acceptance disagree with f
//! — moves the histogram away (each test's comment says what was broken on
//! purpose to see it fail).
//!
//! The targets are written independently of the kernels: the state of each
//! chain is a film point u (× a discrete label k: a light point, or a
//! frame), and f in the measure du × counting(k) is the path tracer's
//! integrand of the path through u, derived here from the scene's geometry
//! (a floor plane, a planar mirror, point and area light points) without
//! the kernels' Φ, edge terms or camera importance. Cell masses are
//! midpoint quadratures (8×8 per pixel) of that density; exact draws are
//! rejection samples of it.

use std::sync::Arc;

use sweep_core::path::{Path, Vertex, VertexKind};
use sweep_core::task::PathCounters;
use sweep_core::world::FrameViews;
use sweep_core::{IntegratorKind, RenderSettings, World};
use sweep_integrators::perturb::{Perturbation, caustic::Caustic, lens::Lens, time::TimeShift};
use sweep_integrators::pmcer::alpha::AlphaTable;
use sweep_integrators::pmcer::step::{Step, step};
use sweep_math::{AnimatedTransform, Interpolation, Ray, Rgb, Vec3, Vec3A};
use sweep_sampling::Stream;
use sweep_sampling::chi2::{Chi2Failure, Chi2Report, chi2_discrete};
use sweep_scene::builder::translate_keys;
use sweep_scene::{LightKind, Material, MaterialKind, PunctualLight, SceneBuilder, shapes};

/// Film of every test: small, so 8×8-point cell masses are cheap and every
/// cell holds hundreds of end states.
const W: u32 = 12;
const H: u32 = 8;
/// Albedos of the two halves of the floor (x < 0, x ≥ 0): the colour factor
/// of f changes across the film (the boundary is the film's centre column
/// edge, so no pixel straddles it and midpoint quadrature stays exact).
const LEFT: Rgb = Rgb { r: 0.8, g: 0.8, b: 0.8 };
const RIGHT: Rgb = Rgb { r: 0.1, g: 0.3, b: 0.2 };

fn settings(integrator: IntegratorKind, frames: u32) -> RenderSettings {
    RenderSettings { integrator, width: W, height: H, end_frame: frames, ..RenderSettings::default() }
}

/// A two-tone floor (y = 0, z from −2 to 4) seen from above; the camera's
/// film sees nothing else (checked by `Problem::new`).
fn floor(b: &mut SceneBuilder) {
    floor_moving(b, AnimatedTransform::identity);
}

/// [`floor`] with both halves under the transform `m()`.
fn floor_moving(b: &mut SceneBuilder, m: impl Fn() -> AnimatedTransform) {
    let l = b.material(Material::diffuse("left", LEFT));
    let r = b.material(Material::diffuse("right", RIGHT));
    let (eu, ev) = (Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -6.0));
    let q = b.mesh(shapes::quad("left", Vec3::new(-2.0, 0.0, 4.0), eu, ev, l));
    b.instance("left", q, m());
    let q = b.mesh(shapes::quad("right", Vec3::new(0.0, 0.0, 4.0), eu, ev, r));
    b.instance("right", q, m());
    b.camera_look_at(Vec3::new(0.0, 1.6, 1.4), Vec3::ZERO, Vec3::Y, 0.45);
}

fn albedo_at(p: Vec3A) -> f64 {
    (if p.x < 0.0 { LEFT } else { RIGHT }).luminance() as f64
}

fn point_light(at: &[(f32, Vec3)]) -> PunctualLight {
    let (t, p): (Vec<f32>, Vec<Vec3>) = at.iter().copied().unzip();
    PunctualLight {
        name: "lamp".into(),
        kind: LightKind::Point,
        intensity: Rgb::splat(5.0),
        range: None,
        transform: AnimatedTransform::new(vec![translate_keys(&t, &p, Interpolation::Linear)]),
    }
}

/// A small square emitter of side `side` centred at `c`, emitting on the
/// side of the unit normal `n`; returns (centre, edge, edge).
fn emitter(b: &mut SceneBuilder, c: Vec3, n: Vec3, side: f32) -> [Vec3; 3] {
    let m = b.material(Material::emitter("light", Rgb::splat(10.0)));
    let eu = n.cross(Vec3::Y).normalize() * side;
    // eu × (n × eu) = n |eu|²: the quad's front is n.
    let ev = n.cross(eu);
    let q = b.mesh(shapes::quad("light", c - 0.5 * eu - 0.5 * ev, eu, ev, m));
    b.instance("light", q, AnimatedTransform::identity());
    [c, eu, ev]
}

/// The point (a, b) ∈ [−½, ½]² of an emitter's edges.
fn on_quad(q: [Vec3; 3], a: f32, b: f32) -> Vec3A {
    Vec3A::from(q[0] + a * q[1] + b * q[2])
}

/// The floor point under film point `u` at time `t`, from the camera ray and
/// the plane y = 0.
fn floor_point(world: &World, u: [f32; 2], t: f32) -> Vec3A {
    let r = world.camera.ray(u[0], u[1], t);
    r.o + r.d * (-r.o.y / r.d.y)
}

/// A light vertex of the scene, found by casting a ray at it.
fn hit_vertex(world: &World, from: Vec3A, to: Vec3A, kind: VertexKind) -> Vertex {
    let view = world.view((0.0, 0.0));
    let d = (to - from).normalize();
    let (_, sp) = view.intersect(&Ray::new(from, d, 0.0)).expect("the ray reaches the light");
    assert!(world.scene.material_of(sp.instance).is_emissive() && (sp.p - to).length() < 1e-2, "the ray misses the light: {:?}", sp.p);
    Vertex::on_surface(kind, &sp)
}

/// States (u, k, s) with density ∝ g(u, k, s) in du × counting(k) × ds:
/// k a discrete label, s ∈ [0, 1) a continuous one inside it (the place in
/// a frame's open shutter; unused, `sub` = 1, elsewhere).
struct Problem<'w> {
    world: &'w World,
    labels: usize,
    /// Quadrature points in s per cell.
    sub: u32,
    /// g(u, k, s), derived independently of the kernels.
    g: Box<dyn Fn([f32; 2], usize, f32) -> f64 + 'w>,
    /// The path of state (u, k, s) (traced through the scene).
    path: Box<dyn Fn([f32; 2], usize, f32) -> Path + 'w>,
    /// The label of a chain's state.
    label: Box<dyn Fn(&Path) -> usize + 'w>,
    /// Cell masses (pixel-major, then label), normalised.
    pmf: Vec<f64>,
    /// Bound of g for the rejection sampler.
    bound: f64,
}

impl<'w> Problem<'w> {
    fn new(
        world: &'w World,
        sees: std::ops::Range<u32>,
        labels: usize,
        sub: u32,
        g: impl Fn([f32; 2], usize, f32) -> f64 + 'w,
        path: impl Fn([f32; 2], usize, f32) -> Path + 'w,
        label: impl Fn(&Path) -> usize + 'w,
    ) -> Self {
        const Q: u32 = 8;
        let mut pmf = vec![0.0; (W * H) as usize * labels];
        let mut max = 0.0f64;
        let view = world.view((0.0, 0.0));
        for py in 0..H {
            for px in 0..W {
                for qy in 0..Q {
                    for qx in 0..Q {
                        let u = [px as f32 + (qx as f32 + 0.5) / Q as f32, py as f32 + (qy as f32 + 0.5) / Q as f32];
                        // The film sees `sees` and nothing else, in every frame.
                        for t in world.settings.frames().map(|k| world.settings.frame_time(k)) {
                            let (hit, _) = view.intersect(&world.camera.ray(u[0], u[1], t)).expect("the film sees the scene");
                            assert!(sees.contains(&hit.instance), "the film sees instance {} at {u:?}, t = {t}", hit.instance);
                        }
                        for k in 0..labels {
                            for qs in 0..sub {
                                let v = g(u, k, (qs as f32 + 0.5) / sub as f32);
                                max = max.max(v);
                                pmf[(py * W + px) as usize * labels + k] += v;
                            }
                        }
                    }
                }
            }
        }
        let s: f64 = pmf.iter().sum();
        assert!(s > 0.0);
        let pmf = pmf.iter().map(|v| v / s).collect();
        Problem { world, labels, sub, g: Box::new(g), path: Box::new(path), label: Box::new(label), pmf, bound: 1.25 * max }
    }

    /// An exact draw of the target by rejection (k, u and s uniform).
    fn exact(&self, rng: &mut Stream) -> Path {
        loop {
            let k = rng.next_below(self.labels as u32) as usize;
            let u = [rng.next_f32() * W as f32, rng.next_f32() * H as f32];
            let s = if self.sub > 1 { rng.next_f32() } else { 0.5 };
            let v = (self.g)(u, k, s);
            assert!(v <= self.bound, "g({u:?}, {k}, {s}) = {v} above the rejection bound {}", self.bound);
            if (rng.next_f32() as f64) * self.bound < v {
                return (self.path)(u, k, s);
            }
        }
    }

    fn cell(&self, y: &Path) -> Option<usize> {
        Some(y.pixel_index(W, H)? * self.labels + (self.label)(y))
    }

    /// Run `chains` chains of `steps` PMC-ER steps of `kernels` (with the
    /// α table `table`) from exact draws and test their end cells; returns
    /// the χ² result and the number of moves.
    fn run(&self, name: &str, kernels: &[Box<dyn Perturbation>], table: &AlphaTable, chains: usize, steps: u32, seed: u64) -> (Result<Chi2Report, Chi2Failure>, u64) {
        let sv = FrameViews::new(self.world);
        let mut moves = 0u64;
        let r = chi2_discrete(name, &self.pmf, chains, seed, 1, |rng| {
            let mut y = self.exact(rng);
            let col = y.color(&self.world.scene);
            let mut c = col / col.luminance();
            // The kernels that apply to the seed's class (as PMC-ER's seeds).
            let set: Vec<usize> = (0..kernels.len()).filter(|&k| kernels[k].applies(&y)).collect();
            assert!(!set.is_empty(), "no kernel applies to {}", y.signature());
            let sig = y.signature();
            for _ in 0..steps {
                match step(&sv, kernels, table, &set, &mut y, &mut c, rng, &mut PathCounters::default()) {
                    Step::Proposed { moved: true, .. } => moves += 1,
                    Step::Frozen => panic!("frozen"),
                    _ => {}
                }
            }
            assert_eq!(y.signature(), sig, "a perturbation changed the path class");
            self.cell(&y)
        });
        (r, moves)
    }
}

#[track_caller]
fn assert_passes(r: (Result<Chi2Report, Chi2Failure>, u64), chains: usize, steps: u32) {
    let (r, moves) = r;
    match r {
        Err(e) => panic!("{e}"),
        Ok(rep) if std::env::var("SWEEP_TEST_VERBOSE").is_ok() => {
            eprintln!("χ² = {:.1}, {} dof, p = {:.3}; {moves} moves in {} steps", rep.statistic, rep.dof, rep.p_value, chains as u64 * steps as u64)
        }
        Ok(_) => {}
    }
    // Power: chains must move (else the end states are the exact draws).
    assert!(moves * 10 > (chains as u64) * steps as u64, "only {moves} moves in {} steps", chains as u64 * steps as u64);
}

// ----------------------------------------------------------------- lens

/// The floor under an area light (a small tilted quad beside the view) and
/// a point light. Labels: k = 0, 1 two fixed points on the area light,
/// k = 2 the point light. E D L paths, Φ of the lens perturbation with
/// both its edge cosines (area light) and without the light's (point).
fn lens_world() -> (World, [Vertex; 3]) {
    let mut b = SceneBuilder::new();
    floor(&mut b);
    // Turned toward +z: its cosine changes by a factor of ~4 across the
    // view (from grazing at the far left to frontal at the near right).
    let at = emitter(&mut b, Vec3::new(1.3, 0.35, 0.0), Vec3::new(-0.5, -0.3, 0.81).normalize(), 0.2);
    b.light(point_light(&[(0.0, Vec3::new(-0.8, 0.25, -0.3))]));
    let world = World::new(Arc::new(b.build()), settings(IntegratorKind::Pmcer, 1));
    let o = Vec3A::new(0.0, 0.01, 0.0);
    let a = hit_vertex(&world, o, on_quad(at, 0.0, 0.0), VertexKind::Light);
    let c = hit_vertex(&world, o, on_quad(at, 0.4, -0.4), VertexKind::Light);
    let p = Vertex::delta_light(0, Vec3A::new(-0.8, 0.25, -0.3));
    (world, [a, c, p])
}

/// f of the E D L path through u ending at light vertex `l`, in du × dA(l)
/// (or du for a point light): albedo · cos at the floor · cos at the light
/// (1 for a point) / r², the path tracer's integrand up to constants.
fn direct_g(world: &World, u: [f32; 2], t: f32, l: &Vertex) -> f64 {
    let y = floor_point(world, u, t);
    let d = l.p - y;
    let r2 = d.length_squared() as f64;
    let w = d.normalize();
    let cos_f = w.y as f64;
    let cos_l = if l.kind == VertexKind::DeltaLight { 1.0 } else { -(l.ng.dot(w)) as f64 };
    if !(cos_f > 0.0 && cos_l > 0.0) {
        return 0.0;
    }
    albedo_at(y) * cos_f * cos_l / r2
}

/// The path eye → floor(u) → `l`.
fn direct_path(world: &World, u: [f32; 2], t: f32, frame: u32, l: Vertex) -> Path {
    let view = world.view((t, t));
    let ray = world.camera.ray(u[0], u[1], t);
    let (_, sp) = view.intersect(&ray).expect("the film sees the floor");
    Path { v: vec![Vertex::eye(ray.o), Vertex::on_surface(VertexKind::Diffuse, &sp), l], pixel: u, time: t, frame: Some(frame) }
}

fn lens_problem<'w>(world: &'w World, lights: &'w [Vertex; 3]) -> Problem<'w> {
    Problem::new(
        world,
        0..2,
        3,
        1,
        move |u, k, _| direct_g(world, u, 0.0, &lights[k]),
        move |u, k, _| direct_path(world, u, 0.0, 0, lights[k]),
        move |y| lights.iter().position(|l| l.p == y.v[2].p).expect("the light vertex is kept"),
    )
}

/// Broken on purpose to see it fail (not committed): Φ without the light's
/// cosine (`cos_b` dropped in `Lens::phi`) is rejected with χ² = 1070 on
/// 266 dof (p ≈ 1e-96); passing: χ² ≈ 252.
#[test]
fn lens_chains_keep_the_direct_lighting_distribution() {
    let (world, lights) = lens_world();
    let p = lens_problem(&world, &lights);
    let kernels: Vec<Box<dyn Perturbation>> = vec![Box::new(Lens::new(4.0))];
    let (n, steps) = (30_000, 16);
    assert_passes(p.run("lens chains", &kernels, &AlphaTable::default(), n, steps, 0x1e45), n, steps);
}

/// The adaptive mixture with a state-dependent α (algorithm.md §5): two
/// lens radii whose weights swap between 0.95 and 0.05 on a checkerboard of
/// 2-px tiles. With the correction α_h(Y′)/α_h(Y) the chains keep f; the
/// literal acceptance without it (`omit_ratio`) does not, and the same χ²
/// must reject it — the test shows it can fail.
#[test]
fn adaptive_mixture_keeps_the_distribution_only_with_the_alpha_ratio() {
    let (world, lights) = lens_world();
    let p = lens_problem(&world, &lights);
    let kernels: Vec<Box<dyn Perturbation>> = vec![Box::new(Lens::new(1.0)), Box::new(Lens::new(6.0))];
    let tile = 2;
    let (tx, ty) = (W.div_ceil(tile), H.div_ceil(tile));
    let w: Vec<f32> = (0..tx * ty).flat_map(|t| if ((t % tx) + (t / tx)) % 2 == 0 { [0.95, 0.05] } else { [0.05, 0.95] }).collect();
    let mut table = AlphaTable {
        names: kernels.iter().map(|k| k.name()).collect(),
        tile,
        tiles_x: tx,
        tiles_y: ty,
        first_frame: 0,
        weights: vec![w],
        pilot_n: vec![0; 2],
        pilot_sum: vec![0.0; 2],
        omit_ratio: false,
    };
    let (n, steps) = (30_000, 16);
    assert_passes(p.run("skewed α mixture", &kernels, &table, n, steps, 0xa1fa), n, steps);
    table.omit_ratio = true;
    let (r, _) = p.run("skewed α mixture, literal acceptance", &kernels, &table, n, steps, 0xa1fb);
    match r {
        Err(Chi2Failure::Rejected { report, .. }) => {
            if std::env::var("SWEEP_TEST_VERBOSE").is_ok() {
                eprintln!("literal variant: χ² = {:.1}, {} dof, p = {:.2e}", report.statistic, report.dof, report.p_value);
            }
        }
        Err(e) => panic!("{e}"),
        Ok(rep) => panic!("the literal acceptance should be rejected: χ² = {:.1}, {} dof, p = {:.3}", rep.statistic, rep.dof, rep.p_value),
    }
}

/// The floor seen in a mirror (E S D L: the lens perturbation re-traces the
/// eye's specular chain): the film sees only a vertical mirror (z = −1,
/// facing +z), whose reflection shows the floor lit by a point light.
fn mirror_world() -> (World, Vertex) {
    let mut b = SceneBuilder::new();
    floor(&mut b);
    let mirror = b.material(Material { name: "mirror".into(), kind: MaterialKind::Mirror { reflectance: Rgb::splat(0.9) }, emission: Rgb::BLACK, double_sided: false });
    let m = b.mesh(shapes::quad("mirror", Vec3::new(-2.0, 0.0, -1.0), Vec3::new(4.0, 0.0, 0.0), Vec3::new(0.0, 2.0, 0.0), mirror));
    b.instance("mirror", m, AnimatedTransform::identity());
    b.light(point_light(&[(0.0, Vec3::new(0.4, 0.35, 0.6))]));
    b.camera_look_at(Vec3::new(0.0, 1.5, 0.0), Vec3::new(0.0, 0.9, -1.0), Vec3::Y, 0.45);
    let world = World::new(Arc::new(b.build()), settings(IntegratorKind::Pmcer, 1));
    (world, Vertex::delta_light(0, Vec3A::new(0.4, 0.35, 0.6)))
}

/// The floor point seen through the mirror at film point u: the camera ray
/// to the plane z = −1, reflected, to the plane y = 0.
fn floor_in_mirror(world: &World, u: [f32; 2]) -> Vec3A {
    let r = world.camera.ray(u[0], u[1], 0.0);
    let m = r.o + r.d * ((-1.0 - r.o.z) / r.d.z);
    let d = Vec3A::new(r.d.x, r.d.y, -r.d.z);
    m + d * (-m.y / d.y)
}

/// Broken on purpose to see it fail (not committed): Φ without the floor's
/// cosine (`cos_a` dropped in `Lens::phi`) is rejected with χ² = 2983 on 95
/// dof (p = 0 in f64; the direct-lighting test above with χ² = 2011);
/// passing: χ² ≈ 77.
#[test]
fn lens_chains_keep_the_distribution_seen_in_a_mirror() {
    let (world, lamp) = mirror_world();
    let p = Problem::new(
        &world,
        2..3,
        1,
        1,
        |u, _, _| {
            let y = floor_in_mirror(&world, u);
            let d = lamp.p - y;
            albedo_at(y) * (d.y / d.length()) as f64 / d.length_squared() as f64
        },
        |u, _, _| {
            let view = world.view((0.0, 0.0));
            let ray = world.camera.ray(u[0], u[1], 0.0);
            let (_, sm) = view.intersect(&ray).expect("the film sees the mirror");
            let m = Vertex::on_surface(VertexKind::Specular(sweep_shading::Lobe::Reflect), &sm);
            let d = Vec3A::new(ray.d.x, ray.d.y, -ray.d.z);
            let (hit, sp) = view.intersect(&Ray::new(m.spawn(d), d, 0.0)).expect("the mirror shows the floor");
            assert!(hit.instance < 2, "the mirror shows instance {}", hit.instance);
            Path { v: vec![Vertex::eye(ray.o), m, Vertex::on_surface(VertexKind::Diffuse, &sp), lamp], pixel: u, time: 0.0, frame: Some(0) }
        },
        |_| 0,
    );
    let kernels: Vec<Box<dyn Perturbation>> = vec![Box::new(Lens::new(4.0))];
    let (n, steps) = (30_000, 16);
    assert_passes(p.run("lens chains in a mirror", &kernels, &AlphaTable::default(), n, steps, 0x1e46), n, steps);
}

// -------------------------------------------------------------- caustic

/// The mirror plane x = MIRROR_X (a vertical mirror facing −x, beside the view).
const MIRROR_X: f32 = 1.4;

/// The floor lit only through a vertical mirror by a small emitter that
/// faces the mirror (its back faces the floor: no direct light). Labels:
/// two fixed points on the emitter. E D S L paths, the caustic
/// perturbation's class.
fn caustic_world() -> (World, [Vertex; 2]) {
    let mut b = SceneBuilder::new();
    floor(&mut b);
    let mirror = b.material(Material { name: "mirror".into(), kind: MaterialKind::Mirror { reflectance: Rgb::splat(0.9) }, emission: Rgb::BLACK, double_sided: false });
    let m = b.mesh(shapes::quad("mirror", Vec3::new(MIRROR_X, 0.0, -1.0), Vec3::new(0.0, 0.0, 2.0), Vec3::new(0.0, 1.2, 0.0), mirror));
    b.instance("mirror", m, AnimatedTransform::identity());
    // Toward the mirror, turned toward +z and a little down: seen in the
    // mirror, its cosine changes by a factor of ~3 across the view.
    let at = emitter(&mut b, Vec3::new(1.0, 0.8, 0.0), Vec3::new(0.6, -0.2, 0.77).normalize(), 0.12);
    let world = World::new(Arc::new(b.build()), settings(IntegratorKind::Pmcer, 1));
    let o = Vec3A::new(1.35, 0.8, 0.0);
    let a = hit_vertex(&world, o, on_quad(at, 0.0, 0.0), VertexKind::Light);
    let c = hit_vertex(&world, o, on_quad(at, -0.4, 0.4), VertexKind::Light);
    (world, [a, c])
}

/// Reflection in the mirror plane.
fn mirrored(p: Vec3A) -> Vec3A {
    Vec3A::new(2.0 * MIRROR_X - p.x, p.y, p.z)
}

/// f of E D S L through u to light point `l`, in du × dA(l): the mirror is
/// an isometry, so the specular edge pair is the edge to the light's image
/// l′: albedo · cos at the floor · cos at l′ / |y − l′|², where the
/// unfolded segment crosses the mirror's rectangle (else no such path).
fn caustic_g(world: &World, u: [f32; 2], l: &Vertex) -> f64 {
    let y = floor_point(world, u, 0.0);
    let (lp, ln) = (mirrored(l.p), Vec3A::new(-l.ng.x, l.ng.y, l.ng.z));
    let d = lp - y;
    let w = d.normalize();
    let s = (MIRROR_X - y.x) / d.x;
    let m = y + d * s;
    if !(m.y > 0.0 && m.y < 1.2 && m.z > -1.0 && m.z < 1.0) {
        return 0.0;
    }
    let (cos_f, cos_l) = (w.y as f64, -(ln.dot(w)) as f64);
    if !(cos_f > 0.0 && cos_l > 0.0) {
        return 0.0;
    }
    albedo_at(y) * cos_f * cos_l / d.length_squared() as f64
}

fn caustic_path(world: &World, u: [f32; 2], l: Vertex) -> Path {
    let view = world.view((0.0, 0.0));
    let ray = world.camera.ray(u[0], u[1], 0.0);
    let (_, sp) = view.intersect(&ray).expect("the film sees the floor");
    let y1 = Vertex::on_surface(VertexKind::Diffuse, &sp);
    let to = (mirrored(l.p) - y1.p).normalize();
    let (hit, sm) = view.intersect(&Ray::new(y1.spawn(to), to, 0.0)).expect("the unfolded edge crosses the mirror");
    assert_eq!(hit.instance, 2, "the edge toward the light's image hits the mirror");
    let m = Vertex::on_surface(VertexKind::Specular(sweep_shading::Lobe::Reflect), &sm);
    Path { v: vec![Vertex::eye(ray.o), y1, m, l], pixel: u, time: 0.0, frame: Some(0) }
}

/// Broken on purpose to see it fail (not committed): Φ without the camera
/// importance W(y₁) (`importance_area` dropped in `Caustic::phi`) is
/// rejected with χ² = 657 on 191 dof (p ≈ 2e-52); without the cosine at the
/// light, χ² = 678 (p ≈ 1e-55); passing: χ² ≈ 208.
#[test]
fn caustic_chains_keep_the_caustic_distribution() {
    let (world, lights) = caustic_world();
    let p = Problem::new(
        &world,
        0..2,
        2,
        1,
        |u, k, _| caustic_g(&world, u, &lights[k]),
        |u, k, _| caustic_path(&world, u, lights[k]),
        |y| lights.iter().position(|l| l.p == y.v[3].p).expect("the light vertex is kept"),
    );
    let kernels: Vec<Box<dyn Perturbation>> = vec![Box::new(Caustic::new(4.0))];
    let (n, steps) = (30_000, 16);
    assert_passes(p.run("caustic chains", &kernels, &AlphaTable::default(), n, steps, 0xca05), n, steps);
}

// ----------------------------------------------------------------- time

/// Heights of the point light over the floor at the frame instants (30
/// fps; linear in between, the last key closing the last shutter): the
/// floor's brightness changes by frame, and its shape too (a low light
/// lights a small spot).
const HEIGHTS: [f32; 7] = [0.25, 0.6, 0.35, 1.0, 0.45, 0.8, 0.5];
const FRAMES: u32 = 6;

/// The floor under a point light that changes height from frame to frame;
/// static camera and floor, shutter `shutter` (s). Labels: the frame, and
/// with a shutter the place s in it. A time move keeps the floor point and
/// the pixel, so the chain's time, given its pixel, must be distributed
/// ∝ f(u, t) over the open shutters.
/// What moves in the time tests besides the lamp.
#[derive(Clone, Copy, PartialEq)]
enum Moving {
    Lamp,
    Camera,
    /// The floor stretches along x about x = 0 by a different factor every
    /// frame (animated scale: not rigid).
    Stretch,
}

/// The floor's x scale at the frame instants.
const STRETCH: [f32; 7] = [1.0, 1.3, 0.8, 1.5, 1.1, 0.9, 1.2];

fn time_world(shutter: f32, moving: Moving) -> World {
    let mut b = SceneBuilder::new();
    let times: Vec<f32> = (0..HEIGHTS.len()).map(|k| k as f32 / 30.0).collect();
    if moving == Moving::Stretch {
        let sx: Vec<Vec3> = STRETCH.iter().map(|&x| Vec3::new(x, 1.0, 1.0)).collect();
        floor_moving(&mut b, || AnimatedTransform::new(vec![sweep_scene::builder::scale_keys(&times, &sx, Interpolation::Linear)]));
    } else {
        floor(&mut b);
    }
    let keys: Vec<(f32, Vec3)> = HEIGHTS.iter().enumerate().map(|(k, &h)| (k as f32 / 30.0, Vec3::new(0.3, h, 0.0))).collect();
    b.light(point_light(&keys));
    if moving == Moving::Camera {
        // A dolly toward the floor and to the side, orientation fixed: the
        // floor point under a pixel, and W (the camera's density per unit
        // area there), change from frame to frame.
        let eye0 = Vec3::new(0.0, 1.6, 1.4);
        let eyes: Vec<Vec3> = (0..HEIGHTS.len()).map(|k| eye0 + k as f32 * Vec3::new(0.03, -0.12, -0.08)).collect();
        let rot = sweep_scene::builder::look_at_rotation(eye0, Vec3::ZERO, Vec3::Y);
        b.camera(sweep_scene::Camera {
            name: "dolly".into(),
            yfov: 0.45,
            transform: AnimatedTransform::new(vec![sweep_math::NodeMotion {
                translation: Some(sweep_math::Track::new(times.clone(), eyes, Interpolation::Linear).unwrap()),
                rotation: Some(sweep_math::Track::new(times, vec![rot; HEIGHTS.len()], Interpolation::Linear).unwrap()),
                ..sweep_math::NodeMotion::from_trs(sweep_math::Trs::default())
            }]),
        });
    }
    World::new(Arc::new(b.build()), RenderSettings { shutter, ..settings(IntegratorKind::PmcerTime, FRAMES) })
}

fn time_chains(shutter: f32, moving: Moving, name: &str, seed: u64) {
    let world = time_world(shutter, moving);
    assert!(world.effects.light_motion.enabled, "the lamp's motion must be seen by the effect analysis");
    let tl = world.settings.timeline();
    let time = |k: usize, s: f32| tl.frame_time(k as u32) + s * shutter;
    let lamp = |t: f32| Vertex::delta_light(0, world.scene.lights[0].frame(t).0);
    let p = Problem::new(
        &world,
        0..2,
        FRAMES as usize,
        if shutter > 0.0 { 8 } else { 1 },
        |u, k, s| direct_g(&world, u, time(k, s), &lamp(time(k, s))),
        |u, k, s| direct_path(&world, u, time(k, s), k as u32, lamp(time(k, s))),
        |y| y.frame.expect("a time move stays in the sweep") as usize,
    );
    // Reach ±0.1 s (3 frames): moves beyond the ends or into a closed
    // shutter are rejected (OutOfSweep).
    let kernels: Vec<Box<dyn Perturbation>> = vec![Box::new(TimeShift::new(0.1))];
    let (n, steps) = (24_000, 12);
    assert_passes(p.run(name, &kernels, &AlphaTable::default(), n, steps, seed), n, steps);
}

/// Zero shutter: whole-frame moves. Broken on purpose to see it fail (not
/// committed): accepting every time move (Φ(Y)/Φ(X) = 1 in
/// `TimeShift::propose`) is rejected with χ² = 6570 on 575 dof (p = 0 in
/// f64); passing: χ² ≈ 542.
#[test]
fn time_chains_keep_the_distribution_over_frames() {
    time_chains(0.0, Moving::Lamp, "time chains", 0x71e0);
}

/// A half-frame shutter: continuous offsets, closed-shutter gaps, a lamp
/// that moves inside each shutter. Broken on purpose (not committed): an
/// asymmetric offset, uniform in [−0.9r, 1.1r] (`sample_offset`), is
/// rejected with χ² = 2885 on 575 dof (p ≈ 3e-303); accepting every move,
/// χ² = 2564; passing: χ² ≈ 563.
#[test]
fn time_chains_keep_the_distribution_over_open_shutters() {
    time_chains(0.5 / 30.0, Moving::Lamp, "time chains, half-frame shutter", 0x71e1);
}

/// A moving camera: a time move keeps the floor point and moves its pixel,
/// so the chain lives in the area measure of the floor and Φ needs the
/// camera's W(z₁) to match the target in the image-plane measure. Broken on
/// purpose (not committed): Φ without W(z₁) (`TimeShift::phi`) is rejected
/// with χ² = 1950 on 575 dof (p ≈ 9e-149) — and passes the two still-camera
/// tests above, where W does not change; passing: χ² ≈ 542.
#[test]
fn time_chains_keep_the_distribution_with_a_moving_camera() {
    time_chains(0.0, Moving::Camera, "time chains, moving camera", 0x71e2);
}

/// An animated scale: a time move carries the floor point by its object-space
/// identity, and the floor's area changes, so the acceptance needs the area
/// Jacobian A(t₁)/A(t₀). Broken on purpose (not committed): dropping it
/// (`jac` = 1 in `TimeShift::perturb_to`) is rejected with χ² = 1405 on
/// 575 dof (p ≈ 3e-71) and only here; passing: χ² ≈ 583.
#[test]
fn time_chains_keep_the_distribution_on_a_stretching_floor() {
    let world = time_world(0.0, Moving::Stretch);
    assert!(world.effects.nonrigid_scale.enabled, "the stretch must be seen as non-rigid");
    time_chains(0.0, Moving::Stretch, "time chains, stretching floor", 0x71e3);
}
