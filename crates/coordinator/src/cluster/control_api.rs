//! The operator-facing service (`Control`): status, Watch (a snapshot, then
//! deltas), cancel / hold / release (operator token only), frame previews.

use std::sync::Arc;
use std::time::Duration;

use sweep_job::journal::Record;
use sweep_proto::{ApiError, pb};
use tonic::{Request, Response, Status};

use super::worker_api::{BoxStream, Svc, blob_stream};
use super::{Outcome, lock};

#[tonic::async_trait]
impl pb::control_server::Control for Svc {
    async fn get_status(&self, _req: Request<pb::GetStatusRequest>) -> Result<Response<pb::JobStatus>, Status> {
        Ok(Response::new(self.job.status()))
    }

    type WatchStream = BoxStream<pb::WatchEvent>;

    async fn watch(&self, req: Request<pb::WatchRequest>) -> Result<Response<Self::WatchStream>, Status> {
        let interval = Duration::from_millis(req.into_inner().interval_ms.clamp(50, 60_000) as u64);
        let j = self.job.clone();
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        let mut seq = j.seq.subscribe();
        let mut fin = j.finished.subscribe();
        tokio::spawn(async move {
            let mut sent: Option<pb::JobStatus> = None;
            loop {
                let st = j.status();
                let last = !matches!(st.state.as_str(), "running" | "held" | "preprocessing");
                // A snapshot first, then deltas against what this stream sent.
                let event = match &sent {
                    None => pb::watch_event::Event::Snapshot(st.clone()),
                    Some(prev) => pb::watch_event::Event::Delta(sweep_proto::watch::delta(prev, &st)),
                };
                sent = Some(st);
                // A slow reader blocks only this task; events are never queued up.
                if tx.send(Ok(pb::WatchEvent { event: Some(event) })).await.is_err() || last {
                    break;
                }
                tokio::time::sleep(interval).await;
                tokio::select! {
                    r = seq.changed() => if r.is_err() { break },
                    _ = fin.changed() => {},
                    _ = tokio::time::sleep(Duration::from_secs(5)) => {},
                }
            }
        });
        Ok(Response::new(Box::pin(tokio_stream::wrappers::ReceiverStream::new(rx))))
    }

    async fn cancel(&self, req: Request<pb::CancelRequest>) -> Result<Response<pb::CancelResponse>, Status> {
        use pb::cancel_request::Action;
        if !sweep_proto::meta::role_of(&req).may_operate() {
            let why = if self.job.cfg.operator_token.is_some() {
                "hold, release and cancel need the operator token (--operator-token or SWEEP_OPERATOR_TOKEN), not the worker token"
            } else {
                "hold, release and cancel need an operator token, and this coordinator was started without one (--operator-token or SWEEP_OPERATOR_TOKEN); stop it with SIGINT/SIGTERM"
            };
            return Err(ApiError::Forbidden(why.into()).into());
        }
        let r = req.into_inner();
        let j = &self.job;
        crate::limits::bounded("reason", &r.reason, crate::limits::MAX_REASON).map_err(ApiError::Invalid)?;
        let action = Action::try_from(r.action)
            .map_err(|_| ApiError::Invalid(format!("action {} is not one of CANCEL (0), HOLD (1), RELEASE (2)", r.action)))?;
        match action {
            Action::Cancel => {
                lock(&j.sched).cancel();
                j.journal(Record::Cancelled);
                tracing::warn!("job cancelled by an operator");
                j.finish(Outcome::Cancelled);
            }
            Action::Hold => {
                let reason = if r.reason.is_empty() { "held by an operator".to_string() } else { r.reason };
                lock(&j.sched).hold(reason.clone());
                j.journal(Record::Held { reason });
            }
            Action::Release => {
                lock(&j.sched).release();
                j.journal(Record::Released);
            }
        }
        j.changed();
        Ok(Response::new(pb::CancelResponse { state: j.status().state }))
    }

    type GetPreviewStream = BoxStream<pb::BlobChunk>;

    async fn get_preview(&self, req: Request<pb::GetPreviewRequest>) -> Result<Response<Self::GetPreviewStream>, Status> {
        let f = req.into_inner().frame;
        let p = self.job.out.join(crate::output::frame_name(f, "png"));
        let bytes = tokio::fs::read(&p).await.map_err(|_| ApiError::NotFound(format!("no preview of frame {f} yet")))?;
        Ok(Response::new(blob_stream(Arc::new(bytes))))
    }
}
