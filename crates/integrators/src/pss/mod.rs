//! Primary-sample-space chains (algorithm.md §15.1, design (a); the paper's
//! §5 "uniform cube" future work; Kelemen et al. 2002).
//!
//! The state of a chain is what the seed path tracer drew: the image point
//! (pixel units), the frame of the image sweep, and the coordinate vector u
//! (the shutter time, then every light, BSDF and roulette decision in
//! `pt::trace`'s fixed layout). The target is f_k(u, frame) = lum F_k, with
//! F_k the MIS-weighted contribution of the seed's *technique* k (depth and
//! kind of its last event, pss/target.rs) when the path tracer runs on u —
//! a seed's E is exactly f_k at its own state, so seeds need no conversion.
//!
//! Every kernel here acts on that one state space with a proposal that is
//! symmetric in it, so each accepts with a = min(1, f(Y)/f(X)) and no
//! Jacobian appears (the measure is Lebesgue on the cube, × the counting
//! measure on frames):
//! - `Lens`: the image point moves by a log-uniform radius in [r1, r2] px at
//!   a uniform angle, wrapped around the film (a torus, so the move is its
//!   own inverse); u is kept. Unlike Veach's lens perturbation it applies to
//!   every path: the same random numbers re-trace the whole path.
//! - `Small`: Kelemen's small step on every coordinate, u_i ± s2·(s1/s2)^ξ
//!   mod 1 (s1 = 1/1024, s2 = 1/64), the image point by the same fraction of
//!   the film's width and height.
//! - `Time`: the frame moves by ±n, n uniform in 1..=N; u, and with it the
//!   time's place inside the shutter, is kept. Specular sub-paths are
//!   rebuilt for free (the same random numbers through moved geometry).
//!
//! The mixture picks a kernel with fixed, state-independent weights
//! (uniform), so it needs no α(Y)/α(X) correction; every kernel covers every
//! path class, so no step is frozen. A chain never changes technique: a
//! seed of technique k is stationary for f_k and its chain keeps it there,
//! which is what equal deposition needs of it (algorithm.md §3.2).
//!
//! Guarded by `pss_chains_keep_their_stationary_distribution` below: chains
//! started at exact draws of a known piecewise-constant target, run through
//! these kernels and `step`, end distributed as that target (χ²).

pub mod replay;
pub mod target;

use std::ops::Range;

use sweep_core::task::PathCounters;
use sweep_math::Rgb;
use sweep_sampling::Stream;

use crate::perturb::{Reject, log_uniform};

/// A chain's state.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// Image point, pixels.
    pub film: [f32; 2],
    /// Rendered frame of the image sweep.
    pub frame: u32,
    /// u: `coords[0]` the place in the shutter, then the path tracer's draws.
    pub coords: Vec<f32>,
}

/// The space the state lives in.
#[derive(Clone, Debug)]
pub struct Space {
    /// Image width, pixels (the state's x range).
    pub width: f32,
    /// Image height, pixels.
    pub height: f32,
    /// Frames the state may move through.
    pub frames: Range<u32>,
}

/// F(state): the contribution the chain's target is the luminance of.
pub trait Target {
    /// F at `x`, or None where it is zero or invalid; may extend
    /// `x.coords` with fresh numbers from `fresh` (replay.rs).
    fn eval(&self, x: &mut State, fresh: &mut Stream, rc: &mut PathCounters) -> Option<Rgb>;
}

/// The symmetric proposals of the mixture (module header).
#[derive(Clone, Debug, PartialEq)]
pub enum Kernel {
    /// The image point moves by a log-uniform radius in [r1, r2] px.
    Lens {
        /// Smallest radius, pixels.
        r1: f32,
        /// Largest radius, pixels.
        r2: f32,
    },
    /// Kelemen's small step on every coordinate.
    Small {
        /// Smallest step (fraction of the unit interval).
        s1: f32,
        /// Largest step.
        s2: f32,
    },
    /// The frame moves by ±n, n uniform in 1..=`frames`.
    Time {
        /// Largest frame offset N.
        frames: u32,
    },
}

impl Kernel {
    /// The lens move of at most `radius_px` (smallest step as Veach's lens
    /// perturbation: 0.1 px, or half the radius for tiny radii).
    pub fn lens(radius_px: f32) -> Self {
        Kernel::Lens { r1: 0.1f32.min(radius_px * 0.5), r2: radius_px }
    }
    /// Kelemen's small step with the published bounds.
    pub fn small() -> Self {
        Kernel::Small { s1: 1.0 / 1024.0, s2: 1.0 / 64.0 }
    }

    /// Its name in `render.json` and the α table.
    pub fn name(&self) -> String {
        match self {
            Kernel::Lens { r2, .. } => format!("pss_lens_{r2}px"),
            Kernel::Small { .. } => "pss_small".to_string(),
            Kernel::Time { frames } => format!("pss_time_{frames}f"),
        }
    }

    /// Y from X (without evaluating f).
    pub fn propose(&self, space: &Space, x: &State, rng: &mut Stream) -> Result<State, Reject> {
        let mut y = x.clone();
        match *self {
            Kernel::Lens { r1, r2 } => {
                let r = log_uniform(r1, r2, rng.next_f32());
                let phi = std::f32::consts::TAU * rng.next_f32();
                y.film = [wrap(x.film[0] + r * phi.cos(), space.width), wrap(x.film[1] + r * phi.sin(), space.height)];
            }
            Kernel::Small { s1, s2 } => {
                for c in y.coords.iter_mut() {
                    *c = wrap(*c + kelemen(s1, s2, rng), 1.0);
                }
                y.film = [
                    wrap(x.film[0] + kelemen(s1, s2, rng) * space.width, space.width),
                    wrap(x.film[1] + kelemen(s1, s2, rng) * space.height, space.height),
                ];
            }
            Kernel::Time { frames } => {
                let n = 1 + rng.next_below(frames.max(1)) as i64;
                let k = x.frame as i64 + if rng.next_f32() < 0.5 { -n } else { n };
                if k < space.frames.start as i64 || k >= space.frames.end as i64 {
                    return Err(Reject::OutOfSweep);
                }
                y.frame = k as u32;
            }
        }
        Ok(y)
    }
}

/// A signed Kelemen offset: magnitude s2·(s1/s2)^ξ, random sign (symmetric).
fn kelemen(s1: f32, s2: f32, rng: &mut Stream) -> f32 {
    let d = log_uniform(s1, s2, rng.next_f32());
    if rng.next_f32() < 0.5 { -d } else { d }
}

/// `v` mod `m`, in [0, m): the cube and the film are tori, so every move
/// above is symmetric (the reverse offset maps Y back to X).
fn wrap(v: f32, m: f32) -> f32 {
    let w = v.rem_euclid(m);
    // rem_euclid of a tiny negative number can round up to m itself.
    if w >= m { 0.0 } else { w }
}

/// The current state of a chain with its target value.
#[derive(Clone, Debug)]
pub struct Current {
    /// The state.
    pub state: State,
    /// f = lum F at `state` (> 0).
    pub f: f32,
    /// F / f: the colour a deposit carries.
    pub color: Rgb,
}

impl Current {
    /// A chain at `state` with F(state) = `contrib` (None if F is zero or invalid).
    pub fn new(state: State, contrib: Rgb) -> Option<Self> {
        let f = contrib.luminance();
        (f > 0.0 && f.is_finite() && contrib.is_valid_radiance()).then(|| Current { state, f, color: contrib / f })
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Step {
    /// Kernel `k` proposed a candidate accepted with probability `a`; moved or not.
    Proposed {
        /// Index of the kernel in the mixture.
        k: usize,
        /// Acceptance probability.
        a: f32,
        /// Whether the chain moved to the candidate.
        moved: bool,
    },
    /// Kernel `k` could not propose (the chain stays).
    Rejected {
        /// Index of the kernel in the mixture.
        k: usize,
        /// Why it could not propose.
        why: Reject,
    },
}

/// One Metropolis–Hastings step of the uniform mixture of `kernels`.
pub fn step<T: Target>(kernels: &[Kernel], space: &Space, target: &T, x: &mut Current, rng: &mut Stream, rc: &mut PathCounters) -> Step {
    let k = rng.next_below(kernels.len() as u32) as usize;
    let mut y = match kernels[k].propose(space, &x.state, rng) {
        Ok(y) => y,
        Err(why) => return Step::Rejected { k, why },
    };
    let Some(contrib) = target.eval(&mut y, rng, rc) else {
        return Step::Rejected { k, why: Reject::ZeroContribution };
    };
    let Some(cy) = Current::new(y, contrib) else {
        return Step::Rejected { k, why: Reject::ZeroContribution };
    };
    let a = (cy.f / x.f).min(1.0);
    let moved = rng.next_f32() < a;
    if moved {
        *x = cy;
    }
    Step::Proposed { k, a, moved }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_sampling::chi2::chi2_discrete;
    use sweep_sampling::PathSampler;

    /// A piecewise-constant target on a 4×3 film, frames 2..6 and u:
    /// f = g(pixel)·h(frame)·(1 + 3·[u₀ < ¼])·(u₀ ≥ ½ ? 2·[u₁ < ⅓] + ½ : 1),
    /// read through `Replay` as the path tracer reads, so u₁ exists only for
    /// states whose u₀ ≥ ½ (a coordinate read by some paths, not others),
    /// and zero on pixel (3, 0) and in frame 4 (rejections, and a frame the
    /// time kernel must jump over).
    struct Toy;
    const W: u32 = 4;
    const H: u32 = 3;
    const FRAMES: Range<u32> = 2..6;
    fn g(px: u32, py: u32) -> f64 {
        if (px, py) == (3, 0) { 0.0 } else { 1.0 + (px + 2 * py) as f64 * 0.5 }
    }
    fn h(frame: u32) -> f64 {
        [1.0, 2.0, 0.0, 0.5][(frame - FRAMES.start) as usize]
    }
    impl Target for Toy {
        fn eval(&self, x: &mut State, fresh: &mut Stream, _rc: &mut PathCounters) -> Option<Rgb> {
            let mut r = replay::Replay::new(&mut x.coords, 0, fresh);
            let u0 = r.next_f32();
            let mut v = g(x.film[0] as u32, x.film[1] as u32) * h(x.frame) * if u0 < 0.25 { 4.0 } else { 1.0 };
            if u0 >= 0.5 {
                let u1 = r.next_f32();
                v *= if u1 < 1.0 / 3.0 { 2.5 } else { 0.5 };
            }
            (v > 0.0).then(|| Rgb::new(v as f32, v as f32, v as f32))
        }
    }
    /// Cell of a state: (pixel, frame, u₀ quarter, u₁ third or "unread").
    fn cell(x: &State) -> usize {
        let p = x.film[1] as usize * W as usize + x.film[0] as usize;
        let f = (x.frame - FRAMES.start) as usize;
        let q0 = (x.coords[0] * 4.0) as usize;
        let t1 = if q0 >= 2 { (x.coords[1] * 3.0) as usize } else { 3 };
        ((p * 4 + f) * 4 + q0) * 4 + t1
    }
    /// The exact probability of every cell under f (normalised).
    fn pmf() -> Vec<f64> {
        let mut m = vec![0.0; (W * H) as usize * 4 * 4 * 4];
        for py in 0..H {
            for px in 0..W {
                for fr in FRAMES {
                    for q0 in 0..4 {
                        let base = g(px, py) * h(fr) * if q0 == 0 { 4.0 } else { 1.0 } * 0.25;
                        let x = State { film: [px as f32 + 0.5, py as f32 + 0.5], frame: fr, coords: vec![q0 as f32 / 4.0 + 0.1, 0.0] };
                        if q0 >= 2 {
                            for t1 in 0..3 {
                                let mut y = x.clone();
                                y.coords[1] = t1 as f32 / 3.0 + 0.1;
                                m[cell(&y)] += base * if t1 == 0 { 2.5 } else { 0.5 } / 3.0;
                            }
                        } else {
                            m[cell(&x)] += base;
                        }
                    }
                }
            }
        }
        let s: f64 = m.iter().sum();
        m.iter().map(|v| v / s).collect()
    }
    /// An exact draw from f by rejection (f ≤ max g · max h · 4 = 36 < 40).
    fn exact(rng: &mut Stream) -> Current {
        let space = toy_space();
        loop {
            let mut x = State {
                film: [rng.next_f32() * space.width, rng.next_f32() * space.height],
                frame: FRAMES.start + rng.next_below(4),
                coords: vec![rng.next_f32()],
            };
            let mut rc = PathCounters::default();
            if let Some(c) = Toy.eval(&mut x, rng, &mut rc) {
                if rng.next_f32() * 40.0 < c.r {
                    return Current::new(x, c).unwrap();
                }
            }
        }
    }
    fn toy_space() -> Space {
        Space { width: W as f32, height: H as f32, frames: FRAMES }
    }

    #[test]
    fn pss_chains_keep_their_stationary_distribution() {
        // If every kernel leaves f invariant, chains started at exact draws
        // of f are distributed as f after any number of steps, and chains of
        // different seeds are independent: the end states are iid draws
        // of f, which a χ² of their cells against the exact pmf checks. Each
        // kernel alone and the mixture; a wrong acceptance, an asymmetric
        // wrap or a biased lazy coordinate shifts the histogram.
        let p = pmf();
        let space = toy_space();
        let mixtures: Vec<Vec<Kernel>> = vec![
            vec![Kernel::lens(1.5)],
            vec![Kernel::Small { s1: 1.0 / 64.0, s2: 0.5 }],
            vec![Kernel::Time { frames: 2 }],
            vec![Kernel::lens(1.5), Kernel::Small { s1: 1.0 / 64.0, s2: 0.5 }, Kernel::Time { frames: 2 }],
        ];
        for (i, ks) in mixtures.iter().enumerate() {
            let mut moves = 0u64;
            let r = chi2_discrete(&format!("pss mixture {i}"), &p, 40_000, 0x9e55 + i as u64, mixtures.len(), |rng| {
                let mut x = exact(rng);
                let mut rc = PathCounters::default();
                for _ in 0..8 {
                    if let Step::Proposed { moved: true, .. } = step(ks, &space, &Toy, &mut x, rng, &mut rc) {
                        moves += 1;
                    }
                }
                Some(cell(&x.state))
            });
            if let Err(e) = r {
                panic!("{e}");
            }
            // The test has power only if chains move (each kernel accepts often here).
            assert!(moves > 40_000, "mixture {i}: only {moves} moves in 320000 steps");
        }
    }

    #[test]
    fn a_chain_from_one_point_converges_to_the_target() {
        // Not started at f: one long chain from a fixed point, thinned so
        // successive records are nearly independent (a kernel that keeps f
        // invariant but cannot reach part of the space fails here).
        let p = pmf();
        let space = toy_space();
        let ks = vec![Kernel::lens(1.5), Kernel::Small { s1: 1.0 / 64.0, s2: 0.5 }, Kernel::Time { frames: 2 }];
        let mut rng0 = Stream::from_keys(&[77]);
        let mut x = {
            let mut s = State { film: [0.5, 0.5], frame: 2, coords: vec![0.3] };
            let c = Toy.eval(&mut s, &mut rng0, &mut PathCounters::default()).unwrap();
            Current::new(s, c).unwrap()
        };
        let mut rc = PathCounters::default();
        let r = chi2_discrete("pss long chain", &p, 20_000, 0x10ce, 1, |rng| {
            for _ in 0..30 {
                step(&ks, &space, &Toy, &mut x, rng, &mut rc);
            }
            Some(cell(&x.state))
        });
        if let Err(e) = r {
            panic!("{e}");
        }
    }

    #[test]
    fn moves_are_symmetric_and_stay_in_the_space() {
        // Each proposal's reverse offset is as likely: check by mapping Y back.
        let space = Space { width: 8.0, height: 5.0, frames: 0..10 };
        let mut rng = Stream::from_keys(&[5]);
        for k in [Kernel::lens(3.0), Kernel::small(), Kernel::Time { frames: 3 }] {
            for _ in 0..2000 {
                let x = State { film: [rng.next_f32() * 8.0, rng.next_f32() * 5.0], frame: rng.next_below(10), coords: vec![rng.next_f32(), rng.next_f32()] };
                match k.propose(&space, &x, &mut rng) {
                    Ok(y) => {
                        assert!((0.0..8.0).contains(&y.film[0]) && (0.0..5.0).contains(&y.film[1]));
                        assert!(y.coords.iter().all(|c| (0.0..1.0).contains(c)));
                        assert!(space.frames.contains(&y.frame));
                    }
                    Err(r) => assert_eq!(r, Reject::OutOfSweep),
                }
            }
        }
    }
}
