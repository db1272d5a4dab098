//! L4: the wire. `proto/sweep/v1/sweep.proto` compiled at build time (protox
//! + tonic-prost-build, no system protoc), conversions between the wire and
//! the job domain, the result codec, the auth/version interceptor, and the
//! one mapping between our errors and `tonic::Status`.

pub mod bundle;
pub mod codec;
pub mod error;
pub mod meta;
pub mod watch;

#[allow(clippy::all)]
pub mod pb {
    tonic::include_proto!("sweep.v1");
}

pub use error::ApiError;

/// Bumped on any incompatible change to the protocol.
pub const PROTOCOL_VERSION: u32 = 2;
/// Largest data chunk a peer may send in a stream.
pub const MAX_CHUNK_BYTES: usize = 1 << 20;
/// Explicit message size limit, both directions (a chunk plus framing).
pub const MAX_MESSAGE_BYTES: usize = 4 << 20;

impl From<sweep_job::TaskKey> for pb::TaskKey {
    fn from(k: sweep_job::TaskKey) -> Self {
        pb::TaskKey { iteration: k.iteration, frame: k.frame }
    }
}
impl From<pb::TaskKey> for sweep_job::TaskKey {
    fn from(k: pb::TaskKey) -> Self {
        sweep_job::TaskKey { iteration: k.iteration, frame: k.frame }
    }
}
impl From<sweep_job::LeaseId> for pb::Lease {
    fn from(l: sweep_job::LeaseId) -> Self {
        pb::Lease { epoch: l.epoch, seq: l.seq }
    }
}
impl From<pb::Lease> for sweep_job::LeaseId {
    fn from(l: pb::Lease) -> Self {
        sweep_job::LeaseId { epoch: l.epoch, seq: l.seq }
    }
}

/// A required message field, or INVALID_ARGUMENT naming it.
pub fn required<T>(v: Option<T>, what: &str) -> Result<T, ApiError> {
    v.ok_or_else(|| ApiError::Invalid(format!("missing field {what}")))
}
