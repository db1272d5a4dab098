//! Keyed PCG32 streams.

use rand::Rng;
use rand_pcg::Pcg32;

/// SplitMix64 finaliser (Steele et al. 2014): a bijective avalanche mix.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Hash an ordered list of keys to one 64-bit value.
#[inline]
pub fn hash_keys(keys: &[u64]) -> u64 {
    let mut h = 0x9e37_79b9_7f4a_7c15u64;
    for &k in keys {
        h = mix64(h ^ mix64(k.wrapping_add(0x632b_e59b_d9b4_e019)));
    }
    h
}

/// A random stream identified by its keys. Two streams with different keys
/// are statistically independent; the same keys give the same numbers.
#[derive(Clone, Debug)]
pub struct Stream {
    rng: Pcg32,
}

impl Stream {
    /// The stream named by `keys` (hashed together; any number of keys).
    pub fn from_keys(keys: &[u64]) -> Self {
        let h = hash_keys(keys);
        // PCG32's stream selector uses the low 63 bits; derive it from a
        // second, different mix so nearby keys do not share a sequence.
        Stream {
            rng: Pcg32::new(h, mix64(h ^ 0xda94_2042_e4dd_58b5)),
        }
    }

    /// A uniform 32-bit word.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        self.rng.next_u32()
    }
    /// Uniform in [0, 1), with 24 bits of resolution (exactly representable).
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.rng.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }
    /// Two uniforms in [0, 1), drawn in order.
    #[inline]
    pub fn next_2d(&mut self) -> [f32; 2] {
        [self.next_f32(), self.next_f32()]
    }
    /// Uniform in [0, 1) with 53 bits (for energy bookkeeping in f64).
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        let hi = (self.rng.next_u32() as u64) << 21;
        let lo = (self.rng.next_u32() >> 11) as u64;
        (hi | lo) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }
    /// Uniform integer in [0, n). n > 0.
    #[inline]
    pub fn next_below(&mut self, n: u32) -> u32 {
        // Lemire's multiply-shift; the bias is < n / 2^32, irrelevant here.
        ((self.rng.next_u32() as u64 * n as u64) >> 32) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_keys_same_numbers_different_keys_different() {
        let a: Vec<f32> = (0..8)
            .map({
                let mut s = Stream::from_keys(&[1, 2, 3]);
                move |_| s.next_f32()
            })
            .collect();
        let b: Vec<f32> = (0..8)
            .map({
                let mut s = Stream::from_keys(&[1, 2, 3]);
                move |_| s.next_f32()
            })
            .collect();
        let c: Vec<f32> = (0..8)
            .map({
                let mut s = Stream::from_keys(&[1, 2, 4]);
                move |_| s.next_f32()
            })
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn uniform_moments() {
        // Mean 1/2, variance 1/12; 3σ bounds from n = 100k.
        let mut s = Stream::from_keys(&[7]);
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|_| s.next_f32() as f64).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 3.0 * (1.0f64 / 12.0 / n as f64).sqrt());
        assert!((var - 1.0 / 12.0).abs() < 0.002);
        assert!(xs.iter().all(|&x| (0.0..1.0).contains(&x)));
    }
}
