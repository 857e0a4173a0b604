//! Weighted Procrustes: the closed-form rigid transform minimising Σ wᵢ ‖R pᵢ + t − qᵢ‖².

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::RegistrationError;

/// The rigid transform minimising `Σ wᵢ ‖R pᵢ + t − qᵢ‖²` (Kabsch 1976; Umeyama 1991 without
/// scale; the weighted form is deep global registration's, Choy et al. 2020):
///
/// ```text
/// p̄ = Σwᵢpᵢ/Σwᵢ, q̄ likewise;  H = Σ wᵢ (pᵢ − p̄)(qᵢ − q̄)ᵀ = U S Vᵀ
/// R = V diag(1, 1, det(V Uᵀ)) Uᵀ,  t = q̄ − R p̄
/// ```
///
/// Negative weights are treated as zero. Fails if fewer than three points carry weight or the
/// weighted points are collinear (the rotation about their line is then undetermined).
pub fn weighted_procrustes(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    weights: Option<&[f64]>,
) -> Result<Isometry3<f64>, RegistrationError> {
    let stage = "weighted Procrustes";
    if source.len() != target.len() || weights.is_some_and(|w| w.len() != source.len()) {
        return Err(RegistrationError::Degenerate {
            stage,
            detail: "source, target and weights differ in length".into(),
        });
    }
    let w = |i: usize| weights.map_or(1.0, |w| w[i].max(0.0));
    let active = (0..source.len()).filter(|&i| w(i) > 0.0).count();
    if active < 3 {
        return Err(RegistrationError::TooFewCorrespondences {
            stage,
            found: active,
            needed: 3,
        });
    }
    let mut w_sum = 0.0;
    let mut p_sum = Vector3::zeros();
    let mut q_sum = Vector3::zeros();
    for i in 0..source.len() {
        let wi = w(i);
        w_sum += wi;
        p_sum += wi * source[i].coords;
        q_sum += wi * target[i].coords;
    }
    let p_bar = p_sum / w_sum;
    let q_bar = q_sum / w_sum;
    let mut h = Matrix3::zeros();
    for i in 0..source.len() {
        h += w(i) * (source[i].coords - p_bar) * (target[i].coords - q_bar).transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(RegistrationError::Degenerate {
            stage,
            detail: "SVD did not converge".into(),
        });
    };
    let mut s = svd.singular_values;
    s.as_mut_slice().sort_by(|a, b| b.total_cmp(a));
    if s[1] <= 1e-12 * s[0].max(f64::MIN_POSITIVE) {
        return Err(RegistrationError::Degenerate {
            stage,
            detail: "points are collinear or coincident".into(),
        });
    }
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = q_bar - rotation * p_bar;
    Ok(Isometry3::from_parts(Translation3::from(t), rotation))
}
