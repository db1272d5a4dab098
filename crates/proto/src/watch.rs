//! Watch's snapshot-then-deltas stream: what changed between two statuses,
//! and how a client folds it back. A delta carries every scalar (they are a
//! few dozen bytes) and only the frames and workers that changed.

use crate::pb;

/// The change from `prev` to `next` (frames matched by number, workers by id).
pub fn delta(prev: &pb::JobStatus, next: &pb::JobStatus) -> pb::JobStatusDelta {
    let mut scalars = next.clone();
    scalars.frames.clear();
    scalars.workers.clear();
    let frames = next.frames.iter().filter(|f| !prev.frames.iter().any(|p| p == *f)).cloned().collect();
    let workers = next.workers.iter().filter(|w| !prev.workers.iter().any(|p| p == *w)).cloned().collect();
    let workers_removed =
        prev.workers.iter().filter(|p| !next.workers.iter().any(|w| w.id == p.id)).map(|p| p.id).collect();
    pb::JobStatusDelta { scalars: Some(scalars), frames, workers, workers_removed }
}

/// Fold a delta into the status a client holds.
pub fn apply(st: &mut pb::JobStatus, d: pb::JobStatusDelta) {
    let frames = std::mem::take(&mut st.frames);
    let workers = std::mem::take(&mut st.workers);
    if let Some(s) = d.scalars {
        *st = s;
    }
    st.frames = frames;
    st.workers = workers;
    for f in d.frames {
        match st.frames.iter_mut().find(|x| x.frame == f.frame) {
            Some(x) => *x = f,
            None => {
                st.frames.push(f);
                st.frames.sort_by_key(|x| x.frame);
            }
        }
    }
    st.workers.retain(|w| !d.workers_removed.contains(&w.id));
    for w in d.workers {
        match st.workers.iter_mut().find(|x| x.id == w.id) {
            Some(x) => *x = w,
            None => st.workers.push(w),
        }
    }
    st.workers.sort_by_key(|w| w.id);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(seq: u64, frames: &[(u32, u32)], workers: &[(u64, &str, u64)]) -> pb::JobStatus {
        pb::JobStatus {
            state: "running".into(),
            seq,
            tasks_committed: seq * 3,
            frames: frames
                .iter()
                .map(|&(frame, m)| pb::FrameStatus { frame, merged_iterations: m, committed_iterations: m + 1 })
                .collect(),
            workers: workers
                .iter()
                .map(|&(id, st, n)| pb::WorkerStatus { id, hostname: format!("h{id}"), state: st.into(), tasks_committed: n, ..Default::default() })
                .collect(),
            ..Default::default()
        }
    }

    /// Folding the deltas of a sequence of statuses reproduces each status
    /// exactly, and a delta holds only what changed.
    #[test]
    fn deltas_fold_back_to_the_snapshots() {
        let seq = [
            status(1, &[(0, 0), (1, 0), (2, 0)], &[(1, "idle", 0)]),
            status(2, &[(0, 1), (1, 0), (2, 0)], &[(1, "busy", 0), (2, "idle", 0)]),
            status(3, &[(0, 1), (1, 1), (2, 0)], &[(2, "busy", 1)]),
            status(4, &[(0, 1), (1, 1), (2, 0)], &[(2, "busy", 1), (3, "idle", 0)]),
            status(5, &[(0, 2), (1, 2), (2, 2)], &[]),
        ];
        let mut held = seq[0].clone();
        for w in seq.windows(2) {
            let d = delta(&w[0], &w[1]);
            assert!(d.frames.len() < w[1].frames.len() || w[1].frames.iter().all(|f| !w[0].frames.contains(f)));
            apply(&mut held, d);
            assert_eq!(held, w[1]);
        }
        let d = delta(&seq[1], &seq[2]);
        assert_eq!(d.frames.len(), 1);
        assert_eq!(d.workers_removed, vec![1]);
        assert_eq!(d.workers.len(), 1);
        // No change: a delta with nothing but the scalars.
        let d = delta(&seq[3], &seq[3]);
        assert!(d.frames.is_empty() && d.workers.is_empty() && d.workers_removed.is_empty());
    }
}
