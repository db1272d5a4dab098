//! What `coordinator serve` keeps on disk to resume (docs/distributed.md,
//! "Journal and resume"):
//!
//! ```text
//! OUT/.sweep/manifest.json        scene digest + settings: a resume must match it
//! OUT/.sweep/journal.log          append-only, CRC-checked records (sweep_job::journal)
//! OUT/.sweep/results/i_f.bin      committed results not yet folded into a snapshot
//! OUT/.sweep/accum/snapshot.bin  every frame's accumulator after N whole iterations + reports
//! OUT/.sweep/addr                 the address the server is listening on
//! ```
//!
//! Every file but the journal is written to a temporary name and renamed;
//! the journal is appended and fsynced. A result file is renamed into place
//! before its `Committed` record is appended, and a record's SHA-256 is
//! checked against the file on resume, so a crash at any point loses at most
//! the results in flight, never merges one twice.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use sweep_film::FrameBuffer;
use sweep_job::TaskKey;
use sweep_job::journal::{self, Record};
use sweep_core::{RenderSettings, TaskStats};

use crate::embedded::FrameReport;

pub const STATE_DIR: &str = ".sweep";
const ACC_MAGIC: &[u8; 8] = b"SWACC1\n\0";

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Manifest {
    pub format: u32,
    pub scene: String,
    pub scene_sha256: String,
    pub settings: RenderSettings,
}

/// Refusing to resume a different render (exit status 2, nothing touched).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Mismatch(pub String);

pub struct Store {
    dir: PathBuf,
    journal: File,
    pub journal_bytes: u64,
}

pub struct Replay {
    pub records: Vec<Record>,
    pub epoch: u32,
    pub resumed: bool,
    pub torn_bytes: u64,
}

pub fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

impl Store {
    /// Open the state of `out`, creating it for a new job, or checking that
    /// it belongs to the same scene and settings for a resume.
    pub fn open(out: &Path, manifest: &Manifest) -> Result<(Store, Replay)> {
        let dir = out.join(STATE_DIR);
        let mpath = dir.join("manifest.json");
        let jpath = dir.join("journal.log");
        let resumed = mpath.exists();
        if resumed {
            let text = std::fs::read_to_string(&mpath).with_context(|| format!("{}: cannot read", mpath.display()))?;
            let old: Manifest = serde_json::from_str(&text)
                .map_err(|e| Mismatch(format!("{}: not a sweep manifest ({e}); use a new --out", mpath.display())))?;
            if old.scene_sha256 != manifest.scene_sha256 {
                return Err(Mismatch(format!(
                    "{}: holds a render of another scene ({}, sha256 {}…); refusing to overwrite it: use a new --out",
                    out.display(),
                    old.scene,
                    &old.scene_sha256[..12.min(old.scene_sha256.len())]
                ))
                .into());
            }
            if old.settings != manifest.settings {
                let a = serde_json::to_value(&old.settings).unwrap_or_default();
                let b = serde_json::to_value(&manifest.settings).unwrap_or_default();
                let mut diffs = Vec::new();
                if let (Some(a), Some(b)) = (a.as_object(), b.as_object()) {
                    for (k, v) in a {
                        if b.get(k) != Some(v) {
                            diffs.push(format!("{k}: {} there, {} now", v, b.get(k).cloned().unwrap_or_default()));
                        }
                    }
                }
                return Err(Mismatch(format!(
                    "{}: holds a render of this scene with other settings ({}); refusing to overwrite it: use a new --out",
                    out.display(),
                    diffs.join(", ")
                ))
                .into());
            }
        } else {
            for sub in ["results", "accum"] {
                std::fs::create_dir_all(dir.join(sub)).with_context(|| format!("{}: cannot create", dir.display()))?;
            }
        }
        for sub in ["results", "accum"] {
            std::fs::create_dir_all(dir.join(sub)).with_context(|| format!("{}: cannot create", dir.display()))?;
        }
        let mut records = Vec::new();
        let mut torn_bytes = 0;
        let mut journal = if jpath.exists() {
            let bytes = std::fs::read(&jpath).with_context(|| format!("{}: cannot read", jpath.display()))?;
            let d = journal::decode(&bytes).map_err(|e| Mismatch(format!("{}: {e}", jpath.display())))?;
            records = d.records;
            let f = OpenOptions::new().write(true).open(&jpath).with_context(|| format!("{}: cannot open", jpath.display()))?;
            if d.torn {
                torn_bytes = (bytes.len() - d.valid_len) as u64;
                tracing::warn!(bytes = torn_bytes, "journal has a torn tail (a crash mid-append): truncating it");
                f.set_len(d.valid_len as u64)?;
            }
            f
        } else {
            let mut f = File::create(&jpath).with_context(|| format!("{}: cannot create", jpath.display()))?;
            f.write_all(journal::MAGIC)?;
            f.sync_all()?;
            f
        };
        use std::io::Seek;
        let len = journal.seek(std::io::SeekFrom::End(0))?;
        if !resumed {
            let text = serde_json::to_string_pretty(manifest)? + "\n";
            sweep_film::io::write_bytes(&mpath, text.as_bytes())?;
        }
        let epoch = records
            .iter()
            .filter_map(|r| match r {
                Record::Started { epoch, .. } => Some(*epoch),
                _ => None,
            })
            .max()
            .map_or(1, |e| e + 1);
        Ok((Store { dir, journal, journal_bytes: len }, Replay { records, epoch, resumed, torn_bytes }))
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Append a record and make it durable before returning.
    pub fn append(&mut self, r: &Record) -> Result<()> {
        let b = journal::encode(r);
        self.journal.write_all(&b).context("cannot append to the journal")?;
        self.journal.sync_data().context("cannot sync the journal")?;
        self.journal_bytes += b.len() as u64;
        Ok(())
    }

    fn result_path(&self, key: TaskKey) -> PathBuf {
        self.dir.join("results").join(format!("{}_{}.bin", key.iteration, key.frame))
    }
    pub fn write_result(&self, key: TaskKey, bytes: &[u8]) -> Result<()> {
        sweep_film::io::write_bytes(&self.result_path(key), bytes)?;
        Ok(())
    }
    pub fn read_result(&self, key: TaskKey) -> Option<Vec<u8>> {
        std::fs::read(self.result_path(key)).ok()
    }
    pub fn remove_result(&self, key: TaskKey) {
        let _ = std::fs::remove_file(self.result_path(key));
    }
}

/// `FrameReport` as stored in a snapshot (the report type itself only serialises).
#[derive(serde::Serialize, serde::Deserialize)]
struct SnapReport {
    frame: u32,
    iterations: u32,
    stats: TaskStats,
    task_seconds: Vec<f64>,
    #[serde(default)]
    counters: sweep_core::Counters,
}

pub fn snapshot_path(state_dir: &Path) -> PathBuf {
    state_dir.join("accum").join("snapshot.bin")
}

/// The accumulators of every frame after `merged` whole iterations, and the
/// per-frame reports, in one file (so frames can never disagree on it):
/// magic, u32 merged, u32 frames, u32 width, u32 height, per frame (u32
/// index, f64 LE RGB), u32 length + JSON reports, SHA-256 of all before.
pub fn write_snapshot(
    state_dir: &Path,
    merged: u32,
    acc: &BTreeMap<u32, FrameBuffer>,
    reports: &BTreeMap<u32, FrameReport>,
) -> Result<()> {
    let (w, h) = acc.values().next().map_or((0, 0), |b| (b.width, b.height));
    let mut b = Vec::with_capacity(24 + acc.len() * (4 + w as usize * h as usize * 24) + 4096);
    b.extend_from_slice(ACC_MAGIC);
    for v in [merged, acc.len() as u32, w, h] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for (&f, buf) in acc {
        b.extend_from_slice(&f.to_le_bytes());
        b.extend_from_slice(&sweep_proto::codec::encode_f64le(&buf.px));
    }
    let reps: Vec<SnapReport> = reports
        .values()
        .map(|r| SnapReport {
            frame: r.frame,
            iterations: r.iterations,
            stats: r.stats.clone(),
            task_seconds: r.task_seconds.clone(),
            counters: r.counters.clone(),
        })
        .collect();
    let j = serde_json::to_vec(&reps)?;
    b.extend_from_slice(&(j.len() as u32).to_le_bytes());
    b.extend_from_slice(&j);
    let d = sweep_proto::codec::sha256(&b);
    b.extend_from_slice(&d);
    sweep_film::io::write_bytes(&snapshot_path(state_dir), &b)?;
    Ok(())
}

pub type Snapshot = (u32, BTreeMap<u32, FrameBuffer>, BTreeMap<u32, FrameReport>);

/// The snapshot, if there is one; an error if it exists but does not verify
/// or does not fit the job (never silently start over on a corrupt one).
pub fn read_snapshot(state_dir: &Path, frames: std::ops::Range<u32>, width: u32, height: u32) -> Result<Option<Snapshot>> {
    let p = snapshot_path(state_dir);
    let Ok(b) = std::fs::read(&p) else { return Ok(None) };
    let bad = |why: &str| anyhow::anyhow!("{}: {why}; move the output folder aside to start over", p.display());
    if b.len() < 24 + 4 + 32 || &b[..8] != ACC_MAGIC {
        return Err(bad("not a snapshot"));
    }
    let (body, digest) = b.split_at(b.len() - 32);
    if sweep_proto::codec::sha256(body) != digest {
        return Err(bad("the snapshot fails its checksum"));
    }
    let u = |i: usize| -> Result<u32> {
        Ok(u32::from_le_bytes(body.get(i..i + 4).ok_or_else(|| bad("truncated"))?.try_into().unwrap()))
    };
    let (merged, n, w, h) = (u(8)?, u(12)?, u(16)?, u(20)?);
    if (w, h) != (width, height) || n != frames.len() as u32 {
        return Err(bad("the snapshot is of another resolution or frame range"));
    }
    let per = w as usize * h as usize * 24;
    let mut at = 24;
    let mut acc = BTreeMap::new();
    for _ in 0..n {
        let f = u(at)?;
        let px = body.get(at + 4..at + 4 + per).ok_or_else(|| bad("truncated"))?;
        acc.insert(f, FrameBuffer { width: w, height: h, px: sweep_proto::codec::decode_f64le(px).expect("whole pixels") });
        at += 4 + per;
    }
    if acc.keys().copied().ne(frames) {
        return Err(bad("the snapshot holds other frames"));
    }
    let jl = u(at)? as usize;
    let reps: Vec<SnapReport> =
        serde_json::from_slice(body.get(at + 4..at + 4 + jl).ok_or_else(|| bad("truncated"))?).map_err(|_| bad("bad reports"))?;
    let reports = reps
        .into_iter()
        .map(|r| {
            (r.frame, FrameReport { frame: r.frame, iterations: r.iterations, stats: r.stats, task_seconds: r.task_seconds, counters: r.counters })
        })
        .collect();
    Ok(Some((merged, acc, reports)))
}
