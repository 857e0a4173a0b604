//! The learned registration (paper §IV-A, Tab. III; DESIGN §3.1): FPFH correspondences against
//! the active mode's partition, a per-correspondence encoder with multi-depth pooling, an MLP
//! head regressing (ω, t), and — per task mode — an expert with its NTK GP (the mixture of
//! experts with hard gating by the task state).
//!
//! - [`input`]: cloud → correspondence matrix, and its normalisation.
//! - [`inlier`]: the GR baseline's learned inlier weights and weighted Procrustes.
//! - [`network`]: the network as `f64` matrices (online forward pass).
//! - [`ntk`]: closed-form Jacobians of the head (tangent features of the GP).
//! - [`coding`](mod@coding): pose ↔ standardised outputs, output variances → DESIGN §2 Σ.
//! - [`examples`]: training's hyper-parameters, examples and figures as plain data;
//!   [`views`]: dataset views → network inputs.
//! - `train` (feature `train`): candle training (deterministic for a seed); `fit` (feature
//!   `train`): dataset → trained, calibrated expert.
//! - [`expert`]: network + GP + calibrated noise of one mode; [`mixture`]: the gate.
//! - [`refinement`]: the optional ICP refinement of the regressed pose and its calibrated Σ.
//! - [`model_file`]: the versioned safetensors file of an expert; [`model_dir`]: reading a folder
//!   of them (the module's one file-touching part).

pub mod coding;
pub mod examples;
pub mod expert;
#[cfg(feature = "train")]
pub mod fit;
pub mod inlier;
pub mod input;
pub mod mixture;
pub mod model_dir;
pub mod model_file;
pub mod network;
pub mod ntk;
pub mod refinement;
#[cfg(feature = "train")]
pub mod train;
pub mod views;

pub use coding::OutputCoding;
pub use expert::{
    Calibration, EncoderFeatures, Expert, ExpertConfig, GpConfig, InducingSelection, Prediction,
    TrainingRecord, UncertaintyKind,
};
pub use input::{InputNormalizer, InputParams};
pub use mixture::Mixture;
pub use ntk::{BayesianLayers, LayerWeights};

use crate::registration::RegistrationError;
use crate::uncertainty::GpError;

/// Why the learned estimate could not be made.
#[derive(Debug, thiserror::Error)]
pub enum LearnedError {
    /// The cloud could not be prepared (too few points after down-sampling, …).
    #[error(transparent)]
    Registration(#[from] RegistrationError),
    /// No feature correspondences between the cloud and the partition.
    #[error("no feature correspondences between the sensor cloud and the partition")]
    NoCorrespondences,
    /// A correspondence feature is NaN or infinite.
    #[error("correspondence {row} has a non-finite feature")]
    NonFiniteInput {
        /// Row of the correspondence matrix.
        row: usize,
    },
    /// The network produced NaN or infinity.
    #[error("the network's output is not finite")]
    NonFiniteOutput,
    /// The GP could not be built or evaluated.
    #[error(transparent)]
    Gp(#[from] GpError),
    /// Calibration failed.
    #[error("calibration: {0}")]
    Calibration(String),
    /// No expert for the requested mode.
    #[error("the mixture has no expert for mode {0}")]
    NoExpert(crate::task_mode::TaskMode),
}

// The tests train small experts: they need the training backend.
#[cfg(all(test, feature = "train"))]
mod tests;
