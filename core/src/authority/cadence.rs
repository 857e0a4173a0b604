//! [`FrameCadence`]: the dead-sensor watchdog. It learns the sensor's period from the arrival
//! times of its frames and says when the next frame is overdue — one period plus a tolerance
//! after the last one arrived — so a sensor that stops is known within a period, not only when
//! the last estimate ages past the staleness limit (which stays the outer bound: a sensor that
//! still sends while perception stalls is caught there).
//!
//! Arrival times, not the frames' stamps: both are this host's clock, so a sensor whose clock
//! disagrees cannot hide or fake a silence, and the capture's own latency cancels out of the
//! intervals. The period is the median of the last intervals, so a single late or dropped
//! frame does not move it. The tolerance grows with the lateness the sensor has shown: a frame
//! may be late by the configured tolerance or by 1.5 × the latest of the last intervals
//! (gaps of two periods or more excluded), whichever is more, up to half a period — on a
//! machine loaded by a software rasteriser frames arrive tens of ms apart from their schedule,
//! and a fixed 20 ms would switch guidance off every few seconds. The cost that stays: a frame
//! later than that is guidance lost until frames return and the estimate is trusted again
//! (BENCHMARKS.md, issue #19).

/// Intervals kept to learn the period (their median) and the lateness (6.4 s at 10 Hz).
const INTERVALS: usize = 64;

/// Intervals needed before the watchdog arms: until then only the staleness limit applies.
const MIN_INTERVALS: usize = 4;

/// Until this many intervals are kept the lateness seen so far says little (a sensor starting
/// up, a process still warming its caches): the tolerance in force is half a period. Seen in CI:
/// a frame 20 ms late half a second into a run, with 4 intervals learned.
const WARM_INTERVALS: usize = 16;

/// The default tolerance beyond one period (ns): what a frame may be late before it counts as
/// missing.
pub const DEFAULT_FRAME_TOLERANCE_NS: i64 = 20_000_000;

/// The watchdog's state: the last arrivals of sensor frames (ns, this host's clock).
#[derive(Debug, Clone)]
pub struct FrameCadence {
    intervals_ns: [i64; INTERVALS],
    count: usize,
    next: usize,
    last_arrival_ns: Option<i64>,
    /// [`Self::period_ns`] and the largest lateness, recomputed per frame (10 Hz), not per
    /// check (1 kHz).
    learned: Option<(i64, i64)>,
}

/// A sensor that went silent: how long since its last frame, against its learned period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Silence {
    /// Time since the last frame arrived (ns).
    pub silent_ns: i64,
    /// The learned period (ns).
    pub period_ns: i64,
}

impl Default for FrameCadence {
    fn default() -> Self {
        Self {
            intervals_ns: [0; INTERVALS],
            count: 0,
            next: 0,
            last_arrival_ns: None,
            learned: None,
        }
    }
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
                self.learned = self.learn();
            }
            None => self.last_arrival_ns = Some(arrival_ns),
        }
    }

    /// The learned period (ns), once there are enough intervals: the mean of those within
    /// ½–1½ × their median. The median alone rejects gaps and doubled frames but is biased by
    /// skewed lateness (a late frame makes one long interval and one short); the mean of the
    /// intervals around it is not, because lateness telescopes.
    pub fn period_ns(&self) -> Option<i64> {
        self.learned.map(|(period, _)| period)
    }

    /// The period and the largest lateness of the kept intervals under two periods.
    fn learn(&self) -> Option<(i64, i64)> {
        if self.count < MIN_INTERVALS {
            return None;
        }
        let mut v = self.intervals_ns;
        let v = &mut v[..self.count];
        let mid = v.len() / 2;
        let median = *v.select_nth_unstable(mid).1;
        let (sum, n) = v
            .iter()
            .filter(|&&i| 2 * i >= median && 2 * i <= 3 * median)
            .fold((0i64, 0i64), |(s, n), &i| (s.saturating_add(i), n + 1));
        let period = if n > 0 { sum / n } else { median };
        let late = v
            .iter()
            .filter(|&&i| i < 2 * period)
            .map(|&i| i - period)
            .max()
            .unwrap_or(0)
            .max(0);
        Some((period, late))
    }

    /// The tolerance in force for a configured `base_ns` (ns): `base_ns`, or 1.5 × the largest
    /// lateness of the kept intervals (those under two periods: longer ones are gaps, not
    /// lateness) capped at half a period, whichever is more; half a period (at least `base_ns`)
    /// while fewer than [`WARM_INTERVALS`] are kept. `base_ns` before the period is known.
    pub fn tolerance_ns(&self, base_ns: i64) -> i64 {
        let Some((period, late)) = self.learned else {
            return base_ns;
        };
        if self.count < WARM_INTERVALS {
            return base_ns.max(period / 2);
        }
        base_ns.max((late.saturating_mul(3) / 2).min(period / 2))
    }

    /// `Some` when, at `now_ns`, the next frame is more than [`Self::tolerance_ns`] of
    /// `base_tolerance_ns` past one period after the last one.
    pub fn silence(&self, now_ns: i64, base_tolerance_ns: i64) -> Option<Silence> {
        let last = self.last_arrival_ns?;
        let period_ns = self.period_ns()?;
        let silent_ns = now_ns.saturating_sub(last);
        let tolerance = self.tolerance_ns(base_tolerance_ns);
        (silent_ns > period_ns.saturating_add(tolerance)).then_some(Silence {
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
        // The longest interval is 114 ms: the tolerance in force is 1.5 × its lateness.
        let tolerance = (20 * MS).max(((114 * MS - period) * 3 / 2).min(period / 2));
        assert_eq!(c.tolerance_ns(20 * MS), tolerance);
        assert_eq!(c.tolerance_ns(60 * MS), 60 * MS);
        // The sensor stops: silent from one period + tolerance after the last frame, not before.
        let bound = last + period + tolerance;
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

    /// A sensor on a loaded machine (frames up to 30 ms off their schedule, as beside a software
    /// rasteriser): never silent with a 20 ms base, because the tolerance follows the lateness
    /// (up to half a period); a dead-sensor gap does not widen it; a stop is still known within
    /// one period + that tolerance.
    #[test]
    fn the_tolerance_follows_the_lateness_a_sensor_shows_but_not_its_gaps() {
        let mut c = FrameCadence::default();
        let late = [0, 30, 2, 25, 0, 12, 28, 5, 0, 18];
        let mut t = 0;
        for k in 0..100i64 {
            t = k * 100 * MS + late[(k % 10) as usize] * MS;
            c.observe(t);
            let next = (k + 1) * 100 * MS + late[((k + 1) % 10) as usize] * MS;
            if k >= 30 {
                assert!(c.silence(next - 1, 20 * MS).is_none(), "frame {k}");
            }
        }
        let period = c.period_ns().expect("armed");
        let tolerance = c.tolerance_ns(20 * MS);
        assert!((40 * MS..=period / 2).contains(&tolerance), "{tolerance}");
        assert!(c.silence(t + period + tolerance + 1, 20 * MS).is_some());
        // A 1.5 s gap, then steady frames: the gap is not lateness.
        let mut c = FrameCadence::default();
        for k in 0..20i64 {
            c.observe(k * 100 * MS);
        }
        for k in 35..45i64 {
            c.observe(k * 100 * MS);
        }
        assert_eq!(c.period_ns(), Some(100 * MS));
        assert_eq!(c.tolerance_ns(20 * MS), 20 * MS);
    }

    /// Half a second into a run the lateness learned from four intervals says little: a frame
    /// 40 ms late is not a dead sensor then; once 16 steady intervals are kept, the base holds.
    #[test]
    fn while_warming_up_the_tolerance_is_half_a_period() {
        let mut c = FrameCadence::default();
        for k in 0..6i64 {
            c.observe(k * 100 * MS);
        }
        assert_eq!(c.tolerance_ns(20 * MS), 50 * MS);
        assert!(c.silence(5 * 100 * MS + 140 * MS, 20 * MS).is_none());
        assert!(c.silence(5 * 100 * MS + 151 * MS, 20 * MS).is_some());
        for k in 6..18i64 {
            c.observe(k * 100 * MS);
        }
        assert_eq!(c.tolerance_ns(20 * MS), 20 * MS);
        assert!(c.silence(17 * 100 * MS + 121 * MS, 20 * MS).is_some());
    }
}
