//! Call metadata: the bearer token and the protocol version, checked by a
//! server interceptor before any handler runs and added by a client one.

use std::sync::Arc;
use tonic::{Request, Status, metadata::MetadataValue};

use crate::{ApiError, PROTOCOL_VERSION};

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

/// Server side: refuses a call without the right token (when one is set)
/// with UNAUTHENTICATED, and one from another protocol version with
/// FAILED_PRECONDITION.
#[derive(Clone)]
pub struct ServerCheck {
    token: Option<Arc<str>>,
}

impl ServerCheck {
    pub fn new(token: Option<String>) -> Self {
        ServerCheck { token: token.filter(|t| !t.is_empty()).map(Arc::from) }
    }
    pub fn check<T>(&self, req: &Request<T>) -> Result<(), Status> {
        if let Some(v) = req.metadata().get(PROTOCOL_HEADER) {
            let got: u32 = v.to_str().ok().and_then(|s| s.parse().ok()).unwrap_or(0);
            if got != PROTOCOL_VERSION {
                return Err(ApiError::Version { got, want: PROTOCOL_VERSION }.into());
            }
        }
        if let Some(t) = &self.token {
            let Some(v) = req.metadata().get("authorization") else {
                return Err(ApiError::Unauthenticated("this coordinator requires a token (--token or SWEEP_TOKEN)".into()).into());
            };
            let given = v.as_bytes().strip_prefix(b"Bearer ").unwrap_or(b"");
            if !ct_eq(given, t.as_bytes()) {
                return Err(ApiError::Unauthenticated("wrong token".into()).into());
            }
        }
        Ok(())
    }
}

impl tonic::service::Interceptor for ServerCheck {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        self.check(&req)?;
        Ok(req)
    }
}

/// Client side: adds the protocol version and the token to every call.
#[derive(Clone)]
pub struct ClientMeta {
    auth: Option<MetadataValue<tonic::metadata::Ascii>>,
}

impl ClientMeta {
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
        assert!(s.check(&r).is_ok());
        r.metadata_mut().insert(PROTOCOL_HEADER, "99".parse().unwrap());
        assert_eq!(s.check(&r).unwrap_err().code(), tonic::Code::FailedPrecondition);
    }
}
