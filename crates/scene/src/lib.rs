//! L1: the scene model, its glTF 2.0 loader, and the effect analysis that
//! decides which light-transport machinery a render needs.

pub mod builder;
pub mod effects;
pub mod error;
pub mod glass;
pub mod layering;
pub mod gltf;
pub mod model;
pub mod multiscatter;
pub mod punctual;
pub mod shade;
pub mod shapes;
pub mod tangents;
pub mod texture;
pub mod watertight;

pub use builder::SceneBuilder;
pub use effects::{Decision, Effects};
pub use error::SceneError;
pub use glass::{GlassDecision, GlassMode};
pub use layering::Layering;
pub use crate::gltf::{SceneFile, load, scene_files};
pub use model::*;
pub use punctual::{LightKind, LightUnits, PunctualLight};
pub use texture::{AlphaMask, Filter, Image, MaterialTextures, SceneTextures, TextureRef, UvTransform, Wrap};
