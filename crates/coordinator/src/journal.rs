//! What `coordinator serve` keeps on disk to resume (docs/distributed.md,
//! "Journal and resume"):
//!
//! ```text
//! OUT/.sweep/manifest.json        scene digest + settings: a resume must match it
//! OUT/.sweep/journal.log          append-only, CRC-checked records (sweep_job::journal)
//! OUT/.sweep/results/i_f.bin      committed results not yet folded into a snapshot
//! OUT/.sweep/accum/index.bin      iterations merged, each frame's accumulator file digest, reports
//! OUT/.sweep/accum/frame_F.G.acc  frame F's accumulator after G whole iterations (accum.rs)
//! OUT/.sweep/addr                 the address the server is listening on
//! ```
//!
//! Every file but the journal is written to a temporary name and renamed;
//! the journal is opened with O_APPEND, appended and fsynced, and an append
//! that fails is cut back to the length before it (so a full disk never
//! leaves a fragment in front of a later, acknowledged record). Writes go
//! through [`Disk`] (diskio.rs), the fault-injection seam. A result file is renamed into place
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

use crate::diskio::Disk;
use crate::error::ServeError;
use crate::embedded::FrameReport;

pub const STATE_DIR: &str = ".sweep";
const ACC_MAGIC: &[u8; 8] = b"SWACC1\n\0";

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Manifest {
    /// 1: a single accumulator snapshot, codec not recorded; 2: per-frame
    /// accumulator files (accum.rs) and the codec recorded.
    pub format: u32,
    pub scene: String,
    pub scene_sha256: String,
    pub settings: RenderSettings,
    /// The codec of the result files in `results/` (`sweep_proto::codec::CODEC_TASK_RESULT`
    /// of the version that wrote them); None in folders of versions before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub codec: Option<String>,
}

/// The manifest a job folder gets now.
pub const MANIFEST_FORMAT: u32 = 2;

/// Refusing to resume a different render (bad input: [`ServeError::Mismatch`],
/// exit status 2; nothing touched).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Mismatch(pub String);

pub struct Store {
    dir: PathBuf,
    journal: File,
    pub journal_bytes: u64,
    /// fsyncs of the journal for appends made through this store (each
    /// [`Store::append_all`] is one, whatever it holds), and the records
    /// they made durable: their ratio is the group commit's batch size.
    pub journal_syncs: u64,
    pub journal_records: u64,
    pub disk: Disk,
    /// Set when a failed append could not be cut back: the journal's tail is
    /// unknown, so nothing more is appended (or acknowledged) this run.
    broken: Option<String>,
    _lock: Option<crate::lock::JobLock>,
}

pub struct Replay {
    /// The folder's manifest as it was found (None for a new job).
    pub found: Option<Manifest>,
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
    pub fn open(out: &Path, manifest: &Manifest) -> Result<(Store, Replay), ServeError> {
        Store::open_with(out, manifest, Disk::default(), None)
    }

    /// [`Store::open`] writing through `disk`, holding `lock` for as long as the store lives.
    /// A folder of another render is refused as [`ServeError::Mismatch`].
    pub fn open_with(
        out: &Path,
        manifest: &Manifest,
        disk: Disk,
        lock: Option<crate::lock::JobLock>,
    ) -> Result<(Store, Replay), ServeError> {
        let dir = out.join(STATE_DIR);
        let mpath = dir.join("manifest.json");
        let jpath = dir.join("journal.log");
        let resumed = mpath.exists();
        let mut found = None;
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
            found = Some(old);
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
        let journal = if jpath.exists() {
            let bytes = std::fs::read(&jpath).with_context(|| format!("{}: cannot read", jpath.display()))?;
            let d = journal::decode(&bytes).map_err(|e| Mismatch(format!("{}: {e}", jpath.display())))?;
            records = d.records;
            // O_APPEND: every write lands at the end, whatever the file offset.
            let f = OpenOptions::new().append(true).open(&jpath).with_context(|| format!("{}: cannot open", jpath.display()))?;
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
            drop(f);
            OpenOptions::new().append(true).open(&jpath).with_context(|| format!("{}: cannot open", jpath.display()))?
        };
        let len = journal.metadata()?.len();
        if !resumed {
            let text = serde_json::to_string_pretty(manifest).map_err(anyhow::Error::from)? + "\n";
            disk.write_file(&mpath, text.as_bytes()).with_context(|| format!("{}: cannot write", mpath.display()))?;
        }
        let epoch = records
            .iter()
            .filter_map(|r| match r {
                Record::Started { epoch, .. } => Some(*epoch),
                _ => None,
            })
            .max()
            .map_or(1, |e| e + 1);
        Ok((Store { dir, journal, journal_bytes: len, journal_syncs: 0, journal_records: 0, disk, broken: None, _lock: lock }, Replay { found, records, epoch, resumed, torn_bytes }))
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Rewrite the manifest (atomically): a resumed folder of an earlier
    /// format, once it is known to be readable, records the current one.
    pub fn write_manifest(&self, manifest: &Manifest) -> Result<()> {
        let p = self.dir.join("manifest.json");
        let text = serde_json::to_string_pretty(manifest)? + "\n";
        self.disk.write_file(&p, text.as_bytes()).with_context(|| format!("{}: cannot write", p.display()))?;
        Ok(())
    }

    /// Append a record and make it durable before returning ([`Store::append_all`] of one).
    pub fn append(&mut self, r: &Record) -> Result<()> {
        self.append_all(std::slice::from_ref(r))
    }

    /// Append records with one write and one fsync (a group commit's batch,
    /// cluster/group_commit.rs) and make them durable before returning. On
    /// failure (a full disk, an I/O error) the journal is cut back to its
    /// length before the call, so every one of the records is wholly absent
    /// and later appends follow the last good one; if even that fails, the
    /// store refuses every later append (the job stops acknowledging commits).
    pub fn append_all(&mut self, rs: &[Record]) -> Result<()> {
        if let Some(why) = &self.broken {
            anyhow::bail!("the journal cannot be appended to ({why}); restart the coordinator to resume");
        }
        let b: Vec<u8> = rs.iter().flat_map(journal::encode).collect();
        // The file's own length (not a counter): what to cut back to.
        let before = self.journal.metadata().map_or(self.journal_bytes, |m| m.len());
        let wrote = self.disk.write_all(&mut self.journal, &b).and_then(|_| self.journal.sync_data());
        self.journal_syncs += 1;
        if let Err(e) = wrote {
            if let Err(t) = self.journal.set_len(before).and_then(|_| self.journal.sync_data()) {
                self.broken = Some(format!("{e}; cutting back the failed append failed too: {t}"));
            }
            return Err(anyhow::Error::new(e).context("cannot append to the journal"));
        }
        self.journal_bytes += b.len() as u64;
        self.journal_records += rs.len() as u64;
        Ok(())
    }

    /// Whether the journal can still be appended to.
    pub fn broken(&self) -> Option<&str> {
        self.broken.as_deref()
    }

    /// `results/<iteration>_<frame>.bin`: a committed result's file (the
    /// only name a `Committed` record's result is read back from).
    pub fn result_path(&self, key: TaskKey) -> PathBuf {
        self.results_dir().join(format!("{}_{}.bin", key.iteration, key.frame))
    }
    pub fn results_dir(&self) -> PathBuf {
        self.dir.join("results")
    }
    /// Write a result file in place (atomically and fsynced; the directory
    /// is not synced). The service stages and renames instead (group_commit.rs).
    pub fn write_result(&self, key: TaskKey, bytes: &[u8]) -> Result<()> {
        let p = self.result_path(key);
        self.disk.write_file(&p, bytes).with_context(|| format!("{}: cannot write", p.display()))?;
        Ok(())
    }
    pub fn read_result(&self, key: TaskKey) -> Option<Vec<u8>> {
        std::fs::read(self.result_path(key)).ok()
    }
    pub fn remove_result(&self, key: TaskKey) {
        let _ = std::fs::remove_file(self.result_path(key));
    }
    /// Remove every result file (`<iteration>_<frame>.bin`) whose key is not
    /// in `keep` (resume: the keys whose records verified). Returns how many.
    pub fn remove_results_except(&self, keep: &std::collections::BTreeSet<TaskKey>) -> usize {
        let Ok(rd) = std::fs::read_dir(self.results_dir()) else { return 0 };
        let mut n = 0;
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some((i, f)) = name.strip_suffix(".bin").and_then(|s| s.split_once('_')) else { continue };
            let (Ok(iteration), Ok(frame)) = (i.parse(), f.parse()) else { continue };
            if !keep.contains(&TaskKey { iteration, frame }) && std::fs::remove_file(e.path()).is_ok() {
                n += 1;
            }
        }
        n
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

/// The per-frame reports as the snapshot and the accumulator index store them (JSON).
pub(crate) fn encode_reports(reports: &BTreeMap<u32, FrameReport>) -> Vec<u8> {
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
    serde_json::to_vec(&reps).expect("reports always encode")
}

/// [`encode_reports`] read back (None: not reports).
pub(crate) fn decode_reports(b: &[u8]) -> Option<BTreeMap<u32, FrameReport>> {
    let reps: Vec<SnapReport> = serde_json::from_slice(b).ok()?;
    Some(
        reps.into_iter()
            .map(|r| {
                (r.frame, FrameReport { frame: r.frame, iterations: r.iterations, stats: r.stats, task_seconds: r.task_seconds, counters: r.counters })
            })
            .collect(),
    )
}

/// The single snapshot file of versions before per-frame accumulator files
/// (accum.rs): read (and converted) on resume.
pub fn snapshot_path(state_dir: &Path) -> PathBuf {
    state_dir.join("accum").join("snapshot.bin")
}

/// The accumulators of every frame after `merged` whole iterations, and the
/// per-frame reports, in one file, as versions before accum.rs wrote them
/// (now written only to test their conversion):
/// magic, u32 merged, u32 frames, u32 width, u32 height, per frame (u32
/// index, f64 LE RGB), u32 length + JSON reports, SHA-256 of all before.
pub fn write_snapshot(
    disk: &Disk,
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
    let j = encode_reports(reports);
    b.extend_from_slice(&(j.len() as u32).to_le_bytes());
    b.extend_from_slice(&j);
    let d = sweep_proto::codec::sha256(&b);
    b.extend_from_slice(&d);
    let p = snapshot_path(state_dir);
    disk.write_file(&p, &b).with_context(|| format!("{}: cannot write", p.display()))?;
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
    let reports = decode_reports(body.get(at + 4..at + 4 + jl).ok_or_else(|| bad("truncated"))?).ok_or_else(|| bad("bad reports"))?;
    Ok(Some((merged, acc, reports)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn manifest() -> Manifest {
        Manifest { format: MANIFEST_FORMAT, scene: "s.gltf".into(), scene_sha256: "00".into(), settings: RenderSettings::default(), codec: None }
    }

    fn committed(frame: u32) -> Record {
        Record::Committed {
            key: TaskKey { iteration: 0, frame },
            lease: sweep_job::LeaseId { epoch: 1, seq: frame as u64 },
            sha256: [frame as u8; 32],
            worker: 1,
            samples: 1,
            rays: 1,
            non_finite: 0,
            seconds: 0.0,
        }
    }

    /// A disk that fills up in the middle of an append (5 bytes of the
    /// record written, then ENOSPC): the append fails, the fragment is cut
    /// back, and a record acknowledged after the disk recovers is still
    /// there on the next open, with no torn tail. (Before the cut-back, the
    /// fragment sat in front of the later record, and a restart discarded
    /// it as "a crash mid-append".)
    #[test]
    fn a_failed_append_is_cut_back_and_acknowledged_records_survive() {
        let d = tempfile::tempdir().unwrap();
        let m = manifest();
        let mlen = (serde_json::to_string_pretty(&m).unwrap() + "\n").len() as u64;
        let (r1, r2, r3, r4) = (committed(1), committed(2), committed(3), committed(4));
        let budget = mlen + journal::encode(&r1).len() as u64 + journal::encode(&r2).len() as u64 + 5;
        let disk = Disk::failing_after(budget, Duration::from_millis(50));
        let (mut store, replay) = Store::open_with(d.path(), &m, disk, None).unwrap();
        assert!(!replay.resumed);
        store.append(&r1).unwrap();
        store.append(&r2).unwrap();
        let len = std::fs::metadata(d.path().join(".sweep/journal.log")).unwrap().len();
        let e = store.append(&r3).unwrap_err();
        assert!(crate::diskio::chain_is_disk_full(&e), "{e:#}");
        assert_eq!(std::fs::metadata(d.path().join(".sweep/journal.log")).unwrap().len(), len, "the fragment is cut back");
        // Still full: refused again, nothing written.
        assert!(store.append(&r4).is_err());
        std::thread::sleep(Duration::from_millis(70));
        store.append(&r4).unwrap();
        drop(store);
        let (_, replay) = Store::open(d.path(), &m).unwrap();
        assert_eq!(replay.torn_bytes, 0);
        let kept: Vec<&Record> = replay.records.iter().collect();
        assert_eq!(kept, vec![&r1, &r2, &r4]);
    }

    /// The journal is opened with O_APPEND: a write through another handle
    /// at a stale offset cannot overwrite records (each lands at the end).
    #[test]
    fn appends_land_at_the_end() {
        let d = tempfile::tempdir().unwrap();
        let m = manifest();
        let (mut a, _) = Store::open(d.path(), &m).unwrap();
        a.append(&committed(1)).unwrap();
        let mut other = OpenOptions::new().append(true).open(d.path().join(".sweep/journal.log")).unwrap();
        other.write_all(&journal::encode(&committed(2))).unwrap();
        a.append(&committed(3)).unwrap();
        let bytes = std::fs::read(d.path().join(".sweep/journal.log")).unwrap();
        let dec = journal::decode(&bytes).unwrap();
        assert_eq!(dec.records, vec![committed(1), committed(2), committed(3)]);
    }
}
