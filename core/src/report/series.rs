//! [`Series`]: one quantity over a session, kept for plotting; [`SessionSeries`]: the ones a
//! report draws.

/// (index, value) of a bin's smallest and of its largest sample.
type Extremes = ((usize, f64), (usize, f64));

/// Samples `(seconds from the session's start, value)` in arrival order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// The samples.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// Appends a sample.
    pub fn push(&mut self, t_s: f64, value: f64) {
        self.points.push((t_s, value));
    }

    /// At most `bins` × 2 samples that keep every bin's smallest and largest value (in time
    /// order), so a plot of a million samples shows every spike and takes no longer than one of
    /// a few thousand. Non-finite values are dropped; the span is `[t0, t1)`.
    pub fn min_max_bins(&self, t0: f64, t1: f64, bins: usize) -> Vec<(f64, f64)> {
        let span = t1 - t0;
        if bins == 0 || span.is_nan() || span <= 0.0 {
            return Vec::new();
        }
        // Per bin: (index, value) of its min and of its max.
        let mut acc: Vec<Option<Extremes>> = vec![None; bins];
        for (i, &(t, v)) in self.points.iter().enumerate() {
            if !v.is_finite() || !t.is_finite() {
                continue;
            }
            let b = (((t - t0) / span) * bins as f64).floor();
            if !(0.0..bins as f64).contains(&b) {
                continue;
            }
            let slot = &mut acc[b as usize];
            match slot {
                None => *slot = Some(((i, v), (i, v))),
                Some((lo, hi)) => {
                    if v < lo.1 {
                        *lo = (i, v);
                    }
                    if v > hi.1 {
                        *hi = (i, v);
                    }
                }
            }
        }
        let mut out = Vec::new();
        for (lo, hi) in acc.into_iter().flatten() {
            let (a, b) = if lo.0 <= hi.0 { (lo, hi) } else { (hi, lo) };
            out.push(self.points[a.0]);
            if b.0 != a.0 {
                out.push(self.points[b.0]);
            }
        }
        out
    }

    /// The largest finite value (None when there is none).
    pub fn max(&self) -> Option<f64> {
        self.points
            .iter()
            .map(|p| p.1)
            .filter(|v| v.is_finite())
            .reduce(f64::max)
    }
}

/// What a report plots, each from the session's start (s).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SessionSeries {
    /// α, every authority state.
    pub alpha: Series,
    /// The authority's metric (tr Σ), every authority state with a valid estimate, per mode in
    /// [`crate::task_mode::TaskMode::ALL`] order.
    pub metric_by_mode: [Series; 4],
    /// β of the active mode, every authority state.
    pub beta: Series,
    /// ‖F‖ commanded to the robot (`cmd/wrench`, N).
    pub commanded_force_n: Series,
    /// ‖F‖ rendered on the haptic device (`haptic/feedback`, N).
    pub felt_force_n: Series,
}

#[cfg(test)]
mod tests {
    use super::Series;

    #[test]
    fn min_max_bins_keep_every_spike_in_time_order() {
        let mut s = Series::default();
        for i in 0..1000 {
            s.push(
                f64::from(i) * 0.01,
                if i == 537 { 50.0 } else { f64::from(i % 7) },
            );
        }
        s.push(3.0, f64::NAN);
        let b = s.min_max_bins(0.0, 10.0, 10);
        assert!(b.len() <= 20);
        assert!(b.contains(&(5.37, 50.0)), "the spike survives");
        assert!(b.windows(2).all(|w| w[0].0 <= w[1].0), "in time order");
        assert!(b.iter().all(|p| p.1.is_finite()));
        assert_eq!(s.max(), Some(50.0));
        assert!(s.min_max_bins(0.0, 0.0, 10).is_empty());
        assert!(Series::default().min_max_bins(0.0, 1.0, 10).is_empty());
    }
}
