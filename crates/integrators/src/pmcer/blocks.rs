//! Row blocks run in parallel and folded strictly in block order, each as
//! soon as every earlier one has been folded.
//!
//! A task's blocks must be added into its frames in block order (floating
//! point addition is not associative, and the bytes must not depend on the
//! threads). Collecting every block's output first and folding afterwards
//! keeps all of them alive at once: with `pmcer-time` that is every chain
//! step's deposit record (issue 14: most of a windowed task's memory).
//! Here the blocks are handed out in ascending order from a shared counter,
//! so they also finish roughly in order, and a finished block waits only
//! for the earlier blocks still running: about one output per thread is
//! alive at a time instead of all of them. The fold sees exactly the
//! sequence the collect-then-fold loop saw, so every bit is the same.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, Ordering};

/// Outputs finished out of order, and the fold that takes them in order.
struct Reducer<T, F> {
    /// The next block the fold takes.
    next: u32,
    waiting: BTreeMap<u32, T>,
    fold: F,
}

/// Run `work(b)` for every block `b` in `0..n` on the rayon pool and call
/// `fold(b, output)` for `b = 0, 1, …, n − 1` in that order (never two at
/// once), each as soon as it and every earlier block are done.
pub fn run_in_order<T, W, F>(n: u32, work: W, fold: F)
where
    T: Send,
    W: Fn(u32) -> T + Sync,
    F: FnMut(u32, T) + Send,
{
    let counter = AtomicU32::new(0);
    let reducer = Mutex::new(Reducer { next: 0, waiting: BTreeMap::new(), fold });
    let threads = rayon::current_num_threads().clamp(1, n.max(1) as usize);
    rayon::scope(|sc| {
        for _ in 0..threads {
            sc.spawn(|_| {
                loop {
                    let b = counter.fetch_add(1, Ordering::Relaxed);
                    if b >= n {
                        break;
                    }
                    let out = work(b);
                    // A poisoned lock means another block's fold panicked;
                    // the scope re-raises that panic, so stop quietly here.
                    let Ok(mut r) = reducer.lock() else { break };
                    r.waiting.insert(b, out);
                    // Fold under the lock: the fold order is the block order
                    // whatever thread holds it.
                    loop {
                        let next = r.next;
                        let Some(t) = r.waiting.remove(&next) else { break };
                        (r.fold)(next, t);
                        r.next += 1;
                    }
                }
            });
        }
    });
    let r = reducer.into_inner().unwrap_or_else(|p| p.into_inner());
    debug_assert!(r.next == n && r.waiting.is_empty(), "every block folded");
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicBool;
    use std::time::{Duration, Instant};

    /// The fold sees 0..n in order whatever the blocks' durations (later
    /// blocks made faster, so they finish first), on a pool of several
    /// threads.
    #[test]
    fn folds_in_block_order_whatever_finishes_first() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
        for shape in 0..3u32 {
            let mut seen = Vec::new();
            pool.install(|| {
                run_in_order(
                    24,
                    |b| {
                        let ms = match shape {
                            0 => 24 - b,      // later blocks faster
                            1 => (b * 7) % 5, // mixed
                            _ => 0,
                        };
                        std::thread::sleep(Duration::from_millis(ms as u64));
                        b * 10
                    },
                    |b, v| {
                        assert_eq!(v, b * 10);
                        seen.push(b);
                    },
                )
            });
            assert_eq!(seen, (0..24).collect::<Vec<_>>(), "shape {shape}");
        }
        pool.install(|| run_in_order(0, |b| b, |_, _| panic!("no blocks")));
    }

    /// Block 0 is folded while block 1 is still running, on 2 threads and
    /// on 1: block 1 does not finish until it has seen block 0 folded (or
    /// 20 s passed), so a fold that waited for every block would fail this
    /// (checked: collecting all outputs before folding fails it).
    #[test]
    fn a_block_is_folded_before_later_blocks_finish() {
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let folded0 = AtomicBool::new(false);
            let mut saw = Vec::new();
            pool.install(|| {
                run_in_order(
                    3,
                    |b| {
                        if b == 0 {
                            return true;
                        }
                        let t = Instant::now();
                        while !folded0.load(Ordering::SeqCst) && t.elapsed() < Duration::from_secs(20) {
                            std::thread::sleep(Duration::from_millis(1));
                        }
                        folded0.load(Ordering::SeqCst)
                    },
                    |b, seen| {
                        if b == 0 {
                            folded0.store(true, Ordering::SeqCst);
                        }
                        saw.push(seen);
                    },
                )
            });
            assert_eq!(saw, vec![true; 3], "{threads} thread(s)");
        }
    }
}
