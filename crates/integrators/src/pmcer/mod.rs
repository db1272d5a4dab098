//! Population Monte Carlo Energy Redistribution with equal deposition
//! (PMC-ER-E), frame by frame (seed Fig. 2; algorithm.md §4 with its two
//! corrections: every chain restarts at its seed, and a fractional remaining
//! energy is resolved once).
//!
//! A task (iteration m, frame k):
//! 1. builds the pixel pool — N_uniform stratified positions in every pixel
//!    plus the frame's variance positions drawn ∝ γ_k — and shuffles it;
//! 2. traces a path-traced sample per position; each of its MIS-weighted
//!    paths is a seed X with energy E = lum(w f/p) and deposit ratio
//!    R = 1/n_kj (n_kj = positions in its pixel, §8.3);
//! 3. runs the population: members with E_remain ≥ Ẽ run one chain of
//!    N_equal perturbations and pay Ẽ; a fractional remainder runs a chain
//!    with probability E_remain/Ẽ once; the lowest 40% by remaining energy
//!    are eliminated after spending what they still hold; the pool refills
//!    the population until it is empty;
//! 4. every step picks a perturbation h among those that apply to the
//!    seed's class with probability α_h(Y) — a frozen table by (frame,
//!    tile, kernel) learned in the preprocess (alpha.rs), or uniform — and
//!    accepts with min(1, Φ(Y')/Φ(Y) · α_h(Y')/α_h(Y)) (algorithm.md §5,
//!    §6 "strict"): α depends on the state, never on the seed, the member
//!    or the task, so every seed runs the same f-reversible kernel (§3.4 (ii));
//! 5. every step deposits R·e_d·c(Y), e_d = Ẽ/N_equal, at the pixel of the
//!    current state Y, so each seed delivers R·E(X) in expectation.
//!
//! With S_caustics > 0 the pool also holds round(S·n_kj) extra positions
//! per pixel whose caustic-class paths alone become seeds, and every
//! caustic seed of pixel j gets R = 1/(n_kj + s_kj) (§8.3 (a)).
//!
//! The pixels are cut into a fixed number of row blocks, each with its own
//! pool and population, processed in parallel and summed in block order:
//! the population is a scheduler (every seed spends its whole budget
//! whatever the order, §4 "Why the population exists"), so this changes
//! no expectation, and the bytes never depend on the thread count.

pub mod alpha;
mod blocks;
pub mod direct;
pub mod light_caustics;
pub mod population;
pub mod preprocess;
pub mod preprocess_frame;
pub mod report;
mod integrator;
pub mod seeds;
mod stats;
pub mod step;

use std::time::Instant;

use sweep_film::FrameBuffer;
use sweep_math::{Rgb, Vec3A};
use sweep_sampling::Stream;

use sweep_core::path::Path;
use crate::perturb::{Perturbation, Reject, caustic::Caustic, lens::Lens, time::TimeShift};
use crate::pt::{self, PathCounters};
use sweep_core::task::{OffCenterRecord, TaskKey, TaskResult, TaskStats};
use sweep_core::world::{FrameViews, World};
use sweep_core::{IntegratorKind, KernelSpace};
use crate::pss::{self, replay::Recording};
use sweep_sampling::PathSampler;
use population::Member;
use seeds::SeedRecorder;
use step::Step;

pub use integrator::Pmcer;
pub use preprocess::Preprocess;
pub use stats::ChainStats;
use stats::StepCounters;

const TAG_POOL: u64 = 0x504f_4f4c;
const TAG_POS: u64 = 0x504f_5349;
pub(crate) const TAG_CHAIN: u64 = 0x4348_4149;
const TAG_VAR: u64 = 0x5641_5249;
/// Streams of the caustic regeneration pool's extra positions.
const TAG_CAUS: u64 = 0x4341_5553;
/// Streams of the direct-only positions (`pmcer.direct_samples`).
pub(crate) const TAG_DIRECT: u64 = 0x4449_5245;
/// Pool entries with this pixel are light paths, not image positions.
const LIGHT_PATH: u32 = u32::MAX;
/// Fills for the coordinates a seed's path did not read (pss/replay.rs).
const TAG_FILL: u64 = 0x4649_4c4c;
/// Row blocks per task: fixed, so results never depend on the thread count.
pub const BLOCKS: u32 = 16;

/// The perturbations a scene calls for: lens always; caustic only where the
/// scene has specular surfaces (effect analysis). None with `kernels = pss`
/// (those chains use [`pss_kernels`]).
pub fn kernels(world: &World) -> Vec<Box<dyn Perturbation>> {
    let p = &world.settings.pmcer;
    let mut k: Vec<Box<dyn Perturbation>> = Vec::new();
    if p.kernels == KernelSpace::Pss {
        return k;
    }
    // Pixels, or fractions of the diagonal (§15.4).
    let radii = p.radii_in_pixels(world.settings.width, world.settings.height);
    if p.lens {
        for &r in &radii {
            k.push(Box::new(Lens::new(r)));
        }
    }
    if p.caustic && world.effects.specular.enabled {
        for &r in &radii {
            k.push(Box::new(Caustic::new(r)));
        }
    }
    // The time perturbation needs more than one frame; on a single frame
    // pmcer-time is exactly pmcer.
    if world.settings.integrator == IntegratorKind::PmcerTime && world.settings.frames().len() > 1 {
        for &r in &p.time_radii_s {
            k.push(Box::new(TimeShift::new(r)));
        }
    }
    k
}

/// The primary-sample-space mixture (pss/mod.rs): a lens move per image
/// radius, Kelemen's small step, and with `pmcer-time` over more than one
/// frame a frame move per time radius (its reach in whole frames).
pub fn pss_kernels(world: &World) -> Vec<pss::Kernel> {
    let s = &world.settings;
    let p = &s.pmcer;
    let mut k: Vec<pss::Kernel> = Vec::new();
    if p.kernels != KernelSpace::Pss {
        return k;
    }
    if p.lens {
        k.extend(p.radii_in_pixels(s.width, s.height).into_iter().map(pss::Kernel::lens));
    }
    k.push(pss::Kernel::small());
    if s.integrator == IntegratorKind::PmcerTime && s.frames().len() > 1 {
        let tl = s.timeline();
        let mut reach: Vec<u32> = p.time_radii_s.iter().map(|&r| tl.frames_within(r)).collect();
        reach.dedup();
        k.extend(reach.into_iter().map(|frames| pss::Kernel::Time { frames }));
    }
    k
}

/// Where a chain's deposits go: straight into the task's frame
/// (frame-by-frame), or into a list by frame (the image sweep), merged into
/// the window and the off-center records when the block is folded.
enum Sink {
    Frame(FrameBuffer),
    Sweep(Vec<(u32, u32, [f32; 3])>),
}

impl Sink {
    /// Add `rgb` at pixel `i` of `frame` (the image sweep drops a deposit
    /// outside every frame; frame by frame, everything is the task's frame).
    #[inline]
    fn add(&mut self, frame: Option<u32>, i: usize, rgb: [f64; 3]) {
        match self {
            Sink::Frame(b) => b.add_f64(i, rgb),
            Sink::Sweep(list) => {
                if let Some(k) = frame {
                    list.push((k, i as u32, rgb.map(|v| v as f32)));
                }
            }
        }
    }
}

/// What a chain needs of its seed (the seed path, its colour, R and kernels).
struct ChainSeed {
    path: Path,
    color: Rgb,
    /// Deposit ratio R (§8.3).
    r: f64,
    /// The perturbations that apply to the seed's class (preserved by all).
    kernels: Vec<usize>,
    /// Deposit factor: 1, or E/(C·Ẽ) for a capped seed (§15.3).
    scale: f64,
    /// Chains run so far (to count chains beyond the cap).
    runs: std::cell::Cell<u32>,
    /// The seed as a primary-sample-space state (`kernels = pss`).
    pss: Option<PssSeed>,
}

/// A seed's primary-sample-space state and technique (pss/).
struct PssSeed {
    state: pss::State,
    technique: pss::target::Technique,
    /// f(state) = E of the seed (> 0).
    f: f32,
}

struct Ctx<'a> {
    sv: &'a FrameViews<'a>,
    pre: &'a Preprocess,
    kernels: &'a [Box<dyn Perturbation>],
    names: Vec<String>,
    e_tilde: f64,
    e_d: f64,
    n_equal: u32,
    /// Chain cap C (0: none).
    max_chains: u32,
    /// The frozen mixture weights (uniform when empty).
    alpha: &'a alpha::AlphaTable,
    /// The primary-sample-space mixture (empty unless `kernels = pss`).
    pss: Vec<pss::Kernel>,
    space: pss::Space,
    /// Which seeds deposit without chains: the pss chains' target is f
    /// without that class (zero there).
    direct: sweep_core::DirectMode,
}

impl Ctx<'_> {
    /// One Markov chain of N_equal steps from the member's seed (restart
    /// semantics, algorithm.md §3.4 (i)).
    fn run_chain(&self, m: &ChainSeed, rng: &mut Stream, buf: &mut Sink, st: &mut StepCounters) {
        let s = &self.sv.world.settings;
        let (w, h) = (s.width, s.height);
        let mut y = m.path.clone();
        let mut c = m.color;
        st.chains += 1;
        m.runs.set(m.runs.get() + 1);
        if self.max_chains > 0 && m.runs.get() > self.max_chains {
            st.chains_over_cap += 1;
        }
        let e = m.r * self.e_d * m.scale;
        if let Some(ps) = &m.pss {
            self.run_pss_chain(ps, m.color, e, rng, buf, st);
            return;
        }
        for _ in 0..self.n_equal {
            st.steps += 1;
            match step::step(self.sv, self.kernels, self.alpha, &m.kernels, &mut y, &mut c, rng, &mut st.rays) {
                Step::Frozen => st.frozen_steps += 1,
                Step::Proposed { k, a, moved } => {
                    st.proposed[k] += 1;
                    st.acceptance_sum[k] += a as f64;
                    if moved {
                        st.accepted[k] += 1;
                    }
                }
                Step::Invalid { k, a } => {
                    st.proposed[k] += 1;
                    st.acceptance_sum[k] += a as f64;
                    st.reject(Reject::ZeroContribution);
                }
                Step::Rejected { k, why } => {
                    st.proposed[k] += 1;
                    st.reject(why);
                }
            }
            if let Some(i) = y.pixel_index(w, h) {
                if matches!(buf, Sink::Sweep(_)) && y.frame.is_none() {
                    continue;
                }
                buf.add(y.frame, i, [c.r as f64 * e, c.g as f64 * e, c.b as f64 * e]);
                st.deposited += e;
            }
        }
    }

    /// A primary-sample-space chain of N_equal steps from the seed's state
    /// (pss/mod.rs), depositing `e`·colour per step at the state's pixel
    /// and frame, exactly as the path-space chain does.
    fn run_pss_chain(&self, ps: &PssSeed, color: Rgb, e: f64, rng: &mut Stream, buf: &mut Sink, st: &mut StepCounters) {
        let (w, h) = (self.sv.world.settings.width as usize, self.sv.world.settings.height as usize);
        let target = pss::target::PathTarget { sv: self.sv, technique: ps.technique, direct: self.direct };
        // f(X₀) is the seed's E: F at the seed's own numbers is the seed's
        // contribution, to the bit (tests/pss.rs).
        let mut x = pss::Current { state: ps.state.clone(), f: ps.f, color };
        for _ in 0..self.n_equal {
            st.steps += 1;
            match pss::step(&self.pss, &self.space, &target, &mut x, rng, &mut st.rays) {
                pss::Step::Proposed { k, a, moved } => {
                    st.proposed[k] += 1;
                    st.acceptance_sum[k] += a as f64;
                    if moved {
                        st.accepted[k] += 1;
                    }
                }
                pss::Step::Rejected { k, why } => {
                    st.proposed[k] += 1;
                    st.reject(why);
                }
            }
            let [fx, fy] = x.state.film;
            let i = (fy as usize).min(h - 1) * w + (fx as usize).min(w - 1);
            let c = x.color;
            buf.add(Some(x.state.frame), i, [c.r as f64 * e, c.g as f64 * e, c.b as f64 * e]);
            st.deposited += e;
        }
    }
}

/// Variance positions per pixel for frame k (multinomial ∝ γ_k, realised
/// counts so R uses the true n_kj).
fn variance_counts(world: &World, pre: &Preprocess, key: TaskKey) -> Vec<u32> {
    let s = &world.settings;
    let npx = (s.width * s.height) as usize;
    let mut c = vec![0u32; npx];
    let total_v: f64 = pre.frames.iter().map(|f| f.total_variance).sum();
    let Some(fp) = pre.frame(key.frame) else { return c };
    if s.pmcer.n_variance == 0 || !(total_v > 0.0) || fp.gamma.is_empty() {
        return c;
    }
    let n = (s.pmcer.n_variance as f64 * fp.total_variance / total_v).round() as u64;
    let mut rng = Stream::from_keys(&[s.seed, TAG_VAR, s.task_stream_frame(key.frame), key.iteration as u64]);
    for _ in 0..n {
        if let Some((i, _)) = fp.gamma.sample(rng.next_f32()) {
            c[i] += 1;
        }
    }
    c
}

/// One PMC-ER task with the job's preprocess; the chain statistics travel
/// as the result's counters.
pub fn run_task(world: &World, pre: &Preprocess, key: TaskKey) -> TaskResult {
    let (mut result, st) = run_task_with_stats(world, pre, key);
    result.counters = st.to_counters();
    result
}

/// [`run_task`], with the chain statistics returned typed.
pub fn run_task_with_stats(world: &World, pre: &Preprocess, key: TaskKey) -> (TaskResult, ChainStats) {
    let t = Instant::now();
    let s = &world.settings;
    let sv = FrameViews::new(world);
    let ks = kernels(world);
    let pks = pss_kernels(world);
    let names: Vec<String> = ks.iter().map(|k| k.name()).chain(pks.iter().map(|k| k.name())).collect();
    // The preprocess's table is for these very kernels (same world); a
    // mismatch would be a bug, and uniform α is then still unbiased.
    let uniform = alpha::AlphaTable::default();
    let table = if s.pmcer.alpha == sweep_core::AlphaMode::Adaptive && pre.alpha.names == names {
        &pre.alpha
    } else {
        debug_assert!(pre.alpha.is_uniform() || pre.alpha.names == names, "α table for other kernels");
        &uniform
    };
    let ctx = Ctx {
        sv: &sv,
        pre,
        names,
        alpha: table,
        kernels: &ks,
        e_tilde: pre.e_tilde,
        e_d: pre.e_tilde / s.pmcer.n_equal.max(1) as f64,
        n_equal: s.pmcer.n_equal.max(1),
        max_chains: s.pmcer.max_chains,
        pss: pks,
        space: pss::Space { width: s.width as f32, height: s.height as f32, frames: s.frames() },
        // `auto` decided by the preprocess (Preprocess::direct_mode).
        direct: pre.direct_mode(s.pmcer.direct),
    };
    let mut buffer = FrameBuffer::new(s.width, s.height);
    let mut stats = TaskStats::default();
    let mut cstats = ChainStats::default();
    if !(pre.e_tilde > 0.0 && pre.e_tilde.is_finite()) {
        // A black animation: no seed carries energy, nothing to redistribute.
        stats.seconds = t.elapsed().as_secs_f64();
        return (TaskResult { key, buffer, stats, counters: Default::default(), others: Vec::new(), records: Vec::new() }, cstats);
    }
    let vcounts = variance_counts(world, pre, key);
    let rows_per_block = s.height.div_ceil(BLOCKS);
    // Fixed merge order (block order, then deposit order): the bytes never
    // depend on threads. Each block is folded as soon as every earlier one
    // is (blocks.rs), so only the deposit lists of blocks still waiting for
    // an earlier one are alive, not every block's. Deposits in frames
    // within ±window of the centre are summed per pixel where they landed
    // (sparse, sweep_core::sparse: the memory and bytes of what was
    // deposited, not of frames × pixels); the rest become off-center
    // records (§9).
    let half = s.pmcer.window as i64;
    let mut window = sweep_core::sparse::Gather::default();
    let mut records = Vec::new();
    blocks::run_in_order(
        BLOCKS,
        |b| {
            let y0 = b * rows_per_block;
            let y1 = ((b + 1) * rows_per_block).min(s.height);
            run_block(&ctx, world, key, y0..y1, &vcounts)
        },
        |_, (b, ts, cs)| {
            match b {
                Sink::Frame(b) => buffer.merge(&b),
                Sink::Sweep(list) => {
                    for (k, i, rgb) in list {
                        let c = [rgb[0] as f64, rgb[1] as f64, rgb[2] as f64];
                        if k == key.frame {
                            buffer.add_f64(i as usize, c);
                        } else if (k as i64 - key.frame as i64).abs() <= half {
                            window.add(k, i, rgb);
                        } else {
                            records.push(OffCenterRecord { frame: k, pixel: i, rgb });
                        }
                    }
                }
            }
            stats.add(&ts);
            cstats.add(&cs);
        },
    );
    stats.seconds = t.elapsed().as_secs_f64();
    let others = window.finish();
    (TaskResult { key, buffer, stats, counters: Default::default(), others, records }, cstats)
}

/// A population member for a chain seed: the kernels that apply to its
/// class and, with a chain cap, its bounded budget (§15.3): E > C·Ẽ runs
/// exactly C chains (remain = C·Ẽ), each depositing E/(C·N_equal) per
/// step. The population spends C·Ẽ as it spends any energy (in
/// expectation remain/Ẽ chains), so the seed's expected total is
/// C·Ẽ·E/(C·Ẽ) = E, and every chain still starts at the seed: the
/// estimator of §3.2 is unchanged.
fn new_member(ctx: &Ctx<'_>, path: Path, contrib: Rgb, r: f64, key: u64, pss: Option<PssSeed>, st: &mut ChainStats) -> Member<ChainSeed> {
    let p = &ctx.sv.world.settings.pmcer;
    let e = contrib.luminance() as f64;
    st.seeds += 1;
    st.seed_energy += r * e;
    let kernels = (0..ctx.kernels.len()).filter(|&k| ctx.kernels[k].applies(&path)).collect();
    let cap = p.max_chains as f64 * ctx.e_tilde;
    let (remain, scale) = if p.max_chains > 0 && e > cap {
        st.capped_seeds += 1;
        (cap, e / cap)
    } else {
        (e, 1.0)
    };
    Member {
        seed: ChainSeed { color: contrib / contrib.luminance(), path, r, kernels, scale, runs: Default::default(), pss },
        remain,
        key,
    }
}

fn run_block(
    ctx: &Ctx<'_>,
    world: &World,
    key: TaskKey,
    rows: std::ops::Range<u32>,
    vcounts: &[u32],
) -> (Sink, TaskStats, ChainStats) {
    let s = &world.settings;
    let p = &s.pmcer;
    let mut buf = if s.integrator == IntegratorKind::PmcerTime {
        Sink::Sweep(Vec::new())
    } else {
        Sink::Frame(FrameBuffer::new(s.width, s.height))
    };
    let view = ctx.sv.frame(key.frame);
    let pre = ctx.pre;
    let mut ts = TaskStats::default();
    let mut st = ChainStats::default();
    // Caustic regeneration pool (algorithm.md §8.3, generator (a) "PT with
    // rejection"): only where the scene calls for it (specular surfaces,
    // effect analysis) and the preprocess saw caustic paths in this frame.
    // Light-traced caustics (light_caustics.rs): N_L light paths per task
    // for the frame, this block's share by rows; they replace the path
    // tracer's seeds of their class, and the pool below (which only
    // regenerates what they replace).
    let n_light = light_caustics::path_count(world);
    let light = n_light > 0;
    let caustic_pool = !light
        && p.s_caustics > 0.0
        && world.effects.specular.enabled
        && pre.frame(key.frame).is_some_and(|f| f.r_c2g > 0.0);
    // The pool: (pixel, position index, n_kj, s_kj). Indices below n_kj are
    // the pixel positions (stratified + variance), indices n_kj.. the
    // extra caustic positions.
    let mut pool: Vec<(u32, u32, u32, u32)> = Vec::new();
    for y in rows.clone() {
        for x in 0..s.width {
            let pi = y * s.width + x;
            let n = p.n_uniform + vcounts[pi as usize];
            // s_kj = round(S·n_kj): deterministic, so every caustic seed of
            // the pixel knows the pooled count n_kj + s_kj exactly, and
            // Σ_j s_kj ≈ S·N_sample^k as §8.3 (a) asks.
            let sc = if caustic_pool { (p.s_caustics as f64 * n as f64).round() as u32 } else { 0 };
            for i in 0..n + sc {
                pool.push((pi, i, n, sc));
            }
        }
    }
    let light_range = (n_light * rows.start as u64 / s.height as u64)..(n_light * rows.end as u64 / s.height as u64);
    for li in light_range {
        pool.push((LIGHT_PATH, li as u32, 0, 0));
    }
    let mut prng = Stream::from_keys(&[s.seed, TAG_POOL, s.task_stream_frame(key.frame), key.iteration as u64, rows.start as u64]);
    for i in (1..pool.len()).rev() {
        let j = prng.next_below(i as u32 + 1) as usize;
        pool.swap(i, j);
    }
    let timeline = s.timeline();
    let mut next = 0usize;
    let mut pending: Vec<Member<ChainSeed>> = Vec::new();
    let mut seed_stats = ChainStats::default();
    let separate = ctx.direct != sweep_core::DirectMode::Chains;
    let pss_mode = p.kernels == KernelSpace::Pss;
    // d_kj direct-only positions per pixel (algorithm.md §15.2, as Mitsuba
    // 0.6 ERPT's directSamples): with `direct = separate` or `non-specular`.
    let dk = if separate { p.direct_samples } else { 0 };
    // Direct seeds' own estimates (time, pixel, R·w f/p), deposited after
    // the population (the sink is the chains' while it runs).
    let mut direct_deposits: Vec<(Option<u32>, usize, Rgb)> = Vec::new();
    // One recorder for every position of the block, reset per position, so
    // a position allocates nothing for the seeds it deposits directly.
    let mut recorder = SeedRecorder::new(Vec3A::ZERO, [0.0; 2], 0.0, None).splitting(ctx.direct);
    // Draw members from the pool (one position may yield several seed paths).
    let mut draw = || -> Option<Member<ChainSeed>> {
        while pending.is_empty() {
            if next >= pool.len() {
                return None;
            }
            let (pi, i, n, sc) = pool[next];
            next += 1;
            if pi == LIGHT_PATH {
                let mut pc = PathCounters::default();
                let seed = light_caustics::seed(world, view, key, i, n_light, &mut pc);
                ts.rays += pc.rays;
                seed_stats.light_paths += 1;
                let Some(ls) = seed else { continue };
                seed_stats.light_seeds += 1;
                let m = new_member(ctx, ls.path, ls.contrib, ls.r, ls.key, None, &mut seed_stats);
                // Most light seeds carry E ≪ Ẽ and run no chain (the
                // member's own coin, drawn as the population would draw
                // it): they need not join it.
                if m.chains(ctx.e_tilde) > 0 {
                    pending.push(m);
                }
                continue;
            }
            let (x, y) = (pi % s.width, pi / s.width);
            let extra = i >= n;
            // Keyed by the frame, or by the block of frames sharing this
            // position's numbers (frame-coherent seeds: the block shifts
            // with the iteration and the position index).
            let keys = if extra {
                let sf = s.stream_frame(key.frame, key.iteration as u64 + (i - n) as u64);
                [s.seed, TAG_CAUS, sf, key.iteration as u64, pi as u64, (i - n) as u64]
            } else {
                let sf = s.stream_frame(key.frame, key.iteration as u64 + i as u64);
                [s.seed, TAG_POS, sf, key.iteration as u64, pi as u64, i as u64]
            };
            let mut rng = Stream::from_keys(&keys);
            // N_uniform positions stratified in x (Latin strata); variance
            // positions uniform in the pixel; the s_kj extra positions
            // stratified in x among themselves: all uniform inside the
            // pixel, so each class's pooled average is unbiased (§8.3).
            let fx = if extra {
                ((i - n) as f32 + rng.next_f32()) / sc as f32
            } else if i < p.n_uniform {
                (i as f32 + rng.next_f32()) / p.n_uniform as f32
            } else {
                rng.next_f32()
            };
            let u = [x as f32 + fx, y as f32 + rng.next_f32()];
            let mut pc = PathCounters::default();
            let rec = &mut recorder;
            let (l, coords) = if pss_mode {
                // The same numbers, written down as the chains' state u
                // (pss/replay.rs): coords[0] the shutter, then pt's draws.
                let mut fill = keys.to_vec();
                fill.push(TAG_FILL);
                let mut rs = Recording::new(&mut rng, Stream::from_keys(&fill));
                let time = timeline.sample_time(key.frame, || rs.next_f32());
                if !timeline.has_shutter() {
                    rs.skip(1);
                }
                let ray = world.camera.ray(u[0], u[1], time);
                rec.reset(ray.o, u, time, timeline.frame_of(time));
                let l = pt::trace(view, ray, &mut rs, &mut pc, &mut *rec);
                (l, rs.coords)
            } else {
                let time = timeline.sample_time(key.frame, || rng.next_f32());
                let ray = world.camera.ray(u[0], u[1], time);
                rec.reset(ray.o, u, time, timeline.frame_of(time));
                let l = pt::trace(view, ray, &mut rng, &mut pc, &mut *rec);
                (l, Vec::new())
            };
            ts.samples += 1;
            ts.rays += pc.rays;
            if extra {
                seed_stats.caustic_pool_positions += 1;
            }
            if !l.is_valid_radiance() {
                ts.non_finite += 1;
                continue;
            }
            // Seeds of the class `direct` deposits without chains (§15.2),
            // kept apart by the recorder with no copy of their path: the
            // path tracer's estimate R·w f/p at the sample's pixel and frame.
            // Never caustic (a caustic has a specular vertex), so the extra
            // caustic positions reject them.
            if !extra && !rec.direct.is_empty() {
                let dpx = Path { v: Vec::new(), pixel: u, time: 0.0, frame: None }.pixel_index(s.width, s.height);
                for d in &rec.direct {
                    let r = if separate && d.class.direct { 1.0 / (n + dk) as f64 } else { 1.0 / n as f64 };
                    let e = d.contrib.luminance() as f64;
                    seed_stats.seeds += 1;
                    seed_stats.seed_energy += r * e;
                    if let Some(pi) = dpx {
                        seed_stats.direct_seeds += 1;
                        seed_stats.direct_energy += r * e;
                        direct_deposits.push((rec.frame(), pi, d.contrib * r as f32));
                    }
                }
            }
            for (si, sd) in rec.seeds.drain(..).enumerate() {
                if light && light_caustics::in_class(world, &sd.path) {
                    // The light paths estimate this class (light_caustics.rs).
                    seed_stats.light_replaced += 1;
                    continue;
                }
                let caustic = sd.path.is_caustic();
                if extra && !caustic {
                    // Rejection: the extras only regenerate caustics (no
                    // chains, no deposits for the rest).
                    continue;
                }
                let e = sd.contrib.luminance() as f64;
                // Caustic seeds of pixel j pool all n_kj + s_kj positions;
                // the other classes only the n_kj pixel positions (§8.3).
                // Direct seeds (unless `direct = chains`) pool the n_kj
                // positions with the d_kj direct-only ones (below).
                let r = if caustic {
                    1.0 / (n + sc) as f64
                } else if separate && direct::is_direct(&sd.path) {
                    1.0 / (n + dk) as f64
                } else {
                    1.0 / n as f64
                };
                if extra {
                    seed_stats.caustic_pool_seeds += 1;
                }
                if direct::deposits_directly(ctx.direct, &sd.path) {
                    // I_direct: the path tracer's estimate, no chains (§15.2).
                    seed_stats.seeds += 1;
                    seed_stats.seed_energy += r * e;
                    if let Some(pi) = sd.path.pixel_index(s.width, s.height) {
                        seed_stats.direct_seeds += 1;
                        seed_stats.direct_energy += r * e;
                        direct_deposits.push((sd.path.frame, pi, sd.contrib * r as f32));
                    }
                    continue;
                }
                let mut ck = keys.to_vec();
                ck.push(TAG_CHAIN);
                ck.push(si as u64);
                let pss = pss_mode.then(|| PssSeed {
                    state: pss::State { film: u, frame: key.frame, coords: coords.clone() },
                    technique: sd.technique,
                    f: sd.contrib.luminance(),
                });
                pending.push(new_member(ctx, sd.path, sd.contrib, r, sweep_sampling::rng::hash_keys(&ck), pss, &mut seed_stats));
            }
            pending.reverse();
        }
        pending.pop()
    };
    let target = (p.population / BLOCKS).max(1) as usize;
    let mut counters = StepCounters::new(ctx.names.len());
    population::run(ctx.e_tilde, target, p.elimination, &mut draw, &mut |seed, rng| {
        ctx.run_chain(seed, rng, &mut buf, &mut counters)
    });
    drop(draw);
    if dk > 0 {
        direct::direct_only_positions(world, view, key, rows.clone(), vcounts, dk, &mut ts, &mut seed_stats, &mut direct_deposits);
    }
    for (frame, i, rgb) in direct_deposits {
        buf.add(frame, i, [rgb.r as f64, rgb.g as f64, rgb.b as f64]);
    }
    ts.rays += counters.rays.rays;
    counters.into_stats(&ctx.names, &mut st);
    st.add(&seed_stats);
    (buf, ts, st)
}
