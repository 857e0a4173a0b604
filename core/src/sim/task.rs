//! [`TaskSequence`]: the demonstration scenario's four tasks with their goals and success
//! criteria (paper §III: pick the crawler cage, place it on the far pipe, grasp the valve's
//! handwheel, turn it by 90°).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::RobotSnapshot;
use crate::lie::{rotation_angle_between, translation_between};
use crate::task_mode::TaskMode;
use crate::twin::mockup::{CAGE_PLACE_X_M, CAGE_X_M, HANDWHEEL_Z_M, PIPES, VALVE_X_M};

/// Success tolerances.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TaskTolerances {
    /// Grasp: tool within this distance of the grasp pose (m)…
    pub position_m: f64,
    /// … and this angle (rad) …
    pub angle_rad: f64,
    /// … for this long (ns) before the gripper closes.
    pub dwell_ns: i64,
    /// How far the valve must turn (rad).
    pub valve_turn_rad: f64,
}

impl Default for TaskTolerances {
    fn default() -> Self {
        Self {
            position_m: 0.02,
            angle_rad: 5f64.to_radians(),
            dwell_ns: 300_000_000,
            valve_turn_rad: std::f64::consts::FRAC_PI_2,
        }
    }
}

/// One task's outcome.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TaskResult {
    /// The task.
    pub mode: TaskMode,
    /// When it started and, if it succeeded, when (ns).
    pub started_ns: i64,
    /// Completion time (ns), `None` while running or if never completed.
    pub completed_ns: Option<i64>,
}

/// The scenario's state: which task is active, what is grasped, the valve's angle.
#[derive(Debug, Clone)]
pub struct TaskSequence {
    tolerances: TaskTolerances,
    order: [TaskMode; 4],
    active: usize,
    results: Vec<TaskResult>,
    within_since: Option<i64>,
    /// `world_from_cage` of the crawler cage (its handle's grasp frame).
    pub world_from_cage: Isometry3<f64>,
    /// `tool_from_cage` while the cage is held.
    held_cage: Option<Isometry3<f64>>,
    /// Handwheel rotation from its initial position (rad, about +z).
    pub valve_angle_rad: f64,
    valve_grasp_angle: Option<f64>,
}

/// The tool points down (its z axis along −z world) to grasp from above.
fn tool_down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

/// Grasp frame of the cage's top handle when the cage sits on a pipe at `x`.
pub fn cage_handle_pose(x: f64) -> Isometry3<f64> {
    let z_handle = PIPES[0].2 + 0.36 + 0.12;
    Isometry3::from_parts(Translation3::new(x, 0.0, z_handle), tool_down())
}

/// Grasp frame on the handwheel's knob at wheel angle `angle` (rad about +z).
pub fn valve_knob_pose(angle: f64) -> Isometry3<f64> {
    let r = 0.18;
    let about_stem = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle);
    Isometry3::from_parts(
        Translation3::new(
            VALVE_X_M + r * angle.cos(),
            r * angle.sin(),
            HANDWHEEL_Z_M + 0.1,
        ),
        about_stem * tool_down(),
    )
}

/// The goal of `mode` as the twin defines it (world frame), with the handwheel at
/// `valve_angle_rad`: what a virtual fixture is built from once perception has located the
/// partition. Placing ignores how the cage sits in the gripper (a grasp offset below the 2 cm
/// grasp tolerance).
pub fn twin_goal(
    mode: TaskMode,
    valve_angle_rad: f64,
    tolerances: &TaskTolerances,
) -> Isometry3<f64> {
    match mode {
        TaskMode::PickCage => cage_handle_pose(CAGE_X_M),
        TaskMode::PlaceCage => cage_handle_pose(CAGE_PLACE_X_M),
        TaskMode::GraspValve => valve_knob_pose(valve_angle_rad),
        TaskMode::TurnValve => valve_knob_pose(tolerances.valve_turn_rad),
    }
}

/// The virtual fixture's target in the world: the twin's goal for `mode`, moved by where
/// perception says the partition is relative to the camera,
/// `s_a = world_from_sensor · (partition_from_sensor)⁻¹ · partition_from_goal`.
/// The authority node steers toward it; the console and the XR bridge draw the same pose.
pub fn fixture_target(
    world_from_partition: &[Isometry3<f64>; 4],
    partition_from_sensor: &Isometry3<f64>,
    robot: &RobotSnapshot,
    mode: TaskMode,
    tolerances: &TaskTolerances,
) -> Isometry3<f64> {
    let goal = twin_goal(mode, robot.valve_angle_rad, tolerances);
    let partition_from_goal = world_from_partition[mode.index()].inverse() * goal;
    robot.world_from_sensor * partition_from_sensor.inverse() * partition_from_goal
}

impl TaskSequence {
    /// The scenario at its start, at time `now_ns`: the cage on the first pipe, valve open.
    pub fn new(tolerances: TaskTolerances, now_ns: i64) -> Self {
        let order = [
            TaskMode::PickCage,
            TaskMode::PlaceCage,
            TaskMode::GraspValve,
            TaskMode::TurnValve,
        ];
        Self {
            tolerances,
            order,
            active: 0,
            results: vec![TaskResult {
                mode: order[0],
                started_ns: now_ns,
                completed_ns: None,
            }],
            within_since: None,
            world_from_cage: cage_handle_pose(CAGE_X_M),
            held_cage: None,
            valve_angle_rad: 0.0,
            valve_grasp_angle: None,
        }
    }

    /// The active task, `None` once the scenario is complete.
    pub fn mode(&self) -> Option<TaskMode> {
        self.order.get(self.active).copied()
    }

    /// Results so far, in task order.
    pub fn results(&self) -> &[TaskResult] {
        &self.results
    }

    /// The tool pose the active task wants (the virtual fixture's target in the world frame).
    pub fn goal(&self) -> Option<Isometry3<f64>> {
        Some(match self.mode()? {
            TaskMode::PickCage => self.world_from_cage,
            TaskMode::PlaceCage => cage_handle_pose(CAGE_PLACE_X_M),
            TaskMode::GraspValve => valve_knob_pose(self.valve_angle_rad),
            TaskMode::TurnValve => valve_knob_pose(self.tolerances.valve_turn_rad),
        })
    }

    /// The tool pose that completes the active task: the goal itself, or while placing, the tool
    /// pose that puts the held cage on its goal.
    pub fn tool_goal(&self) -> Option<Isometry3<f64>> {
        let goal = self.goal()?;
        Some(match (self.mode()?, self.held_cage) {
            (TaskMode::PlaceCage, Some(tool_from_cage)) => goal * tool_from_cage.inverse(),
            _ => goal,
        })
    }

    /// The tolerances.
    pub fn tolerances(&self) -> &TaskTolerances {
        &self.tolerances
    }

    /// Whether every task is done.
    pub fn is_complete(&self) -> bool {
        self.mode().is_none()
    }

    /// Whether the gripper holds something.
    pub fn holding(&self) -> bool {
        self.held_cage.is_some() || self.valve_grasp_angle.is_some()
    }

    /// Advances the scenario with the tool at `world_from_tool` at `now_ns`.
    pub fn update(&mut self, world_from_tool: &Isometry3<f64>, now_ns: i64) {
        let Some(mode) = self.mode() else { return };
        let tol = self.tolerances;
        if let Some(tool_from_cage) = self.held_cage {
            self.world_from_cage = world_from_tool * tool_from_cage;
        }
        if let Some(at_grasp) = self.valve_grasp_angle {
            // The wheel follows the tool around the stem while the knob is held.
            let rel = world_from_tool.translation.vector - Vector3::new(VALVE_X_M, 0.0, 0.0);
            let tool_angle = rel.y.atan2(rel.x);
            self.valve_angle_rad = at_grasp + wrap(tool_angle - at_grasp);
        }
        let Some(goal) = self.goal() else { return };
        let subject = if mode == TaskMode::PlaceCage {
            self.world_from_cage
        } else {
            *world_from_tool
        };
        let within = translation_between(&subject, &goal) < tol.position_m
            && rotation_angle_between(&subject, &goal) < tol.angle_rad;
        let done = match mode {
            TaskMode::TurnValve => self.valve_angle_rad >= tol.valve_turn_rad - 1e-9,
            _ => {
                if within {
                    let since = *self.within_since.get_or_insert(now_ns);
                    now_ns - since >= tol.dwell_ns
                } else {
                    self.within_since = None;
                    false
                }
            }
        };
        if !done {
            return;
        }
        match mode {
            TaskMode::PickCage => {
                self.held_cage = Some(world_from_tool.inverse() * self.world_from_cage);
            }
            TaskMode::PlaceCage => {
                self.held_cage = None;
                self.world_from_cage = cage_handle_pose(CAGE_PLACE_X_M);
            }
            TaskMode::GraspValve => self.valve_grasp_angle = Some(self.valve_angle_rad),
            TaskMode::TurnValve => self.valve_grasp_angle = None,
        }
        if let Some(r) = self.results.last_mut() {
            r.completed_ns = Some(now_ns);
        }
        self.within_since = None;
        self.active += 1;
        if let Some(next) = self.mode() {
            self.results.push(TaskResult {
                mode: next,
                started_ns: now_ns,
                completed_ns: None,
            });
        }
    }
}

/// Wraps an angle into (−π, π].
fn wrap(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + std::f64::consts::TAU
    } else {
        w
    }
}
