//! Punctual lights (`KHR_lights_punctual`): point, spot and directional
//! lights on nodes, emitting along the node's −Z, following the node's
//! motion M(t) (conventions.md, "Materials and lights").
//!
//! The scene keeps the file's numbers (candela for point and spot, lux for
//! directional, times the linear `color`); [`LightUnits`] says how they
//! become radiometric quantities (W/sr and W/m²), so one scene file can be
//! rendered either way and `render.json` records which.

use serde::{Deserialize, Serialize};
use sweep_math::{AnimatedTransform, Rgb, Vec3A};

/// How glTF's photometric light units become the renderer's radiometric ones.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LightUnits {
    /// W/sr = cd / 683 and W/m² = lx / 683: Blender's exporter writes
    /// cd = 683·P/(4π) for a lamp of P watts and lx = 683·S for a sun of
    /// strength S, and Cycles renders those lamps with I = P/(4π) W/sr and
    /// E = S W/m², so dividing by 683 (as Blender's importer does) renders a
    /// Blender export as Cycles does.
    #[default]
    Blender,
    /// The numbers are taken as they are: 1 cd renders as 1 W/sr, 1 lx as 1 W/m².
    Literal,
}

impl LightUnits {
    /// Radiometric units per unit of the file (W/sr per cd, W/m² per lx).
    pub fn scale(self) -> f32 {
        match self {
            LightUnits::Blender => 1.0 / 683.0,
            LightUnits::Literal => 1.0,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            LightUnits::Blender => "blender",
            LightUnits::Literal => "literal",
        }
    }
    pub fn parse(s: &str) -> Option<LightUnits> {
        match s {
            "blender" => Some(LightUnits::Blender),
            "literal" => Some(LightUnits::Literal),
            _ => None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    /// Emits the same intensity in every direction.
    Point,
    /// A point light restricted to a cone about the node's −Z: full
    /// intensity within `inner` radians of the axis, none beyond `outer`,
    /// and the specification's smooth falloff in between (see [`spot_falloff`]).
    Spot { inner: f32, outer: f32 },
    /// Parallel light travelling along the node's −Z (a sun).
    Directional,
}

#[derive(Clone, Debug)]
pub struct PunctualLight {
    pub name: String,
    pub kind: LightKind,
    /// `color` × `intensity` as written in the file, per linear RGB channel:
    /// candela for point and spot lights, lux for directional ones.
    pub intensity: Rgb,
    /// Point and spot: no light reaches points at distance ≥ `range`
    /// (within it, the inverse-square law holds exactly).
    pub range: Option<f32>,
    pub transform: AnimatedTransform,
}

impl PunctualLight {
    /// World position and unit emission axis (the node's −Z) at time `t`.
    /// Scale does not change a light (KHR_lights_punctual: only the node's
    /// position and orientation apply), so the axis is renormalised.
    pub fn frame(&self, t: f32) -> (Vec3A, Vec3A) {
        let m = self.transform.eval(t);
        (m.translation, m.matrix3.mul_vec3a(-Vec3A::Z).normalize_or(-Vec3A::Z))
    }

    /// Angular factor toward a direction at cosine `cos_axis` from the axis
    /// (1 for point and directional lights).
    pub fn angular(&self, cos_axis: f32) -> f32 {
        match self.kind {
            LightKind::Spot { inner, outer } => spot_falloff(inner.cos(), outer.cos(), cos_axis),
            _ => 1.0,
        }
    }

    /// Whether a point at distance `d` is within the light's range.
    pub fn reaches(&self, d: f32) -> bool {
        self.range.is_none_or(|r| d < r)
    }

    pub fn is_delta_position(&self) -> bool {
        !matches!(self.kind, LightKind::Directional)
    }

    /// ∫ angular(ω) dω over the sphere: 4π for a point light; for a spot,
    /// 2π[(1 − cos_inner) + (cos_inner − cos_outer)/3] (the squared linear
    /// ramp in cos θ integrates to a third of its width).
    pub fn solid_angle(&self) -> f32 {
        match self.kind {
            LightKind::Point => 4.0 * std::f32::consts::PI,
            LightKind::Spot { inner, outer } => {
                let (ci, co) = (inner.cos(), outer.cos());
                let w = (ci - co).max(SPOT_MIN_WIDTH);
                std::f32::consts::TAU * ((1.0 - ci) + w / 3.0)
            }
            LightKind::Directional => 0.0,
        }
    }
}

/// Narrowest falloff band in cos θ (the specification's `max(0.001, …)`),
/// so equal cone angles give a hard edge without dividing by zero.
pub const SPOT_MIN_WIDTH: f32 = 0.001;

/// KHR_lights_punctual's spot attenuation: with
/// s = 1 / max(0.001, cos_inner − cos_outer), the factor is
/// clamp((cos θ − cos_outer)·s, 0, 1)², i.e. 1 inside the inner cone, 0
/// outside the outer one, a squared linear ramp in cos θ between.
pub fn spot_falloff(cos_inner: f32, cos_outer: f32, cos_theta: f32) -> f32 {
    let s = 1.0 / (cos_inner - cos_outer).max(SPOT_MIN_WIDTH);
    let a = ((cos_theta - cos_outer) * s).clamp(0.0, 1.0);
    a * a
}
