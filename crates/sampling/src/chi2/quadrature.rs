//! Adaptive 2-D quadrature over a rectangle of the unit square: 4×4-point
//! Gauss–Legendre on the rectangle against the sum over its four quarters,
//! subdividing where they disagree (a pdf has kinks and cliffs — the
//! horizon, a lobe's peak, a triangle's edge — that a fixed rule misses).

/// 4-point Gauss–Legendre nodes and weights on [−1, 1] (A&S table 25.4).
const NODES: [f64; 4] = [
    -0.861_136_311_594_052_6,
    -0.339_981_043_584_856_3,
    0.339_981_043_584_856_3,
    0.861_136_311_594_052_6,
];
const WEIGHTS: [f64; 4] = [
    0.347_854_845_137_453_9,
    0.652_145_154_862_546_1,
    0.652_145_154_862_546_1,
    0.347_854_845_137_453_9,
];

fn gauss(f: &mut dyn FnMut([f64; 2]) -> f64, lo: [f64; 2], hi: [f64; 2]) -> f64 {
    let (hx, hy) = (0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1]));
    let (cx, cy) = (0.5 * (hi[0] + lo[0]), 0.5 * (hi[1] + lo[1]));
    let mut sum = 0.0;
    for (i, &xi) in NODES.iter().enumerate() {
        for (j, &yj) in NODES.iter().enumerate() {
            sum += WEIGHTS[i] * WEIGHTS[j] * f([cx + hx * xi, cy + hy * yj]);
        }
    }
    sum * hx * hy
}

fn quarters(lo: [f64; 2], hi: [f64; 2]) -> [([f64; 2], [f64; 2]); 4] {
    let m = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    [
        (lo, m),
        ([m[0], lo[1]], [hi[0], m[1]]),
        ([lo[0], m[1]], [m[0], hi[1]]),
        (m, hi),
    ]
}

/// Settings of [`integrate`].
#[derive(Clone, Copy, Debug)]
pub struct Quadrature {
    /// Subdivisions applied unconditionally first (a peak narrower than the
    /// rectangle may fall between all nodes of the first estimate).
    pub min_depth: u32,
    /// Deepest subdivision; rectangles still unconverged there are accepted
    /// and counted.
    pub max_depth: u32,
}

impl Default for Quadrature {
    fn default() -> Self {
        Quadrature {
            min_depth: 1,
            max_depth: 8,
        }
    }
}

/// ∫ f over [lo, hi) and the number of sub-rectangles that stopped at the
/// depth limit. `tol(estimate)` is the absolute error allowed for the whole
/// rectangle given its current estimate; children get a quarter each.
pub fn integrate(
    f: &mut dyn FnMut([f64; 2]) -> f64,
    lo: [f64; 2],
    hi: [f64; 2],
    q: Quadrature,
    tol: &dyn Fn(f64) -> f64,
) -> (f64, u32) {
    let whole = gauss(f, lo, hi);
    recurse(f, lo, hi, whole, 0, q, tol, 1.0)
}

#[allow(clippy::too_many_arguments)]
fn recurse(
    f: &mut dyn FnMut([f64; 2]) -> f64,
    lo: [f64; 2],
    hi: [f64; 2],
    whole: f64,
    depth: u32,
    q: Quadrature,
    tol: &dyn Fn(f64) -> f64,
    share: f64,
) -> (f64, u32) {
    let parts = quarters(lo, hi);
    let est: Vec<f64> = parts.iter().map(|&(a, b)| gauss(f, a, b)).collect();
    let fine: f64 = est.iter().sum();
    let converged = depth >= q.min_depth && (fine - whole).abs() <= tol(fine) * share;
    if converged {
        return (fine, 0);
    }
    if depth + 1 >= q.max_depth {
        return (fine, 1);
    }
    let mut sum = 0.0;
    let mut unconverged = 0;
    for (k, &(a, b)) in parts.iter().enumerate() {
        let (v, u) = recurse(f, a, b, est[k], depth + 1, q, tol, share * 0.25);
        sum += v;
        unconverged += u;
    }
    (sum, unconverged)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_a_cliff_and_a_narrow_peak() {
        // Indicator of the disk r < 0.3 about (0.5, 0.5): π·0.09.
        let mut disk = |u: [f64; 2]| {
            if (u[0] - 0.5).powi(2) + (u[1] - 0.5).powi(2) < 0.09 {
                1.0
            } else {
                0.0
            }
        };
        let q = Quadrature {
            min_depth: 1,
            max_depth: 10,
        };
        let (v, _) = integrate(&mut disk, [0.0; 2], [1.0; 2], q, &|_| 1e-6);
        assert!((v - std::f64::consts::PI * 0.09).abs() < 1e-4, "{v}");
        // A Lorentzian-like bump of width 1e-3 at an off-node point:
        // ∫∫ w²/(π²((x−a)²+w²)((y−b)²+w²)) over ℝ² = 1 (tails outside the
        // square ≈ 4w/π·… ≈ 1.3e-3 each axis).
        let (a, b, w) = (0.377, 0.611, 1e-3);
        let mut bump = |u: [f64; 2]| {
            w * w
                / (std::f64::consts::PI.powi(2)
                    * ((u[0] - a).powi(2) + w * w)
                    * ((u[1] - b).powi(2) + w * w))
        };
        let (v, _) = integrate(
            &mut bump,
            [0.0; 2],
            [1.0; 2],
            Quadrature {
                min_depth: 3,
                max_depth: 12,
            },
            &|_| 1e-7,
        );
        let axis = |c: f64| {
            ((1.0 - c) / w).atan() / std::f64::consts::PI + (c / w).atan() / std::f64::consts::PI
        };
        let exact = axis(a) * axis(b);
        assert!((v - exact).abs() < 1e-5, "{v} vs {exact}");
    }
}
