//! The worker's cache of what a job needs besides its tasks: the scene
//! (the coordinator's bundle, unpacked under its digest) and the job's
//! prepared state (integrators that prepare once per job), both fetched as
//! content-addressed blobs and checked against their digests, and the
//! world built from them.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use sweep_core::{Integrator, RenderSettings, World};
use sweep_proto::{codec, pb};

use crate::connect::Client;

/// A job's world and integrator, ready to run its tasks.
pub(crate) struct Loaded {
    pub(crate) job_digest: Vec<u8>,
    pub(crate) world: Arc<World>,
    pub(crate) integrator: Arc<dyn Integrator>,
    /// The digest of the prepared state installed (None: none yet; the
    /// farmed preprocess is installed when the first render task names it).
    pub(crate) prepared: Option<Vec<u8>>,
    cache: std::path::PathBuf,
}

impl Loaded {
    /// Make sure the prepared state `digest` (a render grant's
    /// `preprocess_digest`) is installed: fetched once, checked against its
    /// digest and the job, kept in the cache.
    pub(crate) async fn ensure_prepared(&mut self, client: &mut Client, digest: &[u8]) -> Result<()> {
        if digest.is_empty() || self.prepared.as_deref() == Some(digest) {
            return Ok(());
        }
        let b = preprocess_bytes(client, digest, &self.cache).await?;
        let (world, integrator) = (self.world.clone(), self.integrator.clone());
        tokio::task::spawn_blocking(move || integrator.install_prepared(&world, &b))
            .await?
            .map_err(|e| anyhow!("the coordinator's preprocess does not fit its job: {e}"))?;
        self.prepared = Some(digest.to_vec());
        Ok(())
    }
}

/// The prepared state with digest `digest`, from the cache or fetched into it.
async fn preprocess_bytes(client: &mut Client, digest: &[u8], cache: &Path) -> Result<Vec<u8>> {
    let pdir = cache.join("preprocess");
    let file = pdir.join(format!("{}.bin", codec_hex(digest)));
    match std::fs::read(&file) {
        Ok(b) if codec::sha256(&b)[..] == digest[..] => Ok(b),
        _ => {
            let t = Instant::now();
            let b = fetch_blob(client, digest, "preprocess").await?;
            std::fs::create_dir_all(&pdir)?;
            sweep_film::io::write_bytes(&file, &b)?;
            tracing::info!(bytes = b.len(), ms = t.elapsed().as_millis() as u64, "preprocess fetched");
            Ok(b)
        }
    }
}

/// Fetch (or find in `cache`) the job's scene and prepared state, and build
/// the world and the integrator the job's settings name.
pub(crate) async fn load(client: &mut Client, job: &pb::JobInfo, cache: &Path) -> Result<Loaded> {
    let settings: RenderSettings = serde_json::from_str(&job.settings_json).context("the coordinator sent unreadable settings")?;
    let digest = codec_hex(&job.scene_digest);
    let dir = cache.join("scenes").join(&digest);
    let marker = dir.join(".complete");
    if !marker.exists() {
        let t = Instant::now();
        let bytes = fetch_blob(client, &job.scene_digest, "scene").await?;
        let bundle = sweep_proto::bundle::Bundle::decode(&bytes)?;
        let tmp = cache.join("scenes").join(format!(".{digest}.{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        bundle.unpack(&tmp)?;
        std::fs::write(tmp.join(".complete"), b"")?;
        if std::fs::rename(&tmp, &dir).is_err() {
            // Another worker sharing the cache got there first.
            let _ = std::fs::remove_dir_all(&tmp);
        }
        tracing::info!(bytes = bytes.len(), ms = t.elapsed().as_millis() as u64, "scene fetched into {}", dir.display());
    }
    let scene_path = dir.join(sweep_proto::bundle::safe_relative(&job.scene_name).ok_or_else(|| anyhow!("bad scene name"))?);
    let jd = job.job_digest.clone();
    // The coordinator ran the preprocess once for the job; fetch it (or
    // find it in the cache) instead of running it again on every worker.
    // (When it is farmed out, JobInfo names none yet: the first render
    // task's grant does, Loaded::ensure_prepared.)
    let pre_bytes = if job.preprocess_digest.is_empty() {
        None
    } else {
        Some(preprocess_bytes(client, &job.preprocess_digest, cache).await?)
    };
    let prepared = pre_bytes.is_some().then(|| job.preprocess_digest.clone());
    let (world, integrator) = tokio::task::spawn_blocking(move || -> Result<(World, Arc<dyn Integrator>)> {
        let scene = sweep_scene::load(&scene_path)?;
        let world = World::new(Arc::new(scene), settings);
        let integrator = sweep_integrators::for_settings(&world.settings);
        if let Some(b) = pre_bytes {
            integrator
                .install_prepared(&world, &b)
                .map_err(|e| anyhow!("the coordinator's preprocess does not fit its job: {e}"))?;
        }
        Ok((world, integrator))
    })
    .await??;
    Ok(Loaded { job_digest: jd, world: Arc::new(world), integrator, prepared, cache: cache.to_path_buf() })
}

/// A content-addressed download: chunks in order, checked against the digest.
async fn fetch_blob(client: &mut Client, digest: &[u8], what: &str) -> Result<Vec<u8>> {
    let mut s = client.fetch_blob(pb::FetchBlobRequest { digest: digest.to_vec() }).await?.into_inner();
    let mut bytes = Vec::new();
    while let Some(c) = s.message().await? {
        if c.offset != bytes.len() as u64 {
            bail!("{what} download out of order");
        }
        bytes.extend_from_slice(&c.data);
    }
    if codec::sha256(&bytes)[..] != digest[..] {
        bail!("{what} download does not match its digest");
    }
    Ok(bytes)
}

fn codec_hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}
