//! Call metadata: the bearer token and the protocol version, checked by a
//! server interceptor before any handler runs and added by a client one.

use std::sync::Arc;
use tonic::{Request, Status, metadata::MetadataValue};

use crate::{ApiError, PROTOCOL_VERSION};

/// Metadata key of the protocol version every call carries.
pub const PROTOCOL_HEADER: &str = "sweep-protocol";

/// Constant-time comparison (the time taken does not depend on where the
/// first difference is).
pub fn ct_eq(a: &[u8], b: &[u8]) -> bool {
    let mut diff = (a.len() ^ b.len()) as u8 | ((a.len() ^ b.len()) >> 8) as u8;
    for i in 0..a.len().max(b.len()) {
        let x = a.get(i).copied().unwrap_or(0);
        let y = b.get(i).copied().unwrap_or(0xff);
        diff |= x ^ y;
    }
    diff == 0 && a.len() == b.len()
}

/// What the caller's token allows (put into the request's extensions by
/// [`ServerCheck`] for the handlers to read).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The worker token: the Coordinator service, and reading the status.
    Worker,
    /// The operator token: everything, including Cancel (cancel, hold, release).
    Operator,
    /// No token is set (a loopback-only coordinator): everything.
    Open,
}

impl Role {
    /// May this caller cancel, hold or release the job?
    pub fn may_operate(self) -> bool {
        matches!(self, Role::Operator | Role::Open)
    }
}

/// Server side: refuses a call without a valid token (when one is set)
/// with UNAUTHENTICATED, and one from another protocol version with
/// FAILED_PRECONDITION; records the caller's [`Role`].
#[derive(Clone)]
pub struct ServerCheck {
    token: Option<Arc<str>>,
    operator: Option<Arc<str>>,
}

impl ServerCheck {
    /// One token for workers (and no operator token).
    pub fn new(token: Option<String>) -> Self {
        ServerCheck::with_roles(token, None)
    }
    /// A worker token and an operator token (either may be unset).
    pub fn with_roles(token: Option<String>, operator: Option<String>) -> Self {
        ServerCheck {
            token: token.filter(|t| !t.is_empty()).map(Arc::from),
            operator: operator.filter(|t| !t.is_empty()).map(Arc::from),
        }
    }
    /// The caller's role, or the status that refuses the call.
    pub fn check<T>(&self, req: &Request<T>) -> Result<Role, Status> {
        if let Some(v) = req.metadata().get(PROTOCOL_HEADER) {
            let got: u32 = v.to_str().ok().and_then(|s| s.parse().ok()).unwrap_or(0);
            if got != PROTOCOL_VERSION {
                return Err(ApiError::Version { got, want: PROTOCOL_VERSION }.into());
            }
        }
        if self.token.is_none() && self.operator.is_none() {
            return Ok(Role::Open);
        }
        let Some(v) = req.metadata().get("authorization") else {
            return Err(ApiError::Unauthenticated("this coordinator requires a token (--token or SWEEP_TOKEN)".into()).into());
        };
        let given = v.as_bytes().strip_prefix(b"Bearer ").unwrap_or(b"");
        // Both comparisons always run: the time taken says nothing about which matched.
        let op = self.operator.as_ref().is_some_and(|t| ct_eq(given, t.as_bytes()));
        let wk = self.token.as_ref().is_some_and(|t| ct_eq(given, t.as_bytes()));
        match (op, wk) {
            (true, _) => Ok(Role::Operator),
            (false, true) => Ok(Role::Worker),
            _ => Err(ApiError::Unauthenticated("wrong token".into()).into()),
        }
    }
}

impl tonic::service::Interceptor for ServerCheck {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        let role = self.check(&req)?;
        req.extensions_mut().insert(role);
        Ok(req)
    }
}

/// The caller's role as the interceptor recorded it (least privilege if absent).
pub fn role_of<T>(req: &Request<T>) -> Role {
    req.extensions().get::<Role>().copied().unwrap_or(Role::Worker)
}

/// Client side: adds the protocol version and the token to every call.
#[derive(Clone)]
pub struct ClientMeta {
    auth: Option<MetadataValue<tonic::metadata::Ascii>>,
}

impl ClientMeta {
    /// Metadata carrying `token` (none if unset or empty); a token that
    /// cannot be a header value is refused.
    pub fn new(token: Option<&str>) -> Result<Self, ApiError> {
        let auth = match token.filter(|t| !t.is_empty()) {
            Some(t) => Some(
                format!("Bearer {t}")
                    .parse()
                    .map_err(|_| ApiError::Invalid("the token must be printable ASCII".into()))?,
            ),
            None => None,
        };
        Ok(ClientMeta { auth })
    }
}

impl tonic::service::Interceptor for ClientMeta {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        req.metadata_mut().insert(PROTOCOL_HEADER, MetadataValue::from(PROTOCOL_VERSION));
        if let Some(a) = &self.auth {
            req.metadata_mut().insert("authorization", a.clone());
        }
        Ok(req)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_time_equality() {
        assert!(ct_eq(b"secret", b"secret"));
        assert!(!ct_eq(b"secret", b"secreT"));
        assert!(!ct_eq(b"secret", b"secret2"));
        assert!(!ct_eq(b"", b"x"));
        assert!(ct_eq(b"", b""));
    }

    #[test]
    fn token_and_version_are_checked() {
        let s = ServerCheck::new(Some("t0k".into()));
        let mut r = Request::new(());
        assert_eq!(s.check(&r).unwrap_err().code(), tonic::Code::Unauthenticated);
        r.metadata_mut().insert("authorization", "Bearer nope".parse().unwrap());
        assert_eq!(s.check(&r).unwrap_err().code(), tonic::Code::Unauthenticated);
        r.metadata_mut().insert("authorization", "Bearer t0k".parse().unwrap());
        assert_eq!(s.check(&r).unwrap(), Role::Worker);
        r.metadata_mut().insert(PROTOCOL_HEADER, "99".parse().unwrap());
        assert_eq!(s.check(&r).unwrap_err().code(), tonic::Code::FailedPrecondition);
    }

    #[test]
    fn two_tokens_two_roles() {
        let s = ServerCheck::with_roles(Some("worker-token".into()), Some("operator-token".into()));
        let with = |t: &str| {
            let mut r = Request::new(());
            r.metadata_mut().insert("authorization", format!("Bearer {t}").parse().unwrap());
            s.check(&r)
        };
        assert_eq!(with("worker-token").unwrap(), Role::Worker);
        assert_eq!(with("operator-token").unwrap(), Role::Operator);
        assert_eq!(with("other").unwrap_err().code(), tonic::Code::Unauthenticated);
        assert!(!Role::Worker.may_operate() && Role::Operator.may_operate() && Role::Open.may_operate());
        assert_eq!(ServerCheck::new(None).check(&Request::new(())).unwrap(), Role::Open);
        // A worker token without an operator token: nobody may operate.
        let w = ServerCheck::new(Some("worker-token".into()));
        let mut r = Request::new(());
        r.metadata_mut().insert("authorization", "Bearer worker-token".parse().unwrap());
        assert!(!w.check(&r).unwrap().may_operate());
    }
}
