//! The wrench laws of paper eq. 1–3 and saturation.

use nalgebra::{Isometry3, Matrix6, Vector6};

use crate::lie::pose_error;

/// A 6-vector `[linear (m/s or N); angular (rad/s or N·m)]`, translation first like DESIGN §2.
pub type Twist6 = Vector6<f64>;

/// Cartesian impedance gains: stiffness `K_p` (N/m, N·m/rad) and damping `K_d` (N·s/m,
/// N·m·s/rad), diagonal or full.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpedanceGains {
    /// Stiffness.
    pub stiffness: Matrix6<f64>,
    /// Damping.
    pub damping: Matrix6<f64>,
}

impl ImpedanceGains {
    /// Diagonal gains: translational/rotational stiffness and damping.
    pub fn diagonal(k_trans: f64, k_rot: f64, d_trans: f64, d_rot: f64) -> Self {
        Self {
            stiffness: Matrix6::from_diagonal(&Vector6::new(
                k_trans, k_trans, k_trans, k_rot, k_rot, k_rot,
            )),
            damping: Matrix6::from_diagonal(&Vector6::new(
                d_trans, d_trans, d_trans, d_rot, d_rot, d_rot,
            )),
        }
    }
}

/// `F = K_d (v_goal − v) + K_p (s_goal ⊖ s)` (paper eq. 2 for the human command with the delayed
/// goal `s̄_r = s_h(t − T)`, eq. 3 for the virtual fixture toward the perceived target), where
/// `s_goal ⊖ s` is the DESIGN §2 pose error taking the current pose to the goal.
pub fn impedance_wrench(
    gains: &ImpedanceGains,
    world_from_goal: &Isometry3<f64>,
    goal_velocity: &Twist6,
    world_from_current: &Isometry3<f64>,
    current_velocity: &Twist6,
) -> Twist6 {
    gains.damping * (goal_velocity - current_velocity)
        + gains.stiffness * pose_error(world_from_current, world_from_goal)
}

/// Wrench limits: norms of the force (N) and torque (N·m) parts.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WrenchLimits {
    /// Largest force norm (N).
    pub max_force_n: f64,
    /// Largest torque norm (N·m).
    pub max_torque_nm: f64,
}

impl WrenchLimits {
    /// Both limits must be finite and positive: a NaN limit would disable saturation (every
    /// comparison with it is false), a zero one would forbid any command.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("max_force_n", self.max_force_n),
            ("max_torque_nm", self.max_torque_nm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "wrench limit {name} must be finite and positive, got {v}"
                ));
            }
        }
        Ok(())
    }
}

/// ‖v‖ without overflow for any finite `v` (nalgebra's `norm` squares first: above ~1e154 it
/// is infinite, and a huge but finite wrench would be scaled to zero).
fn norm_scaled(v: &nalgebra::Vector3<f64>) -> f64 {
    let m = v.amax();
    if m == 0.0 { 0.0 } else { m * (v / m).norm() }
}

/// Scales the force and the torque parts separately down to their limits, keeping directions.
/// A non-finite wrench becomes zero: no command is safer than a NaN one. A NaN limit (refused
/// by [`WrenchLimits::validate`]) saturates to zero rather than not at all.
pub fn saturate(wrench: &Twist6, limits: &WrenchLimits) -> Twist6 {
    if !wrench.iter().all(|v| v.is_finite()) {
        return Twist6::zeros();
    }
    let mut out = *wrench;
    for (start, max) in [(0, limits.max_force_n), (3, limits.max_torque_nm)] {
        let n = norm_scaled(&out.fixed_rows::<3>(start).into_owned());
        let max = if max.is_nan() { 0.0 } else { max.max(0.0) };
        if n > max {
            let scale = max / n;
            out.fixed_rows_mut::<3>(start).scale_mut(scale);
        }
    }
    out
}

/// `F = α F_h + (1 − α) F_a` (paper eq. 1), saturated. At α = 1 (or a non-finite α, treated as 1)
/// the autonomy term is not used at all, so a missing or NaN virtual fixture cannot reach the
/// robot during teleoperation. A non-finite F_a is dropped and F_h kept (the control loop also
/// switches guidance off for it, `Reason::FixtureInvalid`); a finite F_a so large that the sum
/// overflows is saturated first, so the command keeps its direction instead of vanishing.
pub fn blend_wrench(
    alpha: f64,
    human: &Twist6,
    autonomy: &Twist6,
    limits: &WrenchLimits,
) -> Twist6 {
    if !(alpha.is_finite() && alpha < 1.0 && autonomy.iter().all(|v| v.is_finite())) {
        return saturate(human, limits);
    }
    let sum = human * alpha + autonomy * (1.0 - alpha);
    if sum.iter().all(|v| v.is_finite()) {
        saturate(&sum, limits)
    } else {
        saturate(
            &(human * alpha + saturate(autonomy, limits) * (1.0 - alpha)),
            limits,
        )
    }
}
