//! [`FrameCadence`]: the dead-sensor watchdog. It learns the sensor's period from the arrival
//! times of its frames and says when the next frame is overdue — one period plus a tolerance
//! after the last one arrived — so a sensor that stops is known within a period, not only when
//! the last estimate ages past the staleness limit (which stays the outer bound: a sensor that
//! still sends while perception stalls is caught there).
//!
//! Arrival times, not the frames' stamps: both are this host's clock, so a sensor whose clock
//! disagrees cannot hide or fake a silence, and the capture's own latency cancels out of the
//! intervals. The period is the median of the last intervals, so a single late or dropped
//! frame does not move it. The cost: one frame later than the tolerance is guidance lost until
//! frames return and the estimate is trusted again — on loopback a frame is never that late
//! (BENCHMARKS.md, issue #19).

/// Intervals kept to learn the period (the median of these).
const INTERVALS: usize = 15;

/// Intervals needed before the watchdog arms: until then only the staleness limit applies.
const MIN_INTERVALS: usize = 4;

/// The default tolerance beyond one period (ns): what a frame may be late before it counts as
/// missing.
pub const DEFAULT_FRAME_TOLERANCE_NS: i64 = 20_000_000;

/// The watchdog's state: the last arrivals of sensor frames (ns, this host's clock).
#[derive(Debug, Clone, Default)]
pub struct FrameCadence {
    intervals_ns: [i64; INTERVALS],
    count: usize,
    next: usize,
    last_arrival_ns: Option<i64>,
}

/// A sensor that went silent: how long since its last frame, against its learned period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Silence {
    /// Time since the last frame arrived (ns).
    pub silent_ns: i64,
    /// The learned period (ns).
    pub period_ns: i64,
}

impl FrameCadence {
    /// Records the newest frame's arrival (ns). The same time again, or an earlier one, is not
    /// a new frame.
    pub fn observe(&mut self, arrival_ns: i64) {
        match self.last_arrival_ns {
            Some(last) if arrival_ns <= last => {}
            Some(last) => {
                self.intervals_ns[self.next] = arrival_ns - last;
                self.next = (self.next + 1) % INTERVALS;
                self.count = (self.count + 1).min(INTERVALS);
                self.last_arrival_ns = Some(arrival_ns);
            }
            None => self.last_arrival_ns = Some(arrival_ns),
        }
    }

    /// The learned period (ns): the median of the last intervals, once there are enough.
    pub fn period_ns(&self) -> Option<i64> {
        if self.count < MIN_INTERVALS {
            return None;
        }
        let mut v = self.intervals_ns;
        let v = &mut v[..self.count];
        let mid = v.len() / 2;
        Some(*v.select_nth_unstable(mid).1)
    }

    /// `Some` when, at `now_ns`, the next frame is more than `tolerance_ns` past one period
    /// after the last one.
    pub fn silence(&self, now_ns: i64, tolerance_ns: i64) -> Option<Silence> {
        let last = self.last_arrival_ns?;
        let period_ns = self.period_ns()?;
        let silent_ns = now_ns.saturating_sub(last);
        (silent_ns > period_ns.saturating_add(tolerance_ns)).then_some(Silence {
            silent_ns,
            period_ns,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    #[test]
    fn a_steady_sensor_is_never_silent_and_a_stopped_one_is_known_a_period_later() {
        let mut c = FrameCadence::default();
        // 10 Hz with ±8 ms of capture jitter (a fixed pattern).
        let jitter = [0, 8, -5, 3, -8, 6, 1, -2];
        let mut last = 0;
        for k in 0..40i64 {
            let t = k * 100 * MS + jitter[(k % 8) as usize] * MS;
            c.observe(t);
            last = t;
            // Checked at every millisecond up to the next frame: never silent.
            if k >= 4 {
                let next = (k + 1) * 100 * MS + jitter[((k + 1) % 8) as usize] * MS;
                for now in (t..next).step_by(MS as usize) {
                    assert_eq!(c.silence(now, 20 * MS), None, "frame {k}, {now} ns");
                }
            }
        }
        let period = c.period_ns().expect("armed");
        assert!((95 * MS..=105 * MS).contains(&period), "{period}");
        // The sensor stops: silent from one period + tolerance after the last frame, not before.
        let bound = last + period + 20 * MS;
        assert_eq!(c.silence(bound, 20 * MS), None);
        assert_eq!(
            c.silence(bound + 1, 20 * MS),
            Some(Silence {
                silent_ns: bound + 1 - last,
                period_ns: period,
            })
        );
        // A frame again: not silent; one long gap does not move the median period much.
        c.observe(last + 900 * MS);
        assert_eq!(c.silence(last + 950 * MS, 20 * MS), None);
        let after = c.period_ns().expect("armed");
        assert!((95 * MS..=108 * MS).contains(&after), "{after}");
    }

    #[test]
    fn unarmed_until_the_period_is_known_and_repeats_are_not_frames() {
        let mut c = FrameCadence::default();
        assert_eq!(c.silence(10_000 * MS, 0), None);
        for k in 0..4 {
            c.observe(k * 33 * MS);
            c.observe(k * 33 * MS); // the same frame seen again
            c.observe(k * 33 * MS - 5 * MS); // an earlier time: ignored
        }
        // Three intervals: not armed yet.
        assert_eq!(c.period_ns(), None);
        assert_eq!(c.silence(10_000 * MS, 0), None);
        c.observe(4 * 33 * MS);
        assert_eq!(c.period_ns(), Some(33 * MS));
        assert!(c.silence(4 * 33 * MS + 54 * MS, 20 * MS).is_some());
        assert!(c.silence(4 * 33 * MS + 53 * MS, 20 * MS).is_none());
    }
}
