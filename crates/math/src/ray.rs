//! Rays carry a time: a path lives at one instant of the image sweep.

use glam::Vec3A;

#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub o: Vec3A,
    /// Not necessarily unit length once transformed into object space:
    /// keeping it unnormalised keeps `t` shared between the two spaces.
    pub d: Vec3A,
    pub tmax: f32,
    pub time: f32,
}

impl Ray {
    pub fn new(o: Vec3A, d: Vec3A, time: f32) -> Self {
        Ray { o, d, tmax: f32::INFINITY, time }
    }
    pub fn segment(o: Vec3A, d: Vec3A, tmax: f32, time: f32) -> Self {
        Ray { o, d, tmax, time }
    }
    pub fn at(&self, t: f32) -> Vec3A {
        self.o + self.d * t
    }
}
