//! PMC-ER in the hard cases of tests/hard_cases.rs (issue 10): a 1 mm light
//! of radiance 10⁶ (seeds of E ≫ Ẽ), and camera rays grazing a 20 km floor.
//! For each PMC-ER variant — the defaults (direct lighting separate), the
//! paper's `chains` with the chain cap, and the primary-sample-space chains
//! on every seed — no pixel is NaN, infinite or negative, no sample is dropped, and the
//! estimate agrees with the closed form within the measured variance.

use sweep_core::{DirectMode, IntegratorKind, KernelSpace, RenderSettings};
use sweep_tests::{analytic, floor_pixel_expectation, grazing_plane, light_over_floor, render_runs, residual_z, settings, world, z_crit};

fn variants(base: RenderSettings) -> Vec<(&'static str, RenderSettings)> {
    let mut v = Vec::new();
    let mut s = base.clone();
    s.integrator = IntegratorKind::Pmcer;
    v.push(("pmcer (defaults)", s.clone()));
    let mut c = s.clone();
    c.pmcer.direct = DirectMode::Chains;
    c.pmcer.max_chains = 8;
    v.push(("pmcer, chains, C = 8", c));
    // These scenes are almost all direct light, which the defaults deposit
    // without chains: the chain variants run chains on every seed.
    let mut p = s;
    p.pmcer.kernels = KernelSpace::Pss;
    p.pmcer.direct = DirectMode::Chains;
    v.push(("pmcer, pss chains on every seed", p));
    v
}

#[test]
fn pmcer_with_a_tiny_bright_light_gives_its_irradiance() {
    let (rho, h, half, le) = (0.8f32, 1.0f32, 5e-4f32, 1e6f32);
    let scene = light_over_floor(rho, le, half, h);
    let vs = variants(settings(32, 32, 16, 21));
    for (name, s) in &vs {
        let w = world(scene.clone(), s.clone());
        let t = std::time::Instant::now();
        let r = render_runs(&w, 0, 6);
        eprintln!("{name}: 6 runs in {:.2} s, {} rays", t.elapsed().as_secs_f64(), r.stats.rays);
        r.assert_clean(name);
        let e = floor_pixel_expectation(&w, 8, 0.0, |x, z| {
            let hf = half as f64;
            rho as f64 * le as f64 * analytic::rect_form_factor(x, z, -hf, hf, -hf, hf, h as f64)
        });
        let crit = z_crit(vs.len());
        let (mean, se, z) = residual_z(&r, &e, |p| p[0], |_| true);
        eprintln!("{name}: mean residual {mean:e}, SE {se:e}, z {z:.2}");
        assert!(z < crit, "{name}: mean residual {mean:e} is {z:.2} SE (SE {se:e}, limit {crit:.2})");
    }
}

#[test]
fn pmcer_on_grazing_rays_over_a_huge_plane() {
    let (rho, le, h) = (0.8f32, 10.0f32, 1.0f32);
    let rect = [-1.0f32, 1.0, -6.0, -4.0];
    let scene = grazing_plane(rho, le, h, rect);
    let vs = variants(settings(32, 32, 16, 11));
    for (name, s) in &vs {
        let w = world(scene.clone(), s.clone());
        let runs = render_runs(&w, 0, 4);
        runs.assert_clean(name);
        let expected = floor_pixel_expectation(&w, 16, 0.0, |x, z| {
            if x.abs() > 1e4 || z.abs() > 1e4 {
                return 0.0;
            }
            let [x0, x1, z0, z1] = rect.map(|v| v as f64);
            rho as f64 * le as f64 * analytic::rect_form_factor(x, z, x0, x1, z0, z1, h as f64)
        });
        let crit = z_crit(vs.len());
        let (mean, se, z) = residual_z(&runs, &expected, |p| p[0], |i| expected[i] > 0.0);
        eprintln!("{name}: mean residual {mean:e}, SE {se:e}, z {z:.2}");
        assert!(z < crit, "{name}: mean residual {mean:e} is {z:.2} SE (SE {se:e}, limit {crit:.2})");
    }
}
