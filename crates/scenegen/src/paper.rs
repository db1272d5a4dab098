//! The paper's scene set (seed Figure 6 and Table 1), rebuilt as key-framed
//! rigid animations: `cb1` and `cb2` (the Cornell box with a moving glass
//! ball, a sharp and a smooth caustic), `room` (a window-lit room with a
//! moving glass ball and a turning mirror), `chess` (a board with a few
//! diffuse, mirror and glass pieces, two of them moving) and `basement`
//! (lit only from a side alcove, so nearly everything is indirect light and
//! the corners are dark).
//!
//! Every scene is sized to render at 256×256 in well under a minute per
//! frame at 16 spp with `pt` on a 2-core machine: a few thousand triangles,
//! 30 fps, 45 frames (1.5 s of animation).
//!
//! Orientation rule used throughout (see [`shapes::quad`]): a quad faces
//! `edge_u × edge_v`. With axis edges: Z×X = +Y (floors), X×Z = −Y
//! (ceilings, lights facing down), X×Y = +Z, Y×X = −Z, Y×Z = +X, Z×Y = −X.

use sweep_math::{AnimatedTransform, Interpolation, NodeMotion, Quat, Rgb, Vec3};
use sweep_scene::builder::{track, translate_keys, trs};
use sweep_scene::{Material, MaterialKind, Mesh, RenderHints, Scene, SceneBuilder, shapes};

/// Frames of every paper scene (30 fps): 1.5 s.
pub const FRAMES: u32 = 45;
/// Last key time of every paper scene's animation, seconds.
pub const DURATION: f32 = 1.5;

/// Names and builders of the paper scenes, in the order they are written.
pub fn all() -> Vec<(&'static str, Scene)> {
    vec![("cb1", cb1()), ("cb2", cb2()), ("room", room()), ("chess", chess()), ("basement", basement())]
}

fn hints() -> RenderHints {
    RenderHints { fps: Some(30.0), frames: Some(FRAMES), width: Some(256), height: Some(256), shutter: None }
}

fn glass(b: &mut SceneBuilder, name: &str) -> u32 {
    b.material(Material {
        name: name.into(),
        kind: MaterialKind::Glass { ior: 1.5, tint: Rgb::WHITE, thin: false },
        emission: Rgb::BLACK,
        double_sided: false,
    })
}

fn mirror(b: &mut SceneBuilder, name: &str, r: f32) -> u32 {
    b.material(Material {
        name: name.into(),
        kind: MaterialKind::Mirror { reflectance: Rgb::splat(r) },
        emission: Rgb::BLACK,
        double_sided: false,
    })
}

fn fixed(b: &mut SceneBuilder, mesh: Mesh) {
    let name = mesh.name.clone();
    let m = b.mesh(mesh);
    b.instance(&name, m, AnimatedTransform::identity());
}

/// One mesh made of several (all given the material `material`): vertices
/// and triangles appended, normals kept when every part has them.
pub fn merge(name: &str, parts: &[Mesh], material: u32) -> Mesh {
    let mut out = Mesh { name: name.into(), normals: Some(Vec::new()), material, ..Mesh::default() };
    for p in parts {
        let base = out.positions.len() as u32;
        out.positions.extend_from_slice(&p.positions);
        match (&mut out.normals, &p.normals) {
            (Some(d), Some(s)) => d.extend_from_slice(s),
            (n, _) => *n = None,
        }
        out.triangles.extend(p.triangles.iter().map(|t| t.map(|i| i + base)));
    }
    out
}

/// A closed cylinder along +Y: base centre `base`, `radius`, `height`,
/// `segments` slices (at least 3). Sides carry radial normals; the caps
/// have their own vertices with ±Y normals. Counter-clockwise seen from
/// outside. Triangles: 4·segments.
pub fn cylinder(name: &str, base: Vec3, radius: f32, height: f32, segments: u32, material: u32) -> Mesh {
    assert!(radius > 0.0 && height > 0.0 && radius.is_finite() && height.is_finite(), "cylinder({name}): bad size");
    let n = segments.max(3);
    let dir = |j: u32| {
        let phi = std::f32::consts::TAU * (j % n) as f32 / n as f32;
        Vec3::new(phi.cos(), 0.0, phi.sin())
    };
    let top = base + Vec3::Y * height;
    let mut m = Mesh { name: name.into(), normals: Some(Vec::new()), material, ..Mesh::default() };
    let (pos, nrm) = (&mut m.positions, m.normals.as_mut().expect("normals"));
    // Side: bottom ring 0..n, top ring n..2n.
    for j in 0..n {
        pos.push(base + dir(j) * radius);
        nrm.push(dir(j));
    }
    for j in 0..n {
        pos.push(top + dir(j) * radius);
        nrm.push(dir(j));
    }
    for j in 0..n {
        let (b0, b1, t0, t1) = (j, (j + 1) % n, n + j, n + (j + 1) % n);
        m.triangles.push([b0, t1, b1]);
        m.triangles.push([b0, t0, t1]);
    }
    // Caps: centre then ring, each.
    for (c, normal) in [(top, Vec3::Y), (base, -Vec3::Y)] {
        let ci = pos.len() as u32;
        pos.push(c);
        nrm.push(normal);
        for j in 0..n {
            pos.push(c + dir(j) * radius);
            nrm.push(normal);
        }
        for j in 0..n {
            let (a, b) = (ci + 1 + j, ci + 1 + (j + 1) % n);
            m.triangles.push(if normal.y > 0.0 { [ci, b, a] } else { [ci, a, b] });
        }
    }
    m
}

/// An axis-aligned closed room (inward-facing floor, ceiling and four
/// walls) between `lo` and `hi`, all of material `wall` except the floor.
fn room_shell(b: &mut SceneBuilder, lo: Vec3, hi: Vec3, floor: u32, wall: u32, ceiling: u32) {
    let d = hi - lo;
    let (dx, dy, dz) = (Vec3::X * d.x, Vec3::Y * d.y, Vec3::Z * d.z);
    let quads = [
        ("floor", lo, dz, dx, floor),
        ("ceiling", Vec3::new(lo.x, hi.y, lo.z), dx, dz, ceiling),
        ("back wall", lo, dx, dy, wall),
        ("front wall", Vec3::new(lo.x, lo.y, hi.z), dy, dx, wall),
        ("left wall", lo, dy, dz, wall),
        ("right wall", Vec3::new(hi.x, lo.y, lo.z), dz, dy, wall),
    ];
    for (name, c, u, v, m) in quads {
        fixed(b, shapes::quad(name, c, u, v, m));
    }
}

// ---------------------------------------------------------------------------
// CB1 / CB2

/// Radius of the glass ball of `cb1`/`cb2`.
pub const CB_BALL_RADIUS: f32 = 0.3;
/// Key times and centres of the glass ball (LINEAR): it rolls from the left
/// across the front of the box to the right, passing the tall block.
pub const CB_BALL_TIMES: [f32; 3] = [0.0, 0.75, 1.5];
pub const CB_BALL_PATH: [Vec3; 3] = [
    Vec3::new(-0.6, CB_BALL_RADIUS, 0.3),
    Vec3::new(0.0, CB_BALL_RADIUS, 0.4),
    Vec3::new(0.6, CB_BALL_RADIUS, 0.3),
];

/// The 2 m Cornell box of `demos` (same walls, albedos and camera) with a
/// square light of side `light_side` and the given radiance, the classic
/// tall block at the back, and the moving glass ball.
fn cornell_box(light_side: f32, radiance: f32) -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::new(0.725, 0.71, 0.68)));
    let red = b.material(Material::diffuse("red", Rgb::new(0.63, 0.065, 0.05)));
    let green = b.material(Material::diffuse("green", Rgb::new(0.14, 0.45, 0.091)));
    let light = b.material(Material::emitter("light", Rgb::splat(radiance)));
    let gl = glass(&mut b, "glass");
    let (x2, y2, z2) = (Vec3::X * 2.0, Vec3::Y * 2.0, Vec3::Z * 2.0);
    let c = Vec3::new(-1.0, 0.0, -1.0);
    let walls = [
        ("floor", c, z2, x2, white),
        ("ceiling", Vec3::new(-1.0, 2.0, -1.0), x2, z2, white),
        ("back", c, x2, y2, white),
        ("left", c, y2, z2, red),
        ("right", Vec3::new(1.0, 0.0, -1.0), z2, y2, green),
    ];
    for (name, corner, u, v, m) in walls {
        fixed(&mut b, shapes::quad(name, corner, u, v, m));
    }
    let h = light_side * 0.5;
    fixed(&mut b, shapes::quad("light", Vec3::new(-h, 1.98, -h), Vec3::X * light_side, Vec3::Z * light_side, light));
    // The classic tall block (330 of 555 units, turned +17°), back left.
    let s = 2.0 / 555.0;
    let side = 165.0 * s;
    let half = Vec3::new(0.5 * side, side, 0.5 * side);
    let block = b.mesh(shapes::cuboid("tall block", -half, half, white));
    let center = Vec3::new((278.0 - 368.5) * s, side, (279.6 - 351.25) * s);
    b.instance("tall block", block, AnimatedTransform::new(vec![trs(center, Quat::from_rotation_y(17f32.to_radians()), Vec3::ONE)]));
    let ball = b.mesh(shapes::uv_sphere("glass ball", Vec3::ZERO, CB_BALL_RADIUS, 48, 24, gl));
    b.instance("glass ball", ball, AnimatedTransform::new(vec![translate_keys(&CB_BALL_TIMES, &CB_BALL_PATH, Interpolation::Linear)]));
    b.camera_look_at(Vec3::new(0.0, 1.0, 3.88), Vec3::new(0.0, 1.0, 0.0), Vec3::Y, 39.3f32.to_radians());
    b.hints(hints());
    b.build()
}

/// Emitted power of both Cornell lights (radiance × area), so CB1 and CB2
/// are equally bright overall and differ only in the light's size.
pub const CB_LIGHT_POWER: f32 = 5.0;
/// Side of CB1's light (small: a sharp, hard-to-sample caustic).
pub const CB1_LIGHT_SIDE: f32 = 0.2;
/// Side of CB2's light (large: a smooth caustic, soft shadows).
pub const CB2_LIGHT_SIDE: f32 = 0.9;

/// CB1: a 0.2 m light of radiance 125: a sharp caustic under the moving ball.
pub fn cb1() -> Scene {
    cornell_box(CB1_LIGHT_SIDE, CB_LIGHT_POWER / (CB1_LIGHT_SIDE * CB1_LIGHT_SIDE))
}

/// CB2: a 0.9 m light of the same power: a smooth, spread caustic.
pub fn cb2() -> Scene {
    cornell_box(CB2_LIGHT_SIDE, CB_LIGHT_POWER / (CB2_LIGHT_SIDE * CB2_LIGHT_SIDE))
}

// ---------------------------------------------------------------------------
// Room

/// Room interior: x ∈ [−2, 2], y ∈ [0, 2.6], z ∈ [−2, 2]; the window is on
/// the left wall.
pub const ROOM_LO: Vec3 = Vec3::new(-2.0, 0.0, -2.0);
pub const ROOM_HI: Vec3 = Vec3::new(2.0, 2.6, 2.0);
/// Table top height and the glass ball rolling on it.
pub const TABLE_TOP: f32 = 0.75;
pub const ROOM_BALL_RADIUS: f32 = 0.15;
pub const ROOM_BALL_TIMES: [f32; 2] = [0.0, 1.5];
pub const ROOM_BALL_PATH: [Vec3; 2] =
    [Vec3::new(-0.85, TABLE_TOP + ROOM_BALL_RADIUS, -0.5), Vec3::new(0.35, TABLE_TOP + ROOM_BALL_RADIUS, -0.3)];

/// A room lit by a window-like area light in its left wall: a table with a
/// glass ball rolling across it, a cabinet and a sofa block, and a tall
/// mirror panel on the right that turns by 40° over the animation.
pub fn room() -> Scene {
    let mut b = SceneBuilder::new();
    let wall = b.material(Material::diffuse("plaster", Rgb::new(0.75, 0.73, 0.7)));
    let floor = b.material(Material::diffuse("wood floor", Rgb::new(0.45, 0.3, 0.18)));
    let ceiling = b.material(Material::diffuse("ceiling", Rgb::splat(0.8)));
    let wood = b.material(Material::diffuse("table wood", Rgb::new(0.55, 0.38, 0.22)));
    let fabric = b.material(Material::diffuse("sofa fabric", Rgb::new(0.2, 0.3, 0.55)));
    let cabinet = b.material(Material::diffuse("cabinet", Rgb::new(0.6, 0.6, 0.55)));
    let window = b.material(Material::emitter("window", Rgb::new(10.0, 10.0, 11.0)));
    let gl = glass(&mut b, "glass");
    let mi = mirror(&mut b, "mirror", 0.92);
    room_shell(&mut b, ROOM_LO, ROOM_HI, floor, wall, ceiling);
    // The window: 1.4 m wide, 1.1 m tall, 1 cm in front of the left wall, facing +X.
    fixed(&mut b, shapes::quad("window", Vec3::new(-1.99, 0.9, -1.2), Vec3::Y * 1.1, Vec3::Z * 1.4, window));
    // Table: top and four legs.
    let (tx0, tx1, tz0, tz1) = (-1.1, 0.6, -0.9, 0.1);
    let mut parts = vec![shapes::cuboid("table", Vec3::new(tx0, TABLE_TOP - 0.05, tz0), Vec3::new(tx1, TABLE_TOP, tz1), wood)];
    for (x, z) in [(tx0 + 0.05, tz0 + 0.05), (tx1 - 0.1, tz0 + 0.05), (tx0 + 0.05, tz1 - 0.1), (tx1 - 0.1, tz1 - 0.1)] {
        parts.push(shapes::cuboid("leg", Vec3::new(x, 0.0, z), Vec3::new(x + 0.05, TABLE_TOP - 0.05, z + 0.05), wood));
    }
    fixed(&mut b, merge("table", &parts, wood));
    fixed(&mut b, shapes::cuboid("cabinet", Vec3::new(-0.4, 0.0, -2.0), Vec3::new(0.8, 1.1, -1.55), cabinet));
    let sofa = merge(
        "sofa",
        &[
            shapes::cuboid("seat", Vec3::new(-1.6, 0.0, 0.9), Vec3::new(0.2, 0.45, 1.6), fabric),
            shapes::cuboid("back", Vec3::new(-1.6, 0.45, 1.4), Vec3::new(0.2, 0.9, 1.6), fabric),
        ],
        fabric,
    );
    fixed(&mut b, sofa);
    let ball = b.mesh(shapes::uv_sphere("glass ball", Vec3::ZERO, ROOM_BALL_RADIUS, 32, 16, gl));
    b.instance("glass ball", ball, AnimatedTransform::new(vec![translate_keys(&ROOM_BALL_TIMES, &ROOM_BALL_PATH, Interpolation::Linear)]));
    // Mirror panel 1.0 × 1.6 m, 2 cm thick, standing at the right, turning about +Y.
    let panel = b.mesh(shapes::cuboid("mirror panel", Vec3::new(-0.5, 0.0, -0.01), Vec3::new(0.5, 1.6, 0.01), mi));
    let turn = [Quat::from_rotation_y(-1.2), Quat::from_rotation_y(-1.2 + 40f32.to_radians())];
    let motion = NodeMotion {
        rotation: Some(track(&[0.0, DURATION], &turn, Interpolation::Linear)),
        ..NodeMotion::from_trs(sweep_math::Trs { translation: Vec3::new(1.35, 0.1, -0.6), rotation: turn[0], scale: Vec3::ONE })
    };
    b.instance("mirror panel", panel, AnimatedTransform::new(vec![motion]));
    b.camera_look_at(Vec3::new(0.3, 1.5, 1.85), Vec3::new(-0.2, 0.75, -0.7), Vec3::Y, 60f32.to_radians());
    b.hints(hints());
    b.build()
}

// ---------------------------------------------------------------------------
// Chess

/// Side of one board square, metres (the board is 8 squares wide, centred at the origin).
pub const SQUARE: f32 = 0.1;
/// Height of the board's playing surface.
pub const BOARD_TOP: f32 = 0.03;

/// Centre of square (file 0..8, rank 0..8) on the board surface.
pub fn square_center(file: u32, rank: u32) -> Vec3 {
    Vec3::new((file as f32 - 3.5) * SQUARE, BOARD_TOP, (3.5 - rank as f32) * SQUARE)
}

fn pawn(name: &str, m: u32) -> Mesh {
    merge(
        name,
        &[
            cylinder(name, Vec3::ZERO, 0.03, 0.02, 24, m),
            cylinder(name, Vec3::new(0.0, 0.02, 0.0), 0.015, 0.04, 16, m),
            shapes::uv_sphere(name, Vec3::new(0.0, 0.07, 0.0), 0.02, 16, 8, m),
        ],
        m,
    )
}

fn rook(name: &str, m: u32) -> Mesh {
    merge(
        name,
        &[
            cylinder(name, Vec3::ZERO, 0.034, 0.02, 24, m),
            cylinder(name, Vec3::new(0.0, 0.02, 0.0), 0.024, 0.06, 24, m),
            shapes::cuboid(name, Vec3::new(-0.03, 0.08, -0.03), Vec3::new(0.03, 0.1, 0.03), m),
        ],
        m,
    )
}

fn king(name: &str, m: u32) -> Mesh {
    merge(
        name,
        &[
            cylinder(name, Vec3::ZERO, 0.036, 0.02, 24, m),
            cylinder(name, Vec3::new(0.0, 0.02, 0.0), 0.022, 0.1, 24, m),
            shapes::uv_sphere(name, Vec3::new(0.0, 0.13, 0.0), 0.026, 20, 10, m),
            shapes::cuboid(name, Vec3::new(-0.006, 0.15, -0.006), Vec3::new(0.006, 0.19, 0.006), m),
            shapes::cuboid(name, Vec3::new(-0.018, 0.165, -0.006), Vec3::new(0.018, 0.177, 0.006), m),
        ],
        m,
    )
}

/// A chess board on a table in front of a wall, one overhead area light:
/// ivory and ebony pawns, a glass king and a glass rook, a mirror king and
/// a mirror rook. The white pawn on e2 advances to e4 and the mirror rook
/// slides from h8 to f8.
pub fn chess() -> Scene {
    let mut b = SceneBuilder::new();
    let table = b.material(Material::diffuse("table", Rgb::new(0.35, 0.22, 0.12)));
    let wall = b.material(Material::diffuse("wall", Rgb::splat(0.65)));
    let light_sq = b.material(Material::diffuse("light square", Rgb::new(0.85, 0.82, 0.72)));
    let dark_sq = b.material(Material::diffuse("dark square", Rgb::new(0.12, 0.08, 0.06)));
    let frame = b.material(Material::diffuse("board frame", Rgb::new(0.3, 0.18, 0.08)));
    let ivory = b.material(Material::diffuse("ivory", Rgb::new(0.9, 0.86, 0.75)));
    let ebony = b.material(Material::diffuse("ebony", Rgb::new(0.06, 0.05, 0.05)));
    let gl = glass(&mut b, "glass");
    let mi = mirror(&mut b, "chrome", 0.9);
    let lamp = b.material(Material::emitter("lamp", Rgb::splat(14.0)));
    // Table top and a back wall.
    fixed(&mut b, shapes::quad("table", Vec3::new(-1.5, 0.0, -1.0), Vec3::Z * 2.5, Vec3::X * 3.0, table));
    fixed(&mut b, shapes::quad("wall", Vec3::new(-1.5, 0.0, -1.0), Vec3::X * 3.0, Vec3::Y * 2.0, wall));
    // Board: a frame block, then the 64 squares 0.1 mm above its top face.
    let half = 4.0 * SQUARE;
    fixed(&mut b, shapes::cuboid("board frame", Vec3::new(-half - 0.03, 0.0, -half - 0.03), Vec3::new(half + 0.03, BOARD_TOP - 1e-4, half + 0.03), frame));
    let (mut light_parts, mut dark_parts) = (Vec::new(), Vec::new());
    for file in 0..8 {
        for rank in 0..8 {
            let c = square_center(file, rank) - Vec3::new(0.5 * SQUARE, 0.0, 0.5 * SQUARE);
            let dark = (file + rank) % 2 == 0; // a1 is dark
            let q = shapes::quad("square", c, Vec3::Z * SQUARE, Vec3::X * SQUARE, if dark { dark_sq } else { light_sq });
            if dark { dark_parts.push(q) } else { light_parts.push(q) }
        }
    }
    fixed(&mut b, merge("light squares", &light_parts, light_sq));
    fixed(&mut b, merge("dark squares", &dark_parts, dark_sq));
    // Pieces: (name, mesh, square).
    let white_pawn = b.mesh(pawn("ivory pawn", ivory));
    let black_pawn = b.mesh(pawn("ebony pawn", ebony));
    for (i, file) in [2u32, 3, 5].into_iter().enumerate() {
        b.instance(&format!("ivory pawn {i}"), white_pawn, AnimatedTransform::new(vec![trs(square_center(file, 1), Quat::IDENTITY, Vec3::ONE)]));
    }
    for (i, (file, rank)) in [(3u32, 6u32), (4, 4), (6, 6)].into_iter().enumerate() {
        b.instance(&format!("ebony pawn {i}"), black_pawn, AnimatedTransform::new(vec![trs(square_center(file, rank), Quat::IDENTITY, Vec3::ONE)]));
    }
    let glass_king = b.mesh(king("glass king", gl));
    b.instance("glass king", glass_king, AnimatedTransform::new(vec![trs(square_center(4, 0), Quat::IDENTITY, Vec3::ONE)]));
    let glass_rook = b.mesh(rook("glass rook", gl));
    b.instance("glass rook", glass_rook, AnimatedTransform::new(vec![trs(square_center(0, 0), Quat::IDENTITY, Vec3::ONE)]));
    let chrome_king = b.mesh(king("chrome king", mi));
    b.instance("chrome king", chrome_king, AnimatedTransform::new(vec![trs(square_center(4, 7), Quat::IDENTITY, Vec3::ONE)]));
    // Moving: the e-pawn e2 → e4, the chrome rook h8 → f8.
    let moving_pawn = b.mesh(pawn("moving ivory pawn", ivory));
    let pawn_path = [square_center(4, 1), square_center(4, 3)];
    b.instance("moving ivory pawn", moving_pawn, AnimatedTransform::new(vec![translate_keys(&[0.0, DURATION], &pawn_path, Interpolation::Linear)]));
    let chrome_rook = b.mesh(rook("chrome rook", mi));
    let rook_path = [square_center(7, 7), square_center(5, 7)];
    b.instance("chrome rook", chrome_rook, AnimatedTransform::new(vec![translate_keys(&[0.0, DURATION], &rook_path, Interpolation::Linear)]));
    // A 0.5 m lamp 1.6 m above the board, a little to the left and front.
    fixed(&mut b, shapes::quad("lamp", Vec3::new(-0.6, 1.6, -0.1), Vec3::X * 0.5, Vec3::Z * 0.5, lamp));
    b.camera_look_at(Vec3::new(0.15, 0.75, 1.05), Vec3::new(0.0, 0.02, -0.02), Vec3::Y, 45f32.to_radians());
    b.hints(hints());
    b.build()
}

// ---------------------------------------------------------------------------
// Basement

/// Main room: x ∈ [−2.5, 2.5], y ∈ [0, 2.4], z ∈ [−2, 2]. The alcove opens
/// in the right wall (x = 2.5) over z ∈ [−1.6, −0.4] below a lintel at
/// 2.0 m and runs 1 m deep; its light hangs from its ceiling, hidden from
/// the camera by the lintel.
pub const BASEMENT_LO: Vec3 = Vec3::new(-2.5, 0.0, -2.0);
pub const BASEMENT_HI: Vec3 = Vec3::new(2.5, 2.4, 2.0);
pub const ALCOVE_Z: (f32, f32) = (-1.6, -0.4);
pub const ALCOVE_DEPTH: f32 = 1.0;
pub const LINTEL: f32 = 2.0;
/// The crate sliding across the floor (its footprint centre).
pub const CRATE_PATH: [Vec3; 2] = [Vec3::new(1.2, 0.0, 0.9), Vec3::new(-0.4, 0.0, 0.5)];
/// The mirror ball rolling towards the alcove.
pub const BASEMENT_BALL_RADIUS: f32 = 0.2;
pub const BASEMENT_BALL_PATH: [Vec3; 2] =
    [Vec3::new(-0.5, BASEMENT_BALL_RADIUS, -1.2), Vec3::new(1.1, BASEMENT_BALL_RADIUS, -1.0)];

pub fn basement() -> Scene {
    let mut b = SceneBuilder::new();
    let concrete = b.material(Material::diffuse("concrete", Rgb::new(0.4, 0.39, 0.37)));
    let floor = b.material(Material::diffuse("floor", Rgb::new(0.3, 0.29, 0.27)));
    let alcove_paint = b.material(Material::diffuse("alcove paint", Rgb::new(0.8, 0.78, 0.7)));
    let wood = b.material(Material::diffuse("crate wood", Rgb::new(0.5, 0.36, 0.2)));
    let shelf = b.material(Material::diffuse("shelf", Rgb::new(0.35, 0.3, 0.25)));
    let mi = mirror(&mut b, "steel", 0.85);
    let bulb = b.material(Material::emitter("alcove light", Rgb::new(40.0, 36.0, 30.0)));
    let (lo, hi) = (BASEMENT_LO, BASEMENT_HI);
    let d = hi - lo;
    let quads = [
        ("floor", lo, Vec3::Z * d.z, Vec3::X * d.x, floor),
        ("ceiling", Vec3::new(lo.x, hi.y, lo.z), Vec3::X * d.x, Vec3::Z * d.z, concrete),
        ("back wall", lo, Vec3::X * d.x, Vec3::Y * d.y, concrete),
        ("front wall", Vec3::new(lo.x, lo.y, hi.z), Vec3::Y * d.y, Vec3::X * d.x, concrete),
        ("left wall", lo, Vec3::Y * d.y, Vec3::Z * d.z, concrete),
    ];
    for (name, c, u, v, m) in quads {
        fixed(&mut b, shapes::quad(name, c, u, v, m));
    }
    // The right wall around the opening (facing −X: Z×Y).
    let (za, zb) = ALCOVE_Z;
    let x = hi.x;
    fixed(&mut b, shapes::quad("right wall back", Vec3::new(x, 0.0, lo.z), Vec3::Z * (za - lo.z), Vec3::Y * d.y, concrete));
    fixed(&mut b, shapes::quad("right wall front", Vec3::new(x, 0.0, zb), Vec3::Z * (hi.z - zb), Vec3::Y * d.y, concrete));
    fixed(&mut b, shapes::quad("lintel", Vec3::new(x, LINTEL, za), Vec3::Z * (zb - za), Vec3::Y * (hi.y - LINTEL), concrete));
    // The alcove, painted light so it throws its light into the room.
    let (w, dz) = (ALCOVE_DEPTH, zb - za);
    let alcove = [
        ("alcove floor", Vec3::new(x, 0.0, za), Vec3::Z * dz, Vec3::X * w),
        ("alcove ceiling", Vec3::new(x, hi.y, za), Vec3::X * w, Vec3::Z * dz),
        ("alcove back", Vec3::new(x + w, 0.0, za), Vec3::Z * dz, Vec3::Y * d.y),
        ("alcove side back", Vec3::new(x, 0.0, za), Vec3::X * w, Vec3::Y * d.y),
        ("alcove side front", Vec3::new(x, 0.0, zb), Vec3::Y * d.y, Vec3::X * w),
        ("lintel inside", Vec3::new(x - 1e-3, LINTEL, za), Vec3::Y * (hi.y - LINTEL), Vec3::Z * dz),
    ];
    for (name, c, u, v) in alcove {
        fixed(&mut b, shapes::quad(name, c, u, v, alcove_paint));
    }
    fixed(&mut b, shapes::quad("alcove light", Vec3::new(x + 0.25, hi.y - 0.02, za + 0.35), Vec3::X * 0.5, Vec3::Z * 0.5, bulb));
    // Shelves against the back wall and a column of boxes at the left.
    let shelves = merge(
        "shelves",
        &[
            shapes::cuboid("post", Vec3::new(-2.0, 0.0, -2.0), Vec3::new(-1.95, 1.8, -1.6), shelf),
            shapes::cuboid("post", Vec3::new(-0.55, 0.0, -2.0), Vec3::new(-0.5, 1.8, -1.6), shelf),
            shapes::cuboid("board", Vec3::new(-2.0, 0.4, -2.0), Vec3::new(-0.5, 0.44, -1.6), shelf),
            shapes::cuboid("board", Vec3::new(-2.0, 1.0, -2.0), Vec3::new(-0.5, 1.04, -1.6), shelf),
            shapes::cuboid("board", Vec3::new(-2.0, 1.6, -2.0), Vec3::new(-0.5, 1.64, -1.6), shelf),
            shapes::cuboid("box", Vec3::new(-1.8, 0.44, -1.95), Vec3::new(-1.4, 0.74, -1.65), wood),
            shapes::cuboid("box", Vec3::new(-1.1, 1.04, -1.95), Vec3::new(-0.7, 1.3, -1.7), wood),
        ],
        shelf,
    );
    fixed(&mut b, shelves);
    fixed(&mut b, shapes::cuboid("boxes", Vec3::new(-2.5, 0.0, 0.2), Vec3::new(-1.9, 0.9, 1.0), wood));
    let crate_mesh = b.mesh(shapes::cuboid("crate", Vec3::new(-0.25, 0.0, -0.25), Vec3::new(0.25, 0.5, 0.25), wood));
    b.instance("crate", crate_mesh, AnimatedTransform::new(vec![translate_keys(&[0.0, DURATION], &CRATE_PATH, Interpolation::Linear)]));
    let ball = b.mesh(shapes::uv_sphere("steel ball", Vec3::ZERO, BASEMENT_BALL_RADIUS, 32, 16, mi));
    b.instance("steel ball", ball, AnimatedTransform::new(vec![translate_keys(&[0.0, DURATION], &BASEMENT_BALL_PATH, Interpolation::Linear)]));
    b.camera_look_at(Vec3::new(-2.1, 1.5, 1.75), Vec3::new(1.0, 0.7, -0.9), Vec3::Y, 62f32.to_radians());
    b.hints(hints());
    b.build()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_scenes_are_sane() {
        for (name, s) in all() {
            assert!(s.triangle_count() < 20_000, "{name}: {} triangles", s.triangle_count());
            assert!(s.materials.iter().any(|m| m.is_emissive()), "{name} has no light");
            assert_eq!(s.animation_end, DURATION, "{name}");
            assert_eq!(s.hints.frames, Some(FRAMES));
            assert!(s.instances.iter().any(|i| i.transform.varies_in(0.0, DURATION)), "{name}: nothing moves");
            assert!(s.materials.iter().any(|m| m.kind.is_specular()), "{name}: no specular surface");
        }
        // CB1 and CB2 differ only by the light: same power, CB1's smaller.
        let light_area = |s: &Scene| {
            let m = s.meshes.iter().find(|m| m.name == "light").unwrap();
            let p = &m.positions;
            (p[1] - p[0]).cross(p[3] - p[0]).length()
        };
        let (c1, c2) = (cb1(), cb2());
        assert!(light_area(&c1) < 0.1 * light_area(&c2));
        let rad = |s: &Scene| s.materials.iter().find(|m| m.is_emissive()).unwrap().emission.r;
        assert!((rad(&c1) * light_area(&c1) - rad(&c2) * light_area(&c2)).abs() < 1e-3);
        // The Cornell ball stays inside the box and clear of the tall block's footprint.
        for k in 0..=30 {
            let t = DURATION * k as f32 / 30.0;
            let p = Vec3::from(c1.instances.iter().find(|i| i.name == "glass ball").unwrap().transform.eval(t).translation);
            assert!(p.x.abs() + CB_BALL_RADIUS < 1.0 && p.z.abs() + CB_BALL_RADIUS < 1.0, "{p}");
            assert!(p.z - CB_BALL_RADIUS > -0.1, "ball must pass in front of the block: {p}");
        }
    }

    #[test]
    fn paper_scenes_round_trip_through_the_loader() {
        let dir = tempfile::tempdir().unwrap();
        for (name, s) in all() {
            let p = dir.path().join(format!("{name}.gltf"));
            crate::write_gltf(&s, &p).unwrap();
            let back = sweep_scene::load(&p).unwrap();
            assert_eq!(back.triangle_count(), s.triangle_count(), "{name}");
            assert_eq!(back.instances.len(), s.instances.len(), "{name}");
            assert_eq!(back.animation_end, DURATION, "{name}");
            assert_eq!(back.hints, s.hints, "{name}");
            assert!(back.warnings.is_empty(), "{name}: {:?}", back.warnings);
        }
    }

    #[test]
    fn cylinder_is_outward() {
        let c = cylinder("c", Vec3::new(0.1, 0.2, 0.3), 0.5, 1.0, 12, 0);
        assert_eq!(c.triangles.len(), 48);
        let axis_mid = Vec3::new(0.1, 0.7, 0.3);
        for t in &c.triangles {
            let [a, b, d] = t.map(|i| c.positions[i as usize]);
            let n = (b - a).cross(d - a);
            assert!(n.length() > 1e-9);
            assert!(n.dot((a + b + d) / 3.0 - axis_mid) > 0.0, "inward triangle {t:?}");
            for i in t {
                assert!(n.dot(c.normals.as_ref().unwrap()[*i as usize]) > 0.0);
            }
        }
    }
}
