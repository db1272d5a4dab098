//! Error metrics of a rendered animation against a reference
//! (algorithm.md §13): per-frame relMSE and the [Fan06] TVI-weighted error,
//! a bias check on block means, and the temporal flicker error TFE with the
//! flicker index F of §13.3.
//!
//! Every metric takes linear-RGB images (what the renderer's EXRs hold) and
//! computes in f64. Definitions, fixed here once:
//!
//! * **relMSE** = mean over pixels and the three channels of
//!   (I − R)² / (R² + ε), ε = [`RELMSE_EPS`] = 0.01 (the usual definition,
//!   e.g. Rousselle et al. 2011; ε keeps black pixels from dominating).
//! * **TVI error** [Fan06] = mean over pixels of
//!   ((Y_I − Y_R)·S / tvi(Y_R·S))², Y the Rec. 709 luminance and tvi the
//!   photopic threshold-versus-intensity of Ferwerda et al. 1996 in cd/m²,
//!   with the display scale S = [`DISPLAY_WHITE_NITS`] = 100 cd/m² per unit
//!   of linear radiance (scene value 1.0 is shown as a 100-nit white, a
//!   standard SDR display). The adaptation luminance is the reference
//!   pixel's own.
//! * **TFE** (temporal flicker error of frame differences) = mean over
//!   consecutive pairs (k, k+1), pixels and channels of
//!   ((I_{k+1} − I_k) − (R_{k+1} − R_k))² / w², with the relMSE weight
//!   w² = R̄² + ε on R̄ = (R_k + R_{k+1})/2, so TFE is in relMSE units; the
//!   TVI variant uses luminance and w = tvi(S·Ȳ_R)/S.
//! * **F** (flicker index) = Σ (Δe)²/w² / Σ (e_k² + e_{k+1}²)/w² over the
//!   same pairs, pixels and channels, e = I − R: the lag-1 quantity
//!   1 − ρ₁ of the error. F ≈ 1 for error that is independent frame to
//!   frame (white temporal noise), F → 0 for error that stays put (a
//!   constant bias has F = 0), F → 2 for error that alternates. It always
//!   goes with TFE or relMSE: a perfect image has no F (reported as 0).
//!
//! Real motion is never punished: TFE compares the test's frame-to-frame
//! change with the reference's, so an exact copy of a moving reference has
//! TFE 0 whatever moves.
//!
//! One metric per file: [`image`] (the image type, luminance),
//! [`relmse`](mod@relmse), [`tvi`](mod@tvi), [`temporal`](mod@temporal)
//! (TFE, F), [`animation`](mod@animation) (the per-animation summary),
//! [`bias`] (block means), [`passes`] (a reference's per-pixel standard
//! error), [`flip`] and [`ensemble`] (the bias test over seeds).
#![warn(missing_docs)]

pub mod animation;
pub mod bias;
pub mod ensemble;
pub mod flip;
pub mod image;
pub mod passes;
pub mod relmse;
pub mod temporal;
pub mod tvi;

pub use animation::{AnimationErrors, FrameErrors, animation};
pub use bias::{BlockBias, block_bias};
#[cfg(feature = "flip")]
pub use flip::flip_ldr;
pub use flip::{HAS_FLIP, to_srgb8};
pub use image::{Image, luminance};
pub use passes::PassStats;
pub use relmse::{TRIM_FRACTION, relmse, relmse_eps, relmse_floor, relmse_trimmed};
pub use temporal::{Temporal, naive_frame_difference, temporal};
pub use tvi::{tvi, tvi_error, tvi_floor};

/// ε of relMSE's (I − R)² / (R² + ε) and of TFE's weight.
pub const RELMSE_EPS: f64 = 1e-2;
/// Display luminance, cd/m², of a linear scene value of 1.0 for the TVI error.
pub const DISPLAY_WHITE_NITS: f64 = 100.0;
/// Rec. 709 / sRGB luminance weights (the renderer's `Rgb::luminance`).
pub const LUMA: [f64; 3] = [0.212_671, 0.715_160, 0.072_169];

#[cfg(test)]
mod tests;
