//! The one owner of time (pbrt-v4's `CameraBase::SampleTime` is the model):
//! frame ↔ seconds, the shutter of each frame, the snap of a time to a frame
//! instant, sampling a time inside a shutter, and frame offsets.
//!
//! Frame `k` opens its shutter at `T_k = start + k / fps` and closes it at
//! `T_k + shutter` (conventions.md). A zero shutter renders the instant
//! `T_k`; then a path's time is always *exactly* a frame instant, which is
//! why the zero-shutter frame of a time rounds and its membership test
//! allows 1e-4 / fps of rounding, while a finite shutter floors.
//!
//! Shutters never overlap: `shutter ≤ 1/fps` is enforced when settings are
//! resolved ([`Timeline::check`]), so every time belongs to at most one
//! frame and `pt` and `pmcer-time` agree on which (a longer shutter would
//! need deposits into every frame whose shutter contains the time; sweep
//! refuses it instead).
//!
//! Every formula here is written once, in the exact floating-point order the
//! integrators always used, so renders stay bit-identical.

use serde::{Deserialize, Serialize};

/// Frame timing of a render: fps, shutter, the time of frame 0 and the
/// half-open range of rendered frames.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Timeline {
    /// Frames per second.
    pub fps: f32,
    /// Shutter length in seconds (0 = the instant `T_k`).
    pub shutter: f32,
    /// Time of frame 0 (`T_0`), seconds.
    pub start: f32,
    /// First rendered frame.
    pub first: u32,
    /// One past the last rendered frame.
    pub end: u32,
}

/// Why a timeline cannot be rendered.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TimelineError {
    /// fps not finite or not positive.
    #[error("fps must be a positive number, got {0}")]
    Fps(f32),
    /// shutter negative or not finite.
    #[error("shutter must be a non-negative number of seconds, got {0}")]
    Shutter(f32),
    /// shutters of consecutive frames would overlap.
    #[error(
        "a shutter of {shutter} s is longer than one frame (1/fps = {frame} s): consecutive frames' shutters would overlap; use --shutter {frame} or less"
    )]
    Overlap {
        /// The requested shutter.
        shutter: f32,
        /// 1 / fps.
        frame: f32,
    },
    /// no frame in the range.
    #[error("the frame range {first}..{end} is empty")]
    Empty {
        /// First frame.
        first: u32,
        /// End frame.
        end: u32,
    },
}

impl Timeline {
    /// Refuse timings sweep cannot render consistently (see the module header).
    pub fn check(&self) -> Result<(), TimelineError> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(TimelineError::Fps(self.fps));
        }
        if !(self.shutter.is_finite() && self.shutter >= 0.0) {
            return Err(TimelineError::Shutter(self.shutter));
        }
        // The comparison is made in f64 so that `--shutter` equal to the
        // printed 1/fps (e.g. 0.0333333 at 30 fps) is accepted.
        if self.shutter as f64 > 1.0 / self.fps as f64 + 1e-6 {
            return Err(TimelineError::Overlap { shutter: self.shutter, frame: 1.0 / self.fps });
        }
        if self.first >= self.end {
            return Err(TimelineError::Empty { first: self.first, end: self.end });
        }
        Ok(())
    }

    /// Whether frames integrate over a shutter interval (motion blur).
    #[inline]
    pub fn has_shutter(&self) -> bool {
        self.shutter > 0.0
    }

    /// The rendered frames.
    #[inline]
    pub fn frames(&self) -> std::ops::Range<u32> {
        self.first..self.end
    }

    /// Number of rendered frames.
    #[inline]
    pub fn len(&self) -> u32 {
        self.end.saturating_sub(self.first)
    }

    /// Whether no frame is rendered.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `T_k`, the time frame `k` opens its shutter.
    #[inline]
    pub fn frame_time(&self, frame: u32) -> f32 {
        self.start + frame as f32 / self.fps
    }

    /// [shutter open, shutter close] of frame `k`.
    #[inline]
    pub fn shutter_window(&self, frame: u32) -> (f32, f32) {
        let t = self.frame_time(frame);
        (t, t + self.shutter)
    }

    /// The time window covered by every rendered frame's shutter.
    pub fn window(&self) -> (f32, f32) {
        (self.frame_time(self.first), self.frame_time(self.end.saturating_sub(1)) + self.shutter)
    }

    /// The rendered frame whose shutter contains `time`, if any (None:
    /// outside the rendered range, or in the closed-shutter gap between
    /// two frames).
    pub fn frame_of(&self, time: f32) -> Option<u32> {
        let x = (time - self.start) * self.fps;
        let k = if self.has_shutter() { x.floor() } else { x.round() };
        if !k.is_finite() || k < self.first as f32 || k >= self.end as f32 {
            return None;
        }
        let k = k as u32;
        let (t0, t1) = self.shutter_window(k);
        let inside = if self.has_shutter() { time >= t0 && time <= t1 } else { (time - t0).abs() <= 1e-4 / self.fps };
        inside.then_some(k)
    }

    /// [`Self::frame_of`], or for a time in no frame's shutter the rendered
    /// frame whose shutter opened last before it (clamped to the range):
    /// which acceleration structure to trace such a time in. Callers that
    /// deposit reject those times first.
    pub fn frame_or_nearest(&self, time: f32) -> u32 {
        self.frame_of(time).unwrap_or_else(|| {
            let x = ((time - self.start) * self.fps).floor().max(0.0) as u32;
            x.clamp(self.first, self.end.saturating_sub(1).max(self.first))
        })
    }

    /// At a zero shutter, the frame instant nearest to `time` (so times moved
    /// by whole frames never drift by rounding); with a shutter, `time` itself.
    #[inline]
    pub fn snap(&self, time: f32) -> f32 {
        if self.has_shutter() { time } else { self.start + ((time - self.start) * self.fps).round() / self.fps }
    }

    /// A time in frame `k`'s shutter for a uniform `u() ∈ [0, 1)`; `T_k` at a
    /// zero shutter, where `u` is not called: a zero-shutter render draws no
    /// time sample, so its random streams are those of a still frame.
    #[inline]
    pub fn sample_time(&self, frame: u32, u: impl FnOnce() -> f32) -> f32 {
        let (t_open, _) = self.shutter_window(frame);
        if self.has_shutter() { t_open + self.shutter * u() } else { t_open }
    }

    /// A time in stratum `stratum` of `n` equal strata of frame `k`'s
    /// shutter, `u() ∈ [0, 1)` inside the stratum; `T_k` at a zero shutter
    /// (`u` not called, as in [`Self::sample_time`]).
    #[inline]
    pub fn sample_time_stratified(&self, frame: u32, stratum: u32, n: u32, u: impl FnOnce() -> f32) -> f32 {
        let (t_open, _) = self.shutter_window(frame);
        if self.has_shutter() { t_open + self.shutter * (stratum as f32 + u()) / n as f32 } else { t_open }
    }

    /// Whole frames within `radius` seconds (at least one): the reach of a
    /// zero-shutter time move of that radius.
    #[inline]
    pub fn frames_within(&self, radius: f32) -> u32 {
        (radius * self.fps).round().max(1.0) as u32
    }

    /// The duration of `n` frames, seconds (signed).
    #[inline]
    pub fn frames_to_seconds(&self, n: i32) -> f32 {
        n as f32 / self.fps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tl(shutter: f32) -> Timeline {
        Timeline { fps: 30.0, shutter, start: 0.0, first: 3, end: 60 }
    }

    #[test]
    fn every_frame_instant_and_shutter_time_maps_back_to_its_frame() {
        for sh in [0.0, 0.01, 1.0 / 30.0] {
            let t = tl(sh);
            for k in t.frames() {
                assert_eq!(t.frame_of(t.frame_time(k)), Some(k), "shutter {sh}, frame {k} open");
                if sh > 0.0 {
                    // Interior shutter times belong to k; the last instant too.
                    for u in [0.25, 0.5, 0.999] {
                        assert_eq!(t.frame_of(t.sample_time(k, || u)), Some(k), "shutter {sh}, frame {k}, u {u}");
                    }
                } else {
                    assert_eq!(t.sample_time(k, || unreachable!("no time sample at a zero shutter")), t.frame_time(k));
                }
            }
        }
    }

    #[test]
    fn times_outside_the_range_or_between_shutters_have_no_frame() {
        let t = tl(0.01);
        assert_eq!(t.frame_of(t.frame_time(2)), None, "before the first frame");
        assert_eq!(t.frame_of(t.frame_time(60)), None, "past the last frame");
        assert_eq!(t.frame_of(t.frame_time(10) + 0.02), None, "closed-shutter gap");
        assert_eq!(t.frame_or_nearest(t.frame_time(10) + 0.02), 10);
        assert_eq!(t.frame_or_nearest(-5.0), 3);
        assert_eq!(t.frame_or_nearest(100.0), 59);
        let z = tl(0.0);
        assert_eq!(z.frame_of(z.frame_time(10) + 0.3 / 30.0), None, "between instants");
        assert_eq!(z.frame_of(f32::NAN), None);
    }

    #[test]
    fn snap_lands_on_the_instant_that_frame_of_accepts() {
        let t = tl(0.0);
        for k in 3..60u32 {
            for n in [-3i32, -1, 1, 2, 5] {
                let moved = t.frame_time(k) + t.frames_to_seconds(n);
                let s = t.snap(moved);
                let want = k as i64 + n as i64;
                let got = t.frame_of(s).map(|f| f as i64);
                if (3..60).contains(&want) {
                    assert_eq!(got, Some(want), "frame {k} moved by {n}");
                    assert_eq!(t.snap(s), s, "snap is idempotent");
                } else {
                    assert_eq!(got, None);
                }
            }
        }
        assert_eq!(tl(0.01).snap(0.123), 0.123, "no snap with a shutter");
    }

    #[test]
    fn stratified_times_cover_the_shutter_in_order() {
        let t = tl(0.02);
        let n = 8;
        let mut prev = f32::NEG_INFINITY;
        for i in 0..n {
            let a = t.sample_time_stratified(5, i, n, || 0.0);
            let b = t.sample_time_stratified(5, i, n, || 0.999);
            assert!(a >= prev && b > a);
            assert_eq!(t.frame_of(b), Some(5));
            prev = b;
        }
        assert_eq!(tl(0.0).sample_time_stratified(5, 3, 8, || 0.5), tl(0.0).frame_time(5));
    }

    #[test]
    fn overlapping_shutters_and_bad_rates_are_refused() {
        assert!(tl(1.0 / 30.0).check().is_ok());
        assert!(tl(0.0333333).check().is_ok(), "the printed 1/fps is accepted");
        assert!(matches!(tl(0.05).check(), Err(TimelineError::Overlap { .. })));
        assert!(matches!(Timeline { fps: -30.0, ..tl(0.0) }.check(), Err(TimelineError::Fps(_))));
        assert!(matches!(Timeline { fps: f32::NAN, ..tl(0.0) }.check(), Err(TimelineError::Fps(_))));
        assert!(matches!(tl(-0.1).check(), Err(TimelineError::Shutter(_))));
        assert!(matches!(Timeline { first: 5, end: 5, ..tl(0.0) }.check(), Err(TimelineError::Empty { .. })));
    }

    #[test]
    fn frames_within_a_radius() {
        let t = tl(0.0);
        assert_eq!(t.frames_within(0.066), 2);
        assert_eq!(t.frames_within(0.165), 5);
        assert_eq!(t.frames_within(0.001), 1, "at least one frame");
        assert_eq!(t.window(), (t.frame_time(3), t.frame_time(59)));
    }
}
