//! Floating-point error bounds (pbrt-v4 §6.8, "Managing rounding error").
//!
//! Ray origins are pushed off surfaces by a conservative bound on the error of
//! the computed intersection point instead of a fixed epsilon, so the same
//! scene renders the same at scale 1e-3 and 1e4.

use glam::Vec3A;

/// gamma(n) = n·ε / (1 − n·ε), ε = half an ulp of 1 (Higham 2002, §3.1).
#[inline]
pub fn gamma(n: i32) -> f32 {
    let e = f32::EPSILON * 0.5;
    (n as f32 * e) / (1.0 - n as f32 * e)
}

#[inline]
pub fn next_float_up(v: f32) -> f32 {
    if v.is_infinite() && v > 0.0 {
        return v;
    }
    let v = if v == -0.0 { 0.0 } else { v };
    let bits = v.to_bits();
    let bits = if v >= 0.0 { bits + 1 } else { bits - 1 };
    f32::from_bits(bits)
}

#[inline]
pub fn next_float_down(v: f32) -> f32 {
    if v.is_infinite() && v < 0.0 {
        return v;
    }
    let v = if v == 0.0 { -0.0 } else { v };
    let bits = v.to_bits();
    let bits = if v > 0.0 { bits - 1 } else { bits + 1 };
    f32::from_bits(bits)
}

/// Offset a spawned ray's origin `p` (with absolute error bound `p_err`) along
/// the geometric normal `n`, to the side of `w`, far enough that the new ray
/// cannot re-hit the surface it leaves (pbrt-v4 `OffsetRayOrigin`).
#[inline]
pub fn offset_ray_origin(p: Vec3A, p_err: Vec3A, n: Vec3A, w: Vec3A) -> Vec3A {
    let d = n.abs().dot(p_err);
    let mut offset = n * d;
    if w.dot(n) < 0.0 {
        offset = -offset;
    }
    let po = p + offset;
    // Round away from p so the offset survives the addition's own rounding.
    let mut out = [po.x, po.y, po.z];
    let off = [offset.x, offset.y, offset.z];
    for i in 0..3 {
        if off[i] > 0.0 {
            out[i] = next_float_up(out[i]);
        } else if off[i] < 0.0 {
            out[i] = next_float_down(out[i]);
        }
    }
    Vec3A::from_array(out)
}

/// Error bound of an affine transform of a point computed in f32
/// (pbrt-v4 `Transform::operator()(Point3fi)`): gamma(3)·(|M|·|p| + |t|).
#[inline]
pub fn transformed_point_error(m: &glam::Affine3A, p: Vec3A, p_err: Vec3A) -> Vec3A {
    let a = m.matrix3;
    let abs_cols = [a.x_axis.abs(), a.y_axis.abs(), a.z_axis.abs()];
    let ap = p.abs();
    let prop = abs_cols[0] * ap.x + abs_cols[1] * ap.y + abs_cols[2] * ap.z + m.translation.abs();
    let carried = abs_cols[0] * p_err.x + abs_cols[1] * p_err.y + abs_cols[2] * p_err.z;
    prop * gamma(3) + carried * (1.0 + gamma(3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn next_float_moves_one_ulp() {
        assert!(next_float_up(1.0) > 1.0);
        assert!(next_float_down(1.0) < 1.0);
        assert_eq!(next_float_down(next_float_up(1.0)), 1.0);
        assert!(next_float_up(0.0) > 0.0);
        assert!(next_float_down(0.0) < 0.0);
        assert!(next_float_up(-1.0) > -1.0);
    }

    #[test]
    fn offset_is_on_the_side_of_w_and_scales_with_error() {
        let n = Vec3A::Y;
        for scale in [1e-3f32, 1.0, 1e4] {
            let p = Vec3A::new(0.3, 0.0, -0.7) * scale;
            let err = Vec3A::splat(p.abs().max_element() * gamma(7));
            let up = offset_ray_origin(p, err, n, Vec3A::Y);
            let dn = offset_ray_origin(p, err, n, -Vec3A::Y);
            assert!(up.y > 0.0 && dn.y < 0.0, "scale {scale}");
            assert!(up.y.abs() < 1e-3 * scale.max(1e-3));
        }
    }
}
