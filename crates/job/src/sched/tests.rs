//! The scheduler's unit and property tests.

use super::*;
use std::collections::{BTreeMap, BTreeSet};
use proptest::prelude::*;

fn cfg() -> Config {
    Config { lease_ms: 100, backoff_base_ms: 10, backoff_cap_ms: 80, max_ahead: 2, ..Config::default() }
}

fn lease_of(g: Grant) -> LeaseGrant {
    match g {
        Grant::Task(l) => l,
        other => panic!("expected a task, got {other:?}"),
    }
}

#[test]
fn lowest_key_first_and_done_at_the_end() {
    let mut s = Scheduler::new(cfg(), 0..2, 2, 1);
    let a = lease_of(s.grant(1, 0));
    let b = lease_of(s.grant(1, 0));
    assert_eq!((a.key, b.key), (TaskKey { iteration: 0, frame: 0 }, TaskKey { iteration: 0, frame: 1 }));
    for g in [a, b] {
        assert_eq!(s.check_submit(1, g.key, g.lease, 1), Ok(Submit::Accept));
        assert_eq!(s.commit(g.key, Some(g.lease), [0; 32]), Submit::Accept);
    }
    let c = lease_of(s.grant(2, 2));
    assert_eq!(c.key.iteration, 1);
    let d = lease_of(s.grant(2, 2));
    s.commit(c.key, Some(c.lease), [0; 32]);
    assert!(!s.is_done());
    s.commit(d.key, Some(d.lease), [0; 32]);
    assert!(s.is_done());
    assert_eq!(s.grant(3, 3), Grant::Done);
}

#[test]
fn duplicate_is_acknowledged_and_changes_nothing() {
    let mut s = Scheduler::new(cfg(), 0..1, 1, 1);
    let g = lease_of(s.grant(1, 0));
    assert_eq!(s.check_submit(1, g.key, g.lease, 1), Ok(Submit::Accept));
    s.commit(g.key, Some(g.lease), [1; 32]);
    assert_eq!(s.check_submit(1, g.key, g.lease, 2), Ok(Submit::Duplicate));
    assert_eq!(s.commit(g.key, Some(g.lease), [1; 32]), Submit::Duplicate);
    assert_eq!(s.events.committed, 1);
    // A heartbeat naming the used-up lease: not renewable, not revoked.
    assert!(!s.renew(1, g.lease, 3));
    assert!(s.committed_under(g.key, g.lease));
    assert!(!s.committed_under(g.key, LeaseId { epoch: 1, seq: 99 }));
}

/// After a restart (epoch 2), a result under an epoch-1 lease whose
/// grant the caller verified is accepted while its key is uncommitted,
/// even in an iteration this run has not opened; its retry is a
/// duplicate; another old lease for the committed key is refused. A key
/// of the job that is merely not open yet is a stale or never-granted
/// lease (retryable in spirit: FAILED_PRECONDITION), not "not part of
/// this job".
#[test]
fn a_verified_lease_of_an_earlier_run_commits_once() {
    let mut s = Scheduler::new(cfg(), 0..2, 10, 2);
    let key = TaskKey { iteration: 3, frame: 1 };
    let old = LeaseId { epoch: 1, seq: 17 };
    assert_eq!(s.check_submit(5, key, old, 0), Err(Refusal::StaleEpoch(old)));
    assert_eq!(s.check_submit(5, key, LeaseId { epoch: 2, seq: 0 }, 0), Err(Refusal::NeverGranted(LeaseId { epoch: 2, seq: 0 })));
    assert_eq!(s.check_submit_from(5, key, old, 0, true), Ok(Submit::Accept));
    assert_eq!(s.commit(key, Some(old), [4; 32]), Submit::Accept);
    assert_eq!(s.check_submit_from(6, key, old, 0, true), Ok(Submit::Duplicate));
    // A live lease of this run, from its grantee under a new worker id.
    let live = lease_of(s.grant(7, 0));
    assert_eq!(s.check_submit(8, live.key, live.lease, 1), Err(Refusal::WrongWorker(live.lease)));
    assert_eq!(s.check_submit_from(8, live.key, live.lease, 1, true), Ok(Submit::Accept));
    let other = LeaseId { epoch: 1, seq: 18 };
    assert_eq!(s.check_submit_from(6, key, other, 0, true), Err(Refusal::StaleEpoch(other)));
    let outside = TaskKey { iteration: 10, frame: 0 };
    assert_eq!(s.check_submit_from(6, outside, other, 0, true), Err(Refusal::NoSuchTask(outside)));
    assert_eq!(s.check_submit(6, TaskKey { iteration: 0, frame: 2 }, other, 0), Err(Refusal::NoSuchTask(TaskKey { iteration: 0, frame: 2 })));
}

#[test]
fn expired_and_never_granted_are_refused() {
    let mut s = Scheduler::new(cfg(), 0..1, 1, 7);
    let g = lease_of(s.grant(1, 0));
    assert_eq!(s.expire(100).len(), 1);
    assert_eq!(s.check_submit(1, g.key, g.lease, 101), Err(Refusal::Expired(g.lease)));
    let never = LeaseId { epoch: 7, seq: 99 };
    assert_eq!(s.check_submit(1, g.key, never, 101), Err(Refusal::NeverGranted(never)));
    let old = LeaseId { epoch: 6, seq: 0 };
    assert_eq!(s.check_submit(1, g.key, old, 101), Err(Refusal::StaleEpoch(old)));
    // Backoff: not before 100 + 10.
    assert!(matches!(s.grant(2, 105), Grant::Wait { retry_after_ms: 5 }));
    let h = lease_of(s.grant(2, 110));
    assert_eq!(h.key, g.key);
    // A lease past its time is refused even before the sweeper ran.
    assert_eq!(s.check_submit(2, h.key, h.lease, 210), Err(Refusal::Expired(h.lease)));
}

#[test]
fn heartbeats_keep_a_lease_alive() {
    let mut s = Scheduler::new(cfg(), 0..1, 1, 1);
    let g = lease_of(s.grant(1, 0));
    for t in (50..1000).step_by(50) {
        assert!(s.renew(1, g.lease, t));
        assert!(s.expire(t).is_empty());
    }
    assert!(!s.renew(2, g.lease, 1000), "only the holder renews");
    assert_eq!(s.check_submit(1, g.key, g.lease, 1000), Ok(Submit::Accept));
}

#[test]
fn three_different_workers_failing_puts_the_job_on_hold() {
    let mut s = Scheduler::new(cfg(), 0..1, 1, 1);
    let mut now = 0;
    for w in [1, 1, 2] {
        let g = lease_of(s.grant(w, now));
        s.fail(w, g.key, g.lease, "boom", now).unwrap();
        now += 1000;
    }
    assert!(s.hold_reason().is_none(), "two distinct workers so far");
    let g = lease_of(s.grant(3, now));
    s.fail(3, g.key, g.lease, "boom", now).unwrap();
    let r = s.hold_reason().unwrap().to_string();
    assert!(r.contains("3 different workers") && r.contains("boom"), "{r}");
    assert!(matches!(s.grant(4, now + 1000), Grant::Held(_)));
    s.release();
    assert!(matches!(s.grant(4, now + 1000), Grant::Task(_)));
}

#[test]
fn time_budget_stops_opening_iterations() {
    let mut s = Scheduler::new(cfg(), 0..2, u32::MAX, 1);
    let a = lease_of(s.grant(1, 0));
    s.stop_opening();
    let b = lease_of(s.grant(1, 0));
    assert_eq!(s.grant(1, 0), Grant::Wait { retry_after_ms: 33 });
    s.commit(a.key, Some(a.lease), [0; 32]);
    s.commit(b.key, Some(b.lease), [0; 32]);
    assert!(s.is_done());
    assert_eq!(s.final_iterations(), 1);
}

#[derive(Clone, Debug)]
enum Op {
    Grant(u64),
    Renew(u64),
    Advance(u64),
    Submit { worker: u64, pick: usize, forge: u8 },
    Fail { worker: u64, pick: usize },
    Leave(u64),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => (0u64..4).prop_map(Op::Grant),
        2 => (0u64..4).prop_map(Op::Renew),
        2 => (1u64..80).prop_map(Op::Advance),
        4 => (0u64..4, 0usize..64, 0u8..4).prop_map(|(worker, pick, forge)| Op::Submit { worker, pick, forge }),
        1 => (0u64..4, 0usize..64).prop_map(|(worker, pick)| Op::Fail { worker, pick }),
        1 => (0u64..4).prop_map(Op::Leave),
    ]
}

proptest! {
    /// Whatever happens, a key is committed at most once, only results
    /// under a lease that was live when they arrived are accepted, at
    /// most one live lease exists per key, and a well-behaved worker then
    /// finishes the job with every key committed exactly once.
    #[test]
    fn exactly_once_commit(ops in proptest::collection::vec(op(), 0..200)) {
        let mut s = Scheduler::new(Config { max_failed_workers: 99, max_lost_workers: 99, ..cfg() }, 0..3, 3, 5);
        let mut now = 0u64;
        let mut granted: Vec<(LeaseGrant, u64)> = Vec::new();
        let mut commits: BTreeMap<TaskKey, u32> = BTreeMap::new();
        for o in ops {
            match o {
                Op::Grant(w) => if let Grant::Task(g) = s.grant(w, now) { granted.push((g, w)); },
                Op::Renew(w) => for (_, l) in s.leases_of(w) { s.renew(w, l, now); },
                Op::Advance(dt) => { now += dt; s.expire(now); },
                Op::Submit { worker, pick, forge } => {
                    if granted.is_empty() { continue; }
                    let (g, holder) = granted[pick % granted.len()];
                    let (key, lease) = match forge {
                        0 => (g.key, LeaseId { epoch: 5, seq: g.lease.seq + 1000 }),
                        1 => (TaskKey { iteration: g.key.iteration, frame: (g.key.frame + 1) % 3 }, g.lease),
                        _ => (g.key, g.lease),
                    };
                    let live_before = s.leases_of(worker).contains(&(key, lease));
                    let live_unexpired = live_before && matches!(s.task(&key).map(|t| &t.state),
                        Some(TaskState::Leased { expires, .. }) if *expires > now);
                    match s.check_submit(worker, key, lease, now) {
                        Ok(Submit::Accept) => {
                            prop_assert!(live_unexpired && worker == holder);
                            prop_assert_eq!(s.commit(key, Some(lease), [0; 32]), Submit::Accept);
                            *commits.entry(key).or_default() += 1;
                        }
                        Ok(Submit::Duplicate) => prop_assert!(commits.contains_key(&key)),
                        Err(_) => prop_assert!(!live_unexpired || worker != holder),
                    }
                }
                Op::Fail { worker, pick } => {
                    if granted.is_empty() { continue; }
                    let (g, _) = granted[pick % granted.len()];
                    let _ = s.fail(worker, g.key, g.lease, "x", now);
                }
                Op::Leave(w) => { s.release_worker(w); }
            }
            // At most one live lease per key.
            let mut seen = BTreeSet::new();
            for w in 0..4 { for (k, _) in s.leases_of(w) { prop_assert!(seen.insert(k)); } }
        }
        prop_assert!(commits.values().all(|&n| n == 1));
        // Drain with one honest worker.
        let mut guard = 0;
        loop {
            guard += 1;
            prop_assert!(guard < 10_000);
            match s.grant(9, now) {
                Grant::Task(g) => {
                    prop_assert_eq!(s.check_submit(9, g.key, g.lease, now), Ok(Submit::Accept));
                    s.commit(g.key, Some(g.lease), [0; 32]);
                    *commits.entry(g.key).or_default() += 1;
                }
                Grant::Wait { retry_after_ms } => { now += retry_after_ms; s.expire(now); }
                Grant::Done => break,
                Grant::Held(r) => prop_assert!(false, "held: {}", r),
            }
        }
        prop_assert_eq!(commits.len(), 9);
        prop_assert!(commits.values().all(|&n| n == 1));
        prop_assert_eq!(s.events.committed, 9);
    }
}
