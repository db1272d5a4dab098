//! Hard cases for the path tracer. Every test checks that no pixel is NaN,
//! infinite or negative and that no sample was dropped as non-finite
//! (`stats.non_finite == 0`), and compares the estimate with a reference —
//! a closed form, the same scene in another form, or an exact invariant —
//! within a tolerance derived from the measured variance (`z_crit`).

use sweep_math::{AnimatedTransform, Interpolation, Quat, Rgb, Vec3};
use sweep_core::RenderSettings;
use sweep_scene::{Material, Mesh, Scene, SceneBuilder, builder, shapes};
use sweep_tests::{
    Runs, Stats, add, analytic, ceiling_light, compare_blocks, emissive_diffuse, floor, floor_pixel_expectation, glass, grazing_plane,
    light_over_floor, render_runs, residual_z, settings, world, z_crit,
};

/// Pixels are independent estimates of one value `expected`: z-test their mean
/// (SE from the spread between pixels) for every channel.
#[track_caller]
fn assert_uniform(what: &str, runs: &Runs, expected: f64) {
    let img = runs.mean();
    let crit = z_crit(3);
    for c in 0..3 {
        let st = Stats::of(img.px.iter().map(|p| p[c]));
        let z = (st.mean - expected).abs() / st.se();
        eprintln!("{what}, channel {c}: mean {} vs {expected}: {z:.2} SE (SE {:e})", st.mean, st.se());
        assert!(z < crit, "{what}, channel {c}: mean {} vs {expected}: {z:.2} SE (SE {}, limit {crit:.2})", st.mean, st.se());
    }
}

#[track_caller]
fn assert_same_image(what: &str, a: &Runs, b: &Runs, block: u32) {
    let r = compare_blocks(a, b, block);
    eprintln!("{what}: worst block {:.2} SE of {} (limit {:.2}): {}; whole image {:.2} SE", r.worst, r.m, r.crit, r.worst_at, r.global);
    assert!(
        r.ok(),
        "{what}: worst block differs by {:.2} SE (limit {:.2} for {} blocks): {}; whole image by {:.2} SE (limit {:.2})",
        r.worst,
        r.crit,
        r.m,
        r.worst_at,
        r.global,
        z_crit(1)
    );
}

/// Fresnel reflectance of an unpolarised ray inside glass of index n
/// hitting the surface at cos θ (independent of the renderer's own).
fn fresnel_from_inside(cos_i: f64, n: f64) -> f64 {
    let sin_t = n * (1.0 - cos_i * cos_i).sqrt();
    if sin_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin_t * sin_t).sqrt();
    // From the dense side: n1 = n, n2 = 1.
    let rs = (n * cos_i - cos_t) / (n * cos_i + cos_t);
    let rp = (cos_i - n * cos_t) / (cos_i + n * cos_t);
    0.5 * (rs * rs + rp * rp)
}

/// A closed box around everything whose walls emit `e` on both sides and
/// reflect nothing: a uniform radiance field L = e.
fn uniform_field(b: &mut SceneBuilder, half: f32, e: f32) {
    let m = b.material(emissive_diffuse("field", 0.0, e, true));
    add(b, shapes::cuboid("field", Vec3::splat(-half), Vec3::splat(half), m));
}

// ---------------------------------------------------------- grazing rays

#[test]
fn grazing_camera_rays_over_a_huge_plane() {
    // A 20 km floor, the camera 5 cm above it looking at the horizon: the
    // lower half of the image sees the floor at 0.5° to 0.001° of grazing
    // incidence, out to the plane's edge 10 km away; the upper half sees sky.
    let (rho, le, h) = (0.8f32, 10.0f32, 1.0f32);
    let rect = [-1.0f32, 1.0, -6.0, -4.0];
    let w = world(grazing_plane(rho, le, h, rect), settings(32, 32, 16, 11));
    let runs = render_runs(&w, 0, 4);
    runs.assert_clean("grazing");
    let expected = floor_pixel_expectation(&w, 16, 0.0, |x, z| {
        if x.abs() > 1e4 || z.abs() > 1e4 {
            return 0.0;
        }
        let [x0, x1, z0, z1] = rect.map(|v| v as f64);
        rho as f64 * le as f64 * analytic::rect_form_factor(x, z, x0, x1, z0, z1, h as f64)
    });
    // The upper half is sky: exactly black.
    let img = runs.mean();
    for y in 0..15 {
        for x in 0..32 {
            assert_eq!(img.px[(y * 32 + x) as usize], [0.0; 3], "sky pixel ({x}, {y})");
        }
    }
    let lit = expected.iter().filter(|&&e| e > 0.0).count();
    assert!(lit > 400, "the view should be half floor: {lit} lit pixels");
    let crit = z_crit(3);
    for c in 0..3 {
        let (mean, se, z) = residual_z(&runs, &expected, |p| p[c], |i| expected[i] > 0.0);
        eprintln!("grazing, channel {c}: mean residual {mean:e}, SE {se:e}, z {z:.2}");
        assert!(z < crit, "grazing, channel {c}: mean residual {mean:e} is {z:.2} SE (SE {se:e}, limit {crit:.2})");
    }
}

// ------------------------------------------------------------ tiny light

#[test]
fn tiny_bright_light_gives_the_irradiance_of_a_normal_one() {
    // A 1 mm square light (area 1e-6 m²) of radiance 1e6 and a 10 cm square
    // one (1e-2 m²) of radiance 100 have the same power; 1 m above a floor
    // both give nearly the same irradiance (their closed forms differ by the
    // finite size, ~0.5%, which the comparison accounts for).
    let (rho, h) = (0.8f32, 1.0f32);
    let lights = [(5e-4f32, 1e6f32, 21u64), (5e-2, 100.0, 22)];
    let mut runs = Vec::new();
    let mut expect = Vec::new();
    for (half, le, seed) in lights {
        let w = world(light_over_floor(rho, le, half, h), settings(32, 32, 16, seed));
        let r = render_runs(&w, 0, 4);
        r.assert_clean(&format!("light of half-size {half}"));
        let e = floor_pixel_expectation(&w, 8, 0.0, |x, z| {
            let hf = half as f64;
            rho as f64 * le as f64 * analytic::rect_form_factor(x, z, -hf, hf, -hf, hf, h as f64)
        });
        let crit = z_crit(2);
        let (mean, se, z) = residual_z(&r, &e, |p| p[0], |_| true);
        eprintln!(
            "light of half-size {half}: mean residual {mean:e}, SE {se:e}, z {z:.2}, level {:e}",
            e.iter().sum::<f64>() / e.len() as f64
        );
        assert!(z < crit, "light of half-size {half}: mean residual {mean:e} is {z:.2} SE (SE {se:e}, limit {crit:.2})");
        runs.push(r);
        expect.push(e);
    }
    // Same irradiance: the two images agree pixel for pixel up to the
    // closed forms' difference.
    let (a, b) = (runs[0].pixel_mean_var(|p| p[0]), runs[1].pixel_mean_var(|p| p[0]));
    let n = a.len() as f64;
    let diff: f64 = (0..a.len()).map(|i| (a[i].0 - b[i].0) - (expect[0][i] - expect[1][i])).sum::<f64>() / n;
    let se = ((0..a.len()).map(|i| a[i].1 + b[i].1).sum::<f64>()).sqrt() / n;
    let level: f64 = expect[1].iter().sum::<f64>() / n;
    assert!(diff.abs() / se < z_crit(1), "tiny vs normal light: mean difference {diff:e} (level {level:e}) is {:.2} SE", diff.abs() / se);
    let rel_gap: f64 = (0..a.len()).map(|i| (expect[0][i] - expect[1][i]) / expect[1][i]).sum::<f64>() / n;
    assert!(rel_gap.abs() < 0.01, "the two closed forms should be within 1%: {rel_gap}");
}

// ----------------------------------------------------------- deep glass

#[test]
fn camera_inside_a_glass_light_guide_sees_n_squared_times_the_field() {
    // A 6.5 m glass bar (ior 1.5) of 20 cm square section in a uniform field
    // of radiance E, the camera inside it looking down its length: every ray
    // is totally internally reflected by the sides (up to ~14 times per pass),
    // partly reflected at the ends, and leaves through an end. Radiance in a
    // medium of index n in equilibrium with a field E is n²·E (the basic
    // radiance L/n² is invariant), so every pixel is n²·E exactly.
    let (n, e) = (1.5f32, 1.0f32);
    let (half_w, z_far, z_near) = (0.1f32, -6.0f32, 0.5f32);
    let yfov = 0.4f32;
    let mut b = SceneBuilder::new();
    uniform_field(&mut b, 20.0, e);
    let g = b.material(glass("glass", n));
    add(&mut b, shapes::cuboid("bar", Vec3::new(-half_w, -half_w, z_far), Vec3::new(half_w, half_w, z_near), g));
    b.camera_look_at(Vec3::ZERO, -Vec3::Z, Vec3::Y, yfov);
    let s = settings(32, 32, 16, 31);
    let max_depth = s.max_depth;
    let w = world(b.build(), s);
    let runs = render_runs(&w, 0, 1);
    runs.assert_clean("light guide");

    // Bound the bias of truncating at max depth: the steepest ray (image
    // corner) makes at most `per_pass` bounces per pass along the bar, so a
    // path still inside after max depth has been reflected at an end at
    // least k = ⌊max_depth / per_pass⌋ times in a row, probability ≤ F^k.
    let t = (0.5 * yfov as f64).tan();
    let dir = glam::DVec3::new(t, t, 1.0).normalize();
    assert!(dir.x < (1.0 - 1.0 / (n as f64 * n as f64)).sqrt(), "the sides must totally reflect");
    let len = (z_near - z_far) as f64;
    let per_axis = (len * dir.x / dir.z / (2.0 * half_w as f64)).ceil();
    let per_pass = 2.0 * per_axis + 1.0;
    let k = (max_depth as f64 / per_pass).floor() as i32;
    let f_end = fresnel_from_inside(dir.z, n as f64);
    let truncation = (n * n * e) as f64 * f_end.powi(k);
    assert!(per_axis >= 5.0, "the paths should be deep: {per_axis} reflections per side per pass");
    // Every path carries exactly n²·E here, so the estimate is nearly
    // noiseless (roulette never rolls on lossless glass): the truncation
    // bias, one-sided and at most `truncation`, is not negligible against
    // the SE and goes into the tolerance instead.
    let expected = (n * n * e) as f64;
    let img = runs.mean();
    let crit = z_crit(3);
    for c in 0..3 {
        let st = Stats::of(img.px.iter().map(|p| p[c]));
        let (lo, hi) = (expected - truncation - crit * st.se(), expected + crit * st.se());
        eprintln!("light guide, channel {c}: mean {} vs {expected} (SE {:e}, truncation ≤ {truncation:e})", st.mean, st.se());
        assert!(
            st.mean >= lo && st.mean <= hi,
            "inside a glass light guide, channel {c}: mean {} outside [{lo}, {hi}] ({crit:.2} SE {:e} and truncation {truncation:e})",
            st.mean,
            st.se()
        );
    }
}

#[test]
fn stack_of_tilted_glass_slabs_in_a_uniform_field_is_invisible() {
    // Lossless glass in a uniform field E (albedo-0 emitting walls) leaves
    // every ray's radiance at E: refraction, Fresnel reflection between the
    // slabs and total internal reflection at their edges all cancel out.
    let e = 1.0f32;
    let mut b = SceneBuilder::new();
    uniform_field(&mut b, 10.0, e);
    let g = b.material(glass("glass", 1.5));
    let slab = b.mesh(shapes::cuboid("slab", Vec3::new(-0.5, -0.5, -0.05), Vec3::new(0.5, 0.5, 0.05), g));
    for k in 0..3 {
        let r = Quat::from_rotation_x((20.0 * k as f32).to_radians()) * Quat::from_rotation_y((15.0 * k as f32 + 5.0).to_radians());
        let node = builder::trs(Vec3::new(0.05 * k as f32, 0.0, -0.35 * k as f32), r, Vec3::ONE);
        b.instance(&format!("slab{k}"), slab, AnimatedTransform::new(vec![node]));
    }
    b.camera_look_at(Vec3::new(0.3, 0.4, 2.5), Vec3::new(0.0, 0.0, -0.35), Vec3::Y, 0.45);
    let w = world(b.build(), settings(32, 32, 16, 32));
    let runs = render_runs(&w, 0, 1);
    runs.assert_clean("glass slabs");
    // Most of the view is through glass (those pixels are noisy, the rest exact).
    let img = runs.mean();
    let noisy = img.px.iter().filter(|p| p[0] != e as f64).count();
    assert!(noisy > 500, "only {noisy} pixels look through glass");
    assert_uniform("glass slabs", &runs, e as f64);
}

// ------------------------------------------- degenerate / duplicate triangles

/// A small lit room: floor, back wall, a block, a ceiling light.
fn room(dirty: bool, duplicate_light: bool) -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.7)));
    let grey = b.material(Material::diffuse("grey", Rgb::new(0.3, 0.5, 0.4)));
    let li = b.material(Material::emitter("light", Rgb::splat(8.0)));
    let mut fl = floor("floor", 2.0, white);
    let mut back = shapes::quad("back", Vec3::new(-2.0, 0.0, -1.5), Vec3::X * 4.0, Vec3::Y * 3.0, white);
    let mut block = shapes::cuboid("block", Vec3::new(-0.4, 0.0, -0.6), Vec3::new(0.2, 0.7, -0.1), grey);
    let mut light = ceiling_light("light", -0.4, 0.4, -0.6, 0.2, 1.8, li);
    if dirty {
        for m in [&mut fl, &mut back, &mut block, &mut light] {
            add_degenerate(m);
        }
        for m in [&mut fl, &mut back, &mut block] {
            duplicate(m);
        }
    }
    if duplicate_light {
        duplicate(&mut light);
    }
    for m in [fl, back, block, light] {
        add(&mut b, m);
    }
    b.camera_look_at(Vec3::new(0.5, 1.2, 3.0), Vec3::new(0.0, 0.5, 0.0), Vec3::Y, 0.9);
    b.build()
}

/// Zero-area triangles: repeated indices, collinear vertices, three copies
/// of one point.
fn add_degenerate(m: &mut Mesh) {
    let (p0, p1) = (m.positions[0], m.positions[1]);
    let base = m.positions.len() as u32;
    m.positions.extend([0.5 * (p0 + p1), p0, p0, p0]);
    if let Some(n) = &mut m.normals {
        let n0 = n[0];
        n.extend([n0; 4]);
    }
    m.triangles.extend([[0, 0, 1], [0, 1, 1], [0, base, 1], [base + 1, base + 2, base + 3], [2, 2, 2]]);
}

/// Every triangle a second time (the copy rotated: same winding, other first vertex).
fn duplicate(m: &mut Mesh) {
    let copy: Vec<[u32; 3]> = m.triangles.iter().map(|t| [t[1], t[2], t[0]]).collect();
    m.triangles.extend(copy);
}

fn room_runs(scene: Scene, seed: u64) -> Runs {
    let w = world(scene, settings(32, 32, 16, seed));
    let r = render_runs(&w, 0, 4);
    r.assert_clean("room");
    r
}

#[test]
fn degenerate_and_duplicate_triangles_change_nothing() {
    let clean = room_runs(room(false, false), 41);
    let dirty = room_runs(room(true, false), 42);
    assert_same_image("zero-area and duplicated triangles", &clean, &dirty, 4);
}

#[test]
fn duplicated_emitter_triangles_do_not_add_light() {
    // The same light with every triangle listed twice: a ray sees the
    // surface once, so the image must not change.
    let clean = room_runs(room(false, false), 43);
    let dup = room_runs(room(false, true), 44);
    assert_same_image("duplicated light triangles", &clean, &dup, 4);
}

// ---------------------------------------------------------------- scale

/// The same scene with every length multiplied by k (mesh positions,
/// node translations, camera position); radiance is scale-free.
fn scaled(mut s: Scene, k: f32) -> Scene {
    fn chain(t: &AnimatedTransform, k: f32) -> AnimatedTransform {
        let c = t
            .chain
            .iter()
            .map(|n| {
                let mut n = n.clone();
                n.rest.translation *= k;
                n.rest_matrix.translation *= k;
                if let Some(tr) = &mut n.translation {
                    for v in &mut tr.values {
                        *v *= k;
                    }
                }
                n
            })
            .collect();
        AnimatedTransform::new(c)
    }
    for m in &mut s.meshes {
        for p in &mut m.positions {
            *p *= k;
        }
    }
    for i in &mut s.instances {
        i.transform = chain(&i.transform, k);
    }
    s.camera.transform = chain(&s.camera.transform, k);
    s
}

#[test]
fn same_image_at_scale_1e_minus_3_and_1e4() {
    let render = |k: f32, seed: u64| {
        let w = world(scaled(sweep_scenegen::demos::cornell(), k), settings(32, 32, 16, seed));
        let r = render_runs(&w, 0, 4);
        r.assert_clean(&format!("cornell at scale {k}"));
        r
    };
    let unit = render(1.0, 51);
    let small = render(1e-3, 52);
    let large = render(1e4, 53);
    assert_same_image("scale 1e-3 vs 1", &small, &unit, 4);
    assert_same_image("scale 1e4 vs 1", &large, &unit, 4);
}

// ------------------------------------------------------------ black scene

#[test]
fn a_scene_without_emission_is_exactly_black() {
    // The caustics demo (diffuse, mirror, moving glass) with its light
    // switched off, plus an emissive mesh of zero area in plain view:
    // nothing emits any power.
    let mut s = sweep_scenegen::demos::cornell_caustics();
    for m in &mut s.materials {
        m.emission = Rgb::BLACK;
    }
    let hot = s.materials.len() as u32;
    s.materials.push(emissive_diffuse("zero-area light", 0.5, 100.0, true));
    let c = Vec3::new(0.0, 1.0, 0.0);
    s.meshes.push(Mesh {
        name: "zero-area light".into(),
        positions: vec![c, c + Vec3::X * 0.3, c + Vec3::X * 0.6, c + Vec3::Y * 0.2],
        normals: None,
        triangles: vec![[0, 1, 2], [0, 0, 3], [3, 3, 3]],
        material: hot,
        ..Default::default()
    });
    s.instances.push(sweep_scene::Instance {
        name: "zero-area light".into(),
        mesh: s.meshes.len() as u32 - 1,
        transform: AnimatedTransform::identity(),
    });
    let mut st = settings(32, 32, 8, 61);
    st.first_frame = 30;
    st.end_frame = 31; // t = 1 s: the ball mid-way
    let w = world(s, st);
    assert!(w.lights.is_empty(), "a zero-area emitter has no power");
    let runs = render_runs(&w, 30, 1);
    runs.assert_clean("black scene");
    for (i, p) in runs.iters[0].px.iter().enumerate() {
        assert_eq!(*p, [0.0; 3], "pixel {i} is not exactly black");
    }
}

// ------------------------------------------------- near half-turn rotation

/// A bar sticking out of the rotation axis along +X, on a lit floor. With
/// `animated`, it turns about Y from 0 to 179.9° over the first second
/// (LINEAR); otherwise it is fixed at `fixed_deg`.
fn turning_bar(animated: bool, fixed_deg: f32) -> Scene {
    let mut b = SceneBuilder::new();
    let white = b.material(Material::diffuse("white", Rgb::splat(0.7)));
    let red = b.material(Material::diffuse("red", Rgb::new(0.7, 0.1, 0.1)));
    let li = b.material(Material::emitter("light", Rgb::splat(6.0)));
    add(&mut b, floor("floor", 3.0, white));
    add(&mut b, ceiling_light("light", -0.5, 0.5, -0.5, 0.5, 2.0, li));
    let bar = b.mesh(shapes::cuboid("bar", Vec3::new(0.1, 0.0, -0.12), Vec3::new(1.0, 0.3, 0.12), red));
    let node = if animated {
        builder::rotate_keys(&[0.0, 1.0], &[Quat::IDENTITY, Quat::from_rotation_y(179.9f32.to_radians())], Interpolation::Linear)
    } else {
        builder::trs(Vec3::ZERO, Quat::from_rotation_y(fixed_deg.to_radians()), Vec3::ONE)
    };
    b.instance("bar", bar, AnimatedTransform::new(vec![node]));
    b.camera_look_at(Vec3::new(1.2, 2.2, 2.6), Vec3::new(0.0, 0.2, 0.0), Vec3::Y, 0.9);
    b.build()
}

#[test]
fn near_half_turn_keyframes_render_the_short_way_at_mid_time() {
    // fps 2: frame 1 is t = 0.5 s, half-way between the keys: the bar must
    // be at 89.95° (the short arc), pointing to −Z, not at −90.05°.
    let at_mid = |scene: Scene, seed: u64| {
        let s = RenderSettings { fps: 2.0, first_frame: 1, end_frame: 2, ..settings(32, 32, 16, seed) };
        let w = world(scene, s);
        let r = render_runs(&w, 1, 4);
        r.assert_clean("turning bar");
        r
    };
    let moving = at_mid(turning_bar(true, 0.0), 71);
    let reference = at_mid(turning_bar(false, 89.95), 72);
    assert_same_image("rotating bar at mid-time vs fixed at 89.95°", &moving, &reference, 4);
    // The comparison has power: the long way round (−90.05°) is a different image.
    let long_way = at_mid(turning_bar(false, -90.05), 73);
    let r = compare_blocks(&moving, &long_way, 4);
    assert!(!r.ok(), "the test cannot tell the two arcs apart (worst {:.2} SE)", r.worst);
}
