//! The one mapping between sweep's errors and gRPC status codes
//! (docs/distributed.md, "Status codes").

use tonic::{Code, Status};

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
    Version { got: u32, want: u32 },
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
    #[error("{0}")]
    NotFound(String),
    /// The job is on hold (the message says why).
    #[error("{0}")]
    Held(String),
    /// Too many concurrent uploads: retry after the given delay.
    #[error("busy; retry after {retry_after_ms} ms")]
    Busy { retry_after_ms: u32 },
    #[error("{0}")]
    Unavailable(String),
    #[error("{0}")]
    Internal(String),
}

pub const RETRY_AFTER: &str = "sweep-retry-after-ms";
pub const REASON: &str = "sweep-reason";

impl ApiError {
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
            ApiError::Unavailable(_) => Code::Unavailable,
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
            ApiError::Internal(_) => "internal",
        }
    }
    /// Worth retrying the same call later (the coordinator restarting, busy).
    pub fn is_transient(&self) -> bool {
        matches!(self, ApiError::Unavailable(_) | ApiError::Busy { .. } | ApiError::Internal(_))
    }
}

impl From<ApiError> for Status {
    fn from(e: ApiError) -> Status {
        let mut s = Status::new(e.code(), e.to_string());
        if let Ok(v) = e.reason().parse() {
            s.metadata_mut().insert(REASON, v);
        }
        if let ApiError::Busy { retry_after_ms } = e {
            if let Ok(v) = retry_after_ms.to_string().parse() {
                s.metadata_mut().insert(RETRY_AFTER, v);
            }
        }
        s
    }
}

impl From<&Status> for ApiError {
    fn from(s: &Status) -> ApiError {
        let msg = s.message().to_string();
        let reason = s.metadata().get(REASON).and_then(|v| v.to_str().ok()).unwrap_or("");
        match (s.code(), reason) {
            (Code::Unauthenticated, _) => ApiError::Unauthenticated(msg),
            (Code::PermissionDenied, _) => ApiError::Forbidden(msg),
            (Code::FailedPrecondition, "version") => ApiError::Version { got: 0, want: crate::PROTOCOL_VERSION },
            (Code::FailedPrecondition, "held") => ApiError::Held(msg),
            (Code::FailedPrecondition, _) => ApiError::StaleLease(msg),
            (Code::NotFound, "unknown-worker") => ApiError::UnknownWorker(0),
            (Code::NotFound, _) => ApiError::NotFound(msg),
            (Code::InvalidArgument, _) | (Code::OutOfRange, _) => ApiError::Invalid(msg),
            (Code::DataLoss, _) => ApiError::DataLoss(msg),
            (Code::ResourceExhausted, _) => ApiError::Busy {
                retry_after_ms: s
                    .metadata()
                    .get(RETRY_AFTER)
                    .and_then(|v| v.to_str().ok()?.parse().ok())
                    .unwrap_or(1000),
            },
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

    #[test]
    fn round_trips_through_status() {
        for e in [
            ApiError::Unauthenticated("no".into()),
            ApiError::Forbidden("operators only".into()),
            ApiError::StaleLease("late".into()),
            ApiError::Invalid("bad".into()),
            ApiError::DataLoss("flip".into()),
            ApiError::Held("why".into()),
            ApiError::Busy { retry_after_ms: 250 },
            ApiError::Unavailable("down".into()),
        ] {
            let s: Status = e.clone().into();
            assert_eq!(ApiError::from(&s), e, "{s:?}");
        }
        let s: Status = ApiError::UnknownWorker(5).into();
        assert_eq!(s.code(), Code::NotFound);
        assert_eq!(ApiError::from(&s), ApiError::UnknownWorker(0));
    }
}
