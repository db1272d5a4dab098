//! Lease tags: HMAC-SHA256 (RFC 2104) of (job digest, task key, lease)
//! under a random key kept in the job folder (`OUT/.sweep/lease.key`,
//! created with the job). Every grant carries its tag, and a result repeats
//! it. After a coordinator restart the leases of the earlier run are gone
//! from memory, but the tag proves that this job granted that lease for
//! that key, so a worker's finished result is still accepted (when its key
//! is uncommitted) instead of thrown away and rendered again
//! (docs/distributed.md, "Leases … across a restart"). A forged or
//! foreign lease has no valid tag and is refused as before.

use std::path::Path;

use anyhow::{Context, Result};
use sha2::{Digest, Sha256};
use sweep_job::{LeaseId, TaskKey};

use crate::diskio::Disk;

/// Tag bytes sent on the wire (a truncated HMAC-SHA256, RFC 2104 §5).
pub const TAG_BYTES: usize = 16;

#[derive(Clone)]
pub struct LeaseKey([u8; 32]);

/// HMAC-SHA256 with a key of at most 64 bytes (the block size).
pub fn hmac_sha256(key: &[u8], msg: &[u8]) -> [u8; 32] {
    debug_assert!(key.len() <= 64);
    let mut ipad = [0x36u8; 64];
    let mut opad = [0x5cu8; 64];
    for (i, k) in key.iter().enumerate().take(64) {
        ipad[i] ^= k;
        opad[i] ^= k;
    }
    let inner = Sha256::new().chain_update(ipad).chain_update(msg).finalize();
    Sha256::new().chain_update(opad).chain_update(inner).finalize().into()
}

fn random_key() -> [u8; 32] {
    use std::io::Read;
    let mut k = [0u8; 32];
    if std::fs::File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut k)).is_ok() {
        return k;
    }
    // No /dev/urandom: std's randomly seeded hasher, four times.
    use std::hash::{BuildHasher, Hasher};
    for (i, c) in k.chunks_mut(8).enumerate() {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_usize(i);
        h.write_u128(std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos()));
        c.copy_from_slice(&h.finish().to_le_bytes());
    }
    k
}

impl LeaseKey {
    /// The job folder's key, created on first use.
    pub fn load_or_create(state_dir: &Path, disk: &Disk) -> Result<LeaseKey> {
        let p = state_dir.join("lease.key");
        if let Ok(b) = std::fs::read(&p) {
            if let Ok(k) = <[u8; 32]>::try_from(b.as_slice()) {
                return Ok(LeaseKey(k));
            }
        }
        let k = random_key();
        disk.write_file(&p, &k).with_context(|| format!("{}: cannot write", p.display()))?;
        Ok(LeaseKey(k))
    }

    pub fn from_bytes(k: [u8; 32]) -> LeaseKey {
        LeaseKey(k)
    }

    pub fn tag(&self, job_digest: &[u8], key: TaskKey, lease: LeaseId) -> Vec<u8> {
        let mut m = Vec::with_capacity(job_digest.len() + 20);
        m.extend_from_slice(job_digest);
        m.extend_from_slice(&key.iteration.to_le_bytes());
        m.extend_from_slice(&key.frame.to_le_bytes());
        m.extend_from_slice(&lease.epoch.to_le_bytes());
        m.extend_from_slice(&lease.seq.to_le_bytes());
        hmac_sha256(&self.0, &m)[..TAG_BYTES].to_vec()
    }

    pub fn verify(&self, job_digest: &[u8], key: TaskKey, lease: LeaseId, tag: &[u8]) -> bool {
        sweep_proto::meta::ct_eq(&self.tag(job_digest, key, lease), tag)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02x}")).collect()
    }

    #[test]
    fn hmac_matches_rfc_4231() {
        // RFC 4231, test case 2.
        assert_eq!(
            hex(&hmac_sha256(b"Jefe", b"what do ya want for nothing?")),
            "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"
        );
        // Test case 1: key 20 × 0x0b, "Hi There".
        assert_eq!(
            hex(&hmac_sha256(&[0x0b; 20], b"Hi There")),
            "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7"
        );
    }

    #[test]
    fn a_tag_binds_job_key_and_lease_and_the_key_persists() {
        let d = tempfile::tempdir().unwrap();
        let k = LeaseKey::load_or_create(d.path(), &Disk::default()).unwrap();
        let again = LeaseKey::load_or_create(d.path(), &Disk::default()).unwrap();
        let (key, lease) = (TaskKey { iteration: 1, frame: 2 }, LeaseId { epoch: 3, seq: 4 });
        let t = k.tag(b"job", key, lease);
        assert!(again.verify(b"job", key, lease, &t));
        assert!(!k.verify(b"other job", key, lease, &t));
        assert!(!k.verify(b"job", TaskKey { iteration: 1, frame: 3 }, lease, &t));
        assert!(!k.verify(b"job", key, LeaseId { epoch: 3, seq: 5 }, &t));
        assert!(!LeaseKey::from_bytes([9; 32]).verify(b"job", key, lease, &t));
        assert!(!k.verify(b"job", key, lease, &[]));
    }
}
