//! What `worker join` is told: its flags, and the defaults they fall back to.

use std::path::PathBuf;

use sweep_proto::MAX_CHUNK_BYTES;

/// The flags of `worker join` (and of `coordinator join-worker`).
#[derive(clap::Args, Clone, Debug)]
pub struct JoinArgs {
    /// The coordinator, e.g. http://127.0.0.1:7878 (https://… with TLS).
    #[arg(long)]
    pub host: String,
    /// Render threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Shared token, if the coordinator requires one (prefer the environment variable).
    #[arg(long, env = "SWEEP_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Scene cache (default: $SWEEP_CACHE, else $XDG_CACHE_HOME/sweep, else ~/.cache/sweep).
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// PEM CA certificate to verify an https:// coordinator with.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// Name to expect in the coordinator's certificate (default: the host's).
    #[arg(long)]
    pub tls_domain: Option<String>,
    /// Give up after this many seconds without reaching the coordinator (0: never).
    #[arg(long, default_value_t = 0)]
    pub give_up_after: u64,
    /// Bytes per uploaded chunk (at most 1 MiB).
    #[arg(long, default_value_t = MAX_CHUNK_BYTES, hide = true)]
    pub chunk_bytes: usize,
    /// Name shown on the dashboard (default: the host name).
    #[arg(long)]
    pub name: Option<String>,
}

impl JoinArgs {
    /// The defaults of every flag, joining `host`.
    pub fn new(host: impl Into<String>) -> Self {
        JoinArgs {
            host: host.into(),
            threads: None,
            token: None,
            cache: None,
            tls_ca: None,
            tls_domain: None,
            give_up_after: 0,
            chunk_bytes: MAX_CHUNK_BYTES,
            name: None,
        }
    }
}

/// Where scenes and prepared state are cached when `--cache` is not given.
pub fn default_cache() -> PathBuf {
    if let Some(p) = std::env::var_os("SWEEP_CACHE") {
        return PathBuf::from(p);
    }
    if let Some(p) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(p).join("sweep");
    }
    if let Some(h) = std::env::var_os("HOME") {
        return PathBuf::from(h).join(".cache").join("sweep");
    }
    std::env::temp_dir().join("sweep-cache")
}


/// The name a worker registers under when `--name` is not given.
pub fn hostname() -> String {
    std::env::var("HOSTNAME")
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| std::fs::read_to_string("/etc/hostname").ok().map(|s| s.trim().to_string()))
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "worker".into())
}

