//! The distributed service with real processes on 127.0.0.1 and short
//! leases (docs/distributed.md, "Tests"). The oracle is determinism: every
//! fault run must leave frames byte-identical to `coordinator render` with
//! the same flags, and the journal must hold exactly one commit per task.
//!
//! Workers are started as `coordinator join-worker` (the same code as the
//! `worker join` program, built into this package's binary so that the test
//! always runs the current build).

use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::Value;
use sweep_proto::pb;
use sweep_proto::{PROTOCOL_VERSION, codec};
use tonic::Code;

mod common;
use common::*;

/// The service end to end with one undisturbed worker, and with three.
#[test]
fn serve_and_workers_match_the_embedded_render() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(3, 2);
    let r = reference(d.path(), &f);
    for n in [1, 3] {
        let out = d.path().join(format!("out{n}"));
        let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &[], &format!("serve{n}"));
        let mut ws: Vec<Proc> = (0..n).map(|i| worker(d.path(), &url, &format!("w{n}-{i}"), "", &[])).collect();
        assert!(s.wait(Duration::from_secs(60)).success(), "{}", tail(&s.log));
        for w in &mut ws {
            assert!(w.wait(Duration::from_secs(30)).success(), "{}", tail(&w.log));
        }
        assert_same_frames(&r, &out, 3);
        assert_exactly_once(&out, 3, 2);
        assert_eq!(final_status(&out)["state"], "done");
    }
}

/// Issue 14 item 2: accumulators on disk. The default integrator (window
/// sums into neighbouring frames, off-center records), 6 frames, with room
/// for 2 accumulators in memory: every merge spills and reads back, and
/// the frames equal the all-in-memory `render` bit for bit, with 1 worker
/// and with 2.
#[test]
fn accumulators_on_disk_give_the_in_memory_frames() {
    let d = tempfile::tempdir().unwrap();
    let f: Vec<String> = ["--resolution", "16x16", "--seed", "3", "--frames", "0..6", "--iterations", "2"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let r = reference(d.path(), &f);
    let two_frames = (2 * 16 * 16 * 24).to_string();
    for n in [1, 2] {
        let out = d.path().join(format!("out{n}"));
        let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &["--accumulator-memory", &two_frames], &format!("serve{n}"));
        let mut ws: Vec<Proc> = (0..n).map(|i| worker(d.path(), &url, &format!("w{n}-{i}"), "", &[])).collect();
        assert!(s.wait(Duration::from_secs(90)).success(), "{}", tail(&s.log));
        for w in &mut ws {
            assert!(w.wait(Duration::from_secs(30)).success(), "{}", tail(&w.log));
        }
        let log = s.log();
        assert!(log.contains("accumulators: 2 of 6 frames in memory"), "{log}");
        let merges: Vec<&str> = log.lines().filter(|l| l.contains("iteration complete")).collect();
        assert_eq!(merges.len(), 2, "{log}");
        for l in merges {
            assert!(!l.contains("spills=0") && !l.contains("loads=0"), "every merge spills and reads back: {l}");
        }
        assert_same_frames(&r, &out, 6);
        assert_exactly_once(&out, 6, 2);
    }
}

/// `coordinator render` is the service on loopback with in-process workers:
/// its frames equal the library's direct task loop (`embedded::render`) bit
/// for bit, for the default integrator (served preprocess, window buffers,
/// off-center records) and 1 or 2 workers; running it again on the finished
/// folder resumes (nothing re-rendered), and other settings are refused
/// without touching the frames.
#[test]
fn render_runs_the_service_and_equals_the_direct_loop() {
    let d = tempfile::tempdir().unwrap();
    let f: Vec<String> = ["--resolution", "16x16", "--seed", "5", "--frames", "0..4", "--iterations", "2"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut outs = Vec::new();
    for n in [1, 2] {
        let out = d.path().join(format!("render{n}"));
        let o = Command::new(BIN).arg("render").arg(scene()).arg("--out").arg(&out).args(&f).args(["--workers", &n.to_string()]).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_exactly_once(&out, 4, 2);
        outs.push(out);
    }
    assert_same_frames(&outs[0], &outs[1], 4);
    // The direct loop with the settings render.json recorded.
    let rj: Value = serde_json::from_slice(&std::fs::read(outs[0].join("render.json")).unwrap()).unwrap();
    assert_eq!(rj["settings"]["integrator"], "pmcer-time", "the default integrator");
    let settings: sweep_core::RenderSettings = serde_json::from_value(rj["settings"].clone()).unwrap();
    let loaded = Arc::new(sweep_scene::load(&scene()).unwrap());
    let direct = d.path().join("direct");
    let progress = |_: sweep_coordinator::embedded::Progress| {};
    let opts = sweep_coordinator::embedded::Options { workers: 1, threads: Some(2), progress: &progress };
    sweep_coordinator::render(loaded, settings, &direct, &opts).unwrap();
    assert_same_frames(&outs[0], &direct, 4);
    // Again, same flags: resumes a finished job, re-renders nothing.
    let before = std::fs::read(outs[0].join("frame_0002.exr")).unwrap();
    let o = Command::new(BIN).arg("render").arg(scene()).arg("--out").arg(&outs[0]).args(&f).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_exactly_once(&outs[0], 4, 2);
    assert_eq!(std::fs::read(outs[0].join("frame_0002.exr")).unwrap(), before);
    // Other settings into the same folder: exit 2, one clear line, frames kept.
    let other: Vec<String> = f.iter().map(|a| if a == "5" { "6".to_string() } else { a.clone() }).collect();
    let o = Command::new(BIN).arg("render").arg(scene()).arg("--out").arg(&outs[0]).args(&other).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("other settings") && err.contains("seed"), "{err}");
    assert_eq!(std::fs::read(outs[0].join("frame_0002.exr")).unwrap(), before);
}

/// Rendering a finished job folder again prints no warning: the local
/// workers hear "done", not a closed socket. Before the coordinator waited
/// out its linger for them, about half of such runs warned ("register:
/// transport error; retrying"); ten runs make a regression all but certain
/// to show.
#[test]
fn rendering_a_finished_folder_again_warns_nothing() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("done");
    let f = ["--integrator", "pt", "--frames", "0", "--spp", "1", "--resolution", "16x16"];
    let run = || Command::new(BIN).arg("render").arg(scene()).arg("--out").arg(&out).args(f).output().unwrap();
    let o = run();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let before = std::fs::read(out.join("frame_0000.exr")).unwrap();
    for _ in 0..10 {
        let o = run();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("WARN"), "rendering a finished folder again warned: {err}");
    }
    assert_eq!(std::fs::read(out.join("frame_0000.exr")).unwrap(), before);
}

/// (a) Two workers: one is killed with SIGKILL while it holds a lease, the
/// other crashes in the middle of an upload; a third finishes the job. The
/// frames equal the undisturbed render bit for bit.
#[test]
fn a_killed_worker_and_a_crash_mid_upload_cost_nothing() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(4, 3);
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &[], "serve");
    let mut a = worker(d.path(), &url, "A", "delay_submit_ms=800", &[]);
    let mut b = worker(d.path(), &url, "B", "exit_after_chunks=2", &["--chunk-bytes", "2048"]);
    wait_until("A to hold a lease", Duration::from_secs(30), || status(&url, None).is_some_and(|s| worker_has_lease(&s, "A")), &[&s, &a]);
    a.kill9();
    let code = b.wait(Duration::from_secs(30));
    assert_eq!(code.code(), Some(3), "B should have crashed mid-upload\n{}", tail(&b.log));
    let mut c = worker(d.path(), &url, "C", "", &[]);
    assert!(s.wait(Duration::from_secs(90)).success(), "{}", tail(&s.log));
    assert!(c.wait(Duration::from_secs(30)).success());
    assert_same_frames(&r, &out, 4);
    assert_exactly_once(&out, 4, 3);
    let st = final_status(&out);
    assert!(st["tasks"]["expired"].as_u64().unwrap() >= 2, "both lost leases expire: {st}");
}

/// (b) A worker stopped (SIGSTOP) past its lease, then continued: its late
/// result is refused, the task was re-run elsewhere, nothing counts twice.
#[test]
fn a_late_result_after_sigstop_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(2, 10);
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &[], "serve");
    let mut a = worker(d.path(), &url, "A", "delay_submit_ms=1500", &[]);
    wait_until("A to hold a lease", Duration::from_secs(30), || status(&url, None).is_some_and(|s| worker_has_lease(&s, "A")), &[&s, &a]);
    a.signal("-STOP");
    // B slow enough (20 tasks × 400 ms) that A's late result, at most
    // 1.5 s after CONT, arrives while the job still runs: the final status
    // is written when the job is done, and a refusal after it is not in it
    // (seen under a loaded full test run with 100 ms).
    let mut b = worker(d.path(), &url, "B", "delay_submit_ms=400", &[]);
    wait_until(
        "A's lease to expire",
        Duration::from_secs(30),
        || status(&url, None).is_some_and(|s| s["tasks"]["expired"].as_u64().unwrap_or(0) >= 1),
        &[&s, &b],
    );
    a.signal("-CONT");
    assert!(s.wait(Duration::from_secs(90)).success(), "{}", tail(&s.log));
    let _ = a.wait(Duration::from_secs(30));
    let _ = b.wait(Duration::from_secs(30));
    assert!(a.log().contains("result refused"), "A's late result must be refused\n{}", tail(&a.log));
    assert_same_frames(&r, &out, 2);
    assert_exactly_once(&out, 2, 10);
    let st = final_status(&out);
    assert!(st["tasks"]["refused"].as_u64().unwrap() >= 1, "{st}");
}

/// (c) The coordinator is killed with SIGKILL mid-render and started again
/// on the same output folder: it resumes from its journal and accumulators,
/// the worker reconnects by itself, and the frames are still bit-identical
/// to the all-in-memory render. The accumulators live on disk (room for
/// one of the three frames in memory before the kill, two after it), so
/// the kill lands between spills, and the restart reads them back.
#[test]
fn a_killed_coordinator_resumes_bit_identically() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(3, 6);
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let listen = format!("127.0.0.1:{}", free_port());
    let (one, two) = ((32 * 32 * 24).to_string(), (2 * 32 * 32 * 24).to_string());
    let (mut s1, url) = serve(d.path(), &out, &f, &listen, &["--accumulator-memory", &one], "serve1");
    let mut w = worker(d.path(), &url, "W", "delay_submit_ms=100", &[]);
    wait_until(
        "a few commits",
        Duration::from_secs(30),
        || status(&url, None).is_some_and(|s| s["tasks"]["committed"].as_u64().unwrap_or(0) >= 5),
        &[&s1, &w],
    );
    s1.kill9();
    let before = sweep_coordinator::serve::journal_commits(&out).unwrap().len();
    assert!(before >= 5 && before < 18, "{before} commits before the crash");
    assert!(s1.log().contains("accumulators: 1 of 3 frames in memory"), "{}", tail(&s1.log));
    let (mut s2, _) = serve(d.path(), &out, &f, &listen, &["--accumulator-memory", &two], "serve2");
    assert!(s2.wait(Duration::from_secs(90)).success(), "{}\n{}", tail(&s2.log), tail(&w.log));
    assert!(w.wait(Duration::from_secs(30)).success());
    assert!(s2.log().contains("resuming"), "{}", tail(&s2.log));
    assert!(s2.log().contains("accumulators: 2 of 3 frames in memory"), "{}", tail(&s2.log));
    assert_same_frames(&r, &out, 3);
    assert_exactly_once(&out, 3, 6);
    assert_eq!(final_status(&out)["epoch"], 2);
    // Resuming a finished render is a no-op that exits 0; other settings are refused.
    let o = Command::new(BIN).arg("serve").arg(scene()).arg("--out").arg(&out).args(&f).args(["--listen", "127.0.0.1:0"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(BIN).arg("serve").arg(scene()).arg("--out").arg(&out).args(flags(3, 7)).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("other settings"), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_frames(&r, &out, 3);
}

/// The preprocess in the image (PMC-ER on a scene with nothing specular:
/// each frame starts from c × the preprocess's estimate, added in
/// iteration 0's merge): a coordinator killed after a few commits, some of
/// them of iteration 0, and restarted (it runs the preprocess again, and
/// the merger waits for it) gives the frames of the uninterrupted render,
/// bit for bit, with the prior added exactly once.
#[test]
fn a_killed_coordinator_resumes_bit_identically_with_the_preprocess_prior() {
    let d = tempfile::tempdir().unwrap();
    let f: Vec<String> = ["--integrator", "pmcer-time", "--resolution", "16x16", "--seed", "5", "--frames", "0..3", "--iterations", "3"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let r = reference(d.path(), &f);
    let json: Value = serde_json::from_slice(&std::fs::read(r.join("render.json")).unwrap()).unwrap();
    assert!(json["pmcer"]["preprocess_in_image"].as_str().is_some_and(|s| s.starts_with("yes")), "{}", json["pmcer"]["preprocess_in_image"]);
    let out = d.path().join("out");
    let listen = format!("127.0.0.1:{}", free_port());
    let (mut s1, url) = serve(d.path(), &out, &f, &listen, &[], "serve1");
    let mut w = worker(d.path(), &url, "W", "delay_submit_ms=150", &[]);
    wait_until(
        "two commits",
        Duration::from_secs(60),
        || status(&url, None).is_some_and(|s| s["tasks"]["committed"].as_u64().unwrap_or(0) >= 2),
        &[&s1, &w],
    );
    s1.kill9();
    let (mut s2, _) = serve(d.path(), &out, &f, &listen, &[], "serve2");
    assert!(s2.wait(Duration::from_secs(120)).success(), "{}\n{}", tail(&s2.log), tail(&w.log));
    assert!(w.wait(Duration::from_secs(30)).success());
    assert!(s2.log().contains("resuming"), "{}", tail(&s2.log));
    assert_same_frames(&r, &out, 3);
    assert_exactly_once(&out, 3, 3);
}

type Client = sweep_worker::Client;

async fn client(url: &str, token: Option<&str>) -> Client {
    sweep_worker::coordinator_client(sweep_worker::connect(url, token, None, None).await.unwrap())
}

async fn submit(c: &mut Client, msgs: Vec<pb::ResultChunk>) -> Result<pb::SubmitResultResponse, tonic::Status> {
    c.submit_result(tokio_stream::iter(msgs)).await.map(|r| r.into_inner())
}

fn header(id: u64, g: &pb::TaskGrant, len: usize, w: u32, h: u32) -> pb::ResultHeader {
    pb::ResultHeader {
        worker_id: id,
        key: g.key,
        lease: g.lease,
        job_digest: g.job_digest.clone(),
        width: w,
        height: h,
        codec: sweep_worker::CODEC_TASK_RESULT.into(),
        total_bytes: len as u64,
        stats: Some(pb::TaskStats::default()),
        lease_tag: g.lease_tag.clone(),
        preparation: false,
    }
}

/// (d) and (e): a hand-written client submits a duplicate (acknowledged and
/// dropped) and every kind of bad result (refused with the right status);
/// the job is unharmed and finishes bit-identical.
#[test]
fn duplicates_are_dropped_and_bad_results_refused() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(2, 2);
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let token = "s3cret-token";
    let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &["--token", token, "--lease-ms", "20000"], "serve");
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let reg = |pv: u32| pb::RegisterRequest { protocol_version: pv, worker_version: "test".into(), hostname: "probe".into(), threads: 1 };
        // Wrong or missing token: UNAUTHENTICATED, on worker and operator calls alike.
        for t in [None, Some("wrong")] {
            let e = client(&url, t).await.register(reg(PROTOCOL_VERSION)).await.unwrap_err();
            assert_eq!(e.code(), Code::Unauthenticated, "{e:?}");
            let ch = sweep_worker::connect(&url, t, None, None).await.unwrap();
            let e = sweep_worker::control_client(ch).get_status(pb::GetStatusRequest {}).await.unwrap_err();
            assert_eq!(e.code(), Code::Unauthenticated);
        }
        assert!(status(&url, None).is_none() && status(&url, Some(token)).is_some());
        let mut c = client(&url, Some(token)).await;
        // Another protocol version: FAILED_PRECONDITION with a clear message.
        let e = c.register(reg(PROTOCOL_VERSION + 1)).await.unwrap_err();
        assert_eq!(e.code(), Code::FailedPrecondition);
        assert!(e.message().contains("protocol version"), "{}", e.message());

        let reg = c.register(reg(PROTOCOL_VERSION)).await.unwrap().into_inner();
        let id = reg.worker_id;
        let job = reg.job.unwrap();
        let settings: sweep_core::RenderSettings = serde_json::from_str(&job.settings_json).unwrap();
        let world = sweep_core::World::new(Arc::new(sweep_scene::load(&scene()).unwrap()), settings);
        let g = match c.lease_task(pb::LeaseTaskRequest { worker_id: id, wait_ms: 5000 }).await.unwrap().into_inner().outcome {
            Some(pb::lease_task_response::Outcome::Task(g)) => g,
            o => panic!("no task: {o:?}"),
        };
        let key = g.key.unwrap();
        let good = sweep_integrators::run_task(&world, key.into());
        let bytes = postcard::to_stdvec(&good).unwrap();
        let msgs = |res: &sweep_core::TaskResult, w: u32, h: u32| {
            let b = postcard::to_stdvec(res).unwrap();
            codec::result_messages(header(id, &g, b.len(), w, h), &b, 4096)
        };
        // A flipped byte in a chunk: DATA_LOSS (its CRC-32 no longer matches).
        let mut m = msgs(&good, 32, 32);
        if let Some(pb::result_chunk::Part::Data(c)) = &mut m[1].part {
            c.data[100] ^= 0x40;
        }
        assert_eq!(submit(&mut c, m).await.unwrap_err().code(), Code::DataLoss);
        // A wrong digest of the whole: DATA_LOSS.
        let mut m = msgs(&good, 32, 32);
        if let Some(pb::result_chunk::Part::Trailer(t)) = &mut m.last_mut().unwrap().part {
            t.sha256[0] ^= 1;
        }
        assert_eq!(submit(&mut c, m).await.unwrap_err().code(), Code::DataLoss);
        // Wrong dimensions, announced or inside the payload: INVALID_ARGUMENT.
        let e = submit(&mut c, msgs(&good, 16, 32)).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        let mut small = good.clone();
        small.buffer = sweep_film::FrameBuffer::new(16, 16);
        let e = submit(&mut c, msgs(&small, 32, 32)).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument);
        assert!(e.message().contains("16x16"), "{}", e.message());
        // NaN (and infinite) pixels: INVALID_ARGUMENT.
        for v in [f64::NAN, f64::INFINITY] {
            let mut bad = good.clone();
            bad.buffer.px[37][1] = v;
            let e = submit(&mut c, msgs(&bad, 32, 32)).await.unwrap_err();
            assert_eq!(e.code(), Code::InvalidArgument);
            assert!(e.message().contains("non-finite"), "{}", e.message());
        }
        // Garbage that is not a result at all; a stream without its header.
        let e = submit(&mut c, codec::result_messages(header(id, &g, 64, 32, 32), &[7u8; 64], 4096)).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument);
        let e = submit(&mut c, msgs(&good, 32, 32).split_off(1)).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument);
        // A lease that was never granted: FAILED_PRECONDITION.
        let mut forged = g.clone();
        forged.lease = Some(pb::Lease { epoch: g.lease.unwrap().epoch, seq: 999_999 });
        let m = codec::result_messages(header(id, &forged, bytes.len(), 32, 32), &bytes, 4096);
        assert_eq!(submit(&mut c, m).await.unwrap_err().code(), Code::FailedPrecondition);
        // Nothing above touched the job: the genuine result commits, once.
        let ok = submit(&mut c, msgs(&good, 32, 32)).await.unwrap();
        assert!(ok.committed && !ok.already_committed);
        // (d) The same submission again: acknowledged and dropped.
        let dup = submit(&mut c, msgs(&good, 32, 32)).await.unwrap();
        assert!(!dup.committed && dup.already_committed);
        let _ = c.deregister(pb::DeregisterRequest { worker_id: id }).await;
    });
    let st = status(&url, Some(token)).unwrap();
    assert_eq!(st["tasks"]["duplicates"], 1, "{st}");
    assert_eq!(st["tasks"]["committed"], 1, "{st}");
    let mut cmd = Command::new(BIN);
    cmd.args(["join-worker", "--host", &url, "--threads", "1", "--cache"]).arg(d.path().join("cache")).env("SWEEP_TOKEN", token);
    let mut w = Proc::spawn(cmd, d.path(), "worker");
    assert!(s.wait(Duration::from_secs(60)).success(), "{}", tail(&s.log));
    assert!(w.wait(Duration::from_secs(30)).success());
    assert_same_frames(&r, &out, 2);
    assert_exactly_once(&out, 2, 2);
}

/// The farmed preprocess's perimeter: a hand-written client holding a
/// part's lease submits every kind of bad part (refused with the right
/// status, nothing kept), tries the part's lease as a render task's and
/// the other way round (the tags do not cross), then the genuine part
/// (committed, and a repeat acknowledged as a duplicate); a real worker
/// finishes the job with the frames of the reference.
#[test]
fn bad_preprocess_parts_are_refused() {
    let d = tempfile::tempdir().unwrap();
    let f: Vec<String> = ["--integrator", "pmcer-time", "--resolution", "16x16", "--seed", "4", "--frames", "0..2", "--iterations", "1"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &["--lease-ms", "20000"], "serve");
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let mut c = client(&url, None).await;
        let reg = pb::RegisterRequest { protocol_version: PROTOCOL_VERSION, worker_version: "test".into(), hostname: "probe".into(), threads: 1 };
        // Not held in Register: the preprocess is the workers' to run.
        let reg = c.register(reg).await.unwrap().into_inner();
        let (id, job) = (reg.worker_id, reg.job.unwrap());
        assert!(job.preprocess_digest.is_empty());
        let settings: sweep_core::RenderSettings = serde_json::from_str(&job.settings_json).unwrap();
        let world = sweep_core::World::new(Arc::new(sweep_scene::load(&scene()).unwrap()), settings.clone());
        let integrator = sweep_integrators::for_settings(&settings);
        let lease = || {
            let mut c = c.clone();
            async move {
                match c.lease_task(pb::LeaseTaskRequest { worker_id: id, wait_ms: 5000 }).await.unwrap().into_inner().outcome {
                    Some(pb::lease_task_response::Outcome::Task(g)) => g,
                    o => panic!("no grant: {o:?}"),
                }
            }
        };
        let g = lease().await;
        assert!(g.preparation && g.key.unwrap().frame == 0, "{g:?}");
        // Only parts before the preprocess is assembled.
        let g1 = lease().await;
        assert!(g1.preparation && g1.key.unwrap().frame == 1, "{g1:?}");
        let good = integrator.prepare_part(&world, 0).unwrap();
        let other = integrator.prepare_part(&world, 1).unwrap();
        let part = |g: &pb::TaskGrant, b: &[u8], codec_name: &str, preparation: bool| {
            let mut h = header(id, g, b.len(), 16, 16);
            h.codec = codec_name.into();
            h.preparation = preparation;
            codec::result_messages(h, b, 4096)
        };
        let code = |r: Result<pb::SubmitResultResponse, tonic::Status>| r.unwrap_err().code();
        // A render result's codec for a part; garbage; frame 1's part under frame 0's lease.
        assert_eq!(code(submit(&mut c, part(&g, &good, codec::CODEC_TASK_RESULT, true)).await), Code::InvalidArgument);
        let e = submit(&mut c, part(&g, &[7u8; 64], codec::CODEC_PREP_PART, true)).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument);
        assert!(e.message().contains("does not fit"), "{}", e.message());
        let e = submit(&mut c, part(&g, &other, codec::CODEC_PREP_PART, true)).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument);
        assert!(e.message().contains("frame 1"), "{}", e.message());
        // A part beyond the job's frames; a forged lease.
        let mut beyond = g.clone();
        beyond.key = Some(pb::TaskKey { iteration: 0, frame: 9 });
        assert_eq!(code(submit(&mut c, part(&beyond, &good, codec::CODEC_PREP_PART, true)).await), Code::InvalidArgument);
        let mut forged = g.clone();
        forged.lease = Some(pb::Lease { epoch: g.lease.unwrap().epoch, seq: 999_999 });
        assert_eq!(code(submit(&mut c, part(&forged, &good, codec::CODEC_PREP_PART, true)).await), Code::FailedPrecondition);
        // The part's lease (and tag) as a render task's: refused.
        let e = submit(&mut c, part(&g, &good, codec::CODEC_TASK_RESULT, false)).await.unwrap_err();
        assert_ne!(e.code(), Code::Ok);
        assert!(!out.join(".sweep/preprocess/frame-000000.part").exists(), "nothing kept from a refused part");
        // The genuine part: committed, once.
        let ok = submit(&mut c, part(&g, &good, codec::CODEC_PREP_PART, true)).await.unwrap();
        assert!(ok.committed && !ok.already_committed);
        let dup = submit(&mut c, part(&g, &good, codec::CODEC_PREP_PART, true)).await.unwrap();
        assert!(!dup.committed && dup.already_committed);
        assert!(out.join(".sweep/preprocess/frame-000000.part").exists());
        let st = status(&url, None).unwrap();
        assert_eq!(st["preprocess"]["done"], 1, "{st}");
        let _ = c.deregister(pb::DeregisterRequest { worker_id: id }).await;
    });
    let mut w = worker(d.path(), &url, "W", "", &[]);
    assert!(s.wait(Duration::from_secs(60)).success(), "{}", tail(&s.log));
    assert!(w.wait(Duration::from_secs(30)).success());
    assert_same_frames(&r, &out, 2);
    assert_exactly_once(&out, 2, 1);
}

/// (f) Load: 50 workers (the real worker loop, in this process) against one
/// coordinator process on loopback, 200 tasks; bounded in count and time.
#[test]
fn fifty_workers_on_loopback() {
    let d = tempfile::tempdir().unwrap();
    let f: Vec<String> = ["--integrator", "pt", "--resolution", "16x16", "--spp", "1", "--seed", "3", "--frames", "0..10", "--iterations", "20"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &["--lease-ms", "3000", "--heartbeat-ms", "500"], "serve");
    let t = Instant::now();
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let reports = rt.block_on(async {
        let (_tx, rx) = tokio::sync::watch::channel(false);
        let mut hs = Vec::new();
        for i in 0..50 {
            let mut a = sweep_worker::JoinArgs::new(url.clone());
            a.threads = Some(1);
            a.cache = Some(d.path().join("cache"));
            a.name = Some(format!("sim{i}"));
            a.give_up_after = 30;
            let rx = rx.clone();
            hs.push(tokio::spawn(async move { sweep_worker::Worker::new(a, rx).unwrap().run().await }));
        }
        let mut v = Vec::new();
        for h in hs {
            v.push(h.await.unwrap().unwrap());
        }
        v
    });
    assert!(s.wait(Duration::from_secs(60)).success(), "{}", tail(&s.log));
    let wall = t.elapsed();
    assert!(wall < Duration::from_secs(90), "{wall:?}");
    let committed: u64 = reports.iter().map(|r| r.committed).sum();
    assert_eq!(committed, 200);
    assert_same_frames(&r, &out, 10);
    assert_exactly_once(&out, 10, 20);
    let st = final_status(&out);
    // Under CI load a worker can miss heartbeats, be declared lost and join
    // again under a new id; what must hold is that all 50 took part.
    let names: std::collections::BTreeSet<&str> = st["workers"].as_array().unwrap().iter().filter_map(|w| w["hostname"].as_str()).collect();
    assert_eq!(names.len(), 50, "{}", st["workers"]);
    eprintln!(
        "load: 50 workers, 200 tasks in {:.2} s; {:.2} ms to merge an iteration; per result, arrival to frames written {:.2} ms mean, {:.2} ms max; {} result bytes ({} per task)",
        wall.as_secs_f64(),
        st["iteration_merge_ms_mean"].as_f64().unwrap(),
        st["merge_ms_mean"].as_f64().unwrap(),
        st["merge_ms_max"].as_f64().unwrap(),
        st["result_bytes_received"],
        st["result_bytes_received"].as_u64().unwrap() / 200
    );
}

/// TLS (rustls): `serve --tls-cert/--tls-key` with a certificate for
/// `localhost`; a worker that trusts its CA renders the job to the same
/// bytes; a client that does not trust it, or speaks plain HTTP/2 to it,
/// gets an error instead of a hang.
#[test]
fn tls_serves_workers_that_trust_it_and_only_them() {
    let d = tempfile::tempdir().unwrap();
    let ck = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
    let (cert, key) = (d.path().join("cert.pem"), d.path().join("key.pem"));
    std::fs::write(&cert, ck.cert.pem()).unwrap();
    std::fs::write(&key, ck.signing_key.serialize_pem()).unwrap();
    let f = flags(2, 1);
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let (cs, ks) = (cert.to_string_lossy().into_owned(), key.to_string_lossy().into_owned());
    let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &["--tls-cert", &cs, "--tls-key", &ks], "serve");
    let url = url.replace("http://", "https://");
    // Not trusted: no CA given (webpki roots do not know a self-signed cert).
    let mut cmd = Command::new(BIN);
    cmd.args(["join-worker", "--host", &url, "--threads", "1", "--name", "untrusted", "--give-up-after", "2", "--tls-domain", "localhost"])
        .arg("--cache")
        .arg(d.path().join("cache"))
        .env_remove("SWEEP_TOKEN");
    let mut untrusted = Proc::spawn(cmd, d.path(), "untrusted");
    assert!(!untrusted.wait(Duration::from_secs(60)).success(), "a worker that cannot verify the coordinator must not join");
    let log = untrusted.log();
    assert!(log.contains("gave up") && !log.contains("joined"), "{log}");
    eprintln!("untrusted worker: {}", log.lines().last().unwrap_or(""));
    // Plain HTTP/2 against the TLS port.
    assert!(status(&url.replace("https://", "http://"), None).is_none());
    let mut w = worker(d.path(), &url, "trusted", "", &["--tls-ca", &cs, "--tls-domain", "localhost"]);
    assert!(s.wait(Duration::from_secs(60)).success(), "{}", tail(&s.log));
    assert!(w.wait(Duration::from_secs(30)).success(), "{}", tail(&w.log));
    assert_same_frames(&r, &out, 2);
    assert_exactly_once(&out, 2, 1);
    let st = final_status(&out);
    let names: Vec<&str> = st["workers"].as_array().unwrap().iter().filter_map(|w| w["hostname"].as_str()).collect();
    assert_eq!(names, vec!["trusted"], "{st}");
}

/// Watch: one snapshot, then deltas that carry only what changed; folding
/// them (as `coordinator status` does) follows the job to its end, where
/// every frame has merged every iteration and the folded status holds the
/// same workers and counters as the coordinator's own final status.
#[test]
fn watch_sends_a_snapshot_then_deltas_that_fold_to_the_job() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(6, 3);
    let out = d.path().join("out");
    let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &[], "serve");
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    // Subscribe before any worker joins, so the stream sees the whole job.
    let (tx, rx) = std::sync::mpsc::channel();
    let watch_url = url.clone();
    let watcher = rt.spawn(async move {
        let ch = sweep_worker::connect(&watch_url, None, None, None).await.unwrap();
        let mut c = sweep_worker::control_client(ch);
        let mut stream = c.watch(pb::WatchRequest { interval_ms: 50 }).await.unwrap().into_inner();
        tx.send(()).unwrap();
        let (mut held, mut snapshots, mut deltas, mut unchanged_sent) = (pb::JobStatus::default(), 0, 0, 0usize);
        while let Ok(Some(ev)) = stream.message().await {
            match ev.event.unwrap() {
                pb::watch_event::Event::Snapshot(st) => {
                    snapshots += 1;
                    held = st;
                }
                pb::watch_event::Event::Delta(dl) => {
                    deltas += 1;
                    // A frame entry identical to what the stream already holds
                    // was sent without having changed.
                    unchanged_sent += dl.frames.iter().filter(|fr| held.frames.contains(fr)).count();
                    sweep_proto::watch::apply(&mut held, dl);
                }
            }
            if held.state == "done" {
                break;
            }
        }
        (held, snapshots, deltas, unchanged_sent)
    });
    rx.recv_timeout(Duration::from_secs(30)).unwrap();
    let mut w = worker(d.path(), &url, "W", "", &[]);
    assert!(s.wait(Duration::from_secs(60)).success(), "{}", tail(&s.log));
    assert!(w.wait(Duration::from_secs(30)).success());
    let (held, snapshots, deltas, unchanged_sent) = rt.block_on(watcher).unwrap();
    assert_eq!(snapshots, 1, "one snapshot, then deltas");
    assert!(deltas >= 1, "{deltas} deltas");
    // Deltas carry only the frames that changed since the stream's last
    // event (how many changed depends on how fast the job runs, so the
    // count of entries is no test; an entry that did not change is).
    assert_eq!(unchanged_sent, 0, "{unchanged_sent} unchanged frame entries sent in {deltas} deltas");
    assert_eq!(held.state, "done");
    assert_eq!(held.frames.len(), 6);
    assert!(held.frames.iter().all(|fr| fr.merged_iterations == 3), "{:?}", held.frames);
    assert_eq!(held.tasks_committed, 18);
    let st = final_status(&out);
    assert_eq!(st["tasks"]["committed"], 18);
    let names: Vec<&str> = held.workers.iter().map(|w| w.hostname.as_str()).collect();
    assert_eq!(names, vec!["W"], "{:?}", held.workers);
}

/// Ctrl-C during `coordinator render`: it stops promptly with a message
/// that says how to continue; the same command then resumes, and the
/// frames equal an uninterrupted render bit for bit.
#[test]
fn an_interrupted_render_resumes_to_the_same_frames() {
    let d = tempfile::tempdir().unwrap();
    let f = flags(4, 40);
    let r = reference(d.path(), &f);
    let out = d.path().join("out");
    let mut cmd = Command::new(BIN);
    cmd.arg("render").arg(scene()).arg("--out").arg(&out).args(&f);
    let mut p = Proc::spawn(cmd, d.path(), "render");
    // Interrupt once some, but not all, tasks are committed.
    wait_until(
        "a few commits",
        Duration::from_secs(60),
        || sweep_coordinator::serve::journal_commits(&out).is_ok_and(|k| k.len() >= 8),
        &[&p],
    );
    let t = Instant::now();
    p.signal("-INT");
    let code = p.wait(Duration::from_secs(30));
    let stopped_in = t.elapsed();
    assert!(!code.success(), "an interrupted render is not a finished one");
    let log = p.log();
    assert!(log.contains("run the same command to resume"), "{log}");
    assert!(stopped_in < Duration::from_secs(10), "stopping took {stopped_in:?}");
    let committed = sweep_coordinator::serve::journal_commits(&out).unwrap().len();
    assert!(committed < 160, "the render had finished before the signal ({committed} commits)");
    let o = Command::new(BIN).arg("render").arg(scene()).arg("--out").arg(&out).args(&f).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_frames(&r, &out, 4);
    assert_exactly_once(&out, 4, 40);
    eprintln!("interrupted after {committed} of 160 commits; stopped in {stopped_in:?}");
}

/// With `--preprocess coordinator` the coordinator runs PMC-ER's
/// preprocess itself and answers meanwhile: `status` says
/// "preprocessing", a worker that joins is held in Register (not refused,
/// not failed) and renders the job once the preprocess is done.
#[test]
fn status_answers_during_the_preprocess_and_workers_wait_for_it() {
    let d = tempfile::tempdir().unwrap();
    let f: Vec<String> = ["--integrator", "pmcer", "--resolution", "96x96", "--seed", "2", "--frames", "0..8", "--iterations", "1"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let out = d.path().join("out");
    let (mut s, url) = serve(d.path(), &out, &f, "127.0.0.1:0", &["--preprocess", "coordinator"], "serve");
    let st = status(&url, None).expect("status answers at once");
    assert_eq!(st["state"], "preprocessing", "{st}");
    assert!(st["preprocess"].is_null(), "not farmed out: {st}");
    let mut w = worker(d.path(), &url, "early", "", &[]);
    assert!(s.wait(Duration::from_secs(120)).success(), "{}", tail(&s.log));
    assert!(w.wait(Duration::from_secs(30)).success(), "{}", tail(&w.log));
    let log = s.log();
    assert!(log.contains("preprocess done"), "{log}");
    assert!(!out.join(".sweep/preprocess").exists());
    assert_eq!(final_status(&out)["state"], "done");
    assert_exactly_once(&out, 8, 1);
}

/// Issue 14 item 3: the preprocess farmed out (the default). Workers join
/// at once and lease its parts, one per frame; `status` shows them come
/// in. The coordinator is killed with some parts in and restarted: it
/// keeps the parts on disk (checked again, not trusted), leases only the
/// others, now to two workers, and the frames are bit for bit those of a
/// render whose coordinator ran the whole preprocess itself.
#[test]
fn the_farmed_preprocess_gives_the_coordinators_bytes_across_a_kill() {
    let d = tempfile::tempdir().unwrap();
    let f: Vec<String> = ["--integrator", "pmcer-time", "--resolution", "40x40", "--seed", "3", "--frames", "0..6", "--iterations", "2"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut rf = f.clone();
    rf.extend(["--preprocess".to_string(), "coordinator".to_string()]);
    let r = reference(d.path(), &rf);
    let out = d.path().join("out");
    let listen = format!("127.0.0.1:{}", free_port());
    let (mut s1, url) = serve(d.path(), &out, &f, &listen, &[], "serve1");
    let mut w1 = worker(d.path(), &url, "W1", "delay_submit_ms=400", &[]);
    wait_until(
        "two preprocess parts",
        Duration::from_secs(60),
        || status(&url, None).is_some_and(|s| s["state"] == "preprocessing" && s["preprocess"]["parts"] == 6 && s["preprocess"]["done"].as_u64().unwrap_or(0) >= 2),
        &[&s1, &w1],
    );
    s1.kill9();
    let kept = std::fs::read_dir(out.join(".sweep/preprocess")).unwrap().filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().ends_with(".part")).count();
    assert!((2..6).contains(&kept), "{kept} parts on disk at the kill");
    assert_eq!(sweep_coordinator::serve::journal_commits(&out).unwrap().len(), 0, "no render task before the preprocess");
    let (mut s2, _) = serve(d.path(), &out, &f, &listen, &[], "serve2");
    // W2 joins once W1 is back (so that neither misses the end while in backoff).
    wait_until(
        "W1 back",
        Duration::from_secs(30),
        || status(&url, None).is_some_and(|s| s["workers"].as_array().is_some_and(|w| w.iter().any(|w| w["hostname"] == "W1"))),
        &[&s2, &w1],
    );
    let mut w2 = worker(d.path(), &url, "W2", "", &[]);
    assert!(s2.wait(Duration::from_secs(120)).success(), "{}\n{}", tail(&s2.log), tail(&w1.log));
    assert!(w1.wait(Duration::from_secs(30)).success(), "{}", tail(&w1.log));
    assert!(w2.wait(Duration::from_secs(30)).success(), "{}", tail(&w2.log));
    // The log's fields are coloured: compare without the escapes.
    let log: String = s2.log().split('\u{1b}').enumerate().map(|(i, p)| if i == 0 { p } else { p.split_once('m').map_or("", |x| x.1) }).collect();
    assert!(log.contains(&format!("kept={kept}")), "{}", tail(&s2.log));
    assert!(log.contains("preprocess assembled from its parts"), "{}", tail(&s2.log));
    assert_same_frames(&r, &out, 6);
    assert_exactly_once(&out, 6, 2);
}
