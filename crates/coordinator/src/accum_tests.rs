//! accum.rs against the all-in-memory merge: the same bits at any bound,
//! a crash or a full disk at any byte of a merge leaves one whole
//! generation, and the earlier version's snapshot converts.

use std::collections::BTreeMap;
use std::time::Duration;

use super::*;

const W: u32 = 6;
const H: u32 = 5;
const FRAMES: u32 = 7;

/// Knuth's MMIX LCG: fixed test data.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    /// Values over six orders of magnitude, so that the order of additions shows in the bits.
    fn value(&mut self) -> f64 {
        (self.next() % 1000) as f64 * [1e-3, 1.0, 1e3][(self.next() % 3) as usize] + 0.1
    }
}

/// Iteration `it`'s additions, as a windowed result makes them: for each
/// task frame f in order, into f and its neighbours f ± 2, pixel by pixel.
fn additions(it: u32) -> Vec<(u32, Vec<(usize, [f64; 3])>)> {
    let mut r = Lcg(1000 + it as u64);
    let mut out = Vec::new();
    for f in 0..FRAMES {
        for g in f.saturating_sub(2)..(f + 3).min(FRAMES) {
            let px = (0..12).map(|_| ((r.next() % (W * H) as u64) as usize, [r.value(), r.value(), r.value()])).collect();
            out.push((g, px));
        }
    }
    out
}

fn reports(it: u32) -> BTreeMap<u32, FrameReport> {
    (0..FRAMES).map(|f| (f, FrameReport { frame: f, iterations: it, ..Default::default() })).collect()
}

/// The reference: every accumulator in memory, the same additions in the same order.
fn in_memory(iterations: u32) -> BTreeMap<u32, Vec<u64>> {
    let mut acc: BTreeMap<u32, FrameBuffer> = (0..FRAMES).map(|f| (f, FrameBuffer::new(W, H))).collect();
    for it in 0..iterations {
        for (g, px) in additions(it) {
            for (i, c) in px {
                acc.get_mut(&g).unwrap().add_f64(i, c);
            }
        }
    }
    acc.into_iter().map(|(f, b)| (f, bits(&b))).collect()
}

fn bits(b: &FrameBuffer) -> Vec<u64> {
    b.px.iter().flat_map(|p| p.map(f64::to_bits)).collect()
}

fn open(dir: &Path, disk: Disk, frames_in_memory: u64) -> Accumulators {
    Accumulators::open(dir, disk, 0..FRAMES, W, H, frames_in_memory * frame_bytes(W, H)).unwrap().0
}

/// Merge iteration `it`; the images `commit` hands out are collected.
fn merge(a: &mut Accumulators, it: u32, images: &mut BTreeMap<u32, Vec<u64>>) -> Result<(), AccError> {
    assert_eq!(a.merged(), it);
    for (g, px) in additions(it) {
        a.add(g, |b| {
            for (i, c) in &px {
                b.add_f64(*i, *c);
            }
        })?;
    }
    a.commit(&reports(it + 1), |f, b| {
        images.insert(f, bits(b));
        Ok(())
    })
}

/// The accumulators' sums as a reopened store reads them from disk.
fn on_disk(dir: &Path) -> (u32, BTreeMap<u32, Vec<u64>>) {
    let mut a = open(dir, Disk::default(), 1);
    let merged = a.merged();
    let mut out = BTreeMap::new();
    for f in 0..FRAMES {
        out.insert(f, bits(&a.slot(f).unwrap().buf));
    }
    (merged, out)
}

/// At every bound from one frame in memory to all of them, three merged
/// iterations give the in-memory merge's bits, in the images handed out
/// and in the files a restart reads; a bound below the job spills and
/// reads back, and only the committed generation's files remain.
#[test]
fn any_bound_gives_the_bits_of_the_in_memory_merge() {
    let want = in_memory(3);
    for frames_in_memory in [1, 2, 3, 5, FRAMES as u64] {
        let d = tempfile::tempdir().unwrap();
        let mut a = open(d.path(), Disk::default(), frames_in_memory);
        let mut images = BTreeMap::new();
        for it in 0..3 {
            merge(&mut a, it, &mut images).unwrap();
            if it == 0 && frames_in_memory == 5 {
                // A window of 5 frames slides over 5 slots: least recently
                // used eviction writes out only frames 0 and 1, which no
                // later result touches, and the commit reads them back once.
                assert_eq!((a.spills, a.loads), (2, 2));
            }
        }
        assert_eq!(images, want, "images, {frames_in_memory} in memory");
        assert!(a.resident() <= frames_in_memory as usize);
        if frames_in_memory < FRAMES as u64 {
            assert!(a.spills > 0 && a.loads > 0, "{frames_in_memory} in memory: {} spills, {} loads", a.spills, a.loads);
        } else {
            assert_eq!((a.spills, a.loads), (0, 0));
        }
        drop(a);
        assert_eq!(on_disk(d.path()), (3, want.clone()), "{frames_in_memory} in memory");
        let mut names: Vec<String> =
            std::fs::read_dir(d.path().join("accum")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        let mut expect: Vec<String> = (0..FRAMES).map(|f| file_name(f, 3)).chain([INDEX.to_string()]).collect();
        expect.sort();
        assert_eq!(names, expect);
    }
}

/// A crash at any byte of a merge (the disk stops taking writes there and
/// the process dies without cleaning up) leaves, for a restart, exactly the
/// sums before that merge or after it, never a mixture; and the merge run
/// again from the restart gives the in-memory bits. The budgets cover every
/// write of iteration 1's merge (spills, files, index) at two frames in memory.
#[test]
fn a_crash_at_any_byte_of_a_merge_leaves_one_whole_generation() {
    let (one, two, three) = (in_memory(1), in_memory(2), in_memory(3));
    // Bytes iteration 1's merge writes at most: its spills, every frame's
    // file, the index (a few kB), measured on a disk that never fills.
    let d = tempfile::tempdir().unwrap();
    let mut a = open(d.path(), Disk::default(), 2);
    merge(&mut a, 0, &mut BTreeMap::new()).unwrap();
    let spills = a.spills;
    merge(&mut a, 1, &mut BTreeMap::new()).unwrap();
    assert!(a.spills > spills, "the merge must spill");
    let total = (a.spills - spills + FRAMES as u64) * frame_bytes(W, H) + std::fs::metadata(d.path().join("accum").join(INDEX)).unwrap().len();
    drop(a);
    let mut seen = [false; 2];
    // Two budgets a frame file, several inside the index.
    let step = frame_bytes(W, H) * 2 / 3;
    let mut budget = 0;
    while budget < total + step {
        let d = tempfile::tempdir().unwrap();
        let mut a = open(d.path(), Disk::default(), 2);
        merge(&mut a, 0, &mut BTreeMap::new()).unwrap();
        drop(a);
        let mut a = open(d.path(), Disk::failing_after(budget, Duration::from_secs(3600)), 2);
        let r = merge(&mut a, 1, &mut BTreeMap::new());
        drop(a); // the crash: no abort, no cleanup
        let (merged, sums) = on_disk(d.path());
        match merged {
            1 => {
                assert!(r.is_err(), "budget {budget}: the merge succeeded but the index names generation 1");
                assert_eq!(sums, one, "budget {budget}");
                seen[0] = true;
            }
            2 => {
                assert_eq!(sums, two, "budget {budget}");
                seen[1] = true;
            }
            m => panic!("budget {budget}: generation {m}"),
        }
        // The restart merges iteration 1 again (from generation 1) or goes on.
        let mut a = open(d.path(), Disk::default(), 2);
        for it in a.merged()..3 {
            merge(&mut a, it, &mut BTreeMap::new()).unwrap();
        }
        drop(a);
        assert_eq!(on_disk(d.path()), (3, three.clone()), "budget {budget}");
        budget += step;
    }
    assert_eq!(seen, [true, true], "both outcomes must occur over the budgets");
}

/// A full disk in the middle of a spill: the error is a write (retryable,
/// recognised as a full disk), `abort` drops the half-merged generation and
/// its files, and once the disk takes writes again the same merge gives
/// the in-memory bits; nothing committed was lost meanwhile.
#[test]
fn a_full_disk_while_spilling_is_retried_from_the_committed_generation() {
    let d = tempfile::tempdir().unwrap();
    let mut a = open(d.path(), Disk::default(), 2);
    merge(&mut a, 0, &mut BTreeMap::new()).unwrap();
    drop(a);
    // Half a frame more, then full for 200 ms: the first spill of the merge fails.
    let disk = Disk::failing_after(frame_bytes(W, H) / 2, Duration::from_millis(200));
    let mut a = open(d.path(), disk, 2);
    let e = merge(&mut a, 1, &mut BTreeMap::new()).unwrap_err();
    assert!(matches!(e, AccError::Write { .. }) && e.is_retryable(), "{e}");
    assert_eq!(a.spills, 0, "the failing write was the first spill");
    assert!(crate::diskio::chain_is_disk_full(&anyhow::Error::new(e)));
    a.abort();
    assert_eq!(a.merged(), 1);
    let stray = std::fs::read_dir(d.path().join("accum")).unwrap().filter_map(|e| parse_name(&e.unwrap().file_name().to_string_lossy())).filter(|(_, g)| *g != 1).count();
    assert_eq!(stray, 0, "abort leaves only generation 1's files");
    // Still full: the retry fails the same way, and is aborted again.
    assert!(merge(&mut a, 1, &mut BTreeMap::new()).is_err());
    a.abort();
    std::thread::sleep(Duration::from_millis(250));
    let mut images = BTreeMap::new();
    merge(&mut a, 1, &mut images).unwrap();
    assert_eq!(images, in_memory(2));
    drop(a);
    assert_eq!(on_disk(d.path()), (2, in_memory(2)));
}

/// A file that does not match the index is refused at open, as corruption
/// (not retried), naming the file.
#[test]
fn a_corrupt_file_is_refused_at_open() {
    let d = tempfile::tempdir().unwrap();
    let mut a = open(d.path(), Disk::default(), 2);
    merge(&mut a, 0, &mut BTreeMap::new()).unwrap();
    drop(a);
    let p = d.path().join("accum").join(file_name(3, 1));
    let mut b = std::fs::read(&p).unwrap();
    b[10] ^= 1;
    std::fs::write(&p, b).unwrap();
    let e = Accumulators::open(d.path(), Disk::default(), 0..FRAMES, W, H, 1 << 20).unwrap_err();
    let m = format!("{e:#}");
    assert!(m.contains("frame_3.1.acc") && m.contains("checksum"), "{m}");
}

/// The single snapshot an earlier version wrote converts into one file a
/// frame (the same bits, the same reports), and merging goes on from it.
#[test]
fn an_earlier_versions_snapshot_converts() {
    let d = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(d.path().join("accum")).unwrap();
    let mut acc: BTreeMap<u32, FrameBuffer> = (0..FRAMES).map(|f| (f, FrameBuffer::new(W, H))).collect();
    for (g, px) in additions(0) {
        for (i, c) in px {
            acc.get_mut(&g).unwrap().add_f64(i, c);
        }
    }
    let mut reps = reports(1);
    reps.get_mut(&4).unwrap().task_seconds = vec![1.5];
    crate::journal::write_snapshot(&Disk::default(), d.path(), 1, &acc, &reps).unwrap();
    let (mut a, got) = Accumulators::open(d.path(), Disk::default(), 0..FRAMES, W, H, 2 * frame_bytes(W, H)).unwrap();
    assert_eq!(a.merged(), 1);
    assert_eq!(got[&4].task_seconds, vec![1.5]);
    assert!(!crate::journal::snapshot_path(d.path()).exists(), "the snapshot is converted, then removed");
    merge(&mut a, 1, &mut BTreeMap::new()).unwrap();
    drop(a);
    assert_eq!(on_disk(d.path()), (2, in_memory(2)));
}
