//! Per-pixel statistics of independent passes: how a reference knows its
//! own standard error.

use crate::RELMSE_EPS;
use crate::image::Image;

/// Running Σx and Σx² of independent, equally weighted pass estimates per
/// pixel and channel: the mean and its standard error.
#[derive(Clone, Debug, PartialEq)]
pub struct PassStats {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Passes added so far.
    pub passes: u64,
    /// Σ x per pixel and channel.
    pub sum: Vec<[f64; 3]>,
    /// Σ x² per pixel and channel.
    pub sum_sq: Vec<[f64; 3]>,
}

impl PassStats {
    /// No passes yet, for an image of `width`×`height`.
    pub fn new(width: u32, height: u32) -> PassStats {
        let n = width as usize * height as usize;
        PassStats { width, height, passes: 0, sum: vec![[0.0; 3]; n], sum_sq: vec![[0.0; 3]; n] }
    }
    /// Add one pass's per-pixel estimate.
    pub fn add(&mut self, pass: &[[f64; 3]]) {
        assert_eq!(pass.len(), self.sum.len(), "pass of the wrong size");
        for ((s, q), p) in self.sum.iter_mut().zip(self.sum_sq.iter_mut()).zip(pass) {
            for c in 0..3 {
                s[c] += p[c];
                q[c] += p[c] * p[c];
            }
        }
        self.passes += 1;
    }
    /// The per-pixel mean over the passes.
    pub fn mean(&self) -> Image {
        let n = self.passes.max(1) as f64;
        Image::new(self.width, self.height, self.sum.iter().map(|s| s.map(|v| (v / n) as f32)).collect())
    }
    /// Standard error of the mean per pixel and channel, sqrt(s²/P) with s²
    /// the unbiased sample variance over the P passes (0 with fewer than 2).
    pub fn stderr(&self) -> Image {
        let p = self.passes as f64;
        let px = self
            .sum
            .iter()
            .zip(&self.sum_sq)
            .map(|(s, q)| {
                [0, 1, 2].map(|c| {
                    if self.passes < 2 {
                        return 0.0;
                    }
                    let m = s[c] / p;
                    let var = ((q[c] - p * m * m) / (p - 1.0)).max(0.0);
                    (var / p).sqrt() as f32
                })
            })
            .collect();
        Image::new(self.width, self.height, px)
    }
    /// Mean over pixels (channels averaged) of stderr / (mean + ε'), ε' = 0.1·√ε:
    /// the reference's typical relative standard error.
    pub fn mean_rel_stderr(&self) -> f64 {
        let (m, se) = (self.mean(), self.stderr());
        let eps = 0.1 * RELMSE_EPS.sqrt();
        let mut s = 0.0;
        for (a, e) in m.px.iter().zip(&se.px) {
            for c in 0..3 {
                s += e[c] as f64 / (a[c] as f64 + eps);
            }
        }
        s / (3 * m.len().max(1)) as f64
    }
}
