//! [`Perceived`]: where perception puts the mode's partition and the virtual fixture's target,
//! as every viewer draws them — one definition, so the console and the XR bridge cannot place
//! them differently (they did: the bridge moved the target with the camera pose of the
//! estimate's capture, the console with the latest, as the authority node does).

use nalgebra::Isometry3;

use super::SensorPoseHistory;
use crate::sim::{RobotSnapshot, TaskTolerances, fixture_target};
use crate::task_mode::TaskMode;

/// The perceived partition and fixture target of one estimate, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Perceived {
    /// `world_from_partition = world_from_sensor(t_e) · partition_from_sensor⁻¹`, with the
    /// camera pose of the robot state nearest the estimate's stamp `t_e` (its cloud's capture).
    pub world_from_partition: Isometry3<f64>,
    /// `s_a`, exactly as the authority node applies it ([`fixture_target`] on the latest robot
    /// state: the camera pose of the tick, not of the capture).
    pub fixture_target: Isometry3<f64>,
}

impl Perceived {
    /// Of an estimate `partition_from_sensor` for `mode` stamped `estimate_stamp_ns`, over
    /// the twin's true partition poses `world_from_partition` (to find each mode's goal).
    /// `None` until a robot state is known.
    pub fn of(
        world_from_partition: &[Isometry3<f64>; 4],
        tolerances: &TaskTolerances,
        partition_from_sensor: &Isometry3<f64>,
        mode: TaskMode,
        estimate_stamp_ns: i64,
        history: &SensorPoseHistory,
        latest_robot: &RobotSnapshot,
    ) -> Option<Self> {
        let world_from_sensor = history.world_from_sensor_at(estimate_stamp_ns)?;
        Some(Self {
            world_from_partition: world_from_sensor * partition_from_sensor.inverse(),
            fixture_target: fixture_target(
                world_from_partition,
                partition_from_sensor,
                latest_robot,
                mode,
                tolerances,
            ),
        })
    }
}
