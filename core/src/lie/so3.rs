//! SO(3): rotations as 3×3 matrices, tangent vectors ω ∈ ℝ³ (axis × angle, rad).

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::SMALL_ANGLE_RAD;

/// The skew-symmetric matrix ω^ with ω^ v = ω × v (paper appendix, "Lie algebra is used for
/// rotation").
pub fn so3_hat(omega: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(
        0.0, -omega.z, omega.y, //
        omega.z, 0.0, -omega.x, //
        -omega.y, omega.x, 0.0,
    )
}

/// The inverse of [`so3_hat`]: reads ω from the skew-symmetric part of `m`
/// (`vee(M) = ½ [M₃₂−M₂₃, M₁₃−M₃₁, M₂₁−M₁₂]`), so it is exact for a skew matrix and the
/// projection onto so(3) otherwise.
pub fn so3_vee(m: &Matrix3<f64>) -> Vector3<f64> {
    0.5 * Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
}

/// The exponential map (Rodrigues): `exp(ω^) = I + sinθ/θ ω^ + (1−cosθ)/θ² ω^²`, θ = ‖ω‖.
///
/// ```
/// # use spirit_core::lie::so3_exp;
/// # use nalgebra::Vector3;
/// let r = so3_exp(&Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
/// let x = r * Vector3::x();
/// approx::assert_relative_eq!(x, Vector3::y(), epsilon = 1e-15);
/// ```
pub fn so3_exp(omega: &Vector3<f64>) -> Rotation3<f64> {
    let theta_sq = omega.norm_squared();
    let theta = theta_sq.sqrt();
    let (a, b) = if theta < SMALL_ANGLE_RAD {
        // sinθ/θ = 1 − θ²/6 + θ⁴/120, (1−cosθ)/θ² = ½ − θ²/24 + θ⁴/720
        (
            1.0 - theta_sq / 6.0 + theta_sq * theta_sq / 120.0,
            0.5 - theta_sq / 24.0 + theta_sq * theta_sq / 720.0,
        )
    } else {
        (theta.sin() / theta, one_minus_cos(theta) / theta_sq)
    };
    let w = so3_hat(omega);
    Rotation3::from_matrix_unchecked(Matrix3::identity() + a * w + b * (w * w))
}

/// The logarithm map, the inverse of [`so3_exp`] with θ ∈ [0, π].
///
/// θ comes from `atan2(‖vee(R−Rᵀ)‖/2, (tr R − 1)/2)`, accurate at every angle. Near π the axis
/// is read from the symmetric part `(R+Rᵀ)/2 = cosθ I + (1−cosθ) a aᵀ` (its largest column),
/// because the skew part vanishes there; the sign comes from the skew part.
pub fn so3_log(rotation: &Rotation3<f64>) -> Vector3<f64> {
    let r = rotation.matrix();
    let skew = so3_vee(r); // = sinθ · a
    let sin_theta = skew.norm();
    let cos_theta = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let theta = sin_theta.atan2(cos_theta);
    if theta < SMALL_ANGLE_RAD {
        // θ/sinθ = 1 + θ²/6 + 7θ⁴/360
        let theta_sq = theta * theta;
        return skew * (1.0 + theta_sq / 6.0 + 7.0 * theta_sq * theta_sq / 360.0);
    }
    if cos_theta > -0.9 {
        return skew * (theta / sin_theta);
    }
    // Near π: a aᵀ = (S − cosθ I)/(1 − cosθ).
    let sym = (r + r.transpose()) * 0.5;
    let outer = (sym - Matrix3::identity() * cos_theta) / (1.0 - cos_theta);
    let k = (0..3)
        .max_by(|&i, &j| outer[(i, i)].total_cmp(&outer[(j, j)]))
        .unwrap_or(0);
    let mut axis = outer.column(k) / outer[(k, k)].max(f64::MIN_POSITIVE).sqrt();
    axis.normalize_mut();
    if axis.dot(&skew) < 0.0 {
        axis = -axis;
    }
    axis * theta
}

/// The left Jacobian of SO(3): `J_l(ω) = I + (1−cosθ)/θ² ω^ + (θ−sinθ)/θ³ ω^²`, with
/// `exp((ω+δ)^) ≈ exp((J_l δ)^) exp(ω^)` for small δ (Barfoot eq. 7.77).
pub fn so3_left_jacobian(omega: &Vector3<f64>) -> Matrix3<f64> {
    let theta_sq = omega.norm_squared();
    let theta = theta_sq.sqrt();
    let (a, b) = if theta < SMALL_ANGLE_RAD {
        (
            0.5 - theta_sq / 24.0 + theta_sq * theta_sq / 720.0,
            1.0 / 6.0 - theta_sq / 120.0 + theta_sq * theta_sq / 5040.0,
        )
    } else {
        (
            one_minus_cos(theta) / theta_sq,
            (theta - theta.sin()) / (theta_sq * theta),
        )
    };
    let w = so3_hat(omega);
    Matrix3::identity() + a * w + b * (w * w)
}

/// The inverse left Jacobian: `J_l⁻¹(ω) = I − ½ ω^ + (1/θ² − (1+cosθ)/(2θ sinθ)) ω^²`
/// (Barfoot eq. 7.78), defined for θ < 2π; θ ≤ π is all that [`so3_log`] produces.
pub fn so3_left_jacobian_inverse(omega: &Vector3<f64>) -> Matrix3<f64> {
    let theta_sq = omega.norm_squared();
    let theta = theta_sq.sqrt();
    let c = if theta < SMALL_ANGLE_RAD {
        // 1/12 + θ²/720 + θ⁴/30240
        1.0 / 12.0 + theta_sq / 720.0 + theta_sq * theta_sq / 30240.0
    } else {
        // (1+cosθ)/sinθ = 1/tan(θ/2): the second form keeps full precision as θ → π.
        1.0 / theta_sq - 1.0 / (2.0 * theta * (0.5 * theta).tan())
    };
    let w = so3_hat(omega);
    Matrix3::identity() - 0.5 * w + c * (w * w)
}

/// The right Jacobian, `J_r(ω) = J_l(−ω)`.
pub fn so3_right_jacobian(omega: &Vector3<f64>) -> Matrix3<f64> {
    so3_left_jacobian(&-omega)
}

/// `1 − cos θ` without cancellation: `2 sin²(θ/2)`.
fn one_minus_cos(theta: f64) -> f64 {
    let s = (0.5 * theta).sin();
    2.0 * s * s
}
