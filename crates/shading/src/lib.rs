//! L2: how surfaces scatter and emit light.
//!
//! A closed set of BSDFs dispatched by `match` (the per-ray hot path), each
//! working in a local shading frame with z = shading normal.

pub mod bsdf;
pub mod conductor;
pub mod fresnel;
pub mod ggx_energy;
pub mod layer_albedo;
pub mod lights;
pub mod local;
pub mod metallic_roughness;
pub mod microfacet;
pub mod plastic;
pub mod rough_dielectric;

pub use bsdf::{Bsdf, BsdfSample, Lobe};
pub use lights::{DeltaSample, LightSample, LightSet, Sampled};
