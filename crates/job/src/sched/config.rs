//! The scheduler's tunables: lease life, backoff, hold thresholds, look-ahead.

/// How the scheduler times leases and retries and when it holds a job.
#[derive(Clone, Debug)]
pub struct Config {
    /// How long a lease lives without a renewal (heartbeat).
    pub lease_ms: u64,
    /// Backoff before a requeued task may be leased again: base · 2^(attempt-1), capped.
    pub backoff_base_ms: u64,
    /// The largest backoff, ms.
    pub backoff_cap_ms: u64,
    /// Reported failures on this many different workers put the job on hold.
    pub max_failed_workers: usize,
    /// Lost (expired) leases on this many different workers put the job on hold.
    pub max_lost_workers: usize,
    /// Iterations that may be open beyond the oldest unfinished one.
    pub max_ahead: u32,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            lease_ms: 30_000,
            backoff_base_ms: 1_000,
            backoff_cap_ms: 60_000,
            max_failed_workers: 3,
            max_lost_workers: 5,
            max_ahead: 4,
        }
    }
}
