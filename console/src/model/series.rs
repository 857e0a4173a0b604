//! [`TimeSeries`]: a window of samples for a plot, kept whole and decimated only for display.

use std::collections::VecDeque;

/// Samples `(t_secs, value)` in time order over the last `window_secs`.
///
/// Everything inside the window is kept (60 s at 1 kHz is 60 000 pairs, under 1 MB); drawing
/// goes through [`TimeSeries::decimated`], which keeps each display bucket's minimum and maximum
/// so a one-tick spike is never hidden.
#[derive(Debug, Clone)]
pub struct TimeSeries {
    samples: VecDeque<[f64; 2]>,
    window_secs: f64,
}

impl TimeSeries {
    /// An empty series keeping `window_secs` of history.
    pub fn new(window_secs: f64) -> Self {
        Self {
            samples: VecDeque::new(),
            window_secs,
        }
    }

    /// Appends a sample; a sample older than the last one is dropped (time never runs back in a
    /// plot), and samples older than the window are forgotten. Non-finite values are kept out:
    /// they are shown as gaps by the caller's notice, not as spikes.
    pub fn push(&mut self, t_secs: f64, value: f64) {
        if !t_secs.is_finite() || !value.is_finite() {
            return;
        }
        if self.samples.back().is_some_and(|last| t_secs < last[0]) {
            return;
        }
        self.samples.push_back([t_secs, value]);
        while self
            .samples
            .front()
            .is_some_and(|first| first[0] < t_secs - self.window_secs)
        {
            self.samples.pop_front();
        }
    }

    /// Number of samples kept.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether it is empty.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The newest sample.
    pub fn last(&self) -> Option<[f64; 2]> {
        self.samples.back().copied()
    }

    /// At most `2 * buckets` points over the window: per bucket of equal time, its minimum and
    /// maximum in time order. Fewer samples than that are returned as they are.
    pub fn decimated(&self, buckets: usize) -> Vec<[f64; 2]> {
        let n = self.samples.len();
        let buckets = buckets.max(1);
        if n <= 2 * buckets {
            return self.samples.iter().copied().collect();
        }
        let (Some(first), Some(last)) = (self.samples.front(), self.samples.back()) else {
            return Vec::new();
        };
        let (t0, t1) = (first[0], last[0]);
        let width = ((t1 - t0) / buckets as f64).max(f64::MIN_POSITIVE);
        let mut out = Vec::with_capacity(2 * buckets);
        let mut current: Option<(usize, [f64; 2], [f64; 2])> = None;
        let flush = |out: &mut Vec<[f64; 2]>, lo: [f64; 2], hi: [f64; 2]| {
            if lo[0].total_cmp(&hi[0]).is_eq() {
                out.push(lo);
            } else if lo[0] <= hi[0] {
                out.extend([lo, hi]);
            } else {
                out.extend([hi, lo]);
            }
        };
        for s in &self.samples {
            let b = (((s[0] - t0) / width) as usize).min(buckets - 1);
            match &mut current {
                Some((cb, lo, hi)) if *cb == b => {
                    if s[1] < lo[1] {
                        *lo = *s;
                    }
                    if s[1] > hi[1] {
                        *hi = *s;
                    }
                }
                _ => {
                    if let Some((_, lo, hi)) = current.take() {
                        flush(&mut out, lo, hi);
                    }
                    current = Some((b, *s, *s));
                }
            }
        }
        if let Some((_, lo, hi)) = current {
            flush(&mut out, lo, hi);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_window_and_drops_time_reversals() {
        let mut s = TimeSeries::new(60.0);
        for i in 0..70_000 {
            s.push(f64::from(i) * 1e-3, 1.0);
        }
        assert_eq!(s.len(), 60_001);
        s.push(1.0, 5.0);
        assert_eq!(s.last(), Some([69.999, 1.0]));
        s.push(70.0, f64::NAN);
        assert_eq!(s.len(), 60_001);
    }

    #[test]
    fn decimation_keeps_a_single_spike_and_bounds_the_size() {
        let mut s = TimeSeries::new(60.0);
        for i in 0..60_000 {
            let v = if i == 31_337 { 9.0 } else { 1.0 };
            s.push(f64::from(i) * 1e-3, v);
        }
        let d = s.decimated(500);
        assert!(d.len() <= 1000, "{}", d.len());
        assert!(d.iter().any(|p| (p[1] - 9.0).abs() < 1e-12), "spike lost");
        assert!(
            d.windows(2).all(|w| w[0][0] <= w[1][0]),
            "not in time order"
        );
    }
}
