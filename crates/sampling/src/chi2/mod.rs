//! One χ² goodness-of-fit harness for every sampler (the design of
//! Mitsuba 3's `chi2.py`, reimplemented): a histogram of the sampler's
//! points over a [`Domain`], the expected count of each cell from
//! integrating the pdf the code claims over the cell (adaptive quadrature,
//! [`quadrature`]), cells of small expected count pooled until each holds at
//! least `min_expected` (Pearson's approximation needs ~5), Pearson's
//! statistic and its p-value from the χ² distribution ([`gamma`]), and a
//! significance level corrected for the number of tests a suite runs
//! (Šidák: α₁ = 1 − (1 − α)^{1/m}, so the suite as a whole fails by chance
//! with probability α).
//!
//! Beyond the histogram, every sample is checked pointwise: the pdf the
//! sampler reports must equal the pdf function at that point, and an
//! optional sample weight must equal value / pdf (for a BSDF: f·cos/pdf).
//! Samples the sampler refuses (None) or that fall outside the domain form
//! one extra cell whose expected count is n·(1 − ∫pdf): a pdf that claims
//! more or less mass than the sampler produces fails too. That also tests
//! the selection probability of a delta lobe whose samples a test leaves out.

pub mod domain;
pub mod gamma;
pub mod quadrature;

pub use domain::{Domain, IntervalDomain, RectDomain, SphereDomain};
pub use quadrature::Quadrature;

use crate::Stream;
use std::fmt;

/// One draw of a sampler under test.
#[derive(Clone, Copy, Debug)]
pub struct Draw<P> {
    /// Where the sample landed.
    pub point: P,
    /// The density the sampler claims for `point` (in the domain's measure).
    pub pdf: f64,
    /// (weight, value): the sample's weight must equal value / pdf, channel
    /// by channel (a BSDF sample's f·cos/pdf against eval_cos).
    pub weight: Option<([f64; 3], [f64; 3])>,
}

impl<P> Draw<P> {
    /// A draw at `point` claiming density `pdf`, without a weight check.
    pub fn new(point: P, pdf: f64) -> Self {
        Draw {
            point,
            pdf,
            weight: None,
        }
    }
    /// Also check that `weight` equals `value / pdf` channel by channel.
    pub fn with_weight(mut self, weight: [f64; 3], value: [f64; 3]) -> Self {
        self.weight = Some((weight, value));
        self
    }
}

/// What a passing test measured.
#[derive(Clone, Debug)]
pub struct Chi2Report {
    /// Pearson's χ² over the pooled cells.
    pub statistic: f64,
    /// Degrees of freedom (pooled cells − 1).
    pub dof: usize,
    /// P(χ²_dof ≥ statistic).
    pub p_value: f64,
    /// Šidák-corrected significance level the p-value was compared with.
    pub threshold: f64,
    /// ∫ pdf over the domain by the quadrature.
    pub pdf_mass: f64,
    /// Quadrature sub-rectangles that stopped at the depth limit.
    pub unconverged_cells: u32,
    /// Samples refused or outside the domain: observed, expected.
    pub lost: (f64, f64),
}

/// Why a test failed (its Display is the failure message).
#[derive(Clone, Debug)]
pub enum Chi2Failure {
    /// The sampler's pdf disagrees with the pdf function at a point.
    PdfMismatch {
        /// The test's name.
        test: String,
        /// Samples that disagree beyond the tolerance.
        count: usize,
        /// The worst one, described.
        example: String,
    },
    /// A weight is not value / pdf.
    WeightMismatch {
        /// The test's name.
        test: String,
        /// Samples whose weight disagrees beyond the tolerance.
        count: usize,
        /// The worst one, described.
        example: String,
    },
    /// A non-finite or non-positive claimed pdf, or a non-finite pdf value.
    BadPdf {
        /// The test's name.
        test: String,
        /// The first bad value, described.
        example: String,
    },
    /// The pdf integrates to more than one.
    MassAboveOne {
        /// The test's name.
        test: String,
        /// ∫ pdf over the domain.
        mass: f64,
    },
    /// The histogram does not fit.
    Rejected {
        /// The test's name.
        test: String,
        /// What was measured.
        report: Chi2Report,
        /// Samples drawn.
        samples: usize,
        /// The cells contributing most to χ², described.
        worst: Vec<String>,
    },
}

impl fmt::Display for Chi2Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Chi2Failure::PdfMismatch {
                test,
                count,
                example,
            } => {
                write!(
                    f,
                    "chi2 '{test}': {count} samples whose claimed pdf differs from pdf(), e.g. {example}"
                )
            }
            Chi2Failure::WeightMismatch {
                test,
                count,
                example,
            } => {
                write!(
                    f,
                    "chi2 '{test}': {count} samples whose weight is not value/pdf, e.g. {example}"
                )
            }
            Chi2Failure::BadPdf { test, example } => {
                write!(f, "chi2 '{test}': invalid pdf: {example}")
            }
            Chi2Failure::MassAboveOne { test, mass } => {
                write!(f, "chi2 '{test}': the pdf integrates to {mass} > 1")
            }
            Chi2Failure::Rejected {
                test,
                report: r,
                samples,
                worst,
            } => write!(
                f,
                "chi2 '{test}' rejected: χ² = {:.2} with {} dof, p = {:.3e} < {:.3e}; {samples} samples, \
                 pdf mass {:.6}, lost observed {} expected {:.1}, {} quadrature leaves at the depth limit; worst cells: {}",
                r.statistic,
                r.dof,
                r.p_value,
                r.threshold,
                r.pdf_mass,
                r.lost.0,
                r.lost.1,
                r.unconverged_cells,
                worst.join("; ")
            ),
        }
    }
}

impl std::error::Error for Chi2Failure {}

/// Šidák-corrected per-test level for `tests` tests at suite level `alpha`.
pub fn sidak(alpha: f64, tests: usize) -> f64 {
    1.0 - (1.0 - alpha).powf(1.0 / tests.max(1) as f64)
}

/// Pool cells of expected count below `min_expected` (smallest first) until
/// each pool reaches it; a remainder joins the last pool (or the smallest
/// regular cell). Returns Pearson's statistic and the number of cells used.
pub fn pearson(cells: &[(f64, f64)], min_expected: f64) -> (f64, usize) {
    let mut big: Vec<(f64, f64)> = cells
        .iter()
        .copied()
        .filter(|c| c.1 >= min_expected)
        .collect();
    let mut small: Vec<(f64, f64)> = cells
        .iter()
        .copied()
        .filter(|c| c.1 < min_expected)
        .collect();
    small.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut pool = (0.0, 0.0);
    for c in small {
        pool = (pool.0 + c.0, pool.1 + c.1);
        if pool.1 >= min_expected {
            big.push(pool);
            pool = (0.0, 0.0);
        }
    }
    if pool.0 > 0.0 || pool.1 > 0.0 {
        // Join the smallest cell so far: a remainder never stands alone.
        match big.iter_mut().min_by(|a, b| a.1.total_cmp(&b.1)) {
            Some(c) => *c = (c.0 + pool.0, c.1 + pool.1),
            None => big.push(pool),
        }
    }
    let stat = big
        .iter()
        .map(|&(o, e)| {
            if e > 0.0 {
                (o - e) * (o - e) / e
            } else if o > 0.0 {
                f64::INFINITY
            } else {
                0.0
            }
        })
        .sum();
    (stat, big.len())
}

/// A χ² test of a continuous sampler over a domain.
#[derive(Clone, Debug)]
pub struct Chi2Test<D> {
    /// Named in every failure message.
    pub name: String,
    /// Where the sampler's points live, and their measure.
    pub domain: D,
    /// Cells along the two unit coordinates ([n, 1] for a 1-D test).
    pub res: [usize; 2],
    /// Samples drawn.
    pub samples: usize,
    /// Seed of the stream handed to the sampler.
    pub seed: u64,
    /// Cells expecting fewer samples than this are pooled (χ² needs ≳ 5).
    pub min_expected: f64,
    /// Suite-level significance and the number of tests in the suite.
    pub alpha: f64,
    /// Tests in the suite (the Šidák correction divides `alpha` among them).
    pub tests: usize,
    /// How each cell's expected count is integrated from the pdf.
    pub quadrature: Quadrature,
    /// Relative tolerance of the pointwise pdf and weight checks. f32 code
    /// that recomputes a half vector from ωi loses digits where the
    /// generalised half vector's denominator ωo·h + η ωi·h cancels, so a
    /// fraction `mismatch_fraction` of the samples may exceed `rel_tol`,
    /// none may exceed 25·`rel_tol`.
    pub rel_tol: f64,
    /// Fraction of samples allowed beyond `rel_tol` (see `rel_tol`).
    pub mismatch_fraction: f64,
}

impl<D: Domain> Chi2Test<D> {
    /// A test named `name` over `domain` with the default resolution,
    /// sample count, seed and tolerances.
    pub fn new(name: impl Into<String>, domain: D) -> Self {
        Chi2Test {
            name: name.into(),
            domain,
            res: [32, 64],
            samples: 400_000,
            seed: 1,
            min_expected: 5.0,
            alpha: 0.01,
            tests: 1,
            quadrature: Quadrature::default(),
            rel_tol: 2e-3,
            mismatch_fraction: 1e-4,
        }
    }
    /// Histogram cells along the two unit coordinates.
    pub fn res(mut self, nx: usize, ny: usize) -> Self {
        self.res = [nx.max(1), ny.max(1)];
        self
    }
    /// Number of samples to draw.
    pub fn samples(mut self, n: usize) -> Self {
        self.samples = n;
        self
    }
    /// Seed of the sampler's stream.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// Number of tests in the suite (for the Šidák correction).
    pub fn tests(mut self, m: usize) -> Self {
        self.tests = m;
        self
    }
    /// How expected counts are integrated.
    pub fn quadrature(mut self, q: Quadrature) -> Self {
        self.quadrature = q;
        self
    }

    /// Run the test; panics with the failure message (for `#[test]`s).
    pub fn assert<S, F>(&self, sampler: S, pdf: F) -> Chi2Report
    where
        S: FnMut(&mut Stream) -> Option<Draw<D::Point>>,
        F: Fn(&D::Point) -> f64,
    {
        self.run(sampler, pdf).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Run the test: pointwise pdf and weight checks, the pdf's mass, then
    /// the histogram against the integrated pdf.
    pub fn run<S, F>(&self, mut sampler: S, pdf: F) -> Result<Chi2Report, Chi2Failure>
    where
        S: FnMut(&mut Stream) -> Option<Draw<D::Point>>,
        F: Fn(&D::Point) -> f64,
    {
        let [nx, ny] = self.res;
        let n = self.samples;
        let mut hist = vec![0.0f64; nx * ny];
        let mut lost = 0.0f64;
        let (mut pdf_bad, mut w_bad, mut gross) = (0usize, 0usize, false);
        let (mut pdf_ex, mut w_ex) = (String::new(), String::new());
        let mut rng = Stream::from_keys(&[0x00c4_1295, self.seed]);
        let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= self.rel_tol * scale + 1e-30;
        for _ in 0..n {
            let Some(d) = sampler(&mut rng) else {
                lost += 1.0;
                continue;
            };
            if !(d.pdf.is_finite() && d.pdf > 0.0) {
                return Err(Chi2Failure::BadPdf {
                    test: self.name.clone(),
                    example: format!("claimed pdf {}", d.pdf),
                });
            }
            let Some(u) = self.domain.to_unit(&d.point) else {
                lost += 1.0;
                continue;
            };
            let p = pdf(&d.point);
            if !close(d.pdf, p, d.pdf.max(p)) {
                pdf_bad += 1;
                gross |= (d.pdf - p).abs() > 25.0 * self.rel_tol * d.pdf.max(p);
                if pdf_ex.is_empty() {
                    pdf_ex = format!("claimed {} vs pdf() {} at unit {:?}", d.pdf, p, u);
                }
            }
            if let Some((w, v)) = d.weight {
                let scale = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                if (0..3).any(|c| !close(w[c] * d.pdf, v[c], scale)) {
                    w_bad += 1;
                    gross |= (0..3).any(|c| (w[c] * d.pdf - v[c]).abs() > 25.0 * self.rel_tol * scale);
                    if w_ex.is_empty() {
                        w_ex = format!(
                            "weight {:?} · pdf {} vs value {:?} at unit {:?}",
                            w, d.pdf, v, u
                        );
                    }
                }
            }
            let i = ((u[0] * nx as f64) as usize).min(nx - 1);
            let j = ((u[1] * ny as f64) as usize).min(ny - 1);
            hist[i * ny + j] += 1.0;
        }
        let allowed = if gross { 0 } else { (self.mismatch_fraction * n as f64) as usize };
        if pdf_bad > allowed {
            return Err(Chi2Failure::PdfMismatch {
                test: self.name.clone(),
                count: pdf_bad,
                example: pdf_ex,
            });
        }
        if w_bad > allowed {
            return Err(Chi2Failure::WeightMismatch {
                test: self.name.clone(),
                count: w_bad,
                example: w_ex,
            });
        }

        // Expected counts. Allowed quadrature error per cell: 1/20 of the
        // cell's Poisson deviation √max(E, 1), so it changes the cell's χ²
        // term by at most ~(1/20)² = 0.0025 — over a few hundred pooled
        // cells ≪ the statistic's own deviation √(2·dof).
        let nf = n as f64;
        let tol = move |est: f64| 0.05 * (est * nf).max(1.0).sqrt() / nf;
        let mut expected = vec![0.0f64; nx * ny];
        let mut unconverged = 0;
        let mut nonfinite = None;
        for i in 0..nx {
            for j in 0..ny {
                let lo = [i as f64 / nx as f64, j as f64 / ny as f64];
                let hi = [(i + 1) as f64 / nx as f64, (j + 1) as f64 / ny as f64];
                let mut f = |u: [f64; 2]| {
                    let (p, jac) = self.domain.from_unit(u);
                    let v = pdf(&p) * jac;
                    if !v.is_finite() && nonfinite.is_none() {
                        nonfinite = Some(u);
                    }
                    if v.is_finite() { v } else { 0.0 }
                };
                let (v, u) = quadrature::integrate(&mut f, lo, hi, self.quadrature, &tol);
                expected[i * ny + j] = v * nf;
                unconverged += u;
            }
        }
        if let Some(u) = nonfinite {
            return Err(Chi2Failure::BadPdf {
                test: self.name.clone(),
                example: format!("non-finite pdf() at unit {u:?}"),
            });
        }
        let mass = expected.iter().sum::<f64>() / nf;
        // Quadrature error allowed above: ≤ 0.01 counts per cell in the
        // worst case, plus 1e-4 relative for the f32 pdf itself.
        if mass > 1.0 + 1e-4 + 0.01 * (nx * ny) as f64 / nf {
            return Err(Chi2Failure::MassAboveOne {
                test: self.name.clone(),
                mass,
            });
        }
        let lost_expected = (nf * (1.0 - mass)).max(0.0);
        let mut cells: Vec<(f64, f64)> =
            hist.iter().copied().zip(expected.iter().copied()).collect();
        cells.push((lost, lost_expected));
        let (stat, used) = pearson(&cells, self.min_expected);
        let dof = used.saturating_sub(1).max(1);
        let p_value = gamma::chi2_sf(stat, dof as f64);
        let threshold = sidak(self.alpha, self.tests);
        let report = Chi2Report {
            statistic: stat,
            dof,
            p_value,
            threshold,
            pdf_mass: mass,
            unconverged_cells: unconverged,
            lost: (lost, lost_expected),
        };
        if p_value >= threshold {
            return Ok(report);
        }
        let mut idx: Vec<usize> = (0..nx * ny).collect();
        let z = |k: usize| (hist[k] - expected[k]) / expected[k].max(1.0).sqrt();
        idx.sort_by(|&a, &b| z(b).abs().total_cmp(&z(a).abs()));
        let worst = idx
            .iter()
            .take(6)
            .map(|&k| {
                format!(
                    "cell ({}, {}) observed {} expected {:.1}",
                    k / ny,
                    k % ny,
                    hist[k],
                    expected[k]
                )
            })
            .collect();
        Err(Chi2Failure::Rejected {
            test: self.name.clone(),
            report,
            samples: n,
            worst,
        })
    }
}

/// χ² test of a discrete sampler against a pmf (indices ≥ pmf.len() and
/// refusals form the extra cell of expected mass 1 − Σ pmf).
pub fn chi2_discrete<S>(
    name: &str,
    pmf: &[f64],
    samples: usize,
    seed: u64,
    tests: usize,
    mut sampler: S,
) -> Result<Chi2Report, Chi2Failure>
where
    S: FnMut(&mut Stream) -> Option<usize>,
{
    let mut rng = Stream::from_keys(&[0x00d1_5c4e, seed]);
    let mut hist = vec![0.0f64; pmf.len() + 1];
    for _ in 0..samples {
        match sampler(&mut rng) {
            Some(i) if i < pmf.len() => hist[i] += 1.0,
            _ => hist[pmf.len()] += 1.0,
        }
    }
    let nf = samples as f64;
    let mass: f64 = pmf.iter().sum();
    if mass > 1.0 + 1e-9 {
        return Err(Chi2Failure::MassAboveOne {
            test: name.into(),
            mass,
        });
    }
    let mut cells: Vec<(f64, f64)> = pmf.iter().zip(&hist).map(|(&p, &o)| (o, p * nf)).collect();
    let lost_expected = (nf * (1.0 - mass)).max(0.0);
    cells.push((hist[pmf.len()], lost_expected));
    let (stat, used) = pearson(&cells, 5.0);
    let dof = used.saturating_sub(1).max(1);
    let p_value = gamma::chi2_sf(stat, dof as f64);
    let threshold = sidak(0.01, tests);
    let report = Chi2Report {
        statistic: stat,
        dof,
        p_value,
        threshold,
        pdf_mass: mass,
        unconverged_cells: 0,
        lost: (hist[pmf.len()], lost_expected),
    };
    if p_value >= threshold {
        return Ok(report);
    }
    let worst = cells
        .iter()
        .enumerate()
        .map(|(i, c)| format!("#{i} observed {} expected {:.1}", c.0, c.1))
        .take(12)
        .collect();
    Err(Chi2Failure::Rejected {
        test: name.into(),
        report,
        samples,
        worst,
    })
}

#[cfg(test)]
mod tests;
