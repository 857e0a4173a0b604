//! The fixed covariance of the deterministic methods (paper appendix, "NTK-based aleatoric
//! calibration"): one variance for translation and one for rotation, fitted by NLL.

use nalgebra::{Matrix6, Vector6};

use crate::lie::Covariance6;

/// Σ = diag(σ_t² I₃, σ_ω² I₃) minimising the Gaussian NLL of the calibration errors `δ` (DESIGN
/// §2 coordinates). The minimiser is closed-form: σ_t² = mean‖δt‖²/3, σ_ω² = mean‖δω‖²/3. A
/// single isotropic variance over all six would mix m² and rad², so each block gets its own.
/// `None` for no errors or non-finite ones; variances are floored at 1e-12 so Σ stays positive.
pub fn fit_isotropic(errors: &[Vector6<f64>]) -> Option<Covariance6> {
    if errors.is_empty() || errors.iter().any(|e| !e.iter().all(|v| v.is_finite())) {
        return None;
    }
    let n = errors.len() as f64;
    let t = errors
        .iter()
        .map(|e| e.fixed_rows::<3>(0).norm_squared())
        .sum::<f64>()
        / (3.0 * n);
    let r = errors
        .iter()
        .map(|e| e.fixed_rows::<3>(3).norm_squared())
        .sum::<f64>()
        / (3.0 * n);
    let (t, r) = (t.max(1e-12), r.max(1e-12));
    Covariance6::new(Matrix6::from_diagonal(&Vector6::new(t, t, t, r, r, r))).ok()
}
