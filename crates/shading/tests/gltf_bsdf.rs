//! The glTF BSDFs (conductor, plastic, rough dielectric and their mixture)
//! through the public `Bsdf` the integrators use: χ² of each sampler
//! against its pdf with the shared harness, the weight = f·cos/pdf of every
//! sample, reciprocity, white-furnace energy bounds (and the albedo by
//! sampling against the albedo by quadrature of eval_cos), no NaN or
//! negative values at grazing angles, roughness → 0 and ior → 1.

use sweep_math::{Rgb, Vec3A};
use sweep_sampling::Stream;
use sweep_sampling::chi2::{Chi2Test, Draw, Quadrature, SphereDomain, chi2_discrete, quadrature};
use sweep_scene::{Layering, MaterialKind, Pbr};
use sweep_shading::Bsdf;
use sweep_shading::bsdf::{Lobe, Mode};
use sweep_shading::fresnel::fr_dielectric;

/// χ² tests in this file (the Šidák correction is over all of them).
const TESTS: usize = 80;
const ROUGHNESS: [f32; 3] = [0.05, 0.3, 1.0];
const ANGLES: [f32; 3] = [0.0, 45.0, 89.0];

fn pbr(p: Pbr) -> Bsdf {
    Bsdf::new(&MaterialKind::Pbr(p), Vec3A::Z, Vec3A::Z)
}
fn metal(base: Rgb, roughness: f32) -> Pbr {
    Pbr {
        base_color: base,
        metallic: 1.0,
        roughness,
        ..Pbr::default()
    }
}
fn plastic(base: Rgb, roughness: f32) -> Pbr {
    Pbr {
        base_color: base,
        metallic: 0.0,
        roughness,
        ..Pbr::default()
    }
}
fn glass(roughness: f32, ior: f32, thin: bool) -> Pbr {
    Pbr {
        base_color: Rgb::WHITE,
        metallic: 0.0,
        roughness,
        ior,
        transmission: 1.0,
        thin,
        ..Pbr::default()
    }
}
fn dir(theta_deg: f32, up: bool) -> Vec3A {
    let t = theta_deg.to_radians();
    Vec3A::new(t.sin(), 0.0, if up { t.cos() } else { -t.cos() }).normalize()
}
fn rgb64(c: Rgb) -> [f64; 3] {
    [c.r as f64, c.g as f64, c.b as f64]
}

/// χ² of `b` sampled from wo over the directions with `keep(wi)`, against
/// its pdf restricted to them (the rest, and delta samples, are the extra
/// cell the harness expects to hold 1 − ∫pdf). The grid is focused on `axis`.
fn chi2(
    name: &str,
    b: &Bsdf,
    wo: Vec3A,
    axis: Vec3A,
    alpha: f32,
    keep: impl Fn(Vec3A) -> bool + Copy,
) {
    chi2_sized(name, b, wo, axis, alpha, keep, [16, 32], 500_000)
}

#[allow(clippy::too_many_arguments)]
fn chi2_sized(
    name: &str,
    b: &Bsdf,
    wo: Vec3A,
    axis: Vec3A,
    alpha: f32,
    keep: impl Fn(Vec3A) -> bool + Copy,
    res: [usize; 2],
    samples: usize,
) {
    let scale = (2.0 * alpha as f64).clamp(0.004, 1.0);
    // A wide lobe needs no focus: the (cos θ, φ) grid about the normal puts
    // the horizon, where the pdf drops to 0, on a cell boundary (x = ½),
    // so no cell holds a sliver of mass its quadrature could miss.
    let (axis, scale) = if scale >= 0.5 {
        (if wo.z > 0.0 { Vec3A::Z } else { -Vec3A::Z }, 1.0)
    } else {
        (axis, scale)
    };
    let t = Chi2Test::new(name, SphereDomain::focused(axis, scale))
        .res(res[0], res[1])
        .samples(samples)
        .tests(TESTS)
        .quadrature(Quadrature {
            min_depth: 1,
            max_depth: 8,
        });
    t.assert(
        |s: &mut Stream| {
            let smp = b.sample(wo, s.next_f32(), s.next_2d(), Mode::Radiance)?;
            if smp.delta || !keep(smp.wi) {
                return None;
            }
            Some(
                Draw::new(smp.wi, smp.pdf as f64)
                    .with_weight(rgb64(smp.weight), rgb64(b.eval_cos(wo, smp.wi))),
            )
        },
        |wi: &Vec3A| {
            if keep(*wi) {
                b.pdf(wo, *wi) as f64
            } else {
                0.0
            }
        },
    );
}

fn mirror(wo: Vec3A) -> Vec3A {
    Vec3A::new(-wo.x, -wo.y, wo.z)
}

#[test]
fn conductor_sampling_matches_its_pdf() {
    for r in ROUGHNESS {
        for a in ANGLES {
            let wo = dir(a, true);
            let b = pbr(metal(Rgb::new(1.0, 0.78, 0.34), r));
            chi2(
                &format!("conductor r {r} θ {a}"),
                &b,
                wo,
                mirror(wo),
                r * r,
                |_| true,
            );
        }
    }
    // Multiple-scattering compensation scales f by a factor of ωo: the pdf
    // is unchanged and every weight must still be f·cos/pdf.
    let wo = dir(45.0, true);
    let b = pbr(Pbr { multiscatter: true, ..metal(Rgb::new(1.0, 0.78, 0.34), 0.6) });
    chi2("multiscatter conductor r 0.6 θ 45", &b, wo, mirror(wo), 0.36, |_| true);
    let b = pbr(Pbr { multiscatter: true, ..plastic(Rgb::new(0.8, 0.4, 0.2), 0.6) });
    chi2("multiscatter plastic r 0.6 θ 45", &b, wo, mirror(wo), 0.36, |_| true);
}

/// White furnace of the multiple-scattering compensation: a white rough
/// conductor reflects 1 at every roughness and angle (single scattering
/// alone: 0.31–0.99, `white_furnace_energy_bounds`). Tolerance: 4 standard
/// errors plus the E table's error bound 2.5e-3 (ggx_energy.rs) relative to
/// E, since the factor is 1/E there. Dropping the factor, or using E_avg
/// in place of E(μo), fails it.
#[test]
fn multiscatter_white_metal_reflects_everything() {
    let n = 200_000;
    for r in [0.05f32, 0.3, 0.6, 1.0] {
        for a in [0.0f32, 45.0, 80.0] {
            let wo = dir(a, true);
            let b = pbr(Pbr { multiscatter: true, ..metal(Rgb::WHITE, r) });
            let (m, se) = albedo_by_sampling(&b, wo, Mode::Radiance, n, 700 + (r.to_bits() as u64) ^ a as u64);
            let e = sweep_shading::ggx_energy::single_scatter_albedo(wo.z, r, 64);
            let tol = 4.0 * se + 2.5e-3 / e;
            eprintln!("multiscatter white metal r {r} θ {a}: {m:.4} ± {se:.4} (E {e:.3})");
            assert!((m - 1.0).abs() < tol, "r {r} θ {a}: albedo {m} ± {se}, want 1 within {tol}");
        }
    }
}

/// A white plastic with Multiscatter GGX on its layer (the lobe × k ≥ 1,
/// the base's weight 1 − s·d·Ê with d = E·k ≤ 1) reflects at least what
/// it does without (both parts gain) and no more than 1, within 4
/// combined standard errors plus the two tables' stated errors (2e-3 for
/// Ê, 2.5e-3 for E).
#[test]
fn multiscatter_white_plastic_gains_but_stays_within_one() {
    let n = 200_000;
    for (k, (r, a)) in [(0.3f32, 0.0f32), (0.5, 45.0), (0.5, 80.0), (1.0, 60.0)].into_iter().enumerate() {
        let wo = dir(a, true);
        let (ms, se_m) = albedo_by_sampling(&pbr(Pbr { multiscatter: true, ..plastic(Rgb::WHITE, r) }), wo, Mode::Radiance, n, 800 + k as u64);
        let (ss, se_s) = albedo_by_sampling(&pbr(plastic(Rgb::WHITE, r)), wo, Mode::Radiance, n, 850 + k as u64);
        let se = (se_m * se_m + se_s * se_s).sqrt();
        eprintln!("white plastic r {r} θ {a}: multiscatter {ms:.4} ± {se_m:.4}, single {ss:.4} ± {se_s:.4}");
        assert!(ms <= 1.0 + 4.0 * se_m + 4.5e-3, "r {r} θ {a}: {ms} ± {se_m}");
        assert!(ms >= ss - 4.0 * se, "r {r} θ {a}: {ms} below single scattering's {ss} (± {se})");
    }
}

#[test]
fn plastic_sampling_matches_its_pdf() {
    for r in ROUGHNESS {
        for a in ANGLES {
            let wo = dir(a, true);
            let b = pbr(Pbr {
                specular_color: Rgb::new(1.5, 1.0, 0.5),
                ..plastic(Rgb::new(0.8, 0.4, 0.2), r)
            });
            chi2(
                &format!("plastic r {r} θ {a}"),
                &b,
                wo,
                mirror(wo),
                r * r,
                |_| true,
            );
        }
    }
}

/// Solid and thin, from outside and inside, each half of the sphere apart
/// (the reflected and the transmitted lobe each get a focused grid).
fn rough_dielectric_case(up: bool, thin: bool) {
    for r in ROUGHNESS {
        for a in ANGLES {
            let b = pbr(glass(r, 1.5, thin));
            let wo = dir(a, up);
            let n = if up { Vec3A::Z } else { -Vec3A::Z };
            let refl = Vec3A::new(-wo.x, -wo.y, wo.z);
            let e = if up || thin { 1.5 } else { 1.0 / 1.5 };
            let c = wo.dot(n);
            let sin2 = (1.0 - c * c) / (e * e);
            let trans = if thin {
                -wo
            } else if sin2 < 1.0 {
                (-wo / e + n * (c / e - (1.0 - sin2).sqrt())).normalize()
            } else {
                -n
            };
            let side = move |w: Vec3A| w.z * wo.z > 0.0;
            let name = format!(
                "dielectric r {r} θ {a} {} {}",
                if up { "outside" } else { "inside" },
                if thin { "thin" } else { "solid" }
            );
            chi2_sized(
                &format!("{name} reflect"),
                &b,
                wo,
                refl,
                r * r,
                side,
                [16, 32],
                200_000,
            );
            chi2_sized(
                &format!("{name} transmit"),
                &b,
                wo,
                trans,
                r * r,
                move |w| !side(w),
                [16, 32],
                200_000,
            );
        }
    }
}

#[test]
fn rough_dielectric_sampling_matches_its_pdf_from_outside() {
    rough_dielectric_case(true, false);
}

#[test]
fn rough_dielectric_sampling_matches_its_pdf_from_inside() {
    rough_dielectric_case(false, false);
}

#[test]
fn thin_rough_dielectric_sampling_matches_its_pdf() {
    rough_dielectric_case(true, true);
}

#[test]
fn mixture_sampling_matches_its_pdf() {
    let p = Pbr {
        metallic: 0.4,
        transmission: 0.5,
        roughness: 0.5,
        thin: false,
        base_color: Rgb::new(0.9, 0.6, 0.3),
        ..Pbr::default()
    };
    let b = pbr(p);
    for a in [30.0, 80.0] {
        let wo = dir(a, true);
        chi2(
            &format!("mixture θ {a} up"),
            &b,
            wo,
            mirror(wo),
            0.25,
            |w| w.z > 0.0,
        );
        chi2(&format!("mixture θ {a} down"), &b, wo, -wo, 0.25, |w| {
            w.z < 0.0
        });
    }
}

/// Uniformly distributed unit vector (for random pairs).
fn sphere(s: &mut Stream) -> Vec3A {
    let [u, v] = s.next_2d();
    let z = 1.0 - 2.0 * u;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = std::f32::consts::TAU * v;
    Vec3A::new(r * phi.cos(), r * phi.sin(), z)
}

#[test]
fn reflection_is_reciprocal_and_transmission_obeys_the_eta_squared_relation() {
    let mut s = Stream::from_keys(&[41]);
    // The plastic with the reciprocal base coupling; Cycles' (the default)
    // is not reciprocal (its base weight follows ωo alone): see
    // `cycles_layering_is_reciprocal_but_for_its_base_weight`.
    let kinds = [
        metal(Rgb::new(0.9, 0.6, 0.3), 0.4),
        Pbr { layering: Layering::Reciprocal, ..plastic(Rgb::new(0.5, 0.7, 0.2), 0.3) },
        glass(0.4, 1.5, false),
        glass(0.4, 1.5, true),
    ];
    let mut checked = [0usize; 2];
    for p in kinds {
        let b = pbr(p);
        for _ in 0..20_000 {
            let (wo, wi) = (sphere(&mut s), sphere(&mut s));
            let (co, ci) = (wo.z.abs(), wi.z.abs());
            if co < 1e-2 || ci < 1e-2 {
                continue;
            }
            // f = eval_cos / |cos θi|.
            let f_oi = b.eval_cos(wo, wi) * (1.0 / ci);
            let f_io = b.eval_cos(wi, wo) * (1.0 / co);
            let transmit = wo.z * wi.z < 0.0;
            // Generalised reciprocity (Veach 1997 eq. 5.14): f(ωi→ωo)/η_o² = f(ωo→ωi)/η_i²,
            // i.e. f(wi, wo) = (η_wi/η_wo)²·f(wo, wi) for a solid; a thin sheet has η = 1 both sides.
            let k = if transmit && !p.thin {
                if wi.z < 0.0 {
                    1.5f32 * 1.5
                } else {
                    1.0 / (1.5 * 1.5)
                }
            } else {
                1.0
            };
            let want = f_oi * k;
            let scale = want.max_component().max(f_io.max_component());
            let err = [
                (want.r - f_io.r).abs(),
                (want.g - f_io.g).abs(),
                (want.b - f_io.b).abs(),
            ];
            assert!(
                err.iter().all(|&e| e <= 2e-3 * scale + 1e-6),
                "{p:?}\nwo {wo} wi {wi}: {want:?} vs {f_io:?}"
            );
            if scale > 0.0 {
                checked[transmit as usize] += 1;
            }
        }
    }
    assert!(checked[0] > 10_000 && checked[1] > 5_000, "{checked:?}");
}

/// Cycles' base weighting breaks reciprocity only through the base: with
/// the base black the plastic (its GGX layer alone) is reciprocal, and with
/// a base c the swap changes f by c/π·s·(Ê(cos θo) − Ê(cos θi)), which is
/// not zero (so the default BRDF is the non-reciprocal one the integrators
/// must evaluate with ωo toward the eye).
#[test]
fn cycles_layering_is_reciprocal_but_for_its_base_weight() {
    let mut s = Stream::from_keys(&[43]);
    let c = Rgb::new(0.5, 0.7, 0.2);
    let (with, layer) = (pbr(plastic(c, 0.3)), pbr(plastic(Rgb::BLACK, 0.3)));
    let mut largest = 0.0f32;
    for _ in 0..5_000 {
        let (wo, wi) = (sphere(&mut s), sphere(&mut s));
        if wo.z < 1e-2 || wi.z < 1e-2 {
            continue;
        }
        let f = |b: &Bsdf, a: Vec3A, w: Vec3A| b.eval_cos(a, w) * (1.0 / w.z);
        let (l_oi, l_io) = (f(&layer, wo, wi), f(&layer, wi, wo));
        assert!((l_oi.g - l_io.g).abs() <= 2e-3 * l_oi.g.max(l_io.g) + 1e-6, "layer: {l_oi:?} vs {l_io:?}");
        // The base's share: f(wo, wi) − layer = c/π·(1 − s·Ê(cos θo)).
        let base_o = (f(&with, wo, wi).g - l_oi.g) * std::f32::consts::PI / c.g;
        let base_i = (f(&with, wi, wo).g - l_io.g) * std::f32::consts::PI / c.g;
        let e = |mu: f32| sweep_shading::layer_albedo::layer_albedo(0.04, mu, 0.3);
        assert!((base_o - (1.0 - e(wo.z))).abs() < 1e-4 && (base_i - (1.0 - e(wi.z))).abs() < 1e-4, "{base_o} {base_i}");
        largest = largest.max((base_o - base_i).abs());
    }
    assert!(largest > 0.1, "grazing pairs differ by far more than the noise of f32: {largest}");
}

/// Mean sample weight (the directional albedo, delta lobes included) and
/// its standard error.
fn albedo_by_sampling(b: &Bsdf, wo: Vec3A, mode: Mode, n: usize, seed: u64) -> (f64, f64) {
    let mut s = Stream::from_keys(&[42, seed]);
    let (mut sum, mut sum2) = (0.0f64, 0.0f64);
    for _ in 0..n {
        let w = b
            .sample(wo, s.next_f32(), s.next_2d(), mode)
            .map_or(0.0, |x| x.weight.max_component() as f64);
        sum += w;
        sum2 += w * w;
    }
    let m = sum / n as f64;
    (m, ((sum2 / n as f64 - m * m).max(0.0) / n as f64).sqrt())
}

/// ∫ eval_cos dω by the harness's adaptive quadrature over a sphere
/// focused on `axis` (independent of the sampler).
fn albedo_by_quadrature(b: &Bsdf, wo: Vec3A, axis: Vec3A, scale: f64) -> f64 {
    use sweep_sampling::chi2::Domain;
    let d = SphereDomain::focused(axis, scale);
    let mut f = |u: [f64; 2]| {
        let (w, j) = d.from_unit(u);
        b.eval_cos(wo, w).max_component() as f64 * j
    };
    let (n, m) = (16, 32);
    let mut total = 0.0;
    for i in 0..n {
        for k in 0..m {
            let lo = [i as f64 / n as f64, k as f64 / m as f64];
            let hi = [(i + 1) as f64 / n as f64, (k + 1) as f64 / m as f64];
            total += quadrature::integrate(
                &mut f,
                lo,
                hi,
                Quadrature {
                    min_depth: 1,
                    max_depth: 6,
                },
                &|e| 1e-6 + 1e-4 * e.abs(),
            )
            .0;
        }
    }
    total
}

#[test]
fn white_furnace_energy_bounds() {
    // Single scattering: albedo ≤ 1, within 4 standard errors.
    let n = 200_000;
    for r in [0.0f32, 0.05, 0.3, 0.6, 1.0] {
        for a in [0.0f32, 60.0, 85.0] {
            let wo = dir(a, true);
            let cases = [
                ("white metal", pbr(metal(Rgb::WHITE, r)), Mode::Radiance),
                ("white plastic", pbr(plastic(Rgb::WHITE, r)), Mode::Radiance),
                ("white reciprocal plastic", pbr(Pbr { layering: Layering::Reciprocal, ..plastic(Rgb::WHITE, r) }), Mode::Radiance),
                // Energy (flux) is what the importance-mode weight carries:
                // radiance transmitted into glass is scaled by η², flux is not.
                ("clear glass", pbr(glass(r, 1.5, false)), Mode::Importance),
                ("thin glass", pbr(glass(r, 1.5, true)), Mode::Importance),
            ];
            for (name, b, mode) in cases {
                let (m, se) =
                    albedo_by_sampling(&b, wo, mode, n, (r.to_bits() as u64) << 8 | a as u64);
                // Cycles' base weight 1 − Ê reads Ê from a table accurate
                // to 2e-3 (layer_albedo.rs): a nearly lossless layer (small
                // r) may then exceed 1 by up to that much.
                let table = if name == "white plastic" { 2e-3 } else { 0.0 };
                assert!(
                    m <= 1.0 + 4.0 * se + 1e-6 + table,
                    "{name} r {r} θ {a}: albedo {m} ± {se}"
                );
                if r == 0.0 {
                    // Delta lobes: the metal reflects F(cos θ) ≤ 1, glass all of it.
                    if name.contains("glass") {
                        assert!((m - 1.0).abs() < 1e-5, "{name} θ {a}: {m}");
                    }
                } else if r <= 0.05 && a == 0.0 {
                    // No multiple-scattering compensation, but at α = 0.0025
                    // the single-scattering loss is ≪ 1e-3.
                    if name == "white metal" || name == "clear glass" {
                        assert!(m > 1.0 - 1e-3 - 4.0 * se, "{name} r {r}: {m} ± {se}");
                    }
                }
                if r == 1.0 && a == 0.0 && name == "white metal" {
                    // α = 1: D = 1/π, Λ(ωo) = 0, G₂ = 2μ/(1 + μ), so
                    // E = ∫ G₂/(4π) dω = ∫₀¹ μ/(1 + μ) dμ = 1 − ln 2.
                    let want = 1.0 - std::f64::consts::LN_2;
                    assert!(
                        (m - want).abs() < 4.0 * se,
                        "white metal α = 1: {m} ± {se} vs 1 − ln 2 = {want}"
                    );
                }
                if a == 0.0 || a == 60.0 {
                    eprintln!("furnace {name} roughness {r} θ {a}: {m:.4} ± {se:.4}");
                }
            }
        }
    }
}

/// Ê(μo) = F₀ + (1 − F₀)·S by Monte Carlo of the layer itself, with
/// cosine-distributed ωi (independent of the table and of the visible-
/// normal sampler): S = E[(1 − ωo·h)⁵ D_ωo(h) / (4 ωo·h) / p(ωi)]. Returns
/// (Ê, its standard error).
fn layer_estimate_by_monte_carlo(f0: f64, wo: Vec3A, roughness: f32, n: usize, seed: u64) -> (f64, f64) {
    let ggx = sweep_shading::microfacet::Ggx::from_roughness(roughness);
    let mut s = Stream::from_keys(&[44, seed]);
    let (mut sum, mut sum2) = (0.0f64, 0.0f64);
    for _ in 0..n {
        let wi = sweep_sampling::warp::cosine_hemisphere(s.next_2d());
        let h = (wo + wi).normalize();
        let c = wo.dot(h);
        let p = sweep_sampling::warp::cosine_hemisphere_pdf(wi.z);
        let v = if c > 0.0 && p > 0.0 { ((1.0 - c).powi(5) * ggx.d_visible(wo, h) / (4.0 * c) / p) as f64 } else { 0.0 };
        sum += v;
        sum2 += v * v;
    }
    let m = sum / n as f64;
    let se = ((sum2 / n as f64 - m * m).max(0.0) / n as f64).sqrt();
    (f0 + (1.0 - f0) * m, (1.0 - f0) * se)
}

/// Furnace of Cycles' layering: a white plastic reflects its layer's
/// single-scattering albedo (the same plastic with a black base) plus a
/// base of albedo exactly 1 − Ê(cos θo), Ê the layer's albedo estimate,
/// here by Monte Carlo of the layer (not the table the BRDF reads).
/// All three by independent Monte Carlo; tolerance 4 combined standard
/// errors plus the table's stated accuracy (2e-3, layer_albedo.rs).
/// Breaking the base weight (e.g. dropping the table's S) fails it.
#[test]
fn cycles_base_receives_one_minus_the_layer_albedo() {
    let n = 200_000;
    for (k, (r, a)) in [(0.3f32, 0.0f32), (0.5, 45.0), (0.5, 75.0), (0.8, 60.0), (0.5, 85.0)].into_iter().enumerate() {
        let wo = dir(a, true);
        let (white, se_w) = albedo_by_sampling(&pbr(plastic(Rgb::WHITE, r)), wo, Mode::Radiance, n, 900 + k as u64);
        let (layer, se_l) = albedo_by_sampling(&pbr(plastic(Rgb::BLACK, r)), wo, Mode::Radiance, n, 950 + k as u64);
        let (e, se_e) = layer_estimate_by_monte_carlo(0.04, wo, r, 4 * n, k as u64);
        let se = (se_w * se_w + se_l * se_l + se_e * se_e).sqrt();
        let (got, want) = (white - layer, 1.0 - e);
        eprintln!("r {r} θ {a}: base albedo {got:.4}, 1 − Ê {want:.4} ± {se:.4}; layer {layer:.4}");
        assert!((got - want).abs() < 4.0 * se + 2e-3, "r {r} θ {a}: base albedo {got} vs 1 − Ê = {want} (± {se})");
        assert!(white <= 1.0 + 4.0 * se_w, "r {r} θ {a}: {white}");
    }
}

#[test]
fn albedo_by_sampling_agrees_with_quadrature_of_eval() {
    for (p, r, a) in [
        (metal(Rgb::WHITE, 0.3), 0.3f32, 30.0f32),
        (metal(Rgb::WHITE, 1.0), 1.0, 70.0),
        (plastic(Rgb::splat(0.8), 0.5), 0.5, 45.0),
        (glass(0.5, 1.5, false), 0.5, 40.0),
    ] {
        let b = pbr(p);
        let wo = dir(a, true);
        let (m, se) = albedo_by_sampling(&b, wo, Mode::Radiance, 200_000, 7);
        let q = albedo_by_quadrature(&b, wo, mirror(wo), (2.0 * r * r) as f64);
        assert!(
            (m - q).abs() < 4.0 * se + 2e-3 * q,
            "{p:?} θ {a}: sampled {m} ± {se}, quadrature {q}"
        );
    }
}

#[test]
fn no_nan_or_negative_at_grazing_angles_and_tiny_roughness() {
    let mut s = Stream::from_keys(&[43]);
    let ns = Vec3A::new(0.05, 0.0, 1.0).normalize();
    for r in [0.0f32, 1e-3, 0.02, 0.032, 0.05, 0.5, 1.0] {
        for p in [
            metal(Rgb::WHITE, r),
            plastic(Rgb::splat(0.7), r),
            glass(r, 1.5, false),
            glass(r, 1.5, true),
            glass(r, 1.0, false),
            // KHR_materials_ior 0: F₀ = 1 (the specular-glossiness conversion).
            Pbr {
                ior: 0.0,
                ..plastic(Rgb::splat(0.7), r)
            },
            Pbr {
                metallic: 0.3,
                transmission: 0.6,
                ..glass(r, 1.33, false)
            },
        ] {
            for b in [pbr(p), Bsdf::new(&MaterialKind::Pbr(p), ns, Vec3A::Z)] {
                for i in 0..400 {
                    let z = (i as f32 / 400.0 - 0.5) * 2e-3;
                    let wo = Vec3A::new(1.0, 0.0, z).normalize();
                    if let Some(smp) = b.sample(wo, s.next_f32(), s.next_2d(), Mode::Radiance) {
                        assert!(
                            smp.weight.is_valid_radiance()
                                && smp.wi.is_finite()
                                && smp.pdf.is_finite()
                                && smp.pdf > 0.0,
                            "{p:?} {wo}: {smp:?}"
                        );
                        let f = b.eval_cos(wo, smp.wi);
                        assert!(f.is_valid_radiance(), "{p:?}: {f:?}");
                        assert!(b.pdf(wo, smp.wi).is_finite() && b.pdf(wo, smp.wi) >= 0.0);
                    }
                    let wi = sphere(&mut s);
                    assert!(
                        b.eval_cos(wo, wi).is_valid_radiance()
                            && b.pdf(wo, wi).is_finite()
                            && b.pdf(wo, wi) >= 0.0
                    );
                }
            }
        }
    }
}

#[test]
fn roughness_zero_is_the_delta_lobes() {
    let wo = dir(60.0, true);
    // Metal: a mirror weighted by Schlick's F(cos θo), every sample delta.
    let f0 = Rgb::new(0.9, 0.5, 0.2);
    for r in [0.0f32, 0.02] {
        let b = pbr(metal(f0, r));
        assert!(b.is_delta());
        let smp = b.sample(wo, 0.3, [0.2, 0.9], Mode::Radiance).unwrap();
        let k = (1.0 - wo.z).powi(5);
        assert!(smp.delta && smp.lobe == Lobe::Reflect && (smp.wi - mirror(wo)).length() < 1e-5);
        assert!((smp.weight.g - (0.5 + 0.5 * k)).abs() < 1e-5);
        assert!(b.eval_cos(wo, mirror(wo)).is_black() && b.pdf(wo, mirror(wo)) == 0.0);
    }
    // Glass: the lobe choice frequencies are the exact Fresnel factor, the
    // directions Snell's, from both sides.
    for up in [true, false] {
        let b = pbr(glass(0.0, 1.5, false));
        let wo = dir(if up { 50.0 } else { 30.0 }, up);
        let e = if up { 1.5 } else { 1.0 / 1.5 };
        let fr = fr_dielectric(wo.z.abs(), e) as f64;
        chi2_discrete(
            "smooth glass lobes",
            &[fr, 1.0 - fr],
            100_000,
            up as u64,
            TESTS,
            |s| {
                let smp = b.sample(wo, s.next_f32(), s.next_2d(), Mode::Radiance)?;
                assert!(smp.delta);
                Some(if smp.lobe == Lobe::Reflect { 0 } else { 1 })
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let t = b.sample(wo, 0.999, [0.5; 2], Mode::Radiance).unwrap();
        let sin_i = (1.0 - wo.z * wo.z).sqrt();
        let sin_t = (1.0 - t.wi.z * t.wi.z).sqrt();
        assert!((sin_i - e * sin_t).abs() < 1e-5 && t.wi.z * wo.z < 0.0);
    }
    // Plastic: the delta mirror is chosen with the probability its pdf
    // reports; the rest is the diffuse lobe (checked by χ² in its pdf).
    let b = pbr(plastic(Rgb::splat(0.5), 0.0));
    assert!(!b.is_delta());
    let (_, rho, p) = b.follow(wo, Lobe::Reflect, Mode::Radiance).unwrap();
    let f = 0.04 + 0.96 * (1.0 - wo.z).powi(5);
    assert!((rho.r - f).abs() < 1e-5);
    chi2_discrete(
        "smooth plastic lobes",
        &[p as f64, 1.0 - p as f64],
        100_000,
        9,
        TESTS,
        |s| {
            let smp = b.sample(wo, s.next_f32(), s.next_2d(), Mode::Radiance)?;
            Some(if smp.delta { 0 } else { 1 })
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    chi2("smooth plastic diffuse", &b, wo, Vec3A::Z, 1.0, |_| true);
}

#[test]
fn ior_one_is_the_identity_direction() {
    for r in [0.0f32, 0.5, 1.0] {
        for thin in [false, true] {
            let b = pbr(Pbr {
                base_color: Rgb::new(0.9, 0.8, 0.7),
                ..glass(r, 1.0, thin)
            });
            assert!(b.is_delta());
            for up in [true, false] {
                let wo = dir(37.0, up);
                let smp = b.sample(wo, 0.1, [0.3, 0.6], Mode::Radiance).unwrap();
                assert!(smp.delta && smp.lobe == Lobe::Transmit && (smp.wi + wo).length() < 1e-6);
                assert!((smp.weight.g - 0.8).abs() < 1e-6);
            }
        }
    }
    // Close to 1 the rough lobe narrows onto −ωo (the spread of the refracted
    // directions scales with η − 1).
    let b = pbr(glass(0.5, 1.001, false));
    let wo = dir(30.0, true);
    let mut s = Stream::from_keys(&[44]);
    for _ in 0..1000 {
        if let Some(smp) = b.sample(wo, s.next_f32(), s.next_2d(), Mode::Radiance)
            && smp.lobe == Lobe::Transmit
        {
            assert!(smp.wi.dot(-wo) > 0.999, "{smp:?}");
        }
    }
}

/// A shading normal tilted off the geometric one: samples that would cross
/// the geometric surface are refused and pdf() is 0 there, consistently.
#[test]
fn tilted_shading_normal_keeps_sampling_and_pdf_consistent() {
    let ns = Vec3A::new(0.35, 0.1, 0.93).normalize();
    for p in [
        metal(Rgb::splat(0.9), 0.5),
        plastic(Rgb::splat(0.6), 0.4),
        glass(0.5, 1.5, false),
    ] {
        let b = Bsdf::new(&MaterialKind::Pbr(p), ns, Vec3A::Z);
        let wo = dir(70.0, true);
        chi2(&format!("tilted ns {p:?} up"), &b, wo, Vec3A::Z, 1.0, |w| {
            w.z > 0.0
        });
        if p.transmission > 0.0 {
            chi2(
                &format!("tilted ns {p:?} down"),
                &b,
                wo,
                -Vec3A::Z,
                1.0,
                |w| w.z < 0.0,
            );
        }
    }
}
