//! Resuming a job folder that an earlier version wrote: its manifest is
//! of an earlier format (1: no codec recorded) or records another result
//! codec. Committed results not yet merged are the only thing in such a
//! folder this version might not read; they are checked before anything in
//! the folder changes, so a refusal leaves it as the earlier version can
//! still finish it.

use std::collections::BTreeSet;
use std::path::Path;

use sweep_core::{RenderSettings, TaskResult};
use sweep_job::journal::Record;
use sweep_proto::codec;

use crate::error::ServeError;
use crate::journal::{Manifest, Mismatch, Replay, Store};

/// Refuse (exit 2, [`Mismatch`]) a folder holding unmerged results that
/// this version cannot read: any, when the manifest records another codec;
/// those that do not decode and validate as this version's results, when
/// it records none (versions before the codec was recorded wrote more than
/// one codec). Results that fail their journal digest are re-rendered
/// anyway and do not count.
pub fn check_codec(out: &Path, store: &Store, replay: &Replay, found: &Manifest, settings: &RenderSettings) -> Result<(), ServeError> {
    let merged = crate::accum::peek_merged(store.dir());
    let mut seen = BTreeSet::new();
    let mut unreadable = 0usize;
    for r in &replay.records {
        let Record::Committed { key, sha256, .. } = r else { continue };
        if !seen.insert(*key) || key.iteration < merged || key.iteration >= settings.iterations || !settings.frames().contains(&key.frame) {
            continue;
        }
        let Some(bytes) = store.read_result(*key) else { continue };
        if codec::sha256(&bytes) != *sha256 {
            continue;
        }
        let readable = found.codec.is_none()
            && postcard::from_bytes::<TaskResult>(&bytes).is_ok_and(|r| crate::validate::result(settings, *key, &r).is_ok());
        if !readable {
            unreadable += 1;
        }
    }
    if unreadable == 0 {
        return Ok(());
    }
    let theirs = match &found.codec {
        Some(c) => format!("in the result codec {c}"),
        None => "in a result codec it did not record".to_string(),
    };
    Err(Mismatch(format!(
        "{}: holds {unreadable} committed result(s) not yet merged, written by an earlier version of sweep {theirs}, which this version ({}) cannot read: finish the render with the version that started it, or use a new --out",
        out.display(),
        codec::CODEC_TASK_RESULT
    ))
    .into())
}
