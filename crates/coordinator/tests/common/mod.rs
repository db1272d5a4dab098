//! The process harness the service's end-to-end tests share (distributed.rs,
//! perimeter.rs): the `coordinator` binary, the scene and flags, child
//! processes that die with the test, `serve` and `join-worker` with short
//! timings, status polling, and the two oracles: frames byte-identical to an
//! undisturbed render, and exactly one commit per task.
// Each test file uses its own part of the harness.
#![allow(dead_code)]

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

pub const BIN: &str = env!("CARGO_BIN_EXE_coordinator");

pub fn scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes/cornell-camera/cornell-camera.gltf")
}

pub fn flags(frames: u32, iterations: u32) -> Vec<String> {
    ["--integrator", "pt", "--resolution", "32x32", "--spp", "2", "--seed", "7"]
        .iter()
        .map(|s| s.to_string())
        .chain(["--frames".into(), format!("0..{frames}"), "--iterations".into(), iterations.to_string()])
        .collect()
}

pub struct Proc {
    child: Option<Child>,
    name: String,
    /// Where its stderr goes.
    pub log: PathBuf,
}

impl Proc {
    pub fn spawn(mut cmd: Command, dir: &Path, name: &str) -> Proc {
        let log = dir.join(format!("{name}.log"));
        let f = File::create(&log).unwrap();
        cmd.stdout(Stdio::null()).stderr(Stdio::from(f)).env("RUST_LOG", "info");
        let child = cmd.spawn().unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Proc { child: Some(child), name: name.into(), log }
    }
    pub fn pid(&self) -> u32 {
        self.child.as_ref().unwrap().id()
    }
    pub fn signal(&self, sig: &str) {
        let s = Command::new("kill").args([sig, &self.pid().to_string()]).status().unwrap();
        assert!(s.success(), "kill {sig} {}", self.name);
    }
    pub fn kill9(&mut self) {
        // std's Child::kill sends SIGKILL.
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
    pub fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let t = Instant::now();
        let c = self.child.as_mut().unwrap();
        loop {
            if let Some(s) = c.try_wait().unwrap() {
                self.child = None;
                return s;
            }
            if t.elapsed() > timeout {
                panic!("{} did not exit within {timeout:?}\n{}", self.name, tail(&self.log));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = Command::new("kill").args(["-CONT", &c.id().to_string()]).status();
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub fn tail(p: &Path) -> String {
    let s = std::fs::read_to_string(p).unwrap_or_default();
    let lines: Vec<&str> = s.lines().collect();
    format!("--- {} ---\n{}", p.display(), lines[lines.len().saturating_sub(30)..].join("\n"))
}

pub fn reference(dir: &Path, f: &[String]) -> PathBuf {
    let out = dir.join("reference");
    let s = Command::new(BIN).arg("render").arg(scene()).arg("--out").arg(&out).args(f).stderr(Stdio::null()).status().unwrap();
    assert!(s.success());
    out
}

/// Start `serve`; returns the process and its URL once it listens.
pub fn serve(dir: &Path, out: &Path, f: &[String], listen: &str, extra: &[&str], name: &str) -> (Proc, String) {
    serve_with_env(dir, out, f, listen, extra, &[], name)
}

/// [`serve`] with environment variables set (e.g. `SWEEP_FAULT` for the
/// coordinator's own fault seams); `SWEEP_TOKEN` and `SWEEP_FAULT` are
/// otherwise removed, so the test's environment never leaks in.
pub fn serve_with_env(
    dir: &Path,
    out: &Path,
    f: &[String],
    listen: &str,
    extra: &[&str],
    env: &[(&str, &str)],
    name: &str,
) -> (Proc, String) {
    let addr_file = out.join(".sweep/addr");
    let _ = std::fs::remove_file(&addr_file);
    let mut cmd = Command::new(BIN);
    cmd.arg("serve").arg(scene()).arg("--out").arg(out).args(f).args(["--listen", listen]);
    // Short timings; `extra` (flag, value pairs) overrides them.
    let mut opts: Vec<(&str, &str)> = vec![("--heartbeat-ms", "200"), ("--lease-ms", "1000"), ("--backoff-ms", "50"), ("--linger-ms", "1500")];
    for kv in extra.chunks(2) {
        opts.retain(|(k, _)| *k != kv[0]);
        opts.push((kv[0], kv[1]));
    }
    for (k, v) in opts {
        cmd.args([k, v]);
    }
    cmd.env_remove("SWEEP_TOKEN").env_remove("SWEEP_FAULT");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let p = Proc::spawn(cmd, dir, name);
    let t = Instant::now();
    loop {
        if let Ok(a) = std::fs::read_to_string(&addr_file) {
            if a.ends_with('\n') {
                return (p, format!("http://{}", a.trim()));
            }
        }
        assert!(t.elapsed() < Duration::from_secs(60), "serve did not start\n{}", tail(&p.log));
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub fn worker(dir: &Path, url: &str, name: &str, fault: &str, extra: &[&str]) -> Proc {
    let mut cmd = Command::new(BIN);
    cmd.args(["join-worker", "--host", url, "--threads", "1", "--name", name, "--give-up-after", "60"])
        .arg("--cache")
        .arg(dir.join("cache"))
        .args(extra)
        .env("SWEEP_FAULT", fault)
        .env_remove("SWEEP_TOKEN");
    Proc::spawn(cmd, dir, name)
}

pub fn status(url: &str, token: Option<&str>) -> Option<Value> {
    let mut cmd = Command::new(BIN);
    cmd.args(["status", "--host", url, "--once"]).stderr(Stdio::null()).env_remove("SWEEP_TOKEN");
    if let Some(t) = token {
        cmd.args(["--token", t]);
    }
    let o = cmd.output().ok()?;
    if !o.status.success() {
        return None;
    }
    serde_json::from_slice(&o.stdout).ok()
}

pub fn wait_until(what: &str, timeout: Duration, mut f: impl FnMut() -> bool, logs: &[&Proc]) {
    let t = Instant::now();
    while !f() {
        if t.elapsed() > timeout {
            let l: Vec<String> = logs.iter().map(|p| tail(&p.log)).collect();
            panic!("timed out waiting for {what}\n{}", l.join("\n"));
        }
        std::thread::sleep(Duration::from_millis(25));
    }
}

pub fn worker_has_lease(s: &Value, name: &str) -> bool {
    s["workers"].as_array().into_iter().flatten().any(|w| w["hostname"] == name && !w["leases"].as_array().unwrap().is_empty())
}

pub fn assert_same_frames(a: &Path, b: &Path, frames: u32) {
    for f in 0..frames {
        let n = format!("frame_{f:04}.exr");
        let (x, y) = (std::fs::read(a.join(&n)).unwrap(), std::fs::read(b.join(&n)).unwrap());
        assert!(x == y, "{n} differs between {} and {}", a.display(), b.display());
    }
}

/// Exactly one commit per task key, and every key committed.
pub fn assert_exactly_once(out: &Path, frames: u32, iterations: u32) {
    let keys = sweep_coordinator::serve::journal_commits(out).unwrap();
    let mut set = std::collections::BTreeSet::new();
    for k in &keys {
        assert!(set.insert(*k), "{k} committed twice: {keys:?}");
    }
    assert_eq!(set.len() as u32, frames * iterations, "{keys:?}");
}

pub fn final_status(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join(".sweep/status.json")).unwrap()).unwrap()
}

/// A port free on loopback now (for a coordinator restarted on the same address).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}
