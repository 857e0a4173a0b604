//! [`RobotSim`] and [`SensorSim`]: the simulated aerial manipulator (what `spirit sim` runs).

use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, Vector3};

use super::failure::{FailureKind, FailureSchedule, add_noise};
use crate::authority::Twist6;
use crate::cloud::PointCloud;
use crate::sim::{
    EndEffector, EndEffectorParams, FloatingBase, FloatingBaseParams, RobotSnapshot, TaskSequence,
    TaskTolerances,
};
use crate::task_mode::TaskMode;
use crate::twin::{Bvh, DepthCamera, DigitalTwin, TwinError, look_at};

/// Parameters of the simulated robot.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotParams {
    /// The floating base.
    pub base: FloatingBaseParams,
    /// The arm's tool.
    pub end_effector: EndEffectorParams,
    /// Task success criteria.
    pub tolerances: TaskTolerances,
    /// A wrench command older than this (ns) is ignored and the tool only feels its damping:
    /// the robot's own watchdog against a dead authority node.
    pub command_timeout_ns: i64,
}

impl Default for RobotParams {
    fn default() -> Self {
        Self {
            base: FloatingBaseParams {
                disturbance_n: 6.0,
                ..FloatingBaseParams::default()
            },
            end_effector: EndEffectorParams::default(),
            tolerances: TaskTolerances::default(),
            command_timeout_ns: 50_000_000,
        }
    }
}

/// Where the tool starts: 0.35 m above the cage's handle, pointing down.
pub fn start_pose() -> Isometry3<f64> {
    let handle = crate::sim::cage_handle_pose(crate::twin::mockup::CAGE_X_M);
    Isometry3::from_parts(
        Translation3::from(handle.translation.vector + Vector3::new(0.2, 0.15, 0.35)),
        handle.rotation,
    )
}

/// The camera pose of each mode's key view, `world_from_sensor` with the base at its hover point.
pub fn key_views(twin: &DigitalTwin) -> Result<[Isometry3<f64>; 4], TwinError> {
    let mut out = [Isometry3::identity(); 4];
    for m in TaskMode::ALL {
        let p = twin.partition(m);
        out[m.index()] = look_at(&p.key_eye, &p.key_target).ok_or(TwinError::InvalidParameter {
            name: "key view",
            value: 0.0,
            reason: "eye and target coincide",
        })?;
    }
    Ok(out)
}

/// The robot: a floating base carrying the arm and its depth camera, the task state machine, and
/// the last wrench command. Stepped at the control rate by its owner.
#[derive(Debug, Clone)]
pub struct RobotSim {
    params: RobotParams,
    base: FloatingBase,
    tool: EndEffector,
    task: TaskSequence,
    /// Results of earlier cycles (see [`RobotSim::restart_tasks`]).
    past_results: Vec<crate::sim::TaskResult>,
    command: Option<(i64, Twist6)>,
    key_views: [Isometry3<f64>; 4],
    last_mode: TaskMode,
    now_ns: i64,
}

impl RobotSim {
    /// At rest at [`start_pose`] at `now_ns`, the first task active.
    pub fn new(params: RobotParams, twin: &DigitalTwin, now_ns: i64) -> Result<Self, TwinError> {
        let task = TaskSequence::new(params.tolerances, now_ns);
        let last_mode = task.mode().unwrap_or(TaskMode::PickCage);
        Ok(Self {
            base: FloatingBase::new(params.base),
            tool: EndEffector::new(params.end_effector, start_pose()),
            task,
            past_results: Vec::new(),
            command: None,
            key_views: key_views(twin)?,
            last_mode,
            now_ns,
            params,
        })
    }

    /// Takes a wrench command (world axes, `[F; τ]`) received at `received_ns`.
    pub fn command(&mut self, received_ns: i64, wrench: Twist6) {
        self.command = Some((received_ns, wrench));
    }

    /// The wrench the robot applies now: the last command unless it timed out.
    pub fn applied_wrench(&self) -> Twist6 {
        match self.command {
            Some((t, w)) if self.now_ns - t <= self.params.command_timeout_ns => w,
            _ => Twist6::zeros(),
        }
    }

    /// Advances physics and the task to `now_ns` by `dt_secs`.
    pub fn step(&mut self, now_ns: i64, dt_secs: f64) {
        self.now_ns = now_ns;
        let wrench = self.applied_wrench();
        let reaction = -wrench.fixed_rows::<3>(0).into_owned();
        self.base.step(&reaction, dt_secs);
        self.tool.step(&wrench, &self.base.velocity_m_s, dt_secs);
        self.task.update(&self.tool.world_from_tool, now_ns);
        if let Some(m) = self.task.mode() {
            self.last_mode = m;
        }
    }

    /// The camera: the active mode's key view, carried by the swaying base.
    pub fn world_from_sensor(&self) -> Isometry3<f64> {
        Translation3::from(self.base.offset_m) * self.key_views[self.last_mode.index()]
    }

    /// The task state machine.
    pub fn task(&self) -> &TaskSequence {
        &self.task
    }

    /// Starts the four tasks again from the scenario's initial state (cage back on the first
    /// pipe, valve closed) wherever the tool is: long runs repeat the sequence.
    pub fn restart_tasks(&mut self, now_ns: i64) {
        self.past_results.extend_from_slice(self.task.results());
        self.task = TaskSequence::new(self.params.tolerances, now_ns);
    }

    /// Every task result of every cycle so far, in order.
    pub fn all_results(&self) -> Vec<crate::sim::TaskResult> {
        let mut all = self.past_results.clone();
        all.extend_from_slice(self.task.results());
        all
    }

    /// The state to publish.
    pub fn snapshot(&self) -> RobotSnapshot {
        RobotSnapshot {
            stamp_ns: self.now_ns,
            world_from_tool: self.tool.world_from_tool,
            twist: self.tool.twist,
            base_offset_m: self.base.offset_m,
            mode: self.task.mode(),
            valve_angle_rad: self.task.valve_angle_rad,
            holding: self.task.holding(),
            world_from_sensor: self.world_from_sensor(),
            task_goal: self.task.tool_goal(),
        }
    }
}

/// The depth sensor: ray-casts the twin from the robot's camera, with failures injected.
#[derive(Clone)]
pub struct SensorSim {
    camera: DepthCamera,
    bvh: Arc<Bvh>,
    schedule: Arc<FailureSchedule>,
    start_ns: i64,
    seed: u64,
    frames: u64,
}

impl SensorSim {
    /// The camera model (intrinsics, depth range).
    pub fn camera(&self) -> &DepthCamera {
        &self.camera
    }

    /// A sensor over `bvh` for a scenario that started at `start_ns`.
    pub fn new(
        camera: DepthCamera,
        bvh: Arc<Bvh>,
        schedule: Arc<FailureSchedule>,
        start_ns: i64,
        seed: u64,
    ) -> Self {
        Self {
            camera,
            bvh,
            schedule,
            start_ns,
            seed,
            frames: 0,
        }
    }

    /// One frame at `now_ns` from `world_from_sensor` (sensor frame, stamped), or `None` while a
    /// dead-sensor failure is active.
    pub fn capture(
        &mut self,
        now_ns: i64,
        world_from_sensor: &Isometry3<f64>,
    ) -> Result<Option<PointCloud>, TwinError> {
        self.frames += 1;
        let frame_seed = crate::seed::for_frame(self.seed, self.frames);
        let failure = self.schedule.active(now_ns - self.start_ns).map(|w| w.kind);
        if failure == Some(FailureKind::DeadSensor) {
            return Ok(None);
        }
        let clean = self
            .camera
            .capture(&self.bvh, world_from_sensor, frame_seed)?
            .with_stamp_ns(now_ns);
        Ok(Some(if failure == Some(FailureKind::NoiseBurst) {
            add_noise(&clean, &self.schedule.noise, frame_seed ^ 0x5A5A)
        } else {
            clean
        }))
    }
}
