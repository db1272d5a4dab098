//! A unit of work: one frame of one iteration. The scheduler hands these
//! out; their results merge by addition.

use serde::{Deserialize, Serialize};
use sweep_film::FrameBuffer;

use crate::sparse::SparseFrame;

/// A task: one frame of one iteration. Owned by `sweep-task-key`, which
/// the scheduler shares, so a key needs no conversion between them.
pub use sweep_task_key::TaskKey;

/// Rays traced, counted by whoever traces them and passed down explicitly
/// (no hidden per-thread state: a count is right whatever thread runs it).
#[derive(Default, Clone, Copy, Debug, PartialEq)]
pub struct PathCounters {
    /// Rays cast (intersection and visibility).
    pub rays: u64,
}

/// What a task did, summed over tasks for `render.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TaskStats {
    /// Samples traced (path-traced samples or seed positions).
    pub samples: u64,
    /// Rays cast, perturbation rays included.
    pub rays: u64,
    /// Samples whose estimate was NaN, ±Inf or negative: caught and dropped.
    /// The goal is zero; anything else is a bug report.
    pub non_finite: u64,
    /// The task's wall time, seconds.
    pub seconds: f64,
}

impl TaskStats {
    /// Add `o` into these statistics.
    pub fn add(&mut self, o: &TaskStats) {
        self.samples += o.samples;
        self.rays += o.rays;
        self.non_finite += o.non_finite;
        self.seconds += o.seconds;
    }
}

/// A task's result: what it deposited and what it did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskResult {
    /// Which task.
    pub key: TaskKey,
    /// Sum of this task's estimates per pixel, already normalised so that
    /// the frame is the mean over iterations of these buffers. On the wire
    /// its f64 bits shuffled by byte and deflated (packed.rs).
    #[serde(with = "crate::packed::dense")]
    pub buffer: FrameBuffer,
    /// Samples, rays, non-finite samples, time.
    pub stats: TaskStats,
    /// Other frames of the task's window that received deposits, ascending
    /// by frame, each as only the pixels that received energy (integrators
    /// that move paths between frames only; sparse.rs says why this form and
    /// why merging it gives the bits dense buffers gave).
    #[serde(default)]
    pub others: Vec<SparseFrame>,
    /// Deposits outside the window (integrators that move paths between
    /// frames only). Nothing deposited is dropped.
    #[serde(default)]
    pub records: Vec<OffCenterRecord>,
    /// The integrator's own statistics (named sums, merged by addition;
    /// `Integrator::report` reads their totals). Empty for `pt`.
    #[serde(default)]
    pub counters: Counters,
}

/// Named sums an integrator reports per task (e.g. proposals and
/// acceptances per perturbation): merged by addition, so any number of
/// tasks in any order gives the same totals. (The scheduler's tallies of
/// its own events are `sweep_job::EventCounts`, another concept.)
pub type Counters = std::collections::BTreeMap<String, f64>;

/// Add `o` into `acc`, key by key.
pub fn add_counters(acc: &mut Counters, o: &Counters) {
    for (k, v) in o {
        *acc.entry(k.clone()).or_default() += v;
    }
}

/// A deposit outside a task's in-memory window: frame, pixel index, radiance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OffCenterRecord {
    /// Frame the deposit belongs to.
    pub frame: u32,
    /// Pixel index (row-major).
    pub pixel: u32,
    /// Deposited radiance.
    pub rgb: [f32; 3],
}

impl TaskResult {
    /// Add this result into per-frame accumulators (the merge is addition,
    /// so any fixed order of results gives fixed bytes).
    pub fn merge_into(&self, acc: &mut std::collections::BTreeMap<u32, FrameBuffer>) {
        if let Some(a) = acc.get_mut(&self.key.frame) {
            a.merge(&self.buffer);
        }
        for o in &self.others {
            if let Some(a) = acc.get_mut(&o.frame) {
                o.merge_into(a);
            }
        }
        for r in &self.records {
            if let Some(a) = acc.get_mut(&r.frame) {
                a.add_f64(r.pixel as usize, [r.rgb[0] as f64, r.rgb[1] as f64, r.rgb[2] as f64]);
            }
        }
    }

    /// This result's additions, grouped by the frame they go into
    /// (ascending). Each share makes, into its frame's accumulator, exactly
    /// the additions [`TaskResult::merge_into`] makes into it and in the same
    /// order (the dense buffer, the window frame, then that frame's records
    /// in record order); additions into different frames never meet, so
    /// merging share by share, one accumulator at a time, gives the bits of
    /// `merge_into`. This is what lets a coordinator hold only some
    /// accumulators in memory.
    pub fn shares(&self) -> std::collections::BTreeMap<u32, FrameShare<'_>> {
        let mut m: std::collections::BTreeMap<u32, FrameShare<'_>> = std::collections::BTreeMap::new();
        m.entry(self.key.frame).or_default().dense = Some(&self.buffer);
        for o in &self.others {
            m.entry(o.frame).or_default().sparse.push(o);
        }
        for r in &self.records {
            m.entry(r.frame).or_default().records.push(r);
        }
        m
    }
}

/// What one result adds into one frame ([`TaskResult::shares`]).
#[derive(Debug, Default)]
pub struct FrameShare<'a> {
    /// The task's own buffer, when this is its frame.
    pub dense: Option<&'a FrameBuffer>,
    /// Its window's sums for this frame.
    pub sparse: Vec<&'a SparseFrame>,
    /// Its off-center records of this frame, in the result's order.
    pub records: Vec<&'a OffCenterRecord>,
}

impl FrameShare<'_> {
    /// Add this share into its frame's accumulator, in `merge_into`'s order.
    pub fn merge_into(&self, acc: &mut FrameBuffer) {
        if let Some(d) = self.dense {
            acc.merge(d);
        }
        for o in &self.sparse {
            o.merge_into(acc);
        }
        for r in &self.records {
            acc.add_f64(r.pixel as usize, [r.rgb[0] as f64, r.rgb[1] as f64, r.rgb[2] as f64]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    use crate::sparse::tests::Lcg;

    /// Values over six orders of magnitude, so that the order of additions
    /// into one pixel shows in its bits.
    trait Value {
        fn value(&mut self) -> f32;
    }
    impl Value for Lcg {
        fn value(&mut self) -> f32 {
            (self.next() % 1000) as f32 * [1e-3, 1.0, 1e3][(self.next() % 3) as usize] + 0.1
        }
    }

    fn bits(b: &FrameBuffer) -> Vec<u64> {
        b.px.iter().flat_map(|p| p.map(f64::to_bits)).collect()
    }

    /// Merging a result share by share, one frame's accumulator at a time
    /// and the frames in reverse order, gives the bits of `merge_into` on
    /// accumulators that already hold values. The result's own frame also
    /// gets window sums and records, and the pixels are few, so that most
    /// pixels receive several additions and any reordering within a frame
    /// would change bits (checked: putting a share's records before its
    /// window sums fails this test).
    /// A result through postcard (its dense buffer and sparse frames
    /// packed, packed.rs) comes back with every bit, and any truncation of
    /// its bytes is refused. The buffer's values are of every kind: sums
    /// with zero low bytes, full f64, zeros, so both the deflated and the
    /// stored form occur across the two results.
    #[test]
    fn results_round_trip_bit_for_bit_and_truncations_are_refused() {
        let mut r = Lcg(3);
        for (w, h) in [(16u32, 8u32), (1, 1)] {
            let mut buffer = FrameBuffer::new(w, h);
            for (i, p) in buffer.px.iter_mut().enumerate() {
                *p = match i % 3 {
                    0 => [r.value() as f64, r.value() as f64 + r.value() as f64, 0.0],
                    1 => [r.next() as f64 / 7.0, f64::from_bits(r.next() << 20 | r.next()), 1e-310],
                    _ => [0.0; 3],
                };
            }
            let deposits: Vec<(u32, u32, [f32; 3])> = (0..200).map(|_| ((r.next() % 3) as u32, (r.next() % (w * h) as u64) as u32, [r.value(), r.value(), r.value()])).collect();
            let result = TaskResult {
                key: TaskKey { iteration: 1, frame: 1 },
                buffer,
                stats: TaskStats { samples: 5, rays: 9, non_finite: 0, seconds: 0.5 },
                others: crate::sparse::gather(deposits).into_iter().filter(|s| s.frame != 1).collect(),
                records: vec![OffCenterRecord { frame: 40, pixel: 0, rgb: [1.0, 2.0, 3.0] }],
                counters: Counters::from([("steps".to_string(), 3.0)]),
            };
            let flat: Vec<f64> = result.buffer.px.iter().flatten().copied().collect();
            let method = crate::packed::pack(&crate::packed::shuffle_f64(&flat))[0];
            assert_eq!(method, if w > 1 { crate::packed::DEFLATE } else { crate::packed::STORED }, "{w}x{h}");
            let bytes = postcard::to_stdvec(&result).unwrap();
            let back: TaskResult = postcard::from_bytes(&bytes).unwrap();
            assert_eq!(bits(&back.buffer), bits(&result.buffer));
            assert_eq!((back.buffer.width, back.buffer.height), (w, h));
            assert_eq!(back.others.len(), result.others.len());
            for (a, b) in back.others.iter().zip(&result.others) {
                assert_eq!((a.frame, &a.pixels), (b.frame, &b.pixels));
                assert_eq!(a.rgb.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>(), b.rgb.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>());
            }
            assert_eq!((back.key, &back.records, &back.counters, &back.stats), (result.key, &result.records, &result.counters, &result.stats));
            for cut in 0..bytes.len() {
                assert!(postcard::from_bytes::<TaskResult>(&bytes[..cut]).is_err(), "{w}x{h}: cut at {cut}");
            }
        }
    }

    #[test]
    fn shares_merge_to_the_bits_of_merge_into() {
        let (w, h, frames) = (8u32, 4u32, 5u32);
        let n = w * h;
        let mut r = Lcg(11);
        let mut buffer = FrameBuffer::new(w, h);
        for i in 0..n as usize {
            buffer.add_f64(i, [r.value() as f64, r.value() as f64, r.value() as f64]);
        }
        let deposits: Vec<(u32, u32, [f32; 3])> =
            (0..400).map(|_| ((r.next() % frames as u64) as u32, (r.next() % n as u64) as u32, [r.value(), r.value(), r.value()])).collect();
        let records = (0..300)
            .map(|_| OffCenterRecord { frame: (r.next() % frames as u64) as u32, pixel: (r.next() % n as u64) as u32, rgb: [r.value(), r.value(), r.value()] })
            .collect();
        let result = TaskResult {
            key: TaskKey { iteration: 0, frame: 2 },
            buffer,
            stats: TaskStats::default(),
            others: crate::sparse::gather(deposits),
            records,
            counters: Counters::new(),
        };
        let mut start: BTreeMap<u32, FrameBuffer> = BTreeMap::new();
        for f in 0..frames {
            let mut b = FrameBuffer::new(w, h);
            for i in 0..n as usize {
                b.add_f64(i, [r.value() as f64, 0.0, r.value() as f64 * 1e-5]);
            }
            start.insert(f, b);
        }
        let mut whole = start.clone();
        result.merge_into(&mut whole);
        let shares = result.shares();
        assert_eq!(shares.keys().copied().collect::<Vec<_>>(), (0..frames).collect::<Vec<_>>());
        for (&f, share) in shares.iter().rev() {
            let mut one = start[&f].clone();
            share.merge_into(&mut one);
            assert_eq!(bits(&one), bits(&whole[&f]), "frame {f}");
            assert_ne!(bits(&one), bits(&start[&f]), "frame {f} received nothing");
        }
    }
}
