//! The population schedule of PMC-ER-E (seed Fig. 2; algorithm.md §4),
//! generic over what a seed is, so its bookkeeping is tested on its own.
//!
//! A chain is handed the member's *seed* (immutable), never a state left by
//! an earlier chain: every chain restarts at its seed. Continuing chains
//! across iterations makes a seed's chain one long chain of length ∝ E,
//! which is biased (§3.4 (i)); the signature rules it out, and
//! `restart_semantics_is_unbiased_on_the_two_state_counterexample` checks it.

use sweep_sampling::Stream;

/// One member of the population: a seed, its energy, the key of its streams.
pub struct Member<S> {
    /// The seed state.
    pub seed: S,
    /// The seed's energy E(X) (what its chains spend, Ẽ each).
    pub remain: f64,
    /// Names every stream of this member: chain `c` draws from
    /// `Stream::from_keys(&[key, c])`, the fractional chain's coin from
    /// [`Member::coin`].
    pub key: u64,
}

impl<S> Member<S> {
    /// The stream of the member's chain number `c` (0, 1, …).
    pub fn chain_stream(&self, c: u64) -> Stream {
        Stream::from_keys(&[self.key, c])
    }
    /// The stream of the member's one fractional-chain coin.
    fn coin(&self) -> Stream {
        Stream::from_keys(&[self.key, u64::MAX])
    }
    /// How many chains the member runs: ⌊E/Ẽ⌋ and one more with
    /// probability frac(E/Ẽ), so Ẽ × (expected chains) = E.
    pub(crate) fn chains(&self, e_tilde: f64) -> u64 {
        if !(self.remain > 0.0) {
            return 0;
        }
        let q = self.remain / e_tilde;
        let whole = q.floor();
        whole as u64 + u64::from(self.coin().next_f64() < q - whole)
    }
}

/// A member while it is in the population: its chains left, the next one's index.
struct Live<S> {
    m: Member<S>,
    left: u64,
    next: u64,
}

/// Run members drawn from `draw` until the pool is empty and every energy is
/// spent. `chain(seed, rng)` runs one Markov chain of N_equal steps
/// depositing R·e_d per step; each chain is worth Ẽ of the seed's energy.
///
/// What a member deposits is a function of the member alone. Its number
/// of chains, ⌊E/Ẽ⌋ + [U < frac(E/Ẽ)], is drawn once when it joins
/// (algorithm.md §4 resolves the fractional remainder once too; spending
/// Ẽ per iteration and eliminating with ⌊w/Ẽ + U⌋ chains gives this very
/// count in distribution, whenever the elimination comes), and its chain
/// `c` draws from its own stream `(key, c)`. The schedule — which members
/// share the population, who is eliminated when — only orders the
/// chains. Drawing a chain's numbers from one stream per member, as this
/// function did until session 6, made them depend on when the member was
/// eliminated, i.e. on every other seed of the block: two frames that
/// share a seed's numbers (frame-coherent seeds, `coherent_frames` > 1)
/// ran different chains from it as soon as anything moved anywhere in
/// the block, and pmcer-time's frames did not share their noise.
pub fn run<S>(
    e_tilde: f64,
    target: usize,
    elimination: f32,
    draw: &mut dyn FnMut() -> Option<Member<S>>,
    chain: &mut dyn FnMut(&S, &mut Stream),
) {
    let target = target.max(1);
    let mut members: Vec<Live<S>> = Vec::with_capacity(target);
    let refill = |members: &mut Vec<Live<S>>, draw: &mut dyn FnMut() -> Option<Member<S>>| {
        while members.len() < target {
            match draw() {
                Some(m) => {
                    let left = m.chains(e_tilde);
                    members.push(Live { m, left, next: 0 })
                }
                None => break,
            }
        }
    };
    let run_one = |l: &mut Live<S>, chain: &mut dyn FnMut(&S, &mut Stream)| {
        let mut rng = l.m.chain_stream(l.next);
        chain(&l.m.seed, &mut rng);
        l.next += 1;
        l.left -= 1;
    };
    refill(&mut members, draw);
    while !members.is_empty() {
        for l in members.iter_mut() {
            if l.left > 0 {
                run_one(l, chain);
            }
        }
        // Eliminate the lowest fraction by chains left (members already
        // spent go first; ties keep population order); an eliminated
        // member runs the chains it still holds.
        let mut order: Vec<usize> = (0..members.len()).collect();
        order.sort_by_key(|&a| members[a].left);
        let spent = members.iter().filter(|l| l.left == 0).count();
        let n_elim = ((members.len() as f32 * elimination).ceil() as usize).max(spent).min(members.len());
        let mut elim = vec![false; members.len()];
        for &i in &order[..n_elim] {
            elim[i] = true;
        }
        let mut kept = Vec::with_capacity(target);
        for (i, mut l) in members.into_iter().enumerate() {
            if elim[i] {
                while l.left > 0 {
                    run_one(&mut l, chain);
                }
            } else {
                kept.push(l);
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
            Some(Member { seed: is_a, remain: e, key: sweep_sampling::rng::hash_keys(&[2, i as u64]) })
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
            Some(Member { seed: (), remain: e, key: sweep_sampling::rng::hash_keys(&[3, k]) })
        };
        let mut chains = 0u64;
        run(1.0, 500, 0.4, &mut draw, &mut |_, _| chains += 1);
        // Each member resolves one Bernoulli remainder: SE ≤ sqrt(n)/2.
        let se = (20_000f64).sqrt() / 2.0;
        assert!((chains as f64 - total).abs() < 4.0 * se, "{chains} chains for energy {total}");
    }

    /// A member's chains — how many, and the numbers each draws — do not
    /// depend on the schedule: the same members under a population of 1
    /// without elimination and of 37 with 40% elimination run the same
    /// multiset of (member, chain's first numbers). (With one stream per
    /// member, as before session 6, an eliminated member's coin and later
    /// chains came after a schedule-dependent number of draws.)
    #[test]
    fn what_a_member_runs_is_independent_of_the_schedule() {
        let runs = |target: usize, elimination: f32| {
            let mut k = 0u64;
            let mut draw = || {
                if k == 3_000 {
                    return None;
                }
                k += 1;
                let e = [0.2, 0.9, 1.0, 3.7, 11.4][(k % 5) as usize];
                Some(Member { seed: k, remain: e, key: sweep_sampling::rng::hash_keys(&[5, k]) })
            };
            let mut seen: Vec<(u64, u32, u32)> = Vec::new();
            run(1.0, target, elimination, &mut draw, &mut |m, rng| {
                seen.push((*m, (rng.next_f32() * 16_777_216.0) as u32, (rng.next_f32() * 16_777_216.0) as u32))
            });
            seen.sort_unstable();
            seen
        };
        let a = runs(1, 0.0);
        let b = runs(37, 0.4);
        assert!(a.len() > 3_000 * 3, "{} chains", a.len());
        assert_eq!(a, b);
    }
}
