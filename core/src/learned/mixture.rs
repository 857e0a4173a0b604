//! The mixture of experts with hard gating by task mode (paper appendix "Gating function"):
//! `p(y | x) = p_m(y | x) if s = m`. The gate is the task state machine's mode, not a learned
//! classifier, so gating costs one index.

use nalgebra::Isometry3;

use crate::cloud::PointCloud;
use crate::lie::Covariance6;
use crate::registration::pipeline::PreparedCloud;
use crate::task_mode::TaskMode;
use crate::twin::{Bvh, DigitalTwin};

use super::LearnedError;
use super::expert::{Expert, Prediction, UncertaintyKind};
use super::input::{correspondences, prepare_target};

/// One expert per mode with its prepared partition.
pub struct Mixture {
    experts: Vec<(Expert, PreparedCloud)>,
    kind: UncertaintyKind,
}

impl Mixture {
    /// Gathers the experts (one per mode, any order; every mode must be present exactly once)
    /// and prepares each mode's partition of `twin` at its expert's voxel size.
    pub fn new(experts: Vec<Expert>, twin: &DigitalTwin, bvh: &Bvh) -> Result<Self, MixtureError> {
        let mut slots: Vec<Option<(Expert, PreparedCloud)>> =
            TaskMode::ALL.iter().map(|_| None).collect();
        for e in experts {
            let m = e.mode;
            if slots[m.index()].is_some() {
                return Err(MixtureError::Duplicate(m));
            }
            let q = twin
                .partition_cloud(m, bvh)
                .map_err(|e| MixtureError::Target(m, e.to_string()))?;
            let target =
                prepare_target(&q, &e.input).map_err(|e| MixtureError::Target(m, e.to_string()))?;
            slots[m.index()] = Some((e, target));
        }
        let mut out = Vec::with_capacity(slots.len());
        for (m, s) in TaskMode::ALL.iter().zip(slots) {
            out.push(s.ok_or(MixtureError::Missing(*m))?);
        }
        Ok(Self {
            experts: out,
            kind: UncertaintyKind::Gp,
        })
    }

    /// The expert and prepared partition gated by `mode`.
    pub fn expert(&self, mode: TaskMode) -> (&Expert, &PreparedCloud) {
        let (e, t) = &self.experts[mode.index()];
        (e, t)
    }

    /// Correspondences, network and GP for `cloud` (sensor frame) under `mode`.
    pub fn predict(&self, mode: TaskMode, cloud: &PointCloud) -> Result<Prediction, LearnedError> {
        let (expert, target) = self.expert(mode);
        let raw = correspondences(cloud, target, &expert.input)?;
        expert.predict(&raw)
    }

    /// The estimate and its Σ under the mixture's uncertainty method (the GP). A Σ that is not a
    /// covariance is an error — the caller flags the estimate invalid — never a finite-looking Σ.
    pub fn estimate(
        &self,
        mode: TaskMode,
        cloud: &PointCloud,
    ) -> Result<(Isometry3<f64>, Covariance6), LearnedError> {
        let p = self.predict(mode, cloud)?;
        let sigma = self.expert(mode).0.covariance(&p, self.kind);
        let sigma = Covariance6::new(sigma)
            .map_err(|e| LearnedError::Calibration(format!("GP covariance rejected: {e}")))?;
        Ok((p.partition_from_sensor, sigma))
    }
}

/// Why the mixture could not be assembled.
#[derive(Debug, thiserror::Error)]
pub enum MixtureError {
    /// Two experts for one mode.
    #[error("two experts for mode {0}")]
    Duplicate(TaskMode),
    /// No expert for a mode.
    #[error("no expert for mode {0}")]
    Missing(TaskMode),
    /// The mode's partition could not be prepared.
    #[error("preparing the {0} partition: {1}")]
    Target(TaskMode, String),
}
