//! Pose-error coordinates of DESIGN §2, the coordinates every covariance in spirit is over.
//!
//! ```text
//! δ = [δt (m, 3); δω (rad, 3)],   T_true = (exp(δω^) R̂, t̂ + δt)
//! ```
//!
//! The rotation error is a *left* perturbation of the rotation and the translation error is
//! additive, so the 3×3 translation block of Σ is directly a position covariance in the target
//! frame (drawn as the ellipsoid of paper Fig. 5), and the order matches ROS
//! `PoseWithCovariance`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};

use super::so3::{so3_exp, so3_log};

/// The error vector δ that takes `estimate` to `truth`: `δt = t_true − t̂`,
/// `δω = log(R_true R̂ᵀ)`. Inverse of [`apply_pose_error`].
pub fn pose_error(estimate: &Isometry3<f64>, truth: &Isometry3<f64>) -> Vector6<f64> {
    let dt = truth.translation.vector - estimate.translation.vector;
    let dr = (truth.rotation * estimate.rotation.inverse()).to_rotation_matrix();
    let dw = so3_log(&dr);
    Vector6::new(dt.x, dt.y, dt.z, dw.x, dw.y, dw.z)
}

/// Applies an error vector: `(exp(δω^) R̂, t̂ + δt)`.
pub fn apply_pose_error(estimate: &Isometry3<f64>, delta: &Vector6<f64>) -> Isometry3<f64> {
    let dt = Vector3::new(delta[0], delta[1], delta[2]);
    let dw = Vector3::new(delta[3], delta[4], delta[5]);
    let rotation = UnitQuaternion::from_rotation_matrix(&so3_exp(&dw)) * estimate.rotation;
    Isometry3::from_parts(
        Translation3::from(estimate.translation.vector + dt),
        rotation,
    )
}

/// The geodesic rotation distance ‖log(R_a R_bᵀ)‖ in radians, in [0, π].
pub fn rotation_angle_between(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    so3_log(&(a.rotation * b.rotation.inverse()).to_rotation_matrix()).norm()
}

/// The Euclidean distance between the translations of two poses, in metres.
pub fn translation_between(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}
