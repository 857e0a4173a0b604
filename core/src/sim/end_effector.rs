//! [`EndEffector`]: the arm's tool frame as a rigid body under the commanded wrench.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::authority::Twist6;
use crate::lie::so3_exp;

/// Apparent inertia and joint friction of the arm at the tool (a Cartesian impedance
/// controller's closed loop, reduced to mass-damper).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EndEffectorParams {
    /// Apparent mass (kg).
    pub mass_kg: f64,
    /// Apparent rotational inertia (kg·m², isotropic).
    pub inertia_kg_m2: f64,
    /// Linear damping (N·s/m).
    pub damping_n_s_per_m: f64,
    /// Angular damping (N·m·s/rad).
    pub damping_nm_s_per_rad: f64,
}

impl Default for EndEffectorParams {
    fn default() -> Self {
        Self {
            mass_kg: 3.0,
            inertia_kg_m2: 0.05,
            damping_n_s_per_m: 10.0,
            damping_nm_s_per_rad: 0.5,
        }
    }
}

/// Tool pose and twist in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct EndEffector {
    params: EndEffectorParams,
    /// `world_from_tool`.
    pub world_from_tool: Isometry3<f64>,
    /// `[v (m/s); ω (rad/s)]`, world axes.
    pub twist: Twist6,
}

impl EndEffector {
    /// At rest at `world_from_tool`.
    pub fn new(params: EndEffectorParams, world_from_tool: Isometry3<f64>) -> Self {
        Self {
            params,
            world_from_tool,
            twist: Twist6::zeros(),
        }
    }

    /// Advances by `dt_secs` under `wrench` (world axes, `[F; τ]`) plus the platform's motion
    /// `base_velocity_m_s`, which carries the arm along. Semi-implicit Euler; the rotation is
    /// integrated on SO(3) (`R ← exp(ω dt) R`). A non-finite wrench is treated as zero.
    pub fn step(&mut self, wrench: &Twist6, base_velocity_m_s: &Vector3<f64>, dt_secs: f64) {
        let p = &self.params;
        let w = if wrench.iter().all(|v| v.is_finite()) {
            *wrench
        } else {
            Twist6::zeros()
        };
        let v = self.twist.fixed_rows::<3>(0).into_owned();
        let omega = self.twist.fixed_rows::<3>(3).into_owned();
        let force = w.fixed_rows::<3>(0).into_owned() - v * p.damping_n_s_per_m;
        let torque = w.fixed_rows::<3>(3).into_owned() - omega * p.damping_nm_s_per_rad;
        let v = v + force / p.mass_kg * dt_secs;
        let omega = omega + torque / p.inertia_kg_m2 * dt_secs;
        self.twist = Twist6::new(v.x, v.y, v.z, omega.x, omega.y, omega.z);
        let dr = UnitQuaternion::from_rotation_matrix(&so3_exp(&(omega * dt_secs)));
        let mut rotation = dr * self.world_from_tool.rotation;
        rotation.renormalize();
        let translation =
            self.world_from_tool.translation.vector + (v + base_velocity_m_s) * dt_secs;
        self.world_from_tool = Isometry3::from_parts(Translation3::from(translation), rotation);
    }
}
