//! [`PoseEstimator`], [`ClassicalEstimator`], [`perceive`]: points + task mode in, estimate out
//! (what `spirit perceive` runs).

use std::time::Instant;

use nalgebra::{Isometry3, Matrix6, Point3};

use crate::cloud::PointCloud;
use crate::registration::pipeline::{
    Method, PipelineParams, PreparedCloud, StageTimings, register_prepared,
};
use crate::registration::{CloudRole, RegistrationError};
use crate::task_mode::TaskMode;
use crate::twin::{Bvh, DigitalTwin, TwinError};

/// A pose with its covariance, from one cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseWithCovariance {
    /// `partition_from_sensor` of the active mode.
    pub partition_from_sensor: Isometry3<f64>,
    /// Σ over DESIGN §2 error coordinates.
    pub covariance: Matrix6<f64>,
}

/// Anything that turns a sensor cloud into a pose of the mode's partition with a covariance:
/// the classical pipeline with its geometric covariance ([`ClassicalEstimator`]) or the learned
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

/// Partitioned RANSAC+ICP (paper's RP) with the geometric covariance σ̂²H⁻¹.
pub struct ClassicalEstimator {
    params: PipelineParams,
    targets: Vec<PreparedCloud>,
}

impl ClassicalEstimator {
    /// Prepares every mode's partition of `twin` once (seconds; the per-frame cost is the
    /// source's preparation and the registration).
    pub fn new(twin: &DigitalTwin, bvh: &Bvh, voxel_m: f64) -> Result<Self, PerceptionSetupError> {
        let params = PipelineParams::for_voxel(voxel_m);
        let mut timings = StageTimings::default();
        let targets = TaskMode::ALL
            .iter()
            .map(|&m| {
                let q = twin.partition_cloud(m, bvh)?;
                Ok(PreparedCloud::prepare(
                    &q,
                    CloudRole::Target,
                    &params,
                    &Point3::origin(),
                    true,
                    &mut timings,
                )?)
            })
            .collect::<Result<Vec<_>, PerceptionSetupError>>()?;
        Ok(Self { params, targets })
    }
}

/// Why perception could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionSetupError {
    /// Rendering a partition failed.
    #[error(transparent)]
    Twin(#[from] TwinError),
    /// Preparing a partition failed.
    #[error(transparent)]
    Registration(#[from] RegistrationError),
}

impl PoseEstimator for ClassicalEstimator {
    fn method(&self) -> &'static str {
        "ransac+icp"
    }

    fn estimate(
        &mut self,
        mode: TaskMode,
        cloud: &PointCloud,
    ) -> Result<PoseWithCovariance, String> {
        let mut timings = StageTimings::default();
        let source = PreparedCloud::prepare(
            cloud,
            CloudRole::Source,
            &self.params,
            &Point3::origin(),
            true,
            &mut timings,
        )
        .map_err(|e| e.to_string())?;
        let out = register_prepared(
            &source,
            &self.targets[mode.index()],
            &Isometry3::identity(),
            Method::RansacIcp,
            &self.params,
        )
        .map_err(|e| e.to_string())?;
        let covariance = out
            .result
            .covariance
            .ok_or_else(|| "registration gave no covariance (too few inliers)".to_string())?;
        Ok(PoseWithCovariance {
            partition_from_sensor: out.result.target_from_source,
            covariance: *covariance.matrix(),
        })
    }
}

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

impl PoseEstimator for crate::learned::Mixture {
    fn method(&self) -> &'static str {
        if self.icp_refinement() {
            "rt+icp+gp"
        } else {
            "rt+gp"
        }
    }

    fn estimate(
        &mut self,
        mode: TaskMode,
        cloud: &PointCloud,
    ) -> Result<PoseWithCovariance, String> {
        let (pose, sigma) =
            crate::learned::Mixture::estimate(self, mode, cloud).map_err(|e| e.to_string())?;
        Ok(PoseWithCovariance {
            partition_from_sensor: pose,
            covariance: *sigma.matrix(),
        })
    }
}
