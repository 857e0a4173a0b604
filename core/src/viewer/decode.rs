//! [`decode`]: one sample of a spirit topic → [`Decoded`], the one way every viewer turns bytes
//! into values: the schema the encoding names is checked against the topic's
//! ([`Topic::schema`]) before the bytes are looked at, the protobuf is decoded, and every small
//! message goes through core's validating conversion (`msg::convert`). Clouds and images stay
//! decoded protobuf: each viewer draws them in its own form (the console as a
//! [`crate::cloud::PointCloud`], the bridge quantised with its colours).

use crate::authority::{PedalRequest, Twist6};
use crate::msg::Topic;
use crate::msg::convert::{
    ReceivedEstimate, estimate_from_wire, haptic_state_from_wire, pedal_from_wire,
    robot_state_from_wire, stamp_ns, wrench_from_wire,
};
use crate::msg::schema::{WireMessage, decode as decode_protobuf};
use crate::msg::{MsgError, v1};
use crate::sim::{HapticSnapshot, RobotSnapshot};

use super::AuthorityView;

/// A decoded, validated sample of one [`Topic`].
#[derive(Debug, Clone)]
pub enum Decoded {
    /// `sensor/points`: the cloud as sent (frame, stamp, fields; not yet unpacked).
    Cloud(foxglove::messages::PointCloud),
    /// `robot/state`.
    Robot(RobotSnapshot),
    /// `haptic/state`.
    Haptic(HapticSnapshot),
    /// `haptic/feedback`: the wrench rendered on the device (stamp ns; N, N·m).
    HapticFeedback {
        /// Stamp (ns).
        stamp_ns: i64,
        /// `[f; τ]` in the world frame.
        wrench: Twist6,
    },
    /// `perception/estimate`.
    Estimate(ReceivedEstimate),
    /// `authority/state`, α checked.
    Authority(AuthorityView),
    /// `authority/events`: an α change or a refused request.
    AuthorityEvent {
        /// The event's stamp (ns).
        stamp_ns: i64,
        /// The event as sent.
        event: v1::AuthorityEvent,
    },
    /// `cmd/wrench`: the blended wrench commanded to the robot.
    Wrench {
        /// Stamp (ns).
        stamp_ns: i64,
        /// `[f; τ]` in the world frame (N, N·m).
        wrench: Twist6,
    },
    /// `cmd/pedal`.
    Pedal {
        /// Stamp (ns).
        stamp_ns: i64,
        /// What the pedal asks for.
        request: PedalRequest,
        /// Whether it is held down.
        pressed: bool,
    },
    /// `camera/depth` (or another camera under `camera/`): the compressed frame as sent.
    Image(foxglove::messages::CompressedImage),
    /// `scene`: the perceived partition, the applied fixture target and the glyphs as the
    /// authority side published them.
    Scene(Box<super::SceneContent>),
    /// A topic with no message of its own (`task/mode`): nothing to decode.
    NoMessage,
}

/// Why a sample was refused. Each names the topic.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The encoding names another schema than the topic carries (None: not protobuf).
    #[error("{topic}: schema {got:?}, expected {expected}")]
    Schema {
        /// Topic suffix.
        topic: &'static str,
        /// Received schema.
        got: Option<String>,
        /// The topic's schema.
        expected: &'static str,
    },
    /// The bytes do not decode, or hold invalid values.
    #[error("{topic}: {cause}")]
    Message {
        /// Topic suffix.
        topic: &'static str,
        /// Why.
        cause: MsgError,
    },
}

impl DecodeError {
    /// A short cause for per-topic refusal counters: "unknown schema", "garbage bytes" or
    /// "invalid field".
    pub fn cause(&self) -> &'static str {
        match self {
            Self::Schema { .. } => "unknown schema",
            Self::Message {
                cause: MsgError::Decode { .. },
                ..
            } => "garbage bytes",
            Self::Message { .. } => "invalid field",
        }
    }

    /// The sentence for a notice, without the topic.
    pub fn detail(&self) -> String {
        match self {
            Self::Schema { got, expected, .. } => match got {
                Some(got) => format!("schema {got} is not the topic's (expected {expected})"),
                None => format!("no protobuf schema in the encoding (expected {expected})"),
            },
            Self::Message { cause, .. } => cause.to_string(),
        }
    }
}

/// Decodes `payload`, received on `topic` with the encoding's `schema`, refusing another schema
/// (or none) before looking at the bytes.
pub fn decode(topic: Topic, schema: Option<&str>, payload: &[u8]) -> Result<Decoded, DecodeError> {
    let name = topic.suffix();
    let message = |cause: MsgError| DecodeError::Message { topic: name, cause };
    let Some(expected) = topic.schema() else {
        return Ok(Decoded::NoMessage);
    };
    if schema != Some(expected) {
        return Err(DecodeError::Schema {
            topic: name,
            got: schema.map(str::to_string),
            expected,
        });
    }
    let decoded = match topic {
        Topic::SensorPoints => Decoded::Cloud(decode_protobuf(payload).map_err(message)?),
        Topic::RobotState => {
            let m: v1::RobotState = decode_protobuf(payload).map_err(message)?;
            Decoded::Robot(robot_state_from_wire(&m).map_err(message)?)
        }
        Topic::HapticState => {
            let m: v1::HapticState = decode_protobuf(payload).map_err(message)?;
            Decoded::Haptic(haptic_state_from_wire(&m).map_err(message)?)
        }
        Topic::HapticFeedback => {
            let m: v1::Wrench = decode_protobuf(payload).map_err(message)?;
            let (stamp_ns, wrench) = wrench_from_wire(&m).map_err(message)?;
            Decoded::HapticFeedback { stamp_ns, wrench }
        }
        Topic::PerceptionEstimate => {
            let m: v1::Estimate = decode_protobuf(payload).map_err(message)?;
            Decoded::Estimate(estimate_from_wire(&m).map_err(message)?)
        }
        Topic::AuthorityState => {
            let m: v1::AuthorityState = decode_protobuf(payload).map_err(message)?;
            Decoded::Authority(AuthorityView::from_wire(&m).map_err(message)?)
        }
        Topic::AuthorityEvents => {
            let event: v1::AuthorityEvent = decode_protobuf(payload).map_err(message)?;
            let stamp_ns = stamp_ns(event.timestamp.as_ref(), v1::AuthorityEvent::SCHEMA_NAME)
                .map_err(message)?;
            Decoded::AuthorityEvent { stamp_ns, event }
        }
        Topic::CmdWrench => {
            let m: v1::Wrench = decode_protobuf(payload).map_err(message)?;
            let (stamp_ns, wrench) = wrench_from_wire(&m).map_err(message)?;
            Decoded::Wrench { stamp_ns, wrench }
        }
        Topic::CmdPedal => {
            let m: v1::Pedal = decode_protobuf(payload).map_err(message)?;
            let (stamp_ns, request) = pedal_from_wire(&m).map_err(message)?;
            Decoded::Pedal {
                stamp_ns,
                request,
                pressed: m.pressed,
            }
        }
        Topic::CameraDepth => Decoded::Image(decode_protobuf(payload).map_err(message)?),
        Topic::Scene => {
            let m: foxglove::messages::SceneUpdate = decode_protobuf(payload).map_err(message)?;
            Decoded::Scene(Box::new(
                super::SceneContent::from_scene_update(&m).map_err(message)?,
            ))
        }
        Topic::TaskMode => Decoded::NoMessage,
    };
    Ok(decoded)
}

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Vector3};
    use prost::Message as _;

    use super::*;
    use crate::msg::convert::robot_state_to_wire;
    use crate::task_mode::TaskMode;

    fn robot() -> RobotSnapshot {
        RobotSnapshot {
            stamp_ns: 1_700_000_000_000_000_000,
            world_from_tool: Isometry3::translation(1.0, 2.0, 3.0),
            twist: Twist6::zeros(),
            base_offset_m: Vector3::zeros(),
            mode: Some(TaskMode::GraspValve),
            valve_angle_rad: 0.5,
            holding: false,
            world_from_sensor: Isometry3::translation(0.0, 0.0, 1.0),
            task_goal: None,
        }
    }

    #[test]
    fn a_robot_state_decodes_to_the_snapshot_it_was_made_from() {
        let bytes = robot_state_to_wire(&robot()).encode_to_vec();
        match decode(Topic::RobotState, Some(v1::RobotState::SCHEMA_NAME), &bytes) {
            Ok(Decoded::Robot(r)) => assert_eq!(r, robot()),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn another_schema_or_none_is_refused_before_the_bytes_are_read() {
        let bytes = robot_state_to_wire(&robot()).encode_to_vec();
        for schema in [Some(v1::Estimate::SCHEMA_NAME), None] {
            let e = decode(Topic::RobotState, schema, &bytes).expect_err("refused");
            assert_eq!(e.cause(), "unknown schema", "{e}");
            assert!(e.to_string().starts_with("robot/state: "), "{e}");
            assert!(
                e.detail().contains("spirit.v1.RobotState"),
                "{}",
                e.detail()
            );
        }
    }

    #[test]
    fn garbage_and_invalid_values_have_their_own_causes() {
        let garbage = decode(
            Topic::RobotState,
            Some(v1::RobotState::SCHEMA_NAME),
            &[0xff, 0xff, 0xff],
        )
        .expect_err("garbage");
        assert_eq!(garbage.cause(), "garbage bytes", "{garbage}");
        let mut m = robot_state_to_wire(&robot());
        m.timestamp = None;
        let invalid = decode(
            Topic::RobotState,
            Some(v1::RobotState::SCHEMA_NAME),
            &m.encode_to_vec(),
        )
        .expect_err("no stamp");
        assert_eq!(invalid.cause(), "invalid field", "{invalid}");
        let alpha = v1::AuthorityState {
            alpha: 1.5,
            ..v1::AuthorityState::default()
        };
        let e = decode(
            Topic::AuthorityState,
            Some(v1::AuthorityState::SCHEMA_NAME),
            &alpha.encode_to_vec(),
        )
        .expect_err("α outside [0, 1]");
        assert_eq!(e.cause(), "invalid field", "{e}");
    }

    #[test]
    fn the_task_mode_has_no_message_and_garbage_on_scene_is_refused() {
        assert!(matches!(
            decode(Topic::TaskMode, None, b"anything"),
            Ok(Decoded::NoMessage)
        ));
        let scene = foxglove::messages::SceneUpdate::SCHEMA_NAME;
        assert!(matches!(
            decode(Topic::Scene, Some(scene), &[0xff, 0xff, 0xff]),
            Err(DecodeError::Message { .. })
        ));
    }
}
