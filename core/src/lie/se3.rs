//! SE(3): rigid transforms as [`Isometry3`], tangent vectors ξ = [ρ; φ] (translation first).

use nalgebra::{
    Isometry3, Matrix3, Matrix4, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6,
};

use super::so3::{so3_exp, so3_hat, so3_left_jacobian, so3_left_jacobian_inverse, so3_log};

fn split(xi: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (
        xi.fixed_rows::<3>(0).into_owned(),
        xi.fixed_rows::<3>(3).into_owned(),
    )
}

/// The 4×4 matrix ξ^ = [[φ^, ρ], [0, 0]].
pub fn se3_hat(xi: &Vector6<f64>) -> Matrix4<f64> {
    let (rho, phi) = split(xi);
    let mut m = Matrix4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&so3_hat(&phi));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&rho);
    m
}

/// The inverse of [`se3_hat`] (reads the skew part of the rotation block).
pub fn se3_vee(m: &Matrix4<f64>) -> Vector6<f64> {
    let rot: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let phi = super::so3::so3_vee(&rot);
    Vector6::new(m[(0, 3)], m[(1, 3)], m[(2, 3)], phi.x, phi.y, phi.z)
}

/// The exponential map: `exp(ξ^) = (exp(φ^), J_l(φ) ρ)` (Barfoot eq. 7.83).
pub fn se3_exp(xi: &Vector6<f64>) -> Isometry3<f64> {
    let (rho, phi) = split(xi);
    let rotation = UnitQuaternion::from_rotation_matrix(&so3_exp(&phi));
    Isometry3::from_parts(Translation3::from(so3_left_jacobian(&phi) * rho), rotation)
}

/// The logarithm map, the inverse of [`se3_exp`]: `φ = log(R)`, `ρ = J_l⁻¹(φ) t`.
pub fn se3_log(pose: &Isometry3<f64>) -> Vector6<f64> {
    let phi = so3_log(&pose.rotation.to_rotation_matrix());
    let rho = so3_left_jacobian_inverse(&phi) * pose.translation.vector;
    Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// The adjoint `Ad_T = [[R, t^ R], [0, R]]`, so that `T exp(ξ^) T⁻¹ = exp((Ad_T ξ)^)`.
pub fn se3_adjoint(pose: &Isometry3<f64>) -> Matrix6<f64> {
    let r = *pose.rotation.to_rotation_matrix().matrix();
    let t_hat = so3_hat(&pose.translation.vector);
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(0, 3).copy_from(&(t_hat * r));
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad
}

/// The left Jacobian of SE(3), `J = [[J_l(φ), Q(ρ,φ)], [0, J_l(φ)]]` (Barfoot eq. 7.85–7.86),
/// with `exp((ξ+δ)^) ≈ exp((J δ)^) exp(ξ^)` for small δ.
pub fn se3_left_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
    let (rho, phi) = split(xi);
    let jl = so3_left_jacobian(&phi);
    let mut j = Matrix6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&jl);
    j.fixed_view_mut::<3, 3>(3, 3).copy_from(&jl);
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&se3_q(&rho, &phi));
    j
}

/// Below this angle (rad) [`se3_q`] uses its series.
const Q_SERIES_BELOW_RAD: f64 = 0.05;

/// Barfoot's Q(ρ, φ) block of the SE(3) left Jacobian (eq. 7.86).
fn se3_q(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Matrix3<f64> {
    let r = so3_hat(rho);
    let p = so3_hat(phi);
    let theta_sq = phi.norm_squared();
    let theta = theta_sq.sqrt();
    // The closed forms divide differences of O(θ⁵) by θ⁵; below 0.05 rad their rounding error
    // exceeds the series' truncation error (the θ⁶ terms are < 1e-15 there).
    let (c1, c2, c3) = if theta < Q_SERIES_BELOW_RAD {
        let theta_4 = theta_sq * theta_sq;
        (
            1.0 / 6.0 - theta_sq / 120.0 + theta_4 / 5040.0,
            1.0 / 24.0 - theta_sq / 720.0 + theta_4 / 40320.0,
            1.0 / 120.0 - theta_sq / 2520.0 + theta_4 / 120_960.0,
        )
    } else {
        let (s, c) = theta.sin_cos();
        let t3 = theta_sq * theta;
        let t4 = theta_sq * theta_sq;
        let t5 = t4 * theta;
        (
            (theta - s) / t3,
            (theta_sq + 2.0 * c - 2.0) / (2.0 * t4),
            (2.0 * theta - 3.0 * s + theta * c) / (2.0 * t5),
        )
    };
    let pr = p * r;
    let rp = r * p;
    let prp = pr * p;
    0.5 * r + c1 * (pr + rp + prp) + c2 * (p * pr + rp * p - 3.0 * prp) + c3 * (prp * p + p * prp)
}
