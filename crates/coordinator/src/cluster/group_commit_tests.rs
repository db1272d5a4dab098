//! The group commit against a real store (journal on disk) and scheduler.
//! Concurrency is made deterministic by holding the store lock while the
//! commits queue: the first leader then waits for it, every other commit
//! is queued behind it, and releasing the lock lets at most two batches run.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use sweep_core::RenderSettings;
use sweep_job::journal::Record;
use sweep_job::{Config, Grant, LeaseGrant, Scheduler, TaskKey};

use super::{GroupCommit, Staged, Verdict};
use crate::diskio::Disk;
use crate::journal::{MANIFEST_FORMAT, Manifest, Store};

fn manifest() -> Manifest {
    Manifest { format: MANIFEST_FORMAT, scene: "s.gltf".into(), scene_sha256: "00".into(), settings: RenderSettings::default(), codec: None }
}

/// What the committing threads share.
#[derive(Clone)]
struct Shared {
    store: Arc<Mutex<Store>>,
    sched: Arc<Mutex<Scheduler>>,
    group: Arc<GroupCommit>,
    disk: Disk,
    results: std::path::PathBuf,
}

struct Rig {
    dir: tempfile::TempDir,
    sh: Shared,
    grants: Vec<(u64, LeaseGrant)>,
}

/// `n` frames, one iteration, one lease per frame (worker i + 1 holds frame i's).
fn rig(n: u32, disk: Disk) -> Rig {
    let dir = tempfile::tempdir().unwrap();
    let (store, replay) = Store::open_with(dir.path(), &manifest(), disk.clone(), None).unwrap();
    let results = store.results_dir();
    let cfg = Config { max_ahead: 0, ..Config::default() };
    let mut sched = Scheduler::new(cfg, 0..n, 1, replay.epoch);
    let grants = (0..n as u64)
        .map(|w| match sched.grant(w + 1, 0) {
            Grant::Task(g) => (w + 1, g),
            other => panic!("no task for worker {}: {other:?}", w + 1),
        })
        .collect();
    let sh = Shared { store: Arc::new(Mutex::new(store)), sched: Arc::new(Mutex::new(sched)), group: Arc::new(GroupCommit::default()), disk, results };
    Rig { dir, sh, grants }
}

/// A result's bytes (distinct per key and per `salt`, as two attempts' stats are).
fn bytes(key: TaskKey, salt: u8) -> Vec<u8> {
    let mut b = vec![salt; 300];
    b[..4].copy_from_slice(&key.frame.to_le_bytes());
    b
}

/// Stage (write + fsync under a temporary name, no lock) and commit one
/// result, as commit.rs does.
fn commit_one(sh: &Shared, worker: u64, g: LeaseGrant, salt: u8, tag: &str) -> Verdict {
    let data = bytes(g.key, salt);
    let path = sh.results.join(format!("{}_{}.bin", g.key.iteration, g.key.frame));
    let tmp = match sh.disk.stage(&path, &data, tag) {
        Ok(t) => t,
        Err(e) => return Verdict::Disk { what: "result file", error: Arc::new(e.into()) },
    };
    let digest = sweep_proto::codec::sha256(&data);
    let record = Record::Committed { key: g.key, lease: g.lease, sha256: digest, worker, samples: 1, rays: 1, non_finite: 0, seconds: 0.0 };
    let staged = Staged { key: g.key, lease: g.lease, worker, granted: false, digest, tmp, record };
    sh.group.commit(&sh.store, &sh.sched, &|| 1, staged)
}

/// Every `(worker, grant, salt)` committed at once from its own thread while
/// the test holds the store lock, released once all are queued. The verdicts.
fn commit_concurrently(sh: &Shared, jobs: &[(u64, LeaseGrant, u8)]) -> Vec<(u32, Verdict)> {
    let held = sh.store.lock().unwrap();
    let threads: Vec<_> = jobs
        .iter()
        .enumerate()
        .map(|(i, &(w, g, salt))| {
            let sh = sh.clone();
            std::thread::spawn(move || (g.key.frame, commit_one(&sh, w, g, salt, &format!("t{i}"))))
        })
        .collect();
    let t0 = Instant::now();
    // Everyone queued, or in the first leader's batch (which waits for this lock).
    while sh.group.in_flight() < jobs.len() {
        assert!(t0.elapsed() < Duration::from_secs(20), "commits never queued: {} of {}", sh.group.in_flight(), jobs.len());
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(held);
    threads.into_iter().map(|t| t.join().unwrap()).collect()
}

fn committed_records(dir: &std::path::Path) -> Vec<Record> {
    let (_, replay) = Store::open(dir, &manifest()).unwrap();
    replay.records.into_iter().filter(|r| matches!(r, Record::Committed { .. })).collect()
}

fn files_in(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir.join(".sweep/results")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

/// Many concurrent commits share journal fsyncs (far fewer fsyncs than
/// commits), every one is acknowledged, and after a restart (the store
/// reopened from disk) every acknowledged result has its record and its
/// file, whose SHA-256 the record names.
#[test]
fn concurrent_commits_share_journal_fsyncs_and_survive_a_restart() {
    let n = 32;
    let r = rig(n, Disk::default());
    let jobs: Vec<_> = r.grants.iter().map(|&(w, g)| (w, g, 7)).collect();
    let verdicts = commit_concurrently(&r.sh, &jobs);
    assert!(verdicts.iter().all(|(_, v)| matches!(v, Verdict::Committed)), "{verdicts:?}");
    let (syncs, records) = {
        let s = r.sh.store.lock().unwrap();
        (s.journal_syncs, s.journal_records)
    };
    assert_eq!(records, n as u64);
    // The first leader's batch (itself, perhaps a few more), then all the others.
    assert!(syncs <= 2, "{n} concurrent commits took {syncs} journal fsyncs");
    assert_eq!(r.sh.sched.lock().unwrap().counts().committed, n as u64);
    let dir = r.dir.path().to_path_buf();
    let recs = committed_records(&dir);
    assert_eq!(recs.len(), n as usize);
    for rec in &recs {
        let Record::Committed { key, sha256, .. } = rec else { unreachable!() };
        let f = std::fs::read(dir.join(format!(".sweep/results/{}_{}.bin", key.iteration, key.frame))).unwrap();
        assert_eq!(&sweep_proto::codec::sha256(&f), sha256, "{key}");
    }
    let mut keys: Vec<u32> = recs.iter().map(|r| if let Record::Committed { key, .. } = r { key.frame } else { 0 }).collect();
    keys.sort();
    assert_eq!(keys, (0..n).collect::<Vec<_>>());
    assert_eq!(files_in(&dir).len(), n as usize, "only the committed files, no temporaries: {:?}", files_in(&dir));
}

/// One commit at a time: one journal fsync each (the counter counts).
#[test]
fn serial_commits_take_one_journal_fsync_each() {
    let n = 6;
    let r = rig(n, Disk::default());
    for (i, &(w, g)) in r.grants.iter().enumerate() {
        let v = commit_one(&r.sh, w, g, 1, &format!("s{i}"));
        assert!(matches!(v, Verdict::Committed), "{v:?}");
    }
    let s = r.sh.store.lock().unwrap();
    assert_eq!((s.journal_syncs, s.journal_records), (n as u64, n as u64));
}

/// The disk fills up exactly at the batch's journal append (every result
/// file fitted): nothing is acknowledged, no record and no result file is
/// left, and the same results commit once the disk is free again. This is
/// what a crash before the batch's fsync looks like to the workers: any
/// acknowledgement before the fsync (or of an append that failed) shows up
/// here as an acknowledged result missing from the journal.
#[test]
fn a_full_disk_at_the_batch_acknowledges_nothing_and_keeps_nothing() {
    let n = 8u32;
    let m = manifest();
    let mlen = (serde_json::to_string_pretty(&m).unwrap() + "\n").len() as u64;
    let budget = mlen + n as u64 * bytes(TaskKey { iteration: 0, frame: 0 }, 0).len() as u64;
    let r = rig(n, Disk::failing_after(budget, Duration::from_millis(300)));
    let jobs: Vec<_> = r.grants.iter().map(|&(w, g)| (w, g, 3)).collect();
    let verdicts = commit_concurrently(&r.sh, &jobs);
    for (f, v) in &verdicts {
        match v {
            Verdict::Disk { error, .. } => assert!(crate::diskio::chain_is_disk_full(error), "frame {f}: {error:#}"),
            other => panic!("frame {f}: acknowledged or refused on a full disk: {other:?}"),
        }
    }
    assert_eq!(r.sh.sched.lock().unwrap().counts().committed, 0);
    assert!(committed_records(r.dir.path()).is_empty(), "records of unacknowledged results");
    assert!(files_in(r.dir.path()).is_empty(), "{:?}", files_in(r.dir.path()));
    std::thread::sleep(Duration::from_millis(350));
    let jobs: Vec<_> = r.grants.iter().map(|&(w, g)| (w, g, 4)).collect();
    let verdicts = commit_concurrently(&r.sh, &jobs);
    assert!(verdicts.iter().all(|(_, v)| matches!(v, Verdict::Committed)), "{verdicts:?}");
    assert_eq!(committed_records(r.dir.path()).len(), n as usize);
}

/// Two results for one key in one batch (a worker's retry while its first
/// upload is still committing, with other stats): the first is committed,
/// the second is judged after it (a duplicate), so the journal holds one
/// record for the key, naming the bytes of its file. A first commit (of
/// another key) leads and waits for the store lock the test holds, so the
/// two are queued together into the second batch.
#[test]
fn a_second_result_for_a_key_in_the_same_batch_waits_for_the_first() {
    let r = rig(2, Disk::default());
    let (w, g) = r.grants[0];
    let (w1, g1) = r.grants[1];
    let held = r.sh.store.lock().unwrap();
    let spawn = |w: u64, g: LeaseGrant, salt: u8| {
        let sh = r.sh.clone();
        std::thread::spawn(move || commit_one(&sh, w, g, salt, &format!("d{salt}")))
    };
    let wait = |what: &str, done: &dyn Fn() -> bool| {
        let t0 = Instant::now();
        while !done() {
            assert!(t0.elapsed() < Duration::from_secs(20), "{what}");
            std::thread::sleep(Duration::from_millis(2));
        }
    };
    let decoy = spawn(w1, g1, 9);
    wait("the first commit leads", &|| r.sh.group.in_flight() == 1 && r.sh.group.queued() == 0);
    let two = [spawn(w, g, 1), spawn(w, g, 2)];
    wait("both attempts queue", &|| r.sh.group.queued() == 2);
    drop(held);
    assert!(matches!(decoy.join().unwrap(), Verdict::Committed));
    let vs: Vec<Verdict> = two.into_iter().map(|t| t.join().unwrap()).collect();
    let committed = vs.iter().filter(|v| matches!(v, Verdict::Committed)).count();
    let duplicates = vs.iter().filter(|v| matches!(v, Verdict::Duplicate)).count();
    assert_eq!((committed, duplicates), (1, 1), "{vs:?}");
    let recs = committed_records(r.dir.path());
    let recs: Vec<&Record> = recs.iter().filter(|x| matches!(x, Record::Committed { key, .. } if *key == g.key)).collect();
    assert_eq!(recs.len(), 1, "{recs:?}");
    let Record::Committed { key, sha256, .. } = recs[0] else { unreachable!() };
    let f = std::fs::read(r.dir.path().join(format!(".sweep/results/{}_{}.bin", key.iteration, key.frame))).unwrap();
    assert_eq!(&sweep_proto::codec::sha256(&f), sha256);
    assert_eq!(files_in(r.dir.path()).len(), 2, "{:?}", files_in(r.dir.path()));
}
