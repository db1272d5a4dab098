//! The job's limits, checked before anything is written: the memory a job
//! needs (estimated from its settings), the number of frames, the sizes of
//! the scene's files, the strength of a token on a public address, and the
//! bounds on every string a client sends (docs/distributed.md, "Limits").
//! Each refusal is one line naming the limit and how to raise it.

use std::path::Path;

use sweep_core::RenderSettings;

/// Frames per job. `JobStatus` lists every frame (≤ 14 bytes each on the
/// wire), so 100 000 frames stay below 1.4 MiB of the 4 MiB message limit.
pub const MAX_FRAMES: u32 = 100_000;
/// Worker records kept for `status`. Departed ones are pruned first when the
/// table is full; a worker record is ≤ 256 + 64 + 16 × 12 bytes on the wire,
/// so the table stays below 0.6 MiB.
pub const MAX_WORKERS: usize = 1000;
/// Leases listed per worker in `status` (a worker holds one at a time).
pub const MAX_LISTED_LEASES: usize = 16;
/// Open TCP connections at most (each holds a file descriptor).
pub const MAX_CONNECTIONS: usize = 512;
/// A new connection must send its first bytes (the HTTP/2 preface) within this.
pub const HANDSHAKE_MS: u64 = 10_000;
/// A connection that sends nothing for this long is closed. Live HTTP/2 peers
/// answer the server's keepalive pings every 30 s, so only dead or idle
/// hostile ones reach it.
pub const CONNECTION_IDLE_MS: u64 = 120_000;
/// A result stream must send its header within this, and then a chunk at
/// least this often.
pub const UPLOAD_IDLE_MS: u64 = 30_000;
/// A whole upload at most (a 2 GiB result at 5 MiB/s).
pub const UPLOAD_TOTAL_MS: u64 = 400_000;

/// Longest string field accepted from a client, by field.
pub const MAX_HOSTNAME: usize = 256;
pub const MAX_VERSION: usize = 64;
pub const MAX_ERROR: usize = 4096;
pub const MAX_REASON: usize = 1024;
pub const MAX_CODEC: usize = 64;
pub const MAX_DIGEST: usize = 32;

/// Shortest token accepted on a non-loopback address.
pub const MIN_TOKEN_CHARS: usize = 16;

/// A string field of a request, refused if longer than `max` bytes.
pub fn bounded(field: &str, value: &str, max: usize) -> Result<(), String> {
    if value.len() > max {
        return Err(format!("{field} is {} bytes long, at most {max} are accepted", value.len()));
    }
    Ok(())
}

/// Why a token must not guard a public address, if it must not.
pub fn weak_token(t: &str) -> Option<String> {
    const PLACEHOLDERS: &[&str] = &[
        "change-me",
        "changeme",
        "change_me",
        "secret",
        "password",
        "token",
        "sweep",
        "test",
        "admin",
        "default",
        "example",
        "placeholder",
        "compose-test",
    ];
    let low = t.to_ascii_lowercase();
    if PLACEHOLDERS.iter().any(|p| low == *p || low.trim_end_matches(|c: char| c.is_ascii_digit()) == *p) {
        return Some(format!("'{t}' is a well-known placeholder"));
    }
    if t.chars().count() < MIN_TOKEN_CHARS {
        return Some(format!("it has {} characters, fewer than {MIN_TOKEN_CHARS}", t.chars().count()));
    }
    let distinct: std::collections::BTreeSet<char> = t.chars().collect();
    if distinct.len() < 4 {
        return Some(format!("it uses only {} distinct characters", distinct.len()));
    }
    None
}

/// `64G`, `512M`, `1.5GiB`, `1000000` (bytes).
pub fn parse_bytes(s: &str) -> Option<u64> {
    let t = s.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let n: f64 = num.parse().ok()?;
    let mult = match unit.trim().to_ascii_lowercase().trim_end_matches("ib").trim_end_matches('b') {
        "" => 1u64,
        "k" => 1 << 10,
        "m" => 1 << 20,
        "g" => 1 << 30,
        "t" => 1 << 40,
        _ => return None,
    };
    let v = n * mult as f64;
    (v.is_finite() && v >= 1.0 && v < u64::MAX as f64).then_some(v as u64)
}

pub fn human(b: u64) -> String {
    let b = b as f64;
    if b >= (1u64 << 40) as f64 {
        format!("{:.1} TiB", b / (1u64 << 40) as f64)
    } else if b >= (1u64 << 30) as f64 {
        format!("{:.1} GiB", b / (1u64 << 30) as f64)
    } else {
        format!("{:.1} MiB", b / (1u64 << 20) as f64)
    }
}

/// Physical memory of this machine (Linux MemTotal), if known.
pub fn machine_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The memory limit in force and where it comes from.
pub fn memory_limit(flag: Option<&str>) -> Result<(u64, &'static str), String> {
    match flag {
        Some(s) => parse_bytes(s)
            .map(|b| (b, "--max-memory"))
            .ok_or_else(|| format!("--max-memory '{s}': expected a size such as 16G, 512M or a number of bytes")),
        None => Ok((machine_memory().unwrap_or(u64::MAX), "this machine's memory")),
    }
}

/// Frame accumulators kept in memory by default (`--accumulator-memory`):
/// every frame of a 256² × 60-frame job (94 MiB) and more, 45 frames at
/// 1280×720; beyond it they wait on disk (accum.rs).
pub const DEFAULT_ACCUMULATOR_MEMORY: u64 = 1 << 30;

/// The accumulator budget in force (`--accumulator-memory`, or the default).
pub fn accumulator_memory(flag: Option<&str>) -> Result<u64, String> {
    match flag {
        Some(s) => parse_bytes(s)
            .ok_or_else(|| format!("--accumulator-memory '{s}': expected a size such as 4G, 512M or a number of bytes")),
        None => Ok(DEFAULT_ACCUMULATOR_MEMORY),
    }
}

/// What a job holds in memory at its peak, by part (bytes).
#[derive(Clone, Debug, PartialEq)]
pub struct MemoryEstimate {
    pub parts: Vec<(String, u64)>,
}

impl MemoryEstimate {
    pub fn total(&self) -> u64 {
        self.parts.iter().fold(0u64, |a, (_, b)| a.saturating_add(*b))
    }
}

/// Bytes of one task's result: its centre frame, plus (pmcer-time) the
/// other frames of its window, each counted as an f64 RGB buffer. Window
/// frames travel sparse (`sweep_core::sparse`: only pixels that received
/// deposits, ≤ 25 B each on the wire, 28 B decoded), so this is the worst
/// case of a window every pixel of which received energy, within 17%;
/// typical results are several times smaller (docs/benchmarks.md §9).
pub fn result_bytes(s: &RenderSettings) -> u64 {
    let frames = s.frames().len() as u64;
    let buffer = s.width as u64 * s.height as u64 * 24;
    let per_task = match sweep_integrators::for_settings(s).sweep_window(s) {
        Some(w) => 1 + 2 * (w as u64).min(frames.saturating_sub(1)),
        None => 1,
    };
    buffer.saturating_mul(per_task)
}

/// The coordinator's peak: the frame accumulators in memory (as many as
/// `acc_budget` holds, at least one; the others wait on disk), a frame's
/// file and images being written or read back (its encoded bytes, a scaled
/// copy, the f32 image: about three accumulators), one result being merged
/// (decoded and encoded) and one being received and checked (the same), the
/// scene bundle (files, encoded copy, the loaded scene); plus, for `render`,
/// each in-process worker's task (its buffers, the encoded result, the copy
/// kept until the coordinator answers).
pub fn estimate(s: &RenderSettings, local_workers: u32, bundle_bytes: u64, acc_budget: u64) -> MemoryEstimate {
    let frames = s.frames().len();
    let buffer = crate::accum::frame_bytes(s.width, s.height);
    let resident = crate::accum::capacity(acc_budget, s.width, s.height, frames) as u64;
    let r = result_bytes(s);
    let on_disk = if resident < frames as u64 { format!(" (the other {} on disk)", frames as u64 - resident) } else { String::new() };
    let mut parts = vec![
        (format!("{resident} frame accumulators of {}x{} f64 RGB in memory{on_disk}", s.width, s.height), buffer.saturating_mul(resident)),
        ("a frame being written or read back".to_string(), buffer.saturating_mul(3)),
        ("results being merged and received".to_string(), r.saturating_mul(4)),
        ("the scene".to_string(), bundle_bytes.saturating_mul(3)),
    ];
    if local_workers > 0 {
        parts.push((
            format!("{local_workers} local worker(s)"),
            (local_workers as u64).saturating_mul(r.saturating_mul(3).saturating_add(bundle_bytes)),
        ));
    }
    MemoryEstimate { parts }
}

/// Refuse a job whose estimate exceeds the limit: one line, naming the
/// biggest part, the limit and how to raise it.
pub fn check_memory(
    s: &RenderSettings,
    local_workers: u32,
    bundle_bytes: u64,
    flag: Option<&str>,
    acc_budget: u64,
) -> Result<MemoryEstimate, String> {
    let (limit, source) = memory_limit(flag)?;
    let e = estimate(s, local_workers, bundle_bytes, acc_budget);
    let need = e.total();
    if need > limit {
        // The biggest part (the first of equals).
        let (i, (what, b)) = e.parts.iter().enumerate().rev().max_by_key(|(_, (_, b))| *b).map(|(i, p)| (i, p.clone())).unwrap_or_default();
        let lower = if i == 0 { "lower --accumulator-memory (the other frames wait on disk), " } else { "" };
        return Err(format!(
            "the job needs about {} of memory ({what}: {}), more than the limit of {} ({source}): {lower}lower --resolution or --frames, or raise the limit with --max-memory SIZE (or SWEEP_MAX_MEMORY)",
            human(need),
            human(b),
            human(limit)
        ));
    }
    Ok(e)
}

/// The sizes of the files a glTF scene references, checked from their
/// metadata before anything reads them: a buffer file much larger than the
/// `byteLength` the scene declares is refused (the loader would read all of
/// it, and every worker would download it, for bytes no accessor can
/// address). Returns the total size of the scene's files.
pub fn scene_files(path: &Path) -> Result<u64, String> {
    let meta = std::fs::metadata(path).map_err(|e| format!("{}: could not be read: {e}", path.display()))?;
    let mut total = meta.len();
    // A .glb carries its buffers inside; only a .gltf names external files.
    let is_json = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gltf"));
    if !is_json || meta.len() > 256 << 20 {
        return Ok(total);
    }
    let Ok(text) = std::fs::read(path) else { return Ok(total) };
    let Ok(json) = serde_json::from_slice::<serde_json::Value>(&text) else { return Ok(total) };
    let dir = path.parent().unwrap_or(Path::new("."));
    for list in ["buffers", "images"] {
        for (i, item) in json.get(list).and_then(|v| v.as_array()).into_iter().flatten().enumerate() {
            let Some(uri) = item.get("uri").and_then(|u| u.as_str()) else { continue };
            if uri.starts_with("data:") {
                continue;
            }
            let p = dir.join(sweep_scene::gltf::percent_decode(uri));
            let Ok(m) = std::fs::metadata(&p) else { continue }; // the loader names a missing file
            total = total.saturating_add(m.len());
            if list == "buffers" {
                let declared = item.get("byteLength").and_then(|v| v.as_u64()).unwrap_or(0);
                // glTF allows padding to 4 bytes; allow a little more, refuse the absurd.
                let slack = (declared / 16).max(64 << 10);
                if m.len() > declared.saturating_add(slack) {
                    return Err(format!(
                        "{}: buffer {i} '{uri}' is {} on disk but the scene declares byteLength {}: re-export the scene or truncate the file",
                        path.display(),
                        human(m.len()),
                        declared
                    ));
                }
            }
        }
    }
    Ok(total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sweep_core::IntegratorKind as Integrator;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_bytes("512M"), Some(512 << 20));
        assert_eq!(parse_bytes("16G"), Some(16 << 30));
        assert_eq!(parse_bytes("1.5GiB"), Some(3 << 29));
        assert_eq!(parse_bytes("1000"), Some(1000));
        assert_eq!(parse_bytes("lots"), None);
        assert_eq!(parse_bytes("0"), None);
        assert_eq!(parse_bytes("5Q"), None);
    }

    #[test]
    fn weak_tokens() {
        for t in ["change-me", "CHANGE-ME", "secret1", "", "short", "aaaaaaaaaaaaaaaaaaaa", "compose-test"] {
            assert!(weak_token(t).is_some(), "{t}");
        }
        assert!(weak_token("9f1c3b7e2a4d6f80").is_none());
    }

    fn settings(w: u32, h: u32, frames: u32, integrator: Integrator) -> RenderSettings {
        RenderSettings {
            width: w,
            height: h,
            first_frame: 0,
            end_frame: frames,
            integrator,
            ..RenderSettings::default()
        }
    }

    #[test]
    fn the_estimate_counts_accumulators_and_windows() {
        // pt, 100x100, 10 frames, all in memory: accumulators 10·100·100·24
        // = 2.4 MB, a frame being written 3 · 240 kB, results 4 · 240 kB; no
        // scene, no local workers.
        let pt = settings(100, 100, 10, Integrator::Pt);
        let e = estimate(&pt, 0, 0, DEFAULT_ACCUMULATOR_MEMORY);
        assert_eq!(e.total(), 2_400_000 + 3 * 240_000 + 4 * 240_000);
        // A budget of 2.5 frames keeps 2 in memory; less than one keeps one.
        assert_eq!(estimate(&pt, 0, 0, 600_000).total(), 2 * 240_000 + 3 * 240_000 + 4 * 240_000);
        assert_eq!(estimate(&pt, 0, 0, 1000).total(), 240_000 + 3 * 240_000 + 4 * 240_000);
        // pmcer-time: a result carries the window, 1 + 2·min(20, 9) = 19 buffers.
        assert_eq!(result_bytes(&settings(100, 100, 10, Integrator::PmcerTime)), 19 * 240_000);
        // The sizes are refused under a 16 GiB limit with every
        // accumulator in memory; a small job passes.
        let all = u64::MAX;
        for (w, h, f) in [(16384, 16384, 1), (8192, 8192, 60), (64, 64, 1_000_000)] {
            let err = check_memory(&settings(w, h, f, Integrator::Pt), 1, 0, Some("16G"), all).unwrap_err();
            assert!(err.contains("--max-memory") && err.contains("16.0 GiB"), "{err}");
        }
        // With the default budget, 8192² × 60 frames (96 GB of accumulators)
        // fits: one accumulator of 1.6 GB in memory, the other 59 on disk.
        let big = settings(8192, 8192, 60, Integrator::Pt);
        let e = check_memory(&big, 0, 0, Some("16G"), DEFAULT_ACCUMULATOR_MEMORY).unwrap();
        assert!(e.parts[0].0.starts_with("1 frame accumulators") && e.parts[0].0.contains("other 59 on disk"), "{:?}", e.parts);
        // A budget that is the biggest part says so.
        let err = check_memory(&settings(2048, 2048, 100, Integrator::Pt), 0, 0, Some("2G"), 8 << 30).unwrap_err();
        assert!(err.contains("lower --accumulator-memory"), "{err}");
        assert!(check_memory(&settings(64, 64, 4, Integrator::Pt), 1, 1 << 20, Some("16G"), all).is_ok());
        assert_eq!(accumulator_memory(Some("64M")), Ok(64 << 20));
        assert!(accumulator_memory(Some("lots")).unwrap_err().contains("--accumulator-memory"));
    }
}
