//! Why a job could not run, sorted once into the two kinds a user is told
//! apart: bad input (the scene, a flag, the output folder: exit status 2,
//! conventions.md) and anything else (exit status 1).
//!
//! Every error is built as the variant it is: the job folder's refusals are
//! their own types ([`Mismatch`] from the journal, [`InUse`] from the lock)
//! and convert into their variants, and an `anyhow::Error` (an I/O failure,
//! a runtime that did not start) becomes [`ServeError::Internal`]. Nothing
//! is classified after the fact by looking inside an error.

use crate::journal::Mismatch;
use crate::lock::InUse;

/// Exit status for bad input (scene, flags, output folder): conventions.md.
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit status for everything else that stops a job.
pub const EXIT_INTERNAL: u8 = 1;

/// Why `serve` (or `render`, which runs the same service) did not run the job.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The output folder holds another render (another scene, other
    /// settings, an unreadable manifest or journal): nothing was touched.
    #[error(transparent)]
    Mismatch(#[from] Mismatch),
    /// Another live coordinator holds the output folder.
    #[error(transparent)]
    InUse(#[from] InUse),
    /// A flag, the scene's files or the output folder cannot be used.
    #[error("{0:#}")]
    BadInput(anyhow::Error),
    /// Anything else: I/O, the runtime, a thread that panicked.
    #[error("{0:#}")]
    Internal(anyhow::Error),
}

impl ServeError {
    /// Whether the user can fix this by changing what they passed.
    pub fn is_bad_input(&self) -> bool {
        match self {
            ServeError::Mismatch(_) | ServeError::InUse(_) | ServeError::BadInput(_) => true,
            ServeError::Internal(_) => false,
        }
    }

    /// The process's exit status for this error.
    pub fn exit_code(&self) -> u8 {
        if self.is_bad_input() { EXIT_BAD_INPUT } else { EXIT_INTERNAL }
    }

    /// The error as `anyhow` (an `anyhow` cause keeps its context chain).
    pub fn into_anyhow(self) -> anyhow::Error {
        match self {
            ServeError::BadInput(e) | ServeError::Internal(e) => e,
            e @ (ServeError::Mismatch(_) | ServeError::InUse(_)) => anyhow::Error::new(e),
        }
    }
}

impl From<anyhow::Error> for ServeError {
    fn from(e: anyhow::Error) -> Self {
        ServeError::Internal(e)
    }
}

impl From<std::io::Error> for ServeError {
    fn from(e: std::io::Error) -> Self {
        ServeError::Internal(e.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn each_variant_maps_to_its_exit_status_and_keeps_its_message() {
        let io: anyhow::Result<()> = Err(std::io::Error::other("disk on fire")).context("cannot write the journal");
        let cases = [
            (ServeError::from(Mismatch("another scene".into())), EXIT_BAD_INPUT, "another scene"),
            (ServeError::from(InUse("pid 7 holds it".into())), EXIT_BAD_INPUT, "pid 7 holds it"),
            (ServeError::BadInput(anyhow::anyhow!("--listen 'x'")), EXIT_BAD_INPUT, "--listen 'x'"),
            (ServeError::from(io.unwrap_err()), EXIT_INTERNAL, "cannot write the journal: disk on fire"),
        ];
        for (e, code, msg) in cases {
            assert_eq!(e.exit_code(), code, "{e}");
            assert_eq!(e.to_string(), msg);
            assert_eq!(format!("{:#}", e.into_anyhow()), msg);
        }
    }

    /// A refusal wrapped in context is still internal: the kind is the
    /// variant it was built as, never guessed from the message or the chain.
    #[test]
    fn an_anyhow_error_is_internal_whatever_it_wraps() {
        let e = anyhow::Error::new(Mismatch("x".into())).context("while opening");
        assert_eq!(ServeError::from(e).exit_code(), EXIT_INTERNAL);
    }
}
