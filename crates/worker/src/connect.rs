//! Reaching the coordinator: the channel (plain HTTP/2 or TLS), the
//! token/version interceptor on every call, the clients with the message
//! limits, and the backoff between attempts.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use sweep_proto::pb::{self, coordinator_client::CoordinatorClient};
use sweep_proto::{MAX_MESSAGE_BYTES, meta::ClientMeta};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};

/// A channel that adds the token and protocol version to every request.
pub type Chan = InterceptedService<Channel, ClientMeta>;
/// The worker-facing service's client.
pub type Client = CoordinatorClient<Chan>;
/// The operator-facing service's client (status, hold, cancel).
pub type ControlClient = pb::control_client::ControlClient<Chan>;

/// A channel to the coordinator, with the token/version interceptor.
pub async fn connect(host: &str, token: Option<&str>, tls_ca: Option<&PathBuf>, tls_domain: Option<&str>) -> Result<Chan> {
    let mut ep = Endpoint::from_shared(host.to_string())
        .map_err(|e| anyhow!("--host '{host}': {e}"))?
        .connect_timeout(Duration::from_secs(5))
        .http2_keep_alive_interval(Duration::from_secs(30))
        .keep_alive_timeout(Duration::from_secs(10))
        .keep_alive_while_idle(true)
        .tcp_nodelay(true);
    if host.starts_with("https://") || tls_ca.is_some() {
        let mut tls = ClientTlsConfig::new();
        if let Some(ca) = tls_ca {
            let pem = std::fs::read(ca).with_context(|| format!("{}: cannot read the CA certificate", ca.display()))?;
            tls = tls.ca_certificate(Certificate::from_pem(pem));
        }
        if let Some(d) = tls_domain {
            tls = tls.domain_name(d.to_string());
        }
        ep = ep.tls_config(tls).context("TLS configuration")?;
    }
    let ch = ep.connect().await.with_context(|| format!("cannot reach the coordinator at {host}"))?;
    let meta = ClientMeta::new(token).map_err(|e| anyhow!("{e}"))?;
    Ok(InterceptedService::new(ch, meta))
}

/// The worker-facing client, with the message size limits of the wire.
pub fn coordinator_client(ch: Chan) -> Client {
    CoordinatorClient::new(ch).max_decoding_message_size(MAX_MESSAGE_BYTES).max_encoding_message_size(MAX_MESSAGE_BYTES)
}
/// The operator-facing client, with the message size limits of the wire.
pub fn control_client(ch: Chan) -> ControlClient {
    pb::control_client::ControlClient::new(ch)
        .max_decoding_message_size(MAX_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_MESSAGE_BYTES)
}

/// Exponential backoff between attempts to reach the coordinator.
pub(crate) struct Backoff {
    next: Duration,
    cap: Duration,
}
impl Backoff {
    pub(crate) fn new() -> Self {
        Backoff { next: Duration::from_millis(100), cap: Duration::from_secs(5) }
    }
    pub(crate) fn step(&mut self) -> Duration {
        let d = self.next;
        self.next = (self.next * 2).min(self.cap);
        // A little jitter so that a restarted coordinator is not hit by every worker at once.
        let j = (std::process::id() as u64 * 7919 + Instant::now().elapsed().subsec_nanos() as u64) % 100;
        d + Duration::from_millis(j)
    }
    pub(crate) fn reset(&mut self) {
        self.next = Duration::from_millis(100);
    }
}
