//! When a periodic topic's silence is a gap: the one rule the console's link panel (live) and
//! `spirit report` (after the fact) judge a topic by, so a supervisor's "late" and a report's
//! "gap" are the same thing.

/// A periodic topic is late once its newest message is older than this many of its typical
/// intervals…
pub const LATE_INTERVALS: i64 = 3;

/// …plus this grace (ns): the console polls and draws at a few tens of Hz, and a 1 kHz topic is
/// not late because one frame of the console's came between two of its messages.
pub const LATE_GRACE_NS: i64 = 250_000_000;

/// Whether a silence of `age_ns` is longer than a topic whose typical interval is
/// `interval_ns` allows: `age > LATE_INTERVALS · interval + LATE_GRACE_NS`.
pub fn is_late(age_ns: i64, interval_ns: i64) -> bool {
    age_ns
        > LATE_INTERVALS
            .saturating_mul(interval_ns)
            .saturating_add(LATE_GRACE_NS)
}

#[cfg(test)]
mod tests {
    use super::is_late;

    #[test]
    fn late_is_three_intervals_and_the_grace() {
        // 10 Hz: 0.3 s + 0.25 s.
        assert!(!is_late(550_000_000, 100_000_000));
        assert!(is_late(550_000_001, 100_000_000));
        // 1 kHz: the grace dominates.
        assert!(!is_late(253_000_000, 1_000_000));
        assert!(is_late(253_000_001, 1_000_000));
        assert!(
            !is_late(i64::MAX, i64::MAX),
            "saturates rather than wrapping"
        );
    }
}
