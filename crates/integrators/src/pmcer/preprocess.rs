//! The path-traced preprocess (seed Table 1 caption: 16 spp; here 4 by
//! default, `PmcerSettings::preprocess_spp` says why; algorithm.md §8.1):
//! Ẽ, and per frame the variance-regeneration distribution γ_k and the
//! caustic ratio R_C2G^k; with `alpha = adaptive`, also the frozen α
//! table of the mixture (alpha.rs; algorithm.md §6 "strict"), learned from
//! one pilot proposal per preprocess sample.

use sweep_film::FrameBuffer;
use serde::{Deserialize, Serialize};
use sweep_sampling::Distribution1D;

use super::alpha::{self, AlphaSummary, AlphaTable, Pilot};
use super::preprocess_frame::{self as frame_part, Cost, FramePart};
use sweep_core::PrepareError;
use sweep_core::world::World;

/// What the preprocess measured of one frame.
#[derive(Clone, Debug, Serialize)]
pub struct FramePre {
    /// Which frame.
    pub frame: u32,
    /// Mean seed energy (luminance of the 1-spp estimate) over the frame.
    pub mean_energy: f64,
    /// Sum over pixels of the sample variance of luminance (V_k).
    pub total_variance: f64,
    /// Fraction of recorded seed paths of the caustic class E D S+ (D|L).
    pub r_c2g: f64,
    /// γ_k: where in the frame seeds are drawn (∝ per-pixel variance).
    #[serde(skip)]
    pub gamma: Distribution1D,
    /// Per-pixel sample variance of luminance (γ_k before normalising):
    /// what the coordinator ships to workers, who rebuild γ_k from it bit
    /// for bit. Not in `render.json`.
    #[serde(skip)]
    pub variance: Vec<f64>,
    /// The frame's path-traced estimate from the samples after the first
    /// of each pixel (RGB mean; empty unless `preprocess_in_image`, and in
    /// a preprocess installed from the wire: only its maker has it).
    #[serde(skip)]
    pub image: Vec<[f32; 3]>,
}

/// PMC-ER's prepared state: the job-wide measurements of the path-traced
/// preprocess and the frozen α table.
#[derive(Clone, Debug, Serialize)]
pub struct Preprocess {
    /// Ẽ: mean energy of a path-traced sample over all frames (one global scalar).
    pub e_tilde: f64,
    /// Samples the preprocess traced.
    pub samples: u64,
    /// Per-frame measurements.
    pub frames: Vec<FramePre>,
    /// Its wall time, seconds.
    pub seconds: f64,
    /// The frozen mixture weights (per frame × tile × kernel: too big for
    /// `render.json`; see [`Preprocess::alpha_summary`]).
    #[serde(skip)]
    pub alpha: AlphaTable,
    /// c: what the frames' `image`s are worth in iterations; 0 unless every
    /// frame has its image (`run` clears the images when c is 0, and a
    /// preprocess from the wire has neither).
    pub worth: f64,
    /// The share of the seeds' energy on indirect diffuse paths (no
    /// specular vertex, more than [Eye, Diffuse, Light]), over every frame:
    /// what `direct = auto` chooses by ([`Preprocess::direct_mode`]).
    pub indirect_share: f64,
}

/// `direct = auto` runs chains on indirect diffuse light (`separate`) when
/// at least this share of the energy travels on it, else only on paths
/// with a specular vertex (`non-specular`). Measured at equal time on six
/// scenes (docs/benchmarks.md §12): the basement, lit only by bounced
/// light (share 0.60), is 2.6× better with `separate`; room (0.30), cb1
/// (0.20), cb2 (0.18), cornell-caustics (0.15) and chess (0.09) are
/// better with `non-specular`. The threshold sits between the two groups.
pub const INDIRECT_SHARE_FOR_SEPARATE: f64 = 0.45;

impl Preprocess {
    /// c × the preprocess's estimate of frame `k` (the prior the merger
    /// adds once; `Integrator::prior`), or `None` without an image.
    pub fn prior(&self, k: u32, width: u32, height: u32) -> Option<FrameBuffer> {
        let f = self.frame(k)?;
        if self.worth == 0.0 || f.image.len() != (width * height) as usize {
            return None;
        }
        let mut b = FrameBuffer::new(width, height);
        for (i, c) in f.image.iter().enumerate() {
            b.add_f64(i, [c[0] as f64 * self.worth, c[1] as f64 * self.worth, c[2] as f64 * self.worth]);
        }
        Some(b)
    }

    /// Drop what only rendering needs — every frame's variances and γ_k,
    /// 20 bytes a pixel and frame — keeping what the merger and the report
    /// read (the images of the prior, the per-frame scalars, the α table).
    /// What a process keeps after serving the wire form it will not render with.
    pub fn without_pixels(mut self) -> Preprocess {
        for f in &mut self.frames {
            f.variance = Vec::new();
            f.gamma = Distribution1D::default();
        }
        self
    }

    /// The measurements of frame `k`.
    pub fn frame(&self, k: u32) -> Option<&FramePre> {
        self.frames.iter().find(|f| f.frame == k)
    }

    /// The direct mode the render runs with: `mode`, except that `auto`
    /// (which `World::new` leaves unresolved only on a scene with something
    /// specular) becomes `separate` when the preprocess found at least
    /// [`INDIRECT_SHARE_FOR_SEPARATE`] of the energy on indirect diffuse
    /// paths and `non-specular` otherwise. The preprocess's samples are
    /// its own streams, so the choice is independent of every iteration's
    /// estimate, each of which is unbiased under either mode.
    pub fn direct_mode(&self, mode: sweep_core::DirectMode) -> sweep_core::DirectMode {
        use sweep_core::DirectMode::{Auto, NonSpecular, Separate};
        match mode {
            Auto if self.indirect_share >= INDIRECT_SHARE_FOR_SEPARATE => Separate,
            Auto => NonSpecular,
            m => m,
        }
    }

    /// Mean α per kernel, pilot counts and acceptance: the part of the α
    /// table `render.json` shows.
    pub fn alpha_summary(&self) -> AlphaSummary {
        self.alpha.summary()
    }

    /// The compact form the coordinator serves to workers (postcard), so
    /// the preprocess runs once per job, not once per worker.
    pub fn to_wire(&self) -> Vec<u8> {
        let w = Wire {
            e_tilde: self.e_tilde,
            samples: self.samples,
            frames: self
                .frames
                .iter()
                .map(|f| FrameWire {
                    frame: f.frame,
                    mean_energy: f.mean_energy,
                    total_variance: f.total_variance,
                    r_c2g: f.r_c2g,
                    variance: f.variance.clone(),
                    alpha: f
                        .frame
                        .checked_sub(self.alpha.first_frame)
                        .and_then(|i| self.alpha.weights.get(i as usize))
                        .cloned()
                        .unwrap_or_default(),
                })
                .collect(),
            alpha_names: self.alpha.names.clone(),
            alpha_tile: self.alpha.tile,
            alpha_tiles: [self.alpha.tiles_x, self.alpha.tiles_y],
            alpha_first_frame: self.alpha.first_frame,
            alpha_pilot_n: self.alpha.pilot_n.clone(),
            alpha_pilot_sum: self.alpha.pilot_sum.clone(),
            indirect_share: self.indirect_share,
        };
        postcard::to_allocvec(&w).unwrap_or_default()
    }

    /// Decode what [`Preprocess::to_wire`] made and check it fits the
    /// settings (every frame once, one variance per pixel, finite values):
    /// a worker never renders with a preprocess of another job.
    pub fn from_wire(bytes: &[u8], s: &sweep_core::RenderSettings) -> Result<Preprocess, PrepareError> {
        let w: Wire = postcard::from_bytes(bytes).map_err(|e| PrepareError::Undecodable(format!("preprocess: {e}")))?;
        let npx = (s.width * s.height) as usize;
        if !(w.e_tilde.is_finite() && w.e_tilde >= 0.0) {
            return Err(PrepareError::Mismatch(format!("preprocess: E~ = {} is not a finite energy", w.e_tilde)));
        }
        if !(0.0..=1.0).contains(&w.indirect_share) {
            return Err(PrepareError::Mismatch(format!("preprocess: an indirect share of {}", w.indirect_share)));
        }
        let want: Vec<u32> = s.frames().collect();
        let got: Vec<u32> = w.frames.iter().map(|f| f.frame).collect();
        if want != got {
            return Err(PrepareError::Mismatch(format!("preprocess covers frames {got:?}, the job renders {want:?}")));
        }
        let mut frames = Vec::with_capacity(w.frames.len());
        // The α table: every frame's weights, or none (uniform).
        let with_alpha = w.frames.iter().filter(|f| !f.alpha.is_empty()).count();
        if with_alpha != 0 && with_alpha != w.frames.len() {
            return Err(PrepareError::Mismatch(format!("preprocess α table covers {with_alpha} of {} frames", w.frames.len())));
        }
        let mut table = AlphaTable {
            names: w.alpha_names,
            tile: w.alpha_tile,
            tiles_x: w.alpha_tiles[0],
            tiles_y: w.alpha_tiles[1],
            first_frame: w.alpha_first_frame,
            weights: Vec::new(),
            pilot_n: w.alpha_pilot_n,
            pilot_sum: w.alpha_pilot_sum,
            omit_ratio: false,
        };
        for f in w.frames {
            if f.variance.len() != npx {
                return Err(PrepareError::Mismatch(format!("preprocess frame {}: {} variances for {npx} pixels", f.frame, f.variance.len())));
            }
            let finite = [f.mean_energy, f.total_variance, f.r_c2g].iter().all(|v| v.is_finite() && *v >= 0.0)
                && f.variance.iter().all(|v| v.is_finite() && *v >= 0.0);
            if !finite {
                return Err(PrepareError::Mismatch(format!("preprocess frame {}: negative or non-finite values", f.frame)));
            }
            if with_alpha != 0 {
                table.weights.push(f.alpha);
            }
            frames.push(FramePre {
                frame: f.frame,
                mean_energy: f.mean_energy,
                total_variance: f.total_variance,
                r_c2g: f.r_c2g,
                gamma: Distribution1D::new(&f.variance),
                variance: f.variance,
                image: Vec::new(),
            });
        }
        table.validate(s.width, s.height, s.first_frame, frames.len())?;
        // The seconds stay where the preprocess ran: the wire form is a pure
        // function of (scene, settings, seed), so its digest is too.
        Ok(Preprocess { e_tilde: w.e_tilde, samples: w.samples, frames, seconds: 0.0, alpha: table, worth: 0.0, indirect_share: w.indirect_share })
    }
}

#[derive(Serialize, Deserialize)]
struct FrameWire {
    frame: u32,
    mean_energy: f64,
    total_variance: f64,
    r_c2g: f64,
    variance: Vec<f64>,
    /// α weights of the frame (tiles × kernels), empty when uniform.
    alpha: Vec<f32>,
}

#[derive(Serialize, Deserialize)]
struct Wire {
    e_tilde: f64,
    samples: u64,
    frames: Vec<FrameWire>,
    alpha_names: Vec<String>,
    alpha_tile: u32,
    alpha_tiles: [u32; 2],
    alpha_first_frame: u32,
    alpha_pilot_n: Vec<u64>,
    alpha_pilot_sum: Vec<f64>,
    indirect_share: f64,
}

/// c, the worth of the preprocess's image in iterations: its rays per
/// pixel and frame over an iteration's, both estimated from the first
/// sample of every pixel only, which the image leaves out. So c is
/// independent of the image (samples 1…) and of the iterations (their
/// own streams): E[(ΣM + c·P)/(n + c)] = I exactly, for any c
/// (docs/method.md "The preprocess in the image"). Weighting by cost is
/// what minimises the variance when both estimates have the same
/// efficiency (error × time); it is not tuned to either.
///
/// An iteration's rays per position: the trace, plus E/Ẽ chains of
/// N_equal steps for every seed that runs chains, a step costing the
/// pilot's rays per proposal (or a trace's, without a pilot).
///
/// Only where the scene has no specular surface (effect analysis): there
/// the preprocess's samples are the path tracer's and as good per ray as
/// an iteration's. With glass or mirrors its 15 unstratified samples per
/// pixel carry the path tracer's caustic fireflies, and weighted by cost
/// they raised the error of a 6-iteration cornell-caustics render by 9%
/// (docs/benchmarks.md §11), so they stay out of the image there.
pub(crate) fn in_image(world: &World) -> bool {
    world.settings.pmcer.preprocess_in_image && !world.effects.specular.enabled
}

fn worth(world: &World, spp: u32, e_tilde: f64, c: &Cost, npx_frames: f64) -> f64 {
    let s = &world.settings;
    if !in_image(world) || spp < 2 || c.n == 0 || !(e_tilde > 0.0) {
        return 0.0;
    }
    let p = &s.pmcer;
    let n = c.n as f64;
    let trace = c.trace_rays as f64 / n;
    let step = if c.pilot_n > 0 { c.pilot_rays as f64 / c.pilot_n as f64 } else { trace };
    let chains = c.chain_energy / (e_tilde * n);
    let position = trace + chains * p.n_equal.max(1) as f64 * step;
    // Positions per pixel and frame per iteration: stratified, variance
    // (shared over the animation), the caustic pool's extras and the
    // direct-only ones (about a trace each at most).
    let positions = p.n_uniform as f64 + p.n_variance as f64 / npx_frames;
    let extras = (p.s_caustics as f64 * positions).max(0.0) + p.direct_samples as f64;
    let iteration = positions * position + extras * trace;
    let pre = (spp - 1) as f64 * trace;
    if iteration > 0.0 && pre.is_finite() { pre / iteration } else { 0.0 }
}

/// Whether any seed can run a chain: not when the direct mode deposits
/// every path without a specular vertex and the scene has no specular
/// surface (effect analysis) — then every seed path is of that class.
pub(crate) fn chains_possible(world: &World) -> bool {
    use sweep_core::DirectMode::{Caustics, NonSpecular};
    !(matches!(world.settings.pmcer.direct, NonSpecular | Caustics) && !world.effects.specular.enabled)
}

/// Run the preprocess over the job's frames (deterministic: its streams
/// derive from the seed only), frame by frame on this process's threads:
/// the same function as the farmed preprocess, whose parts are
/// [`frame_part::run_frame`]'s too.
pub fn run(world: &World) -> Preprocess {
    let t = std::time::Instant::now();
    let mut parts = world.settings.frames().map(|k| Ok(frame_part::run_frame(world, k)));
    let mut p = assemble(world, &mut parts, true).expect("the local parts fit their own job");
    p.seconds = t.elapsed().as_secs_f64();
    p
}

/// The preprocess from its frames' parts, which `parts` yields in frame
/// order (each already checked by [`FramePart::from_wire`] when it came
/// from a worker): Ẽ, the per-frame γ_k and R_C2G^k, the α table learned
/// from every frame's pilot, and the worth c of the images. Sums over
/// frames are taken in frame order, so the result is a function of the
/// parts alone. `seconds` is the parts' own seconds, summed.
///
/// `for_rendering`: build each frame's γ_k. The process that assembles a
/// farmed preprocess does not render (it serves the wire form, which holds
/// the variances, not γ), so it leaves γ out: at 1280×720 × 48 frames that
/// is 12 bytes a pixel and frame, 0.5 GB of the coordinator's memory.
pub fn assemble(world: &World, parts: &mut dyn Iterator<Item = Result<FramePart, PrepareError>>, for_rendering: bool) -> Result<Preprocess, PrepareError> {
    let s = &world.settings;
    let spp = frame_part::spp(world);
    let ks = super::kernels(world);
    let nk = ks.len();
    let pilot = frame_part::has_pilot(world);
    let tile = alpha::TILE_PX;
    let tiles_x = alpha::tiles(s.width, tile);
    let mut frames = Vec::new();
    let mut pilots = Vec::new();
    let (mut sum_e, mut n, mut seconds) = (0.0f64, 0u64, 0.0f64);
    let (mut energy, mut indirect) = (0.0f64, 0.0f64);
    let mut cost = Cost::default();
    let mut want = s.frames();
    for part in parts {
        let part = part?;
        let k = want.next().ok_or_else(|| PrepareError::Mismatch(format!("a preprocess part of frame {} beyond the job's frames", part.frame)))?;
        if part.frame != k {
            return Err(PrepareError::Mismatch(format!("preprocess part of frame {} where frame {k}'s belongs", part.frame)));
        }
        if pilot {
            pilots.push(Pilot { n: part.pilot_n, sum: part.pilot_sum });
        }
        cost.add(&part.cost);
        sum_e += part.sum;
        energy += part.energy;
        indirect += part.indirect;
        n += part.samples;
        seconds += part.seconds;
        let npx = part.variance.len() as f64;
        frames.push(FramePre {
            frame: k,
            mean_energy: part.sum / (npx * spp as f64),
            total_variance: part.variance.iter().sum(),
            r_c2g: if part.seeds > 0 { part.caustic as f64 / part.seeds as f64 } else { 0.0 },
            gamma: if for_rendering { Distribution1D::new(&part.variance) } else { Distribution1D::default() },
            variance: part.variance,
            image: part.image,
        });
    }
    if let Some(k) = want.next() {
        return Err(PrepareError::Mismatch(format!("the preprocess parts end before frame {k}")));
    }
    let names: Vec<String> = ks.iter().map(|k| k.name()).collect();
    let alpha = if pilot {
        AlphaTable::learn(names, tile, s.width, s.height, s.first_frame, &pilots)
    } else {
        AlphaTable { tile, tiles_x, tiles_y: alpha::tiles(s.height, tile), first_frame: s.first_frame, pilot_n: vec![0; nk], pilot_sum: vec![0.0; nk], names, ..AlphaTable::default() }
    };
    // Ẽ = κ × the mean sample energy (`pmcer.chain_energy`, κ = 1 the
    // paper's): set here, once, so the tasks, the wire form, the worth c
    // and render.json all see the same constant.
    let e_tilde = if n > 0 { s.pmcer.chain_energy as f64 * sum_e / n as f64 } else { 0.0 };
    let npx_frames = (s.width as f64 * s.height as f64 * frames.len() as f64).max(1.0);
    let worth = worth(world, spp, e_tilde, &cost, npx_frames);
    if worth == 0.0 {
        for f in &mut frames {
            f.image = Vec::new();
        }
    }
    let indirect_share = if energy > 0.0 { (indirect / energy).clamp(0.0, 1.0) } else { 0.0 };
    Ok(Preprocess { e_tilde, samples: n, frames, seconds, alpha, worth, indirect_share })
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_core::{IntegratorKind, RenderSettings};
    use std::sync::Arc;

    fn world() -> World {
        let scene = Arc::new(sweep_scenegen::demos::cornell_caustics());
        let s = RenderSettings {
            integrator: IntegratorKind::Pmcer,
            width: 8,
            height: 8,
            first_frame: 0,
            end_frame: 2,
            ..RenderSettings::default()
        };
        World::new(scene, s)
    }

    /// A served preprocess is the local one bit for bit, γ included, so a
    /// worker that fetched it renders exactly what one that computed it would.
    #[test]
    fn wire_round_trip_is_exact_and_checked() {
        let w = world();
        let p = run(&w);
        let bytes = p.to_wire();
        let q = Preprocess::from_wire(&bytes, &w.settings).unwrap();
        assert_eq!(p.e_tilde.to_bits(), q.e_tilde.to_bits());
        // The share `auto` decides by travels too (workers decide the same),
        // and an impossible one is refused.
        assert!(p.indirect_share > 0.0 && p.indirect_share < 1.0, "{}", p.indirect_share);
        assert_eq!(p.indirect_share.to_bits(), q.indirect_share.to_bits());
        for v in [1.5, -0.1, f64::NAN] {
            let bad = Preprocess { indirect_share: v, ..p.clone() };
            assert!(Preprocess::from_wire(&bad.to_wire(), &w.settings).unwrap_err().to_string().contains("indirect share"), "{v}");
        }
        assert_eq!(p.frames.len(), q.frames.len());
        for (a, b) in p.frames.iter().zip(&q.frames) {
            assert_eq!(a.variance, b.variance);
            for u in [0.0f32, 0.1, 0.5, 0.77, 0.999] {
                assert_eq!(a.gamma.sample(u), b.gamma.sample(u));
            }
        }
        // The α table too, bit for bit (and it is a real one here).
        assert!(!p.alpha.is_uniform());
        assert_eq!(p.alpha.names, q.alpha.names);
        assert_eq!((p.alpha.tile, p.alpha.tiles_x, p.alpha.tiles_y, p.alpha.first_frame), (q.alpha.tile, q.alpha.tiles_x, q.alpha.tiles_y, q.alpha.first_frame));
        let bits = |t: &AlphaTable| t.weights.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&p.alpha), bits(&q.alpha));
        assert_eq!(p.alpha.pilot_n, q.alpha.pilot_n);
        assert_eq!(p.alpha.pilot_sum.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), q.alpha.pilot_sum.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        assert_eq!(p.alpha_summary(), q.alpha_summary());
        // A broken α table is refused with a reason.
        let mut bad = p.clone();
        bad.alpha.weights[0][0] = -1.0;
        assert!(Preprocess::from_wire(&bad.to_wire(), &w.settings).unwrap_err().to_string().contains("α"));
        let mut bad = p.clone();
        bad.alpha.weights[1].pop();
        assert!(Preprocess::from_wire(&bad.to_wire(), &w.settings).unwrap_err().to_string().contains("α"));
        let mut bad = p.clone();
        bad.alpha.weights[1].clear();
        assert!(Preprocess::from_wire(&bad.to_wire(), &w.settings).unwrap_err().to_string().contains("α"));
        // Another job's settings, truncated bytes: refused with a reason.
        let mut other = w.settings.clone();
        other.end_frame = 3;
        assert!(Preprocess::from_wire(&bytes, &other).unwrap_err().to_string().contains("frames"));
        other = w.settings.clone();
        other.width = 16;
        assert!(Preprocess::from_wire(&bytes, &other).unwrap_err().to_string().contains("pixels"));
        assert!(Preprocess::from_wire(&bytes[..bytes.len() / 2], &w.settings).is_err());
    }
}
