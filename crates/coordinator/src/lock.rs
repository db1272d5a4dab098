//! One coordinator per job folder: an exclusive advisory lock (`flock`, via
//! std's `File::try_lock`) on `OUT/.sweep/lock`, held for the life of the
//! process. Two coordinators on one folder would interleave their journal
//! appends and delete each other's result files; the second is refused
//! instead (exit 2). The kernel drops the lock when the process dies, so a
//! `kill -9` never leaves the folder locked.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use crate::error::ServeError;

/// Another live coordinator holds the folder (bad input: [`ServeError::InUse`], exit 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InUse(pub String);

/// Held while the job runs; dropping it (or exiting) releases the folder.
#[derive(Debug)]
pub struct JobLock {
    _file: File,
    pub path: PathBuf,
}

/// Take the folder's lock, or refuse with [`ServeError::InUse`] if another
/// coordinator holds it.
pub fn lock_job(out: &Path, state_dir: &Path) -> Result<JobLock, ServeError> {
    use anyhow::Context;
    std::fs::create_dir_all(state_dir).with_context(|| format!("{}: cannot create", state_dir.display()))?;
    let path = state_dir.join("lock");
    let mut f = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .with_context(|| format!("{}: cannot open", path.display()))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut pid = String::new();
            let _ = f.read_to_string(&mut pid);
            let who = match pid.trim() {
                "" => "another coordinator".to_string(),
                p => format!("another coordinator (pid {p})"),
            };
            return Err(InUse(format!(
                "{}: {who} is using this job folder; wait for it to finish, stop it, or use another --out",
                out.display()
            ))
            .into());
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(anyhow::anyhow!("{}: cannot lock: {e}", path.display()).into());
        }
    }
    // Who holds it, for the message a second coordinator prints.
    let _ = f.set_len(0);
    let _ = f.rewind();
    let _ = writeln!(f, "{}", std::process::id());
    Ok(JobLock { _file: f, path })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_folder_is_refused_until_the_first_is_dropped() {
        let d = tempfile::tempdir().unwrap();
        let sd = d.path().join(".sweep");
        let a = lock_job(d.path(), &sd).unwrap();
        let e = lock_job(d.path(), &sd).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, ServeError::InUse(_)), "{msg}");
        assert!(msg.contains(&format!("pid {}", std::process::id())) && msg.contains("another --out"), "{msg}");
        drop(a);
        assert!(lock_job(d.path(), &sd).is_ok());
    }
}
