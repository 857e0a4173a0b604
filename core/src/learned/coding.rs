//! How a pose is coded as the network's six outputs, and how output variances become a
//! DESIGN §2 covariance.
//!
//! ```text
//! partition_from_sensor = (exp(ω^) R_ref, t_ref + t)      y = ([ω; t] − μ) / s    (per output)
//! ```
//!
//! `(R_ref, t_ref)` is the mode's mean training pose (chordal mean of the rotations), so ω and t
//! are small and the six outputs have unit variance over the training views. The error of the
//! decoded pose in DESIGN §2 coordinates is, to first order, `δt = Δt` and
//! `δω = J_l(ω̂) Δω` (from `exp((ω̂ + Δω)^) ≈ exp((J_l(ω̂) Δω)^) exp(ω̂^)`), hence
//! `Σ = blockdiag(S_t Var_t S_t, J_l S_ω Var_ω S_ω J_lᵀ)` with `S = diag(s)`.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};

use super::network::OUTPUT_DIM;
use crate::lie::{so3_exp, so3_left_jacobian, so3_log};

/// The output coding of one expert.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OutputCoding {
    /// The reference rotation R_ref as a rotation vector (rad).
    pub reference_rotation: [f64; 3],
    /// The reference translation t_ref (m, partition frame).
    pub reference_translation: [f64; 3],
    /// μ per output (ω in rad, t in m).
    pub mean: [f64; OUTPUT_DIM],
    /// s per output (floored at 1e-9).
    pub std: [f64; OUTPUT_DIM],
}

impl OutputCoding {
    /// Fits the reference pose and the standardisation on training poses. `None` for none.
    pub fn fit(poses: &[Isometry3<f64>]) -> Option<Self> {
        if poses.is_empty() {
            return None;
        }
        let n = poses.len() as f64;
        let t_ref = poses
            .iter()
            .map(|p| p.translation.vector)
            .sum::<Vector3<f64>>()
            / n;
        let mean_r: Matrix3<f64> = poses
            .iter()
            .map(|p| p.rotation.to_rotation_matrix().into_inner())
            .sum::<Matrix3<f64>>()
            / n;
        let r_ref = Rotation3::from_matrix_eps(&mean_r, 1e-12, 100, Rotation3::identity());
        let mut coding = Self {
            reference_rotation: so3_log(&r_ref).into(),
            reference_translation: t_ref.into(),
            mean: [0.0; OUTPUT_DIM],
            std: [1.0; OUTPUT_DIM],
        };
        let raw: Vec<[f64; OUTPUT_DIM]> = poses.iter().map(|p| coding.raw(p)).collect();
        for o in 0..OUTPUT_DIM {
            let m = raw.iter().map(|r| r[o]).sum::<f64>() / n;
            let v = raw.iter().map(|r| (r[o] - m).powi(2)).sum::<f64>() / n;
            coding.mean[o] = m;
            coding.std[o] = v.sqrt().max(1e-9);
        }
        Some(coding)
    }

    fn reference(&self) -> (Rotation3<f64>, Vector3<f64>) {
        (
            so3_exp(&Vector3::from(self.reference_rotation)),
            Vector3::from(self.reference_translation),
        )
    }

    fn raw(&self, pose: &Isometry3<f64>) -> [f64; OUTPUT_DIM] {
        let (r_ref, t_ref) = self.reference();
        let omega = so3_log(&(pose.rotation.to_rotation_matrix() * r_ref.inverse()));
        let t = pose.translation.vector - t_ref;
        [omega.x, omega.y, omega.z, t.x, t.y, t.z]
    }

    /// The standardised outputs that code `pose` (training targets).
    pub fn encode(&self, pose: &Isometry3<f64>) -> [f64; OUTPUT_DIM] {
        let raw = self.raw(pose);
        std::array::from_fn(|o| (raw[o] - self.mean[o]) / self.std[o])
    }

    fn destandardise(&self, y: &[f64]) -> Vector6<f64> {
        Vector6::from_fn(|o, _| y[o] * self.std[o] + self.mean[o])
    }

    /// The pose coded by standardised outputs `y` (length 6).
    pub fn decode(&self, y: &[f64]) -> Isometry3<f64> {
        let raw = self.destandardise(y);
        let (r_ref, t_ref) = self.reference();
        let omega = Vector3::new(raw[0], raw[1], raw[2]);
        let rotation = so3_exp(&omega) * r_ref;
        Isometry3::from_parts(
            Translation3::from(t_ref + Vector3::new(raw[3], raw[4], raw[5])),
            UnitQuaternion::from_rotation_matrix(&rotation),
        )
    }

    /// Σ in DESIGN §2 coordinates from per-output variances of the standardised outputs `y`.
    pub fn covariance(&self, y: &[f64], variances: &[f64; OUTPUT_DIM]) -> Matrix6<f64> {
        let raw = self.destandardise(y);
        let omega = Vector3::new(raw[0], raw[1], raw[2]);
        let var_raw: [f64; OUTPUT_DIM] =
            std::array::from_fn(|o| variances[o] * self.std[o].powi(2));
        let j = so3_left_jacobian(&omega);
        let rot = j
            * Matrix3::from_diagonal(&Vector3::new(var_raw[0], var_raw[1], var_raw[2]))
            * j.transpose();
        let mut sigma = Matrix6::zeros();
        for i in 0..3 {
            sigma[(i, i)] = var_raw[3 + i];
        }
        sigma
            .fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(0.5 * (rot + rot.transpose())));
        sigma
    }
}
