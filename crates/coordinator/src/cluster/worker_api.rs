//! The worker-facing service (`Coordinator`): register, heartbeat, lease,
//! fetch a blob, submit a result ([`super::upload`]), report a failure, leave.

use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use sweep_job::journal::Record;
use sweep_job::{Grant, TaskKey};
use sweep_proto::pb;
use sweep_proto::{ApiError, MAX_CHUNK_BYTES, PROTOCOL_VERSION};
use tokio_stream::Stream;
use tonic::{Request, Response, Status, Streaming};

use super::{Job, WorkerRec, lock};
use crate::journal;

#[derive(Clone)]
pub struct Svc {
    pub job: Arc<Job>,
}

pub(super) type BoxStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

pub(super) fn blob_stream(bytes: Arc<Vec<u8>>) -> BoxStream<pb::BlobChunk> {
    let total = bytes.len() as u64;
    let n = bytes.len().div_ceil(MAX_CHUNK_BYTES).max(1);
    Box::pin(tokio_stream::iter((0..n).map(move |i| {
        let a = i * MAX_CHUNK_BYTES;
        let b = (a + MAX_CHUNK_BYTES).min(bytes.len());
        Ok(pb::BlobChunk { total_bytes: total, offset: a as u64, data: bytes[a..b].to_vec() })
    })))
}

/// A file served in chunks, each read when the stream asks for it (a
/// positioned read from the page cache), so a blob of gigabytes costs the
/// coordinator one chunk of memory per download. A short read (the file
/// changed under us) ends the stream with an error; the worker checks the
/// digest anyway.
pub(super) fn file_stream(f: std::fs::File, total: u64) -> BoxStream<pb::BlobChunk> {
    use std::os::unix::fs::FileExt;
    let n = (total as usize).div_ceil(MAX_CHUNK_BYTES).max(1);
    Box::pin(tokio_stream::iter((0..n).map(move |i| {
        let a = (i * MAX_CHUNK_BYTES) as u64;
        let len = (total - a.min(total)).min(MAX_CHUNK_BYTES as u64) as usize;
        let mut data = vec![0u8; len];
        f.read_exact_at(&mut data, a).map_err(|e| Status::from(ApiError::Unavailable(format!("reading the blob: {e}; retry"))))?;
        Ok(pb::BlobChunk { total_bytes: total, offset: a, data })
    })))
}

#[tonic::async_trait]
impl pb::coordinator_server::Coordinator for Svc {
    async fn register(&self, req: Request<pb::RegisterRequest>) -> Result<Response<pb::RegisterResponse>, Status> {
        let r = req.into_inner();
        if r.protocol_version != PROTOCOL_VERSION {
            return Err(ApiError::Version { got: r.protocol_version, want: PROTOCOL_VERSION }.into());
        }
        use crate::limits::{MAX_HOSTNAME, MAX_VERSION, bounded};
        bounded("hostname", &r.hostname, MAX_HOSTNAME).map_err(ApiError::Invalid)?;
        bounded("worker_version", &r.worker_version, MAX_VERSION).map_err(ApiError::Invalid)?;
        if r.threads > 1 << 16 {
            return Err(ApiError::Invalid(format!("threads {} is not a thread count", r.threads)).into());
        }
        let j = &self.job;
        // When the coordinator runs the preprocess itself, hold a worker back
        // (long-poll, then "retry") until it is done: its JobInfo must name
        // the preprocess it will fetch. Farmed out, workers join at once and
        // run its parts.
        let mut ready = j.ready.subscribe();
        if !*ready.borrow() && j.prep.is_none() {
            let wait = tokio::time::timeout(Duration::from_secs(20), ready.wait_for(|r| *r)).await;
            if !matches!(wait, Ok(Ok(_))) {
                return Err(ApiError::Preparing("the coordinator is running the preprocess; retry".into()).into());
            }
        }
        let id = ((j.epoch as u64) << 32) | j.next_worker.fetch_add(1, Ordering::Relaxed);
        // The task tables before the worker table, the order `status` takes
        // them in (the other order could deadlock with it).
        let s = lock(&j.sched);
        let ps = j.prep.as_ref().map(|p| lock(&p.sched));
        let mut ws = lock(&j.workers);
        if ws.len() >= j.cfg.max_workers {
            // Prune the departed: those that left, then those lost for three
            // leases that hold nothing (their leases were requeued long ago).
            let idle = |id: u64| s.leases_of(id).is_empty() && ps.as_ref().is_none_or(|p| p.leases_of(id).is_empty());
            let gone = |w: &WorkerRec, id: u64| w.left || (w.last_seen.elapsed() > Duration::from_millis(3 * j.cfg.lease_ms) && idle(id));
            let before = ws.len();
            ws.retain(|&id, w| !gone(w, id));
            tracing::info!(pruned = before - ws.len(), "worker table full: departed workers pruned");
            if ws.len() >= j.cfg.max_workers {
                return Err(ApiError::Busy { retry_after_ms: 5000 }.into());
            }
        }
        drop((s, ps));
        ws.insert(
            id,
            WorkerRec {
                hostname: r.hostname.clone(),
                threads: r.threads,
                last_seen: Instant::now(),
                left: false,
                busy: false,
                tasks_committed: 0,
                samples: 0,
                task_seconds: 0.0,
            },
        );
        drop(ws);
        tracing::info!(worker = id, host = %r.hostname, threads = r.threads, version = %r.worker_version, "worker joined");
        j.changed();
        Ok(Response::new(pb::RegisterResponse { worker_id: id, job: Some(j.job_info()) }))
    }

    async fn heartbeat(&self, req: Request<pb::HeartbeatRequest>) -> Result<Response<pb::HeartbeatResponse>, Status> {
        let r = req.into_inner();
        let j = &self.job;
        j.touch(r.worker_id)?;
        let now = j.now_ms();
        let mut revoked = Vec::new();
        let done = {
            let mut s = lock(&j.sched);
            for l in r.leases {
                let (Some(k), Some(lease)) = (l.key, l.lease) else { continue };
                let live = match (&j.prep, l.preparation) {
                    (Some(p), true) => {
                        let mut ps = lock(&p.sched);
                        ps.renew(r.worker_id, lease.into(), now) || ps.committed_under(k.into(), lease.into())
                    }
                    (None, true) => false,
                    (_, false) => s.renew(r.worker_id, lease.into(), now) || s.committed_under(k.into(), lease.into()),
                };
                if !live {
                    revoked.push(pb::HeldLease { key: Some(k), lease: Some(lease), preparation: l.preparation });
                }
            }
            s.is_done()
        };
        Ok(Response::new(pb::HeartbeatResponse { revoked, done, next_ms: j.cfg.heartbeat_ms as u32 }))
    }

    async fn lease_task(&self, req: Request<pb::LeaseTaskRequest>) -> Result<Response<pb::LeaseTaskResponse>, Status> {
        use pb::lease_task_response::Outcome as O;
        let r = req.into_inner();
        let j = &self.job;
        let deadline = Instant::now() + Duration::from_millis(r.wait_ms.min(20_000) as u64);
        loop {
            j.touch(r.worker_id)?;
            let notified = j.wake.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            if j.finished.borrow().is_some() {
                return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::Done(true)) }));
            }
            // A full disk: no new work until writes succeed (the worker backs off, stays registered).
            if let Some(d) = lock(&j.disk_error).clone() {
                return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::Held(d)) }));
            }
            // Before the preprocess is assembled only its parts are leased
            // (farmed out; run here, no worker is registered before it).
            let ready = *j.ready.borrow();
            let g = if ready {
                lock(&j.sched).grant(r.worker_id, j.now_ms())
            } else {
                j.grant_part(r.worker_id).unwrap_or(Grant::Wait { retry_after_ms: 200 })
            };
            let wait = match g {
                Grant::Task(g) => {
                    if let Some(w) = lock(&j.workers).get_mut(&r.worker_id) {
                        w.busy = true;
                    }
                    tracing::debug!(worker = r.worker_id, key = %g.key, preprocess_part = !ready, "leased");
                    j.changed();
                    return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::Task(j.grant_message(&g, !ready))) }));
                }
                Grant::Done => return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::Done(true)) })),
                Grant::Held(reason) => return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::Held(reason)) })),
                Grant::Wait { retry_after_ms } => retry_after_ms,
            };
            let now = Instant::now();
            if now >= deadline {
                return Ok(Response::new(pb::LeaseTaskResponse { outcome: Some(O::RetryAfterMs(wait.min(5000) as u32)) }));
            }
            let sleep = Duration::from_millis(wait).min(deadline - now);
            let _ = tokio::time::timeout(sleep, notified).await;
        }
    }

    type FetchBlobStream = BoxStream<pb::BlobChunk>;

    async fn fetch_blob(&self, req: Request<pb::FetchBlobRequest>) -> Result<Response<Self::FetchBlobStream>, Status> {
        let r = req.into_inner();
        if r.digest == self.job.bundle_digest {
            return Ok(Response::new(blob_stream(self.job.bundle.clone())));
        }
        match self.job.preprocess.get() {
            Some((super::job::Blob::Memory(bytes), d)) if r.digest == d[..] => Ok(Response::new(blob_stream(bytes.clone()))),
            Some((super::job::Blob::File { path, len }, d)) if r.digest == d[..] => {
                let f = std::fs::File::open(path).map_err(|e| ApiError::Unavailable(format!("the preprocess file: {e}; retry")))?;
                Ok(Response::new(file_stream(f, *len)))
            }
            _ => Err(ApiError::NotFound(format!("no blob with digest {}", journal::hex(&r.digest))).into()),
        }
    }

    async fn submit_result(&self, req: Request<Streaming<pb::ResultChunk>>) -> Result<Response<pb::SubmitResultResponse>, Status> {
        super::upload::submit(self.job.clone(), req).await
    }

    async fn report_failure(&self, req: Request<pb::ReportFailureRequest>) -> Result<Response<pb::ReportFailureResponse>, Status> {
        let mut r = req.into_inner();
        let j = &self.job;
        j.touch(r.worker_id)?;
        let key: TaskKey = sweep_proto::required(r.key, "key")?.into();
        let lease = sweep_proto::required(r.lease, "lease")?.into();
        // A diagnostic: kept, but bounded (it goes into the hold reason and the status).
        if r.error.len() > crate::limits::MAX_ERROR {
            let cut = (0..=crate::limits::MAX_ERROR).rev().find(|&i| r.error.is_char_boundary(i)).unwrap_or(0);
            r.error.truncate(cut);
            r.error.push('…');
        }
        if r.preparation {
            let p = j.prep.as_ref().ok_or_else(|| ApiError::Invalid("this job's preprocess is not farmed out".into()))?;
            tracing::warn!(worker = r.worker_id, frame = key.frame, error = %r.error, "a preprocess part failed on a worker");
            let mut s = lock(&p.sched);
            let before = s.hold_reason().is_some();
            s.fail(r.worker_id, key, lease, &r.error, j.now_ms()).map_err(ApiError::from)?;
            if let (false, Some(reason)) = (before, s.hold_reason()) {
                tracing::error!("job on hold: the preprocess: {reason}");
            }
            drop(s);
            j.changed();
            return Ok(Response::new(pb::ReportFailureResponse {}));
        }
        tracing::warn!(worker = r.worker_id, %key, error = %r.error, "task failed on a worker");
        let held = {
            let mut s = lock(&j.sched);
            let before = s.hold_reason().is_some();
            s.fail(r.worker_id, key, lease, &r.error, j.now_ms()).map_err(ApiError::from)?;
            (!before).then(|| s.hold_reason().map(str::to_string)).flatten()
        };
        if let Some(reason) = held {
            tracing::error!("job on hold: {reason}");
            j.journal(Record::Held { reason });
        }
        j.changed();
        Ok(Response::new(pb::ReportFailureResponse {}))
    }

    async fn deregister(&self, req: Request<pb::DeregisterRequest>) -> Result<Response<pb::DeregisterResponse>, Status> {
        let r = req.into_inner();
        let j = &self.job;
        let mut keys = lock(&j.sched).release_worker(r.worker_id);
        if let Some(p) = &j.prep {
            keys.extend(lock(&p.sched).release_worker(r.worker_id));
        }
        if let Some(w) = lock(&j.workers).get_mut(&r.worker_id) {
            w.left = true;
        }
        tracing::info!(worker = r.worker_id, requeued = keys.len(), "worker left");
        j.changed();
        Ok(Response::new(pb::DeregisterResponse {}))
    }
}
