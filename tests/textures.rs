//! Textured surfaces rendered end to end with `pt`, against closed forms:
//! a baseColor-textured Lambertian floor under a rectangular light
//! (L = ρ(uv)·Le·F, F the closed-form form factor), and a normal-mapped
//! floor under a sun at the zenith (L = ρ/π·E·cos α, α the map's tilt).

use std::f64::consts::PI;

use sweep_math::{AnimatedTransform, Quat, Rgb, Vec3};
use sweep_scene::{Filter, Image, Material, MaterialTextures, SceneBuilder, TextureRef, Wrap, builder::trs};
use sweep_tests::{Runs, add, analytic, ceiling_light, floor, floor_pixel_expectation, render_runs, residual_z, settings, world, z_crit};

/// 2×2 linear albedos, row 0 (v < ½) first.
const TEXELS: [[f32; 3]; 4] = [[0.8, 0.2, 0.5], [0.3, 0.7, 0.1], [0.5, 0.5, 0.9], [0.1, 0.4, 0.6]];

fn nearest(image: u32) -> TextureRef {
    TextureRef { image, tex_coord: 0, wrap: [Wrap::Repeat; 2], filter: Filter::Nearest, transform: None }
}

/// The floor of `sweep_tests::floor(half)` is shapes::quad(corner
/// (−half, 0, −half), edge_u = 2·half·Z, edge_v = 2·half·X): u = (z + half)
/// / 2half, v = (x + half) / 2half; nearest texel (⌊2u⌋, ⌊2v⌋).
fn albedo_at(x: f64, z: f64, half: f64, c: usize) -> f64 {
    let (u, v) = ((z + half) / (2.0 * half), (x + half) / (2.0 * half));
    if !(0.0..1.0).contains(&u) || !(0.0..1.0).contains(&v) {
        return 0.0;
    }
    let (tx, ty) = ((2.0 * u) as usize, (2.0 * v) as usize);
    TEXELS[ty * 2 + tx][c] as f64
}

#[test]
fn base_color_texture_on_a_lambertian_floor_matches_the_form_factor() {
    let (half, le, h) = (1.0f32, 10.0f32, 1.0f32);
    let rect = [-0.5f32, 0.5, -0.25, 0.25];
    let mut b = SceneBuilder::new();
    // Factor 1: the albedo is the texel.
    let fl = b.material(Material::diffuse("floor", Rgb::WHITE));
    let img = b.image(Image {
        name: "checker".into(),
        width: 2,
        height: 2,
        texels: TEXELS.iter().map(|t| [t[0], t[1], t[2], 1.0]).collect(),
    });
    b.textures(fl, MaterialTextures { base_color: Some(nearest(img)), ..Default::default() });
    let li = b.material(Material::emitter("light", Rgb::splat(le)));
    add(&mut b, floor("floor", half, fl));
    add(&mut b, ceiling_light("light", rect[0], rect[1], rect[2], rect[3], h, li));
    // Below the light, looking down: the view (±0.34 m) covers the four
    // texels' corners at the origin.
    b.camera_look_at(Vec3::new(0.0, 0.8, 0.0), Vec3::ZERO, -Vec3::Z, 0.8);
    let mut s = settings(32, 32, 16, 41);
    s.max_depth = 2;
    let w = world(b.build(), s);
    let runs: Runs = render_runs(&w, 0, 4);
    runs.assert_clean("textured floor");
    let crit = z_crit(3 * 4);
    for c in 0..3 {
        let expected = floor_pixel_expectation(&w, 8, 0.0, |x, z| {
            let [x0, x1, z0, z1] = rect.map(|v| v as f64);
            albedo_at(x, z, half as f64, c) * le as f64 * analytic::rect_form_factor(x, z, x0, x1, z0, z1, h as f64)
        });
        // Each texel's quadrant on its own: a texture read at the wrong
        // place (flipped u/v, a transposed image) moves light between them.
        for q in 0..4 {
            let (qx, qy) = (q % 2, q / 2);
            let keep = |i: usize| {
                let (px, py) = (i % 32, i / 32);
                // Skip the pixels on the texel boundary (their expectation
                // mixes two texels through the 8×8 rule).
                (px / 16 == qx && py / 16 == qy) && !(15..=16).contains(&px) && !(15..=16).contains(&py)
            };
            let (mean, se, z) = residual_z(&runs, &expected, |p| p[c], keep);
            eprintln!("channel {c} quadrant {q}: mean residual {mean:e}, SE {se:e}, z {z:.2}");
            assert!(z < crit, "channel {c} quadrant {q}: mean residual {mean:e} is {z:.2} SE (SE {se:e}, limit {crit:.2})");
        }
    }
    // The four quadrants really differ (else the test could not see a
    // misplaced texel): their red albedos are 0.8, 0.3, 0.5, 0.1.
    let distinct: std::collections::BTreeSet<u32> = TEXELS.iter().map(|t| (t[0] * 10.0) as u32).collect();
    assert_eq!(distinct.len(), 4);
}

#[test]
fn a_tilted_normal_map_scales_the_sun_lit_radiance_by_the_tilts_cosine() {
    // Tangent-space normal (sin α, 0, cos α): on the floor quad the tangent
    // is +Z (edge_u), so the shading normal leans from +Y toward +Z by α and
    // a sun at the zenith gives E·cos α: L = ρ/π · E · cos α.
    let alpha = 0.6f32;
    let (rho, lux) = (0.7f32, 1000.0f32);
    let mut b = SceneBuilder::new();
    let fl = b.material(Material::diffuse("floor", Rgb::splat(rho)));
    let (s, c) = alpha.sin_cos();
    let img = b.image(Image::constant("normal", 4, 4, [(s + 1.0) / 2.0, 0.5, (c + 1.0) / 2.0, 1.0]));
    b.textures(fl, MaterialTextures { normal: Some((nearest(img), 1.0)), ..Default::default() });
    let mut mesh = floor("floor", 1.0, fl);
    mesh.tangents = sweep_scene::tangents::corner_tangents(&mesh, 0, None).0;
    add(&mut b, mesh);
    b.light(zenith_sun(lux));
    b.camera_look_at(Vec3::new(0.0, 1.5, 0.2), Vec3::ZERO, -Vec3::Z, 0.8);
    let mut st = settings(16, 16, 4, 42);
    st.max_depth = 1;
    let w = world(b.build(), st);
    let runs = render_runs(&w, 0, 2);
    runs.assert_clean("normal map");
    let e = lux as f64 / 683.0;
    let want = rho as f64 / PI * e * (alpha as f64).cos();
    let flat = rho as f64 / PI * e;
    // One delta light, no bounce, constant radiance: no noise, so the
    // pixels must equal the closed form up to f32 rounding.
    for (i, p) in runs.iters[0].px.iter().enumerate() {
        for ch in 0..3 {
            let v = p[ch] as f64;
            assert!((v - want).abs() < 1e-4 * want, "pixel {i} channel {ch}: {v} vs ρ/π·E·cos α = {want} (unmapped: {flat})");
        }
    }
    // And the map is what changed it: without it the floor reads ρ/π·E.
    assert!((want - flat).abs() > 0.1 * flat);
}

/// A directional light of `lux` shining straight down (node −Z turned to −Y).
fn zenith_sun(lux: f32) -> sweep_scene::PunctualLight {
    sweep_scene::PunctualLight {
        name: "sun".into(),
        kind: sweep_scene::LightKind::Directional,
        intensity: Rgb::splat(lux),
        range: None,
        transform: AnimatedTransform::new(vec![trs(Vec3::new(0.0, 5.0, 0.0), Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2), Vec3::ONE)]),
    }
}

#[test]
fn alpha_masked_texels_let_camera_and_shadow_rays_through() {
    // A sun at the zenith over a floor (ρ) with a sheet (albedo a) 0.5 m
    // above it, masked (cutoff ½) where its 2×1 texture's alpha is 0: its
    // u < ½ half (z < 0). Through the hole the camera sees the floor, lit
    // because the shadow rays pass the hole too: ρ/π·E; elsewhere it sees
    // the sheet: a/π·E. Without the mask the whole view would be the sheet.
    let (rho, a, lux) = (0.8f32, 0.3f32, 1000.0f32);
    let mut b = SceneBuilder::new();
    let fl = b.material(Material::diffuse("floor", Rgb::splat(rho)));
    let sh = b.material(Material::diffuse("sheet", Rgb::splat(a)));
    let img = b.image(Image { name: "holes".into(), width: 2, height: 1, texels: vec![[1.0, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0]] });
    b.textures(
        sh,
        MaterialTextures {
            base_color: Some(nearest(img)),
            alpha_mask: Some(sweep_scene::AlphaMask { factor: 1.0, cutoff: 0.5 }),
            ..Default::default()
        },
    );
    add(&mut b, floor("floor", 3.0, fl));
    add(&mut b, sweep_scene::shapes::quad("sheet", Vec3::new(-1.0, 0.5, -1.0), Vec3::Z * 2.0, Vec3::X * 2.0, sh));
    b.light(zenith_sun(lux));
    b.camera_look_at(Vec3::new(0.0, 1.5, 0.0), Vec3::ZERO, -Vec3::Z, 0.8);
    let mut st = settings(16, 16, 4, 43);
    st.max_depth = 1;
    let w = world(b.build(), st);
    let runs = render_runs(&w, 0, 1);
    runs.assert_clean("alpha mask");
    let e = lux as f64 / 683.0;
    let (hole, sheet) = (rho as f64 / PI * e, a as f64 / PI * e);
    let (mut n_hole, mut n_sheet) = (0, 0);
    for (i, p) in runs.iters[0].px.iter().enumerate() {
        // Where the pixel's centre ray crosses the sheet's plane y = 0.5.
        let r = w.camera.ray((i % 16) as f32 + 0.5, (i / 16) as f32 + 0.5, 0.0);
        let z = r.o.z + (0.5 - r.o.y) / r.d.y * r.d.z;
        // Pixels whose footprint straddles z = 0 mix the two.
        let want = if z < -0.06 {
            n_hole += 1;
            hole
        } else if z > 0.06 {
            n_sheet += 1;
            sheet
        } else {
            continue;
        };
        let v = p[0] as f64;
        assert!((v - want).abs() < 1e-4 * want, "pixel {i} (z {z}): {v}, expected {want} (hole {hole}, sheet {sheet})");
    }
    assert!(n_hole > 40 && n_sheet > 40, "{n_hole} / {n_sheet}");
}
