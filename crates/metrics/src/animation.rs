//! The summary of an animation against its reference: every per-frame
//! metric, their means, the temporal ones and the reference-noise floors.

use serde::Serialize;

use crate::image::{Image, same_len};
use crate::relmse::{TRIM_FRACTION, relmse, relmse_floor, relmse_trimmed};
use crate::temporal::{Temporal, temporal};
use crate::tvi::{tvi_error, tvi_floor};

/// One frame's errors against its reference.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FrameErrors {
    /// relMSE.
    pub relmse: f64,
    /// relMSE without the largest [`TRIM_FRACTION`] of pixel terms.
    pub relmse_trimmed: f64,
    /// The [Fan06] TVI error.
    pub tvi: f64,
    /// The reference's own share (its noise floor), when its standard error is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relmse_floor: Option<f64>,
    /// The reference's own share of the TVI error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tvi_floor: Option<f64>,
}

/// An animation's errors: the per-frame ones, their means over frames, the
/// temporal ones.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct AnimationErrors {
    /// Mean relMSE over frames.
    pub relmse: f64,
    /// Mean trimmed relMSE over frames.
    pub relmse_trimmed: f64,
    /// Mean TVI error over frames.
    pub tvi: f64,
    /// Mean relMSE floor over frames (with the reference's standard error).
    pub relmse_floor: Option<f64>,
    /// Mean TVI floor over frames (with the reference's standard error).
    pub tvi_floor: Option<f64>,
    /// The TFE the reference's own (independent per frame) noise explains:
    /// mean over pairs of the two frames' relMSE floors.
    pub tfe_floor: Option<f64>,
    /// TFE and F.
    pub temporal: Temporal,
    /// Each frame's errors.
    pub frames: Vec<FrameErrors>,
}

/// Everything per frame and over the animation. `ref_stderr` (one image per
/// frame) adds the reference-noise floors.
pub fn animation(test: &[Image], reference: &[Image], ref_stderr: Option<&[Image]>) -> AnimationErrors {
    same_len(test, reference);
    if let Some(se) = ref_stderr {
        same_len(se, reference);
    }
    let frames: Vec<FrameErrors> = (0..test.len())
        .map(|k| FrameErrors {
            relmse: relmse(&test[k], &reference[k]),
            relmse_trimmed: relmse_trimmed(&test[k], &reference[k], TRIM_FRACTION),
            tvi: tvi_error(&test[k], &reference[k]),
            relmse_floor: ref_stderr.map(|se| relmse_floor(&reference[k], &se[k])),
            tvi_floor: ref_stderr.map(|se| tvi_floor(&reference[k], &se[k])),
        })
        .collect();
    let n = frames.len().max(1) as f64;
    let mean = |f: &dyn Fn(&FrameErrors) -> f64| frames.iter().map(f).sum::<f64>() / n;
    let tfe_floor = ref_stderr.filter(|_| frames.len() >= 2).map(|_| {
        let pairs = frames.len() - 1;
        (0..pairs).map(|k| frames[k].relmse_floor.unwrap_or(0.0) + frames[k + 1].relmse_floor.unwrap_or(0.0)).sum::<f64>()
            / pairs as f64
    });
    AnimationErrors {
        relmse: mean(&|f| f.relmse),
        relmse_trimmed: mean(&|f| f.relmse_trimmed),
        tvi: mean(&|f| f.tvi),
        relmse_floor: ref_stderr.map(|_| mean(&|f| f.relmse_floor.unwrap_or(0.0))),
        tvi_floor: ref_stderr.map(|_| mean(&|f| f.tvi_floor.unwrap_or(0.0))),
        tfe_floor,
        temporal: temporal(test, reference),
        frames,
    }
}
