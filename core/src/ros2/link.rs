//! What spirit shows a ROS 2 graph (issue #17, "Out"): its config ([`Ros2Config`], read from TOML
//! by `spirit ros2 --config`) and the pure conversion of each spirit sample into the ROS message
//! that carries it ([`to_ros`]): the sensor cloud as `sensor_msgs/PointCloud2`, the estimate as `geometry_msgs/PoseWithCovarianceStamped`, the
//! authority state as `diagnostic_msgs/DiagnosticArray` (α, tr Σ, β, source, reason — every ROS 2
//! install decodes it), the commanded wrench and the fixture feedback as
//! `geometry_msgs/WrenchStamped`.

use std::collections::BTreeMap;

use super::ingest::SubscribeTopics;
use super::key::{NameError, Qos, check_name};
use super::msgs::{
    DIAGNOSTIC_ARRAY, DiagnosticStatus, Header, POINT_CLOUD2, POSE_WITH_COVARIANCE_STAMPED,
    PoseWithCovarianceStamped, WRENCH_STAMPED, WrenchStamped, encode_diagnostic_array,
    encode_point_cloud2,
};
use crate::msg::cloud::cloud_from_foxglove;
use crate::viewer::{Decoded, SourceView};

/// The ROS 2 side of `spirit ros2`: the node and the topics spirit publishes.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Config {
    /// ROS domain id (`ROS_DOMAIN_ID`).
    #[serde(default)]
    pub domain: u32,
    /// The node's namespace.
    #[serde(default = "default_namespace")]
    pub namespace: String,
    /// The node's name.
    #[serde(default = "default_node")]
    pub node: String,
    /// The frame of the world in which wrenches are expressed (`cmd/wrench`, `haptic/feedback`).
    #[serde(default = "default_world_frame")]
    pub world_frame: String,
    /// The topics spirit publishes.
    #[serde(default)]
    pub publish: PublishTopics,
    /// The robot's topics spirit reads (a ROS robot driving spirit's nodes); absent: spirit
    /// only shows its own streams to ROS.
    #[serde(default)]
    pub subscribe: Option<SubscribeTopics>,
}

/// ROS topics for what spirit publishes; an empty string leaves one out.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PublishTopics {
    /// `sensor/points` → PointCloud2 (float32 x/y/z, in the cloud's frame).
    #[serde(default = "default_points")]
    pub points: String,
    /// `perception/estimate` → PoseWithCovarianceStamped (frame: the task mode's partition).
    #[serde(default = "default_estimate")]
    pub estimate: String,
    /// `authority/state` → DiagnosticArray.
    #[serde(default = "default_authority")]
    pub authority: String,
    /// The most DiagnosticArrays per second (the authority runs at 1 kHz; ROS tools want less):
    /// a switch of guidance or of its source is published at once whatever the rate. 0: every
    /// state.
    #[serde(default = "default_authority_rate_hz")]
    pub authority_rate_hz: f64,
    /// `cmd/wrench` → WrenchStamped.
    #[serde(default = "default_wrench")]
    pub wrench: String,
    /// `haptic/feedback` → WrenchStamped.
    #[serde(default = "default_feedback")]
    pub feedback: String,
}

fn default_namespace() -> String {
    "/".into()
}
fn default_node() -> String {
    "spirit".into()
}
fn default_world_frame() -> String {
    "world".into()
}
fn default_points() -> String {
    "/spirit/points".into()
}
fn default_estimate() -> String {
    "/spirit/estimate".into()
}
fn default_authority() -> String {
    "/spirit/authority".into()
}
fn default_authority_rate_hz() -> f64 {
    50.0
}
fn default_wrench() -> String {
    "/spirit/cmd_wrench".into()
}
fn default_feedback() -> String {
    "/spirit/haptic_feedback".into()
}

impl Default for PublishTopics {
    fn default() -> Self {
        Self {
            points: default_points(),
            estimate: default_estimate(),
            authority: default_authority(),
            authority_rate_hz: default_authority_rate_hz(),
            wrench: default_wrench(),
            feedback: default_feedback(),
        }
    }
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            domain: 0,
            namespace: default_namespace(),
            node: default_node(),
            world_frame: default_world_frame(),
            publish: PublishTopics::default(),
            subscribe: None,
        }
    }
}

impl Ros2Config {
    /// The config of the simulated ROS robot (`spirit demo --ros2`, `spirit sim --ros2`; the
    /// same as `config/ros2/sim.toml`): spirit's default publications, and a robot with
    /// `/camera/depth/points`, `/tf` (world → base_link → tool0, camera_link), the task mode on
    /// `/spirit_sim/task_mode`, the valve on `/joint_states` and the scripted operator's goal on
    /// `/spirit_sim/task_goal`.
    pub fn simulated_robot() -> Self {
        Self {
            subscribe: Some(SubscribeTopics {
                mode_topic: "/spirit_sim/task_mode".into(),
                joint_states: "/joint_states".into(),
                task_goal: "/spirit_sim/task_goal".into(),
                ..SubscribeTopics::default()
            }),
            ..Self::default()
        }
    }
}

/// What a ROS 2 link did (`runtime::Ros2Link`; part of a demo's figures with `--ros2`).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct Ros2LinkStats {
    /// Messages published, by ROS topic.
    pub published: BTreeMap<String, u64>,
    /// spirit samples refused (schema, bytes or values), by topic suffix and cause.
    pub refused: BTreeMap<String, u64>,
    /// Samples dropped because the queue was full (both directions).
    pub dropped_queue_full: u64,
    /// ROS messages received, by ROS topic.
    pub received: BTreeMap<String, u64>,
    /// ROS messages refused, by `<inlet>: <cause>` (`points: tf_out_of_range`, …).
    pub ros_refused: BTreeMap<String, u64>,
    /// spirit samples made from ROS messages, by topic suffix.
    pub ingested: BTreeMap<String, u64>,
    /// Non-finite points dropped from the ROS clouds.
    pub non_finite_points: u64,
}

/// Which spirit stream a ROS topic carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Outlet {
    /// The sensor's cloud.
    Points,
    /// The estimate.
    Estimate,
    /// The authority state.
    Authority,
    /// The commanded wrench.
    Wrench,
    /// The haptic feedback.
    Feedback,
}

impl Ros2Config {
    /// Checks every name (REP 144) and the domain (0–232, as ROS 2 allows).
    pub fn validate(&self) -> Result<(), NameError> {
        if self.domain > 232 {
            return Err(NameError::Invalid {
                what: "domain",
                name: self.domain.to_string(),
            });
        }
        check_name("namespace", &self.namespace)?;
        check_name("node name", &self.node)?;
        check_name("world frame", &self.world_frame)?;
        let rate = self.publish.authority_rate_hz;
        if !(rate.is_finite() && (0.0..=10_000.0).contains(&rate)) {
            return Err(NameError::Invalid {
                what: "publish.authority_rate_hz (0 to 10000)",
                name: rate.to_string(),
            });
        }
        for (_, topic, _, _) in self.outlets() {
            check_name("topic", topic)?;
        }
        if let Some(s) = &self.subscribe {
            s.validate()?;
        }
        Ok(())
    }

    /// The topics to publish: (outlet, ROS topic, type, QoS), the empty ones left out.
    pub fn outlets(&self) -> Vec<(Outlet, &str, &'static str, Qos)> {
        [
            (Outlet::Points, &self.publish.points, POINT_CLOUD2),
            (
                Outlet::Estimate,
                &self.publish.estimate,
                POSE_WITH_COVARIANCE_STAMPED,
            ),
            (Outlet::Authority, &self.publish.authority, DIAGNOSTIC_ARRAY),
            (Outlet::Wrench, &self.publish.wrench, WRENCH_STAMPED),
            (Outlet::Feedback, &self.publish.feedback, WRENCH_STAMPED),
        ]
        .into_iter()
        .filter(|(_, t, _)| !t.is_empty())
        .map(|(o, t, ty)| {
            let qos = if o == Outlet::Points {
                Qos::SENSOR_DATA
            } else {
                Qos::DEFAULT
            };
            (o, t.as_str(), ty, qos)
        })
        .collect()
    }
}

/// Thins the authority's 1 kHz states to `rate_hz` for ROS, letting every switch of guidance
/// (on ↔ off) or of its source through at once, so no switch is hidden from a ROS tool; the
/// smooth rule's ramp of α is sampled at the rate like any steady state.
#[derive(Debug, Clone)]
pub struct AuthorityGate {
    min_interval_ns: i64,
    last: Option<(i64, bool, SourceView)>,
}

impl AuthorityGate {
    /// A gate for `rate_hz` (0: every state passes).
    pub fn new(rate_hz: f64) -> Self {
        let min_interval_ns = if rate_hz > 0.0 {
            (1e9 / rate_hz) as i64
        } else {
            0
        };
        Self {
            min_interval_ns,
            last: None,
        }
    }

    /// Whether to publish `a`.
    pub fn admit(&mut self, a: &crate::viewer::AuthorityView) -> bool {
        let pass = match self.last {
            None => true,
            Some((stamp, teleop, source)) => {
                teleop != a.is_teleop()
                    || source != a.source
                    || a.stamp_ns.saturating_sub(stamp) >= self.min_interval_ns
                    || a.stamp_ns < stamp
            }
        };
        if pass {
            self.last = Some((a.stamp_ns, a.is_teleop(), a.source));
        }
        pass
    }
}

/// The ROS message (outlet and CDR bytes) a decoded spirit sample becomes, if any. A failed
/// registration publishes no pose (its Σ is NaN on purpose): the authority state says why α = 1.
pub fn to_ros(config: &Ros2Config, robot: &str, sample: &Decoded) -> Option<(Outlet, Vec<u8>)> {
    let wrench = |stamp_ns, w: &crate::authority::Twist6| WrenchStamped {
        header: Header {
            stamp_ns,
            frame_id: config.world_frame.clone(),
        },
        force: w.fixed_rows::<3>(0).into_owned(),
        torque: w.fixed_rows::<3>(3).into_owned(),
    };
    match sample {
        Decoded::Cloud(m) => {
            let cloud = cloud_from_foxglove(m).ok()?;
            let header = Header {
                stamp_ns: cloud.stamp_ns(),
                frame_id: cloud.frame_id().to_string(),
            };
            Some((Outlet::Points, encode_point_cloud2(&header, cloud.points())))
        }
        Decoded::Estimate(e) if e.input.perception_error.is_none() => Some((
            Outlet::Estimate,
            PoseWithCovarianceStamped {
                header: Header {
                    stamp_ns: e.input.stamp_ns,
                    frame_id: e.input.mode.name().into(),
                },
                pose: e.partition_from_sensor,
                covariance: e.input.covariance,
            }
            .encode(),
        )),
        Decoded::Authority(a) => {
            // OK: guidance on; WARN: guidance off by Σ or the pedal; ERROR: a fail-safe.
            let level = match (a.is_teleop(), a.source) {
                (false, _) => 0,
                (true, SourceView::Failsafe | SourceView::Unknown) => 2,
                (true, _) => 1,
            };
            let status = DiagnosticStatus {
                level,
                name: format!("spirit/{robot}/authority"),
                message: if a.is_teleop() {
                    format!("guidance off ({}: {})", a.source.label(), a.reason)
                } else {
                    format!("guidance on, alpha {:.2}", a.alpha)
                },
                hardware_id: robot.to_string(),
                values: vec![
                    ("alpha".into(), format!("{}", a.alpha)),
                    ("trace_sigma".into(), format!("{}", a.metric)),
                    ("beta".into(), format!("{}", a.beta)),
                    ("source".into(), a.source.label().into()),
                    ("reason".into(), a.reason.clone()),
                    ("reason_detail".into(), a.reason_detail.clone()),
                    (
                        "mode".into(),
                        a.mode.map_or_else(String::new, |m| m.name().into()),
                    ),
                ],
            };
            let header = Header {
                stamp_ns: a.stamp_ns,
                frame_id: String::new(),
            };
            Some((
                Outlet::Authority,
                encode_diagnostic_array(&header, &[status]),
            ))
        }
        Decoded::Wrench {
            stamp_ns,
            wrench: w,
        } => Some((Outlet::Wrench, wrench(*stamp_ns, w).encode())),
        Decoded::HapticFeedback {
            stamp_ns,
            wrench: w,
        } => Some((Outlet::Feedback, wrench(*stamp_ns, w).encode())),
        _ => None,
    }
}

#[cfg(all(test, feature = "cli"))]
mod tests {
    use super::*;

    #[test]
    fn the_example_config_reads_and_bad_names_are_refused() {
        let text = include_str!("../../../config/ros2/example.toml");
        let config: Ros2Config = toml::from_str(text).expect("the example parses");
        assert!(config.validate().is_ok());
        assert_eq!(config.outlets().len(), 5);
        let mut bad = config.clone();
        bad.publish.estimate = "/spirit/estimate/".into();
        assert!(bad.validate().is_err());
        bad = config.clone();
        bad.domain = 300;
        assert!(bad.validate().is_err());
        bad = config.clone();
        bad.publish.authority_rate_hz = f64::NAN;
        assert!(bad.validate().is_err());
        bad = config;
        bad.publish.wrench = String::new();
        assert_eq!(bad.outlets().len(), 4);
        let typo: Result<Ros2Config, _> = toml::from_str("nodee = \"x\"");
        assert!(typo.is_err(), "unknown keys are refused");
    }

    #[test]
    fn the_sim_config_file_is_the_built_in_one() {
        let text = include_str!("../../../config/ros2/sim.toml");
        let config: Ros2Config = toml::from_str(text).expect("sim.toml parses");
        assert_eq!(config, Ros2Config::simulated_robot());
        assert!(config.validate().is_ok());
        let example: Ros2Config =
            toml::from_str(include_str!("../../../config/ros2/example.toml")).expect("parses");
        let s = example.subscribe.expect("the example reads a robot");
        assert_eq!(s.points, "/camera/depth/points");
        assert_eq!(s.sensor_frame, "camera_link");
    }

    #[test]
    fn the_gate_thins_steady_states_and_lets_every_change_through() {
        use crate::viewer::AuthorityView;
        let state = |stamp_ns: i64, alpha: f64| AuthorityView {
            stamp_ns,
            alpha,
            source: SourceView::Uncertainty,
            reason: String::new(),
            reason_detail: String::new(),
            metric: 0.0,
            beta: 1.0,
            mode: None,
            refused: String::new(),
            phase: None,
        };
        let mut gate = AuthorityGate::new(50.0);
        let ms = 1_000_000;
        let passed: Vec<i64> = (0..100)
            .filter(|&k| gate.admit(&state(k * ms, if k == 33 { 1.0 } else { 0.5 })))
            .collect();
        // Every 20 ms, and the switch to α = 1 at 33 ms and back at 34 ms.
        assert_eq!(passed, [0, 20, 33, 34, 54, 74, 94]);
        // A ramp of α from 1 towards ½ (guidance on throughout) is sampled at the rate.
        let mut gate = AuthorityGate::new(50.0);
        let ramp: Vec<i64> = (0..100)
            .filter(|&k| gate.admit(&state(k * ms, 0.99 - 0.004 * k as f64)))
            .collect();
        assert_eq!(ramp, [0, 20, 40, 60, 80]);
        let mut every = AuthorityGate::new(0.0);
        assert!((0..10).all(|k| every.admit(&state(k, 0.5))));
    }
}
