//! (g) The docker-compose cluster (a coordinator and two workers) renders a
//! short demo, and its frames equal the embedded render byte for byte.
//! Runs `deploy/compose-test.sh`: the image is built without any registry
//! (a debootstrap root file system imported as the base; the first run on a
//! machine spends a minute or two on it), from this build's binary, which
//! is also `worker` under that name. Skipped only where no Docker engine
//! answers (or with SWEEP_SKIP_COMPOSE=1).

use std::path::Path;
use std::process::Command;

#[test]
fn compose_cluster_matches_the_embedded_render() {
    if std::env::var_os("SWEEP_SKIP_COMPOSE").is_some_and(|v| v != "0") {
        eprintln!("SWEEP_SKIP_COMPOSE set: skipping the compose cluster test");
        return;
    }
    let docker = Command::new("docker").arg("info").output();
    let compose = Command::new("docker-compose").arg("version").output().is_ok_and(|o| o.status.success())
        || Command::new("docker").args(["compose", "version"]).output().is_ok_and(|o| o.status.success());
    if !docker.is_ok_and(|o| o.status.success()) || !compose {
        eprintln!("no Docker engine with Compose here: skipping the compose cluster test");
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let bins = tempfile::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_coordinator");
    for name in ["coordinator", "worker"] {
        std::fs::copy(exe, bins.path().join(name)).unwrap();
    }
    let o = Command::new("bash")
        .arg(root.join("deploy/compose-test.sh"))
        .env("SWEEP_BIN_DIR", bins.path())
        .env("SWEEP_COMPOSE_PROJECT", format!("sweeptest{}", std::process::id()))
        .output()
        .unwrap();
    let log = format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "compose cluster test failed:\n{log}");
    assert!(log.contains("frames identical to the embedded render"), "{log}");
}
