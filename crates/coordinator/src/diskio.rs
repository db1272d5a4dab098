//! Every write the coordinator makes into its job folder (journal appends,
//! result files, snapshots) goes through [`Disk`], for two reasons:
//!
//! - a failed write never leaves debris: a temporary file is removed, a
//!   journal append that wrote part of a record is cut back to the length
//!   before it (journal.rs), so nothing that was not acknowledged can sit in
//!   front of something that later is;
//! - a test can make the disk "full" (the seam): `SWEEP_FAULT=disk_full_after_bytes=N`
//!   lets N more bytes through, then fails every write with ENOSPC for
//!   `disk_full_ms` (default 1500) ms, as a full disk that is then cleaned up
//!   would. Real runs leave `SWEEP_FAULT` unset and the seam costs one branch.
//!
//! Durability. A file is written to a temporary sibling, fsynced, then
//! renamed over its name ([`Disk::write_file`], or [`Disk::stage`] and a
//! rename the caller makes later). Against `kill -9` the rename alone is
//! enough (the kernel keeps what the process wrote; a rename is atomic: the
//! name holds the old file or the new one, whole); the fsync before it
//! extends that to a power cut or kernel crash, where without it the rename
//! could reach the disk before the data and leave the name on an empty or
//! partial file. A rename is itself durable only once its directory is
//! fsynced ([`sync_dir`]); callers do that before anything that depends on
//! the new name (a journal record naming a result file, the deletion of
//! the generation an accumulator index replaces), once per batch of files.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Debug)]
struct Fault {
    /// Bytes still allowed before the disk is "full".
    budget: u64,
    full_for: Duration,
    full_since: Option<Instant>,
}

#[derive(Clone, Debug, Default)]
pub struct Disk {
    fault: Option<Arc<Mutex<Fault>>>,
}

/// ENOSPC / EDQUOT: the error a full disk or quota gives.
pub fn is_disk_full(e: &std::io::Error) -> bool {
    matches!(e.raw_os_error(), Some(28) | Some(122)) || e.kind() == std::io::ErrorKind::StorageFull
}

/// The same test for an error chain.
pub fn chain_is_disk_full(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(is_disk_full))
}

impl Disk {
    /// The real disk (plus the `SWEEP_FAULT` seam when it is set).
    pub fn from_env() -> Disk {
        let mut after = None;
        let mut ms = 1500;
        for part in std::env::var("SWEEP_FAULT").unwrap_or_default().split(',') {
            match part.split_once('=') {
                Some(("disk_full_after_bytes", v)) => after = v.parse().ok(),
                Some(("disk_full_ms", v)) => ms = v.parse().unwrap_or(ms),
                _ => {}
            }
        }
        match after {
            Some(n) => Disk::failing_after(n, Duration::from_millis(ms)),
            None => Disk::default(),
        }
    }

    /// A disk that takes `bytes` more bytes, then fails for `full_for`.
    pub fn failing_after(bytes: u64, full_for: Duration) -> Disk {
        Disk { fault: Some(Arc::new(Mutex::new(Fault { budget: bytes, full_for, full_since: None }))) }
    }

    /// How many of `len` bytes the disk takes now (all, unless the seam is set).
    fn allowance(&self, len: usize) -> usize {
        let Some(f) = &self.fault else { return len };
        let mut f = f.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(t) = f.full_since {
            if t.elapsed() < f.full_for {
                return 0;
            }
            // "Cleaned up": from now on the disk takes everything.
            f.full_since = None;
            f.budget = u64::MAX;
        }
        let n = (len as u64).min(f.budget) as usize;
        f.budget -= n as u64;
        if n < len {
            f.full_since = Some(Instant::now());
        }
        n
    }

    /// `write_all` through the seam: a refused tail is ENOSPC, after the
    /// allowed head has really been written (a torn write, as a full disk gives).
    pub fn write_all(&self, f: &mut File, bytes: &[u8]) -> std::io::Result<()> {
        let n = self.allowance(bytes.len());
        f.write_all(&bytes[..n])?;
        if n < bytes.len() {
            return Err(std::io::Error::from_raw_os_error(28));
        }
        Ok(())
    }

    /// Write a file atomically and durably: a temporary sibling, fsynced,
    /// then a rename. On any failure the temporary file is removed and the
    /// target is untouched. (The rename is durable once the directory is
    /// synced: [`sync_dir`].)
    pub fn write_file(&self, path: &Path, bytes: &[u8]) -> std::io::Result<()> {
        let tmp = self.stage(path, bytes, "part")?;
        let r = std::fs::rename(&tmp, path);
        if r.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        r
    }

    /// The first half of [`Disk::write_file`]: `bytes` in a temporary
    /// sibling of `path` (`.<name>.<pid>.tmp.<tag>`), fsynced; the caller
    /// renames it over `path` or removes it. `tag` keeps concurrent writers
    /// of the same name apart. On failure nothing is left behind.
    pub fn stage(&self, path: &Path, bytes: &[u8], tag: &str) -> std::io::Result<PathBuf> {
        let tmp = temp_sibling(path, tag);
        let r = (|| {
            let mut f = File::create(&tmp)?;
            self.write_all(&mut f, bytes)?;
            f.sync_data()
        })();
        match r {
            Ok(()) => Ok(tmp),
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                Err(e)
            }
        }
    }
}

/// Make the renames and deletions in `dir` durable (fsync of the directory).
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    File::open(dir)?.sync_all()
}

/// `.<name>.<pid>.tmp.<tag>`, the pattern sweep_film's writers use too
/// (so [`remove_orphan_temps`] finds a killed run's).
fn temp_sibling(path: &Path, tag: &str) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp.{tag}", std::process::id()))
}

/// Whether `name` is a temporary file of an atomic write (`.<name>.<pid>.tmp.<ext>`).
pub fn is_temp_name(name: &str) -> bool {
    let Some(rest) = name.strip_prefix('.') else { return false };
    let Some((head, ext)) = rest.rsplit_once(".tmp.") else { return false };
    let Some((base, pid)) = head.rsplit_once('.') else { return false };
    !base.is_empty() && !ext.is_empty() && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())
}

/// Remove the temporary files a killed coordinator left in `dirs` (the
/// caller holds the job lock, so no live writer owns them). Returns how many.
pub fn remove_orphan_temps(dirs: &[PathBuf]) -> usize {
    let mut n = 0;
    for d in dirs {
        let Ok(rd) = std::fs::read_dir(d) else { continue };
        for e in rd.flatten() {
            let name = e.file_name();
            if is_temp_name(&name.to_string_lossy())
                && e.file_type().is_ok_and(|t| t.is_file())
                && std::fs::remove_file(e.path()).is_ok()
            {
                n += 1;
            }
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_no_temporary_file_and_the_disk_recovers() {
        let d = tempfile::tempdir().unwrap();
        let disk = Disk::failing_after(10, Duration::from_millis(100));
        let p = d.path().join("a.bin");
        disk.write_file(&p, b"0123456789").unwrap();
        let e = disk.write_file(&d.path().join("b.bin"), b"more bytes").unwrap_err();
        assert!(is_disk_full(&e), "{e}");
        let names: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["a.bin".to_string()]);
        std::thread::sleep(Duration::from_millis(120));
        disk.write_file(&d.path().join("b.bin"), b"more bytes").unwrap();
        assert_eq!(std::fs::read(d.path().join("b.bin")).unwrap(), b"more bytes");
    }

    #[test]
    fn temp_names_and_orphans() {
        assert!(is_temp_name(".frame_0000.exr.123.tmp.exr"));
        assert!(is_temp_name(".snapshot.bin.9.tmp.part"));
        assert!(!is_temp_name("frame_0000.exr"));
        assert!(!is_temp_name(".sweep"));
        assert!(!is_temp_name(".x.abc.tmp.part"));
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join(".frame_0000.exr.4242.tmp.exr"), b"x").unwrap();
        std::fs::write(d.path().join("frame_0000.exr"), b"y").unwrap();
        assert_eq!(remove_orphan_temps(&[d.path().to_path_buf()]), 1);
        assert!(d.path().join("frame_0000.exr").exists());
    }
}
