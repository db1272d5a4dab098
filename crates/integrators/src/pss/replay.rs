//! The two samplers that tie the path tracer to a coordinate vector u
//! (algorithm.md §15.1): [`Recording`] writes down what a seed's stream gave
//! the path tracer, [`Replay`] feeds a (perturbed) vector back to it.
//!
//! Both keep the layout of `pt::trace` (its header lists the draws per
//! bounce): a decision the path tracer skips still owns its coordinates.
//! Where the seed skipped one, the recorded value is a fresh uniform number
//! from a separate stream, never 0 or ½: the chain's state must be
//! distributed as the seed's path times independent uniforms on every
//! coordinate the path did not read, or a later proposal that does read it
//! (the same coordinates through a now non-specular vertex) would start
//! from a non-uniform value.

use sweep_sampling::{PathSampler, Stream};

/// Passes a stream's numbers through and records them.
pub struct Recording<'a> {
    inner: &'a mut Stream,
    /// Fills for skipped decisions (never the inner stream: its numbers,
    /// and so the seed, stay those of plain PMC-ER).
    fill: Stream,
    /// Every coordinate handed out or skipped, in order.
    pub coords: Vec<f32>,
}

impl<'a> Recording<'a> {
    /// Record what `inner` hands out; skipped decisions draw from `fill`.
    pub fn new(inner: &'a mut Stream, fill: Stream) -> Self {
        Recording { inner, fill, coords: Vec::with_capacity(32) }
    }
}

impl PathSampler for Recording<'_> {
    #[inline]
    fn next_f32(&mut self) -> f32 {
        let u = self.inner.next_f32();
        self.coords.push(u);
        u
    }
    #[inline]
    fn skip(&mut self, n: usize) {
        for _ in 0..n {
            self.coords.push(self.fill.next_f32());
        }
    }
}

/// Hands out `coords[pos..]`, extending the vector with fresh uniform
/// numbers where the path reads further than the state has ever gone
/// (lazy coordinates, as pbrt-v4's `MLTSampler`). Sound because the
/// target does not depend on a coordinate no path has read: drawing it
/// afresh is an exact Gibbs update of that coordinate, which leaves the
/// chain's stationary distribution unchanged.
pub struct Replay<'a> {
    coords: &'a mut Vec<f32>,
    pos: usize,
    fresh: &'a mut Stream,
}

impl<'a> Replay<'a> {
    /// Reads `coords` from index `pos` on.
    pub fn new(coords: &'a mut Vec<f32>, pos: usize, fresh: &'a mut Stream) -> Self {
        Replay { coords, pos, fresh }
    }
}

impl PathSampler for Replay<'_> {
    #[inline]
    fn next_f32(&mut self) -> f32 {
        if self.pos == self.coords.len() {
            self.coords.push(self.fresh.next_f32());
        }
        let u = self.coords[self.pos];
        self.pos += 1;
        u
    }
    #[inline]
    fn skip(&mut self, n: usize) {
        while self.coords.len() < self.pos + n {
            self.coords.push(self.fresh.next_f32());
        }
        self.pos += n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A made-up consumer with the path tracer's habits: reads, skips.
    fn consume(s: &mut impl PathSampler, skip_first: bool) -> Vec<f32> {
        let mut out = Vec::new();
        if skip_first {
            s.skip(3);
        } else {
            out.push(s.next_f32());
            out.extend(s.next_2d());
        }
        out.extend(s.next_2d());
        out.push(s.next_f32());
        out
    }

    #[test]
    fn replaying_a_recording_reproduces_the_numbers_and_keeps_the_layout() {
        let mut a = Stream::from_keys(&[1]);
        let mut rec = Recording::new(&mut a, Stream::from_keys(&[2]));
        let seen = consume(&mut rec, true);
        let mut coords = rec.coords.clone();
        // The stream itself gave exactly the numbers read (skips took none of it).
        let mut b = Stream::from_keys(&[1]);
        let plain: Vec<f32> = (0..3).map(|_| b.next_f32()).collect();
        assert_eq!(seen, plain);
        // Six coordinates: three fills, then the three numbers read.
        assert_eq!(coords.len(), 6);
        assert_eq!(&coords[3..], &seen[..]);
        let mut fresh = Stream::from_keys(&[3]);
        let again = consume(&mut Replay::new(&mut coords, 0, &mut fresh), true);
        assert_eq!(again, seen);
        // Read where the seed skipped: the fills are now read, the later
        // coordinates keep their index.
        let through = consume(&mut Replay::new(&mut coords, 0, &mut fresh), false);
        assert_eq!(&through[..], &coords[..]);
        assert_eq!(coords.len(), 6, "nothing read beyond the state");
    }

    #[test]
    fn replay_extends_lazily_with_uniform_numbers() {
        let mut coords = vec![0.25];
        let mut fresh = Stream::from_keys(&[9]);
        let mut r = Replay::new(&mut coords, 0, &mut fresh);
        assert_eq!(r.next_f32(), 0.25);
        let n = 20_000;
        let xs: Vec<f32> = (0..n).map(|_| r.next_f32()).collect();
        assert_eq!(coords.len(), n + 1);
        // Mean ½ within 4σ (σ² = 1/12n): the extension is uniform.
        let mean = xs.iter().map(|&x| x as f64).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 4.0 * (1.0 / (12.0 * n as f64)).sqrt(), "{mean}");
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
    }
}
