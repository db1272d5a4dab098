//! Journal records: what a coordinator appends to `OUT/.sweep/journal.log`
//! so that a restart resumes where it stopped.
//!
//! File format: the 8-byte magic `SWEEPJ1\n`, then records, each
//! `[u32 LE payload length][u32 LE CRC-32 of the payload][payload]`, where
//! the payload is a postcard-encoded [`Record`]. Records are only appended.
//! A torn or corrupt tail (a crash in the middle of an append) fails its
//! length or CRC check; decoding stops there and reports how many bytes are
//! valid, so the writer truncates the tail and carries on.

use serde::{Deserialize, Serialize};

use crate::sched::{LeaseId, TaskKey, WorkerId};

/// The first eight bytes of every journal file.
pub const MAGIC: &[u8; 8] = b"SWEEPJ1\n";
/// No record comes near this; a larger length is corruption.
pub const MAX_RECORD: usize = 1 << 20;

/// One journal record (postcard-encoded; variants are only ever appended,
/// so older journals keep decoding).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// A coordinator run began (epochs increase by one per run).
    Started {
        /// The run's number.
        epoch: u32,
        /// SHA-256 of the job's manifest (scene digest and settings).
        manifest_sha256: [u8; 32],
    },
    /// A verified result is durable in `results/` and is now THE result of its key.
    Committed {
        /// Which task.
        key: TaskKey,
        /// The lease it came under.
        lease: LeaseId,
        /// SHA-256 of the result file's bytes (checked on resume).
        sha256: [u8; 32],
        /// The worker that rendered it.
        worker: WorkerId,
        /// Samples the task traced.
        samples: u64,
        /// Rays the task cast.
        rays: u64,
        /// Non-finite samples it dropped.
        non_finite: u64,
        /// The task's render time, seconds.
        seconds: f64,
    },
    /// The time budget ran out: the job ends with `opened` iterations.
    StopOpening {
        /// Iterations open when the budget ran out.
        opened: u32,
    },
    /// The job was put on hold.
    Held {
        /// Why (a task failing on too many workers, a full disk, an operator).
        reason: String,
    },
    /// A hold was released.
    Released,
    /// An operator cancelled the job.
    Cancelled,
    /// Every frame is final.
    Finished,
}

/// One record framed for appending: length, CRC-32, payload.
pub fn encode(r: &Record) -> Vec<u8> {
    let payload = postcard::to_stdvec(r).expect("journal records always encode");
    let mut out = Vec::with_capacity(payload.len() + 8);
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    out
}

/// What a journal file holds.
#[derive(Debug, PartialEq)]
pub struct Decoded {
    /// Its whole, valid records, in order.
    pub records: Vec<Record>,
    /// Bytes (from the start of the file, magic included) that hold whole, valid records.
    pub valid_len: usize,
    /// True when bytes after `valid_len` were dropped.
    pub torn: bool,
}

/// A file that is not a journal at all.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum JournalError {
    /// It does not start with [`MAGIC`].
    #[error("not a sweep journal (bad magic)")]
    Magic,
}

/// Decode a whole journal file.
pub fn decode(bytes: &[u8]) -> Result<Decoded, JournalError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(JournalError::Magic);
    }
    let mut at = MAGIC.len();
    let mut records = Vec::new();
    loop {
        let rest = &bytes[at..];
        if rest.len() < 8 {
            break;
        }
        let len = u32::from_le_bytes(rest[0..4].try_into().unwrap()) as usize;
        let crc = u32::from_le_bytes(rest[4..8].try_into().unwrap());
        if len > MAX_RECORD || rest.len() < 8 + len {
            break;
        }
        let payload = &rest[8..8 + len];
        if crc32fast::hash(payload) != crc {
            break;
        }
        let Ok(r) = postcard::from_bytes::<Record>(payload) else { break };
        records.push(r);
        at += 8 + len;
    }
    Ok(Decoded { records, valid_len: at, torn: at != bytes.len() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sample() -> Vec<Record> {
        vec![
            Record::Started { epoch: 1, manifest_sha256: [7; 32] },
            Record::Committed {
                key: TaskKey { iteration: 2, frame: 5 },
                lease: LeaseId { epoch: 1, seq: 9 },
                sha256: [3; 32],
                worker: 42,
                samples: 1024,
                rays: 5000,
                non_finite: 0,
                seconds: 0.25,
            },
            Record::Held { reason: "x".into() },
            Record::Released,
            Record::StopOpening { opened: 3 },
            Record::Finished,
        ]
    }

    fn file(rs: &[Record]) -> Vec<u8> {
        let mut f = MAGIC.to_vec();
        for r in rs {
            f.extend(encode(r));
        }
        f
    }

    #[test]
    fn round_trip() {
        let f = file(&sample());
        let d = decode(&f).unwrap();
        assert_eq!(d.records, sample());
        assert_eq!(d.valid_len, f.len());
        assert!(!d.torn);
        assert_eq!(decode(b"garbage!"), Err(JournalError::Magic));
    }

    proptest! {
        /// Cutting the file anywhere, or flipping any byte, never yields a
        /// record that was not written: decoding keeps a prefix of the records.
        #[test]
        fn torn_or_corrupt_tail_keeps_a_prefix(cut in 0usize..400, flip in 0usize..400, bit in 0u8..8) {
            let rs = sample();
            let mut f = file(&rs);
            let cut = MAGIC.len() + cut % (f.len() - MAGIC.len() + 1);
            f.truncate(cut);
            if f.len() > MAGIC.len() {
                let i = MAGIC.len() + flip % (f.len() - MAGIC.len());
                f[i] ^= 1 << bit;
            }
            let d = decode(&f).unwrap();
            prop_assert!(d.records.len() <= rs.len());
            prop_assert_eq!(&d.records[..], &rs[..d.records.len()]);
            prop_assert!(d.valid_len <= f.len());
        }
    }
}
