//! L4: the wire. `proto/sweep/v1/sweep.proto` compiled at build time (protox
//! + tonic-prost-build, no system protoc), the conversions between the wire
//! and the job domain ([`convert`], the only place they meet), the result
//! codec, the auth/version interceptor, and the one mapping between our
//! errors and `tonic::Status`.
#![warn(missing_docs)]

pub mod bundle;
pub mod codec;
pub mod convert;
pub mod error;
pub mod meta;
pub mod watch;

/// The generated messages and services of `proto/sweep/v1/sweep.proto`
/// (documented there; prost copies the .proto comments it finds).
#[allow(clippy::all, missing_docs)]
pub mod pb {
    tonic::include_proto!("sweep.v1");
}

pub use error::ApiError;

/// Bumped on any incompatible change to the protocol.
/// 3: the preprocess is farmed out to workers (TaskGrant.preparation).
pub const PROTOCOL_VERSION: u32 = 3;
/// Largest data chunk a peer may send in a stream.
pub const MAX_CHUNK_BYTES: usize = 1 << 20;
/// Explicit message size limit, both directions (a chunk plus framing).
pub const MAX_MESSAGE_BYTES: usize = 4 << 20;

/// A required message field, or INVALID_ARGUMENT naming it.
pub fn required<T>(v: Option<T>, what: &str) -> Result<T, ApiError> {
    v.ok_or_else(|| ApiError::Invalid(format!("missing field {what}")))
}
