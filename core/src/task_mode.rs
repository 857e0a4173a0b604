//! [`TaskMode`]: the regimes of the mixture-of-experts gate, the twin's partitions and the
//! per-mode thresholds β of the authority rule.

/// The four manipulation regimes of the demonstration scenario (paper §III and §V-A). Each has
/// its own partition `Q_m` of the twin, key view, expert and threshold β.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum TaskMode {
    /// Grasp the handwheel of the flange valve.
    GraspValve,
    /// Turn the handwheel by 90°.
    TurnValve,
    /// Pick the crawler cage off the first pipe.
    PickCage,
    /// Place the cage onto the far pipe.
    PlaceCage,
}

impl TaskMode {
    /// All modes in task order.
    pub const ALL: [Self; 4] = [
        Self::GraspValve,
        Self::TurnValve,
        Self::PickCage,
        Self::PlaceCage,
    ];

    /// The name used in files and on the command line (`grasp_valve` …).
    pub fn name(self) -> &'static str {
        match self {
            Self::GraspValve => "grasp_valve",
            Self::TurnValve => "turn_valve",
            Self::PickCage => "pick_cage",
            Self::PlaceCage => "place_cage",
        }
    }

    /// Index in [`TaskMode::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for TaskMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
