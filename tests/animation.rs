//! Keyframe animation through the whole loader: a scene written as glTF by
//! `sweep_scenegen::write_gltf`, read back by `sweep_scene::load`, and its
//! instances' `transform.eval(t)` checked against values computed here by
//! hand from the glTF 2.0 interpolation rules (Appendix C).

use sweep_math::{AnimatedTransform, Interpolation, NodeMotion, Quat, Rgb, Track, Trs, Vec3};
use sweep_scene::{Material, Scene, SceneBuilder, builder, shapes};

// Parent: rotation about a fixed oblique axis, LINEAR, keys at 0, 1, 2 s.
const ROT_TIMES: [f32; 3] = [0.0, 1.0, 2.0];
const ROT_DEG: [f32; 3] = [0.0, 60.0, 150.0];
fn axis() -> Vec3 {
    Vec3::new(1.0, 2.0, 2.0) / 3.0
}

// Child: translation STEP at 0.5 and 1.5 s.
const STEP_TIMES: [f32; 2] = [0.5, 1.5];
const STEP_VALUES: [Vec3; 2] = [Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 2.0, -1.0)];

// Child: scale CUBICSPLINE at 0, 1, 3 s (unequal intervals, so the tangents'
// scaling by the interval length matters): (in-tangent, value, out-tangent).
const CUBIC_TIMES: [f32; 3] = [0.0, 1.0, 3.0];
const CUBIC: [[Vec3; 3]; 3] = [
    [Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 1.0), Vec3::new(2.0, 0.0, 0.0)],
    [Vec3::new(-1.0, 1.0, 0.0), Vec3::new(2.0, 1.0, 0.5), Vec3::new(0.0, 0.0, 1.0)],
    [Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 1.0), Vec3::new(0.0, 0.0, 0.0)],
];

/// The rotation angle (degrees) of the parent at time t, by hand: constant
/// outside the keys, linear in between (slerp about one axis is linear in angle).
fn rot_deg(t: f32) -> f32 {
    if t <= ROT_TIMES[0] {
        return ROT_DEG[0];
    }
    for i in 0..2 {
        if t < ROT_TIMES[i + 1] {
            let s = (t - ROT_TIMES[i]) / (ROT_TIMES[i + 1] - ROT_TIMES[i]);
            return ROT_DEG[i] + s * (ROT_DEG[i + 1] - ROT_DEG[i]);
        }
    }
    ROT_DEG[2]
}

/// STEP: the value of the last key at or before t (the first before it).
fn step(t: f32) -> Vec3 {
    if t >= STEP_TIMES[1] { STEP_VALUES[1] } else { STEP_VALUES[0] }
}

/// glTF Appendix C cubic Hermite spline, written out.
fn cubic(t: f32) -> Vec3 {
    if t <= CUBIC_TIMES[0] {
        return CUBIC[0][1];
    }
    if t >= CUBIC_TIMES[2] {
        return CUBIC[2][1];
    }
    let k = if t < CUBIC_TIMES[1] { 0 } else { 1 };
    let dt = CUBIC_TIMES[k + 1] - CUBIC_TIMES[k];
    let s = (t - CUBIC_TIMES[k]) / dt;
    let (s2, s3) = (s * s, s * s * s);
    (2.0 * s3 - 3.0 * s2 + 1.0) * CUBIC[k][1]
        + dt * (s3 - 2.0 * s2 + s) * CUBIC[k][2]
        + (-2.0 * s3 + 3.0 * s2) * CUBIC[k + 1][1]
        + dt * (s3 - s2) * CUBIC[k + 1][0]
}

/// Object point p in the world at time t: parent R(t) applied to the
/// child's T(t) + S(t)∘p.
fn expected_point(t: f32, p: Vec3) -> Vec3 {
    let r = Quat::from_axis_angle(axis(), rot_deg(t).to_radians());
    r * (step(t) + cubic(t) * p)
}

fn scene() -> Scene {
    let mut b = SceneBuilder::new();
    let m = b.material(Material::diffuse("grey", Rgb::splat(0.5)));
    let cube = b.mesh(shapes::cuboid("cube", Vec3::splat(-0.5), Vec3::splat(0.5), m));

    let rots: Vec<Quat> = ROT_DEG.iter().map(|d| Quat::from_axis_angle(axis(), d.to_radians())).collect();
    let parent = builder::rotate_keys(&ROT_TIMES, &rots, Interpolation::Linear);
    let cubic_values: Vec<Vec3> = CUBIC.iter().flatten().copied().collect();
    let child = NodeMotion {
        translation: Some(Track::new(STEP_TIMES.to_vec(), STEP_VALUES.to_vec(), Interpolation::Step).unwrap()),
        scale: Some(Track::new(CUBIC_TIMES.to_vec(), cubic_values, Interpolation::CubicSpline).unwrap()),
        ..NodeMotion::from_trs(Trs { translation: STEP_VALUES[0], rotation: Quat::IDENTITY, scale: CUBIC[0][1] })
    };
    b.instance("nested", cube, AnimatedTransform::new(vec![parent, child]));

    // Nearly half turns. "half-" goes 0 → 179.9° about Y; "through-180" goes
    // 100° → −100° (260°), whose short arc passes through 180°; "negated"
    // is the same with the second key stored as −q (the same rotation).
    let y = |deg: f32| Quat::from_rotation_y(deg.to_radians());
    for (name, a, bq) in [("half", y(0.0), y(179.9)), ("through-180", y(100.0), y(-100.0)), ("through-180-negated", y(100.0), -y(-100.0))] {
        let node = builder::rotate_keys(&[0.0, 1.0], &[a, bq], Interpolation::Linear);
        b.instance(name, cube, AnimatedTransform::new(vec![node]));
    }
    b.camera_look_at(Vec3::new(0.0, 1.0, 6.0), Vec3::ZERO, Vec3::Y, 0.8);
    b.build()
}

fn load_round_trip() -> Scene {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("anim.gltf");
    sweep_scenegen::write_gltf(&scene(), &path).unwrap();
    let s = sweep_scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert!(s.warnings.is_empty(), "unexpected warnings: {:?}", s.warnings);
    s
}

fn instance<'a>(s: &'a Scene, name: &str) -> &'a AnimatedTransform {
    &s.instances.iter().find(|i| i.name == name).unwrap_or_else(|| panic!("no instance {name}")).transform
}

#[test]
fn hand_computed_reference_is_what_the_spec_says() {
    // Spot values of the hand formulas themselves (worked on paper).
    assert!((cubic(0.5) - Vec3::new(1.875, 0.875, 0.75)).length() < 1e-6, "{}", cubic(0.5));
    assert!((cubic(2.0) - Vec3::new(1.5, 1.0, 1.0)).length() < 1e-6, "{}", cubic(2.0));
    assert_eq!(rot_deg(1.5), 105.0);
    assert_eq!(step(1.4999), STEP_VALUES[0]);
}

#[test]
fn nested_linear_step_cubic_animation_survives_the_loader() {
    let s = load_round_trip();
    assert_eq!(s.animation_end, 3.0, "latest key of any channel");
    let m = instance(&s, "nested");
    assert_eq!(m.chain.len(), 2, "parent and child nodes");
    assert!(m.as_fixed().is_none());
    let probes = [Vec3::ZERO, Vec3::X, Vec3::new(0.5, -0.5, 0.5), Vec3::new(-0.3, 0.2, 0.9)];
    // At keys, between keys, just either side of the STEP key, before the
    // first key and after the last.
    let times = [-5.0, -0.001, 0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.4999, 1.5, 1.75, 2.0, 2.5, 2.999, 3.0, 3.001, 100.0];
    for &t in &times {
        let mt = m.eval(t);
        for &p in &probes {
            let got = mt.transform_point3(p);
            let want = expected_point(t, p);
            assert!((got - want).length() < 2e-5 * (1.0 + want.length()), "t = {t}, p = {p}: got {got}, want {want}");
        }
    }
    // Before the first key / after the last, the pose is frozen.
    assert_eq!(m.eval(-5.0), m.eval(-1.0));
    assert_eq!(m.eval(3.0), m.eval(50.0));
    // Motion detection agrees: moving inside the keys, still outside.
    assert!(m.varies_in(0.1, 0.2));
    assert!(!m.varies_in(3.0, 9.0));
    assert!(!m.varies_in(-2.0, -1.0));
    // Scale varies: the effect analysis calls this non-rigid.
    assert!(m.scale_varies_in(0.0, 1.0));
}

#[test]
fn near_half_turn_keys_stay_unit_finite_and_take_the_short_way() {
    let s = load_round_trip();
    let cases: [(&str, f32, f32); 3] = [("half", 0.0, 179.9), ("through-180", 100.0, 260.0), ("through-180-negated", 100.0, 260.0)];
    for (name, a0, a1) in cases {
        let m = instance(&s, name);
        for i in 0..=200 {
            let t = -0.5 + 2.0 * i as f32 / 200.0;
            let mt = m.eval(t);
            let cols = [mt.matrix3.x_axis, mt.matrix3.y_axis, mt.matrix3.z_axis];
            assert!(cols.iter().all(|c| c.is_finite()) && mt.translation.is_finite(), "{name} t = {t}: {mt:?}");
            for c in cols {
                assert!((c.length() - 1.0).abs() < 1e-5, "{name} t = {t}: column {c} not unit (rotation not normalised)");
            }
            assert!((mt.matrix3.determinant() - 1.0).abs() < 1e-5, "{name} t = {t}: not a rotation");
            // The short way: the angle moves linearly from a0 to a1 (through 90°
            // for "half", through 180° for the other two).
            let s = t.clamp(0.0, 1.0);
            let want = Quat::from_rotation_y((a0 + s * (a1 - a0)).to_radians());
            let x = mt.transform_vector3(Vec3::X);
            let wx = want * Vec3::X;
            assert!((x - wx).length() < 1e-4, "{name} t = {t}: +X goes to {x}, short arc says {wx}");
        }
        // Mid-time pose, explicitly.
        let mid = m.eval(0.5).transform_vector3(Vec3::X);
        let mid_deg = 0.5 * (a0 + a1);
        let want = Vec3::new(mid_deg.to_radians().cos(), 0.0, -mid_deg.to_radians().sin());
        assert!((mid - want).length() < 1e-4, "{name}: mid-time +X is {mid}, want {want} ({mid_deg}°)");
    }
}
