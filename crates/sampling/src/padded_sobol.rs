//! Stratified samples for the path tracer: the first dimensions of each
//! path drawn from Owen-scrambled (0,2)-sequences, one per pair of
//! dimensions, padded together by random permutations — the structure of
//! pbrt-v4's `PaddedSobolSampler`, with hash-based nested scrambling after
//! Burley, "Practical Hash-based Owen Scrambling" (JCGT 2020).
//!
//! Why: with independent numbers, the n samples of a pixel may bunch in one
//! corner of the light or of the BSDF lobe; a (0,m,2)-net puts exactly one
//! point in every elementary interval of volume 1/n, so the direct light's
//! penumbra and the first bounce's directions are stratified jointly in 2D.
//! The pixel area was already Latin-hypercube stratified (one stratum per
//! sample in x and in y); this extends stratification to both dimensions
//! together and to the light and BSDF decisions of the first bounces.
//!
//! The consumer names its decisions in a layout of [`Slot`]s: a 2D slot is
//! a net; a 1D slot takes Latin-hypercube strata (a permutation of 0..n
//! rotated by a uniform offset, jittered); a free slot draws from the
//! sample's stream, for decisions where strata are not worth their cost.
//!
//! **Unbiasedness.** Every value is uniform on [0, 1) on its own, whatever
//! the sample's index: the scramble ends by adding a uniformly random 32-bit
//! word (mod 2³², in the bit-reversed domain), so its output is uniform for
//! any input; a 1D stratum is rotated by a uniform offset; the bits below the
//! net's resolution come from the sample's own stream (one 64-bit draw,
//! hashed per slot). So each sample's estimate has the path tracer's
//! expectation, and so has their mean; only the correlations between
//! samples change.
//!
//! **Stratification.** In the bit-reversed domain, the most significant
//! digit of a value is the least significant bit of the word. Additions,
//! multiplications and `x ^= x·even` only carry from low bits to high ones,
//! so each digit is flipped as a function of the digits above it: a nested
//! (Owen) scramble, which maps every elementary interval onto one of the
//! same shape — the scrambled points are still a (0,m,2)-net
//! (`tests::two_d_slots_are_nets`).
//!
//! **Padding.** The n samples of a pixel use point π_k(i) of slot k's
//! sequence, with π_k a pseudo-random permutation per slot, so different
//! slots' strata pair up at random (a Latin-hypercube pairing, whose variance
//! is at most n/(n−1) times independent sampling's) rather than as one
//! Sobol point set in many dimensions.
//!
//! **Frames that share numbers.** A pixel's nets are keyed by whatever the
//! caller passes; the path tracer keys them like its strata
//! ([`crate::Stream`] keys with `task_stream_frame`), while the bits below
//! the net's resolution — the jitter inside a point's cell — come from the
//! sample's own stream, which frame-coherent seeds key by frame block. That
//! is the Latin-hypercube design it replaces: strata shared, jitter per
//! sample stream. Since the strata now reach into the first bounce, frames
//! split for a sample still trace correlated paths: they share more than
//! 1/B of their error (tests/coherent.rs).
//!
//! Beyond [`NET_DIMS`] dimensions (deep bounces, where the integrand is too
//! smooth and too high-dimensional for strata to matter) the sample's stream
//! is used as is.

use crate::rng::{hash_keys, mix64};
use crate::{PathSampler, Stream};

/// Dimensions drawn from nets: the camera's three (pixel x, y; shutter time)
/// and the path tracer's first two bounces (six each before roulette: light
/// choice, light position, lobe, direction; pt.rs). Measured on the Cornell
/// box at 256 spp (docs/benchmarks.md §14): the first bounce gives all of
/// the gain (relMSE 0.00147 → 0.00071), the second and third nothing
/// measurable; the whole sampler costs about 10% of a sample.
pub const NET_DIMS: usize = 15;

/// How a consumer reads its dimensions: one at a time or as a pair whose
/// two coordinates are stratified jointly (a 2D net). A sampler reads any
/// call pattern without bias — every value is uniform on its own and
/// independent of the others — the layout only decides which dimensions are
/// stratified together.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slot {
    /// One dimension, independent: drawn from the sample's stream when the
    /// path asks (a decision stratification rarely helps, such as a lobe or
    /// light choice of a later bounce, and that costs the least).
    Free,
    /// One dimension, Latin-hypercube strata.
    One,
    /// Two dimensions, an Owen-scrambled (0,2)-sequence.
    Two,
}

/// One pixel's nets for one iteration of `n` samples: a layout of slots
/// over the first [`NET_DIMS`] dimensions and two seeds per slot.
#[derive(Clone, Debug)]
pub struct PixelNets {
    /// (first dimension, whether a 2D slot, seeds) of each stratified slot,
    /// in order (free slots are not stored: the stream answers them).
    /// A fixed array, not a Vec: a pixel's nets are made once per task,
    /// which at 1–2 spp per iteration is every couple of samples.
    slots: [(usize, bool, [u64; 2]); NET_DIMS],
    /// How many of `slots` are in use.
    len: usize,
    /// Bit d set: dimension d is a net's (else the stream's, when asked).
    net: u32,
    n: u32,
    inv_n: f64,
    /// Mask of the bits (of a 32-bit value) that come from the net: the top
    /// ⌈log₂ n⌉; the rest are jitter.
    high: u32,
}

impl PixelNets {
    /// The nets of the pixel named by `keys`, for samples 0..n, with the
    /// consumer's `layout` (cut at [`NET_DIMS`]: a pair that would straddle
    /// it becomes a single dimension).
    pub fn new(keys: &[u64], n: u32, layout: impl IntoIterator<Item = Slot>) -> Self {
        let base = hash_keys(keys);
        let mut slots = [(0, false, [0u64; 2]); NET_DIMS];
        let mut len = 0;
        let mut net = 0u32;
        let mut d = 0;
        for kind in layout {
            if d >= NET_DIMS {
                break;
            }
            let kind = if d + 1 == NET_DIMS && kind == Slot::Two { Slot::One } else { kind };
            let width = if kind == Slot::Two { 2 } else { 1 };
            if kind != Slot::Free {
                let a = mix64(base ^ mix64(d as u64 + 0x5bd1_e995));
                slots[len] = (d, kind == Slot::Two, [a, mix64(a ^ 0x2545_f491_4f6c_dd1d)]);
                len += 1;
                net |= ((1u32 << width) - 1) << d;
            }
            d += width;
        }
        let n = n.max(1);
        let m = if n <= 1 { 0 } else { 32 - (n - 1).leading_zeros() };
        let high = if m == 0 { 0 } else { !0u32 << (32 - m) };
        PixelNets { slots, len, net, n, inv_n: 1.0 / n as f64, high }
    }

    /// The random numbers of sample `i` (< n); `rng` is the sample's own
    /// stream: it supplies the jitter inside every net's cell (one 64-bit
    /// draw, hashed per slot) and every dimension after the nets'. All of
    /// the sample's net dimensions are computed here at once: they are
    /// independent chains of integer arithmetic that the processor overlaps,
    /// where computed one by one as the path asks they would sit on its
    /// critical path.
    #[inline]
    pub fn sampler(&self, i: u32, mut rng: Stream) -> NetSampler {
        debug_assert!(i < self.n);
        let w = ((rng.next_u32() as u64) << 32) | rng.next_u32() as u64;
        let mut row = [0.0f32; NET_DIMS];
        for &(d, two, [a, b]) in &self.slots[..self.len] {
            let jit = mix64(w ^ (d as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
            if two {
                let [x, y] = self.two_d(a, b, i);
                let hi = self.high;
                row[d] = to_unit((x & hi) | (jit as u32 & !hi));
                row[d + 1] = to_unit((y & hi) | ((jit >> 32) as u32 & !hi));
            } else {
                row[d] = (((self.one_d(a, b, i) as f64 + to_unit(jit as u32) as f64) * self.inv_n) as f32).min(ONE_MINUS_EPS);
            }
        }
        NetSampler { row, net: self.net, dim: 0, rng }
    }

    /// A 1D slot's stratum for sample `i`: one of n equal strata, a
    /// different one for each sample (Latin-hypercube; a scrambled van der
    /// Corput point would stratify the same for n a power of two, at a
    /// higher cost, and worse for other n). It is uniform on 0..n for every
    /// i: the permutation is followed by a rotation by a uniform offset
    /// (Lemire's multiply-shift of an independent seed word, bias below
    /// n/2³², as `Stream::next_below`).
    #[inline]
    fn one_d(&self, a: u64, b: u64, i: u32) -> u32 {
        let x = permute(i, self.n, (a >> 32) as u32);
        let r = ((b as u32 as u64 * self.n as u64) >> 32) as u32;
        let y = x + r;
        if y >= self.n { y - self.n } else { y }
    }

    /// A 2D slot's point for sample `i`, as 32-bit words (the top
    /// ⌈log₂ n⌉ bits are the net's).
    #[inline]
    fn two_d(&self, a: u64, b: u64, i: u32) -> [u32; 2] {
        let j = permute(i, self.n, (a >> 32) as u32);
        [top_bits(scramble(j, a), self.high), top_bits(scramble(sobol1_reversed(j), b), self.high)]
    }
}

/// `x` bit-reversed, where only the bits in `high` are wanted: at n ≤ 256
/// those are at most the top 8, the reversal of x's low byte.
#[inline]
fn top_bits(x: u32, high: u32) -> u32 {
    if high & 0x00ff_ffff == 0 { (REV8[(x & 0xff) as usize] as u32) << 24 } else { x.reverse_bits() }
}

/// `REV8[b]`: byte b with its bits in reverse order.
static REV8: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut b = 0;
    while b < 256 {
        t[b] = (b as u8).reverse_bits();
        b += 1;
    }
    t
};

/// One sample's random numbers (a [`PathSampler`]).
#[derive(Clone, Debug)]
pub struct NetSampler {
    row: [f32; NET_DIMS],
    net: u32,
    dim: usize,
    rng: Stream,
}

/// The top 24 bits of `bits` as f32 in [0, 1) (exactly representable).
#[inline]
fn to_unit(bits: u32) -> f32 {
    (bits >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// The largest f32 below 1.
const ONE_MINUS_EPS: f32 = 1.0 - f32::EPSILON / 2.0;

impl PathSampler for NetSampler {
    #[inline]
    fn next_f32(&mut self) -> f32 {
        let k = self.dim;
        self.dim += 1;
        if k < NET_DIMS && self.net >> k & 1 == 1 { self.row[k] } else { self.rng.next_f32() }
    }

    #[inline]
    fn skip(&mut self, n: usize) {
        self.dim += n;
    }
}

/// The second dimension of the Sobol sequence at index `j`, bit-reversed
/// (so that its most significant digit is bit 0, the domain [`scramble`]
/// works in). Its generator matrix is Pascal's triangle mod 2: column b is
/// the direction number v_b = v_{b−1} ⊕ (v_{b−1} ≫ 1), v_0 = 2³¹, and in
/// reversed bit order r_b = r_{b−1} ⊕ (r_{b−1} ≪ 1), r_0 = 1. (The first
/// dimension, van der Corput's radical inverse, is `j` itself reversed.)
/// The map is linear over GF(2), so it is the XOR of four byte tables.
#[inline]
fn sobol1_reversed(j: u32) -> u32 {
    SOBOL1[0][(j & 0xff) as usize]
        ^ SOBOL1[1][(j >> 8 & 0xff) as usize]
        ^ SOBOL1[2][(j >> 16 & 0xff) as usize]
        ^ SOBOL1[3][(j >> 24) as usize]
}

/// `SOBOL1[t][b]`: the reversed second Sobol dimension of `b << 8t`.
static SOBOL1: [[u32; 256]; 4] = sobol1_tables();

const fn sobol1_tables() -> [[u32; 256]; 4] {
    let mut cols = [0u32; 32];
    let mut r = 1u32;
    let mut b = 0;
    while b < 32 {
        cols[b] = r;
        r ^= r << 1;
        b += 1;
    }
    let mut t = [[0u32; 256]; 4];
    let mut k = 0;
    while k < 4 {
        let mut v = 0;
        while v < 256 {
            let mut out = 0u32;
            let mut bit = 0;
            while bit < 8 {
                if v >> bit & 1 == 1 {
                    out ^= cols[8 * k + bit];
                }
                bit += 1;
            }
            t[k][v] = out;
            v += 1;
        }
        k += 1;
    }
    t
}

/// Nested uniform scramble of a value given bit-reversed (`x`'s bit 0 is
/// the value's first binary digit). Each operation carries only from low
/// bits to high ones, so each digit's flip depends only on the digits above
/// it (module header); the last step adds the seed's low word, uniformly
/// random and independent of everything before it (the multiplier and the
/// permutation take the high word), so the result is uniform whatever `x`
/// is. The even multipliers are those of Burley's hash (JCGT 2020), in
/// another order: the seed's addition last, for exact uniformity.
#[inline]
fn scramble(mut x: u32, seed: u64) -> u32 {
    let add = seed as u32;
    let mul = ((seed >> 32) as u32) | 1;
    x ^= x.wrapping_mul(0x3d20_adea);
    x = x.wrapping_mul(mul);
    x ^= x.wrapping_mul(0x0552_6c56);
    x ^= x.wrapping_mul(0x53a2_2864);
    x.wrapping_add(add)
}

/// A pseudo-random permutation of 0..n, element `i` (i < n), selected by
/// `seed`: a bijection of the k-bit words (k = ⌈log₂ n⌉) made of
/// xor-with-seed, multiplication by odd constants and xorshifts, each mod
/// 2ᵏ and so each invertible, restricted to 0..n by cycle walking (the
/// construction of Kensler, "Correlated Multi-Jittered Sampling", 2013).
/// Unbiasedness needs only that it is a bijection; its randomness over
/// seeds decides how well two slots' strata are decorrelated.
#[inline]
fn permute(i: u32, n: u32, seed: u32) -> u32 {
    if n <= 1 {
        return 0;
    }
    let w = u32::MAX >> (n - 1).leading_zeros();
    let mut x = i;
    loop {
        // Each step is invertible on the low k bits: the seed's bits above
        // them never reach below (every right shift is of x & w), and a
        // product's low bits depend only on the factors' low bits.
        x ^= seed;
        x = x.wrapping_mul(0xe170_893d);
        x ^= seed >> 16;
        x ^= (x & w) >> 4;
        x ^= seed >> 8;
        x = x.wrapping_mul(0x0929_eb3f);
        x ^= seed >> 23;
        x ^= (x & w) >> 1;
        x = x.wrapping_mul(1 | seed >> 27);
        x = x.wrapping_mul(0x6935_fa69);
        x ^= (x & w) >> 11;
        x = x.wrapping_mul(0x74dc_b303);
        x ^= (x & w) >> 2;
        x = x.wrapping_mul(0x9e50_1cc3);
        x ^= (x & w) >> 2;
        x = x.wrapping_mul(0xc860_a3df);
        x &= w;
        x ^= x >> 5;
        if x < n {
            return x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chi2::{Chi2Test, Draw, RectDomain};

    /// The path tracer's layout up to roulette: pixel (2), time (1), then
    /// per bounce light choice (1), light position (2), lobe (1), direction (2).
    fn layout() -> Vec<Slot> {
        let mut l = vec![Slot::Two, Slot::One];
        for _ in 0..4 {
            l.extend([Slot::One, Slot::Two, Slot::One, Slot::Two]);
        }
        l
    }

    /// The net's words of the 2D slot starting at dimension `d`, all samples.
    fn points(nets: &PixelNets, d: usize) -> Vec<[u32; 2]> {
        let &(_, two, [a, b]) = nets.slots[..nets.len].iter().find(|s| s.0 == d).expect("a slot starts at d");
        assert!(two, "dimension {d} starts a 2D slot");
        (0..nets.n).map(|i| nets.two_d(a, b, i)).collect()
    }

    #[test]
    fn permutations_are_bijections() {
        for n in [1u32, 2, 3, 5, 7, 16, 100, 255, 256, 257, 1000, 4096] {
            for seed in [0u32, 1, 0xdead_beef, 0x1234_5678, u32::MAX] {
                let mut seen = vec![false; n as usize];
                for i in 0..n {
                    let j = permute(i, n, seed) as usize;
                    assert!(j < n as usize && !seen[j], "n {n} seed {seed:#x}: {i} → {j} repeats or leaves 0..n");
                    seen[j] = true;
                }
            }
        }
    }

    /// Two slots' strata pair up as a random permutation would: over
    /// pixels, the number C of samples whose strata lie in the lower half in
    /// both dimension 2 and dimension 3 (two 1D slots) is hypergeometric —
    /// n/2 draws from n of which n/2 succeed: mean n/4, variance
    /// (n/4)(1/2)(n/2)/(n−1). A tree-structured pairing (an unshuffled or
    /// Owen-shuffled index) would make C 0 or n/2 far too often: its variance
    /// would be many times larger; a linear one, far smaller.
    #[test]
    fn the_strata_of_two_slots_pair_as_a_random_permutation() {
        let n = 32u32;
        let r = 4000u64;
        let h = n as f64 / 2.0;
        let (want_mean, want_var) = (n as f64 / 4.0, (n as f64 / 4.0) * 0.5 * h / (n as f64 - 1.0));
        let counts: Vec<f64> = (0..r)
            .map(|px| {
                let nets = PixelNets::new(&[px, 21], n, layout());
                (0..n)
                    .filter(|&i| {
                        let mut sm = nets.sampler(i, Stream::from_keys(&[px, 22, i as u64]));
                        sm.skip(2);
                        let (u, v) = (sm.next_f32(), sm.next_f32());
                        u < 0.5 && v < 0.5
                    })
                    .count() as f64
            })
            .collect();
        let mean = counts.iter().sum::<f64>() / r as f64;
        let var = counts.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / (r - 1) as f64;
        // Mean: 5 standard errors. Variance: the sample variance of R
        // near-normal counts has relative sd √(2/R) ≈ 2.2%; ±15% is 6.7 of them.
        assert!((mean - want_mean).abs() < 5.0 * (want_var / r as f64).sqrt(), "mean {mean} against {want_mean}");
        assert!((var / want_var - 1.0).abs() < 0.15, "variance {var:.3} against a random permutation's {want_var:.3}");
    }

    #[test]
    fn sobol_second_dimension_matches_its_direction_numbers() {
        // Direction numbers v_b = v_{b-1} ^ (v_{b-1} >> 1) from v_0 = 2^31,
        // combined by the definition x_j = ⊕_{b: j_b = 1} v_b.
        let v: Vec<u32> = (0..32)
            .scan(0u32, |v, b| {
                *v = if b == 0 { 1 << 31 } else { *v ^ (*v >> 1) };
                Some(*v)
            })
            .collect();
        for j in [0u32, 1, 2, 3, 4, 5, 6, 7, 100, 12345, 0x00ab_cdef, u32::MAX] {
            let want = (0..32).filter(|b| j >> b & 1 == 1).fold(0u32, |a, b| a ^ v[b]);
            assert_eq!(sobol1_reversed(j).reverse_bits(), want, "j {j}");
        }
        // The start of the sequence in index (not Gray-code) order.
        let first: Vec<f64> = (0..8).map(|j| sobol1_reversed(j).reverse_bits() as f64 / 2f64.powi(32)).collect();
        assert_eq!(first, vec![0.0, 0.5, 0.75, 0.25, 0.625, 0.125, 0.375, 0.875]);
    }

    /// A (0,m,2)-net: every elementary interval [a/2^p, (a+1)/2^p) ×
    /// [b/2^q, (b+1)/2^q) with p + q = m holds exactly one of the 2^m points
    /// — after scrambling and permuting, for every 2D slot, and with the
    /// jitter the sampler adds (which must stay inside each point's cell).
    #[test]
    fn two_d_slots_are_nets() {
        for m in 0..=8u32 {
            let n = 1u32 << m;
            for key in 0..6u64 {
                let nets = PixelNets::new(&[key, 77], n, layout());
                for d in [0usize, 4, 7, 13] {
                    let words = points(&nets, d);
                    let jittered: Vec<[u32; 2]> = (0..n)
                        .map(|i| {
                            let mut sm = nets.sampler(i, Stream::from_keys(&[key, i as u64]));
                            sm.skip(d);
                            let [u, v] = sm.next_2d();
                            [(u as f64 * 2f64.powi(32)) as u32, (v as f64 * 2f64.powi(32)) as u32]
                        })
                        .collect();
                    for pts in [&words, &jittered] {
                        for p in 0..=m {
                            let q = m - p;
                            let mut cells = vec![0u32; n as usize];
                            for [x, y] in pts.iter() {
                                let cx = if p == 0 { 0 } else { x >> (32 - p) };
                                let cy = if q == 0 { 0 } else { y >> (32 - q) };
                                cells[((cx << q) | cy) as usize] += 1;
                            }
                            assert!(cells.iter().all(|&c| c == 1), "m {m} key {key} dim {d}: {p}+{q} intervals {cells:?}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn one_d_slots_are_stratified() {
        for n in [1u32, 2, 3, 8, 64, 100, 256] {
            let nets = PixelNets::new(&[9, n as u64], n, layout());
            // Dimension 2 (time), 3 (light choice), 6 (lobe), 12 (the second bounce's lobe).
            for k in [2usize, 3, 6, 12] {
                let mut cells = vec![0u32; n as usize];
                for i in 0..n {
                    let mut sm = nets.sampler(i, Stream::from_keys(&[i as u64, 5]));
                    sm.skip(k);
                    let u = sm.next_f32();
                    assert!((0.0..1.0).contains(&u));
                    cells[(u as f64 * n as f64) as usize] += 1;
                }
                assert!(cells.iter().all(|&c| c == 1), "n {n} dim {k}: {cells:?}");
            }
        }
    }

    /// Unbiasedness rests on each sample's numbers being independent and
    /// uniform: a χ² of one sample's 2D point over many pixels' nets against
    /// the uniform density on the square, through the shared harness, for a
    /// first, a middle and the last sample of a net, for a 2D slot read as
    /// laid out (dimensions 4, 5), two 1D slots read as a pair (2, 3), and a
    /// pair that straddles a 2D slot's boundary (5, 6).
    #[test]
    fn every_sample_is_uniform_on_its_own() {
        let n = 16u32;
        let cases = [(0u32, 4usize), (7, 4), (15, 4), (7, 2), (7, 5)];
        for (t, &(i, d)) in cases.iter().enumerate() {
            let mut px = 0u64;
            Chi2Test::new(format!("net sample {i} of {n}, dimensions {d}, {}", d + 1), RectDomain { lo: [0.0, 0.0], hi: [1.0, 1.0] })
                .res(32, 32)
                .samples(200_000)
                .seed(90 + t as u64)
                .tests(cases.len())
                .assert(
                    |_s: &mut Stream| {
                        px += 1;
                        let nets = PixelNets::new(&[px, 3], n, layout());
                        let mut sm = nets.sampler(i, Stream::from_keys(&[px, 4]));
                        sm.skip(d);
                        let [u, v] = sm.next_2d();
                        Some(Draw::new([u as f64, v as f64], 1.0))
                    },
                    |_| 1.0,
                );
        }
    }

    /// What stratification buys, measured on the sampler itself: the mean
    /// of n = 64 samples of a smooth 2D integrand g(u, v) = u·v + sin(3u)v²
    /// over R independent pixels has a variance far below independent
    /// sampling's Var[g]/n (Owen-scrambled nets: O(n⁻³) for smooth g), and
    /// g of two different slots' dimensions — the padding — has at most
    /// about Var[g]/n. Var[g] is computed by quadrature, not assumed.
    #[test]
    fn nets_reduce_variance_and_padding_does_not_add_any() {
        let n = 64u32;
        let r = 400u64;
        let g = |u: f64, v: f64| u * v + (3.0 * u).sin() * v * v;
        let q = 400;
        let (mut s1, mut s2) = (0.0, 0.0);
        for a in 0..q {
            for b in 0..q {
                let x = g((a as f64 + 0.5) / q as f64, (b as f64 + 0.5) / q as f64);
                s1 += x;
                s2 += x * x;
            }
        }
        let mean = s1 / (q * q) as f64;
        let var_g = s2 / (q * q) as f64 - mean * mean;
        let mc = var_g / n as f64;
        let (mut e_same, mut e_cross) = (Vec::new(), Vec::new());
        for px in 0..r {
            let nets = PixelNets::new(&[px, 11], n, layout());
            let (mut a, mut c) = (0.0, 0.0);
            for i in 0..n {
                let mut sm = nets.sampler(i, Stream::from_keys(&[px, 12, i as u64]));
                let [u, v] = sm.next_2d();
                let _time = sm.next_f32();
                let _light = sm.next_f32();
                let [x, _] = sm.next_2d();
                a += g(u as f64, v as f64);
                // The pixel's x against the light position's first coordinate.
                c += g(u as f64, x as f64);
            }
            e_same.push(a / n as f64);
            e_cross.push(c / n as f64);
        }
        let var = |e: &[f64]| {
            let m = e.iter().sum::<f64>() / e.len() as f64;
            e.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (e.len() - 1) as f64
        };
        // Both means are unbiased: within 4 standard errors of ∫g.
        for (name, e) in [("one slot", &e_same), ("two slots", &e_cross)] {
            let m = e.iter().sum::<f64>() / r as f64;
            let se = (var(e) / r as f64).sqrt();
            assert!((m - mean).abs() < 4.0 * se, "{name}: mean {m} against ∫g {mean} (se {se:e})");
        }
        let (v_same, v_cross) = (var(&e_same), var(&e_cross));
        // The sample variance of R = 400 estimates is within ±4·√(2/R) ≈ ±28%
        // of the truth but with probability ~1e-4; the net's is about 100×
        // below MC's here, so a factor-10 margin cannot fail by chance.
        assert!(v_same < mc / 10.0, "one slot: variance {v_same:e} against independent sampling's {mc:e}");
        // Latin-hypercube pairing: at most n/(n−1)·MC, plus the estimate's ±28%.
        assert!(v_cross < mc * (n as f64 / (n - 1) as f64) * 1.3, "two slots: variance {v_cross:e} against {mc:e}");
    }

    #[test]
    fn the_same_keys_give_the_same_strata_and_beyond_the_nets_the_stream() {
        let a = PixelNets::new(&[1, 2, 3], 8, layout());
        let b = PixelNets::new(&[1, 2, 3], 8, layout());
        let c = PixelNets::new(&[1, 2, 4], 8, layout());
        let mut sa = a.sampler(5, Stream::from_keys(&[10]));
        let mut sb = b.sampler(5, Stream::from_keys(&[11]));
        let mut sc = c.sampler(5, Stream::from_keys(&[10]));
        let (x, y, z) = (sa.next_2d(), sb.next_2d(), sc.next_2d());
        // Shared nets, different jitter: the same cell of 1/8, not the same value.
        assert_eq!((x[0] * 8.0) as u32, (y[0] * 8.0) as u32);
        assert_ne!(x, y);
        assert_ne!(x, z);
        // A free slot and everything past NET_DIMS is the stream, after the
        // jitter's draw.
        let free = PixelNets::new(&[1, 2, 3], 8, [Slot::Two, Slot::Free, Slot::One]);
        let mut sf = free.sampler(5, Stream::from_keys(&[10]));
        let mut tail = Stream::from_keys(&[10]);
        tail.next_u32();
        tail.next_u32();
        let [_, _] = sf.next_2d();
        assert_eq!(sf.next_f32(), tail.next_f32());
        let (u, v) = (sf.next_f32(), tail.next_f32());
        assert_ne!(u, v, "dimension 3 is a stratified slot, not the stream");
        let mut sd = a.sampler(5, Stream::from_keys(&[10]));
        sd.skip(NET_DIMS);
        let mut tail = Stream::from_keys(&[10]);
        tail.next_u32();
        tail.next_u32();
        assert_eq!(sd.next_f32(), tail.next_f32());
    }
}
