//! One frame's accumulator.

use serde::{Deserialize, Serialize};
use sweep_math::Rgb;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameBuffer {
    pub width: u32,
    pub height: u32,
    /// Row-major, (0,0) top-left as the camera sees it.
    pub px: Vec<[f64; 3]>,
}

impl FrameBuffer {
    pub fn new(width: u32, height: u32) -> Self {
        FrameBuffer { width, height, px: vec![[0.0; 3]; width as usize * height as usize] }
    }
    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }
    #[inline]
    pub fn add(&mut self, x: u32, y: u32, c: Rgb, weight: f64) {
        let i = self.index(x, y);
        let p = &mut self.px[i];
        p[0] += c.r as f64 * weight;
        p[1] += c.g as f64 * weight;
        p[2] += c.b as f64 * weight;
    }
    #[inline]
    pub fn add_f64(&mut self, i: usize, c: [f64; 3]) {
        let p = &mut self.px[i];
        p[0] += c[0];
        p[1] += c[1];
        p[2] += c[2];
    }
    /// Sum another buffer of the same size into this one.
    pub fn merge(&mut self, other: &FrameBuffer) {
        assert_eq!((self.width, self.height), (other.width, other.height), "merging buffers of different sizes");
        for (a, b) in self.px.iter_mut().zip(&other.px) {
            a[0] += b[0];
            a[1] += b[1];
            a[2] += b[2];
        }
    }
    pub fn scaled(&self, s: f64) -> FrameBuffer {
        FrameBuffer {
            width: self.width,
            height: self.height,
            px: self.px.iter().map(|p| [p[0] * s, p[1] * s, p[2] * s]).collect(),
        }
    }
    pub fn to_f32(&self) -> Vec<[f32; 3]> {
        self.px.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect()
    }
    pub fn mean(&self) -> [f64; 3] {
        let n = self.px.len().max(1) as f64;
        let mut s = [0.0; 3];
        for p in &self.px {
            for c in 0..3 {
                s[c] += p[c];
            }
        }
        s.map(|v| v / n)
    }
    pub fn non_finite_count(&self) -> usize {
        self.px.iter().filter(|p| p.iter().any(|v| !v.is_finite())).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn add_merge_scale() {
        let mut a = FrameBuffer::new(2, 2);
        a.add(1, 0, Rgb::new(1.0, 2.0, 3.0), 0.5);
        let mut b = FrameBuffer::new(2, 2);
        b.add(1, 0, Rgb::new(1.0, 0.0, 0.0), 1.0);
        a.merge(&b);
        assert_eq!(a.px[1], [1.5, 1.0, 1.5]);
        assert_eq!(a.scaled(2.0).px[1], [3.0, 2.0, 3.0]);
        assert_eq!(a.mean(), [1.5 / 4.0, 0.25, 1.5 / 4.0]);
    }
}
