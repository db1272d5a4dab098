//! One frame of the path-traced preprocess: the part of it a worker runs when
//! the coordinator farms the preprocess out (issue 14 item 3), and the
//! piece [`super::preprocess::run`] itself is made of, so a farmed
//! preprocess and a local one are the same function.
//!
//! Every quantity the job-wide preprocess needs from a frame is a sum over
//! that frame's pixels (Ẽ's numerator, R_C2G's counts, the pilot's
//! acceptance cells, the worth c's costs) or a per-pixel array (the
//! variance behind γ_k, the image of "the preprocess in the image"). So a
//! frame's part carries those sums, each added in pixel order inside the
//! part, and the assembly ([`super::preprocess::assemble`]) adds the parts
//! in frame order: the result does not depend on which worker ran which
//! frame, nor on its thread count (the pixels are computed in parallel but
//! reduced in order).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sweep_core::PrepareError;
use sweep_core::world::{FrameViews, World};
use sweep_math::Rgb;
use sweep_sampling::Stream;

use super::alpha::{self, Pilot};
use super::seeds::SeedRecorder;
use crate::pt::{self, PathCounters};

const TAG_PRE: u64 = 0x5052_4550;
/// Streams of the α pilot proposals (never used by a task).
const TAG_ALPHA: u64 = 0x414c_5048;

/// What the first preprocess sample of each pixel cost, summed (for c).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Cost {
    /// Rays of the traces.
    pub trace_rays: u64,
    /// Σ E of the seeds that run chains.
    pub chain_energy: f64,
    /// Rays of the pilot proposals.
    pub pilot_rays: u64,
    /// Pilot proposals.
    pub pilot_n: u64,
    /// Samples counted.
    pub n: u64,
}

impl Cost {
    pub(crate) fn add(&mut self, o: &Cost) {
        self.trace_rays += o.trace_rays;
        self.chain_energy += o.chain_energy;
        self.pilot_rays += o.pilot_rays;
        self.pilot_n += o.pilot_n;
        self.n += o.n;
    }
}

/// One frame's share of the preprocess, as a worker returns it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FramePart {
    /// Which frame.
    pub frame: u32,
    /// Σ luminance over all of the frame's samples (pixel order).
    pub sum: f64,
    /// Samples traced (pixels × spp).
    pub samples: u64,
    /// Caustic seeds (R_C2G's numerator).
    pub caustic: u64,
    /// All seeds (R_C2G's denominator).
    pub seeds: u64,
    /// Σ luminance of every seed's contribution (pixel order).
    pub energy: f64,
    /// The part of `energy` on indirect diffuse paths: no specular vertex
    /// and more than [Eye, Diffuse, Light] (what `separate` chains and
    /// `non-specular` path traces; `direct = auto` chooses by its share,
    /// [`super::preprocess::Preprocess::direct_mode`]).
    pub indirect: f64,
    /// Per-pixel sample variance of luminance (γ_k before normalising).
    pub variance: Vec<f64>,
    /// The frame's path-traced estimate from samples 2.. of each pixel
    /// (empty unless the preprocess goes into the image).
    pub image: Vec<[f32; 3]>,
    /// The first samples' cost.
    pub cost: Cost,
    /// Pilot proposals per (tile, kernel) cell; empty without a pilot.
    pub pilot_n: Vec<u64>,
    /// Σ acceptance per cell; empty without a pilot.
    pub pilot_sum: Vec<f64>,
    /// Seconds this part took where it ran (not part of any estimate).
    pub seconds: f64,
}

/// Per pixel of one frame: what its preprocess samples measured.
#[derive(Default)]
struct PixelPre {
    /// Σ lum and Σ lum² over all samples (Ẽ, γ).
    sum: f64,
    sum2: f64,
    /// Caustic seeds, all seeds (R_C2G).
    caustic: u64,
    seeds: u64,
    /// Σ seed energy, and its part on indirect diffuse paths.
    energy: f64,
    indirect: f64,
    /// Pilot proposals and Σ acceptance per kernel (α).
    pilot_n: Vec<u64>,
    pilot_a: Vec<f64>,
    /// RGB sum of the samples after the first (the image).
    rgb: [f64; 3],
    /// The first sample's cost.
    cost: Cost,
}

/// The job's preprocess samples per pixel (at least 2: a variance needs two).
pub(crate) fn spp(world: &World) -> u32 {
    world.settings.pmcer.preprocess_spp.max(2)
}

/// Whether the preprocess runs the α pilot: only when there is a choice
/// to adapt and some seed will run a chain (with `non-specular` or
/// `caustics` on a scene with no specular surface every seed deposits
/// directly).
pub(crate) fn has_pilot(world: &World) -> bool {
    let nk = super::kernels(world).len();
    world.settings.pmcer.alpha == sweep_core::AlphaMode::Adaptive && nk >= 2 && super::preprocess::chains_possible(world)
}

/// The number of (tile, kernel) cells of a frame's pilot.
pub(crate) fn pilot_cells(world: &World) -> usize {
    let s = &world.settings;
    let tile = alpha::TILE_PX;
    (alpha::tiles(s.width, tile) * alpha::tiles(s.height, tile)) as usize * super::kernels(world).len()
}

/// Run frame `k`'s preprocess samples (deterministic: its streams derive
/// from the seed, the frame and the pixel only).
pub fn run_frame(world: &World, k: u32) -> FramePart {
    let t = std::time::Instant::now();
    let s = &world.settings;
    let spp = spp(world);
    let ks = super::kernels(world);
    let nk = ks.len();
    let pilot = has_pilot(world);
    let tile = alpha::TILE_PX;
    let tiles_x = alpha::tiles(s.width, tile);
    // One sweep view per frame, so a moving scene holds only the
    // structures the pilot's time moves reach while this frame runs.
    let sv = FrameViews::new(world);
    let view = sv.frame(k);
    let timeline = s.timeline();
    let npx = (s.width * s.height) as usize;
    let per_px: Vec<PixelPre> = (0..npx)
        .into_par_iter()
        .map(|pi| {
            let (x, y) = ((pi as u32 % s.width) as f32, (pi as u32 / s.width) as f32);
            let mut acc = PixelPre { pilot_n: vec![0u64; if pilot { nk } else { 0 }], pilot_a: vec![0f64; if pilot { nk } else { 0 }], ..PixelPre::default() };
            for i in 0..spp {
                // Keyed by the block of frames sharing sample i's numbers
                // (frame-coherent seeds), so the image's noise is shared
                // as the iterations' is.
                let sf = s.stream_frame(k, i as u64);
                let mut rng = Stream::from_keys(&[s.seed, TAG_PRE, sf, pi as u64, i as u64]);
                let u = [x + rng.next_f32(), y + rng.next_f32()];
                let time = timeline.sample_time(k, || rng.next_f32());
                let ray = world.camera.ray(u[0], u[1], time);
                let mut rec = SeedRecorder::new(ray.o, u, time, timeline.frame_of(time));
                let mut pc = PathCounters::default();
                let l: Rgb = pt::trace(view, ray, &mut rng, &mut pc, &mut rec);
                let valid = l.is_valid_radiance();
                let e = if valid { l.luminance() as f64 } else { 0.0 };
                acc.sum += e;
                acc.sum2 += e * e;
                if i == 0 {
                    acc.cost.n += 1;
                    acc.cost.trace_rays += pc.rays;
                } else if valid {
                    acc.rgb[0] += l.r as f64;
                    acc.rgb[1] += l.g as f64;
                    acc.rgb[2] += l.b as f64;
                }
                for sd in &rec.seeds {
                    acc.seeds += 1;
                    if sd.path.is_caustic() {
                        acc.caustic += 1;
                    }
                    let le = sd.contrib.luminance() as f64;
                    let class = super::direct::class(&sd.path);
                    if valid && le.is_finite() && le > 0.0 {
                        acc.energy += le;
                        if class.indirect_diffuse() {
                            acc.indirect += le;
                        }
                    }
                    if i == 0 && !class.deposited_directly(s.pmcer.direct) {
                        acc.cost.chain_energy += le;
                    }
                }
                if pilot && valid {
                    // One pilot proposal per sample (its own stream, so
                    // Ẽ, γ and R_C2G are what they were without it):
                    // a uniformly chosen seed path that some kernel
                    // applies to, a uniformly chosen applicable kernel,
                    // its acceptance (0 on failure) recorded under the
                    // seed's state (algorithm.md §6).
                    let mut pr = Stream::from_keys(&[s.seed, TAG_ALPHA, k as u64, pi as u64, i as u64]);
                    let cands: Vec<(usize, Vec<usize>)> = rec
                        .seeds
                        .iter()
                        .enumerate()
                        .map(|(j, sd)| (j, (0..nk).filter(|&h| ks[h].applies(&sd.path)).collect::<Vec<_>>()))
                        .filter(|(_, set)| !set.is_empty())
                        .collect();
                    if !cands.is_empty() {
                        let (j, set) = &cands[pr.next_below(cands.len() as u32) as usize];
                        let h = set[pr.next_below(set.len() as u32) as usize];
                        let mut ppc = PathCounters::default();
                        let a = ks[h].propose(&sv, &rec.seeds[*j].path, &mut pr, &mut ppc).map_or(0.0, |p| p.accept as f64);
                        acc.pilot_n[h] += 1;
                        acc.pilot_a[h] += a;
                        if i == 0 {
                            acc.cost.pilot_n += 1;
                            acc.cost.pilot_rays += ppc.rays;
                        }
                    }
                }
            }
            acc
        })
        .collect();
    let mut p = Pilot::new(if pilot { pilot_cells(world) } else { 0 });
    if pilot {
        for (pi, px) in per_px.iter().enumerate() {
            let (x, y) = (pi as u32 % s.width, pi as u32 / s.width);
            let t = ((y / tile) * tiles_x + x / tile) as usize;
            for h in 0..nk {
                p.n[t * nk + h] += px.pilot_n[h];
                p.sum[t * nk + h] += px.pilot_a[h];
            }
        }
    }
    let nn = spp as f64;
    let variance: Vec<f64> = per_px.iter().map(|p| ((p.sum2 - p.sum * p.sum / nn) / (nn - 1.0)).max(0.0)).collect();
    let mut cost = Cost::default();
    for px in &per_px {
        cost.add(&px.cost);
    }
    let image = if super::preprocess::in_image(world) {
        let m = 1.0 / (spp - 1) as f64;
        per_px.iter().map(|p| [(p.rgb[0] * m) as f32, (p.rgb[1] * m) as f32, (p.rgb[2] * m) as f32]).collect()
    } else {
        Vec::new()
    };
    FramePart {
        frame: k,
        sum: per_px.iter().map(|p| p.sum).sum(),
        samples: npx as u64 * spp as u64,
        caustic: per_px.iter().map(|p| p.caustic).sum(),
        seeds: per_px.iter().map(|p| p.seeds).sum(),
        energy: per_px.iter().map(|p| p.energy).sum(),
        indirect: per_px.iter().map(|p| p.indirect).sum(),
        variance,
        image,
        cost,
        pilot_n: p.n,
        pilot_sum: p.sum,
        seconds: t.elapsed().as_secs_f64(),
    }
}

impl FramePart {
    /// The wire form a worker uploads (postcard).
    pub fn to_wire(&self) -> Vec<u8> {
        postcard::to_allocvec(self).unwrap_or_default()
    }

    /// Decode a part from a worker and check that it is frame `k` of this
    /// job: one variance (and, where the image is kept, one colour) per
    /// pixel, the pilot cells this job's kernels have, every value finite
    /// and non-negative, the sample count the settings imply. A part that
    /// passes cannot make the assembly panic or produce a non-finite Ẽ.
    pub fn from_wire(bytes: &[u8], world: &World, k: u32) -> Result<FramePart, PrepareError> {
        let p: FramePart = postcard::from_bytes(bytes).map_err(|e| PrepareError::Undecodable(format!("preprocess part: {e}")))?;
        let s = &world.settings;
        let bad = |m: String| Err(PrepareError::Mismatch(format!("preprocess part of frame {k}: {m}")));
        if p.frame != k {
            return bad(format!("it is frame {}'s", p.frame));
        }
        let npx = (s.width * s.height) as usize;
        if p.variance.len() != npx {
            return bad(format!("{} variances for {npx} pixels", p.variance.len()));
        }
        let want_image = if super::preprocess::in_image(world) { npx } else { 0 };
        if p.image.len() != want_image {
            return bad(format!("an image of {} pixels where {want_image} belong", p.image.len()));
        }
        let cells = if has_pilot(world) { pilot_cells(world) } else { 0 };
        if p.pilot_n.len() != cells || p.pilot_sum.len() != cells {
            return bad(format!("{} pilot cells where {cells} belong", p.pilot_n.len()));
        }
        let want_samples = npx as u64 * spp(world) as u64;
        if p.samples != want_samples || p.cost.n > npx as u64 || p.seeds > u64::MAX / 2 || p.caustic > p.seeds {
            return bad(format!("{} samples ({} seeds, {} caustic) where {want_samples} belong", p.samples, p.seeds, p.caustic));
        }
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(ok(p.energy) && ok(p.indirect) && p.indirect <= p.energy) {
            return bad(format!("indirect energy {} of {}", p.indirect, p.energy));
        }
        let finite = ok(p.sum)
            && ok(p.cost.chain_energy)
            && ok(p.seconds)
            && p.variance.iter().all(|&v| ok(v))
            && p.image.iter().flatten().all(|&v| ok(v as f64))
            && p.pilot_sum.iter().zip(&p.pilot_n).all(|(&a, &n)| ok(a) && a <= n as f64);
        if !finite {
            return bad("negative or non-finite values".into());
        }
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_core::{Integrator, IntegratorKind, RenderSettings};
    use std::sync::Arc;

    fn world(scene: sweep_scene::Scene, integrator: IntegratorKind) -> World {
        let s = RenderSettings { integrator, width: 8, height: 6, first_frame: 2, end_frame: 5, ..RenderSettings::default() };
        World::new(Arc::new(scene), s)
    }

    /// The farmed preprocess is the local one: parts computed on other
    /// threads (here: in reverse frame order, on a one-thread pool, so no
    /// order of computation is shared with `run`), sent as bytes and
    /// assembled, give the very wire bytes and the very prior of `run` —
    /// on a specular scene with the α pilot, and on a diffuse one with the
    /// preprocess in the image.
    #[test]
    fn parts_assemble_to_the_local_preprocess() {
        for (scene, kind) in [
            (sweep_scenegen::demos::cornell_caustics(), IntegratorKind::PmcerTime),
            (sweep_scenegen::demos::cornell(), IntegratorKind::Pmcer),
        ] {
            let w = world(scene, kind);
            let local = super::super::preprocess::run(&w);
            let farmed = super::super::Pmcer::new(kind);
            let frames = farmed.preparation_parts(&w.settings).unwrap();
            assert_eq!(frames, vec![2, 3, 4]);
            let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
            let mut wires: Vec<(u32, Vec<u8>)> = frames.iter().rev().map(|&k| (k, pool.install(|| farmed.prepare_part(&w, k).unwrap()))).collect();
            wires.reverse();
            for (k, b) in &wires {
                farmed.check_part(&w, *k, b).unwrap();
            }
            let wire = farmed.prepare_from_parts(&w, &mut wires.iter().map(|(_, b)| Ok(b.clone()))).unwrap();
            assert_eq!(wire, local.to_wire(), "{kind:?}");
            assert_eq!(farmed.prior_worth(&w).to_bits(), local.worth.to_bits());
            for k in frames {
                let (a, b) = (farmed.prior(&w, k), local.prior(k, 8, 6));
                assert_eq!(a.is_some(), b.is_some());
                if let (Some(a), Some(b)) = (a, b) {
                    let bits = |f: &sweep_film::FrameBuffer| f.px.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&a), bits(&b));
                }
            }
            if kind == IntegratorKind::Pmcer {
                assert!(local.worth > 0.0, "the diffuse box keeps its image");
            } else {
                assert!(!local.alpha.is_uniform(), "the specular scene learns an α table");
            }
        }
    }

    /// A part that does not fit its job is refused with a reason, never
    /// assembled: another frame's, truncated, a pixel short, a negative
    /// variance, a pilot of the wrong size; and parts out of order.
    #[test]
    fn a_part_that_does_not_fit_is_refused() {
        let w = world(sweep_scenegen::demos::cornell_caustics(), IntegratorKind::PmcerTime);
        let p = run_frame(&w, 3);
        assert!(FramePart::from_wire(&p.to_wire(), &w, 3).is_ok());
        let why = |q: &FramePart, k: u32| FramePart::from_wire(&q.to_wire(), &w, k).unwrap_err().to_string();
        assert!(why(&p, 2).contains("frame 3's"));
        let b = p.to_wire();
        assert!(FramePart::from_wire(&b[..b.len() - 9], &w, 3).is_err());
        let mut q = p.clone();
        q.variance.pop();
        assert!(why(&q, 3).contains("variances"));
        let mut q = p.clone();
        q.variance[5] = -1.0;
        assert!(why(&q, 3).contains("non-finite"));
        let mut q = p.clone();
        q.sum = f64::NAN;
        assert!(why(&q, 3).contains("non-finite"));
        let mut q = p.clone();
        q.pilot_n.push(1);
        q.pilot_sum.push(0.5);
        assert!(why(&q, 3).contains("pilot"));
        let mut q = p.clone();
        q.indirect = q.energy * 2.0 + 1.0;
        assert!(why(&q, 3).contains("indirect"));
        let mut q = p.clone();
        q.samples += 1;
        assert!(why(&q, 3).contains("samples"));
        let mut q = p.clone();
        q.image = vec![[0.0; 3]; 48];
        assert!(why(&q, 3).contains("image"));
        // Assembly checks the order and the count.
        let parts = [run_frame(&w, 2), p.clone(), run_frame(&w, 4)];
        let mut swapped = [&parts[1], &parts[0], &parts[2]].into_iter().map(|p| Ok(p.clone()));
        assert!(super::super::preprocess::assemble(&w, &mut swapped, true).unwrap_err().to_string().contains("frame 3"));
        let mut short = parts[..2].iter().map(|p| Ok(p.clone()));
        assert!(super::super::preprocess::assemble(&w, &mut short, true).unwrap_err().to_string().contains("before frame 4"));
    }
}
