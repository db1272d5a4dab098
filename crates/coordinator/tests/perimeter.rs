//! The service's perimeter (issue 13): the job-folder lock, a full disk, a
//! coordinator restart with results in flight, and hostile clients. Real
//! processes and in-process coordinators, on 127.0.0.1 only, every loop
//! bounded in count and time. The oracle stays determinism: whatever
//! happened, the frames equal an undisturbed render byte for byte and each
//! task is committed once.

use std::net::SocketAddr;
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use sweep_coordinator::cluster::{Outcome, ServeConfig};
use sweep_coordinator::error::ServeError;
use sweep_coordinator::serve::ServeOptions;
use sweep_proto::pb;
use sweep_proto::{PROTOCOL_VERSION, codec};
use tonic::Code;

mod common;
use common::*;

/// Item 2: a second coordinator on a job folder in use is refused with exit
/// 2 and one line naming the holder, and the first finishes undisturbed.
/// (Before the lock, the second one's journal appends interleaved with the
/// first's and its merger deleted the first's result files.)
#[test]
fn a_second_coordinator_on_the_same_folder_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(2, 2);
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &[], "serve");
    for cmd in ["serve", "render"] {
        let o = Command::new(BIN)
            .arg(cmd)
            .arg(scene())
            .arg("--out")
            .arg(&out)
            .args(&f)
            .args(if cmd == "serve" { &["--listen", "127.0.0.1:0"][..] } else { &[] })
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {err}");
        let last = err.lines().last().unwrap_or("");
        assert!(
            last.starts_with("error: ") && last.contains("another coordinator (pid") && last.contains("--out"),
            "{cmd}: {err}"
        );
    }
    let mut w = worker(d.path(), &url, "W", "", &[]);
    assert!(s.wait(Duration::from_secs(60)).success(), "{}", s.log());
    assert!(w.wait(Duration::from_secs(30)).success());
    assert_same_frames(&r, &out, 2);
    assert_exactly_once(&out, 2, 2);
}

/// Item 3: the disk fills up mid-job (the fault seam: 60 kB more, then
/// every write fails with ENOSPC for 1.5 s). The coordinator logs it, the
/// status says "disk full: …", the worker keeps its result, backs off and
/// retries without registering again; nothing acknowledged is lost and no
/// temporary file is left; the frames equal the undisturbed render.
#[test]
fn a_full_disk_pauses_the_job_and_loses_nothing() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(3, 3);
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let env = [("SWEEP_FAULT", "disk_full_after_bytes=60000,disk_full_ms=1500")];
    let (mut s, url) = serve_with_env(d.path(), &out, &f, "127.0.0.1:0", &[], &env, "serve");
    let mut w = worker(d.path(), &url, "W", "", &[]);
    let seen = wait_for_disk_full(&url, &s, &w);
    assert_eq!(seen["state"], "held");
    assert!(s.wait(Duration::from_secs(90)).success(), "{}", s.log());
    assert!(w.wait(Duration::from_secs(30)).success(), "{}", w.log());
    let log = s.log();
    assert!(log.contains("disk full") && log.contains("commits are paused"), "{log}");
    assert!(log.contains("commits resume"), "{log}");
    assert_eq!(w.log().matches("joined").count(), 1, "the worker registered again:\n{}", w.log());
    assert_same_frames(&r, &out, 3);
    assert_exactly_once(&out, 3, 3);
    assert_no_temporary_files(&out);
}

/// The first status that says "disk full: …" (its hold reason).
fn wait_for_disk_full(url: &str, s: &Proc, w: &Proc) -> serde_json::Value {
    let mut seen = None;
    wait_until(
        "the status to say disk full",
        Duration::from_secs(60),
        || {
            seen = status(url, None).filter(|st| st["hold_reason"].as_str().is_some_and(|h| h.starts_with("disk full: ")));
            seen.is_some()
        },
        &[s, w],
    );
    seen.unwrap()
}

/// No temporary file of a failed write is left in the job folder.
fn assert_no_temporary_files(out: &std::path::Path) {
    for dir in [out.to_path_buf(), out.join(".sweep"), out.join(".sweep/results"), out.join(".sweep/accum")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let n = e.unwrap().file_name().to_string_lossy().into_owned();
            assert!(!n.contains(".tmp."), "temporary file left: {}/{n}", dir.display());
        }
    }
}

/// Issue 14 item 2: the disk fills up in the middle of the merger's first
/// spill (one accumulator of three in memory). The fault seam lets through
/// what the job writes before its first merge (manifest, lease key,
/// journal records and result files of iteration 0, sized from the
/// reference render's folder, the same job), then half an accumulator
/// file, then fails every write for 1.5 s. The worker submits 300 ms apart,
/// so the merge is the only writer then. The merge is undone and retried
/// (its result files kept), the status and the log say "disk full:
/// accumulators …", and the frames equal the all-in-memory render bit for
/// bit; each task is committed once and no temporary file is left.
#[test]
fn a_full_disk_while_spilling_accumulators_loses_nothing() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(3, 3);
    let r = reference(d.path(), &f);
    let state = r.join(".sweep");
    let len = |n: &str| std::fs::metadata(state.join(n)).unwrap().len();
    let journal = sweep_job::journal::decode(&std::fs::read(state.join("journal.log")).unwrap()).unwrap();
    // Started, then iteration 0's three commits (one worker renders in frame order).
    let records: u64 = journal.records[..4].iter().map(|r| sweep_job::journal::encode(r).len() as u64).sum();
    let frame = 32 * 32 * 24;
    // A pt result is its dense buffer, postcard-encoded, and a few dozen bytes.
    let before_merge = len("manifest.json") + len("lease.key") + records + 3 * (frame + 40);
    let fault = format!("disk_full_after_bytes={},disk_full_ms=1500", before_merge + frame / 2);
    let out = d.path().join("out");
    let env = [("SWEEP_FAULT", fault.as_str())];
    let one = frame.to_string();
    let (mut s, url) = serve_with_env(d.path(), &out, &f, "127.0.0.1:0", &["--accumulator-memory", &one], &env, "serve");
    let mut w = worker(d.path(), &url, "W", "delay_submit_ms=300", &[]);
    let seen = wait_for_disk_full(&url, &s, &w);
    let reason = seen["hold_reason"].as_str().unwrap().to_string();
    assert!(reason.starts_with("disk full: accumulators and frames: ") && reason.contains(".acc"), "{reason}");
    assert!(s.wait(Duration::from_secs(90)).success(), "{}", s.log());
    assert!(w.wait(Duration::from_secs(30)).success(), "{}", w.log());
    let log = s.log();
    assert!(log.contains("commits are paused") && log.contains("commits resume"), "{log}");
    assert_same_frames(&r, &out, 3);
    assert_exactly_once(&out, 3, 3);
    assert_no_temporary_files(&out);
}

/// Issue 14: a folder left mid-iteration by an earlier version. The
/// manifest records the result codec now. One that records another codec,
/// with committed results not yet merged, is refused with exit 2 and one
/// line before anything in the folder changes (before, the resume failed
/// at the merge). One that records none (the earlier format) is resumed
/// when its results read as this version's, and then records the codec;
/// the frames equal the undisturbed render.
#[test]
fn a_folder_of_another_result_codec_is_refused_before_its_merge() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(3, 2);
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let listen = format!("127.0.0.1:{}", free_port());
    let (mut s1, url) = serve(d.path(), &out, &f, &listen, &[], "serve1");
    let mut w = worker(d.path(), &url, "W", "delay_submit_ms=400", &[]);
    wait_until(
        "a commit",
        Duration::from_secs(30),
        || sweep_coordinator::serve::journal_commits(&out).is_ok_and(|k| !k.is_empty()),
        &[&s1, &w],
    );
    s1.kill9();
    let n = sweep_coordinator::serve::journal_commits(&out).unwrap().len();
    assert!((1..3).contains(&n), "{n} commits: iteration 0 must be committed in part, not merged");
    let mpath = out.join(".sweep/manifest.json");
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&mpath).unwrap()).unwrap();
    assert_eq!((m["format"].as_u64(), m["codec"].as_str()), (Some(2), Some(codec::CODEC_TASK_RESULT)));
    // Another codec recorded (version 2, before the pixel sections were
    // deflated): refused, nothing touched.
    let mut other = m.clone();
    other["codec"] = "postcard-task-result-2".into();
    std::fs::write(&mpath, serde_json::to_vec_pretty(&other).unwrap()).unwrap();
    let touched = |p: &std::path::Path| std::fs::read_dir(p).unwrap().map(|e| e.unwrap().file_name()).collect::<std::collections::BTreeSet<_>>();
    let before = (std::fs::read(out.join(".sweep/journal.log")).unwrap(), std::fs::read(&mpath).unwrap(), touched(&out.join(".sweep/results")));
    let o = Command::new(BIN).arg("serve").arg(scene()).arg("--out").arg(&out).args(&f).args(["--listen", "127.0.0.1:0"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.starts_with("error: ") && last.contains(&format!("{n} committed result(s) not yet merged")) && last.contains("postcard-task-result-2") && last.contains("finish the render with the version that started it"),
        "{err}"
    );
    let after = (std::fs::read(out.join(".sweep/journal.log")).unwrap(), std::fs::read(&mpath).unwrap(), touched(&out.join(".sweep/results")));
    assert!(before == after, "the refused resume changed the folder");
    // None recorded, format 1: the results read as this version's, so it resumes.
    let mut earlier = m.clone();
    earlier.as_object_mut().unwrap().remove("codec");
    earlier["format"] = 1.into();
    std::fs::write(&mpath, serde_json::to_vec_pretty(&earlier).unwrap()).unwrap();
    let (mut s2, _) = serve(d.path(), &out, &f, &listen, &[], "serve2");
    assert!(s2.wait(Duration::from_secs(90)).success(), "{}\n{}", s2.log(), w.log());
    assert!(w.wait(Duration::from_secs(30)).success());
    assert_same_frames(&r, &out, 3);
    assert_exactly_once(&out, 3, 2);
    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&mpath).unwrap()).unwrap();
    assert_eq!((m["format"].as_u64(), m["codec"].as_str()), (Some(2), Some(codec::CODEC_TASK_RESULT)));
}

/// Item 7: the coordinator is killed while a worker holds a finished result
/// (it waits 1.5 s before uploading) and is started again on the same
/// folder and port. The worker registers again and uploads the result under
/// its old lease: it is accepted (its lease tag verifies) instead of being
/// thrown away. A temporary file left by the killed run is removed at start.
#[test]
fn a_result_in_flight_survives_a_coordinator_restart() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(2, 2);
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let listen = format!("127.0.0.1:{}", free_port());
    let (mut s1, url) = serve(d.path(), &out, &f, &listen, &[], "serve1");
    let mut w = worker(d.path(), &url, "W", "delay_submit_ms=1500", &[]);
    wait_until(
        "W to hold a lease",
        Duration::from_secs(30),
        || {
            status(&url, None).is_some_and(|s| {
                s["workers"].as_array().into_iter().flatten().any(|w| !w["leases"].as_array().unwrap().is_empty())
            })
        },
        &[&s1, &w],
    );
    s1.kill9();
    let orphan = out.join(".frame_0000.exr.99999.tmp.exr");
    std::fs::write(&orphan, b"debris of a killed run").unwrap();
    let (mut s2, _) = serve(d.path(), &out, &f, &listen, &[], "serve2");
    assert!(s2.wait(Duration::from_secs(90)).success(), "{}\n{}", s2.log(), w.log());
    assert!(w.wait(Duration::from_secs(30)).success());
    assert!(!orphan.exists(), "the orphan temporary file is still there");
    let log = s2.log();
    assert!(log.contains("a result leased before the restart: accepted"), "{log}\n{}", w.log());
    assert!(!w.log().contains("result refused"), "{}", w.log());
    assert_same_frames(&r, &out, 2);
    assert_exactly_once(&out, 2, 2);
}

// ---------------------------------------------------------------- in-process

const WORKER_TOKEN: &str = "w0rker-t0ken-9f2c41d7";
const OPERATOR_TOKEN: &str = "0perator-t0ken-77ab03e1";

/// A coordinator in this process (so that its limits can be set small).
struct Local {
    thread: Option<std::thread::JoinHandle<Result<Outcome, ServeError>>>,
    url: String,
    addr: SocketAddr,
    _dir: tempfile::TempDir,
}

fn local(cfg: ServeConfig, frames: u32, iterations: u32) -> Local {
    let dir = tempfile::tempdir().unwrap();
    let sc = Arc::new(sweep_scene::load(&scene()).unwrap());
    let fl = sweep_coordinator::cli::RenderFlags {
        integrator: Some("pt".into()),
        resolution: Some("16x16".into()),
        spp: Some(1),
        frames: Some(format!("0..{frames}")),
        iterations: Some(iterations),
        ..Default::default()
    };
    let settings = sweep_coordinator::resolve_settings(&sc, &fl).unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let out = dir.path().join("out");
    let opts = ServeOptions {
        listen: "127.0.0.1:0".into(),
        cfg,
        tls: None,
        on_listening: Some(Box::new(move |a| tx.send(a).unwrap())),
    };
    let thread = std::thread::spawn(move || sweep_coordinator::serve::serve(&scene(), sc, settings, &out, opts));
    let addr = rx.recv_timeout(Duration::from_secs(30)).expect("listening");
    Local { thread: Some(thread), url: format!("http://{addr}"), addr, _dir: dir }
}

impl Local {
    fn join(&mut self, timeout: Duration) -> Outcome {
        let t = Instant::now();
        let h = self.thread.take().unwrap();
        while !h.is_finished() {
            assert!(t.elapsed() < timeout, "the coordinator did not finish within {timeout:?}");
            std::thread::sleep(Duration::from_millis(20));
        }
        h.join().unwrap().unwrap()
    }
}

fn cfg() -> ServeConfig {
    ServeConfig {
        heartbeat_ms: 100,
        lease_ms: 2000,
        backoff_base_ms: 20,
        token: Some(WORKER_TOKEN.into()),
        operator_token: Some(OPERATOR_TOKEN.into()),
        linger_ms: 300,
        ..ServeConfig::default()
    }
}

async fn client(url: &str, token: &str) -> sweep_worker::Client {
    sweep_worker::coordinator_client(sweep_worker::connect(url, Some(token), None, None).await.unwrap())
}
async fn control(url: &str, token: &str) -> sweep_worker::ControlClient {
    sweep_worker::control_client(sweep_worker::connect(url, Some(token), None, None).await.unwrap())
}

fn reg(host: &str) -> pb::RegisterRequest {
    pb::RegisterRequest {
        protocol_version: PROTOCOL_VERSION,
        worker_version: "test".into(),
        hostname: host.into(),
        threads: 1,
    }
}

/// One honest in-process worker (the real loop) to the end of the job.
async fn honest_worker(url: String, name: &str) -> sweep_worker::JoinReport {
    let (_tx, rx) = tokio::sync::watch::channel(false);
    let mut a = sweep_worker::JoinArgs::new(url);
    a.threads = Some(1);
    a.token = Some(WORKER_TOKEN.into());
    a.cache = Some(std::env::temp_dir().join(format!("sweep-perimeter-cache-{}", std::process::id())));
    a.name = Some(name.into());
    a.give_up_after = 20;
    sweep_worker::Worker::new(a, rx).unwrap().run().await.unwrap()
}

/// Item 4: idle sockets and idle result streams cannot freeze the job.
/// 12 raw TCP connections that never speak (8 allowed in all) are closed
/// at the handshake deadline; 6 SubmitResult streams that never send a
/// message (2 upload slots) hold no slot and are closed at the stream
/// deadline with UNAVAILABLE; an honest worker finishes the job meanwhile.
#[test]
fn idle_sockets_and_idle_streams_cannot_freeze_the_job() {
    use std::io::Read;
    let mut l = local(
        ServeConfig { max_connections: 8, handshake_ms: 400, upload_idle_ms: 400, max_uploads: 2, ..cfg() },
        3,
        2,
    );
    let t = Instant::now();
    let mut socks: Vec<std::net::TcpStream> = (0..12).map(|_| std::net::TcpStream::connect(l.addr).unwrap()).collect();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let url = l.url.clone();
    let (idle_codes, report) = rt.block_on(async move {
        let c = client(&url, WORKER_TOKEN).await;
        let mut idle = Vec::new();
        let mut senders = Vec::new();
        for _ in 0..6 {
            let (tx, rx) = tokio::sync::mpsc::channel::<pb::ResultChunk>(1);
            senders.push(tx);
            let mut c = c.clone();
            idle.push(tokio::spawn(async move {
                c.submit_result(tokio_stream::wrappers::ReceiverStream::new(rx)).await.map(|_| ())
            }));
        }
        // A figure, not a check (speed targets live in benchmarks): Register
        // round trips on an accepted socket with TCP_NODELAY set (issue 13
        // measured 44-48 ms without it, from Nagle + delayed ACK).
        // One channel for both, warmed up first: while the idle sockets hold
        // every slot, a new connection waits in the backlog (≤ 400 ms here).
        let ch = sweep_worker::connect(&url, Some(WORKER_TOKEN), None, None).await.unwrap();
        let (mut rc, mut sc) = (sweep_worker::coordinator_client(ch.clone()), sweep_worker::control_client(ch));
        sc.get_status(pb::GetStatusRequest {}).await.unwrap();
        let t0 = Instant::now();
        for i in 0..5 {
            rc.register(reg(&format!("probe{i}"))).await.unwrap();
        }
        let reg_ms = t0.elapsed().as_secs_f64() * 1e3 / 5.0;
        let t0 = Instant::now();
        for _ in 0..5 {
            sc.get_status(pb::GetStatusRequest {}).await.unwrap();
        }
        eprintln!("round trips: Register {reg_ms:.2} ms, GetStatus {:.2} ms (mean of 5)", t0.elapsed().as_secs_f64() * 1e3 / 5.0);
        let report = honest_worker(url.clone(), "honest").await;
        let mut codes = Vec::new();
        for h in idle {
            codes.push(h.await.unwrap().unwrap_err().code());
        }
        drop(senders);
        (codes, report)
    });
    assert_eq!(l.join(Duration::from_secs(60)), Outcome::Done);
    assert_eq!(report.committed, 6, "{report:?}");
    assert!(idle_codes.iter().all(|c| *c == Code::Unavailable), "{idle_codes:?}");
    // Every idle raw socket was closed by the server (EOF or reset), not
    // kept (the server may first send its HTTP/2 SETTINGS).
    for s in &mut socks {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut b = [0u8; 256];
        let t = Instant::now();
        loop {
            match s.read(&mut b) {
                Ok(0) | Err(_) => break,
                Ok(_) => assert!(t.elapsed() < Duration::from_secs(5), "an idle socket stayed open"),
            }
        }
    }
    eprintln!("12 idle sockets and 6 idle streams: job done in {:.2} s", t.elapsed().as_secs_f64());
}

fn grant(r: pb::LeaseTaskResponse) -> pb::TaskGrant {
    match r.outcome {
        Some(pb::lease_task_response::Outcome::Task(g)) => g,
        o => panic!("no task: {o:?}"),
    }
}

/// Item 4 and 5: oversized fields, a full worker table, forged failure
/// reports, a worker's token asking an operator's action, an unknown enum
/// value, and results with values no task can produce are each refused
/// with the documented code; the job is unharmed and finishes.
#[test]
fn hostile_fields_roles_and_impossible_results_are_refused() {
    let mut l = local(ServeConfig { max_workers: 4, lease_ms: 20_000, ..cfg() }, 2, 1);
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let url = l.url.clone();
    let report = rt.block_on(async move {
        let mut c = client(&url, WORKER_TOKEN).await;
        // A 3 MB hostname (it would have pushed JobStatus past 4 MiB).
        let e = c.register(reg(&"h".repeat(3 << 20))).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        assert!(e.message().contains("hostname"), "{}", e.message());
        // The worker table is bounded: full of live workers, a new one must
        // wait; departed ones are pruned to make room.
        let mut fakes = Vec::new();
        for i in 0..4 {
            fakes.push(c.register(reg(&format!("fake{i}"))).await.unwrap().into_inner().worker_id);
        }
        assert_eq!(c.register(reg("fifth")).await.unwrap_err().code(), Code::ResourceExhausted);
        for &id in &fakes[1..] {
            c.deregister(pb::DeregisterRequest { worker_id: id }).await.unwrap();
        }
        let real = c.register(reg("real")).await.unwrap().into_inner();
        let id = real.worker_id;
        let job = real.job.unwrap();
        // Failure reports need a real lease: three forged ones put nothing on hold.
        for (i, &w) in [fakes[0], id, fakes[0]].iter().enumerate() {
            let e = c
                .report_failure(pb::ReportFailureRequest {
                    worker_id: w,
                    key: Some(pb::TaskKey { iteration: 0, frame: 0 }),
                    lease: Some(pb::Lease { epoch: 1, seq: 1000 + i as u64 }),
                    error: "forged".into(),
                    preparation: false,
                })
                .await
                .unwrap_err();
            assert_eq!(e.code(), Code::FailedPrecondition, "{e:?}");
        }
        // Roles: the worker token reads the status but cannot operate.
        let mut wc = control(&url, WORKER_TOKEN).await;
        let st = wc.get_status(pb::GetStatusRequest {}).await.unwrap().into_inner();
        assert_eq!((st.state.as_str(), st.hold_reason.as_str()), ("running", ""));
        assert!(st.workers.len() <= 4, "{:?}", st.workers);
        for action in [0, 1, 2] {
            let e = wc.cancel(pb::CancelRequest { action, reason: String::new() }).await.unwrap_err();
            assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
        }
        let mut oc = control(&url, OPERATOR_TOKEN).await;
        let e = oc.cancel(pb::CancelRequest { action: 99, reason: String::new() }).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        let e = oc.cancel(pb::CancelRequest { action: 1, reason: "r".repeat(5000) }).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        assert_eq!(
            oc.cancel(pb::CancelRequest { action: 1, reason: "lunch".into() }).await.unwrap().into_inner().state,
            "held"
        );
        assert_eq!(
            oc.cancel(pb::CancelRequest { action: 2, reason: String::new() }).await.unwrap().into_inner().state,
            "running"
        );
        // Results no task can produce.
        let g = grant(c.lease_task(pb::LeaseTaskRequest { worker_id: id, wait_ms: 5000 }).await.unwrap().into_inner());
        let key = g.key.unwrap();
        let settings: sweep_core::RenderSettings = serde_json::from_str(&job.settings_json).unwrap();
        let world = sweep_core::World::new(Arc::new(sweep_scene::load(&scene()).unwrap()), settings);
        let good = sweep_integrators::run_task(&world, key.into());
        let submit = |res: &sweep_core::TaskResult| {
            let b = postcard::to_stdvec(res).unwrap();
            let h = pb::ResultHeader {
                worker_id: id,
                key: g.key,
                lease: g.lease,
                job_digest: g.job_digest.clone(),
                width: 16,
                height: 16,
                codec: sweep_worker::CODEC_TASK_RESULT.into(),
                total_bytes: b.len() as u64,
                stats: Some(pb::TaskStats::default()),
                lease_tag: g.lease_tag.clone(),
                preparation: false,
            };
            codec::result_messages(h, &b, 4096)
        };
        let mut bad = Vec::new();
        let mut huge = good.clone();
        huge.buffer.px[5][0] = 1e39; // finite in f64, inf in the EXR
        bad.push((huge, "above the bound"));
        let mut neg = good.clone();
        neg.buffer.px[5][1] = -0.5;
        bad.push((neg, "negative"));
        let mut others = good.clone();
        others.others.push(sweep_core::SparseFrame { frame: 1 - key.frame, pixels: vec![0], rgb: vec![[0.5; 3]] });
        bad.push((others, "never makes"));
        let mut far = good.clone();
        far.records.push(sweep_core::task::OffCenterRecord { frame: 9999, pixel: 0, rgb: [1.0; 3] });
        bad.push((far, "never makes"));
        for (res, word) in &bad {
            let e = c.submit_result(tokio_stream::iter(submit(res))).await.unwrap_err();
            assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
            assert!(e.message().contains(word), "{word}: {}", e.message());
        }
        let ok = c.submit_result(tokio_stream::iter(submit(&good))).await.unwrap().into_inner();
        assert!(ok.committed);
        let _ = c.deregister(pb::DeregisterRequest { worker_id: id }).await;
        honest_worker(url.clone(), "honest").await
    });
    assert_eq!(l.join(Duration::from_secs(60)), Outcome::Done);
    assert_eq!(report.committed, 1, "{report:?}");
}
