//! `coordinator status --host URL`: a live terminal dashboard fed by the
//! `Watch` stream, or `--once` for one JSON snapshot that scripts can read.

use std::io::{IsTerminal, Write};

use anyhow::{Result, anyhow};
use serde_json::{Value, json};
use sweep_proto::pb;

use crate::cli::StatusArgs;

pub fn status_json(s: &pb::JobStatus) -> Value {
    json!({
        "state": s.state,
        "hold_reason": if s.hold_reason.is_empty() { Value::Null } else { Value::from(s.hold_reason.clone()) },
        "scene": s.scene,
        "epoch": s.epoch,
        "iterations_total": if s.iterations_total == 0 { Value::Null } else { Value::from(s.iterations_total) },
        "iterations_opened": s.iterations_opened,
        "tasks": {
            "total": s.tasks_total,
            "pending": s.tasks_pending,
            "leased": s.tasks_leased,
            "committed": s.tasks_committed,
            "requeued": s.requeued,
            "expired": s.expired,
            "refused": s.refused,
            "duplicates": s.duplicates,
            "failures": s.failures,
        },
        "frames": s.frames.iter().map(|f| json!({
            "frame": f.frame, "merged_iterations": f.merged_iterations, "committed_iterations": f.committed_iterations,
        })).collect::<Vec<_>>(),
        "workers": s.workers.iter().map(|w| json!({
            "id": w.id, "hostname": w.hostname, "threads": w.threads, "state": w.state,
            "tasks_committed": w.tasks_committed, "samples_per_second": w.samples_per_second,
            "leases": w.leases.iter().map(|k| json!({"iteration": k.iteration, "frame": k.frame})).collect::<Vec<_>>(),
            "last_seen_ms_ago": w.last_seen_ms_ago,
        })).collect::<Vec<_>>(),
        "elapsed_seconds": s.elapsed_seconds,
        "eta_seconds": if s.eta_seconds < 0.0 { Value::Null } else { Value::from(s.eta_seconds) },
        "merge_ms_mean": s.merge_ms_mean,
        "merge_ms_max": s.merge_ms_max,
        "iteration_merge_ms_mean": s.iteration_merge_ms_mean,
        "iterations_merged": s.iterations_merged,
        "result_bytes_received": s.result_bytes_received,
        "preprocess": if s.preprocess_parts == 0 { Value::Null } else { json!({"parts": s.preprocess_parts, "done": s.preprocess_parts_done}) },
        "seq": s.seq,
    })
}

fn bar(done: u32, total: u32, width: usize) -> String {
    let f = if total == 0 { 0 } else { (done as usize * width / total as usize).min(width) };
    format!("[{}{}]", "#".repeat(f), ".".repeat(width - f))
}

/// The dashboard as text (one screen).
pub fn render_dashboard(s: &pb::JobStatus) -> String {
    let mut o = String::new();
    let total_it = if s.iterations_total == 0 { s.iterations_opened } else { s.iterations_total };
    let eta = if s.eta_seconds < 0.0 { "?".to_string() } else { format!("{:.0}s", s.eta_seconds) };
    o += &format!(
        "sweep  {}  [{}]  run {}  elapsed {:.0}s  eta {}\n",
        s.scene, s.state, s.epoch, s.elapsed_seconds, eta
    );
    if !s.hold_reason.is_empty() {
        o += &format!("HOLD: {}\n", s.hold_reason);
    }
    if s.preprocess_parts > 0 {
        o += &format!(
            "preprocess {} {}/{} frames (farmed out to the workers)\n",
            bar(s.preprocess_parts_done, s.preprocess_parts, 30),
            s.preprocess_parts_done,
            s.preprocess_parts
        );
    }
    o += &format!(
        "tasks {}/{} committed, {} leased, {} pending | requeued {} expired {} refused {} duplicates {} failures {} | merge {:.1} ms/iteration, {:.1} ms/result mean, {:.1} max\n",
        s.tasks_committed, s.tasks_total, s.tasks_leased, s.tasks_pending, s.requeued, s.expired, s.refused, s.duplicates,
        s.failures, s.iteration_merge_ms_mean, s.merge_ms_mean, s.merge_ms_max
    );
    o += &format!("frames (iterations merged / {total_it}):\n");
    for f in &s.frames {
        o += &format!("  {:04} {} {}/{} (committed {})\n", f.frame, bar(f.merged_iterations, total_it, 30), f.merged_iterations, total_it, f.committed_iterations);
    }
    o += "workers:\n";
    for w in &s.workers {
        let leases: Vec<String> = w.leases.iter().map(|k| format!("{}:{}", k.iteration, k.frame)).collect();
        o += &format!(
            "  {:>14x} {:<20} {:>3} thr {:<5} {:>5} tasks {:>10.0} samples/s  {}\n",
            w.id, w.hostname, w.threads, w.state, w.tasks_committed, w.samples_per_second, leases.join(" ")
        );
    }
    o
}

pub fn run(args: StatusArgs) -> Result<i32> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async move {
        // The operator token when given (it can do everything), else the worker token.
        let token = args.operator_token.as_deref().filter(|t| !t.is_empty()).or(args.token.as_deref());
        let ch = sweep_worker::connect(&args.host, token, args.tls_ca.as_ref(), None).await?;
        let mut c = sweep_worker::control_client(ch);
        let st = |e: tonic::Status| anyhow!("{} ({:?})", e.message(), e.code());
        if let Some(a) = &args.action {
            use pb::cancel_request::Action;
            let action = match a.as_str() {
                "hold" => Action::Hold,
                "release" => Action::Release,
                _ => Action::Cancel,
            };
            let r = c.cancel(pb::CancelRequest { action: action as i32, reason: String::new() }).await.map_err(st)?;
            println!("{}", json!({ "state": r.into_inner().state }));
            return Ok(0);
        }
        if args.once {
            let s = c.get_status(pb::GetStatusRequest {}).await.map_err(st)?.into_inner();
            println!("{}", serde_json::to_string_pretty(&status_json(&s))?);
            return Ok(0);
        }
        let tty = std::io::stdout().is_terminal();
        let mut stream = c.watch(pb::WatchRequest { interval_ms: 250 }).await.map_err(st)?.into_inner();
        let mut last = None;
        let mut s = pb::JobStatus::default();
        while let Some(ev) = stream.message().await.map_err(st)? {
            match ev.event {
                Some(pb::watch_event::Event::Snapshot(full)) => s = full,
                Some(pb::watch_event::Event::Delta(d)) => sweep_proto::watch::apply(&mut s, d),
                None => continue,
            }
            let text = render_dashboard(&s);
            let mut out = std::io::stdout().lock();
            if tty {
                let _ = write!(out, "\x1b[2J\x1b[H{text}");
            } else {
                let _ = writeln!(out, "{text}");
            }
            let _ = out.flush();
            last = Some(s.state.clone());
        }
        Ok(if last.as_deref() == Some("done") { 0 } else { 1 })
    })
}
