//! Many workers against one coordinator (issue 14, item 4): a load bench,
//! not a timed unit test. `coordinator serve` runs as its own process (so
//! its CPU time and memory are its own, read from /proc), and this process
//! plays N lightweight workers on loopback, each with its own connection:
//! register, then lease → (simulated work, one heartbeat) → submit a small
//! valid result, until the job is done. It prints p50/p99 of the register,
//! lease, heartbeat and commit latencies and the coordinator's CPU and peak
//! memory.
//!
//! ```sh
//! cargo test -p sweep-coordinator --test load -- --ignored --nocapture
//! # knobs: SWEEP_LOAD_WORKERS (1000) SWEEP_LOAD_FRAMES (400) SWEEP_LOAD_ITERATIONS (20)
//! #        SWEEP_LOAD_TASK_MS (300, the simulated render time of a task)
//! ```
//!
//! The job has more open tasks than workers (5 open iterations × frames),
//! and leases are asked with `wait_ms` 0 (no long-poll: "nothing now" comes
//! back at once with a retry-after), so a lease's latency is the
//! coordinator's service time, not a wait for work. Latencies are measured
//! in this process, so they include its own scheduling on the shared cores.
//! The smoke test below runs the same harness with a few workers and checks
//! what must hold whatever the load: every task committed exactly once, the
//! coordinator exits 0.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use sweep_core::{TaskResult, TaskStats};
use sweep_film::FrameBuffer;
use sweep_proto::{PROTOCOL_VERSION, codec, pb};

const BIN: &str = env!("CARGO_BIN_EXE_coordinator");
const SIZE: u32 = 8;

fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cornell-camera/cornell-camera.gltf")
}

fn env_or(k: &str, d: u64) -> u64 {
    std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d)
}

#[derive(Clone, Copy)]
struct Load {
    workers: usize,
    frames: u32,
    iterations: u32,
    task_ms: u64,
}

/// Latencies in milliseconds, by call.
#[derive(Default)]
struct Samples {
    register: Vec<f64>,
    lease: Vec<f64>,
    /// Lease calls answered "nothing now, retry after" (no task pending).
    lease_empty: Vec<f64>,
    heartbeat: Vec<f64>,
    commit: Vec<f64>,
    /// Commits from the first attempt to the acknowledgement (retries included).
    commit_total: Vec<f64>,
    /// Calls refused with a transient error and retried (busy, unavailable),
    /// by call: connect, register, lease, commit.
    retried: [u64; 4],
    /// Results refused as stale (their lease expired while they waited): dropped, the task requeued.
    stale: u64,
}

/// What the workers share while they run: every acknowledged key at once
/// (the kill -9 test compares them with the journal), and a stop flag.
#[derive(Default)]
struct Acks {
    keys: Mutex<Vec<(u32, u32)>>,
    stop: std::sync::atomic::AtomicBool,
}

impl Acks {
    fn stopped(&self) -> bool {
        self.stop.load(std::sync::atomic::Ordering::Relaxed)
    }
}

/// The coordinator process, killed if the bench panics.
struct Serve(Option<Child>);

impl Drop for Serve {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// CPU seconds (user + system) of a process, from /proc/PID/stat.
fn cpu_seconds(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces) in parentheses.
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let (utime, stime): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
    let tck = Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8_lossy(&o.stdout).trim().parse::<f64>().ok())
        .unwrap_or(100.0);
    Some((utime + stime) / tck)
}

/// A `VmHWM:`-style line of /proc/PID/status, in bytes.
fn status_bytes(pid: u32, field: &str) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let l = s.lines().find(|l| l.starts_with(field))?;
    Some(l.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024)
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[(((v.len() - 1) as f64) * p).round() as usize]
}

async fn backoff_sleep(ms: u64) {
    tokio::time::sleep(Duration::from_millis(ms)).await;
}

fn is_transient(s: &tonic::Status) -> bool {
    sweep_proto::ApiError::from(s).is_transient()
}

/// One simulated worker: its own connection, the real protocol, no rendering.
async fn worker(url: String, n: usize, load: Load, out: Arc<Mutex<Samples>>, acks: Arc<Acks>) -> Result<u32, String> {
    let mut local = Samples::default();
    // A thousand connects at once may overflow the listen backlog: retry as a worker would.
    let mut tries = 0;
    let ch = loop {
        match sweep_worker::connect(&url, None, None, None).await {
            Ok(ch) => break ch,
            Err(_) if tries < 20 => {
                tries += 1;
                local.retried[0] += 1;
                backoff_sleep(100 * tries).await;
            }
            Err(e) => return Err(format!("connect: {e:#}")),
        }
    };
    let mut c = sweep_worker::coordinator_client(ch);
    let req = pb::RegisterRequest {
        protocol_version: PROTOCOL_VERSION,
        worker_version: "load".into(),
        hostname: format!("load-{n}"),
        threads: 1,
    };
    let (id, job) = loop {
        let t = Instant::now();
        if local.retried[1] > GIVE_UP as u64 {
            return Err("register: refused too often".into());
        }
        match c.register(req.clone()).await {
            Ok(r) => {
                local.register.push(t.elapsed().as_secs_f64() * 1e3);
                let r = r.into_inner();
                break (r.worker_id, r.job.ok_or("no job info")?);
            }
            Err(s) if is_transient(&s) => {
                local.retried[1] += 1;
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(s) => return Err(format!("register: {s:?}")),
        }
    };
    let mut done = 0u32;
    // Transient errors in a row: past this many (10 s) the coordinator is
    // taken to be gone (it exits once every frame is final and its linger
    // is over, which a worker still asking may miss); the caller's
    // exactly-once check says whether the job really was complete.
    const GIVE_UP: u32 = 50;
    let mut failing = 0u32;
    loop {
        if failing > GIVE_UP || acks.stopped() {
            break;
        }
        let t = Instant::now();
        // wait_ms 0: the coordinator answers at once (no long-poll), so the
        // latency is its service time; the worker then sleeps the retry-after.
        let r = match c.lease_task(pb::LeaseTaskRequest { worker_id: id, wait_ms: 0 }).await {
            Ok(r) => {
                failing = 0;
                r.into_inner()
            }
            Err(s) if is_transient(&s) => {
                failing += 1;
                local.retried[2] += 1;
                tokio::time::sleep(Duration::from_millis(200)).await;
                continue;
            }
            Err(s) => return Err(format!("lease: {s:?}")),
        };
        use pb::lease_task_response::Outcome as O;
        let g = match r.outcome {
            Some(O::Task(g)) => {
                local.lease.push(t.elapsed().as_secs_f64() * 1e3);
                g
            }
            Some(O::Done(_)) => break,
            Some(O::RetryAfterMs(ms)) => {
                local.lease_empty.push(t.elapsed().as_secs_f64() * 1e3);
                tokio::time::sleep(Duration::from_millis(ms.min(1000) as u64)).await;
                continue;
            }
            Some(O::Held(h)) => return Err(format!("job held: {h}")),
            None => return Err("an empty lease response".into()),
        };
        let (Some(k), Some(lease)) = (g.key, g.lease) else { return Err("a grant without key or lease".into()) };
        // The "render": half the task time, a heartbeat naming the lease, the other half.
        tokio::time::sleep(Duration::from_millis(load.task_ms / 2)).await;
        let t = Instant::now();
        let hb = c.heartbeat(pb::HeartbeatRequest { worker_id: id, leases: vec![pb::HeldLease { key: Some(k), lease: Some(lease), preparation: false }] }).await;
        if hb.is_ok() {
            local.heartbeat.push(t.elapsed().as_secs_f64() * 1e3);
        }
        tokio::time::sleep(Duration::from_millis(load.task_ms - load.task_ms / 2)).await;
        let result = TaskResult {
            key: k.into(),
            buffer: FrameBuffer::new(SIZE, SIZE),
            stats: TaskStats { samples: (SIZE * SIZE) as u64, rays: 0, non_finite: 0, seconds: load.task_ms as f64 / 1e3 },
            others: Vec::new(),
            records: Vec::new(),
            counters: Default::default(),
        };
        let data = postcard::to_stdvec(&result).map_err(|e| e.to_string())?;
        let h = pb::ResultHeader {
            worker_id: id,
            key: Some(k),
            lease: Some(lease),
            job_digest: job.job_digest.clone(),
            width: SIZE,
            height: SIZE,
            codec: codec::CODEC_TASK_RESULT.into(),
            total_bytes: data.len() as u64,
            stats: Some(pb::TaskStats::default()),
            lease_tag: g.lease_tag.clone(),
            preparation: false,
        };
        let first = Instant::now();
        let mut tries = 0u32;
        loop {
            tries += 1;
            if acks.stopped() {
                break;
            }
            if tries > 20 * GIVE_UP {
                return Err(format!("submit {k:?}: still refused after {tries} tries"));
            }
            let msgs = codec::result_messages(h.clone(), &data, 1 << 20);
            let t = Instant::now();
            match c.submit_result(tokio_stream::iter(msgs)).await {
                Ok(_) => {
                    acks.keys.lock().unwrap_or_else(|e| e.into_inner()).push((k.iteration, k.frame));
                    local.commit.push(t.elapsed().as_secs_f64() * 1e3);
                    local.commit_total.push(first.elapsed().as_secs_f64() * 1e3);
                    done += 1;
                    break;
                }
                Err(s) if is_transient(&s) => {
                    // RESOURCE_EXHAUSTED carries the coordinator's retry-after, as the real worker obeys.
                    let wait = match sweep_proto::ApiError::from(&s) {
                        sweep_proto::ApiError::Busy { retry_after_ms } => retry_after_ms as u64,
                        _ => 200,
                    };
                    local.retried[3] += 1;
                    tokio::time::sleep(Duration::from_millis(wait)).await;
                }
                Err(s) if s.code() == tonic::Code::FailedPrecondition => {
                    // As the real worker does: the lease is gone, drop the result.
                    local.stale += 1;
                    break;
                }
                Err(s) => return Err(format!("submit {k:?}: {s:?}")),
            }
        }
    }
    let _ = c.deregister(pb::DeregisterRequest { worker_id: id }).await;
    let mut o = out.lock().unwrap_or_else(|e| e.into_inner());
    o.register.extend(local.register);
    o.lease.extend(local.lease);
    o.lease_empty.extend(local.lease_empty);
    o.heartbeat.extend(local.heartbeat);
    o.commit.extend(local.commit);
    o.commit_total.extend(local.commit_total);
    for (a, b) in o.retried.iter_mut().zip(local.retried) {
        *a += b;
    }
    o.stale += local.stale;
    Ok(done)
}

struct Report {
    samples: Samples,
    tasks: u32,
    wall_s: f64,
    cpu_s: f64,
    peak_rss: u64,
    out: PathBuf,
}

/// `coordinator serve` of the bench's job into `out`, once it listens: the process and its URL.
fn start(load: Load, out: &Path, log: &Path) -> (Serve, String) {
    let addr_file = out.join(".sweep/addr");
    let _ = std::fs::remove_file(&addr_file);
    let mut cmd = Command::new(BIN);
    cmd.arg("serve")
        .arg(scene())
        .arg("--out")
        .arg(&out)
        .args(["--integrator", "pt", "--spp", "1", "--seed", "3", "--resolution", &format!("{SIZE}x{SIZE}")])
        .args(["--frames", &format!("0..{}", load.frames), "--iterations", &load.iterations.to_string()])
        .args(["--listen", "127.0.0.1:0", "--linger-ms", "2000"])
        .args(["--max-connections", &(load.workers + 64).to_string(), "--max-workers", &(load.workers + 64).to_string()])
        .env_remove("SWEEP_TOKEN")
        .env_remove("SWEEP_FAULT")
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::from(File::create(log).expect("log file")));
    let serve = Serve(Some(cmd.spawn().expect("coordinator serve")));
    let t = Instant::now();
    let url = loop {
        if let Ok(a) = std::fs::read_to_string(&addr_file) {
            if a.ends_with('\n') {
                break format!("http://{}", a.trim());
            }
        }
        assert!(t.elapsed() < Duration::from_secs(60), "serve did not start\n{}", std::fs::read_to_string(log).unwrap_or_default());
        std::thread::sleep(Duration::from_millis(20));
    };
    (serve, url)
}

fn run(load: Load, dir: &Path) -> Report {
    let out = dir.join("out");
    let log = dir.join("serve.log");
    let (mut serve, url) = start(load, &out, &log);
    let pid = serve.0.as_ref().map(|c| c.id()).unwrap_or(0);
    let cpu0 = cpu_seconds(pid).unwrap_or(0.0);
    let samples = Arc::new(Mutex::new(Samples::default()));
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    let t0 = Instant::now();
    let tasks: u32 = rt.block_on(async {
        let acks = Arc::new(Acks::default());
        let hs: Vec<_> = (0..load.workers).map(|n| tokio::spawn(worker(url.clone(), n, load, samples.clone(), acks.clone()))).collect();
        let mut total = 0;
        for h in hs {
            match h.await {
                Ok(Ok(n)) => total += n,
                Ok(Err(e)) => panic!("a worker failed: {e}\n{}", std::fs::read_to_string(&log).unwrap_or_default()),
                Err(e) => panic!("a worker panicked: {e}"),
            }
        }
        total
    });
    let wall_s = t0.elapsed().as_secs_f64();
    // Read before the process exits (it lingers 2 s after the last frame).
    let cpu_s = cpu_seconds(pid).map(|c| c - cpu0).unwrap_or(f64::NAN);
    let peak_rss = status_bytes(pid, "VmHWM:").unwrap_or(0);
    let mut child = serve.0.take().expect("the coordinator");
    let status = child.wait().expect("wait for serve");
    assert!(status.success(), "serve exited {status:?}\n{}", std::fs::read_to_string(&log).unwrap_or_default());
    let samples = std::mem::take(&mut *samples.lock().unwrap_or_else(|e| e.into_inner()));
    Report { samples, tasks, wall_s, cpu_s, peak_rss, out }
}

fn check_exactly_once(r: &Report, load: Load) {
    let keys = sweep_coordinator::serve::journal_commits(&r.out).expect("journal");
    let set: std::collections::BTreeSet<_> = keys.iter().copied().collect();
    assert_eq!(set.len(), keys.len(), "a key committed twice");
    assert_eq!(set.len() as u32, load.frames * load.iterations);
    assert_eq!(r.tasks, load.frames * load.iterations, "every commit acknowledged once");
}

fn table(r: &mut Report, load: Load) -> String {
    let s = &mut r.samples;
    let mut t = format!(
        "{} workers, {} frames x {} iterations ({} tasks, {} ms each), {}x{} pt results\n\n| call | count | p50 ms | p99 ms | max ms |\n| --- | --- | --- | --- | --- |\n",
        load.workers, load.frames, load.iterations, r.tasks, load.task_ms, SIZE, SIZE
    );
    for (name, v) in [("register", &mut s.register), ("lease (granted)", &mut s.lease), ("lease (nothing pending: retry after)", &mut s.lease_empty), ("heartbeat", &mut s.heartbeat), ("commit (SubmitResult, the attempt that succeeded)", &mut s.commit), ("commit, first attempt to acknowledgement", &mut s.commit_total)] {
        let n = v.len();
        let (p50, p99, max) = (pct(v, 0.5), pct(v, 0.99), pct(v, 1.0));
        t += &format!("| {name} | {n} | {p50:.1} | {p99:.1} | {max:.1} |\n");
    }
    t += &format!(
        "\ncoordinator: {:.2} CPU s over {:.2} s wall ({:.2} cores), peak RSS {:.1} MiB; transient refusals retried (connect / register / lease / commit): {:?}; {} stale results dropped; load average {}\n",
        r.cpu_s,
        r.wall_s,
        r.cpu_s / r.wall_s,
        r.peak_rss as f64 / (1 << 20) as f64,
        s.retried,
        s.stale,
        std::fs::read_to_string("/proc/loadavg").unwrap_or_default().split_whitespace().take(3).collect::<Vec<_>>().join(" ")
    );
    // The group commit (cluster/group_commit.rs), as the last status.json saw it.
    let st: Option<serde_json::Value> =
        std::fs::read(r.out.join(".sweep/status.json")).ok().and_then(|b| serde_json::from_slice(&b).ok());
    if let Some(j) = st.as_ref().and_then(|v| v.get("journal")) {
        let (f, n) = (j["fsyncs"].as_f64().unwrap_or(0.0), j["records"].as_f64().unwrap_or(0.0));
        t += &format!("journal: {n} records in {f} fsyncs ({:.2} records per fsync)\n", n / f.max(1.0));
    }
    t
}

/// The harness with a few workers: exactly-once commits and a clean exit.
#[test]
fn the_load_harness_commits_every_task_once() {
    let d = tempfile::tempdir().expect("tempdir");
    let load = Load { workers: 12, frames: 6, iterations: 2, task_ms: 20 };
    let mut r = run(load, d.path());
    check_exactly_once(&r, load);
    assert_eq!(r.samples.register.len(), load.workers);
    assert_eq!(r.samples.commit.len() as u32, load.frames * load.iterations);
    // CPU time is counted in clock ticks (10 ms): this small job's share of
    // the coordinator's may be zero ticks, so only finite, not positive.
    assert!(r.peak_rss > 0 && r.cpu_s.is_finite() && r.cpu_s >= 0.0, "the coordinator's /proc figures were read: {} B, {} s", r.peak_rss, r.cpu_s);
    eprintln!("{}", table(&mut r, load));
}

#[test]
#[ignore = "a load bench: cargo test -p sweep-coordinator --test load -- --ignored --nocapture"]
fn a_thousand_workers() {
    let d = tempfile::tempdir().expect("tempdir");
    let load = Load {
        workers: env_or("SWEEP_LOAD_WORKERS", 1000) as usize,
        frames: env_or("SWEEP_LOAD_FRAMES", 400) as u32,
        iterations: env_or("SWEEP_LOAD_ITERATIONS", 20) as u32,
        task_ms: env_or("SWEEP_LOAD_TASK_MS", 300),
    };
    let mut r = run(load, d.path());
    check_exactly_once(&r, load);
    println!("{}", table(&mut r, load));
}

/// The group commit across kill -9 (cluster/group_commit.rs): many workers
/// commit at once, the coordinator is killed with SIGKILL while they do, and
/// every result a worker had been acknowledged is in the journal with its
/// file (or already merged); no file in `results/` lacks a record after the
/// restart; and the resumed job finishes with every task committed once.
#[test]
fn every_acknowledged_result_survives_kill_9() {
    let d = tempfile::tempdir().expect("tempdir");
    let load = Load { workers: 48, frames: 8, iterations: 30, task_ms: 10 };
    let out = d.path().join("out");
    let log = d.path().join("serve.log");
    let (mut serve, url) = start(load, &out, &log);
    let acks = Arc::new(Acks::default());
    let samples = Arc::new(Mutex::new(Samples::default()));
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    let kill_at = 90;
    rt.block_on(async {
        let hs: Vec<_> = (0..load.workers).map(|n| tokio::spawn(worker(url.clone(), n, load, samples.clone(), acks.clone()))).collect();
        let t = Instant::now();
        while acks.keys.lock().unwrap().len() < kill_at {
            assert!(t.elapsed() < Duration::from_secs(120), "too few commits\n{}", std::fs::read_to_string(&log).unwrap_or_default());
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        // SIGKILL in the middle of the commits (Child::kill sends it).
        if let Some(c) = serve.0.as_mut() {
            c.kill().expect("kill -9");
            let _ = c.wait();
        }
        acks.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for h in hs {
            let _ = h.await;
        }
    });
    let acked: std::collections::BTreeSet<(u32, u32)> = acks.keys.lock().unwrap().iter().copied().collect();
    assert!(acked.len() >= kill_at);
    let state = out.join(".sweep");
    let bytes = std::fs::read(state.join("journal.log")).expect("journal");
    let journal = sweep_job::journal::decode(&bytes).expect("a journal that decodes (a torn tail is cut)");
    let merged = sweep_coordinator::accum::peek_merged(&state);
    let mut records = std::collections::BTreeMap::new();
    for r in &journal.records {
        if let sweep_job::journal::Record::Committed { key, sha256, .. } = r {
            records.entry((key.iteration, key.frame)).or_insert(*sha256);
        }
    }
    for &(i, f) in &acked {
        let sha = records.get(&(i, f)).unwrap_or_else(|| panic!("{i}_{f} was acknowledged but is not in the journal"));
        if i >= merged {
            let b = std::fs::read(state.join(format!("results/{i}_{f}.bin"))).unwrap_or_else(|e| panic!("{i}_{f}: acknowledged, its file is gone: {e}"));
            assert_eq!(&codec::sha256(&b), sha, "{i}_{f}: the file is not the journaled result");
        }
    }
    // The restart: whatever was renamed into place without its record is
    // removed, and the job finishes.
    let (serve2, url) = start(load, &out, &log);
    let mut serve2 = serve2;
    for e in std::fs::read_dir(state.join("results")).expect("results") {
        let name = e.expect("entry").file_name().to_string_lossy().into_owned();
        let key = name.strip_suffix(".bin").and_then(|s| s.split_once('_')).and_then(|(i, f)| Some((i.parse().ok()?, f.parse().ok()?)));
        if let Some(k) = key {
            assert!(records.contains_key(&k), "{name}: a result file no record names survived the restart");
        }
    }
    let samples = Arc::new(Mutex::new(Samples::default()));
    let acks2 = Arc::new(Acks::default());
    rt.block_on(async {
        let hs: Vec<_> = (0..load.workers).map(|n| tokio::spawn(worker(url.clone(), n, load, samples.clone(), acks2.clone()))).collect();
        for h in hs {
            h.await.expect("worker").expect("worker ran");
        }
    });
    let status = serve2.0.take().expect("serve").wait().expect("wait");
    assert!(status.success(), "{}", std::fs::read_to_string(&log).unwrap_or_default());
    let keys = sweep_coordinator::serve::journal_commits(&out).expect("journal");
    let set: std::collections::BTreeSet<_> = keys.iter().map(|k| (k.iteration, k.frame)).collect();
    assert_eq!(set.len() as u32, load.frames * load.iterations, "every task committed");
    assert!(acked.is_subset(&set));
}
