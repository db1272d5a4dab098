//! The 16-spp path-traced preprocess (seed Table 1 caption; algorithm.md
//! §8.1): Ẽ, and per frame the variance-regeneration distribution γ_k and
//! the caustic ratio R_C2G^k.

use rayon::prelude::*;
use serde::Serialize;
use sweep_math::Rgb;
use sweep_sampling::{Distribution1D, Stream};

use super::seeds::SeedRecorder;
use crate::pt::{self, PathCounters};
use crate::world::World;

const TAG_PRE: u64 = 0x5052_4550;

#[derive(Clone, Debug, Serialize)]
pub struct FramePre {
    pub frame: u32,
    /// Mean seed energy (luminance of the 1-spp estimate) over the frame.
    pub mean_energy: f64,
    /// Sum over pixels of the sample variance of luminance (V_k).
    pub total_variance: f64,
    /// Fraction of recorded seed paths of the caustic class E D S+ (D|L).
    pub r_c2g: f64,
    #[serde(skip)]
    pub gamma: Distribution1D,
}

#[derive(Clone, Debug, Serialize)]
pub struct Preprocess {
    /// Ẽ: mean energy of a path-traced sample over all frames (one global scalar).
    pub e_tilde: f64,
    pub samples: u64,
    pub frames: Vec<FramePre>,
    pub seconds: f64,
}

impl Preprocess {
    pub fn frame(&self, k: u32) -> Option<&FramePre> {
        self.frames.iter().find(|f| f.frame == k)
    }
}

pub fn run(world: &World) -> Preprocess {
    let t = std::time::Instant::now();
    let s = &world.settings;
    let spp = s.pmcer.preprocess_spp.max(2);
    let mut frames = Vec::new();
    let (mut sum_e, mut n) = (0.0f64, 0u64);
    for k in s.frames() {
        let view = world.view(s.frame_window(k));
        let (t_open, _) = s.frame_window(k);
        let npx = (s.width * s.height) as usize;
        // Per pixel: (Σ lum, Σ lum², caustic seeds, all seeds).
        let per_px: Vec<(f64, f64, u64, u64)> = (0..npx)
            .into_par_iter()
            .map(|pi| {
                let (x, y) = ((pi as u32 % s.width) as f32, (pi as u32 / s.width) as f32);
                let mut acc = (0.0, 0.0, 0u64, 0u64);
                for i in 0..spp {
                    let mut rng = Stream::from_keys(&[s.seed, TAG_PRE, k as u64, pi as u64, i as u64]);
                    let u = [x + rng.next_f32(), y + rng.next_f32()];
                    let time = if s.shutter > 0.0 { t_open + s.shutter * rng.next_f32() } else { t_open };
                    let ray = world.camera.ray(u[0], u[1], time);
                    let mut rec = SeedRecorder::new(ray.o, u, time);
                    let l: Rgb = pt::trace(&view, ray, &mut rng, &mut PathCounters::default(), &mut rec);
                    let e = if l.is_valid_radiance() { l.luminance() as f64 } else { 0.0 };
                    acc.0 += e;
                    acc.1 += e * e;
                    for sd in &rec.seeds {
                        acc.3 += 1;
                        if sd.path.is_caustic() {
                            acc.2 += 1;
                        }
                    }
                }
                acc
            })
            .collect();
        let nn = spp as f64;
        let var: Vec<f64> =
            per_px.iter().map(|p| ((p.1 - p.0 * p.0 / nn) / (nn - 1.0)).max(0.0)).collect();
        let fsum: f64 = per_px.iter().map(|p| p.0).sum();
        let caus: u64 = per_px.iter().map(|p| p.2).sum();
        let seeds: u64 = per_px.iter().map(|p| p.3).sum();
        sum_e += fsum;
        n += npx as u64 * spp as u64;
        frames.push(FramePre {
            frame: k,
            mean_energy: fsum / (npx as f64 * nn),
            total_variance: var.iter().sum(),
            r_c2g: if seeds > 0 { caus as f64 / seeds as f64 } else { 0.0 },
            gamma: Distribution1D::new(&var),
        });
    }
    Preprocess { e_tilde: if n > 0 { sum_e / n as f64 } else { 0.0 }, samples: n, frames, seconds: t.elapsed().as_secs_f64() }
}
