//! Adaptive mixture weights α, done the unbiased way (algorithm.md §5,
//! §6 "strict alternative", §3.4 (ii)).
//!
//! The paper adapts α per population member from the member's own chains;
//! §3.4 (ii) shows that any α tied to a group of seeds (member, task, frame)
//! is biased at the group's boundaries, because chains cross them. What
//! stays unbiased is a kernel that is a fixed function of the *current
//! state*, shared by every task, with the state-dependent MH correction:
//!
//! - α_h(Y) is read from a table indexed by (frame of Y, image tile of Y's
//!   pixel, kernel h), normalised over the kernels that apply to Y's class
//!   (every perturbation preserves the class, so that is the seed's list);
//! - a move Y → Y' proposed by kernel h is accepted with
//!   min(1, Φ(Y')/Φ(Y) · α_h(Y')/α_h(Y)) (§5; Mitsuba's suitability terms);
//! - the table is learned in the preprocess from pilot proposals on the
//!   preprocess's own seed paths — random numbers that no task uses — and
//!   frozen for the whole render, so it is independent of every deposit.
//!
//! Weights: α_h ∝ ε + ā_h with ε = 0.05 (§6), ā_h the mean pilot acceptance
//! (0 for a failed proposal). Fallback for cells with few pilots, kernel by
//! kernel: the cell's own ā_h if it has at least [`MIN_PILOTS`] proposals
//! of h; else the frame's (all its tiles); else the whole preprocess's;
//! else ā over every pilot proposal of every kernel (so a kernel nobody
//! could try gets an average share). With fewer than [`MIN_PILOTS`] pilots
//! in all, the table is uniform. Any such rule is valid: the table only
//! has to be a fixed function of the state.

use std::collections::BTreeMap;

use sweep_core::PrepareError;
use serde::Serialize;
use sweep_sampling::Stream;

/// Side of an α tile, pixels.
pub const TILE_PX: u32 = 32;
/// ε of algorithm.md §6: keeps every kernel alive.
pub const EPSILON: f64 = 0.05;
/// Pilot proposals a (cell, kernel) needs before its own mean is used
/// (SE of ā ≤ 0.5/√32 ≈ 0.09).
pub const MIN_PILOTS: u64 = 32;

/// Pilot acceptance statistics of one frame, by (tile, kernel).
#[derive(Clone, Debug, Default)]
pub struct Pilot {
    /// Pilot proposals per (tile, kernel) cell.
    pub n: Vec<u64>,
    /// Σ acceptance per cell.
    pub sum: Vec<f64>,
}

impl Pilot {
    /// No pilots yet, over `cells` cells.
    pub fn new(cells: usize) -> Self {
        Pilot { n: vec![0; cells], sum: vec![0.0; cells] }
    }
    /// Add `o`'s counts, cell by cell.
    pub fn add(&mut self, o: &Pilot) {
        for (a, b) in self.n.iter_mut().zip(&o.n) {
            *a += b;
        }
        for (a, b) in self.sum.iter_mut().zip(&o.sum) {
            *a += b;
        }
    }
}

/// Frozen α weights (ε + ā) per (frame, tile, kernel). Empty `weights`
/// means uniform (mode `uniform`, a single kernel, or no pilot data).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AlphaTable {
    /// Kernel names, in `kernels(world)` order.
    pub names: Vec<String>,
    /// Tile side, pixels.
    pub tile: u32,
    /// Tiles across the image.
    pub tiles_x: u32,
    /// Tiles down the image.
    pub tiles_y: u32,
    /// The frame `weights[0]` belongs to.
    pub first_frame: u32,
    /// Per frame (from `first_frame`): tiles_x·tiles_y·K weights, all
    /// finite and > 0, row-major by tile then kernel.
    pub weights: Vec<Vec<f32>>,
    /// Pilot proposals and Σ acceptance per kernel over the preprocess.
    pub pilot_n: Vec<u64>,
    /// Σ pilot acceptance per kernel.
    pub pilot_sum: Vec<f64>,
    /// Only for the test that shows the bias of the literal variant:
    /// accept with the kernel's own ratio, without α_h(Y')/α_h(Y). Never
    /// set by the preprocess or the wire.
    #[doc(hidden)]
    pub omit_ratio: bool,
}

/// What `render.json` shows of the table.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct AlphaSummary {
    /// Whether the weights adapt per tile (false: uniform).
    pub adaptive: bool,
    /// Tile side, pixels.
    pub tile_px: u32,
    /// Mean over (frame, tile) cells of α_h normalised over all kernels.
    pub mean_alpha: BTreeMap<String, f64>,
    /// Pilot proposals per kernel.
    pub pilot_proposals: BTreeMap<String, u64>,
    /// Mean pilot acceptance (failed proposals count as 0).
    pub pilot_acceptance: BTreeMap<String, f64>,
}

/// Tiles covering `len` pixels.
pub fn tiles(len: u32, tile: u32) -> u32 {
    len.div_ceil(tile.max(1))
}

/// The mixture acceptance of algorithm.md §5 for a kernel whose own
/// (unclamped) ratio is `ratio`: min(1, ratio · α_h(Y')/α_h(Y)).
pub fn accept(ratio: f32, alpha_x: f32, alpha_y: f32) -> f32 {
    let a = ratio * (alpha_y / alpha_x);
    if a.is_nan() { 0.0 } else { a.min(1.0) }
}

impl AlphaTable {
    /// Whether every kernel has the same weight everywhere.
    pub fn is_uniform(&self) -> bool {
        self.weights.is_empty()
    }

    /// Tile index of an image point (clamped: a fixed function of the state
    /// wherever it is).
    pub fn tile_of(&self, pixel: [f32; 2]) -> usize {
        let t = self.tile.max(1) as f32;
        let tx = ((pixel[0] / t).floor().max(0.0) as u32).min(self.tiles_x.saturating_sub(1));
        let ty = ((pixel[1] / t).floor().max(0.0) as u32).min(self.tiles_y.saturating_sub(1));
        (ty * self.tiles_x + tx) as usize
    }

    /// The weights of a state's cell (None: uniform there).
    pub fn cell(&self, frame: Option<u32>, pixel: [f32; 2]) -> Option<&[f32]> {
        let f = frame?.checked_sub(self.first_frame)? as usize;
        let w = self.weights.get(f)?;
        let k = self.names.len();
        let c = self.tile_of(pixel) * k;
        w.get(c..c + k)
    }

    /// α_h at a state, normalised over the applicable kernels `set`.
    pub fn alpha(&self, frame: Option<u32>, pixel: [f32; 2], h: usize, set: &[usize]) -> f32 {
        match self.cell(frame, pixel) {
            Some(w) => w[h] / set.iter().map(|&i| w[i]).sum::<f32>(),
            None => 1.0 / set.len() as f32,
        }
    }

    /// Pick a kernel of `set` with probability α_h(state); returns (h, α_h).
    /// A uniform table draws exactly as the uniform mixture always did.
    pub fn pick(&self, frame: Option<u32>, pixel: [f32; 2], set: &[usize], rng: &mut Stream) -> (usize, f32) {
        match self.cell(frame, pixel) {
            None => (set[rng.next_below(set.len() as u32) as usize], 1.0 / set.len() as f32),
            Some(w) => {
                let total: f32 = set.iter().map(|&i| w[i]).sum();
                let u = rng.next_f32() * total;
                let mut acc = 0.0;
                for &i in set {
                    acc += w[i];
                    if u < acc {
                        return (i, w[i] / total);
                    }
                }
                // Rounding left u at the very top: the last kernel.
                let last = set[set.len() - 1];
                (last, w[last] / total)
            }
        }
    }

    /// Build the table from per-frame pilots (index = frame − first_frame),
    /// with the fallback rule of the module comment.
    pub fn learn(names: Vec<String>, tile: u32, width: u32, height: u32, first_frame: u32, pilots: &[Pilot]) -> AlphaTable {
        let k = names.len();
        let (tiles_x, tiles_y) = (tiles(width, tile), tiles(height, tile));
        let nt = (tiles_x * tiles_y) as usize;
        let mut frame_tot = Vec::with_capacity(pilots.len());
        let mut glob = Pilot::new(k);
        for p in pilots {
            let mut f = Pilot::new(k);
            for t in 0..nt {
                for h in 0..k {
                    f.n[h] += p.n[t * k + h];
                    f.sum[h] += p.sum[t * k + h];
                }
            }
            glob.add(&f);
            frame_tot.push(f);
        }
        let all_n: u64 = glob.n.iter().sum();
        let all_sum: f64 = glob.sum.iter().sum();
        let mut table = AlphaTable {
            names,
            tile,
            tiles_x,
            tiles_y,
            first_frame,
            weights: Vec::new(),
            pilot_n: glob.n.clone(),
            pilot_sum: glob.sum.clone(),
            omit_ratio: false,
        };
        if k < 2 || all_n < MIN_PILOTS {
            return table;
        }
        let all_mean = all_sum / all_n as f64;
        let mean = |n: u64, s: f64| (n >= MIN_PILOTS).then(|| s / n as f64);
        table.weights = pilots
            .iter()
            .zip(&frame_tot)
            .map(|(p, f)| {
                let mut w = vec![0f32; nt * k];
                for t in 0..nt {
                    for h in 0..k {
                        let c = t * k + h;
                        let a = mean(p.n[c], p.sum[c])
                            .or_else(|| mean(f.n[h], f.sum[h]))
                            .or_else(|| mean(glob.n[h], glob.sum[h]))
                            .unwrap_or(all_mean);
                        w[c] = (EPSILON + a.clamp(0.0, 1.0)) as f32;
                    }
                }
                w
            })
            .collect();
        table
    }

    /// What `render.json` shows of the table.
    pub fn summary(&self) -> AlphaSummary {
        let k = self.names.len();
        let mut mean_alpha = BTreeMap::new();
        for (h, name) in self.names.iter().enumerate() {
            let (mut s, mut n) = (0.0f64, 0u64);
            for w in &self.weights {
                for c in w.chunks(k.max(1)) {
                    s += (c[h] / c.iter().sum::<f32>()) as f64;
                    n += 1;
                }
            }
            mean_alpha.insert(name.clone(), if n > 0 { s / n as f64 } else { 1.0 / k as f64 });
        }
        let pn = |h: usize| self.pilot_n.get(h).copied().unwrap_or(0);
        AlphaSummary {
            adaptive: !self.is_uniform(),
            tile_px: self.tile,
            mean_alpha,
            pilot_proposals: self.names.iter().enumerate().map(|(h, n)| (n.clone(), pn(h))).collect(),
            pilot_acceptance: self
                .names
                .iter()
                .enumerate()
                .map(|(h, n)| (n.clone(), self.pilot_sum.get(h).copied().unwrap_or(0.0) / pn(h).max(1) as f64))
                .collect(),
        }
    }

    /// Check a decoded table against the image size and frame count.
    pub fn validate(&self, width: u32, height: u32, first_frame: u32, frames: usize) -> Result<(), PrepareError> {
        let k = self.names.len();
        if self.pilot_n.len() != k || self.pilot_sum.len() != k || !self.pilot_sum.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(PrepareError::Mismatch("preprocess α table: pilot statistics do not match its kernels".into()));
        }
        if self.weights.is_empty() {
            return Ok(());
        }
        if self.tile == 0 || self.tiles_x != tiles(width, self.tile) || self.tiles_y != tiles(height, self.tile) {
            return Err(PrepareError::Mismatch(format!("preprocess α table: {}×{} tiles of {} px do not cover {width}×{height} pixels", self.tiles_x, self.tiles_y, self.tile)));
        }
        if self.first_frame != first_frame || self.weights.len() != frames {
            return Err(PrepareError::Mismatch(format!("preprocess α table: {} frames from {}, the job renders {frames} from {first_frame}", self.weights.len(), self.first_frame)));
        }
        let cells = (self.tiles_x * self.tiles_y) as usize * k;
        for (i, w) in self.weights.iter().enumerate() {
            if w.len() != cells {
                return Err(PrepareError::Mismatch(format!("preprocess α table, frame {}: {} weights for {cells} cells", first_frame as usize + i, w.len())));
            }
            if !w.iter().all(|v| v.is_finite() && *v > 0.0) {
                return Err(PrepareError::Mismatch(format!("preprocess α table, frame {}: weights must be finite and positive", first_frame as usize + i)));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(k: usize) -> Vec<String> {
        (0..k).map(|i| format!("k{i}")).collect()
    }

    /// The fallback rule: a cell's own mean with enough pilots, else its
    /// frame's, else the global one, else the mean over every kernel.
    #[test]
    fn learn_falls_back_from_cell_to_frame_to_global() {
        // 64×32 px = 2 tiles, 3 kernels, 2 frames.
        let mut f0 = Pilot::new(6);
        let mut f1 = Pilot::new(6);
        // Tile 0, kernel 0: plenty, mean 0.8. Tile 1, kernel 0: 10 pilots, mean 0.2.
        (f0.n[0], f0.sum[0]) = (100, 80.0);
        (f0.n[3], f0.sum[3]) = (10, 2.0);
        // Kernel 1 only in frame 1, split so no cell has enough: frame mean 0.5.
        (f1.n[1], f1.sum[1]) = (20, 10.0);
        (f1.n[4], f1.sum[4]) = (20, 10.0);
        // Kernel 2: never tried.
        let t = AlphaTable::learn(names(3), 32, 64, 32, 5, &[f0, f1]);
        let e = EPSILON as f32;
        let all = (80.0 + 2.0 + 20.0) / 150.0;
        let w0 = &t.weights[0];
        let w1 = &t.weights[1];
        assert!((w0[0] - (e + 0.8)).abs() < 1e-6);
        // Tile 1 of frame 0 has too few: frame 0's kernel-0 mean 82/110.
        assert!((w0[3] - (e + 82.0 / 110.0)).abs() < 1e-6);
        // Frame 1 never tried kernel 0: the global mean 82/110 as well.
        assert!((w1[0] - (e + 82.0 / 110.0)).abs() < 1e-6);
        // Kernel 1: frame 1 uses its frame mean; frame 0 the global 0.5.
        assert!((w1[1] - (e + 0.5)).abs() < 1e-6 && (w0[1] - (e + 0.5)).abs() < 1e-6);
        // Kernel 2: the mean over every pilot.
        assert!((w0[2] - (e + all as f32)).abs() < 1e-6);
        assert!(t.validate(64, 32, 5, 2).is_ok());
        assert!(t.validate(64, 64, 5, 2).is_err());
        // No pilots: uniform; a single kernel: uniform.
        assert!(AlphaTable::learn(names(3), 32, 64, 32, 0, &[Pilot::new(6)]).is_uniform());
        assert!(AlphaTable::learn(names(1), 32, 64, 32, 0, &[Pilot { n: vec![100, 100], sum: vec![1.0, 1.0] }]).is_uniform());
    }

    /// `pick` draws h with probability α_h over the applicable set.
    #[test]
    fn pick_follows_the_normalised_weights() {
        let t = AlphaTable {
            names: names(3),
            tile: 32,
            tiles_x: 1,
            tiles_y: 1,
            first_frame: 0,
            weights: vec![vec![0.1, 0.6, 0.3]],
            pilot_n: vec![0; 3],
            pilot_sum: vec![0.0; 3],
            omit_ratio: false,
        };
        let set = [0usize, 2];
        let mut rng = Stream::from_keys(&[1]);
        let n = 100_000;
        let mut c = [0u32; 3];
        for _ in 0..n {
            let (h, a) = t.pick(Some(0), [3.0, 4.0], &set, &mut rng);
            assert!((a - t.alpha(Some(0), [3.0, 4.0], h, &set)).abs() < 1e-7);
            c[h] += 1;
        }
        assert_eq!(c[1], 0);
        // p = 0.25; SE = sqrt(p(1−p)/n) ≈ 0.0014; 5 SE.
        let p0 = c[0] as f64 / n as f64;
        assert!((p0 - 0.25).abs() < 0.007, "{p0}");
        // Outside the frames: uniform over the set.
        assert_eq!(t.alpha(Some(3), [3.0, 4.0], 0, &set), 0.5);
        assert_eq!(accept(f32::INFINITY, 0.2, 0.1), 1.0);
        assert!((accept(0.5, 0.5, 0.25) - 0.25).abs() < 1e-7);
    }
}
