//! The mixture of experts with hard gating by task mode (paper appendix "Gating function"):
//! `p(y | x) = p_m(y | x) if s = m`. The gate is the task state machine's mode, not a learned
//! classifier, so gating costs one index.

use nalgebra::Isometry3;

use crate::cloud::PointCloud;
use crate::lie::Covariance6;
use crate::perception::{PoseEstimator, PoseWithCovariance};
use crate::registration::pipeline::PreparedCloud;
use crate::task_mode::TaskMode;
use crate::twin::{Bvh, DigitalTwin};

use super::LearnedError;
use super::expert::{Expert, Prediction, UncertaintyKind};
use super::input::{correspondences, correspondences_prepared, prepare_source, prepare_target};
use super::refinement::refine_with_icp;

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
    /// "optionally refined with ICP"; off by default). See [`Self::estimate`]. Turning it on
    /// needs every expert's [`super::refinement::IcpCombination`] (`spirit calibrate --models`):
    /// the refined estimate's Σ and β are calibrated apart from the GP's.
    pub fn with_icp_refinement(mut self, on: bool) -> Result<Self, MixtureError> {
        if on && let Some((e, _)) = self.experts.iter().find(|(e, _)| e.icp.is_none()) {
            return Err(MixtureError::NoIcpCalibration(e.mode));
        }
        self.icp_refinement = on;
        Ok(self)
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
    /// ICP against the partition ([`refine_with_icp`]) and Σ = a Σ_GP + b Σ_ICP with the
    /// expert's calibrated [`super::refinement::IcpCombination`] (see [`super::refinement`]);
    /// its β comes with it ([`Expert::beta_for`]). A refinement that fails (too few points within 2ν of the partition: the
    /// regressed pose is far off) fails the estimate rather than falling back silently.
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
        let (pose, sigma) = match (self.icp_refinement, expert.icp) {
            (true, Some(combination)) => {
                let (pose, geometric) =
                    refine_with_icp(&source, target, &expert.input, &p.partition_from_sensor)?;
                (pose, combination.covariance(&sigma, &geometric))
            }
            (true, None) => {
                return Err(LearnedError::Calibration(format!(
                    "the {mode} expert has no ICP-refinement calibration (run `spirit calibrate --models`)"
                )));
            }
            (false, _) => (p.partition_from_sensor, sigma),
        };
        let sigma = Covariance6::new(sigma).map_err(|e| {
            LearnedError::Calibration(format!("the estimate's covariance was rejected: {e}"))
        })?;
        Ok((pose, sigma))
    }
}

/// The mixture as the authority's estimator: the gated expert's pose and GP Σ.
impl PoseEstimator for Mixture {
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
        let (pose, sigma) = Mixture::estimate(self, mode, cloud).map_err(|e| e.to_string())?;
        Ok(PoseWithCovariance {
            partition_from_sensor: pose,
            covariance: *sigma.matrix(),
        })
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
    /// ICP refinement asked for, but an expert has no calibration for it.
    #[error(
        "the {0} expert has no ICP-refinement calibration: run `spirit calibrate --models DIR --data DIR`"
    )]
    NoIcpCalibration(TaskMode),
    /// The mode's partition could not be prepared.
    #[error("preparing the {0} partition: {1}")]
    Target(TaskMode, String),
}
