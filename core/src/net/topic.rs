//! [`Topic`]: the key expressions of DESIGN §4 and how each is delivered.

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

    /// Events and commands must not be lost (block under congestion); state streams keep only
    /// the latest value (drop under congestion: a newer one follows).
    pub fn is_reliable(self) -> bool {
        matches!(
            self,
            Self::AuthorityEvents | Self::CmdWrench | Self::CmdPedal | Self::TaskMode
        )
    }
}
