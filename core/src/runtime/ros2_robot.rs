//! The simulated robot as a ROS 2 robot (issue #17, "A ROS robot in simulation": `spirit demo
//! --ros2`, `spirit sim --ros2`): instead of `robot/state` and `sensor/points`, the simulator
//! publishes what a ROS robot on rmw_zenoh would — `/tf` (world → base_link → tool0, base_link →
//! camera_link), `sensor_msgs/JointState` with the valve's handwheel, the task mode as
//! `std_msgs/String`, the depth cloud as `sensor_msgs/PointCloud2` in the camera frame — and
//! takes its command from spirit's `geometry_msgs/WrenchStamped`. [`super::Ros2Link`] with the
//! same config's `[subscribe]` table turns those back into spirit's topics, so the whole demo runs
//! from the ROS keys.
//!
//! One thing a real robot does not publish: the task goal (`subscribe.task_goal`,
//! PoseStamped) that the scripted operator aims at.

use std::sync::{Arc, Mutex};

use nalgebra::{Isometry3, Translation3};

use super::lock;
use crate::authority::Twist6;
use crate::cloud::PointCloud;
use crate::net::{NetError, Node, Ros2Node, Ros2Publisher, Ros2Subscriber};
use crate::ros2::ingest::SubscribeTopics;
use crate::ros2::key::Qos;
use crate::ros2::link::Ros2Config;
use crate::ros2::msgs::{
    Header, JOINT_STATE, JointState, POINT_CLOUD2, POSE_STAMPED, PoseStamped, STRING, TF_MESSAGE,
    TransformStamped, WRENCH_STAMPED, WrenchStamped, encode_point_cloud2, encode_string,
    encode_tf_message,
};
use crate::sim::RobotSnapshot;

/// The floating base's frame in the simulated robot's TF tree.
pub const SIM_BASE_FRAME: &str = "base_link";

/// Why a config cannot drive the simulated ROS robot.
fn missing(what: &str) -> NetError {
    NetError::Name(format!(
        "the simulated ROS robot needs subscribe.{what} in its ROS 2 config"
    ))
}

fn subscribe_of(config: &Ros2Config) -> Result<&SubscribeTopics, NetError> {
    let s = config
        .subscribe
        .as_ref()
        .ok_or_else(|| missing("(the [subscribe] table)"))?;
    for (what, topic) in [
        ("points", &s.points),
        ("tf", &s.tf),
        ("mode_topic", &s.mode_topic),
        ("joint_states", &s.joint_states),
        ("task_goal", &s.task_goal),
    ] {
        if topic.is_empty() {
            return Err(missing(what));
        }
    }
    if config.publish.wrench.is_empty() {
        return Err(NetError::Name(
            "the simulated ROS robot needs publish.wrench (its command) in its ROS 2 config".into(),
        ));
    }
    Ok(s)
}

/// The robot's ROS side: TF, joints, mode and goal out, the command in.
pub struct RosRobotPorts {
    topics: SubscribeTopics,
    world_frame: String,
    tf: Ros2Publisher,
    joints: Ros2Publisher,
    mode: Ros2Publisher,
    goal: Ros2Publisher,
    command: Arc<Mutex<Option<(Twist6, i64)>>>,
    /// What was last said on the mode and goal topics, and when: they are sent on change and
    /// every [`REPEAT_NS`] (a late subscriber learns them), not at the TF's 1 kHz.
    said: Mutex<Said>,
    _command_sub: Ros2Subscriber,
    _ros: Ros2Node,
}

/// The mode and goal last published.
#[derive(Default)]
struct Said {
    mode: Option<(i64, crate::task_mode::TaskMode)>,
    goal: Option<(i64, Isometry3<f64>)>,
}

/// The mode and the goal are repeated this often when unchanged (ns).
const REPEAT_NS: i64 = 100_000_000;

impl RosRobotPorts {
    /// Declares ROS node `sim_robot` on `node`'s session with the config's topics.
    pub fn open(node: &Node, config: &Ros2Config) -> Result<Self, NetError> {
        config.validate()?;
        let topics = subscribe_of(config)?.clone();
        let ros = node.ros2_node(config.domain, &config.namespace, "sim_robot")?;
        let command = Arc::new(Mutex::new(None));
        let sub = {
            let command = Arc::clone(&command);
            ros.subscriber(
                &config.publish.wrench,
                WRENCH_STAMPED,
                Qos::DEFAULT,
                move |s| match WrenchStamped::decode(&s.payload) {
                    Ok(w) => {
                        let f = w.force;
                        let t = w.torque;
                        *lock(&command) =
                            Some((Twist6::new(f.x, f.y, f.z, t.x, t.y, t.z), s.received_ns));
                    }
                    Err(e) => tracing::warn!(error = %e, "simulated ROS robot: command refused"),
                },
            )?
        };
        Ok(Self {
            tf: ros.publisher(&topics.tf, TF_MESSAGE, Qos::DEFAULT)?,
            joints: ros.publisher(&topics.joint_states, JOINT_STATE, Qos::DEFAULT)?,
            mode: ros.publisher(&topics.mode_topic, STRING, Qos::DEFAULT)?,
            goal: ros.publisher(&topics.task_goal, POSE_STAMPED, Qos::DEFAULT)?,
            topics,
            world_frame: config.world_frame.clone(),
            command,
            said: Mutex::new(Said::default()),
            _command_sub: sub,
            _ros: ros,
        })
    }

    /// The newest command received after `received_after_ns` (wall clock), with its receive time.
    pub fn command_newer_than(&self, received_after_ns: i64) -> Option<(Twist6, i64)> {
        lock(&self.command).filter(|(_, t)| *t > received_after_ns)
    }

    /// Publishes the robot at one instant: the mode and goal first, so the state the ingest makes
    /// from the TF that follows carries them.
    pub fn publish(&self, r: &RobotSnapshot) -> Result<(), NetError> {
        let header = |frame: &str| Header {
            stamp_ns: r.stamp_ns,
            frame_id: frame.to_string(),
        };
        let now = r.stamp_ns;
        let due = |last: Option<i64>| last.is_none_or(|t| now - t >= REPEAT_NS || now < t);
        let mut said = lock(&self.said);
        // Once the tasks are done there is no mode to say (the run ends).
        if let Some(mode) = r.mode
            && (said.mode.is_none_or(|(_, m)| m != mode) || due(said.mode.map(|(t, _)| t)))
        {
            self.mode.put(encode_string(mode.name()))?;
            said.mode = Some((now, mode));
        }
        if let Some(goal) = r.task_goal
            && (said.goal.is_none_or(|(_, g)| g != goal) || due(said.goal.map(|(t, _)| t)))
        {
            self.goal.put(
                PoseStamped {
                    header: header(&self.world_frame),
                    pose: goal,
                }
                .encode(),
            )?;
            said.goal = Some((now, goal));
        }
        drop(said);
        self.joints.put(
            JointState {
                header: header(""),
                positions: vec![(self.topics.valve_joint.clone(), r.valve_angle_rad)],
            }
            .encode(),
        )?;
        let world_from_base = Isometry3::from_parts(
            Translation3::from(r.base_in_world().coords),
            nalgebra::UnitQuaternion::identity(),
        );
        let edge = |parent: &str, child: &str, pose: Isometry3<f64>| TransformStamped {
            header: header(parent),
            child_frame_id: child.to_string(),
            parent_from_child: pose,
        };
        self.tf.put(encode_tf_message(&[
            edge(&self.world_frame, SIM_BASE_FRAME, world_from_base),
            edge(
                SIM_BASE_FRAME,
                &self.topics.tool_frame,
                world_from_base.inverse() * r.world_from_tool,
            ),
            edge(
                SIM_BASE_FRAME,
                &self.topics.sensor_frame,
                world_from_base.inverse() * r.world_from_sensor,
            ),
        ]))
    }
}

/// The depth sensor's ROS side: PointCloud2 in the sensor frame.
pub struct RosSensorPort {
    frame: String,
    points: Ros2Publisher,
    _ros: Ros2Node,
}

impl RosSensorPort {
    /// Declares ROS node `sim_camera` on `node`'s session.
    pub fn open(node: &Node, config: &Ros2Config) -> Result<Self, NetError> {
        config.validate()?;
        let topics = subscribe_of(config)?;
        let ros = node.ros2_node(config.domain, &config.namespace, "sim_camera")?;
        Ok(Self {
            frame: topics.sensor_frame.clone(),
            points: ros.publisher(&topics.points, POINT_CLOUD2, Qos::SENSOR_DATA)?,
            _ros: ros,
        })
    }

    /// Publishes one cloud (float32 x/y/z, its stamp) in the sensor frame.
    pub fn publish(&self, cloud: &PointCloud) -> Result<(), NetError> {
        let header = Header {
            stamp_ns: cloud.stamp_ns(),
            frame_id: self.frame.clone(),
        };
        self.points
            .put(encode_point_cloud2(&header, cloud.points()))
    }
}
