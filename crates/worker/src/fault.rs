//! Fault injection for the distributed tests (`SWEEP_FAULT`): never set in
//! normal operation, where every hook is off.

/// Test hooks, from `SWEEP_FAULT` (comma-separated): `delay_submit_ms=N`
/// waits before each upload; `exit_after_chunks=N` exits the process (as a
/// crash would) after sending N data chunks of an upload.
#[derive(Clone, Debug, Default)]
pub struct Fault {
    /// Wait this long before each upload, ms (0: not at all).
    pub delay_submit_ms: u64,
    /// Exit the process after sending this many data chunks of an upload.
    pub exit_after_chunks: Option<usize>,
}

impl Fault {
    /// The hooks `SWEEP_FAULT` asks for (none when it is unset).
    pub fn from_env() -> Fault {
        let mut f = Fault::default();
        for part in std::env::var("SWEEP_FAULT").unwrap_or_default().split(',') {
            match part.split_once('=') {
                Some(("delay_submit_ms", v)) => f.delay_submit_ms = v.parse().unwrap_or(0),
                Some(("exit_after_chunks", v)) => f.exit_after_chunks = v.parse().ok(),
                _ => {}
            }
        }
        f
    }
}
