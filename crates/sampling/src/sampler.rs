//! The one interface through which the path tracer draws its random numbers.
//!
//! Plain path tracing draws from a keyed [`Stream`]. Primary-sample-space
//! Markov chains (algorithm.md §15.1) drive the *same* path tracer from a
//! vector of coordinates u ∈ [0,1)^d that they perturb, so a path is a pure
//! function of u. For that, coordinate i must mean the same decision in
//! every path: where the path tracer skips a decision (no light sample at a
//! delta vertex, no roulette draw for a path that carries everything) it
//! says so with [`PathSampler::skip`], which a stream ignores — its numbers,
//! and so every plain render's bytes, are unchanged — and a coordinate
//! vector steps over, keeping the later coordinates aligned.

use crate::Stream;

/// A source of uniform numbers in [0, 1) for one path.
pub trait PathSampler {
    /// The next uniform number in [0, 1).
    fn next_f32(&mut self) -> f32;
    /// The next two.
    #[inline]
    fn next_2d(&mut self) -> [f32; 2] {
        [self.next_f32(), self.next_f32()]
    }
    /// `n` decisions this path does not take (see the module header).
    #[inline]
    fn skip(&mut self, _n: usize) {}
}

impl PathSampler for Stream {
    #[inline]
    fn next_f32(&mut self) -> f32 {
        Stream::next_f32(self)
    }
}
