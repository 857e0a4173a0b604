//! [`perceive`], [`PerceptionOutput`]: one timed run of a [`PoseEstimator`] on a cloud and its
//! wire form (what `spirit perceive` publishes).

use std::time::Instant;

use nalgebra::{Isometry3, Matrix6};

use crate::cloud::PointCloud;
use crate::perception::{PoseEstimator, PoseWithCovariance};
use crate::task_mode::TaskMode;

/// One perception output, ready for the wire.
#[derive(Debug, Clone, PartialEq)]
pub struct PerceptionOutput {
    /// The cloud's acquisition stamp (ns).
    pub stamp_ns: i64,
    /// The expert used.
    pub mode: TaskMode,
    /// The estimate, or why there is none.
    pub estimate: Result<PoseWithCovariance, String>,
    /// Compute time (ns).
    pub compute_ns: u64,
}

/// Runs `estimator` on `cloud` for `mode`, timing it.
pub fn perceive(
    estimator: &mut dyn PoseEstimator,
    mode: TaskMode,
    cloud: &PointCloud,
) -> PerceptionOutput {
    let t = Instant::now();
    let estimate = estimator.estimate(mode, cloud);
    PerceptionOutput {
        stamp_ns: cloud.stamp_ns(),
        mode,
        estimate,
        compute_ns: u64::try_from(t.elapsed().as_nanos()).unwrap_or(u64::MAX),
    }
}

impl PerceptionOutput {
    /// The wire form (`perception/estimate`), with `latency_ns` from the cloud stamp to `now_ns`.
    /// A failed estimate is published flagged with its error and a NaN covariance, so the
    /// authority falls back to teleoperation with that reason.
    pub fn to_wire(&self, method: &str, now_ns: i64) -> crate::msg::v1::Estimate {
        use crate::msg::convert::{EstimateFields, estimate_to_wire};
        let (pose, cov, error) = match &self.estimate {
            Ok(e) => (e.partition_from_sensor, e.covariance, None),
            Err(msg) => (
                Isometry3::identity(),
                Matrix6::from_element(f64::NAN),
                Some(msg.as_str()),
            ),
        };
        estimate_to_wire(&EstimateFields {
            stamp_ns: self.stamp_ns,
            frame_id: self.mode.name(),
            mode: self.mode,
            target_from_sensor: pose,
            covariance: cov,
            method,
            latency_ns: u64::try_from(now_ns.saturating_sub(self.stamp_ns)).unwrap_or(0),
            error,
        })
    }
}
