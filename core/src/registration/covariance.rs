//! The geometric covariance of a registration estimate.

use nalgebra::Matrix6;

use super::AlignmentStats;
use crate::lie::Covariance6;

/// Floor on the residual standard deviation (m): noise-free synthetic data would otherwise give
/// σ̂ = 0 and a singular Σ. 0.1 mm is below any depth sensor's noise.
pub const MIN_RESIDUAL_STD_M: f64 = 1e-4;

/// Eigenvalues of H below this fraction of the largest count as unobservable.
const OBSERVABILITY_FLOOR: f64 = 1e-10;

/// The Hessian (Fisher-information) covariance of a least-squares registration,
///
/// ```text
/// Σ = σ̂² H⁻¹,   H = Σ JᵀJ,   σ̂² = max(Σ‖r‖² / (rows − 6), σ_min²)
/// ```
///
/// in DESIGN §2 coordinates (the Jacobians of [`AlignmentStats`]). This is the first-order
/// term of Censi (ICRA 2007); Brossard et al. (ICRA 2020) show it is optimistic when
/// correspondences are wrong, which is one reason spirit's learned uncertainty exists.
///
/// Directions the geometry does not constrain (a plane's in-plane translation, a pipe's axis)
/// have near-zero eigenvalues in H; they are clamped to `1e-10 · λ_max`, so Σ stays positive
/// definite and shows a *huge* variance along exactly those directions instead of failing.
/// Returns `None` with fewer than seven residual rows or an all-zero Hessian.
pub fn geometric_covariance(stats: &AlignmentStats) -> Option<Covariance6> {
    if stats.residual_rows < 7 {
        return None;
    }
    let sigma_sq = (stats.residual_sq_sum / (stats.residual_rows - 6) as f64)
        .max(MIN_RESIDUAL_STD_M * MIN_RESIDUAL_STD_M);
    let eig = stats.hessian.symmetric_eigen();
    let lambda_max = eig.eigenvalues.max();
    if !(lambda_max.is_finite() && lambda_max > 0.0) {
        return None;
    }
    let floor = lambda_max * OBSERVABILITY_FLOOR;
    let inv = eig.eigenvalues.map(|l| sigma_sq / l.max(floor));
    let sigma: Matrix6<f64> =
        eig.eigenvectors * Matrix6::from_diagonal(&inv) * eig.eigenvectors.transpose();
    Covariance6::new((sigma + sigma.transpose()) * 0.5).ok()
}
