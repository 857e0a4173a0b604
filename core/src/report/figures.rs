//! [`SessionReport`]: what one recording says about its session (the `--json` object).

use std::collections::BTreeMap;

use crate::eval::Quantiles;
use crate::sim::{FailureKind, Scenario, Variant};

use super::SessionSeries;

/// The figures of one recorded session. Times are seconds from the first message unless named
/// otherwise.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SessionReport {
    /// The recording (as given).
    pub source: String,
    /// The robot reported on (`spirit/<robot>/…`): the session's own, else the one with the
    /// most messages.
    pub robot: Option<String>,
    /// Other robots in the same file, with their message counts.
    pub other_robots: BTreeMap<String, u64>,
    /// Wall-clock time of the first message (ns since the Unix epoch).
    pub start_ns: i64,
    /// First to last message (s).
    pub duration_s: f64,
    /// Messages read (every robot, every topic).
    pub messages: u64,
    /// The scenario, when the recording says (a simulated session).
    pub scenario: Option<Scenario>,
    /// SPIRIT or vanilla-VF, when the recording says.
    pub variant: Option<Variant>,
    /// The seed, when the recording says.
    pub seed: Option<u64>,
    /// The estimators that produced estimates, with their counts (`ransac+icp`, `rt+gp`, …).
    pub estimators: BTreeMap<String, u64>,
    /// What is missing or wrong in the recording, each a sentence naming it: cut short, no
    /// authority topics, undecodable messages, unreadable session metadata.
    pub problems: Vec<String>,
    /// Where the recording ends early: the reader's error after the last intact message.
    pub cut: Option<String>,
    /// Messages refused per topic (bad schema, bytes or values), with the first cause.
    pub decode_problems: BTreeMap<String, DecodeProblem>,
    /// α, switches, sources, refusals; None without `authority/state`.
    pub authority: Option<AuthorityFigures>,
    /// The authority's metric against β, per mode seen.
    pub uncertainty: Vec<ModeUncertainty>,
    /// Detections of the failures the recording declares; None when it declares none (a real
    /// robot's recording, or one made before `spirit.session`).
    pub failures: Option<FailureFigures>,
    /// The wrench commanded to the robot (`cmd/wrench`).
    pub commanded: Option<WrenchFigures>,
    /// The wrench the operator felt (`haptic/feedback`).
    pub felt: Option<WrenchFigures>,
    /// The tasks, from `robot/state`'s mode.
    pub tasks: Vec<TaskSegment>,
    /// The pedal's use; None without `cmd/pedal`.
    pub pedal: Option<PedalFigures>,
    /// Per topic: rate and gaps.
    pub link: Vec<TopicLink>,
    /// The plotted series (not in the JSON).
    #[serde(skip)]
    pub series: SessionSeries,
}

/// Messages of one topic that could not be used.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DecodeProblem {
    /// How many.
    pub count: u64,
    /// The first one's cause.
    pub first: String,
}

/// One change of α, or one refusal, from `authority/events`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Switch {
    /// When (s): the event's own stamp.
    pub at_s: f64,
    /// When the recording received it (s, its log time): where a replay has it applied.
    pub received_at_s: f64,
    /// α before.
    pub old_alpha: f64,
    /// α after.
    pub new_alpha: f64,
    /// `uncertainty`, `pedal` or `fail-safe`.
    pub source: String,
    /// Machine-readable reason.
    pub reason: String,
    /// Human-readable reason.
    pub detail: String,
    /// Inside a declared failure window (or its grace): explained by the failure.
    pub in_failure: bool,
}

/// α over the session.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AuthorityFigures {
    /// Authority states read.
    pub states: u64,
    /// Share of the session's control time with guidance on (α < 1: on or ramping back, the
    /// demo's `assist_fraction`).
    pub assist_fraction: f64,
    /// Time with guidance off (α = 1), by reason (s).
    pub teleop_s_by_reason: BTreeMap<String, f64>,
    /// Time by source (s).
    pub time_s_by_source: BTreeMap<String, f64>,
    /// Guidance switched off (α reached 1): count.
    pub switches_off: u64,
    /// The same per minute.
    pub switches_off_per_min: f64,
    /// Of those, outside any declared failure window (and its grace), by reason: what an
    /// operator felt that no injected failure explains (a real robot's failures are not
    /// declared, so there every switch is here).
    pub switches_off_outside_failures: BTreeMap<String, u64>,
    /// Every α change (events).
    pub switches: Vec<Switch>,
    /// Every refused request (events).
    pub refusals: Vec<Switch>,
}

/// The authority's metric (tr Σ) against β in one mode.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ModeUncertainty {
    /// The mode's name.
    pub mode: String,
    /// Authority states in this mode with a finite metric.
    pub samples: u64,
    /// Authority states in this mode without one (no valid estimate).
    pub without_estimate: u64,
    /// The metric's quantiles (time-weighted: one sample per control tick).
    pub metric: Quantiles,
    /// β (the last one seen in the mode).
    pub beta: f64,
    /// Share of the samples above β.
    pub above_beta_fraction: f64,
}

/// The declared failures and when guidance went off for each.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FailureFigures {
    /// Windows declared.
    pub injected: usize,
    /// Windows during which α reached 1 (within the window or its grace).
    pub detected: usize,
    /// Of those, within their kind's bound (when the recording states bounds).
    pub within_bound: Option<usize>,
    /// Onset → α = 1 (ms) over the detected windows.
    pub latency_ms: Quantiles,
    /// Each window.
    pub windows: Vec<WindowDetection>,
}

/// One declared failure window.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WindowDetection {
    /// What failed.
    pub kind: FailureKind,
    /// Onset (s from the first message).
    pub onset_s: f64,
    /// Length (s).
    pub duration_s: f64,
    /// Onset → the first authority state with α = 1 (ms); None: not detected.
    pub latency_ms: Option<f64>,
    /// The bound for its kind (ms), when the recording states it.
    pub bound_ms: Option<f64>,
}

/// A wrench stream's magnitudes (the paper's Table II forces and torques).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WrenchFigures {
    /// Samples.
    pub samples: u64,
    /// Mean ‖F‖ (N).
    pub mean_force_n: f64,
    /// Standard deviation of ‖F‖ (N).
    pub std_force_n: f64,
    /// Largest ‖F‖ (N).
    pub peak_force_n: f64,
    /// Mean ‖τ‖ (N·m).
    pub mean_torque_nm: f64,
    /// Standard deviation of ‖τ‖ (N·m).
    pub std_torque_nm: f64,
    /// Largest ‖τ‖ (N·m).
    pub peak_torque_nm: f64,
}

/// One stretch of `robot/state` in one task mode.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TaskSegment {
    /// The mode's name.
    pub mode: String,
    /// Start (s).
    pub start_s: f64,
    /// Length (s).
    pub duration_s: f64,
    /// The next task started after it (the simulator moves on when a task is done); false for
    /// the last stretch, which the recording ends in.
    pub ended: bool,
    /// Share of its time with guidance on (α < 1).
    pub assist_fraction: f64,
}

/// The operator's pedal.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PedalFigures {
    /// Presses (released → pressed).
    pub presses: u64,
    /// Time held down (s).
    pub held_s: f64,
    /// Requests sent while pressed, by kind (`force_teleop`, `force_assist`): pedal messages.
    pub requests: BTreeMap<String, u64>,
}

/// One topic's delivery in the recording (receive times).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TopicLink {
    /// The topic below `spirit/<robot>/`.
    pub topic: String,
    /// Messages.
    pub messages: u64,
    /// Mean rate over the session (Hz).
    pub rate_hz: f64,
    /// Median interval (ms).
    pub median_interval_ms: f64,
    /// Longest interval (ms).
    pub longest_interval_ms: f64,
    /// Silences the console would have shown as late (`viewer::rhythm::is_late`); periodic
    /// topics only.
    pub gaps: Vec<LinkGap>,
}

/// A silence on a periodic topic.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LinkGap {
    /// Its start: the last message before it (s).
    pub at_s: f64,
    /// Its length (ms).
    pub length_ms: f64,
}
