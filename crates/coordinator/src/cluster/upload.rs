//! A result stream (SubmitResult): header checks before any data, then
//! chunk order, CRC-32 per chunk, size, SHA-256 of the whole, under idle and
//! total deadlines; then the commit ([`super::commit`]) on a blocking thread.

use std::sync::Arc;
use std::time::{Duration, Instant};

use sweep_job::{Submit, TaskKey};
use sweep_proto::pb::{self, result_chunk::Part};
use sweep_proto::{ApiError, MAX_CHUNK_BYTES, codec};
use tonic::{Request, Response, Status, Streaming};

use super::{Job, lock};

/// The result codec this coordinator accepts (sweep_proto::codec).
pub use sweep_proto::codec::CODEC_TASK_RESULT;
/// Largest result accepted (the centre frame ±20 frames at 1024² is ~1 GiB; refuse beyond 2 GiB).
pub const MAX_RESULT_BYTES: u64 = 2 << 30;

/// The next message of a result stream, within `idle` and before `end`;
/// past either the stream is closed as UNAVAILABLE (the worker keeps its
/// result and retries).
async fn next_part(stream: &mut Streaming<pb::ResultChunk>, idle: Duration, end: Instant) -> Result<Option<pb::ResultChunk>, Status> {
    let left = end.saturating_duration_since(Instant::now());
    match tokio::time::timeout(left.min(idle), stream.message()).await {
        Ok(r) => r,
        Err(_) => Err(ApiError::Unavailable(format!(
            "the upload sent nothing for {} ms, or ran past its total deadline: closed; retry",
            left.min(idle).as_millis()
        ))
        .into()),
    }
}

/// The body of `Coordinator::submit_result`.
pub(super) async fn submit(j: Arc<Job>, req: Request<Streaming<pb::ResultChunk>>) -> Result<Response<pb::SubmitResultResponse>, Status> {
    let mut stream = req.into_inner();
    // Deadlines: the next message within upload_idle_ms, the whole
    // stream within upload_total_ms; an upload slot only once a valid
    // header is in (an idle stream holds nothing).
    let idle = Duration::from_millis(j.cfg.upload_idle_ms.max(1));
    let end = Instant::now() + Duration::from_millis(j.cfg.upload_total_ms.max(1));
    let first = next_part(&mut stream, idle, end).await?.ok_or_else(|| ApiError::Invalid("empty result stream".into()))?;
    let Some(Part::Header(h)) = first.part else {
        return Err(ApiError::Invalid("a result stream must start with its header".into()).into());
    };
    j.touch(h.worker_id)?;
    let key: TaskKey = sweep_proto::required(h.key, "header.key")?.into();
    let lease: sweep_job::LeaseId = sweep_proto::required(h.lease, "header.lease")?.into();
    if h.job_digest != j.job_digest {
        return Err(ApiError::StaleLease("the result is for another job (scene or settings changed)".into()).into());
    }
    // Refuse a dead lease before receiving the data; acknowledge a duplicate at once.
    let verdict = if h.preparation { check_part_header(&j, &h, key, lease)? } else { check_task_header(&j, &h, key, lease)? };
    if verdict == Submit::Duplicate {
        return Ok(Response::new(pb::SubmitResultResponse { committed: false, already_committed: true }));
    }
    let Ok(_permit) = j.uploads.try_acquire() else {
        return Err(ApiError::Busy { retry_after_ms: 200 }.into());
    };
    let expect = h.total_bytes;
    let mut data: Vec<u8> = Vec::with_capacity(expect.min(64 << 20) as usize);
    let mut trailer = None;
    while let Some(m) = next_part(&mut stream, idle, end).await? {
        match m.part {
            Some(Part::Data(c)) => {
                if trailer.is_some() {
                    return Err(ApiError::Invalid("data after the trailer".into()).into());
                }
                if c.offset != data.len() as u64 {
                    return Err(ApiError::Invalid(format!("chunk at offset {} but {} bytes received", c.offset, data.len())).into());
                }
                if c.data.len() > MAX_CHUNK_BYTES || data.len() as u64 + c.data.len() as u64 > expect {
                    return Err(ApiError::Invalid("chunk too large or past the announced size".into()).into());
                }
                if codec::crc32(&c.data) != c.crc32 {
                    return Err(ApiError::DataLoss(format!("corrupt chunk at offset {} (CRC-32 mismatch)", c.offset)).into());
                }
                data.extend_from_slice(&c.data);
                // An upload in progress is proof of life: keep the lease.
                match (&j.prep, h.preparation) {
                    (Some(p), true) => {
                        lock(&p.sched).renew(h.worker_id, lease, j.now_ms());
                    }
                    _ => {
                        lock(&j.sched).renew(h.worker_id, lease, j.now_ms());
                    }
                }
            }
            Some(Part::Trailer(t)) => trailer = Some(t),
            Some(Part::Header(_)) => return Err(ApiError::Invalid("a second header".into()).into()),
            None => return Err(ApiError::Invalid("an empty message".into()).into()),
        }
    }
    let received = Instant::now();
    let t = trailer.ok_or_else(|| ApiError::Invalid("stream ended before the trailer".into()))?;
    if data.len() as u64 != expect {
        return Err(ApiError::Invalid(format!("{} bytes received, {expect} announced", data.len())).into());
    }
    if t.sha256 != codec::sha256(&data) {
        return Err(ApiError::DataLoss(format!("SHA-256 of the result of {key} does not match its trailer")).into());
    }
    if !h.preparation {
        // Render results only (a part's size is its file's, .sweep/preprocess).
        let mut m = lock(&j.metrics);
        m.result_bytes += data.len() as u64;
        m.results_received += 1;
    }
    let jj = j.clone();
    let resp = tokio::task::spawn_blocking(move || {
        if h.preparation { jj.commit_part_blocking(&h, data) } else { jj.commit_blocking(&h, data, received) }
    })
    .await
    .map_err(|e| ApiError::Internal(e.to_string()))??;
    if resp.committed {
        tracing::debug!(%key, "committed");
    }
    Ok(Response::new(resp))
}

/// A preprocess part's header: the part codec, the job's size, a part of
/// this job, a size a part can have, and the parts table's verdict on its
/// lease (tagged under the parts' own digest) before any data.
fn check_part_header(j: &Job, h: &pb::ResultHeader, key: TaskKey, lease: sweep_job::LeaseId) -> Result<Submit, Status> {
    let Some(p) = &j.prep else {
        return Err(ApiError::Invalid("this job's preprocess is not farmed out: no part is leased".into()).into());
    };
    let s = &j.settings;
    if h.codec != codec::CODEC_PREP_PART {
        let c: String = h.codec.chars().take(crate::limits::MAX_CODEC).collect();
        return Err(ApiError::Invalid(format!("codec '{c}' is not supported for a preprocess part (expected {})", codec::CODEC_PREP_PART)).into());
    }
    if (h.width, h.height) != (s.width, s.height) {
        return Err(ApiError::Invalid(format!("part is {}x{}, the job renders {}x{}", h.width, h.height, s.width, s.height)).into());
    }
    if key.iteration != 0 || !p.parts.contains(&key.frame) {
        return Err(ApiError::Invalid(format!("{key} is not a preprocess part of this job (frames {:?})", s.frames())).into());
    }
    let most = crate::validate::max_part_bytes(s);
    if h.total_bytes == 0 || h.total_bytes > most {
        return Err(ApiError::Invalid(format!("total_bytes {} is outside (0, {most}], what a preprocess part of this job can be", h.total_bytes)).into());
    }
    let granted = lease.epoch <= j.epoch && j.lease_key.verify(&p.tag_digest, key, lease, &h.lease_tag);
    match lock(&p.sched).check_submit_from(h.worker_id, key, lease, j.now_ms(), granted) {
        Err(r) => {
            tracing::warn!(worker = h.worker_id, frame = key.frame, "preprocess part refused: {r}");
            j.changed();
            Err(ApiError::from(r).into())
        }
        Ok(v) => Ok(v),
    }
}

/// A render task's header: codec, size, a task of this job, a size its
/// result can have, and the ledger's verdict on its lease before any data.
fn check_task_header(j: &Job, h: &pb::ResultHeader, key: TaskKey, lease: sweep_job::LeaseId) -> Result<Submit, Status> {
    let s = &j.settings;
    if h.codec != CODEC_TASK_RESULT {
        let c: String = h.codec.chars().take(crate::limits::MAX_CODEC).collect();
        return Err(ApiError::Invalid(format!("codec '{c}' is not supported (expected {CODEC_TASK_RESULT})")).into());
    }
    if (h.width, h.height) != (s.width, s.height) {
        return Err(ApiError::Invalid(format!(
            "result is {}x{}, the job renders {}x{}",
            h.width, h.height, s.width, s.height
        ))
        .into());
    }
    if !lock(&j.sched).in_job(key) {
        return Err(ApiError::Invalid(format!("{key} is outside the job (frames {:?}, {} iterations)", s.frames(), s.iterations)).into());
    }
    let expect = h.total_bytes;
    let most = crate::validate::max_payload_bytes(s);
    if expect == 0 || expect > most {
        return Err(ApiError::Invalid(format!("total_bytes {expect} is outside (0, {most}], what a task of this job can produce")).into());
    }
    // A lease of an earlier run counts only with this job's tag for it.
    let granted = j.verified_grant(key, lease, &h.lease_tag);
    let earlier = granted && lease.epoch < j.epoch;
    match lock(&j.sched).check_submit_from(h.worker_id, key, lease, j.now_ms(), granted) {
        Err(r) => {
            tracing::warn!(worker = h.worker_id, %key, "result refused: {r}");
            j.changed();
            return Err(ApiError::from(r).into());
        }
        Ok(Submit::Duplicate) => {
            tracing::info!(worker = h.worker_id, %key, "duplicate result acknowledged and dropped");
            j.changed();
            return Ok(Submit::Duplicate);
        }
        Ok(Submit::Accept) => {}
    }
    if earlier {
        tracing::info!(worker = h.worker_id, %key, "a result leased before the restart: accepted (its lease tag verifies)");
    }
    Ok(Submit::Accept)
}
