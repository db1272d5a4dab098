//! PMC-ER's chain statistics: per-kernel and per-cause counters of a task,
//! summed over tasks into `render.json` (their named-counter form is in
//! report.rs).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::perturb::Reject;
use crate::pt::PathCounters;

/// Per-kernel and per-cause counters, summed over tasks into `render.json`.
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct ChainStats {
    /// Seed paths drawn.
    pub seeds: u64,
    /// Chains started from them.
    pub chains: u64,
    /// Chain steps taken.
    pub steps: u64,
    /// Steps of seeds no perturbation applies to (they stay put).
    pub frozen_steps: u64,
    /// Proposals per kernel.
    pub proposed: BTreeMap<String, u64>,
    /// Σ a over proposals that produced a candidate (mean acceptance = sum / proposed).
    pub acceptance_sum: BTreeMap<String, f64>,
    /// Accepted proposals per kernel.
    pub accepted: BTreeMap<String, u64>,
    /// Proposals that produced no candidate, by cause.
    pub rejected: BTreeMap<Reject, u64>,
    /// Energy deposited in total (Σ R·e_d over steps), for bookkeeping tests.
    pub deposited: f64,
    /// Σ R·E over seeds: what the deposits must equal in expectation.
    pub seed_energy: f64,
    /// Extra positions traced for the caustic regeneration pool
    /// (S_caustics, algorithm.md §8.3 (a)); their non-caustic paths are
    /// discarded.
    #[serde(default)]
    pub caustic_pool_positions: u64,
    /// Caustic-class seed paths kept from those extra positions (also
    /// counted in `seeds`).
    #[serde(default)]
    pub caustic_pool_seeds: u64,
    /// Direct-lighting seeds deposited without chains (`pmcer.direct =
    /// separate`, algorithm.md §15.2; also counted in `seeds`).
    #[serde(default)]
    pub direct_seeds: u64,
    /// Σ R·E of those seeds, deposited at their own pixel (part of
    /// `seed_energy`, not of `deposited`).
    #[serde(default)]
    pub direct_energy: f64,
    /// Seeds with E > C·Ẽ that ran C chains with the raised deposit
    /// (`pmcer.max_chains` = C > 0, algorithm.md §15.3).
    #[serde(default)]
    pub capped_seeds: u64,
    /// Chains a seed ran beyond its C-th (0 unless the cap is broken).
    #[serde(default)]
    pub chains_over_cap: u64,
    /// Direct-only positions traced (`pmcer.direct_samples`); their
    /// direct seeds are counted in `direct_seeds`.
    #[serde(default)]
    /// Image positions traced for the direct class alone
    /// (`pmcer.direct = separate`).
    pub direct_positions: u64,
    /// Light paths traced for the caustic class (`pmcer.light_caustics`,
    /// light_caustics.rs).
    #[serde(default)]
    pub light_paths: u64,
    /// Seeds they gave (also counted in `seeds`).
    #[serde(default)]
    pub light_seeds: u64,
    /// Path-traced seeds of that class, discarded because the light paths
    /// estimate it.
    #[serde(default)]
    pub light_replaced: u64,
}

impl ChainStats {
    /// Add `o` into these counts.
    pub fn add(&mut self, o: &ChainStats) {
        self.seeds += o.seeds;
        self.chains += o.chains;
        self.steps += o.steps;
        self.frozen_steps += o.frozen_steps;
        for (k, v) in &o.proposed {
            *self.proposed.entry(k.clone()).or_default() += v;
        }
        for (k, v) in &o.acceptance_sum {
            *self.acceptance_sum.entry(k.clone()).or_default() += v;
        }
        for (k, v) in &o.accepted {
            *self.accepted.entry(k.clone()).or_default() += v;
        }
        for (k, v) in &o.rejected {
            *self.rejected.entry(*k).or_default() += v;
        }
        self.deposited += o.deposited;
        self.seed_energy += o.seed_energy;
        self.caustic_pool_positions += o.caustic_pool_positions;
        self.caustic_pool_seeds += o.caustic_pool_seeds;
        self.direct_seeds += o.direct_seeds;
        self.direct_energy += o.direct_energy;
        self.capped_seeds += o.capped_seeds;
        self.chains_over_cap += o.chains_over_cap;
        self.direct_positions += o.direct_positions;
        self.light_paths += o.light_paths;
        self.light_seeds += o.light_seeds;
        self.light_replaced += o.light_replaced;
    }
}

/// Hot-loop counters by kernel index and rejection cause, folded into the
/// named [`ChainStats`] once per block (no string keys per step).
#[derive(Default)]
pub(crate) struct StepCounters {
    pub(crate) proposed: Vec<u64>,
    pub(crate) acceptance_sum: Vec<f64>,
    pub(crate) accepted: Vec<u64>,
    pub(crate) rejected: BTreeMap<Reject, u64>,
    pub(crate) chains: u64,
    pub(crate) steps: u64,
    pub(crate) frozen_steps: u64,
    pub(crate) deposited: f64,
    pub(crate) chains_over_cap: u64,
    /// Rays the perturbations traced.
    pub(crate) rays: PathCounters,
}

impl StepCounters {
    pub(crate) fn new(n: usize) -> Self {
        StepCounters { proposed: vec![0; n], acceptance_sum: vec![0.0; n], accepted: vec![0; n], ..Default::default() }
    }
    pub(crate) fn reject(&mut self, r: Reject) {
        *self.rejected.entry(r).or_default() += 1;
    }
    pub(crate) fn into_stats(self, names: &[String], st: &mut ChainStats) {
        for (i, n) in names.iter().enumerate() {
            if self.proposed[i] > 0 {
                *st.proposed.entry(n.clone()).or_default() += self.proposed[i];
                *st.acceptance_sum.entry(n.clone()).or_default() += self.acceptance_sum[i];
                *st.accepted.entry(n.clone()).or_default() += self.accepted[i];
            }
        }
        for (k, v) in self.rejected {
            *st.rejected.entry(k).or_default() += v;
        }
        st.chains += self.chains;
        st.steps += self.steps;
        st.frozen_steps += self.frozen_steps;
        st.deposited += self.deposited;
        st.chains_over_cap += self.chains_over_cap;
    }
}
