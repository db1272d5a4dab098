//! Every field of a submitted result, checked against what its task can
//! produce before it can touch a frame (docs/distributed.md, "Exactly-once
//! commit", step 2). A result that fails any check is refused with
//! INVALID_ARGUMENT naming the field; nothing is clamped or dropped silently.
//!
//! What a task of (iteration m, frame f) can produce:
//! - `buffer`: the job's width × height, every value finite, ≥ 0 (radiance;
//!   the integrators drop negative and non-finite samples and count them in
//!   `non_finite`), and ≤ [`value_bound`];
//! - `others` (pmcer-time only): frames of its window, f ± `pmcer.window`,
//!   inside the job's frames, f itself excluded, ascending; each a sparse
//!   frame (its pixel indices ascending by construction of the decoder)
//!   whose pixels are inside the image and whose values are checked as
//!   `buffer`'s;
//! - `records` (pmcer-time only): deposits outside the window, in the job's
//!   frames, at a pixel of the image, each value finite and ≥ 0, and per
//!   channel their sum ≤ [`value_bound`];
//! - `counters`: a bounded number of short names, finite values;
//! - `stats.seconds` finite and ≥ 0.

use sweep_core::{RenderSettings, SparseFrame, TaskResult};
use sweep_film::FrameBuffer;
use sweep_job::TaskKey;
use sweep_proto::ApiError;

/// Largest value one task may put into one pixel channel (through its
/// buffers, and again through its records). A frame of iteration m sums, per
/// pixel, at most one buffer value and one records sum from each of the
/// job's F tasks of m, so ≤ 2·F·bound = f32::MAX; the written frame is the
/// mean over iterations, so it is ≤ f32::MAX too and never becomes `inf`
/// in the EXR.
pub fn value_bound(s: &RenderSettings) -> f64 {
    f32::MAX as f64 / (2.0 * s.frames().len().max(1) as f64)
}

/// Largest payload a task of this job can send: its buffers (limits.rs)
/// plus framing and statistics for pt and pmcer; pmcer-time adds
/// off-center records, bounded only by the protocol's cap.
pub fn max_payload_bytes(s: &RenderSettings) -> u64 {
    let cap = crate::cluster::MAX_RESULT_BYTES;
    match sweep_integrators::for_settings(s).sweep_window(s) {
        Some(_) => cap,
        None => crate::limits::result_bytes(s).saturating_add(1 << 20).min(cap),
    }
}

/// The largest preprocess part a job can receive: per pixel a variance
/// (8 bytes) and an image colour (12), per (tile, kernel) cell of the
/// pilot at most a varint count and a sum (18) — bounded here by a cell
/// per pixel and kernel for up to 8 kernels — plus 1 MiB for the rest.
pub fn max_part_bytes(s: &RenderSettings) -> u64 {
    let npx = s.width as u64 * s.height as u64;
    npx.saturating_mul(8 + 12 + 8 * 18).saturating_add(1 << 20).min(crate::cluster::MAX_RESULT_BYTES)
}

/// Names in `counters` (per perturbation, radius, reject cause): at most
/// this many, each at most [`MAX_COUNTER_NAME`] bytes (they go into render.json).
const MAX_COUNTERS: usize = 1024;
const MAX_COUNTER_NAME: usize = 128;

fn invalid(m: String) -> ApiError {
    ApiError::Invalid(m)
}

/// What is wrong with a pixel value, if anything: finite, ≥ 0, ≤ `bound`.
fn bad_value(p: &[f64; 3], bound: f64) -> Option<String> {
    if p.iter().all(|v| v.is_finite() && *v >= 0.0 && *v <= bound) {
        None
    } else if p.iter().any(|v| !v.is_finite()) {
        Some("non-finite".to_string())
    } else if p.iter().any(|v| *v < 0.0) {
        Some("negative".to_string())
    } else {
        Some(format!("above the bound {bound:.3e}"))
    }
}

fn check_sparse(s: &RenderSettings, key: TaskKey, o: &SparseFrame, bound: f64) -> Result<(), ApiError> {
    let n = s.width as u64 * s.height as u64;
    let f = o.frame;
    if o.pixels.len() != o.rgb.len() || o.pixels.windows(2).any(|p| p[0] >= p[1]) {
        return Err(invalid(format!("the pixels of frame {f} in the result of {key} are not ascending, once each: refused")));
    }
    if let Some(&i) = o.pixels.last().filter(|&&i| i as u64 >= n) {
        return Err(invalid(format!(
            "pixel {i} of frame {f} in the result of {key} is outside the {}x{} image: refused",
            s.width, s.height
        )));
    }
    for (i, p) in o.iter() {
        if let Some(what) = bad_value(&p, bound) {
            return Err(invalid(format!(
                "{what} value {p:?} at pixel ({}, {}) of frame {f} in the result of {key}: refused",
                i % s.width,
                i / s.width
            )));
        }
    }
    Ok(())
}

fn check_buffer(s: &RenderSettings, key: TaskKey, f: u32, b: &FrameBuffer, bound: f64) -> Result<(), ApiError> {
    let (w, h) = (s.width, s.height);
    if (b.width, b.height) != (w, h) || b.px.len() != (w as usize) * (h as usize) {
        return Err(invalid(format!(
            "frame {f} of the result of {key} is {}x{} ({} pixels), the job renders {w}x{h}",
            b.width,
            b.height,
            b.px.len()
        )));
    }
    if let Some((i, what)) = b.px.iter().enumerate().find_map(|(i, p)| bad_value(p, bound).map(|w| (i, w))) {
        let p = b.px[i];
        return Err(invalid(format!(
            "{what} value {p:?} at pixel ({}, {}) of frame {f} in the result of {key}: refused",
            i % w as usize,
            i / w as usize
        )));
    }
    Ok(())
}

/// The checks above, for a result whose header named `key`.
pub fn result(s: &RenderSettings, key: TaskKey, r: &TaskResult) -> Result<(), ApiError> {
    if (r.key.iteration, r.key.frame) != (key.iteration, key.frame) {
        return Err(invalid(format!(
            "the payload is the result of ({}, {}), the header says {key}",
            r.key.iteration, r.key.frame
        )));
    }
    let bound = value_bound(s);
    check_buffer(s, key, key.frame, &r.buffer, bound)?;
    let window = sweep_integrators::for_settings(s).sweep_window(s);
    if window.is_none() && (!r.others.is_empty() || !r.records.is_empty()) {
        return Err(invalid(format!(
            "the result of {key} carries {} other frame(s) and {} off-center record(s), which {} never makes: refused",
            r.others.len(),
            r.records.len(),
            s.integrator.name()
        )));
    }
    let frames = s.frames();
    let half = window.unwrap_or(0) as i64;
    let in_window = |f: u32| (f as i64 - key.frame as i64).abs() <= half;
    let mut last: Option<u32> = None;
    for o in &r.others {
        let f = o.frame;
        if !frames.contains(&f) || f == key.frame || !in_window(f) || last.is_some_and(|l| f <= l) {
            return Err(invalid(format!(
                "the result of {key} carries frame {f}, not a frame of its window ({}±{half} within {frames:?}, ascending, once each): refused",
                key.frame
            )));
        }
        last = Some(f);
        check_sparse(s, key, o, bound)?;
    }
    let n = s.width as u64 * s.height as u64;
    let mut sum = [0.0f64; 3];
    for rec in &r.records {
        if !frames.contains(&rec.frame) || in_window(rec.frame) || rec.pixel as u64 >= n {
            return Err(invalid(format!(
                "off-center record (frame {}, pixel {}) of {key} is not outside the window {}±{half} within {frames:?} at a pixel below {n}: refused",
                rec.frame, rec.pixel, key.frame
            )));
        }
        if rec.rgb.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(invalid(format!(
                "off-center record (frame {}, pixel {}) of {key} has the value {:?} (not finite, or negative): refused",
                rec.frame, rec.pixel, rec.rgb
            )));
        }
        for c in 0..3 {
            sum[c] += rec.rgb[c] as f64;
        }
    }
    if sum.iter().any(|v| *v > bound) {
        return Err(invalid(format!(
            "the off-center records of {key} sum to {sum:?}, above the bound {bound:.3e}: refused"
        )));
    }
    if !(r.stats.seconds.is_finite() && r.stats.seconds >= 0.0) {
        return Err(invalid(format!("stats.seconds {} of {key} is not a duration: refused", r.stats.seconds)));
    }
    let c = &r.counters;
    if c.len() > MAX_COUNTERS || c.keys().any(|k| k.len() > MAX_COUNTER_NAME) {
        return Err(invalid(format!(
            "the counters of {key} hold {} names (at most {MAX_COUNTERS} of at most {MAX_COUNTER_NAME} bytes are accepted): refused",
            c.len()
        )));
    }
    if let Some((k, v)) = c.iter().find(|(_, v)| !v.is_finite()) {
        return Err(invalid(format!("counter '{k}' of {key} is {v}, not a finite number: refused")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_core::IntegratorKind as Integrator;
    use sweep_core::task::OffCenterRecord;

    fn settings(integrator: Integrator) -> RenderSettings {
        RenderSettings { width: 4, height: 2, first_frame: 0, end_frame: 30, integrator, ..RenderSettings::default() }
    }

    fn good(s: &RenderSettings, frame: u32) -> TaskResult {
        let mut buffer = FrameBuffer::new(s.width, s.height);
        buffer.px[3] = [0.5, 1.0, 2.0];
        TaskResult {
            key: TaskKey { iteration: 0, frame },
            buffer,
            stats: Default::default(),
            others: vec![],
            records: vec![],
            counters: Default::default(),
        }
    }

    fn sparse(frame: u32, px: &[(u32, [f64; 3])]) -> SparseFrame {
        SparseFrame { frame, pixels: px.iter().map(|p| p.0).collect(), rgb: px.iter().map(|p| p.1).collect() }
    }

    fn err(s: &RenderSettings, r: &TaskResult) -> String {
        result(s, r.key, r).unwrap_err().to_string()
    }

    #[test]
    fn values_must_be_finite_non_negative_and_bounded() {
        let s = settings(Integrator::Pt);
        assert!(result(&s, TaskKey { iteration: 0, frame: 5 }, &good(&s, 5)).is_ok());
        for (v, word) in
            [(f64::NAN, "non-finite"), (f64::INFINITY, "non-finite"), (-1e-3, "negative"), (1e39, "above the bound")]
        {
            let mut r = good(&s, 5);
            r.buffer.px[1][2] = v;
            let e = err(&s, &r);
            assert!(e.contains(word) && e.contains("pixel (1, 0)"), "{e}");
        }
        // The bound keeps the worst frame a job can sum below f32::MAX.
        assert!(2.0 * 30.0 * value_bound(&s) <= f32::MAX as f64 * (1.0 + 1e-12));
    }

    #[test]
    fn others_and_records_only_where_the_integrator_makes_them() {
        let pt = settings(Integrator::Pt);
        let mut r = good(&pt, 5);
        r.others.push(SparseFrame { frame: 6, ..SparseFrame::default() });
        assert!(err(&pt, &r).contains("pt never makes"));
        let mut r = good(&pt, 5);
        r.records.push(OffCenterRecord { frame: 29, pixel: 0, rgb: [1.0; 3] });
        assert!(err(&pt, &r).contains("never makes"));

        let mut t = settings(Integrator::PmcerTime);
        t.pmcer.window = 2;
        let mut r = good(&t, 5);
        r.others = vec![sparse(3, &[(0, [0.5; 3]), (7, [1.0; 3])]), sparse(7, &[(2, [0.25; 3])])];
        r.records = vec![OffCenterRecord { frame: 20, pixel: 7, rgb: [0.25; 3] }];
        assert!(result(&t, r.key, &r).is_ok());
        // A frame outside the window, the centre itself, out of order, or outside the job.
        for others in [vec![8], vec![5], vec![7, 6], vec![9999]] {
            let mut r = good(&t, 5);
            r.others = others.iter().map(|&f| sparse(f, &[(1, [1.0; 3])])).collect();
            assert!(err(&t, &r).contains("not a frame of its window"), "{others:?}");
        }
        // A sparse frame's pixels: past the image, repeated, or with a bad value.
        for (px, word) in [
            (vec![(8, [1.0; 3])], "outside the 4x2 image"),
            (vec![(2, [1.0; 3]), (2, [1.0; 3])], "not ascending"),
            (vec![(3, [1.0, f64::NAN, 0.0])], "non-finite value"),
            (vec![(5, [1.0, -1.0, 0.0])], "negative value"),
            (vec![(5, [1e39, 0.0, 0.0])], "above the bound"),
        ] {
            let mut r = good(&t, 5);
            r.others = vec![sparse(4, &px)];
            let e = err(&t, &r);
            assert!(e.contains(word) && e.contains("frame 4"), "{px:?}: {e}");
        }
        // Records: frame 9999 (outside the job), inside the window, a pixel past the image, negative.
        for rec in [(9999, 0, 1.0), (6, 0, 1.0), (20, 8, 1.0), (20, 0, -1.0)] {
            let mut r = good(&t, 5);
            r.records = vec![OffCenterRecord { frame: rec.0, pixel: rec.1, rgb: [rec.2; 3] }];
            let e = err(&t, &r);
            assert!(e.contains("off-center record") && e.contains("refused"), "{rec:?}: {e}");
        }
        // Records that are each fine but sum past the bound.
        let mut r = good(&t, 5);
        r.records = (0..3).map(|_| OffCenterRecord { frame: 20, pixel: 0, rgb: [f32::MAX / 30.0; 3] }).collect();
        assert!(err(&t, &r).contains("sum to"));
    }

    #[test]
    fn the_key_and_stats_must_match() {
        let s = settings(Integrator::Pt);
        let r = good(&s, 5);
        assert!(result(&s, TaskKey { iteration: 1, frame: 5 }, &r).unwrap_err().to_string().contains("header says"));
        let mut r = good(&s, 5);
        r.stats.seconds = f64::NAN;
        assert!(err(&s, &r).contains("seconds"));
        let mut r = good(&s, 5);
        r.counters.insert("proposed".into(), f64::NAN);
        assert!(err(&s, &r).contains("not a finite number"));
        let mut r = good(&s, 5);
        r.counters = (0..2000).map(|i| (format!("k{i}"), 1.0)).collect();
        assert!(err(&s, &r).contains("names"));
    }
}
