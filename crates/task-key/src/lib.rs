//! L0: the identity of a task, owned here and nowhere else.
//!
//! The scheduler (`sweep-job`) leases and journals tasks by this key; the
//! rendering core (`sweep-core`) derives a task's random streams from
//! (seed, key) and labels its result with it. Both re-export this one type,
//! so a key passes between them without conversion, and the scheduler does
//! not depend on any rendering crate (docs/layout.md, "One TaskKey"). The
//! wire form (`sweep.v1.TaskKey`) converts to and from it in one place,
//! `sweep_proto::convert`, with a round-trip test.
#![warn(missing_docs)]

use serde::{Deserialize, Serialize};

/// One task: one frame of one iteration. Its random streams derive from
/// (seed, key) only, so a task rendered twice, anywhere, gives the same bytes.
///
/// The derived order is (iteration, frame), the order the scheduler hands
/// tasks out and the merger folds them in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TaskKey {
    /// Host iteration (pass) number.
    pub iteration: u32,
    /// Frame index.
    pub frame: u32,
}

impl std::fmt::Display for TaskKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "(iteration {}, frame {})", self.iteration, self.frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Journals and stored results written before the key had one owner hold
    /// it as postcard (two varints, iteration first): the bytes must not move.
    #[test]
    fn postcard_form_is_iteration_then_frame_as_varints() {
        let k = TaskKey { iteration: 3, frame: 300 };
        assert_eq!(postcard::to_stdvec(&k).unwrap(), vec![3, 0xac, 0x02]);
        let back: TaskKey = postcard::from_bytes(&[3, 0xac, 0x02]).unwrap();
        assert_eq!(back, k);
    }

    #[test]
    fn order_is_iteration_major() {
        let a = TaskKey { iteration: 0, frame: 9 };
        let b = TaskKey { iteration: 1, frame: 0 };
        assert!(a < b);
        assert_eq!(b.to_string(), "(iteration 1, frame 0)");
    }
}
