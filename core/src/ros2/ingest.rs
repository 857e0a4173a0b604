//! What a ROS 2 robot tells spirit (issue #17, "In"): the config that maps its topics and frames
//! to spirit's roles ([`SubscribeTopics`], the `[subscribe]` table of `spirit ros2 --config`)
//! and the pure assembly of its messages into what spirit's nodes read ([`RosIngest`]):
//!
//! - `sensor_msgs/PointCloud2` → `sensor/points`: the cloud in the configured sensor frame
//!   (moved there through TF at the cloud's stamp when it comes in another frame), refused when
//!   its frame has no transform to the world at that stamp — perception then sees no cloud and the
//!   authority no estimate (α = 1), never a guess;
//! - `tf2_msgs/TFMessage` (`/tf`, `/tf_static`) + the task mode (`std_msgs/String` or a fixed
//!   parameter) + the valve's joint (`sensor_msgs/JointState`) → `robot/state`: `world_from_tool`
//!   and `world_from_sensor` resolved at the newest stamp of the tool's chain, the tool's twist by
//!   finite differences of consecutive poses (TF carries no velocities);
//! - `geometry_msgs/PoseStamped` from the haptic device → `haptic/state` (twist likewise);
//! - the pedal from `sensor_msgs/Joy` (a configured button) or `std_msgs/Bool` → `cmd/pedal`,
//!   debounced by the authority's own [`Pedal`].
//!
//! Every refusal is a [`IngestError`] naming the topic's message and what was wrong; the runner
//! counts them by cause.

use nalgebra::{Isometry3, Vector3};

use super::key::{NameError, check_name};
use super::msgs::{
    CloudCounts, JointState, PoseStamped, RosMsgError, decode_bool, decode_joy_buttons,
    decode_point_cloud2, decode_string, decode_tf_message,
};
use super::tf::{TfBuffer, TfError};
use crate::authority::{Pedal, PedalConfig, PedalRequest, Twist6};
use crate::cloud::PointCloud;
use crate::sim::{HapticSnapshot, RobotSnapshot};
use crate::task_mode::TaskMode;

/// How the pedal arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PedalType {
    /// `sensor_msgs/Joy`: pressed while `pedal_button` reads non-zero.
    Joy,
    /// `std_msgs/Bool`: pressed while `data` is true.
    Bool,
}

/// What spirit reads from a ROS 2 robot: topics (an empty string leaves one out) and frames.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct SubscribeTopics {
    /// `sensor_msgs/PointCloud2` of the depth sensor (any layout; NaN points dropped).
    #[serde(default = "default_points")]
    pub points: String,
    /// `tf2_msgs/TFMessage`, dynamic transforms.
    #[serde(default = "default_tf")]
    pub tf: String,
    /// `tf2_msgs/TFMessage`, static transforms.
    #[serde(default = "default_tf_static")]
    pub tf_static: String,
    /// The tool (end-effector) frame: `world_from_tool` is the robot's tool pose.
    #[serde(default = "default_tool_frame")]
    pub tool_frame: String,
    /// The depth sensor's frame: clouds are expressed in it, `world_from_sensor` resolved to it.
    #[serde(default = "default_sensor_frame")]
    pub sensor_frame: String,
    /// How far beyond the samples an edge of TF is held (ms; tf2 waits, spirit holds the nearest).
    #[serde(default = "default_tf_tolerance_ms")]
    pub tf_tolerance_ms: f64,
    /// `std_msgs/String`: the task mode by name (`grasp_valve`, `turn_valve`, `pick_cage`,
    /// `place_cage`).
    #[serde(default)]
    pub mode_topic: String,
    /// The task mode when there is no `mode_topic` (a parameter); empty: none until the topic
    /// says (perception waits for a mode).
    #[serde(default)]
    pub mode: String,
    /// `sensor_msgs/JointState` carrying the valve's handwheel angle.
    #[serde(default)]
    pub joint_states: String,
    /// The joint in `joint_states` that is the valve's handwheel (rad).
    #[serde(default = "default_valve_joint")]
    pub valve_joint: String,
    /// `geometry_msgs/PoseStamped`: the haptic device's commanded tool pose (in the world frame,
    /// or a frame TF resolves to it).
    #[serde(default)]
    pub haptic_pose: String,
    /// The pedal's topic.
    #[serde(default)]
    pub pedal: String,
    /// Its type.
    #[serde(default = "default_pedal_type")]
    pub pedal_type: PedalType,
    /// For `joy`: the button that is the pedal.
    #[serde(default)]
    pub pedal_button: u32,
    /// Simulator only (`spirit demo --ros2`): `geometry_msgs/PoseStamped`, the tool pose that
    /// completes the active task, for the scripted operator.
    #[serde(default)]
    pub task_goal: String,
}

fn default_points() -> String {
    "/camera/depth/points".into()
}
fn default_tf() -> String {
    "/tf".into()
}
fn default_tf_static() -> String {
    "/tf_static".into()
}
fn default_tool_frame() -> String {
    "tool0".into()
}
fn default_sensor_frame() -> String {
    "camera_link".into()
}
fn default_tf_tolerance_ms() -> f64 {
    50.0
}
fn default_valve_joint() -> String {
    "valve".into()
}
fn default_pedal_type() -> PedalType {
    PedalType::Joy
}

impl Default for SubscribeTopics {
    fn default() -> Self {
        Self {
            points: default_points(),
            tf: default_tf(),
            tf_static: default_tf_static(),
            tool_frame: default_tool_frame(),
            sensor_frame: default_sensor_frame(),
            tf_tolerance_ms: default_tf_tolerance_ms(),
            mode_topic: String::new(),
            mode: String::new(),
            joint_states: String::new(),
            valve_joint: default_valve_joint(),
            haptic_pose: String::new(),
            pedal: String::new(),
            pedal_type: default_pedal_type(),
            pedal_button: 0,
            task_goal: String::new(),
        }
    }
}

/// Which of a robot's streams a subscription carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Inlet {
    /// The depth cloud.
    Points,
    /// `/tf`.
    Tf,
    /// `/tf_static`.
    TfStatic,
    /// The task mode.
    Mode,
    /// The joint states.
    Joints,
    /// The haptic device's pose.
    HapticPose,
    /// The pedal.
    Pedal,
    /// The simulator's task goal.
    TaskGoal,
}

impl Inlet {
    /// A short name for counters and logs.
    pub fn label(self) -> &'static str {
        match self {
            Self::Points => "points",
            Self::Tf => "tf",
            Self::TfStatic => "tf_static",
            Self::Mode => "mode",
            Self::Joints => "joint_states",
            Self::HapticPose => "haptic_pose",
            Self::Pedal => "pedal",
            Self::TaskGoal => "task_goal",
        }
    }
}

/// Parses a task mode name as `TaskMode::name` writes it.
pub fn task_mode_named(name: &str) -> Option<TaskMode> {
    TaskMode::ALL.into_iter().find(|m| m.name() == name)
}

impl SubscribeTopics {
    /// Checks every name (REP 144), the tolerance and the fixed mode.
    pub fn validate(&self) -> Result<(), NameError> {
        check_name("subscribe.tool_frame", &self.tool_frame)?;
        check_name("subscribe.sensor_frame", &self.sensor_frame)?;
        let tol = self.tf_tolerance_ms;
        if !(tol.is_finite() && (0.0..=10_000.0).contains(&tol)) {
            return Err(NameError::Invalid {
                what: "subscribe.tf_tolerance_ms (0 to 10000)",
                name: tol.to_string(),
            });
        }
        if !self.mode.is_empty() && task_mode_named(&self.mode).is_none() {
            return Err(NameError::Invalid {
                what: "subscribe.mode (grasp_valve, turn_valve, pick_cage or place_cage)",
                name: self.mode.clone(),
            });
        }
        if !self.joint_states.is_empty() && self.valve_joint.is_empty() {
            return Err(NameError::Invalid {
                what: "subscribe.valve_joint (needed with joint_states)",
                name: String::new(),
            });
        }
        for (_, topic, _) in self.inlets() {
            check_name("topic", topic)?;
        }
        Ok(())
    }

    /// The topics to subscribe: (inlet, ROS topic, type), the empty ones left out.
    pub fn inlets(&self) -> Vec<(Inlet, &str, &'static str)> {
        use super::msgs::{BOOL, JOINT_STATE, JOY, POINT_CLOUD2, POSE_STAMPED, STRING, TF_MESSAGE};
        let pedal_type = match self.pedal_type {
            PedalType::Joy => JOY,
            PedalType::Bool => BOOL,
        };
        [
            (Inlet::Points, &self.points, POINT_CLOUD2),
            (Inlet::Tf, &self.tf, TF_MESSAGE),
            (Inlet::TfStatic, &self.tf_static, TF_MESSAGE),
            (Inlet::Mode, &self.mode_topic, STRING),
            (Inlet::Joints, &self.joint_states, JOINT_STATE),
            (Inlet::HapticPose, &self.haptic_pose, POSE_STAMPED),
            (Inlet::Pedal, &self.pedal, pedal_type),
            (Inlet::TaskGoal, &self.task_goal, POSE_STAMPED),
        ]
        .into_iter()
        .filter(|(_, t, _)| !t.is_empty())
        .map(|(i, t, ty)| (i, t.as_str(), ty))
        .collect()
    }
}

/// Why a robot's message was refused (each names the message or the frames).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IngestError {
    /// The bytes are not the message.
    #[error(transparent)]
    Message(#[from] RosMsgError),
    /// A transform could not be resolved.
    #[error("{what}: {cause}")]
    Tf {
        /// What needed it.
        what: &'static str,
        /// Why not.
        cause: TfError,
    },
    /// A task mode name that is none of spirit's.
    #[error(
        "std_msgs/String task mode {0:?} is none of grasp_valve, turn_valve, pick_cage, place_cage"
    )]
    UnknownMode(String),
    /// The joint state has no valve joint.
    #[error("sensor_msgs/JointState has no joint {0:?}")]
    NoValveJoint(String),
    /// A value that is not finite.
    #[error("{0}: not finite")]
    NotFinite(&'static str),
}

impl IngestError {
    /// Whether TF may yet resolve it: a frame not heard of yet, frames not yet connected, or a
    /// stamp after everything an edge holds (the transform has not arrived yet) — not a stamp
    /// older than the history, nor a loop. A cloud refused so is worth holding briefly and
    /// retrying as TF arrives, as tf2's message filter does.
    pub fn waits_for_tf(&self) -> bool {
        match self {
            Self::Tf { cause, .. } => match cause {
                TfError::UnknownFrame(_) | TfError::NotConnected { .. } => true,
                TfError::OutOfRange {
                    stamp_ns,
                    newest_ns,
                    ..
                } => stamp_ns > newest_ns,
                TfError::Loop(_) => false,
            },
            _ => false,
        }
    }

    /// A short cause for counters (the variant, and for TF its kind).
    pub fn cause(&self) -> &'static str {
        match self {
            Self::Message(RosMsgError::Cdr { .. }) => "malformed",
            Self::Message(RosMsgError::Invalid { .. }) => "invalid",
            Self::Tf { cause, .. } => match cause {
                TfError::UnknownFrame(_) => "tf_unknown_frame",
                TfError::NotConnected { .. } => "tf_not_connected",
                TfError::OutOfRange { .. } => "tf_out_of_range",
                TfError::Loop(_) => "tf_loop",
            },
            Self::UnknownMode(_) => "unknown_mode",
            Self::NoValveJoint(_) => "no_valve_joint",
            Self::NotFinite(_) => "not_finite",
        }
    }
}

/// The twist that moved `before` to `after` in `dt_secs`, world axes: `[v; ω]` with
/// `ω = log(R_after · R_beforeᵀ) / dt` (backward difference).
fn finite_difference_twist(
    before: &Isometry3<f64>,
    after: &Isometry3<f64>,
    dt_secs: f64,
) -> Twist6 {
    let v = (after.translation.vector - before.translation.vector) / dt_secs;
    let w = (after.rotation * before.rotation.inverse()).scaled_axis() / dt_secs;
    Twist6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// Poses this far apart or more are not differenced (a gap, not a motion): the twist is zero.
const MAX_DIFFERENCE_GAP_NS: i64 = 100_000_000;

/// A pose stream differenced into twists.
#[derive(Debug, Clone, Default)]
struct Differencer {
    last: Option<(i64, Isometry3<f64>)>,
}

impl Differencer {
    fn twist(&mut self, stamp_ns: i64, pose: Isometry3<f64>) -> Twist6 {
        let twist = match self.last {
            Some((t, p)) if stamp_ns > t && stamp_ns - t < MAX_DIFFERENCE_GAP_NS => {
                finite_difference_twist(&p, &pose, (stamp_ns - t) as f64 * 1e-9)
            }
            _ => Twist6::zeros(),
        };
        self.last = Some((stamp_ns, pose));
        twist
    }
}

/// A ROS robot's messages assembled into spirit's inputs (pure: the runner feeds bytes in and
/// publishes what comes out).
#[derive(Debug, Clone)]
pub struct RosIngest {
    config: SubscribeTopics,
    world_frame: String,
    tf: TfBuffer,
    mode: Option<TaskMode>,
    valve_angle_rad: f64,
    task_goal: Option<Isometry3<f64>>,
    tool: Differencer,
    newest_robot_ns: Option<i64>,
    hand: Differencer,
    pedal: Pedal,
}

impl RosIngest {
    /// An ingest for `config` (validated), with `world_frame` as spirit's world.
    pub fn new(config: &SubscribeTopics, world_frame: &str) -> Self {
        Self {
            config: config.clone(),
            world_frame: world_frame.to_string(),
            tf: TfBuffer::new((config.tf_tolerance_ms * 1e6) as i64),
            mode: task_mode_named(&config.mode),
            valve_angle_rad: 0.0,
            task_goal: None,
            tool: Differencer::default(),
            newest_robot_ns: None,
            hand: Differencer::default(),
            pedal: Pedal::new(PedalConfig::default()),
        }
    }

    /// The TF tree as heard.
    pub fn tf(&self) -> &TfBuffer {
        &self.tf
    }

    /// The task mode now (from the topic or the parameter).
    pub fn mode(&self) -> Option<TaskMode> {
        self.mode
    }

    /// A `/tf` (`is_static` false) or `/tf_static` message: inserted, then — for a dynamic one
    /// that moved the tool's or the sensor's chain (or while the tool is unknown) and is newer
    /// than the last state — the robot's state at its newest stamp on those chains. A chain that does not resolve is refused
    /// (named), and no state is made: the authority's inputs go stale, α = 1.
    pub fn on_tf(
        &mut self,
        payload: &[u8],
        is_static: bool,
    ) -> Result<Option<RobotSnapshot>, IngestError> {
        let transforms = decode_tf_message(payload)?;
        self.tf.insert(&transforms, is_static);
        if is_static {
            // Static edges are timeless: the next dynamic message makes the state.
            return Ok(None);
        }
        let tool = self.config.tool_frame.clone();
        let mut relevant = self.tf.chain(&tool);
        relevant.extend(self.tf.chain(&self.config.sensor_frame));
        let touched = transforms
            .iter()
            .filter(|t| relevant.contains(&t.child_frame_id))
            .map(|t| t.header.stamp_ns)
            .max();
        let stamp_ns = match touched {
            Some(t) => t,
            // Nothing on the robot's chains; while the tool frame is unknown, say so.
            None if self.tf.known(&tool) => return Ok(None),
            None => transforms
                .iter()
                .map(|t| t.header.stamp_ns)
                .max()
                .unwrap_or(0),
        };
        if self.newest_robot_ns.is_some_and(|t| stamp_ns <= t) {
            return Ok(None);
        }
        self.robot_at(stamp_ns).map(Some)
    }

    fn robot_at(&mut self, stamp_ns: i64) -> Result<RobotSnapshot, IngestError> {
        let world = self.world_frame.clone();
        let world_from_tool = self
            .tf
            .lookup(&world, &self.config.tool_frame, stamp_ns)
            .map_err(|cause| IngestError::Tf {
                what: "tool pose",
                cause,
            })?;
        let world_from_sensor = self
            .tf
            .lookup(&world, &self.config.sensor_frame, stamp_ns)
            .map_err(|cause| IngestError::Tf {
                what: "sensor pose",
                cause,
            })?;
        let twist = self.tool.twist(stamp_ns, world_from_tool);
        self.newest_robot_ns = Some(stamp_ns);
        Ok(RobotSnapshot {
            stamp_ns,
            world_from_tool,
            twist,
            base_offset_m: Vector3::zeros(),
            mode: self.mode,
            valve_angle_rad: self.valve_angle_rad,
            holding: false,
            world_from_sensor,
            task_goal: self.task_goal,
        })
    }

    /// A `sensor_msgs/PointCloud2`: the cloud in the sensor frame, with the decoder's counts
    /// ([`Self::decode_cloud`] then [`Self::place_cloud`]).
    pub fn on_cloud(&mut self, payload: &[u8]) -> Result<(PointCloud, CloudCounts), IngestError> {
        let (mut cloud, counts) = Self::decode_cloud(payload)?;
        self.place_cloud(&mut cloud)?;
        Ok((cloud, counts))
    }

    /// Decodes a `sensor_msgs/PointCloud2` (its own frame and stamp).
    pub fn decode_cloud(payload: &[u8]) -> Result<(PointCloud, CloudCounts), IngestError> {
        Ok(decode_point_cloud2(payload)?)
    }

    /// Moves the decoded `cloud` into the sensor frame. Refused, the cloud untouched, when its
    /// frame does not resolve to the world at its stamp (a caller may hold it until TF arrives:
    /// [`IngestError::waits_for_tf`]).
    pub fn place_cloud(&self, cloud: &mut PointCloud) -> Result<(), IngestError> {
        let stamp = cloud.stamp_ns();
        self.tf
            .lookup(&self.world_frame, cloud.frame_id(), stamp)
            .map_err(|cause| IngestError::Tf {
                what: "cloud frame",
                cause,
            })?;
        if cloud.frame_id() == self.config.sensor_frame {
            return Ok(());
        }
        let sensor_from_cloud = self
            .tf
            .lookup(&self.config.sensor_frame, cloud.frame_id(), stamp)
            .map_err(|cause| IngestError::Tf {
                what: "cloud frame to sensor frame",
                cause,
            })?;
        let points = cloud
            .points()
            .iter()
            .map(|p| sensor_from_cloud * p)
            .collect();
        *cloud = PointCloud::new(self.config.sensor_frame.clone(), points).with_stamp_ns(stamp);
        Ok(())
    }

    /// A `std_msgs/String` task mode. A name that is none of spirit's clears the mode (doubt:
    /// perception waits, α = 1) and is refused.
    pub fn on_mode(&mut self, payload: &[u8]) -> Result<(), IngestError> {
        let name = decode_string(payload)?;
        self.mode = task_mode_named(name.trim());
        match self.mode {
            Some(_) => Ok(()),
            None => Err(IngestError::UnknownMode(name)),
        }
    }

    /// A `sensor_msgs/JointState`: the valve's angle, if it names the valve joint.
    pub fn on_joints(&mut self, payload: &[u8]) -> Result<(), IngestError> {
        let joints = JointState::decode(payload)?;
        let Some((_, angle)) = joints
            .positions
            .iter()
            .find(|(name, _)| *name == self.config.valve_joint)
        else {
            return Err(IngestError::NoValveJoint(self.config.valve_joint.clone()));
        };
        if !angle.is_finite() {
            return Err(IngestError::NotFinite(
                "sensor_msgs/JointState valve position",
            ));
        }
        self.valve_angle_rad = *angle;
        Ok(())
    }

    /// The simulator's task goal (`geometry_msgs/PoseStamped` in the world frame).
    pub fn on_task_goal(&mut self, payload: &[u8]) -> Result<(), IngestError> {
        let goal = PoseStamped::decode(payload)?;
        self.task_goal = Some(self.in_world(&goal, "task goal frame")?);
        Ok(())
    }

    fn in_world(&self, p: &PoseStamped, what: &'static str) -> Result<Isometry3<f64>, IngestError> {
        if p.header.frame_id == self.world_frame || p.header.frame_id.is_empty() {
            return Ok(p.pose);
        }
        let world_from_frame = self
            .tf
            .lookup(&self.world_frame, &p.header.frame_id, p.header.stamp_ns)
            .map_err(|cause| IngestError::Tf { what, cause })?;
        Ok(world_from_frame * p.pose)
    }

    /// The haptic device's `geometry_msgs/PoseStamped`: the operator's command `s_h`.
    pub fn on_haptic_pose(&mut self, payload: &[u8]) -> Result<HapticSnapshot, IngestError> {
        let p = PoseStamped::decode(payload)?;
        let world_from_hand = self.in_world(&p, "haptic pose frame")?;
        let twist = self.hand.twist(p.header.stamp_ns, world_from_hand);
        Ok(HapticSnapshot {
            stamp_ns: p.header.stamp_ns,
            world_from_hand,
            twist,
        })
    }

    /// A pedal message received at `received_ns` (Joy's button or Bool's data), debounced.
    pub fn on_pedal(&mut self, payload: &[u8], received_ns: i64) -> Result<(), IngestError> {
        let pressed = match self.config.pedal_type {
            PedalType::Bool => decode_bool(payload)?,
            PedalType::Joy => {
                let (_, buttons) = decode_joy_buttons(payload)?;
                // A Joy without the configured button says nothing about it: released.
                buttons
                    .get(self.config.pedal_button as usize)
                    .is_some_and(|b| *b != 0)
            }
        };
        self.pedal.sample(pressed, received_ns);
        Ok(())
    }

    /// The pedal's request and debounced level at `now_ns` (time passing accepts a held level).
    pub fn pedal(&mut self, now_ns: i64) -> (PedalRequest, bool) {
        self.pedal.advance(now_ns);
        (self.pedal.request(), self.pedal.is_pressed())
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Translation3, UnitQuaternion};

    use super::*;
    use crate::ros2::msgs::{
        Header, TransformStamped, encode_bool, encode_joy_buttons, encode_point_cloud2,
        encode_string, encode_tf_message,
    };

    fn tf(parent: &str, child: &str, stamp_ns: i64, pose: Isometry3<f64>) -> TransformStamped {
        TransformStamped {
            header: Header {
                stamp_ns,
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            parent_from_child: pose,
        }
    }

    fn config() -> SubscribeTopics {
        SubscribeTopics {
            mode_topic: "/task_mode".into(),
            joint_states: "/joint_states".into(),
            pedal: "/pedal".into(),
            ..SubscribeTopics::default()
        }
    }

    const MS: i64 = 1_000_000;
    const T0: i64 = 1_700_000_000_000_000_000;

    /// world → base_link (moving along x at 0.1 m/s, turning about z at 0.2 rad/s) → tool0,
    /// camera_link static on base_link.
    fn world_from_base(t_ns: i64) -> Isometry3<f64> {
        let s = (t_ns - T0) as f64 * 1e-9;
        Isometry3::from_parts(
            Translation3::new(0.1 * s, 0.0, 3.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.2 * s),
        )
    }

    fn base_from_tool() -> Isometry3<f64> {
        Isometry3::translation(0.5, 0.0, -1.0)
    }

    fn base_from_camera() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.0, 0.1, -0.2),
            UnitQuaternion::from_euler_angles(-1.2, 0.0, 0.3),
        )
    }

    fn close(a: &Isometry3<f64>, b: &Isometry3<f64>, tol: f64) -> bool {
        (a.to_homogeneous() - b.to_homogeneous()).norm() < tol
    }

    #[test]
    fn a_tf_chain_becomes_the_robot_state_with_a_finite_difference_twist() {
        let mut ingest = RosIngest::new(&config(), "world");
        let statics = encode_tf_message(&[tf("base_link", "camera_link", 0, base_from_camera())]);
        assert_eq!(
            ingest.on_tf(&statics, true).expect("static"),
            None,
            "no dynamic stamp yet"
        );
        ingest.on_mode(&encode_string("turn_valve")).expect("mode");
        let mut states = Vec::new();
        for k in 0..5 {
            let t = T0 + k * MS;
            let msg = encode_tf_message(&[
                tf("world", "base_link", t, world_from_base(t)),
                tf("base_link", "tool0", t, base_from_tool()),
            ]);
            states.extend(ingest.on_tf(&msg, false).expect("resolves"));
        }
        assert_eq!(states.len(), 5);
        let last = &states[4];
        assert_eq!(last.stamp_ns, T0 + 4 * MS);
        assert_eq!(last.mode, Some(TaskMode::TurnValve));
        assert!(close(
            &last.world_from_tool,
            &(world_from_base(last.stamp_ns) * base_from_tool()),
            1e-12
        ));
        assert!(close(
            &last.world_from_sensor,
            &(world_from_base(last.stamp_ns) * base_from_camera()),
            1e-12
        ));
        // The tool at (0.5, 0, -1) in a base turning at 0.2 rad/s about z and moving at 0.1 m/s
        // along x: v ≈ (0.1, 0, 0) + ω × r, ω = (0, 0, 0.2) — checked against the closed form
        // to the backward difference's error.
        let r = last.world_from_tool.translation.vector
            - world_from_base(last.stamp_ns).translation.vector;
        let w = Vector3::new(0.0, 0.0, 0.2);
        let v = Vector3::new(0.1, 0.0, 0.0) + w.cross(&r);
        assert!(
            (last.twist.fixed_rows::<3>(0) - v).norm() < 1e-3,
            "{:?}",
            last.twist
        );
        assert!(
            (last.twist.fixed_rows::<3>(3) - w).norm() < 1e-9,
            "{:?}",
            last.twist
        );
        assert_eq!(
            states[0].twist,
            Twist6::zeros(),
            "nothing to difference yet"
        );
        // An older message makes no state; a message about other frames neither.
        let old = encode_tf_message(&[tf("world", "base_link", T0, world_from_base(T0))]);
        assert_eq!(ingest.on_tf(&old, false).expect("ok"), None);
        let other = encode_tf_message(&[tf("map", "odom", T0 + 9 * MS, Isometry3::identity())]);
        assert_eq!(ingest.on_tf(&other, false).expect("ok"), None);
    }

    #[test]
    fn broken_chains_unknown_modes_and_frames_without_transforms_are_named_refusals() {
        let mut ingest = RosIngest::new(&config(), "world");
        // The tool hangs from a frame not connected to the world.
        let msg = encode_tf_message(&[tf("flange", "tool0", T0, Isometry3::identity())]);
        let err = ingest.on_tf(&msg, false).expect_err("not connected");
        assert_eq!(err.cause(), "tf_unknown_frame", "{err}");
        assert!(err.to_string().contains("world"), "{err}");
        let msg = encode_tf_message(&[tf("world", "flange", T0, Isometry3::identity())]);
        let err = ingest.on_tf(&msg, false).expect_err("no camera");
        assert!(err.to_string().contains("camera_link"), "{err}");
        // A cloud in a frame TF does not know: refused, not guessed.
        let header = Header {
            stamp_ns: T0,
            frame_id: "lidar".into(),
        };
        let cloud = encode_point_cloud2(&header, &[Point3::new(0.0, 0.0, 1.0)]);
        let err = ingest.on_cloud(&cloud).expect_err("no transform");
        assert_eq!(err.cause(), "tf_unknown_frame");
        assert!(err.to_string().contains("lidar"), "{err}");
        // A mode that is none of spirit's clears the mode.
        ingest.on_mode(&encode_string("grasp_valve")).expect("mode");
        let err = ingest
            .on_mode(&encode_string("open_door"))
            .expect_err("unknown");
        assert!(err.to_string().contains("open_door"), "{err}");
        assert_eq!(ingest.mode(), None);
        // Malformed bytes.
        assert_eq!(
            ingest
                .on_tf(&[0, 1, 0, 0, 9], false)
                .expect_err("cut")
                .cause(),
            "malformed"
        );
        let joints = JointState {
            header: header.clone(),
            positions: vec![("shoulder".into(), 0.1)],
        };
        assert_eq!(
            ingest
                .on_joints(&joints.encode())
                .expect_err("no valve")
                .cause(),
            "no_valve_joint"
        );
    }

    #[test]
    fn a_cloud_in_another_frame_is_moved_into_the_sensor_frame_at_its_stamp() {
        let mut ingest = RosIngest::new(&config(), "world");
        let optical = Isometry3::from_parts(
            Translation3::new(0.02, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(
                -std::f64::consts::FRAC_PI_2,
                0.0,
                -std::f64::consts::FRAC_PI_2,
            ),
        );
        ingest
            .on_tf(
                &encode_tf_message(&[
                    tf("base_link", "camera_link", 0, base_from_camera()),
                    tf("camera_link", "camera_optical", 0, optical),
                ]),
                true,
            )
            .expect("static");
        ingest
            .on_tf(
                &encode_tf_message(&[tf("world", "base_link", T0, world_from_base(T0))]),
                false,
            )
            .expect_err("no tool yet: named, and the cloud still resolves");
        let p = Point3::new(0.25, -0.5, 1.5);
        let header = Header {
            stamp_ns: T0 + 10 * MS,
            frame_id: "camera_optical".into(),
        };
        let (cloud, counts) = ingest
            .on_cloud(&encode_point_cloud2(&header, &[p]))
            .expect("resolves");
        assert_eq!(counts.points, 1);
        assert_eq!(cloud.frame_id(), "camera_link");
        assert_eq!(cloud.stamp_ns(), T0 + 10 * MS);
        let want = optical
            * Point3::new(
                f64::from(p.x as f32),
                f64::from(p.y as f32),
                f64::from(p.z as f32),
            );
        assert!((cloud.points()[0] - want).norm() < 1e-9);
        // Beyond the tolerance of the only dynamic sample: refused.
        let late = Header {
            stamp_ns: T0 + 500 * MS,
            ..header
        };
        let err = ingest
            .on_cloud(&encode_point_cloud2(&late, &[p]))
            .expect_err("out of range");
        assert_eq!(err.cause(), "tf_out_of_range");
        assert!(err.waits_for_tf(), "the transform may still come: {err}");
        let early = Header {
            stamp_ns: T0 - 500 * MS,
            ..late
        };
        let err = ingest
            .on_cloud(&encode_point_cloud2(&early, &[p]))
            .expect_err("out of range");
        assert!(!err.waits_for_tf(), "older than what TF holds: never");
    }

    #[test]
    fn the_pedal_is_debounced_from_joy_or_bool() {
        let mut joy = RosIngest::new(
            &SubscribeTopics {
                pedal_button: 2,
                ..config()
            },
            "world",
        );
        let header = Header {
            stamp_ns: T0,
            frame_id: String::new(),
        };
        joy.on_pedal(&encode_joy_buttons(&header, &[0, 0, 1]), T0)
            .expect("joy");
        assert_eq!(
            joy.pedal(T0 + MS).0,
            PedalRequest::None,
            "not yet debounced"
        );
        assert_eq!(joy.pedal(T0 + 30 * MS), (PedalRequest::ForceTeleop, true));
        joy.on_pedal(&encode_joy_buttons(&header, &[1]), T0 + 40 * MS)
            .expect("no button 2: released");
        assert_eq!(joy.pedal(T0 + 80 * MS), (PedalRequest::None, false));
        let mut b = RosIngest::new(
            &SubscribeTopics {
                pedal_type: PedalType::Bool,
                ..config()
            },
            "world",
        );
        b.on_pedal(&encode_bool(true), T0).expect("bool");
        assert_eq!(b.pedal(T0 + 30 * MS).0, PedalRequest::ForceTeleop);
        assert_eq!(
            b.on_pedal(&[0, 1, 0, 0], T0).expect_err("cut").cause(),
            "malformed"
        );
    }

    #[test]
    fn a_haptic_pose_in_another_frame_is_resolved_and_differenced() {
        let mut ingest = RosIngest::new(&config(), "world");
        ingest
            .on_tf(
                &encode_tf_message(&[tf(
                    "world",
                    "desk",
                    0,
                    Isometry3::translation(1.0, 0.0, 0.0),
                )]),
                true,
            )
            .ok();
        let at = |k: i64| PoseStamped {
            header: Header {
                stamp_ns: T0 + k * MS,
                frame_id: "desk".into(),
            },
            pose: Isometry3::translation(0.001 * k as f64, 0.0, 0.0),
        };
        ingest.on_haptic_pose(&at(0).encode()).expect("first");
        let h = ingest.on_haptic_pose(&at(1).encode()).expect("second");
        assert!((h.world_from_hand.translation.x - 1.001).abs() < 1e-12);
        assert!(
            (h.twist[0] - 1.0).abs() < 1e-9,
            "1 mm in 1 ms: {:?}",
            h.twist
        );
    }

    #[test]
    fn the_config_refuses_bad_values() {
        assert!(config().validate().is_ok());
        let bad = SubscribeTopics {
            mode: "fly".into(),
            ..config()
        };
        assert!(bad.validate().is_err());
        let bad = SubscribeTopics {
            tf_tolerance_ms: -1.0,
            ..config()
        };
        assert!(bad.validate().is_err());
        let bad = SubscribeTopics {
            points: "camera//points".into(),
            ..config()
        };
        assert!(bad.validate().is_err());
        assert_eq!(config().inlets().len(), 6);
    }
}
