//! The harness against samplers whose distributions are known exactly: it
//! must accept them and reject small, specific departures.

use super::*;
use crate::warp;
use glam::Vec3A;
use std::f64::consts::PI;

fn cosine_draw(s: &mut Stream) -> Option<Draw<Vec3A>> {
    let w = warp::cosine_hemisphere(s.next_2d());
    let pdf = warp::cosine_hemisphere_pdf(w.z) as f64;
    (pdf > 0.0).then(|| Draw::new(w, pdf))
}
fn cosine_pdf(w: &Vec3A) -> f64 {
    (w.z.max(0.0) as f64) / PI
}

#[test]
fn accepts_the_cosine_warp_on_plain_and_focused_grids() {
    let r = Chi2Test::new("cosine", SphereDomain::uniform())
        .tests(2)
        .assert(cosine_draw, cosine_pdf);
    assert!((r.pdf_mass - 1.0).abs() < 1e-4, "{r:?}");
    let tilted = SphereDomain::focused(Vec3A::new(0.5, 0.0, 0.8).normalize(), 0.4);
    Chi2Test::new("cosine focused", tilted)
        .tests(2)
        .seed(2)
        .assert(cosine_draw, cosine_pdf);
}

#[test]
fn rejects_a_two_percent_distortion() {
    // cos θ ← cos θ^1.02: a 2% change of the exponent, sampled with a pdf
    // that still claims the cosine law (consistent pointwise by construction).
    let draw = |s: &mut Stream| {
        let w = warp::cosine_hemisphere(s.next_2d());
        let z = w.z.powf(1.02);
        let r = (1.0 - z * z).max(0.0).sqrt() / (w.x * w.x + w.y * w.y).sqrt().max(1e-12);
        let w = Vec3A::new(w.x * r, w.y * r, z);
        (z > 0.0).then(|| Draw::new(w, cosine_pdf(&w)))
    };
    let e = Chi2Test::new("distorted", SphereDomain::uniform())
        .samples(1_000_000)
        .run(draw, cosine_pdf);
    assert!(matches!(e, Err(Chi2Failure::Rejected { .. })), "{e:?}");
}

#[test]
fn rejects_pointwise_pdf_and_weight_errors() {
    let wrong = |s: &mut Stream| {
        cosine_draw(s).map(|d| Draw {
            pdf: d.pdf * 1.01,
            ..d
        })
    };
    assert!(matches!(
        Chi2Test::new("pdf", SphereDomain::uniform())
            .samples(1000)
            .run(wrong, cosine_pdf),
        Err(Chi2Failure::PdfMismatch { .. })
    ));
    let weighted = |s: &mut Stream| {
        cosine_draw(s).map(|d| d.with_weight([1.0; 3], [d.pdf, d.pdf, d.pdf * 0.99]))
    };
    let e = Chi2Test::new("weight", SphereDomain::uniform())
        .samples(1000)
        .run(weighted, cosine_pdf);
    assert!(
        matches!(e, Err(Chi2Failure::WeightMismatch { .. })),
        "{e:?}"
    );
}

#[test]
fn refused_samples_must_match_the_missing_pdf_mass() {
    // Refuse 10% of the draws: the full cosine pdf now over-claims mass…
    let refusing = |s: &mut Stream| {
        if s.next_f32() < 0.1 {
            None
        } else {
            cosine_draw(s).map(|d| Draw {
                pdf: 0.9 * d.pdf,
                ..d
            })
        }
    };
    let e = Chi2Test::new("refuse", SphereDomain::uniform()).run(refusing, cosine_pdf);
    assert!(e.is_err());
    // …and 0.9× it is right (the extra cell expects 10%).
    let r = Chi2Test::new("refuse ok", SphereDomain::uniform())
        .run(refusing, |w| 0.9 * cosine_pdf(w))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!((r.lost.1 / 400_000.0 - 0.1).abs() < 1e-3);
    // A pdf of mass 1.05 is refused outright.
    let e = Chi2Test::new("mass", SphereDomain::uniform())
        .samples(1000)
        .run(cosine_draw, |w| 1.05 * cosine_pdf(w));
    assert!(matches!(
        e,
        Err(Chi2Failure::PdfMismatch { .. }) | Err(Chi2Failure::MassAboveOne { .. })
    ));
}

#[test]
fn one_dimensional_and_discrete() {
    // x = √u has density 2x on [0, 1).
    let t = Chi2Test::new("sqrt", IntervalDomain { lo: 0.0, hi: 1.0 })
        .res(40, 1)
        .samples(200_000);
    t.assert(
        |s| {
            let x = (s.next_f64()).sqrt();
            Some(Draw::new(x, 2.0 * x))
        },
        |&x| 2.0 * x,
    );
    let e = t.run(
        |s| {
            let x = s.next_f64().powf(0.49);
            Some(Draw::new(x, 2.0 * x))
        },
        |&x| 2.0 * x,
    );
    assert!(matches!(e, Err(Chi2Failure::Rejected { .. })));
    let pmf = [0.5, 0.25, 0.125, 0.0625, 0.0625 - 1e-4];
    let pick = |u: f32, p: &[f64]| {
        let mut acc = 0.0;
        p.iter().position(|&q| {
            acc += q;
            (u as f64) < acc
        })
    };
    chi2_discrete("pmf", &pmf, 100_000, 3, 1, |s| pick(s.next_f32(), &pmf))
        .unwrap_or_else(|e| panic!("{e}"));
    let skewed = [0.49, 0.26, 0.125, 0.0625, 0.0625];
    assert!(
        chi2_discrete("skewed", &pmf, 100_000, 3, 1, |s| pick(
            s.next_f32(),
            &skewed
        ))
        .is_err()
    );
}

#[test]
fn pooling_and_sidak() {
    // Four cells of expectation 2 pool into two of 4 → then 8 ≥ 5: one pool of 8.
    let (stat, used) = pearson(
        &[(10.0, 10.0), (2.0, 2.0), (2.0, 2.0), (3.0, 2.0), (1.0, 2.0)],
        5.0,
    );
    assert_eq!(used, 2);
    assert!(stat.abs() < 1e-12);
    assert!((sidak(0.01, 1) - 0.01).abs() < 1e-15);
    // m tests at α₁ each: P(no failure) = (1 − α₁)^m = 1 − α.
    assert!(((1.0 - sidak(0.01, 40)).powi(40) - 0.99).abs() < 1e-12);
}
