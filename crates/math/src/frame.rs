//! Orthonormal shading frames (z = normal), so every BSDF works locally.

use glam::Vec3A;

#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub x: Vec3A,
    pub y: Vec3A,
    pub z: Vec3A,
}

impl Frame {
    /// Branch-free basis from a unit normal (Duff et al. 2017, "Building an
    /// Orthonormal Basis, Revisited"): no singularity at any direction.
    pub fn from_z(z: Vec3A) -> Self {
        let sign = 1.0f32.copysign(z.z);
        let a = -1.0 / (sign + z.z);
        let b = z.x * z.y * a;
        let x = Vec3A::new(1.0 + sign * z.x * z.x * a, sign * b, -sign * z.x);
        let y = Vec3A::new(b, sign + z.y * z.y * a, -z.y);
        Frame { x, y, z }
    }
    pub fn to_local(&self, v: Vec3A) -> Vec3A {
        Vec3A::new(v.dot(self.x), v.dot(self.y), v.dot(self.z))
    }
    pub fn to_world(&self, v: Vec3A) -> Vec3A {
        self.x * v.x + self.y * v.y + self.z * v.z
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn frame_is_orthonormal(x in -1.0f32..1.0, y in -1.0f32..1.0, z in -1.0f32..1.0) {
            let v = Vec3A::new(x, y, z);
            prop_assume!(v.length() > 1e-3);
            let f = Frame::from_z(v.normalize());
            prop_assert!((f.x.length() - 1.0).abs() < 1e-4);
            prop_assert!((f.y.length() - 1.0).abs() < 1e-4);
            prop_assert!(f.x.dot(f.y).abs() < 1e-4);
            prop_assert!(f.x.dot(f.z).abs() < 1e-4);
            let w = Vec3A::new(0.3, -0.2, 0.9).normalize();
            prop_assert!((f.to_world(f.to_local(w)) - w).length() < 1e-4);
        }
    }
}
