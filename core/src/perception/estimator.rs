//! [`PoseEstimator`] and [`PoseWithCovariance`]: what any perception method gives the authority —
//! the pose of the active mode's partition in the sensor frame and its 6×6 covariance.

use nalgebra::{Isometry3, Matrix6};

use crate::cloud::PointCloud;
use crate::task_mode::TaskMode;

/// A pose with its covariance, from one cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseWithCovariance {
    /// `partition_from_sensor` of the active mode.
    pub partition_from_sensor: Isometry3<f64>,
    /// Σ over DESIGN §2 error coordinates.
    pub covariance: Matrix6<f64>,
}

/// Anything that turns a sensor cloud into a pose of the mode's partition with a covariance:
/// the classical pipeline with its geometric covariance ([`super::ClassicalEstimator`]) or the learned
/// mixture of experts with its GP Σ (`learned::Mixture`, optionally refined by ICP).
/// Implementations are pure computation (no I/O).
pub trait PoseEstimator: Send {
    /// Label published in `Estimate.method`.
    fn method(&self) -> &'static str;

    /// Estimates `partition_from_sensor` for `mode` from `cloud` (sensor frame).
    fn estimate(
        &mut self,
        mode: TaskMode,
        cloud: &PointCloud,
    ) -> Result<PoseWithCovariance, String>;
}
