//! [`TimeSeries`]: a window of samples for a plot, kept whole and decimated only for display.

use std::collections::VecDeque;

use spirit_core::viewer::decimate::{drop_inner_points_of_flat_runs, min_max_per_bucket};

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

    /// At most `2 * buckets + 2` points over the window: per bucket of equal time, its minimum
    /// and maximum in time order, and the window's first and newest samples. Fewer samples than
    /// that are returned as they are. Either way the inner points of a run of equal values are
    /// left out: the line through the run's ends is the same picture, and a mostly constant
    /// series (α, β) then costs a handful of segments instead of hundreds — each a pair of
    /// feathered triangles a software rasteriser pays for.
    pub fn decimated(&self, buckets: usize) -> Vec<[f64; 2]> {
        let mut out = self.min_max_per_bucket(buckets.max(1));
        drop_inner_points_of_flat_runs(&mut out);
        out
    }

    fn min_max_per_bucket(&self, buckets: usize) -> Vec<[f64; 2]> {
        min_max_per_bucket(self.samples.iter().copied(), buckets)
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
        assert!(d.len() <= 1002, "{}", d.len());
        assert!(d.iter().any(|p| (p[1] - 9.0).abs() < 1e-12), "spike lost");
        assert!(
            d.windows(2).all(|w| w[0][0] <= w[1][0]),
            "not in time order"
        );
        // The flat stretches either side of the spike are a few points, not two per bucket.
        assert!(d.len() <= 8, "flat runs kept: {} points", d.len());
        assert_eq!(d.first(), Some(&[0.0, 1.0]));
        assert_eq!(d.last(), Some(&[59.999, 1.0]));
    }

    #[test]
    fn flat_runs_keep_their_ends_and_every_change() {
        let mut s = TimeSeries::new(60.0);
        // α-like steps: 1, 1, 1, ½, ½, 1, then a lone sample.
        for (i, v) in [1.0, 1.0, 1.0, 0.5, 0.5, 1.0, 1.0, 1.0, 0.7]
            .iter()
            .enumerate()
        {
            s.push(i as f64, *v);
        }
        let d = s.decimated(100);
        let expected = [
            [0.0, 1.0],
            [2.0, 1.0],
            [3.0, 0.5],
            [4.0, 0.5],
            [5.0, 1.0],
            [7.0, 1.0],
            [8.0, 0.7],
        ];
        assert_eq!(d, expected);
        // Brute force: every dropped point lies on the segment between its kept neighbours.
        let all: Vec<[f64; 2]> = (0..9)
            .map(|i| [i as f64, [1.0, 1.0, 1.0, 0.5, 0.5, 1.0, 1.0, 1.0, 0.7][i]])
            .collect();
        for p in &all {
            let right = d.iter().position(|q| q[0] >= p[0]).unwrap_or(d.len() - 1);
            let (a, b) = (d[right.saturating_sub(1)], d[right]);
            let on_line = if (b[0] - a[0]).abs() < 1e-12 {
                (p[1] - b[1]).abs() < 1e-12
            } else {
                (a[1] + (b[1] - a[1]) * (p[0] - a[0]) / (b[0] - a[0]) - p[1]).abs() < 1e-12
            };
            assert!(on_line, "{p:?} is off the drawn line");
        }
    }
}
