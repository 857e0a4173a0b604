//! [`RegistrationResult`]: what every registration method returns.

use nalgebra::Isometry3;

use crate::lie::Covariance6;

/// Why an iterative method stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// Relative changes of fitness and RMSE fell below their thresholds (ICP).
    Converged,
    /// The iteration budget ran out first.
    MaxIterations,
    /// RANSAC reached the requested confidence of having drawn an all-inlier sample.
    Confidence,
    /// A closed-form or fixed-schedule method (Procrustes, FGR's graduated schedule) finished.
    Completed,
}

/// A pose estimate with its quality figures.
///
/// `fitness` and `inlier_rmse_m` are Open3D's definitions: the fraction of source points whose
/// nearest target point lies within the correspondence distance, and the RMS distance of those.
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrationResult {
    /// The estimated transform taking source points into the target frame.
    pub target_from_source: Isometry3<f64>,
    /// Inlier fraction of the source cloud, in [0, 1].
    pub fitness: f64,
    /// RMS distance of inlier pairs (m).
    pub inlier_rmse_m: f64,
    /// Iterations run (ICP iterations, RANSAC samples, FGR steps).
    pub iterations: usize,
    /// Why the method stopped.
    pub termination: Termination,
    /// Geometric covariance of the estimate (DESIGN §2 coordinates), when it could be formed.
    pub covariance: Option<Covariance6>,
}
