//! The one mapping between sweep's errors and gRPC status codes
//! (docs/distributed.md, "Status codes").

use tonic::{Code, Status};

/// Every error the service reports, each with one gRPC code (and a reason
/// in the metadata where a code is shared), so that a peer decodes the very
/// variant that was sent.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ApiError {
    /// Missing or wrong token.
    #[error("{0}")]
    Unauthenticated(String),
    /// A valid token without the right: a worker's token asking an operator's action.
    #[error("{0}")]
    Forbidden(String),
    /// The peer speaks another protocol version.
    #[error("protocol version {got}, this coordinator speaks {want}: upgrade the older side")]
    Version {
        /// The version the peer sent.
        got: u32,
        /// The version this side speaks.
        want: u32,
    },
    /// The lease is not live (expired, revoked, never granted, another run).
    #[error("{0}")]
    StaleLease(String),
    /// The worker id is not registered with this coordinator run: register again.
    #[error("unknown worker {0}: register again")]
    UnknownWorker(u64),
    /// A malformed request or result (wrong dimensions, non-finite values, bad stream).
    #[error("{0}")]
    Invalid(String),
    /// Bytes corrupted in transit (chunk CRC or whole-result digest mismatch).
    #[error("{0}")]
    DataLoss(String),
    /// No such blob (a digest the coordinator does not serve).
    #[error("{0}")]
    NotFound(String),
    /// The job is on hold (the message says why).
    #[error("{0}")]
    Held(String),
    /// Too many concurrent uploads: retry after the given delay.
    #[error("busy; retry after {retry_after_ms} ms")]
    Busy {
        /// How long to wait before retrying, ms.
        retry_after_ms: u32,
    },
    /// The coordinator cannot serve now (starting, stopping): retry.
    #[error("{0}")]
    Unavailable(String),
    /// The job is being prepared (the coordinator runs the preprocess): an
    /// expected wait at the start of every PMC-ER job, not a fault.
    #[error("{0}")]
    Preparing(String),
    /// A fault on the coordinator's side (a panicked handler, a failed write).
    #[error("{0}")]
    Internal(String),
}

/// Metadata key: [`ApiError::Busy`]'s delay, ms.
pub const RETRY_AFTER: &str = "sweep-retry-after-ms";
/// Metadata key: which variant a status that shares its code with others is.
pub const REASON: &str = "sweep-reason";
/// The numbers a variant carries besides its message, so that decoding a
/// status gives back the very error that was encoded (not a placeholder).
pub const VERSION_GOT: &str = "sweep-version-got";
/// Metadata key: [`ApiError::Version`]'s `want`.
pub const VERSION_WANT: &str = "sweep-version-want";
/// Metadata key: [`ApiError::UnknownWorker`]'s id.
pub const WORKER_ID: &str = "sweep-worker-id";

impl ApiError {
    /// The gRPC code this error travels under.
    pub fn code(&self) -> Code {
        match self {
            ApiError::Unauthenticated(_) => Code::Unauthenticated,
            ApiError::Forbidden(_) => Code::PermissionDenied,
            ApiError::Version { .. } => Code::FailedPrecondition,
            ApiError::StaleLease(_) => Code::FailedPrecondition,
            ApiError::UnknownWorker(_) => Code::NotFound,
            ApiError::Invalid(_) => Code::InvalidArgument,
            ApiError::DataLoss(_) => Code::DataLoss,
            ApiError::NotFound(_) => Code::NotFound,
            ApiError::Held(_) => Code::FailedPrecondition,
            ApiError::Busy { .. } => Code::ResourceExhausted,
            ApiError::Unavailable(_) | ApiError::Preparing(_) => Code::Unavailable,
            ApiError::Internal(_) => Code::Internal,
        }
    }
    fn reason(&self) -> &'static str {
        match self {
            ApiError::Unauthenticated(_) => "unauthenticated",
            ApiError::Forbidden(_) => "forbidden",
            ApiError::Version { .. } => "version",
            ApiError::StaleLease(_) => "stale-lease",
            ApiError::UnknownWorker(_) => "unknown-worker",
            ApiError::Invalid(_) => "invalid",
            ApiError::DataLoss(_) => "data-loss",
            ApiError::NotFound(_) => "not-found",
            ApiError::Held(_) => "held",
            ApiError::Busy { .. } => "busy",
            ApiError::Unavailable(_) => "unavailable",
            ApiError::Preparing(_) => "preparing",
            ApiError::Internal(_) => "internal",
        }
    }
    /// Worth retrying the same call later (the coordinator restarting, busy).
    pub fn is_transient(&self) -> bool {
        matches!(self, ApiError::Unavailable(_) | ApiError::Preparing(_) | ApiError::Busy { .. } | ApiError::Internal(_))
    }
}

impl From<ApiError> for Status {
    fn from(e: ApiError) -> Status {
        let mut s = Status::new(e.code(), e.to_string());
        if let Ok(v) = e.reason().parse() {
            s.metadata_mut().insert(REASON, v);
        }
        let numbers: Vec<(&'static str, u64)> = match e {
            ApiError::Busy { retry_after_ms } => vec![(RETRY_AFTER, retry_after_ms as u64)],
            ApiError::Version { got, want } => vec![(VERSION_GOT, got as u64), (VERSION_WANT, want as u64)],
            ApiError::UnknownWorker(id) => vec![(WORKER_ID, id)],
            _ => Vec::new(),
        };
        for (k, n) in numbers {
            if let Ok(v) = n.to_string().parse() {
                s.metadata_mut().insert(k, v);
            }
        }
        s
    }
}

impl From<&Status> for ApiError {
    fn from(s: &Status) -> ApiError {
        let msg = s.message().to_string();
        let reason = s.metadata().get(REASON).and_then(|v| v.to_str().ok()).unwrap_or("");
        let number = |k: &str| -> Option<u64> { s.metadata().get(k)?.to_str().ok()?.parse().ok() };
        let narrow = |k: &str| number(k).and_then(|n| u32::try_from(n).ok());
        match (s.code(), reason) {
            (Code::Unauthenticated, _) => ApiError::Unauthenticated(msg),
            (Code::PermissionDenied, _) => ApiError::Forbidden(msg),
            (Code::FailedPrecondition, "version") => ApiError::Version {
                got: narrow(VERSION_GOT).unwrap_or(0),
                want: narrow(VERSION_WANT).unwrap_or(crate::PROTOCOL_VERSION),
            },
            (Code::FailedPrecondition, "held") => ApiError::Held(msg),
            (Code::FailedPrecondition, _) => ApiError::StaleLease(msg),
            (Code::NotFound, "unknown-worker") => ApiError::UnknownWorker(number(WORKER_ID).unwrap_or(0)),
            (Code::NotFound, _) => ApiError::NotFound(msg),
            (Code::InvalidArgument, _) | (Code::OutOfRange, _) => ApiError::Invalid(msg),
            (Code::DataLoss, _) => ApiError::DataLoss(msg),
            (Code::ResourceExhausted, _) => ApiError::Busy { retry_after_ms: narrow(RETRY_AFTER).unwrap_or(1000) },
            (Code::Unavailable, "preparing") => ApiError::Preparing(msg),
            (Code::Unavailable, _) | (Code::Cancelled, _) | (Code::DeadlineExceeded, _) | (Code::Unknown, _) => {
                ApiError::Unavailable(msg)
            }
            _ => ApiError::Internal(msg),
        }
    }
}

impl From<Status> for ApiError {
    fn from(s: Status) -> ApiError {
        ApiError::from(&s)
    }
}

impl From<sweep_job::Refusal> for ApiError {
    fn from(r: sweep_job::Refusal) -> ApiError {
        match r {
            sweep_job::Refusal::NoSuchTask(_) => ApiError::Invalid(r.to_string()),
            _ => ApiError::StaleLease(r.to_string()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One value of every variant. The match makes a new variant a compile
    /// error here until it is added to the list (and so to the round trip).
    fn every_variant() -> Vec<ApiError> {
        let all = vec![
            ApiError::Unauthenticated("no token".into()),
            ApiError::Forbidden("operators only".into()),
            ApiError::Version { got: 7, want: 2 },
            ApiError::StaleLease("late".into()),
            ApiError::UnknownWorker(0x0000_0003_0000_0005),
            ApiError::Invalid("bad".into()),
            ApiError::DataLoss("flip".into()),
            ApiError::NotFound("no blob".into()),
            ApiError::Held("why".into()),
            ApiError::Busy { retry_after_ms: 250 },
            ApiError::Unavailable("down".into()),
            ApiError::Preparing("preprocess".into()),
            ApiError::Internal("panicked".into()),
        ];
        let mut seen = std::collections::BTreeSet::new();
        for e in &all {
            let i = match e {
                ApiError::Unauthenticated(_) => 0,
                ApiError::Forbidden(_) => 1,
                ApiError::Version { .. } => 2,
                ApiError::StaleLease(_) => 3,
                ApiError::UnknownWorker(_) => 4,
                ApiError::Invalid(_) => 5,
                ApiError::DataLoss(_) => 6,
                ApiError::NotFound(_) => 7,
                ApiError::Held(_) => 8,
                ApiError::Busy { .. } => 9,
                ApiError::Unavailable(_) => 10,
                ApiError::Internal(_) => 11,
                ApiError::Preparing(_) => 12,
            };
            seen.insert(i);
        }
        assert_eq!(seen.len(), 13, "every variant once");
        all
    }

    /// Every variant survives error → Status → error with its code, its
    /// message and every field (the numbers travel as metadata).
    #[test]
    fn every_variant_round_trips_losslessly() {
        for e in every_variant() {
            let s: Status = e.clone().into();
            assert_eq!(s.code(), e.code(), "{e:?}");
            assert_eq!(s.message(), e.to_string(), "{e:?}");
            let back = ApiError::from(&s);
            assert_eq!(back, e, "{s:?}");
            assert_eq!(back.to_string(), s.message());
            // And through the owned conversion the clients use.
            assert_eq!(ApiError::from(s), e);
        }
    }

    /// A status from something that is not this mapping (a proxy, tonic
    /// itself) still decodes to the variant its code means, with defaults
    /// for numbers it does not carry.
    #[test]
    fn foreign_statuses_decode_by_code() {
        assert_eq!(ApiError::from(&Status::unavailable("x")), ApiError::Unavailable("x".into()));
        assert_eq!(ApiError::from(&Status::deadline_exceeded("t")), ApiError::Unavailable("t".into()));
        assert_eq!(ApiError::from(&Status::resource_exhausted("r")), ApiError::Busy { retry_after_ms: 1000 });
        assert_eq!(ApiError::from(&Status::failed_precondition("p")), ApiError::StaleLease("p".into()));
        assert_eq!(ApiError::from(&Status::aborted("a")), ApiError::Internal("a".into()));
        let mut s = Status::not_found("w");
        s.metadata_mut().insert(REASON, "unknown-worker".parse().unwrap());
        assert_eq!(ApiError::from(&s), ApiError::UnknownWorker(0));
    }
}
