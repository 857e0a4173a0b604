//! The mixture of experts with hard gating by task mode (paper appendix "Gating function"):
//! `p(y | x) = p_m(y | x) if s = m`. The gate is the task state machine's mode, not a learned
//! classifier, so gating costs one index.

use nalgebra::{Isometry3, Matrix6};

use crate::cloud::PointCloud;
use crate::lie::Covariance6;
use crate::registration::pipeline::{Method, PreparedCloud, register_prepared};
use crate::task_mode::TaskMode;
use crate::twin::{Bvh, DigitalTwin};

use super::LearnedError;
use super::expert::{Expert, Prediction, UncertaintyKind};
use super::input::{correspondences, correspondences_prepared, prepare_source, prepare_target};

/// One expert per mode with its prepared partition.
pub struct Mixture {
    experts: Vec<(Expert, PreparedCloud)>,
    kind: UncertaintyKind,
    icp_refinement: bool,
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
            icp_refinement: false,
        })
    }

    /// Turns the optional ICP refinement of the regressed pose on or off (paper §IV-A:
    /// "optionally refined with ICP"; off by default). See [`Self::estimate`].
    #[must_use]
    pub fn with_icp_refinement(mut self, on: bool) -> Self {
        self.icp_refinement = on;
        self
    }

    /// Whether [`Self::estimate`] refines by ICP.
    pub fn icp_refinement(&self) -> bool {
        self.icp_refinement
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
    ///
    /// With [ICP refinement](Self::with_icp_refinement) the regressed pose seeds point-to-plane
    /// ICP against the partition ([`refine_with_icp`]) and Σ = Σ_GP + Σ_ICP: the GP's Σ of the
    /// regressed pose plus ICP's geometric σ̂²H⁻¹. The sum is never below the GP's Σ, so the
    /// experts' β (calibrated on Σ_GP) can only switch guidance off sooner, never later; the GP
    /// term keeps growing on inputs unlike the training views, where ICP's own Σ is
    /// overconfident (it only sees the residuals of the basin it converged in). A refinement
    /// that fails (too few points within 2ν of the partition: the regressed pose is far off)
    /// fails the estimate rather than falling back silently.
    pub fn estimate(
        &self,
        mode: TaskMode,
        cloud: &PointCloud,
    ) -> Result<(Isometry3<f64>, Covariance6), LearnedError> {
        let (expert, target) = self.expert(mode);
        let source = prepare_source(cloud, &expert.input)?;
        let raw = correspondences_prepared(&source, target, &expert.input)?;
        let p = expert.predict(&raw)?;
        let sigma = expert.covariance(&p, self.kind);
        let (pose, sigma) = if self.icp_refinement {
            let (pose, geometric) =
                refine_with_icp(&source, target, &expert.input, &p.partition_from_sensor)?;
            // Σ_GP + Σ_ICP: see the method's doc.
            (pose, sigma + geometric)
        } else {
            (p.partition_from_sensor, sigma)
        };
        let sigma = Covariance6::new(sigma)
            .map_err(|e| LearnedError::Calibration(format!("GP covariance rejected: {e}")))?;
        Ok((pose, sigma))
    }
}

/// The optional refinement: point-to-plane ICP from the regressed `partition_from_sensor`
/// (correspondence distance 2ν, [`crate::registration::pipeline::PipelineParams::for_voxel`]).
/// Returns the refined pose and ICP's geometric covariance σ̂²H⁻¹ (DESIGN §2; zero when ICP
/// reports none).
pub fn refine_with_icp(
    source: &PreparedCloud,
    target: &PreparedCloud,
    input: &super::InputParams,
    partition_from_sensor: &Isometry3<f64>,
) -> Result<(Isometry3<f64>, Matrix6<f64>), LearnedError> {
    let out = register_prepared(
        source,
        target,
        partition_from_sensor,
        Method::IcpPlane,
        &input.pipeline(),
    )?;
    let geometric = out
        .result
        .covariance
        .map_or_else(Matrix6::zeros, |c| *c.matrix());
    Ok((out.result.target_from_source, geometric))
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
