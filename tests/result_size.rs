//! Issue 14, item 1: a `pmcer-time` task's result carries its window frames
//! sparsely (`sweep_core::sparse`), so its bytes are bounded by the pixels
//! that received deposits, not by frames × pixels; and merging it gives the
//! very bits dense buffers gave.
//!
//! The figure at production size (256² × 45 frames) is a bench:
//! `sweep-bench table1 --resolution 256x256 --frames 0..45 --first-task-only`
//! (docs/benchmarks.md §9).

use std::collections::BTreeMap;
use std::sync::Arc;

use sweep_core::{IntegratorKind, RenderSettings, TaskKey, TaskResult, World};
use sweep_film::FrameBuffer;

fn settings(integrator: IntegratorKind) -> RenderSettings {
    RenderSettings { integrator, width: 64, height: 64, first_frame: 0, end_frame: 9, seed: 5, ..RenderSettings::default() }
}

fn task(integrator: IntegratorKind, frame: u32) -> TaskResult {
    let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
    let world = World::new(scene, settings(integrator));
    sweep_integrators::for_settings(&world.settings).run_task(&world, TaskKey { iteration: 0, frame })
}

/// The result's postcard bytes with its dense buffer and sparse frames
/// unpacked (sweep_core::packed::unpacked_len).
fn unpacked_len(r: &TaskResult) -> u64 {
    sweep_core::packed::unpacked_len(postcard::to_stdvec(r).unwrap().len() as u64, r)
}

fn varint_len(v: u64) -> u64 {
    (64 - v.max(1).leading_zeros() as u64).div_ceil(7)
}

#[test]
fn a_windowed_result_is_sparse_bounded_and_merges_to_the_dense_bits() {
    // The centre of 0..9: every other frame is inside its ±20 window.
    let centre = 4;
    let fbf = task(IntegratorKind::Pmcer, centre);
    let t = task(IntegratorKind::PmcerTime, centre);
    let fbf_bytes = postcard::to_stdvec(&fbf).unwrap().len() as u64;
    let t_bytes = postcard::to_stdvec(&t).unwrap().len() as u64;
    let px = 64 * 64u64;
    assert!(t.records.is_empty(), "a 9-frame job has no frame outside a ±20 window");
    assert_eq!(t.others.iter().map(|o| o.frame).collect::<Vec<_>>(), (0..9).filter(|&f| f != centre).collect::<Vec<_>>());

    // The bound: per window frame its number, the packed section's length,
    // method and unpacked length (sweep_core::packed: never more than
    // stored), the count and then per touched pixel one index varint (gaps
    // below 2^13 here: ≤ 2 bytes) and at most three f64.
    let touched: u64 = t.others.iter().map(|o| o.len() as u64).sum();
    let sparse_bytes: u64 = t.others.iter().map(|o| postcard::to_stdvec(o).unwrap().len() as u64).sum();
    let bound: u64 = t.others.iter().map(|o| 2 + 3 * varint_len(o.len() as u64 * 26 + 2) + o.len() as u64 * 26).sum();
    assert!(sparse_bytes <= bound, "{sparse_bytes} bytes for {touched} pixels, bound {bound}");
    // What the dense form cost: a full f64 buffer per window frame.
    let dense_bytes = t.others.len() as u64 * (px * 24 + 8);
    let old_total = t_bytes - sparse_bytes + dense_bytes;
    // Both results as they were before their pixel sections were packed
    // (codec version 2), for the record: what the deflate saves each.
    let (fbf_raw, t_raw) = (unpacked_len(&fbf), unpacked_len(&t));
    eprintln!(
        "64x64 x 9 frames, centre {centre}: frame-by-frame {fbf_bytes} B; time perturbation {t_bytes} B = {:.2}x \
         (unpacked: {fbf_raw} B and {t_raw} B = {:.2}x; dense window frames would be {old_total} B); \
         {touched} of {} window pixels touched ({:.1}%), {:.1} B per touched pixel",
        t_bytes as f64 / fbf_bytes as f64,
        t_raw as f64 / fbf_raw as f64,
        t.others.len() as u64 * px,
        100.0 * touched as f64 / (t.others.len() as u64 * px) as f64,
        sparse_bytes as f64 / touched.max(1) as f64
    );
    assert!(t_bytes < old_total, "sparse must never cost more than the dense frames here");
    // Measured 2.04x packed (3.48x unpacked, the form before packing): a
    // result whose sections lost their deflate fails this.
    assert!(t_bytes <= 3 * fbf_bytes, "{t_bytes} B over {fbf_bytes} B");
    assert!(fbf_bytes < fbf_raw && t_bytes < t_raw, "packing must save bytes on both kinds of result");

    // The merge on real data: adding the sparse sums into accumulators that
    // hold values gives the bits of adding full buffers holding the same
    // sums and +0.0 elsewhere (what the merger added before); sparse.rs's
    // unit test checks the sums against a dense accumulation deposit by deposit.
    let mut sparse_acc: BTreeMap<u32, FrameBuffer> = (0..9).map(|f| (f, FrameBuffer::new(64, 64))).collect();
    for acc in sparse_acc.values_mut() {
        // Start from a previous iteration's values, not zeros.
        acc.merge(&fbf.buffer);
    }
    let mut dense_acc = sparse_acc.clone();
    t.merge_into(&mut sparse_acc);
    dense_acc.get_mut(&centre).unwrap().merge(&t.buffer);
    for o in &t.others {
        dense_acc.get_mut(&o.frame).unwrap().merge(&o.to_dense(64, 64));
    }
    for f in 0..9 {
        let bits = |b: &FrameBuffer| b.px.iter().flat_map(|p| p.map(f64::to_bits)).collect::<Vec<_>>();
        assert!(bits(&sparse_acc[&f]) == bits(&dense_acc[&f]), "frame {f}: sparse and dense merges differ");
    }
}
