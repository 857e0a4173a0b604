//! [`replay`]: publishes a recording back onto zenoh, paced by its log times (DESIGN §5), so a
//! console, a bridge or the recorder sees the session again. The bytes are sent unchanged
//! (their own timestamps are the sim clock); only the robot name may be remapped.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crate::net::Node;

/// The longest silence between two recorded messages a replay waits out (recorded seconds). A
/// longer one — a paused session, a clock step on the recording host, a damaged log time — is
/// shortened to this and counted in [`ReplayStats::gaps_shortened`], so a replay never sleeps
/// for hours (or, for a log time near `u64::MAX`, centuries) between two messages.
pub const MAX_REPLAY_GAP_SECS: f64 = 10.0;

/// The speeds a replay accepts besides "as fast as possible" (0 or less): slower than 1/1000 or
/// faster than 1000× real time is a typing error, and would overflow the pacing.
pub const REPLAY_SPEED_RANGE: std::ops::RangeInclusive<f64> = 1e-3..=1e3;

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
    /// Silences longer than [`MAX_REPLAY_GAP_SECS`] that were shortened to it.
    pub gaps_shortened: u64,
}

/// Replays `recording` (MCAP bytes) through `node`, remapping `spirit/<any>/x` to the node's
/// robot. A file cut short is replayed up to the cut and reported in `truncated`.
pub fn replay(
    node: &Node,
    recording: &[u8],
    options: ReplayOptions,
) -> Result<ReplayStats, String> {
    if !(options.speed.is_finite()
        && (options.speed <= 0.0 || REPLAY_SPEED_RANGE.contains(&options.speed)))
    {
        return Err(format!(
            "speed {} must be 0 (as fast as possible) or within {}–{}",
            options.speed,
            REPLAY_SPEED_RANGE.start(),
            REPLAY_SPEED_RANGE.end()
        ));
    }
    if !recording.starts_with(mcap::MAGIC) {
        return Err("not an MCAP file (no magic bytes at the start)".into());
    }
    let stream = crate::record::read_messages(recording, false);
    let mut stats = ReplayStats::default();
    let started = Instant::now();
    let mut first_log: Option<u64> = None;
    let mut last_log = 0;
    let mut previous_log: Option<u64> = None;
    let mut shortened_ns = 0u64;
    let max_gap_ns = (MAX_REPLAY_GAP_SECS * 1e9) as u64;
    for message in stream {
        let message = match message {
            Ok(m) => m,
            Err(e) => {
                stats.truncated = Some(e);
                break;
            }
        };
        let suffix =
            crate::msg::split_key(&message.channel.topic).map(|(_, suffix)| suffix.to_string());
        let schema = message.channel.schema.as_ref().map(|s| s.name.clone());
        let (Some(suffix), Some(schema)) = (suffix, schema) else {
            stats.skipped += 1;
            continue;
        };
        let t0 = *first_log.get_or_insert(message.log_time);
        let gap_ns = message.log_time.saturating_sub(previous_log.unwrap_or(t0));
        if gap_ns > max_gap_ns {
            shortened_ns = shortened_ns.saturating_add(gap_ns - max_gap_ns);
            stats.gaps_shortened += 1;
        }
        previous_log = Some(message.log_time);
        last_log = message.log_time;
        if options.speed > 0.0 {
            let recorded_ns = message
                .log_time
                .saturating_sub(t0)
                .saturating_sub(shortened_ns);
            // Bounded by the speed range and the gap rule; `try_` keeps a bug from panicking.
            let due = Duration::try_from_secs_f64(recorded_ns as f64 * 1e-9 / options.speed)
                .unwrap_or(Duration::MAX);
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
