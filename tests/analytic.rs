//! Scenes with a closed-form answer, rendered with `pt::run_task` and
//! compared with that answer within a tolerance derived from the measured
//! variance (see `sweep_tests::z_crit`).

use sweep_math::{Rgb, Vec3};
use sweep_core::World;
use sweep_scene::{Material, SceneBuilder, shapes};
use sweep_tests::{
    Runs, Stats, add, analytic, ceiling_light, emissive_diffuse, floor, floor_pixel_expectation, render_runs, residual_z, settings, world,
    z_crit,
};

// ------------------------------------------------------------ white furnace

/// Six quads bounding [−h, h]³, each facing into the box.
fn inward_box(b: &mut SceneBuilder, h: f32, material: u32) {
    let (x, y, z) = (Vec3::X * 2.0 * h, Vec3::Y * 2.0 * h, Vec3::Z * 2.0 * h);
    let lo = Vec3::splat(-h);
    // (corner, u, v) with u × v pointing into the box.
    let faces = [
        ("-x", lo, y, z),
        ("+x", Vec3::new(h, -h, -h), z, y),
        ("-y", lo, z, x),
        ("+y", Vec3::new(-h, h, -h), x, z),
        ("-z", lo, x, y),
        ("+z", Vec3::new(-h, -h, h), y, x),
    ];
    for (name, c, u, v) in faces {
        let q = shapes::quad(name, c, u, v, material);
        assert!(u.cross(v).dot(c + 0.5 * (u + v)) < 0.0, "face {name} must face the centre");
        add(b, q);
    }
}

/// Camera inside a closed diffuse enclosure whose every wall has albedo `a`
/// and emission `e`: L = e/(1 − a) along every ray (the Neumann series
/// e·Σ aᵏ). Max depth D truncates the series after the D-th bounce, a bias
/// of at most e·a^D/(1 − a), which must be negligible against the tolerance.
fn furnace(a: f32, e: f32, one_sided_inward: bool, spp: u32, seed: u64) {
    let mut b = SceneBuilder::new();
    if one_sided_inward {
        let m = b.material(emissive_diffuse("wall", a, e, false));
        inward_box(&mut b, 1.0, m);
    } else {
        // Outward-facing cuboid: only double-sided emission lights the inside.
        let m = b.material(emissive_diffuse("wall", a, e, true));
        add(&mut b, shapes::cuboid("box", Vec3::splat(-1.0), Vec3::splat(1.0), m));
    }
    b.camera_look_at(Vec3::new(0.2, -0.1, 0.3), Vec3::new(-0.7, 0.4, -0.9), Vec3::Y, 1.6);
    let s = settings(32, 32, spp, seed);
    let max_depth = s.max_depth;
    let w = world(b.build(), s);
    let runs = render_runs(&w, 0, 1);
    runs.assert_clean("furnace");
    let img = &runs.iters[0];
    let expected = e as f64 / (1.0 - a as f64);
    let truncation = e as f64 * (a as f64).powi(max_depth as i32) / (1.0 - a as f64);
    for c in 0..3 {
        // Every pixel is an independent estimate of the same value: the
        // spread between pixels measures the noise.
        let st = Stats::of(img.px.iter().map(|p| p[c]));
        let crit = z_crit(1);
        assert!(
            truncation < 0.01 * st.se(),
            "a = {a}: max depth {max_depth} truncates {truncation}, not negligible against SE {}",
            st.se()
        );
        let z = (st.mean - expected).abs() / st.se();
        eprintln!("furnace a = {a}, channel {c}: mean {} vs {expected}, SE {:e}, z {z:.2}", st.mean, st.se());
        assert!(z < crit, "a = {a}, channel {c}: mean {} vs E/(1-a) = {expected}: {z:.2} SE (SE {}, limit {crit:.2})", st.mean, st.se());
        // No position-dependent bias either: every 8×8 block agrees, with
        // the per-pixel variance measured over the whole image.
        let blocks = 16;
        let crit_b = z_crit(blocks);
        let se_b = (st.var / 64.0).sqrt();
        for by in 0..4 {
            for bx in 0..4 {
                let m = Stats::of((0..64).map(|k| img.px[((by * 8 + k / 8) * 32 + bx * 8 + k % 8) as usize][c])).mean;
                let zb = (m - expected).abs() / se_b;
                assert!(zb < crit_b, "a = {a}: block ({bx}, {by}) mean {m} vs {expected}: {zb:.2} SE (limit {crit_b:.2})");
            }
        }
    }
}

#[test]
fn white_furnace_albedo_half() {
    furnace(0.5, 1.0, false, 16, 1);
}

#[test]
fn white_furnace_albedo_0_8_one_sided_inward_walls() {
    furnace(0.8, 0.5, true, 16, 2);
}

// ----------------------------------------------- irradiance from a rectangle

/// A diffuse floor (albedo ρ, y = 0) lit only by a one-sided rectangular
/// emitter of radiance Le facing it at height h (nothing else): the floor's
/// radiance is ρ/π·E = ρ·Le·F(x, z) with F the closed-form form factor. Paths
/// with more than one bounce carry nothing (the emitter is black, the rest is
/// sky), so any max depth ≥ 1 must give exactly this.
struct RectLight {
    rho: f32,
    le: f32,
    rect: [f32; 4], // x0, x1, z0, z1
    h: f32,
}

impl RectLight {
    fn world(&self, eye: Vec3, target: Vec3, yfov: f32, spp: u32, seed: u64, max_depth: u32) -> World {
        let mut b = SceneBuilder::new();
        let fl = b.material(Material::diffuse("floor", Rgb::splat(self.rho)));
        let li = b.material(Material::emitter("light", Rgb::splat(self.le)));
        add(&mut b, floor("floor", 100.0, fl));
        let [x0, x1, z0, z1] = self.rect;
        add(&mut b, ceiling_light("light", x0, x1, z0, z1, self.h, li));
        b.camera_look_at(eye, target, -Vec3::Z, yfov);
        let mut s = settings(32, 32, spp, seed);
        s.max_depth = max_depth;
        world(b.build(), s)
    }

    fn radiance_at(&self, x: f64, z: f64) -> f64 {
        let [x0, x1, z0, z1] = self.rect.map(|v| v as f64);
        if x.abs() > 100.0 || z.abs() > 100.0 {
            return 0.0;
        }
        self.rho as f64 * self.le as f64 * analytic::rect_form_factor(x, z, x0, x1, z0, z1, self.h as f64)
    }

    fn expected(&self, w: &World) -> Vec<f64> {
        floor_pixel_expectation(w, 8, 0.0, |x, z| self.radiance_at(x, z))
    }

    /// Render `k` iterations and z-test the mean residual against the closed form.
    fn check(&self, what: &str, w: &World, k: u32) {
        let runs: Runs = render_runs(w, 0, k);
        runs.assert_clean(what);
        let expected = self.expected(w);
        assert!(expected.iter().all(|&e| e > 0.0), "{what}: the view must lie on the lit floor");
        let crit = z_crit(3);
        for c in 0..3 {
            let (mean, se, z) = residual_z(&runs, &expected, |p| p[c], |_| true);
            let level = expected.iter().sum::<f64>() / expected.len() as f64;
            eprintln!("{what}, channel {c}: mean residual {mean:e}, SE {se:e} (level {level:e}), z {z:.2}");
            assert!(
                z < crit,
                "{what}, channel {c}: mean residual {mean:e} (expected level {level:e}) is {z:.2} SE (SE {se:e}, limit {crit:.2})"
            );
        }
    }
}

#[test]
fn closed_form_form_factor_matches_quadrature() {
    // The reference itself, checked against brute force (so a wrong closed
    // form cannot make the renderer tests pass or fail).
    let (x0, x1, z0, z1, h) = (-0.5, 0.5, -0.25, 0.25, 1.0);
    for &(px, pz) in &[(0.0, 0.0), (0.3, -0.1), (4.0, 0.0), (2.0, 0.2), (-0.7, 1.3)] {
        let exact = analytic::rect_form_factor(px, pz, x0, x1, z0, z1, h);
        let quad = analytic::rect_form_factor_quadrature(px, pz, x0, x1, z0, z1, h, 600);
        assert!((exact - quad).abs() < 1e-5 * exact, "({px}, {pz}): {exact} vs {quad}");
    }
    // Unit square light far above: F → A/(π h²).
    let far = analytic::rect_form_factor(0.0, 0.0, -0.5, 0.5, -0.5, 0.5, 100.0);
    assert!((far - 1.0 / (std::f64::consts::PI * 1e4)).abs() < 1e-4 * far);
}

const CENTRED: RectLight = RectLight { rho: 0.8, le: 10.0, rect: [-0.5, 0.5, -0.25, 0.25], h: 1.0 };

#[test]
fn rectangle_light_irradiance_below_the_light() {
    let w = CENTRED.world(Vec3::new(0.0, 0.5, 0.0), Vec3::ZERO, 0.8, 16, 3, 2);
    CENTRED.check("below the light", &w, 4);
}

#[test]
fn rectangle_light_irradiance_at_a_grazing_offset() {
    // 4 m to the side of a light 1 m up: both ends see each other at ~76°
    // from their normals, where light sampling's density (∝ d²/cos) and the
    // cosine lobe disagree most.
    let w = CENTRED.world(Vec3::new(4.0, 0.5, 0.0), Vec3::new(4.0, 0.0, 0.0), 0.8, 16, 4, 2);
    CENTRED.check("grazing offset", &w, 4);
}

#[test]
fn rectangle_light_mis_combination_near_a_large_close_light() {
    // A 4 m square light 25 cm above the floor, viewed at its edge: BSDF
    // sampling finds the light half of the time and light sampling sees it
    // at grazing angles, so both strategies carry real weight.
    let l = RectLight { rho: 0.8, le: 2.0, rect: [-2.0, 2.0, -2.0, 2.0], h: 0.25 };
    let w = l.world(Vec3::new(2.0, 0.1, 0.3), Vec3::new(2.0, 0.0, 0.3), 0.8, 16, 5, 2);
    l.check("large close light", &w, 4);
}

#[test]
fn rectangle_light_direct_only_max_depth_one() {
    // Max depth 1 ("longest path, in bounces": one bounce off the floor)
    // still contains every path of this scene, so it must be unbiased too.
    let l = RectLight { rho: 0.8, le: 2.0, rect: [-2.0, 2.0, -2.0, 2.0], h: 0.25 };
    let w = l.world(Vec3::new(2.0, 0.1, 0.3), Vec3::new(2.0, 0.0, 0.3), 0.8, 16, 6, 1);
    l.check("max depth 1", &w, 4);
}

/// The path tracer's samplers on the large close light: both unbiased
/// against the closed form (z-tests, as above), and padded Sobol's per-pixel
/// variance — direct light only, where its first-bounce nets stratify the
/// light position and the BSDF direction jointly — well below that of
/// Latin-hypercube sampling, which stratifies only the pixel area. The
/// variance is measured across k iterations per pixel and averaged over
/// 1024 pixels (each with k − 1 = 15 degrees of freedom, so the mean has a
/// relative standard error near √(2/15/1024) ≈ 1.1%); the bound 0.5 is far
/// from both noise and the measured ratio (0.167: six times less variance).
#[test]
fn padded_sobol_lowers_the_variance_of_direct_light_without_bias() {
    let l = RectLight { rho: 0.8, le: 2.0, rect: [-2.0, 2.0, -2.0, 2.0], h: 0.25 };
    let sobol = l.world(Vec3::new(2.0, 0.1, 0.3), Vec3::new(2.0, 0.0, 0.3), 0.8, 16, 8, 1);
    assert_eq!(sobol.settings.sampler, sweep_core::SamplerKind::Sobol, "the default");
    let mut s = sobol.settings.clone();
    s.sampler = sweep_core::SamplerKind::Lhs;
    let lhs = World::new(sobol.scene.clone(), s);
    let k = 16;
    let mean_var = |w: &World, what: &str| {
        l.check(what, w, k);
        let runs = render_runs(w, 0, k);
        let pv = runs.pixel_mean_var(|p| p[1]);
        pv.iter().map(|(_, v)| v).sum::<f64>() / pv.len() as f64
    };
    let (v_sobol, v_lhs) = (mean_var(&sobol, "padded Sobol"), mean_var(&lhs, "Latin hypercube"));
    eprintln!("per-pixel variance of the mean: padded Sobol {v_sobol:e}, Latin hypercube {v_lhs:e}, ratio {:.3}", v_sobol / v_lhs);
    assert!(v_sobol < 0.5 * v_lhs, "padded Sobol {v_sobol:e} against Latin hypercube {v_lhs:e}");
}

// ------------------------------------------------- punctual (delta) lights

/// A diffuse floor (albedo ρ, y = 0, 100 m) lit only by one punctual light:
/// its radiance is ρ/π·E with E = I(θ)·cosθ/d² below a point or spot light
/// at height h (cosθ = h/d) and E = lux/683·cosθ under a sun. Only direct
/// light exists (nothing else to bounce from), and a delta light is reached
/// by next-event estimation alone, so this is exact for any max depth.
fn delta_lit_floor(light: sweep_scene::PunctualLight, eye: Vec3, target: Vec3, seed: u64) -> World {
    let mut b = SceneBuilder::new();
    let fl = b.material(Material::diffuse("floor", Rgb::splat(0.8)));
    add(&mut b, floor("floor", 100.0, fl));
    b.light(light);
    b.camera_look_at(eye, target, -Vec3::Z, 0.9);
    world(b.build(), settings(32, 32, 8, seed))
}

fn check_delta_floor(what: &str, w: &World, l: impl Fn(f64, f64) -> f64 + Sync) {
    let runs: Runs = render_runs(w, 0, 4);
    runs.assert_clean(what);
    let expected = floor_pixel_expectation(w, 8, 0.0, l);
    let lit = expected.iter().filter(|&&e| e > 0.0).count();
    assert!(lit * 2 > expected.len(), "{what}: the view must lie mostly on the lit floor ({lit} lit pixels)");
    let level = expected.iter().sum::<f64>() / expected.len() as f64;
    // The only noise is where in its pixel a sample lands (one light, no
    // bounce): where the radiance is constant (the sun) there is none, and
    // the residual must vanish up to f32 rounding (1e-5 relative), which
    // also bounds the 8×8 midpoint rule of the expectation.
    let rounding = 1e-5 * level;
    let crit = z_crit(3);
    for c in 0..3 {
        let (mean, se, z) = residual_z(&runs, &expected, |p| p[c], |_| true);
        eprintln!("{what}, channel {c}: mean residual {mean:e}, SE {se:e} (level {level:e}), z {z:.2}");
        assert!(
            z < crit || mean.abs() < rounding,
            "{what}, channel {c}: mean residual {mean:e} (level {level:e}) is {z:.2} SE (SE {se:e}, limit {crit:.2})"
        );
    }
    // No position-dependent bias either: 16 blocks of 8×8 pixels, each with
    // the per-pixel variances measured (grey light and floor: luminance is
    // the channel value).
    let pv = runs.pixel_mean_var(sweep_tests::lum);
    let crit_b = z_crit(16);
    for by in 0..4 {
        for bx in 0..4 {
            let idx: Vec<usize> = (0..64).map(|k| ((by * 8 + k / 8) * 32 + bx * 8 + k % 8) as usize).collect();
            let m = idx.iter().map(|&i| pv[i].0 - expected[i]).sum::<f64>() / 64.0;
            let se = (idx.iter().map(|&i| pv[i].1).sum::<f64>() / (64.0 * 64.0)).sqrt();
            let z = m.abs() / se;
            assert!(z < crit_b || m.abs() < rounding, "{what}: block ({bx}, {by}) residual {m:e} (level {level:e}): z {z:.2}");
        }
    }
}

#[test]
fn point_light_on_a_diffuse_floor_matches_inverse_square() {
    // 683·2 cd (2 W/sr in Blender units) at 1.5 m, seen from above at an angle.
    let h = 1.5;
    let l = sweep_scene::PunctualLight {
        name: "bulb".into(),
        kind: sweep_scene::LightKind::Point,
        intensity: Rgb::splat(683.0 * 2.0),
        range: None,
        transform: sweep_math::AnimatedTransform::new(vec![sweep_scene::builder::trs(Vec3::new(0.3, h, -0.2), sweep_math::Quat::IDENTITY, Vec3::ONE)]),
    };
    let w = delta_lit_floor(l, Vec3::new(0.0, 2.5, 1.0), Vec3::new(0.2, 0.0, -0.3), 21);
    check_delta_floor("point light", &w, |x, z| {
        let (dx, dz) = (x - 0.3, z + 0.2);
        let d2 = dx * dx + dz * dz + (h * h) as f64;
        0.8 / std::f64::consts::PI * 2.0 * (h as f64 / d2.sqrt()) / d2
    });
}

#[test]
fn spot_light_on_a_diffuse_floor_matches_the_cone_falloff() {
    // A downward spot (node −Z turned to −Y), cones 0.35 / 0.6 rad at 1 m:
    // the view covers the full, ramp and dark zones.
    let (inner, outer, h) = (0.35f32, 0.6f32, 1.0f32);
    let l = sweep_scene::PunctualLight {
        name: "spot".into(),
        kind: sweep_scene::LightKind::Spot { inner, outer },
        intensity: Rgb::splat(683.0 * 3.0),
        range: None,
        transform: sweep_math::AnimatedTransform::new(vec![sweep_scene::builder::trs(
            Vec3::new(0.0, h, 0.0),
            sweep_math::Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2),
            Vec3::ONE,
        )]),
    };
    let w = delta_lit_floor(l, Vec3::new(0.0, 1.25, 0.01), Vec3::ZERO, 22);
    let (ci, co) = (inner.cos() as f64, outer.cos() as f64);
    check_delta_floor("spot light", &w, |x, z| {
        let d2 = x * x + z * z + (h * h) as f64;
        let cos = h as f64 / d2.sqrt();
        let a = ((cos - co) / (ci - co).max(0.001)).clamp(0.0, 1.0).powi(2);
        0.8 / std::f64::consts::PI * 3.0 * a * cos / d2
    });
}

#[test]
fn directional_light_on_a_diffuse_floor_is_lux_over_683_times_cosine() {
    // 1000 lx from 40° off the zenith: L = ρ/π · 1000/683 · cos 40° everywhere.
    let tilt = 40f32.to_radians();
    let rot = sweep_math::Quat::from_rotation_z(tilt) * sweep_math::Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    let l = sweep_scene::PunctualLight {
        name: "sun".into(),
        kind: sweep_scene::LightKind::Directional,
        intensity: Rgb::splat(1000.0),
        range: None,
        transform: sweep_math::AnimatedTransform::new(vec![sweep_scene::builder::trs(Vec3::new(0.0, 10.0, 0.0), rot, Vec3::ONE)]),
    };
    let w = delta_lit_floor(l, Vec3::new(0.0, 2.0, 0.5), Vec3::ZERO, 23);
    let e = 1000.0 / 683.0 * (tilt as f64).cos();
    check_delta_floor("directional light", &w, |_, _| 0.8 / std::f64::consts::PI * e);
}
