//! [`Series`]: one quantity over a session, kept for plotting; [`SessionSeries`]: the ones a
//! report draws.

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

    /// At most `2 × bins + 2` finite samples that keep every bin's smallest and largest value
    /// in time order, and the first and last ([`crate::viewer::decimate::min_max_per_bucket`],
    /// the console's plots' decimation), so a plot of a million samples shows every spike and
    /// takes no longer than one of a few thousand.
    pub fn min_max_bins(&self, bins: usize) -> Vec<(f64, f64)> {
        let finite = self
            .points
            .iter()
            .filter(|(t, v)| t.is_finite() && v.is_finite())
            .map(|&(t, v)| [t, v]);
        crate::viewer::decimate::min_max_per_bucket(finite, bins)
            .into_iter()
            .map(|[t, v]| (t, v))
            .collect()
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
        let b = s.min_max_bins(10);
        assert!(b.len() <= 22);
        assert!(b.contains(&(5.37, 50.0)), "the spike survives");
        assert!(b.windows(2).all(|w| w[0].0 <= w[1].0), "in time order");
        assert!(b.iter().all(|p| p.1.is_finite()));
        assert_eq!(s.max(), Some(50.0));
        assert!(Series::default().min_max_bins(10).is_empty());
    }
}
