//! Perception as the authority sees it (DESIGN §1 layer 5): a cloud and a task mode in, the pose
//! of the mode's partition with a 6×6 covariance out.
//!
//! [`PoseEstimator`] is the one interface; [`ClassicalEstimator`] implements it with the
//! registration pipeline, and `learned::Mixture` with the learned experts and their GP Σ. Pure
//! computation: timing and the wire form are the runtime's (`runtime::perceive`).

mod classical;
mod estimator;

pub use classical::{ClassicalEstimator, PerceptionSetupError};
pub use estimator::{PoseEstimator, PoseWithCovariance};
