//! One Metropolis–Hastings step of a path-space chain (algorithm.md §5):
//! pick a kernel h of the seed's applicable set with probability α_h(Y),
//! propose Y′, accept with min(1, Φ(Y′)/Φ(Y) · α_h(Y′)/α_h(Y)). The chain
//! runner (`Ctx::run_chain` in mod.rs) calls it once per step and deposits
//! at the state it leaves; it is a function of its own so the tests can run
//! the very step PMC-ER runs on problems with a known stationary
//! distribution (tests/chains.rs).

use sweep_core::path::Path;
use sweep_core::task::PathCounters;
use sweep_core::world::FrameViews;
use sweep_math::Rgb;
use sweep_sampling::Stream;

use super::alpha::{self, AlphaTable};
use crate::perturb::{Perturbation, Reject};

/// What one step did (the runner counts it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Step {
    /// No kernel applies to the chain's class: the chain stays.
    Frozen,
    /// Kernel `k` proposed a candidate accepted with probability `a`.
    Proposed {
        /// The kernel's index in the mixture.
        k: usize,
        /// The acceptance probability, α(Y′)/α(Y) ratio included.
        a: f32,
        /// Whether the candidate was accepted.
        moved: bool,
    },
    /// Kernel `k`'s candidate was accepted but has no valid colour: the
    /// chain stays (counted as a zero-contribution rejection).
    Invalid {
        /// The kernel's index in the mixture.
        k: usize,
        /// The acceptance probability.
        a: f32,
    },
    /// Kernel `k` could not propose: the chain stays.
    Rejected {
        /// The kernel's index in the mixture.
        k: usize,
        /// Why it could not propose.
        why: Reject,
    },
}

/// One step of the mixture `kernels` restricted to `set` (the kernels that
/// apply to the chain's class), from state `y` with deposit colour `c`
/// (F/f); both are replaced when the chain moves.
#[allow(clippy::too_many_arguments)]
pub fn step(
    sv: &FrameViews<'_>,
    kernels: &[Box<dyn Perturbation>],
    table: &AlphaTable,
    set: &[usize],
    y: &mut Path,
    c: &mut Rgb,
    rng: &mut Stream,
    rays: &mut PathCounters,
) -> Step {
    if set.is_empty() {
        return Step::Frozen;
    }
    // h ~ α(Y), at Y's own frame (time moves change it) and tile.
    let (k, ax) = table.pick(y.frame, y.pixel, set, rng);
    let p = match kernels[k].propose(sv, y, rng, rays) {
        Ok(p) => p,
        Err(why) => return Step::Rejected { k, why },
    };
    // State-dependent α: the mixture's MH correction α_h(Y')/α_h(Y) on the
    // kernel's unclamped ratio (§5).
    let a = if table.is_uniform() || table.omit_ratio {
        p.accept
    } else {
        let ay = table.alpha(p.path.frame, p.path.pixel, k, set);
        alpha::accept(p.ratio, ax, ay)
    };
    if !(rng.next_f32() < a) {
        return Step::Proposed { k, a, moved: false };
    }
    let col = p.path.color(&sv.world.scene);
    let l = col.luminance();
    if !(l > 0.0 && col.is_valid_radiance()) {
        return Step::Invalid { k, a };
    }
    *c = col / l;
    *y = p.path;
    Step::Proposed { k, a, moved: true }
}
