//! What the panels and the app say to each other, and nothing else: the panels read the model
//! and these views and push [`Command`]s; the app carries them out. Kept apart from `app` so
//! that `ui/*` and `app` do not import each other.

use crate::pedal::PedalStatus;

/// What UI code asks the app to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Freeze or resume the plots.
    SetPlotsPaused(bool),
    /// Switch the pedal between hold and toggle.
    TogglePedalMode,
    /// Start recording to a new file in the recording folder.
    StartRecording,
    /// Stop recording.
    StopRecording,
    /// Replay: play or pause.
    SetPlaying(bool),
    /// Replay: speed factor.
    SetSpeed(f64),
    /// Replay: move the head (ns, log time).
    Seek(i64),
    /// Show this robot instead (a supervisor's live console: no reconnect).
    WatchRobot(String),
}

/// The pedal as the authority panel shows it.
#[derive(Debug, Clone, PartialEq)]
pub enum PedalView {
    /// Supervisor: no pedal, nothing published.
    ReadOnly,
    /// Replay: nothing is live, so there is nothing to override.
    Replay,
    /// Operator without a pedal input (a configuration problem, shown as one).
    NoInput,
    /// Operator: what the pedal is doing.
    Operator {
        /// Level, request, input, error.
        status: PedalStatus,
        /// `hold` or `toggle`.
        mode_label: &'static str,
    },
}

/// The replay as the timeline shows it (the timeline never holds the player).
#[derive(Debug, Clone, PartialEq)]
pub struct TimelineView<'a> {
    /// The recording's file name.
    pub name: &'a str,
    /// Playing, or paused.
    pub playing: bool,
    /// Speed factor.
    pub speed: f64,
    /// First and last log time (ns).
    pub span_ns: (i64, i64),
    /// The play head (ns, log time).
    pub position_ns: i64,
    /// Messages applied up to the head.
    pub applied: usize,
    /// Messages in the recording.
    pub len: usize,
    /// Why the recording ends early, when it was cut short.
    pub truncated: Option<&'a str>,
    /// The whole session's figures and series (`spirit_core::report`).
    pub overview: &'a spirit_core::report::SessionReport,
}
