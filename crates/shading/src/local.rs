//! What the BSDF components return in their local shading frame (z = the
//! shading normal on the side of ωo); `bsdf.rs` turns it into world space.

use crate::bsdf::Lobe;
use sweep_math::{Rgb, Vec3A};

#[derive(Clone, Copy, Debug)]
pub struct LocalSample {
    pub wi: Vec3A,
    /// f·|cos θi|/pdf (delta lobes: ρ / the lobe's selection probability).
    pub weight: Rgb,
    /// Solid-angle pdf (delta lobes: the discrete lobe probability).
    pub pdf: f32,
    pub lobe: Lobe,
    pub delta: bool,
}
