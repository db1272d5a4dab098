//! The one place the wire's names and the domain's meet: `sweep.v1.TaskKey`
//! ↔ [`sweep_job::TaskKey`] (the one key, owned by `sweep-task-key` and shared
//! with the rendering core) and `sweep.v1.Lease` ↔ [`sweep_job::LeaseId`].
//!
//! Each conversion destructures its source completely, so a field added on
//! either side is a compile error here rather than a value silently dropped;
//! the tests check the round trips (through the encoded bytes too) on the
//! edge values of every field.

use crate::pb;

impl From<sweep_job::TaskKey> for pb::TaskKey {
    fn from(k: sweep_job::TaskKey) -> Self {
        let sweep_job::TaskKey { iteration, frame } = k;
        pb::TaskKey { iteration, frame }
    }
}

impl From<pb::TaskKey> for sweep_job::TaskKey {
    fn from(k: pb::TaskKey) -> Self {
        let pb::TaskKey { iteration, frame } = k;
        sweep_job::TaskKey { iteration, frame }
    }
}

impl From<sweep_job::LeaseId> for pb::Lease {
    fn from(l: sweep_job::LeaseId) -> Self {
        let sweep_job::LeaseId { epoch, seq } = l;
        pb::Lease { epoch, seq }
    }
}

impl From<pb::Lease> for sweep_job::LeaseId {
    fn from(l: pb::Lease) -> Self {
        let pb::Lease { epoch, seq } = l;
        sweep_job::LeaseId { epoch, seq }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;
    use sweep_job::{LeaseId, TaskKey};

    const U32S: [u32; 5] = [0, 1, 127, 128, u32::MAX];
    const U64S: [u64; 5] = [0, 1, 1 << 32, (1 << 63) + 5, u64::MAX];

    #[test]
    fn task_key_round_trips_through_the_wire_and_its_bytes() {
        for iteration in U32S {
            for frame in U32S {
                let k = TaskKey { iteration, frame };
                let w = pb::TaskKey::from(k);
                assert_eq!((w.iteration, w.frame), (iteration, frame), "field swapped or lost");
                assert_eq!(TaskKey::from(w), k);
                let decoded = pb::TaskKey::decode(w.encode_to_vec().as_slice()).unwrap();
                assert_eq!(TaskKey::from(decoded), k);
                // And from the wire side: pb → domain → pb is the identity.
                assert_eq!(pb::TaskKey::from(TaskKey::from(w)), w);
            }
        }
    }

    #[test]
    fn lease_round_trips_through_the_wire_and_its_bytes() {
        for epoch in U32S {
            for seq in U64S {
                let l = LeaseId { epoch, seq };
                let w = pb::Lease::from(l);
                assert_eq!((w.epoch, w.seq), (epoch, seq), "field swapped or lost");
                assert_eq!(LeaseId::from(w), l);
                let decoded = pb::Lease::decode(w.encode_to_vec().as_slice()).unwrap();
                assert_eq!(LeaseId::from(decoded), l);
                assert_eq!(pb::Lease::from(LeaseId::from(w)), w);
            }
        }
    }
}
