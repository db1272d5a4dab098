//! The bundled demo scenes (written to `scenes/` by the `scenegen` program).
//!
//! All share one Cornell box: the classic proportions scaled to a 2 m cube,
//! x ∈ [−1, 1] (red wall at −x on the left, green at +x on the right),
//! y ∈ [0, 2] (floor, ceiling), z ∈ [−1, 1] (back wall at −1, open front at
//! +1), and the classic camera: 2.88 m in front of the opening (800 of the
//! original 555-unit box), at mid-height, vertical field of view 39.3°.

use sweep_math::{AnimatedTransform, Interpolation, NodeMotion, Quat, Rgb, Vec3};
use sweep_scene::builder::{look_at_trs, track, translate_keys, trs};
use sweep_scene::{Camera, Material, MaterialKind, RenderHints, Scene, SceneBuilder, shapes};

/// Names and builders of every bundled scene, in the order they are written.
pub fn all() -> Vec<(&'static str, Scene)> {
    vec![("cornell", cornell()), ("cornell-caustics", cornell_caustics()), ("cornell-camera", cornell_camera())]
}

/// The classic camera position and field of view.
pub const CAMERA_EYE: Vec3 = Vec3::new(0.0, 1.0, 3.88);
pub const CAMERA_TARGET: Vec3 = Vec3::new(0.0, 1.0, 0.0);
pub const CAMERA_YFOV_DEG: f32 = 39.3;
/// Height of the area light's plane (2 cm below the ceiling).
pub const LIGHT_Y: f32 = 1.98;
/// Segments and rings of every sphere.
pub const SPHERE_SEGMENTS: u32 = 48;
pub const SPHERE_RINGS: u32 = 24;
/// Radius of the balls of `cornell-caustics`.
pub const BALL_RADIUS: f32 = 0.3;

/// Key times and positions of the glass ball's centre in `cornell-caustics`
/// (LINEAR): left-front to centre to right-front, rolling on the floor.
pub const BALL_TIMES: [f32; 3] = [0.0, 1.0, 2.0];
pub const BALL_PATH: [Vec3; 3] =
    [Vec3::new(-0.6, BALL_RADIUS, 0.35), Vec3::new(0.0, BALL_RADIUS, 0.15), Vec3::new(0.6, BALL_RADIUS, 0.35)];
/// Centre of the still mirror ball (back left).
pub const MIRROR_CENTER: Vec3 = Vec3::new(-0.45, BALL_RADIUS, -0.45);

/// Walls, light and camera; returns the builder and the white material.
fn shell(light_size: f32, light_radiance: f32) -> (SceneBuilder, u32) {
    let mut b = SceneBuilder::new();
    // Albedos of the measured Cornell box, as PBRT/Mitsuba ship it.
    let white = b.material(Material::diffuse("white", Rgb::new(0.725, 0.71, 0.68)));
    let red = b.material(Material::diffuse("red", Rgb::new(0.63, 0.065, 0.05)));
    let green = b.material(Material::diffuse("green", Rgb::new(0.14, 0.45, 0.091)));
    let light = b.material(Material::emitter("light", Rgb::splat(light_radiance)));
    let (x2, y2, z2) = (Vec3::X * 2.0, Vec3::Y * 2.0, Vec3::Z * 2.0);
    let c = Vec3::new(-1.0, 0.0, -1.0);
    // (name, corner, u, v, material) with u × v pointing into the box.
    let walls = [
        ("floor", c, z2, x2, white),
        ("ceiling", Vec3::new(-1.0, 2.0, -1.0), x2, z2, white),
        ("back", c, x2, y2, white),
        ("left", c, y2, z2, red),
        ("right", Vec3::new(1.0, 0.0, -1.0), z2, y2, green),
    ];
    for (name, corner, u, v, m) in walls {
        let mesh = b.mesh(shapes::quad(name, corner, u, v, m));
        b.instance(name, mesh, AnimatedTransform::identity());
    }
    // Facing down: X × Z = −Y.
    let h = light_size * 0.5;
    let lq = shapes::quad("light", Vec3::new(-h, LIGHT_Y, -h), Vec3::X * light_size, Vec3::Z * light_size, light);
    let lm = b.mesh(lq);
    b.instance("light", lm, AnimatedTransform::identity());
    b.camera_look_at(CAMERA_EYE, CAMERA_TARGET, Vec3::Y, CAMERA_YFOV_DEG.to_radians());
    (b, white)
}

/// The two blocks of the classic box (165 and 330 of 555 units tall, turned
/// about −17° and +17°), each a cuboid centred on its node's origin, placed by a TRS node.
fn blocks(b: &mut SceneBuilder, white: u32) {
    let s = 2.0 / 555.0;
    let side = 165.0 * s;
    // Centres of the classic blocks' footprints, mapped into our frame
    // (x = (278 − X)·s, z = (279.6 − Z)·s: a half turn about Y, so the
    // classic rotation angles keep their sign).
    let short = (Vec3::new((278.0 - 185.5) * s, 0.5 * side, (279.6 - 169.0) * s), -17.0f32, side);
    let tall = (Vec3::new((278.0 - 368.5) * s, side, (279.6 - 351.25) * s), 17.0f32, 2.0 * side);
    for (name, (center, deg, height)) in [("short block", short), ("tall block", tall)] {
        let half = Vec3::new(0.5 * side, 0.5 * height, 0.5 * side);
        let mesh = b.mesh(shapes::cuboid(name, -half, half, white));
        let node = trs(center, Quat::from_rotation_y(deg.to_radians()), Vec3::ONE);
        b.instance(name, mesh, AnimatedTransform::new(vec![node]));
    }
}

fn hints(frames: u32) -> RenderHints {
    RenderHints { fps: Some(30.0), frames: Some(frames), width: Some(256), height: Some(256), shutter: None }
}

/// Static Cornell box: 0.5 m square light of radiance 16, two blocks.
pub fn cornell() -> Scene {
    let (mut b, white) = shell(0.5, 16.0);
    blocks(&mut b, white);
    b.hints(hints(1));
    b.build()
}

/// The box without blocks, a solid glass ball (ior 1.5) rolling across the
/// floor in front (LINEAR keys at 0, 1, 2 s) so its caustic moves, and a
/// still mirror ball at the back left; 0.5 m light of radiance 20.
pub fn cornell_caustics() -> Scene {
    let (mut b, _white) = shell(0.5, 20.0);
    let glass = b.material(Material {
        name: "glass".into(),
        kind: MaterialKind::Glass { ior: 1.5, tint: Rgb::WHITE, thin: false },
        emission: Rgb::BLACK,
        double_sided: false,
    });
    let mirror = b.material(Material {
        name: "mirror".into(),
        kind: MaterialKind::Mirror { reflectance: Rgb::splat(0.9) },
        emission: Rgb::BLACK,
        double_sided: false,
    });
    let ball = b.mesh(shapes::uv_sphere("glass ball", Vec3::ZERO, BALL_RADIUS, SPHERE_SEGMENTS, SPHERE_RINGS, glass));
    let path = translate_keys(&BALL_TIMES, &BALL_PATH, Interpolation::Linear);
    b.instance("glass ball", ball, AnimatedTransform::new(vec![path]));
    let mball = b.mesh(shapes::uv_sphere("mirror ball", Vec3::ZERO, BALL_RADIUS, SPHERE_SEGMENTS, SPHERE_RINGS, mirror));
    b.instance("mirror ball", mball, AnimatedTransform::new(vec![trs(MIRROR_CENTER, Quat::IDENTITY, Vec3::ONE)]));
    b.hints(hints(60));
    b.build()
}

/// Camera keys of `cornell-camera`: eye positions at 0, 1, 2 s, each
/// looking at the box centre (a dolly in from the right with a small pan).
pub const CAMERA_TIMES: [f32; 3] = [0.0, 1.0, 2.0];
pub const CAMERA_PATH: [Vec3; 3] = [Vec3::new(0.35, 1.0, 3.88), Vec3::new(0.0, 1.02, 3.55), Vec3::new(-0.3, 1.05, 3.25)];

/// The static `cornell` box seen from a moving camera: LINEAR translation
/// and rotation (slerp) keys over 2 s.
pub fn cornell_camera() -> Scene {
    let (mut b, white) = shell(0.5, 16.0);
    blocks(&mut b, white);
    let poses: Vec<_> = CAMERA_PATH.iter().map(|&eye| look_at_trs(eye, CAMERA_TARGET, Vec3::Y)).collect();
    let rotations: Vec<Quat> = poses.iter().map(|p| p.rotation).collect();
    let node = NodeMotion {
        translation: Some(track(&CAMERA_TIMES, &CAMERA_PATH, Interpolation::Linear)),
        rotation: Some(track(&CAMERA_TIMES, &rotations, Interpolation::Linear)),
        ..NodeMotion::from_trs(poses[0])
    };
    b.camera(Camera { name: "camera".into(), yfov: CAMERA_YFOV_DEG.to_radians(), transform: AnimatedTransform::new(vec![node]) });
    b.hints(hints(60));
    b.build()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_scenes_are_sane() {
        for (name, s) in all() {
            assert!(s.triangle_count() < 20_000, "{name}: {}", s.triangle_count());
            assert!(s.materials.iter().any(|m| m.is_emissive()), "{name} has no light");
        }
        let c = cornell_caustics();
        assert_eq!(c.animation_end, 2.0);
        assert!(c.materials.iter().any(|m| matches!(m.kind, MaterialKind::Glass { thin: false, .. })));
        assert!(c.materials.iter().any(|m| matches!(m.kind, MaterialKind::Mirror { .. })));
        // The balls never touch each other or the walls.
        for k in 0..=200 {
            let t = 2.0 * k as f32 / 200.0;
            let p = c.instances.iter().find(|i| i.name == "glass ball").unwrap().transform.eval(t).translation;
            let p = Vec3::from(p);
            assert!((p - MIRROR_CENTER).length() > 2.0 * BALL_RADIUS + 0.05, "t={t}: {p}");
            assert!(p.x.abs() + BALL_RADIUS < 1.0 && p.z.abs() + BALL_RADIUS < 1.0);
        }
        assert_eq!(cornell().animation_end, 0.0);
        let cam = cornell_camera();
        assert_eq!(cam.animation_end, 2.0);
        assert!(cam.camera.transform.as_fixed().is_none());
        // The camera stays outside the open front and looks into the box.
        for k in 0..=20 {
            let m = cam.camera.transform.eval(k as f32 / 10.0);
            let fwd = m.transform_vector3(-Vec3::Z);
            assert!(m.translation.z > 1.5 && fwd.z < -0.99, "{fwd}");
        }
    }
}
