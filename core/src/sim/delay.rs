//! [`DelayLine`]: a bounded, time-stamped buffer that returns what was sent T ago.

use std::collections::VecDeque;

/// Delays a signal by `delay_ns`: [`DelayLine::push`] samples as they are sent,
/// [`DelayLine::delayed`] returns the newest sample sent at or before `now − delay` (zero-order
/// hold, as a network delivers). Holds at most `capacity` samples; the oldest are dropped first,
/// and a sample older than the newest is refused (time never runs backwards on one link).
#[derive(Debug, Clone)]
pub struct DelayLine<T> {
    delay_ns: i64,
    capacity: usize,
    samples: VecDeque<(i64, T)>,
}

impl<T: Clone> DelayLine<T> {
    /// A delay of `delay_ns` (≥ 0) holding at most `capacity` (≥ 1) samples.
    pub fn new(delay_ns: i64, capacity: usize) -> Self {
        Self {
            delay_ns: delay_ns.max(0),
            capacity: capacity.max(1),
            samples: VecDeque::with_capacity(capacity.max(1)),
        }
    }

    /// The delay T (ns).
    pub fn delay_ns(&self) -> i64 {
        self.delay_ns
    }

    /// Records `value` sent at `stamp_ns`. Returns `false` (and drops it) if it is older than the
    /// newest sample.
    pub fn push(&mut self, stamp_ns: i64, value: T) -> bool {
        if self.samples.back().is_some_and(|(t, _)| stamp_ns < *t) {
            return false;
        }
        if self.samples.len() == self.capacity {
            self.samples.pop_front();
        }
        self.samples.push_back((stamp_ns, value));
        true
    }

    /// The newest sample stamped at or before `now_ns − T`, or `None` if nothing has arrived yet.
    /// Samples that can no longer be returned are discarded.
    pub fn delayed(&mut self, now_ns: i64) -> Option<T> {
        let cutoff = now_ns.saturating_sub(self.delay_ns);
        // Keep the newest sample at or before the cutoff and everything after it.
        while self.samples.len() >= 2 && self.samples[1].0 <= cutoff {
            self.samples.pop_front();
        }
        match self.samples.front() {
            Some((t, v)) if *t <= cutoff => Some(v.clone()),
            _ => None,
        }
    }
}
