//! [`Topic`]: the key expressions of DESIGN §4, the schema each carries and how each is
//! delivered — one list for publishers, subscribers and every viewer's decoding.

/// One of spirit's topics under `spirit/<robot>/`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `sensor/points` (foxglove.PointCloud).
    SensorPoints,
    /// `robot/state`.
    RobotState,
    /// `task/mode`.
    TaskMode,
    /// `haptic/state`.
    HapticState,
    /// `haptic/feedback`.
    HapticFeedback,
    /// `perception/estimate`.
    PerceptionEstimate,
    /// `authority/state`.
    AuthorityState,
    /// `authority/events` (reliable).
    AuthorityEvents,
    /// `cmd/wrench` (reliable; only the authority node publishes it).
    CmdWrench,
    /// `cmd/pedal` (reliable; only the operator publishes it).
    CmdPedal,
    /// `scene` (markers and ellipsoids for viewers).
    Scene,
    /// `camera/depth` (foxglove.CompressedImage, JPEG): the depth camera as an image, for
    /// viewers (the headset's camera panel).
    CameraDepth,
}

impl Topic {
    /// Every topic, in DESIGN §4's order.
    pub const ALL: [Self; 12] = [
        Self::SensorPoints,
        Self::RobotState,
        Self::TaskMode,
        Self::HapticState,
        Self::HapticFeedback,
        Self::PerceptionEstimate,
        Self::AuthorityState,
        Self::AuthorityEvents,
        Self::CmdWrench,
        Self::CmdPedal,
        Self::Scene,
        Self::CameraDepth,
    ];

    /// The topic whose key below `spirit/<robot>/` is `suffix`, if it is one of spirit's.
    pub fn from_suffix(suffix: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.suffix() == suffix)
    }

    /// The schema name its samples carry in their encoding (`application/protobuf;<schema>`),
    /// `None` for `task/mode`, which has no message of its own (the mode travels in
    /// `RobotState.mode`: ARCHITECTURE.md, departure from DESIGN §4).
    pub fn schema(self) -> Option<&'static str> {
        use super::schema::WireMessage;
        use super::v1;
        Some(match self {
            Self::SensorPoints => foxglove::messages::PointCloud::SCHEMA_NAME,
            Self::RobotState => v1::RobotState::SCHEMA_NAME,
            Self::TaskMode => return None,
            Self::HapticState => v1::HapticState::SCHEMA_NAME,
            Self::HapticFeedback | Self::CmdWrench => v1::Wrench::SCHEMA_NAME,
            Self::PerceptionEstimate => v1::Estimate::SCHEMA_NAME,
            Self::AuthorityState => v1::AuthorityState::SCHEMA_NAME,
            Self::AuthorityEvents => v1::AuthorityEvent::SCHEMA_NAME,
            Self::CmdPedal => v1::Pedal::SCHEMA_NAME,
            Self::Scene => foxglove::messages::SceneUpdate::SCHEMA_NAME,
            Self::CameraDepth => foxglove::messages::CompressedImage::SCHEMA_NAME,
        })
    }

    /// The key below `spirit/<robot>/`.
    pub fn suffix(self) -> &'static str {
        match self {
            Self::SensorPoints => "sensor/points",
            Self::RobotState => "robot/state",
            Self::TaskMode => "task/mode",
            Self::HapticState => "haptic/state",
            Self::HapticFeedback => "haptic/feedback",
            Self::PerceptionEstimate => "perception/estimate",
            Self::AuthorityState => "authority/state",
            Self::AuthorityEvents => "authority/events",
            Self::CmdWrench => "cmd/wrench",
            Self::CmdPedal => "cmd/pedal",
            Self::Scene => "scene",
            Self::CameraDepth => "camera/depth",
        }
    }

    /// The full key expression for `robot`.
    pub fn key(self, robot: &str) -> String {
        format!("spirit/{robot}/{}", self.suffix())
    }

    /// Published at a steady rate (state streams, commands re-sent, camera), so a silence longer
    /// than its rhythm means something; events and task changes come when something happens.
    pub fn is_periodic(self) -> bool {
        !matches!(self, Self::AuthorityEvents | Self::TaskMode)
    }

    /// Events and commands must not be lost (block under congestion); state streams keep only
    /// the latest value (drop under congestion: a newer one follows).
    pub fn is_reliable(self) -> bool {
        matches!(
            self,
            Self::AuthorityEvents | Self::CmdWrench | Self::CmdPedal | Self::TaskMode
        )
    }
}

/// Splits a key `spirit/<robot>/<suffix>` (DESIGN §4) into `(robot, suffix)`: `None` outside
/// spirit's key space, or with an empty robot or suffix. Every reader of keys — samples, the
/// liveliness and fleet subscribers, recordings, reports — parses them here.
pub fn split_key(key: &str) -> Option<(&str, &str)> {
    let (robot, suffix) = key.strip_prefix("spirit/")?.split_once('/')?;
    (!robot.is_empty() && !suffix.is_empty()).then_some((robot, suffix))
}

#[cfg(test)]
mod tests {
    use super::Topic;
    use crate::msg::schema::descriptor_for;

    #[test]
    fn every_topic_is_found_by_its_suffix_and_nothing_else_is() {
        let mut suffixes = std::collections::HashSet::new();
        for t in Topic::ALL {
            assert_eq!(Topic::from_suffix(t.suffix()), Some(t));
            assert!(suffixes.insert(t.suffix()), "{t:?}: suffix used twice");
            assert_eq!(t.key("demo"), format!("spirit/demo/{}", t.suffix()));
        }
        for other in ["", "sensor", "sensor/points/x", "camera/rgb", "Robot/State"] {
            assert_eq!(Topic::from_suffix(other), None, "{other:?}");
        }
    }

    /// Each schema is one the descriptor set knows (so recordings name a schema the MCAP file
    /// carries), and only `task/mode` has none.
    #[test]
    fn every_schema_is_a_known_message() {
        for t in Topic::ALL {
            match t.schema() {
                Some(s) => assert!(descriptor_for(s).is_some(), "{t:?}: {s} unknown"),
                None => assert_eq!(t, Topic::TaskMode),
            }
        }
    }
}
