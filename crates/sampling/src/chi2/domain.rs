//! Domains a χ² histogram is laid over: a bijection between the sampler's
//! points and the unit square, with the measure's density |dμ/du| so the
//! harness can integrate a pdf over each cell in unit coordinates.

use glam::{DVec3, Vec3A};

/// A measurable set parameterised by [0,1)².
pub trait Domain {
    /// What the sampler under test returns (a direction, a number, a point).
    type Point;
    /// Unit coordinates of a point (None: outside the domain; such a sample
    /// is counted as mass the pdf did not claim).
    fn to_unit(&self, p: &Self::Point) -> Option<[f64; 2]>;
    /// The point at unit coordinates and the density of the domain's
    /// measure there with respect to du (the Jacobian).
    fn from_unit(&self, u: [f64; 2]) -> (Self::Point, f64);
}

/// The unit sphere of directions with solid angle, in coordinates about an
/// axis: y = φ/2π around it, and x a function of c = cos θ' (the angle from
/// the axis) that blends two cumulative laws with weight w:
///
///   x(c) = w·A/(A + B) + (1 − w)·A/2,  A = 1 − c, B = s²(1 + c).
///
/// The second is the usual (cos θ, φ) grid of Mitsuba's chi2 test (uniform
/// in solid angle); the first is uniform for a lobe of angular width ~2s
/// about the axis (A/(A+B) = t²/(t² + s²), t = tan(θ'/2)). With w = ½ half
/// the cells resolve a narrow peak (a GGX lobe with α = 0.0025 spreads over
/// them instead of falling into one cell whose quadrature might miss it)
/// and half the rest of the sphere (a diffuse lobe beside it), and the
/// Jacobian stays bounded by 4π/(1 − w).
///
/// dx/dc = −2ws²/(A + B)² − (1 − w)/2, so |dω/du| = 2π/|dx/dc|; x(c) = u is a
/// quadratic in A, solved in closed form by `from_unit`.
#[derive(Clone, Copy, Debug)]
pub struct SphereDomain {
    x: DVec3,
    y: DVec3,
    z: DVec3,
    s2: f64,
    w: f64,
}

impl SphereDomain {
    /// (cos θ, φ) about +z.
    pub fn uniform() -> Self {
        Self::blend(Vec3A::Z, 1.0, 0.0)
    }
    /// Half the cells within an angle of ~2·scale about `axis` (unit).
    pub fn focused(axis: Vec3A, scale: f64) -> Self {
        Self::blend(axis, scale, 0.5)
    }
    /// The general blend (weight w ∈ [0, 1) of the focused law).
    pub fn blend(axis: Vec3A, scale: f64, w: f64) -> Self {
        let z = DVec3::new(axis.x as f64, axis.y as f64, axis.z as f64).normalize();
        let helper = if z.x.abs() > 0.9 { DVec3::Y } else { DVec3::X };
        let x = helper.cross(z).normalize();
        let y = z.cross(x);
        SphereDomain {
            x,
            y,
            z,
            s2: (scale * scale).clamp(1e-12, 1.0),
            w: w.clamp(0.0, 0.999),
        }
    }
    /// x from A = 1 − cos θ'.
    fn x_of(&self, a: f64) -> f64 {
        let b = self.s2 * (2.0 - a);
        self.w * a / (a + b) + (1.0 - self.w) * 0.5 * a
    }
    fn dxdc(&self, a: f64) -> f64 {
        let b = self.s2 * (2.0 - a);
        2.0 * self.w * self.s2 / ((a + b) * (a + b)) + 0.5 * (1.0 - self.w)
    }
}

impl Domain for SphereDomain {
    type Point = Vec3A;
    fn to_unit(&self, p: &Vec3A) -> Option<[f64; 2]> {
        let w = DVec3::new(p.x as f64, p.y as f64, p.z as f64);
        let len = w.length();
        if !(len > 0.0) || !len.is_finite() {
            return None;
        }
        let w = w / len;
        // A = 1 − cos θ' = |w − z|²/2 keeps its precision near the axis.
        let a = (0.5 * (w - self.z).length_squared()).clamp(0.0, 2.0);
        let phi = w
            .dot(self.y)
            .atan2(w.dot(self.x))
            .rem_euclid(std::f64::consts::TAU);
        Some([self.x_of(a), phi / std::f64::consts::TAU])
    }
    fn from_unit(&self, u: [f64; 2]) -> (Vec3A, f64) {
        // x·D = w·A + (1 − w)·A·D/2 with D = A(1 − s²) + 2s²:
        // q2 A² + q1 A + q0 = 0, the root in [0, 2] (stable form).
        let (s2, w, x) = (self.s2, self.w, u[0]);
        let q2 = 0.5 * (1.0 - w) * (1.0 - s2);
        let q1 = (1.0 - w) * s2 + w - x * (1.0 - s2);
        let q0 = -2.0 * s2 * x;
        let disc = (q1 * q1 - 4.0 * q2 * q0).max(0.0).sqrt();
        let a = (if q1 >= 0.0 {
            -2.0 * q0 / (q1 + disc)
        } else {
            (disc - q1) / (2.0 * q2)
        })
        .clamp(0.0, 2.0);
        let c = 1.0 - a;
        let sin = (a * (2.0 - a)).sqrt();
        let (sp, cp) = (std::f64::consts::TAU * u[1]).sin_cos();
        let v = self.x * (sin * cp) + self.y * (sin * sp) + self.z * c;
        let jac = std::f64::consts::TAU / self.dxdc(a);
        (Vec3A::new(v.x as f32, v.y as f32, v.z as f32), jac)
    }
}

/// An interval [lo, hi) of the real line with its length measure (a 1-D
/// histogram: give the harness a resolution of [n, 1]).
#[derive(Clone, Copy, Debug)]
pub struct IntervalDomain {
    /// Lower end (included).
    pub lo: f64,
    /// Upper end (excluded).
    pub hi: f64,
}

impl Domain for IntervalDomain {
    type Point = f64;
    fn to_unit(&self, p: &f64) -> Option<[f64; 2]> {
        let x = (p - self.lo) / (self.hi - self.lo);
        (0.0..1.0).contains(&x).then_some([x, 0.5])
    }
    fn from_unit(&self, u: [f64; 2]) -> (f64, f64) {
        (self.lo + u[0] * (self.hi - self.lo), self.hi - self.lo)
    }
}

/// A rectangle [x0, x1) × [y0, y1) with area measure (e.g. a 2-D offset or
/// a parameterised surface the caller maps itself).
#[derive(Clone, Copy, Debug)]
pub struct RectDomain {
    /// Lower corner (x0, y0), included.
    pub lo: [f64; 2],
    /// Upper corner (x1, y1), excluded.
    pub hi: [f64; 2],
}

impl Domain for RectDomain {
    type Point = [f64; 2];
    fn to_unit(&self, p: &[f64; 2]) -> Option<[f64; 2]> {
        let u = [0, 1].map(|i| (p[i] - self.lo[i]) / (self.hi[i] - self.lo[i]));
        u.iter().all(|v| (0.0..1.0).contains(v)).then_some(u)
    }
    fn from_unit(&self, u: [f64; 2]) -> ([f64; 2], f64) {
        let d = [self.hi[0] - self.lo[0], self.hi[1] - self.lo[1]];
        (
            [self.lo[0] + u[0] * d[0], self.lo[1] + u[1] * d[1]],
            d[0] * d[1],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_maps_round_trip_and_the_jacobian_integrates_to_4pi() {
        for (axis, s, w) in [
            (Vec3A::Z, 1.0, 0.0),
            (Vec3A::new(0.3, -0.5, 0.8).normalize(), 0.01, 0.5),
            (Vec3A::X, 0.05, 0.9),
        ] {
            let d = SphereDomain::blend(axis, s, w);
            // Midpoint rule in x (the Jacobian is smooth) — ∫ J du = 4π.
            let n = 200_000;
            let total: f64 = (0..n)
                .map(|i| d.from_unit([(i as f64 + 0.5) / n as f64, 0.3]).1)
                .sum::<f64>()
                / n as f64;
            assert!(
                (total / (4.0 * std::f64::consts::PI) - 1.0).abs() < 1e-3,
                "s {s}: {total}"
            );
            for u in [[0.1, 0.2], [0.5, 0.9], [0.97, 0.01], [0.003, 0.5]] {
                let (w, _) = d.from_unit(u);
                assert!((w.length() - 1.0).abs() < 1e-5);
                let back = d.to_unit(&w).unwrap();
                assert!(
                    (back[0] - u[0]).abs() < 1e-4 && (back[1] - u[1]).abs() < 1e-5,
                    "{u:?} → {back:?}"
                );
            }
            // The axis itself sits at x = 0.
            assert!(d.to_unit(&axis).unwrap()[0] < 1e-6);
        }
    }
}
