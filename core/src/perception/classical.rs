//! [`ClassicalEstimator`]: partitioned RANSAC+ICP (the paper's RP) with the geometric covariance
//! σ̂²H⁻¹, as a [`PoseEstimator`].

use nalgebra::{Isometry3, Point3};

use super::{PoseEstimator, PoseWithCovariance};
use crate::cloud::PointCloud;
use crate::registration::pipeline::{
    Method, PipelineParams, PreparedCloud, StageTimings, register_prepared,
};
use crate::registration::{CloudRole, RegistrationError};
use crate::task_mode::TaskMode;
use crate::twin::{Bvh, DigitalTwin, TwinError};

/// Partitioned RANSAC+ICP (paper's RP) with the geometric covariance σ̂²H⁻¹.
pub struct ClassicalEstimator {
    params: PipelineParams,
    targets: Vec<PreparedCloud>,
}

impl ClassicalEstimator {
    /// Prepares every mode's partition of `twin` once (seconds; the per-frame cost is the
    /// source's preparation and the registration).
    pub fn new(twin: &DigitalTwin, bvh: &Bvh, voxel_m: f64) -> Result<Self, PerceptionSetupError> {
        // RANSAC alone: on the twin's small partitions it already succeeds on every nominal view
        // (`spirit eval registration`), and the cliques' exact scoring (~10–20 ms) would come out
        // of a 100 ms frame.
        let params = PipelineParams {
            consistency: None,
            ..PipelineParams::for_voxel(voxel_m)
        };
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
