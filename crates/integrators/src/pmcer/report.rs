//! What PMC-ER tells `render.json`: the preprocess estimates, the kernels
//! the scene called for and why, acceptance per perturbation and radius,
//! rejections by cause, population statistics. Chain statistics travel
//! between worker and coordinator as the interface's named counters
//! ([`ChainStats::to_counters`]) and are read back here.

use serde_json::json;
use sweep_core::{AlphaMode, Counters, IntegratorKind, World};

use super::{ChainStats, Preprocess, kernels};
use crate::perturb::Reject;

const PROPOSED: &str = "proposed/";
const ACCEPTANCE_SUM: &str = "acceptance_sum/";
const ACCEPTED: &str = "accepted/";
const REJECTED: &str = "rejected/";

fn reject_name(r: Reject) -> String {
    serde_json::to_value(r).ok().and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_else(|| format!("{r:?}"))
}

impl ChainStats {
    /// The statistics as named sums (the interface's counters).
    pub fn to_counters(&self) -> Counters {
        let mut c = Counters::new();
        c.insert("seeds".into(), self.seeds as f64);
        c.insert("chains".into(), self.chains as f64);
        c.insert("steps".into(), self.steps as f64);
        c.insert("frozen_steps".into(), self.frozen_steps as f64);
        c.insert("deposited".into(), self.deposited);
        c.insert("seed_energy".into(), self.seed_energy);
        c.insert("caustic_pool_positions".into(), self.caustic_pool_positions as f64);
        c.insert("caustic_pool_seeds".into(), self.caustic_pool_seeds as f64);
        c.insert("direct_seeds".into(), self.direct_seeds as f64);
        c.insert("direct_energy".into(), self.direct_energy);
        c.insert("capped_seeds".into(), self.capped_seeds as f64);
        c.insert("chains_over_cap".into(), self.chains_over_cap as f64);
        c.insert("direct_positions".into(), self.direct_positions as f64);
        if self.light_paths > 0 {
            // Only when light-traced caustics ran: results of every other
            // render keep their counters as before.
            c.insert("light_paths".into(), self.light_paths as f64);
            c.insert("light_seeds".into(), self.light_seeds as f64);
            c.insert("light_replaced".into(), self.light_replaced as f64);
        }
        for (k, v) in &self.proposed {
            c.insert(format!("{PROPOSED}{k}"), *v as f64);
        }
        for (k, v) in &self.acceptance_sum {
            c.insert(format!("{ACCEPTANCE_SUM}{k}"), *v);
        }
        for (k, v) in &self.accepted {
            c.insert(format!("{ACCEPTED}{k}"), *v as f64);
        }
        for (k, v) in &self.rejected {
            c.insert(format!("{REJECTED}{}", reject_name(*k)), *v as f64);
        }
        c
    }

    /// Read back what [`ChainStats::to_counters`] wrote (unknown keys are
    /// ignored: counters of another version never break a report).
    pub fn from_counters(c: &Counters) -> ChainStats {
        let mut s = ChainStats::default();
        let get = |k: &str| c.get(k).copied().unwrap_or(0.0);
        s.seeds = get("seeds") as u64;
        s.chains = get("chains") as u64;
        s.steps = get("steps") as u64;
        s.frozen_steps = get("frozen_steps") as u64;
        s.deposited = get("deposited");
        s.seed_energy = get("seed_energy");
        s.caustic_pool_positions = get("caustic_pool_positions") as u64;
        s.caustic_pool_seeds = get("caustic_pool_seeds") as u64;
        s.direct_seeds = get("direct_seeds") as u64;
        s.direct_energy = get("direct_energy");
        s.capped_seeds = get("capped_seeds") as u64;
        s.chains_over_cap = get("chains_over_cap") as u64;
        s.direct_positions = get("direct_positions") as u64;
        s.light_paths = get("light_paths") as u64;
        s.light_seeds = get("light_seeds") as u64;
        s.light_replaced = get("light_replaced") as u64;
        for (k, v) in c {
            if let Some(n) = k.strip_prefix(PROPOSED) {
                s.proposed.insert(n.to_owned(), *v as u64);
            } else if let Some(n) = k.strip_prefix(ACCEPTANCE_SUM) {
                s.acceptance_sum.insert(n.to_owned(), *v);
            } else if let Some(n) = k.strip_prefix(ACCEPTED) {
                s.accepted.insert(n.to_owned(), *v as u64);
            } else if let Some(n) = k.strip_prefix(REJECTED) {
                if let Ok(r) = serde_json::from_value::<Reject>(json!(n)) {
                    s.rejected.insert(r, *v as u64);
                }
            }
        }
        s
    }
}

/// PMC-ER's section of `render.json`.
pub fn section(world: &World, pre: &Preprocess, totals: &Counters) -> serde_json::Value {
    let all = ChainStats::from_counters(totals);
    let acceptance: serde_json::Map<String, serde_json::Value> = all
        .proposed
        .iter()
        .map(|(k, &n)| (k.clone(), json!(all.acceptance_sum.get(k).copied().unwrap_or(0.0) / n.max(1) as f64)))
        .collect();
    let kernels: Vec<String> = kernels(world).iter().map(|k| k.name()).chain(super::pss_kernels(world).iter().map(|k| k.name())).collect();
    let caustic_reason = if !world.settings.pmcer.caustic {
        "disabled in the settings".to_string()
    } else if world.effects.specular.enabled {
        format!("used: {}", world.effects.specular.reason)
    } else {
        format!("not used: {}", world.effects.specular.reason)
    };
    let fx = &world.effects;
    let time_branch = if world.settings.integrator != IntegratorKind::PmcerTime {
        "not used: frame-by-frame integrator".to_string()
    } else if world.settings.frames().len() < 2 {
        "not used: a single frame is rendered, so pmcer-time is exactly pmcer".to_string()
    } else if !fx.object_motion.enabled && !fx.camera_motion.enabled && !fx.light_motion.enabled {
        "shift only: nothing moves, so a time move re-deposits the same path in another frame (a = 1) with no transforms or re-tracing".to_string()
    } else {
        format!(
            "full: rigid transforms and backward re-tracing of specular runs ({}; {}; {}){}",
            fx.object_motion.reason,
            fx.camera_motion.reason,
            fx.light_motion.reason,
            if fx.nonrigid_scale.enabled { "; animated scale: area Jacobians applied" } else { "" }
        )
    };
    let p = &world.settings.pmcer;
    let mixture = match p.alpha {
        _ if p.kernels == sweep_core::KernelSpace::Pss => "uniform over the primary-sample-space kernels (state-independent; every kernel applies to every path, algorithm.md §15.1)",
        AlphaMode::Adaptive => "adaptive: α_h per (frame, 32-px tile, kernel), learned in the preprocess from pilot proposals and frozen for the render; the acceptance includes α_h(Y')/α_h(Y) (algorithm.md §5, §6 strict)",
        AlphaMode::Uniform => "uniform over the perturbations that apply to the path's class (state-independent within a class, which every perturbation preserves)",
    };
    let frames_with_caustics = pre.frames.iter().filter(|f| f.r_c2g > 0.0).count();
    let light = super::light_caustics::path_count(world);
    let light_caustics = if light > 0 {
        format!(
            "used: {light} light paths per task (λ = {} per pixel position); their E D S+ L connections to the eye, through mirrors and smooth glass, are the seeds of that class in place of the path tracer's (algorithm.md §8.3 (b), docs/method.md)",
            p.light_caustics
        )
    } else if !(p.light_caustics > 0.0) {
        "not used: --light-caustics is 0".to_string()
    } else if p.kernels == sweep_core::KernelSpace::Pss {
        "not used: primary-sample-space chains start from the path tracer's numbers".to_string()
    } else {
        "not used: the scene has no mirror or smooth glass, or no area light".to_string()
    };
    let caustic_pool = if light > 0 && p.s_caustics > 0.0 {
        "not used: the light-traced caustics replace the path-traced caustic seeds it would add to".to_string()
    } else if !(p.s_caustics > 0.0) {
        "not used: --s-caustics is 0".to_string()
    } else if !world.effects.specular.enabled {
        format!("not used: {}", world.effects.specular.reason)
    } else if frames_with_caustics == 0 {
        "not used: the preprocess found no caustic paths (R_C2G = 0 in every frame)".to_string()
    } else {
        format!(
            "used in {frames_with_caustics} of {} frames (R_C2G > 0): round({} n) extra positions per pixel, caustic paths kept",
            pre.frames.len(),
            p.s_caustics
        )
    };
    // `auto` is resolved by World::new (nothing specular) or by the
    // preprocess's indirect share; the tasks ran with `mode`.
    let mode = pre.direct_mode(p.direct);
    let direct = match mode {
        sweep_core::DirectMode::Chains => "chains: direct-lighting seeds ([E,L], [E,D,L]) run chains like every other seed".to_string(),
        // `Auto` never comes out of `direct_mode`; listed for the match.
        sweep_core::DirectMode::Separate | sweep_core::DirectMode::Auto => format!(
            "separate: direct-lighting seeds ([E,L], [E,D,L]) deposit their path-traced estimate at their own pixel, no chains, pooled with {} direct-only position(s) per pixel per task (algorithm.md §15.2)",
            p.direct_samples
        ),
        sweep_core::DirectMode::NonSpecular => format!(
            "non-specular: every seed path with no specular vertex deposits its path-traced estimate at its own pixel, no chains; chains only for paths with a specular vertex (caustics, mirrors, glass); direct lighting pooled with {} direct-only position(s) per pixel per task (algorithm.md §15.2)",
            p.direct_samples
        ),
        sweep_core::DirectMode::Caustics => format!(
            "caustics: every seed path outside the caustic class E D S+ (D|L) deposits its path-traced estimate at its own pixel, no chains; chains only for caustics; direct lighting pooled with {} direct-only position(s) per pixel per task (algorithm.md §15.2)",
            p.direct_samples
        ),
    };
    let direct = if p.direct == sweep_core::DirectMode::Auto {
        format!(
            "{direct}; what --direct auto, the default, chooses here: the preprocess found {:.1}% of the light on indirect diffuse paths, {} the {:.0}% from which auto chains that light too (separate)",
            100.0 * pre.indirect_share,
            if pre.indirect_share >= super::preprocess::INDIRECT_SHARE_FOR_SEPARATE { "at or above" } else { "below" },
            100.0 * super::preprocess::INDIRECT_SHARE_FOR_SEPARATE
        )
    } else if !world.effects.specular.enabled && p.direct == sweep_core::DirectMode::NonSpecular {
        format!("{direct}; what --direct auto, the default, chooses when no material has a delta lobe (effects.specular)")
    } else {
        direct
    };
    let max_chains = if p.max_chains == 0 {
        "no cap: a seed runs E/Ẽ chains in expectation".to_string()
    } else {
        format!("C = {}: a seed with E > C·Ẽ runs C chains depositing E/(C·N_equal) per step (algorithm.md §15.3)", p.max_chains)
    };
    let radii = format!(
        "{} px ({})",
        p.radii_in_pixels(world.settings.width, world.settings.height).iter().map(|r| format!("{r}")).collect::<Vec<_>>().join(", "),
        match p.radii_unit {
            sweep_core::RadiiUnit::Pixels => "absolute pixels, radii_px".to_string(),
            sweep_core::RadiiUnit::Diagonal => format!("fractions {:?} of the image diagonal, algorithm.md §15.4", p.radii_diagonal),
        }
    );
    json!({
        "state_space": match p.kernels {
            sweep_core::KernelSpace::Path => "path: perturbations of the path's vertices (perturb/)",
            sweep_core::KernelSpace::Pss => "pss: perturbations of the seed path tracer's random numbers, image point and frame (pss/, algorithm.md §15.1)",
        },
        "radii": radii,
        "direct": direct,
        "max_chains": max_chains,
        "chain_energy": format!("Ẽ = {} × the preprocess's mean sample energy (chain_energy; the paper's is 1): a seed runs E/Ẽ chains in expectation, each step deposits Ẽ/N_equal", p.chain_energy),
        "caustic_pool": caustic_pool,
        "light_caustics": light_caustics,
        "time_perturbation": time_branch,
        "window_frames_each_side": world.settings.pmcer.window,
        "preprocess_in_image": if pre.worth > 0.0 {
            format!(
                "yes: each frame is (Σ iterations + c·P)/(n + c), P the preprocess's estimate from its samples 2..{} per pixel, c = {:.4} iterations (by cost, from the first samples; docs/method.md)",
                p.preprocess_spp.max(2),
                pre.worth
            )
        } else if p.preprocess_in_image && world.effects.specular.enabled {
            "no: the scene has specular surfaces, whose caustic paths make the preprocess's few samples per pixel heavy-tailed (docs/benchmarks.md §11)".to_string()
        } else if p.preprocess_in_image {
            "no: nothing to add (fewer than 2 preprocess samples, a black animation, or a preprocess received from the coordinator)".to_string()
        } else {
            "no (preprocess_in_image = false)".to_string()
        },
        "preprocess": {
            "e_tilde": pre.e_tilde,
            "e_d": pre.e_tilde / world.settings.pmcer.n_equal.max(1) as f64,
            "samples": pre.samples,
            "seconds": pre.seconds,
            "frames": pre.frames,
            "alpha": pre.alpha_summary(),
        },
        "kernels": kernels,
        "caustic_perturbation": caustic_reason,
        "mixture": mixture,
        "acceptance_rate": acceptance,
        "totals": all,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    #[test]
    fn chain_stats_survive_the_counters_round_trip() {
        let s = ChainStats {
            seeds: 7,
            chains: 11,
            steps: 220,
            frozen_steps: 3,
            proposed: BTreeMap::from([("lens_5px".to_string(), 100), ("time_0.066s".to_string(), 20)]),
            acceptance_sum: BTreeMap::from([("lens_5px".to_string(), 61.25)]),
            accepted: BTreeMap::from([("lens_5px".to_string(), 60)]),
            rejected: BTreeMap::from([(Reject::OffFilm, 4), (Reject::OutOfSweep, 2)]),
            deposited: 1.5,
            seed_energy: 1.25,
            caustic_pool_positions: 9,
            caustic_pool_seeds: 1,
            direct_seeds: 5,
            direct_energy: 0.5,
            capped_seeds: 2,
            chains_over_cap: 0,
            direct_positions: 6,
            light_paths: 40,
            light_seeds: 3,
            light_replaced: 2,
        };
        assert_eq!(ChainStats::from_counters(&s.to_counters()), s);
        let mut twice = s.to_counters();
        sweep_core::task::add_counters(&mut twice, &s.to_counters());
        let mut sum = s.clone();
        sum.add(&s);
        assert_eq!(ChainStats::from_counters(&twice), sum, "counters add as the statistics do");
    }
}
