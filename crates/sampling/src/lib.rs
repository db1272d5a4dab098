//! L0: deterministic random streams and the warps that turn uniform numbers
//! into the densities the integrators need.
//!
//! Determinism is a contract (architecture.md, "the distributed contract"):
//! a stream is a pure function of the keys it is built from (seed, frame,
//! iteration, pixel, sample, …), never of the thread or worker that runs it.
#![warn(missing_docs)]

pub mod chi2;
pub mod distribution;
pub mod mis;
pub mod padded_sobol;
pub mod rng;
pub mod sampler;
pub mod warp;

pub use distribution::Distribution1D;
pub use padded_sobol::{NetSampler, PixelNets};
pub use rng::Stream;
pub use sampler::PathSampler;
