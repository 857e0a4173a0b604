//! Axiom tests for SO(3)/SE(3) over seeded samples that include tiny angles and angles near π,
//! cross-checked against nalgebra's independent quaternion path and finite differences.

use approx::assert_relative_eq;
use nalgebra::{Isometry3, Matrix6, Rotation3, UnitQuaternion, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

/// Rotation vectors covering the regimes that break naive formulas.
fn rotation_samples() -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut out = vec![
        Vector3::zeros(),
        Vector3::new(1e-12, 0.0, 0.0),
        Vector3::new(3e-9, -2e-9, 1e-9),
        Vector3::new(0.0, 9.9e-5, 0.0),
        Vector3::new(0.0, 1.01e-4, 0.0),
        Vector3::new(0.03, 0.02, -0.01),
        Vector3::new(0.0, 0.0, std::f64::consts::PI),
        Vector3::new(std::f64::consts::PI - 1e-9, 0.0, 0.0),
        Vector3::new(1.0, -1.0, 1.0).normalize() * (std::f64::consts::PI - 1e-6),
        Vector3::new(0.3, 0.4, -0.5).normalize() * (std::f64::consts::PI - 1e-3),
    ];
    for _ in 0..300 {
        let axis = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if axis.norm() < 1e-3 {
            continue;
        }
        let angle = rng.random_range(0.0..std::f64::consts::PI);
        out.push(axis.normalize() * angle);
    }
    out
}

fn pose_samples() -> Vec<Vector6<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    rotation_samples()
        .into_iter()
        .map(|phi| {
            let rho = Vector3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            );
            Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
        })
        .collect()
}

#[test]
fn samples_cover_edge_cases() {
    let s = rotation_samples();
    assert!(s.len() >= 300);
    assert!(s.iter().any(|w| w.norm() < 1e-8), "needs tiny angles");
    assert!(
        s.iter()
            .any(|w| (w.norm() - std::f64::consts::PI).abs() < 1e-6),
        "needs angles near π"
    );
}

#[test]
fn so3_exp_matches_nalgebra_quaternion_path() {
    for w in rotation_samples() {
        let ours = so3_exp(&w);
        let reference = UnitQuaternion::from_scaled_axis(w).to_rotation_matrix();
        assert_relative_eq!(ours.matrix(), reference.matrix(), epsilon = 1e-14);
        // orthonormal with det +1
        assert_relative_eq!(
            ours.matrix() * ours.matrix().transpose(),
            nalgebra::Matrix3::identity(),
            epsilon = 1e-14
        );
        assert_relative_eq!(ours.matrix().determinant(), 1.0, epsilon = 1e-14);
    }
}

#[test]
fn so3_log_inverts_exp_everywhere() {
    for w in rotation_samples() {
        let back = so3_log(&so3_exp(&w));
        // At exactly π, ω and −ω are the same rotation.
        let err = (back - w)
            .norm()
            .min(if (w.norm() - std::f64::consts::PI).abs() < 1e-12 {
                (back + w).norm()
            } else {
                f64::INFINITY
            });
        assert!(err < 1e-9 * (1.0 + w.norm()), "log(exp({w:?})) = {back:?}");
        // exp(log(R)) = R always holds, sign ambiguity or not.
        assert_relative_eq!(
            so3_exp(&back).matrix(),
            so3_exp(&w).matrix(),
            epsilon = 1e-12
        );
    }
}

#[test]
fn so3_log_near_pi_matches_nalgebra_angle() {
    // nalgebra's Rotation3::angle() is acos-based: it returns 0 for 3.7e-9 rad and π for
    // π − 1e-9. The quaternion's 2·atan2(‖v‖, |w|) is accurate at both ends.
    for w in rotation_samples() {
        let q = UnitQuaternion::from_scaled_axis(w);
        let reference = 2.0 * q.imag().norm().atan2(q.w.abs());
        let r = Rotation3::from_scaled_axis(w);
        assert_relative_eq!(so3_log(&r).norm(), reference, epsilon = 1e-9);
    }
}

#[test]
fn hat_vee_roundtrip_and_cross_product() {
    let a = Vector3::new(0.3, -1.2, 2.0);
    let b = Vector3::new(-0.7, 0.1, 0.4);
    assert_relative_eq!(so3_vee(&so3_hat(&a)), a);
    assert_relative_eq!(so3_hat(&a) * b, a.cross(&b), epsilon = 1e-15);
    let xi = Vector6::new(1.0, 2.0, 3.0, 0.1, 0.2, 0.3);
    assert_relative_eq!(se3_vee(&se3_hat(&xi)), xi);
}

#[test]
fn so3_left_jacobian_matches_finite_differences() {
    // exp((ω+δ)^) ≈ exp((J_l δ)^) exp(ω^), so column i of J_l is log(exp((ω+h eᵢ)^) exp(ω^)ᵀ)/h.
    let h = 1e-6;
    for w in rotation_samples().into_iter().filter(|w| w.norm() < 3.0) {
        let jl = so3_left_jacobian(&w);
        let r0 = so3_exp(&w);
        for i in 0..3 {
            let mut wp = w;
            wp[i] += h;
            let mut wm = w;
            wm[i] -= h;
            let d = (so3_log(&(so3_exp(&wp) * r0.inverse()))
                - so3_log(&(so3_exp(&wm) * r0.inverse())))
                / (2.0 * h);
            assert_relative_eq!(jl.column(i).into_owned(), d, epsilon = 1e-7);
        }
        assert_relative_eq!(
            so3_left_jacobian_inverse(&w) * jl,
            nalgebra::Matrix3::identity(),
            epsilon = 1e-10
        );
        assert_relative_eq!(so3_right_jacobian(&w), jl.transpose(), epsilon = 1e-14);
    }
}

#[test]
fn se3_exp_log_roundtrip_and_translation_formula() {
    for xi in pose_samples() {
        let t = se3_exp(&xi);
        // exp(ξ) must equal the 4×4 matrix exponential of ξ^, computed independently by series.
        let m = se3_hat(&xi);
        let mut term = nalgebra::Matrix4::<f64>::identity();
        let mut sum = term;
        for k in 1..60 {
            term = term * m / f64::from(k);
            sum += term;
        }
        assert_relative_eq!(t.to_homogeneous(), sum, epsilon = 1e-10);
        let back = se3_log(&t);
        assert_relative_eq!(
            se3_exp(&back).to_homogeneous(),
            t.to_homogeneous(),
            epsilon = 1e-10
        );
        if xi.fixed_rows::<3>(3).norm() < std::f64::consts::PI - 1e-3 {
            assert_relative_eq!(back, xi, epsilon = 1e-9);
        }
    }
}

#[test]
fn se3_inverse_and_adjoint_identities() {
    let samples = pose_samples();
    for (a, b) in samples.iter().zip(samples.iter().rev()) {
        let ta = se3_exp(a);
        // T exp(ξ) T⁻¹ = exp(Ad_T ξ)
        let lhs = ta * se3_exp(b) * ta.inverse();
        let rhs = se3_exp(&(se3_adjoint(&ta) * b));
        assert_relative_eq!(lhs.to_homogeneous(), rhs.to_homogeneous(), epsilon = 1e-9);
        // Ad(T⁻¹) = Ad(T)⁻¹ and Ad(T₁T₂) = Ad(T₁)Ad(T₂)
        let tb = se3_exp(b);
        assert_relative_eq!(
            se3_adjoint(&ta.inverse()) * se3_adjoint(&ta),
            Matrix6::identity(),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            se3_adjoint(&(ta * tb)),
            se3_adjoint(&ta) * se3_adjoint(&tb),
            epsilon = 1e-12
        );
        // exp(−ξ) = exp(ξ)⁻¹
        assert_relative_eq!(
            se3_exp(&-a).to_homogeneous(),
            ta.inverse().to_homogeneous(),
            epsilon = 1e-12
        );
    }
}

#[test]
fn se3_left_jacobian_matches_adjoint_series() {
    // J = Σₙ adᵏ/(k+1)!, with ad(ξ) = [[φ^, ρ^], [0, φ^]]: an independent definition.
    for xi in pose_samples() {
        let rho = so3_hat(&xi.fixed_rows::<3>(0).into_owned());
        let phi = so3_hat(&xi.fixed_rows::<3>(3).into_owned());
        let mut ad = Matrix6::zeros();
        ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&phi);
        ad.fixed_view_mut::<3, 3>(0, 3).copy_from(&rho);
        ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&phi);
        let mut term = Matrix6::identity();
        let mut sum = term;
        for k in 1..80 {
            term = term * ad / f64::from(k + 1);
            sum += term;
        }
        assert_relative_eq!(
            se3_left_jacobian(&xi),
            sum,
            epsilon = 1e-9,
            max_relative = 1e-9
        );
    }
}

#[test]
fn pose_error_roundtrip_and_meaning() {
    let estimate = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.2, -0.1, 0.7));
    let delta = Vector6::new(0.01, -0.02, 0.03, 0.004, -0.005, 0.006);
    let truth = apply_pose_error(&estimate, &delta);
    assert_relative_eq!(pose_error(&estimate, &truth), delta, epsilon = 1e-14);
    // The rotation error is a left perturbation: R_true = exp(δω^) R̂.
    let expected_rot =
        so3_exp(&Vector3::new(0.004, -0.005, 0.006)) * estimate.rotation.to_rotation_matrix();
    assert_relative_eq!(
        truth.rotation.to_rotation_matrix().matrix(),
        expected_rot.matrix(),
        epsilon = 1e-14
    );
    assert_relative_eq!(
        rotation_angle_between(&truth, &estimate),
        delta.fixed_rows::<3>(3).norm(),
        epsilon = 1e-14
    );
    assert_relative_eq!(
        translation_between(&truth, &estimate),
        delta.fixed_rows::<3>(0).norm(),
        epsilon = 1e-14
    );
}

#[test]
fn covariance_rejects_bad_matrices() {
    let mut m = Matrix6::identity();
    m[(2, 3)] = f64::NAN;
    assert!(matches!(
        Covariance6::new(m),
        Err(CovarianceError::NonFinite { row: 2, col: 3 })
    ));
    let mut m = Matrix6::identity();
    m[(0, 1)] = 0.5;
    assert!(matches!(
        Covariance6::new(m),
        Err(CovarianceError::NotSymmetric { .. })
    ));
    let mut m = Matrix6::identity();
    m[(5, 5)] = -1e-3;
    assert!(matches!(
        Covariance6::new(m),
        Err(CovarianceError::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        Covariance6::new(Matrix6::zeros()),
        Err(CovarianceError::NotPositiveDefinite { .. })
    ));
}

#[test]
fn covariance_nll_matches_closed_form_for_diagonal() {
    let sd = Vector6::new(0.01, 0.02, 0.03, 0.001, 0.002, 0.003);
    let cov = Covariance6::from_std_devs(&sd).expect("valid");
    let delta = Vector6::new(0.01, -0.01, 0.0, 0.001, 0.0, -0.006);
    let expected: f64 = (0..6)
        .map(|i| {
            0.5 * ((delta[i] / sd[i]).powi(2) + (2.0 * std::f64::consts::PI * sd[i] * sd[i]).ln())
        })
        .sum();
    assert_relative_eq!(
        cov.negative_log_likelihood(&delta),
        expected,
        epsilon = 1e-10
    );
    assert_relative_eq!(cov.trace(), sd.component_mul(&sd).sum(), epsilon = 1e-18);
    let json = serde_json::to_string(&cov).expect("serialise");
    let back: Covariance6 = serde_json::from_str(&json).expect("deserialise");
    assert_eq!(back, cov);
}
