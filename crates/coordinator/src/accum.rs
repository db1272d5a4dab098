//! The frames' accumulators (each frame's f64 RGB sum over whole
//! iterations), resident in memory up to a bound and on disk beyond it
//! (issue 14, item 2; docs/distributed.md, "Accumulators on disk").
//!
//! ```text
//! OUT/.sweep/accum/index.bin       iterations merged, each frame's file digest, the reports
//! OUT/.sweep/accum/frame_F.G.acc   frame F after G whole iterations: f64 LE RGB, row-major
//! ```
//!
//! At most `capacity` accumulators are in memory (`--accumulator-memory`
//! over 24 bytes a pixel); the others are files. Merging iteration m is one
//! transaction from generation m to generation m + 1:
//!
//! - every result of m is added, in frame order, share by share
//!   ([`sweep_core::TaskResult::shares`]), into the accumulators it names.
//!   One that is not resident is read back (its file of generation m, or of
//!   m + 1 if it was already spilled during this merge); to make room, the
//!   least recently used one is dropped, written first as generation m + 1
//!   if it holds additions of m;
//! - [`Accumulators::commit`] writes every frame's generation m + 1 (its
//!   file and its EXR/PNG), then the index naming generation m + 1 (an
//!   atomic rename: the commit point), then removes generation m's files;
//! - a write that fails (a full disk) aborts the transaction
//!   ([`Accumulators::abort`]): generation m + 1 is dropped, from memory and
//!   disk, and the merge is retried later from generation m, whose files,
//!   like the iteration's result files, are untouched until the commit. A
//!   crash at any point leaves the index naming m or m + 1, both whole; the
//!   files of the other generation are removed at the next start.
//!
//! Durability (kill -9 and power cuts alike). Every file here is written
//! to a temporary name, fsynced, and renamed ([`Disk::write_file`]), and the
//! directory is fsynced ([`sync_dir`]) twice per commit: once after the
//! generation's accumulator files and before the index, so the index can
//! never durably name a file whose name or bytes are not on disk, and once
//! after the index, before generation m's files (and the iteration's result
//! files, merger.rs) are removed, so a generation is deleted only once the
//! index that replaces it is durable. After kill -9 the kernel keeps every
//! completed write and each rename is atomic, so the fsyncs are not what
//! makes resume correct there: that is the order (files, index, deletions)
//! and each file's SHA-256 in the index, checked on every read. What the
//! fsyncs add is that the same holds after a power cut or kernel crash.
//! Resume thus finds the index of generation m or m + 1, with every file
//! it names whole; it re-merges from there in the same order, so the frames
//! are bit-identical to an uninterrupted run's.
//!
//! Each accumulator receives its additions in the order the all-in-memory
//! merge made them, so the frames are bit-identical whatever the bound and
//! however many workers rendered. Every file is checked against its SHA-256
//! (kept in memory, and in the index) whenever it is read back. Every write
//! goes through [`Disk`] (a temporary file, then a rename).

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use anyhow::Context;
use sweep_film::FrameBuffer;
use sweep_proto::codec;

use crate::diskio::{Disk, sync_dir};
use crate::embedded::FrameReport;

const INDEX_MAGIC: &[u8; 8] = b"SWACC2\n\0";
/// The index's name in `OUT/.sweep/accum/`.
pub const INDEX: &str = "index.bin";

/// Bytes of one frame's accumulator (in memory and on disk).
pub fn frame_bytes(width: u32, height: u32) -> u64 {
    width as u64 * height as u64 * 24
}

/// Accumulators held in memory for a budget of `budget` bytes: at least one,
/// at most every frame.
pub fn capacity(budget: u64, width: u32, height: u32, frames: usize) -> usize {
    let per = frame_bytes(width, height).max(1);
    ((budget / per).min(frames as u64) as usize).max(1)
}

/// Whole iterations the folder's accumulators hold, read from the header
/// of the index (or of an earlier version's snapshot: both put the count
/// right after their magic) without checking the files; 0 if neither is there.
pub fn peek_merged(state_dir: &Path) -> u32 {
    use std::io::Read;
    let dir = state_dir.join("accum");
    for name in [INDEX, "snapshot.bin"] {
        let mut head = [0u8; 12];
        if std::fs::File::open(dir.join(name)).and_then(|mut f| f.read_exact(&mut head)).is_ok() {
            return u32::from_le_bytes([head[8], head[9], head[10], head[11]]);
        }
    }
    0
}

/// Why merging could not go on.
#[derive(Debug, thiserror::Error)]
pub enum AccError {
    /// A write failed (a full disk): the merge is retried, nothing is lost.
    #[error("{}: cannot write", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Writing a frame's EXR/PNG failed (retried like a write).
    #[error("frame {frame}: cannot write its image")]
    Output {
        /// The frame.
        frame: u32,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
    /// A file that must hold an accumulator is missing or fails its check.
    #[error("{}: {why}; move the output folder aside to start over", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        why: String,
    },
}

impl AccError {
    /// Whether retrying later can succeed (a write), or the job cannot go on.
    pub fn is_retryable(&self) -> bool {
        !matches!(self, AccError::Corrupt { .. })
    }
}

#[derive(Debug)]
struct Slot {
    buf: FrameBuffer,
    /// Whole iterations summed in it: the committed generation, or the one
    /// being merged once an addition of it arrived.
    generation: u32,
    /// Whether a file (or, at generation 0, nothing: zeros) holds exactly it.
    saved: bool,
    /// Last use (for least-recently-used eviction).
    used: u64,
}

/// The job's accumulators: some resident, the rest in files.
#[derive(Debug)]
pub struct Accumulators {
    dir: PathBuf,
    disk: Disk,
    frames: Vec<u32>,
    width: u32,
    height: u32,
    capacity: usize,
    /// Whole iterations in the committed generation (the index's).
    merged: u32,
    /// SHA-256 of each committed file (empty at generation 0).
    digests: BTreeMap<u32, [u8; 32]>,
    /// SHA-256 of each file of the generation being merged, written so far.
    pending: BTreeMap<u32, [u8; 32]>,
    slots: BTreeMap<u32, Slot>,
    /// Resident frames by last use, oldest first (`Slot::used` → frame).
    lru: BTreeMap<u64, u32>,
    clock: u64,
    /// Accumulators read back from disk since the start.
    pub loads: u64,
    /// Accumulators written out to make room since the start.
    pub spills: u64,
}

fn file_name(frame: u32, generation: u32) -> String {
    format!("frame_{frame}.{generation}.acc")
}

/// `(frame, generation)` of an accumulator file's name.
fn parse_name(name: &str) -> Option<(u32, u32)> {
    let rest = name.strip_prefix("frame_")?.strip_suffix(".acc")?;
    let (f, g) = rest.split_once('.')?;
    Some((f.parse().ok()?, g.parse().ok()?))
}

fn save(dir: &Path, disk: &Disk, frame: u32, generation: u32, buf: &FrameBuffer) -> Result<[u8; 32], AccError> {
    let bytes = codec::encode_f64le(&buf.px);
    let path = dir.join(file_name(frame, generation));
    disk.write_file(&path, &bytes).map_err(|source| AccError::Write { path, source })?;
    Ok(codec::sha256(&bytes))
}

impl Accumulators {
    /// The accumulators of a job folder's state directory: the committed
    /// generation named by the index (every file checked now, the first
    /// `capacity` kept resident), the snapshot of an earlier version
    /// (converted into files, then removed), or zeros for a new job. Files
    /// of another generation (a killed run's) are removed. Also returns the
    /// per-frame reports.
    pub fn open(
        state_dir: &Path,
        disk: Disk,
        frames: Range<u32>,
        width: u32,
        height: u32,
        budget: u64,
    ) -> anyhow::Result<(Accumulators, BTreeMap<u32, FrameReport>)> {
        let dir = state_dir.join("accum");
        std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
        let list: Vec<u32> = frames.clone().collect();
        let mut a = Accumulators {
            capacity: capacity(budget, width, height, list.len()),
            dir,
            disk,
            frames: list,
            width,
            height,
            merged: 0,
            digests: BTreeMap::new(),
            pending: BTreeMap::new(),
            slots: BTreeMap::new(),
            lru: BTreeMap::new(),
            clock: 0,
            loads: 0,
            spills: 0,
        };
        let index = a.dir.join(INDEX);
        let reports = if index.exists() {
            let (merged, digests, reports) = read_index(&index, &frames, width, height)?;
            a.merged = merged;
            a.digests = digests;
            for f in a.frames.clone() {
                let d = a.digests[&f];
                let buf = a.read(f, merged, &d)?;
                if a.slots.len() < a.capacity {
                    a.put(f, Slot { buf, generation: merged, saved: true, used: 0 });
                }
            }
            reports
        } else if let Some((merged, acc, reports)) = crate::journal::read_snapshot(state_dir, frames.clone(), width, height)? {
            // An earlier version's single snapshot: the same sums, one file a frame.
            for (f, buf) in acc {
                let d = save(&a.dir, &a.disk, f, merged, &buf)?;
                a.digests.insert(f, d);
                if a.slots.len() < a.capacity {
                    a.put(f, Slot { buf, generation: merged, saved: true, used: 0 });
                }
            }
            a.merged = merged;
            a.sync()?;
            write_index(&a.dir, &a.disk, merged, &a.digests, width, height, &reports)?;
            // Durable before remove_strays deletes the snapshot.
            a.sync()?;
            tracing::info!(iterations = merged, "converted an earlier version's snapshot into one accumulator file per frame");
            reports
        } else {
            a.frames.iter().map(|&f| (f, FrameReport { frame: f, ..Default::default() })).collect()
        };
        a.remove_strays();
        Ok((a, reports))
    }

    /// Whole iterations in the committed generation.
    pub fn merged(&self) -> u32 {
        self.merged
    }

    /// Accumulators held in memory at most.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Accumulators in memory now.
    pub fn resident(&self) -> usize {
        self.slots.len()
    }

    /// Frames of the job.
    pub fn frames(&self) -> &[u32] {
        &self.frames
    }

    /// Add into frame `frame`'s accumulator for the generation being merged
    /// (`f` makes the additions); a frame that is not the job's is skipped.
    pub fn add(&mut self, frame: u32, f: impl FnOnce(&mut FrameBuffer)) -> Result<(), AccError> {
        if self.frames.binary_search(&frame).is_err() {
            return Ok(());
        }
        let next = self.merged + 1;
        let s = self.slot(frame)?;
        s.generation = next;
        s.saved = false;
        f(&mut s.buf);
        Ok(())
    }

    /// Finish the generation being merged: every frame's file and image
    /// (`out`, given its sum), then the index, then generation m's files
    /// go. On an error nothing is committed; call [`Accumulators::abort`].
    pub fn commit(
        &mut self,
        reports: &BTreeMap<u32, FrameReport>,
        mut out: impl FnMut(u32, &FrameBuffer) -> anyhow::Result<()>,
    ) -> Result<(), AccError> {
        let next = self.merged + 1;
        // The resident ones first (no reads), then the others in frame order.
        let mut order: Vec<u32> = self.slots.keys().copied().collect();
        order.extend(self.frames.iter().copied().filter(|f| !self.slots.contains_key(f)));
        for f in order {
            self.slot(f)?;
            let Accumulators { slots, dir, disk, pending, .. } = self;
            let s = slots.get_mut(&f).expect("slot() made it resident");
            if s.generation != next {
                // No addition this iteration: the same sums, as the next generation.
                s.generation = next;
                s.saved = false;
            }
            out(f, &s.buf).map_err(|e| AccError::Output { frame: f, source: e.into() })?;
            if !s.saved {
                pending.insert(f, save(dir, disk, f, next, &s.buf)?);
                s.saved = true;
            }
        }
        self.sync()?;
        write_index(&self.dir, &self.disk, next, &self.pending, self.width, self.height, reports)?;
        self.sync()?;
        let old = self.merged;
        self.merged = next;
        self.digests = std::mem::take(&mut self.pending);
        if old > 0 {
            // No longer named by the index; a file left here is removed at the next start.
            for &f in &self.frames {
                let _ = std::fs::remove_file(self.dir.join(file_name(f, old)));
            }
        }
        Ok(())
    }

    /// Drop the generation being merged (memory and files): the committed
    /// one is what remains, and the merge can be run again from it.
    pub fn abort(&mut self) {
        let next = self.merged + 1;
        self.slots.retain(|_, s| s.generation != next);
        let slots = &self.slots;
        self.lru.retain(|_, f| slots.contains_key(f));
        for &f in self.pending.keys() {
            let _ = std::fs::remove_file(self.dir.join(file_name(f, next)));
        }
        self.pending.clear();
    }

    /// The directory's renames durable (see the header for the two points).
    fn sync(&self) -> Result<(), AccError> {
        sync_dir(&self.dir).map_err(|source| AccError::Write { path: self.dir.clone(), source })
    }

    /// Frame `frame`'s slot, read back if it is not resident (making room first).
    fn slot(&mut self, frame: u32) -> Result<&mut Slot, AccError> {
        if !self.slots.contains_key(&frame) {
            while self.slots.len() >= self.capacity {
                self.evict()?;
            }
            let s = self.load(frame)?;
            self.put(frame, s);
        }
        self.clock += 1;
        let clock = self.clock;
        let s = self.slots.get_mut(&frame).expect("resident now");
        self.lru.remove(&s.used);
        self.lru.insert(clock, frame);
        s.used = clock;
        Ok(s)
    }

    /// Make `s` frame `frame`'s resident slot, the most recently used.
    fn put(&mut self, frame: u32, mut s: Slot) {
        self.clock += 1;
        s.used = self.clock;
        self.lru.insert(self.clock, frame);
        self.slots.insert(frame, s);
    }

    /// Drop the least recently used accumulator, written first if no file holds it.
    fn evict(&mut self) -> Result<(), AccError> {
        let Some((&used, &f)) = self.lru.iter().next() else { return Ok(()) };
        let s = &self.slots[&f];
        if !s.saved {
            let d = save(&self.dir, &self.disk, f, s.generation, &s.buf)?;
            self.pending.insert(f, d);
            self.spills += 1;
        }
        self.slots.remove(&f);
        self.lru.remove(&used);
        Ok(())
    }

    fn load(&mut self, frame: u32) -> Result<Slot, AccError> {
        let next = self.merged + 1;
        let (buf, generation) = if let Some(d) = self.pending.get(&frame).copied() {
            (self.read(frame, next, &d)?, next)
        } else if self.merged == 0 {
            return Ok(Slot { buf: FrameBuffer::new(self.width, self.height), generation: 0, saved: true, used: 0 });
        } else {
            let path = self.dir.join(file_name(frame, self.merged));
            let d = self.digests.get(&frame).copied().ok_or_else(|| AccError::Corrupt { path, why: "not named by the index".into() })?;
            (self.read(frame, self.merged, &d)?, self.merged)
        };
        self.loads += 1;
        Ok(Slot { buf, generation, saved: true, used: 0 })
    }

    fn read(&self, frame: u32, generation: u32, digest: &[u8; 32]) -> Result<FrameBuffer, AccError> {
        let path = self.dir.join(file_name(frame, generation));
        let bad = |why: &str| AccError::Corrupt { path: path.clone(), why: why.to_string() };
        let bytes = std::fs::read(&path).map_err(|e| bad(&format!("cannot read ({e})")))?;
        if bytes.len() as u64 != frame_bytes(self.width, self.height) {
            return Err(bad("has the wrong size"));
        }
        if &codec::sha256(&bytes) != digest {
            return Err(bad("fails its checksum"));
        }
        let px = codec::decode_f64le(&bytes).ok_or_else(|| bad("has the wrong size"))?;
        Ok(FrameBuffer { width: self.width, height: self.height, px })
    }

    /// Files of any generation but the committed one (a killed run's), and
    /// a converted snapshot.
    fn remove_strays(&self) {
        let Ok(rd) = std::fs::read_dir(&self.dir) else { return };
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let stray = match parse_name(&name) {
                Some((f, g)) => g != self.merged || self.merged == 0 || self.frames.binary_search(&f).is_err(),
                None => name == "snapshot.bin" && self.merged > 0 && self.dir.join(INDEX).exists(),
            };
            if stray {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// The index: magic, u32 merged, u32 frames, u32 width, u32 height, per
/// frame (u32 index, SHA-256 of its file), u32 length + JSON reports,
/// SHA-256 of all before. Written atomically: the commit point of a merge.
fn write_index(
    dir: &Path,
    disk: &Disk,
    merged: u32,
    digests: &BTreeMap<u32, [u8; 32]>,
    width: u32,
    height: u32,
    reports: &BTreeMap<u32, FrameReport>,
) -> Result<(), AccError> {
    let mut b = Vec::with_capacity(24 + digests.len() * 36 + 4096);
    b.extend_from_slice(INDEX_MAGIC);
    for v in [merged, digests.len() as u32, width, height] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for (f, d) in digests {
        b.extend_from_slice(&f.to_le_bytes());
        b.extend_from_slice(d);
    }
    let j = crate::journal::encode_reports(reports);
    b.extend_from_slice(&(j.len() as u32).to_le_bytes());
    b.extend_from_slice(&j);
    let d = codec::sha256(&b);
    b.extend_from_slice(&d);
    let path = dir.join(INDEX);
    disk.write_file(&path, &b).map_err(|source| AccError::Write { path, source })
}

type Index = (u32, BTreeMap<u32, [u8; 32]>, BTreeMap<u32, FrameReport>);

fn read_index(path: &Path, frames: &Range<u32>, width: u32, height: u32) -> Result<Index, AccError> {
    let bad = |why: &str| AccError::Corrupt { path: path.to_path_buf(), why: why.to_string() };
    let b = std::fs::read(path).map_err(|e| bad(&format!("cannot read ({e})")))?;
    if b.len() < 24 + 4 + 32 || &b[..8] != INDEX_MAGIC {
        return Err(bad("not an accumulator index"));
    }
    let (body, digest) = b.split_at(b.len() - 32);
    if codec::sha256(body) != digest {
        return Err(bad("fails its checksum"));
    }
    let u = |i: usize| -> Result<u32, AccError> {
        let s = body.get(i..i + 4).ok_or_else(|| bad("truncated"))?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    };
    let (merged, n, w, h) = (u(8)?, u(12)?, u(16)?, u(20)?);
    if (w, h) != (width, height) || n as usize != frames.len() {
        return Err(bad("is of another resolution or frame range"));
    }
    let mut digests = BTreeMap::new();
    let mut at = 24;
    for _ in 0..n {
        let f = u(at)?;
        let d: [u8; 32] = body.get(at + 4..at + 36).ok_or_else(|| bad("truncated"))?.try_into().map_err(|_| bad("truncated"))?;
        digests.insert(f, d);
        at += 36;
    }
    if digests.keys().copied().ne(frames.clone()) {
        return Err(bad("names other frames"));
    }
    let jl = u(at)? as usize;
    let reports = crate::journal::decode_reports(body.get(at + 4..at + 4 + jl).ok_or_else(|| bad("truncated"))?)
        .ok_or_else(|| bad("bad reports"))?;
    Ok((merged, digests, reports))
}

#[cfg(test)]
#[path = "accum_tests.rs"]
mod tests;
