//! [`RobotSnapshot`], [`HapticSnapshot`]: what the robot and the haptic device report each tick,
//! in domain types (the wire forms are `spirit.v1.RobotState` and `spirit.v1.HapticState`).

use nalgebra::{Isometry3, Vector3};

use crate::authority::Twist6;
use crate::task_mode::TaskMode;

/// The robot's state at one instant (world frame).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSnapshot {
    /// Time of the state (ns since the epoch).
    pub stamp_ns: i64,
    /// `world_from_tool`.
    pub world_from_tool: Isometry3<f64>,
    /// Tool twist `[v (m/s); ω (rad/s)]`, world axes.
    pub twist: Twist6,
    /// Floating base offset from its hover point (m).
    pub base_offset_m: Vector3<f64>,
    /// Active task, `None` once the scenario is complete.
    pub mode: Option<TaskMode>,
    /// Handwheel angle (rad).
    pub valve_angle_rad: f64,
    /// Whether the gripper holds something.
    pub holding: bool,
    /// `world_from_sensor`: the depth camera, from the robot's kinematics.
    pub world_from_sensor: Isometry3<f64>,
    /// Simulator only: the tool pose that completes the active task (the scripted operator's aim).
    pub task_goal: Option<Isometry3<f64>>,
}

/// Height of the floating base's hover point above the world origin (m), for display: the
/// simulator models the base's sway about the hover point, not where the cable holds it.
pub const BASE_HOVER_HEIGHT_M: f64 = 3.0;

impl RobotSnapshot {
    /// Where viewers draw the floating base: above the tool's column at the hover height, moved
    /// by the base's offset (world, m).
    pub fn base_in_world(&self) -> nalgebra::Point3<f64> {
        let t = self.world_from_tool.translation.vector;
        nalgebra::Point3::new(
            self.base_offset_m.x + t.x,
            self.base_offset_m.y + t.y,
            BASE_HOVER_HEIGHT_M + self.base_offset_m.z,
        )
    }
}

/// The haptic device at one instant: where the operator commands the tool (`s_h`, paper eq. 2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HapticSnapshot {
    /// Time (ns since the epoch).
    pub stamp_ns: i64,
    /// `world_from_hand`.
    pub world_from_hand: Isometry3<f64>,
    /// Hand twist `[v; ω]`, world axes.
    pub twist: Twist6,
}
