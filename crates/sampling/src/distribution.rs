//! Piecewise-constant discrete distributions (light selection by power,
//! γ over pixels).

/// A discrete distribution over indices 0..n proportional to given weights.
#[derive(Clone, Debug, Default)]
pub struct Distribution1D {
    /// cdf[i] = Σ_{j<i} w_j / Σ w; cdf.len() = n + 1.
    cdf: Vec<f64>,
    pmf: Vec<f32>,
    total: f64,
}

impl Distribution1D {
    /// Non-finite or negative weights count as zero. An all-zero input gives
    /// an empty distribution (`sample` returns None) rather than 0/0.
    pub fn new(weights: &[f64]) -> Self {
        let clean: Vec<f64> = weights
            .iter()
            .map(|&w| if w.is_finite() && w > 0.0 { w } else { 0.0 })
            .collect();
        let total: f64 = clean.iter().sum();
        let mut cdf = Vec::with_capacity(clean.len() + 1);
        let mut acc = 0.0;
        cdf.push(0.0);
        for &w in &clean {
            acc += w;
            cdf.push(if total > 0.0 { acc / total } else { 0.0 });
        }
        let pmf = clean
            .iter()
            .map(|&w| if total > 0.0 { (w / total) as f32 } else { 0.0 })
            .collect();
        Distribution1D { cdf, pmf, total }
    }
    /// Number of indices (zero-weight ones included).
    pub fn len(&self) -> usize {
        self.pmf.len()
    }
    /// True when every weight is zero: nothing can be sampled.
    pub fn is_empty(&self) -> bool {
        self.total <= 0.0
    }
    /// Sum of the (cleaned) weights.
    pub fn total(&self) -> f64 {
        self.total
    }
    /// Probability of index `i` (0 outside the range).
    pub fn pmf(&self, i: usize) -> f32 {
        self.pmf.get(i).copied().unwrap_or(0.0)
    }
    /// Index with probability pmf(i), and its pmf. Never returns an index of
    /// zero weight.
    pub fn sample(&self, u: f32) -> Option<(usize, f32)> {
        if self.is_empty() {
            return None;
        }
        let u = u as f64;
        let i = self
            .cdf
            .partition_point(|&c| c <= u)
            .saturating_sub(1)
            .min(self.pmf.len() - 1);
        // Skip zero-weight bins that u may land on at the boundary.
        let mut i = i;
        while self.pmf[i] == 0.0 {
            i = if i + 1 < self.pmf.len() {
                i + 1
            } else {
                self.pmf.iter().rposition(|&p| p > 0.0)?
            };
        }
        Some((i, self.pmf[i]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Stream;

    #[test]
    fn frequencies_match_weights() {
        let d = Distribution1D::new(&[1.0, 0.0, 3.0, 6.0]);
        let mut s = Stream::from_keys(&[5]);
        let n = 100_000;
        let mut c = [0usize; 4];
        for _ in 0..n {
            let (i, p) = d.sample(s.next_f32()).unwrap();
            assert!((p - d.pmf(i)).abs() < 1e-7);
            c[i] += 1;
        }
        assert_eq!(c[1], 0);
        for (i, w) in [0.1, 0.0, 0.3, 0.6].iter().enumerate() {
            let se = (w * (1.0 - w) / n as f64).sqrt();
            assert!((c[i] as f64 / n as f64 - w).abs() <= 4.0 * se + 1e-12);
        }
    }

    #[test]
    fn degenerate_inputs() {
        assert!(Distribution1D::new(&[]).sample(0.5).is_none());
        assert!(
            Distribution1D::new(&[0.0, f64::NAN, -1.0])
                .sample(0.5)
                .is_none()
        );
        let d = Distribution1D::new(&[0.0, 0.0, 2.0]);
        assert_eq!(d.sample(0.0).unwrap().0, 2);
        assert_eq!(d.sample(0.9999999).unwrap().0, 2);
    }
}
