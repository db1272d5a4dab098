//! The service's tunables: heartbeats, leases, backoff, tokens, and the
//! bounds on connections, uploads and the worker table.

#[derive(Clone, Debug)]
pub struct ServeConfig {
    pub heartbeat_ms: u64,
    pub lease_ms: u64,
    pub backoff_base_ms: u64,
    pub backoff_cap_ms: u64,
    /// The worker token (None: no token, loopback only).
    pub token: Option<String>,
    /// The operator token: Cancel (cancel, hold, release). Without one, and
    /// with a worker token, those actions are refused.
    pub operator_token: Option<String>,
    /// Concurrent uploads receiving data; past this a SubmitResult gets RESOURCE_EXHAUSTED.
    pub max_uploads: usize,
    /// Open connections at most (conn.rs).
    pub max_connections: usize,
    /// A connection's first bytes within this; then a byte at least this often (conn.rs).
    pub handshake_ms: u64,
    pub conn_idle_ms: u64,
    /// A result stream's next message within this, the whole stream within the total.
    pub upload_idle_ms: u64,
    pub upload_total_ms: u64,
    /// Worker records kept for the status (departed ones pruned first).
    pub max_workers: usize,
    /// How long `serve` waits after the last frame for workers to hear "done".
    pub linger_ms: u64,
    /// Bytes of frame accumulators kept in memory; the others wait on disk (accum.rs).
    pub accumulator_memory: u64,
    /// Farm the integrator's preparation out to the workers, part by part
    /// (prep.rs), rather than running it on the coordinator's cores.
    pub preprocess_on_workers: bool,
}

impl Default for ServeConfig {
    fn default() -> Self {
        ServeConfig {
            heartbeat_ms: 1000,
            lease_ms: 3000,
            backoff_base_ms: 500,
            backoff_cap_ms: 30_000,
            token: None,
            operator_token: None,
            max_uploads: 64,
            max_connections: crate::limits::MAX_CONNECTIONS,
            handshake_ms: crate::limits::HANDSHAKE_MS,
            conn_idle_ms: crate::limits::CONNECTION_IDLE_MS,
            upload_idle_ms: crate::limits::UPLOAD_IDLE_MS,
            upload_total_ms: crate::limits::UPLOAD_TOTAL_MS,
            max_workers: crate::limits::MAX_WORKERS,
            linger_ms: 3000,
            accumulator_memory: crate::limits::DEFAULT_ACCUMULATOR_MEMORY,
            preprocess_on_workers: true,
        }
    }
}
