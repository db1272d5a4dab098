//! Pinhole camera: image point (pixels, (0,0) top-left) to a world ray at a
//! time, with the camera's pose taken at that same time.

use sweep_math::{Ray, Vec3A};
use sweep_scene::Camera;

#[derive(Clone, Debug)]
pub struct CameraModel {
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    tan_half_y: f32,
    aspect: f32,
}

impl CameraModel {
    pub fn new(camera: Camera, width: u32, height: u32) -> Self {
        let tan_half_y = (camera.yfov * 0.5).tan();
        CameraModel { camera, width, height, tan_half_y, aspect: width as f32 / height as f32 }
    }

    /// Camera-space direction (not normalised, z = −1) through image point (x, y).
    #[inline]
    pub fn local_dir(&self, x: f32, y: f32) -> Vec3A {
        let sx = (2.0 * x / self.width as f32 - 1.0) * self.tan_half_y * self.aspect;
        let sy = (1.0 - 2.0 * y / self.height as f32) * self.tan_half_y;
        Vec3A::new(sx, sy, -1.0)
    }

    pub fn ray(&self, x: f32, y: f32, time: f32) -> Ray {
        let m = self.camera.transform.eval(time);
        let d = m.transform_vector3a(self.local_dir(x, y)).normalize();
        Ray::new(m.translation, d, time)
    }
}
