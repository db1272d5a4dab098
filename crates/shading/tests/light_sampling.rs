//! Area-light sampling (`LightSet`) through the shared χ² harness: the
//! triangle choice against the power weights computed here from the
//! geometry (luminance × area × sides, duplicates counted once), and the
//! solid-angle density of the sampled directions from a shading point
//! against the density the light set reports to the integrators
//! (pmf/area·d²/|cos θ_l|, the MIS term of `pt`), summed over every light
//! triangle a ray crosses, at a time where one light has moved.

use sweep_math::{AnimatedTransform, Interpolation, Rgb, Vec3, Vec3A};
use sweep_sampling::Stream;
use sweep_sampling::chi2::{Chi2Test, Draw, SphereDomain, chi2_discrete};
use sweep_scene::builder::translate_keys;
use sweep_scene::{Material, Mesh, Scene, SceneBuilder, shapes};
use sweep_shading::LightSet;

const TESTS: usize = 3;

fn scene() -> Scene {
    let mut b = SceneBuilder::new();
    let warm = b.material(Material::emitter("warm", Rgb::new(4.0, 3.0, 2.0)));
    let both = b.material(Material {
        double_sided: true,
        ..Material::emitter("both", Rgb::new(0.5, 2.0, 0.5))
    });
    let dim = b.material(Material::emitter("dim", Rgb::splat(1.5)));
    let grey = b.material(Material::diffuse("grey", Rgb::splat(0.5)));
    // Ceiling panel facing down (Y × X = −Z).
    let ceiling = b.mesh(shapes::quad(
        "ceiling",
        Vec3::new(-0.5, -0.5, 1.0),
        Vec3::Y,
        Vec3::X,
        warm,
    ));
    // A double-sided wall panel, tilted.
    let wall = b.mesh(shapes::quad(
        "wall",
        Vec3::new(0.8, -0.3, 0.2),
        Vec3::new(0.0, 0.6, 0.1),
        Vec3::new(-0.1, 0.0, 0.5),
        both,
    ));
    // A triangle pair plus an exact duplicate of the first (reversed order):
    // one surface, to be sampled once.
    let mut dup = shapes::quad(
        "dup",
        Vec3::new(-0.9, 0.2, 0.4),
        Vec3::new(0.0, 0.3, 0.0),
        Vec3::new(0.3, 0.0, 0.2),
        dim,
    );
    dup.triangles.push([2, 1, 0]);
    let dup = b.mesh(dup);
    let floor = b.mesh(shapes::quad(
        "floor",
        Vec3::new(-1.0, -1.0, -0.1),
        Vec3::X * 2.0,
        Vec3::Y * 2.0,
        grey,
    ));
    b.instance("ceiling", ceiling, AnimatedTransform::identity());
    b.instance("wall", wall, AnimatedTransform::identity());
    // The duplicate-carrying light moves by (0, 0.2, 0.1) over [0, 1].
    let motion = translate_keys(
        &[0.0, 1.0],
        &[Vec3::ZERO, Vec3::new(0.0, 0.2, 0.1)],
        Interpolation::Linear,
    );
    b.instance("dup", dup, AnimatedTransform::new(vec![motion]));
    b.instance("floor", floor, AnimatedTransform::identity());
    b.camera_look_at(Vec3::new(0.0, -3.0, 0.5), Vec3::ZERO, Vec3::Z, 0.8);
    b.build()
}

/// One light triangle in world space at time t, with what the test
/// expects of it: (instance, prim, vertices, power weight at t = 0).
fn light_triangles(s: &Scene, t: f32) -> Vec<(u32, u32, [Vec3A; 3], f64)> {
    let mut out = Vec::new();
    for (ii, inst) in s.instances.iter().enumerate() {
        let mesh: &Mesh = &s.meshes[inst.mesh as usize];
        let mat = &s.materials[mesh.material as usize];
        if !mat.is_emissive() {
            continue;
        }
        let (m0, mt) = (inst.transform.eval(0.0), inst.transform.eval(t));
        let mut seen: Vec<[Vec3; 3]> = Vec::new();
        for (pi, tri) in mesh.triangles.iter().enumerate() {
            let v = tri.map(|i| mesh.positions[i as usize]);
            let mut key = v;
            key.sort_by(|a, b| a.to_array().partial_cmp(&b.to_array()).unwrap());
            if seen.contains(&key) {
                continue;
            }
            seen.push(key);
            let w0 = v.map(|p| m0.transform_point3a(p.into()));
            let area = 0.5 * (w0[1] - w0[0]).cross(w0[2] - w0[0]).length() as f64;
            let sides = if mat.double_sided { 2.0 } else { 1.0 };
            let weight = mat.emission.luminance() as f64 * area * sides;
            out.push((
                ii as u32,
                pi as u32,
                v.map(|p| mt.transform_point3a(p.into())),
                weight,
            ));
        }
    }
    out
}

#[test]
fn triangle_choice_follows_power_and_counts_duplicates_once() {
    let s = scene();
    let set = LightSet::new(&s, 0.0);
    let tris = light_triangles(&s, 0.5);
    assert_eq!(tris.len(), 6, "2 + 2 + 2 unique light triangles (of 7)");
    assert_eq!(set.len(), 6);
    let total: f64 = tris.iter().map(|t| t.3).sum();
    let pmf: Vec<f64> = tris.iter().map(|t| t.3 / total).collect();
    // What the set reports (the integrators' MIS term) matches, the
    // duplicate prim reporting its twin's probability.
    for (k, t) in tris.iter().enumerate() {
        assert!(
            (set.pmf(t.0, t.1) as f64 - pmf[k]).abs() < 1e-6,
            "pmf of {k}"
        );
    }
    let dup = tris.iter().find(|t| t.0 == 2).unwrap();
    assert_eq!(set.pmf(2, 2), set.pmf(dup.0, 0));
    assert_eq!(set.pmf(3, 0), 0.0, "the floor does not emit");
    chi2_discrete("light choice", &pmf, 200_000, 1, TESTS, |r| {
        let sweep_shading::Sampled::Area(ls) = set.sample(&s, r.next_f32(), r.next_2d(), 0.5, Vec3A::ZERO)? else { return None };
        tris.iter()
            .position(|t| t.0 == ls.instance && t.1 == ls.prim)
    })
    .unwrap_or_else(|e| panic!("{e}"));
}

/// Ray–triangle distance (Möller–Trumbore in f64), if hit in front.
fn hit(o: Vec3A, d: Vec3A, v: &[Vec3A; 3]) -> Option<f64> {
    let f = |a: Vec3A| glam::DVec3::new(a.x as f64, a.y as f64, a.z as f64);
    let (o, d, a, b, c) = (f(o), f(d), f(v[0]), f(v[1]), f(v[2]));
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-14 {
        return None;
    }
    let s = o - a;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let t = e2.dot(q) / det;
    (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0).then_some(t)
}

#[test]
fn sampled_directions_have_the_density_the_light_set_reports() {
    let s = scene();
    let set = LightSet::new(&s, 0.0);
    let time = 0.5;
    let tris = light_triangles(&s, time);
    for (k, x) in [Vec3A::new(0.1, -0.2, 0.0), Vec3A::new(-0.3, 0.4, 0.6)]
        .into_iter()
        .enumerate()
    {
        Chi2Test::new(
            format!("light directions from {x}"),
            SphereDomain::uniform(),
        )
        .seed(k as u64)
        .tests(TESTS)
        .assert(
            |r: &mut Stream| {
                let sweep_shading::Sampled::Area(ls) = set.sample(&s, r.next_f32(), r.next_2d(), time, x)? else { return None };
                // The point lies on its triangle where the barycentrics say.
                let v = &tris
                    .iter()
                    .find(|t| t.0 == ls.instance && t.1 == ls.prim)?
                    .2;
                let p = v[0] * (1.0 - ls.b1 - ls.b2) + v[1] * ls.b1 + v[2] * ls.b2;
                assert!(
                    (p - ls.p).length() < 1e-5
                        && ls.n.cross((v[1] - v[0]).cross(v[2] - v[0])).length() < 1e-5
                );
                let to = ls.p - x;
                let d2 = to.length_squared();
                let wi = to / d2.sqrt();
                let cos_l = ls.n.dot(wi).abs() as f64;
                Some(Draw::new(wi, ls.pdf_area as f64 * d2 as f64 / cos_l))
            },
            |w: &Vec3A| {
                // Every light triangle along the ray adds its density.
                tris.iter()
                    .filter_map(|(inst, prim, v, _)| {
                        let t = hit(x, *w, v)?;
                        let n = (v[1] - v[0]).cross(v[2] - v[0]);
                        let area = 0.5 * n.length() as f64;
                        let cos = (n.normalize().dot(*w) as f64).abs();
                        Some(set.pmf(*inst, *prim) as f64 / area * t * t / cos)
                    })
                    .sum()
            },
        );
    }
}
