//! [`FloatingBase`]: the cable-suspended platform as a damped 3-D spring.

use nalgebra::Vector3;

/// Sway dynamics `m ẍ = −k x − c ẋ − F_arm + F_dist`, per axis, about the hover point.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FloatingBaseParams {
    /// Platform mass (kg).
    pub mass_kg: f64,
    /// Cable/propeller stiffness toward the hover point (N/m).
    pub stiffness_n_per_m: f64,
    /// Damping (N·s/m).
    pub damping_n_s_per_m: f64,
    /// Amplitude of the sinusoidal disturbance force (N); 0 for none.
    pub disturbance_n: f64,
    /// Its frequency (Hz).
    pub disturbance_hz: f64,
}

impl Default for FloatingBaseParams {
    /// A 60 kg platform swaying at ≈ 0.5 Hz with damping ratio ≈ 0.1.
    fn default() -> Self {
        let mass = 60.0;
        let omega = std::f64::consts::TAU * 0.5;
        Self {
            mass_kg: mass,
            stiffness_n_per_m: mass * omega * omega,
            damping_n_s_per_m: 2.0 * 0.1 * mass * omega,
            disturbance_n: 0.0,
            disturbance_hz: 0.3,
        }
    }
}

/// The platform's offset from its hover point (m, world axes) and velocity (m/s).
#[derive(Debug, Clone, PartialEq)]
pub struct FloatingBase {
    params: FloatingBaseParams,
    /// Offset from the hover point (m).
    pub offset_m: Vector3<f64>,
    /// Velocity (m/s).
    pub velocity_m_s: Vector3<f64>,
    time_secs: f64,
}

impl FloatingBase {
    /// At rest at the hover point.
    pub fn new(params: FloatingBaseParams) -> Self {
        Self {
            params,
            offset_m: Vector3::zeros(),
            velocity_m_s: Vector3::zeros(),
            time_secs: 0.0,
        }
    }

    /// Advances by `dt_secs` under the arm's force on the platform `arm_force_n` (the reaction
    /// of the end-effector wrench), semi-implicit Euler. Non-finite forces are treated as zero.
    pub fn step(&mut self, arm_force_n: &Vector3<f64>, dt_secs: f64) {
        let p = &self.params;
        let arm = if arm_force_n.iter().all(|v| v.is_finite()) {
            *arm_force_n
        } else {
            Vector3::zeros()
        };
        let dist =
            p.disturbance_n * (std::f64::consts::TAU * p.disturbance_hz * self.time_secs).sin();
        let force = -self.offset_m * p.stiffness_n_per_m - self.velocity_m_s * p.damping_n_s_per_m
            + arm
            + Vector3::new(dist, 0.5 * dist, 0.0);
        self.velocity_m_s += force / p.mass_kg * dt_secs;
        self.offset_m += self.velocity_m_s * dt_secs;
        self.time_secs += dt_secs;
    }
}
