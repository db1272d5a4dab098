//! Unidirectional path tracing with next-event estimation on area lights,
//! combined with BSDF sampling by the power heuristic (Veach 1997 §9.2),
//! and on delta lights (weight 1: BSDF sampling cannot hit them), and
//! Russian roulette after `rr_depth` bounces (Mitsuba's rr_depth).
//!
//! Also the seed sampler of PMC-ER: `radiance` is the estimate L(X) whose
//! luminance is the seed energy E(X) (algorithm.md §2).

use rayon::prelude::*;
use std::time::Instant;
use sweep_film::FrameBuffer;
use sweep_math::{Ray, Rgb};
use sweep_sampling::padded_sobol::Slot;
use sweep_sampling::{PathSampler, PixelNets, Stream, mis::power_heuristic};
use sweep_shading::{Bsdf, Sampled, bsdf::Mode, lights::emitted};

use sweep_core::SamplerKind;
use sweep_core::path::{Vertex, VertexKind};
use sweep_core::task::{TaskKey, TaskResult, TaskStats};
use sweep_core::world::{WindowView, World};

/// Stream tags, so the streams of different purposes never coincide.
const TAG_PIXEL: u64 = 0x5058_4c00;
const TAG_SAMPLE: u64 = 0x534d_504c;

/// Shadow rays stop this fraction short of their target (pbrt's ShadowEpsilon):
/// relative to the segment, so it is scale-free.
const SHADOW_EPS: f32 = 1e-4;

pub use sweep_core::task::PathCounters;

/// Observes the individual light paths a path-traced sample is made of.
/// Each event's `contrib` is that path's MIS-weighted contribution
/// w·f/p, so the contributions of one sample sum to its estimate and each
/// path can seed Markov chains with energy E = lum(contrib): Σ_t w_t = 1
/// keeps the weighted seeds unbiased for f (algorithm.md §3.2 (a)).
pub trait Recorder {
    /// The path ends on the emitter at `v` (hit by a scattered ray).
    fn emitter_hit(&mut self, _v: &Vertex, _contrib: Rgb) {}
    /// Next-event estimation from diffuse vertex `v` to light vertex `light`.
    fn nee(&mut self, _v: &Vertex, _light: &Vertex, _contrib: Rgb) {}
    /// The path continues through `v` (with its kind and lobe).
    fn scattered(&mut self, _v: Vertex) {}
    /// Nothing further of this path matters to the recorder: the trace
    /// stops (a primary-sample-space chain evaluating one technique of
    /// depth d needs no ray beyond it, pss/mod.rs).
    #[inline]
    fn done(&self) -> bool {
        false
    }
    /// Whether next-event estimation at this vertex matters to the
    /// recorder (no shadow ray otherwise; its random numbers are skipped).
    #[inline]
    fn wants_nee(&self) -> bool {
        true
    }
}

/// Plain path tracing records nothing.
pub struct NoRecord;
impl Recorder for NoRecord {}

/// Radiance arriving along `ray` (one path-traced estimate).
pub fn radiance(view: &WindowView<'_>, ray: Ray, rng: &mut impl PathSampler, c: &mut PathCounters) -> Rgb {
    trace(view, ray, rng, c, &mut NoRecord)
}

/// Path tracing with a recorder (monomorphised: `NoRecord` costs nothing).
///
/// Random numbers per bounce, in this order: light choice and position (3,
/// skipped at a delta vertex), BSDF lobe and direction (3), roulette (1,
/// from `rr_depth` on; skipped when the path carries everything) — the
/// fixed layout primary-sample-space chains rely on (sampling/sampler.rs).
pub fn trace<R: Recorder, S: PathSampler>(view: &WindowView<'_>, ray: Ray, rng: &mut S, c: &mut PathCounters, rec: &mut R) -> Rgb {
    let world = view.world;
    let scene = &*world.scene;
    let s = &world.settings;
    let mut l = Rgb::BLACK;
    let mut beta = Rgb::WHITE;
    let mut ray = ray;
    let mut specular_bounce = true;
    let mut prev_pdf = 0.0f32;
    let mut prev_p = ray.o;
    // Product of η² over the refractions so far (see the roulette below).
    let mut eta2 = 1.0f32;
    // Vertices 1..=max_depth: the last one only adds what it emits, with no
    // light sampling (whose MIS weight assumes a BSDF continuation) and no
    // further bounce — so a path of exactly max_depth bounces is complete.
    for depth in 0..=s.max_depth {
        c.rays += 1;
        let Some((hit, sp)) = view.intersect(&ray) else { break };
        let mat = scene.material_of(hit.instance);
        let wo = -ray.d;
        if mat.is_emissive() {
            let le = emitted(scene.emission_at(sp.instance, sp.prim, sp.b1, sp.b2), mat.double_sided, sp.ng, wo);
            if !le.is_black() {
                let contrib = if specular_bounce {
                    beta * le
                } else {
                    // MIS weight of BSDF sampling against light sampling, both
                    // as solid-angle densities at the previous vertex.
                    let d2 = (sp.p - prev_p).length_squared();
                    let cos_l = sp.ng.dot(wo).abs();
                    let pdf_light = world.lights.pmf(hit.instance, hit.prim) / sp.tri_area * d2 / cos_l;
                    beta * le * power_heuristic(prev_pdf, pdf_light)
                };
                l += contrib;
                rec.emitter_hit(&Vertex::on_surface(VertexKind::Light, &sp), contrib);
            }
        }
        if depth == s.max_depth || rec.done() {
            break;
        }
        let bsdf = Bsdf::new(&scene.material_at(sp.instance, sp.prim, sp.b1, sp.b2), sp.ns, sp.ng);
        if bsdf.is_delta() || !rec.wants_nee() {
            rng.skip(3);
        } else {
            let picked = world.lights.sample(scene, rng.next_f32(), rng.next_2d(), ray.time, sp.p);
            if let Some(Sampled::Delta(ds)) = &picked {
                // A delta light: no MIS partner (no BSDF ray hits it), so
                // weight 1; f·cos·I/d² (E for a directional light) / pmf.
                let f = bsdf.eval_cos(wo, ds.wi);
                if !ds.li.is_black() && !f.is_black() && ds.pmf > 0.0 {
                    let o = sp.spawn_origin(ds.wi);
                    c.rays += 1;
                    let shadow = if ds.dist.is_finite() {
                        Ray::segment(o, ds.p - o, 1.0 - SHADOW_EPS, ray.time)
                    } else {
                        Ray::new(o, ds.wi, ray.time)
                    };
                    if !view.occluded(&shadow) {
                        let contrib = beta * f * ds.li / ds.pmf;
                        l += contrib;
                        let lv = Vertex::delta_light(ds.light, ds.p);
                        rec.nee(&Vertex::on_surface(VertexKind::Diffuse, &sp), &lv, contrib);
                    }
                }
            }
            if let Some(Sampled::Area(ls)) = picked {
                let to = ls.p - sp.p;
                let d2 = to.length_squared();
                if d2 > 0.0 {
                    let wi = to / d2.sqrt();
                    let le = ls.radiance_toward(-wi);
                    let f = bsdf.eval_cos(wo, wi);
                    let cos_l = ls.n.dot(wi).abs();
                    if !le.is_black() && !f.is_black() && cos_l > 0.0 {
                        let pdf_dir = ls.pdf_area * d2 / cos_l;
                        let o = sp.spawn_origin(wi);
                        let target = sweep_math::float::offset_ray_origin(ls.p, ls.p_err, ls.n, o - ls.p);
                        c.rays += 1;
                        let shadow = Ray::segment(o, target - o, 1.0 - SHADOW_EPS, ray.time);
                        if !view.occluded(&shadow) {
                            let w = power_heuristic(pdf_dir, bsdf.pdf(wo, wi));
                            let contrib = beta * f * le * (w / pdf_dir);
                            l += contrib;
                            let lv = Vertex::area_light(&ls);
                            rec.nee(&Vertex::on_surface(VertexKind::Diffuse, &sp), &lv, contrib);
                        }
                    }
                }
            }
        }
        if rec.done() {
            break;
        }
        let Some(bs) = bsdf.sample(wo, rng.next_f32(), rng.next_2d(), Mode::Radiance) else { break };
        let kind = if bs.delta { VertexKind::Specular(bs.lobe) } else { VertexKind::Diffuse };
        rec.scattered(Vertex::on_surface(kind, &sp));
        beta *= bs.weight;
        specular_bounce = bs.delta;
        prev_pdf = bs.pdf;
        prev_p = sp.p;
        if beta.is_black() {
            break;
        }
        eta2 *= bs.eta * bs.eta;
        if depth + 1 >= s.rr_depth {
            // What the path carries is β with the 1/η² of its refractions
            // undone (pbrt-v4's etaScale, Mitsuba 3's throughput·η²): inside
            // glass β alone reads 1/η² of it. Only a path carrying less than
            // 1 is rolled, surviving with that probability and reweighted —
            // unbiased, and a path that carries everything is never killed.
            let q = beta.max_component() * eta2;
            if q < 1.0 {
                if rng.next_f32() >= q {
                    break;
                }
                beta = beta / q;
            } else {
                rng.skip(1);
            }
        }
        ray = Ray::new(sp.spawn_origin(bs.wi), bs.wi, ray.time);
    }
    l
}

/// A random permutation of 0..n (Fisher–Yates) for Latin-hypercube strata.
fn permutation(n: u32, rng: &mut Stream) -> Vec<u32> {
    let mut p: Vec<u32> = (0..n).collect();
    for i in (1..n as usize).rev() {
        let j = rng.next_below(i as u32 + 1) as usize;
        p.swap(i, j);
    }
    p
}

/// How a path-traced sample reads its numbers (`render_pixel`, `trace`):
/// the pixel position (2) and the shutter time (1), then per bounce the
/// light choice (1), the light position (2), the lobe (1), the direction
/// (2) and, from bounce `rr_depth` on, roulette (1). Padded Sobol sampling
/// stratifies each 2D decision jointly; of the 1D ones, the time and the
/// first bounce's light and lobe choices (many lights; glass seen from the
/// eye) are stratified and the later ones drawn independently, which is
/// cheaper and loses little (docs/benchmarks.md §14).
/// At a zero shutter the time is not drawn from (`Timeline::sample_time`),
/// so it takes no stratum.
pub fn layout(rr_depth: u32, shutter: bool) -> impl Iterator<Item = Slot> {
    let camera = [Slot::Two, if shutter { Slot::One } else { Slot::Free }].into_iter();
    let bounces = (0u32..).flat_map(move |depth| {
        let choice = if depth == 0 { Slot::One } else { Slot::Free };
        let rr = (depth + 1 >= rr_depth).then_some(Slot::Free);
        [choice, Slot::Two, choice, Slot::Two].into_iter().chain(rr)
    });
    camera.chain(bounces)
}

/// One pixel's `spp` samples for `key`, each sample's numbers a stream keyed
/// by (seed, frame, pixel, global sample index) — thread count never
/// matters — and stratified across the pixel's samples by the settings'
/// sampler: padded Sobol nets (sweep_sampling::padded_sobol) for the
/// camera and the first bounces, or Latin-hypercube strata over the pixel
/// area and the shutter.
fn render_pixel(view: &WindowView<'_>, key: TaskKey, x: u32, y: u32, st: &mut TaskStats) -> [f64; 3] {
    let world = view.world;
    let s = &world.settings;
    let pixel = (y * s.width + x) as u64;
    let n = s.spp;
    let first = key.iteration as u64 * n as u64;
    let timeline = s.timeline();
    let mut sum = [0.0f64; 3];
    let mut c = PathCounters::default();
    let mut add = |l: Rgb, st: &mut TaskStats| {
        if l.is_valid_radiance() {
            sum[0] += l.r as f64;
            sum[1] += l.g as f64;
            sum[2] += l.b as f64;
        } else {
            st.non_finite += 1;
        }
    };
    // Keyed like the strata: by the frame, or with frame-coherent seeds by
    // one value for every frame; the sample's own stream (keyed by the
    // frame, or by the block of frames that shares this sample's numbers,
    // settings.coherent_frames) supplies the jitter inside each stratum.
    let strata_keys = [s.seed, TAG_PIXEL, s.task_stream_frame(key.frame), key.iteration as u64, pixel];
    match s.sampler {
        SamplerKind::Sobol => {
            let nets = PixelNets::new(&strata_keys, n, layout(s.rr_depth, timeline.has_shutter()));
            for i in 0..n {
                let sf = s.stream_frame(key.frame, first + i as u64);
                let mut rng = nets.sampler(i, Stream::from_keys(&[s.seed, TAG_SAMPLE, sf, pixel, first + i as u64]));
                let [fx, fy] = rng.next_2d();
                // Drawn at a zero shutter too, so the bounces' dimensions
                // do not depend on it.
                let u = rng.next_f32();
                let time = timeline.sample_time(key.frame, || u);
                let ray = world.camera.ray(x as f32 + fx, y as f32 + fy, time);
                add(radiance(view, ray, &mut rng, &mut c), st);
            }
        }
        SamplerKind::Lhs => {
            let mut prng = Stream::from_keys(&strata_keys);
            let py = permutation(n, &mut prng);
            let pt = permutation(n, &mut prng);
            for i in 0..n {
                let sf = s.stream_frame(key.frame, first + i as u64);
                let mut rng = Stream::from_keys(&[s.seed, TAG_SAMPLE, sf, pixel, first + i as u64]);
                let fx = (i as f32 + rng.next_f32()) / n as f32;
                let fy = (py[i as usize] as f32 + rng.next_f32()) / n as f32;
                let time = timeline.sample_time_stratified(key.frame, pt[i as usize], n, || rng.next_f32());
                let ray = world.camera.ray(x as f32 + fx, y as f32 + fy, time);
                add(radiance(view, ray, &mut rng, &mut c), st);
            }
        }
    }
    st.samples += n as u64;
    st.rays += c.rays;
    sum.map(|v| v / n as f64)
}

/// One PT task: frame `key.frame` at `spp` samples per pixel, all threads.
pub fn run_task(world: &World, key: TaskKey) -> TaskResult {
    let t = Instant::now();
    let s = &world.settings;
    let view = world.frame_view(key.frame);
    let mut buffer = FrameBuffer::new(s.width, s.height);
    let w = s.width as usize;
    let stats: TaskStats = buffer
        .px
        .par_chunks_mut(w)
        .enumerate()
        .map(|(y, row)| {
            let mut st = TaskStats::default();
            for (x, px) in row.iter_mut().enumerate() {
                *px = render_pixel(&view, key, x as u32, y as u32, &mut st);
            }
            st
        })
        .reduce(TaskStats::default, |mut a, b| {
            a.add(&b);
            a
        });
    let mut stats = stats;
    stats.seconds = t.elapsed().as_secs_f64();
    TaskResult { key, buffer, stats, counters: Default::default(), others: Vec::new(), records: Vec::new() }
}


/// The path tracer behind the integrator interface: no prepared state, one
/// frame at `spp` samples per pixel per task.
pub struct PathTracer;

impl sweep_core::Integrator for PathTracer {
    fn name(&self) -> &'static str {
        "pt"
    }
    fn work_per_pixel(&self, settings: &sweep_core::RenderSettings) -> String {
        format!("{} spp", settings.spp)
    }
    fn run_task(&self, world: &World, key: TaskKey) -> TaskResult {
        run_task(world, key)
    }
}
