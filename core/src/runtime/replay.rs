//! [`replay`]: publishes a recording back onto zenoh, paced by its log times (DESIGN §5), so a
//! console, a bridge or the recorder sees the session again. The bytes are sent unchanged
//! (their own timestamps are the sim clock); only the robot name may be remapped.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crate::net::Node;

/// How to replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayOptions {
    /// Speed factor: 1 is real time, 2 twice as fast; 0 or less publishes as fast as possible.
    pub speed: f64,
}

/// What a replay published.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ReplayStats {
    /// Messages published.
    pub messages: u64,
    /// Per key suffix (below `spirit/<robot>/`).
    pub topics: BTreeMap<String, u64>,
    /// Recorded time span covered (s).
    pub recorded_span_s: f64,
    /// Wall time taken (s).
    pub wall_s: f64,
    /// Set when the file ended early: what the MCAP reader said. Everything before was replayed.
    pub truncated: Option<String>,
    /// Messages skipped because their topic is not `spirit/<robot>/…` or they carry no schema.
    pub skipped: u64,
}

/// Replays `recording` (MCAP bytes) through `node`, remapping `spirit/<any>/x` to the node's
/// robot. A file cut short is replayed up to the cut and reported in `truncated`.
pub fn replay(
    node: &Node,
    recording: &[u8],
    options: ReplayOptions,
) -> Result<ReplayStats, String> {
    if !recording.starts_with(mcap::MAGIC) {
        return Err("not an MCAP file (no magic bytes at the start)".into());
    }
    let stream = crate::record::read_messages(recording, false);
    let mut stats = ReplayStats::default();
    let started = Instant::now();
    let mut first_log: Option<u64> = None;
    let mut last_log = 0;
    for message in stream {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                stats.truncated = Some(e);
                break;
            }
        };
        let suffix = message
            .channel
            .topic
            .strip_prefix("spirit/")
            .and_then(|rest| rest.split_once('/'))
            .map(|(_, suffix)| suffix.to_string());
        let schema = message.channel.schema.as_ref().map(|s| s.name.clone());
        let (Some(suffix), Some(schema)) = (suffix, schema) else {
            stats.skipped += 1;
            continue;
        };
        let t0 = *first_log.get_or_insert(message.log_time);
        last_log = message.log_time;
        if options.speed > 0.0 {
            let due = Duration::from_secs_f64(
                message.log_time.saturating_sub(t0) as f64 * 1e-9 / options.speed,
            );
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        node.put_suffix(&suffix, message.data.into_owned(), &schema)
            .map_err(|e| format!("publishing {suffix}: {e}"))?;
        stats.messages += 1;
        *stats.topics.entry(suffix).or_insert(0) += 1;
    }
    stats.recorded_span_s = first_log.map_or(0.0, |t0| last_log.saturating_sub(t0) as f64 * 1e-9);
    stats.wall_s = started.elapsed().as_secs_f64();
    Ok(stats)
}
