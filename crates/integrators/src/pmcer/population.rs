//! The population schedule of PMC-ER-E (seed Fig. 2; algorithm.md §4),
//! generic over what a seed is, so its bookkeeping is tested on its own.
//!
//! A chain is handed the member's *seed* (immutable), never a state left by
//! an earlier chain: every chain restarts at its seed. Continuing chains
//! across iterations makes a seed's chain one long chain of length ∝ E,
//! which is biased (§3.4 (i)); the signature rules it out, and
//! `restart_semantics_is_unbiased_on_the_two_state_counterexample` checks it.

use sweep_sampling::Stream;

/// One member of the population: a seed, its unspent energy, its stream.
pub struct Member<S> {
    /// The seed state.
    pub seed: S,
    /// Energy not yet spent by chains (starts at E(X)).
    pub remain: f64,
    /// The stream its chains draw from.
    pub rng: Stream,
}

/// Run members drawn from `draw` until the pool is empty and every energy is
/// spent. `chain(seed, rng)` runs one Markov chain of N_equal steps
/// depositing R·e_d per step; each chain is worth Ẽ of the seed's energy.
pub fn run<S>(
    e_tilde: f64,
    target: usize,
    elimination: f32,
    draw: &mut dyn FnMut() -> Option<Member<S>>,
    chain: &mut dyn FnMut(&S, &mut Stream),
) {
    let target = target.max(1);
    let mut members: Vec<Member<S>> = Vec::with_capacity(target);
    let refill = |members: &mut Vec<Member<S>>, draw: &mut dyn FnMut() -> Option<Member<S>>| {
        while members.len() < target {
            match draw() {
                Some(m) => members.push(m),
                None => break,
            }
        }
    };
    refill(&mut members, draw);
    while !members.is_empty() {
        for m in members.iter_mut() {
            if m.remain >= e_tilde {
                chain(&m.seed, &mut m.rng);
                m.remain -= e_tilde;
            } else if m.remain > 0.0 {
                // Resolve a fractional remainder once (algorithm.md §4 note):
                // re-testing it every iteration would inflate the chain count.
                if m.rng.next_f64() < m.remain / e_tilde {
                    chain(&m.seed, &mut m.rng);
                }
                m.remain = 0.0;
            }
        }
        // Eliminate the lowest fraction by remaining energy (members already
        // spent go first; ties keep population order), spending what they
        // still hold by equal deposition: floor(w/Ẽ + U) chains.
        let mut order: Vec<usize> = (0..members.len()).collect();
        order.sort_by(|&a, &b| members[a].remain.total_cmp(&members[b].remain));
        let spent = members.iter().filter(|m| m.remain <= 0.0).count();
        let n_elim = ((members.len() as f32 * elimination).ceil() as usize).max(spent).min(members.len());
        let mut elim = vec![false; members.len()];
        for &i in &order[..n_elim] {
            elim[i] = true;
        }
        let mut kept = Vec::with_capacity(target);
        for (i, mut m) in members.into_iter().enumerate() {
            if elim[i] {
                if m.remain > 0.0 {
                    let n = (m.remain / e_tilde + m.rng.next_f64()).floor() as u64;
                    for _ in 0..n {
                        chain(&m.seed, &mut m.rng);
                    }
                }
            } else {
                kept.push(m);
            }
        }
        members = kept;
        refill(&mut members, draw);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// algorithm.md §3.4 (i): states A, B with f_A = f_B = 1, seeds drawn
    /// with p_A = 0.9, p_B = 0.1 (so E_A = 1/0.9, E_B = 1/0.1), an
    /// always-accepted swap kernel (reversible for uniform f), N_equal = 1.
    /// Restarting every chain at its seed deposits A = B = 1 in expectation;
    /// the literal continue-the-chain loop gives A ≈ 0.556, B ≈ 1.444.
    #[test]
    fn restart_semantics_is_unbiased_on_the_two_state_counterexample() {
        let n = 200_000usize;
        let e_tilde = 1.0; // mean energy: 0.9·(1/0.9) + 0.1·(1/0.1) = 2 per seed, Ẽ = 1 ⇒ ~2 chains
        let mut pick = Stream::from_keys(&[1]);
        let mut i = 0usize;
        let mut draw = || {
            if i == n {
                return None;
            }
            i += 1;
            let is_a = pick.next_f64() < 0.9;
            let e = if is_a { 1.0 / 0.9 } else { 1.0 / 0.1 };
            Some(Member { seed: is_a, remain: e, rng: Stream::from_keys(&[2, i as u64]) })
        };
        let mut dep = [0.0f64; 2];
        // One step: swap, then deposit e_d = Ẽ/N_equal = 1 at the new state.
        let mut chain = |seed: &bool, _: &mut Stream| {
            let y = !*seed;
            dep[if y { 0 } else { 1 }] += e_tilde;
        };
        run(e_tilde, 5000, 0.4, &mut draw, &mut chain);
        let (a, b) = (dep[0] / n as f64, dep[1] / n as f64);
        // Per-seed deposits have variance below 100; SE < 10/sqrt(n) ≈ 0.022.
        let se = 10.0 / (n as f64).sqrt();
        assert!((a - 1.0).abs() < 4.0 * se && (b - 1.0).abs() < 4.0 * se, "A {a} B {b} (continuing chains would give 0.556 / 1.444)");
    }

    #[test]
    fn every_energy_is_spent_by_chains_in_expectation() {
        // Energies spanning many Ẽ and fractions; chains counted × Ẽ ≈ Σ E.
        let mut k = 0u64;
        let mut total = 0.0;
        let mut draw = || {
            if k == 20_000 {
                return None;
            }
            k += 1;
            let e = [0.01, 0.3, 1.0, 2.5, 17.2][(k % 5) as usize];
            total += e;
            Some(Member { seed: (), remain: e, rng: Stream::from_keys(&[3, k]) })
        };
        let mut chains = 0u64;
        run(1.0, 500, 0.4, &mut draw, &mut |_, _| chains += 1);
        // Each member resolves at most two Bernoulli remainders: SE ≤ sqrt(2n)/2.
        let se = (2.0 * 20_000f64).sqrt() / 2.0;
        assert!((chains as f64 - total).abs() < 4.0 * se, "{chains} chains for energy {total}");
    }
}
