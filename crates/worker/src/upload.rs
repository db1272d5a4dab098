//! The outbox: a finished result, kept until the coordinator has answered
//! for it (committed, duplicate or refused), and its upload as a stream of
//! chunks under the grant's lease and tag.

use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use sweep_core::TaskResult;
use sweep_proto::codec::{CODEC_PREP_PART, CODEC_TASK_RESULT};
use sweep_proto::{ApiError, codec, pb};

use crate::connect::Client;
use crate::fault::Fault;

/// A finished result waiting for the coordinator's answer.
pub(crate) struct Outbox {
    pub(crate) key: pb::TaskKey,
    pub(crate) lease: pb::Lease,
    pub(crate) job_digest: Vec<u8>,
    /// The grant's tag: lets the result count after a coordinator restart.
    pub(crate) lease_tag: Vec<u8>,
    pub(crate) stats: pb::TaskStats,
    pub(crate) data: Arc<Vec<u8>>,
    pub(crate) width: u32,
    pub(crate) height: u32,
    /// A preprocess part (TaskGrant.preparation), not a task's result.
    pub(crate) preparation: bool,
}

impl Outbox {
    /// The result `r` of the task granted by `g` under (`key`, `lease`), encoded for upload.
    pub(crate) fn new(key: pb::TaskKey, lease: pb::Lease, g: &pb::TaskGrant, r: &TaskResult) -> Result<Outbox> {
        Ok(Outbox {
            key,
            lease,
            job_digest: g.job_digest.clone(),
            lease_tag: g.lease_tag.clone(),
            stats: pb::TaskStats { samples: r.stats.samples, rays: r.stats.rays, non_finite: r.stats.non_finite, seconds: r.stats.seconds },
            data: Arc::new(postcard::to_stdvec(r).context("cannot encode a result")?),
            width: r.buffer.width,
            height: r.buffer.height,
            preparation: false,
        })
    }

    /// Part `key.frame` of the job's preprocess (its wire form `bytes`),
    /// granted by `g`, for a job of `width` × `height`.
    pub(crate) fn part(key: pb::TaskKey, lease: pb::Lease, g: &pb::TaskGrant, bytes: Vec<u8>, seconds: f64, width: u32, height: u32) -> Outbox {
        Outbox {
            key,
            lease,
            job_digest: g.job_digest.clone(),
            lease_tag: g.lease_tag.clone(),
            stats: pb::TaskStats { seconds, ..Default::default() },
            data: Arc::new(bytes),
            width,
            height,
            preparation: true,
        }
    }

    /// Stream the result to the coordinator in chunks of `chunk` bytes and
    /// return its verdict (committed, duplicate, or why it was refused).
    pub(crate) async fn submit(&self, client: &mut Client, id: u64, chunk: usize, fault: &Fault) -> Result<pb::SubmitResultResponse, ApiError> {
        let ob = self;
        let header = pb::ResultHeader {
            worker_id: id,
            key: Some(ob.key),
            lease: Some(ob.lease),
            job_digest: ob.job_digest.clone(),
            width: ob.width,
            height: ob.height,
            codec: if ob.preparation { CODEC_PREP_PART } else { CODEC_TASK_RESULT }.into(),
            total_bytes: ob.data.len() as u64,
            stats: Some(ob.stats),
            lease_tag: ob.lease_tag.clone(),
            preparation: ob.preparation,
        };
        let msgs = codec::result_messages(header, &ob.data, chunk);
        let r = if let Some(n) = fault.exit_after_chunks {
            let (tx, rx) = tokio::sync::mpsc::channel(4);
            tokio::spawn(async move {
                for (i, m) in msgs.into_iter().enumerate() {
                    if i > n {
                        tokio::time::sleep(Duration::from_millis(300)).await;
                        eprintln!("SWEEP_FAULT: exiting mid-upload after {n} chunk(s)");
                        std::process::exit(3);
                    }
                    if tx.send(m).await.is_err() {
                        return;
                    }
                }
            });
            client.submit_result(tokio_stream::wrappers::ReceiverStream::new(rx)).await
        } else {
            client.submit_result(tokio_stream::iter(msgs)).await
        };
        r.map(|r| r.into_inner()).map_err(|s| ApiError::from(&s))
    }
}
