//! Rigid keyframe animation: glTF TRS channels evaluated exactly at any real
//! time `t` (paths live at continuous times: motion blur, time perturbation).
//!
//! Interpolation follows the glTF 2.0 specification, Appendix C: `STEP`,
//! `LINEAR` (rotations by shortest-arc slerp of unit quaternions) and
//! `CUBICSPLINE` (Hermite with in/out tangents scaled by the key interval).
//! Before the first key the first value holds; after the last, the last.

use glam::{Affine3A, Quat, Vec3, Vec3A};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Interpolation {
    Step,
    Linear,
    CubicSpline,
}

/// Values a track can carry. `blend` is the LINEAR rule; `hermite` the
/// CUBICSPLINE one; `finish` renormalises where the value space needs it.
pub trait Keyable: Copy + PartialEq {
    fn blend(a: Self, b: Self, s: f32) -> Self;
    fn hermite(v0: Self, out0: Self, v1: Self, in1: Self, s: f32, dt: f32) -> Self;
    fn is_zero(self) -> bool;
}

impl Keyable for Vec3 {
    fn blend(a: Self, b: Self, s: f32) -> Self {
        a.lerp(b, s)
    }
    fn hermite(v0: Self, out0: Self, v1: Self, in1: Self, s: f32, dt: f32) -> Self {
        let (s2, s3) = (s * s, s * s * s);
        v0 * (2.0 * s3 - 3.0 * s2 + 1.0)
            + out0 * (dt * (s3 - 2.0 * s2 + s))
            + v1 * (-2.0 * s3 + 3.0 * s2)
            + in1 * (dt * (s3 - s2))
    }
    fn is_zero(self) -> bool {
        self == Vec3::ZERO
    }
}

impl Keyable for Quat {
    /// Shortest-arc slerp: flip `b` into `a`'s hemisphere first (q and −q are
    /// the same rotation; without the flip a near-180° key pair can spin the
    /// long way round).
    fn blend(a: Self, b: Self, s: f32) -> Self {
        let mut b = b;
        let mut d = a.dot(b);
        if d < 0.0 {
            b = -b;
            d = -d;
        }
        if d > 0.9995 {
            // Nearly parallel: nlerp is exact to f32 precision and avoids 0/0.
            return Quat::from_vec4(a.to_array().into()).lerp(b, s).normalize();
        }
        let theta = d.clamp(-1.0, 1.0).acos();
        let sin_t = theta.sin();
        let wa = ((1.0 - s) * theta).sin() / sin_t;
        let wb = (s * theta).sin() / sin_t;
        Quat::from_xyzw(
            wa * a.x + wb * b.x,
            wa * a.y + wb * b.y,
            wa * a.z + wb * b.z,
            wa * a.w + wb * b.w,
        )
        .normalize()
    }
    fn hermite(v0: Self, out0: Self, v1: Self, in1: Self, s: f32, dt: f32) -> Self {
        let (s2, s3) = (s * s, s * s * s);
        let c = |q: Quat| glam::Vec4::from(q.to_array());
        let v = c(v0) * (2.0 * s3 - 3.0 * s2 + 1.0)
            + c(out0) * (dt * (s3 - 2.0 * s2 + s))
            + c(v1) * (-2.0 * s3 + 3.0 * s2)
            + c(in1) * (dt * (s3 - s2));
        let q = Quat::from_vec4(v);
        if q.length_squared() > 0.0 { q.normalize() } else { v0 }
    }
    fn is_zero(self) -> bool {
        self.to_array() == [0.0; 4]
    }
}

/// One animation channel: key times (seconds, strictly increasing after
/// validation) and values. For `CubicSpline`, `values` holds triples
/// (in-tangent, value, out-tangent) per key, exactly as glTF stores them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Track<T> {
    pub times: Vec<f32>,
    pub values: Vec<T>,
    pub interpolation: Interpolation,
}

/// Why a track could not be built.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TrackError {
    Empty,
    CountMismatch { times: usize, values: usize, per_key: usize },
    TimesNotIncreasing { index: usize },
    NonFinite { index: usize },
}

impl std::fmt::Display for TrackError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TrackError::Empty => write!(f, "animation sampler has no keyframes"),
            TrackError::CountMismatch { times, values, per_key } => write!(
                f,
                "animation sampler has {times} key times but {values} output values (expected {})",
                times * per_key
            ),
            TrackError::TimesNotIncreasing { index } => {
                write!(f, "animation key time {index} is not greater than the previous one")
            }
            TrackError::NonFinite { index } => {
                write!(f, "animation key {index} has a non-finite time or value")
            }
        }
    }
}
impl std::error::Error for TrackError {}

impl<T: Keyable> Track<T> {
    pub fn new(times: Vec<f32>, values: Vec<T>, interpolation: Interpolation) -> Result<Self, TrackError> {
        if times.is_empty() {
            return Err(TrackError::Empty);
        }
        let per_key = if interpolation == Interpolation::CubicSpline { 3 } else { 1 };
        if values.len() != times.len() * per_key {
            return Err(TrackError::CountMismatch { times: times.len(), values: values.len(), per_key });
        }
        for (i, t) in times.iter().enumerate() {
            if !t.is_finite() {
                return Err(TrackError::NonFinite { index: i });
            }
            if i > 0 && *t <= times[i - 1] {
                return Err(TrackError::TimesNotIncreasing { index: i });
            }
        }
        Ok(Track { times, values, interpolation })
    }

    fn per_key(&self) -> usize {
        if self.interpolation == Interpolation::CubicSpline { 3 } else { 1 }
    }
    /// Value of key `i` (the middle element of a cubic triple).
    fn value(&self, i: usize) -> T {
        match self.interpolation {
            Interpolation::CubicSpline => self.values[3 * i + 1],
            _ => self.values[i],
        }
    }

    /// Index of the segment [t_i, t_{i+1}) containing `t`, clamped to the key range.
    fn segment(&self, t: f32) -> usize {
        // partition_point: first key with time > t.
        let n = self.times.partition_point(|&k| k <= t);
        n.saturating_sub(1).min(self.times.len() - 1)
    }

    pub fn eval(&self, t: f32) -> T {
        let n = self.times.len();
        if n == 1 || t <= self.times[0] {
            return self.value(0);
        }
        if t >= self.times[n - 1] {
            return self.value(n - 1);
        }
        let i = self.segment(t);
        let (t0, t1) = (self.times[i], self.times[i + 1]);
        let dt = t1 - t0;
        let s = ((t - t0) / dt).clamp(0.0, 1.0);
        match self.interpolation {
            Interpolation::Step => self.value(i),
            Interpolation::Linear => T::blend(self.value(i), self.value(i + 1), s),
            Interpolation::CubicSpline => {
                let out0 = self.values[3 * i + 2];
                let in1 = self.values[3 * (i + 1)];
                T::hermite(self.value(i), out0, self.value(i + 1), in1, s, dt)
            }
        }
    }

    /// Whether the value can differ anywhere in [t0, t1] (exact for STEP and
    /// LINEAR; for CUBICSPLINE any non-zero tangent in range counts as motion).
    pub fn varies_in(&self, t0: f32, t1: f32) -> bool {
        let n = self.times.len();
        // A single instant never varies (a zero-shutter frame is rendered at
        // one pose whether or not it falls between keys).
        if n == 1 || t1 <= t0 || t1 <= self.times[0] || t0 >= self.times[n - 1] {
            return false;
        }
        let lo = self.segment(t0);
        let hi = match self.interpolation {
            // STEP holds v_i over [t_i, t_{i+1}); only keys reached matter.
            Interpolation::Step => self.segment(t1),
            _ => (self.segment(t1) + 1).min(n - 1),
        };
        let v0 = self.value(lo);
        for i in lo..=hi {
            if self.value(i) != v0 {
                return true;
            }
            if self.interpolation == Interpolation::CubicSpline {
                let k = self.per_key() * i;
                if !self.values[k].is_zero() || !self.values[k + 2].is_zero() {
                    return true;
                }
            }
        }
        false
    }

    /// Key times strictly inside (t0, t1).
    pub fn keys_in(&self, t0: f32, t1: f32) -> impl Iterator<Item = f32> + '_ {
        self.times.iter().copied().filter(move |&k| k > t0 && k < t1)
    }
}

/// A node's rest pose as translation, rotation, scale.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trs {
    pub translation: Vec3,
    pub rotation: Quat,
    pub scale: Vec3,
}

impl Default for Trs {
    fn default() -> Self {
        Trs { translation: Vec3::ZERO, rotation: Quat::IDENTITY, scale: Vec3::ONE }
    }
}

impl Trs {
    pub fn matrix(&self) -> Affine3A {
        Affine3A::from_scale_rotation_translation(self.scale, self.rotation.normalize(), self.translation)
    }
}

/// One node of a hierarchy: its rest transform and any animation channels
/// overriding parts of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NodeMotion {
    /// The node's local matrix when nothing animates it (glTF allows a
    /// `matrix` that need not be TRS-decomposable on static nodes).
    pub rest_matrix: Affine3A,
    pub rest: Trs,
    pub translation: Option<Track<Vec3>>,
    pub rotation: Option<Track<Quat>>,
    pub scale: Option<Track<Vec3>>,
}

impl NodeMotion {
    pub fn fixed(m: Affine3A) -> Self {
        let (s, r, t) = m.to_scale_rotation_translation();
        NodeMotion {
            rest_matrix: m,
            rest: Trs { translation: t, rotation: r, scale: s },
            translation: None,
            rotation: None,
            scale: None,
        }
    }
    pub fn from_trs(trs: Trs) -> Self {
        NodeMotion { rest_matrix: trs.matrix(), rest: trs, translation: None, rotation: None, scale: None }
    }
    pub fn is_animated(&self) -> bool {
        self.translation.is_some() || self.rotation.is_some() || self.scale.is_some()
    }
    pub fn local(&self, t: f32) -> Affine3A {
        if !self.is_animated() {
            return self.rest_matrix;
        }
        let trs = Trs {
            translation: self.translation.as_ref().map_or(self.rest.translation, |k| k.eval(t)),
            rotation: self.rotation.as_ref().map_or(self.rest.rotation, |k| k.eval(t)),
            scale: self.scale.as_ref().map_or(self.rest.scale, |k| k.eval(t)),
        };
        trs.matrix()
    }
    pub fn varies_in(&self, t0: f32, t1: f32) -> bool {
        self.translation.as_ref().is_some_and(|k| k.varies_in(t0, t1))
            || self.rotation.as_ref().is_some_and(|k| k.varies_in(t0, t1))
            || self.scale.as_ref().is_some_and(|k| k.varies_in(t0, t1))
    }
    /// Whether the scale channel changes in the window: scale is not rigid, so
    /// area-based densities need a Jacobian (algorithm.md §7.4).
    pub fn scale_varies_in(&self, t0: f32, t1: f32) -> bool {
        self.scale.as_ref().is_some_and(|k| k.varies_in(t0, t1))
    }
    fn key_times(&self) -> Vec<f32> {
        let mut v = Vec::new();
        if let Some(k) = &self.translation {
            v.extend_from_slice(&k.times);
        }
        if let Some(k) = &self.rotation {
            v.extend_from_slice(&k.times);
        }
        if let Some(k) = &self.scale {
            v.extend_from_slice(&k.times);
        }
        v
    }
}

/// Object-to-world transform M(t): the product of a node's ancestors' local
/// transforms, root first, evaluated at any real time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnimatedTransform {
    /// Root first, the object's own node last.
    pub chain: Vec<NodeMotion>,
    /// Cached product when no node in the chain is animated, so static
    /// objects never pay for interpolation.
    fixed: Option<Affine3A>,
}

impl AnimatedTransform {
    pub fn new(chain: Vec<NodeMotion>) -> Self {
        let fixed = if chain.iter().any(|n| n.is_animated()) {
            None
        } else {
            Some(chain.iter().fold(Affine3A::IDENTITY, |acc, n| acc * n.rest_matrix))
        };
        AnimatedTransform { chain, fixed }
    }
    pub fn fixed(m: Affine3A) -> Self {
        AnimatedTransform::new(vec![NodeMotion::fixed(m)])
    }
    pub fn identity() -> Self {
        Self::fixed(Affine3A::IDENTITY)
    }
    /// The transform when no node of the chain has any animation channel.
    pub fn as_fixed(&self) -> Option<Affine3A> {
        self.fixed
    }
    pub fn eval(&self, t: f32) -> Affine3A {
        if let Some(m) = self.fixed {
            return m;
        }
        self.chain.iter().fold(Affine3A::IDENTITY, |acc, n| acc * n.local(t))
    }
    pub fn varies_in(&self, t0: f32, t1: f32) -> bool {
        self.fixed.is_none() && self.chain.iter().any(|n| n.varies_in(t0, t1))
    }
    pub fn scale_varies_in(&self, t0: f32, t1: f32) -> bool {
        self.chain.iter().any(|n| n.scale_varies_in(t0, t1))
    }
    /// All key times of the chain inside (t0, t1), sorted.
    pub fn keys_in(&self, t0: f32, t1: f32) -> Vec<f32> {
        let mut v: Vec<f32> =
            self.chain.iter().flat_map(|n| n.key_times()).filter(|&k| k > t0 && k < t1).collect();
        v.sort_by(f32::total_cmp);
        v.dedup();
        v
    }

    /// World bounds of an object-space box over the whole window [t0, t1]:
    /// the union of the box transformed at the window ends, at every key
    /// time inside and at 16 sub-steps of each key interval, padded by the
    /// largest chord-to-arc gap of a rotation step (1 − cos(Δθ/2) of the
    /// box's radius) so an interpolated pose between samples stays inside.
    pub fn bounds_over(&self, lo: Vec3A, hi: Vec3A, t0: f32, t1: f32) -> (Vec3A, Vec3A) {
        let corners = |m: Affine3A| {
            (0..8).map(move |i| {
                let c = Vec3A::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                );
                m.transform_point3a(c)
            })
        };
        let mut bmin = Vec3A::splat(f32::INFINITY);
        let mut bmax = Vec3A::splat(f32::NEG_INFINITY);
        if !self.varies_in(t0, t1) {
            for c in corners(self.eval(t0)) {
                bmin = bmin.min(c);
                bmax = bmax.max(c);
            }
            return (bmin, bmax);
        }
        let mut times = vec![t0];
        times.extend(self.keys_in(t0, t1));
        times.push(t1);
        let mut samples = Vec::new();
        for w in times.windows(2) {
            for j in 0..16 {
                samples.push(w[0] + (w[1] - w[0]) * j as f32 / 16.0);
            }
        }
        samples.push(t1);
        let mut max_step_angle = 0.0f32;
        let mut prev: Option<Affine3A> = None;
        let mut radius = 0.0f32;
        for &t in &samples {
            let m = self.eval(t);
            for c in corners(m) {
                bmin = bmin.min(c);
                bmax = bmax.max(c);
            }
            radius = radius.max(m.matrix3.x_axis.length().max(m.matrix3.y_axis.length()).max(m.matrix3.z_axis.length()));
            if let Some(p) = prev {
                let (_, rp, _) = p.to_scale_rotation_translation();
                let (_, rm, _) = m.to_scale_rotation_translation();
                max_step_angle = max_step_angle.max(rp.angle_between(rm));
            }
            prev = Some(m);
        }
        let half_diag = (hi - lo).length() * 0.5 + lo.abs().max(hi.abs()).length();
        let pad = radius * half_diag * (1.0 - (max_step_angle * 0.5).cos()) + (bmax - bmin).max_element() * 1e-4;
        (bmin - Vec3A::splat(pad), bmax + Vec3A::splat(pad))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn v(x: f32) -> Vec3 {
        Vec3::new(x, 0.0, 0.0)
    }

    #[test]
    fn linear_at_and_between_keys_and_clamped_outside() {
        let k = Track::new(vec![1.0, 2.0, 4.0], vec![v(0.0), v(10.0), v(30.0)], Interpolation::Linear).unwrap();
        assert_eq!(k.eval(1.0), v(0.0));
        assert_eq!(k.eval(2.0), v(10.0));
        assert_eq!(k.eval(4.0), v(30.0));
        assert!((k.eval(1.5).x - 5.0).abs() < 1e-5);
        assert!((k.eval(3.0).x - 20.0).abs() < 1e-5);
        assert_eq!(k.eval(-5.0), v(0.0), "before first key the first value holds");
        assert_eq!(k.eval(100.0), v(30.0), "after last key the last value holds");
    }

    #[test]
    fn step_holds_until_next_key() {
        let k = Track::new(vec![0.0, 1.0], vec![v(1.0), v(2.0)], Interpolation::Step).unwrap();
        assert_eq!(k.eval(0.0), v(1.0));
        assert_eq!(k.eval(0.999), v(1.0));
        assert_eq!(k.eval(1.0), v(2.0));
        assert!(k.varies_in(0.5, 1.5));
        assert!(!k.varies_in(0.1, 0.9));
    }

    #[test]
    fn cubic_spline_hits_keys_and_uses_tangents() {
        // in, value, out per key; out-tangent 0 and in-tangent 0 => smoothstep.
        let vals = vec![v(0.0), v(0.0), v(0.0), v(0.0), v(1.0), v(0.0)];
        let k = Track::new(vec![0.0, 2.0], vals, Interpolation::CubicSpline).unwrap();
        assert_eq!(k.eval(0.0), v(0.0));
        assert_eq!(k.eval(2.0), v(1.0));
        assert!((k.eval(1.0).x - 0.5).abs() < 1e-6);
        // s = 0.25: smoothstep 3s²−2s³ = 0.15625
        assert!((k.eval(0.5).x - 0.15625).abs() < 1e-6);
        // Linear tangents (slope 0.5 per second) reproduce a straight line.
        let lin = vec![v(0.5), v(0.0), v(0.5), v(0.5), v(1.0), v(0.5)];
        let k = Track::new(vec![0.0, 2.0], lin, Interpolation::CubicSpline).unwrap();
        assert!((k.eval(0.5).x - 0.25).abs() < 1e-6);
    }

    #[test]
    fn slerp_takes_the_shortest_arc() {
        let a = Quat::from_rotation_y(0.0);
        // 350° about Y is −10°: stored with the opposite sign convention.
        let b = -Quat::from_rotation_y(-10f32.to_radians());
        let k = Track::new(vec![0.0, 1.0], vec![a, b], Interpolation::Linear).unwrap();
        let mid = k.eval(0.5);
        let expect = Quat::from_rotation_y(-5f32.to_radians());
        assert!(mid.angle_between(expect) < 1e-4, "went the long way: {mid:?}");
    }

    #[test]
    fn nearly_half_turn_is_finite_and_unit() {
        let a = Quat::IDENTITY;
        let b = Quat::from_rotation_z(179.99f32.to_radians());
        let k = Track::new(vec![0.0, 1.0], vec![a, b], Interpolation::Linear).unwrap();
        for i in 0..=100 {
            let q = k.eval(i as f32 / 100.0);
            assert!(q.is_finite() && (q.length() - 1.0).abs() < 1e-5);
        }
        let mid = k.eval(0.5);
        assert!(mid.angle_between(Quat::from_rotation_z(89.995f32.to_radians())) < 1e-3);
    }

    #[test]
    fn bad_tracks_are_refused() {
        assert_eq!(Track::<Vec3>::new(vec![], vec![], Interpolation::Linear), Err(TrackError::Empty));
        assert!(Track::new(vec![0.0, 0.0], vec![v(0.0), v(1.0)], Interpolation::Linear).is_err());
        assert!(Track::new(vec![0.0, 1.0], vec![v(0.0)], Interpolation::Linear).is_err());
        assert!(Track::new(vec![0.0, f32::NAN], vec![v(0.0), v(1.0)], Interpolation::Linear).is_err());
    }

    #[test]
    fn nested_nodes_compose_root_first() {
        let parent = NodeMotion {
            rotation: Some(
                Track::new(
                    vec![0.0, 1.0],
                    vec![Quat::IDENTITY, Quat::from_rotation_y(std::f32::consts::FRAC_PI_2)],
                    Interpolation::Linear,
                )
                .unwrap(),
            ),
            ..NodeMotion::from_trs(Trs::default())
        };
        let child = NodeMotion {
            translation: Some(Track::new(vec![0.0, 1.0], vec![v(1.0), v(2.0)], Interpolation::Linear).unwrap()),
            ..NodeMotion::from_trs(Trs::default())
        };
        let at = AnimatedTransform::new(vec![parent, child]);
        assert!(at.as_fixed().is_none());
        // t=1: child at x=2, parent rotates +90° about Y: x -> -z.
        let p = at.eval(1.0).transform_point3(Vec3::ZERO);
        assert!((p - Vec3::new(0.0, 0.0, -2.0)).length() < 1e-5, "{p:?}");
        let p = at.eval(0.5).transform_point3(Vec3::ZERO);
        let a = std::f32::consts::FRAC_PI_4;
        assert!((p - Vec3::new(1.5 * a.cos(), 0.0, -1.5 * a.sin())).length() < 1e-5, "{p:?}");
        assert!(at.varies_in(0.2, 0.3));
        assert!(!at.varies_in(1.5, 3.0), "after the last key nothing moves");
    }

    proptest! {
        #[test]
        fn bounds_over_contain_every_instant(t0 in 0.0f32..1.0, span in 0.0f32..1.0, probe in 0.0f32..1.0, ang in 0.0f32..3.1) {
            let rot = Track::new(vec![0.0, 1.0], vec![Quat::IDENTITY, Quat::from_rotation_z(ang)], Interpolation::Linear).unwrap();
            let tr = Track::new(vec![0.0, 2.0], vec![v(0.0), v(3.0)], Interpolation::Linear).unwrap();
            let n = NodeMotion { rotation: Some(rot), translation: Some(tr), ..NodeMotion::from_trs(Trs::default()) };
            let at = AnimatedTransform::new(vec![n]);
            let (lo, hi) = (Vec3A::splat(-0.5), Vec3A::new(1.5, 0.5, 0.5));
            let t1 = t0 + span;
            let (bmin, bmax) = at.bounds_over(lo, hi, t0, t1);
            let t = t0 + probe * span;
            let m = at.eval(t);
            for i in 0..8 {
                let c = Vec3A::new(if i & 1 == 0 { lo.x } else { hi.x }, if i & 2 == 0 { lo.y } else { hi.y }, if i & 4 == 0 { lo.z } else { hi.z });
                let w = m.transform_point3a(c);
                prop_assert!(w.cmpge(bmin - 1e-4).all() && w.cmple(bmax + 1e-4).all());
            }
        }
    }
}
