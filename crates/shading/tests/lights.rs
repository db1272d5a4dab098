//! Delta lights in the light set against analytic values: what a point,
//! spot or directional light delivers to a receiver, the units, the range,
//! an animated light, and the power-proportional selection among area and
//! delta lights (chi² of the sampler against its pmf; an unbiased
//! irradiance estimate through the selection).

use std::f32::consts::{FRAC_PI_2, PI};
use sweep_math::{AnimatedTransform, Interpolation, Quat, Rgb, Vec3, Vec3A};
use sweep_sampling::Stream;
use sweep_scene::builder::{translate_keys, trs};
use sweep_scene::{LightKind, LightUnits, Material, PunctualLight, Scene, SceneBuilder, shapes};
use sweep_shading::{LightSet, Sampled, lights::punctual_toward};

fn light(kind: LightKind, intensity: f32, at: Vec3, rotation: Quat) -> PunctualLight {
    PunctualLight {
        name: "l".into(),
        kind,
        intensity: Rgb::splat(intensity),
        range: None,
        transform: AnimatedTransform::new(vec![trs(at, rotation, Vec3::ONE)]),
    }
}

/// A 20 m floor (y = 0) and the given lights (and optionally a 1 m² area light).
fn scene(lights: Vec<PunctualLight>, area: Option<f32>) -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.5)));
    let floor = b.mesh(shapes::quad("floor", Vec3::new(-10.0, 0.0, 10.0), Vec3::X * 20.0, -Vec3::Z * 20.0, white));
    b.instance("floor", floor, AnimatedTransform::identity());
    if let Some(le) = area {
        let em = b.material(Material::emitter("panel", Rgb::splat(le)));
        let m = b.mesh(shapes::quad("panel", Vec3::new(-0.5, 3.0, -0.5), Vec3::X, Vec3::Z, em));
        b.instance("panel", m, AnimatedTransform::identity());
    }
    for l in lights {
        b.light(l);
    }
    b.camera_look_at(Vec3::new(0.0, 2.0, 5.0), Vec3::ZERO, Vec3::Y, 0.8);
    b.build()
}

fn only_delta(set: &LightSet, s: &Scene, x: Vec3A, t: f32) -> sweep_shading::DeltaSample {
    match set.sample(s, 0.5, [0.5, 0.5], t, x) {
        Some(Sampled::Delta(d)) => d,
        other => panic!("expected a delta sample, got {other:?}"),
    }
}

#[test]
fn point_light_gives_inverse_square_irradiance_in_both_unit_conventions() {
    // 683 cd at 2 m above the origin; receivers on the floor.
    let mut s = scene(vec![light(LightKind::Point, 683.0, Vec3::new(0.0, 2.0, 0.0), Quat::IDENTITY)], None);
    let set = LightSet::new(&s, 0.0);
    assert_eq!(set.delta_count(), 1);
    for x in [Vec3A::ZERO, Vec3A::new(1.5, 0.0, 0.0), Vec3A::new(-3.0, 0.0, 4.0)] {
        let d = only_delta(&set, &s, x, 0.0);
        let to = Vec3A::new(0.0, 2.0, 0.0) - x;
        let r = to.length();
        assert_eq!(d.pmf, 1.0);
        assert!((d.dist - r).abs() < 1e-5 * r);
        assert!((d.wi - to / r).length() < 1e-6);
        // Irradiance on the floor E = I cosθ / d², I = 683/683 = 1 W/sr.
        let e = d.li.g * Vec3A::Y.dot(d.wi);
        let analytic = 1.0 * (2.0 / r) / (r * r);
        assert!((e - analytic).abs() < 1e-5 * analytic, "{e} vs {analytic}");
    }
    s.light_units = LightUnits::Literal;
    let set = LightSet::new(&s, 0.0);
    let d = only_delta(&set, &s, Vec3A::ZERO, 0.0);
    assert!((d.li.r - 683.0 / 4.0).abs() < 1e-3, "literal: 683 W/sr at 2 m gives 683/4 W/m², got {}", d.li.r);
}

#[test]
fn range_cuts_the_light_off_at_its_distance() {
    let mut l = light(LightKind::Point, 683.0, Vec3::new(0.0, 2.0, 0.0), Quat::IDENTITY);
    l.range = Some(3.0);
    let s = scene(vec![l], None);
    let set = LightSet::new(&s, 0.0);
    // Inside the range (2 m, and √(4+4) ≈ 2.83 m): the inverse-square law exactly.
    let d = only_delta(&set, &s, Vec3A::new(2.0, 0.0, 0.0), 0.0);
    assert!((d.li.g - 1.0 / 8.0).abs() < 1e-6, "{}", d.li.g);
    // Beyond (√(9+4) ≈ 3.6 m): nothing.
    let d = only_delta(&set, &s, Vec3A::new(3.0, 0.0, 0.0), 0.0);
    assert!(d.li.is_black());
}

#[test]
fn spot_falloff_inside_between_and_outside_the_cones() {
    // A spot 2 m up, turned to point down (−Z → −Y), cones 0.3 and 0.5 rad.
    let (inner, outer) = (0.3f32, 0.5f32);
    let down = Quat::from_rotation_x(-FRAC_PI_2);
    let s = scene(vec![light(LightKind::Spot { inner, outer }, 683.0, Vec3::new(0.0, 2.0, 0.0), down)], None);
    let set = LightSet::new(&s, 0.0);
    let at_angle = |theta: f32| Vec3A::new(2.0 * theta.tan(), 0.0, 0.0);
    let li = |theta: f32| {
        let x = at_angle(theta);
        let d = only_delta(&set, &s, x, 0.0);
        d.li.g * d.dist * d.dist // the intensity I(θ), W/sr
    };
    // Inside the inner cone: full intensity (1 W/sr).
    for th in [0.0, 0.1, 0.29] {
        assert!((li(th) - 1.0).abs() < 1e-4, "θ = {th}: {}", li(th));
    }
    // Between: ((cosθ − cos_o)/(cos_i − cos_o))², the specification's ramp.
    let (ci, co) = (inner.cos(), outer.cos());
    for th in [0.35f32, 0.4, 0.45] {
        let want = ((th.cos() - co) / (ci - co)).powi(2);
        assert!((li(th) - want).abs() < 2e-4, "θ = {th}: {} vs {want}", li(th));
        assert!(want > 0.01 && want < 0.99);
    }
    // Outside the outer cone, and behind the light: nothing.
    assert_eq!(li(0.55), 0.0);
    let above = punctual_toward(&s, 0, 0.0, Vec3A::new(0.0, 4.0, 0.0)).0;
    assert!(above.is_black());
    // The solid angle the selection uses: ∫ falloff dω by quadrature in cosθ.
    let n = 200_000;
    let num: f64 = (0..n)
        .map(|i| {
            let mu = -1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
            sweep_scene::punctual::spot_falloff(ci, co, mu as f32) as f64
        })
        .sum::<f64>()
        * 2.0
        / n as f64
        * std::f64::consts::TAU;
    let l = &s.lights[0];
    assert!((l.solid_angle() as f64 - num).abs() < 1e-4 * num, "{} vs {num}", l.solid_angle());
}

#[test]
fn directional_light_gives_lux_over_683_times_cosine() {
    // A sun tilted 30° from the zenith about +Z.
    let tilt = 30f32.to_radians();
    let rot = Quat::from_rotation_z(tilt) * Quat::from_rotation_x(-FRAC_PI_2);
    let s = scene(vec![light(LightKind::Directional, 1366.0, Vec3::new(5.0, 50.0, 0.0), rot)], None);
    let set = LightSet::new(&s, 0.0);
    for x in [Vec3A::ZERO, Vec3A::new(7.0, 0.0, -3.0)] {
        let d = only_delta(&set, &s, x, 0.0);
        assert!(d.dist.is_infinite());
        // E = lux/683 · cosθ on the floor, θ = 30°, wherever the receiver is.
        let e = d.li.g * Vec3A::Y.dot(d.wi);
        let want = 1366.0 / 683.0 * tilt.cos();
        assert!((e - want).abs() < 1e-5, "{e} vs {want}");
        // The path vertex standing for it lies far along wi.
        let far = set.far_point(x, d.wi);
        assert!(((far - x).normalize() - d.wi).length() < 1e-5 && (far - x).length() > 1e3);
    }
}

#[test]
fn an_animated_light_is_sampled_where_its_node_is_at_the_sample_time() {
    let mut l = light(LightKind::Point, 683.0, Vec3::ZERO, Quat::IDENTITY);
    l.transform = AnimatedTransform::new(vec![translate_keys(&[0.0, 1.0], &[Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.0, 3.0, 0.0)], Interpolation::Linear)]);
    let s = scene(vec![l], None);
    let set = LightSet::new(&s, 0.0);
    for (t, h) in [(0.0f32, 1.0f32), (0.5, 2.0), (1.0, 3.0)] {
        let d = only_delta(&set, &s, Vec3A::ZERO, t);
        assert!((d.dist - h).abs() < 1e-5 && (d.li.g - 1.0 / (h * h)).abs() < 1e-5, "t = {t}: {} {}", d.dist, d.li.g);
    }
}

/// Chi² of the light selection against its pmf, and the pmf against the
/// documented power weights: area L·A vs point 4I vs spot I·Ω/π.
#[test]
fn selection_is_power_proportional_and_matches_its_pmf() {
    let spot = light(LightKind::Spot { inner: 0.2, outer: 0.6 }, 683.0 * 3.0, Vec3::new(1.0, 2.0, 0.0), Quat::from_rotation_x(-FRAC_PI_2));
    let point = light(LightKind::Point, 683.0 * 0.5, Vec3::new(-1.0, 2.0, 0.0), Quat::IDENTITY);
    let s = scene(vec![point, spot], Some(2.0));
    let set = LightSet::new(&s, 0.0);
    // Weights: the panel (2 triangles, 0.5 m² each, L = 2) 2·0.5·2 = 2 in all;
    // the point 4·0.5 = 2; the spot 3·Ω/π.
    let omega = s.lights[1].solid_angle();
    let w = [1.0f64, 1.0, 2.0, 3.0 * omega as f64 / PI as f64];
    let total: f64 = w.iter().sum();
    let mut counts = [0u64; 4];
    let n = 200_000u64;
    let mut rng = Stream::from_keys(&[42]);
    for _ in 0..n {
        match set.sample(&s, rng.next_f32(), rng.next_2d(), 0.0, Vec3A::new(0.3, 0.0, 0.2)).unwrap() {
            Sampled::Area(a) => {
                counts[a.prim as usize] += 1;
                assert!((a.pdf_area * 0.5 - (w[a.prim as usize] / total) as f32).abs() < 1e-5);
            }
            Sampled::Delta(d) => {
                counts[2 + d.light as usize] += 1;
                assert!((d.pmf - (w[2 + d.light as usize] / total) as f32).abs() < 1e-5);
            }
        }
    }
    // Pearson chi² with 3 dof: P(χ² > 16.27) = 1e-3.
    let chi2: f64 = (0..4)
        .map(|i| {
            let e = n as f64 * w[i] / total;
            (counts[i] as f64 - e).powi(2) / e
        })
        .sum();
    assert!(chi2 < 16.27, "chi² = {chi2}, counts {counts:?}");
}

/// Σ over picks of li·cosθ / pmf estimates the total irradiance from the
/// delta lights: two point lights, analytic sum, tolerance from the sample
/// variance (z < 4.5).
#[test]
fn irradiance_through_the_selection_is_unbiased() {
    let a = light(LightKind::Point, 683.0 * 2.0, Vec3::new(0.0, 1.0, 0.0), Quat::IDENTITY);
    let b = light(LightKind::Point, 683.0 * 5.0, Vec3::new(3.0, 4.0, 0.0), Quat::IDENTITY);
    let s = scene(vec![a, b], None);
    let set = LightSet::new(&s, 0.0);
    let x = Vec3A::ZERO;
    let analytic = 2.0 * 1.0 / 1.0 + 5.0 * (4.0 / 5.0) / 25.0;
    let n = 20_000;
    let mut rng = Stream::from_keys(&[7]);
    let v: Vec<f64> = (0..n)
        .map(|_| match set.sample(&s, rng.next_f32(), rng.next_2d(), 0.0, x).unwrap() {
            Sampled::Delta(d) => (d.li.g * Vec3A::Y.dot(d.wi) / d.pmf) as f64,
            Sampled::Area(_) => panic!("no area light"),
        })
        .collect();
    let m = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
    let se = (var / n as f64).sqrt();
    assert!(se > 0.0, "two lights: the estimate must vary");
    let z = (m - analytic as f64) / se;
    assert!(z.abs() < 4.5, "{m} ± {se} vs {analytic} (z = {z})");
}
