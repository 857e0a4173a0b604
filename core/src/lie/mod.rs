//! Lie groups SO(3) and SE(3) on nalgebra types, and the pose-error coordinates of DESIGN §2.
//!
//! Conventions (Barfoot, *State Estimation for Robotics*, 2nd ed., with translation first):
//!
//! ```text
//! so(3):  ω ∈ ℝ³,  ω^ = [[0, -ω₃, ω₂], [ω₃, 0, -ω₁], [-ω₂, ω₁, 0]],  R = exp(ω^)
//! se(3):  ξ = [ρ; φ] ∈ ℝ⁶ (translation part ρ first, rotation φ second)
//!         T = exp(ξ^) = (exp(φ^), J_l(φ) ρ)
//! ```
//!
//! Poses are [`nalgebra::Isometry3<f64>`] named `a_from_b`; `p_in_a = a_from_b * p_in_b`.
//! The pose *error* used for covariances is not the se(3) tangent: see [`pose_error`].

mod covariance;
pub mod covariance_glyph;
mod matrix;
mod pose_error;
mod se3;
mod so3;

pub use covariance::{Covariance6, CovarianceError};
pub use matrix::{RIGID_TOLERANCE, RigidMatrixError, isometry_from_matrix};
pub use pose_error::{apply_pose_error, pose_error, rotation_angle_between, translation_between};
pub use se3::{se3_adjoint, se3_exp, se3_hat, se3_left_jacobian, se3_log, se3_vee};
pub use so3::{
    so3_exp, so3_hat, so3_left_jacobian, so3_left_jacobian_inverse, so3_log, so3_right_jacobian,
    so3_vee,
};

/// Rotation angles below this (rad) use Taylor expansions instead of the closed forms, whose
/// divisions by θ lose precision there. At 1e-4 the truncated series errors are below 1e-16.
pub(crate) const SMALL_ANGLE_RAD: f64 = 1e-4;

#[cfg(test)]
mod tests;
