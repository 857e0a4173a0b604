//! [`DecodeStats`]: what a subscriber counts about one topic's incoming messages.

use std::collections::BTreeMap;

/// Per-topic counters: messages accepted and rejected, rejections by cause, and whether a cause
/// should be logged now (once per cause per `log_interval_ns`, so a flood of bad messages does
/// not flood the log). Time is passed in; nothing here reads a clock.
#[derive(Debug, Clone, Default)]
pub struct DecodeStats {
    /// Messages decoded and accepted.
    pub accepted: u64,
    /// Messages rejected.
    pub rejected: u64,
    /// Rejections per cause (the error's message text without values), sorted for display.
    pub by_cause: BTreeMap<String, u64>,
    last_logged: BTreeMap<String, i64>,
}

impl DecodeStats {
    /// Counts an accepted message.
    pub fn accept(&mut self) {
        self.accepted += 1;
    }

    /// Counts a rejection of `cause` at `now_ns`; returns `true` when it should be logged now
    /// (first time, or `log_interval_ns` since it was last logged).
    pub fn reject(&mut self, cause: &str, now_ns: i64, log_interval_ns: i64) -> bool {
        self.rejected += 1;
        *self.by_cause.entry(cause.to_string()).or_insert(0) += 1;
        let due = self
            .last_logged
            .get(cause)
            .is_none_or(|&t| now_ns - t >= log_interval_ns);
        if due {
            self.last_logged.insert(cause.to_string(), now_ns);
        }
        due
    }
}
