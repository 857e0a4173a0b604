//! The console's model: everything it knows, fed by decoded messages ([`ConsoleModel::ingest`]),
//! with no GUI and no I/O. Live links, replays and tests all feed it the same way.
//!
//! Bad input never stops it: a message that does not decode, carries another schema, or holds a
//! NaN/empty cloud or a non-positive-definite Σ is counted on its topic, shown as a [`Notice`]
//! and logged; the rest keeps working.

mod events;
mod link;
mod scene;
mod series;
mod switches;
mod twin_view;

pub use events::{Event, EventKind, EventLog};
pub use link::{Deployment, LinkHealth, NodeState, TopicHealth, TopicState};
pub use scene::{EstimateView, SceneState};
pub use series::TimeSeries;
pub use spirit_core::lie::covariance_glyph::{
    Ellipsoid, GlyphError, axis_tip_covariance, estimate_glyphs, ring, rotation_ellipses,
    translation_ellipsoid,
};
pub use spirit_core::viewer::{AuthorityView, SourceView};
pub use switches::GuidanceSwitches;
pub use twin_view::TwinView;

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use spirit_core::msg::cloud::cloud_from_foxglove;
use spirit_core::msg::{RawSample, Topic};
use spirit_core::viewer::{DecodeError, Decoded, decode};

/// Seconds of history the plots keep.
pub const PLOT_WINDOW_SECS: f64 = 60.0;

/// A visible, specific problem with the input (shown in the UI until good data replaces it).
#[derive(Debug, Clone, PartialEq)]
pub struct Notice {
    /// When it last happened (ns, receive time).
    pub stamp_ns: i64,
    /// What was wrong, naming the topic and the field.
    pub text: String,
    /// How often.
    pub count: u64,
}

/// The plotted series (paper Fig. 5's plots).
#[derive(Debug, Clone)]
pub struct Plots {
    /// tr Σ of the authority's metric.
    pub metric: TimeSeries,
    /// β of the active mode.
    pub beta: TimeSeries,
    /// α.
    pub alpha: TimeSeries,
    /// ‖F‖ of the commanded wrench (N).
    pub wrench_n: TimeSeries,
    /// Tool → perceived fixture target: translation (m).
    pub distance_m: TimeSeries,
    /// Tool → perceived fixture target: rotation angle (rad).
    pub angle_rad: TimeSeries,
}

impl Default for Plots {
    fn default() -> Self {
        let s = || TimeSeries::new(PLOT_WINDOW_SECS);
        Self {
            metric: s(),
            beta: s(),
            alpha: s(),
            wrench_n: s(),
            distance_m: s(),
            angle_rad: s(),
        }
    }
}

/// Everything the console shows.
pub struct ConsoleModel {
    /// The robot's name (`spirit/<robot>/…`).
    pub robot: String,
    /// The twin.
    pub twin: Arc<TwinView>,
    /// Latest cloud, estimate, robot and authority state, and what is derived from them.
    pub scene: SceneState,
    /// Time series.
    pub plots: Plots,
    /// Link health.
    pub link: LinkHealth,
    /// Events.
    pub events: EventLog,
    /// Active input problems by area (`sensor/points`, `covariance`, …).
    pub notices: BTreeMap<String, Notice>,
    /// Time origin of the plots (ns): the first message's stamp.
    pub t0_ns: Option<i64>,
    /// Latest message time seen (ns): the console's "now" in replays.
    pub latest_ns: Option<i64>,
    /// Authority changes not yet cued (the new α of each, oldest first; at most 16 kept).
    pub pending_cues: std::collections::VecDeque<f64>,
    /// Guidance switches and flicker, from the authority events.
    pub switches: GuidanceSwitches,
    /// Robots with nodes alive on the network, and their nodes (live links; empty in replays).
    pub robots: BTreeMap<String, BTreeSet<String>>,
    /// Every robot's newest authority state heard (live links; empty in replays): the header's
    /// strip.
    pub fleet: BTreeMap<String, spirit_core::net::RobotAuthority>,
    /// Per robot, node names held by more than one process (zenoh session), and how many: two
    /// robots started with the same name (live links; empty in replays).
    pub same_name: BTreeMap<String, BTreeMap<String, usize>>,
    /// The ROS 2 nodes alive in the linked robot's domain (a live link with `--ros2`; None
    /// otherwise), by fully qualified name.
    pub ros2_nodes: Option<BTreeSet<String>>,
}

impl ConsoleModel {
    /// An empty model for `robot`.
    pub fn new(robot: impl Into<String>, twin: Arc<TwinView>) -> Self {
        Self {
            robot: robot.into(),
            scene: SceneState::new(Arc::clone(&twin)),
            twin,
            plots: Plots::default(),
            link: LinkHealth::default(),
            events: EventLog::new(2000),
            notices: BTreeMap::new(),
            t0_ns: None,
            latest_ns: None,
            pending_cues: std::collections::VecDeque::new(),
            switches: GuidanceSwitches::default(),
            robots: BTreeMap::new(),
            fleet: BTreeMap::new(),
            same_name: BTreeMap::new(),
            ros2_nodes: None,
        }
    }

    /// Seconds since the plot origin of a stamp.
    fn t_secs(&mut self, stamp_ns: i64) -> f64 {
        let t0 = *self.t0_ns.get_or_insert(stamp_ns);
        self.latest_ns = Some(self.latest_ns.map_or(stamp_ns, |l| l.max(stamp_ns)));
        (stamp_ns - t0) as f64 * 1e-9
    }

    fn notice(&mut self, area: &str, stamp_ns: i64, text: String) {
        self.notice_as(EventKind::Input, area, stamp_ns, text);
    }

    /// [`Self::notice`], logged as a `kind` event.
    fn notice_as(&mut self, kind: EventKind, area: &str, stamp_ns: i64, text: String) {
        let entry = self.notices.entry(area.to_string()).or_insert(Notice {
            stamp_ns,
            text: String::new(),
            count: 0,
        });
        let first = entry.count == 0 || entry.text != text;
        entry.stamp_ns = stamp_ns;
        entry.count += 1;
        if first {
            entry.text.clone_from(&text);
            self.events.push(stamp_ns, kind, text);
        }
    }

    fn clear_notice(&mut self, area: &str) {
        self.notices.remove(area);
    }

    /// Updates the robots seen on the network (robot → its alive nodes); a robot that appears
    /// or whose last node goes is an event.
    pub fn set_robots(&mut self, robots: BTreeMap<String, BTreeSet<String>>, now_ns: i64) {
        for r in robots.keys().filter(|r| !self.robots.contains_key(*r)) {
            if *r != self.robot {
                self.events.push(
                    now_ns,
                    EventKind::Link,
                    format!("robot {r} is on the network"),
                );
            }
        }
        for r in self.robots.keys().filter(|r| !robots.contains_key(*r)) {
            if *r != self.robot {
                self.events.push(
                    now_ns,
                    EventKind::Link,
                    format!("robot {r} left the network"),
                );
            }
        }
        self.robots = robots;
    }

    /// Updates the alive node set (from zenoh liveliness); joins and departures are events.
    pub fn set_alive(&mut self, alive: BTreeSet<String>, now_ns: i64) {
        let (joined, left) = self.link.set_alive(alive, now_ns);
        for n in joined {
            self.events
                .push(now_ns, EventKind::Link, format!("node {n} is alive"));
            self.clear_notice(&format!("node {n}"));
        }
        for n in left {
            let seen = self.link.lost.get(&n).copied().unwrap_or(now_ns);
            let ago_s = now_ns.saturating_sub(seen) as f64 * 1e-9;
            // One event: the notice logs it (it had also been pushed here, so the log showed
            // every departure twice).
            self.notice_as(
                EventKind::Link,
                &format!("node {n}"),
                now_ns,
                format!(
                    "node {n} disappeared (liveliness token gone; last seen {ago_s:.1} s before)"
                ),
            );
        }
    }

    /// Updates which node names are held by more than one process, per robot
    /// ([`spirit_core::net::AliveRobots::same_name`]). For this model's robot each such name is
    /// an event and a notice while it lasts: two processes publish under one name, so what the
    /// console shows of it mixes two sources.
    pub fn set_same_name(&mut self, same: BTreeMap<String, BTreeMap<String, usize>>, now_ns: i64) {
        let empty = BTreeMap::new();
        let before = self.same_name.get(&self.robot).unwrap_or(&empty).clone();
        let after = same.get(&self.robot).unwrap_or(&empty).clone();
        for (node, n) in &after {
            if before.get(node) != Some(n) {
                let text = format!(
                    "{n} processes are node {node} of robot {}: two robots (or two copies of a \
                     node) started with the same name — their messages mix on spirit/{}/**",
                    self.robot, self.robot
                );
                // The notice logs it as an event too (once per text).
                self.notice(&format!("same name {node}"), now_ns, text);
            }
        }
        for node in before.keys().filter(|n| !after.contains_key(*n)) {
            self.events.push(
                now_ns,
                EventKind::Link,
                format!("node {node} of robot {} is one process again", self.robot),
            );
            self.clear_notice(&format!("same name {node}"));
        }
        self.same_name = same;
    }

    /// Updates the ROS 2 nodes alive in the linked robot's domain; one that appears or goes is
    /// an event (the ROS side of the robot: its driver, its camera, `robot_state_publisher`).
    pub fn set_ros2_nodes(&mut self, nodes: BTreeSet<String>, now_ns: i64) {
        let before = self.ros2_nodes.take().unwrap_or_default();
        for n in nodes.difference(&before) {
            self.events
                .push(now_ns, EventKind::Link, format!("ROS 2 node {n} is alive"));
        }
        for n in before.difference(&nodes) {
            self.events.push(
                now_ns,
                EventKind::Link,
                format!("ROS 2 node {n} disappeared"),
            );
        }
        self.ros2_nodes = Some(nodes);
    }

    /// Logs a console-side event (recording, pedal).
    pub fn log(&mut self, stamp_ns: i64, kind: EventKind, text: impl Into<String>) {
        self.events.push(stamp_ns, kind, text);
    }

    /// Takes one sample off the link (live or replayed). Returns what changed, so a caller can
    /// repaint at once for an estimate or an authority change.
    pub fn ingest(&mut self, sample: &RawSample) -> Changed {
        let Some(suffix) = sample.suffix(&self.robot) else {
            return Changed::Nothing;
        };
        let suffix = suffix.to_string();
        match self.ingest_topic(&suffix, sample) {
            Ok((changed, stamp)) => {
                self.link.accept(&suffix, sample.received_ns, stamp);
                self.clear_notice(&suffix);
                changed
            }
            Err(problem) => {
                let cause = problem.cause;
                self.link.reject(&suffix, cause);
                self.notice(
                    &suffix,
                    sample.received_ns,
                    format!("{suffix}: {}", problem.detail),
                );
                Changed::Nothing
            }
        }
    }

    fn ingest_topic(
        &mut self,
        suffix: &str,
        sample: &RawSample,
    ) -> Result<(Changed, Option<i64>), Problem> {
        let Some(topic) = Topic::from_suffix(suffix) else {
            // Keys that are not spirit topics are only counted.
            return Ok((Changed::Nothing, None));
        };
        match decode(topic, sample.schema.as_deref(), &sample.payload)? {
            Decoded::Cloud(m) => {
                let cloud = cloud_from_foxglove(&m).map_err(Problem::invalid)?;
                let stamp = cloud.stamp_ns();
                if cloud.non_finite_dropped() > 0 {
                    self.notice(
                        "sensor/points finite",
                        sample.received_ns,
                        format!(
                            "sensor/points: {} non-finite points dropped from a cloud of {}",
                            cloud.non_finite_dropped(),
                            cloud.len() + cloud.non_finite_dropped()
                        ),
                    );
                } else {
                    self.clear_notice("sensor/points finite");
                }
                if cloud.is_empty() {
                    return Err(Problem {
                        cause: "empty cloud",
                        detail: "empty cloud (no finite points): nothing to show".into(),
                    });
                }
                self.t_secs(stamp);
                self.scene.set_cloud(cloud);
                Ok((Changed::Cloud, Some(stamp)))
            }
            Decoded::Robot(r) => {
                let stamp = r.stamp_ns;
                let t = self.t_secs(stamp);
                self.scene.set_robot(r);
                if let Some((d, a)) = self.scene.tool_to_fixture() {
                    self.plots.distance_m.push(t, d);
                    self.plots.angle_rad.push(t, a);
                }
                Ok((Changed::Robot, Some(stamp)))
            }
            Decoded::Haptic(h) => {
                self.scene.haptic = Some(h);
                Ok((Changed::Robot, Some(h.stamp_ns)))
            }
            Decoded::HapticFeedback { stamp_ns, .. } => Ok((Changed::Nothing, Some(stamp_ns))),
            Decoded::Estimate(received) => {
                let stamp = received.input.stamp_ns;
                self.t_secs(stamp);
                let view = EstimateView::new(received);
                // A failed registration is published with a NaN Σ on purpose: say that it
                // failed (and why), not that its Σ cannot be drawn.
                if let Some(e) = &view.input.perception_error {
                    self.notice(
                        "covariance",
                        sample.received_ns,
                        format!("perception/estimate: registration failed: {e}"),
                    );
                } else if let Some(problem) = &view.glyph_error {
                    self.notice(
                        "covariance",
                        sample.received_ns,
                        format!("perception/estimate: Σ cannot be drawn: {problem}"),
                    );
                } else {
                    self.clear_notice("covariance");
                }
                self.scene.set_estimate(view);
                Ok((Changed::Estimate, Some(stamp)))
            }
            Decoded::Authority(a) => {
                let t = self.t_secs(a.stamp_ns);
                self.plots.alpha.push(t, a.alpha);
                self.plots.metric.push(t, a.metric);
                self.plots.beta.push(t, a.beta);
                let stamp = a.stamp_ns;
                let changed =
                    if self.scene.authority.as_ref().is_none_or(|old| {
                        old.is_teleop() != a.is_teleop() || old.source != a.source
                    }) {
                        Changed::Authority
                    } else {
                        Changed::Nothing
                    };
                self.scene.authority = Some(a);
                Ok((changed, Some(stamp)))
            }
            Decoded::AuthorityEvent {
                stamp_ns: stamp,
                event: m,
            } => {
                let source = SourceView::from_wire(m.source).label();
                if m.refusal {
                    self.events.push(
                        stamp,
                        EventKind::Refusal,
                        format!("refused ({source}): {} — {}", m.reason, m.reason_detail),
                    );
                } else {
                    self.switches.event(stamp, m.new_alpha, &m.reason);
                    self.events.push(
                        stamp,
                        EventKind::Authority,
                        format!(
                            "α {} -> {} ({source}: {}) {}",
                            m.old_alpha, m.new_alpha, m.reason, m.reason_detail
                        ),
                    );
                    self.events.push(
                        stamp,
                        EventKind::Cue,
                        format!("cue: {}", crate::cue::Cue::for_alpha(m.new_alpha).label()),
                    );
                    if self.pending_cues.len() == 16 {
                        self.pending_cues.pop_front();
                    }
                    self.pending_cues.push_back(m.new_alpha);
                }
                Ok((Changed::Authority, Some(stamp)))
            }
            Decoded::Wrench { stamp_ns, wrench } => {
                let t = self.t_secs(stamp_ns);
                let force = wrench.fixed_rows::<3>(0).norm();
                self.plots.wrench_n.push(t, force);
                self.scene.wrench_n = Some(force);
                Ok((Changed::Nothing, Some(stamp_ns)))
            }
            Decoded::Pedal {
                stamp_ns,
                request,
                pressed,
            } => {
                self.scene.pedal_seen = Some((request, pressed, stamp_ns));
                Ok((Changed::Nothing, Some(stamp_ns)))
            }
            // What the console does not show (the camera, task/mode, scene) is only counted.
            Decoded::Scene(content) => {
                let stamp = content.stamp_ns;
                self.scene.published_scene = Some(*content);
                Ok((Changed::Estimate, Some(stamp)))
            }
            Decoded::Image(_) | Decoded::NoMessage => Ok((Changed::Nothing, None)),
        }
    }
}

/// What an ingested sample changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Changed {
    /// Nothing on screen.
    Nothing,
    /// A new cloud.
    Cloud,
    /// Robot or haptic state.
    Robot,
    /// A new estimate: show it within one frame.
    Estimate,
    /// α or its source changed, or an authority event.
    Authority,
}

/// Why a sample was refused: a short cause for counters, a sentence for the notice.
struct Problem {
    cause: &'static str,
    detail: String,
}

impl Problem {
    #[allow(clippy::needless_pass_by_value)] // used as `map_err(Problem::invalid)`
    fn invalid(e: spirit_core::msg::MsgError) -> Self {
        Self {
            cause: "invalid field",
            detail: e.to_string(),
        }
    }
}

impl From<DecodeError> for Problem {
    fn from(e: DecodeError) -> Self {
        Self {
            cause: e.cause(),
            detail: e.detail(),
        }
    }
}
