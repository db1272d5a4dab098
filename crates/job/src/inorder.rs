//! Reduction in a fixed order: results of a frame arrive in any order and
//! are released strictly by iteration 0, 1, 2, … so that floating-point
//! sums, which are not associative, give the same bits every time.

use std::collections::BTreeMap;

/// Items keyed by iteration, released strictly in iteration order.
#[derive(Clone, Debug)]
pub struct InOrder<T> {
    next: u32,
    waiting: BTreeMap<u32, T>,
}

impl<T> InOrder<T> {
    /// Start expecting iteration `next` (0 for a fresh job; the snapshot's
    /// count on resume).
    pub fn new(next: u32) -> Self {
        InOrder { next, waiting: BTreeMap::new() }
    }
    /// The next iteration to be released (= how many were released).
    pub fn next(&self) -> u32 {
        self.next
    }
    /// Items offered but not yet releasable (an earlier iteration is missing).
    pub fn waiting(&self) -> usize {
        self.waiting.len()
    }
    /// Offer iteration `i`'s item; returns every item now releasable, in
    /// order. An iteration already released or already waiting is ignored
    /// (returns nothing): the first offer wins.
    pub fn offer(&mut self, i: u32, item: T) -> Vec<(u32, T)> {
        if i < self.next || self.waiting.contains_key(&i) {
            return Vec::new();
        }
        self.waiting.insert(i, item);
        let mut out = Vec::new();
        while let Some(t) = self.waiting.remove(&self.next) {
            out.push((self.next, t));
            self.next += 1;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn any_arrival_order_releases_in_iteration_order(
            order in Just((0u32..40).collect::<Vec<_>>()).prop_shuffle(),
            dups in proptest::collection::vec(0u32..40, 0..20),
        ) {
            let mut q = InOrder::new(0);
            let mut out = Vec::new();
            let mut arrivals: Vec<u32> = order.clone();
            for (j, d) in dups.iter().enumerate() { arrivals.insert((j * 7) % (arrivals.len() + 1), *d); }
            for i in arrivals {
                out.extend(q.offer(i, i).into_iter().map(|(k, v)| { assert_eq!(k, v); k }));
            }
            prop_assert_eq!(out, (0..40).collect::<Vec<_>>());
            prop_assert_eq!(q.waiting(), 0);
        }
    }
}
