//! Pinhole camera: image point (pixels, (0,0) top-left) to a world ray at a
//! time, with the camera's pose taken at that same time.

use sweep_math::{Ray, Vec3A};
use sweep_scene::Camera;

/// A pinhole camera for one image size: image points to rays and back.
#[derive(Clone, Debug)]
pub struct CameraModel {
    /// The scene's camera (its pose is animated).
    pub camera: Camera,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    tan_half_y: f32,
    aspect: f32,
}

impl CameraModel {
    /// The camera model of `camera` for a `width`×`height` image.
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

    /// The primary ray through image point (x, y) at `time`, from the camera pose at that time.
    pub fn ray(&self, x: f32, y: f32, time: f32) -> Ray {
        let m = self.camera.transform.eval(time);
        let d = m.transform_vector3a(self.local_dir(x, y)).normalize();
        Ray::new(m.translation, d, time)
    }
}

/// Where a world point lands on the image, seen from the camera at `time`.
#[derive(Clone, Copy, Debug)]
pub struct Projection {
    /// Image point, pixels.
    pub pixel: [f32; 2],
    /// The camera position at that time.
    pub eye: Vec3A,
    /// Unit direction from the eye to the point.
    pub dir: Vec3A,
    /// Squared distance from the eye to the point.
    pub dist2: f32,
    /// Cosine between `dir` and the optical axis.
    pub cos_axis: f32,
}

impl CameraModel {
    /// Focal length in pixels (the same for x and y: square pixels).
    pub fn focal_px(&self) -> f32 {
        self.height as f32 / (2.0 * self.tan_half_y)
    }
    /// Angle subtended by one pixel at the image centre, radians.
    pub fn rad_per_pixel(&self) -> f32 {
        1.0 / self.focal_px()
    }

    /// Where `p` lands on the image at `time`, if in front of the camera and on the film.
    pub fn project(&self, p: Vec3A, time: f32) -> Option<Projection> {
        let m = self.camera.transform.eval(time);
        let eye = m.translation;
        let inv = m.inverse();
        let local = inv.transform_point3a(p);
        if !(local.z < 0.0) {
            return None;
        }
        let sx = local.x / -local.z;
        let sy = local.y / -local.z;
        let x = (sx / (self.tan_half_y * self.aspect) + 1.0) * 0.5 * self.width as f32;
        let y = (1.0 - sy / self.tan_half_y) * 0.5 * self.height as f32;
        if !(x >= 0.0 && y >= 0.0 && x < self.width as f32 && y < self.height as f32) {
            return None;
        }
        let to = p - eye;
        let dist2 = to.length_squared();
        if !(dist2 > 0.0) {
            return None;
        }
        let dir = to / dist2.sqrt();
        let ll = local.length();
        let cos_axis = -local.z / ll;
        Some(Projection { pixel: [x, y], eye, dir, dist2, cos_axis })
    }

    /// Pixel-area density per unit surface area at a point with geometric
    /// normal `ng` (du/dA for a pinhole: f² |cos_y| / (cos³θ r²)): the
    /// camera term W_e·G of a path, normalised so a pixel's value is the mean
    /// radiance over its area.
    pub fn importance_area(&self, pr: &Projection, ng: Vec3A) -> f32 {
        let f = self.focal_px();
        let c3 = pr.cos_axis * pr.cos_axis * pr.cos_axis;
        f * f * ng.dot(pr.dir).abs() / (c3 * pr.dist2)
    }
}
